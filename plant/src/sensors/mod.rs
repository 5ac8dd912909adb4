//! The vehicle's sensors: what the plant measures of its own true state, each sensor at its own
//! rate and latency, with white noise, a bias that may wander, quantization and saturation.
//!
//! Declared in the scenario's `[sensors]` table, one sub-table per sensor (`position`, `yaw`,
//! `gyro`, `accel`); a sensor that is not declared is the paper's: position and yaw exact every
//! tick, no IMU (its readings zero and never fresh). Each sub-table may start from a `preset`
//! (see [`Preset`], with the sources of its figures) and override any of its keys.
//!
//! Every draw is counter-based ([`lockstep::random::Stream`]): the noise of sample `s` on axis
//! `i` is a pure function of `(seed, sensor, s, i)`, so a restarted plant process, the
//! multi-process run and the in-process run all measure the same. The bias random walk is a sum
//! of such draws, one per sample.

use std::collections::VecDeque;

use lockstep::random::Stream;
use lockstep::samples::{MeasurementSample, fresh};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

mod presets;
pub use presets::Preset;

/// A figure given per axis: one number for every axis, or one per axis.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum PerAxis {
    /// The same on every axis.
    All(f64),
    /// `(x, y, z)` of the sensor's frame.
    Each([f64; 3]),
}

impl PerAxis {
    /// The three axes.
    pub fn axes(&self) -> [f64; 3] {
        match *self {
            PerAxis::All(v) => [v; 3],
            PerAxis::Each(v) => v,
        }
    }
}

/// One sensor's error model, as declared (every key optional, over the preset's or the exact
/// sensor's values).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorSpec {
    /// Start from this preset.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub preset: Option<Preset>,
    /// A reading every this many ticks (1: every tick).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub period_ticks: Option<u32>,
    /// A reading is delivered this many ticks after it was taken.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub latency_ticks: Option<u32>,
    /// White noise, standard deviation per sample, in the sensor's unit (m, rad, rad/s, m/s²).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub noise_std: Option<PerAxis>,
    /// Bias at the start, in the sensor's unit.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bias: Option<PerAxis>,
    /// Bias random walk: the bias's standard deviation grows by this per √s (unit/√s).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bias_walk_per_sqrt_s: Option<PerAxis>,
    /// Readings are rounded to multiples of this (0: not quantized), in the sensor's unit.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub quantum: Option<f64>,
    /// Readings saturate at ±this (0: no saturation), in the sensor's unit.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub range: Option<f64>,
}

/// The sensors of a scenario (`[sensors]`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorsConfig {
    /// Position, world frame, m.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub position: Option<SensorSpec>,
    /// Yaw (heading), rad: one axis.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub yaw: Option<SensorSpec>,
    /// Gyroscope, body rates, rad/s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gyro: Option<SensorSpec>,
    /// Accelerometer, specific force in the body frame, m/s².
    #[serde(skip_serializing_if = "Option::is_none")]
    pub accel: Option<SensorSpec>,
}

/// One sensor's resolved error model.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ErrorModel {
    /// Ticks between readings, ≥ 1.
    pub period_ticks: u32,
    /// Ticks from taking a reading to delivering it.
    pub latency_ticks: u32,
    /// Per-sample σ per axis.
    pub noise_std: [f64; 3],
    /// Initial bias per axis.
    pub bias: [f64; 3],
    /// Bias walk per √s, per axis.
    pub bias_walk_per_sqrt_s: [f64; 3],
    /// Quantum (0: none).
    pub quantum: f64,
    /// Saturation (0: none).
    pub range: f64,
}

impl ErrorModel {
    /// The exact sensor: every tick, no latency, no error.
    pub const EXACT: ErrorModel = ErrorModel {
        period_ticks: 1,
        latency_ticks: 0,
        noise_std: [0.0; 3],
        bias: [0.0; 3],
        bias_walk_per_sqrt_s: [0.0; 3],
        quantum: 0.0,
        range: 0.0,
    };
}

/// Why a sensor declaration is refused: the key (relative to `[sensors]`) and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("sensors.{field}: {reason}")]
pub struct SensorError {
    /// The key, e.g. `position.noise_std`.
    pub field: String,
    /// What is wrong and what is allowed.
    pub reason: String,
}

