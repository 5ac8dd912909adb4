//! Fault declarations (`[[faults]]` in a scenario) and their schedule: for every tick, the
//! [`FaultDirectives`] the orchestrator puts on the clock, decided from simulated time and the
//! scenario's seed only, and the events that say what happened.
//!
//! Where each fault is applied (see `lockstep::faults`): link faults and sensor faults on the
//! consumer's side of the link, inside the runtime's `Input::receive`; stalls on the producer's
//! side, inside `Output::publish`; clock drift in the role's view of the tick, inside `Clock`;
//! crashes by the orchestrator itself, which kills and restarts the process. A swapped-in
//! component on the runtime gets every one of them without knowing.

use lockstep::Role;
use lockstep::faults::MAX_LAG_TICKS;
use lockstep::samples::{Cause, FaultDirectives, LinkId, Mode, RoleFlag};

/// How many faultable links there are.
const LINKS: usize = LinkId::ALL.len();
use serde::{Deserialize, Serialize};

use crate::random::Stream;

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
        /// `plant->estimator`, `estimator->controller` or `controller->plant`.
        link: String,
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
        link: String,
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
        link: String,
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
        link: String,
        /// Times, s.
        at_s: Vec<f64>,
    },
    /// The role produces nothing new: its consumers see its last output again.
    Stall {
        /// `plant` (its measurement freezes), `estimator` or `controller`.
        role: String,
        /// Start, s.
        from_s: f64,
        /// Length, s.
        duration_s: f64,
    },
    /// The role's idea of the period is off: its integrators use `T (1 + ppm·1e-6)`.
    Drift {
        /// `estimator` or `controller` (the plant is the physics: its clock is the truth).
        role: String,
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
        role: String,
        /// When it dies, s (> 0).
        at_s: f64,
        /// Ticks it is down (≥ 1).
        restart_after_ticks: i64,
        /// While the controller is down: `hold` the last command or `cut` thrust. Default hold.
        #[serde(default)]
        down_policy: DownPolicy,
    },
    /// Gaussian noise on the measured outputs.
    SensorNoise {
        /// Standard deviation on x, y, z, m.
        #[serde(default)]
        std_m: f64,
        /// Standard deviation on ψ, rad.
        #[serde(default)]
        std_rad: f64,
        /// Any of `x`, `y`, `z`, `yaw`. Default all four.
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
        /// Start, s.
        #[serde(default)]
        from_s: f64,
        /// End, s.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        until_s: Option<f64>,
    },
    /// Channels repeat their last value.
    SensorStuck {
        /// Any of `x`, `y`, `z`, `yaw`. Default all four.
        #[serde(default = "all_channels")]
        channels: Vec<String>,
        /// Start, s.
        from_s: f64,
        /// Length, s.
        duration_s: f64,
    },
}

fn check_channels(channels: &[String]) -> Result<(), (&'static str, String)> {
    if channels.is_empty() {
        return Err(("channels", format!("name at least one of {}", CHANNELS.join(", "))));
    }
    match channels.iter().find(|c| !CHANNELS.contains(&c.as_str())) {
        Some(c) => Err(("channels", format!("unknown channel `{c}`; channels: {}", CHANNELS.join(", ")))),
        None => Ok(()),
    }
}

/// The bit mask of named sensor channels.
fn channel_mask(channels: &[String]) -> u32 {
    CHANNELS.iter().enumerate().filter(|(_, c)| channels.iter().any(|x| x == *c)).fold(0, |m, (i, _)| m | 1 << i)
}

/// Every sensor channel, by name.
pub fn all_channels() -> Vec<String> {
    CHANNELS.iter().map(|c| c.to_string()).collect()
}

/// Sensor channel names, in [`lockstep::samples::SensorDirective`] order.
pub const CHANNELS: [&str; 4] = ["x", "y", "z", "yaw"];

