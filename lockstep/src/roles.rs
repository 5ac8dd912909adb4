//! The three roles as traits: the plug-in contract. A component implements one, and the shared
//! serve loop ([`main_plant`], [`main_estimator`], [`main_controller`]) does the rest: connect,
//! read its parameter table, open its ports, say ready, answer every tick until the clock stops.
//!
//! The same trait implementations run in the role processes and in the orchestrator's
//! in-process reference loop, so the two compute the same numbers in the same order. The tick
//! schedule both follow: at tick `k` the plant has integrated up to `t_k` with the command of
//! tick `k−1`, then the estimator, then the controller run on the samples of `t_k`.
//!
//! ```no_run
//! use lockstep::samples::{CommandSample, EstimateSample};
//! use lockstep::{ControllerRole, ControllerTick, Params, ParamsError};
//!
//! struct Hover { mass_kg: f64 }
//!
//! impl ControllerRole for Hover {
//!     fn from_params(params: &Params) -> Result<Self, ParamsError> {
//!         Ok(Hover { mass_kg: params.get("mass_kg")?.unwrap_or(1.0) })
//!     }
//!     fn step(&mut self, tick: &ControllerTick, e: &EstimateSample) -> CommandSample {
//!         let thrust_n = self.mass_kg * (9.81 - 4.0 * e.z_err[0] - 4.0 * e.z_err[1]);
//!         CommandSample { tick: tick.tick, thrust_n, raw_thrust_n: thrust_n, ..Default::default() }
//!     }
//!     fn reset(&mut self) {}
//! }
//!
//! fn main() -> std::process::ExitCode {
//!     lockstep::main_controller::<Hover>()
//! }
//! ```

use std::process::ExitCode;

use crate::params::{Params, ParamsError};
use crate::runtime::{RoleKind, Runtime, RuntimeError, role};
use crate::samples::{CommandSample, EstimateSample, MeasurementSample, StateSample, status};
use crate::view::{ControllerTick, EstimatorTick, PlantTick};

/// The vehicle.
pub trait PlantRole: Sized {
    /// A plant at its initial state, from its parameter table.
    fn from_params(params: &Params) -> Result<Self, ParamsError>;
    /// The true state and the measurement at `t_k` (the plant has integrated up to `t_k`).
    fn output(&mut self, tick: &PlantTick) -> (StateSample, MeasurementSample);
    /// Integrates over `[t_k, t_{k+1})` with the command of tick `k` and the disturbance of `tick`.
    fn advance(&mut self, tick: &PlantTick, command: &CommandSample);
    /// What it declares in its hello (bits of [`crate::samples::capabilities`]): the command
    /// levels it flies. The default: the wrench alone.
    fn capabilities(&self) -> u32 {
        crate::samples::capabilities::level(crate::samples::level::WRENCH)
    }
    /// Back to the initial state.
    fn reset(&mut self);
}

/// The derivative estimator.
pub trait EstimatorRole: Sized {
    /// A cold estimator, from its parameter table.
    fn from_params(params: &Params) -> Result<Self, ParamsError>;
    /// Whether it is driven by the controller's command too (a model-based estimator): the
    /// serve loop then hands it, before each tick's measurement, the command of the tick before
    /// (on the controller→estimator link, faultable like every other). Asked once, after
    /// [`EstimatorRole::from_params`].
    fn wants_feedback(&self) -> bool {
        false
    }
    /// The command that was applied over `[t_{k−1}, t_k)`, with `tick` the view of tick `k−1`
    /// (only called when [`EstimatorRole::wants_feedback`]).
    fn feedback(&mut self, tick: &EstimatorTick, command: &CommandSample) {
        let _ = (tick, command);
    }
    /// Estimates from the measurement of tick `k`.
    fn step(&mut self, tick: &EstimatorTick, measurement: &MeasurementSample) -> EstimateSample;
    /// What it declares in its hello: [`crate::samples::capabilities::FULL_STATE`] or nothing
    /// (the default: the tracking errors alone).
    fn capabilities(&self) -> u32 {
        0
    }
    /// Back to the cold state, as after a restart.
    fn reset(&mut self);
}

