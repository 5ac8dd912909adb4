//! The run's recordings: what they are told about the scenario (metadata, attachments, the
//! views), what they are handed while it flies, and their finalizing, whatever the ending.

use std::collections::BTreeMap;
use std::path::Path;

use lockstep::Role;
use recording::{Recording, RecordingConfig, RecordingError};

use super::{Options, Reporter, RunError};
use crate::Observer;
use crate::scenario::{Loaded, Scenario};
use crate::summary::Summary;

/// The summary lists this many fault events at most; the recordings have all of them.
const MAX_SUMMARY_EVENTS: usize = 1000;

/// The desired path's sampling rate in the 3D view, Hz.
const PATH_RATE_HZ: f64 = 20.0;

/// The recordings `opts` asks for, started: the MCAP and the `.rrd` derived from a tick log by
/// converters at idle priority (or, for `bench`, one writer the run waits for), the live views.
pub(super) fn start(
    loaded: &Loaded,
    dir: &Path,
    mode: &str,
    commands: &[(Role, Vec<String>)],
    opts: &Options,
) -> Result<Option<Recording>, RunError> {
    if !opts.record && opts.live.is_empty() {
        return Ok(None);
    }
    let mut config = config(loaded, dir, mode, commands, opts);
    if !opts.record {
        (config.mcap, config.rrd) = (None, None);
    }
    config.live = opts.live.clone();
    if !opts.direct_writer || !config.live.is_empty() {
        config.log = Some(dir.join(format!("{}.{}", loaded.scenario.name, recording::ticklog::EXTENSION)));
        config.keep_log = opts.keep_log;
    }
    // The direct writer, paced: the cores are mostly idle, the writer takes only that idle
    // time, so a writer burst never delays a tick.
    config.background = opts.realtime.is_some();
    Ok(Some(Recording::start(config)?))
}

/// The recording of a run into `dir`: `<scenario>.mcap` and `<scenario>.rrd`.
fn config(
    loaded: &Loaded,
    dir: &Path,
    mode: &str,
    commands: &[(Role, Vec<String>)],
    opts: &Options,
) -> RecordingConfig {
    let s = &loaded.scenario;
    let built = &opts.built_from;
    let versions = format!(
        "quadbench {}; git {}; iceoryx2 0.10.0; mcap 0.26; foxglove 0.30{}",
        built.version,
        built.git_revision,
        if recording::RRD { "; rerun 0.36.3" } else { "; lean build, no rerun" }
    );
    let mut metadata = BTreeMap::new();
    metadata.insert("scenario".into(), s.name.clone());
    metadata.insert("origin".into(), loaded.origin.clone());
    metadata.insert("scenario_toml".into(), s.to_toml());
    metadata.insert("seed".into(), s.seed.to_string());
    metadata.insert("mode".into(), mode.to_string());
    metadata.insert("versions".into(), versions);
    metadata.insert("git_revision".into(), built.git_revision.clone());
    for (role, command) in commands {
        metadata.insert(format!("command.{role}"), command.join(" "));
    }
    RecordingConfig {
        mcap: Some(dir.join(format!("{}.mcap", s.name))),
        // A lean build (no `rrd` feature) writes the MCAP alone.
        rrd: recording::RRD.then(|| dir.join(format!("{}.rrd", s.name))),
        metadata,
        attachments: vec![
            ("scenario.toml".into(), "application/toml".into(), loaded.source.clone().into_bytes()),
            ("scenario.resolved.toml".into(), "application/toml".into(), s.to_toml().into_bytes()),
        ],
        reference_path: reference_path(s),
        sensors: sensor_view(s),
        vehicle: vehicle_view(s),
        ..RecordingConfig::default()
    }
}

/// The desired path, sampled at [`PATH_RATE_HZ`], for the 3D view.
pub fn reference_path(s: &Scenario) -> Vec<[f64; 3]> {
    let samples = (s.duration_s * PATH_RATE_HZ).ceil() as u64;
    (0..=samples).map(|i| s.reference.sample(i as f64 / PATH_RATE_HZ).pos_m).collect()
}

/// The sensor views (the `.rrd`'s Sensors tab): shown when the scenario declares sensors, or
/// when the plant's first measurement brings an IMU reading.
pub fn sensor_view(s: &Scenario) -> Option<recording::SensorView> {
    Some(recording::SensorView { gravity_mps2: s.plant.gravity_mps2, declared: s.sensors != Default::default() })
}

