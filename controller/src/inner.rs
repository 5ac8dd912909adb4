//! The built-in inner loops, for an outer-loop author who would rather not write a mixer: from
//! collective thrust and body rates, or collective thrust and an attitude, to each rotor's
//! speed (the [`level::ROTOR_SPEEDS`] command).
//!
//! - Rates: `M = I K_ω (ω_d − ω) + ω × I ω` (a proportional rate loop with the gyroscopic term
//!   cancelled).
//! - Attitude: the geometric loop of Lee, Leok and McClamroch (2010), as RotorPy's `SE3Control`
//!   closes it: `e_R = ½ (R_dᵀ R − Rᵀ R_d)^∨`, `M = I (−K_R e_R − K_ω (ω − ω_d)) + ω × I ω`.
//! - The mixer: the wrench `(T, M)` to rotor speeds by the allocation of
//!   [`airframe::rotors::Rotors::allocate`], the same right inverse and priority policy (yaw given
//!   up first, then roll and pitch, the thrust kept) the plant applies to a wrench command, on
//!   the controller's own model of the rotors (which may differ from the vehicle's).
//!
//! Python has the same two loops (`quadbench.inner`), checked against these in the test suite.

use airframe::rotors::{Allocation, Rotors, RotorsError, RotorsParams};
use lockstep::samples::{CommandSample, MAX_ROTORS, level};
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// The inner loops' tuning and the model they mix for (`[controller.inner]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InnerParams {
    /// `(I_x, I_y, I_z)` the loops assume, kg·m². Default: RotorPy's Hummingbird.
    pub inertia_kg_m2: [f64; 3],
    /// `K_R`, attitude gains about body x, y, z, 1/s² (they multiply the inertia).
    /// Default 544 each: RotorPy's Hummingbird `kp_att`.
    pub attitude_gain_per_s2: [f64; 3],
    /// `K_ω`, rate gains, 1/s. Default 46.64 each: the Hummingbird's `kd_att`.
    pub rate_gain_per_s: [f64; 3],
    /// The rotors the mixer allocates to. Default: the Hummingbird's.
    pub rotors: RotorsParams,
}

impl Default for InnerParams {
    fn default() -> Self {
        Self {
            // The model the inner loops mix for: the Hummingbird's, from its preset file.
            inertia_kg_m2: airframe::presets::hummingbird_numbers("plant.inertia_kg_m2"),
            attitude_gain_per_s2: [544.0, 544.0, 544.0],
            rate_gain_per_s: [46.64, 46.64, 46.64],
            rotors: RotorsParams::default(),
        }
    }
}

/// The inner loops with their mixer.
#[derive(Clone, Debug)]
pub struct InnerLoop {
    inertia: Vector3<f64>,
    k_r: Vector3<f64>,
    k_w: Vector3<f64>,
    rotors: Rotors,
}

/// `R(φ, θ, ψ)`, body to world, as the plant's equations (1) have it.
pub fn rotation(euler_rad: &Vector3<f64>) -> Matrix3<f64> {
    airframe::frames::world_from_body(euler_rad)
}

impl InnerLoop {
    /// The loops of `p`; a mixer model that cannot be is refused by its key.
    pub fn new(p: &InnerParams) -> Result<Self, RotorsError> {
        Ok(Self {
            inertia: Vector3::from(p.inertia_kg_m2),
            k_r: Vector3::from(p.attitude_gain_per_s2),
            k_w: Vector3::from(p.rate_gain_per_s),
            rotors: Rotors::new(&p.rotors)?,
        })
    }

    /// Rotor speeds for `thrust_n` and the body rates `rates_rad_s` when the body turns at `omega`.
    pub fn rates(&self, thrust_n: f64, rates_rad_s: &Vector3<f64>, omega: &Vector3<f64>) -> Allocation {
        let i_w = self.inertia.component_mul(omega);
        let moment = self.inertia.component_mul(&self.k_w.component_mul(&(rates_rad_s - omega))) + omega.cross(&i_w);
        self.mix(thrust_n, &moment)
    }

