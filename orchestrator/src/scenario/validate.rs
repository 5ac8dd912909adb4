//! Checking a scenario: every value, with the dotted path of the field that is wrong. Each part
//! of the scenario is checked by the type that owns it; this file puts them in their tables and
//! checks what spans tables (moving air needs drag, a role cannot crash while it is down).

use crate::faults::FaultConfig;
use crate::field::{FieldError, fail};

use super::Scenario;

/// The longest RK4 step for a first-order lag, in lags (its stability limit is about 2.785).
const MAX_STEP_PER_LAG: f64 = 2.5;
/// The airspeed at which quadratic drag's stiffness is checked, m/s: a quadrotor's top speed in
/// a strong wind. Drag `k v²` acts on a speed change as a lag of `m / (2 k v)`.
const DRAG_CHECK_AIRSPEED_MPS: f64 = 30.0;

impl Scenario {
    /// Checks every value; the error's field is the dotted path from the scenario's root.
    pub fn validate(&self) -> Result<(), FieldError> {
        self.validate_basics()?;
        self.validate_world()?;
        self.validate_faults()?;
        self.validate_roles()?;
        self.validate_run()
    }

    /// Name, duration, rate, settled window, initial state.
    fn validate_basics(&self) -> Result<(), FieldError> {
        if self.name.is_empty() || !self.name.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_') {
            return fail(
                "name",
                format!("must be non-empty and use only letters, digits, - and _, got {:?}", self.name),
            );
        }
        if !(self.duration_s.is_finite() && self.duration_s > 0.0) {
            return fail("duration_s", format!("must be positive, got {}", self.duration_s));
        }
        if !(self.rate_hz.is_finite() && self.rate_hz >= 1.0 && self.rate_hz <= 1e6) {
            return fail("rate_hz", format!("must lie in [1, 1e6] Hz, got {}", self.rate_hz));
        }
        if self.ticks() == 0 {
            return fail("duration_s", "is shorter than one control period");
        }
        if self.plant.ground.is_some() && self.initial.pos_world_m[2] < 0.0 {
            return fail(
                "initial.pos_world_m",
                format!("starts {} m below the ground ([plant.ground] is at z = 0)", -self.initial.pos_world_m[2]),
            );
        }
        let settle = self.settle_window_s();
        if !(settle.is_finite() && settle >= 0.0 && settle < self.duration_s) {
            return fail("settle_s", format!("must lie in [0, duration_s = {}), got {settle}", self.duration_s));
        }
        for (f, v) in [
            ("initial.pos_world_m", &self.initial.pos_world_m),
            ("initial.vel_world_mps", &self.initial.vel_world_mps),
            ("initial.euler_rad", &self.initial.euler_rad),
            ("initial.omega_body_rad_s", &self.initial.omega_body_rad_s),
        ] {
            if !v.iter().all(|x| x.is_finite()) {
                return fail(f, "every number must be finite");
            }
        }
        Ok(())
    }

    /// The vehicle, the reference and the air it flies in.
    fn validate_world(&self) -> Result<(), FieldError> {
        self.plant.validate().map_err(|e| {
            let (field, reason) = e.field_and_reason();
            FieldError { field: format!("plant.{field}"), reason }
        })?;
        self.validate_step()?;
        self.sensors.resolve(self.rate_hz).map_err(|plant::sensors::SensorError { field, reason }| FieldError {
            field: format!("sensors.{field}"),
            reason,
        })?;
        self.reference.validate().map_err(|e| e.within("reference"))?;
        self.wind.validate().map_err(|e| e.within("wind"))?;
        for (i, w) in self.disturbances.iter().enumerate() {
            w.validate().map_err(|e| e.within(&format!("disturbances[{i}]")))?;
        }
        let moving_air = std::iter::once(("wind".to_string(), &self.wind))
            .chain(self.disturbances.iter().enumerate().map(|(i, w)| (format!("disturbances[{i}]"), w)))
            .find(|(_, w)| w.moves_air());
        // Moving air acts through the airframe's drag, or through the rotors' aerodynamics (all of
        // them from the airspeed).
        let aero = self.plant.rotors.as_ref().and_then(|r| r.aero.as_ref()).is_some_and(|a| {
            a.parasitic_drag_n_per_mps2.iter().any(|c| *c != 0.0)
                || [
                    a.rotor_drag_kg_per_rad,
                    a.induced_inflow_kg_per_rad,
                    a.translational_lift_n_per_mps2,
                    a.flapping_kg_m_per_rad,
                ]
                .iter()
                .any(|c| *c != 0.0)
        });
        if let Some((table, _)) = moving_air
            && !self.plant.drag.is_active()
            && !aero
        {
            return fail(
                format!("{table}.kind"),
                "moves the air, which acts on the vehicle only through its drag: set plant.drag \
                 (e.g. linear_n_s_per_m = [0.3, 0.3, 0.3]), or give the rotors their aerodynamics (plant.rotors.aero)",
            );
        }
        Ok(())
    }

    /// The motors' lag against the integration step: RK4 integrates a first-order lag `τ` only
    /// in steps up to about 2.8 τ (past it the speeds blow up at the first tick); this keeps a
    /// margin.
    fn validate_step(&self) -> Result<(), FieldError> {
        let substeps = f64::from(self.plant.substeps.max(1));
        let step_s = 1.0 / (self.rate_hz * substeps);
        // Every first-order lag the integrator must follow: the motors', and drag's on the
        // vehicle's speed (`m / c` for linear drag, `m / (2 k v)` for quadratic at a high airspeed).
        let mut lags: Vec<(String, f64)> = Vec::new();
        if let Some(r) = &self.plant.rotors {
            lags.push(("plant.rotors.tau_up_s".into(), r.tau_up_s));
            lags.push(("plant.rotors.tau_down_s".into(), r.tau_down_s));
        }
        let m = self.plant.mass_kg;
        for (i, c) in self.plant.drag.linear_n_s_per_m.iter().enumerate() {
            lags.push((format!("plant.drag.linear_n_s_per_m[{i}]"), m / c));
        }
        for (i, k) in self.plant.drag.quadratic_n_s2_per_m2.iter().enumerate() {
            lags.push((format!("plant.drag.quadratic_n_s2_per_m2[{i}]"), m / (2.0 * k * DRAG_CHECK_AIRSPEED_MPS)));
        }
        let Some((field, tau)) = lags.into_iter().filter(|(_, tau)| *tau > 0.0).min_by(|a, b| a.1.total_cmp(&b.1))
        else {
            return Ok(());
        };
        if step_s > MAX_STEP_PER_LAG * tau {
            let needed = (1.0 / (self.rate_hz * MAX_STEP_PER_LAG * tau)).ceil();
            let what = if field.starts_with("plant.drag") {
                format!("drag this strong on {m} kg acts as a lag of {tau:.3e} s")
            } else {
                format!("a lag of {tau} s")
            };
            return fail(
                field,
                format!(
                    "{what}, which cannot be integrated in steps of {:.3e} s (rate_hz = {}, plant.substeps = {}): it \
                     needs plant.substeps >= {needed}, or a lag of at least {:.3e} s",
                    step_s,
                    self.rate_hz,
                    self.plant.substeps,
                    step_s / MAX_STEP_PER_LAG
                ),
            );
        }
        Ok(())
    }

    /// Each fault, and crashes against each other: a role cannot crash again before it is back.
    fn validate_faults(&self) -> Result<(), FieldError> {
        let rotors = self.plant.rotors.as_ref().and_then(|r| plant::rotors::Rotors::new(r).ok()).map(|r| r.count());
        for (i, f) in self.faults.iter().enumerate() {
            f.validate().map_err(|e| e.within(&format!("faults[{i}]")))?;
            if let FaultConfig::RotorFailure { rotor, .. } = f {
                match rotors {
                    None => {
                        return fail(
                            format!("faults[{i}].kind"),
                            "a rotor_failure needs a vehicle with rotors ([plant.rotors] or plant.vehicle)",
                        );
                    }
                    Some(n) if *rotor >= n => {
                        return fail(
                            format!("faults[{i}].rotor"),
                            format!("the vehicle has {n} rotors, numbered 0 to {}; got {rotor}", n - 1),
                        );
                    }
                    Some(_) => {}
                }
            }
        }
        let crashes: Vec<(usize, lockstep::Role, u64, u64)> = self
            .faults
            .iter()
            .enumerate()
            .filter_map(|(i, f)| match f {
                FaultConfig::Crash { role, at_s, restart_after_ticks, .. } => {
                    let at = crate::time::tick_at(*at_s, self.rate_hz);
                    Some((i, *role, at, at + (*restart_after_ticks).max(0) as u64))
                }
                _ => None,
            })
            .collect();
        for &(i, role, at, back) in &crashes {
            if let Some(&(j, ..)) =
                crashes.iter().find(|(j, r, other_at, _)| *j != i && *r == role && (at..back).contains(other_at))
            {
                return fail(format!("faults[{j}].at_s"), format!("{role} is still down then (back at tick {back})"));
            }
        }
        Ok(())
    }

    /// The estimator's and the controller's parameters, and the components' commands.
    fn validate_roles(&self) -> Result<(), FieldError> {
        // Only the kind that flies is checked: its keys are the only ones built.
        match self.estimator.kind {
            estimator::EstimatorKind::Differentiator => {
                let differentiator = &self.estimator.differentiator;
                differentiator.validate().map_err(|e| FieldError::new("estimator.differentiator", e.to_string()))?;
                if let Some(z_yaw) = &self.estimator.z_yaw {
                    z_yaw.validate().map_err(|e| FieldError::new("estimator.z_yaw", e.to_string()))?;
                }
            }
            estimator::EstimatorKind::Observer => self
                .estimator
                .observer
                .validate(Some(1.0 / self.rate_hz))
                .map_err(|e| FieldError::new(format!("estimator.observer.{}", e.field), e.reason))?,
            estimator::EstimatorKind::Ekf => self
                .estimator
                .ekf
                .validate()
                .map_err(|e| FieldError::new(format!("estimator.ekf.{}", e.field), e.reason))?,
        }
        self.controller.validate().map_err(|controller::ControllerError::Param { field, reason }| FieldError {
            field: format!("controller.{field}"),
            reason,
        })?;
        self.validate_pairing()?;
        for (role, spec) in [
            ("plant", &self.components.plant),
            ("estimator", &self.components.estimator),
            ("controller", &self.components.controller),
        ] {
            if let Some(cmd) = &spec.command
                && (cmd.is_empty() || cmd[0].is_empty())
            {
                return fail(format!("components.{role}.command"), "must name a program");
            }
        }
        Ok(())
    }

    /// The full-state estimator needs an IMU to fuse, and the model-based law a full-state
    /// estimate (a swapped-in component may bring either).
    fn validate_pairing(&self) -> Result<(), FieldError> {
        let built_in = |spec: &super::ComponentSpec| spec.command.is_none();
        if self.estimator.kind == estimator::EstimatorKind::Ekf
            && built_in(&self.components.estimator)
            && built_in(&self.components.plant)
            && !self.sensors.has_imu()
        {
            return fail(
                "estimator.kind",
                "\"ekf\" fuses an IMU: declare [sensors.gyro] and [sensors.accel] (e.g. preset = \"mems-gyro\", \"mems-accel\")",
            );
        }
        if self.controller.kind == controller::ControllerKind::Betaflight && built_in(&self.components.controller) {
            // Its gyro and PID loop run at the tick's rate, one sample a tick.
            firmware::bridge::BetaflightParams::loop_hz(1.0 / self.rate_hz)
                .map_err(|reason| FieldError::new("rate_hz", format!("controller.kind = \"betaflight\": {reason}")))?;
            if !self.sensors.has_imu() && built_in(&self.components.plant) {
                return fail(
                    "controller.kind",
                    "\"betaflight\" flies on its own IMU: declare [sensors.gyro] and [sensors.accel] (e.g. preset = \"mems-gyro\", \"mems-accel\")",
                );
            }
        }
        if self.controller.kind == controller::ControllerKind::Model
            && built_in(&self.components.estimator)
            && self.estimator.kind != estimator::EstimatorKind::Ekf
        {
            return fail(
                "controller.kind",
                "\"model\" flies on a full-state estimate: set estimator.kind = \"ekf\" (or bring an estimator that sends one)",
            );
        }
        Ok(())
    }

    /// How the run is carried out.
    fn validate_run(&self) -> Result<(), FieldError> {
        let run = &self.run;
        if !(run.watchdog_s.is_finite() && run.watchdog_s > 0.0) {
            return fail("run.watchdog_s", format!("must be positive, got {}", run.watchdog_s));
        }
        if !(run.startup_timeout_s.is_finite() && run.startup_timeout_s > 0.0) {
            return fail("run.startup_timeout_s", format!("must be positive, got {}", run.startup_timeout_s));
        }
        if lockstep::WaitStrategy::parse(&run.wait).is_none() {
            return fail("run.wait", format!("must be block, spin, hybrid or hybrid:<µs>, got {:?}", run.wait));
        }
        run.abort_if.validate().map_err(|e| e.within("run.abort_if"))?;
        run.recovery.validate().map_err(|e| e.within("run.recovery"))?;
        if !(1..=1024).contains(&run.window_ticks) {
            return fail("run.window_ticks", format!("must lie in 1..=1024, got {}", run.window_ticks));
        }
        Ok(())
    }
}
