//! A run's report (`quadbench report RUN_DIR`, `run --report`): its figures as SVG in `RUN_DIR/report/`
//! and `RUN_DIR/report.md` showing them under the summary, from the run's MCAP alone, so a
//! recovered run or one of a campaign gets the same report as a fresh one.

mod figures;
pub mod fleet;
mod svg;

use anyhow::{Context, Result, bail};
use orchestrator::run::recorded;
use recording::messages::TickMessages;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use self::figures::{MAX_MARKS, Run};
use self::svg::Mark;

/// The folder the figures go to, inside the run folder.
pub const FOLDER: &str = "report";
/// `report.md` lists at most this many events.
const MAX_LISTED_EVENTS: usize = 50;

/// Writes the report of the run at `path` (a run folder or its MCAP); returns `report.md`.
pub fn write(path: &Path) -> Result<PathBuf> {
    let mcap = recorded::mcap_of(path)?;
    let dir = mcap.parent().map(Path::to_path_buf).unwrap_or_default();
    let mcap_run = recording::mcap_in::read(&mcap)?;
    if mcap_run.ticks.is_empty() {
        bail!("{}: no ticks recorded, nothing to draw", mcap.display());
    }
    let scenario = recorded::scenario_of(&mcap_run, &mcap)?;
    let summary = recorded::recomputed_summary(&mcap_run, &scenario);
    let msgs: Vec<TickMessages> = mcap_run.ticks.iter().map(TickMessages::from_record).collect();
    let noticed: Vec<&recording::Event> =
        mcap_run.events.iter().filter(|e| e.level != recording::Level::Info).collect();
    let run = Run {
        t_s: msgs.iter().map(|m| m.reference.t_ns as f64 * 1e-9).collect(),
        ticks: mcap_run.ticks.iter().map(|r| r.tick.tick).collect(),
        marks: noticed
            .iter()
            .take(MAX_MARKS)
            .map(|e| Mark { t_s: e.t_ns as f64 / 1e9, label: format!("[{}] {}", e.source, e.message) })
            .collect(),
        sensors: scenario.sensors != Default::default(),
        rotors: msgs.iter().map(|m| m.state.rotors as usize).max().unwrap_or(0),
        msgs,
    };
    let drawn = figures::all(&run);
    std::fs::create_dir_all(dir.join(FOLDER)).with_context(|| format!("cannot create {}/{FOLDER}", dir.display()))?;
    let mut md = String::new();
    let _ = writeln!(md, "# {}: report\n", summary.scenario);
    let _ = writeln!(
        md,
        "From `{}` alone ({} ticks{}).\n",
        mcap.file_name().unwrap_or_default().to_string_lossy(),
        mcap_run.ticks.len(),
        if mcap_run.finalized { "" } else { ", not finalized" }
    );
    let mut text = String::new();
    crate::text::write(&mut text, &summary, &dir);
    let _ = writeln!(md, "```\n{}```\n", text);
    for (i, d) in drawn.iter().enumerate() {
        if i == 0 {
            let _ = writeln!(md, "## The paper's figures\n");
        }
        if d.file == "derivatives.svg" {
            let _ = writeln!(md, "## Beyond the paper\n");
        }
        let file = format!("{FOLDER}/{}", d.file);
        std::fs::write(dir.join(&file), d.figure.to_svg()).with_context(|| format!("cannot write {file}"))?;
        let _ = writeln!(md, "{}\n\n![{}]({file})\n", d.caption, d.figure.title);
    }
    if !noticed.is_empty() {
        let _ = writeln!(
            md,
            "## Events\n\nMarked on the time axes (red, dotted){}.\n\n| t (s) | tick | level | source | message |\n|---|---|---|---|---|",
            if noticed.len() > MAX_MARKS {
                format!(": the first {MAX_MARKS} of {}", noticed.len())
            } else {
                String::new()
            }
        );
        for e in noticed.iter().take(MAX_LISTED_EVENTS) {
            let _ = writeln!(
                md,
                "| {:.3} | {} | {:?} | {} | {} |",
                e.t_ns as f64 * 1e-9,
                e.tick,
                e.level,
                e.source,
                e.message.replace('|', "\\|")
            );
        }
        if noticed.len() > MAX_LISTED_EVENTS {
            let _ = writeln!(md, "\n... and {} more in the MCAP's `/events`.", noticed.len() - MAX_LISTED_EVENTS);
        }
    }
    let out = dir.join("report.md");
    std::fs::write(&out, md).with_context(|| format!("cannot write {}", out.display()))?;
    Ok(out)
}
