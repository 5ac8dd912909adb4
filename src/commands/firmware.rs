//! `quadbench firmware build betaflight`: the patched firmware and its blackbox decoder, built
//! into the cache beside this executable (`target/betaflight/`), with progress. `run` does the
//! same on first use, so a fresh clone flies `betaflight-hover` with nothing built beforehand.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use firmware::Firmware;
use firmware::betaflight::{Betaflight, build};
use orchestrator::scenario::Scenario;

/// What a firmware run needs: the executable and the decoder's Python.
#[derive(Clone, Debug)]
pub struct Built {
    /// The SITL executable.
    pub executable: PathBuf,
    /// The blackbox decoder's interpreter.
    pub decoder: PathBuf,
}

/// `quadbench firmware build <name>`.
pub fn build_command(name: &str) -> Result<ExitCode> {
    if name != "betaflight" {
        bail!("unknown firmware `{name}`: the testbench builds `betaflight` (4.6.0, patched for its clock)");
    }
    let built = ensure(&mut |line| eprintln!("{line}"))?;
    println!("firmware  {}", built.executable.display());
    println!("decoder   {}", built.decoder.display());
    Ok(ExitCode::SUCCESS)
}

/// Builds (or finds built) Betaflight and its decoder in the default cache.
pub fn ensure(progress: &mut dyn FnMut(&str)) -> Result<Built> {
    let cache = build::default_cache().context("no build cache beside this executable")?;
    let executable = Betaflight::build(&cache, progress)?;
    let decoder = firmware::blackbox::decoder_python(&cache, progress)?;
    Ok(Built { executable, decoder })
}

/// For a scenario that flies the firmware from the default build: that build, made on first use
/// (a scenario that names its own executable is flown as it says); `None` for any other.
pub fn ensure_for(s: &Scenario) -> Result<Option<Built>> {
    if s.controller.kind != controller::ControllerKind::Betaflight || s.components.controller.command.is_some() {
        return Ok(None);
    }
    let built = ensure(&mut |line| eprintln!("{line}"))?;
    Ok(Some(match &s.controller.betaflight.firmware {
        Some(own) => Built { executable: own.clone(), ..built },
        None => built,
    }))
}
