//! A firmware in the controller role (`controller.kind = "betaflight"`): every tick the plant's
//! IMU (the measurement, as the estimator receives it) and the estimate's attitude and altitude
//! become the firmware's state, the pilot's sticks its receiver's frame, and its four motor
//! outputs the `motor_outputs` command, with the sticks and its own state beside them.
//!
//! Before the first tick the firmware is started in `<run folder>/betaflight/` at the tick's rate
//! (its gyro and PID loop one sample a tick), set up as a pilot would through its CLI (ANGLE
//! always on, ARM on AUX1 1700..2100 µs, linear sticks, its blackbox on, then the scenario's own
//! lines), which it saves and restarts on; then held still for `settle_s`. All of it runs on the
//! testbench's clock: the same scenario gives the same flight, bit for bit, however loaded the
//! machine.

use std::path::{Path, PathBuf};

use lockstep::samples::{CommandSample, EstimateSample, MAX_ROTORS, MeasurementSample, fc_flags, level, status};
use lockstep::view::ControllerTick;
use serde::{Deserialize, Serialize};

use crate::betaflight::{self, Betaflight, MOTOR_OF_ROTOR};
use crate::pilot::{Pilot, PilotParams, Seen, Sticks};
use crate::{Firmware, FirmwareError, Imu, Input, Output};

/// The set-up every run gets before the scenario's lines: ANGLE mode on over the whole range
/// of AUX1 (box 1), ARM on its upper part (box 0); linear roll and pitch sticks (angle mode takes
/// its target through the acro rate curve, and Betaflight's default curve gives a centred stick
/// a tenth of the angle a linear one would; ACTUAL rates with the centre sensitivity equal to the
/// largest rate are a straight line, so a stick's travel is its angle, as the pilot assumes);
/// the PID loop at the gyro's rate, which is the tick's.
const SETUP: [&str; 10] = [
    "aux 0 0 0 1700 2100 0 0",
    "aux 1 1 0 900 2100 0 0",
    "set rates_type = ACTUAL",
    "set roll_rc_rate = 67",
    "set pitch_rc_rate = 67",
    "set roll_srate = 67",
    "set pitch_srate = 67",
    "set roll_expo = 0",
    "set pitch_expo = 0",
    "set pid_process_denom = 1",
];
/// What the link report is called in the firmware's folder.
pub const LINK_REPORT: &str = "link.json";
/// The loop rates the firmware is built for: a whole number of µs per sample, at most its
/// gyro's 8 kHz.
const LOOP_HZ: std::ops::RangeInclusive<u32> = 100..=8000;

/// `[controller.betaflight]`: how the firmware is run. Every key is checked: one it does not
/// know is refused by name.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BetaflightParams {
    /// The SITL executable (patched for lockstep); default: the build under `target/betaflight/`
    /// (`quadbench firmware build betaflight`, or `run` on first use).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub firmware: Option<PathBuf>,
    /// Lines for its CLI after the testbench's own set-up (`set ...`), saved with it.
    pub cli: Vec<String>,
    /// How long the vehicle is held still on the firmware's own clock before the run's first
    /// tick, s (its gyro calibration and boot grace can also pass in the run's first seconds).
    pub settle_s: f64,
    /// The receiver's frame rate, Hz: a new RC frame every `tick rate / rc_rate_hz` ticks.
    /// Default 500 (a fast link); at most the tick rate.
    pub rc_rate_hz: f64,
    /// Its blackbox log's `blackbox_sample_rate` (`1/1`: one frame per PID loop), or `off`.
    pub blackbox: String,
    /// The pilot.
    pub pilot: PilotParams,
    /// How long each end of the firmware's link polls for the other's packet before it blocks,
    /// µs of wall time (only the speed depends on it). Default: 50 in-process, 0 as a component
    /// process (1000 if the run's wait strategy spins).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub link_spin_us: Option<u64>,
    /// The tick rate, Hz: the testbench sets it to the scenario's `rate_hz` (the firmware's
    /// gyro and PID loop run at it, one sample a tick).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tick_rate_hz: Option<f64>,
}

impl Default for BetaflightParams {
    fn default() -> Self {
        Self {
            firmware: None,
            cli: Vec::new(),
            settle_s: 0.0,
            rc_rate_hz: 500.0,
            blackbox: "1/1".into(),
            pilot: PilotParams::default(),
            link_spin_us: None,
            tick_rate_hz: None,
        }
    }
}

impl BetaflightParams {
    /// Whether these are the defaults (a controller of another kind records none of them).
    pub fn is_default(&self) -> bool {
        *self == Self::default()
    }

