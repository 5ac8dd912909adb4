//! Reference trajectories with analytic derivatives up to the 4th order.

use lockstep::samples::ReferenceSample;
use serde::{Deserialize, Serialize};

/// A desired trajectory. `yaw_rad` is held constant (`ψ_d`, default 0 as in (15)).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ReferenceConfig {
    /// The paper's helix (62): `x = c_x + r cos(ωt)`, `y = c_y + r sin(ωt)`, `z = c_z + v t`.
    Helix {
        /// Centre at `t = 0`, m. Default (0, 0, 0).
        #[serde(default)]
        center_m: [f64; 3],
        /// `r`, m. Default 1.
        #[serde(default = "one")]
        radius_m: f64,
        /// `ω`, rad/s. Default 0.5.
        #[serde(default = "half")]
        omega_rad_s: f64,
        /// `v`, climb rate, m/s. Default 0.5.
        #[serde(default = "half")]
        climb_mps: f64,
        /// `ψ_d`, rad. Default 0.
        #[serde(default)]
        yaw_rad: f64,
    },
    /// Hold a point.
    Hover {
        /// The point, m.
        #[serde(default)]
        pos_m: [f64; 3],
        /// `ψ_d`, rad. Default 0.
        #[serde(default)]
        yaw_rad: f64,
    },
    /// A smoothed step from `from_m` to `to_m`: the 9th-order smoothstep, whose 1st to 4th
    /// derivatives vanish at both ends, so the 4th derivative the controller needs is continuous.
    Step {
        /// Start point, m.
        #[serde(default)]
        from_m: [f64; 3],
        /// End point, m.
        to_m: [f64; 3],
        /// When the step starts, s. Default 1.
        #[serde(default = "one")]
        start_s: f64,
        /// How long the transition takes, s. Default 2.
        #[serde(default = "two")]
        duration_s: f64,
        /// `ψ_d`, rad. Default 0.
        #[serde(default)]
        yaw_rad: f64,
    },
    /// A figure-eight (lemniscate of Gerono): `x = c_x + a sin(ωt)`, `y = c_y + b sin(2ωt)/2`.
    FigureEight {
        /// Centre, m.
        #[serde(default)]
        center_m: [f64; 3],
        /// `(a, b)`, m. Default (1, 1).
        #[serde(default = "ones2")]
        amplitude_m: [f64; 2],
        /// `ω`, rad/s. Default 0.5.
        #[serde(default = "half")]
        omega_rad_s: f64,
        /// `ψ_d`, rad. Default 0.
        #[serde(default)]
        yaw_rad: f64,
    },
    /// A test pilot's flight: points to be at, at given times, joined rest to rest by the
    /// 9th-order smoothstep of [`ReferenceConfig::Step`] (the vehicle stops at each point).
    /// Before the first time it holds the first point, after the last the last one.
    Waypoints {
        /// The points, in time order.
        points: Vec<Waypoint>,
        /// `ψ_d`, rad. Default 0.
        #[serde(default)]
        yaw_rad: f64,
    },
}

/// One point of a [`ReferenceConfig::Waypoints`] flight.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Waypoint {
    /// When to be there, s.
    pub at_s: f64,
    /// Where, m.
    pub pos_m: [f64; 3],
}

fn one() -> f64 {
    1.0
}
fn two() -> f64 {
    2.0
}
fn half() -> f64 {
    0.5
}
fn ones2() -> [f64; 2] {
    [1.0, 1.0]
}

impl Default for ReferenceConfig {
    fn default() -> Self {
        ReferenceConfig::Helix { center_m: [0.0; 3], radius_m: 1.0, omega_rad_s: 0.5, climb_mps: 0.5, yaw_rad: 0.0 }
    }
}

/// `dⁿ/dtⁿ [a sin(ωt + φ)] = a ωⁿ sin(ωt + φ + nπ/2)` for n = 0..=4.
fn sine_derivatives(amplitude: f64, omega: f64, phase: f64, t: f64) -> [f64; 5] {
    let mut out = [0.0; 5];
    let mut scale = amplitude;
    for (n, d) in out.iter_mut().enumerate() {
        *d = scale * (omega * t + phase + n as f64 * core::f64::consts::FRAC_PI_2).sin();
        scale *= omega;
    }
    out
}

