//! A figure of line plots as SVG, written so that what it draws can be read back: each curve is
//! one `<polyline>` in page units at full precision, and its panel says how data map to the
//! page (`data-transform="sx tx sy ty"`: `px = sx·x + tx`, `py = ty − sy·y`), so the data come
//! back to within rounding; the curve names its series (`data-name`) and where in the MCAP it
//! comes from (`data-mcap`).
//!
//! plotters (which draws the campaign report) writes pixel coordinates with nothing to tell one
//! curve from another, so a test could not compare a figure with the recording it came from.

use std::fmt::Write;

/// Page width, px.
const WIDTH_PX: f64 = 1000.0;
/// One panel's height, px.
const PANEL_HEIGHT_PX: f64 = 250.0;
/// The figure's title band, px.
const TITLE_PX: f64 = 36.0;
/// Plot area margins inside a panel: left (tick labels, axis name), right, top (panel title), bottom.
const MARGIN_PX: [f64; 4] = [78.0, 16.0, 26.0, 38.0];
/// Ticks per axis, about.
const TICKS: f64 = 6.0;
/// A curve keeps at most this many min/max pairs (the plot is about 900 px wide).
pub const BUCKETS: usize = 900;
/// Line colours, in order (matplotlib's, which a reader of papers knows).
const COLOURS: [&str; 8] = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f"];

/// One series: `(x, y)` points in data units.
#[derive(Clone, Debug)]
pub struct Curve {
    /// The legend's name, with its unit.
    pub name: String,
    /// Where its values come from in the MCAP (see `report`'s module doc for the grammar).
    pub mcap: String,
    pub points: Vec<(f64, f64)>,
    /// Drawn dashed (a reference, a truth).
    pub dashed: bool,
}

impl Curve {
    /// A time series from per-tick values, kept to [`BUCKETS`] min/max pairs.
    pub fn series(name: &str, mcap: &str, t_s: &[f64], values: &[f64]) -> Self {
        Self { name: name.into(), mcap: mcap.into(), points: decimate(t_s, values, BUCKETS), dashed: false }
    }
    pub fn dashed(mut self) -> Self {
        self.dashed = true;
        self
    }
}

/// A mark on the time axis (a fault, a restart).
#[derive(Clone, Debug)]
pub struct Mark {
    pub t_s: f64,
    pub label: String,
}

/// How a panel's points reach the page.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Axes {
    /// x and y as they are, with ticks.
    Plain,
    /// Three coordinates seen from an azimuth and an elevation (degrees): each curve's points are
    /// the projection `(u, v)` (see [`project`]), the panel says the angles.
    Projected { azimuth_deg: f64, elevation_deg: f64 },
}

#[derive(Clone, Debug)]
pub struct Panel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub curves: Vec<Curve>,
    pub marks: Vec<Mark>,
    pub axes: Axes,
    /// The y axis spans only the points from this x on (a start-up transient would flatten the
    /// rest); the earlier ones are still in the curve, clipped.
    pub y_from: Option<f64>,
}

impl Panel {
    pub fn new(title: &str, x_label: &str, y_label: &str, curves: Vec<Curve>) -> Self {
        Self {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            curves,
            marks: Vec::new(),
            axes: Axes::Plain,
            y_from: None,
        }
    }
    pub fn with_marks(mut self, marks: &[Mark]) -> Self {
        self.marks = marks.to_vec();
        self
    }
}

#[derive(Clone, Debug)]
pub struct Figure {
    pub title: String,
    pub panels: Vec<Panel>,
    /// Panels per row.
    pub columns: usize,
}

/// `(u, v)` of the point `p` seen from `azimuth` and `elevation` (radians): `u` along the
/// screen's right, `v` up.
pub fn project(p: [f64; 3], azimuth_rad: f64, elevation_rad: f64) -> (f64, f64) {
    let (sa, ca) = azimuth_rad.sin_cos();
    let (se, ce) = elevation_rad.sin_cos();
    let u = -p[0] * sa + p[1] * ca;
    let v = p[2] * ce - (p[0] * ca + p[1] * sa) * se;
    (u, v)
}

