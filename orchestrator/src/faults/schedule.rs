//! The fault schedule: every declared fault resolved to ticks and seeded streams, and for each
//! tick the directives the clock carries and the events that say what happened.

use lockstep::Role;
use lockstep::samples::{Cause, FaultDirectives, LinkId, Mode, RoleFlag, SENSOR_CHANNELS};

use super::{DownPolicy, FaultConfig, channel_mask};
use crate::random::Stream;

/// Of a fault's per-sensor figures `[position, yaw, gyroscope, accelerometer]`, channel `i`'s.
fn channel_unit(i: usize, per_sensor: [f64; 4]) -> f64 {
    match i {
        0..=2 => per_sensor[0],
        3 => per_sensor[1],
        4..=6 => per_sensor[2],
        _ => per_sensor[3],
    }
}

/// How many faultable links there are.
const LINKS: usize = LinkId::ALL.len();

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
    link: Option<LinkId>,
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
            let (from, until, at, link) = match f {
                FaultConfig::Drop { link, at_s, from_s, until_s, .. } => (*from_s, *until_s, at_s.clone(), Some(*link)),
                FaultConfig::Delay { link, from_s, until_s, .. }
                | FaultConfig::Jitter { link, from_s, until_s, .. } => (*from_s, *until_s, Vec::new(), Some(*link)),
                FaultConfig::Late { link, at_s } => (0.0, None, at_s.clone(), Some(*link)),
                FaultConfig::Stall { from_s, duration_s, .. } => (*from_s, Some(from_s + duration_s), Vec::new(), None),
                FaultConfig::Drift { from_s, until_s, .. } => (*from_s, *until_s, Vec::new(), None),
                FaultConfig::Crash { role, at_s, restart_after_ticks, down_policy } => {
                    let role = *role;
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
                | FaultConfig::SensorQuantization { from_s, until_s, .. } => (*from_s, *until_s, Vec::new(), None),
                FaultConfig::SensorStuck { from_s, duration_s, .. } => {
                    (*from_s, Some(from_s + duration_s), Vec::new(), None)
                }
                FaultConfig::RotorFailure { from_s, .. } => (*from_s, None, Vec::new(), None),
            };
            let mut at: Vec<u64> = at.iter().map(|t| tick_of(*t)).collect();
            at.sort_unstable();
            scheduled.push(Scheduled {
                config: f.clone(),
                from: tick_of(from),
                until: until.map_or(u64::MAX, tick_of),
                at,
                stream: Stream::new(seed, stream_id(i)),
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
        let mut fx = TickEffects::default();
        for f in &self.faults {
            f.apply(k, &mut fx, events);
        }
        self.apply_crashes(k, &mut fx.d, events);
        let touched = self.resolve_links(k, &mut fx);
        let d = fx.d;
        // Counted once per tick, however many links a kind touches.
        for (kind, any) in [
            ("down", touched.down),
            ("drop", touched.drop),
            ("delayed", touched.delay),
            ("stall", d.roles.iter().any(|r| r.flags & RoleFlag::Stalled as u32 != 0)),
            ("sensor", d.sensor != Default::default()),
        ] {
            if any {
                *self.counts.entry(kind).or_insert(0) += 1;
            }
        }
        d
    }

    /// Marks the crashed roles down, with an event where each crash starts and ends.
    fn apply_crashes(&self, k: u64, d: &mut FaultDirectives, events: &mut Vec<FaultEvent>) {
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
                let down = c.restart_tick - c.at_tick;
                let message = format!("{} crashes (killed), restarts in {down} ticks{policy}", c.role);
                events.push(FaultEvent { tick: k, kind: "crash", message });
            }
            if k == c.restart_tick {
                events.push(FaultEvent { tick: k, kind: "crash", message: format!("{} restarted cold", c.role) });
            }
        }
    }

    /// Each link's directive from the tick's lags, drops and crashes. Samples never overtake
    /// each other, and a sample its producer never published (it was down) never arrives.
    fn resolve_links(&mut self, k: u64, fx: &mut TickEffects) -> Touched {
        let mut touched = Touched::default();
        for l in 0..LINKS {
            let ld = &mut fx.d.links[l];
            if let Some(crash) = self.producer_down(l, k) {
                ld.mode = if l == LinkId::Command.index() && crash.policy == DownPolicy::Cut {
                    Mode::Cut as u32
                } else {
                    Mode::Hold as u32
                };
                ld.cause = Cause::Down as u32;
                touched.down = true;
                continue;
            }
            if fx.dropped[l] {
                ld.mode = Mode::Hold as u32;
                ld.cause = Cause::Drop as u32;
                touched.drop = true;
                continue;
            }
            // A longer delay than the last tick's holds the last source until it is caught up.
            let mut source = k.saturating_sub(fx.lag[l]);
            if let Some(last) = self.last_source[l] {
                source = source.max(last);
            }
            if source < k && self.producer_down(l, source).is_some() {
                ld.mode = Mode::Hold as u32;
                ld.cause = fx.causes[l] | Cause::Down as u32;
                continue;
            }
            ld.lag_ticks = (k - source) as u32;
            ld.cause = fx.causes[l];
            touched.delay |= ld.lag_ticks > 0;
            self.last_source[l] = Some(source);
        }
        touched
    }
}

