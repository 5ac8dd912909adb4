//! The clock as the supervisor publishes it: the world's tick samples, up to a window ahead of
//! the last complete tick, stopped at each crash barrier, paced in real-time mode.

use std::time::{Duration, Instant};

use lockstep::samples::{CLOCK_BATCH_TICKS, ClockSample, TickSample};
use lockstep::{Output, Role, RuntimeError};

use crate::faults::CrashPlan;
use crate::flight::Flight;
use crate::world::World;

/// What the supervisor does to a process at a barrier.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Action {
    /// Start it again, cold.
    Restart,
    /// Kill it (a scheduled crash).
    Kill,
}

/// A tick the clock stops at until the supervisor has acted on a process: every earlier tick
/// complete, none later published, so simulated time does not advance while a process restarts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Barrier {
    /// The tick.
    pub tick: u64,
    /// Whose process.
    pub role: Role,
    /// What happens to it.
    pub action: Action,
}

/// The run's barriers in the order they are carried out.
#[derive(Clone, Debug, Default)]
pub struct Barriers {
    list: Vec<Barrier>,
    next: usize,
}

impl Barriers {
    /// A kill at each crash's first tick and a restart at its restart tick, within `total` ticks.
    /// At one tick a restart comes first: a role restarted at `k` may be killed again at `k`.
    pub fn new(crashes: &[CrashPlan], total: u64) -> Self {
        let mut list: Vec<Barrier> = crashes
            .iter()
            .flat_map(|c| {
                [
                    Barrier { tick: c.at_tick, role: c.role, action: Action::Kill },
                    Barrier { tick: c.restart_tick, role: c.role, action: Action::Restart },
                ]
            })
            .filter(|b| b.tick < total)
            .collect();
        list.sort_by_key(|b| (b.tick, b.action != Action::Restart));
        Self { list, next: 0 }
    }

    /// The barrier due at tick `next`, if any (each one is handed out once).
    pub fn due(&mut self, next: u64) -> Option<Barrier> {
        let b = *self.list.get(self.next).filter(|b| b.tick == next)?;
        self.next += 1;
        Some(b)
    }

    /// How far the clock may be published (exclusive) with `next` the first incomplete tick.
    pub fn limit(&self, next: u64, window_ticks: u64) -> u64 {
        let upto = next + window_ticks;
        self.list.get(self.next).map_or(upto, |b| upto.min(b.tick))
    }
}

/// The published clock: the world, the ticks in the window (each with its wall-clock
/// publication time, for the hop timing), and real-time pacing.
pub(super) struct ClockOut {
    pub world: World,
    pub clock: Output<ClockSample>,
    pub published: u64,
    in_flight: Vec<(TickSample, u64)>,
    /// The batch being filled (boxed: it is ~9 KB).
    batch: Box<ClockSample>,
    /// How many ticks a batch takes before it goes out: [`CLOCK_BATCH_TICKS`], or the window if
    /// that is smaller (a fuller batch would never come); 1 on a paced run.
    batch_ticks: u64,
    total: u64,
    /// When tick 0 was due (moved on by every pause at a barrier).
    pub started: Instant,
    /// `started` as first set, and `CLOCK_REALTIME` then (ns): a paced tick's due time in the
    /// wall clock the components read, with no clock read of its own.
    anchor: (Instant, u64),
    paced_period_ns: Option<f64>,
}

impl ClockOut {
    pub fn new(
        world: World,
        clock: Output<ClockSample>,
        window_ticks: usize,
        total: u64,
        paced_period_ns: Option<f64>,
    ) -> Self {
        let started = Instant::now();
        Self {
            world,
            clock,
            published: 0,
            in_flight: vec![(TickSample::default(), 0u64); window_ticks + 1],
            batch: Box::default(),
            // Paced, one tick per sample: each tick goes out when due and says when the next is.
            batch_ticks: if paced_period_ns.is_some() { 1 } else { CLOCK_BATCH_TICKS.min(window_ticks.max(1)) as u64 },
            total,
            started,
            anchor: (started, lockstep::samples::wall_ns()),
            paced_period_ns,
        }
    }

    /// The clock starts now: tick 0 is due now (the components are up).
    pub fn start(&mut self) {
        self.started = Instant::now();
        self.anchor = (self.started, lockstep::samples::wall_ns());
    }

    /// When tick `k` is due (wall time since the start), in real-time mode.
    pub fn due(&self, k: u64) -> Option<Duration> {
        self.paced_period_ns.map(|p| Duration::from_nanos((k as f64 * p) as u64))
    }

    /// Tick `k` as published (it must be in the window).
    pub fn get(&self, k: u64) -> &(TickSample, u64) {
        &self.in_flight[k as usize % self.in_flight.len()]
    }

    /// Publishes ticks up to (not including) `upto`, in batches, as far as pacing allows; fault
    /// events go to the flight as their tick is published. Returns whether any was.
    ///
    /// Only full batches go out while `upto` is the window's edge (`window_edge`): the
    /// components have the runway to wait for one. A batch is cut short where the clock must
    /// stop (a barrier, the end of the run); a paced run sends each tick alone, when it is due.
    pub fn publish_upto(&mut self, upto: u64, window_edge: u64, flight: &mut Flight<'_>) -> Result<bool, RuntimeError> {
        let upto = upto.min(self.total);
        let short_allowed = upto < window_edge || upto == self.total;
        let before = self.published;
        while self.published < upto {
            let n = (upto - self.published).min(self.batch_ticks);
            if n < self.batch_ticks && !short_allowed {
                break;
            }
            if !self.publish_batch(n, flight)? {
                break;
            }
        }
        // One wake-up for the batches: a consumer woken finds every tick of them.
        let any = self.published > before;
        if any {
            self.clock.wake()?;
        }
        Ok(any)
    }