/// A link by its scenario name (`plant->estimator`, or the topic: `measurement`, `estimate`,
/// `command`).
pub fn link_index(name: &str) -> Option<usize> {
    LinkId::from_name(name).map(LinkId::index)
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
                match (role.as_str(), down_policy) {
                    ("controller", DownPolicy::Cut) => "the plant cuts thrust",
                    ("controller", DownPolicy::Hold) => "the plant holds the last command",
                    _ => "the controller holds the last estimate",
                }
            ),
            FaultConfig::SensorNoise { std_m, std_rad, channels, from_s, until_s } => format!(
                "sensor noise σ = {std_m} m, {std_rad} rad on {}, {}",
                channels.join(", "),
                span(*from_s, *until_s)
            ),
            FaultConfig::SensorBias { offset_m, offset_rad, from_s, until_s } => {
                format!("sensor bias {offset_m:?} m, {offset_rad} rad, {}", span(*from_s, *until_s))
            }
            FaultConfig::SensorQuantization { step_m, step_rad, from_s, until_s } => {
                format!("sensor steps {step_m} m, {step_rad} rad, {}", span(*from_s, *until_s))
            }
            FaultConfig::SensorStuck { channels, from_s, duration_s } => {
                format!("sensor {} stuck, {}", channels.join(", "), span(*from_s, Some(from_s + duration_s)))
            }
        }
    }

    /// Checks the declaration; the error is `(field, reason)` relative to the fault's table.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        let links = || LinkId::ALL.map(LinkId::name).join(", ");
        let check_link = |l: &str| match link_index(l) {
            Some(_) => Ok(()),
            None => Err(("link", format!("unknown link `{l}`; links: {}", links()))),
        };
        // A time past the end is allowed (a run shortened with --set): that fault never happens.
        let time = |f: &'static str, t: f64| {
            if t.is_finite() && t >= 0.0 {
                Ok(())
            } else {
                Err((f, format!("must be a finite time, not negative, s; got {t}")))
            }
        };
        let window = |from: f64, until: Option<f64>| {
            time("from_s", from)?;
            if let Some(u) = until {
                // An interval may run past the end (a run shortened with --set).
                if u.is_nan() {
                    return Err(("until_s", "must be a number".into()));
                }
                if u <= from {
                    return Err(("until_s", format!("must be after from_s = {from}, got {u}")));
                }
            }
            Ok(())
        };
        let lag = |f: &'static str, n: i64| {
            if (0..=MAX_LAG_TICKS as i64).contains(&n) {
                Ok(())
            } else {
                Err((f, format!("must lie in 0..={MAX_LAG_TICKS} ticks, got {n}")))
            }
        };
        let role = |r: &str, allowed: &[Role], why: &str| match Role::from_name(r) {
            Some(role) if allowed.contains(&role) => Ok(()),
            Some(_) => Err(("role", format!("`{r}` cannot have this fault: {why}"))),
            None => Err(("role", format!("unknown role `{r}`; roles: plant, estimator, controller"))),
        };
        let non_negative = |f: &'static str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err((f, format!("must be finite and not negative, got {v}")))
            }
        };
        match self {
            FaultConfig::Drop { link, probability, at_s, from_s, until_s } => {
                check_link(link)?;
                if !(0.0..=1.0).contains(probability) {
                    return Err(("probability", format!("must lie in [0, 1], got {probability}")));
                }
                if *probability == 0.0 && at_s.is_empty() {
                    return Err(("probability", "give a probability > 0 or drop times in at_s".into()));
                }
                for t in at_s {
                    time("at_s", *t)?;
                }
                window(*from_s, *until_s)
            }
            FaultConfig::Delay { link, ticks, from_s, until_s } => {
                check_link(link)?;
                lag("ticks", *ticks)?;
                window(*from_s, *until_s)
            }
            FaultConfig::Jitter { link, max_ticks, from_s, until_s } => {
                check_link(link)?;
                lag("max_ticks", *max_ticks)?;
                window(*from_s, *until_s)
            }
            FaultConfig::Late { link, at_s } => {
                check_link(link)?;
                if at_s.is_empty() {
                    return Err(("at_s", "give at least one time".into()));
                }
                at_s.iter().try_for_each(|t| time("at_s", *t))
            }
            FaultConfig::Stall { role: r, from_s, duration_s: d } => {
                role(r, &Role::ALL, "")?;
                time("from_s", *from_s)?;
                if !(d.is_finite() && *d > 0.0) {
                    return Err(("duration_s", format!("must be positive, got {d}")));
                }
                Ok(())
            }
            FaultConfig::Drift { role: r, ppm, from_s, until_s } => {
                role(r, &[Role::Estimator, Role::Controller], "the plant is the physics, its clock is the truth")?;
                if !(ppm.is_finite() && ppm.abs() < 1e6) {
                    return Err(("ppm", format!("must be finite with |ppm| < 1e6, got {ppm}")));
                }
                window(*from_s, *until_s)
            }
            FaultConfig::Crash { role: r, at_s, restart_after_ticks, .. } => {
                role(r, &[Role::Estimator, Role::Controller], "the plant is the vehicle, it cannot reboot")?;
                time("at_s", *at_s)?;
                if *at_s <= 0.0 {
                    return Err(("at_s", "must be after the start of the run".into()));
                }
                if *restart_after_ticks < 1 {
                    return Err(("restart_after_ticks", format!("must be at least 1, got {restart_after_ticks}")));
                }
                Ok(())
            }
            FaultConfig::SensorNoise { std_m, std_rad, channels, from_s, until_s } => {
                non_negative("std_m", *std_m)?;
                non_negative("std_rad", *std_rad)?;
                check_channels(channels)?;
                window(*from_s, *until_s)
            }
            FaultConfig::SensorBias { offset_m, offset_rad, from_s, until_s } => {
                if !(offset_m.iter().all(|v| v.is_finite()) && offset_rad.is_finite()) {
                    return Err(("offset_m", "every number must be finite".into()));
                }
                window(*from_s, *until_s)
            }
            FaultConfig::SensorQuantization { step_m, step_rad, from_s, until_s } => {
                non_negative("step_m", *step_m)?;
                non_negative("step_rad", *step_rad)?;
                window(*from_s, *until_s)
            }
            FaultConfig::SensorStuck { channels, from_s, duration_s: d } => {
                check_channels(channels)?;
                time("from_s", *from_s)?;
                if !(d.is_finite() && *d > 0.0) {
                    return Err(("duration_s", format!("must be positive, got {d}")));
                }
                Ok(())
            }
        }
    }
}

