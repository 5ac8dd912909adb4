//! The paper's robust output tracking controller: feedback linearization (FLC) with optional
//! sliding-mode parts (SMC), an SMF chain on its own thrust, and the smoothing filter (60) on
//! every command. See `docs/control-law.md` for the equations as read.
//!
//! ```
//! use controller::{ControllerParams, FlightController};
//! use lockstep::ControllerRole;
//! use lockstep::samples::{EstimateSample, TickSample};
//! use lockstep::{ControllerTick, View};
//! let mut c = FlightController::new(&ControllerParams::default()).unwrap();
//! let tick = ControllerTick::from_wire(&TickSample { period_ns: 1_000_000, ..Default::default() });
//! let cmd = c.step(&tick, &EstimateSample::default());
//! // The smoothing filter starts at zero: the first command is at most ρ_u·T.
//! assert!(cmd.thrust_n <= 80.0 * 1e-3);
//! ```
#![warn(missing_docs)]

pub mod inner;
pub mod law;
pub mod model_based;
pub mod paper;

use differentiator::{ParamsError, SmfParams};
use lockstep::ControllerRole;
use lockstep::samples::{CommandSample, EstimateSample};
use lockstep::{ControllerTick, Params};
pub use model_based::ModelBasedController;
pub use paper::PaperController;
use serde::{Deserialize, Serialize};

/// The controller's model of the vehicle (it may differ from the plant's, to test robustness).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ModelParams {
    /// `m`, kg. Default 1.
    pub mass_kg: f64,
    /// `(I_x, I_y, I_z)`, kg·m². Default (0.62, 0.62, 1.24).
    pub inertia_kg_m2: [f64; 3],
    /// `g`, m/s². Default 9.81.
    pub gravity_mps2: f64,
}

impl Default for ModelParams {
    fn default() -> Self {
        Self { mass_kg: 1.0, inertia_kg_m2: [0.62, 0.62, 1.24], gravity_mps2: 9.81 }
    }
}

/// Gains of a second-order loop (altitude (37)-(39), yaw (45)-(48)).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SecondOrderGains {
    /// `λ`, 1/s. Default 3.
    pub lambda: f64,
    /// `α₀` of the sliding variable `s = ė + α₀ e`, 1/s. Default 3.
    pub alpha0: f64,
    /// `ρ`, the sliding-mode gain (N for altitude, N·m for yaw). Default 0 (Section 4).
    pub rho: f64,
    /// This loop's `K` of `tanh(K s)` (59), when it should differ from the controller's
    /// `switching_gain`. Default: unset (the controller's).
    pub switching_gain: Option<f64>,
}

impl Default for SecondOrderGains {
    fn default() -> Self {
        Self { lambda: 3.0, alpha0: 3.0, rho: 0.0, switching_gain: None }
    }
}

impl SecondOrderGains {
    /// (39)/(48): `(k₁, k₀) = (α₀ + λ, α₀ λ)`.
    pub fn pd(&self) -> [f64; 2] {
        [self.alpha0 + self.lambda, self.alpha0 * self.lambda]
    }
}

/// Gains of a fourth-order lateral loop (49)-(54).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FourthOrderGains {
    /// `λ`, 1/s. Default 3.
    pub lambda: f64,
    /// `α₂`, 1/s. Default 9.
    pub alpha2: f64,
    /// `α₁`, 1/s². Default 27.
    pub alpha1: f64,
    /// `α₀`, 1/s³. Default 27.
    pub alpha0: f64,
    /// `ρ`, the sliding-mode torque gain, N·m. Default 4 (Section 4).
    pub rho: f64,
    /// This loop's `K` of `tanh(K s)` (59), when it should differ from the controller's
    /// `switching_gain`. Default: unset (the controller's).
    pub switching_gain: Option<f64>,
}

impl Default for FourthOrderGains {
    fn default() -> Self {
        Self { lambda: 3.0, alpha2: 9.0, alpha1: 27.0, alpha0: 27.0, rho: 4.0, switching_gain: None }
    }
}