impl SensorSpec {
    /// The model this declaration gives at `rate_hz`; `name` is the sensor's key (for errors),
    /// `axes` how many axes it has (yaw has one).
    pub fn resolve(&self, name: &str, axes: usize, rate_hz: f64) -> Result<ErrorModel, SensorError> {
        let err = |key: &str, reason: String| SensorError { field: format!("{name}.{key}"), reason };
        let mut m = self.preset.map_or(ErrorModel::EXACT, |p| ErrorModel::preset(p, rate_hz));
        if let Some(v) = self.period_ticks {
            if v == 0 {
                return Err(err("period_ticks", "must be at least 1".into()));
            }
            m.period_ticks = v;
        }
        if let Some(v) = self.latency_ticks {
            if v > MAX_LATENCY_TICKS {
                return Err(err("latency_ticks", format!("must be at most {MAX_LATENCY_TICKS}, got {v}")));
            }
            m.latency_ticks = v;
        }
        let per_axis = |key: &str, v: Option<PerAxis>, into: &mut [f64; 3], signed: bool| {
            if let Some(v) = v {
                if axes == 1 && matches!(v, PerAxis::Each(_)) {
                    return Err(err(key, format!("{name} has one axis: give one number, not three")));
                }
                let a = v.axes();
                if !a.iter().all(|x| x.is_finite() && (signed || *x >= 0.0)) {
                    let what = if signed { "finite" } else { "finite and not negative" };
                    return Err(err(key, format!("every number must be {what}, got {a:?}")));
                }
                *into = a;
            }
            Ok(())
        };
        per_axis("noise_std", self.noise_std, &mut m.noise_std, false)?;
        per_axis("bias", self.bias, &mut m.bias, true)?;
        per_axis("bias_walk_per_sqrt_s", self.bias_walk_per_sqrt_s, &mut m.bias_walk_per_sqrt_s, false)?;
        for (key, v, into) in [("quantum", self.quantum, &mut m.quantum), ("range", self.range, &mut m.range)] {
            if let Some(v) = v {
                if !(v.is_finite() && v >= 0.0) {
                    return Err(err(key, format!("must be finite and not negative (0: off), got {v}")));
                }
                *into = v;
            }
        }
        Ok(m)
    }
}

/// The longest latency a sensor may have, in ticks (what the plant holds in flight).
pub const MAX_LATENCY_TICKS: u32 = 10_000;

impl SensorsConfig {
    /// Every sensor's model at `rate_hz`, or the first refused key. `None`: an IMU sensor that is
    /// not there.
    pub fn resolve(&self, rate_hz: f64) -> Result<[Option<ErrorModel>; 4], SensorError> {
        let exact = |s: &Option<SensorSpec>, name, axes| match s {
            None => Ok(Some(ErrorModel::EXACT)),
            Some(s) => s.resolve(name, axes, rate_hz).map(Some),
        };
        let optional = |s: &Option<SensorSpec>, name| s.as_ref().map(|s| s.resolve(name, 3, rate_hz)).transpose();
        Ok([
            exact(&self.position, "position", 3)?,
            exact(&self.yaw, "yaw", 1)?,
            optional(&self.gyro, "gyro")?,
            optional(&self.accel, "accel")?,
        ])
    }

    /// The declared sensors with their keys.
    pub fn specs_mut(&mut self) -> impl Iterator<Item = (&'static str, &mut SensorSpec)> {
        [("position", &mut self.position), ("yaw", &mut self.yaw), ("gyro", &mut self.gyro), ("accel", &mut self.accel)]
            .into_iter()
            .filter_map(|(name, spec)| spec.as_mut().map(|s| (name, s)))
    }

    /// Whether the vehicle has both halves of an IMU.
    pub fn has_imu(&self) -> bool {
        self.gyro.is_some() && self.accel.is_some()
    }
}

/// The stream ids of the sensors' draws: noise of sensor `i` on `BASE + 2 i`, its bias walk on
/// `BASE + 2 i + 1` (apart from the world's streams).
const STREAM_BASE: u64 = 0x5345_4e53_0000;

/// One sensor at work: its readings in flight and its bias.
#[derive(Clone, Debug)]
struct Channel {
    model: ErrorModel,
    noise: Stream,
    walk: Stream,
    /// Walk increment σ per sample.
    walk_step: [f64; 3],
    bias: [f64; 3],
    /// Readings taken, not yet delivered: (tick taken, value).
    in_flight: VecDeque<(u64, [f64; 3])>,
    /// The last delivered reading: (tick taken, value).
    last: Option<(u64, [f64; 3])>,
}

impl Channel {
    fn new(model: ErrorModel, seed: u64, index: u64, period_s: f64) -> Self {
        let sample_s = period_s * f64::from(model.period_ticks);
        Self {
            model,
            noise: Stream::new(seed, STREAM_BASE + 2 * index),
            walk: Stream::new(seed, STREAM_BASE + 2 * index + 1),
            walk_step: model.bias_walk_per_sqrt_s.map(|w| w * sample_s.sqrt()),
            bias: model.bias,
            in_flight: VecDeque::with_capacity(model.latency_ticks as usize / model.period_ticks as usize + 2),
            last: None,
        }
    }

