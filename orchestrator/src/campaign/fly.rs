//! Flying a campaign's runs through the run API ([`crate::run::fly`]): one index, a shard, or
//! every run on this machine with a pool of workers. Each run's result is written atomically
//! into the campaign folder ([`super::store`]), whatever it is, so the same index gives the same
//! `summary.json` (timing aside) whoever flies it, and a campaign stopped halfway goes on where
//! it stopped.

use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Instant;

use super::{Campaign, store};
use crate::flight::{Status, Stop};
use crate::run;

/// How each run of a campaign is flown.
#[derive(Clone, Debug, Default)]
pub struct RunOptions {
    /// Each role in its own process (the digest is the same as in-process).
    pub multiprocess: bool,
    /// Write each run's MCAP and `.rrd` into its folder.
    pub record: bool,
    /// Wall time a run may take, s: the run loop ends it `timeout`.
    pub timeout_s: Option<f64>,
    /// What built the testbench, for the recordings.
    pub built_from: run::BuiltFrom,
}

/// Why a campaign's runs could not be flown (a run that fails is a result, not this).
#[derive(Debug, thiserror::Error)]
pub enum CampaignError {
    /// Which runs to fly and how: a bad `--shard`, an index out of range, none given, a
    /// wall-time limit that is not positive.
    #[error("{0}")]
    Which(String),
    /// The campaign folder.
    #[error("{what}: {source}")]
    Io {
        /// What could not be done, naming the path.
        what: String,
        /// Why.
        source: std::io::Error,
    },
    /// The folder's manifest is another campaign's, or cannot be written.
    #[error("{0}")]
    Manifest(String),
    /// A worker thread died.
    #[error("a campaign worker panicked")]
    Worker,
}

/// What became of one index.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Outcome {
    /// It had a result already.
    Skipped,
    /// It ran (whatever its status) and its result is written.
    Recorded,
    /// Ctrl-C: nothing written, so that it runs again next time.
    Interrupted,
}

/// The indices this process flies: `index`, `shard` (`K/N`: every N-th from K), or its place in
/// a Slurm array (`SLURM_ARRAY_TASK_ID`) or a Kubernetes indexed Job (`JOB_COMPLETION_INDEX`).
pub fn indices(c: &Campaign, index: Option<u64>, shard: Option<&str>) -> Result<Vec<u64>, CampaignError> {
    let n = c.len();
    if let Some(s) = shard {
        let (k, count) = s
            .split_once('/')
            .and_then(|(k, m)| Some((k.trim().parse::<u64>().ok()?, m.trim().parse::<u64>().ok()?)))
            .filter(|(k, m)| *m > 0 && k < m)
            .ok_or_else(|| CampaignError::Which(format!("--shard {s}: expected K/N with 0 <= K < N")))?;
        return Ok((k..n).step_by(count as usize).collect());
    }
    let from_env = ["SLURM_ARRAY_TASK_ID", "JOB_COMPLETION_INDEX"]
        .iter()
        .find_map(|var| std::env::var(var).ok().map(|v| (*var, v)));
    let i = match (index, from_env) {
        (Some(i), _) => i,
        (None, Some((var, v))) => {
            v.trim().parse().map_err(|_| CampaignError::Which(format!("{var}={v} is not an index")))?
        }
        (None, None) => {
            return Err(CampaignError::Which(
                "which run? give --index I or --shard K/N, or run as a Slurm array task (SLURM_ARRAY_TASK_ID) \
                 or a Kubernetes indexed Job (JOB_COMPLETION_INDEX)"
                    .into(),
            ));
        }
    };
    if i >= n {
        return Err(CampaignError::Which(format!(
            "index {i} is out of range: the campaign has {n} runs (0..{})",
            n.saturating_sub(1)
        )));
    }
    Ok(vec![i])
}

/// Refuses options no run can be flown with.
pub fn check(opts: &RunOptions) -> Result<(), CampaignError> {
    match opts.timeout_s {
        Some(t) if !(t.is_finite() && t > 0.0) => {
            Err(CampaignError::Which(format!("--timeout-s: a run's wall time must be positive, got {t}")))
        }
        _ => Ok(()),
    }
}

/// The campaign folder `out`, created, with the campaign's manifest (refused if it holds
/// another campaign's).
pub fn prepare(c: &Campaign, out: &Path) -> Result<(), CampaignError> {
    std::fs::create_dir_all(out)
        .map_err(|source| CampaignError::Io { what: format!("cannot create {}", out.display()), source })?;
    store::write_manifest(out, c).map_err(CampaignError::Manifest)
}

/// What a share of a campaign came to.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Flown {
    /// Runs flown and recorded.
    pub recorded: u64,
    /// Runs that had a result already.
    pub skipped: u64,
    /// The run Ctrl-C stopped (nothing written for it), if one was.
    pub interrupted_at: Option<u64>,
}