/// Per bucket of consecutive samples, the smallest and the largest (in their time order), so
/// that a peak survives; the first and last samples are kept. Non-finite values are left out.
pub fn decimate(t_s: &[f64], values: &[f64], buckets: usize) -> Vec<(f64, f64)> {
    let all: Vec<(f64, f64)> =
        t_s.iter().zip(values).map(|(&t, &v)| (t, v)).filter(|(t, v)| t.is_finite() && v.is_finite()).collect();
    if all.len() <= 2 * buckets.max(1) {
        return all;
    }
    let per = all.len().div_ceil(buckets);
    let mut out = Vec::with_capacity(2 * buckets + 2);
    for chunk in all.chunks(per) {
        let lo = chunk.iter().enumerate().min_by(|a, b| a.1.1.total_cmp(&b.1.1)).map_or(0, |(i, _)| i);
        let hi = chunk.iter().enumerate().max_by(|a, b| a.1.1.total_cmp(&b.1.1)).map_or(0, |(i, _)| i);
        let (first, second) = if lo <= hi { (lo, hi) } else { (hi, lo) };
        out.push(chunk[first]);
        if second != first {
            out.push(chunk[second]);
        }
    }
    if let (Some(&last), Some(&kept)) = (all.last(), out.last())
        && last != kept
    {
        out.push(last);
    }
    out
}

/// `[lo, hi]` of the values, widened a little and never empty.
fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = if hi > lo { 0.04 * (hi - lo) } else { lo.abs().max(1e-3) * 0.1 };
    (lo - pad, hi + pad)
}

/// Round tick positions in `[lo, hi]`: steps of 1, 2 or 5 times a power of ten.
fn ticks(lo: f64, hi: f64) -> Vec<f64> {
    let raw = (hi - lo) / TICKS;
    let magnitude = 10f64.powf(raw.log10().floor());
    // The finest round step that gives no more than about 1.5 × TICKS ticks.
    let step =
        [1.0, 2.0, 5.0, 10.0].iter().map(|m| m * magnitude).find(|s| *s >= raw / 1.5).unwrap_or(10.0 * magnitude);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    (first..=last).map(|i| i as f64 * step).collect()
}

