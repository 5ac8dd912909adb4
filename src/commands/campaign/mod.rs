//! `quadbench campaign`: plan a campaign, fly its runs (one index, a shard, or all of them on
//! this machine), hand it to Slurm or Kubernetes, and collect the results into a report.
//!
//! Every way of running writes the same folder ([`orchestrator::campaign::store`]): the same
//! index gives the same `summary.json` (timing aside) whoever flies it.

pub mod cli;
mod collect;
mod plots;
mod row;
mod scheduler;

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use orchestrator::campaign::{Campaign, store};
use orchestrator::supervisor::Status;

pub use collect::{case_table, collect, rows};
pub use scheduler::{DEFAULT_MAX_TASKS, SlurmOptions, k8s, slurm};

/// How each run of a campaign is flown.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// Each role in its own process (the digest is the same as in-process).
    pub multiprocess: bool,
    /// Write each run's MCAP and `.rrd` into its folder.
    pub record: bool,
    /// Give up on a run after this much wall time; it is recorded as `timeout`.
    pub timeout_s: Option<f64>,
}

/// What became of one index.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Outcome {
    /// It had a result already.
    Skipped,
    /// It ran (whatever its status) and its result is written.
    Recorded,
    /// Ctrl-C: nothing written, so that it runs again next time.
    Interrupted,
}

/// `quadbench campaign plan`: the run list, one line per index with its values.
pub fn plan(c: &Campaign, out: Option<&Path>) -> Result<ExitCode> {
    if let Some(out) = out {
        std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
        store::write_manifest(out, c).map_err(anyhow::Error::msg)?;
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

/// The indices this process flies: `--index`, `--shard K/N`, or its place in a Slurm array or
/// a Kubernetes indexed Job.
pub fn indices(c: &Campaign, index: Option<u64>, shard: Option<&str>) -> Result<Vec<u64>> {
    let n = c.len();
    if let Some(s) = shard {
        let (k, count) = s
            .split_once('/')
            .and_then(|(k, m)| Some((k.trim().parse::<u64>().ok()?, m.trim().parse::<u64>().ok()?)))
            .filter(|(k, m)| *m > 0 && k < m)
            .with_context(|| format!("--shard {s}: expected K/N with 0 <= K < N"))?;
        return Ok((k..n).step_by(count as usize).collect());
    }
    let from_env = ["SLURM_ARRAY_TASK_ID", "JOB_COMPLETION_INDEX"]
        .iter()
        .find_map(|var| std::env::var(var).ok().map(|v| (*var, v)));
    let i = match (index, from_env) {
        (Some(i), _) => i,
        (None, Some((var, v))) => v.trim().parse().with_context(|| format!("{var}={v} is not an index"))?,
        (None, None) => bail!(
            "which run? give --index I or --shard K/N, or run as a Slurm array task (SLURM_ARRAY_TASK_ID) \
             or a Kubernetes indexed Job (JOB_COMPLETION_INDEX)"
        ),
    };
    if i >= n {
        bail!("index {i} is out of range: the campaign has {n} runs (0..{})", n - 1);
    }
    Ok(vec![i])
}

/// `quadbench campaign run`: this process's share of the campaign.
pub fn run(c: &Campaign, out: &Path, index: Option<u64>, shard: Option<&str>, opts: &RunOptions) -> Result<ExitCode> {
    let indices = indices(c, index, shard)?;
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    store::write_manifest(out, c).map_err(anyhow::Error::msg)?;
    let interrupted = interrupt_flag()?;
    let mut counts = [0u64; 3];
    for i in indices {
        let outcome = fly_index(c, i, out, opts, &interrupted)?;
        counts[outcome as usize] += 1;
        if outcome == Outcome::Interrupted {
            eprintln!("interrupted at run {i}: run the same command again to go on");
            return Ok(ExitCode::from(130));
        }
    }
    eprintln!(
        "{}: {} run, {} already done",
        c.name,
        counts[Outcome::Recorded as usize],
        counts[Outcome::Skipped as usize]
    );
    Ok(ExitCode::SUCCESS)
}

/// Workers when none are asked for: one per core.
pub fn default_jobs(jobs: Option<usize>) -> usize {
    jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
}

/// `quadbench campaign local`: every run on this machine with `jobs` workers. Also gives
/// back how many runs it flew (the others were done already).
pub fn local(c: Campaign, out: &Path, jobs: usize, opts: &RunOptions) -> Result<(ExitCode, u64)> {
    let c = Arc::new(c);
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    store::write_manifest(out, &c).map_err(anyhow::Error::msg)?;
    let interrupted = interrupt_flag()?;
    let n = c.len();
    let next = Arc::new(AtomicU64::new(0));
    let done = Arc::new(AtomicU64::new(0));
    let bar = indicatif::ProgressBar::new(n);
    if let Ok(style) = indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} runs  {per_sec}  eta {eta}") {
        bar.set_style(style);
    }
    let started = Instant::now();
    let workers: Vec<_> = (0..jobs.max(1))
        .map(|_| {
            let (c, next, done, interrupted, bar) =
                (Arc::clone(&c), Arc::clone(&next), Arc::clone(&done), Arc::clone(&interrupted), bar.clone());
            let (out, opts) = (out.to_path_buf(), opts.clone());
            std::thread::spawn(move || -> Result<u64> {
                let mut recorded = 0;
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    if i >= c.len() || interrupted.load(Ordering::Relaxed) {
                        return Ok(recorded);
                    }
                    match fly_index(&c, i, &out, &opts, &interrupted)? {
                        Outcome::Recorded => recorded += 1,
                        Outcome::Skipped => {}
                        Outcome::Interrupted => return Ok(recorded),
                    }
                    done.fetch_add(1, Ordering::Relaxed);
                    bar.inc(1);
                }
            })
        })
        .collect();
    let mut recorded = 0;
    for w in workers {
        recorded += w.join().map_err(|_| anyhow::anyhow!("a campaign worker panicked"))??;
    }
    bar.finish_and_clear();
    let wall = started.elapsed().as_secs_f64();
    let finished = done.load(Ordering::Relaxed);
    eprintln!(
        "{}: {recorded} runs flown, {} already done, in {wall:.1} s ({:.1} runs/s with {jobs} workers)",
        c.name,
        finished - recorded,
        recorded as f64 / wall.max(1e-9)
    );
    if interrupted.load(Ordering::Relaxed) {
        eprintln!("interrupted: run the same command again to go on");
        return Ok((ExitCode::from(130), recorded));
    }
    Ok((ExitCode::SUCCESS, recorded))
}

