//! The rotation between the body and the world (`docs/frames.md`): `R = Rz(ψ) Ry(θ) Rx(φ)`, body
//! to world, written once for every role (the plant's equations (1), the inner loops' attitude
//! error, the recordings' pose).

use nalgebra::{Matrix3, Vector3};

/// The sines and cosines of `(φ, θ, ψ)`: `(sin, cos)` of each, computed once where the
/// rotation and the equations of motion both need them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Trig(pub [(f64, f64); 3]);

impl Trig {
    /// Of these angles.
    #[inline]
    pub fn of(euler_rad: &Vector3<f64>) -> Self {
        Self([euler_rad.x.sin_cos(), euler_rad.y.sin_cos(), euler_rad.z.sin_cos()])
    }
}

/// `R = Rz(ψ) Ry(θ) Rx(φ)`, body to world; its third column is the thrust direction of (10).
pub fn world_from_body(euler_rad: &Vector3<f64>) -> Matrix3<f64> {
    rotation(&Trig::of(euler_rad))
}

/// [`world_from_body`] from the angles' sines and cosines.
pub fn rotation(&Trig([(sphi, cphi), (sth, cth), (spsi, cpsi)]): &Trig) -> Matrix3<f64> {
    Matrix3::new(
        cpsi * cth,
        cpsi * sth * sphi - spsi * cphi,
        cpsi * sth * cphi + spsi * sphi,
        spsi * cth,
        spsi * sth * sphi + cpsi * cphi,
        spsi * sth * cphi - cpsi * sphi,
        -sth,
        cth * sphi,
        cth * cphi,
    )
}
