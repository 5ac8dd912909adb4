//! The contract's angle conventions, and the kinematics every role computes the same way.
//!
//! Every `euler_rad` on the wire is `(φ, θ, ψ)`, roll-pitch-yaw of `R = Rz(ψ) Ry(θ) Rx(φ)`
//! (body to world), and every `omega_body_rad_s` the body rates `ω = (p, q, r)`. These live in
//! the contract so that the plant, the estimators and the controllers (and any component
//! swapped in) share one formula each.

/// An angle in `(−π, π]`.
pub fn wrap_pi(a: f64) -> f64 {
    let w = (a + core::f64::consts::PI).rem_euclid(core::f64::consts::TAU) - core::f64::consts::PI;
    if w == -core::f64::consts::PI { core::f64::consts::PI } else { w }
}

/// The tilt of the thrust axis (body z) from the vertical, `acos(cos φ cos θ)`, rad.
pub fn tilt_rad(euler_rad: &[f64; 3]) -> f64 {
    (euler_rad[0].cos() * euler_rad[1].cos()).clamp(-1.0, 1.0).acos()
}

/// The quaternion `(x, y, z, w)` of `R = Rz(ψ) Ry(θ) Rx(φ)`, body to world (the recordings'
/// poses, a firmware's attitude).
pub fn quaternion_xyzw(euler_rad: [f64; 3]) -> [f64; 4] {
    let [roll, pitch, yaw] = euler_rad;
    let (sr, cr) = (0.5 * roll).sin_cos();
    let (sp, cp) = (0.5 * pitch).sin_cos();
    let (sy, cy) = (0.5 * yaw).sin_cos();
    [sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy]
}

/// The Euler-angle rates of body rates, `η̇ = W(η) ω` (the paper's (2)-(3), `Ω_B`), from
/// `(sin φ, cos φ)`, `tan θ` and `cos θ`. The caller gives the trigonometric values because
/// the callers compute `tan θ` differently (`sin θ / cos θ` in the plant, `tan` in the
/// model-based law) and each keeps its own bits.
pub fn euler_rates((sin_phi, cos_phi): (f64, f64), tan_theta: f64, cos_theta: f64, [p, q, r]: [f64; 3]) -> [f64; 3] {
    [
        p + sin_phi * tan_theta * q + cos_phi * tan_theta * r,
        cos_phi * q - sin_phi * r,
        (sin_phi * q + cos_phi * r) / cos_theta,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn angles_wrap_into_the_half_open_interval() {
        use core::f64::consts::PI;
        assert_eq!(wrap_pi(0.5), 0.5);
        assert_eq!(wrap_pi(-PI), PI);
        assert!((wrap_pi(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert!((wrap_pi(-7.0) - (-7.0 + 2.0 * PI)).abs() < 1e-12);
    }

    #[test]
    fn level_the_euler_rates_are_the_body_rates_and_a_pure_yaw_rate_tilted_splits() {
        assert_eq!(euler_rates((0.0, 1.0), 0.0, 1.0, [0.1, 0.2, 0.3]), [0.1, 0.2, 0.3]);
        // Rolled by φ: a body yaw rate r shows as ψ̇ = r cos φ / cos θ and θ̇ = −r sin φ.
        let phi: f64 = 0.4;
        let w = euler_rates(phi.sin_cos(), 0.0, 1.0, [0.0, 0.0, 1.0]);
        assert!((w[1] + phi.sin()).abs() < 1e-15 && (w[2] - phi.cos()).abs() < 1e-15, "{w:?}");
    }
}
