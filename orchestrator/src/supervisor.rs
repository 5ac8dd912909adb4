//! The multi-process testbench: launch the role processes, run the clock, supervise, clean up.
//!
//! The orchestrator owns the clock. It publishes tick samples (clock, reference, disturbance) up
//! to `window_ticks` ahead of the last tick it has seen complete, so it is not a hop on the
//! critical path: the plant → estimator → controller → plant ring runs on its own, and the
//! orchestrator only gates how far it may run ahead of the recording. A tick is complete when
//! the orchestrator holds its state, measurement, estimate and command.

use std::collections::VecDeque;
use std::io::{BufRead, BufReader};
use std::os::unix::fs::PermissionsExt;
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use lockstep::samples::{
    CommandSample, EstimateSample, HelloSample, LAYOUT_VERSION, MeasurementSample, Sample, TickSample,
};
use lockstep::{Input, Output, Role, RuntimeError, WaitStrategy};
use record::HopTiming;

use crate::bus::{Bus, BusSettings};
use serde::Serialize;

use lockstep::faults::Link;
use lockstep::samples::{LinkId, Mode};

use crate::Observer;
use crate::scenario::{ComponentSpec, Loaded};
use crate::sim::{World, stand_in};
use crate::trace::{Recorder, TickRecord};
use record::{Event, Level};

/// How a run ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// Every tick ran.
    Completed,
    /// A component crashed, exited early, stalled or misbehaved.
    Aborted,
    /// SIGINT or SIGTERM.
    Interrupted,
    /// The vehicle was lost: its true state left `run.abort_if` (or was not finite).
    Diverged,
}

impl Status {
    /// The process exit code `quadbench run` ends with.
    pub fn exit_code(self) -> u8 {
        match self {
            Status::Completed => 0,
            Status::Aborted => 1,
            Status::Diverged => 3,
            Status::Interrupted => 130,
        }
    }
}

/// One component of a run, as reported in the summary.
#[derive(Clone, Debug, Serialize)]
pub struct ComponentReport {
    /// `plant`, `estimator` or `controller`.
    pub role: String,
    /// The command line it was started with.
    pub command: Vec<String>,
    /// Its process id.
    pub pid: u32,
    /// How it ended (`exit 0`, `signal 9 (SIGKILL)`, ...).
    pub exit: String,
    /// The last tick whose output it published, if any.
    pub last_tick: Option<u64>,
    /// Where its stdout and stderr went.
    pub log: PathBuf,
    /// Its peak resident set size (VmHWM), KiB, read just before the end of the run.
    pub peak_rss_kib: Option<u64>,
    /// How often it was restarted after a scheduled crash.
    pub restarts: u32,
}

/// Peak resident set size (VmHWM) of a live process, KiB.
pub fn peak_rss_kib(pid: u32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
}

/// What a supervised run produced.
pub struct Report {
    /// How it ended.
    pub status: Status,
    /// Why it ended early, naming the role and the tick.
    pub reason: Option<String>,
    /// Ticks completed (recorded).
    pub ticks: u64,
    /// Wall time from the first tick to the last, s.
    pub wall_time_s: f64,
    /// Digest and metrics of the recorded ticks.
    pub recorder: Recorder,
    /// The components.
    pub components: Vec<ComponentReport>,
    /// Real-time mode only: deadline misses and tick latency percentiles.
    pub realtime: Option<RealtimeStats>,
    /// Ticks each kind of fault affected.
    pub fault_counts: std::collections::BTreeMap<String, u64>,
    /// Where and why the vehicle was lost, for a `diverged` run.
    pub lost: Option<crate::envelope::Lost>,
}

/// How a real-time (paced) run kept its deadlines.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct RealtimeStats {
    /// Wall-clock pace: 1.0 is real time.
    pub factor: f64,
    /// Ticks not complete (command published) when the next tick was due.
    pub deadline_misses: u64,
    /// Median tick latency (plant start → command published), µs.
    pub p50_us: f64,
    /// 99th percentile, µs.
    pub p99_us: f64,
    /// 99.9th percentile, µs.
    pub p999_us: f64,
    /// Worst, µs.
    pub max_us: f64,
}

