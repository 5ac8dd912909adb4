//! Fault declarations (`[[faults]]` in a scenario) and their schedule: for every tick, the
//! [`FaultDirectives`] the orchestrator puts on the clock, decided from simulated time and the
//! scenario's seed only, and the events that say what happened.
//!
//! Where each fault is applied (see `lockstep::faults`): link faults and sensor faults on the
//! consumer's side of the link, inside the runtime's `Input::receive`; stalls on the producer's
//! side, inside `Output::publish`; clock drift in the role's view of the tick, inside `Clock`;
//! crashes by the orchestrator itself, which kills and restarts the process. A swapped-in
//! component on the runtime gets every one of them without knowing.

mod schedule;

use lockstep::Role;
use lockstep::faults::MAX_LAG_TICKS;
use lockstep::samples::LinkId;
use serde::{Deserialize, Serialize};

use crate::field::{FieldError, fail};

pub use schedule::{CrashPlan, FaultEvent, FaultSchedule};

/// What the plant does while the controller is down.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DownPolicy {
    /// Keep applying the last command received.
    #[default]
    Hold,
    /// Zero thrust and torques (motors cut).
    Cut,
}

/// One declared fault. Times are simulated seconds; an interval is `[from_s, until_s)` (to the
/// end of the run when `until_s` is absent).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum FaultConfig {
    /// The consumer does not get the sample of a tick and holds its last one: at the ticks of
    /// `at_s`, and/or with `probability` per tick over the interval.
    Drop {
        /// `plant->estimator`, `estimator->controller`, `controller->plant` or
        /// `controller->estimator` (or what it carries: `measurement`, `estimate`, `command`).
        link: LinkId,
        /// Chance per tick, in [0, 1]. Default 0.
        #[serde(default)]
        probability: f64,
        /// Times of single drops, s.
        #[serde(default, skip_serializing_if = "Vec::is_empty")]
        at_s: Vec<f64>,
        /// Start of the interval, s. Default 0.
        #[serde(default)]
        from_s: f64,
        /// End of the interval, s.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        until_s: Option<f64>,
    },
    /// The consumer gets the sample of tick `k − ticks` at tick `k`.
    Delay {
        /// The link.
        link: LinkId,
        /// `N`, ticks (0..=512).
        ticks: i64,
        /// Start, s.
        #[serde(default)]
        from_s: f64,
        /// End, s.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        until_s: Option<f64>,
    },
    /// A seeded random delay of 0..=`max_ticks` per tick; samples never overtake each other.
    Jitter {
        /// The link.
        link: LinkId,
        /// Largest delay, ticks (0..=512).
        max_ticks: i64,
        /// Start, s.
        #[serde(default)]
        from_s: f64,
        /// End, s.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        until_s: Option<f64>,
    },
    /// A single sample misses its deadline: at that tick the consumer still has the previous one.
    Late {
        /// The link.
        link: LinkId,
        /// Times, s.
        at_s: Vec<f64>,
    },
    /// The role produces nothing new: its consumers see its last output again.
    Stall {
        /// `plant` (its measurement freezes), `estimator` or `controller`.
        role: Role,
        /// Start, s.
        from_s: f64,
        /// Length, s.
        duration_s: f64,
    },
    /// The role's idea of the period is off: its integrators use `T (1 + ppm·1e-6)`.
    Drift {
        /// `estimator` or `controller` (the plant is the physics: its clock is the truth).
        role: Role,
        /// Clock error, ppm (|ppm| < 1e6).
        ppm: f64,
        /// Start, s.
        #[serde(default)]
        from_s: f64,
        /// End, s.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        until_s: Option<f64>,
    },
    /// The orchestrator kills the role's process at `at_s` and restarts it, cold, after
    /// `restart_after_ticks`. Simulated time does not advance while it restarts.
    Crash {
        /// `estimator` or `controller`.
        role: Role,
        /// When it dies, s (> 0).
        at_s: f64,
        /// Ticks it is down (≥ 1).
        restart_after_ticks: i64,
        /// While the controller is down: `hold` the last command or `cut` thrust. Default hold.
        #[serde(default)]
        down_policy: DownPolicy,
    },
    /// One rotor fails from `from_s` on: its thrust cut (`thrust_scale` 0, the default: the
    /// motor stops) or limited to that fraction of its largest. The vehicle's own fault: every
    /// plant receives it as a directive on the clock (`PlantTick::vehicle`) and carries it out.
    RotorFailure {
        /// Which rotor, in the layout's order (X: front-left, then clockwise), from 0.
        rotor: usize,
        /// When it fails, s.
        from_s: f64,
        /// What is left of its largest thrust, in [0, 1] (1: none lost, a sweep's baseline).
        /// Default 0.
        #[serde(default)]
        thrust_scale: f64,
    },
    /// Gaussian noise on the measured outputs.
    SensorNoise {
        /// Standard deviation on x, y, z, m.
        #[serde(default)]
        std_m: f64,
        /// Standard deviation on ψ, rad.
        #[serde(default)]
        std_rad: f64,
        /// Standard deviation on the gyroscope's p, q, r, rad/s.
        #[serde(default, skip_serializing_if = "is_zero")]
        std_rad_s: f64,
        /// Standard deviation on the accelerometer's axes, m/s².
        #[serde(default, skip_serializing_if = "is_zero")]
        std_mps2: f64,
        /// Any of [`CHANNELS`]. Default all of them.
        #[serde(default = "all_channels")]
        channels: Vec<String>,
        /// Start, s.
        #[serde(default)]
        from_s: f64,
        /// End, s.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        until_s: Option<f64>,
    },
    /// A constant offset on the measured outputs.
    SensorBias {
        /// On (x, y, z), m.
        #[serde(default)]
        offset_m: [f64; 3],
        /// On ψ, rad.
        #[serde(default)]
        offset_rad: f64,
        /// On the gyroscope's (p, q, r), rad/s.
        #[serde(default, skip_serializing_if = "is_zero3")]
        offset_rad_s: [f64; 3],
        /// On the accelerometer's (x, y, z), m/s².
        #[serde(default, skip_serializing_if = "is_zero3")]
        offset_mps2: [f64; 3],
        /// Start, s.
        #[serde(default)]
        from_s: f64,
        /// End, s.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        until_s: Option<f64>,
    },
    /// Measured outputs rounded to a step.
    SensorQuantization {
        /// Step on x, y, z, m (0: none).
        #[serde(default)]
        step_m: f64,
        /// Step on ψ, rad (0: none).
        #[serde(default)]
        step_rad: f64,
        /// Step on the gyroscope, rad/s (0: none).
        #[serde(default, skip_serializing_if = "is_zero")]
        step_rad_s: f64,
        /// Step on the accelerometer, m/s² (0: none).
        #[serde(default, skip_serializing_if = "is_zero")]
        step_mps2: f64,
        /// Start, s.
        #[serde(default)]
        from_s: f64,
        /// End, s.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        until_s: Option<f64>,
    },
    /// Channels repeat their last value.
    SensorStuck {
        /// Any of [`CHANNELS`]. Default all of them.
        #[serde(default = "all_channels")]
        channels: Vec<String>,
        /// Start, s.
        from_s: f64,
        /// Length, s.
        duration_s: f64,
    },
}

