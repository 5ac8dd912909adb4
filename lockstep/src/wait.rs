//! How a component waits for its inputs, and how it notices that its run is gone.

use std::time::Duration;

use crate::RuntimeError;

/// How a consumer waits for its next sample.
///
/// On a machine with fewer cores than busy processes, a pure busy-wait would starve the process
/// that holds the token, so every spinning wait yields the core (`sched_yield`) between polls.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WaitStrategy {
    /// Sleep on the topic's iceoryx2 event until the producer notifies. Lowest CPU, highest latency.
    Block,
    /// Poll the subscriber, yielding the core between polls; producers skip the notify syscall.
    Spin,
    /// Poll and yield for up to `spin` (wall time), then sleep on the event.
    Hybrid {
        /// How long to spin before blocking.
        spin: Duration,
    },
}

impl Default for WaitStrategy {
    fn default() -> Self {
        WaitStrategy::Hybrid { spin: Duration::from_micros(50) }
    }
}

impl WaitStrategy {
    /// Parses `block`, `spin`, `hybrid` or `hybrid:<µs>`.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "block" => Some(WaitStrategy::Block),
            "spin" => Some(WaitStrategy::Spin),
            "hybrid" => Some(WaitStrategy::default()),
            _ => s
                .strip_prefix("hybrid:")
                .and_then(|us| us.parse::<u64>().ok())
                .map(|us| WaitStrategy::Hybrid { spin: Duration::from_micros(us) }),
        }
    }

    /// The inverse of [`WaitStrategy::parse`].
    pub fn name(&self) -> String {
        match self {
            WaitStrategy::Block => "block".into(),
            WaitStrategy::Spin => "spin".into(),
            WaitStrategy::Hybrid { spin } => format!("hybrid:{}", spin.as_micros()),
        }
    }

    /// From `QUADBENCH_WAIT`, the default (hybrid) when unset.
    pub fn from_env() -> Result<Self, RuntimeError> {
        match std::env::var(crate::ENV_WAIT) {
            Err(_) => Ok(Self::default()),
            Ok(v) => Self::parse(&v).ok_or(RuntimeError::Env {
                var: crate::ENV_WAIT,
                reason: format!("`{v}` is not block, spin, hybrid or hybrid:<µs>"),
            }),
        }
    }

    /// Whether producers must notify (someone may be asleep on the event).
    pub(crate) fn notifies(&self) -> bool {
        !matches!(self, WaitStrategy::Spin)
    }
}

/// How long before a paced run's next tick is due a hybrid wait stops sleeping and starts to
/// spin. A sleep on this VM wakes ~20-150 µs late (cyclictest's p50-p99 under load); a wait woken
/// after the tick is due only finds its sample waiting, in parallel with the others.
pub const PACED_WAKE_LEAD: Duration = Duration::from_micros(100);

/// For a sample due at `due_wall_ns` (`CLOCK_REALTIME` ns; 0: not known): sleeps, with the
/// high-resolution timer, until [`PACED_WAKE_LEAD`] before it, and returns how much longer the
/// spin that follows may last than the strategy's budget (so that the budget starts at the due
/// time). Nothing when the sample is not known to be due later.
pub(crate) fn wake_ahead(due_wall_ns: u64) -> Duration {
    let (sleep, extra) = wake_plan(due_wall_ns, crate::samples::wall_ns());
    if !sleep.is_zero() {
        std::thread::sleep(sleep);
    }
    extra
}

/// [`wake_ahead`]'s decision at `now_wall_ns`: how long to sleep, and how much longer to spin.
fn wake_plan(due_wall_ns: u64, now_wall_ns: u64) -> (Duration, Duration) {
    if due_wall_ns == 0 {
        return (Duration::ZERO, Duration::ZERO);
    }
    let until = Duration::from_nanos(due_wall_ns.saturating_sub(now_wall_ns));
    (until.saturating_sub(PACED_WAKE_LEAD), until.min(PACED_WAKE_LEAD))
}

/// Polls between liveness checks when spinning.
pub(crate) const SPIN_POLLS_PER_CHECK: u32 = 1 << 14;