impl RealtimeStats {
    fn fill_percentiles(&mut self, latencies_ns: &mut [u64]) {
        if latencies_ns.is_empty() {
            return;
        }
        latencies_ns.sort_unstable();
        let at = |q: f64| latencies_ns[((latencies_ns.len() - 1) as f64 * q).round() as usize] as f64 * 1e-3;
        self.p50_us = at(0.5);
        self.p99_us = at(0.99);
        self.p999_us = at(0.999);
        self.max_us = at(1.0);
    }
}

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
    /// Set by a SIGINT/SIGTERM handler: stop the run, clean up, report.
    pub interrupted: &'a AtomicBool,
    /// How every process of the run waits for its inputs.
    pub wait: WaitStrategy,
    /// Pace the clock to the wall clock at this factor (1.0 = real time); `None`: as fast as possible.
    pub realtime: Option<f64>,
}

/// The command line of one role: the built-in, or the scenario's, resolved and checked.
pub fn resolve_command(loaded: &Loaded, role: Role, builtin_exe: &Path) -> Result<Vec<String>, SetupError> {
    let spec: &ComponentSpec = match role {
        Role::Plant => &loaded.scenario.components.plant,
        Role::Estimator => &loaded.scenario.components.estimator,
        Role::Controller => &loaded.scenario.components.controller,
    };
    let Some(command) = &spec.command else {
        return Ok(vec![builtin_exe.display().to_string(), "component".into(), role.name().into()]);
    };
    let err = |reason: String| SetupError::Command { origin: loaded.origin.clone(), role, reason };
    let program = &command[0];
    let path = if program.contains('/') {
        let p = Path::new(program);
        if p.is_absolute() { p.to_path_buf() } else { loaded.base_dir.join(p) }
    } else {
        std::env::var_os("PATH")
            .and_then(|paths| std::env::split_paths(&paths).map(|d| d.join(program)).find(|p| p.is_file()))
            .ok_or_else(|| err(format!("`{program}` is not in PATH")))?
    };
    let meta = std::fs::metadata(&path).map_err(|e| err(format!("`{}`: {e}", path.display())))?;
    if !meta.is_file() || meta.permissions().mode() & 0o111 == 0 {
        return Err(err(format!("`{}` is not an executable file", path.display())));
    }
    let mut resolved = vec![path.display().to_string()];
    resolved.extend(command[1..].iter().cloned());
    if is_python(&path) {
        check_python(&mut resolved, &loaded.base_dir).map_err(err)?;
    }
    Ok(resolved)
}

/// Whether a component's program is a Python interpreter (`python`, `python3`, `python3.11`).
fn is_python(program: &Path) -> bool {
    program
        .file_name()
        .and_then(|n| n.to_str())
        .is_some_and(|n| n.strip_prefix("python").is_some_and(|v| v.chars().all(|c| c.is_ascii_digit() || c == '.')))
}

/// A Python component, checked before anything starts: its script (the first `.py` argument,
/// relative to the scenario file's folder) exists, the interpreter runs, the `quadbench`
/// package is installed for it, and every module the script imports can be found.
fn check_python(command: &mut [String], base_dir: &Path) -> Result<(), String> {
    let script = command[1..].iter_mut().find(|a| !a.starts_with('-') && a.ends_with(".py"));
    let script = match script {
        Some(arg) => {
            let p = Path::new(arg.as_str());
            let p = if p.is_absolute() { p.to_path_buf() } else { base_dir.join(p) };
            if !p.is_file() {
                return Err(format!("the Python script `{}` does not exist", p.display()));
            }
            *arg = p.display().to_string();
            Some(p)
        }
        None => None,
    };
    let mut check = Command::new(&command[0]);
    match &script {
        Some(script) => check.args(["-m", "quadbench.check"]).arg(script),
        None => check.args(["-c", "import quadbench"]),
    };
    let out = check
        .stdin(Stdio::null())
        .output()
        .map_err(|e| format!("cannot run the Python interpreter `{}`: {e}", command[0]))?;
    if out.status.success() {
        return Ok(());
    }
    let stderr = String::from_utf8_lossy(&out.stderr);
    if stderr.contains("No module named quadbench") || stderr.contains("No module named 'quadbench'") {
        return Err(format!(
            "the `quadbench` Python package is not installed for `{}` (pip install ./python from the repository)",
            command[0]
        ));
    }
    Err(stderr.trim().lines().last().unwrap_or("the Python check failed").to_string())
}