    /// Checks what can be checked before the firmware runs; the error names the key.
    pub fn validate(&self) -> Result<(), String> {
        self.pilot.validate()?;
        if !(self.settle_s.is_finite() && self.settle_s >= 0.0) {
            return Err(format!("settle_s: must be 0 or more, got {}", self.settle_s));
        }
        if !(self.rc_rate_hz.is_finite() && self.rc_rate_hz > 0.0) {
            return Err(format!("rc_rate_hz: must be positive, got {}", self.rc_rate_hz));
        }
        const RATES: [&str; 6] = ["1/1", "1/2", "1/4", "1/8", "1/16", "off"];
        if !RATES.contains(&self.blackbox.as_str()) {
            return Err(format!("blackbox: one of {}, got `{}`", RATES.join(", "), self.blackbox));
        }
        if let Some(hz) = self.tick_rate_hz {
            Self::loop_hz(1.0 / hz).map_err(|e| format!("tick_rate_hz: {e}"))?;
        }
        if let Some(line) = self.cli.iter().find(|l| l.trim() == "save" || l.trim() == "exit" || l.contains('\n')) {
            return Err(format!("cli: `{line}`: the testbench saves the set-up itself; one command a line"));
        }
        Ok(())
    }

    /// The loop rate for a tick of `period_s`, or why the firmware cannot run at it.
    pub fn loop_hz(period_s: f64) -> Result<u32, String> {
        let hz = (1.0 / period_s).round();
        let ok = hz.is_finite() && LOOP_HZ.contains(&(hz as u32)) && 1_000_000 % (hz as u32) == 0;
        if !ok || (hz * period_s - 1.0).abs() > 1e-9 {
            return Err(format!(
                "{} Hz: the firmware's gyro and PID loop run at the tick's rate, which must be {}..{} Hz with a whole \
                 number of microseconds a tick (1000, 2000, 4000, 8000, ...)",
                1.0 / period_s,
                LOOP_HZ.start(),
                LOOP_HZ.end()
            ));
        }
        Ok(hz as u32)
    }
}

/// What the link did over the run (`betaflight/link.json`), and how the firmware's clock
/// maps to the ticks (the blackbox's frames are timed by it).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LinkReport {
    /// The firmware and its build.
    pub firmware: String,
    /// Its loop rate, Hz (the tick's).
    pub loop_hz: u32,
    /// Ticks flown.
    pub ticks: u64,
    /// The firmware's clock at tick 0, µs: tick `k` is `firmware_time_at_tick0_us + k · 1e6 /
    /// loop_hz`.
    pub firmware_time_at_tick0_us: u64,
    /// PID loops it ran over the flight.
    pub pid_cycles: u64,
    /// Ticks whose IMU sample was lost (no new gyro sample went in).
    pub imu_lost: u64,
    /// Ticks its mixer did not write the motors in.
    pub motors_stale: u64,
    /// Replies with a task still due at the pass limit.
    pub busy_replies: u64,
    /// Wall time of the flight, s, and ticks per wall second.
    pub wall_s: f64,
    /// Ticks per wall second.
    pub ticks_per_s: f64,
}

/// The firmware as the controller.
pub struct Bridge {
    params: BetaflightParams,
    dir: PathBuf,
    pilot: Pilot,
    firmware: Option<Betaflight>,
    /// The firmware's link time of tick 0, µs (after its set-up), and the tick's period.
    offset_us: u64,
    period_us: u64,
    rc_every: u64,
    measurement: Option<MeasurementSample>,
    last_imu_tick: Option<u64>,
    last: Output,
    report: LinkReport,
    started: Option<std::time::Instant>,
    failure: Option<String>,
}

impl Bridge {
    /// A bridge with its firmware started in `run_dir/betaflight/`, configured and settled.
    pub fn new(params: &BetaflightParams, run_dir: &Path) -> Result<Self, String> {
        params.validate()?;
        let hz = params.tick_rate_hz.ok_or("tick_rate_hz: the tick rate (the testbench sets it)")?;
        let mut bridge = Self {
            params: params.clone(),
            dir: run_dir.join("betaflight"),
            pilot: Pilot::new(params.pilot.clone()),
            firmware: None,
            offset_us: 0,
            period_us: 0,
            rc_every: 1,
            measurement: None,
            last_imu_tick: None,
            last: Output::default(),
            report: LinkReport::default(),
            started: None,
            failure: None,
        };
        bridge.boot(1.0 / hz).map_err(|e| format!("firmware: {e}"))?;
        Ok(bridge)
    }

    /// The executable it runs.
    pub fn executable(params: &BetaflightParams) -> Result<PathBuf, String> {
        match &params.firmware {
            Some(p) => Ok(p.clone()),
            None => betaflight::build::default_cache()
                .map(|c| betaflight::build::executable(&c))
                .ok_or_else(|| "controller.betaflight.firmware: no build cache beside this executable".into()),
        }
    }

