//! What this executable is, and how its commands hear a Ctrl-C.

use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use anyhow::{Context, Result};
use orchestrator::run::BuiltFrom;

/// This executable's version and the git revision it was built from.
pub fn built_from() -> BuiltFrom {
    BuiltFrom { version: env!("CARGO_PKG_VERSION").into(), git_revision: env!("QUADBENCH_GIT_REV").into() }
}

/// A flag SIGINT and SIGTERM set: a run or a campaign then stops at its next tick, finalizes
/// what it wrote and says so.
pub fn interrupt_flag() -> Result<Arc<AtomicBool>> {
    let interrupted = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(signal, Arc::clone(&interrupted)).context("cannot install signal handler")?;
    }
    Ok(interrupted)
}
