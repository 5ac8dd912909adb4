//! The quadrotor's equations of motion (the paper's Section 2).
//!
//! State layout: position and velocity in the inertial (world) frame, Z up; Euler angles
//! `η = (φ, θ, ψ)` (roll, pitch, yaw) in the xyz convention of the paper, i.e. the body-to-world
//! rotation `R = Rz(ψ) Ry(θ) Rx(φ)` whose third column is the thrust direction of eq (10); body
//! rates `ω = (p, q, r)`.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::PlantError;

/// Which equations of motion the plant integrates.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Model {
    /// The full rigid body (1)-(7): `I ω̇ + ω × Iω = τ + d_τ`, `η̇ = Ω_B ω`.
    #[default]
    Full,
    /// The paper's reduced model (10)-(11): `η̇ = ω` (Ω_B ≈ identity) with the gyroscopic
    /// coupling written in Euler rates.
    Reduced,
}

/// The optional rotor layer of eq (9). The paper gives no rotor parameters: these are the user's.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RotorParams {
    /// `l`, distance from each rotor to the centre of gravity, m.
    pub arm_length_m: f64,
    /// `c`, the force-to-moment factor: yaw moment per newton of rotor thrust, m.
    pub moment_per_thrust_m: f64,
    /// Smallest thrust one rotor can give, N (usually 0: rotors do not push down).
    #[serde(default)]
    pub min_rotor_thrust_n: f64,
    /// Largest thrust one rotor can give, N.
    pub max_rotor_thrust_n: f64,
}

impl RotorParams {
    /// Eq (9): the wrench `(F_z, τ_φ, τ_θ, τ_ψ)` produced by rotor thrusts `f`.
    pub fn wrench(&self, f: &[f64; 4]) -> Input {
        let (l, c) = (self.arm_length_m, self.moment_per_thrust_m);
        Input {
            thrust_n: f[0] + f[1] + f[2] + f[3],
            torque_body_nm: Vector3::new(l * (f[2] - f[0]), l * (f[1] - f[3]), c * (f[0] - f[1] + f[2] - f[3])),
        }
    }

    /// The inverse of eq (9): rotor thrusts that produce the commanded wrench exactly.
    pub fn rotor_thrusts_n(&self, u: &Input) -> [f64; 4] {
        let (l, c) = (self.arm_length_m, self.moment_per_thrust_m);
        let (fz, tx, ty, tz) = (u.thrust_n, u.torque_body_nm.x, u.torque_body_nm.y, u.torque_body_nm.z);
        // Solving (9) by hand: f1 + f3 = (F + τψ/c)/2, f3 − f1 = τφ/l, f2 − f4 = τθ/l.
        let odd = 0.5 * (fz + tz / c);
        let even = 0.5 * (fz - tz / c);
        [0.5 * (odd - tx / l), 0.5 * (even + ty / l), 0.5 * (odd + tx / l), 0.5 * (even - ty / l)]
    }

    /// The wrench the rotors really produce: each rotor's thrust clipped to its limits.
    pub fn saturate(&self, u: &Input) -> Input {
        let f = self.rotor_thrusts_n(u).map(|fi| fi.clamp(self.min_rotor_thrust_n, self.max_rotor_thrust_n));
        self.wrench(&f)
    }
}

/// A named vehicle: the scenario fills its parameters from the vehicle's preset where it leaves
/// them unset (the presets, with their sources, are `airframe/vehicles/*.toml`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Vehicle {
    /// The paper's: 1 kg, the inertia of a far bigger airframe, commanded by the wrench.
    #[default]
    Paper,
    /// RotorPy's AscTec Hummingbird (0.5 kg, rotors and motors, aerodynamics).
    Hummingbird,
    /// RotorPy's Bitcraze Crazyflie 2.0 (30 g).
    Crazyflie,
    /// A 5-inch FPV racing quad (0.6 kg, 2306 motors, 4S battery): the firmware-in-the-loop
    /// vehicle.
    Racer5,
}

