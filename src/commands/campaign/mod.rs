//! `quadbench campaign`: plan a campaign, fly its runs (one index, a shard, or all of them on
//! this machine, through `orchestrator::campaign::fly`), hand it to Slurm or Kubernetes, and
//! collect the results into a report (`report::campaign`).

pub mod cli;
mod scheduler;

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use orchestrator::campaign::fly::{self, RunOptions};
use orchestrator::campaign::{Campaign, store};

pub use orchestrator::campaign::jobs::{DEFAULT_MAX_TASKS, SlurmOptions};
pub use scheduler::{k8s, slurm};

/// `quadbench campaign plan`: the run list, one line per index with its values.
pub fn plan(c: &Campaign, out: Option<&Path>) -> Result<ExitCode> {
    if let Some(out) = out {
        fly::prepare(c, out)?;
        let mut text = String::from("index\tsets\n");
        for i in 0..c.len() {
            text.push_str(&format!("{i}\t{}\n", c.run(i).sets.join(" ")));
        }
        let path = out.join("plan.tsv");
        store::write_atomic(&path, text.as_bytes()).with_context(|| format!("cannot write {}", path.display()))?;
    }
    println!("{} ({}): {} runs of {}", c.name, c.origin, c.len(), c.scenario_ref);
    for i in 0..c.len() {
        let spec = c.run(i);
        let values: Vec<String> = spec.values.iter().map(|(k, v)| format!("{k}={v}")).collect();
        println!("{i}\t{}", values.join(" "));
    }
    Ok(ExitCode::SUCCESS)
}

/// `quadbench campaign run`: this process's share of the campaign.
pub fn run(c: &Campaign, out: &Path, index: Option<u64>, shard: Option<&str>, opts: &RunOptions) -> Result<ExitCode> {
    let indices = fly::indices(c, index, shard)?;
    let flown = fly::share(c, out, &indices, opts, &*crate::process::interrupt_flag()?)?;
    if let Some(i) = flown.interrupted_at {
        eprintln!("interrupted at run {i}: run the same command again to go on");
        return Ok(ExitCode::from(130));
    }
    eprintln!("{}: {} run, {} already done", c.name, flown.recorded, flown.skipped);
    Ok(ExitCode::SUCCESS)
}

/// Workers when none are asked for: one per core.
pub fn default_jobs(jobs: Option<usize>) -> usize {
    jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
}

/// `quadbench campaign local`: every run on this machine with `jobs` workers. Also gives
/// back how many runs it flew (the others were done already).
pub fn local(c: &Campaign, out: &Path, jobs: usize, opts: &RunOptions) -> Result<(ExitCode, u64)> {
    let bar = indicatif::ProgressBar::new(c.len());
    if let Ok(style) = indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} runs  {per_sec}  eta {eta}") {
        bar.set_style(style);
    }
    let pooled = fly::local(c, out, jobs, opts, &*crate::process::interrupt_flag()?, &|| bar.inc(1))?;
    bar.finish_and_clear();
    eprintln!(
        "{}: {} runs flown, {} already done, in {:.1} s ({:.1} runs/s with {jobs} workers)",
        c.name,
        pooled.recorded,
        pooled.finished - pooled.recorded,
        pooled.wall_s,
        pooled.recorded as f64 / pooled.wall_s.max(1e-9)
    );
    if pooled.interrupted {
        eprintln!("interrupted: run the same command again to go on");
        return Ok((ExitCode::from(130), pooled.recorded));
    }
    Ok((ExitCode::SUCCESS, pooled.recorded))
}

/// `quadbench campaign collect`.
pub fn collect(out: &Path) -> Result<ExitCode> {
    let got = report::campaign::collect(out)?;
    let ok = got.rows.iter().filter(|r| r.status == "completed").count();
    println!(
        "{}: {} of {} runs collected, {ok} completed ({:.1} %), {} missing",
        got.campaign.name,
        got.rows.len(),
        got.campaign.len(),
        100.0 * ok as f64 / got.rows.len().max(1) as f64,
        got.missing.len()
    );
    println!("  {}\n  {}", got.csv.display(), got.report.display());
    for (i, command) in got.missing.iter().take(20) {
        println!("  missing {i}: {command}");
    }
    if got.missing.len() > 20 {
        println!("  ... {} more missing (all listed in report.md)", got.missing.len() - 20);
    }
    Ok(ExitCode::from(if got.missing.is_empty() { 0 } else { 4 }))
}

/// `out` as an absolute path (the scheduled tasks may start elsewhere).
fn absolute(out: &Path) -> Result<PathBuf> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    std::fs::canonicalize(out).with_context(|| format!("cannot resolve {}", out.display()))
}
