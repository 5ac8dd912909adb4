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
        let rt = &summary["realtime"];
        print!(
            "{}",
            report::text::realtime(scenario, seconds, label, &wake, rt, summary["cpu_steal_s"].as_f64(), PERIOD_US)?
        );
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