    fn reset(&mut self) {
        self.bias = self.model.bias;
        self.in_flight.clear();
        self.last = None;
    }

    /// Takes a reading of `truth` at tick `k` if one is due, then delivers what is due at `k`.
    /// True if a reading was delivered at `k`.
    fn tick(&mut self, k: u64, truth: [f64; 3], axes: usize) -> bool {
        let m = &self.model;
        if k.is_multiple_of(u64::from(m.period_ticks)) {
            let mut value = [0.0; 3];
            for (i, v) in value.iter_mut().enumerate().take(axes) {
                let lane = i as u64;
                // Exact axes keep the truth's bits (no `+ 0.0`: −0 stays −0).
                let mut x = truth[i];
                if self.bias[i] != 0.0 {
                    x += self.bias[i];
                }
                if m.noise_std[i] != 0.0 {
                    x += m.noise_std[i] * self.noise.normal(k, lane);
                }
                if m.quantum > 0.0 {
                    x = (x / m.quantum).round() * m.quantum;
                }
                if m.range > 0.0 {
                    x = x.clamp(-m.range, m.range);
                }
                *v = x;
                if self.walk_step[i] != 0.0 {
                    self.bias[i] += self.walk_step[i] * self.walk.normal(k, lane);
                }
            }
            self.in_flight.push_back((k, value));
        }
        let mut delivered = false;
        while let Some(&(taken, value)) = self.in_flight.front() {
            if taken + u64::from(m.latency_ticks) > k {
                break;
            }
            self.in_flight.pop_front();
            self.last = Some((taken, value));
            delivered = true;
        }
        delivered
    }
}

/// The sensor suite of one vehicle.
#[derive(Clone, Debug)]
pub struct Sensors {
    /// Position and yaw are the paper's exact sensors: the truth is handed over, no queue.
    exact: bool,
    position: Channel,
    yaw: Channel,
    gyro: Option<Channel>,
    accel: Option<Channel>,
}

/// What the sensors see of the vehicle at one tick.
#[derive(Clone, Copy, Debug, Default)]
pub struct Truth {
    /// Position, world frame, m.
    pub pos_world_m: Vector3<f64>,
    /// Yaw, rad.
    pub yaw_rad: f64,
    /// Body rates, rad/s.
    pub omega_body_rad_s: Vector3<f64>,
    /// Specific force in the body frame, m/s².
    pub specific_force_body_mps2: Vector3<f64>,
}

impl Sensors {
    /// The suite from resolved models ([`SensorsConfig::resolve`]), seeded with the run's seed.
    pub fn new(models: [Option<ErrorModel>; 4], seed: u64, period_s: f64) -> Self {
        let ch = |i: usize| models[i].map(|m| Channel::new(m, seed, i as u64, period_s));
        let exact = |m: Option<ErrorModel>| m.is_none_or(|m| m == ErrorModel::EXACT);
        Self {
            exact: exact(models[0]) && exact(models[1]),
            position: ch(0).unwrap_or_else(|| Channel::new(ErrorModel::EXACT, seed, 0, period_s)),
            yaw: ch(1).unwrap_or_else(|| Channel::new(ErrorModel::EXACT, seed, 1, period_s)),
            gyro: ch(2),
            accel: ch(3),
        }
    }

    /// The paper's sensors: position and yaw exact every tick, no IMU.
    pub fn exact() -> Self {
        Self::new([Some(ErrorModel::EXACT), Some(ErrorModel::EXACT), None, None], 0, 1.0)
    }

    /// Back to the start (a restarted plant): nothing in flight, the initial biases.
    pub fn reset(&mut self) {
        for c in [Some(&mut self.position), Some(&mut self.yaw), self.gyro.as_mut(), self.accel.as_mut()]
            .into_iter()
            .flatten()
        {
            c.reset();
        }
    }