fn label(v: f64) -> String {
    let s = format!("{v:.6}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".into() } else { s.into() }
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

impl Figure {
    /// The whole figure as an SVG document.
    pub fn to_svg(&self) -> String {
        let columns = self.columns.max(1);
        let rows = self.panels.len().div_ceil(columns);
        let height = TITLE_PX + rows as f64 * PANEL_HEIGHT_PX;
        let mut s = String::new();
        let _ = write!(
            s,
            r#"<?xml version="1.0" encoding="UTF-8"?>
<svg xmlns="http://www.w3.org/2000/svg" width="{WIDTH_PX}" height="{height}" viewBox="0 0 {WIDTH_PX} {height}" font-family="sans-serif" font-size="11">
<rect width="100%" height="100%" fill="white"/>
<text class="title" x="{}" y="24" text-anchor="middle" font-size="15">{}</text>
"#,
            WIDTH_PX / 2.0,
            escape(&self.title)
        );
        let panel_width = WIDTH_PX / columns as f64;
        for (i, panel) in self.panels.iter().enumerate() {
            let x0 = (i % columns) as f64 * panel_width;
            let y0 = TITLE_PX + (i / columns) as f64 * PANEL_HEIGHT_PX;
            panel.write(&mut s, i, x0, y0, panel_width);
        }
        s.push_str("</svg>\n");
        s
    }
}

impl Panel {
    fn write(&self, s: &mut String, index: usize, x0: f64, y0: f64, width: f64) {
        let [ml, mr, mt, mb] = MARGIN_PX;
        let (left, top) = (x0 + ml, y0 + mt);
        let (w, h) = (width - ml - mr, PANEL_HEIGHT_PX - mt - mb);
        let points = || self.curves.iter().flat_map(|c| c.points.iter());
        let (xlo, xhi) = range(points().map(|p| p.0).chain(self.marks.iter().map(|m| m.t_s)));
        let from = self.y_from.unwrap_or(f64::NEG_INFINITY);
        let (ylo, yhi) = range(points().filter(|p| p.0 >= from).map(|p| p.1));
        // Data → page: px = sx·x + tx, py = −sy·y + ty.
        let (sx, sy) = (w / (xhi - xlo), h / (yhi - ylo));
        let (tx, ty) = (left - sx * xlo, top + h + sy * ylo);
        let axes = match self.axes {
            Axes::Plain => String::new(),
            Axes::Projected { azimuth_deg, elevation_deg } => {
                format!(r#" data-azimuth-deg="{azimuth_deg}" data-elevation-deg="{elevation_deg}""#)
            }
        };
        let _ = writeln!(
            s,
            r##"<g class="panel" data-title="{}" data-transform="{sx} {tx} {sy} {ty}"{axes}>
<clipPath id="clip{index}"><rect x="{left}" y="{top}" width="{w}" height="{h}"/></clipPath>
<rect x="{left}" y="{top}" width="{w}" height="{h}" fill="none" stroke="#444"/>
<text x="{}" y="{}" text-anchor="middle" font-size="12">{}</text>"##,
            escape(&self.title),
            left + w / 2.0,
            y0 + 17.0,
            escape(&self.title)
        );
        if self.axes == Axes::Plain {
            grid(s, (left, top, w, h), (xlo, xhi, ylo, yhi), (sx, tx, sy, ty));
        }
        let _ = writeln!(
            s,
            r#"<text x="{}" y="{}" text-anchor="middle">{}</text><text transform="translate({},{}) rotate(-90)" text-anchor="middle">{}</text>"#,
            left + w / 2.0,
            top + h + 30.0,
            escape(&self.x_label),
            x0 + 14.0,
            top + h / 2.0,
            escape(&self.y_label)
        );
        for m in &self.marks {
            let px = sx * m.t_s + tx;
            let _ = writeln!(
                s,
                r##"<line class="mark" data-t="{}" data-label="{}" x1="{px:.2}" y1="{top}" x2="{px:.2}" y2="{}" stroke="#d62728" stroke-dasharray="2,3"><title>{}</title></line>"##,
                m.t_s,
                escape(&m.label),
                top + h,
                escape(&m.label)
            );
        }
        let _ = writeln!(s, r#"<g class="data" clip-path="url(#clip{index})">"#);
        for (i, c) in self.curves.iter().enumerate() {
            let dash = if c.dashed { r#" stroke-dasharray="6,3""# } else { "" };
            let _ = write!(
                s,
                r#"<polyline class="curve" data-name="{}" data-mcap="{}" fill="none" stroke="{}" stroke-width="1.3"{dash} points=""#,
                escape(&c.name),
                escape(&c.mcap),
                COLOURS[i % COLOURS.len()]
            );
            // Page units at full precision, so that the data come back through the panel's
            // `data-transform` to within rounding (a `transform` on data units would need
            // `vector-effect`, which not every renderer honours).
            for (j, (x, y)) in c.points.iter().enumerate() {
                let _ = write!(s, "{}{},{}", if j == 0 { "" } else { " " }, sx * x + tx, ty - sy * y);
            }
            s.push_str("\"/>\n");
        }
        s.push_str("</g>\n");
        self.legend(s, left + w, top);
        s.push_str("</g>\n");
    }

    /// The legend, top right inside the plot whose right edge is `right`.
    fn legend(&self, s: &mut String, right: f64, top: f64) {
        // The legend, top right inside the plot.
        for (i, c) in self.curves.iter().enumerate() {
            let (lx, ly) = (right - 170.0, top + 12.0 + 14.0 * i as f64);
            let dash = if c.dashed { r#" stroke-dasharray="6,3""# } else { "" };
            let _ = writeln!(
                s,
                r##"<rect x="{}" y="{}" width="166" height="14" fill="white" fill-opacity="0.8"/><line x1="{lx}" y1="{ly}" x2="{}" y2="{ly}" stroke="{}" stroke-width="2"{dash}/><text x="{}" y="{}">{}</text>"##,
                lx - 4.0,
                ly - 8.0,
                lx + 18.0,
                COLOURS[i % COLOURS.len()],
                lx + 22.0,
                ly + 4.0,
                escape(&c.name)
            );
        }
    }
}

/// The grid lines and their labels of a plain panel: its plot rectangle `(left, top, w, h)`,
/// the data ranges `(xlo, xhi, ylo, yhi)`, and the data → page transform `(sx, tx, sy, ty)`.
fn grid(
    s: &mut String,
    (left, top, w, h): (f64, f64, f64, f64),
    (xlo, xhi, ylo, yhi): (f64, f64, f64, f64),
    (sx, tx, sy, ty): (f64, f64, f64, f64),
) {
    for x in ticks(xlo, xhi) {
        let px = sx * x + tx;
        let _ = writeln!(
            s,
            r##"<line x1="{px:.2}" y1="{top}" x2="{px:.2}" y2="{}" stroke="#ddd"/><text x="{px:.2}" y="{}" text-anchor="middle">{}</text>"##,
            top + h,
            top + h + 14.0,
            label(x)
        );
    }
    for y in ticks(ylo, yhi) {
        let py = -sy * y + ty;
        let _ = writeln!(
            s,
            r##"<line x1="{left}" y1="{py:.2}" x2="{}" y2="{py:.2}" stroke="#ddd"/><text x="{}" y="{:.2}" text-anchor="end">{}</text>"##,
            left + w,
            left - 4.0,
            py + 4.0,
            label(y)
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decimation_keeps_the_peaks_the_ends_and_the_time_order() {
        let t: Vec<f64> = (0..10_000).map(|k| k as f64 * 1e-3).collect();
        let mut v: Vec<f64> = t.iter().map(|t| t.sin()).collect();
        v[4321] = 50.0;
        v[777] = -50.0;
        let d = decimate(&t, &v, 100);
        assert!(d.len() <= 202, "{}", d.len());
        assert!(d.contains(&(t[4321], 50.0)) && d.contains(&(t[777], -50.0)));
        assert_eq!(d.first(), Some(&(0.0, 0.0)));
        assert_eq!(d.last(), Some(&(t[9999], v[9999])));
        assert!(d.windows(2).all(|w| w[0].0 < w[1].0));
    }

    #[test]
    fn ticks_are_round_and_inside() {
        let t = ticks(-0.013, 0.112);
        assert!(t.len() >= 4 && t.len() <= 13, "{t:?}");
        assert!(t.iter().all(|v| (-0.013..=0.112).contains(v)));
        assert_eq!(label(0.02), "0.02");
        assert_eq!(label(-0.0), "0");
    }

    #[test]
    fn a_curve_is_written_as_its_data() {
        let c = Curve::series("x (m)", "/state.pos_world_m[0]", &[0.0, 0.001, 0.002], &[1.5, -0.25, 3.0]);
        let f = Figure { title: "t".into(), panels: vec![Panel::new("p", "t (s)", "m", vec![c])], columns: 1 };
        let svg = f.to_svg();
        assert!(svg.contains(r#"data-name="x (m)" data-mcap="/state.pos_world_m[0]""#), "{svg}");
        let points = svg.split(r#"points=""#).nth(1).and_then(|p| p.split('"').next()).unwrap_or_default();
        let transform = svg.split(r#"data-transform=""#).nth(1).and_then(|p| p.split('"').next()).unwrap_or_default();
        let [sx, tx, sy, ty]: [f64; 4] = transform
            .split(' ')
            .map(|v| v.parse().unwrap_or(f64::NAN))
            .collect::<Vec<_>>()
            .try_into()
            .unwrap_or_default();
        let back: Vec<(f64, f64)> = points
            .split(' ')
            .filter_map(|p| p.split_once(','))
            .map(|(x, y)| {
                ((x.parse::<f64>().unwrap_or(f64::NAN) - tx) / sx, (ty - y.parse::<f64>().unwrap_or(f64::NAN)) / sy)
            })
            .collect();
        let want = [(0.0, 1.5), (0.001, -0.25), (0.002, 3.0)];
        assert_eq!(back.len(), 3, "{svg}");
        for ((x, y), (wx, wy)) in back.iter().zip(want) {
            assert!((x - wx).abs() < 1e-12 && (y - wy).abs() < 1e-12, "{back:?}");
        }
    }
}