impl FourthOrderGains {
    /// (51): `(k₃, k₂, k₁, k₀)`, the coefficients of `(s + λ)(s³ + α₂ s² + α₁ s + α₀)`.
    pub fn k(&self) -> [f64; 4] {
        let (l, a2, a1, a0) = (self.lambda, self.alpha2, self.alpha1, self.alpha0);
        [a2 + l, a1 + l * a2, a0 + l * a1, l * a0]
    }
}

/// The smoothing filter (60)-(61) on the four commands `(u1, u2, u3, u4)`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SmoothingParams {
    /// Whether the commands pass through the filter at all. Default true.
    pub enabled: bool,
    /// `ρ_u,i`, the largest command slope, N/s for thrust and N·m/s for torques. Default 80.
    pub rate_limit_per_s: [f64; 4],
    /// `μ_i`, the boundary-layer gain, 1/N or 1/(N·m). Default 5.
    pub mu: [f64; 4],
}

impl Default for SmoothingParams {
    fn default() -> Self {
        Self { enabled: true, rate_limit_per_s: [80.0; 4], mu: [5.0; 4] }
    }
}

/// Which law computes the command.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ControllerKind {
    /// The paper's output-feedback law on the tracking errors and their estimated derivatives.
    #[default]
    Paper,
    /// The same law on a full-state estimate, its derivatives through the model
    /// ([`model_based`]); needs an estimator that sends the full-state block.
    Model,
    /// Real firmware: Betaflight 4.6's SITL on the testbench's clock, flown by a pilot in angle
    /// mode on the plant's IMU and the estimate's attitude (`firmware::bridge`; its keys are
    /// `[controller.betaflight]`).
    Betaflight,
}

/// Everything the controller needs. Defaults are the paper's Section 4 (FLC+SMC+SMF).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerParams {
    /// Which law: `paper` (the default), `model`, or the firmware `betaflight`.
    pub kind: ControllerKind,
    /// The firmware's keys (`kind = "betaflight"`).
    #[serde(skip_serializing_if = "firmware::bridge::BetaflightParams::is_default")]
    pub betaflight: firmware::bridge::BetaflightParams,
    /// The model-based law's parameters (`kind = "model"`).
    pub model_based: model_based::ModelBasedParams,
    /// Whether the sliding-mode parts `u_is` are on: false is the paper's FLC+SMF case, the same
    /// law without them. Default true.
    pub sliding_mode: bool,
    /// The controller's model of the vehicle.
    pub model: ModelParams,
    /// `k_g / (m g)` of the thrust saturation (36); `k_g < m g` keeps `u1 > 0`. The paper gives
    /// no value; default 0.8.
    pub thrust_authority: f64,
    /// `K` of `sign(s) ≈ tanh(K s)` (59) in the sliding-mode parts, 1/unit of `s`. Default 20.
    pub switching_gain: f64,
    /// Altitude loop gains (`λ₁`, `α_z0`, `ρ₁`).
    pub z: SecondOrderGains,
    /// Yaw loop gains (`λ₄`, `α_ψ0`, `ρ₄`).
    pub yaw: SecondOrderGains,
    /// x loop gains through pitch (`λ₃`, `α_x2`, `α_x1`, `α_x0`, `ρ₃`).
    pub x: FourthOrderGains,
    /// y loop gains through roll (`λ₂`, `α_y2`, `α_y1`, `α_y0`, `ρ₂`).
    pub y: FourthOrderGains,
    /// The SMF chain `u1 → u̇1ₑ → ü1ₑ` (57)-(58). Default ρ = 40, K = 20.
    pub thrust_filter: SmfParams,
    /// The smoothing filter (60).
    pub smoothing: SmoothingParams,
}

impl Default for ControllerParams {
    fn default() -> Self {
        Self {
            kind: ControllerKind::Paper,
            betaflight: firmware::bridge::BetaflightParams::default(),
            model_based: model_based::ModelBasedParams::default(),
            sliding_mode: true,
            model: ModelParams::default(),
            thrust_authority: 0.8,
            switching_gain: 20.0,
            z: SecondOrderGains::default(),
            yaw: SecondOrderGains::default(),
            x: FourthOrderGains::default(),
            y: FourthOrderGains::default(),
            thrust_filter: SmfParams::default(),
            smoothing: SmoothingParams::default(),
        }
    }
}