/// A rest-to-rest move from `from` to `to` over `[start_s, start_s + duration_s]` by the
/// 9th-order smoothstep, at `t_s`: `d[axis][n]`, the n-th derivative of each axis.
fn smooth_leg(from: &[f64; 3], to: &[f64; 3], start_s: f64, duration_s: f64, t_s: f64) -> [[f64; 5]; 3] {
    let s = smoothstep9((t_s - start_s) / duration_s);
    let mut d = [[0.0; 5]; 3];
    for axis in 0..3 {
        let mut scale = to[axis] - from[axis];
        for n in 0..5 {
            d[axis][n] = scale * s[n];
            scale /= duration_s;
        }
        d[axis][0] += from[axis];
    }
    d
}

/// The leg of a waypoint flight under way at `t_s`: from the last point passed to the next; a
/// standstill at the first point before it, at the last one after it.
fn leg(points: &[Waypoint], t_s: f64) -> (Waypoint, Waypoint) {
    let hold = |p: Option<&Waypoint>| {
        let pos_m = p.map_or([0.0; 3], |p| p.pos_m);
        (Waypoint { at_s: t_s, pos_m }, Waypoint { at_s: t_s + 1.0, pos_m })
    };
    match points.iter().position(|p| p.at_s > t_s) {
        Some(0) => hold(points.first()),
        None => hold(points.last()),
        Some(i) => (points[i - 1], points[i]),
    }
}

/// The 9th-order smoothstep `s(τ) = 126τ⁵ − 420τ⁶ + 540τ⁷ − 315τ⁸ + 70τ⁹` and its derivatives
/// with respect to τ, for τ clamped to [0, 1].
fn smoothstep9(tau: f64) -> [f64; 5] {
    const C: [f64; 10] = [0.0, 0.0, 0.0, 0.0, 0.0, 126.0, -420.0, 540.0, -315.0, 70.0];
    let mut out = [0.0; 5];
    if tau >= 1.0 {
        out[0] = 1.0;
        return out;
    }
    if tau <= 0.0 {
        return out;
    }
    for (n, d) in out.iter_mut().enumerate() {
        // Σ c_p · p!/(p−n)! · τ^(p−n)
        let mut sum = 0.0;
        for (p, c) in C.iter().enumerate().skip(n) {
            let falling: f64 = ((p - n + 1)..=p).map(|q| q as f64).product();
            sum += c * falling * tau.powi((p - n) as i32);
        }
        *d = sum;
    }
    out
}

impl ReferenceConfig {
    /// The same trajectory moved: `add` applied to each point it is given by (a fleet's formation
    /// offset).
    pub fn shift(&mut self, add: &impl Fn(&mut [f64; 3])) {
        match self {
            ReferenceConfig::Helix { center_m, .. } | ReferenceConfig::FigureEight { center_m, .. } => add(center_m),
            ReferenceConfig::Hover { pos_m, .. } => add(pos_m),
            ReferenceConfig::Step { from_m, to_m, .. } => {
                add(from_m);
                add(to_m);
            }
            ReferenceConfig::Waypoints { points, .. } => points.iter_mut().for_each(|p| add(&mut p.pos_m)),
        }
    }

