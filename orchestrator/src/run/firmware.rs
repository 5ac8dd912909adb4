//! The firmware a scenario flies, built on first use into the cache beside this executable
//! (`target/betaflight/`), so a fresh clone flies `betaflight-hover` with nothing built before.

use std::path::PathBuf;

use firmware::betaflight::{Betaflight, build};
use firmware::{Firmware, FirmwareError};

use crate::scenario::Scenario;

/// What a firmware run needs: the executable and the decoder's Python.
#[derive(Clone, Debug)]
pub struct Built {
    /// The SITL executable.
    pub executable: PathBuf,
    /// The blackbox decoder's interpreter.
    pub decoder: PathBuf,
}

/// Builds (or finds built) Betaflight and its decoder in the default cache.
pub fn ensure(progress: &mut dyn FnMut(&str)) -> Result<Built, FirmwareError> {
    let cache = build::default_cache().ok_or_else(|| FirmwareError::Build {
        what: "Betaflight".into(),
        reason: "no build cache beside this executable".into(),
    })?;
    let executable = Betaflight::build(&cache, progress)?;
    let decoder = firmware::blackbox::decoder_python(&cache, progress)?;
    Ok(Built { executable, decoder })
}

/// For a scenario that flies the firmware from the default build: that build, made on first use
/// (a scenario that names its own executable is flown as it says); `None` for any other.
pub fn ensure_for(s: &Scenario, progress: &mut dyn FnMut(&str)) -> Result<Option<Built>, FirmwareError> {
    if s.controller.kind != controller::ControllerKind::Betaflight || s.components.controller.command.is_some() {
        return Ok(None);
    }
    let built = ensure(progress)?;
    Ok(Some(match &s.controller.betaflight.firmware {
        Some(own) => Built { executable: own.clone(), ..built },
        None => built,
    }))
}
