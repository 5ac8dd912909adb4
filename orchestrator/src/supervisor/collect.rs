//! Collection: the samples each role published, queued by tick until their tick is complete,
//! then assembled into its record by the [`TickAssembler`] the in-process loop uses too.

use std::collections::VecDeque;
use std::time::Duration;

use lockstep::samples::{CommandSample, EstimateSample, MeasurementSample, Sample, StateSample, TickSample};
use lockstep::{Input, Role, RuntimeError};
use trace::{HopTiming, TickRecord};

use crate::assemble::TickAssembler;

/// The last tick each role published.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LastTicks([Option<u64>; 3]);

impl LastTicks {
    /// The last tick `role` published, if any.
    pub fn of(&self, role: Role) -> Option<u64> {
        self.0[role as usize]
    }
}

/// A sample stamped with a tick other than the one its role owed next: refused as it arrives.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{role}: published a {topic} stamped tick {got} where tick {due} was due (a sample must carry its tick)")]
pub struct Refused {
    /// The role that published it.
    pub role: Role,
    /// What it published.
    pub topic: &'static str,
    /// The tick it carried.
    pub got: u64,
    /// The tick it owed.
    pub due: u64,
}

/// One topic's samples (with their wall-clock publication time, ns) in tick order.
#[derive(Debug)]
pub struct Queue<T> {
    queue: VecDeque<(T, u64)>,
    last_tick: Option<u64>,
    /// Who publishes it, and what it is called in a refusal.
    producer: Role,
    what: &'static str,
    /// The tick its producer owes next: every tick in order, from 0, or from its restart.
    due: u64,
    /// Ticks before this one are what a restarted producer may still replay: dropped.
    restarted_at: u64,
}

impl<T: Sample> Queue<T> {
    fn new(capacity: usize, producer: Role, what: &'static str) -> Self {
        Self { queue: VecDeque::with_capacity(capacity), last_tick: None, producer, what, due: 0, restarted_at: 0 }
    }

    /// A sample as it arrived: refused unless it carries the tick its producer owed.
    pub fn push(&mut self, sample: T, stamp_ns: u64) -> Result<(), Refused> {
        let k = sample.tick();
        if k < self.restarted_at && k < self.due {
            return Ok(());
        }
        if k != self.due {
            return Err(Refused { role: self.producer, topic: self.what, got: k, due: self.due });
        }
        self.due = k + 1;
        self.last_tick = Some(k);
        self.queue.push_back((sample, stamp_ns));
        Ok(())
    }

    /// Its producer was restarted cold at tick `k`: it owes `k` next.
    fn restart(&mut self, k: u64) {
        self.due = k;
        self.restarted_at = k;
    }

    /// Pops the sample of tick `k` if it is at the front; drops older ones.
    fn take(&mut self, k: u64) -> Option<(T, u64)> {
        while self.queue.front().is_some_and(|(s, _)| s.tick() < k) {
            self.queue.pop_front();
        }
        match self.queue.front() {
            Some((front, _)) if front.tick() == k => self.queue.pop_front(),
            _ => None,
        }
    }

    fn has(&self, k: u64) -> bool {
        self.queue.iter().any(|(s, _)| s.tick() == k)
    }
}

/// The measurement a tick needs can never arrive (a newer one took its place on the link).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MeasurementLost;

/// What has arrived of the ticks not yet complete, and the assembler of their records.
#[derive(Debug)]
pub struct Arrivals {
    /// The plant's true states.
    pub states: Queue<StateSample>,
    /// The plant's measurements as published.
    pub measurements: Queue<MeasurementSample>,
    /// The estimator's estimates.
    pub estimates: Queue<EstimateSample>,
    /// The controller's commands.
    pub commands: Queue<CommandSample>,
    assembler: TickAssembler,
    /// When the previous tick's command was published: the plant cannot start before it.
    previous_command_ns: u64,
}

impl Arrivals {
    /// Room for `capacity` samples per topic without reallocating.
    pub fn new(capacity: usize) -> Self {
        Self {
            states: Queue::new(capacity, Role::Plant, "state"),
            measurements: Queue::new(capacity, Role::Plant, "measurement"),
            estimates: Queue::new(capacity, Role::Estimator, "estimate"),
            commands: Queue::new(capacity, Role::Controller, "command"),
            assembler: TickAssembler::new(),
            previous_command_ns: 0,
        }
    }

    /// `role` was restarted cold at tick `k`.
    pub fn restart(&mut self, role: Role, k: u64) {
        self.assembler.restart(role);
        match role {
            Role::Plant => {
                self.states.restart(k);
                self.measurements.restart(k);
            }
            Role::Estimator => self.estimates.restart(k),
            Role::Controller => self.commands.restart(k),
        }
    }