struct Proc {
    role: Role,
    command: Vec<String>,
    child: Child,
    exit: Option<ExitStatus>,
    log: PathBuf,
    peak_rss_kib: Option<u64>,
    /// Restarts after scheduled crashes.
    restarts: u32,
}

/// The clock as the orchestrator publishes it: the world, the ticks in the window (each with
/// its wall-clock publication time, for the hop timing), real-time pacing.
struct ClockOut {
    world: World,
    clock: Output<TickSample>,
    published: u64,
    in_flight: Vec<(TickSample, u64)>,
    total: u64,
    started: Instant,
    paced_period_ns: Option<f64>,
}

impl ClockOut {
    /// When tick `k` is due (wall time since the start), in real-time mode.
    fn due(&self, k: u64) -> Option<Duration> {
        self.paced_period_ns.map(|p| Duration::from_nanos((k as f64 * p) as u64))
    }

    /// Tick `k` as published (it must be in the window).
    fn get(&self, k: u64) -> &(TickSample, u64) {
        &self.in_flight[k as usize % self.in_flight.len()]
    }

    /// Publishes ticks up to (not including) `upto`, as far as pacing allows; fault events go
    /// to the observer as their tick is published.
    fn publish_upto(&mut self, upto: u64, observer: &mut dyn Observer) -> Result<(), RuntimeError> {
        while self.published < upto.min(self.total) {
            if self.due(self.published).is_some_and(|d| self.started.elapsed() < d) {
                break;
            }
            let tick = self.world.tick(self.published);
            for event in self.world.take_events() {
                observer.event(event);
            }
            let n = self.in_flight.len();
            self.in_flight[self.published as usize % n] = (tick, lockstep::samples::wall_ns());
            self.clock.publish(&tick)?;
            self.published += 1;
        }
        Ok(())
    }
}

/// Waits until each of `roles` has said hello; the reason to abort if one cannot.
fn await_hellos(
    hello: &mut Input<HelloSample>,
    procs: &mut [Proc],
    roles: &[Role],
    timeout_s: f64,
    opts: &Options<'_>,
) -> Result<Option<String>, SetupError> {
    let deadline = Instant::now() + Duration::from_secs_f64(timeout_s);
    let mut greeted = [true; 3];
    for r in roles {
        greeted[*r as usize] = false;
    }
    while !greeted.iter().all(|g| *g) {
        if opts.interrupted.load(Ordering::Relaxed) {
            return Ok(Some("interrupted during start-up".into()));
        }
        while let Some(h) = hello.try_receive()? {
            let Some(role) = Role::from_index(h.role) else { continue };
            if h.layout_version != LAYOUT_VERSION {
                return Ok(Some(format!(
                    "{role} (pid {}) was built against sample layout v{}, this testbench speaks v{LAYOUT_VERSION}: rebuild it against the contract crate",
                    h.pid, h.layout_version
                )));
            }
            greeted[role as usize] = true;
        }
        if let Some(reason) = check_exits(procs, "before connecting", &LastTicks::default()) {
            return Ok(Some(reason));
        }
        if Instant::now() > deadline {
            let missing: Vec<&str> = Role::ALL.iter().filter(|r| !greeted[**r as usize]).map(|r| r.name()).collect();
            return Ok(Some(format!("start-up timeout: {} did not connect within {timeout_s} s", missing.join(", "))));
        }
        hello.wait_event(Duration::from_millis(20))?;
    }
    Ok(None)
}

fn describe_exit(status: &ExitStatus) -> String {
    match (status.code(), status.signal()) {
        (Some(code), _) => format!("exit {code}"),
        (None, Some(sig)) => format!("signal {sig} ({})", signal_name(sig)),
        _ => "unknown".into(),
    }
}

fn signal_name(sig: i32) -> &'static str {
    match sig {
        1 => "SIGHUP",
        2 => "SIGINT",
        4 => "SIGILL",
        6 => "SIGABRT",
        7 => "SIGBUS",
        8 => "SIGFPE",
        9 => "SIGKILL",
        11 => "SIGSEGV",
        13 => "SIGPIPE",
        15 => "SIGTERM",
        _ => "signal",
    }
}

