//! The in-process closed loop: the reference the multi-process testbench must match bit for bit.
//!
//! Schedule of tick `k` (the same in [`crate::supervisor`]): the plant has integrated up to `t_k`
//! with the command of tick `k−1` and the disturbance of tick `k−1`; it outputs state and
//! measurement of `t_k`; the estimator runs on that measurement; the controller on that estimate.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use controller::FlightController;
use estimator::OutputEstimator;
use lockstep::faults::{Link, Repeat, down, stalled};
use lockstep::samples::{
    CommandSample, EstimateSample, LinkId, LinkSample, MeasurementSample, Mode, Sample, SensorDirective, TickSample,
    status,
};
use lockstep::{
    ControllerRole, ControllerTick, EstimatorRole, EstimatorTick, ParamsError, PlantRole, PlantTick, Role, View, roles,
};
use plant::Plant;
use record::HopTiming;

use crate::Observer;
use crate::faults::{CrashPlan, FaultEvent, FaultSchedule};
use crate::scenario::Scenario;
use crate::trace::{Recorder, TickRecord};
use crate::wind::Wind;

/// The world as the orchestrator owns it: the clock, the reference, the disturbances and the
/// fault schedule. Ticks are evaluated in order from 0 (turbulence and jitter carry state).
#[derive(Clone, Debug)]
pub struct World {
    scenario: Scenario,
    period_ns: u64,
    wind: Wind,
    faults: FaultSchedule,
    events: Vec<FaultEvent>,
}

impl World {
    /// The world of a scenario.
    pub fn new(scenario: &Scenario) -> Self {
        let period_ns = scenario.period_ns();
        let models: Vec<&crate::wind::WindConfig> =
            std::iter::once(&scenario.wind).chain(scenario.disturbances.iter()).collect();
        Self {
            period_ns,
            wind: Wind::new(&models, scenario.seed, period_ns as f64 * 1e-9),
            faults: FaultSchedule::new(&scenario.faults, scenario.rate_hz, scenario.seed),
            events: Vec::new(),
            scenario: scenario.clone(),
        }
    }

    /// The clock sample of tick `k` (the next one: ticks come in order).
    pub fn tick(&mut self, k: u64) -> TickSample {
        let t_ns = k * self.period_ns;
        let t_s = t_ns as f64 * 1e-9;
        let reference = self.scenario.reference.sample(t_s);
        TickSample {
            tick: k,
            t_ns,
            period_ns: self.period_ns,
            flags: 0,
            reserved: 0,
            reference,
            disturbance: self.wind.sample(k, t_s, reference.pos_m[2]),
            faults: self.faults.directives(k, &mut self.events),
        }
    }

    /// The fault events of the ticks evaluated since the last call, as recording events.
    pub fn take_events(&mut self) -> impl Iterator<Item = record::Event> + '_ {
        let period_ns = self.period_ns;
        self.events.drain(..).map(move |e| record::Event {
            t_ns: e.tick * period_ns,
            tick: e.tick,
            level: record::Level::Warning,
            source: format!("fault/{}", e.kind),
            message: e.message,
        })
    }

    /// The crashes to carry out.
    pub fn crashes(&self) -> &[CrashPlan] {
        self.faults.crashes()
    }

    /// How many ticks each kind of fault affected so far.
    pub fn fault_counts(&self) -> std::collections::BTreeMap<String, u64> {
        self.faults.counts().iter().map(|(k, v)| (k.to_string(), *v)).collect()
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

/// What the orchestrator records for a role that is down at tick `k`: its last output again
/// (or zeros, when the plant cuts thrust), restamped and flagged [`status::DOWN`].
pub fn stand_in<T: LinkSample>(last: Option<&T>, k: u64, cut: bool) -> T {
    let mut s = match (last, cut) {
        (Some(last), false) => *last,
        _ => T::default(),
    };
    s.set_tick(k);
    *s.status_mut() |= status::DOWN;
    s
}

/// Why a run could not start.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// A role refused its parameters.
    #[error("{role}: {error}")]
    Params {
        /// The role.
        role: Role,
        /// What it said.
        error: ParamsError,
    },
    /// A link lost a sample (a bug: the in-process loop produces every sample it needs).
    #[error("{link}: the sample needed at tick {tick} is not there")]
    Link {
        /// The link.
        link: LinkId,
        /// The tick.
        tick: u64,
    },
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
    /// Builds the three built-ins from their parameter tables, as their processes do.
    pub fn new(s: &Scenario) -> Result<Self, SimError> {
        let err = |role: Role| move |error: ParamsError| SimError::Params { role, error };
        Ok(Self {
            plant: Plant::from_params(&s.role_params(Role::Plant)).map_err(err(Role::Plant))?,
            estimator: OutputEstimator::from_params(&s.role_params(Role::Estimator)).map_err(err(Role::Estimator))?,
            controller: FlightController::from_params(&s.role_params(Role::Controller))
                .map_err(err(Role::Controller))?,
        })
    }
}

