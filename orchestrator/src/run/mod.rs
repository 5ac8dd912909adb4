//! One run, end to end: the run API `run`, `campaign` and `bench` call. [`fly`] builds a
//! firmware the scenario needs, writes the run folder, starts the recordings, flies the scenario
//! through the one run loop (in this process, or each role in its own), joins a firmware's
//! blackbox log, finalizes the recordings whatever the ending, and gives the summary back.
//! The command line only parses its flags into [`Options`] and prints what it is handed.
//!
//! ```
//! use std::sync::atomic::AtomicBool;
//! use orchestrator::flight::{Status, Stop};
//! use orchestrator::{run, scenario};
//!
//! let loaded = scenario::load("paper-wind-smc", &["duration_s=0.5".to_string()]).unwrap();
//! let dir = std::env::temp_dir().join(format!("quadbench-run-api-{}", std::process::id()));
//! std::fs::create_dir_all(&dir).unwrap();
//! let opts = run::Options { inprocess: true, record: false, ..run::Options::default() };
//! let interrupted = AtomicBool::new(false);
//! let stop = Stop::on(&interrupted);
//! let summary = run::fly(&loaded, &dir, &opts, &stop, &mut run::Stderr).unwrap();
//! assert_eq!((summary.status, summary.ticks), (Status::Completed, 500));
//! assert!(dir.join("scenario.toml").is_file(), "the run folder holds what flew");
//! std::fs::remove_dir_all(&dir).unwrap();
//! ```

mod firmware;
mod fleet;
pub mod host;
mod record;
pub mod recorded;

use std::path::{Path, PathBuf};

use lockstep::Role;
use recording::RecordingError;
use recording::live::LiveTarget;

use crate::flight::Stop;
use crate::scenario::Loaded;
use crate::sim::{self, SimError};
use crate::summary::Summary;
use crate::supervisor::{self, SetupError};
use crate::tally::Tally;

pub use self::firmware::{Built, ensure as ensure_firmware, ensure_for as ensure_firmware_for};
pub use self::fleet::{FleetSummary, VehicleLine, fleet_digest, fly_fleet};
pub use self::record::{reference_path, sensor_view, vehicle_view};

/// How to fly one run.
#[derive(Clone, Debug)]
pub struct Options {
    /// Every role in this process (the reference loop), else each in its own.
    pub inprocess: bool,
    /// Print each component's pid and command line.
    pub verbose: bool,
    /// Write the MCAP and the `.rrd` (else `summary.json` only).
    pub record: bool,
    /// Keep the raw tick log the recordings are derived from.
    pub keep_log: bool,
    /// Where the run streams to live (a Rerun viewer, Foxglove's WebSocket server).
    pub live: Vec<LiveTarget>,
    /// Record with one writer thread the run waits for (no tick log), as `bench` measures it.
    pub direct_writer: bool,
    /// Pace the clock to the wall clock at this factor (multi-process only).
    pub realtime: Option<f64>,
    /// The scheduling class every process runs under, as the summary names it (`other`, `fifo:10`).
    pub sched: String,
    /// What built this testbench, for the recordings' metadata: its version and git revision.
    pub built_from: BuiltFrom,
}

/// The testbench's version and the git revision it was built from.
#[derive(Clone, Debug, Default)]
pub struct BuiltFrom {
    /// The package version.
    pub version: String,
    /// The git revision (`unknown` outside a checkout).
    pub git_revision: String,
}

impl Default for Options {
    /// A multi-process run, recorded, unpaced.
    fn default() -> Self {
        Self {
            inprocess: false,
            verbose: false,
            record: true,
            keep_log: false,
            live: Vec::new(),
            direct_writer: false,
            realtime: None,
            sched: "other".into(),
            built_from: BuiltFrom::default(),
        }
    }
}