/// Why a controller configuration is refused. The field is relative to `[controller]`.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ControllerError {
    /// A gain or parameter is out of range.
    #[error("controller.{field}: {reason}")]
    Param {
        /// The offending field.
        field: String,
        /// What is wrong and what is allowed.
        reason: String,
    },
}

fn param(field: impl Into<String>, reason: impl Into<String>) -> ControllerError {
    ControllerError::Param { field: field.into(), reason: reason.into() }
}

fn positive(field: &str, v: f64) -> Result<(), ControllerError> {
    if v.is_finite() && v > 0.0 { Ok(()) } else { Err(param(field, format!("must be positive and finite, got {v}"))) }
}

fn not_negative(field: &str, v: f64) -> Result<(), ControllerError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(param(field, format!("must be finite and not negative, got {v}")))
    }
}

impl ControllerParams {
    /// Checks every gain, including the Hurwitz condition (51) `α₂ α₁ > α₀`.
    pub fn validate(&self) -> Result<(), ControllerError> {
        // Only the kind that flies is checked: its keys are the only ones built.
        if self.kind == ControllerKind::Betaflight {
            return self.betaflight.validate().map_err(|e| match e.split_once(": ") {
                Some((field, reason)) => param(format!("betaflight.{field}"), reason),
                None => param("betaflight", e),
            });
        }
        positive("model.mass_kg", self.model.mass_kg)?;
        for i in self.model.inertia_kg_m2 {
            positive("model.inertia_kg_m2", i)?;
        }
        positive("model.gravity_mps2", self.model.gravity_mps2)?;
        if !(self.thrust_authority > 0.0 && self.thrust_authority < 1.0) {
            return Err(param(
                "thrust_authority",
                format!("k_g/(m g) must lie in (0, 1) so that u1 > 0 (36), got {}", self.thrust_authority),
            ));
        }
        positive("switching_gain", self.switching_gain)?;
        for (name, g) in [("z", &self.z), ("yaw", &self.yaw)] {
            positive(&format!("{name}.lambda"), g.lambda)?;
            positive(&format!("{name}.alpha0"), g.alpha0)?;
            not_negative(&format!("{name}.rho"), g.rho)?;
            if let Some(k) = g.switching_gain {
                positive(&format!("{name}.switching_gain"), k)?;
            }
        }
        for (name, g) in [("x", &self.x), ("y", &self.y)] {
            positive(&format!("{name}.lambda"), g.lambda)?;
            positive(&format!("{name}.alpha2"), g.alpha2)?;
            positive(&format!("{name}.alpha1"), g.alpha1)?;
            positive(&format!("{name}.alpha0"), g.alpha0)?;
            not_negative(&format!("{name}.rho"), g.rho)?;
            if let Some(k) = g.switching_gain {
                positive(&format!("{name}.switching_gain"), k)?;
            }
            if g.alpha2 * g.alpha1 <= g.alpha0 {
                return Err(param(
                    format!("{name}.alpha0"),
                    format!(
                        "violates the Hurwitz condition (51) alpha2*alpha1 > alpha0: {} * {} = {} <= {}",
                        g.alpha2,
                        g.alpha1,
                        g.alpha2 * g.alpha1,
                        g.alpha0
                    ),
                ));
            }
        }
        self.thrust_filter.validate().map_err(|e| param("thrust_filter", e.to_string()))?;
        if self.kind == ControllerKind::Model {
            positive("model_based.disturbance_bandwidth_rad_s", self.model_based.disturbance_bandwidth_rad_s)?;
            let c = self.model_based.min_tilt_cosine;
            if !(c > 0.0 && c <= 1.0) {
                return Err(param("model_based.min_tilt_cosine", format!("must lie in (0, 1], got {c}")));
            }
        }
        for i in 0..4 {
            positive("smoothing.rate_limit_per_s", self.smoothing.rate_limit_per_s[i])?;
            positive("smoothing.mu", self.smoothing.mu[i])?;
        }
        Ok(())
    }
}