/// What the faults of one tick add up to before the links are resolved.
#[derive(Default)]
struct TickEffects {
    d: FaultDirectives,
    /// Ticks of lag per link (delays, jitter, late samples add up).
    lag: [u64; LINKS],
    causes: [u32; LINKS],
    dropped: [bool; LINKS],
}

/// Which kinds of link fault touched a tick.
#[derive(Default)]
struct Touched {
    down: bool,
    drop: bool,
    delay: bool,
}

impl Scheduled {
    /// Adds this fault's effect at tick `k`, with an event where it starts or ends.
    fn apply(&self, k: u64, fx: &mut TickEffects, events: &mut Vec<FaultEvent>) {
        let kind = self.config.kind();
        let link_name = self.link.map_or("", LinkId::name);
        // Only link faults touch `lag`, `causes` and `dropped`, and they all have a link.
        let l = self.link.map_or(0, LinkId::index);
        let mut say = |message: String| events.push(FaultEvent { tick: k, kind, message });
        match &self.config {
            FaultConfig::Drop { probability, .. } => {
                let scheduled = self.at.binary_search(&k).is_ok();
                let active = (self.from..self.until).contains(&k);
                if scheduled || (active && *probability > 0.0 && self.stream.uniform(k, 0) < *probability) {
                    fx.dropped[l] = true;
                    say(format!("dropped the {link_name} sample of tick {k}"));
                }
                return;
            }
            FaultConfig::Late { .. } => {
                if self.at.binary_search(&k).is_ok() {
                    fx.lag[l] += 1;
                    fx.causes[l] |= Cause::Late as u32;
                    let previous = k.saturating_sub(1);
                    say(format!("the {link_name} sample of tick {k} is late: its consumer still has tick {previous}"));
                }
                return;
            }
            // Carried out from the schedule's crash plans.
            FaultConfig::Crash { .. } => return,
            _ => {}
        }
        // Interval faults: an event where each starts and ends, their effect while active.
        if k == self.from && self.from < self.until {
            say(self.description.clone());
        }
        if k == self.until {
            say(format!("end of {}", self.description));
        }
        if (self.from..self.until).contains(&k) {
            self.apply_interval(k, l, fx);
        }
    }

    /// An interval fault's effect at tick `k`, while it is active.
    fn apply_interval(&self, k: u64, l: usize, fx: &mut TickEffects) {
        let d = &mut fx.d;
        match &self.config {
            FaultConfig::Delay { ticks, .. } => {
                fx.lag[l] += *ticks as u64;
                fx.causes[l] |= Cause::Delay as u32;
            }
            FaultConfig::Jitter { max_ticks, .. } => {
                fx.lag[l] += self.stream.below_or_equal(k, 1, *max_ticks as u64);
                fx.causes[l] |= Cause::Jitter as u32;
            }
            FaultConfig::Stall { role, .. } => d.roles[*role as usize].flags |= RoleFlag::Stalled as u32,
            FaultConfig::Drift { role, ppm, .. } => d.roles[*role as usize].drift_ppm += ppm,
            FaultConfig::SensorNoise { std_m, std_rad, std_rad_s, std_mps2, .. } => {
                for i in 0..SENSOR_CHANNELS {
                    let sd = channel_unit(i, [*std_m, *std_rad, *std_rad_s, *std_mps2]);
                    if sd > 0.0 && self.channels & (1 << i) != 0 {
                        d.sensor.offset[i] += sd * self.stream.normal(k, i as u64);
                    }
                }
            }
            FaultConfig::SensorBias { offset_m, offset_rad, offset_rad_s, offset_mps2, .. } => {
                for i in 0..3 {
                    d.sensor.offset[i] += offset_m[i];
                }
                d.sensor.offset[3] += offset_rad;
                for i in 0..3 {
                    // Untouched channels keep their exact bits: only a nonzero offset is added.
                    if offset_rad_s[i] != 0.0 {
                        d.sensor.offset[4 + i] += offset_rad_s[i];
                    }
                    if offset_mps2[i] != 0.0 {
                        d.sensor.offset[7 + i] += offset_mps2[i];
                    }
                }
            }
            FaultConfig::SensorQuantization { step_m, step_rad, step_rad_s, step_mps2, .. } => {
                for i in 0..SENSOR_CHANNELS {
                    let q = channel_unit(i, [*step_m, *step_rad, *step_rad_s, *step_mps2]);
                    d.sensor.quantum[i] = d.sensor.quantum[i].max(q);
                }
            }
            FaultConfig::SensorStuck { .. } => d.sensor.stuck_mask |= self.channels,
            // Carried out by the plant, from this directive.
            FaultConfig::RotorFailure { rotor, thrust_scale, .. } => d.vehicle.fail(*rotor, *thrust_scale),
            FaultConfig::Drop { .. } | FaultConfig::Late { .. } | FaultConfig::Crash { .. } => {}
        }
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
