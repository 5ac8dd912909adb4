//! What the orchestrator does with each completed tick: hash it into the trace digest and fold
//! it into the run's metrics, in constant memory.

use lockstep::samples;
use serde::Serialize;
use xxhash_rust::xxh3::Xxh3;

use trace::TickRecord;

/// Per-axis numbers.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Xyz {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// Per-command-channel numbers.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Channels {
    /// Thrust `u1`, N/s.
    pub thrust_n_per_s: f64,
    /// Roll torque `u2`, N·m/s.
    pub roll_torque_nm_per_s: f64,
    /// Pitch torque `u3`, N·m/s.
    pub pitch_torque_nm_per_s: f64,
    /// Yaw torque `u4`, N·m/s.
    pub yaw_torque_nm_per_s: f64,
}

/// The run's metrics.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Metrics {
    /// Start of the settled window, s.
    pub settle_s: f64,
    /// RMS of `ξ − ξ_d` (true position) over the settled window, m.
    pub rms_error_m: Xyz,
    /// Max of `|ξ − ξ_d|` over the settled window, m.
    pub max_error_m: Xyz,
    /// RMS of the lateral error `sqrt(x̃² + ỹ²)` over the settled window, m.
    pub lateral_rms_error_m: f64,
    /// Largest tilt of the thrust axis over the whole run (start-up included), degrees.
    pub max_tilt_deg: f64,
    /// Largest tilt over the settled window, degrees.
    pub settled_max_tilt_deg: f64,
    /// Largest change per second of each applied command between consecutive ticks.
    pub max_command_rate: Channels,
}

/// Folds ticks into the digest and the metrics.
pub struct Tally {
    hasher: Xxh3,
    settle_s: f64,
    sum_sq: [f64; 3],
    max_abs: [f64; 3],
    settled: u64,
    max_tilt_rad: f64,
    settled_max_tilt_rad: f64,
    max_rate: [f64; 4],
    previous_command: Option<[f64; 4]>,
    ticks: u64,
    recoveries: crate::recovery::Recoveries,
    /// Ticks each rotor's speed command was clamped to the motors' limits.
    clamped: [u64; lockstep::samples::MAX_ROTORS],
    /// Ticks commanded at the wrench level (the command rates measure those).
    wrench_ticks: u64,
    /// What a flight controller in the loop said of itself.
    fc: FlightControllerTally,
}

/// What a flight controller in the loop said of itself over a run (`CommandSample::fc_flags`,
/// the ticks it reported on): when it armed, and how long it was armed, in failsafe, logging.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct FlightControllerTally {
    /// Ticks whose command carried the flight controller's own state.
    pub reported_ticks: u64,
    /// The first tick it was armed on.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub first_armed_tick: Option<u64>,
    /// Ticks it was armed on.
    pub armed_ticks: u64,
    /// Ticks its failsafe was active on.
    pub failsafe_ticks: u64,
    /// Ticks its own log was being written on.
    pub logging_ticks: u64,
}

impl Tally {
    /// A tally whose settled window starts at `settle_s`.
    pub fn new(settle_s: f64) -> Self {
        Self {
            hasher: Xxh3::new(),
            settle_s,
            sum_sq: [0.0; 3],
            max_abs: [0.0; 3],
            settled: 0,
            max_tilt_rad: 0.0,
            settled_max_tilt_rad: 0.0,
            max_rate: [0.0; 4],
            previous_command: None,
            ticks: 0,
            recoveries: Default::default(),
            clamped: [0; lockstep::samples::MAX_ROTORS],
            wrench_ticks: 0,
            fc: FlightControllerTally::default(),
        }
    }

    /// The tally of a run of `s`: its settled window, and each of its crashes followed to
    /// its recovery (see [`crate::recovery`]).
    pub fn for_scenario(s: &crate::scenario::Scenario) -> Self {
        let settle_s = s.settle_window_s();
        let mut tally = Self::new(settle_s);
        tally.recoveries = crate::recovery::Recoveries::new(&s.faults, s.rate_hz, settle_s, s.run.recovery);
        tally
    }