    /// The CLI lines of a run: the testbench's set-up, the blackbox's, the scenario's.
    fn cli_lines(&self) -> Vec<String> {
        let mut lines: Vec<String> = SETUP.iter().map(|l| l.to_string()).collect();
        if self.params.blackbox == "off" {
            lines.push("set blackbox_device = NONE".into());
        } else {
            lines.push("set blackbox_device = VIRTUAL".into());
            lines.push(format!("set blackbox_sample_rate = {}", self.params.blackbox));
        }
        lines.extend(self.params.cli.iter().cloned());
        lines
    }

    /// Starts, configures and settles the firmware for ticks of `period_s`.
    fn boot(&mut self, period_s: f64) -> Result<(), FirmwareError> {
        let refused = |reason: String| FirmwareError::Refused { line: "rate_hz".into(), answer: reason };
        let loop_hz = BetaflightParams::loop_hz(period_s).map_err(refused)?;
        let exe = Self::executable(&self.params).map_err(refused)?;
        if !exe.is_file() {
            return Err(refused(format!(
                "controller.betaflight.firmware = {}: not built (`quadbench firmware build betaflight`)",
                exe.display()
            )));
        }
        self.period_us = 1_000_000 / u64::from(loop_hz);
        self.rc_every = ((f64::from(loop_hz) / self.params.rc_rate_hz).round() as u64).max(1);
        let mut fw = Betaflight::start_spinning(&exe, &self.dir, loop_hz, link_spin(&self.params))?;
        let transcript = fw.configure(&self.cli_lines())?;
        std::fs::write(self.dir.join("cli.txt"), &transcript)?;
        let mut t_us = 0;
        for _ in 0..(self.params.settle_s * f64::from(loop_hz)).round() as u64 {
            t_us += self.period_us;
            fw.exchange(&Input {
                time_us: t_us,
                imu: Some(Imu::at_rest()),
                rc_us: Some(Sticks::default().channels_us),
            })?;
        }
        self.offset_us = t_us + self.period_us;
        self.report.firmware =
            format!("Betaflight {} SITL ({}), lockstep", betaflight::build::VERSION, betaflight::build::build_id());
        self.report.loop_hz = loop_hz;
        self.firmware = Some(fw);
        self.started = Some(std::time::Instant::now());
        Ok(())
    }

    /// One tick through the firmware: its outputs.
    fn fly(&mut self, tick: &ControllerTick, e: &EstimateSample, sticks: &Sticks) -> Result<Output, FirmwareError> {
        if self.firmware.is_none() {
            self.boot(1.0 / f64::from(self.report.loop_hz))?;
        }
        // A measurement that did not arrive (a dropped IMU sample: the link holds the last one)
        // is no new gyro sample: the firmware's loop runs on without one.
        let imu = self.measurement.filter(|m| self.last_imu_tick != Some(m.tick)).map(|m| {
            let [x, y, z, w] = lockstep::frames::quaternion_xyzw(e.euler_rad);
            Imu {
                gyro_flu_rad_s: m.gyro_body_rad_s,
                specific_force_flu_mps2: m.accel_body_mps2,
                attitude_wxyz: [w, x, y, z],
                altitude_m: e.pos_world_m[2],
            }
        });
        self.last_imu_tick = self.measurement.map(|m| m.tick);
        self.report.imu_lost += u64::from(imu.is_none());
        let rc_us = tick.tick.is_multiple_of(self.rc_every).then_some(sticks.channels_us);
        let input = Input { time_us: self.offset_us + tick.tick * self.period_us, imu, rc_us };
        let fw = self.firmware.as_mut().ok_or_else(|| std::io::Error::other("no firmware"))?;
        let out = fw.exchange(&input)?;
        if self.report.ticks == 0 {
            self.report.firmware_time_at_tick0_us = out.state.time_us.saturating_sub(tick.tick * self.period_us);
            self.report.pid_cycles = out.state.pid_cycles;
        }
        self.report.ticks += 1;
        self.report.motors_stale += u64::from(!out.fresh);
        Ok(out)
    }

    fn write_report(&mut self) -> Result<(), FirmwareError> {
        let Some(fw) = &self.firmware else { return Ok(()) };
        let wall_s = self.started.map_or(0.0, |s| s.elapsed().as_secs_f64());
        self.report.pid_cycles = self.last.state.pid_cycles.saturating_sub(self.report.pid_cycles);
        self.report.busy_replies = fw.busy_replies();
        self.report.wall_s = wall_s;
        self.report.ticks_per_s = self.report.ticks as f64 / wall_s.max(1e-9);
        let json = serde_json::to_string_pretty(&self.report).map_err(std::io::Error::other)?;
        std::fs::write(self.dir.join(LINK_REPORT), json)?;
        Ok(())
    }
}