fn log_tail(path: &Path, lines: usize) -> String {
    let Ok(file) = std::fs::File::open(path) else { return String::new() };
    let all: Vec<String> = BufReader::new(file).lines().map_while(Result::ok).collect();
    let start = all.len().saturating_sub(lines);
    all[start..].join("\n")
}

/// Pending samples of one topic, in tick order, until their tick completes.
struct Pending<T: Sample> {
    input: Input<T>,
    /// Samples with their publication time (wall clock, ns).
    queue: VecDeque<(T, u64)>,
    last_tick: Option<u64>,
}

impl<T: Sample> Pending<T> {
    fn new(input: Input<T>, capacity: usize) -> Self {
        Self { input, queue: VecDeque::with_capacity(capacity), last_tick: None }
    }

    fn drain(&mut self) -> Result<bool, RuntimeError> {
        let mut any = false;
        while let Some((s, stamp)) = self.input.try_receive_stamped()? {
            self.last_tick = Some(s.tick());
            self.queue.push_back((s, stamp));
            any = true;
        }
        Ok(any)
    }

    /// Pops the sample of tick `k` if it is at the front; drops older ones.
    fn take(&mut self, k: u64) -> Option<(T, u64)> {
        while let Some((front, _)) = self.queue.front() {
            if front.tick() < k {
                self.queue.pop_front();
            } else {
                break;
            }
        }
        match self.queue.front() {
            Some((front, _)) if front.tick() == k => self.queue.pop_front(),
            _ => None,
        }
    }

    fn has(&self, k: u64) -> bool {
        self.queue.iter().any(|(s, _)| s.tick() == k)
    }
}

