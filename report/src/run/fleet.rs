//! A fleet's report (`quadbench report FLEET_DIR`): each vehicle's own report in its folder, and
//! the fleet's `report.md` with the separation over time (from the fleet's MCAP) and a line per
//! vehicle linking to its report.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use super::FOLDER;
use super::svg::{Curve, Figure, Panel};

/// Whether `dir` is a fleet's run folder.
pub fn is_fleet(dir: &Path) -> bool {
    dir.join("fleet.toml").is_file()
}

/// Writes every vehicle's report and the fleet's `report.md` in `dir`; returns `report.md`.
pub fn write(dir: &Path) -> Result<PathBuf> {
    let text = std::fs::read_to_string(dir.join("summary.json"))
        .with_context(|| format!("{}: no summary.json", dir.display()))?;
    let s: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("{}/summary.json", dir.display()))?;
    let name = s["fleet"].as_str().unwrap_or("fleet");
    let mut md = String::new();
    let _ = writeln!(md, "# {name}: a fleet's report\n");
    let _ = writeln!(
        md,
        "{} vehicles, {} of {} ticks, {}{}.\n",
        s["vehicles"].as_array().map_or(0, Vec::len),
        s["ticks"],
        s["ticks_planned"],
        s["status"].as_str().unwrap_or("?"),
        s["reason"].as_str().map(|r| format!(": {r}")).unwrap_or_default()
    );
    if let Some(p) = s["min_separation"].as_object() {
        let _ = writeln!(
            md,
            "The closest two came: {:.3} m ({} and {}, t = {:.3} s).\n",
            p["distance_m"].as_f64().unwrap_or(f64::NAN),
            p["vehicles"][0].as_str().unwrap_or("?"),
            p["vehicles"][1].as_str().unwrap_or("?"),
            p["t_s"].as_f64().unwrap_or(f64::NAN)
        );
    }
    std::fs::create_dir_all(dir.join(FOLDER)).with_context(|| format!("cannot create {}/{FOLDER}", dir.display()))?;
    if let Some(mcap) = s["recordings"]["mcap"].as_str() {
        let points = recording::fleet::read_separation(Path::new(mcap))?;
        let (t, d): (Vec<f64>, Vec<f64>) = points.into_iter().unzip();
        let curve = Curve::series("closest pair (m)", "/fleet/separation.min_separation_m", &t, &d);
        let panel = Panel::new("The closest two vehicles, centre to centre", "t (s)", "m", vec![curve]);
        let figure = Figure { title: format!("{name}: separation over time"), panels: vec![panel], columns: 1 };
        let file = format!("{FOLDER}/separation.svg");
        std::fs::write(dir.join(&file), figure.to_svg()).with_context(|| format!("cannot write {file}"))?;
        let _ = writeln!(md, "## Separation\n\n![{}]({file})\n", figure.title);
    }
    let _ = writeln!(md, "## The vehicles\n\n| vehicle | status | lateral RMS (m) | report |\n|---|---|---:|---|");
    for v in s["vehicles"].as_array().into_iter().flatten() {
        let vname = v["name"].as_str().unwrap_or("?");
        let folder = dir.join("vehicles").join(vname);
        let report = match super::write(&folder) {
            Ok(_) => format!("[report](vehicles/{vname}/report.md)"),
            Err(e) => format!("none: {e}"),
        };
        let rms = v["lateral_rms_error_m"].as_f64().map_or("-".into(), |r| format!("{r:.4}"));
        let _ = writeln!(md, "| {vname} | {} | {rms} | {report} |", v["status"].as_str().unwrap_or("?"));
    }
    let out = dir.join("report.md");
    std::fs::write(&out, md).with_context(|| format!("cannot write {}", out.display()))?;
    Ok(out)
}