    /// Rotor speeds for `thrust_n` and the attitude `r_des` (body to world) when the body is at
    /// `r` turning at `omega`; `rates_ff` the desired body rates (zero to hold the attitude).
    pub fn attitude(
        &self,
        thrust_n: f64,
        r_des: &Matrix3<f64>,
        r: &Matrix3<f64>,
        omega: &Vector3<f64>,
        rates_ff: &Vector3<f64>,
    ) -> Allocation {
        let e = 0.5 * (r_des.transpose() * r - r.transpose() * r_des);
        let e_r = Vector3::new(e[(2, 1)], e[(0, 2)], e[(1, 0)]);
        let e_w = omega - rates_ff;
        let i_w = self.inertia.component_mul(omega);
        let moment = self.inertia.component_mul(&(-self.k_r.component_mul(&e_r) - self.k_w.component_mul(&e_w)))
            + omega.cross(&i_w);
        self.mix(thrust_n, &moment)
    }

    fn mix(&self, thrust_n: f64, moment: &Vector3<f64>) -> Allocation {
        self.rotors.allocate([thrust_n, moment.x, moment.y, moment.z])
    }

    /// The command sample of an allocation: rotor speeds, with the wrench they achieve in
    /// `thrust_n`/`torque_nm` (and, raw, what was asked) for the recordings.
    pub fn command(&self, tick: u64, status: u32, asked: [f64; 4], allocation: &Allocation) -> CommandSample {
        let rotor_cmd: [f64; MAX_ROTORS] = allocation.speeds_rad_s;
        let a = allocation.achieved;
        CommandSample {
            tick,
            status,
            level: level::ROTOR_SPEEDS,
            thrust_n: a[0],
            torque_nm: [a[1], a[2], a[3]],
            raw_thrust_n: asked[0],
            raw_torque_nm: [asked[1], asked[2], asked[3]],
            rotor_cmd,
            ..CommandSample::default()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn inner() -> InnerLoop {
        InnerLoop::new(&InnerParams::default()).expect("valid")
    }

    #[test]
    fn at_the_desired_rates_and_attitude_only_the_gyroscopic_moment_remains() {
        let l = inner();
        let w = Vector3::new(0.3, -0.2, 0.5);
        let a = l.rates(4.9, &w, &w);
        let i = Vector3::new(3.65e-3, 3.68e-3, 7.03e-3);
        let gyro = w.cross(&i.component_mul(&w));
        let achieved = Vector3::new(a.achieved[1], a.achieved[2], a.achieved[3]);
        assert!((achieved - gyro).norm() < 1e-12, "{achieved} against {gyro}");
        assert!((a.achieved[0] - 4.9).abs() < 1e-12);
        let r = rotation(&Vector3::new(0.1, 0.2, 0.3));
        let b = l.attitude(4.9, &r, &r, &w, &w);
        assert!((Vector3::new(b.achieved[1], b.achieved[2], b.achieved[3]) - gyro).norm() < 1e-12);
    }

    #[test]
    fn a_rate_error_gives_the_moment_of_the_gain_and_an_attitude_error_turns_toward_it() {
        let l = inner();
        let a = l.rates(4.9, &Vector3::new(1.0, 0.0, 0.0), &Vector3::zeros());
        // M_x = I_x K_ω (1 − 0).
        assert!((a.achieved[1] - 3.65e-3 * 46.64).abs() < 1e-12, "{:?}", a.achieved);
        assert!(a.achieved[2].abs() < 1e-12 && a.achieved[3].abs() < 1e-12);
        // Level, asked to roll right 0.1 rad: a positive roll moment, e_R = (−sin 0.1, 0, 0).
        let des = rotation(&Vector3::new(0.1, 0.0, 0.0));
        let b = l.attitude(4.9, &des, &Matrix3::identity(), &Vector3::zeros(), &Vector3::zeros());
        assert!((b.achieved[1] - 3.65e-3 * 544.0 * 0.1f64.sin()).abs() < 1e-12, "{:?}", b.achieved);
    }

    #[test]
    fn the_command_carries_the_rotor_speeds_and_the_wrench_they_make() {
        let l = inner();
        let a = l.rates(4.9, &Vector3::zeros(), &Vector3::zeros());
        let c = l.command(7, 0, [4.9, 0.0, 0.0, 0.0], &a);
        assert_eq!((c.tick, c.level), (7, level::ROTOR_SPEEDS));
        let hover = (4.9 / 4.0 / 5.57e-6f64).sqrt();
        assert!(c.rotor_cmd[..4].iter().all(|w| (w - hover).abs() < 1e-9), "{:?}", c.rotor_cmd);
        assert!(c.rotor_cmd[4..].iter().all(|w| *w == 0.0));
    }
}
