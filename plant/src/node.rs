//! The plant on the wire: [`Plant`] behind the [`PlantRole`] trait.

use lockstep::samples::{CommandSample, MeasurementSample, StateSample};
use lockstep::{Params, ParamsError, PlantRole, PlantTick};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::{Disturbance, Input, Plant, PlantParams, State, model};

/// The vehicle's state at `t = 0` (the `initial` key of the plant's parameter table).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InitialState {
    /// m, world frame.
    pub pos_world_m: [f64; 3],
    /// m/s, world frame.
    pub vel_world_mps: [f64; 3],
    /// `(φ, θ, ψ)`, rad.
    pub euler_rad: [f64; 3],
    /// body rates, rad/s.
    pub omega_body_rad_s: [f64; 3],
}

impl InitialState {
    /// As the plant's state type.
    pub fn state(&self) -> State {
        State {
            pos_world_m: Vector3::from(self.pos_world_m),
            vel_world_mps: Vector3::from(self.vel_world_mps),
            euler_rad: Vector3::from(self.euler_rad),
            omega_body_rad_s: Vector3::from(self.omega_body_rad_s),
        }
    }
}

/// The key of the plant's parameter table that holds its [`InitialState`]; the rest is
/// [`PlantParams`].
pub const INITIAL_KEY: &str = "initial";

impl PlantRole for Plant {
    fn from_params(params: &Params) -> Result<Self, ParamsError> {
        let mut table = params.table().clone();
        let initial: InitialState = match table.remove(INITIAL_KEY) {
            None => InitialState::default(),
            Some(v) => v.try_into().map_err(|e| ParamsError::Invalid(format!("{INITIAL_KEY}: {e}")))?,
        };
        let plant: PlantParams = Params::new(table).parse()?;
        Plant::new(plant, initial.state()).map_err(|e| ParamsError::Invalid(e.to_string()))
    }

    fn reset(&mut self) {
        self.state = self.initial;
        self.applied = Input::default();
    }

    fn output(&mut self, tick: &PlantTick) -> (StateSample, MeasurementSample) {
        let x = self.state();
        let acc = model::derivative(self.params(), x, self.applied(), &Disturbance::default()).d_vel;
        let state = StateSample {
            tick: tick.tick,
            status: 0,
            reserved: 0,
            pos_world_m: x.pos_world_m.into(),
            vel_world_mps: x.vel_world_mps.into(),
            euler_rad: x.euler_rad.into(),
            omega_body_rad_s: x.omega_body_rad_s.into(),
            acc_world_mps2: acc.into(),
            applied_thrust_n: self.applied().thrust_n,
            applied_torque_nm: self.applied().torque_body_nm.into(),
        };
        let measurement = MeasurementSample {
            tick: tick.tick,
            status: 0,
            reserved: 0,
            pos_world_m: x.pos_world_m.into(),
            yaw_rad: x.euler_rad.z,
        };
        (state, measurement)
    }

    fn advance(&mut self, tick: &PlantTick, command: &CommandSample) {
        let input = Input { thrust_n: command.thrust_n, torque_body_nm: Vector3::from(command.torque_nm) };
        let disturbance = Disturbance {
            force_world_n: Vector3::from(tick.disturbance.force_world_n),
            torque_body_nm: Vector3::from(tick.disturbance.torque_body_nm),
            wind_world_mps: Vector3::from(tick.disturbance.wind_world_mps),
            wind_shear_per_s: Vector3::from(tick.disturbance.wind_shear_per_s),
            wind_ref_altitude_m: tick.disturbance.wind_ref_altitude_m,
        };
        self.step(&input, &disturbance, tick.period_s);
    }
}
