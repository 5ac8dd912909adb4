//! One run of a campaign as collected (a row of `results.csv`), the metrics it carries, and the
//! quantiles the report and the pictures take of them.

use orchestrator::campaign::Campaign;
use serde_json::Value;

/// The metrics of `summary.json` a row carries, by their path in it, and their column name.
pub const METRICS: &[(&str, &str)] = &[
    ("/lateral_rms_error_m", "lateral_rms_error_m"),
    ("/rms_error_m/x", "rms_error_x_m"),
    ("/rms_error_m/y", "rms_error_y_m"),
    ("/rms_error_m/z", "rms_error_z_m"),
    ("/max_error_m/x", "max_error_x_m"),
    ("/max_error_m/y", "max_error_y_m"),
    ("/max_error_m/z", "max_error_z_m"),
    ("/max_tilt_deg", "max_tilt_deg"),
    ("/settled_max_tilt_deg", "settled_max_tilt_deg"),
    ("/max_command_rate/thrust_n_per_s", "max_thrust_rate_n_per_s"),
    ("/max_command_rate/roll_torque_nm_per_s", "max_roll_torque_rate_nm_per_s"),
    ("/max_command_rate/pitch_torque_nm_per_s", "max_pitch_torque_rate_nm_per_s"),
    ("/max_command_rate/yaw_torque_nm_per_s", "max_yaw_torque_rate_nm_per_s"),
];

/// Columns that differ from run to run of the same index (wall-clock timing), last in a row.
pub const TIMING: &[&str] = &["wall_time_s", "ticks_per_s"];

/// One run, as collected.
#[derive(Clone, Debug)]
pub struct Row {
    /// Its index.
    pub index: u64,
    /// Its value per varied key, as set (TOML).
    pub values: Vec<String>,
    /// `completed`, `diverged`, `aborted`, `timeout`, `failed`.
    pub status: String,
    /// Why it did not complete.
    pub reason: String,
    /// Ticks flown.
    pub ticks: Option<u64>,
    /// Per [`METRICS`] entry; `None` where there is none (a lost or failed run).
    pub metrics: Vec<Option<f64>>,
    /// Where it was lost.
    pub lost_tick: Option<u64>,
    /// When, s.
    pub lost_t_s: Option<f64>,
    /// What left the envelope.
    pub lost_quantity: String,
    /// The first crash's bound, m, and how long after the restart the flight was back
    /// within it for good, s (`None`: no crash, or not recovered).
    pub recovery: Option<(f64, Option<f64>)>,
    /// The trace digest.
    pub digest: String,
    /// Wall time, s, and ticks per second.
    pub timing: [Option<f64>; 2],
    /// The command that flies it alone.
    pub reproduce: String,
}

impl Row {
    pub(super) fn from_record(c: &Campaign, index: u64, v: &Value) -> Self {
        let text = |p: &str| v.pointer(p).and_then(Value::as_str).unwrap_or_default().to_string();
        let values = c
            .vary
            .iter()
            .map(|x| {
                v.pointer("/campaign/values")
                    .and_then(|m| m.get(&x.key))
                    .and_then(Value::as_str)
                    .unwrap_or("")
                    .to_string()
            })
            .collect();
        Self {
            index,
            values,
            status: text("/status"),
            reason: text("/reason"),
            ticks: v.get("ticks").and_then(Value::as_u64),
            metrics: METRICS.iter().map(|(p, _)| v.pointer(p).and_then(Value::as_f64)).collect(),
            lost_tick: v.pointer("/lost/tick").and_then(Value::as_u64),
            lost_t_s: v.pointer("/lost/t_s").and_then(Value::as_f64),
            lost_quantity: text("/lost/quantity"),
            recovery: v
                .pointer("/recovery/0/bound_m")
                .and_then(Value::as_f64)
                .map(|bound| (bound, v.pointer("/recovery/0/recovered_after_s").and_then(Value::as_f64))),
            digest: text("/trace_digest"),
            timing: [v.get("wall_time_s").and_then(Value::as_f64), v.get("ticks_per_s").and_then(Value::as_f64)],
            reproduce: text("/campaign/reproduce"),
        }
    }

    /// The metric of column `name`.
    pub fn metric(&self, name: &str) -> Option<f64> {
        METRICS.iter().position(|(_, n)| *n == name).and_then(|i| self.metrics[i])
    }

    /// A varied value as a number, if it is one (an array counts by its first element).
    pub fn number(&self, i: usize) -> Option<f64> {
        let v = self.values.get(i)?;
        let first = v.trim_start_matches('[').split(',').next()?.trim().trim_end_matches(']');
        first.parse().ok()
    }
}

impl Row {
    /// What became of the flight, in words: `flies`, `diverged at tick …`, `recovered in …`.
    pub fn outcome(&self) -> String {
        match (self.status.as_str(), self.recovery) {
            ("completed", None) => "flies".into(),
            ("completed", Some((bound, Some(t)))) => format!("recovered in {t:.2} s (within {:.1} cm)", bound * 100.0),
            ("completed", Some((bound, None))) => format!("not recovered (not back within {:.1} cm)", bound * 100.0),
            ("diverged", _) => format!(
                "diverged at tick {} ({:.2} s, {})",
                self.lost_tick.unwrap_or_default(),
                self.lost_t_s.unwrap_or_default(),
                self.lost_quantity
            ),
            (status, _) if self.reason.is_empty() => status.to_string(),
            (status, _) => format!("{status}: {}", self.reason),
        }
    }
}

/// Quantile `q` of sorted `x` (nearest rank).
pub fn quantile(x: &[f64], q: f64) -> f64 {
    if x.is_empty() {
        return f64::NAN;
    }
    x[((x.len() - 1) as f64 * q).round() as usize]
}
