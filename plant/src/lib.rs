//! The quadrotor: a 6-DOF rigid body driven by thrust and three torques.
//!
//! - [`model`]: the full nonlinear model of eqs (1)-(7) and the reduced model (10)-(11), as pure
//!   `derivative(state, input, disturbance) -> StateDot` functions, and the optional rotor layer of
//!   eq (9).
//! - [`Plant`]: the state plus a fixed-step RK4 integrator with a configurable number of substeps
//!   per control period; what the plant process and the in-process loop both run.
//! - [`node`]: the thin process wrapper on the lockstep runtime.
//! - [`rotors`]: rotors and motors as flight software meets them (thrust and drag moment per
//!   rotor, motor lag, speed limits, the allocation with its saturation policy); not yet in the
//!   integration: the first layer of the vehicle issue.
//!
//! ```
//! use plant::{Plant, PlantParams, Input, Disturbance, State};
//! let params = PlantParams::default();
//! let hover = Input { thrust_n: params.mass_kg * params.gravity_mps2, ..Input::default() };
//! let mut plant = Plant::new(params, State::default()).unwrap();
//! plant.step(&hover, &Disturbance::default(), 1e-3);
//! assert!(plant.state().pos_world_m.norm() < 1e-12);
//! ```
#![warn(missing_docs)]

pub mod model;
pub mod node;
pub mod rotors;
pub mod sensors;

pub use model::{Disturbance, DragParams, Input, Model, PlantParams, RotorParams, State, StateDot};
pub use node::InitialState;

/// Why a plant cannot be built.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PlantError {
    /// A physical parameter is out of range.
    #[error("plant.{field}: {reason}")]
    Param {
        /// The offending field, relative to `[plant]`.
        field: &'static str,
        /// What is wrong and what is allowed.
        reason: String,
    },
}

/// The simulated vehicle: parameters, current state, fixed-step RK4.
#[derive(Clone, Debug)]
pub struct Plant {
    params: PlantParams,
    state: State,
    /// Where [`lockstep::PlantRole::reset`] puts it back.
    initial: State,
    /// The input actually applied during the last step, after the rotor layer.
    applied: Input,
    /// The disturbance of the last step (what the accelerometer feels at the step's end).
    disturbance: Disturbance,
    /// What the plant measures of itself.
    sensors: sensors::Sensors,
}

impl Plant {
    /// A plant at `initial` state; parameters are validated.
    pub fn new(params: PlantParams, initial: State) -> Result<Self, PlantError> {
        params.validate()?;
        Ok(Self {
            params,
            state: initial,
            initial,
            applied: Input::default(),
            disturbance: Disturbance::default(),
            sensors: sensors::Sensors::exact(),
        })
    }

    /// The same plant measuring itself with `sensors` (the paper's exact ones by default).
    pub fn with_sensors(mut self, sensors: sensors::Sensors) -> Self {
        self.sensors = sensors;
        self
    }

    /// `ξ̈` now, under the last step's input and disturbance (the wind included), world frame.
    pub fn acceleration_world_mps2(&self) -> nalgebra::Vector3<f64> {
        model::derivative(&self.params, &self.state, &self.applied, &self.disturbance).d_vel
    }

    /// What the sensors see now, given `acc_world` ([`Plant::acceleration_world_mps2`]): the true
    /// position, yaw and body rates, and the specific force (everything but gravity: thrust,
    /// drag, the wind) in the body frame.
    pub fn sensed_truth(&self, acc_world: &nalgebra::Vector3<f64>) -> sensors::Truth {
        let x = &self.state;
        let gravity = nalgebra::Vector3::new(0.0, 0.0, self.params.gravity_mps2);
        let r = model::world_from_body(&x.euler_rad);
        sensors::Truth {
            pos_world_m: x.pos_world_m,
            yaw_rad: x.euler_rad.z,
            omega_body_rad_s: x.omega_body_rad_s,
            specific_force_body_mps2: r.transpose() * (acc_world + gravity),
        }
    }

    /// The parameters in use.
    pub fn params(&self) -> &PlantParams {
        &self.params
    }

