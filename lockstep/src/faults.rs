//! Faults as the runtime applies them: between the wire and the component, so that a swapped-in
//! component gets the same faults as a built-in one without knowing about them.
//!
//! The orchestrator decides every fault from the scenario's seed and puts the decision for tick
//! `k` into tick `k`'s [`FaultDirectives`](crate::samples::FaultDirectives). The consumer side of
//! each link ([`Link`], inside [`crate::Input::receive`]) turns the directive into the sample the
//! component sees: this tick's, an earlier one (delay, jitter, late delivery), the last one again
//! (drop, producer down), or a zero command (thrust cut). Sensor faults are applied there too, on
//! the measurement link. A stalled role repeats its last output ([`Repeat`]); clock drift is the
//! role's view of the period ([`crate::view`]). The in-process loop runs the very same code.

use crate::Role;
use crate::samples::{
    Cause, LinkDirective, LinkSample, MeasurementSample, Mode, RoleFlag, SENSOR_CHANNELS, Sample, SensorDirective,
    TickSample, status,
};

// The measurement's link: sensor faults are applied here, where every other fault is.
impl LinkSample for MeasurementSample {
    fn status_mut(&mut self) -> &mut u32 {
        &mut self.status
    }
    fn set_tick(&mut self, k: u64) {
        self.tick = k;
    }
    fn corrupt(&mut self, sensor: &SensorDirective, memory: &mut [f64; SENSOR_CHANNELS]) {
        corrupt_measurement(self, sensor, memory)
    }
}

/// Samples a link keeps, by tick: at least the clock window (≤ 1024) plus the largest lag.
pub const HISTORY_TICKS: usize = 2048;
/// The largest delay a link can be given (delay plus jitter), ticks.
pub const MAX_LAG_TICKS: u32 = 512;

/// Whether `role` is stalled at this tick.
pub fn stalled(tick: &TickSample, role: Role) -> bool {
    tick.faults.role(role).has(RoleFlag::Stalled)
}

/// Whether `role` is down at this tick.
pub fn down(tick: &TickSample, role: Role) -> bool {
    tick.faults.role(role).has(RoleFlag::Down)
}

/// The consumer's end of one link: the samples received so far (by tick) and the last one used.
#[derive(Clone, Debug)]
pub struct Link<T> {
    ticks: Vec<u64>,
    samples: Vec<T>,
    /// The last sample handed to the consumer (after sensor faults).
    last: Option<T>,
    /// The last value of each sensor channel handed out (what a stuck channel repeats).
    memory: [f64; crate::samples::SENSOR_CHANNELS],
    /// The first tick this end was asked for: samples before it were never received (the
    /// consumer started, or restarted, then).
    first_tick: Option<u64>,
}

impl<T: LinkSample> Default for Link<T> {
    fn default() -> Self {
        Self::new()
    }
}

/// What a [`Link`] needs before it can resolve a tick.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Missing {
    /// The producer's sample of this tick has not arrived yet.
    Wait(u64),
    /// The sample of this tick can never arrive: a newer one took its slot.
    Lost {
        /// The tick needed.
        needed: u64,
        /// The tick found in its slot.
        found: u64,
    },
}

impl<T: LinkSample> Link<T> {
    /// An end that has received nothing.
    pub fn new() -> Self {
        Self {
            ticks: vec![u64::MAX; HISTORY_TICKS],
            samples: vec![T::default(); HISTORY_TICKS],
            last: None,
            memory: [0.0; crate::samples::SENSOR_CHANNELS],
            first_tick: None,
        }
    }

    /// Stores a sample as its producer published it.
    pub fn push(&mut self, sample: T) {
        let i = sample.tick() as usize % HISTORY_TICKS;
        self.ticks[i] = sample.tick();
        self.samples[i] = sample;
    }

    /// Whether a resolve of tick `k` with `d` may need samples that have not been drained yet
    /// (a lagged or held link must drain everything that arrived, or the buffer would fill).
    pub fn drains(d: &LinkDirective) -> bool {
        d.mode() != Some(Mode::Deliver) || d.lag_ticks > 0
    }

