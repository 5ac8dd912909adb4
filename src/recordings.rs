//! What the CLI records (MCAP and .rrd), and the `export-rrd` and `inspect` commands.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use lockstep::Role;
use orchestrator::scenario::{self, Loaded, Scenario};
use orchestrator::summary::Summary;
use orchestrator::supervisor::Status;
use orchestrator::trace::Recorder;
use recording::RecordingConfig;

/// Versions of what shaped a recording, for its metadata.
fn versions() -> String {
    format!(
        "quadbench {}; git {}; iceoryx2 0.10.0; mcap 0.26; foxglove 0.30; rerun 0.36.3",
        env!("CARGO_PKG_VERSION"),
        env!("QUADBENCH_GIT_REV")
    )
}

/// The desired path, sampled at 20 Hz, for the 3D view.
fn reference_path(s: &Scenario) -> Vec<[f64; 3]> {
    let samples = (s.duration_s * 20.0).ceil() as u64;
    (0..=samples).map(|i| s.reference.sample(i as f64 / 20.0).pos_m).collect()
}

/// The recording of a run into `dir`: `<scenario>.mcap` and `<scenario>.rrd`.
pub fn config(loaded: &Loaded, dir: &Path, mode: &str, commands: &[(Role, Vec<String>)]) -> RecordingConfig {
    let s = &loaded.scenario;
    let mut metadata = BTreeMap::new();
    metadata.insert("scenario".into(), s.name.clone());
    metadata.insert("origin".into(), loaded.origin.clone());
    metadata.insert("scenario_toml".into(), s.to_toml());
    metadata.insert("seed".into(), s.seed.to_string());
    metadata.insert("mode".into(), mode.to_string());
    metadata.insert("versions".into(), versions());
    metadata.insert("git_revision".into(), env!("QUADBENCH_GIT_REV").to_string());
    for (role, command) in commands {
        metadata.insert(format!("command.{role}"), command.join(" "));
    }
    RecordingConfig {
        mcap: Some(dir.join(format!("{}.mcap", s.name))),
        rrd: Some(dir.join(format!("{}.rrd", s.name))),
        metadata,
        attachments: vec![
            ("scenario.toml".into(), "application/toml".into(), loaded.source.clone().into_bytes()),
            ("scenario.resolved.toml".into(), "application/toml".into(), s.to_toml().into_bytes()),
        ],
        reference_path: reference_path(s),
        ..RecordingConfig::default()
    }
}

fn scenario_of(run: &recording::mcap_in::McapRun, mcap: &Path) -> Result<Scenario> {
    let toml =
        run.metadata.get("scenario_toml").with_context(|| format!("{}: no quadbench metadata", mcap.display()))?;
    Ok(scenario::parse(&format!("{} (metadata)", mcap.display()), toml)?)
}

/// `quadbench export-rrd`: rebuilds the `.rrd` from the MCAP with the same writer a run uses.
pub fn export_rrd(mcap: &Path, output: Option<PathBuf>) -> Result<ExitCode> {
    let run = recording::mcap_in::read(mcap)?;
    let s = scenario_of(&run, mcap)?;
    let output = output.unwrap_or_else(|| mcap.with_extension("rrd"));
    let config =
        RecordingConfig { rrd: Some(output.clone()), reference_path: reference_path(&s), ..RecordingConfig::default() };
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
    let mut recorder = Recorder::new(s.settle_window_s());
    for r in &run.ticks {
        recorder.record(r);
    }
    let status = match run.result.get("status").map(String::as_str) {
        Some("completed") => Status::Completed,
        Some("interrupted") => Status::Interrupted,
        _ => Status::Aborted,
    };
    let reason = run.result.get("reason").filter(|r| !r.is_empty()).cloned();
    let wall_time_s = run.result.get("wall_time_s").and_then(|w| w.parse().ok()).unwrap_or(0.0);
    let mode = if run.metadata.get("mode").is_some_and(|m| m == "inprocess") { "inprocess" } else { "multiprocess" };
    let origin = run.metadata.get("origin").cloned().unwrap_or_default();
    let summary = Summary::new(&s, &origin, mode, status, reason, &recorder, wall_time_s, Vec::new());
    crate::print_summary(&summary, mcap.parent().unwrap_or(Path::new(".")));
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