/// Runs a scenario in one process, tick by tick; `on_tick` sees every completed tick. A lost
/// vehicle ends the run at the tick it was lost, which is returned.
pub fn run(
    scenario: &Scenario,
    recorder: &mut Recorder,
    on_tick: impl FnMut(&TickRecord),
) -> Result<Option<crate::envelope::Lost>, SimError> {
    struct Ticks<F>(F);
    impl<F: FnMut(&TickRecord)> Observer for Ticks<F> {
        fn tick(&mut self, record: &TickRecord) {
            (self.0)(record)
        }
    }
    run_until(scenario, recorder, &mut Ticks(on_tick), &AtomicBool::new(false)).map(|end| end.lost)
}

/// How an in-process run ended.
#[derive(Clone, Debug, PartialEq)]
pub struct RunEnd {
    /// Whether every tick ran.
    pub completed: bool,
    /// Where and why the vehicle was lost, if it was: the run stopped at that tick.
    pub lost: Option<crate::envelope::Lost>,
    /// Ticks each kind of fault affected.
    pub fault_counts: std::collections::BTreeMap<String, u64>,
}

/// One role's consumer end and output in the in-process loop: what its process would hold.
struct Ends<I, O> {
    input: Link<I>,
    output: Repeat<O>,
}

impl<I: LinkSample, O: Sample> Ends<I, O> {
    fn new() -> Self {
        Self { input: Link::new(), output: Repeat::new() }
    }
}

