//! `quadbench run`: one scenario, in-process or with each role in its own process, recorded to
//! MCAP and `.rrd`, summarized in `summary.json` and on the terminal.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use anyhow::{Context, Result, bail};
use lockstep::Role;
use orchestrator::scenario::{self, Loaded};
use orchestrator::summary::Summary;
use orchestrator::supervisor;
use orchestrator::tally::Tally;
use orchestrator::{Observer, sim};
use recording::{Recording, RecordingConfig, RecordingError};

/// The summary lists this many fault events at most; the recordings have all of them.
const MAX_SUMMARY_EVENTS: usize = 1000;

/// How to run, from the command line (`quadbench run`'s flags).
#[derive(clap::Args, Clone, Debug)]
pub struct Flags {
    /// Run plant, estimator and controller in this process (the reference loop).
    #[arg(long)]
    pub inprocess: bool,
    /// Print each component's pid and command line.
    #[arg(short, long)]
    pub verbose: bool,
    /// Write no MCAP and no .rrd (summary.json only).
    #[arg(long = "no-record", action = clap::ArgAction::SetFalse)]
    pub record: bool,
    /// Keep the raw tick log (`<scenario>.qbticks`) the recordings are derived from.
    #[arg(long)]
    pub keep_log: bool,
    /// Stream the run to a Rerun viewer: spawn one (the pinned one of target/pyenv when there,
    /// else `rerun` on PATH), or give the URL of a running one
    /// (`rerun+http://127.0.0.1:9876/proxy`). Decimated; never slows the run.
    #[arg(long, value_name = "URL", num_args = 0..=1, default_missing_value = "spawn")]
    pub live: Option<String>,
    /// Serve the run live over Foxglove's WebSocket protocol at HOST:PORT (default
    /// 127.0.0.1:8765); open it in Foxglove with "Open connection".
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "127.0.0.1:8765")]
    pub foxglove: Option<String>,
    /// Also draw the report from the MCAP: SVG figures in `report/` and `report.md` (see
    /// `quadbench report`).
    #[arg(long)]
    pub report: bool,
    /// Record with one writer thread the run waits for (no tick log): for `bench`.
    #[arg(long, hide = true)]
    pub direct_writer: bool,
    /// Pace the clock to the wall clock (HIL mode); the factor scales it (1 = real time, 2 = twice as fast).
    #[arg(long, value_name = "FACTOR", num_args = 0..=1, default_missing_value = "1.0")]
    pub realtime: Option<f64>,
    /// How processes wait: block, spin, hybrid or hybrid:<µs> (overrides run.wait).
    #[arg(long)]
    pub wait: Option<String>,
    /// Run every process under SCHED_FIFO at this priority (needs root or CAP_SYS_NICE).
    #[arg(long, value_name = "PRIORITY", num_args = 0..=1, default_missing_value = "10")]
    pub sched_fifo: Option<i32>,
}

impl Default for Flags {
    /// `quadbench run` with no flags: multi-process, recorded.
    fn default() -> Self {
        Self {
            inprocess: false,
            verbose: false,
            record: true,
            keep_log: false,
            live: None,
            foxglove: None,
            report: false,
            direct_writer: false,
            realtime: None,
            wait: None,
            sched_fifo: None,
        }
    }
}