/// Physical parameters of the vehicle and of its integration. Defaults are the paper's Section 4.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlantParams {
    /// The vehicle these parameters start from (its preset fills what the scenario leaves
    /// unset). Default: the paper's.
    pub vehicle: Option<Vehicle>,
    /// `m`, kg. Default 1.
    pub mass_kg: f64,
    /// `(I_x, I_y, I_z)`, the diagonal of the inertia matrix, kg·m² (N·m·s²). Default (0.62, 0.62, 1.24).
    pub inertia_kg_m2: [f64; 3],
    /// `g`, m/s². Default 9.81.
    pub gravity_mps2: f64,
    /// Full (1)-(7) or reduced (10)-(11) equations. Default full.
    pub model: Model,
    /// RK4 substeps per control period. Default 4 (0.25 ms at 1 kHz).
    pub substeps: u32,
    /// Rotor layer (9); off unless given.
    pub rotor: Option<RotorParams>,
    /// Rotors with motors ([`crate::rotors`]): the wrench command is allocated to rotor speeds,
    /// the motors lag toward them and the rotors' wrench drives the body. Off unless given.
    pub rotors: Option<crate::rotors::RotorsParams>,
    /// Aerodynamic drag from the airspeed (how wind velocity becomes force). Default none: the
    /// paper's model has no drag, its wind is a force.
    pub drag: DragParams,
    /// The ground at `z = 0` (`[plant.ground]`): off unless given.
    pub ground: Option<Ground>,
    /// The battery ([`crate::battery`], `[plant.battery]`; with rotors only): off unless given.
    pub battery: Option<crate::battery::BatteryParams>,
}

/// The ground plane `z = 0`, as RotorPy models it (`Multirotor._on_ground`,
/// `_handle_vehicle_on_ground`): below `contact_height_m` the vehicle is on the ground; there a
/// normal force cancels any net downward force, and after every control period it stands on the
/// plane (`z = 0`, no downward speed), level (roll and pitch zero, its yaw kept, no body rates),
/// its horizontal speed scaled by `1 − friction_beta` (friction). So it cannot sink or bounce,
/// and at rest it neither drifts nor spins; it takes off when the thrust exceeds its weight.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Ground {
    /// Height under which the vehicle is on the ground, m. Default 0.001 (RotorPy's).
    pub contact_height_m: f64,
    /// The share of the horizontal speed lost each control period on the ground, in [0.1, 0.5]
    /// (RotorPy clamps it so). Default 0.3 (RotorPy's).
    pub friction_beta: f64,
    /// Static friction holds a landed vehicle's heading: one that was on the ground at the
    /// start of a control period as well keeps that period's starting yaw. RotorPy has no such
    /// term (a yaw moment turns its landed vehicle a little every period); `false` is its model
    /// exactly. Default true.
    pub hold_heading: bool,
    /// Whether a rising vehicle under `contact_height_m` is still held on the ground. RotorPy
    /// holds it (true is its model exactly): then it leaves only once one period's climb passes
    /// `contact_height_m`, so the climb speed it leaves with grows with the tick rate (1 m/s at
    /// 1 kHz, 8 m/s at 8 kHz: a launch). Default false: the ground pushes, never pulls, and a
    /// vehicle whose thrust lifts it leaves at once.
    pub hold_rising: bool,
}

impl Default for Ground {
    fn default() -> Self {
        Self { contact_height_m: 0.001, friction_beta: 0.3, hold_heading: true, hold_rising: false }
    }
}

impl Ground {
    /// `acc_world`, the free body's acceleration, with the ground's push: a vehicle on the ground
    /// that the other forces press into it accelerates no further down (its accelerometer then
    /// reads the ground's reaction, `+g` at rest).
    pub fn react(&self, x: &State, acc_world: &mut Vector3<f64>) {
        if x.pos_world_m.z <= self.contact_height_m && x.vel_world_mps.z <= 0.0 && acc_world.z < 0.0 {
            acc_world.z = 0.0;
        }
    }

