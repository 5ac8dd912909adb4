//! `quadbench firmware build betaflight`: the patched firmware and its blackbox decoder, built
//! into the cache beside this executable (`target/betaflight/`), with progress. `run` does the
//! same on first use, so a fresh clone flies `betaflight-hover` with nothing built beforehand.

use std::process::ExitCode;

use anyhow::{Result, bail};

/// `quadbench firmware build <name>`.
pub fn build_command(name: &str) -> Result<ExitCode> {
    if name != "betaflight" {
        bail!("unknown firmware `{name}`: the testbench builds `betaflight` (4.6.0, patched for its clock)");
    }
    let built = orchestrator::run::ensure_firmware(&mut |line| eprintln!("{line}"))?;
    println!("firmware  {}", built.executable.display());
    println!("decoder   {}", built.decoder.display());
    Ok(ExitCode::SUCCESS)
}
