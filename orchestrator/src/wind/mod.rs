//! Wind and disturbance models, evaluated by the orchestrator at each tick from simulated time.
//!
//! Force-based models (the paper's (63), constant) act on the plant directly. Velocity-based
//! models (the 1-cosine gust, Dryden turbulence, the wind-shear profile) give the air velocity,
//! which the plant turns into force through its drag model (`plant.drag`) from its own airspeed.
//! A scenario's `[wind]` and every `[[disturbances]]` entry are summed.

use lockstep::samples::DisturbanceSample;
use serde::{Deserialize, Serialize};

use crate::random::Stream;

mod validate;

/// One foot, m (MIL-F-8785C states its low-altitude model in feet).
const FT_M: f64 = 0.3048;
/// 20 ft, m: the height of the reference wind speed `W20`.
const H20_M: f64 = 20.0 * FT_M;
/// One knot, m/s.
const KNOT_MPS: f64 = 1852.0 / 3600.0;
/// The lowest altitude the low-altitude turbulence and shear models hold at, m (10 ft).
const MIN_ALTITUDE_M: f64 = 10.0 * FT_M;

/// A disturbance model acting on the plant.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum WindConfig {
    /// No disturbance.
    #[default]
    None,
    /// The paper's horizontal force (63): `d_mx = 1.5 + 2.5 sin 4t`, `d_my = 2.5 + 1.5 sin 3t` N.
    Paper {
        /// Constant part per axis (x, y), N. Default (1.5, 2.5).
        #[serde(default = "paper_bias")]
        bias_n: [f64; 2],
        /// Sine amplitude per axis, N. Default (2.5, 1.5).
        #[serde(default = "paper_amplitude")]
        amplitude_n: [f64; 2],
        /// Sine frequency per axis, rad/s. Default (4, 3).
        #[serde(default = "paper_omega")]
        omega_rad_s: [f64; 2],
    },
    /// A constant force, torque and air velocity.
    Constant {
        /// World-frame force, N.
        #[serde(default)]
        force_world_n: [f64; 3],
        /// Body-frame torque, N·m.
        #[serde(default)]
        torque_body_nm: [f64; 3],
        /// World-frame air velocity, m/s (acts through the plant's drag).
        #[serde(default)]
        wind_world_mps: [f64; 3],
    },
    /// The discrete "1-cosine" gust: each peak scaled by `½(1 − cos(2π (t − start)/duration))`
    /// over `[start, start + duration]`, zero outside.
    Gust {
        /// When the gust begins, s.
        start_s: f64,
        /// How long it lasts (up and back down), s.
        duration_s: f64,
        /// Peak air velocity, world frame, m/s (acts through the plant's drag).
        #[serde(default)]
        peak_wind_mps: [f64; 3],
        /// Peak force, world frame, N.
        #[serde(default)]
        peak_force_n: [f64; 3],
        /// Peak torque, body frame, N·m.
        #[serde(default)]
        peak_torque_nm: [f64; 3],
    },
    /// Dryden turbulence, MIL-F-8785C / MIL-HDBK-1797 low-altitude model (see [`Dryden`]).
    Dryden {
        /// `light` (W20 = 15 kt), `moderate` (30 kt) or `severe` (45 kt). Default light.
        #[serde(default)]
        intensity: Intensity,
        /// The wind speed at 20 ft, m/s; overrides `intensity`.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        w20_mps: Option<f64>,
        /// Height above ground of the world origin, m (turbulence scale lengths and intensities
        /// are evaluated there). Default 10.
        #[serde(default = "default_agl")]
        origin_agl_m: f64,
        /// Direction the mean wind blows towards, degrees from +x towards +y: the turbulence's
        /// longitudinal axis. Default 0.
        #[serde(default)]
        direction_deg: f64,
        /// The airspeed `V` of the frozen-turbulence hypothesis, m/s. Default: the mean wind
        /// at `origin_agl_m` from the shear profile, at least 1 m/s.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        airspeed_mps: Option<f64>,
    },
    /// The mean wind's logarithmic profile with altitude (MIL-F-8785C):
    /// `u(h) = W20 ln(h/z0) / ln(20 ft/z0)`.
    Shear {
        /// The wind speed at 20 ft, m/s.
        w20_mps: f64,
        /// Direction the wind blows towards, degrees from +x towards +y. Default 0.
        #[serde(default)]
        direction_deg: f64,
        /// Height above ground of the world origin, m. Default 10.
        #[serde(default = "default_agl")]
        origin_agl_m: f64,
        /// Surface roughness length `z0`, m. Default 0.0457 (0.15 ft, the standard's value for
        /// terminal flight phases).
        #[serde(default = "default_roughness")]
        roughness_m: f64,
    },
}

