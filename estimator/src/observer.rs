//! A model-based estimator: one extended-state observer (ESO) per output chain, driven by the
//! command that was applied (fed back from the controller, one tick late).
//!
//! After feedback linearization each output is a chain of integrators driven by a known input
//! plus an unknown lumped disturbance `f` (design model (13)-(14), differentiated):
//! `x̃⁽⁴⁾ = (u1/(m I_y)) u3 − x_d⁽⁴⁾ + f_x`, `ỹ⁽⁴⁾ = −(u1/(m I_x)) u2 − y_d⁽⁴⁾ + f_y`,
//! `z̃'' = (u1 − m g)/m − z̈_d + f_z`, `ψ̈ = u4/I_z + f_ψ`. The observer of a chain of order `n`
//! estimates the `n` derivatives and `f` (and, with a second extended state, `f'`), every pole
//! at `−ω` (gains `lᵢ = C(s, i+1) ωⁱ⁺¹` for `s` states), integrated with forward Euler at the
//! control rate (stable while `ω T ≪ 1`). A measurement the runtime flagged as not new
//! (`STALE_INPUT`: dropped, held) is not used: the observer predicts through it on the model
//! instead of taking the old value as a new sample.
//!
//! `f` holds what the design model leaves out: the wind, the small-angle error of (13) at the
//! helix's 30-40° of tilt, the `u̇1`, `ü1` terms. In the paper's wind it moves fast (`f_x`
//! carries the wind's second derivative, 40 m/s⁴ at 4 rad/s), so modelling it as a ramp (two
//! extended states) instead of a constant cuts the lag of the third derivative: measured at
//! σ = 1 µm, 3.4 mm of lateral error with one state, 1.5 mm with two (see [`Preset`]).

use serde::{Deserialize, Serialize};

/// The observer's preset: how its lateral poles, its disturbance model and the controller's
/// boundary layer follow the measurement noise σ it is told of (`noise_std_m`).
///
/// Fitted on the helix in the paper's wind with SMC (40 s, errors over 10-40 s, seeds 1-3), by
/// sweeping each quantity at σ = 0, 1e-8 … 2e-4 m; the README has the table. What was found:
/// - The lateral bandwidth wants 60 rad/s without noise and falls only slowly with σ (about 50
///   at 1e-7, 44 at 1e-6, 32 at 1e-4): `ω = ω₀ · min(1, (σ_ω / σ)^p)`.
/// - The paper's `K = 20` in `tanh(K s)` puts the linearized sliding loop's fast pole at
///   `K ρ u1/(m I) ≈ 1270 rad/s`, past the sampled loop's limit (`ω T ≈ 1.3` at 1 kHz): with the
///   observer the lateral error is then bimodal (0.28 mm, or 5-14 mm once anything excites the
///   chattering, e.g. an altitude sliding term). `K = 4` (fast pole ≈ 250 rad/s) flies every case
///   without that; with noise `K` falls as `K₀ · min(1, (σ_K / σ)^q)`, not below `K_min`.
/// - A second extended state pays while σ ≤ `ramp_noise_limit_m`; above it amplifies the noise
///   more than it removes lag (at σ = 1e-5 with ω = 38: diverged against 13 mm with one).
/// - The paper sets ρ1 = 0 (no sliding term on z), which leaves 7 cm of altitude error in the
///   wind: the tilt costs vertical thrust that (36) does not restore. `ρ1 = 2` with its own
///   `K = 30` gives 3.9 mm (`K = 40`: 3.0 mm, but diverged through a cold controller restart,
///   `controller-reboot`; `ρ1 ≥ 4` diverges at the start); the altitude and yaw observers stay at
///   40 rad/s at every σ (lowering them at σ = 1e-4 made the runs diverge).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Preset {
    /// `ω₀`, the lateral bandwidth at low noise, rad/s. Default 60.
    pub bandwidth_rad_s: f64,
    /// `σ_ω`, the noise below which the lateral bandwidth is `ω₀`, m. Default 1e-8.
    pub bandwidth_knee_m: f64,
    /// `p`. Default 1/15.
    pub bandwidth_exponent: f64,
    /// The largest σ for which the lateral chains get a second extended state, m. Default 5e-6.
    pub ramp_noise_limit_m: f64,
    /// `K₀`, the controller's `switching_gain` at low noise, 1/unit of `s`. Default 4.
    pub switching_gain: f64,
    /// `σ_K`, m. Default 2e-7.
    pub switching_gain_knee_m: f64,
    /// `q`. Default 0.4.
    pub switching_gain_exponent: f64,
    /// `K_min`. Default 0.5.
    pub min_switching_gain: f64,
    /// `ρ1`, the altitude sliding gain, N. Default 2.
    pub z_rho: f64,
    /// The altitude loop's own `K`. Default 30.
    pub z_switching_gain: f64,
}

