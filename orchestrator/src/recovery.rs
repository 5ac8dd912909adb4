//! Whether, and how fast, a flight comes back after a component crash: every run with a
//! `crash` fault says so in its summary, by the criterion of `[run.recovery]`, so that a
//! campaign's table (the fault sweep's) is computed from each run alone.
//!
//! The bound is the run's own: `factor` times its largest lateral error over the settled
//! window before the run's first crash (the same flight, crash-free so far: a second crash is
//! not judged against the first one's excursion), never below `floor_m`.
//! Recovered means the lateral error is inside the bound and stays there for `hold_s`,
//! counted from the restart. Constant memory, one comparison per tick and crash.

use lockstep::Role;
use serde::{Deserialize, Serialize};

use crate::faults::FaultConfig;

/// When a flight counts as recovered (`[run.recovery]`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecoveryCriterion {
    /// The bound is this many times the run's largest settled lateral error before the crash.
    /// Default 2.
    pub factor: f64,
    /// ...but at least this, m. Default 0.01.
    pub floor_m: f64,
    /// ...and the error must stay inside it this long, s. Default 1.
    pub hold_s: f64,
}

impl Default for RecoveryCriterion {
    fn default() -> Self {
        Self { factor: 2.0, floor_m: 0.01, hold_s: 1.0 }
    }
}

impl RecoveryCriterion {
    /// Checks that the criterion can be met at all.
    pub fn validate(&self) -> Result<(), crate::field::FieldError> {
        use crate::field::fail;
        if !(self.factor.is_finite() && self.factor >= 1.0) {
            return fail("factor", format!("must be at least 1, got {}", self.factor));
        }
        if !(self.floor_m.is_finite() && self.floor_m > 0.0) {
            return fail("floor_m", format!("must be positive, got {}", self.floor_m));
        }
        if !(self.hold_s.is_finite() && self.hold_s >= 0.0) {
            return fail("hold_s", format!("must be non-negative, got {}", self.hold_s));
        }
        Ok(())
    }
}

/// One crash, and what became of the flight after it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Recovery {
    /// The role that crashed.
    pub role: Role,
    /// When it went down, s.
    pub down_s: f64,
    /// When it was back, s.
    pub back_s: f64,
    /// Largest lateral error over the settled window before the run's first crash, m (absent
    /// when that crash comes before the settled window: the bound is then `floor_m`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub baseline_m: Option<f64>,
    /// The bound the error must come back within, m.
    pub bound_m: f64,
    /// ...and stay within for this long, s.
    pub hold_s: f64,
    /// Seconds from `back_s` until the error was inside the bound for good (for `hold_s`);
    /// `null` if it never was.
    pub recovered_after_s: Option<f64>,
}

/// Follows one crash tick by tick.
#[derive(Clone, Debug)]
struct Tracker {
    /// The baseline is taken before this tick (the run's first crash).
    baseline_until_tick: u64,
    down_tick: u64,
    back_tick: u64,
    settle_s: f64,
    criterion: RecoveryCriterion,
    role: Role,
    period_s: f64,
    baseline_m: Option<f64>,
    inside_since_s: Option<f64>,
    recovered_after_s: Option<f64>,
}

impl Tracker {
    fn bound_m(&self) -> f64 {
        (self.criterion.factor * self.baseline_m.unwrap_or(0.0)).max(self.criterion.floor_m)
    }

    fn add(&mut self, tick: u64, t_s: f64, lateral_m: f64) {
        if tick < self.baseline_until_tick && t_s >= self.settle_s {
            self.baseline_m = Some(self.baseline_m.unwrap_or(0.0).max(lateral_m));
        }
        if tick < self.back_tick || self.recovered_after_s.is_some() {
            return;
        }
        let back_s = self.back_tick as f64 * self.period_s;
        match (lateral_m <= self.bound_m(), self.inside_since_s) {
            (false, _) => self.inside_since_s = None,
            (true, None) => self.inside_since_s = Some(t_s),
            (true, Some(since)) if t_s - since >= self.criterion.hold_s => {
                self.recovered_after_s = Some(since - back_s);
            }
            (true, Some(_)) => {}
        }
    }

    fn report(&self) -> Recovery {
        Recovery {
            role: self.role,
            down_s: self.down_tick as f64 * self.period_s,
            back_s: self.back_tick as f64 * self.period_s,
            baseline_m: self.baseline_m,
            bound_m: self.bound_m(),
            hold_s: self.criterion.hold_s,
            recovered_after_s: self.recovered_after_s,
        }
    }
}

/// Every crash of a scenario, followed over its run.
#[derive(Clone, Debug, Default)]
pub struct Recoveries {
    trackers: Vec<Tracker>,
}