    /// The sample the consumer uses at tick `k` under directive `d`, with sensor faults applied
    /// (they are all zero except on the measurement link).
    pub fn resolve(&mut self, k: u64, d: &LinkDirective, sensor: &SensorDirective) -> Result<T, Missing> {
        let first = *self.first_tick.get_or_insert(k);
        let held = |last: Option<T>, extra: u32| {
            let mut s = last.unwrap_or_else(|| {
                let mut s = T::default();
                s.set_tick(k);
                s
            });
            *s.status_mut() |= status::STALE_INPUT | extra;
            s
        };
        let down = if d.has(Cause::Down) { status::DOWN } else { 0 };
        match d.mode() {
            Some(Mode::Cut) => {
                let mut s = T::default();
                s.set_tick(k);
                *s.status_mut() = status::STALE_INPUT | status::DOWN;
                Ok(s)
            }
            Some(Mode::Deliver) if k.saturating_sub(d.lag_ticks as u64) >= first => {
                let src = k - d.lag_ticks as u64;
                let i = src as usize % HISTORY_TICKS;
                match self.ticks[i] {
                    t if t == src => {}
                    u64::MAX => return Err(Missing::Wait(src)),
                    t if t < src => return Err(Missing::Wait(src)),
                    t => return Err(Missing::Lost { needed: src, found: t }),
                }
                let mut s = self.samples[i];
                if src != k {
                    *s.status_mut() |= status::DELAYED_INPUT;
                }
                s.corrupt(sensor, &mut self.memory);
                self.last = Some(s);
                Ok(s)
            }
            // Held, or lagged to before this end started: nothing new to use. (A mode this layout
            // does not define cannot arrive: the layout version is checked at connection.)
            _ => Ok(held(self.last, down)),
        }
    }
}

/// A role's output under stalls: while stalled, its previous output again, restamped. The role
/// still computes (its state advances); only what it publishes is frozen. [`crate::Output`]
/// applies this to every output of a component, so a swapped-in one is stalled the same way.
#[derive(Clone, Debug)]
pub struct Repeat<T> {
    last: Option<T>,
}

impl<T: Sample> Default for Repeat<T> {
    fn default() -> Self {
        Self::new()
    }
}

impl<T: Sample> Repeat<T> {
    /// Nothing produced yet.
    pub fn new() -> Self {
        Self { last: None }
    }

    /// What is published at tick `k` when the role computed `fresh`.
    pub fn apply(&mut self, k: u64, stalled: bool, fresh: T) -> T {
        if stalled
            && let Some(mut s) = self.last
            && s.restamp_stalled(k)
        {
            return s;
        }
        self.last = Some(fresh);
        fresh
    }
}

