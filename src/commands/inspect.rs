//! `export-rrd`, `inspect` and `recover`: a run's MCAP read back, its `.rrd` rebuilt, its metrics
//! recomputed; the recordings rebuilt from the tick log a crash left.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use orchestrator::scenario::{self, Scenario};
use orchestrator::summary::Summary;
use orchestrator::supervisor::Status;
use orchestrator::tally::Tally;
use recording::RecordingConfig;

pub fn scenario_of(run: &recording::mcap_in::McapRun, mcap: &Path) -> Result<Scenario> {
    let toml =
        run.metadata.get("scenario_toml").with_context(|| format!("{}: no quadbench metadata", mcap.display()))?;
    Ok(scenario::parse(&format!("{} (metadata)", mcap.display()), toml)?)
}

/// `quadbench export-rrd`: rebuilds the `.rrd` from the MCAP with the same writer a run uses.
pub fn export_rrd(mcap: &Path, output: Option<PathBuf>) -> Result<ExitCode> {
    if !recording::RRD {
        anyhow::bail!("export-rrd: {}", recording::RRD_NOT_BUILT);
    }
    let run = recording::mcap_in::read(mcap)?;
    let s = scenario_of(&run, mcap)?;
    let output = output.unwrap_or_else(|| mcap.with_extension("rrd"));
    let config = RecordingConfig {
        rrd: Some(output.clone()),
        reference_path: crate::views::reference_path(&s),
        sensors: crate::views::sensor_view(&s),
        vehicle: crate::views::vehicle_view(&s),
        ..RecordingConfig::default()
    };
    let recording = recording::Recording::start(config)?;
    // Events and ticks in simulated-time order, as during the run.
    let mut events = run.events.iter().peekable();
    for r in &run.ticks {
        while let Some(e) = events.next_if(|e| e.tick <= r.tick.tick) {
            recording.event(e.clone())?;
        }
        recording.tick(r)?;
    }
    for e in events {
        recording.event(e.clone())?;
    }
    recording.finish()?;
    println!("{}: {} ticks, {} events -> {}", mcap.display(), run.ticks.len(), run.events.len(), output.display());
    Ok(ExitCode::SUCCESS)
}

/// The run's summary as its MCAP gives it: the metrics recomputed from the ticks, how it ended
/// from the result record.
pub fn recomputed_summary(run: &recording::mcap_in::McapRun, s: &Scenario) -> Summary {
    let mut tally = Tally::for_scenario(s);
    for r in &run.ticks {
        tally.add(r, &orchestrator::flight::Derived::of(r));
    }
    let status = Status::recorded(run.result.get("status").map(String::as_str));
    let reason = run.result.get("reason").filter(|r| !r.is_empty()).cloned();
    let wall_time_s = run.result.get("wall_time_s").and_then(|w| w.parse().ok()).unwrap_or(0.0);
    let mode = if run.metadata.get("mode").is_some_and(|m| m == "inprocess") { "inprocess" } else { "multiprocess" };
    let origin = run.metadata.get("origin").cloned().unwrap_or_default();
    let mut summary = Summary::new(s, &origin, mode, status, reason, &tally, wall_time_s, Vec::new());
    // What the components declared, as the run recorded it (`plant,estimator,controller` bits).
    let declared: Vec<u32> =
        run.result.get("declared").map(|d| d.split(',').filter_map(|v| v.parse().ok()).collect()).unwrap_or_default();
    if let [p, e, c] = declared[..] {
        summary.declare([p, e, c]);
    }
    summary
}

/// `quadbench inspect`: the metadata, and the summary's metrics recomputed from the MCAP.
pub fn inspect(mcap: &Path) -> Result<ExitCode> {
    let run = recording::mcap_in::read(mcap)?;
    let s = scenario_of(&run, mcap)?;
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
    let summary = recomputed_summary(&run, &s);
    super::summary::print(&summary, mcap.parent().unwrap_or(Path::new(".")));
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
    super::run_file(
        path,
        recording::ticklog::EXTENSION,
        "tick log",
        "a run that finished deletes it unless run with --keep-log",
    )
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
        let s = scenario_of(&run, mcap)?;
        let mut tally = Tally::for_scenario(&s);
        for r in &run.ticks {
            tally.add(r, &orchestrator::flight::Derived::of(r));
        }
        println!("  mcap                     {} ({messages} messages)", mcap.display());
        println!("  trace digest             {} (over its {} ticks)", tally.digest(), tally.ticks());
    }
    if let Some(rrd) = &recovered.files.rrd {
        println!("  rrd                      {}", rrd.display());
    }
    Ok(ExitCode::SUCCESS)
}
