//! The plant on the wire: [`Plant`] behind the [`PlantRole`] trait, and the process loop.

use lockstep::PlantRole;
use lockstep::samples::{CommandSample, MeasurementSample, StateSample, TickSample};
use nalgebra::Vector3;

use crate::{Disturbance, Input, Plant, PlantError, PlantParams, State, model};

impl PlantRole for Plant {
    fn output(&mut self, tick: &TickSample) -> (StateSample, MeasurementSample) {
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

    fn advance(&mut self, tick: &TickSample, command: &CommandSample) {
        let input = Input { thrust_n: command.thrust_n, torque_body_nm: Vector3::from(command.torque_nm) };
        let disturbance = Disturbance {
            force_world_n: Vector3::from(tick.disturbance.force_world_n),
            torque_body_nm: Vector3::from(tick.disturbance.torque_body_nm),
            wind_world_mps: Vector3::from(tick.disturbance.wind_world_mps),
            wind_shear_per_s: Vector3::from(tick.disturbance.wind_shear_per_s),
            wind_ref_altitude_m: tick.disturbance.wind_ref_altitude_m,
        };
        self.step(&input, &disturbance, tick.period_s());
    }
}

/// Why the plant process stopped.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    /// The configuration is invalid.
    #[error(transparent)]
    Params(#[from] PlantError),
    /// The runtime failed.
    #[error(transparent)]
    Runtime(#[from] lockstep::RuntimeError),
}

/// Runs the plant process until the clock stops.
pub fn serve(rt: &lockstep::Runtime, params: &PlantParams, initial: State) -> Result<(), ServeError> {
    let mut plant = Plant::new(params.clone(), initial)?;
    lockstep::roles::serve_plant(rt, &mut plant)?;
    Ok(())
}
