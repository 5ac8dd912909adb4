//! The output estimator (57)-(58): from the measured `x, y, z, ψ` and the reference, the tracking
//! errors `x̃, ỹ` with estimates of their first three derivatives, and `z̃, ψ` with their first.
//!
//! The differentiator is the paper's sliding-mode filter cascade by default, or Levant's robust
//! exact differentiator (see the `differentiator` crate for both and their discretization).
//!
//! ```
//! use estimator::{EstimatorParams, OutputEstimator};
//! use lockstep::samples::{MeasurementSample, TickSample};
//! use lockstep::{EstimatorRole, EstimatorTick, View};
//! let mut est = OutputEstimator::new(&EstimatorParams::default()).unwrap();
//! let tick = EstimatorTick::from_wire(&TickSample { period_ns: 1_000_000, ..Default::default() });
//! let e = est.step(&tick, &MeasurementSample { pos_world_m: [0.5, 0.0, 0.0], ..Default::default() });
//! assert_eq!(e.x_err[0], 0.5);
//! ```
#![warn(missing_docs)]

pub mod ekf;
pub mod observer;

use differentiator::{AnyDifferentiator, Differentiator, DifferentiatorConfig, ParamsError};
use lockstep::samples::{CommandSample, EstimateSample, MeasurementSample};
use lockstep::{EstimatorRole, EstimatorTick, Params, ParamsError as ContractParamsError};
use serde::{Deserialize, Serialize};

/// The estimator's configuration.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EstimatorParams {
    /// Which estimator: `differentiator` (the paper's, the default: each chain differentiated
    /// from the measurement alone) or `observer` (model-based, driven by the fed-back command,
    /// see [`observer`]).
    pub kind: EstimatorKind,
    /// The observer's parameters (`kind = "observer"`).
    pub observer: observer::ObserverParams,
    /// The full-state filter's parameters (`kind = "ekf"`).
    pub ekf: ekf::EkfParams,
    /// The differentiator of every chain (x and y, three derivatives; z and ψ, one), unless
    /// `z_yaw` says otherwise. Default: the paper's SMF, `ρ = 40`, `K = 20`, tanh.
    pub differentiator: DifferentiatorConfig,
    /// The differentiator of the z and ψ chains, when it must differ. Levant's needs it: the
    /// `L` that makes the third derivative of x and y converge fast from a cold start makes the
    /// first derivative of z and ψ chatter by `λ₀ L T` (measured: L = 1000 everywhere, or L = 30
    /// everywhere, diverge; L = 1000 on x, y with L = 5 on z, ψ flies). Default: `differentiator`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub z_yaw: Option<DifferentiatorConfig>,
}