impl Default for Preset {
    fn default() -> Self {
        Self {
            bandwidth_rad_s: 60.0,
            bandwidth_knee_m: 1e-8,
            bandwidth_exponent: 1.0 / 15.0,
            ramp_noise_limit_m: 5e-6,
            switching_gain: 4.0,
            switching_gain_knee_m: 2e-7,
            switching_gain_exponent: 0.4,
            min_switching_gain: 0.5,
            z_rho: 2.0,
            z_switching_gain: 30.0,
        }
    }
}

/// What the preset gives the controller (`[controller]` keys), for the orchestrator to apply.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ControllerTuning {
    /// `controller.switching_gain`.
    pub switching_gain: f64,
    /// `controller.z.rho`.
    pub z_rho: f64,
    /// `controller.z.switching_gain`.
    pub z_switching_gain: f64,
}

/// `min(1, (knee / σ)^exponent)`.
fn noise_factor(noise_std_m: f64, knee_m: f64, exponent: f64) -> f64 {
    if noise_std_m > knee_m { (knee_m / noise_std_m).powf(exponent) } else { 1.0 }
}

impl Preset {
    /// `ω` of the lateral chains for noise σ.
    pub fn lateral_bandwidth_rad_s(&self, noise_std_m: f64) -> f64 {
        self.bandwidth_rad_s * noise_factor(noise_std_m, self.bandwidth_knee_m, self.bandwidth_exponent)
    }

    /// Extended states of the lateral chains for noise σ.
    pub fn lateral_disturbance_states(&self, noise_std_m: f64) -> usize {
        if noise_std_m <= self.ramp_noise_limit_m { 2 } else { 1 }
    }

    /// The controller's keys for noise σ.
    pub fn controller(&self, noise_std_m: f64) -> ControllerTuning {
        let k =
            self.switching_gain * noise_factor(noise_std_m, self.switching_gain_knee_m, self.switching_gain_exponent);
        ControllerTuning {
            switching_gain: k.max(self.min_switching_gain),
            z_rho: self.z_rho,
            z_switching_gain: self.z_switching_gain,
        }
    }
}

/// The observer's parameters: the measurement noise it is set for, its poles, and the nominal
/// vehicle it assumes. Unset lateral values come from the [`Preset`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ObserverParams {
    /// The measurement noise σ the observer is set for, m (and rad on ψ). Default 0.
    pub noise_std_m: f64,
    /// `ω` of the x and y chains (order 4), rad/s. Default: the preset's for `noise_std_m`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lateral_bandwidth_rad_s: Option<f64>,
    /// Extended states of the x and y chains: 1 models the lumped disturbance as constant over
    /// the observer's window, 2 as a ramp (a generalized ESO), 3 as a parabola. Default: the
    /// preset's for `noise_std_m`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lateral_disturbance_states: Option<usize>,
    /// `ω` of the z chain (order 2), rad/s. Default 40.
    pub altitude_bandwidth_rad_s: f64,
    /// `ω` of the ψ chain (order 2), rad/s. Default 40.
    pub yaw_bandwidth_rad_s: f64,
    /// Extended states of the z and ψ chains (1 to 3). Default 2.
    pub altitude_yaw_disturbance_states: usize,
    /// Whether choosing the observer also sets the controller's boundary layer and altitude
    /// sliding term from the preset (`controller.switching_gain`, `controller.z.rho`,
    /// `controller.z.switching_gain`) where the scenario leaves them unset: a preset fills,
    /// never overrides. Default true; false leaves them at the controller's own defaults.
    pub tune_controller: bool,
    /// The rule behind the defaults.
    pub preset: Preset,
    /// Nominal mass, kg. Default 1 (the paper's).
    pub mass_kg: f64,
    /// Nominal inertia, kg·m². Default (0.62, 0.62, 1.24).
    pub inertia_kg_m2: [f64; 3],
    /// `g`, m/s². Default 9.81.
    pub gravity_mps2: f64,
}

