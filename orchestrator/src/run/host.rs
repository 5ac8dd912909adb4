//! What the host did to a run: CPU time the hypervisor stole from this virtual machine.
//!
//! On a VM the hypervisor may run other guests on "our" cores; figures and deadline misses taken
//! under steal are not comparable with figures taken without, so every run's summary says it.
//! And how late the kernel wakes a thread that asked to run at a given moment, as `cyclictest`
//! measures it ([`WakeUps`]): what a paced run's deadline misses are judged against.

/// The `steal` counter of `/proc/stat` (all CPUs), in clock ticks; `None` where there is none.
pub fn steal_ticks() -> Option<u64> {
    let stat = std::fs::read_to_string("/proc/stat").ok()?;
    stat.lines().next()?.split_whitespace().nth(8)?.parse().ok()
}

/// Clock ticks of `/proc/stat` in seconds (`USER_HZ`).
pub fn ticks_to_s(ticks: u64) -> f64 {
    #[allow(unsafe_code)]
    // SAFETY: `sysconf` only reads a configuration value.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    ticks as f64 / if hz > 0 { hz as f64 } else { 100.0 }
}

/// Wake-up latencies from cyclictest's histogram.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct WakeUps {
    /// Per µs bucket, the count over every thread.
    pub histogram: Vec<u64>,
    /// Wake-ups past the histogram.
    pub overflows: u64,
    /// The worst, µs.
    pub max_us: u64,
}

impl WakeUps {
    /// Parses `cyclictest -h N -q`'s output: `bucket count count ...` lines, then `# Max
    /// Latencies:` and `# Histogram Overflows:` per thread.
    pub fn parse(text: &str) -> Option<Self> {
        let mut w = WakeUps::default();
        let numbers = |rest: &str| rest.split_whitespace().filter_map(|n| n.parse::<u64>().ok()).collect::<Vec<_>>();
        for line in text.lines() {
            if let Some(rest) = line.strip_prefix("# Max Latencies:") {
                w.max_us = numbers(rest).into_iter().max()?;
            } else if let Some(rest) = line.strip_prefix("# Histogram Overflows:") {
                w.overflows = numbers(rest).iter().sum();
            } else if !line.starts_with('#') {
                let n = numbers(line);
                if let [bucket, counts @ ..] = n.as_slice()
                    && !counts.is_empty()
                {
                    let b = *bucket as usize;
                    if w.histogram.len() <= b {
                        w.histogram.resize(b + 1, 0);
                    }
                    w.histogram[b] += counts.iter().sum::<u64>();
                }
            }
        }
        (w.total() > 0).then_some(w)
    }

    /// Every wake-up measured.
    pub fn total(&self) -> u64 {
        self.histogram.iter().sum::<u64>() + self.overflows
    }

    /// Quantile `q`, µs (nearest rank; an overflow counts as the max).
    pub fn quantile_us(&self, q: f64) -> f64 {
        let rank = ((self.total() as f64 * q).ceil() as u64).max(1);
        let mut seen = 0;
        for (us, n) in self.histogram.iter().enumerate() {
            seen += n;
            if seen >= rank {
                return us as f64;
            }
        }
        self.max_us as f64
    }

    /// The deadlines of a `period_us` task taking `work_us` per period that cyclictest's late
    /// wake-ups span: a thread woken `L` µs late, then working `work_us`, finishes after
    /// ⌈(L + work_us) / period_us⌉ − 1 deadlines (a miss is strictly late, as the testbench's).
    /// cyclictest counts such a pause once, as one late wake-up, and skips the periods it
    /// overslept (checked: a 50 ms SIGSTOP gives one 51 ms wake-up and 50 fewer cycles); the
    /// testbench's schedule is absolute, so the same pause is that many missed ticks. An
    /// overflow counts as the histogram's end (an undercount).
    pub fn deadlines_spanned(&self, period_us: f64, work_us: f64) -> u64 {
        let spanned = |us: f64| (((us + work_us) / period_us).ceil() - 1.0).max(0.0) as u64;
        let within = self.histogram.iter().enumerate().map(|(us, n)| n * spanned(us as f64)).sum::<u64>();
        within + self.overflows * spanned(self.histogram.len() as f64)
    }

    /// Wake-ups later than `bound_us`.
    pub fn later_than(&self, bound_us: f64) -> u64 {
        let within =
            self.histogram.iter().enumerate().filter(|(us, _)| *us as f64 <= bound_us).map(|(_, n)| n).sum::<u64>();
        self.total() - within
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const OUTPUT: &str = "# /dev/cpu_dma_latency set to 0us\n# Histogram\n000000 000000\t000000\n000001 000002\t000001\n\
        000002 000005\t000000\n000003 000000\t000001\n# Total: 000000008 000000003\n# Min Latencies: 00001 00001\n\
        # Max Latencies: 09000 00003\n# Histogram Overflows: 00001 00000\n";

    #[test]
    fn the_histogram_gives_the_quantiles_and_the_late_wake_ups_an_overflow_at_the_max() {
        let w = WakeUps::parse(OUTPUT).expect("parses");
        assert_eq!(w.histogram, vec![0, 3, 5, 1]);
        assert_eq!((w.total(), w.overflows, w.max_us), (10, 1, 9000));
        assert_eq!(w.quantile_us(0.3), 1.0);
        assert_eq!(w.quantile_us(0.5), 2.0);
        assert_eq!(w.quantile_us(0.9), 3.0);
        assert_eq!(w.quantile_us(1.0), 9000.0, "the overflow is the worst");
        assert_eq!(w.later_than(2.0), 2);
        // Period 4 µs, work 1 µs: only the overflow (counted at the histogram's end, 4 µs,
        // finishing at 5) spans a deadline; the 3 µs one finishes at 4, exactly on time.
        assert_eq!(w.deadlines_spanned(4.0, 1.0), 1);
        assert_eq!(
            w.deadlines_spanned(2.0, 1.0),
            5 + 1 + 2,
            "period 2: five at 2 µs span one, 3 µs one, the overflow two"
        );
        assert!(w.deadlines_spanned(2.0, 1.0) >= w.later_than(1.0), "each late wake-up spans one at least");
        assert_eq!(WakeUps::parse("# nothing\n"), None);
    }
}