#[derive(Clone, Copy, Debug)]
pub(crate) struct Liveness {
    /// The orchestrator's pid; `None` in the orchestrator itself.
    pub parent_pid: Option<u32>,
    pub poll: Duration,
    pub wait: WaitStrategy,
}

impl Liveness {
    pub(crate) fn check(&self) -> Result<(), RuntimeError> {
        match self.parent_pid {
            Some(pid) if std::os::unix::process::parent_id() != pid => Err(RuntimeError::OrchestratorGone(pid)),
            _ => Ok(()),
        }
    }
}

/// A spin phase longer than this many budgets, and than [`OVERRUN_MIN`], means the core went to
/// another program for a scheduler time slice while this one yielded (the processes of the ring
/// hand it back within microseconds): spinning then costs a slice per wait, sleeping on the event
/// does not.
const OVERRUN_BUDGETS: u32 = 4;
const OVERRUN_MIN: std::time::Duration = std::time::Duration::from_millis(1);
/// Spins are judged in windows of this many...
const WINDOW_SPINS: u32 = 32;
/// ...and a window with this many overruns sends the waits to block.
const OVERRUNS_TO_BLOCK: u32 = 2;
/// How long the waits block after the first bad window; each bad window doubles it, up to the
/// maximum, until this many good windows in a row reset it. (With overruns counted from 200 µs
/// these rules tripped on an idle machine too: four processes spinning on two cores overrun that
/// now and then, and the idle figure halved; a whole millisecond they do not.)
const FIRST_BLOCK: std::time::Duration = std::time::Duration::from_millis(250);
const MAX_BLOCK: std::time::Duration = std::time::Duration::from_secs(8);
const GOOD_WINDOWS_TO_RESET: u32 = 4;

/// Whether a hybrid wait's spin pays. On an idle machine a yield hands the core to the process
/// holding the token and returns in microseconds; on a busy one (more runnable threads than
/// cores) it hands the core to whoever else is runnable for a whole time slice, and every hop
/// of the ring costs milliseconds: measured 270 ticks/s against 11 700 with `block`, with two
/// busy loops on the two cores. So a window of spins with several overruns sends the waits to
/// block for a while (doubling while it goes on), and a window of spins that come back in time
/// brings spinning back.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SpinGovernor {
    spins: u32,
    overruns: u32,
    blocked_until: Option<std::time::Instant>,
    /// Whether the current window follows a blocked period (a probe).
    probing: bool,
    next_block: std::time::Duration,
    good_windows: u32,
}

impl Default for SpinGovernor {
    fn default() -> Self {
        Self { spins: 0, overruns: 0, blocked_until: None, probing: false, next_block: FIRST_BLOCK, good_windows: 0 }
    }
}

impl SpinGovernor {
    /// Whether this wait should spin first (else it blocks at once).
    pub fn should_spin(&mut self) -> bool {
        self.should_spin_at(std::time::Instant::now())
    }

    /// [`SpinGovernor::should_spin`] at `now` (an explicit clock: tests, and the Python mirror's check).
    pub fn should_spin_at(&mut self, now: std::time::Instant) -> bool {
        match self.blocked_until {
            Some(until) if now < until => false,
            Some(_) => {
                self.blocked_until = None;
                self.probing = true;
                true
            }
            None => true,
        }
    }

    /// A spin phase took `elapsed` with a budget of `budget`.
    pub fn spun(&mut self, elapsed: std::time::Duration, budget: std::time::Duration) {
        self.spun_with(elapsed, budget, std::time::Instant::now);
    }

    /// [`SpinGovernor::spun`] at `now`.
    pub fn spun_at(&mut self, elapsed: std::time::Duration, budget: std::time::Duration, now: std::time::Instant) {
        self.spun_with(elapsed, budget, || now);
    }

