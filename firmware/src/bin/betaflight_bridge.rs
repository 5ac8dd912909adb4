//! `betaflight-bridge`: Betaflight 4.6's SITL standing in the controller role.
//!
//! Before it says ready it starts the firmware (`firmware`, a SITL build with
//! `SIMULATOR_GYROPID_SYNC`) in `<run folder>/betaflight/`, sets it up as a pilot would through
//! its CLI (ANGLE always on, ARM on AUX1 1700..2100 µs, then the scenario's own `cli` lines),
//! saves that to its EEPROM and starts it again, and holds the vehicle still for `settle_s` of
//! simulated time so that its gyro calibration and boot grace time pass. Then, every tick: the
//! plant's IMU (the measurement) and the estimator's attitude and altitude become one state
//! packet, the pilot's sticks one RC packet, and the firmware's answer, its four motor outputs,
//! the `motor_outputs` command (Betaflight's QUAD X motor order mapped to the plant's rotors).
//! Timing: lockstep, one motor packet per state packet; the firmware's clock is scaled to the
//! packets' timestamps.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use firmware::pilot::{Pilot, PilotParams, Seen};
use firmware::protocol::{FdmPacket, STANDARD_GRAVITY_MPS2};
use firmware::sitl::Sitl;
use lockstep::samples::{
    CommandSample, EstimateSample, MAX_ROTORS, MeasurementSample, RC_CHANNELS, fc_flags, level, status,
};
use lockstep::{Params, Runtime, role};

/// The firmware the test command builds (`tests/betaflight.rs`), in `target/betaflight/`.
const DEFAULT_FIRMWARE: &str = "betaflight_4.6.0_SITL_gyropid_sync";
/// Betaflight's virtual gyro is an 8 kHz one (`gyro_sync.c`'s default): its gyro slot, s. The
/// PID's period, which its filters and its D and I terms take for `dT`, is this times
/// `pid_process_denom`; it must be the packets' own period.
const GYRO_SLOT_S: f64 = 125e-6;
/// After this many state packets in a row with no answer the firmware counts as stopped.
const STOPPED_AFTER_PACKETS: u64 = 1000;
/// How often the firmware is asked for its status, ticks.
const MSP_EVERY_TICKS: u64 = 10;
/// The plant's rotor `i` (front-left, then clockwise) is entry `BETAFLIGHT_MOTOR[i]` of the
/// motor packet: `sitl.c` sends QUAD X's motors 2, 3, 4, 1 (front-right, rear-left, front-left,
/// rear-right) in that order.
const BETAFLIGHT_MOTOR: [usize; 4] = [2, 0, 3, 1];
/// The set-up every run gets before the scenario's lines: ANGLE mode on over the whole range
/// of AUX1 (box 1), ARM on its upper part (box 0); and linear roll and pitch sticks. Angle mode
/// takes its target angle through the acro rate curve (`pidLevel`: the curve's rate over its
/// largest, times `angle_limit`); Betaflight's default curve gives a centred stick a tenth of the
/// angle a linear one would. ACTUAL rates with the centre sensitivity equal to the largest rate
/// are a straight line, so a stick's travel is its angle, as the pilot assumes.
const SETUP: [&str; 9] = [
    "aux 0 0 0 1700 2100 0 0",
    "aux 1 1 0 900 2100 0 0",
    "set rates_type = ACTUAL",
    "set roll_rc_rate = 67",
    "set pitch_rc_rate = 67",
    "set roll_srate = 67",
    "set pitch_srate = 67",
    "set roll_expo = 0",
    "set pitch_expo = 0",
];

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("controller (betaflight-bridge): {e}");
            ExitCode::FAILURE
        }
    }
}