/// The built-in controller: one kind, chosen by `kind`, each its own type behind the role trait
/// (nothing is built that does not run). The two laws share [`law`].
pub enum FlightController {
    /// The paper's output-feedback law.
    Paper(PaperController),
    /// The same law on a full-state estimate.
    Model(ModelBasedController),
    /// The firmware, with its run folder.
    Betaflight(Box<firmware::bridge::Bridge>),
}

impl std::fmt::Debug for FlightController {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Paper(c) => c.fmt(f),
            Self::Model(c) => c.fmt(f),
            Self::Betaflight(_) => f.write_str("Betaflight"),
        }
    }
}

impl FlightController {
    /// A cold controller of `params.kind`; the gains are validated. A firmware runs in
    /// `run_dir/betaflight/`.
    pub fn new_in(params: &ControllerParams, run_dir: &std::path::Path) -> Result<Self, ControllerError> {
        params.validate()?;
        Ok(match params.kind {
            ControllerKind::Paper => Self::Paper(PaperController::new(params)?),
            ControllerKind::Model => Self::Model(ModelBasedController::new(params)?),
            ControllerKind::Betaflight => Self::Betaflight(Box::new(
                firmware::bridge::Bridge::new(&params.betaflight, run_dir).map_err(|e| param("betaflight", e))?,
            )),
        })
    }

    /// A cold controller of `params.kind` in the current folder (a component process is
    /// started in its run folder).
    pub fn new(params: &ControllerParams) -> Result<Self, ControllerError> {
        let run_dir = std::env::var_os(lockstep::ENV_RUN_DIR).map_or_else(|| ".".into(), std::path::PathBuf::from);
        Self::new_in(params, &run_dir)
    }
}

impl ControllerRole for FlightController {
    fn from_params(params: &Params) -> Result<Self, lockstep::ParamsError> {
        Self::new(&params.parse::<ControllerParams>()?).map_err(|e| lockstep::ParamsError::Invalid(e.to_string()))
    }

    fn step(&mut self, tick: &ControllerTick, estimate: &EstimateSample) -> CommandSample {
        match self {
            Self::Paper(c) => c.step(tick, estimate),
            Self::Model(c) => c.step(tick, estimate),
            Self::Betaflight(c) => c.step(tick, estimate),
        }
    }

    fn reset(&mut self) {
        match self {
            Self::Paper(c) => c.reset(),
            Self::Model(c) => c.reset(),
            Self::Betaflight(c) => c.reset(),
        }
    }

    fn capabilities(&self) -> u32 {
        use lockstep::samples::{capabilities as caps, level};
        match self {
            Self::Paper(_) | Self::Model(_) => caps::level(level::WRENCH),
            Self::Betaflight(c) => c.capabilities(),
        }
    }

    fn reads_measurement(&self) -> bool {
        matches!(self, Self::Betaflight(_))
    }

    fn measurement(&mut self, tick: &ControllerTick, measurement: &lockstep::samples::MeasurementSample) {
        if let Self::Betaflight(c) = self {
            c.measurement(tick, measurement);
        }
    }

    fn failure(&mut self) -> Option<String> {
        match self {
            Self::Betaflight(c) => c.failure(),
            _ => None,
        }
    }

    fn finish(&mut self) -> Result<(), String> {
        match self {
            Self::Betaflight(c) => c.finish(),
            _ => Ok(()),
        }
    }
}

