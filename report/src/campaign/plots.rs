//! The report's pictures, as SVG (plotters' SVG backend: no fonts or native libraries needed):
//! the distribution of the lateral error and of the tilt with p50/p95/max marked, the success
//! rate per bin of each varied number, and each metric against each varied number.

use std::path::Path;

use anyhow::{Result, anyhow};
use orchestrator::campaign::Campaign;
use plotters::prelude::*;

use super::row::{Row, quantile};

/// The metrics the report draws.
const DRAWN: [&str; 2] = ["lateral_rms_error_m", "max_tilt_deg"];
/// Bins of a histogram and of the success-rate bars.
const BINS: usize = 20;
const SUCCESS_BINS: usize = 8;
const SIZE: (u32, u32) = (640, 360);
const FOLDER: &str = "report";

/// What was drawn, with the paths relative to the campaign folder.
#[derive(Default)]
pub struct Pictures {
    /// (metric, file, [p50, p95, max]).
    pub histograms: Vec<(String, String, [f64; 3])>,
    /// (varied key, file).
    pub success: Vec<(String, String)>,
    /// (varied key, metric, file).
    pub scatters: Vec<(String, String, String)>,
}

fn plot_err(e: impl std::fmt::Display) -> anyhow::Error {
    anyhow!("drawing the report: {e}")
}

fn slug(s: &str) -> String {
    s.chars().map(|c| if c.is_ascii_alphanumeric() || c == '_' || c == '-' { c } else { '_' }).collect()
}

/// `[lo, hi]` widened a little (and made non-empty).
fn span(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let (lo, hi) =
        values.filter(|v| v.is_finite()).fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    if !lo.is_finite() {
        return None;
    }
    let pad = if hi > lo { 0.03 * (hi - lo) } else { lo.abs().max(1.0) * 0.05 };
    Some((lo - pad, hi + pad))
}

/// Draws every picture into `out/report/`.
pub fn draw(c: &Campaign, rows: &[Row], out: &Path) -> Result<Pictures> {
    std::fs::create_dir_all(out.join(FOLDER))?;
    let mut p = Pictures::default();
    let completed: Vec<&Row> = rows.iter().filter(|r| r.status == "completed").collect();
    for metric in DRAWN {
        let mut x: Vec<f64> = completed.iter().filter_map(|r| r.metric(metric)).filter(|v| v.is_finite()).collect();
        if x.is_empty() {
            continue;
        }
        x.sort_by(f64::total_cmp);
        let q = [quantile(&x, 0.5), quantile(&x, 0.95), quantile(&x, 1.0)];
        let file = format!("{FOLDER}/hist-{metric}.svg");
        histogram(&out.join(&file), &format!("{}: {metric} over {} completed runs", c.name, x.len()), metric, &x, q)?;
        p.histograms.push((metric.to_string(), file, q));
    }
    for (i, v) in c.vary.iter().enumerate() {
        if v.draw == orchestrator::campaign::Draw::Seeds {
            continue; // not an axis: a seed's number means nothing
        }
        let numbers: Vec<(f64, &Row)> = rows.iter().filter_map(|r| Some((r.number(i)?, r))).collect();
        if numbers.len() < 2 || span(numbers.iter().map(|(x, _)| *x)).is_none_or(|(a, b)| a == b) {
            continue;
        }
        let file = format!("{FOLDER}/success-{}.svg", slug(&v.key));
        success(&out.join(&file), &v.axis(), &numbers)?;
        p.success.push((v.key.clone(), file));
        for metric in DRAWN {
            let file = format!("{FOLDER}/scatter-{metric}-{}.svg", slug(&v.key));
            if scatter(&out.join(&file), &v.axis(), metric, &numbers)? {
                p.scatters.push((v.key.clone(), metric.to_string(), file));
            }
        }
    }
    Ok(p)
}

