//! The paper's law on a full-state estimate (`controller.kind = "model"`): the same feedback
//! linearization (23)-(36), the same sliding-mode parts (50)-(54), the same `u1` chain and
//! smoothing filter (60), but with its derivatives computed from the estimated state through
//! the model instead of differentiated out of the position:
//!
//! - `x̃, x̃'` from the estimated position and velocity; `x̃''` from the estimated acceleration
//!   (the accelerometer's reading, rotated: the wind included, as it acts);
//! - `x̃'''` through the model (10): `ξ⁽³⁾ = R (ω × e₃) ū1/m + R e₃ ū̇1/m + ḋ`, with the applied
//!   thrust `ū1` and its slope (the smoothing filter's own state), the estimated attitude and body
//!   rates, and `ḋ` from the disturbance observer below;
//! - `θ, θ̇, φ, φ̇, ψ̇` measured (estimated attitude, `η̇ = Ω_B ω` (3)), not reconstructed from
//!   `x'''` by inverting (13);
//! - the external acceleration `d = ξ̈ − R e₃ ū1/m + g e₃` (what the accelerometer senses beyond
//!   the thrust) goes through a third-order linear observer (all poles at `−ω_d`) for `ḋ`, `d̈`:
//!   `d̈` enters the torque inversion ((23): `m x⁽⁴⁾ = θ̈ u1 + 2 θ̇ u̇1 + θ ü1 + m d̈`), `d_z` and
//!   the measured tilt the thrust (36): `u1 = (m g + k_g tanh(…− m d_z/k_g…)) / (cos φ cos θ)`.
//!
//! The sliding-mode boundary layer: with derivatives this clean the paper's `K = 20` is not
//! noise-limited but loop-limited (its fast pole `ρ K u1/(m I)` sits past the sampled loop's
//! stability limit behind the smoothing filter, see the README's observer section), so the
//! built-in scenarios use `K = 4`.

use differentiator::{Differentiator, SmfCascade};
use lockstep::samples::{CommandSample, EstimateSample};
use lockstep::{ControllerRole, ControllerTick, Params, frames};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::law::{Lateral, Law, Smoother, Thrust};
use crate::{ControllerError, ControllerParams};

/// The model-based law's own parameters (`[controller.model_based]`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ModelBasedParams {
    /// `ω_d`, the disturbance observer's bandwidth (its triple pole), rad/s. Default 40: the
    /// paper's wind (4 rad/s) lags by `3·4/40` rad in `d̈`, and the accelerometer's noise
    /// (0.05 m/s² at 1 kHz) reaches `d̈` as ~ω_d² σ √(ω_d T), which the torque's four
    /// integrations to position make harmless.
    pub disturbance_bandwidth_rad_s: f64,
    /// Tilt below which the thrust is not divided by `cos φ cos θ` further: the division is
    /// clamped at this cosine. Default 0.5 (60°).
    pub min_tilt_cosine: f64,
}

impl Default for ModelBasedParams {
    fn default() -> Self {
        Self { disturbance_bandwidth_rad_s: 40.0, min_tilt_cosine: 0.5 }
    }
}

/// A third-order linear observer of one signal and its first two derivatives, all poles at
/// `−ω`, forward Euler: `d̂' = ḋ̂ + 3ω e`, `ḋ̂' = d̈̂ + 3ω² e`, `d̈̂' = ω³ e`, `e = d − d̂`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Tracker {
    /// `(d̂, ḋ̂, d̈̂)`.
    pub state: [f64; 3],
    started: bool,
}

impl Tracker {
    /// One step with the new sample `d`; returns `(d̂, ḋ̂, d̈̂)`.
    pub fn update(&mut self, d: f64, omega: f64, dt_s: f64) -> [f64; 3] {
        if !self.started {
            // Start on the first sample, not at zero: no transient from a standing wind.
            self.state = [d, 0.0, 0.0];
            self.started = true;
            return self.state;
        }
        let [x0, x1, x2] = self.state;
        let e = d - x0;
        self.state = [
            x0 + dt_s * (x1 + 3.0 * omega * e),
            x1 + dt_s * (x2 + 3.0 * omega * omega * e),
            x2 + dt_s * (omega * omega * omega * e),
        ];
        self.state
    }
}

/// The model-based controller: the shared law on a full-state estimate, its disturbance
/// observers per world axis, the `u1` chain and the smoothing filter.
#[derive(Clone, Debug)]
pub struct ModelBasedController {
    law: Law,
    mb: ModelBasedParams,
    thrust_chain: SmfCascade<2>,
    smoother: Smoother,
    disturbance: [Tracker; 3],
}

impl ModelBasedController {
    /// A cold controller; the gains are validated.
    pub fn new(params: &ControllerParams) -> Result<Self, ControllerError> {
        params.validate()?;
        Ok(Self {
            law: Law::new(params),
            mb: params.model_based,
            thrust_chain: SmfCascade::new(params.thrust_filter),
            smoother: Smoother::default(),
            disturbance: Default::default(),
        })
    }

