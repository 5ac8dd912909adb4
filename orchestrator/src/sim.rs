//! The in-process closed loop: the reference the multi-process testbench must match bit for bit.
//!
//! Schedule of tick `k` (the same in [`crate::supervisor`]): the plant has integrated up to `t_k`
//! with the command of tick `k−1` and the disturbance of tick `k−1`; it outputs state and
//! measurement of `t_k`; the estimator runs on that measurement; the controller on that estimate.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use controller::FlightController;
use estimator::OutputEstimator;
use lockstep::record::HopTiming;
use lockstep::samples::TickSample;
use lockstep::{ControllerRole, EstimatorRole, PlantRole};
use plant::Plant;

use crate::scenario::Scenario;
use crate::trace::{Recorder, TickRecord};

/// The world as the orchestrator owns it: the clock, the reference and the disturbances.
#[derive(Clone, Debug)]
pub struct World {
    scenario: Scenario,
    period_ns: u64,
}

impl World {
    /// The world of a scenario.
    pub fn new(scenario: &Scenario) -> Self {
        Self { period_ns: scenario.period_ns(), scenario: scenario.clone() }
    }

    /// The clock sample of tick `k`.
    pub fn tick(&self, k: u64) -> TickSample {
        let t_ns = k * self.period_ns;
        let t_s = t_ns as f64 * 1e-9;
        TickSample {
            tick: k,
            t_ns,
            period_ns: self.period_ns,
            flags: 0,
            reserved: 0,
            reference: self.scenario.reference.sample(t_s),
            disturbance: self.scenario.wind.sample(t_s),
        }
    }

    /// The end-of-run marker, carried by tick `N`.
    pub fn stop(&self, k: u64) -> TickSample {
        TickSample {
            tick: k,
            t_ns: k * self.period_ns,
            period_ns: self.period_ns,
            flags: lockstep::samples::tick_flags::STOP,
            ..Default::default()
        }
    }
}

/// Why a run could not start.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The plant refused its parameters.
    #[error(transparent)]
    Plant(#[from] plant::PlantError),
    /// The estimator refused its parameters.
    #[error("estimator: {0}")]
    Estimator(#[from] differentiator::ParamsError),
    /// The controller refused its parameters.
    #[error(transparent)]
    Controller(#[from] controller::ControllerError),
}

/// The built-in components of a scenario, cold.
pub struct Components {
    /// The plant at its initial state.
    pub plant: Plant,
    /// The estimator.
    pub estimator: OutputEstimator,
    /// The controller.
    pub controller: FlightController,
}

impl Components {
    /// Builds the three built-ins from a scenario.
    pub fn new(s: &Scenario) -> Result<Self, SimError> {
        Ok(Self {
            plant: Plant::new(s.plant.clone(), s.initial.state())?,
            estimator: OutputEstimator::new(&s.estimator)?,
            controller: FlightController::new(&s.controller)?,
        })
    }
}

/// Runs a scenario in one process, tick by tick; `on_tick` sees every completed tick.
pub fn run(scenario: &Scenario, recorder: &mut Recorder, on_tick: impl FnMut(&TickRecord)) -> Result<(), SimError> {
    run_until(scenario, recorder, on_tick, &AtomicBool::new(false)).map(|_| ())
}

/// As [`run`], but stops early once `stop` is set; returns whether every tick ran.
pub fn run_until(
    scenario: &Scenario,
    recorder: &mut Recorder,
    mut on_tick: impl FnMut(&TickRecord),
    stop: &AtomicBool,
) -> Result<bool, SimError> {
    let world = World::new(scenario);
    let mut c = Components::new(scenario)?;
    let mut previous: Option<TickRecord> = None;
    for k in 0..scenario.ticks() {
        if k.is_multiple_of(1024) && stop.load(Ordering::Relaxed) {
            return Ok(false);
        }
        let tick = world.tick(k);
        let start = Instant::now();
        if let Some(prev) = &previous {
            c.plant.advance(&prev.tick, &prev.command);
        }
        let (state, measurement) = c.plant.output(&tick);
        let plant_done = Instant::now();
        let estimate = c.estimator.step(&tick, &measurement);
        let estimator_done = Instant::now();
        let command = c.controller.step(&tick, &estimate);
        let done = Instant::now();
        let ns = |a: Instant, b: Instant| b.duration_since(a).as_nanos() as u64;
        let timing = HopTiming {
            plant_ns: ns(start, plant_done),
            estimator_ns: ns(plant_done, estimator_done),
            controller_ns: ns(estimator_done, done),
            tick_ns: ns(start, done),
        };
        let record = TickRecord { tick, state, measurement, estimate, command, timing };
        recorder.record(&record);
        on_tick(&record);
        previous = Some(record);
    }
    Ok(true)
}