/// `quadbench run`.
pub fn run(name: &str, out: Option<PathBuf>, mut sets: Vec<String>, flags: Flags) -> Result<ExitCode> {
    if let Some(priority) = flags.sched_fifo {
        // Before any thread or process exists, so that all of them inherit it.
        crate::sched::set_fifo(priority)?;
    }
    if let Some(w) = &flags.wait {
        sets.push(format!("run.wait=\"{w}\""));
    }
    if let Some(f) = flags.realtime
        && !(f.is_finite() && f > 0.0)
    {
        bail!("--realtime: the factor must be positive, got {f}");
    }
    if flags.report && !flags.record {
        bail!("--report draws from the run's MCAP, which --no-record does not write");
    }
    if flags.inprocess && flags.realtime.is_some() {
        bail!("--realtime paces the multi-process testbench; it cannot be combined with --inprocess");
    }
    let loaded = scenario::load(name, &sets)?;
    // Bad component commands are reported before anything is created or started.
    let commands = resolve_commands(&loaded, flags.inprocess)?;
    let dir = output_folder(out, &loaded.scenario.name)?;
    say_presets(&loaded);
    let interrupted = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(signal, Arc::clone(&interrupted)).context("cannot install signal handler")?;
    }
    let summary = fly(&loaded, &dir, &commands, &flags, &interrupted, true)?;
    summary.write(&dir).with_context(|| format!("cannot write {}/summary.json", dir.display()))?;
    super::summary::print(&summary, &dir);
    if flags.report {
        // The run itself stands: a report that cannot be drawn is said, with the run's status.
        match super::report::write(&dir) {
            Ok(md) => println!("  report                   {}", md.display()),
            Err(e) => eprintln!("warning: report: {e:#}"),
        }
    }
    Ok(ExitCode::from(summary.status.exit_code()))
}

/// Each role's command line (none in-process), checked before anything starts.
pub fn resolve_commands(loaded: &Loaded, inprocess: bool) -> Result<Vec<(Role, Vec<String>)>> {
    if inprocess {
        return Ok(Vec::new());
    }
    let exe = std::env::current_exe().context("cannot find the quadbench executable")?;
    Ok(Role::ALL
        .iter()
        .map(|&r| supervisor::resolve_command(loaded, r, &exe).map(|c| (r, c)))
        .collect::<Result<_, _>>()?)
}

/// One flight of `loaded` into `dir` (recorded there if `flags.record`), stopped early once
/// `interrupted` is set; its summary, not yet written.
pub fn fly(
    loaded: &Loaded,
    dir: &Path,
    commands: &[(Role, Vec<String>)],
    flags: &Flags,
    interrupted: &AtomicBool,
    show_progress: bool,
) -> Result<Summary> {
    let mode = if flags.inprocess { "inprocess" } else { "multiprocess" };
    // A firmware the scenario flies is built on first use (with progress), before anything starts.
    let firmware = super::firmware::ensure_for(&loaded.scenario)?;
    // What flies, written before it flies, however it runs.
    orchestrator::flight::write_run_folder(&loaded.scenario, dir)
        .with_context(|| format!("cannot write the run folder {}", dir.display()))?;
    let recording = if flags.record || flags.live.is_some() || flags.foxglove.is_some() {
        let mut config = recording_config(loaded, dir, mode, commands);
        if !flags.record {
            (config.mcap, config.rrd) = (None, None);
        }
        config.live = flags
            .live
            .as_deref()
            .map(|l| match l {
                // The viewer of the version that writes the stream, when the testbench has it
                // (a lean build has no stream to give it: the live view says so).
                "spawn" if recording::RRD => match super::view::spawn_pinned_for_live() {
                    Some(url) => recording::live::LiveTarget::Connect(url),
                    None => recording::live::LiveTarget::Spawn,
                },
                "spawn" => recording::live::LiveTarget::Spawn,
                url => recording::live::LiveTarget::Connect(url.to_string()),
            })
            .into_iter()
            .chain(flags.foxglove.clone().map(recording::live::LiveTarget::Foxglove))
            .collect();
        // The tick log: the lockstep appends each tick's bytes, converters at idle priority
        // derive the MCAP and the .rrd behind it and finish before `run` returns.
        if !flags.direct_writer || !config.live.is_empty() {
            config.log = Some(dir.join(format!("{}.{}", loaded.scenario.name, recording::ticklog::EXTENSION)));
            config.keep_log = flags.keep_log;
        }
        // The direct writer, paced: the cores are mostly idle, the writer takes only that idle
        // time, so a writer burst never delays a tick.
        config.background = flags.realtime.is_some();
        Some(Recording::start(config)?)
    } else {
        None
    };
    let bar =
        if show_progress { crate::progress::Bar::new(loaded.scenario.ticks()) } else { crate::progress::Bar::off() };
    let mut observer = RunObserver::new(recording.as_ref(), bar);
    let steal_before = crate::host::steal_ticks();
    let mut tally = Tally::for_scenario(&loaded.scenario);
    let report = if flags.inprocess {
        sim::run_until(&loaded.scenario, dir, &mut tally, &mut observer, interrupted)?
    } else {
        let exe = std::env::current_exe().context("cannot find the quadbench executable")?;
        let opts = supervisor::Options {
            run_dir: dir,
            builtin_exe: &exe,
            verbose: flags.verbose,
            interrupted,
            wait: loaded.scenario.run.wait_strategy(),
            realtime: flags.realtime,
        };
        supervisor::run(loaded, &opts, &mut tally, &mut observer)?
    };
    let mut summary = Summary::of_report(&loaded.scenario, &loaded.origin, mode, report, &tally);
    summary.sched = flags.sched_fifo.map_or_else(|| "other".to_string(), |p| format!("fifo:{p}"));
    observer.bar.finish();
    if let (Some(before), Some(after)) = (steal_before, crate::host::steal_ticks()) {
        summary.cpu_steal_s = Some(crate::host::ticks_to_s(after.saturating_sub(before)));
    }
    let recording_error = observer.into_summary(&mut summary);
    if let (Some(built), Some(r)) = (&firmware, &recording) {
        join_blackbox(dir, &built.decoder, r, &mut summary);
    }
    if let Some(r) = recording {
        finish_recording(r, recording_error, &mut summary);
    }
    Ok(summary)
}