/// The rotor views of a vehicle with rotors (the `.rrd`'s spinning blades and Vehicle tab).
pub fn vehicle_view(s: &Scenario) -> Option<recording::VehicleView> {
    let rotors = airframe::rotors::Rotors::new(s.plant.rotors.as_ref()?).ok()?;
    Some(recording::VehicleView {
        positions_m: rotors.positions().to_vec(),
        directions: rotors.directions().to_vec(),
        speed_max_rad_s: rotors.params().speed_max_rad_s,
        // The `.rrd` adds the tab once the commands say a flight controller reports its state.
        flight_controller: false,
    })
}

/// Feeds the run's ticks and events to the recording, its progress to the reporter.
pub(super) struct RunObserver<'r, 'p> {
    recording: Option<&'r Recording>,
    reporter: &'p mut dyn Reporter,
    error: Option<RecordingError>,
    /// Fault and restart events for the summary (the first [`MAX_SUMMARY_EVENTS`]).
    fault_events: Vec<String>,
    fault_events_total: u64,
}

impl<'r, 'p> RunObserver<'r, 'p> {
    pub(super) fn new(recording: Option<&'r Recording>, reporter: &'p mut dyn Reporter) -> Self {
        Self { recording, reporter, error: None, fault_events: Vec::new(), fault_events_total: 0 }
    }

    /// Hands the fault events to the summary; the recording's first error, if it had one, and
    /// the reporter back.
    pub(super) fn into_summary(self, summary: &mut Summary) -> (Option<RecordingError>, &'p mut dyn Reporter) {
        summary.fault_events = self.fault_events;
        if self.fault_events_total > MAX_SUMMARY_EVENTS as u64 {
            let more = self.fault_events_total - MAX_SUMMARY_EVENTS as u64;
            summary.fault_events.push(format!("... {more} more in the recordings"));
        }
        (self.error, self.reporter)
    }
}

impl Observer for RunObserver<'_, '_> {
    fn tick(&mut self, record: &trace::TickRecord) {
        if let (Some(r), None) = (self.recording, &self.error)
            && let Err(e) = r.tick(record)
        {
            self.error = Some(e);
        }
    }
    fn event(&mut self, event: trace::Event) {
        if event.level != trace::Level::Info && event.source != "orchestrator" {
            self.fault_events_total += 1;
            if self.fault_events.len() < MAX_SUMMARY_EVENTS {
                self.fault_events.push(format!("{}: [{}] {}", event.tick, event.source, event.message));
            }
        }
        if let (Some(r), None) = (self.recording, &self.error)
            && let Err(e) = r.event(event)
        {
            self.error = Some(e);
        }
    }
    fn progress(&mut self, ticks: u64) {
        self.reporter.progress(ticks);
    }
}

/// The firmware's blackbox log (written on the run's clock, ended when the firmware stopped),
/// decoded and handed to the recording, joined to the ticks. A log that cannot be read is said;
/// the run stands.
pub(super) fn join_blackbox(
    dir: &Path,
    decoder: &Path,
    recording: &Recording,
    summary: &mut Summary,
    reporter: &mut dyn Reporter,
) {
    match firmware::blackbox::read(dir, decoder) {
        Ok(Some(blackbox)) => {
            if let Some(file) = blackbox.files.last() {
                summary.recordings.insert("blackbox".into(), file.display().to_string());
            }
            if let Err(e) = recording.firmware(blackbox.frames) {
                reporter.say(&format!("warning: the blackbox log could not be recorded: {e}"));
            }
        }
        Ok(None) => {}
        Err(e) => reporter.say(&format!("warning: the blackbox log in {}: {e}", dir.join("betaflight").display())),
    }
}

/// Finalizes the recording whatever the run's outcome (summary section, CRCs, footer), with the
/// outcome in its metadata; the files go into the summary.
pub(super) fn finish(r: Recording, error: Option<RecordingError>, summary: &mut Summary, reporter: &mut dyn Reporter) {
    let status = summary.status.name().to_string();
    let result: BTreeMap<String, String> = [
        ("status", status),
        ("reason", summary.reason.clone().unwrap_or_default()),
        ("ticks", summary.ticks.to_string()),
        ("wall_time_s", summary.wall_time_s.to_string()),
        ("ticks_per_s", summary.ticks_per_s.to_string()),
        ("trace_digest", summary.trace_digest.clone()),
        ("declared", summary.declared.map(|d| d.to_string()).join(",")),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    let _ = r.metadata("quadbench.result", result);
    match (r.finish(), error) {
        (Ok(files), None) => {
            if let Some((path, _)) = files.mcap {
                summary.recordings.insert("mcap".into(), path.display().to_string());
            }
            if let Some(path) = files.rrd {
                summary.recordings.insert("rrd".into(), path.display().to_string());
            }
        }
        (Err(e), _) | (Ok(_), Some(e)) => reporter.say(&format!("warning: recording incomplete: {e}")),
    }
}