    /// Folds in one tick with its derived quantities; ticks must come in order.
    pub fn add(&mut self, r: &TickRecord, derived: &crate::envelope::Derived) {
        let h = &mut self.hasher;
        h.update(r.tick.digest_bytes());
        h.update(r.state.digest_bytes());
        h.update(r.measurement.digest_bytes());
        h.update(samples::as_bytes(&r.estimate));
        h.update(r.command.digest_bytes());
        self.ticks += 1;
        for (i, n) in self.clamped.iter_mut().enumerate() {
            *n += u64::from(r.state.vehicle_flags & samples::vehicle_flags::clamped(i) != 0);
        }

        let t_s = r.tick.t_s();
        if t_s >= self.settle_s {
            for axis in 0..3 {
                let e = derived.error_m[axis];
                self.sum_sq[axis] += e * e;
                self.max_abs[axis] = self.max_abs[axis].max(e.abs());
            }
            self.settled += 1;
        }
        let tilt = derived.tilt_rad;
        self.max_tilt_rad = self.max_tilt_rad.max(tilt);
        if t_s >= self.settle_s {
            self.settled_max_tilt_rad = self.settled_max_tilt_rad.max(tilt);
        }

        let fc = r.command.fc_flags;
        if fc & samples::fc_flags::REPORTED != 0 {
            let on = |bit: u32| u64::from(fc & bit != 0);
            self.fc.reported_ticks += 1;
            self.fc.armed_ticks += on(samples::fc_flags::ARMED);
            self.fc.failsafe_ticks += on(samples::fc_flags::FAILSAFE);
            self.fc.logging_ticks += on(samples::fc_flags::LOGGING);
            if fc & samples::fc_flags::ARMED != 0 && self.fc.first_armed_tick.is_none() {
                self.fc.first_armed_tick = Some(r.tick.tick);
            }
        }
        self.wrench_ticks += u64::from(r.command.level == samples::level::WRENCH);
        let applied = [r.command.thrust_n, r.command.torque_nm[0], r.command.torque_nm[1], r.command.torque_nm[2]];
        // The plant starts from zero input, so the first command's rate counts from zero too.
        let previous = self.previous_command.unwrap_or([0.0; 4]);
        let period_s = r.tick.period_s();
        for i in 0..4 {
            self.max_rate[i] = self.max_rate[i].max((applied[i] - previous[i]).abs() / period_s);
        }
        self.previous_command = Some(applied);

        if !self.recoveries.is_empty() {
            let lateral_m = derived.error_m[0].hypot(derived.error_m[1]);
            self.recoveries.add(r.tick.tick, t_s, lateral_m);
        }
    }

    /// What became of each crash of the run so far.
    pub fn recoveries(&self) -> Vec<crate::recovery::Recovery> {
        self.recoveries.report()
    }

    /// How many ticks were recorded.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// The digest over every sample so far, as 32 hex digits (xxh3-128).
    pub fn digest(&self) -> String {
        format!("{:032x}", self.hasher.digest128())
    }

    /// Ticks each rotor's speed command was clamped to the motors' limits (none: empty).
    pub fn clamped_ticks(&self) -> Vec<u64> {
        let last = self.clamped.iter().rposition(|n| *n > 0).map_or(0, |i| i + 1);
        self.clamped[..last].to_vec()
    }

    /// Ticks commanded at the wrench level.
    pub fn wrench_ticks(&self) -> u64 {
        self.wrench_ticks
    }

    /// What a flight controller in the loop said of itself, if one did.
    pub fn flight_controller(&self) -> Option<FlightControllerTally> {
        (self.fc.reported_ticks > 0).then_some(self.fc)
    }

    /// The metrics so far.
    pub fn metrics(&self) -> Metrics {
        let n = self.settled.max(1) as f64;
        let rms = self.sum_sq.map(|s| (s / n).sqrt());
        Metrics {
            settle_s: self.settle_s,
            rms_error_m: Xyz { x: rms[0], y: rms[1], z: rms[2] },
            max_error_m: Xyz { x: self.max_abs[0], y: self.max_abs[1], z: self.max_abs[2] },
            lateral_rms_error_m: ((self.sum_sq[0] + self.sum_sq[1]) / n).sqrt(),
            max_tilt_deg: self.max_tilt_rad.to_degrees(),
            settled_max_tilt_deg: self.settled_max_tilt_rad.to_degrees(),
            max_command_rate: Channels {
                thrust_n_per_s: self.max_rate[0],
                roll_torque_nm_per_s: self.max_rate[1],
                pitch_torque_nm_per_s: self.max_rate[2],
                yaw_torque_nm_per_s: self.max_rate[3],
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::envelope::Derived;

    #[test]
    fn digest_changes_with_any_bit_and_metrics_use_the_window() {
        let mut a = Tally::new(0.5);
        let mut b = Tally::new(0.5);
        let mut r = TickRecord::default();
        r.tick.period_ns = 1_000_000_000;
        r.state.pos_world_m = [3.0, 4.0, 0.0];
        a.add(&r, &Derived::of(&r)); // t = 0: outside the window
        b.add(&r, &Derived::of(&r));
        r.tick.t_ns = 1_000_000_000;
        r.state.pos_world_m = [1.0, -2.0, 0.5];
        a.add(&r, &Derived::of(&r));
        r.state.pos_world_m[2] = f64::from_bits(0.5f64.to_bits() + 1);
        b.add(&r, &Derived::of(&r));
        assert_ne!(a.digest(), b.digest());
        let m = a.metrics();
        assert_eq!((m.rms_error_m.x, m.max_error_m.y, m.rms_error_m.z), (1.0, 2.0, 0.5));
        assert_eq!(m.lateral_rms_error_m, 5f64.sqrt());
    }
}