    /// Publishes the next at most `n` ticks in one sample, stopping at the first not yet due;
    /// false if none was.
    fn publish_batch(&mut self, n: u64, flight: &mut Flight<'_>) -> Result<bool, RuntimeError> {
        let first = self.published;
        let now_wall_ns = lockstep::samples::wall_ns();
        let mut count = 0;
        while count < n {
            let k = first + count;
            if self.due(k).is_some_and(|d| self.started.elapsed() < d) {
                break;
            }
            let tick = self.world.tick(k);
            for event in self.world.take_events() {
                flight.event(event);
            }
            let slots = self.in_flight.len();
            self.in_flight[k as usize % slots] = (tick, now_wall_ns);
            self.batch.ticks[count as usize] = tick;
            count += 1;
        }
        if count == 0 {
            return Ok(false);
        }
        self.batch.tick = first;
        self.batch.count = count as u32;
        self.published = first + count;
        // Paced: the components sleep until just before the next tick is due.
        let (anchor, anchor_wall_ns) = self.anchor;
        let next_due_wall_ns = self.due(self.published).map_or(0, |next| {
            anchor_wall_ns + (self.started + next).saturating_duration_since(anchor).as_nanos() as u64
        });
        self.clock.publish_quietly(&self.batch, next_due_wall_ns)?;
        Ok(true)
    }

    /// The end-of-run marker: every component leaves its loop and exits 0.
    pub fn stop(&self) -> Result<(), RuntimeError> {
        self.clock.publish(&ClockSample::single(self.world.stop(self.total)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Observer;
    use crate::faults::DownPolicy;

    struct Quiet;
    impl Observer for Quiet {
        fn tick(&mut self, _: &trace::TickRecord) {}
    }

    #[test]
    fn the_clock_goes_out_in_full_batches_at_the_window_edge_and_short_ones_where_it_must_stop() {
        let scenario = crate::scenario::load("paper-calm", &["duration_s=0.05".into()]).expect("scenario").scenario;
        let bus = crate::bus::Bus::create(&crate::bus::unique_prefix(), Default::default()).expect("bus");
        let mut taken = bus.tick.input().expect("input");
        let mut out = ClockOut::new(World::new(&scenario), bus.tick.output().expect("output"), 64, 50, None);
        let (mut tally, mut quiet) = (crate::tally::Tally::for_scenario(&scenario), Quiet);
        let mut flight = Flight::new(&scenario, &mut tally, &mut quiet);
        let mut batches = || {
            let mut got = Vec::new();
            while let Some(b) = taken.try_receive().expect("receive") {
                assert!(b.batch().iter().enumerate().all(|(i, t)| t.tick == b.tick + i as u64), "consecutive");
                got.push((b.tick, b.count));
            }
            got
        };
        // Up to the window's edge: only full batches (20 ticks: one of 16, four wait).
        assert!(out.publish_upto(20, 20, &mut flight).expect("publish"));
        assert_eq!(batches(), [(0, 16)]);
        assert!(!out.publish_upto(30, 30, &mut flight).expect("publish"), "14 ticks: not a batch yet");
        // A barrier at 30 (below the window's edge): the short batch goes out.
        assert!(out.publish_upto(30, 80, &mut flight).expect("publish"));
        assert_eq!(batches(), [(16, 14)]);
        // The end of the run (50 ticks) cuts the last batch short too.
        assert!(out.publish_upto(94, 94, &mut flight).expect("publish"));
        assert_eq!(batches(), [(30, 16), (46, 4)]);
        assert_eq!(out.get(47).0.tick, 47, "each tick kept for the record");
        out.stop().expect("stop");
        let stop = taken.try_receive().expect("receive").expect("the stop marker");
        assert!(stop.count == 1 && stop.ticks[0].is_stop());
        drop((taken, out, flight));
        bus.close();
    }

    fn crash(role: Role, at_tick: u64, restart_tick: u64) -> CrashPlan {
        CrashPlan { role, at_tick, restart_tick, policy: DownPolicy::Hold }
    }

    #[test]
    fn barriers_come_in_tick_order_restart_first_and_bound_the_window() {
        let crashes =
            [crash(Role::Controller, 100, 150), crash(Role::Estimator, 150, 400), crash(Role::Estimator, 900, 1200)];
        let mut b = Barriers::new(&crashes, 1000);
        assert_eq!(b.limit(0, 32), 32);
        assert_eq!(b.limit(90, 32), 100, "the clock stops at the kill");
        assert_eq!(b.due(99), None);
        assert_eq!(b.due(100), Some(Barrier { tick: 100, role: Role::Controller, action: Action::Kill }));
        assert_eq!(b.due(100), None, "handed out once");
        assert_eq!(b.limit(100, 32), 132);
        assert_eq!(b.due(150).map(|b| (b.role, b.action)), Some((Role::Controller, Action::Restart)));
        assert_eq!(b.due(150).map(|b| (b.role, b.action)), Some((Role::Estimator, Action::Kill)));
        assert_eq!(b.due(400).map(|b| b.action), Some(Action::Restart));
        assert_eq!(b.due(900).map(|b| b.action), Some(Action::Kill));
        assert_eq!(b.limit(990, 32), 1022, "a restart after the end is no barrier");
        assert_eq!(b.due(1200), None);
    }
}
