//! The one time base of a run: simulated seconds and ticks at the scenario's rate.
//!
//! Tick `k` is at `t_k = k · T` with `T = 1 / rate_hz`; an instant given in seconds (a fault's
//! `at_s`, a window's `from_s`, the run's `duration_s`) is the nearest tick. Every conversion
//! goes through here, so a schedule, the run length and the checks agree on the same tick.

/// The tick nearest to `t_s` at `rate_hz` (`round(t · rate)`; negative times saturate to 0).
pub fn tick_at(t_s: f64, rate_hz: f64) -> u64 {
    (t_s * rate_hz).round() as u64
}

/// The control period at `rate_hz`, ns (rounded to the nearest ns).
pub fn period_ns(rate_hz: f64) -> u64 {
    (1e9 / rate_hz).round() as u64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seconds_round_to_the_nearest_tick() {
        assert_eq!(tick_at(40.0, 1000.0), 40_000);
        assert_eq!(tick_at(0.0014, 1000.0), 1);
        assert_eq!(tick_at(0.0016, 1000.0), 2);
        assert_eq!(tick_at(-1.0, 1000.0), 0);
        assert_eq!(period_ns(1000.0), 1_000_000);
        assert_eq!(period_ns(3.0), 333_333_333);
    }
}