/// How long the link's two ends poll for each other before they block, unless `link_spin_us`
/// says: in the in-process loop (two processes, two cores) 50 µs, which doubles the rate
/// (measured: 24-26 k against 51-59 k ticks/s at 1 kHz); as a component process not at all, unless
/// the run spins (beside the three processes of the ring, on two cores, polling cost more than it
/// saved: 18-25 k ticks/s with none, 10-13 k with 50 µs).
fn link_spin(params: &BetaflightParams) -> std::time::Duration {
    if let Some(us) = params.link_spin_us {
        return std::time::Duration::from_micros(us);
    }
    if std::env::var_os(lockstep::ENV_ROLE).is_none() {
        return std::time::Duration::from_micros(DEFAULT_IN_PROCESS_SPIN_US);
    }
    match lockstep::WaitStrategy::from_env().unwrap_or_default() {
        lockstep::WaitStrategy::Spin => std::time::Duration::from_millis(1),
        lockstep::WaitStrategy::Block | lockstep::WaitStrategy::Hybrid { .. } => std::time::Duration::ZERO,
    }
}

/// The in-process loop's polling time on the firmware's link, µs.
const DEFAULT_IN_PROCESS_SPIN_US: u64 = 50;

impl lockstep::ControllerRole for Bridge {
    fn from_params(params: &lockstep::Params) -> Result<Self, lockstep::ParamsError> {
        let p: BetaflightParams = params.get("betaflight")?.unwrap_or_default();
        let run_dir = std::env::var_os(lockstep::ENV_RUN_DIR).map_or_else(|| PathBuf::from("."), PathBuf::from);
        Self::new(&p, &run_dir).map_err(|e| lockstep::ParamsError::Invalid(format!("controller.betaflight.{e}")))
    }

    fn capabilities(&self) -> u32 {
        use lockstep::samples::{capabilities as caps, level};
        caps::level(level::MOTOR_OUTPUTS) | caps::REPORTS_FC_STATE | caps::FIRMWARE
    }

    fn step(&mut self, tick: &ControllerTick, e: &EstimateSample) -> CommandSample {
        let r = &tick.reference;
        let seen = Seen {
            t_s: tick.t_s,
            pos_m: e.pos_world_m,
            vel_mps: e.vel_world_mps,
            yaw_rad: e.euler_rad[2],
            ref_pos_m: r.pos_m,
            ref_vel_mps: r.vel_mps,
            ref_acc_mps2: r.acc_mps2,
            ref_yaw_rad: r.yaw_rad,
        };
        let sticks = self.pilot.sticks(&seen, tick.period_s);
        if self.failure.is_none() {
            match self.fly(tick, e, &sticks) {
                Ok(out) => self.last = out,
                Err(err) => self.failure = Some(err.to_string()),
            }
        }
        let s = self.last.state;
        let flags = fc_flags::REPORTED
            | if s.armed { fc_flags::ARMED } else { 0 }
            | if s.levelling { fc_flags::LEVELLING } else { 0 }
            | if s.failsafe { fc_flags::FAILSAFE } else { 0 }
            | if s.logging { fc_flags::LOGGING } else { 0 };
        let mut rotor_cmd = [0.0; MAX_ROTORS];
        for (i, m) in MOTOR_OF_ROTOR.iter().enumerate() {
            rotor_cmd[i] = self.last.motors[*m];
        }
        let mut rc_us = [0u16; lockstep::samples::RC_CHANNELS];
        rc_us.copy_from_slice(&sticks.channels_us[..lockstep::samples::RC_CHANNELS]);
        CommandSample {
            tick: tick.tick,
            status: e.status & status::INPUT_FLAGS,
            level: level::MOTOR_OUTPUTS,
            rotor_cmd,
            rc_us,
            fc_flags: flags,
            ..CommandSample::default()
        }
    }

    /// A restarted controller boots its firmware again at its next tick.
    fn reset(&mut self) {
        let _ = lockstep::ControllerRole::finish(self);
        self.firmware = None;
        self.pilot = Pilot::new(self.params.pilot.clone());
        (self.measurement, self.last_imu_tick, self.last, self.failure) = (None, None, Output::default(), None);
    }

    fn reads_measurement(&self) -> bool {
        true
    }

    fn measurement(&mut self, _tick: &ControllerTick, measurement: &MeasurementSample) {
        self.measurement = Some(*measurement);
    }

    fn failure(&mut self) -> Option<String> {
        self.failure.clone()
    }

    /// The firmware ends its blackbox log and exits; the link report is written.
    fn finish(&mut self) -> Result<(), String> {
        let ended = match self.firmware.as_mut() {
            Some(fw) => fw.finish().map_err(|e| e.to_string()),
            None => Ok(()),
        };
        self.write_report().map_err(|e| e.to_string())?;
        ended
    }
}
