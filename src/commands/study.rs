//! `compare` and `sweep`: studies flown in-process, printed as Markdown tables.

/// The built-in campaign `sweep` flies.
const SWEEP_CAMPAIGN: &str = "fault-sweep";

use std::process::ExitCode;
use std::time::Instant;

use std::path::Path;

use anyhow::{Context, Result, bail};
use orchestrator::campaign;
use orchestrator::scenario;
use orchestrator::sim;
use orchestrator::tally::Tally;

/// `quadbench sweep`: the built-in `fault-sweep` campaign (one fault at a time, with both
/// estimators), on `scenario` if given, flown on this machine into `out` (a temporary folder
/// when none is given), and its case table printed.
pub fn sweep(scenario: Option<&str>, sets: &[String], out: Option<&Path>, jobs: Option<usize>) -> Result<ExitCode> {
    let rebase = campaign::Rebase { scenario: scenario.map(str::to_string), sets: sets.to_vec() };
    let c = campaign::load_rebased(SWEEP_CAMPAIGN, &rebase)?;
    let temporary = out.is_none();
    let out = match out {
        Some(out) => out.to_path_buf(),
        None => std::env::temp_dir().join(format!("quadbench-sweep-{}", std::process::id())),
    };
    let started = Instant::now();
    let opts = campaign::fly::RunOptions { built_from: crate::process::built_from(), ..Default::default() };
    let jobs = jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let pooled = campaign::fly::local(&c, &out, jobs, &opts, &*crate::process::interrupt_flag()?, &|| {})?;
    if pooled.interrupted {
        eprintln!("interrupted: {} runs flown into {}", pooled.recorded, out.display());
        return Ok(ExitCode::from(130));
    }
    let flown = pooled.recorded;
    let (rows, missing) = report::campaign::rows(&c, &out);
    let table = report::campaign::case_table(&c, &rows).context("the fault sweep has no cases")?;
    print!("{table}");
    eprintln!(
        "{} cases, {flown} flights of {} in {:.1} s (in-process){}",
        table.lines().count().saturating_sub(2),
        c.scenario_ref,
        started.elapsed().as_secs_f64(),
        if temporary { String::new() } else { format!("; the campaign folder: {}", out.display()) }
    );
    if temporary {
        let _ = std::fs::remove_dir_all(&out);
    }
    if !missing.is_empty() {
        bail!("{} runs have no result: {missing:?}", missing.len());
    }
    Ok(ExitCode::SUCCESS)
}

/// `quadbench compare`: the metrics of several scenarios side by side.
pub fn compare(names: &[String]) -> Result<ExitCode> {
    let defaults = ["paper-calm", "paper-wind", "paper-wind-smc"].map(String::from);
    let names = if names.is_empty() { &defaults[..] } else { names };
    println!(
        "| scenario | RMS x (m) | RMS y (m) | RMS z (m) | max x (m) | max y (m) | max z (m) | lateral RMS (m) | max tilt (deg) | settled tilt (deg) |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for name in names {
        let loaded = scenario::load(name, &[])?;
        let mut recorder = Tally::for_scenario(&loaded.scenario);
        if let Some(lost) = sim::run(&loaded.scenario, &mut recorder, |_| {})?.lost {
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
