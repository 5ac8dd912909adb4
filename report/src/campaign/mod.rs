//! A campaign collected (`quadbench campaign collect DIR`): one row per run in `results.csv`,
//! the missing indices with the command that reruns each, and `report.md` with its pictures.

mod plots;
mod row;

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use orchestrator::campaign::{Campaign, shell_quote, store};

pub use self::row::{METRICS, Row, TIMING, quantile};

/// What collecting a campaign's folder wrote and found.
#[derive(Debug)]
pub struct Collected {
    /// The campaign.
    pub campaign: Campaign,
    /// Its runs with a result, in index order.
    pub rows: Vec<Row>,
    /// `results.csv`.
    pub csv: PathBuf,
    /// `report.md`.
    pub report: PathBuf,
    /// Each index without a result, with the command that flies it.
    pub missing: Vec<(u64, String)>,
}

/// Every run's row (in index order) and the indices without a result.
pub fn rows(c: &Campaign, out: &Path) -> (Vec<Row>, Vec<u64>) {
    let mut rows = Vec::new();
    let mut missing = Vec::new();
    for i in 0..c.len() {
        match store::read_run(out, i) {
            Some(v) => rows.push(Row::from_record(c, i, &v)),
            None => missing.push(i),
        }
    }
    (rows, missing)
}

/// The header of `results.csv`.
pub fn header(c: &Campaign) -> Vec<String> {
    let mut h = vec!["index".to_string()];
    h.extend(c.vary.iter().map(|v| v.key.clone()));
    h.extend(["status", "reason", "ticks"].map(String::from));
    h.extend(METRICS.iter().map(|(_, n)| n.to_string()));
    h.extend(["lost_tick", "lost_quantity", "recovery_bound_m", "recovered_after_s", "trace_digest"].map(String::from));
    h.extend(TIMING.iter().map(|t| t.to_string()));
    h
}

fn record(r: &Row) -> Vec<String> {
    let num = |x: Option<f64>| x.map(|x| format!("{x:e}")).unwrap_or_default();
    let mut out = vec![r.index.to_string()];
    out.extend(r.values.iter().cloned());
    out.extend([r.status.clone(), r.reason.clone(), r.ticks.map(|t| t.to_string()).unwrap_or_default()]);
    out.extend(r.metrics.iter().map(|m| num(*m)));
    out.extend([
        r.lost_tick.map(|t| t.to_string()).unwrap_or_default(),
        r.lost_quantity.clone(),
        num(r.recovery.map(|(b, _)| b)),
        num(r.recovery.and_then(|(_, t)| t)),
        r.digest.clone(),
    ]);
    out.extend(r.timing.iter().map(|t| num(*t)));
    out
}

/// Collects the campaign folder `out`: writes `results.csv`, the pictures and `report.md`.
pub fn collect(out: &Path) -> Result<Collected> {
    let c = store::read_manifest(out)?;
    let (rows, missing) = rows(&c, out);
    let csv_path = out.join("results.csv");
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(header(&c))?;
    for r in &rows {
        w.write_record(record(r))?;
    }
    let bytes = w.into_inner().map_err(|e| anyhow::anyhow!("{e}"))?;
    store::write_atomic(&csv_path, &bytes).with_context(|| format!("cannot write {}", csv_path.display()))?;
    let pictures = plots::draw(&c, &rows, out)?;
    let report = report(&c, out, &rows, &missing, &pictures);
    let report_path = out.join("report.md");
    store::write_atomic(&report_path, report.as_bytes())
        .with_context(|| format!("cannot write {}", report_path.display()))?;
    let missing = missing.into_iter().map(|i| (i, rerun_command(&c, out, i))).collect();
    Ok(Collected { campaign: c, rows, csv: csv_path, report: report_path, missing })
}

fn rerun_command(c: &Campaign, out: &Path, i: u64) -> String {
    let file: Vec<String> = c.file_args().iter().map(|a| shell_quote(a)).collect();
    format!("quadbench campaign run {} --out {} --index {i}", file.join(" "), shell_quote(&out.display().to_string()))
}