/// Turbulence intensity of the low-altitude Dryden model.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Intensity {
    /// W20 = 15 kt.
    #[default]
    Light,
    /// W20 = 30 kt.
    Moderate,
    /// W20 = 45 kt.
    Severe,
}

impl Intensity {
    /// The wind speed at 20 ft, m/s.
    pub fn w20_mps(self) -> f64 {
        KNOT_MPS
            * match self {
                Intensity::Light => 15.0,
                Intensity::Moderate => 30.0,
                Intensity::Severe => 45.0,
            }
    }
}

fn paper_bias() -> [f64; 2] {
    [1.5, 2.5]
}
fn paper_amplitude() -> [f64; 2] {
    [2.5, 1.5]
}
fn paper_omega() -> [f64; 2] {
    [4.0, 3.0]
}
fn default_agl() -> f64 {
    10.0
}
fn default_roughness() -> f64 {
    0.15 * FT_M
}

/// The mean wind speed at height `h_m` above ground and its derivative `du/dh`.
fn log_profile(w20_mps: f64, roughness_m: f64, h_m: f64) -> (f64, f64) {
    let h = h_m.max(MIN_ALTITUDE_M);
    let scale = w20_mps / (H20_M / roughness_m).ln();
    let slope = if h_m > MIN_ALTITUDE_M { scale / h } else { 0.0 };
    (scale * (h / roughness_m).ln(), slope)
}

impl WindConfig {
    /// The paper's wind (63) with its own numbers.
    pub fn paper() -> Self {
        WindConfig::Paper { bias_n: paper_bias(), amplitude_n: paper_amplitude(), omega_rad_s: paper_omega() }
    }

    /// Whether the model acts through the air's velocity (and so needs the plant's drag).
    pub fn moves_air(&self) -> bool {
        match self {
            WindConfig::None | WindConfig::Paper { .. } => false,
            WindConfig::Constant { wind_world_mps, .. } => wind_world_mps.iter().any(|v| *v != 0.0),
            WindConfig::Gust { peak_wind_mps, .. } => peak_wind_mps.iter().any(|v| *v != 0.0),
            WindConfig::Dryden { .. } | WindConfig::Shear { .. } => true,
        }
    }
}

/// Dryden turbulence: three independent shaping filters driven by seeded white noise, in the
/// mean wind's axes (longitudinal `u` along `direction_deg`, lateral `v`, vertical `w` up).
///
/// Low-altitude parameters (MIL-F-8785C, `h` in ft, 10 ≤ h ≤ 1000): `L_w = h`,
/// `L_u = L_v = h / (0.177 + 0.000823 h)^1.2`, `σ_w = 0.1 W20`,
/// `σ_u = σ_v = σ_w / (0.177 + 0.000823 h)^0.4`. Spectral shapes (MIL-HDBK-1797):
/// `H_u(s) ∝ 1/(1 + τ_u s)`, `H_{v,w}(s) ∝ (1 + √3 τ s)/(1 + τ s)²`, with `τ = L/V`.
///
/// Discretization, exact for white noise held over each tick: the first-order filter is the
/// AR(1) `u_{k+1} = a u_k + σ_u √(1 − a²) n_k` with `a = e^{−T/τ_u}`; each second-order filter
/// is its state-space form `x_{k+1} = Φ x_k + L n_k`, `Φ = e^{A T}` in closed form, `L L'` the
/// noise covariance `∫₀ᵀ e^{As} B B' e^{A's} ds` (Simpson's rule, 512 panels), and its output gain
/// is set so that the stationary standard deviation is exactly `σ` (which makes the spectral
/// constant's convention moot). Every filter starts from a draw of its stationary distribution.
#[derive(Clone, Debug)]
pub struct Dryden {
    stream: Stream,
    direction_rad: f64,
    u: FirstOrder,
    v: SecondOrder,
    w: SecondOrder,
    next_tick: u64,
    /// (σ_u, σ_v, σ_w), m/s.
    pub sigma_mps: [f64; 3],
    /// (L_u, L_v, L_w), m.
    pub scale_m: [f64; 3],
}