/// Sensor faults on `(x, y, z, ψ, p, q, r, a_x, a_y, a_z)`; `memory` holds each channel's last
/// value (what a stuck channel repeats) and is updated.
pub(crate) fn corrupt_measurement(
    m: &mut MeasurementSample,
    sensor: &SensorDirective,
    memory: &mut [f64; SENSOR_CHANNELS],
) {
    let [x, y, z] = m.pos_world_m;
    let [p, q, r] = m.gyro_body_rad_s;
    let [ax, ay, az] = m.accel_body_mps2;
    let channels = [x, y, z, m.yaw_rad, p, q, r, ax, ay, az];
    let mut out = [0.0; SENSOR_CHANNELS];
    for i in 0..SENSOR_CHANNELS {
        out[i] = if sensor.stuck_mask & (1 << i) != 0 {
            memory[i]
        } else {
            // Untouched channels keep their exact bits (no `+ 0.0`, which would turn −0 into +0).
            let mut v = channels[i];
            if sensor.offset[i] != 0.0 {
                v += sensor.offset[i];
            }
            let q = sensor.quantum[i];
            if q > 0.0 {
                v = (v / q).round() * q;
            }
            v
        };
    }
    *memory = out;
    m.pos_world_m = [out[0], out[1], out[2]];
    m.yaw_rad = out[3];
    m.gyro_body_rad_s = [out[4], out[5], out[6]];
    m.accel_body_mps2 = [out[7], out[8], out[9]];
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::samples::{CommandSample, MeasurementSample};

    fn m(k: u64) -> MeasurementSample {
        MeasurementSample { tick: k, pos_world_m: [k as f64, 0.0, 0.0], ..Default::default() }
    }

    #[test]
    fn a_link_delivers_delays_holds_and_cuts() {
        let mut link = Link::<MeasurementSample>::new();
        let none = SensorDirective::default();
        let nominal = LinkDirective::default();
        assert_eq!(link.resolve(0, &nominal, &none), Err(Missing::Wait(0)));
        for k in 0..10 {
            link.push(m(k));
        }
        assert_eq!(link.resolve(9, &nominal, &none).map(|s| s.tick), Ok(9));
        let delay = LinkDirective { lag_ticks: 3, ..Default::default() };
        let s = link.resolve(9, &delay, &none).expect("in history");
        assert_eq!((s.tick, s.status), (6, status::DELAYED_INPUT));
        let hold = LinkDirective { mode: Mode::Hold as u32, cause: Cause::Drop as u32, ..Default::default() };
        let s = link.resolve(10, &hold, &none).expect("held");
        assert_eq!((s.tick, s.status), (6, status::DELAYED_INPUT | status::STALE_INPUT));
        assert_eq!(link.resolve(12, &nominal, &none), Err(Missing::Wait(12)));
        link.push(m(12 + HISTORY_TICKS as u64));
        assert!(matches!(link.resolve(12, &nominal, &none), Err(Missing::Lost { needed: 12, .. })));
        let mut commands = Link::<CommandSample>::new();
        commands.push(CommandSample { tick: 4, thrust_n: 9.0, ..Default::default() });
        let cut = LinkDirective { mode: Mode::Cut as u32, cause: Cause::Down as u32, ..Default::default() };
        let c = commands.resolve(5, &cut, &none).expect("cut");
        assert_eq!((c.tick, c.thrust_n, c.status), (5, 0.0, status::STALE_INPUT | status::DOWN));
    }

    #[test]
    fn a_lag_before_the_first_tick_holds_instead_of_waiting_forever() {
        let mut link = Link::<MeasurementSample>::new();
        let delay = LinkDirective { lag_ticks: 5, cause: Cause::Delay as u32, ..Default::default() };
        let s = link.resolve(100, &delay, &SensorDirective::default()).expect("restarted consumer");
        assert_eq!((s.tick, s.status), (100, status::STALE_INPUT));
    }

    #[test]
    fn sensor_faults_offset_quantize_and_stick() {
        let mut link = Link::<MeasurementSample>::new();
        let nominal = LinkDirective::default();
        for k in 0..3 {
            let gyro = [0.5 + k as f64, -0.0, 0.0];
            link.push(MeasurementSample {
                tick: k,
                pos_world_m: [1.26 + k as f64, -0.0, 2.0],
                yaw_rad: 0.1,
                gyro_body_rad_s: gyro,
                ..m(k)
            });
        }
        let (mut offset, mut quantum) = ([0.0; 10], [0.0; 10]);
        (offset[0], quantum[0], offset[4], offset[9]) = (0.01, 0.1, 0.25, -0.5);
        let sensor = SensorDirective { offset, quantum, ..Default::default() };
        let s = link.resolve(0, &nominal, &sensor).expect("ok");
        assert!((s.pos_world_m[0] - 1.3).abs() < 1e-12, "{}", s.pos_world_m[0]);
        assert!(s.pos_world_m[1].is_sign_negative(), "untouched channels keep their bits");
        // The IMU's channels: gyroscope p and accelerometer z offset, gyroscope q untouched.
        assert_eq!((s.gyro_body_rad_s[0], s.accel_body_mps2[2]), (0.75, -0.5));
        assert!(s.gyro_body_rad_s[1].is_sign_negative());
        let stuck = SensorDirective { stuck_mask: 0b1_0001, ..Default::default() };
        let s = link.resolve(1, &nominal, &stuck).expect("ok");
        assert!((s.pos_world_m[0] - 1.3).abs() < 1e-12 && s.yaw_rad == 0.1);
        assert_eq!(s.gyro_body_rad_s[0], 0.75, "gyroscope p stuck at its last value");
        let s = link.resolve(2, &nominal, &SensorDirective::default()).expect("ok");
        assert_eq!(s.pos_world_m[0], 3.26);
    }

    #[test]
    fn a_stalled_role_repeats_its_last_output() {
        let mut repeat = Repeat::<CommandSample>::new();
        let mut tick = TickSample { tick: 1, ..Default::default() };
        let a = repeat.apply(
            1,
            stalled(&tick, Role::Controller),
            CommandSample { tick: 1, thrust_n: 2.0, ..Default::default() },
        );
        tick.tick = 2;
        tick.faults.roles[Role::Controller as usize].flags = RoleFlag::Stalled as u32;
        let b = repeat.apply(
            2,
            stalled(&tick, Role::Controller),
            CommandSample { tick: 2, thrust_n: 5.0, ..Default::default() },
        );
        assert_eq!((a.thrust_n, b.thrust_n, b.tick, b.status), (2.0, 2.0, 2, status::STALLED));
    }
}