fn check_channels(channels: &[String]) -> Result<(), FieldError> {
    if channels.is_empty() {
        return fail("channels", format!("name at least one of {}", CHANNELS.join(", ")));
    }
    match channels.iter().find(|c| !CHANNELS.contains(&c.as_str())) {
        Some(c) => fail("channels", format!("unknown channel `{c}`; channels: {}", CHANNELS.join(", "))),
        None => Ok(()),
    }
}

/// The bit mask of named sensor channels.
pub(crate) fn channel_mask(channels: &[String]) -> u32 {
    CHANNELS.iter().enumerate().filter(|(_, c)| channels.iter().any(|x| x == *c)).fold(0, |m, (i, _)| m | 1 << i)
}

/// Every sensor channel, by name.
pub fn all_channels() -> Vec<String> {
    CHANNELS.iter().map(|c| c.to_string()).collect()
}

/// Sensor channel names, in [`lockstep::samples::SensorDirective`] order.
pub const CHANNELS: [&str; lockstep::samples::SENSOR_CHANNELS] =
    ["x", "y", "z", "yaw", "gyro_p", "gyro_q", "gyro_r", "accel_x", "accel_y", "accel_z"];

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

fn is_zero3(v: &[f64; 3]) -> bool {
    v.iter().all(|x| *x == 0.0)
}