#[derive(Clone, Debug)]
struct FirstOrder {
    a: f64,
    gain: f64,
    y: f64,
}

#[derive(Clone, Debug)]
struct SecondOrder {
    phi: [[f64; 2]; 2],
    /// Lower-triangular factor of the per-tick noise covariance.
    l: [[f64; 2]; 2],
    /// Lower-triangular factor of the stationary state covariance.
    stationary: [[f64; 2]; 2],
    c: [f64; 2],
    x: [f64; 2],
}

type M2 = [[f64; 2]; 2];

fn mul(a: &M2, b: &M2) -> M2 {
    let mut r = [[0.0; 2]; 2];
    for i in 0..2 {
        for j in 0..2 {
            r[i][j] = a[i][0] * b[0][j] + a[i][1] * b[1][j];
        }
    }
    r
}
fn transpose(a: &M2) -> M2 {
    [[a[0][0], a[1][0]], [a[0][1], a[1][1]]]
}
fn add(a: &M2, b: &M2) -> M2 {
    [[a[0][0] + b[0][0], a[0][1] + b[0][1]], [a[1][0] + b[1][0], a[1][1] + b[1][1]]]
}
fn cholesky(p: &M2) -> M2 {
    let l00 = p[0][0].max(0.0).sqrt();
    let l10 = if l00 > 0.0 { p[1][0] / l00 } else { 0.0 };
    let l11 = (p[1][1] - l10 * l10).max(0.0).sqrt();
    [[l00, 0.0], [l10, l11]]
}

impl SecondOrder {
    /// `(1 + √3 τ s)/(1 + τ s)²` as `ẋ₁ = x₂`, `ẋ₂ = (−x₁ − 2τ x₂ + n)/τ²`, `y = x₁ + √3 τ x₂`.
    fn new(tau_s: f64, period_s: f64, sigma: f64) -> Self {
        // e^{As} for the double pole −1/τ.
        let phi_at = |s: f64| -> M2 {
            let e = (-s / tau_s).exp();
            [[e * (1.0 + s / tau_s), e * s], [-e * s / (tau_s * tau_s), e * (1.0 - s / tau_s)]]
        };
        let b = [0.0, 1.0 / (tau_s * tau_s)];
        let integrand = |s: f64| -> M2 {
            let f = phi_at(s);
            let g = [f[0][0] * b[0] + f[0][1] * b[1], f[1][0] * b[0] + f[1][1] * b[1]];
            [[g[0] * g[0], g[0] * g[1]], [g[1] * g[0], g[1] * g[1]]]
        };
        const PANELS: usize = 512;
        let h = period_s / PANELS as f64;
        let mut q = [[0.0; 2]; 2];
        for i in 0..=PANELS {
            let w = if i == 0 || i == PANELS {
                1.0
            } else if i % 2 == 1 {
                4.0
            } else {
                2.0
            };
            let m = integrand(i as f64 * h);
            for r in 0..2 {
                for c in 0..2 {
                    q[r][c] += w * m[r][c] * h / 3.0;
                }
            }
        }
        let phi = phi_at(period_s);
        // Stationary covariance P = Φ P Φ' + Q by doubling: after n rounds, 2ⁿ ticks summed.
        let (mut p, mut f) = (q, phi);
        for _ in 0..64 {
            p = add(&p, &mul(&mul(&f, &p), &transpose(&f)));
            f = mul(&f, &f);
        }
        let c0 = [1.0, 3f64.sqrt() * tau_s];
        let var = c0[0] * (p[0][0] * c0[0] + p[0][1] * c0[1]) + c0[1] * (p[1][0] * c0[0] + p[1][1] * c0[1]);
        let gain = if var > 0.0 { sigma / var.sqrt() } else { 0.0 };
        Self { phi, l: cholesky(&q), stationary: cholesky(&p), c: [c0[0] * gain, c0[1] * gain], x: [0.0; 2] }
    }