    /// The vehicle after a control period on the ground (see [`Ground`]); untouched in the air.
    /// With [`Ground::hold_heading`], a vehicle that was on the ground at the period's start
    /// (`before`) as well keeps the heading it had then.
    pub fn settle(&self, x: &mut State, before: &State) {
        let rising = !self.hold_rising && x.vel_world_mps.z > 0.0 && x.pos_world_m.z >= 0.0;
        if x.pos_world_m.z > self.contact_height_m || rising {
            return;
        }
        if self.hold_heading && before.pos_world_m.z <= self.contact_height_m {
            x.euler_rad.z = before.euler_rad.z;
        }
        x.pos_world_m.z = 0.0;
        x.vel_world_mps.z = x.vel_world_mps.z.max(0.0);
        x.vel_world_mps.x *= 1.0 - self.friction_beta;
        x.vel_world_mps.y *= 1.0 - self.friction_beta;
        x.omega_body_rad_s = Vector3::zeros();
        x.euler_rad.x = 0.0;
        x.euler_rad.y = 0.0;
    }
}

/// Drag on the airframe from the velocity relative to the air, `v_rel = ξ̇ − v_wind`, per world
/// axis: `F_i = −(c_lin,i + c_quad,i |v_rel|) v_rel,i`. The linear part stands for rotor
/// (induced) drag, which dominates at low speed; the quadratic part for the body's form drag.
/// Axes are the world's (the airframe is treated as the same from every side, so attitude does
/// not enter): good for the small tilts of tracking flight.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DragParams {
    /// `c_lin`, N·s/m per axis. Default 0.
    pub linear_n_s_per_m: [f64; 3],
    /// `c_quad`, N·s²/m² per axis. Default 0.
    pub quadratic_n_s2_per_m2: [f64; 3],
}

impl DragParams {
    /// Whether any coefficient is non-zero.
    pub fn is_active(&self) -> bool {
        self.linear_n_s_per_m.iter().chain(&self.quadratic_n_s2_per_m2).any(|c| *c != 0.0)
    }

    /// The drag force for the velocity `v_rel_mps` relative to the air, world frame, N.
    pub fn force_n(&self, v_rel_mps: &Vector3<f64>) -> Vector3<f64> {
        let speed = v_rel_mps.norm();
        Vector3::from_fn(|i, _| -(self.linear_n_s_per_m[i] + self.quadratic_n_s2_per_m2[i] * speed) * v_rel_mps[i])
    }
}

impl Default for PlantParams {
    fn default() -> Self {
        Self {
            vehicle: None,
            mass_kg: 1.0,
            inertia_kg_m2: [0.62, 0.62, 1.24],
            gravity_mps2: 9.81,
            model: Model::Full,
            substeps: 4,
            rotor: None,
            rotors: None,
            drag: DragParams::default(),
            ground: None,
            battery: None,
        }
    }
}

fn positive(field: &'static str, v: f64) -> Result<(), PlantError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(PlantError::Param { field, reason: format!("must be positive and finite, got {v}") })
    }
}

impl PlantParams {
    /// Checks every parameter; the error names the field.
    pub fn validate(&self) -> Result<(), PlantError> {
        positive("mass_kg", self.mass_kg)?;
        for i in self.inertia_kg_m2 {
            positive("inertia_kg_m2", i)?;
        }
        if !self.gravity_mps2.is_finite() || self.gravity_mps2 < 0.0 {
            return Err(PlantError::Param {
                field: "gravity_mps2",
                reason: format!("must be finite and not negative, got {}", self.gravity_mps2),
            });
        }
        if self.substeps == 0 {
            return Err(PlantError::Param { field: "substeps", reason: "must be at least 1".into() });
        }
        if !self
            .drag
            .linear_n_s_per_m
            .iter()
            .chain(&self.drag.quadratic_n_s2_per_m2)
            .all(|c| c.is_finite() && *c >= 0.0)
        {
            return Err(PlantError::Param {
                field: "drag",
                reason: "every coefficient must be finite and not negative".into(),
            });
        }
        self.validate_ground()?;
        for (field, v, (lo, hi)) in [
            ("mass_kg", self.mass_kg, MASS_KG),
            (
                "inertia_kg_m2",
                self.inertia_kg_m2[0].min(self.inertia_kg_m2[1]).min(self.inertia_kg_m2[2]),
                INERTIA_KG_M2,
            ),
            (
                "inertia_kg_m2",
                self.inertia_kg_m2[0].max(self.inertia_kg_m2[1]).max(self.inertia_kg_m2[2]),
                INERTIA_KG_M2,
            ),
        ] {
            if !(lo..=hi).contains(&v) {
                return Err(PlantError::Param {
                    field,
                    reason: format!("{v} is outside [{lo}, {hi}], the vehicles this model is meant for"),
                });
            }
        }
        self.validate_actuation()?;
        Ok(())
    }

