//! The wind's parameters checked: every value finite and within what air can do (a hurricane's
//! gust, a force no airframe meets), so that a run in it stays a flight and not an overflow.

use super::{H20_M, WindConfig};
use crate::field::{FieldError, fail};

/// The strongest wind a scenario may blow, m/s: above the strongest gust measured at the surface.
const MAX_WIND_MPS: f64 = 120.0;
/// The largest airspeed a Dryden filter is shaped for, m/s.
const MAX_AIRSPEED_MPS: f64 = 300.0;
/// The largest wind force, N: a thousand times a small quadrotor's weight.
const MAX_FORCE_N: f64 = 1e4;
/// The largest wind torque, N·m.
const MAX_TORQUE_NM: f64 = 1e3;
/// The fastest a force-wind may vary, rad/s (the paper's is 1 rad/s).
const MAX_OMEGA_RAD_S: f64 = 1e4;
/// The highest reference altitude above ground, m (Dryden's low-altitude model ends at 1000 ft).
const MAX_ALTITUDE_M: f64 = 1e4;

impl WindConfig {
    /// Checks the parameters; the error is `(field, reason)` relative to the model's table.
    /// Every value finite and within what air can do (a hurricane's gust, a force no airframe
    /// meets), so that a run in it stays a flight and not an overflow.
    pub fn validate(&self) -> Result<(), FieldError> {
        let bounded = |f: &'static str, v: &[f64], max: f64, unit: &str| match v
            .iter()
            .position(|x| !(x.is_finite() && x.abs() <= max))
        {
            None => Ok(()),
            Some(i) if v.len() > 1 => {
                fail(format!("{f}[{i}]"), format!("must lie in [-{max}, {max}] {unit}, got {}", v[i]))
            }
            Some(i) => fail(f, format!("must lie in [-{max}, {max}] {unit}, got {}", v[i])),
        };
        let positive = |f: &'static str, v: f64, max: f64, unit: &str| {
            if v.is_finite() && v > 0.0 && v <= max {
                Ok(())
            } else {
                fail(f, format!("must be positive and at most {max} {unit}, got {v}"))
            }
        };
        match self {
            WindConfig::None => Ok(()),
            WindConfig::Paper { bias_n, amplitude_n, omega_rad_s } => {
                bounded("bias_n", bias_n, MAX_FORCE_N, "N")?;
                bounded("amplitude_n", amplitude_n, MAX_FORCE_N, "N")?;
                bounded("omega_rad_s", omega_rad_s, MAX_OMEGA_RAD_S, "rad/s")
            }
            WindConfig::Constant { force_world_n, torque_body_nm, wind_world_mps } => {
                bounded("force_world_n", force_world_n, MAX_FORCE_N, "N")?;
                bounded("torque_body_nm", torque_body_nm, MAX_TORQUE_NM, "N·m")?;
                bounded("wind_world_mps", wind_world_mps, MAX_WIND_MPS, "m/s")
            }
            WindConfig::Gust { start_s, duration_s, peak_wind_mps, peak_force_n, peak_torque_nm } => {
                if !(start_s.is_finite() && *start_s >= 0.0) {
                    return fail("start_s", format!("must be finite and not negative, got {start_s}"));
                }
                positive("duration_s", *duration_s, f64::MAX, "s")?;
                bounded("peak_wind_mps", peak_wind_mps, MAX_WIND_MPS, "m/s")?;
                bounded("peak_force_n", peak_force_n, MAX_FORCE_N, "N")?;
                bounded("peak_torque_nm", peak_torque_nm, MAX_TORQUE_NM, "N·m")
            }
            WindConfig::Dryden { w20_mps, origin_agl_m, direction_deg, airspeed_mps, .. } => {
                if let Some(w) = w20_mps {
                    positive("w20_mps", *w, MAX_WIND_MPS, "m/s")?;
                }
                positive("origin_agl_m", *origin_agl_m, MAX_ALTITUDE_M, "m")?;
                bounded("direction_deg", &[*direction_deg], 360.0, "deg")?;
                if let Some(v) = airspeed_mps {
                    positive("airspeed_mps", *v, MAX_AIRSPEED_MPS, "m/s")?;
                }
                Ok(())
            }
            WindConfig::Shear { w20_mps, direction_deg, origin_agl_m, roughness_m } => {
                if !(w20_mps.is_finite() && (0.0..=MAX_WIND_MPS).contains(w20_mps)) {
                    return fail("w20_mps", format!("must lie in [0, {MAX_WIND_MPS}] m/s, got {w20_mps}"));
                }
                bounded("direction_deg", &[*direction_deg], 360.0, "deg")?;
                positive("origin_agl_m", *origin_agl_m, MAX_ALTITUDE_M, "m")?;
                positive("roughness_m", *roughness_m, H20_M, "m")?;
                if *roughness_m >= H20_M {
                    return fail("roughness_m", format!("must be below 20 ft ({H20_M} m), got {roughness_m}"));
                }
                Ok(())
            }
        }
    }
}