/// The flight controller (output feedback: it sees estimates, and if it asks, the measurement).
pub trait ControllerRole: Sized {
    /// A cold controller, from its parameter table.
    fn from_params(params: &Params) -> Result<Self, ParamsError>;
    /// The command for `[t_k, t_{k+1})` from the estimate of tick `k`.
    fn step(&mut self, tick: &ControllerTick, estimate: &EstimateSample) -> CommandSample;
    /// What it declares in its hello (bits of [`crate::samples::capabilities`]): the command
    /// levels it sends, whether it reports a flight controller's state, is firmware, flies open
    /// loop. The default: the wrench alone, tracking the reference.
    fn capabilities(&self) -> u32 {
        crate::samples::capabilities::level(crate::samples::level::WRENCH)
    }
    /// Back to the cold state, as after a restart.
    fn reset(&mut self);
    /// Whether it flies on the plant's measurement too (a flight controller's firmware on its
    /// own IMU): the serve loop then opens it (on the measurement link, faultable like every
    /// other: it sees what the estimator sees) and hands it tick `k`'s before
    /// [`ControllerRole::step`]. Asked once, after [`ControllerRole::from_params`].
    fn reads_measurement(&self) -> bool {
        false
    }
    /// Tick `k`'s measurement (only called when [`ControllerRole::reads_measurement`]).
    fn measurement(&mut self, tick: &ControllerTick, measurement: &MeasurementSample) {
        let _ = (tick, measurement);
    }
    /// Why it cannot go on, once it cannot (a firmware that stopped answering): asked after
    /// every step; the serve loop then ends with it, naming the tick.
    fn failure(&mut self) -> Option<String> {
        None
    }
    /// The clock has stopped: what it must end before it exits (a firmware's log).
    fn finish(&mut self) -> Result<(), String> {
        Ok(())
    }
}

/// One tick of a plant: integrate over the previous tick with the command used for it, then
/// output. The state says (in its status) when that command was stale or late. The process loop
/// and the in-process loop both run this.
pub fn plant_tick(
    plant: &mut impl PlantRole,
    previous: Option<(&PlantTick, &CommandSample)>,
    tick: &PlantTick,
) -> (StateSample, MeasurementSample) {
    let mut flags = 0;
    if let Some((prev, command)) = previous {
        plant.advance(prev, command);
        flags = command.status & (status::INPUT_FLAGS | status::DOWN);
    }
    let (mut state, measurement) = plant.output(tick);
    state.status |= flags;
    (state, measurement)
}

/// One tick of an estimator: the command applied over the tick before, with that tick's view
/// (a model-based estimator's, see [`EstimatorRole::wants_feedback`]), then the estimate of
/// this tick's measurement. The process loop and the in-process loop both run this.
pub fn estimator_tick(
    estimator: &mut impl EstimatorRole,
    feedback: Option<(&EstimatorTick, &CommandSample)>,
    tick: &EstimatorTick,
    measurement: &MeasurementSample,
) -> EstimateSample {
    if let Some((previous, command)) = feedback {
        estimator.feedback(previous, command);
    }
    estimator.step(tick, measurement)
}

/// One tick of a controller: the command for `[t_k, t_{k+1})` from the estimate of tick `k`.
/// The process loop and the in-process loop both run this.
pub fn controller_tick(
    controller: &mut impl ControllerRole,
    tick: &ControllerTick,
    estimate: &EstimateSample,
) -> CommandSample {
    controller.step(tick, estimate)
}

/// Runs a plant process until the clock stops.
pub fn serve_plant(rt: &Runtime<role::Plant>, plant: &mut impl PlantRole) -> Result<(), RuntimeError> {
    let mut clock = rt.clock()?;
    let mut commands = rt.input::<CommandSample>()?;
    let states = rt.output::<StateSample>()?;
    let measurements = rt.output::<MeasurementSample>()?;
    rt.ready_as(plant.capabilities())?;
    let mut previous: Option<PlantTick> = None;
    while let Some(tick) = clock.next_tick()? {
        let command = match &previous {
            Some(prev) => Some(commands.receive(prev)?),
            None => None,
        };
        let (state, measurement) = plant_tick(plant, previous.as_ref().zip(command.as_ref()), &tick);
        states.publish(&state)?;
        measurements.publish(&measurement)?;
        previous = Some(tick);
    }
    Ok(())
}