/// Runs a scenario with each role in its own process. The observer sees every completed tick in
/// order, the run's events, and the progress now and then.
pub fn run(loaded: &Loaded, opts: &Options<'_>, observer: &mut dyn Observer) -> Result<Report, SetupError> {
    let scenario = &loaded.scenario;
    // Everything that can be checked is checked before anything starts.
    let commands: Vec<(Role, Vec<String>)> = Role::ALL
        .iter()
        .map(|&role| resolve_command(loaded, role, opts.builtin_exe).map(|c| (role, c)))
        .collect::<Result<_, _>>()?;
    let io = |path: &Path, e: std::io::Error| SetupError::Io { path: path.to_path_buf(), reason: e.to_string() };
    let scenario_path = opts.run_dir.join("scenario.toml");
    std::fs::write(&scenario_path, scenario.to_toml()).map_err(|e| io(&scenario_path, e))?;
    let log_dir = opts.run_dir.join("logs");
    std::fs::create_dir_all(&log_dir).map_err(|e| io(&log_dir, e))?;
    // Each role is handed its own parameter table, not the scenario.
    let params_dir = opts.run_dir.join("params");
    std::fs::create_dir_all(&params_dir).map_err(|e| io(&params_dir, e))?;
    for role in Role::ALL {
        let path = params_dir.join(format!("{}.toml", role.name()));
        std::fs::write(&path, scenario.role_params(role).to_toml()).map_err(|e| io(&path, e))?;
    }

    let prefix = crate::bus::unique_prefix();
    let window = scenario.run.window_ticks as usize;
    let settings = BusSettings { window_ticks: window, ..BusSettings::default() };
    let bus = Bus::create(&prefix, settings)?;
    crate::bus::sweep_dead_runs(&bus.config);

    let mut procs: Vec<Proc> = Vec::new();
    let last_seen = std::cell::Cell::new([None::<u64>; 3]);
    let outcome = (|| -> Result<Report, SetupError> {
        let mut clock = bus.tick.output()?;
        clock.set_wait(opts.wait);
        let cap = settings.buffer_size();
        // Only the command (the last hop of a tick) wakes the orchestrator; the other topics are
        // polled, so their producers spend no notify on the orchestrator.
        let mut states = Pending::new(bus.state.passive()?, cap);
        let mut measurements = Pending::new(bus.measurement.passive()?, cap);
        let mut estimates = Pending::new(bus.estimate.passive()?, cap);
        let mut commands_in = Pending::new(bus.command.input()?, cap);
        let mut hello = bus.hello.input()?;

        let spawn = |role: Role, command: &[String], restart: bool| -> Result<Proc, SetupError> {
            let log = log_dir.join(format!("{}.log", role.name()));
            // A restarted process appends to the log of the one it replaces.
            let out = std::fs::OpenOptions::new()
                .create(true)
                .write(true)
                .append(restart)
                .truncate(!restart)
                .open(&log)
                .map_err(|e| io(&log, e))?;
            let err = out.try_clone().map_err(|e| io(&log, e))?;
            let child = Command::new(&command[0])
                .args(&command[1..])
                .env(lockstep::ENV_PREFIX, &prefix)
                .env(lockstep::ENV_ROLE, role.name())
                .env(lockstep::ENV_PARAMS, params_dir.join(format!("{}.toml", role.name())))
                .env(lockstep::ENV_RUN_DIR, opts.run_dir)
                .env(lockstep::ENV_WAIT, opts.wait.name())
                .stdin(Stdio::null())
                .stdout(out)
                .stderr(err)
                // Own process group: a Ctrl-C in the terminal reaches only the orchestrator,
                // which then stops the components in order.
                .process_group(0)
                .spawn()
                .map_err(|e| SetupError::Command {
                    origin: loaded.origin.clone(),
                    role,
                    reason: format!("cannot start `{}`: {e}", command[0]),
                })?;
            if opts.verbose {
                eprintln!("started {role} (pid {}): {}", child.id(), command.join(" "));
            }
            Ok(Proc { role, command: command.to_vec(), child, exit: None, log, peak_rss_kib: None, restarts: 0 })
        };
        for (role, command) in &commands {
            let p = spawn(*role, command, false)?;
            observer.event(Event {
                t_ns: 0,
                tick: 0,
                level: Level::Info,
                source: role.name().into(),
                message: format!("started (pid {}): {}", p.child.id(), command.join(" ")),
            });
            procs.push(p);
        }

        let mut recorder = Recorder::new(scenario.settle_window_s());
        let total = scenario.ticks();
        let abort = |status: Status, reason: String, recorder: Recorder, ticks: u64, wall: f64| Report {
            status,
            reason: Some(reason),
            ticks,
            wall_time_s: wall,
            recorder,
            components: Vec::new(),
            realtime: None,
            fault_counts: Default::default(),
            lost: None,
        };

        // Start-up: every role says hello once all its ports are open.
        if let Some(reason) = await_hellos(&mut hello, &mut procs, &Role::ALL, scenario.run.startup_timeout_s, opts)? {
            let status = if opts.interrupted.load(Ordering::Relaxed) { Status::Interrupted } else { Status::Aborted };
            return Ok(abort(status, reason, recorder, 0, 0.0));
        }

        let started = Instant::now();
        let mut started_wall_ns = lockstep::samples::wall_ns();
        // Real-time mode: tick k is due at start + k·T/factor of wall time.
        let paced_period_ns = opts.realtime.map(|factor| scenario.period_ns() as f64 / factor);
        let mut out = ClockOut {
            world: World::new(scenario),
            clock,
            published: 0,
            in_flight: vec![(TickSample::default(), 0u64); window + 1],
            total,
            started,
            paced_period_ns,
        };
        // Crashes: the clock stops at each kill and restart tick until the orchestrator has
        // carried it out, so simulated time does not advance while a process restarts.
        let mut barriers: Vec<(u64, Role, bool)> = out
            .world
            .crashes()
            .iter()
            .flat_map(|c| [(c.at_tick, c.role, false), (c.restart_tick, c.role, true)])
            .filter(|(k, _, _)| *k < total)
            .collect();
        barriers.sort_by_key(|(k, _, restart)| (*k, !*restart));
        let mut barrier = 0usize;
        let limit = |next: u64, barrier: usize| {
            let upto = next + window as u64;
            barriers.get(barrier).map_or(upto, |(b, _, _)| upto.min(*b))
        };
        out.publish_upto(limit(0, barrier), observer)?;
        // The measurement as the estimator receives it (link and sensor faults applied): what
        // the record holds. Same code, same samples, same directives as the estimator's end.
        let mut record_link = Link::<MeasurementSample>::new();
        let mut last_outputs: Option<(EstimateSample, CommandSample)> = None;
        let mut realtime = paced_period_ns.map(|_| RealtimeStats::default());
        // Preallocated: no allocation on the per-tick path of a paced run.
        let mut tick_latencies_ns: Vec<u64> =
            Vec::with_capacity(if paced_period_ns.is_some() { total as usize } else { 0 });
        let mut previous_command_ns = 0u64;
        let watchdog = Duration::from_secs_f64(scenario.run.watchdog_s);
        let mut last_progress = Instant::now();
        let mut last_check = Instant::now();
        let mut next = 0u64;
        while next < total {
            if opts.interrupted.load(Ordering::Relaxed) {
                let reason = format!("interrupted (SIGINT/SIGTERM) after tick {}", next.saturating_sub(1));
                return Ok(abort(Status::Interrupted, reason, recorder, next, started.elapsed().as_secs_f64()));
            }
            // A kill or restart due now: every earlier tick is complete, none later published.
            while let Some(&(b, role, restart)) = barriers.get(barrier)
                && b == next
            {
                let paused = Instant::now();
                let p = procs
                    .iter_mut()
                    .find(|p| p.role == role)
                    .ok_or(SetupError::Io { path: log_dir.clone(), reason: format!("no process for {role}") })?;
                let t_ns = next * scenario.period_ns();
                let crash_event = |message: String| Event {
                    t_ns,
                    tick: next,
                    level: Level::Warning,
                    source: role.name().into(),
                    message,
                };
                if restart {
                    let old_pid = p.child.id();
                    let restarts = p.restarts + 1;
                    *p = spawn(role, &p.command.clone(), true)?;
                    p.restarts = restarts;
                    observer.event(crash_event(format!("restarted cold (pid {}, was {old_pid})", p.child.id())));
                    if let Some(reason) =
                        await_hellos(&mut hello, &mut procs, &[role], scenario.run.startup_timeout_s, opts)?
                    {
                        let reason = format!("restart of {role} at tick {next}: {reason}");
                        return Ok(abort(Status::Aborted, reason, recorder, next, started.elapsed().as_secs_f64()));
                    }
                    if role == Role::Estimator {
                        record_link = Link::new();
                    }
                } else {
                    let _ = p.child.kill();
                    p.exit = p.child.wait().ok();
                    // Its ports are dead: free them for the process that replaces it.
                    crate::bus::cleanup_dead_nodes(&bus.config);
                    observer.event(crash_event(format!("killed (pid {}) by a scheduled crash", p.child.id())));
                }
                barrier += 1;
                last_progress = Instant::now();
                // The clock stood still meanwhile: a paced run resumes its schedule from here.
                let pause = paused.elapsed();
                out.started += pause;
                started_wall_ns += pause.as_nanos() as u64;
            }
            out.publish_upto(limit(next, barrier), observer)?;
            states.drain()?;
            measurements.drain()?;
            estimates.drain()?;
            commands_in.drain()?;
            let before = next;
            while next < total && next < out.published {
                let (tick, tick_ns) = *out.get(next);
                let estimator_down = lockstep::faults::down(&tick, Role::Estimator);
                let controller_down = lockstep::faults::down(&tick, Role::Controller);
                if !(states.has(next)
                    && measurements.has(next)
                    && (estimator_down || estimates.has(next))
                    && (controller_down || commands_in.has(next)))
                {
                    break;
                }
                let (Some((state, _)), Some((published_measurement, measurement_ns))) =
                    (states.take(next), measurements.take(next))
                else {
                    break;
                };
                record_link.push(published_measurement);
                let Ok(measurement) =
                    record_link.resolve(next, tick.faults.link(LinkId::Measurement), &tick.faults.sensor)
                else {
                    let reason = format!("plant->estimator: the measurement needed at tick {next} was lost");
                    return Ok(abort(Status::Aborted, reason, recorder, next, started.elapsed().as_secs_f64()));
                };
                let (estimate, estimate_ns) = if estimator_down {
                    (stand_in(last_outputs.as_ref().map(|l| &l.0), next, false), measurement_ns)
                } else {
                    match estimates.take(next) {
                        Some(e) => e,
                        None => break,
                    }
                };
                let (command, command_ns) = if controller_down {
                    let cut = tick.faults.link(LinkId::Command).mode() == Some(Mode::Cut);
                    (stand_in(last_outputs.as_ref().map(|l| &l.1), next, cut), estimate_ns)
                } else {
                    match commands_in.take(next) {
                        Some(c) => c,
                        None => break,
                    }
                };
                last_outputs = Some((estimate, command));
                let start_ns = tick_ns.max(previous_command_ns);
                previous_command_ns = command_ns;
                let timing = HopTiming::from_stamps(start_ns, measurement_ns, estimate_ns, command_ns);
                if let (Some(stats), Some(p)) = (realtime.as_mut(), paced_period_ns) {
                    // A deadline miss: the tick is not complete when the next one is due.
                    let next_due_ns = started_wall_ns + ((next + 1) as f64 * p) as u64;
                    if command_ns > next_due_ns {
                        stats.deadline_misses += 1;
                    }
                    tick_latencies_ns.push(timing.tick_ns);
                }
                let record = TickRecord { tick, state, measurement, estimate, command, timing };
                recorder.record(&record);
                observer.tick(&record);
                next += 1;
                if let Some(lost) = scenario.run.abort_if.check(&record) {
                    let wall = started.elapsed().as_secs_f64();
                    let mut report = abort(Status::Diverged, lost.to_string(), recorder, next, wall);
                    report.fault_counts = out.world.fault_counts();
                    report.lost = Some(lost);
                    return Ok(report);
                }
                if next.is_multiple_of(1000) {
                    observer.progress(next);
                }
            }
            let published_before = out.published;
            out.publish_upto(limit(next, barrier), observer)?;
            if next > before {
                last_seen.set([states.last_tick, estimates.last_tick, commands_in.last_tick]);
                last_progress = Instant::now();
                continue;
            }
            if out.published > published_before {
                continue;
            }
            // Real-time mode paces with the high-resolution timer (an event wait's timeout has
            // scheduler-tick granularity, 4 ms here): sleep until shortly before the next tick is
            // due, then yield until it is.
            if let Some(d) = out.due(out.published).filter(|_| out.published < limit(next, barrier).min(total)) {
                let until = d.saturating_sub(started.elapsed());
                if until > REALTIME_SPIN {
                    std::thread::sleep(until - REALTIME_SPIN);
                } else {
                    std::thread::yield_now();
                }
                continue;
            }
            let max_wait = Duration::from_millis(20);
            let last = LastTicks {
                plant: states.last_tick,
                estimator: estimates.last_tick,
                controller: commands_in.last_tick,
            };
            last_seen.set([last.plant, last.estimator, last.controller]);
            // No command comes while the controller is down: poll instead of waiting for one.
            let controller_down = next < out.published && lockstep::faults::down(&out.get(next).0, Role::Controller);
            let woken = match opts.wait {
                _ if controller_down => {
                    std::thread::yield_now();
                    false
                }
                WaitStrategy::Block => commands_in.input.wait_event(max_wait)?,
                WaitStrategy::Spin => {
                    std::thread::yield_now();
                    false
                }
                WaitStrategy::Hybrid { spin } => {
                    if last_progress.elapsed() < spin {
                        std::thread::yield_now();
                        false
                    } else {
                        commands_in.input.wait_event(max_wait)?
                    }
                }
            };
            // Child exits and the watchdog are checked at most every 20 ms of no progress.
            if !woken
                && last_progress.elapsed() > Duration::from_millis(20)
                && last_check.elapsed() > Duration::from_millis(20)
            {
                last_check = Instant::now();
                if let Some(reason) = check_exits(&mut procs, "mid-run", &last) {
                    return Ok(abort(Status::Aborted, reason, recorder, next, started.elapsed().as_secs_f64()));
                }
                if last_progress.elapsed() > watchdog {
                    let stalled = if !measurements.has(next) {
                        Role::Plant
                    } else if !estimates.has(next) {
                        Role::Estimator
                    } else {
                        Role::Controller
                    };
                    let reason = format!(
                        "watchdog: {stalled} produced nothing for tick {next} within {} s (wall); last tick it completed: {}",
                        scenario.run.watchdog_s,
                        last.of(stalled).map_or("none".into(), |k| k.to_string())
                    );
                    return Ok(abort(Status::Aborted, reason, recorder, next, started.elapsed().as_secs_f64()));
                }
            }
        }
        observer.progress(next);
        for p in procs.iter_mut() {
            p.peak_rss_kib = peak_rss_kib(p.child.id());
        }
        // The end-of-run marker: every component leaves its loop and exits 0.
        out.clock.publish(&out.world.stop(total))?;
        if let Some(stats) = realtime.as_mut() {
            stats.factor = opts.realtime.unwrap_or(1.0);
            stats.fill_percentiles(&mut tick_latencies_ns);
        }
        Ok(Report {
            status: Status::Completed,
            reason: None,
            ticks: next,
            wall_time_s: started.elapsed().as_secs_f64(),
            recorder,
            components: Vec::new(),
            realtime,
            fault_counts: out.world.fault_counts(),
            lost: None,
        })
    })();

    // Shut down: healthy components exit on STOP; whoever is still running after the grace
    // period is killed. Then nothing of the run may remain in shared memory.
    let grace = if matches!(&outcome, Ok(r) if r.status == Status::Completed) {
        Duration::from_secs(5)
    } else {
        Duration::from_millis(300)
    };
    if !matches!(&outcome, Ok(r) if r.status == Status::Completed)
        && let Ok(clock) = bus.tick.output()
    {
        let _ = clock.publish(&World::new(scenario).stop(u64::MAX));
    }
    let deadline = Instant::now() + grace;
    for p in procs.iter_mut() {
        while p.exit.is_none() {
            match p.child.try_wait() {
                Ok(Some(status)) => p.exit = Some(status),
                Ok(None) if Instant::now() < deadline => std::thread::sleep(Duration::from_millis(5)),
                _ => {
                    let _ = p.child.kill();
                    p.exit = p.child.wait().ok();
                }
            }
        }
    }
    bus.close();

    let mut report = outcome?;
    let period_ns = scenario.period_ns();
    let (level, message) = match report.status {
        Status::Completed => (Level::Info, format!("completed {} ticks", report.ticks)),
        Status::Aborted => (Level::Error, report.reason.clone().unwrap_or_default()),
        Status::Interrupted => (Level::Warning, report.reason.clone().unwrap_or_default()),
        Status::Diverged => (Level::Error, report.reason.clone().unwrap_or_default()),
    };
    observer.event(Event {
        t_ns: report.ticks * period_ns,
        tick: report.ticks,
        level,
        source: "orchestrator".into(),
        message,
    });
    let last = last_seen.get();
    report.components = procs
        .into_iter()
        .map(|p| ComponentReport {
            role: p.role.name().into(),
            command: p.command,
            pid: p.child.id(),
            exit: p.exit.as_ref().map_or("unknown".into(), describe_exit),
            last_tick: last[p.role as usize],
            log: p.log,
            peak_rss_kib: p.peak_rss_kib,
            restarts: p.restarts,
        })
        .collect();
    Ok(report)
}