    fn output(&self) -> f64 {
        self.c[0] * self.x[0] + self.c[1] * self.x[1]
    }

    fn step(&mut self, n: [f64; 2]) {
        let x = self.x;
        let p = &self.phi;
        let l = &self.l;
        self.x = [
            p[0][0] * x[0] + p[0][1] * x[1] + l[0][0] * n[0],
            p[1][0] * x[0] + p[1][1] * x[1] + l[1][0] * n[0] + l[1][1] * n[1],
        ];
    }
}

/// Lanes of the Dryden stream: one per noise input.
const LANES: [u64; 5] = [0, 1, 2, 3, 4];

impl Dryden {
    /// The turbulence of a `[wind] kind = "dryden"` table, at control period `period_s`.
    pub fn new(config: &WindConfig, stream: Stream, period_s: f64) -> Option<Self> {
        let WindConfig::Dryden { intensity, w20_mps, origin_agl_m, direction_deg, airspeed_mps } = config else {
            return None;
        };
        let w20 = w20_mps.unwrap_or(intensity.w20_mps());
        let h_ft = (origin_agl_m.max(MIN_ALTITUDE_M) / FT_M).min(1000.0);
        let k = 0.177 + 0.000823 * h_ft;
        let scale_m = [h_ft / k.powf(1.2) * FT_M, h_ft / k.powf(1.2) * FT_M, h_ft * FT_M];
        let sigma_w = 0.1 * w20;
        let sigma_uv = sigma_w / k.powf(0.4);
        let sigma_mps = [sigma_uv, sigma_uv, sigma_w];
        let v = airspeed_mps.unwrap_or_else(|| log_profile(w20, default_roughness(), *origin_agl_m).0.max(1.0));
        let tau = scale_m.map(|l| l / v);
        let a = (-period_s / tau[0]).exp();
        let mut u = FirstOrder { a, gain: sigma_uv * (1.0 - a * a).sqrt(), y: 0.0 };
        let mut lateral = SecondOrder::new(tau[1], period_s, sigma_uv);
        let mut vertical = SecondOrder::new(tau[2], period_s, sigma_w);
        // Start from the stationary distribution (drawn at a tick no run reaches).
        let start = u64::MAX;
        u.y = sigma_uv * stream.normal(start, LANES[0]);
        for (f, lanes) in [(&mut lateral, [LANES[1], LANES[2]]), (&mut vertical, [LANES[3], LANES[4]])] {
            let n = lanes.map(|lane| stream.normal(start, lane));
            let s = f.stationary;
            f.x = [s[0][0] * n[0], s[1][0] * n[0] + s[1][1] * n[1]];
        }
        Some(Self {
            stream,
            direction_rad: direction_deg.to_radians(),
            u,
            v: lateral,
            w: vertical,
            next_tick: 0,
            sigma_mps,
            scale_m,
        })
    }

    /// The gust velocity at tick `k`, world frame, m/s. Ticks come in order from 0.
    pub fn sample(&mut self, k: u64) -> [f64; 3] {
        while self.next_tick < k {
            // Advance over ticks nobody asked for (cannot happen in a run; keeps `k` honest).
            self.advance();
        }
        let (u, v, w) = (self.u.y, self.v.output(), self.w.output());
        self.advance();
        let (s, c) = self.direction_rad.sin_cos();
        [u * c - v * s, u * s + v * c, w]
    }

    fn advance(&mut self) {
        let k = self.next_tick;
        let n = LANES.map(|lane| self.stream.normal(k, lane));
        self.u.y = self.u.a * self.u.y + self.u.gain * n[0];
        self.v.step([n[1], n[2]]);
        self.w.step([n[3], n[4]]);
        self.next_tick += 1;
    }
}