/// Why an estimator configuration is refused.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum EstimatorError {
    /// A differentiator parameter.
    #[error("estimator.differentiator: {0}")]
    Differentiator(#[from] ParamsError),
    /// An observer parameter.
    #[error(transparent)]
    Observer(#[from] observer::ObserverError),
    /// An EKF parameter.
    #[error(transparent)]
    Ekf(#[from] ekf::EkfError),
}

/// Which estimator runs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EstimatorKind {
    /// The paper's differentiator cascades (57)-(58).
    #[default]
    Differentiator,
    /// One extended-state observer per chain, driven by the applied command.
    Observer,
    /// The full-state error-state EKF on the IMU, position and yaw ([`ekf`]); it fills the
    /// estimate's full-state block, which `controller.kind = "model"` flies on.
    Ekf,
}

/// The built-in estimator: one kind, chosen by `kind`, each its own type behind the role
/// trait and built from its own keys (nothing is built that does not run).
#[derive(Clone, Debug)]
pub enum OutputEstimator {
    /// The paper's differentiator cascades.
    Differentiator(Box<Differentiators>),
    /// The model-based extended-state observers.
    Observer(Box<observer::Observer>),
    /// The full-state EKF.
    Ekf(Box<ekf::Ekf>),
}

impl OutputEstimator {
    /// A cold estimator of `params.kind`, from that kind's own keys.
    pub fn new(params: &EstimatorParams) -> Result<Self, EstimatorError> {
        Ok(match params.kind {
            EstimatorKind::Differentiator => {
                Self::Differentiator(Box::new(Differentiators::new(&params.differentiator, params.z_yaw.as_ref())?))
            }
            EstimatorKind::Observer => {
                params.observer.validate(None)?;
                Self::Observer(Box::new(observer::Observer::new(&params.observer)))
            }
            EstimatorKind::Ekf => {
                params.ekf.validate()?;
                Self::Ekf(Box::new(ekf::Ekf::new(&params.ekf)))
            }
        })
    }
}

/// Each kind's own implementation of a role method.
macro_rules! each_kind {
    ($self:ident, $k:ident => $call:expr) => {
        match $self {
            OutputEstimator::Differentiator($k) => $call,
            OutputEstimator::Observer($k) => $call,
            OutputEstimator::Ekf($k) => $call,
        }
    };
}

fn invalid(e: impl std::fmt::Display) -> ContractParamsError {
    ContractParamsError::Invalid(e.to_string())
}

impl EstimatorRole for OutputEstimator {
    fn from_params(params: &Params) -> Result<Self, ContractParamsError> {
        Self::new(&params.parse::<EstimatorParams>()?).map_err(invalid)
    }

    fn reset(&mut self) {
        each_kind!(self, k => k.reset())
    }

    fn wants_feedback(&self) -> bool {
        each_kind!(self, k => k.wants_feedback())
    }

    fn feedback(&mut self, tick: &EstimatorTick, c: &CommandSample) {
        each_kind!(self, k => k.feedback(tick, c))
    }

    fn capabilities(&self) -> u32 {
        match self {
            Self::Ekf(_) => lockstep::samples::capabilities::FULL_STATE,
            _ => 0,
        }
    }

    fn step(&mut self, tick: &EstimatorTick, m: &MeasurementSample) -> EstimateSample {
        each_kind!(self, k => k.step(tick, m))
    }
}

/// (15): the tracking errors of the measured outputs `(x̃, ỹ, z̃, ψ)`.
fn tracking_errors(tick: &EstimatorTick, m: &MeasurementSample) -> [f64; 4] {
    let r = &tick.reference;
    [m.pos_world_m[0] - r.pos_m[0], m.pos_world_m[1] - r.pos_m[1], m.pos_world_m[2] - r.pos_m[2], m.yaw_rad - r.yaw_rad]
}

/// The paper's estimator (`kind = "differentiator"`): the ten-filter block minus the `u1`
/// chain (which lives in the controller), each chain differentiated from the measurement alone.
#[derive(Clone, Debug)]
pub struct Differentiators {
    x: AnyDifferentiator<3>,
    y: AnyDifferentiator<3>,
    z: AnyDifferentiator<1>,
    yaw: AnyDifferentiator<1>,
}

impl Differentiators {
    /// Cold cascades (every filter state zero): `d` on every chain, or `z_yaw` on z and ψ.
    pub fn new(d: &DifferentiatorConfig, z_yaw: Option<&DifferentiatorConfig>) -> Result<Self, EstimatorError> {
        let zy = z_yaw.unwrap_or(d);
        Ok(Self { x: d.build()?, y: d.build()?, z: zy.build()?, yaw: zy.build()? })
    }
}

impl EstimatorRole for Differentiators {
    fn from_params(params: &Params) -> Result<Self, ContractParamsError> {
        let p = params.parse::<EstimatorParams>()?;
        Self::new(&p.differentiator, p.z_yaw.as_ref()).map_err(invalid)
    }

    fn reset(&mut self) {
        self.x.reset();
        self.y.reset();
        self.z.reset();
        self.yaw.reset();
    }

    fn step(&mut self, tick: &EstimatorTick, m: &MeasurementSample) -> EstimateSample {
        let dt_s = tick.period_s;
        let [x, y, z, yaw] = tracking_errors(tick, m);
        // (57)-(58): x̃ → x̃'ₑ → x̃''ₑ → x̃'''ₑ, the same for ỹ; z̃ → z̃'ₑ; ψ → ψ̇ₑ.
        let [x1, x2, x3] = self.x.update(x, dt_s);
        let [y1, y2, y3] = self.y.update(y, dt_s);
        let [z1] = self.z.update(z, dt_s);
        let [yaw1] = self.yaw.update(yaw, dt_s);
        EstimateSample {
            tick: tick.tick,
            status: m.status & lockstep::samples::status::INPUT_FLAGS,
            reserved: 0,
            x_err: [x, x1, x2, x3],
            y_err: [y, y1, y2, y3],
            z_err: [z, z1],
            yaw_err: [yaw, yaw1],
            ..Default::default()
        }
    }
}

impl EstimatorRole for observer::Observer {
    fn from_params(params: &Params) -> Result<Self, ContractParamsError> {
        let p = params.parse::<EstimatorParams>()?.observer;
        p.validate(None).map_err(invalid)?;
        Ok(Self::new(&p))
    }

    fn reset(&mut self) {
        observer::Observer::reset(self);
    }

    fn wants_feedback(&self) -> bool {
        true
    }

    fn feedback(&mut self, _tick: &EstimatorTick, c: &CommandSample) {
        observer::Observer::apply_command(self, [c.thrust_n, c.torque_nm[0], c.torque_nm[1], c.torque_nm[2]]);
    }

    fn step(&mut self, tick: &EstimatorTick, m: &MeasurementSample) -> EstimateSample {
        let r = &tick.reference;
        // A measurement the runtime held (dropped, late, producer down), or one whose position
        // sensor delivered nothing new this tick, is not a new sample.
        let fresh =
            m.status & lockstep::samples::status::STALE_INPUT == 0 && m.is_fresh(lockstep::samples::fresh::POSITION);
        let errors = fresh.then(|| tracking_errors(tick, m));
        let (x_err, y_err, z_err, yaw_err) =
            observer::Observer::update(self, errors, [r.snap_mps4[0], r.snap_mps4[1]], r.acc_mps2[2], tick.period_s);
        EstimateSample {
            tick: tick.tick,
            status: m.status & lockstep::samples::status::INPUT_FLAGS,
            reserved: 0,
            x_err,
            y_err,
            z_err,
            yaw_err,
            ..Default::default()
        }
    }
}

impl EstimatorRole for ekf::Ekf {
    fn from_params(params: &Params) -> Result<Self, ContractParamsError> {
        let p = params.parse::<EstimatorParams>()?.ekf;
        p.validate().map_err(invalid)?;
        Ok(Self::new(&p))
    }

    fn reset(&mut self) {
        ekf::Ekf::reset(self);
    }

    fn step(&mut self, tick: &EstimatorTick, m: &MeasurementSample) -> EstimateSample {
        ekf::Ekf::tick(self, tick, m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use differentiator::LevantParams;
    use lockstep::View;
    use lockstep::samples::{ReferenceSample, TickSample};

    fn track(params: &EstimatorParams) -> f64 {
        // Vehicle on x = 0.3 sin(2t), reference at rest: x̃ = 0.3 sin 2t, x̃''' = −2.4 cos 2t.
        let mut est = OutputEstimator::new(params).expect("valid");
        let mut worst = 0.0f64;
        for k in 0..8000u64 {
            let t = k as f64 * 1e-3;
            let tick = EstimatorTick::from_wire(&TickSample {
                tick: k,
                period_ns: 1_000_000,
                reference: ReferenceSample::default(),
                ..Default::default()
            });
            let m = MeasurementSample { tick: k, pos_world_m: [0.3 * (2.0 * t).sin(), 0.0, 0.0], ..Default::default() };
            let e = est.step(&tick, &m);
            if t > 4.0 {
                worst = worst.max((e.x_err[1] - 0.6 * (2.0 * t).cos()).abs());
            }
        }
        worst
    }

    #[test]
    fn both_differentiators_estimate_the_error_rate() {
        let smf = track(&EstimatorParams::default());
        let levant = track(&EstimatorParams {
            differentiator: DifferentiatorConfig::Levant(LevantParams { lipschitz: 10.0 }),
            z_yaw: None,
            ..Default::default()
        });
        assert!(smf < 5e-3, "{smf}");
        assert!(levant < 5e-3, "{levant}");
    }

    #[test]
    fn errors_are_measured_minus_reference() {
        let mut est = OutputEstimator::new(&EstimatorParams::default()).expect("valid");
        let reference = ReferenceSample { pos_m: [1.0, 2.0, 3.0], yaw_rad: 0.5, ..Default::default() };
        let tick = EstimatorTick::from_wire(&TickSample { period_ns: 1_000_000, reference, ..Default::default() });
        let e =
            est.step(&tick, &MeasurementSample { pos_world_m: [1.5, 1.0, 3.25], yaw_rad: 0.25, ..Default::default() });
        assert_eq!((e.x_err[0], e.y_err[0], e.z_err[0], e.yaw_err[0]), (0.5, -1.0, 0.25, -0.25));
    }
}