/// In real-time mode, how long before a tick is due the orchestrator stops sleeping and yields.
const REALTIME_SPIN: Duration = Duration::from_micros(60);

/// The last tick each role published.
#[derive(Default)]
struct LastTicks {
    plant: Option<u64>,
    estimator: Option<u64>,
    controller: Option<u64>,
}

impl LastTicks {
    fn of(&self, role: Role) -> Option<u64> {
        match role {
            Role::Plant => self.plant,
            Role::Estimator => self.estimator,
            Role::Controller => self.controller,
        }
    }
}

/// If a component has exited, the message that ends the run.
fn check_exits(procs: &mut [Proc], when: &str, last: &LastTicks) -> Option<String> {
    for p in procs.iter_mut() {
        if p.exit.is_some() {
            continue;
        }
        if let Ok(Some(status)) = p.child.try_wait() {
            p.exit = Some(status);
            let tail = log_tail(&p.log, 5);
            let tick = last.of(p.role).map_or("none".to_string(), |k| k.to_string());
            let mut msg = format!(
                "{} (pid {}) {} {when}; last tick it completed: {tick}",
                p.role,
                p.child.id(),
                match (status.code(), status.signal()) {
                    (Some(code), _) => format!("exited with status {code}"),
                    (None, Some(sig)) => format!("was killed by signal {sig} ({})", signal_name(sig)),
                    _ => "ended".to_string(),
                }
            );
            if !tail.is_empty() {
                msg.push_str(&format!("\n  its log ({}):\n    {}", p.log.display(), tail.replace('\n', "\n    ")));
            }
            return Some(msg);
        }
    }
    None
}