/// Every disturbance model of a run, with their state (Dryden filters).
#[derive(Clone, Debug)]
pub struct Wind {
    models: Vec<(WindConfig, Option<Dryden>)>,
}

impl Wind {
    /// The models of a run, seeded from the scenario's seed (one stream per model).
    pub fn new(configs: &[&WindConfig], seed: u64, period_s: f64) -> Self {
        let models = configs
            .iter()
            .enumerate()
            .map(|(i, c)| ((*c).clone(), Dryden::new(c, Stream::new(seed, 0x5749_4e44_0000 + i as u64), period_s)))
            .collect();
        Self { models }
    }

    /// The disturbance over `[t_k, t_k + T)`, held over the tick, for a reference altitude of
    /// `ref_altitude_m` (world z). Ticks come in order from 0.
    pub fn sample(&mut self, k: u64, t_s: f64, ref_altitude_m: f64) -> DisturbanceSample {
        let mut d = DisturbanceSample { wind_ref_altitude_m: ref_altitude_m, ..Default::default() };
        let add = |acc: &mut [f64; 3], v: [f64; 3]| {
            for i in 0..3 {
                acc[i] += v[i];
            }
        };
        for (config, dryden) in &mut self.models {
            match config {
                WindConfig::None => {}
                WindConfig::Paper { bias_n, amplitude_n, omega_rad_s } => {
                    // (63)
                    add(
                        &mut d.force_world_n,
                        [
                            bias_n[0] + amplitude_n[0] * (omega_rad_s[0] * t_s).sin(),
                            bias_n[1] + amplitude_n[1] * (omega_rad_s[1] * t_s).sin(),
                            0.0,
                        ],
                    );
                }
                WindConfig::Constant { force_world_n, torque_body_nm, wind_world_mps } => {
                    add(&mut d.force_world_n, *force_world_n);
                    add(&mut d.torque_body_nm, *torque_body_nm);
                    add(&mut d.wind_world_mps, *wind_world_mps);
                }
                WindConfig::Gust { start_s, duration_s, peak_wind_mps, peak_force_n, peak_torque_nm } => {
                    let x = (t_s - *start_s) / *duration_s;
                    if (0.0..=1.0).contains(&x) {
                        let shape = 0.5 * (1.0 - (std::f64::consts::TAU * x).cos());
                        add(&mut d.wind_world_mps, peak_wind_mps.map(|p| p * shape));
                        add(&mut d.force_world_n, peak_force_n.map(|p| p * shape));
                        add(&mut d.torque_body_nm, peak_torque_nm.map(|p| p * shape));
                    }
                }
                WindConfig::Dryden { .. } => {
                    if let Some(dryden) = dryden {
                        add(&mut d.wind_world_mps, dryden.sample(k));
                    }
                }
                WindConfig::Shear { w20_mps, direction_deg, origin_agl_m, roughness_m } => {
                    let (speed, slope) = log_profile(*w20_mps, *roughness_m, *origin_agl_m + ref_altitude_m);
                    let (s, c) = direction_deg.to_radians().sin_cos();
                    add(&mut d.wind_world_mps, [speed * c, speed * s, 0.0]);
                    add(&mut d.wind_shear_per_s, [slope * c, slope * s, 0.0]);
                }
            }
        }
        d
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn one(config: WindConfig) -> Wind {
        Wind::new(&[&config], 1, 1e-3)
    }

    #[test]
    fn paper_wind_is_eq_63() {
        let d = one(WindConfig::paper()).sample(250, 0.25, 0.0);
        assert!((d.force_world_n[0] - (1.5 + 2.5 * 1.0f64.sin())).abs() < 1e-15);
        assert!((d.force_world_n[1] - (2.5 + 1.5 * 0.75f64.sin())).abs() < 1e-15);
        assert_eq!(d.force_world_n[2], 0.0);
        assert_eq!(one(WindConfig::None).sample(3, 3.0, 0.0), DisturbanceSample::default());
    }

    #[test]
    fn the_gust_is_one_minus_cosine() {
        let gust = WindConfig::Gust {
            start_s: 1.0,
            duration_s: 2.0,
            peak_wind_mps: [4.0, 0.0, 0.0],
            peak_force_n: [0.0; 3],
            peak_torque_nm: [0.0, 0.0, 0.2],
        };
        let mut w = one(gust);
        assert_eq!(w.sample(0, 0.5, 0.0).wind_world_mps, [0.0; 3]);
        let peak = w.sample(1, 2.0, 0.0);
        assert!((peak.wind_world_mps[0] - 4.0).abs() < 1e-12 && (peak.torque_body_nm[2] - 0.2).abs() < 1e-12);
        assert!((w.sample(2, 1.5, 0.0).wind_world_mps[0] - 2.0).abs() < 1e-12);
        assert_eq!(w.sample(3, 3.5, 0.0).wind_world_mps, [0.0; 3]);
    }

    #[test]
    fn shear_follows_the_log_profile() {
        let shear = WindConfig::Shear { w20_mps: 5.0, direction_deg: 90.0, origin_agl_m: H20_M, roughness_m: 0.05 };
        let d = one(shear).sample(0, 0.0, 0.0);
        // At 20 ft the speed is W20, blowing towards +y; the slope is W20 / (h ln(h/z0)).
        assert!(d.wind_world_mps[0].abs() < 1e-12 && (d.wind_world_mps[1] - 5.0).abs() < 1e-12, "{d:?}");
        let slope = 5.0 / (H20_M * (H20_M / 0.05).ln());
        assert!((d.wind_shear_per_s[1] - slope).abs() < 1e-12);
    }

    #[test]
    fn dryden_has_the_standard_deviations_and_correlation_time_it_claims() {
        // Severe turbulence at 30 m with a fast airspeed, so that many correlation times fit.
        let config = WindConfig::Dryden {
            intensity: Intensity::Severe,
            w20_mps: None,
            origin_agl_m: 30.0,
            direction_deg: 30.0,
            airspeed_mps: Some(40.0),
        };
        let period_s = 0.01;
        let mut d = Dryden::new(&config, Stream::new(3, 1), period_s).expect("dryden");
        let h_ft = 30.0 / FT_M;
        let k = 0.177 + 0.000823 * h_ft;
        let sigma_w = 0.1 * 45.0 * KNOT_MPS;
        assert!((d.sigma_mps[2] - sigma_w).abs() < 1e-12);
        assert!((d.sigma_mps[0] - sigma_w / k.powf(0.4)).abs() < 1e-12);
        assert!((d.scale_m[2] - 30.0).abs() < 1e-9 && (d.scale_m[0] - h_ft / k.powf(1.2) * FT_M).abs() < 1e-9);
        let n = 400_000u64;
        let tau_u = d.scale_m[0] / 40.0;
        let lag = (tau_u / period_s).round() as usize;
        let (mut sum_sq, mut lagged) = ([0.0f64; 3], 0.0);
        let mut history = std::collections::VecDeque::new();
        let (s, c) = 30f64.to_radians().sin_cos();
        for k in 0..n {
            let v = d.sample(k);
            // Back to the wind's axes.
            let local = [v[0] * c + v[1] * s, -v[0] * s + v[1] * c, v[2]];
            for i in 0..3 {
                sum_sq[i] += local[i] * local[i];
            }
            history.push_back(local[0]);
            if history.len() > lag {
                lagged += history.pop_front().unwrap_or(0.0) * local[0];
            }
        }
        for i in 0..3 {
            let sd = (sum_sq[i] / n as f64).sqrt();
            assert!((sd / d.sigma_mps[i] - 1.0).abs() < 0.08, "axis {i}: {sd} vs {}", d.sigma_mps[i]);
        }
        // First-order Gauss–Markov: correlation e^{-1} at one correlation time.
        let rho = lagged / (n as f64 - lag as f64) / (sum_sq[0] / n as f64);
        assert!((rho - (-1.0f64).exp()).abs() < 0.08, "{rho}");
    }
}