/// A crash as scheduled: the process of `role` is killed at the start of tick `at_tick` and is
/// back (cold) from tick `restart_tick`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CrashPlan {
    /// The role.
    pub role: Role,
    /// First tick it is down.
    pub at_tick: u64,
    /// First tick it is up again.
    pub restart_tick: u64,
    /// What the plant does meanwhile (controller crashes).
    pub policy: DownPolicy,
}

/// A fault event: what happened at which tick.
#[derive(Clone, Debug, PartialEq)]
pub struct FaultEvent {
    /// The tick.
    pub tick: u64,
    /// The fault's kind (`drop`, `delay`, ...).
    pub kind: &'static str,
    /// What happened, for people.
    pub message: String,
}

/// A fault resolved to ticks.
#[derive(Clone, Debug)]
struct Scheduled {
    config: FaultConfig,
    /// `[from, until)`, ticks.
    from: u64,
    until: u64,
    /// Single-tick times (drop, late), ticks, sorted.
    at: Vec<u64>,
    stream: Stream,
    role: Option<Role>,
    link: Option<usize>,
    /// Sensor channels it acts on (bits of `SensorDirective::stuck_mask` order).
    channels: u32,
    /// What it does when, for its start and end events.
    description: String,
}

/// The schedule of every fault of a run. [`FaultSchedule::directives`] is called for ticks in
/// order from 0 (jitter keeps samples in order, which needs the previous tick's decision).
#[derive(Clone, Debug)]
pub struct FaultSchedule {
    faults: Vec<Scheduled>,
    crashes: Vec<CrashPlan>,
    /// The source tick each link delivered last (order preservation).
    last_source: [Option<u64>; LINKS],
    /// Ticks each kind affected, for the summary.
    counts: std::collections::BTreeMap<&'static str, u64>,
}

fn stream_id(i: usize) -> u64 {
    0x4641_554c_5400_0000 + i as u64
}