    /// The ground's contact, if there is a ground.
    fn validate_ground(&self) -> Result<(), PlantError> {
        if let Some(g) = &self.ground {
            // The vehicle is on the ground under this height: a skid's, not a building's.
            if !(g.contact_height_m.is_finite() && (0.0..=MAX_CONTACT_HEIGHT_M).contains(&g.contact_height_m)) {
                return Err(PlantError::Param {
                    field: "ground.contact_height_m",
                    reason: format!("must lie in [0, {MAX_CONTACT_HEIGHT_M}] m, got {}", g.contact_height_m),
                });
            }
            if !(0.1..=0.5).contains(&g.friction_beta) {
                return Err(PlantError::Param {
                    field: "ground.friction_beta",
                    reason: format!("must lie in [0.1, 0.5] (RotorPy clamps it so), got {}", g.friction_beta),
                });
            }
        }
        Ok(())
    }

    /// What flies it: the rotor layer (9) or the rotors with motors, with their battery.
    fn validate_actuation(&self) -> Result<(), PlantError> {
        if let Some(r) = &self.rotors {
            if self.rotor.is_some() {
                return Err(PlantError::Param {
                    field: "rotors",
                    reason: "give either the rotor layer (9) `rotor` or rotors with motors `rotors`, not both".into(),
                });
            }
            crate::rotors::Rotors::new(r)?;
        }
        if let Some(b) = &self.battery {
            if self.rotors.is_none() {
                return Err(PlantError::Param {
                    field: "battery",
                    reason: "a battery powers rotors with motors: declare [plant.rotors] (or a plant.vehicle) too"
                        .into(),
                });
            }
            b.check().map_err(|(field, reason)| PlantError::Battery { field, reason })?;
            if let Some(r) = &self.rotors {
                b.check_against(r).map_err(|(field, reason)| PlantError::Battery { field, reason })?;
            }
        }
        if let Some(r) = &self.rotor {
            positive("rotor.arm_length_m", r.arm_length_m)?;
            positive("rotor.moment_per_thrust_m", r.moment_per_thrust_m)?;
            positive("rotor.max_rotor_thrust_n", r.max_rotor_thrust_n)?;
            if !(r.min_rotor_thrust_n.is_finite() && r.min_rotor_thrust_n < r.max_rotor_thrust_n) {
                return Err(PlantError::Param {
                    field: "rotor.min_rotor_thrust_n",
                    reason: "must be finite and below max_rotor_thrust_n".into(),
                });
            }
        }
        Ok(())
    }
}

/// The highest `plant.ground.contact_height_m`, m.
const MAX_CONTACT_HEIGHT_M: f64 = 0.05;
/// The masses this model is meant for, kg: a 1 g micro quad to a 1 t cargo one.
const MASS_KG: (f64, f64) = (1e-3, 1e3);
/// The principal inertias it is meant for, kg·m².
const INERTIA_KG_M2: (f64, f64) = (1e-9, 1e4);

/// The rigid-body state.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct State {
    /// `ξ = (x, y, z)`, world frame, m.
    pub pos_world_m: Vector3<f64>,
    /// `ξ̇`, world frame, m/s.
    pub vel_world_mps: Vector3<f64>,
    /// `η = (φ, θ, ψ)`, rad.
    pub euler_rad: Vector3<f64>,
    /// `ω = (p, q, r)`, body frame, rad/s. In the reduced model this equals `η̇`.
    pub omega_body_rad_s: Vector3<f64>,
}

/// The time derivative of a [`State`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StateDot {
    /// `ξ̇`, m/s.
    pub d_pos: Vector3<f64>,
    /// `ξ̈`, m/s².
    pub d_vel: Vector3<f64>,
    /// `η̇`, rad/s.
    pub d_euler: Vector3<f64>,
    /// `ω̇`, rad/s².
    pub d_omega: Vector3<f64>,
}

