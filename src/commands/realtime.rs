//! `quadbench bench --realtime`: a paced run against the machine's own wake-up latency, measured
//! by `cyclictest` (Debian's `rt-tests`) over the same window, side by side.
//!
//! No machine gives a paced run zero misses; what it can give is bounded by how late the kernel
//! wakes a thread that asked to run at a given moment. cyclictest measures exactly that (threads
//! under `SCHED_FIFO` sleeping to absolute 1 ms deadlines, `-m -p 80 -t 2 -i 1000`), so the
//! testbench's tail is judged against the tail of the same machine at the same time.

use std::process::{Command, ExitCode, Stdio};

use anyhow::{Context, Result, bail};
use orchestrator::run::host::WakeUps;

/// cyclictest's histogram range, µs (later wake-ups count as overflows, at its max). Wide
/// enough for the hypervisor's pauses on this VM (up to ~21 ms seen), so that the deadlines a
/// late wake-up spans can be counted.
const HISTOGRAM_US: u64 = 100_000;
/// The control period the paced run keeps, µs (1 kHz).
const PERIOD_US: f64 = 1000.0;
/// cyclictest starts this much before the run (the run's start-up) and ends after it.
const MARGIN_S: f64 = 1.0;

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
