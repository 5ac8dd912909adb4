//! The multi-process testbench: launch the role processes, run the clock, supervise, clean up.
//!
//! The supervisor owns the clock. It publishes tick samples (clock, reference, disturbance) up
//! to `window_ticks` ahead of the last tick it has seen complete, so it is not a hop on the
//! critical path: the plant → estimator → controller → plant ring runs on its own, and the
//! supervisor only gates how far it may run ahead of the recording. A tick is complete when the
//! supervisor holds its state, measurement, estimate and command; its record is assembled by
//! the same [`crate::assemble::TickAssembler`] as the in-process loop's.
//!
//! - [`launch`]: the processes (command lines, start, kill, restart, hellos, exits);
//! - [`clock`]: publication within the window, crash barriers, pacing;
//! - [`collect`]: what arrived, per tick, until the tick is complete;
//! - [`driver`]: the loop over ticks that ties them together, with the watchdog;
//! - [`realtime`]: deadlines of a paced run.

mod clock;
mod collect;
mod driver;
mod fleet;
mod launch;
mod realtime;

use std::path::{Path, PathBuf};
use std::time::Duration;

use lockstep::{Role, RuntimeError, WaitStrategy};
use trace::{Event, Level};

use crate::Observer;
use crate::bus::{Bus, BusSettings};
use crate::flight::Flight;
use crate::scenario::{Loaded, Scenario};
use crate::tally::Tally;
use crate::world::World;

pub use clock::{Action, Barrier, Barriers};
pub use collect::{Arrivals, LastTicks, MeasurementLost, Queue, Refused};
pub use fleet::run_fleet;
pub use launch::{ComponentReport, peak_rss_kib, resolve_command};
pub use realtime::RealtimeStats;

pub use crate::flight::{Report, Status};