fn interrupt_flag() -> Result<Arc<AtomicBool>> {
    let interrupted = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(signal, Arc::clone(&interrupted)).context("cannot install signal handler")?;
    }
    Ok(interrupted)
}

/// Flies run `i` unless it is done, and records its result, whatever it is, atomically.
fn fly_index(c: &Campaign, i: u64, out: &Path, opts: &RunOptions, interrupted: &AtomicBool) -> Result<Outcome> {
    if store::is_done(out, i) {
        return Ok(Outcome::Skipped);
    }
    let spec = c.run(i);
    let write = |record: serde_json::Value| -> Result<Outcome> {
        store::write_run(out, i, &record).with_context(|| format!("cannot write the result of run {i}"))?;
        Ok(Outcome::Recorded)
    };
    let loaded = match c.scenario(i) {
        Ok(loaded) => loaded,
        Err(e) => return write(store::failed_record(c, &spec, "failed", &e.to_string())),
    };
    let dir = store::run_dir(out, i);
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let flags = super::run::Flags { inprocess: !opts.multiprocess, record: opts.record, ..Default::default() };
    let stop = AtomicBool::new(false);
    let timed_out = AtomicBool::new(false);
    let (finished, wake) = std::sync::mpsc::channel::<()>();
    let flown = std::thread::scope(|scope| {
        // Stops the run on Ctrl-C or once it has had its time; wakes at once when it ends.
        let (stop, timed_out) = (&stop, &timed_out);
        scope.spawn(move || {
            let started = Instant::now();
            while let Err(std::sync::mpsc::RecvTimeoutError::Timeout) = wake.recv_timeout(Duration::from_millis(20)) {
                if interrupted.load(Ordering::Relaxed) {
                    stop.store(true, Ordering::Relaxed);
                }
                if opts.timeout_s.is_some_and(|t| started.elapsed().as_secs_f64() > t) {
                    timed_out.store(true, Ordering::Relaxed);
                    stop.store(true, Ordering::Relaxed);
                }
            }
        });
        let flown = super::run::resolve_commands(&loaded, flags.inprocess)
            .and_then(|commands| super::run::fly(&loaded, &dir, &commands, &flags, stop, false));
        drop(finished);
        flown
    });
    match flown {
        Err(e) => write(store::failed_record(c, &spec, "failed", &format!("{e:#}"))),
        Ok(summary) if summary.status == Status::Interrupted && timed_out.load(Ordering::Relaxed) => {
            let mut v = summary.to_json();
            v["status"] = "timeout".into();
            v["reason"] =
                format!("timed out after {} s of wall time, at tick {}", opts.timeout_s.unwrap_or(0.0), summary.ticks)
                    .into();
            write(store::run_record(c, &spec, v))
        }
        Ok(summary) if summary.status == Status::Interrupted => Ok(Outcome::Interrupted),
        Ok(summary) => write(store::run_record(c, &spec, summary.to_json())),
    }
}

/// `out` as an absolute path (the scheduled tasks may start elsewhere).
fn absolute(out: &Path) -> Result<PathBuf> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    std::fs::canonicalize(out).with_context(|| format!("cannot resolve {}", out.display()))
}