    /// The raw law `(u1, u2, u3, u4)` on a full-state estimate (see the module).
    pub fn law(&mut self, tick: &ControllerTick, e: &EstimateSample) -> [f64; 4] {
        let m = self.law.p.model.mass_kg;
        let g = self.law.p.model.gravity_mps2;
        let mb = self.mb;
        let dt_s = tick.period_s;
        let r = &tick.reference;
        let [phi, theta, psi] = e.euler_rad;
        let [wp, wq, _] = e.omega_body_rad_s;
        // R(η), body to world (1), the airframe's one rotation.
        let rot = airframe::frames::world_from_body(&Vector3::new(phi, theta, psi));
        let thrust_dir = rot * Vector3::z();
        let acc = Vector3::from(e.acc_world_mps2);

        // What accelerates the vehicle beyond the thrust applied over the last step (10).
        let u1_applied = self.smoother.smoothed[0];
        let d = acc - thrust_dir * (u1_applied / m) + Vector3::new(0.0, 0.0, g);
        let dist: [[f64; 3]; 3] =
            [0, 1, 2].map(|i| self.disturbance[i].update(d[i], mb.disturbance_bandwidth_rad_s, dt_s));
        // ξ⁽³⁾ through the model: d/dt (R e₃ ū1/m) + ḋ, with Ṙ e₃ = R (ω × e₃).
        let rate_dir = rot * Vector3::new(wq, -wp, 0.0);
        let jerk = rate_dir * (u1_applied / m)
            + thrust_dir * (self.smoother.smoothed_rate[0] / m)
            + Vector3::new(dist[0][1], dist[1][1], dist[2][1]);

        // ξ̈ through the model with the observed disturbance: the accelerometer's reading
        // filtered by the observer, the thrust's part exact.
        let acc_model = thrust_dir * (u1_applied / m) - Vector3::new(0.0, 0.0, g)
            + Vector3::new(dist[0][0], dist[1][0], dist[2][0]);
        // Tracking errors and their derivatives, from the state (15).
        let err = |i: usize| {
            [
                e.pos_world_m[i] - r.pos_m[i],
                e.vel_world_mps[i] - r.vel_mps[i],
                acc_model[i] - r.acc_mps2[i],
                jerk[i] - r.jerk_mps3[i],
            ]
        };
        let z = [e.pos_world_m[2] - r.pos_m[2], e.vel_world_mps[2] - r.vel_mps[2]];
        // η̇ = Ω_B ω (3).
        let (sphi, cphi) = phi.sin_cos();
        let ctheta = theta.cos();
        let [phi_d1, theta_d1, psi_d1] = frames::euler_rates((sphi, cphi), theta.tan(), ctheta, e.omega_body_rad_s);

        // Thrust (36) with the sensed vertical disturbance, divided by the measured tilt.
        let tilt = (cphi * ctheta).max(mb.min_tilt_cosine);
        let u1 = self.law.thrust(r, z, dist[2][0], tilt);
        let [d1, d2] = self.thrust_chain.update(u1, dt_s);
        let u = Thrust { u1_n: u1, d1, d2 };

        // Pitch drives x (23)-(24), (50), (52), roll drives y (29)-(31), (54), each with the
        // wind's d̈ in the inversion and the measured attitude.
        let x = Lateral { err: err(0), angle_rad: theta, angle_rate_rad_s: theta_d1, disturbance_d2: dist[0][2] };
        let y = Lateral { err: err(1), angle_rad: phi, angle_rate_rad_s: phi_d1, disturbance_d2: dist[1][2] };

        // Yaw (34), (45)-(46) on the measured yaw and its rate.
        let psi_e = frames::wrap_pi(psi - r.yaw_rad);
        let psi1 = psi_d1 - r.yaw_rate_rad_s;
        [u1, self.law.roll(r, &y, &u), self.law.pitch(r, &x, &u), self.law.yaw([psi_e, psi1])]
    }
}

impl ControllerRole for ModelBasedController {
    fn from_params(params: &Params) -> Result<Self, lockstep::ParamsError> {
        Self::new(&params.parse::<ControllerParams>()?).map_err(|e| lockstep::ParamsError::Invalid(e.to_string()))
    }

    fn step(&mut self, tick: &ControllerTick, estimate: &EstimateSample) -> CommandSample {
        // No state to act on (an EKF before its first position fix says so): hold level at the
        // weight, rather than fly the law on a vehicle put at the origin; the law starts from it.
        if estimate.status & lockstep::samples::status::FULL_STATE == 0 {
            let weight_n = self.law.p.model.mass_kg * self.law.p.model.gravity_mps2;
            let held = self.smoother.hold([weight_n, 0.0, 0.0, 0.0]);
            return crate::law::command(tick, estimate, &held, &held);
        }
        let raw = self.law(tick, estimate);
        let applied = self.smoother.smooth(&self.law.p.smoothing, &raw, tick.period_s);
        crate::law::command(tick, estimate, &raw, &applied)
    }

    fn reset(&mut self) {
        self.thrust_chain.reset();
        self.smoother = Smoother::default();
        self.disturbance = Default::default();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_tracker_follows_a_sinusoid_and_its_derivatives() {
        // d = 2.5 sin 4t (the paper's wind): after the transient, d̈ within 25 % of 40 m/s⁴ at
        // ω = 60 (the lag 3·4/60 = 0.2 rad), ḋ within 2 % of 10 m/s³, d within 0.5 % of 2.5 m/s².
        let mut t = Tracker::default();
        let dt = 1e-3;
        let mut worst = [0.0f64; 3];
        for k in 0..5000 {
            let s = k as f64 * dt;
            let out = t.update(2.5 * (4.0 * s).sin(), 60.0, dt);
            if s > 2.0 {
                let truth = [2.5 * (4.0 * s).sin(), 10.0 * (4.0 * s).cos(), -40.0 * (4.0 * s).sin()];
                for i in 0..3 {
                    worst[i] = worst[i].max((out[i] - truth[i]).abs());
                }
            }
        }
        assert!(worst[0] < 1.25e-2, "{worst:?}");
        assert!(worst[1] < 0.2, "{worst:?}");
        assert!(worst[2] < 10.0, "{worst:?}");
    }
}