impl Default for ObserverParams {
    fn default() -> Self {
        Self {
            noise_std_m: 0.0,
            lateral_bandwidth_rad_s: None,
            lateral_disturbance_states: None,
            altitude_bandwidth_rad_s: 40.0,
            yaw_bandwidth_rad_s: 40.0,
            altitude_yaw_disturbance_states: 2,
            tune_controller: true,
            preset: Preset::default(),
            mass_kg: 1.0,
            inertia_kg_m2: [0.62, 0.62, 1.24],
            gravity_mps2: 9.81,
        }
    }
}

/// Why an observer configuration is refused; the field is relative to `estimator.observer`.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("estimator.observer.{field}: {reason}")]
pub struct ObserverError {
    /// The offending field.
    pub field: &'static str,
    /// What is wrong and what is allowed.
    pub reason: String,
}

impl ObserverParams {
    /// `ω` of the lateral chains.
    pub fn lateral_bandwidth(&self) -> f64 {
        self.lateral_bandwidth_rad_s.unwrap_or_else(|| self.preset.lateral_bandwidth_rad_s(self.noise_std_m))
    }

    /// Extended states of the lateral chains.
    pub fn lateral_states(&self) -> usize {
        self.lateral_disturbance_states.unwrap_or_else(|| self.preset.lateral_disturbance_states(self.noise_std_m))
    }

    /// What the controller is given when `tune_controller` is on.
    pub fn controller_tuning(&self) -> Option<ControllerTuning> {
        self.tune_controller.then(|| self.preset.controller(self.noise_std_m))
    }

    /// Checks every value: positive and finite where it must be, states in `1..=3`, and, when
    /// the control period is known, `ω T < 1` for forward Euler.
    pub fn validate(&self, period_s: Option<f64>) -> Result<(), ObserverError> {
        let bad = |field, reason: String| Err(ObserverError { field, reason });
        if !(self.noise_std_m.is_finite() && self.noise_std_m >= 0.0) {
            return bad("noise_std_m", format!("must be finite and not negative, got {}", self.noise_std_m));
        }
        let p = &self.preset;
        let inertia = self.inertia_kg_m2.iter().copied().fold(f64::INFINITY, f64::min);
        for (field, v) in [
            ("altitude_bandwidth_rad_s", self.altitude_bandwidth_rad_s),
            ("yaw_bandwidth_rad_s", self.yaw_bandwidth_rad_s),
            ("lateral_bandwidth_rad_s", self.lateral_bandwidth()),
            ("mass_kg", self.mass_kg),
            ("gravity_mps2", self.gravity_mps2),
            ("inertia_kg_m2", inertia),
            ("preset.bandwidth_rad_s", p.bandwidth_rad_s),
            ("preset.bandwidth_knee_m", p.bandwidth_knee_m),
            ("preset.bandwidth_exponent", p.bandwidth_exponent),
            ("preset.ramp_noise_limit_m", p.ramp_noise_limit_m),
            ("preset.switching_gain", p.switching_gain),
            ("preset.switching_gain_knee_m", p.switching_gain_knee_m),
            ("preset.switching_gain_exponent", p.switching_gain_exponent),
            ("preset.min_switching_gain", p.min_switching_gain),
            ("preset.z_switching_gain", p.z_switching_gain),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(field, format!("must be positive and finite, got {v}"));
            }
        }
        if !(p.z_rho.is_finite() && p.z_rho >= 0.0) {
            return bad("preset.z_rho", format!("must be finite and not negative, got {}", p.z_rho));
        }
        for (field, n) in [
            ("lateral_disturbance_states", self.lateral_states()),
            ("altitude_yaw_disturbance_states", self.altitude_yaw_disturbance_states),
        ] {
            if !(1..=3).contains(&n) {
                return bad(field, format!("must be 1, 2 or 3 extended states, got {n}"));
            }
        }
        for (field, w) in [
            ("lateral_bandwidth_rad_s", self.lateral_bandwidth()),
            ("altitude_bandwidth_rad_s", self.altitude_bandwidth_rad_s),
            ("yaw_bandwidth_rad_s", self.yaw_bandwidth_rad_s),
        ] {
            if let Some(t) = period_s.filter(|t| w * t >= 1.0) {
                return bad(
                    field,
                    format!("{w} rad/s is too fast for forward Euler at a {t} s period (ω T must be < 1)"),
                );
            }
        }
        Ok(())
    }
}

