//! The tick assembler: the one place that decides what tick `k`'s record holds, for both loops.
//!
//! A record holds the clock sample, the plant's true state, the measurement **as the estimator
//! received it** (link and sensor faults applied, by the very [`Link`] the estimator's runtime
//! holds), and the estimate and command as their roles published them, or, for a role that is
//! down, its stand-in (the last recorded output again, or zeros when a cut link ends in the
//! plant). The in-process loop feeds its estimator the measurement this assembler resolves, so
//! it is computed once there; the supervisor, which cannot see inside the estimator's process,
//! keeps the same end with the same samples and directives, so the two records are identical.

use lockstep::Role;
use lockstep::faults::{Link, Missing, down};
use lockstep::samples::{
    CommandSample, EstimateSample, LinkId, LinkSample, MeasurementSample, Mode, StateSample, TickSample, status,
};
use trace::{HopTiming, TickRecord};

/// Assembles each tick's record from what the roles published; ticks come in order.
#[derive(Clone, Debug, Default)]
pub struct TickAssembler {
    /// The estimator's end of the plant→estimator link.
    measurement: Link<MeasurementSample>,
    /// What the last record held for the estimate and the command (a down role's stand-in).
    last: Option<(EstimateSample, CommandSample)>,
}

impl TickAssembler {
    /// Nothing received yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// `role` was restarted cold at this tick: the ends it holds start empty.
    pub fn restart(&mut self, role: Role) {
        if role == Role::Estimator {
            self.measurement = Link::new();
        }
    }

    /// The measurement the estimator receives at `tick` from what the plant published for it.
    pub fn measurement(
        &mut self,
        tick: &TickSample,
        published: MeasurementSample,
    ) -> Result<MeasurementSample, Missing> {
        self.measurement.push(published);
        self.measurement.resolve(tick.tick, tick.faults.link(LinkId::Measurement), &tick.faults.sensor)
    }

    /// The estimate recorded for a down estimator at `tick`; `None` when it is up (its own
    /// estimate is recorded).
    pub fn estimate_stand_in(&self, tick: &TickSample) -> Option<EstimateSample> {
        down(tick, Role::Estimator).then(|| stand_in(self.last.as_ref().map(|l| &l.0), tick.tick, false))
    }

    /// The command recorded for a down controller at `tick` (zeros when its link to the plant is
    /// cut); `None` when it is up.
    pub fn command_stand_in(&self, tick: &TickSample) -> Option<CommandSample> {
        let cut = tick.faults.link(LinkId::Command).mode() == Some(Mode::Cut);
        down(tick, Role::Controller).then(|| stand_in(self.last.as_ref().map(|l| &l.1), tick.tick, cut))
    }

    /// The record of a tick whose every part is known.
    pub fn finish(
        &mut self,
        tick: TickSample,
        state: StateSample,
        measurement: MeasurementSample,
        estimate: EstimateSample,
        command: CommandSample,
        timing: HopTiming,
    ) -> TickRecord {
        self.last = Some((estimate, command));
        TickRecord { tick, state, measurement, estimate, command, timing }
    }
}

/// A down role's output as recorded: its last output again (or zeros, when the plant cuts
/// thrust), restamped and flagged [`status::DOWN`].
fn stand_in<T: LinkSample>(last: Option<&T>, k: u64, cut: bool) -> T {
    let mut s = match (last, cut) {
        (Some(last), false) => *last,
        _ => T::default(),
    };
    s.set_tick(k);
    *s.status_mut() |= status::DOWN;
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use lockstep::samples::{Cause, LinkDirective, RoleFlag};

    fn tick(k: u64) -> TickSample {
        TickSample { tick: k, ..Default::default() }
    }

    fn measurement(k: u64) -> MeasurementSample {
        MeasurementSample { tick: k, pos_world_m: [k as f64, 0.0, 0.0], ..Default::default() }
    }

    fn record(a: &mut TickAssembler, t: TickSample, e: EstimateSample, c: CommandSample) -> TickRecord {
        let m = a.measurement(&t, measurement(t.tick)).expect("delivered");
        a.finish(t, StateSample::default(), m, e, c, HopTiming::default())
    }

    #[test]
    fn a_down_role_is_recorded_as_its_last_output_and_a_cut_as_zeros() {
        let mut a = TickAssembler::new();
        let e = EstimateSample { tick: 0, x_err: [1.0; 4], ..Default::default() };
        let c = CommandSample { tick: 0, thrust_n: 9.0, ..Default::default() };
        assert_eq!(a.estimate_stand_in(&tick(0)), None, "an up role is recorded as published");
        record(&mut a, tick(0), e, c);
        let mut t = tick(1);
        t.faults.roles[Role::Estimator as usize].flags = RoleFlag::Down as u32;
        t.faults.roles[Role::Controller as usize].flags = RoleFlag::Down as u32;
        let held = a.estimate_stand_in(&t).expect("down");
        assert_eq!((held.tick, held.x_err, held.status), (1, [1.0; 4], status::DOWN));
        assert_eq!(a.command_stand_in(&t).map(|c| c.thrust_n), Some(9.0));
        t.faults.links[LinkId::Command.index()] =
            LinkDirective { mode: Mode::Cut as u32, cause: Cause::Down as u32, ..Default::default() };
        let cut = a.command_stand_in(&t).expect("down");
        assert_eq!((cut.tick, cut.thrust_n, cut.status), (1, 0.0, status::DOWN));
    }

    #[test]
    fn the_recorded_measurement_is_the_estimators_and_a_restart_empties_its_end() {
        let mut a = TickAssembler::new();
        for k in 0..5 {
            let _ = a.measurement(&tick(k), measurement(k));
        }
        let mut t = tick(5);
        t.faults.links[LinkId::Measurement.index()] =
            LinkDirective { lag_ticks: 2, cause: Cause::Delay as u32, ..Default::default() };
        let m = a.measurement(&t, measurement(5)).expect("in history");
        assert_eq!((m.tick, m.status), (3, status::DELAYED_INPUT));
        a.restart(Role::Estimator);
        let m = a.measurement(&t, measurement(5)).expect("held");
        assert_eq!((m.tick, m.status), (5, status::STALE_INPUT), "a cold estimator has nothing from before");
    }
}
