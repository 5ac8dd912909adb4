//! `quadbench bench`: throughput figures measured side by side in one invocation.
//!
//! Every configuration runs the same scenario for the same number of ticks, as a fresh
//! `quadbench run` process (so each is measured the way a user runs it), `repeat` times; the best
//! run of each is reported, and the ratios are computed between figures of this one invocation.

use std::path::Path;
use std::process::{Command, ExitCode, Stdio};

use anyhow::{Context, Result, bail};

struct Config {
    name: &'static str,
    args: &'static [&'static str],
}

const CONFIGS: &[Config] = &[
    Config { name: "in-process loop, recording off", args: &["--inprocess", "--no-record"] },
    Config { name: "in-process loop, recording on", args: &["--inprocess"] },
    Config { name: "testbench (3 processes), recording off", args: &["--no-record"] },
    Config { name: "testbench (3 processes), recording on", args: &[] },
];

fn measure(exe: &Path, scenario: &str, ticks: u64, args: &[&str], out: &Path) -> Result<f64> {
    let duration = format!("duration_s={}", ticks as f64 / 1000.0);
    let o = Command::new(exe)
        .args(["run", scenario, "--set", &duration, "--set", "rate_hz=1000", "--out"])
        .arg(out)
        .args(args)
        .stdin(Stdio::null())
        .output()
        .context("cannot run quadbench")?;
    if !o.status.success() {
        bail!("run {args:?} failed: {}", String::from_utf8_lossy(&o.stderr));
    }
    let summary: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json"))?)?;
    summary["ticks_per_s"].as_f64().context("summary.json has no ticks_per_s")
}

/// Runs every configuration and prints the table.
pub fn run(scenario: &str, ticks: u64, repeat: u32) -> Result<ExitCode> {
    let exe = std::env::current_exe()?;
    let tmp = std::env::temp_dir().join(format!("quadbench-bench-{}", std::process::id()));
    let mut results = Vec::new();
    for config in CONFIGS {
        let mut best = 0.0f64;
        for i in 0..repeat.max(1) {
            let out = tmp.join(format!("{}-{i}", results.len()));
            best = best.max(measure(&exe, scenario, ticks, config.args, &out)?);
        }
        results.push((config.name, best));
    }
    let _ = std::fs::remove_dir_all(&tmp);
    println!("scenario {scenario}, {ticks} ticks at 1 kHz, best of {repeat}; cores: {}", num_cores());
    println!("| configuration | ticks/s | × real time |");
    println!("|---|---:|---:|");
    for (name, tps) in &results {
        println!("| {name} | {tps:.0} | {:.1} |", tps / 1000.0);
    }
    let ratio = |a: usize, b: usize| results[a].1 / results[b].1;
    println!();
    println!("recording on / off, in-process:  {:.3}", ratio(1, 0));
    println!("recording on / off, testbench:   {:.3}", ratio(3, 2));
    println!("testbench / in-process (no rec): {:.4}", ratio(2, 0));
    Ok(ExitCode::SUCCESS)
}

fn num_cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}
