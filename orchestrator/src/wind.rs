//! Wind and disturbance models, evaluated by the orchestrator at each tick from simulated time.

use lockstep::samples::DisturbanceSample;
use serde::{Deserialize, Serialize};

/// A disturbance model acting on the plant. Force-based models act directly as `d_F`.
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
    /// A constant force and torque.
    Constant {
        /// World-frame force, N.
        #[serde(default)]
        force_world_n: [f64; 3],
        /// Body-frame torque, N·m.
        #[serde(default)]
        torque_body_nm: [f64; 3],
    },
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

impl WindConfig {
    /// The paper's wind (63) with its own numbers.
    pub fn paper() -> Self {
        WindConfig::Paper { bias_n: paper_bias(), amplitude_n: paper_amplitude(), omega_rad_s: paper_omega() }
    }

    /// Checks the parameters; the error is `(field, reason)` relative to `[wind]`.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        let all_finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        match self {
            WindConfig::None => Ok(()),
            WindConfig::Paper { bias_n, amplitude_n, omega_rad_s } => {
                if all_finite(bias_n) && all_finite(amplitude_n) && all_finite(omega_rad_s) {
                    Ok(())
                } else {
                    Err(("bias_n", "every number must be finite".into()))
                }
            }
            WindConfig::Constant { force_world_n, torque_body_nm } => {
                if all_finite(force_world_n) && all_finite(torque_body_nm) {
                    Ok(())
                } else {
                    Err(("force_world_n", "every number must be finite".into()))
                }
            }
        }
    }

    /// The disturbance over `[t, t + T)`, sampled at `t_s` (zero-order hold over the tick).
    pub fn sample(&self, t_s: f64) -> DisturbanceSample {
        match self {
            WindConfig::None => DisturbanceSample::default(),
            WindConfig::Paper { bias_n, amplitude_n, omega_rad_s } => DisturbanceSample {
                // (63)
                force_world_n: [
                    bias_n[0] + amplitude_n[0] * (omega_rad_s[0] * t_s).sin(),
                    bias_n[1] + amplitude_n[1] * (omega_rad_s[1] * t_s).sin(),
                    0.0,
                ],
                torque_body_nm: [0.0; 3],
            },
            WindConfig::Constant { force_world_n, torque_body_nm } => {
                DisturbanceSample { force_world_n: *force_world_n, torque_body_nm: *torque_body_nm }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_wind_is_eq_63() {
        let d = WindConfig::paper().sample(0.25);
        assert!((d.force_world_n[0] - (1.5 + 2.5 * 1.0f64.sin())).abs() < 1e-15);
        assert!((d.force_world_n[1] - (2.5 + 1.5 * 0.75f64.sin())).abs() < 1e-15);
        assert_eq!(d.force_world_n[2], 0.0);
        assert_eq!(WindConfig::None.sample(3.0), DisturbanceSample::default());
    }
}