/// Errors found before anything was started.
#[derive(Debug, thiserror::Error)]
pub enum SetupError {
    /// A component command is missing or not executable.
    #[error("{origin}: components.{role}.command: {reason}")]
    Command {
        /// Where the scenario came from.
        origin: String,
        /// The role.
        role: Role,
        /// What is wrong.
        reason: String,
    },
    /// The run folder or a log file cannot be written.
    #[error("{path}: {reason}")]
    Io {
        /// The path.
        path: PathBuf,
        /// What failed.
        reason: String,
    },
    /// iceoryx2 could not be set up.
    #[error("shared memory: {0}")]
    Bus(#[from] lockstep::BusError),
    /// A port of the orchestrator could not be opened.
    #[error(transparent)]
    Runtime(#[from] RuntimeError),
}

/// Options of a supervised run.
#[derive(Debug)]
pub struct Options<'a> {
    /// The run's output folder (exists).
    pub run_dir: &'a Path,
    /// The executable whose `component <role>` subcommand runs the built-ins.
    pub builtin_exe: &'a Path,
    /// Print each component's pid and command line on stderr.
    pub verbose: bool,
    /// What stops the run early (a SIGINT/SIGTERM handler's flag, a wall-time limit): stop the
    /// run, clean up, report.
    pub stop: crate::flight::Stop<'a>,
    /// How every process of the run waits for its inputs.
    pub wait: WaitStrategy,
    /// Pace the clock to the wall clock at this factor (1.0 = real time); `None`: as fast as possible.
    pub realtime: Option<f64>,
}

/// Runs a scenario with each role in its own process, through the one run loop
/// ([`crate::flight::fly`]): the records fold into `tally`, the observer sees every completed
/// tick in order, the run's events, and the progress now and then.
pub fn run(
    loaded: &Loaded,
    opts: &Options<'_>,
    tally: &mut Tally,
    observer: &mut dyn Observer,
) -> Result<Report, SetupError> {
    let scenario = &loaded.scenario;
    // Everything that can be checked is checked before anything starts.
    let commands = resolve_commands(loaded, opts.builtin_exe)?;
    let (log_dir, params_dir) = prepare_run_dir(opts.run_dir)?;
    let prefix = crate::bus::unique_prefix();
    let settings = BusSettings { window_ticks: scenario.run.window_ticks as usize, ..BusSettings::default() };
    let bus = Bus::create(&prefix, settings)?;
    crate::bus::sweep_dead_runs(&bus.config);

    let mut launcher = launch::Launcher {
        opts,
        origin: loaded.origin.clone(),
        prefix,
        log_dir,
        params_dir,
        procs: Vec::new(),
        declared: [0; 3],
    };
    let mut last = LastTicks::default();
    let mut flight = Flight::new(scenario, tally, observer);
    let outcome = supervise(scenario, &bus, &commands, &mut launcher, &mut last, &mut flight);

    // Shut down: healthy components exit on STOP; whoever is still running after the grace
    // period is killed. Then nothing of the run may remain in shared memory.
    let completed = matches!(&outcome, Ok(r) if r.status == Status::Completed);
    if !completed && let Ok(clock) = bus.tick.output() {
        let _ = clock.publish(&lockstep::samples::ClockSample::single(World::new(scenario).stop(u64::MAX)));
    }
    launcher.reap(if completed { Duration::from_secs(5) } else { Duration::from_millis(300) });
    bus.close();

    let mut report = outcome?;
    report.components = launcher.reports(&last);
    Ok(report)
}

/// Each role's command line, checked.
fn resolve_commands(loaded: &Loaded, builtin_exe: &Path) -> Result<Vec<(Role, Vec<String>)>, SetupError> {
    Role::ALL.iter().map(|&role| resolve_command(loaded, role, builtin_exe).map(|c| (role, c))).collect()
}

/// The run folder's `logs/` (made) and `params/` (written before the run by
/// [`crate::flight::write_run_folder`]: each role is handed its own table, not the scenario).
fn prepare_run_dir(run_dir: &Path) -> Result<(PathBuf, PathBuf), SetupError> {
    let io = |path: &Path, reason: String| SetupError::Io { path: path.to_path_buf(), reason };
    let log_dir = run_dir.join("logs");
    std::fs::create_dir_all(&log_dir).map_err(|e| io(&log_dir, e.to_string()))?;
    let params_dir = run_dir.join(crate::flight::PARAMS_DIR);
    for role in Role::ALL {
        let path = params_dir.join(format!("{}.toml", role.name()));
        if !path.is_file() {
            return Err(io(&path, "missing: the run folder must be written first (flight::write_run_folder)".into()));
        }
    }
    Ok((log_dir, params_dir))
}

/// The orchestrator's ports of a run: the clock it publishes, and what it collects with the hellos.
type Ports = (
    lockstep::Output<lockstep::samples::ClockSample>,
    (collect::Inputs, lockstep::Input<lockstep::samples::HelloSample>),
);

/// The orchestrator's ports of a run: the clock it publishes, what it collects, the hellos. All
/// are open before any process starts (a hello is not kept for a late subscriber).
fn open_ports(bus: &Bus, opts: &Options<'_>) -> Result<Ports, SetupError> {
    let mut clock = bus.tick.output()?;
    clock.set_wait(opts.wait);
    let inputs = collect::Inputs {
        states: bus.state.passive()?,
        measurements: bus.measurement.passive()?,
        estimates: bus.estimate.passive()?,
        commands: bus.command.input()?,
    };
    Ok((clock, (inputs, bus.hello.input()?)))
}

/// Starts every role's process, each start an event of the flight.
fn spawn_all(
    launcher: &mut launch::Launcher<'_>,
    commands: &[(Role, Vec<String>)],
    flight: &mut Flight<'_>,
) -> Result<(), SetupError> {
    for (role, command) in commands {
        let p = launcher.spawn(*role, command, false)?;
        flight.event(Event {
            t_ns: 0,
            tick: 0,
            level: Level::Info,
            source: role.name().into(),
            message: format!("started (pid {}): {}", p.child.id(), command.join(" ")),
        });
        launcher.procs.push(p);
    }
    Ok(())
}

/// Starts the processes, waits for their hellos and runs the lockstep; `last` gets the last
/// tick each role published, however the run ends.
fn supervise(
    scenario: &Scenario,
    bus: &Bus,
    commands: &[(Role, Vec<String>)],
    launcher: &mut launch::Launcher<'_>,
    last: &mut LastTicks,
    flight: &mut Flight<'_>,
) -> Result<Report, SetupError> {
    let opts = launcher.opts;
    let (clock, ports) = open_ports(bus, opts)?;
    spawn_all(launcher, commands, flight)?;
    let mut driver = driver::Driver::new(scenario, opts, bus, clock, ports, launcher);
    // Start-up: every role says hello once all its ports are open.
    if let Some(reason) = driver.start(flight)? {
        let interrupted = opts.stop.interrupted.load(std::sync::atomic::Ordering::Relaxed);
        let status = if interrupted { Status::Interrupted } else { Status::Aborted };
        let ending = crate::flight::Ending { status, reason, lost: None };
        return Ok(crate::flight::end(&mut driver, flight, Some(ending)));
    }
    let report = crate::flight::fly(&mut driver, flight, &opts.stop);
    *last = driver.last_ticks();
    report
}