fn run() -> Result<(), Box<dyn std::error::Error>> {
    let rt = Runtime::<role::Controller>::from_env()?;
    let params = Params::from_env()?;
    // By default the test command's build, next to this executable's folder:
    // target/release/betaflight-bridge and target/betaflight/<firmware>.
    let exe: PathBuf = match params.get::<String>("firmware")? {
        Some(path) => path.into(),
        None => std::env::current_exe()?
            .parent()
            .and_then(|d| d.parent())
            .map(|t| t.join("betaflight").join(DEFAULT_FIRMWARE))
            .ok_or("controller.firmware: the SITL executable to run")?,
    };
    let exe = exe.canonicalize().map_err(|e| {
        format!("controller.firmware = {}: {e} (built by `cargo test --release --test betaflight`)", exe.display())
    })?;
    let extra: Vec<String> = params.get("cli")?.unwrap_or_default();
    let pilot: PilotParams = params.get("pilot")?.unwrap_or_default();
    pilot.validate().map_err(|e| format!("controller.{e}"))?;
    let settle_s: f64 = params.get("settle_s")?.unwrap_or(6.0);
    let timing: Timing = params.get("timing")?.unwrap_or_default();
    let denom: u32 = params.get("pid_process_denom")?.unwrap_or(8);
    let pace = Duration::from_secs_f64(params.get::<f64>("pace_ms")?.unwrap_or(timing.default_pace_ms()) * 1e-3);
    let window = Duration::from_secs_f64(params.get::<f64>("window_ms")?.unwrap_or(0.0) * 1e-3);
    let run_dir = std::env::var_os(lockstep::ENV_RUN_DIR).map_or_else(|| PathBuf::from("."), PathBuf::from);
    let dir = run_dir.join("betaflight");
    let period_fw_s = GYRO_SLOT_S * f64::from(denom);

    // Set-up, on the firmware's own time from 0: still, level, on the ground, at the link's pace.
    let mut t_fw = 0.0;
    let still = |t: f64| FdmPacket::from_flu(t, [0.0; 3], [0.0, 0.0, STANDARD_GRAVITY_MPS2], [1.0, 0.0, 0.0, 0.0], 0.0);
    let idle = firmware::protocol::RcPacket::default();
    let setup_pace = if pace.is_zero() { Duration::from_secs_f64(period_fw_s) } else { pace };
    let mut sitl = Sitl::start(&exe, &dir)?;
    sitl.pace(setup_pace, window);
    let mut keep_alive = |s: &mut Sitl| {
        t_fw += period_fw_s;
        let _ = s.step(&still(t_fw), &idle);
    };
    let mut lines: Vec<String> = SETUP.iter().map(|l| l.to_string()).collect();
    lines.push(format!("set pid_process_denom = {denom}"));
    lines.extend(extra);
    let (mut sitl, transcript) = sitl.configure(&lines, &mut keep_alive)?;
    std::fs::write(dir.join("cli.txt"), &transcript)?;
    sitl.pace(setup_pace, window);
    for _ in 0..(settle_s / period_fw_s).round() as usize {
        t_fw += period_fw_s;
        sitl.step(&still(t_fw), &idle)?;
    }
    sitl.pace(pace, window);
    let offset_s = t_fw;
    let before = sitl.stats();
    // The firmware's own word on its state, asked every few ticks (UART1 is free again: the
    // CLI session ended with the reboot).
    let mut msp = firmware::msp::Msp::connect(firmware::sitl::CLI_PORT)?;
    let (mut fc, mut cycles_us) = (None::<firmware::msp::FcStatus>, Vec::new());

    let mut clock = rt.clock()?;
    let mut estimates = rt.input::<EstimateSample>()?;
    let mut measurements = rt.input::<MeasurementSample>()?;
    let commands = rt.output::<CommandSample>()?;
    rt.ready()?;
    let mut pilot = Pilot::new(pilot);
    let (mut last, mut missed, mut ticks) = ([0f32; 4], 0u64, 0u64);
    let mut last_imu_tick = None;
    let mut silent = 0u64;
    let started = std::time::Instant::now();
    while let Some(tick) = clock.next_tick()? {
        if ticks == 0 && (tick.period_s - period_fw_s).abs() > 1e-3 * period_fw_s {
            return Err(format!(
                "controller.pid_process_denom = {denom}: the firmware's PID period would be {:.0} us, the run's tick is \
                 {:.0} us (its filters and D and I terms take the PID period for their dT: they must be equal)",
                period_fw_s * 1e6,
                tick.period_s * 1e6
            )
            .into());
        }
        ticks += 1;
        let m = measurements.receive(&tick)?;
        let e = estimates.receive(&tick)?;
        let psi = e.euler_rad[2];
        let [x, y, z, w] = lockstep::frames::quaternion_xyzw(e.euler_rad);
        let fdm = FdmPacket::from_flu(
            offset_s + tick.t_s,
            m.gyro_body_rad_s,
            m.accel_body_mps2,
            [w, x, y, z],
            e.pos_world_m[2],
        );
        let r = &tick.reference;
        let seen = Seen {
            t_s: tick.t_s,
            pos_m: e.pos_world_m,
            vel_mps: e.vel_world_mps,
            yaw_rad: psi,
            ref_pos_m: r.pos_m,
            ref_vel_mps: r.vel_mps,
            ref_acc_mps2: r.acc_mps2,
            ref_yaw_rad: r.yaw_rad,
        };
        let rc = pilot.sticks(&seen, tick.period_s);
        // A measurement that did not arrive (a dropped IMU sample: the link holds the last one)
        // is no state packet: the firmware's PID runs on packets, so it skips this tick.
        if last_imu_tick == Some(m.tick) {
            sitl.skip();
        } else {
            match sitl.step(&fdm, &rc)?.outputs() {
                Some(outputs) => (last, silent) = (outputs, 0),
                None => (missed, silent) = (missed + 1, silent + 1),
            }
            if silent >= STOPPED_AFTER_PACKETS {
                let state = if sitl.running() { "still running" } else { "exited" };
                return Err(format!(
                    "the firmware answered none of the last {silent} state packets, up to tick {} ({state}; its log: {})",
                    tick.tick,
                    dir.join("betaflight.log").display()
                )
                .into());
            }
        }
        last_imu_tick = Some(m.tick);
        if ticks % MSP_EVERY_TICKS == 1 {
            msp.ask()?;
        }
        if let Some(status) = msp.poll()? {
            cycles_us.push(f64::from(status.pid_cycle_us));
            fc = Some(status);
        }
        let mut rc_us = [0u16; RC_CHANNELS];
        rc_us.copy_from_slice(&rc.channels_us[..RC_CHANNELS]);
        let fc_flags = fc.map_or(0, |s| {
            fc_flags::REPORTED
                | if s.armed() { fc_flags::ARMED } else { 0 }
                | if s.angle() { fc_flags::LEVELLING } else { 0 }
        });
        let mut rotor_cmd = [0.0; MAX_ROTORS];
        for (i, m) in BETAFLIGHT_MOTOR.iter().enumerate() {
            rotor_cmd[i] = f64::from(last[*m]);
        }
        commands.publish(&CommandSample {
            tick: tick.tick,
            status: e.status & status::INPUT_FLAGS,
            level: level::MOTOR_OUTPUTS,
            rotor_cmd,
            rc_us,
            fc_flags,
            ..CommandSample::default()
        })?;
    }
    let link = sitl.stats();
    let wall_s = started.elapsed().as_secs_f64();
    let report = LinkReport {
        timing,
        pace_ms: pace.as_secs_f64() * 1e3,
        ticks,
        on_time: link.on_time - before.on_time,
        late: link.late - before.late,
        missed,
        skipped: link.skipped - before.skipped,
        wall_s,
        ticks_per_s: ticks as f64 / wall_s.max(1e-9),
        firmware_pid_hz: 1.0 / period_fw_s,
        // Its own clock's measure of its PID cycle, as MSP_STATUS reports it.
        firmware_pid_cycle_us: mean(&cycles_us),
        firmware_pid_cycle_median_us: median(&mut cycles_us),
        msp_reports: cycles_us.len() as u64,
    };
    std::fs::write(dir.join("link.json"), serde_json::to_string_pretty(&report)?)?;
    eprintln!(
        "betaflight-bridge: {} ticks, {} answered on time, {} late, {} with nothing new (held the last outputs), {} \
         without an IMU sample (no state packet)",
        report.ticks, report.on_time, report.late, report.missed, report.skipped
    );
    Ok(())
}

