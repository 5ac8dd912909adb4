//! `export-rrd`, `inspect` and `recover`: a run's MCAP read back, its `.rrd` rebuilt, its metrics
//! recomputed; the recordings rebuilt from the tick log a crash left.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Result;
use orchestrator::run::recorded;

/// `quadbench export-rrd`: rebuilds the `.rrd` from the MCAP with the same writer a run uses.
pub fn export_rrd(mcap: &Path, output: Option<PathBuf>) -> Result<ExitCode> {
    if !recording::RRD {
        anyhow::bail!("export-rrd: {}", recording::RRD_NOT_BUILT);
    }
    let run = recording::mcap_in::read(mcap)?;
    let s = recorded::scenario_of(&run, mcap)?;
    let output = output.unwrap_or_else(|| mcap.with_extension("rrd"));
    recorded::export_rrd(&run, &s, &output)?;
    println!("{}: {} ticks, {} events -> {}", mcap.display(), run.ticks.len(), run.events.len(), output.display());
    Ok(ExitCode::SUCCESS)
}

/// `quadbench inspect`: the metadata, and the summary's metrics recomputed from the MCAP.
pub fn inspect(mcap: &Path) -> Result<ExitCode> {
    let run = recording::mcap_in::read(mcap)?;
    let s = recorded::scenario_of(&run, mcap)?;
    println!(
        "{}{}",
        mcap.display(),
        if run.finalized { " (finalized)" } else { " (NOT finalized: no summary section)" }
    );
    for (key, value) in &run.metadata {
        if key != "scenario_toml" {
            println!("  {key:<20} {value}");
        }
    }
    println!("  {:<20} {}", "attachments", run.attachments.keys().cloned().collect::<Vec<_>>().join(", "));
    for (topic, count) in &run.message_counts {
        println!("  {topic:<20} {count} messages");
    }
    let summary = recorded::recomputed_summary(&run, &s);
    print!("{}", report::text::of(&summary, mcap.parent().unwrap_or(Path::new("."))));
    match run.result.get("trace_digest") {
        Some(d) if *d == summary.trace_digest => println!("  digest recomputed from the MCAP matches the run's"),
        Some(d) => println!("  WARNING: the run recorded digest {d}, the MCAP's samples give {}", summary.trace_digest),
        None => println!("  the run did not record its outcome (killed before the end?)"),
    }
    for e in &run.events {
        println!("  event t={:.3} s [{}] {}", e.t_ns as f64 * 1e-9, e.source, e.message);
    }
    Ok(ExitCode::SUCCESS)
}

/// The tick log of a run folder (or the log itself).
fn find_log(path: &Path) -> Result<PathBuf> {
    Ok(recorded::run_file(
        path,
        recording::ticklog::EXTENSION,
        "tick log",
        "a run that finished deletes it unless run with --keep-log",
    )?)
}

/// `quadbench recover RUN_DIR`: the MCAP and the `.rrd` rebuilt from the run's tick log, up to
/// its last complete tick, and the digest of what they hold.
pub fn recover(path: &Path) -> Result<ExitCode> {
    let log = find_log(path)?;
    let recovered = recording::recover(&log)?;
    println!(
        "{}: {} complete ticks{}",
        log.display(),
        recovered.ticks,
        recovered.last_tick.map(|k| format!(" (0..={k})")).unwrap_or_default()
    );
    if let Some((mcap, messages)) = &recovered.files.mcap {
        let run = recording::mcap_in::read(mcap)?;
        let s = recorded::scenario_of(&run, mcap)?;
        let tally = recorded::tally_of(&run, &s);
        println!("  mcap                     {} ({messages} messages)", mcap.display());
        println!("  trace digest             {} (over its {} ticks)", tally.digest(), tally.ticks());
    }
    if let Some(rrd) = &recovered.files.rrd {
        println!("  rrd                      {}", rrd.display());
    }
    Ok(ExitCode::SUCCESS)
}
