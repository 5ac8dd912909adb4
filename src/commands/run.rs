//! `quadbench run`: one scenario, in-process or with each role in its own process, recorded to
//! MCAP and `.rrd`, summarized in `summary.json` and on the terminal.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use orchestrator::flight::Stop;
use orchestrator::run;
use orchestrator::scenario::Loaded;
use recording::live::LiveTarget;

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
    if flags.report && !flags.record {
        bail!("--report draws from the run's MCAP, which --no-record does not write");
    }
    let loaded = match orchestrator::fleet::load(name, &sets)? {
        orchestrator::fleet::Plan::One(loaded) => *loaded,
        orchestrator::fleet::Plan::Fleet(fleet) => return run_fleet(&fleet, out, &flags),
    };
    let opts = options(&flags);
    run::check(&opts)?;
    // Bad component commands are reported before anything is created or started.
    run::resolve_commands(&loaded, opts.inprocess)?;
    let dir = run::output_folder(out, &loaded.scenario.name)?;
    say_presets(&loaded);
    let interrupted = crate::process::interrupt_flag()?;
    let mut bar = crate::progress::Bar::new(loaded.scenario.ticks());
    let summary = run::fly(&loaded, &dir, &opts, &Stop::on(&interrupted), &mut bar);
    bar.finish();
    let summary = summary?;
    summary.write(&dir).with_context(|| format!("cannot write {}/summary.json", dir.display()))?;
    print!("{}", report::text::of(&summary, &dir));
    if flags.report {
        // The run itself stands: a report that cannot be drawn is said, with the run's status.
        match report::run::write(&dir) {
            Ok(md) => println!("  report                   {}", md.display()),
            Err(e) => eprintln!("warning: report: {e:#}"),
        }
    }
    Ok(ExitCode::from(summary.status.exit_code()))
}

/// `quadbench run` of a fleet: every vehicle in one lockstep.
fn run_fleet(fleet: &orchestrator::fleet::Fleet, out: Option<PathBuf>, flags: &Flags) -> Result<ExitCode> {
    let opts = options(flags);
    run::check(&opts)?;
    for m in &fleet.vehicles {
        run::resolve_commands(&m.loaded, opts.inprocess)?;
    }
    let dir = run::output_folder(out, &fleet.name)?;
    let interrupted = crate::process::interrupt_flag()?;
    let mut bar = crate::progress::Bar::new(fleet.ticks());
    let flown = run::fly_fleet(fleet, &dir, &opts, &Stop::on(&interrupted), &mut bar);
    bar.finish();
    let (summary, _) = flown?;
    print!("{}", report::text::fleet(&summary, &dir));
    Ok(ExitCode::from(summary.status.exit_code()))
}

/// What the flags ask of the run API.
pub fn options(flags: &Flags) -> run::Options {
    let live = flags.live.as_deref().map(|l| match l {
        // The viewer of the version that writes the stream, when the testbench has it (a lean
        // build has no stream to give it: the live view says so).
        "spawn" if recording::RRD => match crate::viewer::spawn_pinned_for_live() {
            Some(url) => LiveTarget::Connect(url),
            None => LiveTarget::Spawn,
        },
        "spawn" => LiveTarget::Spawn,
        url => LiveTarget::Connect(url.to_string()),
    });
    run::Options {
        inprocess: flags.inprocess,
        verbose: flags.verbose,
        record: flags.record,
        keep_log: flags.keep_log,
        live: live.into_iter().chain(flags.foxglove.clone().map(LiveTarget::Foxglove)).collect(),
        direct_writer: flags.direct_writer,
        realtime: flags.realtime,
        sched: flags.sched_fifo.map_or_else(|| "other".to_string(), |p| format!("fifo:{p}")),
        built_from: crate::process::built_from(),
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