/// Convert a differentiator error for callers that build the chain themselves.
impl From<ParamsError> for ControllerError {
    fn from(e: ParamsError) -> Self {
        param("thrust_filter", e.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use lockstep::View;
    use lockstep::samples::TickSample;

    fn poly_mul(a: &[f64], b: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; a.len() + b.len() - 1];
        for (i, x) in a.iter().enumerate() {
            for (j, y) in b.iter().enumerate() {
                out[i + j] += x * y;
            }
        }
        out
    }

    #[test]
    fn paper_gains_give_s_plus_3_to_the_fourth() {
        // (s + 3)^4 = s^4 + 12 s^3 + 54 s^2 + 108 s + 81.
        let g = FourthOrderGains::default();
        let k = g.k();
        let expanded = poly_mul(&poly_mul(&[1.0, 3.0], &[1.0, 3.0]), &poly_mul(&[1.0, 3.0], &[1.0, 3.0]));
        assert_eq!(vec![1.0, k[0], k[1], k[2], k[3]], expanded);
        // And in general (s + λ)(s³ + α₂ s² + α₁ s + α₀).
        let g = FourthOrderGains { lambda: 2.0, alpha2: 5.0, alpha1: 7.0, alpha0: 3.0, rho: 0.0, switching_gain: None };
        let k = g.k();
        let expanded = poly_mul(&[1.0, 2.0], &[1.0, 5.0, 7.0, 3.0]);
        assert_eq!(vec![1.0, k[0], k[1], k[2], k[3]], expanded);
        assert_eq!(SecondOrderGains::default().pd(), [6.0, 9.0]);
    }

    #[test]
    fn hurwitz_violation_is_refused_with_the_field() {
        let mut p = ControllerParams::default();
        p.y.alpha0 = 300.0;
        let err = PaperController::new(&p).expect_err("must refuse");
        assert!(matches!(&err, ControllerError::Param { field, .. } if field == "y.alpha0"), "{err}");
        assert!(err.to_string().contains("Hurwitz"));
        p = ControllerParams { thrust_authority: 1.2, ..Default::default() };
        assert!(FlightController::new(&p).is_err());
    }

    #[test]
    fn hover_at_the_reference_holds_weight_and_zero_torque() {
        let mut c = PaperController::new(&ControllerParams::default()).expect("valid");
        let tick = ControllerTick::from_wire(&TickSample { period_ns: 1_000_000, ..Default::default() });
        let mut raw = [0.0; 4];
        for _ in 0..2000 {
            raw = c.law(&tick, &EstimateSample::default());
        }
        assert!((raw[0] - 9.81).abs() < 1e-12);
        assert!(raw[1..].iter().all(|u| u.abs() < 1e-9), "{raw:?}");
    }

    #[test]
    fn smoothing_limits_every_channel_to_rho_u_per_second() {
        let mut c = PaperController::new(&ControllerParams::default()).expect("valid");
        let dt = 1e-3;
        let mut prev = [0.0; 4];
        for k in 0..3000 {
            let target = if k < 1500 { [20.0, -3.0, 5.0, 1.0] } else { [0.0, 3.0, -5.0, -1.0] };
            let out = c.smooth(&target, dt);
            for i in 0..4 {
                assert!((out[i] - prev[i]).abs() <= 80.0 * dt + 1e-12);
            }
            prev = out;
        }
        // It still converges to a held target.
        assert!((prev[0] - 0.0).abs() < 1e-6 && (prev[2] + 5.0).abs() < 1e-6);
    }

    #[test]
    fn sliding_parts_off_is_the_flc_case() {
        let on = ControllerParams::default();
        let off = ControllerParams { sliding_mode: false, ..on.clone() };
        let tick = ControllerTick::from_wire(&TickSample { period_ns: 1_000_000, ..Default::default() });
        let e = EstimateSample { x_err: [0.1, 0.0, 0.0, 0.0], ..Default::default() };
        let a = PaperController::new(&on).expect("valid").law(&tick, &e);
        let b = PaperController::new(&off).expect("valid").law(&tick, &e);
        // Only the pitch channel has a nonzero sliding part (ρ3 = 4): u3s = −4 tanh(20 · 2.7).
        let u3s = -4.0 * (20.0 * 27.0 * 0.1f64).tanh();
        assert!((a[2] - b[2] - u3s).abs() < 1e-12);
        assert_eq!((a[0], a[1], a[3]), (b[0], b[1], b[3]));
    }
}