    /// The record of `tick` (published at `tick_ns`) and when its command was published, once
    /// every role that is up has published its part; `Ok(None)` until then.
    pub fn assemble(&mut self, tick: &TickSample, tick_ns: u64) -> Result<Option<(TickRecord, u64)>, MeasurementLost> {
        let k = tick.tick;
        let estimate_stand_in = self.assembler.estimate_stand_in(tick);
        let command_stand_in = self.assembler.command_stand_in(tick);
        if !(self.states.has(k)
            && self.measurements.has(k)
            && (estimate_stand_in.is_some() || self.estimates.has(k))
            && (command_stand_in.is_some() || self.commands.has(k)))
        {
            return Ok(None);
        }
        let (Some((state, _)), Some((published, measurement_ns))) = (self.states.take(k), self.measurements.take(k))
        else {
            return Ok(None);
        };
        let measurement = self.assembler.measurement(tick, published).map_err(|_| MeasurementLost)?;
        // A down role's stand-in counts as published when its input was.
        let (estimate, estimate_ns) = match estimate_stand_in {
            Some(s) => (s, measurement_ns),
            None => match self.estimates.take(k) {
                Some(e) => e,
                None => return Ok(None),
            },
        };
        let (command, command_ns) = match command_stand_in {
            Some(s) => (s, estimate_ns),
            None => match self.commands.take(k) {
                Some(c) => c,
                None => return Ok(None),
            },
        };
        let start_ns = tick_ns.max(self.previous_command_ns);
        self.previous_command_ns = command_ns;
        let timing = HopTiming::from_stamps(start_ns, measurement_ns, estimate_ns, command_ns);
        Ok(Some((self.assembler.finish(*tick, state, measurement, estimate, command, timing), command_ns)))
    }

    /// The last tick each role published.
    pub fn last_ticks(&self) -> LastTicks {
        LastTicks([self.states.last_tick, self.estimates.last_tick, self.commands.last_tick])
    }

    /// Whose output tick `k` is waiting for: the first role in the ring that has not delivered.
    pub fn waiting_for(&self, k: u64) -> Role {
        if !self.measurements.has(k) {
            Role::Plant
        } else if !self.estimates.has(k) {
            Role::Estimator
        } else {
            Role::Controller
        }
    }
}

/// The supervisor's ends of the four topics. Only the command (the last hop of a tick) wakes
/// the supervisor; the other topics are polled, so their producers spend no notify on it.
pub(super) struct Inputs {
    pub states: Input<StateSample>,
    pub measurements: Input<MeasurementSample>,
    pub estimates: Input<EstimateSample>,
    pub commands: Input<CommandSample>,
}

