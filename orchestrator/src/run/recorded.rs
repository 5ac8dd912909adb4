//! A run read back from what it left: its files found in its folder, its scenario from the
//! MCAP's metadata, its summary recomputed from the MCAP's ticks, its `.rrd` rebuilt.

use std::path::{Path, PathBuf};

use recording::RecordingConfig;
use recording::mcap_in::McapRun;

use super::RunError;
use crate::flight::{Derived, Status};
use crate::scenario::{self, Scenario};
use crate::summary::Summary;
use crate::tally::Tally;

/// The one file ending in `.ext` in the run folder `path` (or `path` itself, a file): `what`
/// names it in the errors, `missing` says why a folder may have none.
pub fn run_file(path: &Path, ext: &str, what: &str, missing: &str) -> Result<PathBuf, RunError> {
    if path.is_file() {
        return Ok(path.to_path_buf());
    }
    let mut found: Vec<PathBuf> = std::fs::read_dir(path)
        .map_err(super::io(format!("cannot read the run folder {}", path.display())))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == ext))
        .collect();
    found.sort();
    match found.as_slice() {
        [one] => Ok(one.clone()),
        [] => Err(RunError::Recorded(format!("{}: no {what} (*.{ext}) here: {missing}", path.display()))),
        many => Err(RunError::Recorded(format!("{}: several {what}s, name one: {many:?}", path.display()))),
    }
}

/// The MCAP of a run folder (or the file itself).
pub fn mcap_of(path: &Path) -> Result<PathBuf, RunError> {
    run_file(path, "mcap", "MCAP", "a run with --no-record has none; `recover` rebuilds one from a tick log")
}

/// The scenario a run's MCAP says it flew.
pub fn scenario_of(run: &McapRun, mcap: &Path) -> Result<Scenario, RunError> {
    let toml = run
        .metadata
        .get("scenario_toml")
        .ok_or_else(|| RunError::Recorded(format!("{}: no quadbench metadata", mcap.display())))?;
    Ok(scenario::parse(&format!("{} (metadata)", mcap.display()), toml)?)
}

/// The digest and metrics of the ticks a recording holds.
pub fn tally_of(run: &McapRun, s: &Scenario) -> Tally {
    let mut tally = Tally::for_scenario(s);
    for r in &run.ticks {
        tally.add(r, &Derived::of(r));
    }
    tally
}

/// The run's summary as its MCAP gives it: the metrics recomputed from the ticks, how it ended
/// from the result record.
pub fn recomputed_summary(run: &McapRun, s: &Scenario) -> Summary {
    let tally = tally_of(run, s);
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

/// Rebuilds the `.rrd` of a run's MCAP into `output` with the writer a run uses: events and
/// ticks in simulated-time order, as during the run.
pub fn export_rrd(run: &McapRun, s: &Scenario, output: &Path) -> Result<(), RunError> {
    let config = RecordingConfig {
        rrd: Some(output.to_path_buf()),
        reference_path: super::reference_path(s),
        sensors: super::sensor_view(s),
        vehicle: super::vehicle_view(s),
        ..RecordingConfig::default()
    };
    let recording = recording::Recording::start(config)?;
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
    Ok(())
}