/// A campaign with `[[case]]` entries as a Markdown table: one row per case, and per
/// combination of the other grid axes (`estimator.kind` in the fault sweep) the lateral RMS,
/// the largest tilt and the outcome. A cell of several runs (repeats, draws) gives how many
/// flew, the median lateral RMS and the largest tilt of those that did.
pub fn case_table(c: &Campaign, rows: &[Row]) -> Option<String> {
    use orchestrator::campaign::Draw;
    let Draw::Cases(cases) = &c.vary.first()?.draw else { return None };
    let columns: Vec<(usize, Vec<String>)> = c
        .vary
        .iter()
        .enumerate()
        .filter_map(|(i, v)| match &v.draw {
            Draw::Values(x) => Some((i, x.iter().map(|x| x.to_string()).collect())),
            _ => None,
        })
        .collect();
    let mut combos: Vec<Vec<String>> = vec![Vec::new()];
    for (_, values) in &columns {
        combos =
            combos.iter().flat_map(|p| values.iter().map(move |v| [p.clone(), vec![v.clone()]].concat())).collect();
    }
    let name = |combo: &[String]| {
        let words: Vec<String> = combo.iter().map(|v| v.trim_matches('"').to_string()).collect();
        if words.is_empty() { "run".to_string() } else { words.join(", ") }
    };
    let grouped = cases.iter().any(|k| !k.group.is_empty());
    let mut head = if grouped { "| group | case ".to_string() } else { "| case ".to_string() };
    for combo in &combos {
        head.push_str(&format!("| {0}: lateral RMS (m) | max tilt (deg) | outcome ", name(combo)));
    }
    let mut s = format!("{head}|\n|{}\n", "---|".repeat(head.matches('|').count()));
    let cell = |mine: &[&Row]| -> String {
        match mine {
            [] => "| — | — | — ".into(),
            [r] if r.status == "completed" => {
                let f = |m: Option<f64>, p: usize| m.map_or("—".into(), |x| format!("{x:.p$e}"));
                let tilt = r.metric("max_tilt_deg").map_or("—".into(), |x| format!("{x:.1}"));
                format!("| {} | {tilt} | {} ", f(r.metric("lateral_rms_error_m"), 2), r.outcome())
            }
            [r] => format!("| lost | lost | {} ", r.outcome().replace('|', "/")),
            many => {
                let flew: Vec<&&Row> = many.iter().filter(|r| r.status == "completed").collect();
                let mut rms: Vec<f64> = flew.iter().filter_map(|r| r.metric("lateral_rms_error_m")).collect();
                rms.sort_by(f64::total_cmp);
                let tilt = flew.iter().filter_map(|r| r.metric("max_tilt_deg")).fold(f64::NAN, f64::max);
                format!("| {:.2e} (median) | {tilt:.1} | {} of {} fly ", quantile(&rms, 0.5), flew.len(), many.len())
            }
        }
    };
    for case in cases {
        s.push_str(&if grouped { format!("| {} | {} ", case.group, case.label) } else { format!("| {} ", case.label) });
        for combo in &combos {
            let mine: Vec<&Row> = rows
                .iter()
                .filter(|r| r.values.first() == Some(&case.label))
                .filter(|r| columns.iter().zip(combo).all(|((i, _), v)| r.values.get(*i) == Some(v)))
                .collect();
            s.push_str(&cell(&mine));
        }
        s.push_str("|\n");
    }
    Some(s)
}

fn report(c: &Campaign, out: &Path, rows: &[Row], missing: &[u64], pictures: &plots::Pictures) -> String {
    let mut s = format!("# Campaign `{}`\n\n{}\n\n", c.name, c.description);
    s.push_str(&format!(
        "Base scenario `{}`, campaign seed {}, {} runs ({}), varied: {}.\n\n",
        c.scenario_ref,
        c.seed,
        c.len(),
        match c.mode {
            orchestrator::campaign::Mode::MonteCarlo { .. } => "Monte Carlo".to_string(),
            orchestrator::campaign::Mode::Grid { repeat } => format!("full grid, each point {repeat}×"),
        },
        c.vary.iter().map(|v| format!("`{}`", v.key)).collect::<Vec<_>>().join(", ")
    ));
    let mut by_status: std::collections::BTreeMap<&str, usize> = Default::default();
    for r in rows {
        *by_status.entry(r.status.as_str()).or_default() += 1;
    }
    let ok = by_status.get("completed").copied().unwrap_or(0);
    s.push_str(&format!(
        "**Success rate: {:.1} %** ({ok} of {} collected runs completed; {}).\n\n",
        100.0 * ok as f64 / rows.len().max(1) as f64,
        rows.len(),
        by_status.iter().map(|(k, v)| format!("{k} {v}")).collect::<Vec<_>>().join(", ")
    ));
    for (metric, file, q) in &pictures.histograms {
        s.push_str(&format!(
            "![{metric}]({file})\n\n`{metric}` over the completed runs: p50 {:.3e}, p95 {:.3e}, max {:.3e}.\n\n",
            q[0], q[1], q[2]
        ));
    }
    for (key, file) in &pictures.success {
        s.push_str(&format!("![success rate against {key}]({file})\n\n"));
    }
    for (key, metric, file) in &pictures.scatters {
        s.push_str(&format!("![{metric} against {key}]({file})\n\n"));
    }
    if let Some(table) = case_table(c, rows) {
        s.push_str("## Cases\n\n");
        s.push_str(&table);
        s.push('\n');
    }
    s.push_str("## Worst runs\n\nEach command flies the run alone, with the same trace digest.\n\n");
    s.push_str(
        "| index | status | lateral RMS (m) | max tilt (deg) | values | reproduce |\n|---|---|---|---|---|---|\n",
    );
    let mut worst: Vec<&Row> = rows.iter().collect();
    let badness = |r: &Row| {
        if r.status == "completed" { r.metric("lateral_rms_error_m").unwrap_or(f64::INFINITY) } else { f64::INFINITY }
    };
    worst.sort_by(|a, b| badness(b).total_cmp(&badness(a)).then(a.index.cmp(&b.index)));
    for r in worst.iter().take(10) {
        let values: Vec<String> = c.vary.iter().zip(&r.values).map(|(v, x)| format!("{}={x}", v.key)).collect();
        let cell = |m: Option<f64>| m.map(|x| format!("{x:.3e}")).unwrap_or_else(|| "—".into());
        s.push_str(&format!(
            "| {} | {}{} | {} | {} | {} | `{}` |\n",
            r.index,
            r.status,
            if r.reason.is_empty() { String::new() } else { format!(": {}", r.reason.replace('|', "/")) },
            cell(r.metric("lateral_rms_error_m")),
            cell(r.metric("max_tilt_deg")),
            values.join(", ").replace('|', "/"),
            r.reproduce
        ));
    }
    if !missing.is_empty() {
        s.push_str(&format!("\n## Missing runs ({})\n\n", missing.len()));
        for i in missing {
            s.push_str(&format!("- {i}: `{}`\n", rerun_command(c, out, *i)));
        }
    }
    s
}
