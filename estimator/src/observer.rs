//! A model-based estimator: one extended-state observer (ESO) per output chain, driven by the
//! command that was applied (fed back from the controller, one tick late).
//!
//! After feedback linearization each output is a chain of integrators driven by a known input
//! plus an unknown lumped disturbance `f` (design model (13)-(14), differentiated):
//! `x̃⁽⁴⁾ = (u1/(m I_y)) u3 − x_d⁽⁴⁾ + f_x`, `ỹ⁽⁴⁾ = −(u1/(m I_x)) u2 − y_d⁽⁴⁾ + f_y`,
//! `z̃'' = (u1 − m g)/m − z̈_d + f_z`, `ψ̈ = u4/I_z + f_ψ`. The observer of a chain of order `n`
//! estimates the `n` derivatives and `f`, with every pole at `−ω` (gains `lᵢ = C(n+1, i+1) ωⁱ⁺¹`),
//! integrated with forward Euler at the control rate (stable while `ω T ≪ 1`). A measurement the
//! runtime flagged as not new (`STALE_INPUT`: dropped, held) is not used: the observer predicts
//! through it on the model instead of taking the old value as a new sample.

use serde::{Deserialize, Serialize};

/// The observer's parameters: its poles, the measurement noise they are set for, and the
/// nominal vehicle it assumes.
///
/// The poles trade estimation lag against noise. With no noise (`noise_std_m = 0`) each chain
/// gets its bandwidth below. With noise σ each is lowered by the rule
/// `ω = ω₀ · min(1, (σ_knee / σ)^(1/5))`: fitted on the helix in the paper's wind with SMC, where
/// the best lateral ω was 150 rad/s without noise, about 80 at σ = 1 µm and 30 at 0.1 mm (a
/// slope of 1/5 per decade of σ), the altitude and yaw ones 30 down to 10-20.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ObserverParams {
    /// `ω₀` of the x and y chains (order 4), rad/s. Default 150.
    pub lateral_bandwidth_rad_s: f64,
    /// `ω₀` of the z chain (order 2), rad/s. Default 30.
    pub altitude_bandwidth_rad_s: f64,
    /// `ω₀` of the ψ chain (order 2), rad/s. Default 30.
    pub yaw_bandwidth_rad_s: f64,
    /// The measurement noise σ the poles are set for, m (and rad on ψ). Default 0.
    pub noise_std_m: f64,
    /// `σ_knee` of the x and y chains, m: below it the noise does not lower ω. Default 4.3e-8.
    pub lateral_noise_knee_m: f64,
    /// `σ_knee` of the z and ψ chains, m. Default 1e-6.
    pub altitude_yaw_noise_knee_m: f64,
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
            lateral_bandwidth_rad_s: 150.0,
            altitude_bandwidth_rad_s: 30.0,
            yaw_bandwidth_rad_s: 30.0,
            noise_std_m: 0.0,
            lateral_noise_knee_m: 4.3e-8,
            altitude_yaw_noise_knee_m: 1e-6,
            mass_kg: 1.0,
            inertia_kg_m2: [0.62, 0.62, 1.24],
            gravity_mps2: 9.81,
        }
    }
}

/// One chain of order `N` with its lumped disturbance: `x̂ = (e, e', …, e⁽ᴺ⁻¹⁾, f)`.
#[derive(Clone, Copy, Debug)]
struct Chain<const N: usize> {
    x: [f64; N],
    f: f64,
    /// `l₀ … l_{N−1}`, and `l_N` for `f`.
    l: [f64; N],
    l_f: f64,
    started: bool,
}

fn binomial(n: usize, k: usize) -> f64 {
    (0..k).fold(1.0, |acc, i| acc * (n - i) as f64 / (i + 1) as f64)
}

impl<const N: usize> Chain<N> {
    fn new(omega: f64) -> Self {
        let mut l = [0.0; N];
        for (i, li) in l.iter_mut().enumerate() {
            *li = binomial(N + 1, i + 1) * omega.powi(i as i32 + 1);
        }
        Self { x: [0.0; N], f: 0.0, l, l_f: omega.powi(N as i32 + 1), started: false }
    }

    /// One step of `dt_s` with the measured `y` (if fresh) and the known input `v` of `e⁽ᴺ⁾`.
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
        for i in 0..N {
            let next = if i + 1 < N { old[i + 1] } else { self.f + v };
            self.x[i] = old[i] + dt_s * (next + self.l[i] * nu);
        }
        self.f += dt_s * self.l_f * nu;
    }
}

/// The four observers and the last command fed back.
#[derive(Clone, Debug)]
pub struct Observer {
    p: ObserverParams,
    x: Chain<4>,
    y: Chain<4>,
    z: Chain<2>,
    yaw: Chain<2>,
    /// `(u1, u2, u3, u4)` applied over the last tick; zero before the first (the plant starts
    /// from zero input).
    command: [f64; 4],
}

impl ObserverParams {
    /// `ω` of a chain with no-noise bandwidth `omega0` and knee `knee`, for this noise.
    pub fn bandwidth(&self, omega0: f64, knee: f64) -> f64 {
        if self.noise_std_m > knee { omega0 * (knee / self.noise_std_m).powf(0.2) } else { omega0 }
    }
}

impl Observer {
    /// A cold observer.
    pub fn new(p: &ObserverParams) -> Self {
        let lateral = p.bandwidth(p.lateral_bandwidth_rad_s, p.lateral_noise_knee_m);
        let knee = p.altitude_yaw_noise_knee_m;
        Self {
            p: *p,
            x: Chain::new(lateral),
            y: Chain::new(lateral),
            z: Chain::new(p.bandwidth(p.altitude_bandwidth_rad_s, knee)),
            yaw: Chain::new(p.bandwidth(p.yaw_bandwidth_rad_s, knee)),
            command: [0.0; 4],
        }
    }

    /// Back to cold.
    pub fn reset(&mut self) {
        *self = Self::new(&self.p);
    }

    /// The applied command of the last tick.
    pub fn feedback(&mut self, applied: [f64; 4]) {
        self.command = applied;
    }

    /// One tick: the measured tracking errors (`None` when not new), the reference's highest
    /// derivatives `(x_d⁽⁴⁾, y_d⁽⁴⁾, z̈_d)`; returns `(x̃…x̃''', ỹ…ỹ''', z̃, z̃', ψ, ψ̇)`.
    pub fn step(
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
        (self.x.x, self.y.x, self.z.x, self.yaw.x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_chain_tracks_a_driven_integrator_and_its_unknown_input() {
        // e'''' = v + f with v known and f = 0.3 unknown: the observer recovers e''' and f.
        let dt = 1e-3;
        let mut c = Chain::<4>::new(60.0);
        let (mut e, mut v) = ([0.1, 0.0, 0.0, 0.0], 0.0);
        for k in 0..5000 {
            let t = k as f64 * dt;
            v = (2.0 * t).sin();
            c.update(Some(e[0]), v, dt);
            let d4 = v + 0.3;
            e = [e[0] + dt * e[1], e[1] + dt * e[2], e[2] + dt * e[3], e[3] + dt * d4];
        }
        let _ = v;
        assert!((c.f - 0.3).abs() < 0.05, "f = {}", c.f);
        assert!((c.x[3] - e[3]).abs() < 0.05, "{} vs {}", c.x[3], e[3]);
        // A stale measurement is skipped: prediction only.
        let before = c.x;
        c.update(None, 0.0, dt);
        assert_eq!(c.x[0], before[0] + dt * before[1]);
        assert_eq!(binomial(5, 2), 10.0);
    }
}