/// How the firmware's time is kept.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
enum Timing {
    /// The bridge waits for each packet's answer and keeps the link at an even wall pace
    /// (`pace_ms` per tick, default 2): the firmware's clock then runs at a constant fraction of
    /// the wall clock.
    #[default]
    Lockstep,
    /// The run is paced by `quadbench run --realtime`; the bridge waits `window_ms` (default 0)
    /// and takes the newest outputs the firmware has sent.
    Realtime,
}

impl Timing {
    fn default_pace_ms(self) -> f64 {
        match self {
            Self::Lockstep => 2.0,
            Self::Realtime => 0.0,
        }
    }
}

/// What the link did over the run (`betaflight/link.json`).
#[derive(serde::Serialize)]
struct LinkReport {
    timing: Timing,
    pace_ms: f64,
    ticks: u64,
    on_time: u64,
    late: u64,
    missed: u64,
    skipped: u64,
    wall_s: f64,
    ticks_per_s: f64,
    firmware_pid_hz: f64,
    firmware_pid_cycle_us: f64,
    firmware_pid_cycle_median_us: f64,
    msp_reports: u64,
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

fn mean(v: &[f64]) -> f64 {
    if v.is_empty() { f64::NAN } else { v.iter().sum::<f64>() / v.len() as f64 }
}
