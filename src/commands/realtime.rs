//! `quadbench bench --realtime`: a paced run against the machine's own wake-up latency, measured
//! by `cyclictest` (Debian's `rt-tests`) over the same window, side by side.
//!
//! No machine gives a paced run zero misses; what it can give is bounded by how late the kernel
//! wakes a thread that asked to run at a given moment. cyclictest measures exactly that (threads
//! under `SCHED_FIFO` sleeping to absolute 1 ms deadlines, `-m -p 80 -t 2 -i 1000`), so the
//! testbench's tail is judged against the tail of the same machine at the same time.

use std::process::{Command, ExitCode, Stdio};

use anyhow::{Context, Result, bail};

/// cyclictest's histogram range, µs (later wake-ups count as overflows, at its max). Wide
/// enough for the hypervisor's pauses on this VM (up to ~21 ms seen), so that the deadlines a
/// late wake-up spans can be counted.
const HISTOGRAM_US: u64 = 100_000;
/// The control period the paced run keeps, µs (1 kHz).
const PERIOD_US: f64 = 1000.0;
/// cyclictest starts this much before the run (the run's start-up) and ends after it.
const MARGIN_S: f64 = 1.0;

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

/// `quadbench bench --realtime`: cyclictest and a paced `scenario` (recording off) for the same
/// `seconds`, their latency tails side by side; twice, with the default scheduling and with
/// every process under `SCHED_FIFO` (priority 10, below cyclictest's 80).
pub fn bench(scenario: &str, seconds: f64) -> Result<ExitCode> {
    if !(seconds.is_finite() && seconds >= 1.0) {
        bail!("--seconds must be at least 1, got {seconds}");
    }
    for (label, extra) in [("default scheduling", None), ("--sched-fifo 10", Some("--sched-fifo=10"))] {
        let (wake, summary) = window(scenario, seconds, extra)?;
        print(scenario, seconds, label, &wake, &summary["realtime"], summary["cpu_steal_s"].as_f64())?;
        println!();
    }
    Ok(ExitCode::SUCCESS)
}

/// cyclictest over a window with the paced run inside it.
fn window(scenario: &str, seconds: f64, extra: Option<&str>) -> Result<(WakeUps, serde_json::Value)> {
    let exe = std::env::current_exe()?;
    let out = std::env::temp_dir().join(format!("quadbench-realtime-{}", std::process::id()));
    let window = format!("{}s", (seconds + 2.0 * MARGIN_S).ceil());
    let cyclictest = Command::new("cyclictest")
        .args(["-m", "-p", "80", "-t", "2", "-i", "1000", "-q", "-D", &window])
        .args(["-h", &HISTOGRAM_US.to_string()])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .context("cannot start cyclictest: install Debian's rt-tests (apt-get install rt-tests)")?;
    std::thread::sleep(std::time::Duration::from_secs_f64(MARGIN_S));
    let run = Command::new(&exe)
        .args(["run", scenario, "--realtime", "--no-record", "--set", &format!("duration_s={seconds}"), "--out"])
        .arg(&out)
        .args(extra)
        .stdin(Stdio::null())
        .output()
        .context("cannot run quadbench")?;
    let ct = cyclictest.wait_with_output().context("cyclictest")?;
    if !ct.status.success() {
        bail!("cyclictest failed ({}; it needs root for -m -p 80): {}", ct.status, String::from_utf8_lossy(&ct.stderr));
    }
    if !run.status.success() {
        bail!("the paced run failed: {}", String::from_utf8_lossy(&run.stderr));
    }
    let wake = WakeUps::parse(&String::from_utf8_lossy(&ct.stdout)).context("cyclictest printed no histogram")?;
    let summary: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json"))?)?;
    let _ = std::fs::remove_dir_all(&out);
    Ok((wake, summary))
}

fn print(
    scenario: &str,
    seconds: f64,
    label: &str,
    wake: &WakeUps,
    rt: &serde_json::Value,
    steal_s: Option<f64>,
) -> Result<()> {
    let tick = |k: &str| rt[k].as_f64().with_context(|| format!("the paced run's summary has no realtime.{k}"));
    let (p50, p99, p999, max) = (tick("p50_us")?, tick("p99_us")?, tick("p999_us")?, tick("max_us")?);
    let misses = rt["deadline_misses"].as_u64().context("no realtime.deadline_misses")?;
    let (c50, c99, c999) = (wake.quantile_us(0.5), wake.quantile_us(0.99), wake.quantile_us(0.999));
    let late = wake.later_than(PERIOD_US - p50);
    let spanned = wake.deadlines_spanned(PERIOD_US, p50);
    println!(
        "real time, {label}: {scenario} paced at 1 kHz for {seconds} s (recording off), and cyclictest -m -p 80 -t 2 \
         -i 1000 over the same window ({} wake-ups){}",
        wake.total(),
        steal_s.map(|s| format!("; the hypervisor stole {s:.2} s of CPU during the run")).unwrap_or_default()
    );
    println!("| latency (µs) | p50 | p99 | p99.9 | max | late |");
    println!("|---|---:|---:|---:|---:|---:|");
    println!(
        "| cyclictest wake-up | {c50:.0} | {c99:.0} | {c999:.0} | {} | {late} later than {:.0} µs (period − tick p50) |",
        wake.max_us,
        PERIOD_US - p50
    );
    println!(
        "| testbench tick (plant start → command) | {p50:.0} | {p99:.0} | {p999:.0} | {max:.0} | {misses} deadline misses |"
    );
    println!();
    let bound = p50 + 2.0 * c999;
    println!("| goal | measured | met |");
    println!("|---|---|---|");
    println!(
        "| tick p99.9 ≤ tick p50 + 2 × cyclictest p99.9 | {p999:.0} µs against {bound:.0} µs | {} |",
        if p999 <= bound { "yes" } else { "no" }
    );
    println!(
        "| deadline misses ≤ cyclictest's wake-ups later than (period − tick p50) | {misses} against {late} | {} |",
        if misses <= late { "yes" } else { "no" }
    );
    println!(
        "| deadline misses ≤ the deadlines cyclictest's late wake-ups span (one pause, counted as the testbench counts it) | {misses} against {spanned} | {} |",
        if misses <= spanned { "yes" } else { "no" }
    );
    Ok(())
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
