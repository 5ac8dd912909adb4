//! The plant on the wire: [`Plant`] behind the [`PlantRole`] trait.

use lockstep::samples::{CommandSample, MeasurementSample, StateSample};
use lockstep::{Params, ParamsError, PlantRole, PlantTick};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::sensors::{Sensors, SensorsConfig};
use crate::{Command, Disturbance, Input, Plant, PlantParams, State};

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
/// [`PlantParams`] but for the sensor keys below.
pub const INITIAL_KEY: &str = "initial";
/// The key that holds the scenario's `[sensors]` ([`crate::sensors::SensorsConfig`]).
pub const SENSORS_KEY: &str = "sensors";
/// The key that holds the run's seed (the sensors' noise).
pub const SEED_KEY: &str = "seed";
/// The key that holds the tick rate, Hz (the sensors' presets are in seconds).
pub const RATE_KEY: &str = "rate_hz";
impl PlantRole for Plant {
    fn from_params(params: &Params) -> Result<Self, ParamsError> {
        let mut table = params.table().clone();
        let initial: InitialState = match table.remove(INITIAL_KEY) {
            None => InitialState::default(),
            Some(v) => v.try_into().map_err(|e| ParamsError::Invalid(format!("{INITIAL_KEY}: {e}")))?,
        };
        let invalid = |key: &str, e: &dyn std::fmt::Display| ParamsError::Invalid(format!("{key}: {e}"));
        let sensors: SensorsConfig = match table.remove(SENSORS_KEY) {
            None => SensorsConfig::default(),
            Some(v) => v.try_into().map_err(|e| invalid(SENSORS_KEY, &e))?,
        };
        let seed = match table.remove(SEED_KEY) {
            None => 0,
            Some(v) => v.as_integer().ok_or_else(|| invalid(SEED_KEY, &"must be an integer"))? as u64,
        };
        let rate_hz = match table.remove(RATE_KEY) {
            None => 1000.0,
            Some(v) => v
                .as_float()
                .or_else(|| v.as_integer().map(|i| i as f64))
                .filter(|r| r.is_finite() && *r > 0.0)
                .ok_or_else(|| invalid(RATE_KEY, &"must be a positive number"))?,
        };
        let models = sensors.resolve(rate_hz).map_err(|e| ParamsError::Invalid(e.to_string()))?;
        let plant: PlantParams = Params::new(table).parse()?;
        let plant = Plant::new(plant, initial.state()).map_err(|e| ParamsError::Invalid(e.to_string()))?;
        Ok(plant.with_sensors(Sensors::new(models, seed, 1.0 / rate_hz)).with_seed(seed))
    }

    fn reset(&mut self) {
        self.reset_state();
        self.applied = Input::default();
        self.disturbance = Disturbance::default();
        self.sensors.reset();
    }

    fn output(&mut self, tick: &PlantTick) -> (StateSample, MeasurementSample) {
        let x = self.state();
        let acc = self.acceleration_world_mps2();
        let vehicle = self.vehicle_report();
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
            rotors: vehicle.rotors,
            vehicle_flags: vehicle.flags,
            rotor_speed_rad_s: vehicle.speeds_rad_s,
            rotor_target_rad_s: vehicle.targets_rad_s,
            battery_v: vehicle.battery_v,
            battery_current_a: vehicle.battery_current_a,
            battery_used_mah: vehicle.battery_used_mah,
        };
        let truth = self.sensed_truth(&acc);
        let mut measurement = self.sensors.measure(tick.tick, &truth);
        if let Some(b) = self.battery() {
            // The flight controller's voltage divider: read every tick, exactly.
            measurement.battery_v = b.terminal_v();
            measurement.fresh |= lockstep::samples::fresh::BATTERY;
        }
        (state, measurement)
    }

    fn capabilities(&self) -> u32 {
        use lockstep::samples::{capabilities as caps, level};
        // A vehicle without rotors flies the wrench alone; with them, every level.
        if self.params().rotors.is_some() { caps::ALL_LEVELS } else { caps::level(level::WRENCH) }
    }

    fn advance(&mut self, tick: &PlantTick, command: &CommandSample) {
        let disturbance = Disturbance {
            force_world_n: Vector3::from(tick.disturbance.force_world_n),
            torque_body_nm: Vector3::from(tick.disturbance.torque_body_nm),
            wind_world_mps: Vector3::from(tick.disturbance.wind_world_mps),
            wind_shear_per_s: Vector3::from(tick.disturbance.wind_shear_per_s),
            wind_ref_altitude_m: tick.disturbance.wind_ref_altitude_m,
        };
        self.at_tick(tick.tick);
        self.set_vehicle_faults(tick.vehicle());
        self.step_command(&command_of(command), &disturbance, tick.period_s);
    }
}

/// The plant's [`Command`] of a command sample. A level this layout does not define gives no
/// input (the orchestrator ends such a run, naming the controller, at the tick it arrives).
pub fn command_of(c: &CommandSample) -> Command {
    use lockstep::samples::level;
    match c.level {
        level::WRENCH => Command::Wrench(Input { thrust_n: c.thrust_n, torque_body_nm: Vector3::from(c.torque_nm) }),
        level::ROTOR_SPEEDS => Command::RotorSpeeds(c.rotor_cmd),
        level::MOTOR_OUTPUTS => Command::MotorOutputs(c.rotor_cmd),
        _ => Command::Wrench(Input::default()),
    }
}