impl FaultSchedule {
    /// The schedule of validated `faults` at `rate_hz`, seeded with `seed`.
    pub fn new(faults: &[FaultConfig], rate_hz: f64, seed: u64) -> Self {
        let tick_of = |t: f64| crate::time::tick_at(t, rate_hz);
        let mut scheduled = Vec::new();
        let mut crashes = Vec::new();
        for (i, f) in faults.iter().enumerate() {
            let (from, until, at, role, link) = match f {
                FaultConfig::Drop { link, at_s, from_s, until_s, .. } => {
                    (*from_s, *until_s, at_s.clone(), None, link_index(link))
                }
                FaultConfig::Delay { link, from_s, until_s, .. }
                | FaultConfig::Jitter { link, from_s, until_s, .. } => {
                    (*from_s, *until_s, Vec::new(), None, link_index(link))
                }
                FaultConfig::Late { link, at_s } => (0.0, None, at_s.clone(), None, link_index(link)),
                FaultConfig::Stall { role, from_s, duration_s } => {
                    (*from_s, Some(from_s + duration_s), Vec::new(), Role::from_name(role), None)
                }
                FaultConfig::Drift { role, from_s, until_s, .. } => {
                    (*from_s, *until_s, Vec::new(), Role::from_name(role), None)
                }
                FaultConfig::Crash { role, at_s, restart_after_ticks, down_policy } => {
                    let role = Role::from_name(role).unwrap_or(Role::Controller);
                    let at_tick = tick_of(*at_s).max(1);
                    crashes.push(CrashPlan {
                        role,
                        at_tick,
                        restart_tick: at_tick + (*restart_after_ticks).max(1) as u64,
                        policy: *down_policy,
                    });
                    continue;
                }
                FaultConfig::SensorNoise { from_s, until_s, .. }
                | FaultConfig::SensorBias { from_s, until_s, .. }
                | FaultConfig::SensorQuantization { from_s, until_s, .. } => {
                    (*from_s, *until_s, Vec::new(), None, None)
                }
                FaultConfig::SensorStuck { from_s, duration_s, .. } => {
                    (*from_s, Some(from_s + duration_s), Vec::new(), None, None)
                }
            };
            let mut at: Vec<u64> = at.iter().map(|t| tick_of(*t)).collect();
            at.sort_unstable();
            scheduled.push(Scheduled {
                config: f.clone(),
                from: tick_of(from),
                until: until.map_or(u64::MAX, tick_of),
                at,
                stream: Stream::new(seed, stream_id(i)),
                role,
                link,
                channels: match f {
                    FaultConfig::SensorNoise { channels, .. } | FaultConfig::SensorStuck { channels, .. } => {
                        channel_mask(channels)
                    }
                    _ => 0,
                },
                description: f.describe(rate_hz),
            });
        }
        crashes.sort_by_key(|c| c.at_tick);
        Self { faults: scheduled, crashes, last_source: [None; LINKS], counts: Default::default() }
    }

    /// The crashes, by time.
    pub fn crashes(&self) -> &[CrashPlan] {
        &self.crashes
    }

