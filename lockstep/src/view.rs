//! What each role's code can read of a tick: the clock as that role would have it on a vehicle.
//!
//! The wire's [`TickSample`] carries more than any component may see: the true disturbance
//! acting on the plant and the fault directives of the tick. The runtime reads the directives
//! (they decide what arrives on each input, see [`crate::faults`]) and hands the component a view
//! with only what its role has:
//!
//! | role | tick, `t_s` | `period_s` | reference | disturbance |
//! |---|---|---|---|---|
//! | plant | yes | nominal | no | yes (it is the physics) |
//! | estimator | yes | its own, with clock drift | yes (the errors (57) are taken against it) | no |
//! | controller | yes | its own, with clock drift | yes | no |
//!
//! Nothing else of the tick reaches component code: the directives stay inside the runtime
//! (private fields, not printed by `Debug`), and no view holds the true state.
//!
//! ```compile_fail
//! // A controller's view has no disturbance.
//! fn f(t: &lockstep::ControllerTick) -> [f64; 3] { t.disturbance.force_world_n }
//! ```
//! ```
//! // (The same function on the plant's view compiles: the failure above is the missing field.)
//! fn f(t: &lockstep::PlantTick) -> [f64; 3] { t.disturbance.force_world_n }
//! ```
//! ```compile_fail
//! // Nor can it reach the fault directives.
//! fn f(t: &lockstep::ControllerTick) -> u32 { t.directives.links[0].mode }
//! ```

use crate::Role;
use crate::samples::{DisturbanceSample, FaultDirectives, ReferenceSample, TickSample};

/// `T`, s, as a role sees it: the nominal period with the role's clock drift (eq. of the drift
/// fault: `T (1 + ppm·1e-6)`).
fn period_s(tick: &TickSample, role: Role) -> f64 {
    tick.period_ns as f64 * 1e-9 * (1.0 + tick.faults.role(role).drift_ppm * 1e-6)
}

/// The plant's view of tick `k`.
#[derive(Clone, Copy)]
pub struct PlantTick {
    /// `k`.
    pub tick: u64,
    /// `t_k`, s.
    pub t_s: f64,
    /// `T`, s.
    pub period_s: f64,
    /// The disturbance acting over `[t_k, t_{k+1})`.
    pub disturbance: DisturbanceSample,
    directives: FaultDirectives,
}

impl PlantTick {
    /// The vehicle's own faults over `[t_k, t_{k+1})`: which rotors have failed, and to what.
    pub fn vehicle(&self) -> &crate::samples::VehicleDirective {
        &self.directives.vehicle
    }
}

/// The estimator's view of tick `k`.
#[derive(Clone, Copy)]
pub struct EstimatorTick {
    /// `k`.
    pub tick: u64,
    /// `t_k`, s.
    pub t_s: f64,
    /// `T` as this role's clock has it (with drift), s.
    pub period_s: f64,
    /// The desired trajectory at `t_k`.
    pub reference: ReferenceSample,
    directives: FaultDirectives,
}

/// The controller's view of tick `k`.
#[derive(Clone, Copy)]
pub struct ControllerTick {
    /// `k`.
    pub tick: u64,
    /// `t_k`, s.
    pub t_s: f64,
    /// `T` as this role's clock has it (with drift), s.
    pub period_s: f64,
    /// The desired trajectory at `t_k`, with its derivatives.
    pub reference: ReferenceSample,
    directives: FaultDirectives,
}

pub(crate) mod sealed {
    /// What the runtime reads of a view and component code cannot (the trait is unnameable).
    pub trait Wire {
        fn directives(&self) -> &crate::samples::FaultDirectives;
    }
}

/// A role's view of a tick.
pub trait View: sealed::Wire + Copy + core::fmt::Debug + 'static {
    /// The role it belongs to.
    const ROLE: Role;
    /// The view of `tick` (the orchestrator's in-process loop makes them the same way).
    fn from_wire(tick: &TickSample) -> Self;
    /// `k`.
    fn tick(&self) -> u64;
}

macro_rules! view {
    ($ty:ident, $role:expr, $field:ident) => {
        impl sealed::Wire for $ty {
            fn directives(&self) -> &FaultDirectives {
                &self.directives
            }
        }
        impl View for $ty {
            const ROLE: Role = $role;
            fn from_wire(t: &TickSample) -> Self {
                Self {
                    tick: t.tick,
                    t_s: t.t_s(),
                    period_s: period_s(t, $role),
                    $field: t.$field,
                    directives: t.faults,
                }
            }
            fn tick(&self) -> u64 {
                self.tick
            }
        }
        impl core::fmt::Debug for $ty {
            fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
                f.debug_struct(stringify!($ty))
                    .field("tick", &self.tick)
                    .field("t_s", &self.t_s)
                    .field("period_s", &self.period_s)
                    .field(stringify!($field), &self.$field)
                    .finish_non_exhaustive()
            }
        }
    };
}

view!(PlantTick, Role::Plant, disturbance);
view!(EstimatorTick, Role::Estimator, reference);
view!(ControllerTick, Role::Controller, reference);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_view_holds_what_its_role_has_and_nothing_else() {
        let mut t = TickSample { tick: 7, t_ns: 7_000_000, period_ns: 1_000_000, ..Default::default() };
        t.reference.pos_m = [1.0, 2.0, 3.0];
        t.disturbance.force_world_n = [0.5, 0.0, 0.0];
        t.faults.roles[Role::Controller as usize].drift_ppm = 100.0;
        t.faults.links[0].lag_ticks = 3;
        let p = PlantTick::from_wire(&t);
        let c = ControllerTick::from_wire(&t);
        let e = EstimatorTick::from_wire(&t);
        assert_eq!((p.tick, p.t_s, p.period_s, p.disturbance.force_world_n[0]), (7, 7e-3, 1e-3, 0.5));
        assert_eq!((c.reference.pos_m, c.period_s), ([1.0, 2.0, 3.0], 1e-3 * (1.0 + 1e-4)));
        assert_eq!(e.period_s, 1e-3);
        // Debug shows what the role may read; the directives and the disturbance stay out.
        let shown = format!("{c:?}");
        assert!(shown.contains("reference") && !shown.contains("disturbance") && !shown.contains("lag"), "{shown}");
        let shown = format!("{p:?}");
        assert!(shown.contains("disturbance") && !shown.contains("reference") && !shown.contains("lag"), "{shown}");
        // The runtime still reads the directives through the sealed trait.
        assert_eq!(sealed::Wire::directives(&c).links[0].lag_ticks, 3);
    }
}