impl State {
    /// `x + h·ẋ`.
    #[inline]
    pub fn advanced(&self, dx: &StateDot, h: f64) -> State {
        State {
            pos_world_m: self.pos_world_m + dx.d_pos * h,
            vel_world_mps: self.vel_world_mps + dx.d_vel * h,
            euler_rad: self.euler_rad + dx.d_euler * h,
            omega_body_rad_s: self.omega_body_rad_s + dx.d_omega * h,
        }
    }

    /// The 12 numbers in the order pos, vel, euler, omega (for hashing and norms).
    pub fn to_array(&self) -> [f64; 12] {
        let mut a = [0.0; 12];
        a[0..3].copy_from_slice(self.pos_world_m.as_slice());
        a[3..6].copy_from_slice(self.vel_world_mps.as_slice());
        a[6..9].copy_from_slice(self.euler_rad.as_slice());
        a[9..12].copy_from_slice(self.omega_body_rad_s.as_slice());
        a
    }
}

impl StateDot {
    /// The RK4 slope `(k1 + 2k2 + 2k3 + k4)/6`.
    #[inline]
    pub fn combined(&self, k2: &StateDot, k3: &StateDot, k4: &StateDot) -> StateDot {
        let mix =
            |a: Vector3<f64>, b: Vector3<f64>, c: Vector3<f64>, d: Vector3<f64>| (a + 2.0 * b + 2.0 * c + d) / 6.0;
        StateDot {
            d_pos: mix(self.d_pos, k2.d_pos, k3.d_pos, k4.d_pos),
            d_vel: mix(self.d_vel, k2.d_vel, k3.d_vel, k4.d_vel),
            d_euler: mix(self.d_euler, k2.d_euler, k3.d_euler, k4.d_euler),
            d_omega: mix(self.d_omega, k2.d_omega, k3.d_omega, k4.d_omega),
        }
    }
}

/// The controls of eq (12): `u1 = F_z` and `(u2, u3, u4) = (τ_φ, τ_θ, τ_ψ)`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Input {
    /// `u1`, total thrust along body z, N.
    pub thrust_n: f64,
    /// `(u2, u3, u4)`, body torques, N·m.
    pub torque_body_nm: Vector3<f64>,
}

/// External disturbances held over one step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Disturbance {
    /// `d_F`, an inertial-frame force (the paper's wind), N.
    pub force_world_n: Vector3<f64>,
    /// `d_τ`, body torques, N·m.
    pub torque_body_nm: Vector3<f64>,
    /// Air velocity at `wind_ref_altitude_m`, world frame, m/s (acts through [`DragParams`]).
    pub wind_world_mps: Vector3<f64>,
    /// `∂v_wind/∂z`, 1/s: the air velocity at altitude `z` is
    /// `wind_world_mps + wind_shear_per_s (z − wind_ref_altitude_m)`.
    pub wind_shear_per_s: Vector3<f64>,
    /// The altitude where the air moves at `wind_world_mps`, m.
    pub wind_ref_altitude_m: f64,
}

pub use airframe::frames::{Trig, rotation, world_from_body};

/// The equations of motion: `ẋ = f(x, u, d)`.
pub fn derivative(params: &PlantParams, x: &State, u: &Input, d: &Disturbance) -> StateDot {
    derivative_with(params, x, u, d, &Trig::of(&x.euler_rad))
}

