//! The sensor presets: typical sensors as a starting point (each figure with its source), and
//! the rule every preset follows: it fills what the declaration leaves unset, never overrides.

use serde::{Deserialize, Serialize};

use super::{ErrorModel, PerAxis, SensorSpec};

/// A typical sensor, as a starting point: a sub-table's `preset`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Preset {
    /// Optical motion capture (position): 200 Hz, σ = 1 mm per axis, 5 ms latency. Vicon and
    /// OptiTrack quote 100-360 Hz at sub-millimetre precision over a small volume and a few ms
    /// of end-to-end latency; 1 mm is a lab-sized volume, not the vendors' best case.
    Mocap,
    /// Motion capture's heading (yaw): 200 Hz, σ = 0.01 rad, 5 ms latency.
    MocapYaw,
    /// A single-band GNSS receiver (position): 10 Hz, σ = 2 cm horizontal and 5 cm vertical,
    /// 100 ms latency (u-blox M8/M9 class with RTK corrections: centimetres, 5-20 Hz navigation
    /// rate, ~0.1 s solution latency; vertical error about twice the horizontal).
    Gnss,
    /// A consumer MEMS gyroscope at 1 kHz: σ = 0.005 rad/s per sample, constant bias 0.01 rad/s
    /// per axis, bias walk 1e-4 rad/s/√s, ±35 rad/s (±2000 °/s) range (InvenSense ICM-20602 / Bosch
    /// BMI088 class: noise density ~0.01 °/s/√Hz, i.e. ~0.005 rad/s at a 1 kHz bandwidth;
    /// uncalibrated bias of tenths of a degree per second).
    MemsGyro,
    /// A consumer MEMS accelerometer at 1 kHz: σ = 0.05 m/s² per sample, bias 0.05 m/s² per axis,
    /// bias walk 1e-3 m/s²/√s, ±160 m/s² (±16 g) range (same class: ~150 µg/√Hz noise density).
    MemsAccel,
}

impl ErrorModel {
    /// A preset's model at `rate_hz` (its rates and latencies are in seconds, rounded to ticks).
    pub fn preset(p: Preset, rate_hz: f64) -> ErrorModel {
        let ticks = |s: f64| ((s * rate_hz).round() as u32).max(1);
        let latency = |s: f64| (s * rate_hz).round() as u32;
        let m = |hz: f64, latency_s: f64, noise: [f64; 3], bias: [f64; 3], walk: [f64; 3], range: f64| ErrorModel {
            period_ticks: ticks(1.0 / hz),
            latency_ticks: latency(latency_s),
            noise_std: noise,
            bias,
            bias_walk_per_sqrt_s: walk,
            quantum: 0.0,
            range,
        };
        match p {
            Preset::Mocap => m(200.0, 0.005, [0.001; 3], [0.0; 3], [0.0; 3], 0.0),
            Preset::MocapYaw => m(200.0, 0.005, [0.01; 3], [0.0; 3], [0.0; 3], 0.0),
            Preset::Gnss => m(10.0, 0.1, [0.02, 0.02, 0.05], [0.0; 3], [0.0; 3], 0.0),
            Preset::MemsGyro => m(1000.0, 0.0, [0.005; 3], [0.01; 3], [1e-4; 3], 35.0),
            Preset::MemsAccel => m(1000.0, 0.0, [0.05; 3], [0.05; 3], [1e-3; 3], 160.0),
        }
    }
}

impl Preset {
    /// The name a scenario gives it.
    pub fn name(self) -> &'static str {
        match self {
            Preset::Mocap => "mocap",
            Preset::MocapYaw => "mocap-yaw",
            Preset::Gnss => "gnss",
            Preset::MemsGyro => "mems-gyro",
            Preset::MemsAccel => "mems-accel",
        }
    }
}

impl SensorSpec {
    /// Sets every key this declaration leaves unset to its preset's value at `rate_hz` (a
    /// preset fills, never overrides); the keys it set, with their values as TOML. Nothing
    /// without a preset. The model [`SensorSpec::resolve`] gives is the same before and after.
    pub fn fill_from_preset(&mut self, rate_hz: f64) -> Vec<(&'static str, String)> {
        let Some(p) = self.preset else { return Vec::new() };
        let m = ErrorModel::preset(p, rate_hz);
        let per_axis = |v: [f64; 3]| if v[0] == v[1] && v[1] == v[2] { PerAxis::All(v[0]) } else { PerAxis::Each(v) };
        let text = |v: PerAxis| match v {
            PerAxis::All(x) => format!("{x:?}"),
            PerAxis::Each(a) => format!("[{:?}, {:?}, {:?}]", a[0], a[1], a[2]),
        };
        let mut filled = Vec::new();
        if self.period_ticks.is_none() {
            self.period_ticks = Some(m.period_ticks);
            filled.push(("period_ticks", m.period_ticks.to_string()));
        }
        if self.latency_ticks.is_none() {
            self.latency_ticks = Some(m.latency_ticks);
            filled.push(("latency_ticks", m.latency_ticks.to_string()));
        }
        for (key, slot, value) in [
            ("noise_std", &mut self.noise_std, m.noise_std),
            ("bias", &mut self.bias, m.bias),
            ("bias_walk_per_sqrt_s", &mut self.bias_walk_per_sqrt_s, m.bias_walk_per_sqrt_s),
        ] {
            if slot.is_none() {
                *slot = Some(per_axis(value));
                filled.push((key, text(per_axis(value))));
            }
        }
        for (key, slot, value) in [("quantum", &mut self.quantum, m.quantum), ("range", &mut self.range, m.range)] {
            if slot.is_none() {
                *slot = Some(value);
                filled.push((key, format!("{value:?}")));
            }
        }
        filled
    }
}
