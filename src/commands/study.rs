//! `compare` and `sweep`: studies flown in-process, printed as Markdown tables.

use std::process::ExitCode;
use std::time::Instant;

use anyhow::Result;
use orchestrator::scenario;
use orchestrator::sim;
use orchestrator::tally::Tally;

/// `quadbench sweep`: one fault at a time, with both estimators.
pub fn sweep(name: &str, sets: &[String]) -> Result<ExitCode> {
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
        let mut recorder = Tally::new(loaded.scenario.settle_window_s());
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
