//! Real-time mode: deadlines kept and tick latencies, measured on the wall clock.

use std::time::Duration;

pub use crate::flight::RealtimeStats;

/// How long before a tick is due the supervisor stops sleeping and yields: a sleep's wake-up
/// is late by up to this much on this kind of machine, a yield is not.
pub(super) const REALTIME_SPIN: Duration = Duration::from_micros(60);

/// The deadlines of a paced run as its ticks complete.
pub(super) struct Deadlines {
    /// Wall-clock time between ticks, ns (the period over the pace factor).
    paced_period_ns: f64,
    /// When tick 0 was due, wall clock ns (moved on by every pause at a crash barrier).
    started_wall_ns: u64,
    misses: u64,
    /// Preallocated: no allocation on the per-tick path.
    latencies_ns: Vec<u64>,
}

impl Deadlines {
    pub fn new(paced_period_ns: f64, ticks: u64, started_wall_ns: u64) -> Self {
        Self { paced_period_ns, started_wall_ns, misses: 0, latencies_ns: Vec::with_capacity(ticks as usize) }
    }

    /// Wall-clock time between ticks, ns.
    pub fn paced_period_ns(&self) -> f64 {
        self.paced_period_ns
    }

    /// Tick `k` completed with its command published at `command_ns` (wall clock) after a
    /// tick latency of `latency_ns`. A miss: it was not complete when tick `k + 1` was due.
    pub fn complete(&mut self, k: u64, command_ns: u64, latency_ns: u64) {
        let next_due_ns = self.started_wall_ns + ((k + 1) as f64 * self.paced_period_ns) as u64;
        if command_ns > next_due_ns {
            self.misses += 1;
        }
        self.latencies_ns.push(latency_ns);
    }

    /// The clock stood still for `pause` (a process restarted): the schedule resumes from here.
    pub fn pause(&mut self, pause: Duration) {
        self.started_wall_ns += pause.as_nanos() as u64;
    }

    /// The run's figures.
    pub fn stats(mut self, factor: f64) -> RealtimeStats {
        let mut stats = RealtimeStats { factor, deadline_misses: self.misses, ..Default::default() };
        let l = &mut self.latencies_ns;
        if l.is_empty() {
            return stats;
        }
        l.sort_unstable();
        let at = |q: f64| l[((l.len() - 1) as f64 * q).round() as usize] as f64 * 1e-3;
        stats.p50_us = at(0.5);
        stats.p99_us = at(0.99);
        stats.p999_us = at(0.999);
        stats.max_us = at(1.0);
        stats
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_miss_is_a_tick_complete_after_the_next_was_due_and_pauses_move_the_schedule() {
        let mut d = Deadlines::new(1_000.0, 4, 10_000);
        d.complete(0, 10_900, 900);
        d.complete(1, 12_100, 1_100);
        d.pause(Duration::from_nanos(5_000));
        d.complete(2, 17_500, 500);
        d.complete(3, 19_200, 700);
        let s = d.stats(1.0);
        assert_eq!(s.deadline_misses, 2, "ticks 1 and 3 missed");
        assert_eq!((s.p50_us, s.max_us), (0.9, 1.1));
    }
}