/// As [`run`], but stops early once `stop` is set. The observer sees every tick and every
/// fault event.
///
/// It runs what the processes run, in the same order, through the same fault code as the
/// runtime (`lockstep::faults`): each role's consumer end of its input link, its stalled output,
/// its view of the clock; a crashed role is dropped and rebuilt cold at its restart tick.
pub fn run_until(
    scenario: &Scenario,
    recorder: &mut Recorder,
    observer: &mut dyn Observer,
    stop: &AtomicBool,
) -> Result<RunEnd, SimError> {
    let mut world = World::new(scenario);
    let mut c = Components::new(scenario)?;
    let crashes = world.crashes().to_vec();
    let mut plant_ends = Ends::<CommandSample, MeasurementSample>::new();
    // The estimator's measurement end is also what the record shows as the measurement.
    let mut estimator_ends = Ends::<MeasurementSample, EstimateSample>::new();
    let mut controller_ends = Ends::<EstimateSample, CommandSample>::new();
    // A model-based estimator's end of the controller->estimator link, and the last tick its
    // process saw (a restarted one has none before its first).
    let mut feedback_end = c.estimator.wants_feedback().then(Link::<CommandSample>::new);
    let mut estimator_previous: Option<TickSample> = None;
    let mut previous: Option<TickRecord> = None;
    let lost = |link: LinkId, k: u64| SimError::Link { link, tick: k };
    for k in 0..scenario.ticks() {
        if k.is_multiple_of(1024) && stop.load(Ordering::Relaxed) {
            return Ok(RunEnd { completed: false, lost: None, fault_counts: world.fault_counts() });
        }
        let tick = world.tick(k);
        for event in world.take_events() {
            observer.event(event);
        }
        for crash in crashes.iter().filter(|c| c.restart_tick == k) {
            // A cold process: filters at zero, nothing received, nothing published.
            match crash.role {
                Role::Estimator => {
                    c.estimator.reset();
                    estimator_ends = Ends::new();
                    if let Some(end) = &mut feedback_end {
                        *end = Link::new();
                    }
                    estimator_previous = None;
                }
                Role::Controller => {
                    c.controller.reset();
                    controller_ends = Ends::new();
                }
                Role::Plant => {}
            }
        }
        let start = Instant::now();
        let command = match &previous {
            Some(prev) => Some(
                plant_ends
                    .input
                    .resolve(prev.tick.tick, prev.tick.faults.link(LinkId::Command), &SensorDirective::default())
                    .map_err(|_| lost(LinkId::Command, k))?,
            ),
            None => None,
        };
        let plant_view = PlantTick::from_wire(&tick);
        let previous_view = previous.as_ref().map(|p| PlantTick::from_wire(&p.tick));
        let (state, measurement) =
            roles::plant_tick(&mut c.plant, previous_view.as_ref().zip(command.as_ref()), &plant_view);
        let measurement = plant_ends.output.apply(k, stalled(&tick, Role::Plant), measurement);
        estimator_ends.input.push(measurement);
        let received = estimator_ends
            .input
            .resolve(k, tick.faults.link(LinkId::Measurement), &tick.faults.sensor)
            .map_err(|_| lost(LinkId::Measurement, k))?;
        let plant_done = Instant::now();
        let estimate = if down(&tick, Role::Estimator) {
            stand_in(previous.as_ref().map(|p| &p.estimate), k, false)
        } else {
            if let (Some(end), Some(prev)) = (&mut feedback_end, &estimator_previous) {
                let u = end
                    .resolve(prev.tick, prev.faults.link(LinkId::Feedback), &SensorDirective::default())
                    .map_err(|_| lost(LinkId::Feedback, k))?;
                c.estimator.feedback(&EstimatorTick::from_wire(prev), &u);
            }
            estimator_previous = Some(tick);
            let e = c.estimator.step(&EstimatorTick::from_wire(&tick), &received);
            let e = estimator_ends.output.apply(k, stalled(&tick, Role::Estimator), e);
            controller_ends.input.push(e);
            e
        };
        let estimator_done = Instant::now();
        let command = if down(&tick, Role::Controller) {
            let cut = tick.faults.link(LinkId::Command).mode() == Some(Mode::Cut);
            stand_in(previous.as_ref().map(|p| &p.command), k, cut)
        } else {
            let e = controller_ends
                .input
                .resolve(k, tick.faults.link(LinkId::Estimate), &SensorDirective::default())
                .map_err(|_| lost(LinkId::Estimate, k))?;
            let u = c.controller.step(&ControllerTick::from_wire(&tick), &e);
            let u = controller_ends.output.apply(k, stalled(&tick, Role::Controller), u);
            plant_ends.input.push(u);
            if let Some(end) = &mut feedback_end {
                end.push(u);
            }
            u
        };
        let done = Instant::now();
        let ns = |a: Instant, b: Instant| b.duration_since(a).as_nanos() as u64;
        let timing = HopTiming {
            plant_ns: ns(start, plant_done),
            estimator_ns: ns(plant_done, estimator_done),
            controller_ns: ns(estimator_done, done),
            tick_ns: ns(start, done),
        };
        let record = TickRecord { tick, state, measurement: received, estimate, command, timing };
        recorder.record(&record);
        observer.tick(&record);
        if let Some(lost) = scenario.run.abort_if.check(&record) {
            return Ok(RunEnd { completed: false, lost: Some(lost), fault_counts: world.fault_counts() });
        }
        previous = Some(record);
    }
    Ok(RunEnd { completed: true, lost: None, fault_counts: world.fault_counts() })
}