/// The most states a chain holds: order 4 plus three extended states.
const MAX_STATES: usize = 7;

/// One chain of order `n` with `states − n` extended states:
/// `x̂ = (e, e', …, e⁽ⁿ⁻¹⁾, f, f', …)`, the disturbance `f` modelled as a polynomial of degree
/// `states − n − 1` in time (a generalized ESO when that is more than 0).
#[derive(Clone, Copy, Debug)]
struct Chain {
    order: usize,
    states: usize,
    x: [f64; MAX_STATES],
    /// `l₀ … l_{states−1}`: every pole at `−ω`.
    l: [f64; MAX_STATES],
    started: bool,
}

fn binomial(n: usize, k: usize) -> f64 {
    (0..k).fold(1.0, |acc, i| acc * (n - i) as f64 / (i + 1) as f64)
}

impl Chain {
    /// `extended` ≥ 1 disturbance states on top of `order`; the caller bounds the sum.
    fn new(order: usize, extended: usize, omega: f64) -> Self {
        let states = order + extended;
        debug_assert!(extended >= 1 && states <= MAX_STATES);
        let mut l = [0.0; MAX_STATES];
        for (i, li) in l.iter_mut().enumerate().take(states) {
            *li = binomial(states, i + 1) * omega.powi(i as i32 + 1);
        }
        Self { order, states, x: [0.0; MAX_STATES], l, started: false }
    }

    /// The chain's derivatives `(e, …, e⁽ᴺ⁻¹⁾)`; `N` is the chain's order.
    fn derivatives<const N: usize>(&self) -> [f64; N] {
        debug_assert_eq!(N, self.order);
        std::array::from_fn(|i| self.x[i])
    }

    /// One step of `dt_s` with the measured `y` (if fresh) and the known input `v` of `e⁽ⁿ⁾`.
    fn update(&mut self, y: Option<f64>, v: f64, dt_s: f64) {
        if !self.started {
            // Start on the first measurement instead of from zero: no peaking at start-up.
            if let Some(y) = y {
                self.x[0] = y;
                self.started = true;
            }
            return;
        }
        let nu = y.map_or(0.0, |y| y - self.x[0]);
        let old = self.x;
        for i in 0..self.states {
            let next = match i + 1 {
                j if j == self.order => old[j] + v,
                j if j < self.states => old[j],
                _ => 0.0,
            };
            self.x[i] = old[i] + dt_s * (next + self.l[i] * nu);
        }
    }
}

/// The four observers and the last command fed back.
#[derive(Clone, Debug)]
pub struct Observer {
    p: ObserverParams,
    x: Chain,
    y: Chain,
    z: Chain,
    yaw: Chain,
    /// `(u1, u2, u3, u4)` applied over the last tick; zero before the first (the plant starts
    /// from zero input).
    command: [f64; 4],
}

impl Observer {
    /// A cold observer; the caller validates `p` ([`ObserverParams::validate`]).
    pub fn new(p: &ObserverParams) -> Self {
        let (lateral, states) = (p.lateral_bandwidth(), p.lateral_states());
        let zy = p.altitude_yaw_disturbance_states;
        Self {
            p: *p,
            x: Chain::new(4, states, lateral),
            y: Chain::new(4, states, lateral),
            z: Chain::new(2, zy, p.altitude_bandwidth_rad_s),
            yaw: Chain::new(2, zy, p.yaw_bandwidth_rad_s),
            command: [0.0; 4],
        }
    }