/// Why samples could not be taken.
#[derive(Debug, thiserror::Error)]
pub enum DrainError {
    /// The bus.
    #[error(transparent)]
    Runtime(#[from] RuntimeError),
    /// A sample with the wrong tick.
    #[error(transparent)]
    Refused(#[from] Refused),
}

impl Inputs {
    /// Moves the samples that have arrived into `arrivals`: all of them, or at most `limit` per
    /// topic. Whether a topic gave its `limit` (more may be waiting).
    pub fn drain_into(&mut self, a: &mut Arrivals, limit: Option<usize>) -> Result<bool, DrainError> {
        let limit = limit.unwrap_or(usize::MAX);
        fn drain<T: Sample>(input: &mut Input<T>, queue: &mut Queue<T>, limit: usize) -> Result<bool, DrainError> {
            for _ in 0..limit {
                let Some((s, stamp)) = input.try_receive_stamped()? else { return Ok(false) };
                queue.push(s, stamp)?;
            }
            Ok(true)
        }
        let mut full = drain(&mut self.states, &mut a.states, limit)?;
        full |= drain(&mut self.measurements, &mut a.measurements, limit)?;
        full |= drain(&mut self.estimates, &mut a.estimates, limit)?;
        full |= drain(&mut self.commands, &mut a.commands, limit)?;
        Ok(full)
    }

    /// Waits for a command to be published, up to `timeout`; whether one woke it.
    pub fn wait_for_command(&mut self, timeout: Duration) -> Result<bool, RuntimeError> {
        self.commands.wait_event(timeout)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use lockstep::samples::{RoleFlag, status};

    fn publish(a: &mut Arrivals, k: u64, roles: &[Role], t0: u64) {
        for role in roles {
            match role {
                Role::Plant => {
                    a.states.push(StateSample { tick: k, ..Default::default() }, t0 + 1).expect("due");
                    a.measurements.push(MeasurementSample { tick: k, ..Default::default() }, t0 + 2).expect("due");
                }
                Role::Estimator => {
                    a.estimates.push(EstimateSample { tick: k, ..Default::default() }, t0 + 5).expect("due")
                }
                Role::Controller => a
                    .commands
                    .push(CommandSample { tick: k, thrust_n: k as f64 + 1.0, ..Default::default() }, t0 + 9)
                    .expect("due"),
            }
        }
    }

    #[test]
    fn a_tick_completes_when_every_role_that_is_up_has_published() {
        let mut a = Arrivals::new(8);
        let tick0 = TickSample { tick: 0, ..Default::default() };
        publish(&mut a, 0, &[Role::Plant, Role::Estimator], 100);
        assert_eq!(a.assemble(&tick0, 100), Ok(None));
        assert_eq!(a.waiting_for(0), Role::Controller);
        publish(&mut a, 0, &[Role::Controller], 100);
        let (r, command_ns) = a.assemble(&tick0, 100).expect("ok").expect("complete");
        assert_eq!((r.tick.tick, command_ns), (0, 109));
        assert_eq!((r.timing.plant_ns, r.timing.estimator_ns, r.timing.controller_ns), (2, 3, 4));
        assert_eq!(a.last_ticks().of(Role::Controller), Some(0));

        // Tick 1: the controller is down, so its stand-in (the last command) completes the tick.
        let mut tick1 = TickSample { tick: 1, ..Default::default() };
        tick1.faults.roles[Role::Controller as usize].flags = RoleFlag::Down as u32;
        publish(&mut a, 1, &[Role::Plant], 200);
        assert_eq!(a.assemble(&tick1, 200), Ok(None));
        assert_eq!(a.waiting_for(1), Role::Estimator, "the watchdog names the estimator");
        publish(&mut a, 1, &[Role::Estimator], 200);
        let (r, _) = a.assemble(&tick1, 200).expect("ok").expect("complete");
        assert_eq!((r.command.tick, r.command.thrust_n, r.command.status), (1, 1.0, status::DOWN));
        assert_eq!(a.last_ticks().of(Role::Controller), Some(0), "a down role published nothing");
    }

    #[test]
    fn stale_samples_are_dropped_and_the_plant_waits_for_the_previous_command() {
        let mut a = Arrivals::new(8);
        publish(&mut a, 0, &Role::ALL, 100);
        let tick0 = TickSample { tick: 0, ..Default::default() };
        a.assemble(&tick0, 100).expect("ok").expect("complete");
        // An estimate of a tick already recorded (a restarted estimator replaying) is dropped.
        a.restart(Role::Estimator, 1);
        a.estimates.push(EstimateSample { tick: 0, ..Default::default() }, 150).expect("a replay is dropped");
        publish(&mut a, 1, &Role::ALL, 100);
        let tick1 = TickSample { tick: 1, ..Default::default() };
        let (r, _) = a.assemble(&tick1, 50).expect("ok").expect("complete");
        assert_eq!(r.estimate.tick, 1);
        assert_eq!(r.timing.tick_ns, 0, "tick 1 starts when command 0 was published (109), not at 50");
    }

    #[test]
    fn a_sample_with_the_wrong_tick_is_refused_as_it_arrives() {
        let mut a = Arrivals::new(8);
        publish(&mut a, 0, &Role::ALL, 100);
        let wrong = CommandSample { tick: 5, ..Default::default() };
        let refused = a.commands.push(wrong, 200).expect_err("tick 1 was due");
        assert_eq!(refused, Refused { role: Role::Controller, topic: "command", got: 5, due: 1 });
        assert_eq!(
            refused.to_string(),
            "controller: published a command stamped tick 5 where tick 1 was due (a sample must carry its tick)"
        );
        let again = EstimateSample { tick: 0, ..Default::default() };
        assert_eq!(a.estimates.push(again, 200).map_err(|r| (r.got, r.due)), Err((0, 1)), "a repeat, no restart");
        // Restarted cold at tick 40: it owes tick 40 next.
        a.restart(Role::Controller, 40);
        assert_eq!(a.commands.push(CommandSample { tick: 41, ..Default::default() }, 300).map_err(|r| r.due), Err(40));
        a.commands.push(CommandSample { tick: 40, ..Default::default() }, 300).expect("due");
    }

    #[test]
    fn a_limited_drain_takes_at_most_its_limit_per_topic_and_says_when_more_may_wait() {
        let bus = crate::bus::Bus::create(&crate::bus::unique_prefix(), Default::default()).expect("bus");
        let mut inputs = Inputs {
            states: bus.state.passive().expect("input"),
            measurements: bus.measurement.passive().expect("input"),
            estimates: bus.estimate.passive().expect("input"),
            commands: bus.command.input().expect("input"),
        };
        let (states, commands) = (bus.state.output().expect("output"), bus.command.output().expect("output"));
        for k in 0..5 {
            states.publish(&StateSample { tick: k, ..Default::default() }).expect("send");
        }
        commands.publish(&CommandSample { tick: 0, ..Default::default() }).expect("send");
        let mut a = Arrivals::new(8);
        assert!(inputs.drain_into(&mut a, Some(2)).expect("drain"), "two of five states: more may wait");
        assert_eq!((a.states.queue.len(), a.commands.queue.len()), (2, 1));
        assert!(inputs.drain_into(&mut a, Some(2)).expect("drain"));
        assert!(!inputs.drain_into(&mut a, Some(2)).expect("drain"), "the fifth, and nothing more");
        assert_eq!(a.states.queue.len(), 5);
        commands.publish(&CommandSample { tick: 1, ..Default::default() }).expect("send");
        assert!(!inputs.drain_into(&mut a, None).expect("drain"), "unlimited: all there are");
        assert_eq!(a.commands.queue.len(), 2);
        drop((inputs, states, commands));
        bus.close();
    }
}
