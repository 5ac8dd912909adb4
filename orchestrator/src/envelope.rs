//! When a run is lost: the true state non-finite, or out of the envelope of `run.abort_if`.
//! A lost run stops at that tick (recorded, the recordings finalized up to it) with status
//! `diverged`, whatever loop runs it.

use serde::{Deserialize, Serialize};

use trace::TickRecord;

/// The envelope a flight must stay in (`[run.abort_if]`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AbortIf {
    /// Largest distance of the true position from the reference, m. Default 50.
    pub position_error_m: f64,
    /// Largest tilt of the thrust axis from the vertical, `acos(cos φ cos θ)`, degrees. Default 90
    /// (past it the thrust pulls the vehicle down).
    pub tilt_deg: f64,
    /// Largest speed, m/s. Default 50.
    pub speed_mps: f64,
}

impl Default for AbortIf {
    fn default() -> Self {
        Self { position_error_m: 50.0, tilt_deg: 90.0, speed_mps: 50.0 }
    }
}

/// Why and where a run was lost.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Lost {
    /// The first tick out of bounds.
    pub tick: u64,
    /// Its simulated time, s.
    pub t_s: f64,
    /// The first quantity out of bounds: `position error`, `tilt`, `speed`, or `state` (not finite).
    pub quantity: &'static str,
    /// Its value (absent when it is not finite).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub value: Option<f64>,
    /// The bound it crossed (absent for a non-finite state).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub limit: Option<f64>,
    /// Its unit.
    pub unit: &'static str,
}

impl core::fmt::Display for Lost {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "diverged at tick {} (t = {:.3} s): ", self.tick, self.t_s)?;
        match (self.value, self.limit) {
            (Some(v), Some(l)) => write!(f, "{} {v:.3} {u} > {l} {u}", self.quantity, u = self.unit),
            _ => write!(f, "the true {} is not finite", self.quantity),
        }
    }
}

impl AbortIf {
    /// Checks that the bounds are usable.
    pub fn validate(&self) -> Result<(), crate::field::FieldError> {
        use crate::field::fail;
        for (field, v) in
            [("position_error_m", self.position_error_m), ("tilt_deg", self.tilt_deg), ("speed_mps", self.speed_mps)]
        {
            if !(v.is_finite() && v > 0.0) {
                return fail(field, format!("must be positive, got {v}"));
            }
        }
        Ok(())
    }

    /// The first reason tick `r` (with its `derived` quantities) is out of bounds, if it is.
    pub fn check(&self, r: &TickRecord, derived: &Derived) -> Option<Lost> {
        let s = &r.state;
        let lost = |quantity, value: Option<f64>, limit: Option<f64>, unit| Lost {
            tick: r.tick.tick,
            t_s: r.tick.t_s(),
            quantity,
            value,
            limit,
            unit,
        };
        let finite = s.pos_world_m.iter().chain(&s.vel_world_mps).chain(&s.euler_rad).chain(&s.omega_body_rad_s);
        if !finite.into_iter().all(|v| v.is_finite()) {
            return Some(lost("state", None, None, ""));
        }
        let [ex, ey, ez] = derived.error_m;
        let e = (ex.powi(2) + ey.powi(2) + ez.powi(2)).sqrt();
        if e > self.position_error_m {
            return Some(lost("position error", Some(e), Some(self.position_error_m), "m"));
        }
        let tilt_deg = derived.tilt_rad.to_degrees();
        if tilt_deg > self.tilt_deg {
            return Some(lost("tilt", Some(tilt_deg), Some(self.tilt_deg), "deg"));
        }
        let v = s.vel_world_mps;
        let speed = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        if speed > self.speed_mps {
            return Some(lost("speed", Some(speed), Some(self.speed_mps), "m/s"));
        }
        None
    }
}

/// The quantities of a record that more than one step uses, computed once.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Derived {
    /// `ξ − ξ_d`, the true position's error, m.
    pub error_m: [f64; 3],
    /// The tilt of the thrust axis from the vertical, `acos(cos φ cos θ)`, rad.
    pub tilt_rad: f64,
}

impl Derived {
    /// The derived quantities of `r`.
    pub fn of(r: &TickRecord) -> Self {
        let (p, d) = (r.state.pos_world_m, r.tick.reference.pos_m);
        Self {
            error_m: [p[0] - d[0], p[1] - d[1], p[2] - d[2]],
            tilt_rad: lockstep::frames::tilt_rad(&r.state.euler_rad),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(f: impl FnOnce(&mut TickRecord)) -> TickRecord {
        let mut r = TickRecord::default();
        r.tick.tick = 1234;
        r.tick.t_ns = 1_234_000_000;
        f(&mut r);
        r
    }

    fn check(a: &AbortIf, r: TickRecord) -> Option<Lost> {
        a.check(&r, &Derived::of(&r))
    }

    #[test]
    fn derived_quantities_are_the_error_and_the_tilt() {
        let mut r = TickRecord::default();
        r.state.pos_world_m = [1.0, 2.0, 3.0];
        r.tick.reference.pos_m = [0.5, 2.5, 3.0];
        r.state.euler_rad = [0.3, 0.0, 1.0];
        let d = Derived::of(&r);
        assert_eq!(d.error_m, [0.5, -0.5, 0.0]);
        assert!((d.tilt_rad - 0.3).abs() < 1e-12);
    }

    #[test]
    fn each_bound_and_a_non_finite_state_is_named_with_its_tick() {
        let a = AbortIf::default();
        assert_eq!(check(&a, record(|_| {})), None);
        let far = check(&a, record(|r| r.state.pos_world_m = [30.0, 40.0, 0.1])).expect("lost");
        assert_eq!((far.tick, far.quantity), (1234, "position error"));
        assert!(far.to_string().starts_with("diverged at tick 1234 (t = 1.234 s): position error 50.000"), "{far}");
        let tilted = check(&a, record(|r| r.state.euler_rad = [2.0, 0.0, 0.0])).expect("lost");
        assert_eq!(tilted.quantity, "tilt");
        let fast = check(&a, record(|r| r.state.vel_world_mps = [0.0, 0.0, -51.0])).expect("lost");
        assert_eq!((fast.quantity, fast.value), ("speed", Some(51.0)));
        let nan = check(&a, record(|r| r.state.omega_body_rad_s[1] = f64::NAN)).expect("lost");
        assert_eq!(nan.to_string(), "diverged at tick 1234 (t = 1.234 s): the true state is not finite");
        // Just inside every bound: still flying.
        let edge = record(|r| {
            r.state.pos_world_m = [49.9, 0.0, 0.0];
            r.state.vel_world_mps = [49.9, 0.0, 0.0];
            r.state.euler_rad = [89.9f64.to_radians(), 0.0, 0.0];
        });
        assert_eq!(check(&a, edge), None);
        assert!(AbortIf { tilt_deg: 0.0, ..a }.validate().is_err());
    }
}
