//! `scenarios`, `check` and `layouts`: what the testbench knows, without running anything.

use std::path::Path;
use std::process::ExitCode;

use anyhow::Result;
use lockstep::Role;
use orchestrator::{scenario, supervisor};

/// `quadbench layouts`: every wire sample's layout, as JSON.
pub fn layouts() -> Result<ExitCode> {
    println!("{}", serde_json::to_string_pretty(&lockstep::layout::all())?);
    Ok(ExitCode::SUCCESS)
}

/// `quadbench scenarios`: the built-ins with their descriptions.
pub fn scenarios() -> Result<ExitCode> {
    for (name, src) in scenario::BUILTIN {
        let description = scenario::parse(name, src).map(|s| s.description).unwrap_or_default();
        println!("{name:<16} {description}");
    }
    for (name, src) in orchestrator::fleet::BUILTIN {
        let origin = format!("builtin:{name}");
        let fleet = orchestrator::fleet::file::parse(&origin, src, &[]);
        let (n, description) = fleet.map(|f| (f.vehicles.len(), f.description)).unwrap_or_default();
        println!("{name:<16} {description} (a fleet of {n})");
    }
    Ok(ExitCode::SUCCESS)
}

/// `quadbench check`: a scenario validated, its component commands resolved, its faults in ticks.
pub fn check(file: &str, sets: &[String]) -> Result<ExitCode> {
    let loaded = match orchestrator::fleet::load(file, sets)? {
        orchestrator::fleet::Plan::One(loaded) => *loaded,
        orchestrator::fleet::Plan::Fleet(fleet) => {
            for m in &fleet.vehicles {
                for role in Role::ALL {
                    supervisor::resolve_command(&m.loaded, role, Path::new("quadbench"))?;
                }
            }
            println!("{}", fleet.describe().join("\n"));
            return Ok(ExitCode::SUCCESS);
        }
    };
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
