//! The paper's output-feedback law (`controller.kind = "paper"`): the tracking errors and their
//! derivatives as the estimator sent them, the attitude reconstructed from them through the
//! design model (13), the `u1` derivative chain on its own thrust, and the smoothing filter.

use differentiator::{Differentiator, SmfCascade};
use lockstep::samples::{CommandSample, EstimateSample};
use lockstep::{ControllerRole, ControllerTick, Params};

use crate::law::{Lateral, Law, Smoother, Thrust};
use crate::{ControllerError, ControllerParams};

/// The paper's controller: the law, the `u1` derivative chain and the smoothing filter's state.
#[derive(Clone, Debug)]
pub struct PaperController {
    law: Law,
    thrust_chain: SmfCascade<2>,
    smoother: Smoother,
}

impl PaperController {
    /// A cold controller; the gains are validated.
    pub fn new(params: &ControllerParams) -> Result<Self, ControllerError> {
        params.validate()?;
        Ok(Self {
            law: Law::new(params),
            thrust_chain: SmfCascade::new(params.thrust_filter),
            smoother: Smoother::default(),
        })
    }

    /// The raw control law `(u1, u2, u3, u4)` for one estimate; advances the `u1` chain by `dt_s`.
    pub fn law(&mut self, tick: &ControllerTick, e: &EstimateSample) -> [f64; 4] {
        let m = self.law.p.model.mass_kg;
        let r = &tick.reference;
        let [_, _, x2, x3] = e.x_err;
        let [_, _, y2, y3] = e.y_err;
        let u1 = self.law.thrust(r, e.z_err, 0.0, 1.0);
        // (57)-(58): u1 → u̇1ₑ → ü1ₑ, on the raw saturated u1.
        let [d1, d2] = self.thrust_chain.update(u1, tick.period_s);
        let u = Thrust { u1_n: u1, d1, d2 };
        // Pitch drives x: θ, θ̇ reconstructed from the design model (13).
        let theta = m * (x2 + r.acc_mps2[0]) / u1;
        let theta_d1 = (m * (x3 + r.jerk_mps3[0]) - theta * d1) / u1;
        let x = Lateral { err: e.x_err, angle_rad: theta, angle_rate_rad_s: theta_d1, disturbance_d2: 0.0 };
        // Roll drives y, from (29).
        let phi = -m * (y2 + r.acc_mps2[1]) / u1;
        let phi_d1 = -(m * (y3 + r.jerk_mps3[1]) + phi * d1) / u1;
        let y = Lateral { err: e.y_err, angle_rad: phi, angle_rate_rad_s: phi_d1, disturbance_d2: 0.0 };
        [u1, self.law.roll(r, &y, &u), self.law.pitch(r, &x, &u), self.law.yaw(e.yaw_err)]
    }

    /// The smoothing filter (60) on `raw` over `dt_s`.
    pub fn smooth(&mut self, raw: &[f64; 4], dt_s: f64) -> [f64; 4] {
        self.smoother.smooth(&self.law.p.smoothing, raw, dt_s)
    }
}

impl ControllerRole for PaperController {
    fn from_params(params: &Params) -> Result<Self, lockstep::ParamsError> {
        Self::new(&params.parse::<ControllerParams>()?).map_err(|e| lockstep::ParamsError::Invalid(e.to_string()))
    }

    fn step(&mut self, tick: &ControllerTick, estimate: &EstimateSample) -> CommandSample {
        let raw = self.law(tick, estimate);
        let applied = self.smooth(&raw, tick.period_s);
        crate::law::command(tick, estimate, &raw, &applied)
    }

    fn reset(&mut self) {
        self.thrust_chain.reset();
        self.smoother = Smoother::default();
    }
}