    /// Back to cold.
    pub fn reset(&mut self) {
        *self = Self::new(&self.p);
    }

    /// The applied command of the last tick.
    pub fn apply_command(&mut self, applied: [f64; 4]) {
        self.command = applied;
    }

    /// One tick: the measured tracking errors (`None` when not new), the reference's highest
    /// derivatives `(x_d⁽⁴⁾, y_d⁽⁴⁾, z̈_d)`; returns `(x̃…x̃''', ỹ…ỹ''', z̃, z̃', ψ, ψ̇)`.
    pub fn update(
        &mut self,
        errors: Option<[f64; 4]>,
        snap_xy: [f64; 2],
        acc_z: f64,
        dt_s: f64,
    ) -> ([f64; 4], [f64; 4], [f64; 2], [f64; 2]) {
        let p = &self.p;
        let [u1, u2, u3, u4] = self.command;
        let m = p.mass_kg;
        let [ix, iy, iz] = p.inertia_kg_m2;
        let e = |i: usize| errors.map(|e| e[i]);
        self.x.update(e(0), u1 / (m * iy) * u3 - snap_xy[0], dt_s);
        self.y.update(e(1), -u1 / (m * ix) * u2 - snap_xy[1], dt_s);
        self.z.update(e(2), (u1 - m * p.gravity_mps2) / m - acc_z, dt_s);
        self.yaw.update(e(3), u4 / iz, dt_s);
        (self.x.derivatives(), self.y.derivatives(), self.z.derivatives(), self.yaw.derivatives())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Flies `e'''' = v + f(t)` with `v` known and `f` unknown through a chain with `extended`
    /// states; returns the chain, the true state and the last time.
    fn track(extended: usize, f: impl Fn(f64) -> f64) -> (Chain, [f64; 4], f64) {
        let dt = 1e-3;
        let mut c = Chain::new(4, extended, 60.0);
        let mut e = [0.1, 0.0, 0.0, 0.0];
        let mut t = 0.0;
        for k in 0..5000 {
            t = k as f64 * dt;
            let v = (2.0 * t).sin();
            c.update(Some(e[0]), v, dt);
            let d4 = v + f(t);
            e = [e[0] + dt * e[1], e[1] + dt * e[2], e[2] + dt * e[3], e[3] + dt * d4];
        }
        (c, e, t)
    }

    #[test]
    fn a_chain_tracks_a_driven_integrator_and_its_unknown_input() {
        let (mut c, e, _) = track(1, |_| 0.3);
        assert!((c.x[4] - 0.3).abs() < 0.05, "f = {}", c.x[4]);
        assert!((c.x[3] - e[3]).abs() < 0.05, "{} vs {}", c.x[3], e[3]);
        assert_eq!(c.derivatives::<4>(), [c.x[0], c.x[1], c.x[2], c.x[3]]);
        // A stale measurement is skipped: prediction only.
        let before = c.x;
        c.update(None, 0.0, 1e-3);
        assert_eq!(c.x[0], before[0] + 1e-3 * before[1]);
        assert_eq!(binomial(5, 2), 10.0);
        assert_eq!(binomial(6, 6), 1.0);
    }

    #[test]
    fn a_second_extended_state_follows_a_ramp_disturbance_without_lag() {
        // f = 0.3 + 2 t: one extended state lags the ramp, two follow it (f and f').
        let ramp = |t: f64| 0.3 + 2.0 * t;
        let (one, e1, t) = track(1, ramp);
        let (two, e2, _) = track(2, ramp);
        let lag = |c: &Chain, e: &[f64; 4]| (c.x[3] - e[3]).abs();
        assert!(lag(&two, &e2) < lag(&one, &e1) / 10.0, "{} vs {}", lag(&two, &e2), lag(&one, &e1));
        assert!((two.x[4] - ramp(t)).abs() < 0.05 && (two.x[5] - 2.0).abs() < 0.05, "{:?}", two.x);
    }
}
