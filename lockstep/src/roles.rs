//! The three roles as traits over the wire samples, and the loops that serve them.
//!
//! The same trait implementations run in the role processes (through [`serve_plant`],
//! [`serve_estimator`], [`serve_controller`]) and in the in-process reference loop, so the two
//! compute the same numbers in the same order. The tick schedule both follow: at tick `k` the
//! plant has integrated up to `t_k` with the command of tick `k−1`, then the estimator, then the
//! controller run on the samples of `t_k`.

use crate::runtime::{Runtime, RuntimeError};
use crate::samples::{CommandSample, EstimateSample, MeasurementSample, StateSample, TickSample};

/// The vehicle.
pub trait PlantRole {
    /// The true state and the measurement at `t_k` (the plant has integrated up to `t_k`).
    fn output(&mut self, tick: &TickSample) -> (StateSample, MeasurementSample);
    /// Integrates over `[t_k, t_{k+1})` with the command of tick `k` and the disturbance of `tick`.
    fn advance(&mut self, tick: &TickSample, command: &CommandSample);
}

/// The derivative estimator.
pub trait EstimatorRole {
    /// Estimates from the measurement of tick `k`.
    fn step(&mut self, tick: &TickSample, measurement: &MeasurementSample) -> EstimateSample;
}

/// The flight controller (output feedback: it sees estimates only).
pub trait ControllerRole {
    /// The command for `[t_k, t_{k+1})` from the estimate of tick `k`.
    fn step(&mut self, tick: &TickSample, estimate: &EstimateSample) -> CommandSample;
}

/// One tick of a plant: integrate over the previous tick with the command used for it, then
/// output. The state says (in its status) when that command was stale or late. The process loop
/// and the in-process loop both run this.
pub fn plant_tick(
    plant: &mut impl PlantRole,
    previous: Option<(&TickSample, &CommandSample)>,
    tick: &TickSample,
) -> (StateSample, MeasurementSample) {
    let mut flags = 0;
    if let Some((prev, command)) = previous {
        plant.advance(prev, command);
        flags = command.status & (crate::samples::status::INPUT_FLAGS | crate::samples::status::DOWN);
    }
    let (mut state, measurement) = plant.output(tick);
    state.status |= flags;
    (state, measurement)
}

/// Runs a plant process until the clock stops.
pub fn serve_plant(rt: &Runtime, plant: &mut impl PlantRole) -> Result<(), RuntimeError> {
    let mut clock = rt.clock()?;
    let mut commands = rt.input::<CommandSample>()?;
    let states = rt.output::<StateSample>()?;
    let measurements = rt.output::<MeasurementSample>()?;
    rt.ready()?;
    let mut previous: Option<TickSample> = None;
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
pub fn serve_estimator(rt: &Runtime, estimator: &mut impl EstimatorRole) -> Result<(), RuntimeError> {
    let mut clock = rt.clock()?;
    let mut measurements = rt.input::<MeasurementSample>()?;
    let estimates = rt.output::<EstimateSample>()?;
    rt.ready()?;
    while let Some(tick) = clock.next_tick()? {
        let measurement = measurements.receive(&tick)?;
        estimates.publish(&estimator.step(&tick, &measurement))?;
    }
    Ok(())
}

/// Runs a controller process until the clock stops.
pub fn serve_controller(rt: &Runtime, controller: &mut impl ControllerRole) -> Result<(), RuntimeError> {
    let mut clock = rt.clock()?;
    let mut estimates = rt.input::<EstimateSample>()?;
    let commands = rt.output::<CommandSample>()?;
    rt.ready()?;
    while let Some(tick) = clock.next_tick()? {
        let estimate = estimates.receive(&tick)?;
        commands.publish(&controller.step(&tick, &estimate))?;
    }
    Ok(())
}