    /// The clock is read only when the waits start blocking: not on every wait.
    fn spun_with(
        &mut self,
        elapsed: std::time::Duration,
        budget: std::time::Duration,
        now: impl FnOnce() -> std::time::Instant,
    ) {
        self.spins += 1;
        self.overruns += u32::from(elapsed > (budget * OVERRUN_BUDGETS).max(OVERRUN_MIN));
        if self.overruns >= OVERRUNS_TO_BLOCK {
            self.blocked_until = Some(now() + self.next_block);
            self.next_block = (self.next_block * 2).min(MAX_BLOCK);
            (self.spins, self.overruns, self.probing, self.good_windows) = (0, 0, false, 0);
        } else if self.spins >= WINDOW_SPINS {
            // A good window; a few in a row and spinning is trusted again.
            (self.spins, self.overruns, self.probing) = (0, 0, false);
            self.good_windows += 1;
            if self.good_windows >= GOOD_WINDOWS_TO_RESET {
                self.next_block = FIRST_BLOCK;
            }
        }
    }

    /// Whether the waits are blocking for now.
    pub fn blocking(&self) -> bool {
        self.blocked_until.is_some()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_paced_wait_sleeps_until_the_lead_before_its_sample_is_due_and_spins_the_rest() {
        let (us, zero, lead) = (Duration::from_micros, Duration::ZERO, PACED_WAKE_LEAD);
        let now = 1_000_000_000_000;
        assert_eq!(wake_plan(0, now), (zero, zero), "not paced: no sleep, no longer spin");
        assert_eq!(wake_plan(now - 1_000_000, now), (zero, zero), "already due: spin at once");
        assert_eq!(wake_plan(now + 3_000_000, now), (us(3000) - lead, lead), "sleep to the lead, spin it");
        assert_eq!(wake_plan(now + 40_000, now), (zero, us(40)), "due within the lead: spin until then");
        // The real sleep never ends early (20 ms ahead: room for a preemption before it).
        let due = crate::samples::wall_ns() + 20_000_000;
        assert_eq!(wake_ahead(due), lead);
        assert!(crate::samples::wall_ns() + lead.as_nanos() as u64 >= due);
    }

    #[test]
    fn spinning_stops_when_it_overruns_and_resumes_when_it_pays_again() {
        let budget = Duration::from_micros(50);
        let (fast, slow) = (Duration::from_micros(20), Duration::from_millis(3));
        let t0 = std::time::Instant::now();
        let mut g = SpinGovernor::default();
        for _ in 0..100 {
            assert!(g.should_spin_at(t0));
            g.spun_at(fast, budget, t0);
        }
        for _ in 0..OVERRUNS_TO_BLOCK {
            assert!(g.should_spin_at(t0), "a few overruns are tolerated (a preemption)");
            g.spun_at(slow, budget, t0);
        }
        assert!(g.blocking() && !g.should_spin_at(t0 + FIRST_BLOCK / 2));
        let t1 = t0 + FIRST_BLOCK;
        assert!(g.should_spin_at(t1), "a probe after the blocked period");
        for _ in 0..OVERRUNS_TO_BLOCK {
            g.spun_at(slow, budget, t1);
        }
        assert!(!g.should_spin_at(t1 + FIRST_BLOCK * 3 / 2), "the probe overran: blocked for longer");
        assert!(g.should_spin_at(t1 + FIRST_BLOCK * 2));
        for _ in 0..WINDOW_SPINS {
            g.spun_at(fast, budget, t1);
        }
        assert!(!g.blocking() && g.next_block == FIRST_BLOCK * 4, "a good window: spinning again, still wary");
        for _ in 0..WINDOW_SPINS * GOOD_WINDOWS_TO_RESET {
            g.spun_at(fast, budget, t1);
        }
        assert_eq!(g.next_block, FIRST_BLOCK, "trusted again after a good streak");
        for _ in 0..WINDOW_SPINS {
            g.spun_at(if g.spins == 5 { slow } else { fast }, budget, t1);
        }
        assert!(!g.blocking(), "one overrun in a window is tolerated");
        let medium = Duration::from_micros(600);
        for _ in 0..WINDOW_SPINS {
            g.spun_at(medium, budget, t1);
        }
        assert!(!g.blocking(), "under a millisecond is the ring's own contention, not an overrun");
    }
}
