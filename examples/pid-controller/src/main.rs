//! A cascaded PID controller on the full true state, swapped in for the built-in controller.
//!
//! It shows the component contract end to end and depends on nothing but the `lockstep` crate:
//! open the clock and the inputs, say ready, then answer every tick with a command for that tick.
//! The outer loop turns position error into a desired acceleration (PID with the reference's
//! feed-forward), the inner loop turns the resulting desired tilt into torques (PD on angle and
//! rate). Gains are plain constants here: this is an honest baseline, not a tuned product.

use lockstep::samples::{CommandSample, StateSample, TickSample};
use lockstep::{Role, Runtime, RuntimeError};

/// Vehicle the example assumes (the paper's).
const MASS_KG: f64 = 1.0;
const GRAVITY_MPS2: f64 = 9.81;
const INERTIA_KG_M2: [f64; 3] = [0.62, 0.62, 1.24];
/// Outer position loop: natural frequency and damping of each axis.
const POS_OMEGA_RAD_S: f64 = 2.0;
const POS_ZETA: f64 = 1.0;
/// Integral gain of the outer loop, 1/s³.
const POS_KI: f64 = 1.0;
/// Inner attitude loop: natural frequency and damping.
const ATT_OMEGA_RAD_S: f64 = 12.0;
const ATT_ZETA: f64 = 0.9;
/// Largest tilt the outer loop may ask for, rad.
const MAX_TILT_RAD: f64 = 0.6;

#[derive(Default)]
struct Pid {
    integral: [f64; 3],
}

impl Pid {
    fn step(&mut self, tick: &TickSample, s: &StateSample) -> CommandSample {
        let r = &tick.reference;
        let dt = tick.period_s();
        let kp = POS_OMEGA_RAD_S * POS_OMEGA_RAD_S;
        let kd = 2.0 * POS_ZETA * POS_OMEGA_RAD_S;
        let mut acc = [0.0; 3];
        for i in 0..3 {
            let e = r.pos_m[i] - s.pos_world_m[i];
            let de = r.vel_mps[i] - s.vel_world_mps[i];
            self.integral[i] += e * dt;
            acc[i] = r.acc_mps2[i] + kp * e + kd * de + POS_KI * self.integral[i];
        }
        // Desired thrust vector in the world frame, then its tilt for yaw ψ.
        let fz = MASS_KG * (acc[2] + GRAVITY_MPS2);
        let [phi, theta, psi] = s.euler_rad;
        let (sp, cp) = psi.sin_cos();
        let ax = acc[0] * cp + acc[1] * sp;
        let ay = acc[0] * sp - acc[1] * cp;
        let theta_d = (ax / (acc[2] + GRAVITY_MPS2)).atan().clamp(-MAX_TILT_RAD, MAX_TILT_RAD);
        let phi_d = (ay / (acc[2] + GRAVITY_MPS2)).atan().clamp(-MAX_TILT_RAD, MAX_TILT_RAD);
        let thrust = fz / (phi.cos() * theta.cos()).max(0.5);
        let ka = ATT_OMEGA_RAD_S * ATT_OMEGA_RAD_S;
        let kr = 2.0 * ATT_ZETA * ATT_OMEGA_RAD_S;
        let w = s.omega_body_rad_s;
        let torque = [
            INERTIA_KG_M2[0] * (ka * (phi_d - phi) - kr * w[0]),
            INERTIA_KG_M2[1] * (ka * (theta_d - theta) - kr * w[1]),
            INERTIA_KG_M2[2] * (ka * (r.yaw_rad - psi) - kr * w[2]),
        ];
        CommandSample {
            tick: tick.tick,
            thrust_n: thrust.max(0.0),
            torque_nm: torque,
            raw_thrust_n: thrust,
            raw_torque_nm: torque,
            ..Default::default()
        }
    }
}

fn run() -> Result<(), RuntimeError> {
    let rt = Runtime::from_env(Role::Controller)?;
    let mut clock = rt.clock()?;
    let mut states = rt.input::<StateSample>()?;
    let commands = rt.output::<CommandSample>()?;
    rt.ready()?;
    let mut pid = Pid::default();
    while let Some(tick) = clock.next_tick()? {
        let state = states.wait_for(tick.tick)?;
        commands.publish(&pid.step(&tick, &state))?;
    }
    Ok(())
}

fn main() -> std::process::ExitCode {
    match run() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("pid-controller: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}
