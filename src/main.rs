//! `quadbench`: the testbench's one command line.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use lockstep::Role;
use orchestrator::scenario::{self, Loaded};
use orchestrator::summary::Summary;
use orchestrator::supervisor::{self, Status};
use orchestrator::trace::Recorder;
use orchestrator::{sim, trace};

mod bench;
mod host;
mod progress;
mod recordings;
mod ring;
mod sched;

#[derive(Parser)]
#[command(
    name = "quadbench",
    version,
    about = "Deterministic multi-process testbench for quadrotor flight controllers"
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Cmd>,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run a scenario (a built-in name or a TOML file); default: the paper's headline case.
    Run {
        /// Built-in scenario name or path to a scenario file.
        scenario: Option<String>,
        /// Output folder (default: recordings/<scenario>-<UTC time>/).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Override a scenario value with a dotted key, e.g. `--set duration_s=600`.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
        /// Run plant, estimator and controller in this process (the reference loop).
        #[arg(long)]
        inprocess: bool,
        /// Print each component's pid and command line.
        #[arg(short, long)]
        verbose: bool,
        /// Write no MCAP and no .rrd (summary.json only).
        #[arg(long)]
        no_record: bool,
        /// Pace the clock to the wall clock (HIL mode); the factor scales it (1 = real time, 2 = twice as fast).
        #[arg(long, value_name = "FACTOR", num_args = 0..=1, default_missing_value = "1.0")]
        realtime: Option<f64>,
        /// How processes wait: block, spin, hybrid or hybrid:<µs> (overrides run.wait).
        #[arg(long)]
        wait: Option<String>,
        /// Run every process under SCHED_FIFO at this priority (needs root or CAP_SYS_NICE).
        #[arg(long, value_name = "PRIORITY", num_args = 0..=1, default_missing_value = "10")]
        sched_fifo: Option<i32>,
    },
    /// Rebuild the Rerun .rrd of a run from its MCAP alone.
    ExportRrd {
        /// The MCAP trace.
        mcap: PathBuf,
        /// Where to write the .rrd (default: next to the MCAP, same name).
        #[arg(short, long)]
        output: Option<PathBuf>,
    },
    /// Print a trace's metadata and the same metrics as summary.json, recomputed from the MCAP.
    Inspect {
        /// The MCAP trace.
        mcap: PathBuf,
    },
    /// Measure throughput side by side (in-process vs testbench, recording on vs off).
    Bench {
        /// Scenario to run.
        #[arg(long, default_value = scenario::DEFAULT_SCENARIO)]
        scenario: String,
        /// Ticks per measured run.
        #[arg(long, default_value_t = 40_000)]
        ticks: u64,
        /// Runs per configuration (the best is reported).
        #[arg(long, default_value_t = 3)]
        repeat: u32,
    },
    /// One member of the bare iceoryx2 ring that `bench` measures against (internal).
    #[command(hide = true)]
    RingMember {
        #[arg(long)]
        prefix: String,
        #[arg(long)]
        index: usize,
        #[arg(long)]
        members: usize,
        #[arg(long)]
        cycles: u64,
        #[arg(long)]
        wait: String,
    },
    /// List the built-in scenarios.
    Scenarios,
    /// Print every wire sample's layout (type name, size, each field's offset and type) as JSON.
    Layouts,
    /// Validate a scenario file (or built-in name) without running it.
    Check {
        /// Path to a scenario file, or a built-in name.
        file: String,
        /// Overrides to validate along.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
    },
    /// Run scenarios in-process and print their metrics as a Markdown table.
    Compare {
        /// Scenarios (default: the paper's three cases).
        scenarios: Vec<String>,
    },
    /// Fly a scenario in-process under one fault at a time and print the table (Markdown).
    Sweep {
        /// The scenario (default: the paper's headline case).
        #[arg(default_value = scenario::DEFAULT_SCENARIO)]
        scenario: String,
        /// Overrides (`--set duration_s=25`).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
    },
    /// Run one built-in component (started by `quadbench run`; see README for the contract).
    Component {
        /// `plant`, `estimator` or `controller`.
        role: String,
        /// Estimator only: override the scenario's differentiator (`smf` or `levant`).
        #[arg(long)]
        differentiator: Option<String>,
        /// Estimator only, with `--differentiator levant`: the Lipschitz bound L.
        #[arg(long)]
        lipschitz: Option<f64>,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match dispatch(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn dispatch(cli: Cli) -> Result<ExitCode> {
    let default_run = Cmd::Run {
        scenario: None,
        out: None,
        sets: Vec::new(),
        inprocess: false,
        verbose: false,
        no_record: false,
        realtime: None,
        wait: None,
        sched_fifo: None,
    };
    match cli.command.unwrap_or(default_run) {
        Cmd::Run { scenario, out, mut sets, inprocess, verbose, no_record, realtime, wait, sched_fifo } => {
            if let Some(priority) = sched_fifo {
                // Before any thread or process exists, so that all of them inherit it.
                sched::set_fifo(priority)?;
            }
            if let Some(w) = wait {
                sets.push(format!("run.wait=\"{w}\""));
            }
            if let Some(f) = realtime
                && !(f.is_finite() && f > 0.0)
            {
                bail!("--realtime: the factor must be positive, got {f}");
            }
            if inprocess && realtime.is_some() {
                bail!("--realtime paces the multi-process testbench; it cannot be combined with --inprocess");
            }
            run(
                scenario.as_deref().unwrap_or(scenario::DEFAULT_SCENARIO),
                out,
                &sets,
                RunFlags { inprocess, verbose, record: !no_record, realtime, sched_fifo },
            )
        }
        Cmd::ExportRrd { mcap, output } => recordings::export_rrd(&mcap, output),
        Cmd::Inspect { mcap } => recordings::inspect(&mcap),
        Cmd::Bench { scenario, ticks, repeat } => bench::run(&scenario, ticks, repeat),
        Cmd::RingMember { prefix, index, members, cycles, wait } => {
            let wait = lockstep::WaitStrategy::parse(&wait).context("bad --wait")?;
            let rate = ring::member(&prefix, index, members, cycles, wait)?;
            if index == 0 {
                println!("cycles_per_s {rate}");
            }
            Ok(ExitCode::SUCCESS)
        }
        Cmd::Layouts => {
            println!("{}", serde_json::to_string_pretty(&lockstep::layout::all())?);
            Ok(ExitCode::SUCCESS)
        }
        Cmd::Scenarios => {
            for (name, src) in scenario::BUILTIN {
                let description = scenario::parse(name, src).map(|s| s.description).unwrap_or_default();
                println!("{name:<16} {description}");
            }
            Ok(ExitCode::SUCCESS)
        }
        Cmd::Check { file, sets } => {
            let loaded = scenario::load(&file, &sets)?;
            for role in Role::ALL {
                supervisor::resolve_command(&loaded, role, Path::new("quadbench"))?;
            }
            let s = &loaded.scenario;
            println!("{}: ok ({} ticks at {} Hz)", loaded.origin, s.ticks(), s.rate_hz);
            for (i, f) in s.faults.iter().enumerate() {
                println!("  faults[{i}]: {}", f.describe(s.rate_hz));
            }
            Ok(ExitCode::SUCCESS)
        }
        Cmd::Compare { scenarios } => compare(&scenarios),
        Cmd::Sweep { scenario, sets } => sweep(&scenario, &sets),
        Cmd::Component { role, differentiator, lipschitz } => component(&role, differentiator.as_deref(), lipschitz),
    }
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

fn run_dir(out: Option<PathBuf>, name: &str) -> Result<PathBuf> {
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

struct RunFlags {
    inprocess: bool,
    verbose: bool,
    record: bool,
    realtime: Option<f64>,
    sched_fifo: Option<i32>,
}

/// Feeds the run's ticks and events to the recording and the progress bar.
struct RunObserver<'a> {
    recording: Option<&'a recording::Recording>,
    bar: progress::Bar,
    error: Option<recording::RecordingError>,
    ticks: u64,
    /// Fault and restart events for the summary (the first [`MAX_SUMMARY_EVENTS`]).
    fault_events: Vec<String>,
    fault_events_total: u64,
}

/// The summary lists this many fault events at most; the recordings have all of them.
const MAX_SUMMARY_EVENTS: usize = 1000;

impl orchestrator::Observer for RunObserver<'_> {
    fn tick(&mut self, record: &trace::TickRecord) {
        self.ticks += 1;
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

fn run(name: &str, out: Option<PathBuf>, sets: &[String], flags: RunFlags) -> Result<ExitCode> {
    let loaded = scenario::load(name, sets)?;
    let exe = std::env::current_exe().context("cannot find the quadbench executable")?;
    // Bad component commands are reported before anything is created or started.
    let commands: Vec<(Role, Vec<String>)> = if flags.inprocess {
        Vec::new()
    } else {
        Role::ALL
            .iter()
            .map(|&r| supervisor::resolve_command(&loaded, r, &exe).map(|c| (r, c)))
            .collect::<Result<_, _>>()?
    };
    let dir = run_dir(out, &loaded.scenario.name)?;
    let s = &loaded.scenario;
    if s.estimator.kind == estimator::EstimatorKind::Observer
        && let Some(t) = s.estimator.observer.controller_tuning()
    {
        // The preset overrides the scenario's controller gains: say so before the run.
        println!(
            "observer preset for σ = {:e} m: controller.switching_gain = {:.3}, controller.z.rho = {}, \
             controller.z.switching_gain = {} (estimator.observer.tune_controller = false keeps your own)",
            s.estimator.observer.noise_std_m, t.switching_gain, t.z_rho, t.z_switching_gain
        );
    }
    let interrupted = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(signal, Arc::clone(&interrupted)).context("cannot install signal handler")?;
    }
    let mode = if flags.inprocess { "inprocess" } else { "multiprocess" };
    let recording = if flags.record {
        let mut config = recordings::config(&loaded, &dir, mode, &commands);
        // A paced run leaves the cores mostly idle: the writer takes only that idle time, so a
        // writer burst never delays a tick. As fast as possible, it must keep up instead.
        config.background = flags.realtime.is_some();
        Some(recording::Recording::start(config)?)
    } else {
        None
    };
    let mut observer = RunObserver {
        recording: recording.as_ref(),
        bar: progress::Bar::new(loaded.scenario.ticks()),
        error: None,
        ticks: 0,
        fault_events: Vec::new(),
        fault_events_total: 0,
    };
    let steal_before = host::steal_ticks();
    let mut summary = if flags.inprocess {
        run_inprocess(&loaded, &interrupted, &mut observer)?
    } else {
        let opts = supervisor::Options {
            run_dir: &dir,
            builtin_exe: &exe,
            verbose: flags.verbose,
            interrupted: &interrupted,
            wait: loaded.scenario.run.wait_strategy(),
            realtime: flags.realtime,
        };
        let report = supervisor::run(&loaded, &opts, &mut observer)?;
        let realtime = report.realtime;
        let mut summary = Summary::new(
            &loaded.scenario,
            &loaded.origin,
            mode,
            report.status,
            report.reason,
            &report.recorder,
            report.wall_time_s,
            report.components,
        );
        summary.realtime = realtime;
        summary.fault_counts = report.fault_counts;
        summary.lost = report.lost;
        summary.sched = flags.sched_fifo.map_or_else(|| "other".to_string(), |p| format!("fifo:{p}"));
        summary
    };
    observer.bar.finish();
    if let (Some(before), Some(after)) = (steal_before, host::steal_ticks()) {
        summary.cpu_steal_s = Some(host::ticks_to_s(after.saturating_sub(before)));
    }
    summary.fault_events = std::mem::take(&mut observer.fault_events);
    if observer.fault_events_total > MAX_SUMMARY_EVENTS as u64 {
        summary
            .fault_events
            .push(format!("... {} more in the recordings", observer.fault_events_total - MAX_SUMMARY_EVENTS as u64));
    }
    let recording_error = observer.error.take();
    drop(observer);
    if let Some(r) = recording {
        let result: std::collections::BTreeMap<String, String> = [
            (
                "status",
                serde_json::to_value(summary.status).map(|v| v.as_str().unwrap_or("").to_string()).unwrap_or_default(),
            ),
            ("reason", summary.reason.clone().unwrap_or_default()),
            ("ticks", summary.ticks.to_string()),
            ("wall_time_s", summary.wall_time_s.to_string()),
            ("ticks_per_s", summary.ticks_per_s.to_string()),
            ("trace_digest", summary.trace_digest.clone()),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect();
        let _ = r.metadata("quadbench.result", result);
        // Finalized whatever the run's outcome: summary section, CRCs, footer.
        match (r.finish(), recording_error) {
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
    summary.write(&dir).with_context(|| format!("cannot write {}/summary.json", dir.display()))?;
    print_summary(&summary, &dir);
    Ok(ExitCode::from(summary.status.exit_code()))
}

fn run_inprocess(loaded: &Loaded, interrupted: &AtomicBool, observer: &mut RunObserver<'_>) -> Result<Summary> {
    use orchestrator::Observer;
    let s = &loaded.scenario;
    let mut recorder = Recorder::new(s.settle_window_s());
    let started = Instant::now();
    struct Progress<'o, 'a>(&'o mut RunObserver<'a>);
    impl orchestrator::Observer for Progress<'_, '_> {
        fn tick(&mut self, record: &trace::TickRecord) {
            self.0.tick(record);
            if self.0.ticks.is_multiple_of(1000) {
                self.0.progress(self.0.ticks);
            }
        }
        fn event(&mut self, event: recording::Event) {
            self.0.event(event);
        }
    }
    let end = sim::run_until(s, &mut recorder, &mut Progress(observer), interrupted)?;
    let completed = end.completed;
    let k = observer.ticks;
    let wall = started.elapsed().as_secs_f64();
    let (status, reason, level) = match (&end.lost, completed) {
        (Some(lost), _) => (Status::Diverged, Some(lost.to_string()), recording::Level::Error),
        (None, true) => (Status::Completed, None, recording::Level::Info),
        (None, false) => (
            Status::Interrupted,
            Some(format!("interrupted after tick {}", k.saturating_sub(1))),
            recording::Level::Warning,
        ),
    };
    observer.event(recording::Event {
        t_ns: k * s.period_ns(),
        tick: k,
        level,
        source: "orchestrator".into(),
        message: reason.clone().unwrap_or_else(|| format!("completed {k} ticks in-process")),
    });
    let mut summary = Summary::new(s, &loaded.origin, "inprocess", status, reason, &recorder, wall, Vec::new());
    summary.fault_counts = end.fault_counts;
    summary.lost = end.lost;
    Ok(summary)
}

fn print_summary(s: &Summary, dir: &Path) {
    let status = match s.status {
        Status::Completed => "completed",
        Status::Aborted => "ABORTED",
        Status::Interrupted => "INTERRUPTED",
        Status::Diverged => "DIVERGED",
    };
    println!(
        "{} ({}): {status}, {}/{} ticks, {:.3} s simulated in {:.3} s wall ({:.0} ticks/s, {})",
        s.scenario, s.origin, s.ticks, s.ticks_planned, s.sim_time_s, s.wall_time_s, s.ticks_per_s, s.mode
    );
    if let Some(reason) = &s.reason {
        println!("  reason: {reason}");
    }
    if s.lost.is_some() {
        println!("  metrics                  lost (the vehicle left the envelope: no flight to measure)");
    } else {
        let m = &s.metrics;
        println!("  error over {:.1} s .. end        x            y            z", m.settle_s);
        let row =
            |name: &str, v: &trace::Xyz| println!("    {name:<24} {:>10.6} m {:>10.6} m {:>10.6} m", v.x, v.y, v.z);
        row("RMS", &m.rms_error_m);
        row("max", &m.max_error_m);
        println!("  lateral RMS error        {:.6} m", m.lateral_rms_error_m);
        println!("  max tilt                 {:.2} deg (settled: {:.2} deg)", m.max_tilt_deg, m.settled_max_tilt_deg);
        let r = &m.max_command_rate;
        println!(
            "  max command rate         thrust {:.1} N/s, torques {:.1} / {:.1} / {:.1} N·m/s",
            r.thrust_n_per_s, r.roll_torque_nm_per_s, r.pitch_torque_nm_per_s, r.yaw_torque_nm_per_s
        );
    }
    if let Some(rt) = &s.realtime {
        println!(
            "  real time ×{}            {} deadline misses; tick latency p50 {:.1} µs, p99 {:.1} µs, p99.9 {:.1} µs, max {:.1} µs",
            rt.factor, rt.deadline_misses, rt.p50_us, rt.p99_us, rt.p999_us, rt.max_us
        );
    }
    if let Some(steal) = s.cpu_steal_s.filter(|st| *st > 0.0) {
        println!("  CPU stolen by the host   {steal:.2} s (a virtual machine's neighbours: slower, and misses)");
    }
    println!("  trace digest             {}", s.trace_digest);
    println!("  files                    {}", dir.join("summary.json").display());
    for path in s.recordings.values() {
        println!("                           {path}");
    }
}

fn sweep(name: &str, sets: &[String]) -> Result<ExitCode> {
    let loaded = scenario::load(name, sets)?;
    let started = Instant::now();
    let rows = orchestrator::sweep::fault_table(&loaded.scenario)?;
    print!("{}", orchestrator::sweep::markdown(&rows));
    let flights = rows.iter().map(|r| 1 + usize::from(r.observer.is_some())).sum::<usize>();
    eprintln!(
        "{} rows, {flights} flights of {} in {:.1} s (in-process)",
        rows.len(),
        loaded.origin,
        started.elapsed().as_secs_f64()
    );
    Ok(ExitCode::SUCCESS)
}

fn compare(names: &[String]) -> Result<ExitCode> {
    let defaults = ["paper-calm", "paper-wind", "paper-wind-smc"].map(String::from);
    let names = if names.is_empty() { &defaults[..] } else { names };
    println!(
        "| scenario | RMS x (m) | RMS y (m) | RMS z (m) | max x (m) | max y (m) | max z (m) | lateral RMS (m) | max tilt (deg) | settled tilt (deg) |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for name in names {
        let loaded = scenario::load(name, &[])?;
        let mut recorder = Recorder::new(loaded.scenario.settle_window_s());
        if let Some(lost) = sim::run(&loaded.scenario, &mut recorder, |_| {})? {
            println!("| {name} | {lost} | | | | | | | | |");
            continue;
        }
        let m = recorder.metrics();
        println!(
            "| {name} | {:.2e} | {:.2e} | {:.2e} | {:.2e} | {:.2e} | {:.2e} | {:.2e} | {:.2} | {:.2} |",
            m.rms_error_m.x,
            m.rms_error_m.y,
            m.rms_error_m.z,
            m.max_error_m.x,
            m.max_error_m.y,
            m.max_error_m.z,
            m.lateral_rms_error_m,
            m.max_tilt_deg,
            m.settled_max_tilt_deg
        );
    }
    Ok(ExitCode::SUCCESS)
}

fn component(role: &str, differentiator: Option<&str>, lipschitz: Option<f64>) -> Result<ExitCode> {
    use lockstep::{ControllerRole, EstimatorRole, PlantRole, Runtime, role};
    let Some(role) = Role::from_name(role) else {
        bail!("unknown role `{role}`: expected plant, estimator or controller");
    };
    let mut params = lockstep::Params::from_env()?;
    match differentiator {
        None => {}
        Some("smf") => {
            params.table_mut().remove("differentiator");
        }
        Some("levant") => {
            let mut p = differentiator::LevantParams::default();
            if let Some(l) = lipschitz {
                p.lipschitz = l;
            }
            let value = toml::Value::try_from(differentiator::DifferentiatorConfig::Levant(p))?;
            params.table_mut().insert("differentiator".into(), value);
        }
        Some(other) => bail!("unknown differentiator `{other}`: expected smf or levant"),
    }
    match role {
        Role::Plant => {
            let mut plant = plant::Plant::from_params(&params)?;
            lockstep::roles::serve_plant(&Runtime::<role::Plant>::from_env()?, &mut plant)?;
        }
        Role::Estimator => {
            let mut estimator = estimator::OutputEstimator::from_params(&params)?;
            lockstep::roles::serve_estimator(&Runtime::<role::Estimator>::from_env()?, &mut estimator)?;
        }
        Role::Controller => {
            let mut controller = controller::FlightController::from_params(&params)?;
            lockstep::roles::serve_controller(&Runtime::<role::Controller>::from_env()?, &mut controller)?;
        }
    }
    Ok(ExitCode::SUCCESS)
}