/// The IMU part of a sensor fault's description (empty when it has none).
fn imu_part(gyro: String, accel: String, gyro_zero: bool, accel_zero: bool) -> String {
    let mut out = String::new();
    if !gyro_zero {
        out.push_str(&format!(", gyroscope {gyro} rad/s"));
    }
    if !accel_zero {
        out.push_str(&format!(", accelerometer {accel} m/s²"));
    }
    out
}

impl FaultConfig {
    /// The kind, as written in the scenario.
    pub fn kind(&self) -> &'static str {
        match self {
            FaultConfig::Drop { .. } => "drop",
            FaultConfig::Delay { .. } => "delay",
            FaultConfig::Jitter { .. } => "jitter",
            FaultConfig::Late { .. } => "late",
            FaultConfig::Stall { .. } => "stall",
            FaultConfig::Drift { .. } => "drift",
            FaultConfig::Crash { .. } => "crash",
            FaultConfig::SensorNoise { .. } => "sensor_noise",
            FaultConfig::SensorBias { .. } => "sensor_bias",
            FaultConfig::SensorQuantization { .. } => "sensor_quantization",
            FaultConfig::SensorStuck { .. } => "sensor_stuck",
            FaultConfig::RotorFailure { .. } => "rotor_failure",
        }
    }

    /// One line on what the fault does when, in ticks at `rate_hz` (what `quadbench check` prints).
    pub fn describe(&self, rate_hz: f64) -> String {
        let tick = |t: f64| crate::time::tick_at(t, rate_hz);
        let span = |from: f64, until: Option<f64>| match until {
            Some(u) => format!("ticks {}..{}", tick(from), tick(u)),
            None => format!("from tick {}", tick(from)),
        };
        let ticks = |at: &[f64]| at.iter().map(|t| tick(*t).to_string()).collect::<Vec<_>>().join(", ");
        match self {
            FaultConfig::Drop { link, probability, at_s, from_s, until_s } => {
                let mut parts = Vec::new();
                if *probability > 0.0 {
                    parts.push(format!("with probability {probability} per tick, {}", span(*from_s, *until_s)));
                }
                if !at_s.is_empty() {
                    parts.push(format!("at ticks {}", ticks(at_s)));
                }
                format!("drop on {link} {}", parts.join("; and "))
            }
            FaultConfig::Delay { link, ticks: n, from_s, until_s } => {
                format!("delay of {n} ticks on {link}, {}", span(*from_s, *until_s))
            }
            FaultConfig::Jitter { link, max_ticks, from_s, until_s } => {
                format!("jitter of 0..={max_ticks} ticks on {link}, {}", span(*from_s, *until_s))
            }
            FaultConfig::Late { link, at_s } => format!("late {link} sample at ticks {}", ticks(at_s)),
            FaultConfig::Stall { role, from_s, duration_s } => {
                format!("{role} stalls, {}", span(*from_s, Some(from_s + duration_s)))
            }
            FaultConfig::Drift { role, ppm, from_s, until_s } => {
                format!("{role} clock off by {ppm} ppm, {}", span(*from_s, *until_s))
            }
            FaultConfig::Crash { role, at_s, restart_after_ticks, down_policy } => format!(
                "{role} crashes at tick {}, restarts cold at tick {} (meanwhile: {})",
                tick(*at_s),
                tick(*at_s) + (*restart_after_ticks).max(0) as u64,
                match (role, down_policy) {
                    (Role::Controller, DownPolicy::Cut) => "the plant cuts thrust",
                    (Role::Controller, DownPolicy::Hold) => "the plant holds the last command",
                    _ => "the controller holds the last estimate",
                }
            ),
            FaultConfig::SensorNoise { std_m, std_rad, std_rad_s, std_mps2, channels, from_s, until_s } => format!(
                "sensor noise σ = {std_m} m, {std_rad} rad{} on {}, {}",
                imu_part(std_rad_s.to_string(), std_mps2.to_string(), is_zero(std_rad_s), is_zero(std_mps2)),
                channels.join(", "),
                span(*from_s, *until_s)
            ),
            FaultConfig::SensorBias { offset_m, offset_rad, offset_rad_s, offset_mps2, from_s, until_s } => format!(
                "sensor bias {offset_m:?} m, {offset_rad} rad{}, {}",
                imu_part(
                    format!("{offset_rad_s:?}"),
                    format!("{offset_mps2:?}"),
                    is_zero3(offset_rad_s),
                    is_zero3(offset_mps2)
                ),
                span(*from_s, *until_s)
            ),
            FaultConfig::SensorQuantization { step_m, step_rad, step_rad_s, step_mps2, from_s, until_s } => format!(
                "sensor steps {step_m} m, {step_rad} rad{}, {}",
                imu_part(step_rad_s.to_string(), step_mps2.to_string(), is_zero(step_rad_s), is_zero(step_mps2)),
                span(*from_s, *until_s)
            ),
            FaultConfig::SensorStuck { channels, from_s, duration_s } => {
                format!("sensor {} stuck, {}", channels.join(", "), span(*from_s, Some(from_s + duration_s)))
            }
            FaultConfig::RotorFailure { rotor, from_s, thrust_scale } => {
                format!("rotor {rotor} fails (thrust x {thrust_scale} of its largest), {}", span(*from_s, None))
            }
        }
    }

    /// Checks the declaration; the error's field is relative to the fault's table.
    pub fn validate(&self) -> Result<(), FieldError> {
        let (time, window, lag, role) = (check_time, check_window, check_lag, check_role);
        match self {
            FaultConfig::Drop { probability, at_s, from_s, until_s, .. } => {
                if !(0.0..=1.0).contains(probability) {
                    return fail("probability", format!("must lie in [0, 1], got {probability}"));
                }
                if *probability == 0.0 && at_s.is_empty() {
                    return fail("probability", "give a probability > 0 or drop times in at_s");
                }
                for t in at_s {
                    time("at_s", *t)?;
                }
                window(*from_s, *until_s)
            }
            FaultConfig::Delay { ticks, from_s, until_s, .. } => {
                lag("ticks", *ticks)?;
                window(*from_s, *until_s)
            }
            FaultConfig::Jitter { max_ticks, from_s, until_s, .. } => {
                lag("max_ticks", *max_ticks)?;
                window(*from_s, *until_s)
            }
            FaultConfig::Late { at_s, .. } => {
                if at_s.is_empty() {
                    return fail("at_s", "give at least one time");
                }
                at_s.iter().try_for_each(|t| time("at_s", *t))
            }
            FaultConfig::Stall { role: r, from_s, duration_s: d } => {
                role(*r, &Role::ALL, "")?;
                check_span(*from_s, *d)
            }
            FaultConfig::Drift { role: r, ppm, from_s, until_s } => {
                role(*r, &[Role::Estimator, Role::Controller], "the plant is the physics, its clock is the truth")?;
                if !(ppm.is_finite() && ppm.abs() < 1e6) {
                    return fail("ppm", format!("must be finite with |ppm| < 1e6, got {ppm}"));
                }
                window(*from_s, *until_s)
            }
            FaultConfig::Crash { role: r, at_s, restart_after_ticks, .. } => {
                role(*r, &[Role::Estimator, Role::Controller], "the plant is the vehicle, it cannot reboot")?;
                time("at_s", *at_s)?;
                if *at_s <= 0.0 {
                    return fail("at_s", "must be after the start of the run");
                }
                if *restart_after_ticks < 1 {
                    return fail("restart_after_ticks", format!("must be at least 1, got {restart_after_ticks}"));
                }
                Ok(())
            }
            FaultConfig::SensorNoise { .. }
            | FaultConfig::SensorBias { .. }
            | FaultConfig::SensorQuantization { .. } => self.validate_sensor(),
            FaultConfig::SensorStuck { channels, from_s, duration_s: d } => {
                check_channels(channels)?;
                check_span(*from_s, *d)
            }
            FaultConfig::RotorFailure { rotor, from_s, thrust_scale } => {
                if *rotor >= lockstep::samples::MAX_ROTORS {
                    return fail("rotor", format!("must be below {}, got {rotor}", lockstep::samples::MAX_ROTORS));
                }
                if !(0.0..=1.0).contains(thrust_scale) {
                    return fail("thrust_scale", format!("must lie in [0, 1] (1: no loss), got {thrust_scale}"));
                }
                time("from_s", *from_s)
            }
        }
    }

    /// The sensor faults' own checks (every number finite, spreads and steps not negative).
    fn validate_sensor(&self) -> Result<(), FieldError> {
        let (window, non_negative) = (check_window, check_non_negative);
        match self {
            FaultConfig::SensorNoise { std_m, std_rad, std_rad_s, std_mps2, channels, from_s, until_s } => {
                non_negative("std_m", *std_m)?;
                non_negative("std_rad", *std_rad)?;
                non_negative("std_rad_s", *std_rad_s)?;
                non_negative("std_mps2", *std_mps2)?;
                check_channels(channels)?;
                window(*from_s, *until_s)
            }
            FaultConfig::SensorBias { offset_m, offset_rad, offset_rad_s, offset_mps2, from_s, until_s } => {
                if !(offset_m.iter().all(|v| v.is_finite()) && offset_rad.is_finite()) {
                    return fail("offset_m", "every number must be finite");
                }
                for (field, v) in [("offset_rad_s", offset_rad_s), ("offset_mps2", offset_mps2)] {
                    if !v.iter().all(|x| x.is_finite()) {
                        return fail(field, "every number must be finite");
                    }
                }
                window(*from_s, *until_s)
            }
            FaultConfig::SensorQuantization { step_m, step_rad, step_rad_s, step_mps2, from_s, until_s } => {
                non_negative("step_m", *step_m)?;
                non_negative("step_rad", *step_rad)?;
                non_negative("step_rad_s", *step_rad_s)?;
                non_negative("step_mps2", *step_mps2)?;
                window(*from_s, *until_s)
            }
            _ => Ok(()),
        }
    }
}

