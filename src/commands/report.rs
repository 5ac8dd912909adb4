//! `quadbench report RUN_DIR`: a run's figures as SVG and its `report.md`, from its MCAP alone
//! (`report::run`).

use std::path::Path;
use std::process::ExitCode;

use anyhow::Result;

/// `quadbench report`.
pub fn report(path: &Path) -> Result<ExitCode> {
    let out =
        if report::run::fleet::is_fleet(path) { report::run::fleet::write(path)? } else { report::run::write(path)? };
    println!("report: {} (figures in {})", out.display(), out.with_file_name(report::run::FOLDER).display());
    Ok(ExitCode::SUCCESS)
}