/// Why a run could not be flown (a run that flies and fails is a [`Summary`] with its status).
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The firmware the scenario flies could not be built.
    #[error(transparent)]
    Firmware(#[from] ::firmware::FirmwareError),
    /// A component's command line, or the processes' start.
    #[error(transparent)]
    Setup(#[from] SetupError),
    /// The in-process loop could not build its components.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// The recordings could not be started.
    #[error(transparent)]
    Recording(#[from] RecordingError),
    /// A file or folder of the run.
    #[error("{what}: {source}")]
    Io {
        /// What could not be done, naming the path.
        what: String,
        /// Why.
        source: std::io::Error,
    },
    /// Flags that do not go together.
    #[error("{0}")]
    Options(String),
    /// A scenario that does not load (a recording's, read back).
    #[error(transparent)]
    Scenario(#[from] crate::scenario::ScenarioError),
    /// A recording that cannot be read.
    #[error(transparent)]
    Read(#[from] recording::mcap_in::ReadError),
    /// What a run left is not what was asked for.
    #[error("{0}")]
    Recorded(String),
}

fn io(what: impl Into<String>) -> impl FnOnce(std::io::Error) -> RunError {
    move |source| RunError::Io { what: what.into(), source }
}

/// What a run tells its caller while it flies: the ticks done, and lines to show (a firmware's
/// build, a warning about a recording or a blackbox log; the run itself stands).
pub trait Reporter {
    /// Ticks completed so far (now and then).
    fn progress(&mut self, ticks: u64) {
        let _ = ticks;
    }
    /// A line for the user.
    fn say(&mut self, line: &str);
}

/// Says every line on stderr, and no progress.
#[derive(Debug, Default)]
pub struct Stderr;

impl Reporter for Stderr {
    fn say(&mut self, line: &str) {
        eprintln!("{line}");
    }
}

/// Says nothing: a fleet's vehicles (whose progress is the fleet's), a benchmark's runs.
#[derive(Debug, Default)]
pub struct Quiet;

impl Reporter for Quiet {
    fn say(&mut self, _line: &str) {}
}

/// The testbench executable that serves the built-in components (`component <role>`).
pub fn builtin_exe() -> Result<PathBuf, RunError> {
    std::env::current_exe().map_err(io("cannot find the quadbench executable"))
}

/// Each role's command line (none in-process), checked before anything starts.
pub fn resolve_commands(loaded: &Loaded, inprocess: bool) -> Result<Vec<(Role, Vec<String>)>, RunError> {
    if inprocess {
        return Ok(Vec::new());
    }
    let exe = builtin_exe()?;
    Ok(Role::ALL
        .iter()
        .map(|&r| supervisor::resolve_command(loaded, r, &exe).map(|c| (r, c)))
        .collect::<Result<_, _>>()?)
}

/// Checks flags that do not go together, before anything is created.
pub fn check(opts: &Options) -> Result<(), RunError> {
    if let Some(f) = opts.realtime
        && !(f.is_finite() && f > 0.0)
    {
        return Err(RunError::Options(format!("--realtime: the factor must be positive, got {f}")));
    }
    if opts.inprocess && opts.realtime.is_some() {
        return Err(RunError::Options(
            "--realtime paces the multi-process testbench; it cannot be combined with --inprocess".into(),
        ));
    }
    Ok(())
}

/// One flight of `loaded` into `dir` (which exists), stopped early by `stop`: recorded as
/// `opts` says, its recordings finalized however it ended; its summary, not yet written.
pub fn fly(
    loaded: &Loaded,
    dir: &Path,
    opts: &Options,
    stop: &Stop<'_>,
    reporter: &mut dyn Reporter,
) -> Result<Summary, RunError> {
    check(opts)?;
    let commands = resolve_commands(loaded, opts.inprocess)?;
    let mode = if opts.inprocess { "inprocess" } else { "multiprocess" };
    // A firmware the scenario flies is built on first use, before anything starts.
    let firmware = firmware::ensure_for(&loaded.scenario, &mut |line| reporter.say(line))?;
    // What flies, written before it flies, however it runs.
    crate::flight::write_run_folder(&loaded.scenario, dir)
        .map_err(io(format!("cannot write the run folder {}", dir.display())))?;
    let recording = record::start(loaded, dir, mode, &commands, opts)?;
    let mut observer = record::RunObserver::new(recording.as_ref(), reporter);
    let steal_before = host::steal_ticks();
    let mut tally = Tally::for_scenario(&loaded.scenario);
    let report = if opts.inprocess {
        sim::run_until(&loaded.scenario, dir, &mut tally, &mut observer, stop)?
    } else {
        let exe = builtin_exe()?;
        let sup = supervisor::Options {
            run_dir: dir,
            builtin_exe: &exe,
            verbose: opts.verbose,
            stop: *stop,
            wait: loaded.scenario.run.wait_strategy(),
            realtime: opts.realtime,
        };
        supervisor::run(loaded, &sup, &mut tally, &mut observer)?
    };
    let mut summary = Summary::of_report(&loaded.scenario, &loaded.origin, mode, report, &tally);
    summary.sched = opts.sched.clone();
    if let (Some(before), Some(after)) = (steal_before, host::steal_ticks()) {
        summary.cpu_steal_s = Some(host::ticks_to_s(after.saturating_sub(before)));
    }
    let (recording_error, reporter) = observer.into_summary(&mut summary);
    if let (Some(built), Some(r)) = (&firmware, &recording) {
        record::join_blackbox(dir, &built.decoder, r, &mut summary, reporter);
    }
    if let Some(r) = recording {
        record::finish(r, recording_error, &mut summary, reporter);
    }
    Ok(summary)
}

/// The run's folder, created: `out`, or `recordings/<scenario>-<UTC time>/` (made unique).
pub fn output_folder(out: Option<PathBuf>, name: &str) -> Result<PathBuf, RunError> {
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
    std::fs::create_dir_all(&dir).map_err(io(format!("cannot create output folder {}", dir.display())))?;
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_folder_stamp_is_a_utc_time() {
        let s = utc_stamp();
        assert_eq!((s.len(), &s[8..9], &s[15..]), (16, "T", "Z"), "{s}");
        assert!(s[..8].chars().chain(s[9..15].chars()).all(|c| c.is_ascii_digit()), "{s}");
    }

    #[test]
    fn flags_that_do_not_go_together_are_refused_before_anything_starts() {
        let paced = Options { inprocess: true, realtime: Some(1.0), ..Options::default() };
        assert!(check(&paced).is_err_and(|e| e.to_string().contains("--inprocess")));
        let backwards = Options { realtime: Some(-2.0), ..Options::default() };
        assert!(check(&backwards).is_err_and(|e| e.to_string().contains("got -2")));
        assert!(check(&Options::default()).is_ok());
    }
}