// A time past the end is allowed (a run shortened with --set): that fault never happens.
fn check_time(field: &'static str, t: f64) -> Result<(), FieldError> {
    if t.is_finite() && t >= 0.0 {
        Ok(())
    } else {
        fail(field, format!("must be a finite time, not negative, s; got {t}"))
    }
}

/// `[from_s, until_s)`; an interval may run past the end (a run shortened with --set).
fn check_window(from: f64, until: Option<f64>) -> Result<(), FieldError> {
    check_time("from_s", from)?;
    match until {
        Some(u) if u.is_nan() => fail("until_s", "must be a number"),
        Some(u) if u <= from => fail("until_s", format!("must be after from_s = {from}, got {u}")),
        _ => Ok(()),
    }
}

fn check_lag(field: &'static str, n: i64) -> Result<(), FieldError> {
    if (0..=MAX_LAG_TICKS as i64).contains(&n) {
        Ok(())
    } else {
        fail(field, format!("must lie in 0..={MAX_LAG_TICKS} ticks, got {n}"))
    }
}

fn check_role(r: Role, allowed: &[Role], why: &str) -> Result<(), FieldError> {
    if allowed.contains(&r) { Ok(()) } else { fail("role", format!("`{r}` cannot have this fault: {why}")) }
}

fn check_non_negative(field: &'static str, v: f64) -> Result<(), FieldError> {
    if v.is_finite() && v >= 0.0 { Ok(()) } else { fail(field, format!("must be finite and not negative, got {v}")) }
}

/// A start and a positive length, s.
fn check_span(from_s: f64, duration_s: f64) -> Result<(), FieldError> {
    check_time("from_s", from_s)?;
    if duration_s.is_finite() && duration_s > 0.0 {
        Ok(())
    } else {
        fail("duration_s", format!("must be positive, got {duration_s}"))
    }
}