    /// The measurement of tick `k`: every sensor takes its reading if due and delivers what is
    /// due. A sensor that has delivered nothing yet reports zeros, not fresh, stamped 0.
    pub fn measure(&mut self, k: u64, truth: &Truth) -> MeasurementSample {
        let mut m = MeasurementSample { tick: k, ..Default::default() };
        let pos: [f64; 3] = truth.pos_world_m.into();
        if self.exact {
            // The paper's sensors, bit for bit: the truth itself, no queue.
            m.pos_world_m = pos;
            m.yaw_rad = truth.yaw_rad;
            m.fresh = fresh::POSITION | fresh::YAW;
            m.stamp_tick[0] = k;
            m.stamp_tick[1] = k;
        } else {
            if self.position.tick(k, pos, 3) {
                m.fresh |= fresh::POSITION;
            }
            if self.yaw.tick(k, [truth.yaw_rad, 0.0, 0.0], 1) {
                m.fresh |= fresh::YAW;
            }
            if let Some((s, v)) = self.position.last {
                (m.stamp_tick[0], m.pos_world_m) = (s, v);
            }
            if let Some((s, v)) = self.yaw.last {
                (m.stamp_tick[1], m.yaw_rad) = (s, v[0]);
            }
        }
        let imu: [(Option<&mut Channel>, Vector3<f64>, u32, usize); 2] = [
            (self.gyro.as_mut(), truth.omega_body_rad_s, fresh::GYRO, 2),
            (self.accel.as_mut(), truth.specific_force_body_mps2, fresh::ACCEL, 3),
        ];
        for (channel, value, bit, slot) in imu {
            let Some(c) = channel else { continue };
            if c.tick(k, value.into(), 3) {
                m.fresh |= bit;
            }
            if let Some((s, v)) = c.last {
                m.stamp_tick[slot] = s;
                if slot == 2 {
                    m.gyro_body_rad_s = v;
                } else {
                    m.accel_body_mps2 = v;
                }
            }
        }
        m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn truth(k: u64) -> Truth {
        let t = k as f64 * 1e-3;
        Truth {
            pos_world_m: Vector3::new(t.cos(), t.sin(), 0.5 * t),
            yaw_rad: 0.1 * t,
            omega_body_rad_s: Vector3::new(0.0, 0.0, 0.0),
            specific_force_body_mps2: Vector3::new(0.0, 0.0, 9.81),
        }
    }

    fn run(config: &SensorsConfig, ticks: u64, seed: u64) -> Vec<MeasurementSample> {
        let mut s = Sensors::new(config.resolve(1000.0).expect("valid"), seed, 1e-3);
        (0..ticks).map(|k| s.measure(k, &truth(k))).collect()
    }

    fn preset(p: Preset) -> Option<SensorSpec> {
        Some(SensorSpec { preset: Some(p), ..Default::default() })
    }

    #[test]
    fn the_default_is_the_papers_exact_sensor() {
        for m in run(&SensorsConfig::default(), 100, 1) {
            let k = m.tick;
            assert_eq!(m.pos_world_m, <[f64; 3]>::from(truth(k).pos_world_m));
            assert_eq!(m.yaw_rad, truth(k).yaw_rad);
            assert_eq!((m.fresh, m.stamp_tick), (fresh::POSITION | fresh::YAW, [k, k, 0, 0]));
            assert_eq!((m.gyro_body_rad_s, m.accel_body_mps2), ([0.0; 3], [0.0; 3]));
        }
    }

    #[test]
    fn an_exact_sensor_declared_beside_a_noisy_one_is_still_the_truth_bit_for_bit() {
        // The queue (not the exact fast path, which needs both exact) delivers the truth's bits.
        let c = SensorsConfig {
            position: Some(SensorSpec { period_ticks: Some(1), ..Default::default() }),
            yaw: preset(Preset::MocapYaw),
            ..Default::default()
        };
        for m in run(&c, 200, 5) {
            let truth: [f64; 3] = truth(m.tick).pos_world_m.into();
            assert_eq!(m.pos_world_m.map(f64::to_bits), truth.map(f64::to_bits));
            assert!(m.is_fresh(fresh::POSITION) && m.stamp_tick[0] == m.tick);
        }
    }

    #[test]
    fn rate_and_latency_are_as_declared() {
        // Motion capture: a reading every 5 ticks, delivered 5 ticks later.
        let c = SensorsConfig { position: preset(Preset::Mocap), ..Default::default() };
        let ms = run(&c, 1000, 3);
        let fresh_ticks: Vec<u64> = ms.iter().filter(|m| m.is_fresh(fresh::POSITION)).map(|m| m.tick).collect();
        assert_eq!(fresh_ticks.len(), 199, "ticks 5, 10, ..., 995");
        assert!(fresh_ticks.iter().all(|k| k % 5 == 0 && *k >= 5));
        for m in &ms[5..] {
            // The reading held is the latest one taken at least 5 ticks ago.
            assert_eq!(m.stamp_tick[0], (m.tick - 5) / 5 * 5, "tick {}", m.tick);
        }
        assert!(ms[..5].iter().all(|m| !m.is_fresh(fresh::POSITION) && m.pos_world_m == [0.0; 3]));
    }

    #[test]
    fn noise_bias_and_walk_have_the_declared_statistics() {
        // 200 000 samples at 1 kHz: σ, bias and the walk's spread across seeds.
        let spec = SensorSpec {
            noise_std: Some(PerAxis::Each([0.01, 0.02, 0.05])),
            bias: Some(PerAxis::All(0.1)),
            ..Default::default()
        };
        let c = SensorsConfig { gyro: Some(spec), accel: preset(Preset::MemsAccel), ..Default::default() };
        let n = 200_000u64;
        let ms = run(&c, n, 7);
        for (axis, sigma) in [0.01, 0.02, 0.05].into_iter().enumerate() {
            let e: Vec<f64> = ms.iter().map(|m| m.gyro_body_rad_s[axis]).collect();
            let mean = e.iter().sum::<f64>() / n as f64;
            let sd = (e.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64).sqrt();
            // Standard error of the mean σ/√n ≈ 1e-4 σ·…: 5 standard errors; σ within 1 %.
            assert!((mean - 0.1).abs() < 5.0 * sigma / (n as f64).sqrt(), "axis {axis}: mean {mean}");
            assert!((sd / sigma - 1.0).abs() < 0.01, "axis {axis}: σ {sd} against {sigma}");
            // White: neighbouring samples uncorrelated (|ρ₁| < 4/√n).
            let r1 = e.windows(2).map(|w| (w[0] - mean) * (w[1] - mean)).sum::<f64>() / (n as f64 * sd * sd);
            assert!(r1.abs() < 4.0 / (n as f64).sqrt(), "axis {axis}: lag-1 correlation {r1}");
        }
        // The accelerometer's walk: after 10 s the bias has spread by 1e-3·√10 per axis. Across
        // 400 seeds (1200 axis samples) the spread of the drift is within 10 % of that.
        let walk = 1e-3 * 10f64.sqrt();
        let mut drifts = Vec::new();
        for seed in 0..400 {
            let mut s = Sensors::new(c.resolve(1000.0).expect("valid"), seed, 1e-3);
            for k in 0..10_000 {
                s.measure(k, &truth(k));
            }
            let accel = s.accel.as_ref().expect("accel");
            drifts.extend((0..3).map(|i| accel.bias[i] - 0.05));
        }
        let sd = (drifts.iter().map(|d| d * d).sum::<f64>() / drifts.len() as f64).sqrt();
        assert!((sd / walk - 1.0).abs() < 0.1, "walk spread {sd} against {walk}");
    }

    #[test]
    fn quantization_saturation_and_determinism() {
        let spec = SensorSpec {
            noise_std: Some(PerAxis::All(0.3)),
            quantum: Some(0.25),
            range: Some(10.0),
            ..Default::default()
        };
        let c = SensorsConfig { accel: Some(spec), ..Default::default() };
        let a = run(&c, 2000, 11);
        for m in &a {
            for v in m.accel_body_mps2 {
                assert!(v.abs() <= 10.0 && (v / 0.25).fract() == 0.0, "{v}");
            }
        }
        assert!(a.iter().any(|m| m.accel_body_mps2[2] == 10.0), "9.81 + noise saturates at 10");
        assert_eq!(a, run(&c, 2000, 11), "same seed, same readings");
        assert_ne!(a, run(&c, 2000, 12), "another seed, other readings");
        // A restart re-takes the same readings: each draw is a function of the tick.
        let mut s = Sensors::new(c.resolve(1000.0).expect("valid"), 11, 1e-3);
        for k in 0..500 {
            s.measure(k, &truth(k));
        }
        s.reset();
        assert_eq!(s.measure(1000, &truth(1000)), a[1000]);
    }

    #[test]
    fn bad_declarations_name_the_key() {
        let bad = |spec: SensorSpec, sensor: &str| {
            let mut c = SensorsConfig::default();
            match sensor {
                "yaw" => c.yaw = Some(spec),
                _ => c.position = Some(spec),
            }
            c.resolve(1000.0).expect_err("refused").field
        };
        assert_eq!(
            bad(SensorSpec { period_ticks: Some(0), ..Default::default() }, "position"),
            "position.period_ticks"
        );
        assert_eq!(
            bad(SensorSpec { noise_std: Some(PerAxis::All(-1.0)), ..Default::default() }, "position"),
            "position.noise_std"
        );
        assert_eq!(bad(SensorSpec { bias: Some(PerAxis::Each([1.0; 3])), ..Default::default() }, "yaw"), "yaw.bias");
        assert_eq!(bad(SensorSpec { range: Some(f64::NAN), ..Default::default() }, "position"), "position.range");
    }
}