/// Runs an estimator process until the clock stops.
pub fn serve_estimator(rt: &Runtime<role::Estimator>, estimator: &mut impl EstimatorRole) -> Result<(), RuntimeError> {
    let mut clock = rt.clock()?;
    let mut measurements = rt.input::<MeasurementSample>()?;
    let mut commands = if estimator.wants_feedback() { Some(rt.input::<CommandSample>()?) } else { None };
    let estimates = rt.output::<EstimateSample>()?;
    rt.ready_as(estimator.capabilities())?;
    let mut previous: Option<EstimatorTick> = None;
    while let Some(tick) = clock.next_tick()? {
        let fed_back = match (commands.as_mut(), previous.as_ref()) {
            (Some(commands), Some(prev)) => Some((prev, commands.receive(prev)?)),
            _ => None,
        };
        let measurement = measurements.receive(&tick)?;
        let feedback = fed_back.as_ref().map(|(prev, command)| (*prev, command));
        estimates.publish(&estimator_tick(estimator, feedback, &tick, &measurement))?;
        previous = Some(tick);
    }
    Ok(())
}

/// Runs a controller process until the clock stops.
pub fn serve_controller(
    rt: &Runtime<role::Controller>,
    controller: &mut impl ControllerRole,
) -> Result<(), RuntimeError> {
    let mut clock = rt.clock()?;
    let mut measurements = if controller.reads_measurement() { Some(rt.input::<MeasurementSample>()?) } else { None };
    let mut estimates = rt.input::<EstimateSample>()?;
    let commands = rt.output::<CommandSample>()?;
    rt.ready_as(controller.capabilities())?;
    while let Some(tick) = clock.next_tick()? {
        if let Some(measurements) = measurements.as_mut() {
            controller.measurement(&tick, &measurements.receive(&tick)?);
        }
        let estimate = estimates.receive(&tick)?;
        let command = controller_tick(controller, &tick, &estimate);
        if let Some(reason) = controller.failure() {
            return Err(RuntimeError::Component { tick: tick.tick, reason });
        }
        commands.publish(&command)?;
    }
    controller.finish().map_err(|reason| RuntimeError::Component { tick: u64::MAX, reason })
}

/// Why a component's main loop stopped.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    /// Its parameters.
    #[error(transparent)]
    Params(#[from] ParamsError),
    /// The runtime.
    #[error(transparent)]
    Runtime(#[from] RuntimeError),
}

/// Connects as `R`, builds the component from its parameter table with `build`, serves it
/// with `serve`; the exit code, with the error on stderr (the run's log) if there is one.
fn main_of<R: RoleKind, C>(
    build: impl FnOnce(&Params) -> Result<C, ParamsError>,
    serve: impl FnOnce(&Runtime<R>, &mut C) -> Result<(), RuntimeError>,
) -> ExitCode {
    let result = (|| -> Result<(), ServeError> {
        let rt = Runtime::<R>::from_env()?;
        let mut component = build(&Params::from_env()?)?;
        Ok(serve(&rt, &mut component)?)
    })();
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{}: {e}", R::ROLE);
            ExitCode::FAILURE
        }
    }
}

/// A plant process: connect, build `P` from its parameter table, serve until the clock stops.
pub fn main_plant<P: PlantRole>() -> ExitCode {
    main_of::<role::Plant, P>(P::from_params, serve_plant)
}

/// An estimator process: connect, build `E` from its parameter table, serve until the clock stops.
pub fn main_estimator<E: EstimatorRole>() -> ExitCode {
    main_of::<role::Estimator, E>(E::from_params, serve_estimator)
}

/// A controller process: connect, build `C` from its parameter table, serve until the clock stops.
pub fn main_controller<C: ControllerRole>() -> ExitCode {
    main_of::<role::Controller, C>(C::from_params, serve_controller)
}