fn histogram(path: &Path, title: &str, metric: &str, sorted: &[f64], q: [f64; 3]) -> Result<()> {
    let Some((lo, hi)) = span(sorted.iter().copied()) else { return Ok(()) };
    let width = (hi - lo) / BINS as f64;
    let mut counts = [0u32; BINS];
    for x in sorted {
        counts[(((x - lo) / width) as usize).min(BINS - 1)] += 1;
    }
    let top = f64::from(counts.iter().copied().max().unwrap_or(1)) * 1.15;
    let root = SVGBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 16))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(48)
        .build_cartesian_2d(lo..hi, 0.0..top)
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .max_light_lines(1)
        .x_desc(metric)
        .y_desc("runs")
        .x_label_formatter(&|v| format!("{v:.2e}"))
        .draw()
        .map_err(plot_err)?;
    chart
        .draw_series(counts.iter().enumerate().map(|(i, n)| {
            let x0 = lo + i as f64 * width;
            Rectangle::new([(x0, 0.0), (x0 + width, f64::from(*n))], BLUE.mix(0.45).filled())
        }))
        .map_err(plot_err)?;
    for (value, label, color) in [(q[0], "p50", GREEN), (q[1], "p95", MAGENTA), (q[2], "max", RED)] {
        chart
            .draw_series(LineSeries::new([(value, 0.0), (value, top)], color.stroke_width(2)))
            .map_err(plot_err)?
            .label(format!("{label} {value:.2e}"))
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 16, y)], color.stroke_width(2)));
    }
    chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw().map_err(plot_err)?;
    root.present().map_err(plot_err)
}

fn success(path: &Path, key: &str, numbers: &[(f64, &Row)]) -> Result<()> {
    let Some((lo, hi)) = span(numbers.iter().map(|(x, _)| *x)) else { return Ok(()) };
    let width = (hi - lo) / SUCCESS_BINS as f64;
    let mut bins = [(0u32, 0u32); SUCCESS_BINS];
    for (x, r) in numbers {
        let b = &mut bins[(((x - lo) / width) as usize).min(SUCCESS_BINS - 1)];
        b.1 += 1;
        b.0 += u32::from(r.status == "completed");
    }
    let root = SVGBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(format!("success rate against {key}"), ("sans-serif", 16))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(48)
        .build_cartesian_2d(lo..hi, 0.0..105.0)
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .max_light_lines(1)
        .x_desc(key)
        .y_desc("% completed (runs per bin on top)")
        .draw()
        .map_err(plot_err)?;
    chart
        .draw_series(bins.iter().enumerate().filter(|(_, b)| b.1 > 0).map(|(i, (ok, n))| {
            let x0 = lo + i as f64 * width;
            Rectangle::new(
                [(x0 + 0.05 * width, 0.0), (x0 + 0.95 * width, 100.0 * f64::from(*ok) / f64::from(*n))],
                GREEN.mix(0.5).filled(),
            )
        }))
        .map_err(plot_err)?;
    chart
        .draw_series(
            bins.iter().enumerate().filter(|(_, b)| b.1 > 0).map(|(i, (_, n))| {
                Text::new(n.to_string(), (lo + (i as f64 + 0.4) * width, 101.0), ("sans-serif", 11))
            }),
        )
        .map_err(plot_err)?;
    root.present().map_err(plot_err)
}

/// Whether there was anything to draw.
fn scatter(path: &Path, key: &str, metric: &str, numbers: &[(f64, &Row)]) -> Result<bool> {
    let points: Vec<(f64, f64)> =
        numbers.iter().filter_map(|(x, r)| Some((*x, r.metric(metric).filter(|m| m.is_finite())?))).collect();
    let (Some((x0, x1)), Some((_, y1))) = (span(points.iter().map(|p| p.0)), span(points.iter().map(|p| p.1))) else {
        return Ok(false);
    };
    let lost: Vec<f64> = numbers.iter().filter(|(_, r)| r.status != "completed").map(|(x, _)| *x).collect();
    let y1 = y1 * 1.08;
    let root = SVGBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(format!("{metric} against {key}"), ("sans-serif", 16))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(64)
        .build_cartesian_2d(x0..x1, 0.0..y1)
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .max_light_lines(1)
        .x_desc(key)
        .y_desc(metric)
        .y_label_formatter(&|v| format!("{v:.1e}"))
        .draw()
        .map_err(plot_err)?;
    chart
        .draw_series(points.iter().map(|p| Circle::new(*p, 2, BLUE.mix(0.6).filled())))
        .map_err(plot_err)?
        .label("completed")
        .legend(|(x, y)| Circle::new((x + 8, y), 3, BLUE.filled()));
    if !lost.is_empty() {
        chart
            .draw_series(lost.iter().map(|x| Cross::new((*x, y1 * 0.97), 4, RED.stroke_width(2))))
            .map_err(plot_err)?
            .label("not completed (drawn at the top)")
            .legend(|(x, y)| Cross::new((x + 8, y), 4, RED.stroke_width(2)));
    }
    chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw().map_err(plot_err)?;
    root.present().map_err(plot_err)?;
    Ok(true)
}