    /// The current true state.
    pub fn state(&self) -> &State {
        &self.state
    }

    /// The input applied over the last step (after rotor saturation, if the rotor layer is on).
    pub fn applied(&self) -> &Input {
        &self.applied
    }

    /// Integrates one control period `period_s` with the input and disturbance held constant
    /// (zero-order hold), in `params.substeps` RK4 substeps.
    pub fn step(&mut self, input: &Input, disturbance: &Disturbance, period_s: f64) {
        let applied = match &self.params.rotor {
            Some(rotor) => rotor.saturate(input),
            None => *input,
        };
        let h = period_s / f64::from(self.params.substeps);
        for _ in 0..self.params.substeps {
            self.state = rk4_step(&self.params, &self.state, &applied, disturbance, h);
        }
        self.applied = applied;
        self.disturbance = *disturbance;
    }
}

/// One classical fourth-order Runge-Kutta step of size `h_s`; pure, so it is testable alone.
pub fn rk4_step(params: &PlantParams, x: &State, u: &Input, d: &Disturbance, h_s: f64) -> State {
    let k1 = model::derivative(params, x, u, d);
    let k2 = model::derivative(params, &x.advanced(&k1, 0.5 * h_s), u, d);
    let k3 = model::derivative(params, &x.advanced(&k2, 0.5 * h_s), u, d);
    let k4 = model::derivative(params, &x.advanced(&k3, h_s), u, d);
    let slope = k1.combined(&k2, &k3, &k4);
    x.advanced(&slope, h_s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    fn tumbling() -> State {
        State {
            pos_world_m: Vector3::new(0.1, -0.2, 5.0),
            vel_world_mps: Vector3::new(1.0, 0.5, 2.0),
            euler_rad: Vector3::new(0.2, -0.1, 0.3),
            omega_body_rad_s: Vector3::new(1.5, -0.7, 2.0),
        }
    }

    fn energy_j(p: &PlantParams, x: &State) -> f64 {
        let i = Vector3::from(p.inertia_kg_m2);
        0.5 * p.mass_kg * x.vel_world_mps.norm_squared()
            + p.mass_kg * p.gravity_mps2 * x.pos_world_m.z
            + 0.5 * x.omega_body_rad_s.component_mul(&i).dot(&x.omega_body_rad_s)
    }

    fn momentum_world(p: &PlantParams, x: &State) -> Vector3<f64> {
        let i = Vector3::from(p.inertia_kg_m2);
        model::world_from_body(&x.euler_rad) * x.omega_body_rad_s.component_mul(&i)
    }

    #[test]
    fn free_fall_and_free_rotation_conserve_energy_and_angular_momentum() {
        // Asymmetric inertia, so the gyroscopic term ω × Iω is exercised.
        let params = PlantParams { inertia_kg_m2: [0.62, 0.8, 1.24], substeps: 10, ..Default::default() };
        let mut plant = Plant::new(params.clone(), tumbling()).expect("valid");
        let (e0, l0) = (energy_j(&params, plant.state()), momentum_world(&params, plant.state()));
        for _ in 0..1000 {
            plant.step(&Input::default(), &Disturbance::default(), 1e-3);
        }
        let x = plant.state();
        assert!((energy_j(&params, x) - e0).abs() < 1e-9 * e0.abs().max(1.0));
        assert!((momentum_world(&params, x) - l0).norm() < 1e-9);
        // Ballistic translation: exact for RK4 (a quadratic in time).
        let t = 1.0;
        let expect_z = 5.0 + 2.0 * t - 0.5 * params.gravity_mps2 * t * t;
        assert!((x.pos_world_m.z - expect_z).abs() < 1e-9);
    }

    #[test]
    fn rk4_converges_at_fourth_order() {
        let params = PlantParams::default();
        let u = Input { thrust_n: 11.0, torque_body_nm: Vector3::new(0.05, -0.03, 0.02) };
        let d = Disturbance { force_world_n: Vector3::new(0.5, -0.2, 0.0), ..Default::default() };
        let integrate = |steps: usize| {
            let mut x = tumbling();
            let h = 1.0 / steps as f64;
            for _ in 0..steps {
                x = rk4_step(&params, &x, &u, &d, h);
            }
            x
        };
        let truth = integrate(20_000);
        let err =
            |x: State| (x.to_array().iter().zip(truth.to_array()).map(|(a, b)| (a - b).powi(2))).sum::<f64>().sqrt();
        let (e1, e2) = (err(integrate(50)), err(integrate(100)));
        let order = (e1 / e2).log2();
        assert!((3.8..4.3).contains(&order), "observed order {order} ({e1} / {e2})");
    }

    #[test]
    fn hover_thrust_balances_gravity_and_tilt_accelerates_as_eq_10() {
        let params = PlantParams::default();
        let weight = params.mass_kg * params.gravity_mps2;
        let x = State { euler_rad: Vector3::new(0.0, 0.1, 0.0), ..Default::default() };
        let dx =
            model::derivative(&params, &x, &Input { thrust_n: weight, ..Default::default() }, &Disturbance::default());
        // (10): m ẍ = (cψ sθ cφ + sψ sφ) u1, m z̈ = −mg + cφ cθ u1.
        assert!((dx.d_vel.x - 0.1f64.sin() * weight / params.mass_kg).abs() < 1e-12);
        assert!((dx.d_vel.z - (0.1f64.cos() - 1.0) * params.gravity_mps2).abs() < 1e-12);
        // Positive roll pushes towards −y, as in (13).
        let x = State { euler_rad: Vector3::new(0.1, 0.0, 0.0), ..Default::default() };
        let dx =
            model::derivative(&params, &x, &Input { thrust_n: weight, ..Default::default() }, &Disturbance::default());
        assert!(dx.d_vel.y < 0.0);
    }

    #[test]
    fn reduced_model_matches_full_model_near_hover() {
        let full = PlantParams::default();
        let reduced = PlantParams { model: Model::Reduced, ..Default::default() };
        let x = State {
            euler_rad: Vector3::new(1e-3, -2e-3, 1e-3),
            omega_body_rad_s: Vector3::new(1e-3, 1e-3, -1e-3),
            ..Default::default()
        };
        let u = Input { thrust_n: 9.81, torque_body_nm: Vector3::new(0.01, 0.02, -0.01) };
        let a = model::derivative(&full, &x, &u, &Disturbance::default());
        let b = model::derivative(&reduced, &x, &u, &Disturbance::default());
        assert!((a.d_omega - b.d_omega).norm() < 1e-5);
        assert!((a.d_euler - b.d_euler).norm() < 1e-5);
        assert!((a.d_vel - b.d_vel).norm() < 1e-12);
    }

    #[test]
    fn rotor_layer_is_the_inverse_of_eq_9_and_clips_each_rotor() {
        let rotor = RotorParams {
            arm_length_m: 0.25,
            moment_per_thrust_m: 0.02,
            min_rotor_thrust_n: 0.0,
            max_rotor_thrust_n: 4.0,
        };
        let u = Input { thrust_n: 10.0, torque_body_nm: Vector3::new(0.1, -0.05, 0.01) };
        let f = rotor.rotor_thrusts_n(&u);
        assert!(f.iter().all(|fi| (0.0..=4.0).contains(fi)));
        let back = rotor.wrench(&f);
        assert!((back.thrust_n - u.thrust_n).abs() < 1e-12);
        assert!((back.torque_body_nm - u.torque_body_nm).norm() < 1e-12);
        // Asking more than four rotors can give saturates every rotor at its maximum.
        let clipped = rotor.saturate(&Input { thrust_n: 100.0, ..Default::default() });
        assert!((clipped.thrust_n - 16.0).abs() < 1e-12);
    }

    #[test]
    fn bad_parameters_name_the_field() {
        let p = PlantParams { mass_kg: -1.0, ..Default::default() };
        assert!(matches!(Plant::new(p, State::default()), Err(PlantError::Param { field: "mass_kg", .. })));
        let p = PlantParams { substeps: 0, ..Default::default() };
        assert!(matches!(Plant::new(p, State::default()), Err(PlantError::Param { field: "substeps", .. })));
    }
}