/// The firmware's blackbox log (written on the run's clock, ended when the firmware stopped),
/// decoded and handed to the recording, joined to the ticks. A log that cannot be read is said;
/// the run stands.
fn join_blackbox(dir: &Path, decoder: &Path, recording: &Recording, summary: &mut Summary) {
    match firmware::blackbox::read(dir, decoder) {
        Ok(Some(blackbox)) => {
            if let Some(file) = blackbox.files.last() {
                summary.recordings.insert("blackbox".into(), file.display().to_string());
            }
            if let Err(e) = recording.firmware(blackbox.frames) {
                eprintln!("warning: the blackbox log could not be recorded: {e}");
            }
        }
        Ok(None) => {}
        Err(e) => eprintln!("warning: the blackbox log in {}: {e}", dir.join("betaflight").display()),
    }
}

/// What the presets filled in, one line per preset, before the run.
fn say_presets(loaded: &Loaded) {
    let mut presets: Vec<&str> = loaded.presets.iter().map(|c| c.preset.as_str()).collect();
    presets.dedup();
    for preset in &presets {
        let keys: Vec<&str> = loaded.presets.iter().filter(|c| c.preset == *preset).map(|c| c.key.as_str()).collect();
        // The table the keys share, named once: `[controller] switching_gain = 4, ...`.
        let table = keys[0].rsplit_once('.').map_or("", |(t, _)| t);
        let table = (1..=table.split('.').count())
            .rev()
            .map(|n| table.split('.').take(n).collect::<Vec<_>>().join("."))
            .find(|t| keys.iter().all(|k| k.starts_with(&format!("{t}."))))
            .unwrap_or_default();
        let values: Vec<String> = loaded
            .presets
            .iter()
            .filter(|c| c.preset == *preset)
            .map(|c| format!("{} = {}", c.key.strip_prefix(&format!("{table}.")).unwrap_or(&c.key), c.value))
            .collect();
        println!("preset {preset}: [{table}] {}", values.join(", "));
    }
    if !presets.is_empty() {
        println!("  (a preset fills only what the scenario and its --set leave unset)");
    }
}

/// Feeds the run's ticks and events to the recording and the progress bar.
struct RunObserver<'a> {
    recording: Option<&'a Recording>,
    bar: crate::progress::Bar,
    error: Option<RecordingError>,
    /// Fault and restart events for the summary (the first [`MAX_SUMMARY_EVENTS`]).
    fault_events: Vec<String>,
    fault_events_total: u64,
}