    /// Checks the parameters; the error is `(field, reason)` relative to `[reference]`.
    pub fn validate(&self) -> Result<(), crate::field::FieldError> {
        use crate::field::fail;
        let finite = |field: &'static str, v: &[f64]| {
            if v.iter().all(|x| x.is_finite()) { Ok(()) } else { fail(field, "must be finite".to_string()) }
        };
        match self {
            ReferenceConfig::Helix { center_m, radius_m, omega_rad_s, climb_mps, yaw_rad } => {
                finite("center_m", center_m)?;
                finite("radius_m", &[*radius_m, *omega_rad_s, *climb_mps, *yaw_rad])
            }
            ReferenceConfig::Hover { pos_m, yaw_rad } => {
                finite("pos_m", pos_m)?;
                finite("yaw_rad", &[*yaw_rad])
            }
            ReferenceConfig::Step { from_m, to_m, start_s, duration_s, yaw_rad } => {
                finite("from_m", from_m)?;
                finite("to_m", to_m)?;
                finite("start_s", &[*start_s, *yaw_rad])?;
                if !(duration_s.is_finite() && *duration_s > 0.0) {
                    return fail("duration_s", format!("must be positive, got {duration_s}"));
                }
                Ok(())
            }
            ReferenceConfig::FigureEight { center_m, amplitude_m, omega_rad_s, yaw_rad } => {
                finite("center_m", center_m)?;
                finite("amplitude_m", amplitude_m)?;
                finite("omega_rad_s", &[*omega_rad_s, *yaw_rad])
            }
            ReferenceConfig::Waypoints { points, yaw_rad } => {
                finite("yaw_rad", &[*yaw_rad])?;
                if points.is_empty() {
                    return fail(
                        "points",
                        "give at least one point: { at_s = 0.0, pos_m = [0.0, 0.0, 1.0] }".to_string(),
                    );
                }
                for (i, p) in points.iter().enumerate() {
                    if !(p.at_s.is_finite() && p.pos_m.iter().all(|v| v.is_finite())) {
                        return fail("points", format!("point {i}: at_s and pos_m must be finite"));
                    }
                    if i > 0 && p.at_s <= points[i - 1].at_s {
                        return fail(
                            "points",
                            format!(
                                "point {i}: at_s = {} must come after point {}'s {}",
                                p.at_s,
                                i - 1,
                                points[i - 1].at_s
                            ),
                        );
                    }
                }
                Ok(())
            }
        }
    }

    /// The reference and its derivatives at time `t_s`.
    pub fn sample(&self, t_s: f64) -> ReferenceSample {
        // d[axis][n] = n-th derivative of the axis.
        let mut d = [[0.0; 5]; 3];
        let yaw = match self {
            ReferenceConfig::Helix { center_m, radius_m, omega_rad_s, climb_mps, yaw_rad } => {
                d[0] = sine_derivatives(*radius_m, *omega_rad_s, core::f64::consts::FRAC_PI_2, t_s);
                d[1] = sine_derivatives(*radius_m, *omega_rad_s, 0.0, t_s);
                d[2][1] = *climb_mps;
                d[2][0] = climb_mps * t_s;
                for (axis, c) in center_m.iter().enumerate() {
                    d[axis][0] += c;
                }
                *yaw_rad
            }
            ReferenceConfig::Hover { pos_m, yaw_rad } => {
                for axis in 0..3 {
                    d[axis][0] = pos_m[axis];
                }
                *yaw_rad
            }
            ReferenceConfig::Step { from_m, to_m, start_s, duration_s, yaw_rad } => {
                d = smooth_leg(from_m, to_m, *start_s, *duration_s, t_s);
                *yaw_rad
            }
            ReferenceConfig::Waypoints { points, yaw_rad } => {
                let (from, to) = leg(points, t_s);
                d = smooth_leg(&from.pos_m, &to.pos_m, from.at_s, to.at_s - from.at_s, t_s);
                *yaw_rad
            }
            ReferenceConfig::FigureEight { center_m, amplitude_m, omega_rad_s, yaw_rad } => {
                d[0] = sine_derivatives(amplitude_m[0], *omega_rad_s, 0.0, t_s);
                d[1] = sine_derivatives(0.5 * amplitude_m[1], 2.0 * omega_rad_s, 0.0, t_s);
                for (axis, c) in center_m.iter().enumerate() {
                    d[axis][0] += c;
                }
                *yaw_rad
            }
        };
        let pick = |n: usize| [d[0][n], d[1][n], d[2][n]];
        ReferenceSample {
            pos_m: pick(0),
            vel_mps: pick(1),
            acc_mps2: pick(2),
            jerk_mps3: pick(3),
            snap_mps4: pick(4),
            yaw_rad: yaw,
            yaw_rate_rad_s: 0.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every derivative matches a central finite difference of the one below it.
    fn check_derivatives(r: &ReferenceConfig, ts: &[f64]) {
        let h = 1e-5;
        for &t in ts {
            let (a, b, c) = (r.sample(t - h), r.sample(t), r.sample(t + h));
            let rows = |s: &ReferenceSample| [s.pos_m, s.vel_mps, s.acc_mps2, s.jerk_mps3, s.snap_mps4];
            let (ra, rb, rc) = (rows(&a), rows(&b), rows(&c));
            for n in 0..4 {
                for axis in 0..3 {
                    let fd = (rc[n][axis] - ra[n][axis]) / (2.0 * h);
                    let scale = 1.0 + rb[n + 1][axis].abs();
                    assert!(
                        (fd - rb[n + 1][axis]).abs() < 1e-4 * scale,
                        "{r:?} t={t} n={n} axis={axis}: {fd} vs {}",
                        rb[n + 1][axis]
                    );
                }
            }
        }
    }

    #[test]
    fn paper_helix_is_eq_62() {
        let r = ReferenceConfig::default();
        let s = r.sample(2.0);
        assert!((s.pos_m[0] - 1.0f64.cos()).abs() < 1e-15);
        assert!((s.pos_m[1] - 1.0f64.sin()).abs() < 1e-15);
        assert!((s.pos_m[2] - 1.0).abs() < 1e-15);
        assert!((s.snap_mps4[0] - 0.0625 * 1.0f64.cos()).abs() < 1e-15);
        check_derivatives(&r, &[0.0, 1.3, 7.9]);
    }

    #[test]
    fn waypoints_stop_at_each_point_on_time_and_hold_before_and_after() {
        let at = |at_s, z, x| Waypoint { at_s, pos_m: [x, 0.0, z] };
        let r = ReferenceConfig::Waypoints {
            points: vec![at(1.0, 0.0, 0.0), at(3.0, 1.0, 0.0), at(6.0, 1.0, 2.0), at(8.0, 0.0, 2.0)],
            yaw_rad: 0.0,
        };
        assert!(r.validate().is_ok());
        for (t, z, x) in
            [(0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (3.0, 1.0, 0.0), (6.0, 1.0, 2.0), (8.0, 0.0, 2.0), (20.0, 0.0, 2.0)]
        {
            let s = r.sample(t);
            assert_eq!((s.pos_m[2], s.pos_m[0]), (z, x), "t = {t}");
            assert!(
                s.vel_mps.iter().chain(&s.acc_mps2).chain(&s.jerk_mps3).all(|v| v.abs() < 1e-12),
                "at rest at t = {t}"
            );
        }
        // Halfway up the first leg: half the climb, at the smoothstep's peak speed 315/128 · 1 m / 2 s.
        let mid = r.sample(2.0);
        assert!((mid.pos_m[2] - 0.5).abs() < 1e-15 && (mid.vel_mps[2] - 315.0 / 256.0).abs() < 1e-12);
        check_derivatives(&r, &[1.5, 2.2, 4.0, 6.5, 7.9]);
        let back = ReferenceConfig::Waypoints { points: vec![at(2.0, 0.0, 0.0), at(2.0, 1.0, 0.0)], yaw_rad: 0.0 };
        assert!(back.validate().is_err_and(|e| e.to_string().contains("point 1")));
    }

    #[test]
    fn every_reference_has_consistent_derivatives() {
        check_derivatives(
            &ReferenceConfig::FigureEight {
                center_m: [0.0, 1.0, 2.0],
                amplitude_m: [2.0, 1.0],
                omega_rad_s: 0.7,
                yaw_rad: 0.0,
            },
            &[0.3, 4.0],
        );
        let step = ReferenceConfig::Step {
            from_m: [0.0; 3],
            to_m: [1.0, -2.0, 3.0],
            start_s: 1.0,
            duration_s: 2.0,
            yaw_rad: 0.0,
        };
        check_derivatives(&step, &[1.2, 2.0, 2.7]);
        // Ends: at rest at both sides, and continuous 4th derivative.
        assert_eq!(step.sample(0.5).pos_m, [0.0; 3]);
        assert_eq!(step.sample(3.5).pos_m, [1.0, -2.0, 3.0]);
        assert!(step.sample(1.0 + 1e-6).snap_mps4[0].abs() < 1e-3);
        let hover = ReferenceConfig::Hover { pos_m: [1.0, 2.0, 3.0], yaw_rad: 0.1 };
        assert_eq!(hover.sample(5.0).pos_m, [1.0, 2.0, 3.0]);
        assert_eq!(hover.sample(5.0).vel_mps, [0.0; 3]);
    }
}