/// Flies `indices` of `c` into `out` one after the other, until `interrupted`.
pub fn share(
    c: &Campaign,
    out: &Path,
    indices: &[u64],
    opts: &RunOptions,
    interrupted: &AtomicBool,
) -> Result<Flown, CampaignError> {
    check(opts)?;
    prepare(c, out)?;
    let mut flown = Flown::default();
    for &i in indices {
        match fly_index(c, i, out, opts, interrupted)? {
            Outcome::Recorded => flown.recorded += 1,
            Outcome::Skipped => flown.skipped += 1,
            Outcome::Interrupted => {
                flown.interrupted_at = Some(i);
                break;
            }
        }
    }
    Ok(flown)
}

/// What a local campaign came to.
#[derive(Clone, Copy, Debug)]
pub struct Pooled {
    /// Runs flown and recorded.
    pub recorded: u64,
    /// Runs done, flown now or before.
    pub finished: u64,
    /// Its wall time, s.
    pub wall_s: f64,
    /// Stopped by Ctrl-C before every run was done.
    pub interrupted: bool,
}

/// Every run of `c` on this machine with `jobs` workers, each taking the next index not yet
/// taken; `on_done` hears of each index done.
pub fn local(
    c: &Campaign,
    out: &Path,
    jobs: usize,
    opts: &RunOptions,
    interrupted: &AtomicBool,
    on_done: &(dyn Fn() + Sync),
) -> Result<Pooled, CampaignError> {
    check(opts)?;
    prepare(c, out)?;
    let (next, done) = (AtomicU64::new(0), AtomicU64::new(0));
    let started = Instant::now();
    let recorded = std::thread::scope(|scope| {
        let workers: Vec<_> = (0..jobs.max(1))
            .map(|_| {
                scope.spawn(|| -> Result<u64, CampaignError> {
                    let mut recorded = 0;
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        if i >= c.len() || interrupted.load(Ordering::Relaxed) {
                            return Ok(recorded);
                        }
                        match fly_index(c, i, out, opts, interrupted)? {
                            Outcome::Recorded => recorded += 1,
                            Outcome::Skipped => {}
                            Outcome::Interrupted => return Ok(recorded),
                        }
                        done.fetch_add(1, Ordering::Relaxed);
                        on_done();
                    }
                })
            })
            .collect();
        workers.into_iter().map(|w| w.join().map_err(|_| CampaignError::Worker)?).sum::<Result<u64, _>>()
    })?;
    Ok(Pooled {
        recorded,
        finished: done.load(Ordering::Relaxed),
        wall_s: started.elapsed().as_secs_f64(),
        interrupted: interrupted.load(Ordering::Relaxed),
    })
}

/// Flies run `i` unless it is done, and records its result, whatever it is, atomically.
pub fn fly_index(
    c: &Campaign,
    i: u64,
    out: &Path,
    opts: &RunOptions,
    interrupted: &AtomicBool,
) -> Result<Outcome, CampaignError> {
    if store::is_done(out, i) {
        return Ok(Outcome::Skipped);
    }
    let spec = c.run(i);
    let write = |record: serde_json::Value| -> Result<Outcome, CampaignError> {
        store::write_run(out, i, &record)
            .map_err(|source| CampaignError::Io { what: format!("cannot write the result of run {i}"), source })?;
        Ok(Outcome::Recorded)
    };
    let dir = store::run_dir(out, i);
    std::fs::create_dir_all(&dir)
        .map_err(|source| CampaignError::Io { what: format!("cannot create {}", dir.display()), source })?;
    let run_opts = run::Options {
        inprocess: !opts.multiprocess,
        record: opts.record,
        built_from: opts.built_from.clone(),
        ..run::Options::default()
    };
    let stop = Stop { interrupted, wall_limit_s: opts.timeout_s };
    if c.fleet {
        let fleet = match crate::fleet::load(&c.scenario_ref, &spec.sets) {
            Ok(crate::fleet::Plan::Fleet(fleet)) => fleet,
            Ok(crate::fleet::Plan::One(_)) => {
                return write(store::failed_record(c, &spec, "failed", "the base is no longer a fleet"));
            }
            Err(e) => return write(store::failed_record(c, &spec, "failed", &e.to_string())),
        };
        return match run::fly_fleet(&fleet, &dir, &run_opts, &stop, &mut run::Stderr) {
            Err(e) => write(store::failed_record(c, &spec, "failed", &e.to_string())),
            Ok((summary, _)) if summary.status == Status::Interrupted => Ok(Outcome::Interrupted),
            Ok((summary, _)) => write(store::run_record(c, &spec, summary.to_json())),
        };
    }
    let loaded = match c.scenario(i) {
        Ok(loaded) => loaded,
        Err(e) => return write(store::failed_record(c, &spec, "failed", &e.to_string())),
    };
    match run::fly(&loaded, &dir, &run_opts, &stop, &mut run::Stderr) {
        Err(e) => write(store::failed_record(c, &spec, "failed", &e.to_string())),
        Ok(summary) if summary.status == Status::Interrupted => Ok(Outcome::Interrupted),
        Ok(summary) => write(store::run_record(c, &spec, summary.to_json())),
    }
}