impl Recoveries {
    /// Follows each of `faults`' crashes (in ticks at `rate_hz`), with the settled window
    /// starting at `settle_s`.
    pub fn new(faults: &[FaultConfig], rate_hz: f64, settle_s: f64, criterion: RecoveryCriterion) -> Self {
        let period_s = crate::time::period_ns(rate_hz) as f64 * 1e-9;
        let mut trackers: Vec<Tracker> = faults
            .iter()
            .filter_map(|f| match f {
                FaultConfig::Crash { role, at_s, restart_after_ticks, .. } => {
                    let down_tick = crate::time::tick_at(*at_s, rate_hz);
                    Some(Tracker {
                        baseline_until_tick: down_tick,
                        down_tick,
                        back_tick: down_tick + u64::try_from(*restart_after_ticks).unwrap_or(0),
                        settle_s,
                        criterion,
                        role: *role,
                        period_s,
                        baseline_m: None,
                        inside_since_s: None,
                        recovered_after_s: None,
                    })
                }
                _ => None,
            })
            .collect();
        let first_down = trackers.iter().map(|t| t.down_tick).min().unwrap_or(0);
        for t in &mut trackers {
            t.baseline_until_tick = first_down;
        }
        Self { trackers }
    }

    /// Whether the run has no crash to follow.
    pub fn is_empty(&self) -> bool {
        self.trackers.is_empty()
    }

    /// Folds in one tick's lateral error (non-finite counts as outside any bound).
    pub fn add(&mut self, tick: u64, t_s: f64, lateral_m: f64) {
        let lateral_m = if lateral_m.is_finite() { lateral_m } else { f64::INFINITY };
        for t in &mut self.trackers {
            t.add(tick, t_s, lateral_m);
        }
    }

    /// What became of each crash so far.
    pub fn report(&self) -> Vec<Recovery> {
        self.trackers.iter().map(Tracker::report).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::faults::DownPolicy;

    fn crash(at_s: f64, restart_after_ticks: i64) -> FaultConfig {
        FaultConfig::Crash { role: Role::Controller, at_s, restart_after_ticks, down_policy: DownPolicy::Hold }
    }

    fn fly(r: &mut Recoveries, lateral: impl Fn(u64) -> f64, ticks: u64) {
        for k in 0..ticks {
            r.add(k, k as f64 * 1e-3, lateral(k));
        }
    }

    #[test]
    fn recovery_needs_the_error_to_stay_inside_for_the_hold_time() {
        // Crash at 1.0 s, back at 1.1 s; settled from 0.5 s with a baseline of 0.1 m: bound 0.2 m.
        let mut r = Recoveries::new(&[crash(1.0, 100)], 1000.0, 0.5, RecoveryCriterion::default());
        let lateral = |k: u64| match k {
            0..500 => 5.0,    // before the settled window: not in the baseline
            500..1000 => 0.1, // the baseline
            1000..1600 => 1.0,
            2000 => 1.0, // one tick out again
            _ => 0.0,
        };
        fly(&mut r, lateral, 4000);
        let rep = &r.report()[0];
        assert_eq!(rep.baseline_m, Some(0.1));
        assert!((rep.bound_m - 0.2).abs() < 1e-12, "{rep:?}");
        // Inside for good from 2.001 s: 0.901 s after the restart at 1.1 s.
        let t = rep.recovered_after_s.expect("recovers");
        assert!((t - 0.901).abs() < 1e-9, "{t}");
    }

    #[test]
    fn no_recovery_without_enough_run_left_to_hold_and_the_floor_without_a_baseline() {
        let mut r = Recoveries::new(&[crash(0.2, 10)], 1000.0, 0.5, RecoveryCriterion::default());
        fly(&mut r, |k| if k < 3000 { 1.0 } else { 0.0 }, 3500);
        let rep = &r.report()[0];
        assert_eq!(rep.baseline_m, None, "the crash comes before the settled window");
        assert_eq!(rep.bound_m, 0.01);
        assert_eq!(rep.recovered_after_s, None, "0.5 s inside, 1 s needed");
    }

    #[test]
    fn a_non_finite_error_is_outside_and_runs_without_a_crash_report_nothing() {
        let mut r = Recoveries::new(&[crash(0.1, 1)], 1000.0, 0.0, RecoveryCriterion::default());
        fly(&mut r, |k| if k > 100 && k < 150 { f64::NAN } else { 0.0 }, 2000);
        let t = r.report()[0].recovered_after_s.expect("recovers");
        assert!((t - 0.049).abs() < 1e-9, "{t}");
        assert!(Recoveries::new(&[], 1000.0, 0.0, RecoveryCriterion::default()).report().is_empty());
    }

    #[test]
    fn a_second_crash_is_judged_against_the_flight_before_the_first() {
        let mut r = Recoveries::new(&[crash(2.0, 10), crash(1.0, 10)], 1000.0, 0.0, RecoveryCriterion::default());
        // 5 cm before the first crash (at 1 s), 1 m between the crashes.
        fly(
            &mut r,
            |k| {
                if k < 1000 {
                    0.05
                } else if k < 2500 {
                    1.0
                } else {
                    0.0
                }
            },
            5000,
        );
        for rep in r.report() {
            assert_eq!(rep.baseline_m, Some(0.05), "{rep:?}");
            assert!(rep.recovered_after_s.is_some(), "{rep:?}");
        }
    }
}