/// [`derivative`] with the attitude's sines and cosines given (`trig` must be
/// `Trig::of(&x.euler_rad)`): for a caller that has them already.
pub fn derivative_with(params: &PlantParams, x: &State, u: &Input, d: &Disturbance, trig: &Trig) -> StateDot {
    let m = params.mass_kg;
    let [ix, iy, iz] = params.inertia_kg_m2;
    let Trig([(sphi, cphi), (sth, cth), (spsi, cpsi)]) = *trig;
    // (10)-(11), translation: m ξ̈ = R (0, 0, u1)ᵀ − (0, 0, m g)ᵀ + d_F.
    let thrust_dir = Vector3::new(cpsi * sth * cphi + spsi * sphi, spsi * sth * cphi - cpsi * sphi, cphi * cth);
    let mut force = thrust_dir * u.thrust_n + d.force_world_n;
    if params.drag.is_active() {
        let air = d.wind_world_mps + d.wind_shear_per_s * (x.pos_world_m.z - d.wind_ref_altitude_m);
        force += params.drag.force_n(&(x.vel_world_mps - air));
    }
    let mut d_vel = force / m - Vector3::new(0.0, 0.0, params.gravity_mps2);
    if let Some(g) = &params.ground
        && x.pos_world_m.z <= g.contact_height_m
        && d_vel.z < 0.0
    {
        // On the ground, its normal force cancels whatever pushes down (RotorPy's `_s_dot_fn`).
        d_vel.z = 0.0;
    }
    let w = x.omega_body_rad_s;
    let tau = u.torque_body_nm + d.torque_body_nm;
    let (d_euler, d_omega) = match params.model {
        Model::Full => {
            // (2)-(3): η̇ = Ω_B ω.
            let d_euler = Vector3::from(lockstep::frames::euler_rates((sphi, cphi), sth / cth, cth, w.into()));
            // (1): I ω̇ = τ + d_τ − ω × Iω.
            let gyro = Vector3::new((iy - iz) * w.y * w.z, (iz - ix) * w.z * w.x, (ix - iy) * w.x * w.y);
            let d_omega = Vector3::new((tau.x + gyro.x) / ix, (tau.y + gyro.y) / iy, (tau.z + gyro.z) / iz);
            (d_euler, d_omega)
        }
        Model::Reduced => {
            // (11) with ω standing for η̇: I_x φ̈ = (I_y − I_z) θ̇ ψ̇ + u2 + d_φ, and so on.
            let d_omega = Vector3::new(
                ((iy - iz) * w.y * w.z + tau.x) / ix,
                ((iz - ix) * w.x * w.z + tau.y) / iy,
                ((ix - iy) * w.x * w.y + tau.z) / iz,
            );
            (w, d_omega)
        }
    };
    StateDot { d_pos: x.vel_world_mps, d_vel, d_euler, d_omega }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drag_opposes_the_airspeed_and_wind_pushes_a_still_vehicle() {
        let drag = DragParams { linear_n_s_per_m: [0.3, 0.3, 0.5], quadratic_n_s2_per_m2: [0.02; 3] };
        let params = PlantParams { drag, ..PlantParams::default() };
        let hover = Input { thrust_n: 9.81, ..Default::default() };
        let x = State::default();
        // Still air, still vehicle: no drag. A 5 m/s wind along x pushes with 0.3·5 + 0.02·25 N.
        assert_eq!(derivative(&params, &x, &hover, &Disturbance::default()).d_vel.norm(), 0.0);
        let wind = Disturbance { wind_world_mps: Vector3::new(5.0, 0.0, 0.0), ..Default::default() };
        let a = derivative(&params, &x, &hover, &wind).d_vel;
        assert!((a.x - (0.3 * 5.0 + 0.02 * 25.0)).abs() < 1e-12 && a.y == 0.0, "{a}");
        // Moving with the air: no drag. Shear: at 2 m above the reference altitude the air moves
        // 2 · 0.5 m/s faster.
        let moving = State { vel_world_mps: Vector3::new(5.0, 0.0, 0.0), ..State::default() };
        assert!(derivative(&params, &moving, &hover, &wind).d_vel.norm() < 1e-12);
        let sheared = Disturbance {
            wind_shear_per_s: Vector3::new(0.5, 0.0, 0.0),
            wind_ref_altitude_m: -2.0,
            ..Disturbance::default()
        };
        let a = derivative(&params, &x, &hover, &sheared).d_vel;
        assert!((a.x - (0.3 * 1.0 + 0.02 * 1.0)).abs() < 1e-12, "{a}");
    }

    #[test]
    fn rotation_is_orthonormal_and_matches_thrust_direction() {
        let e = Vector3::new(0.3, -0.4, 1.1);
        let r = world_from_body(&e);
        assert!((r.transpose() * r - nalgebra::Matrix3::identity()).norm() < 1e-12);
        assert!((r.determinant() - 1.0).abs() < 1e-12);
        let rot = nalgebra::Rotation3::from_euler_angles(e.x, e.y, e.z);
        assert!((rot.matrix() - r).norm() < 1e-12);
    }
}