impl<'a> RunObserver<'a> {
    fn new(recording: Option<&'a Recording>, bar: crate::progress::Bar) -> Self {
        Self { recording, bar, error: None, fault_events: Vec::new(), fault_events_total: 0 }
    }

    /// Hands the fault events to the summary; the recording's first error, if it had one.
    fn into_summary(self, summary: &mut Summary) -> Option<RecordingError> {
        summary.fault_events = self.fault_events;
        if self.fault_events_total > MAX_SUMMARY_EVENTS as u64 {
            let more = self.fault_events_total - MAX_SUMMARY_EVENTS as u64;
            summary.fault_events.push(format!("... {more} more in the recordings"));
        }
        self.error
    }
}

impl Observer for RunObserver<'_> {
    fn tick(&mut self, record: &trace::TickRecord) {
        if let (Some(r), None) = (self.recording, &self.error)
            && let Err(e) = r.tick(record)
        {
            self.error = Some(e);
        }
    }
    fn event(&mut self, event: recording::Event) {
        if event.level != recording::Level::Info && event.source != "orchestrator" {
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
        self.bar.set(ticks);
    }
}

/// Finalizes the recording whatever the run's outcome (summary section, CRCs, footer), with the
/// outcome in its metadata; the files go into the summary.
fn finish_recording(r: Recording, error: Option<RecordingError>, summary: &mut Summary) {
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
        (Err(e), _) | (Ok(_), Some(e)) => eprintln!("warning: recording incomplete: {e}"),
    }
}

/// Versions of what shaped a recording, for its metadata.
fn versions() -> String {
    format!(
        "quadbench {}; git {}; iceoryx2 0.10.0; mcap 0.26; foxglove 0.30{}",
        env!("CARGO_PKG_VERSION"),
        env!("QUADBENCH_GIT_REV"),
        if recording::RRD { "; rerun 0.36.3" } else { "; lean build, no rerun" }
    )
}

/// The recording of a run into `dir`: `<scenario>.mcap` and `<scenario>.rrd`.
fn recording_config(loaded: &Loaded, dir: &Path, mode: &str, commands: &[(Role, Vec<String>)]) -> RecordingConfig {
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
        // A lean build (no `rrd` feature) writes the MCAP alone.
        rrd: recording::RRD.then(|| dir.join(format!("{}.rrd", s.name))),
        metadata,
        attachments: vec![
            ("scenario.toml".into(), "application/toml".into(), loaded.source.clone().into_bytes()),
            ("scenario.resolved.toml".into(), "application/toml".into(), s.to_toml().into_bytes()),
        ],
        reference_path: crate::views::reference_path(s),
        sensors: crate::views::sensor_view(s),
        vehicle: crate::views::vehicle_view(s),
        ..RecordingConfig::default()
    }
}

/// The run's folder: `--out`, or `recordings/<scenario>-<UTC time>/` (made unique).
fn output_folder(out: Option<PathBuf>, name: &str) -> Result<PathBuf> {
    let dir = match out {
        Some(dir) => dir,
        None => {
            let base = PathBuf::from("recordings").join(format!("{name}-{}", utc_stamp()));
            let mut dir = base.clone();
            let mut n = 2;
            while dir.exists() {
                dir = PathBuf::from(format!("{}-{n}", base.display()));
                n += 1;
            }
            dir
        }
    };
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create output folder {}", dir.display()))?;
    Ok(dir)
}

/// `YYYYMMDDTHHMMSSZ` from the system clock (only for naming the output folder).
fn utc_stamp() -> String {
    let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0);
    let (days, rem) = ((secs / 86_400) as i64, secs % 86_400);
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!("{year:04}{month:02}{day:02}T{:02}{:02}{:02}Z", rem / 3600, (rem / 60) % 60, rem % 60)
}