    /// How many ticks (or samples) each kind of fault affected so far.
    pub fn counts(&self) -> &std::collections::BTreeMap<&'static str, u64> {
        &self.counts
    }

    fn producer_down(&self, link: usize, tick: u64) -> Option<&CrashPlan> {
        let producer = LinkId::ALL[link].producer();
        self.crashes.iter().find(|c| c.role == producer && (c.at_tick..c.restart_tick).contains(&tick))
    }

    /// The directives of tick `k`, and the events it starts or ends.
    pub fn directives(&mut self, k: u64, events: &mut Vec<FaultEvent>) -> FaultDirectives {
        let mut d = FaultDirectives::default();
        let mut lag = [0u64; LINKS];
        let mut causes = [0u32; LINKS];
        let mut dropped = [false; LINKS];
        let count = |counts: &mut std::collections::BTreeMap<&'static str, u64>, kind| {
            *counts.entry(kind).or_insert(0) += 1;
        };
        for f in &self.faults {
            let active = (f.from..f.until).contains(&k);
            let kind = f.config.kind();
            let link_name = f.link.map_or("", |l| LinkId::ALL[l].name());
            let l = f.link.unwrap_or(0);
            let mut say = |message: String| events.push(FaultEvent { tick: k, kind, message });
            match &f.config {
                FaultConfig::Drop { probability, .. } => {
                    let scheduled = f.at.binary_search(&k).is_ok();
                    let random = active && *probability > 0.0 && f.stream.uniform(k, 0) < *probability;
                    if scheduled || random {
                        dropped[l] = true;
                        say(format!("dropped the {link_name} sample of tick {k}"));
                    }
                    continue;
                }
                FaultConfig::Late { .. } => {
                    if f.at.binary_search(&k).is_ok() {
                        lag[l] += 1;
                        causes[l] |= Cause::Late as u32;
                        say(format!(
                            "the {link_name} sample of tick {k} is late: its consumer still has tick {}",
                            k.saturating_sub(1)
                        ));
                    }
                    continue;
                }
                // Carried out below, from `self.crashes`.
                FaultConfig::Crash { .. } => continue,
                _ => {}
            }
            // Interval faults: an event where each starts and ends, their effect while active.
            if k == f.from && f.from < f.until {
                say(f.description.clone());
            }
            if k == f.until {
                say(format!("end of {}", f.description));
            }
            if !active {
                continue;
            }
            match &f.config {
                FaultConfig::Delay { ticks, .. } => {
                    lag[l] += *ticks as u64;
                    causes[l] |= Cause::Delay as u32;
                }
                FaultConfig::Jitter { max_ticks, .. } => {
                    lag[l] += f.stream.below_or_equal(k, 1, *max_ticks as u64);
                    causes[l] |= Cause::Jitter as u32;
                }
                FaultConfig::Stall { .. } => {
                    if let Some(r) = f.role {
                        d.roles[r as usize].flags |= RoleFlag::Stalled as u32;
                    }
                }
                FaultConfig::Drift { ppm, .. } => {
                    if let Some(r) = f.role {
                        d.roles[r as usize].drift_ppm += ppm;
                    }
                }
                FaultConfig::SensorNoise { std_m, std_rad, .. } => {
                    for i in 0..4 {
                        let sd = if i < 3 { *std_m } else { *std_rad };
                        if sd > 0.0 && f.channels & (1 << i) != 0 {
                            d.sensor.offset[i] += sd * f.stream.normal(k, i as u64);
                        }
                    }
                }
                FaultConfig::SensorBias { offset_m, offset_rad, .. } => {
                    for i in 0..3 {
                        d.sensor.offset[i] += offset_m[i];
                    }
                    d.sensor.offset[3] += offset_rad;
                }
                FaultConfig::SensorQuantization { step_m, step_rad, .. } => {
                    for i in 0..4 {
                        let q = if i < 3 { *step_m } else { *step_rad };
                        d.sensor.quantum[i] = d.sensor.quantum[i].max(q);
                    }
                }
                FaultConfig::SensorStuck { .. } => d.sensor.stuck_mask |= f.channels,
                FaultConfig::Drop { .. } | FaultConfig::Late { .. } | FaultConfig::Crash { .. } => {}
            }
        }
        for c in &self.crashes {
            if (c.at_tick..c.restart_tick).contains(&k) {
                d.roles[c.role as usize].flags |= RoleFlag::Down as u32;
            }
            if k == c.at_tick {
                let policy = match (c.role, c.policy) {
                    (Role::Controller, DownPolicy::Hold) => ", the plant holds the last command",
                    (Role::Controller, DownPolicy::Cut) => ", the plant cuts thrust",
                    _ => ", the controller holds the last estimate",
                };
                events.push(FaultEvent {
                    tick: k,
                    kind: "crash",
                    message: format!(
                        "{} crashes (killed), restarts in {} ticks{policy}",
                        c.role,
                        c.restart_tick - c.at_tick
                    ),
                });
            }
            if k == c.restart_tick {
                events.push(FaultEvent { tick: k, kind: "crash", message: format!("{} restarted cold", c.role) });
            }
        }
        // Counted once per tick, however many links a kind touches.
        let (mut any_down, mut any_drop, mut any_delay) = (false, false, false);
        for l in 0..LINKS {
            let ld = &mut d.links[l];
            if let Some(crash) = self.producer_down(l, k) {
                ld.mode = if l == LinkId::Command.index() && crash.policy == DownPolicy::Cut {
                    Mode::Cut as u32
                } else {
                    Mode::Hold as u32
                };
                ld.cause = Cause::Down as u32;
                any_down = true;
                continue;
            }
            if dropped[l] {
                ld.mode = Mode::Hold as u32;
                ld.cause = Cause::Drop as u32;
                any_drop = true;
                continue;
            }
            // Samples never overtake each other: a longer delay than the last tick's holds the
            // last source until the delay is caught up.
            let mut source = k.saturating_sub(lag[l]);
            if let Some(last) = self.last_source[l] {
                source = source.max(last);
            }
            // A source the producer never published (it was down then) has not arrived.
            if source < k && self.producer_down(l, source).is_some() {
                ld.mode = Mode::Hold as u32;
                ld.cause = causes[l] | Cause::Down as u32;
                continue;
            }
            ld.lag_ticks = (k - source) as u32;
            ld.cause = causes[l];
            any_delay |= ld.lag_ticks > 0;
            self.last_source[l] = Some(source);
        }
        for (kind, any) in [
            ("down", any_down),
            ("drop", any_drop),
            ("delayed", any_delay),
            ("stall", d.roles.iter().any(|r| r.flags & RoleFlag::Stalled as u32 != 0)),
            ("sensor", d.sensor != Default::default()),
        ] {
            if any {
                count(&mut self.counts, kind);
            }
        }
        d
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn link_fault(kind: &str, extra: &str) -> FaultConfig {
        toml::from_str(&format!("kind = \"{kind}\"\nlink = \"plant->estimator\"\n{extra}")).expect("parses")
    }

    fn run(faults: &[FaultConfig], ticks: u64) -> (Vec<FaultDirectives>, Vec<FaultEvent>) {
        let mut s = FaultSchedule::new(faults, 1000.0, 42);
        let mut events = Vec::new();
        let d = (0..ticks).map(|k| s.directives(k, &mut events)).collect();
        (d, events)
    }

    #[test]
    fn a_delay_lags_by_n_after_holding_while_it_catches_up() {
        let (d, events) = run(&[link_fault("delay", "ticks = 3\nfrom_s = 0.010\nuntil_s = 0.020")], 30);
        let lags: Vec<u32> = d.iter().map(|d| d.links[0].lag_ticks).collect();
        // Tick 10 onwards wants k − 3, which is older than tick 9's source: held at 9 until 12.
        assert_eq!(&lags[8..14], &[0, 0, 1, 2, 3, 3]);
        assert_eq!(&lags[19..22], &[3, 0, 0]);
        assert!(d.iter().all(|d| d.links[1] == Default::default() && d.links[2] == Default::default()));
        assert_eq!(events.iter().map(|e| e.tick).collect::<Vec<_>>(), vec![10, 20]);
    }

    #[test]
    fn jitter_is_bounded_seeded_and_keeps_order() {
        let f = link_fault("jitter", "max_ticks = 4");
        let (a, _) = run(std::slice::from_ref(&f), 2000);
        let (b, _) = run(std::slice::from_ref(&f), 2000);
        assert_eq!(a, b);
        let sources: Vec<u64> = a.iter().enumerate().map(|(k, d)| k as u64 - d.links[0].lag_ticks as u64).collect();
        assert!(sources.windows(2).all(|w| w[1] >= w[0]), "order preserved");
        assert!(a.iter().all(|d| d.links[0].lag_ticks <= 4));
        assert!(a.iter().any(|d| d.links[0].lag_ticks == 4) && a.iter().any(|d| d.links[0].lag_ticks == 0));
        let mut other = FaultSchedule::new(&[f], 1000.0, 43);
        let c: Vec<_> = (0..2000).map(|k| other.directives(k, &mut Vec::new())).collect();
        assert_ne!(a, c, "another seed, other delays");
    }

    #[test]
    fn drops_follow_their_probability_and_schedule() {
        let (d, events) = run(&[link_fault("drop", "probability = 0.1\nat_s = [0.0005, 1.5]")], 20_000);
        let held = d.iter().filter(|d| d.links[0].mode == Mode::Hold as u32).count();
        assert!((1800..2200).contains(&held), "{held}");
        assert_eq!(d[1500].links[0].mode, Mode::Hold as u32);
        assert_eq!(events.len(), held);
    }

    #[test]
    fn a_crash_holds_or_cuts_what_the_dead_role_produced() {
        let crash: FaultConfig = toml::from_str(
            "kind = \"crash\"\nrole = \"controller\"\nat_s = 0.01\nrestart_after_ticks = 5\ndown_policy = \"cut\"",
        )
        .expect("parses");
        let (d, events) = run(&[crash], 20);
        assert_eq!(d[9].links[2].mode, Mode::Deliver as u32);
        for k in 10..15 {
            assert_eq!((d[k].links[2].mode, d[k].roles[2].flags), (Mode::Cut as u32, RoleFlag::Down as u32));
        }
        assert_eq!(d[15].links[2], Default::default());
        assert_eq!(events.iter().map(|e| e.tick).collect::<Vec<_>>(), vec![10, 15]);
    }
}
