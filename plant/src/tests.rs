//! The plant's unit tests: the integrator, the models, the rotors in the loop, the ground, the
//! command levels, the battery and the motor noise.

use super::*;
use nalgebra::Vector3;

fn tumbling() -> State {
    State {
        pos_world_m: Vector3::new(0.1, -0.2, 5.0),
        vel_world_mps: Vector3::new(1.0, 0.5, 2.0),
        euler_rad: Vector3::new(0.2, -0.1, 0.3),
        omega_body_rad_s: Vector3::new(1.5, -0.7, 2.0),
    }
}

fn energy_j(p: &PlantParams, x: &State) -> f64 {
    let i = Vector3::from(p.inertia_kg_m2);
    0.5 * p.mass_kg * x.vel_world_mps.norm_squared()
        + p.mass_kg * p.gravity_mps2 * x.pos_world_m.z
        + 0.5 * x.omega_body_rad_s.component_mul(&i).dot(&x.omega_body_rad_s)
}

fn momentum_world(p: &PlantParams, x: &State) -> Vector3<f64> {
    let i = Vector3::from(p.inertia_kg_m2);
    model::world_from_body(&x.euler_rad) * x.omega_body_rad_s.component_mul(&i)
}

#[test]
fn free_fall_and_free_rotation_conserve_energy_and_angular_momentum() {
    // Asymmetric inertia, so the gyroscopic term ω × Iω is exercised.
    let params = PlantParams { inertia_kg_m2: [0.62, 0.8, 1.24], substeps: 10, ..Default::default() };
    let mut plant = Plant::new(params.clone(), tumbling()).expect("valid");
    let (e0, l0) = (energy_j(&params, plant.state()), momentum_world(&params, plant.state()));
    for _ in 0..1000 {
        plant.step(&Input::default(), &Disturbance::default(), 1e-3);
    }
    let x = plant.state();
    assert!((energy_j(&params, x) - e0).abs() < 1e-9 * e0.abs().max(1.0));
    assert!((momentum_world(&params, x) - l0).norm() < 1e-9);
    // Ballistic translation: exact for RK4 (a quadratic in time).
    let t = 1.0;
    let expect_z = 5.0 + 2.0 * t - 0.5 * params.gravity_mps2 * t * t;
    assert!((x.pos_world_m.z - expect_z).abs() < 1e-9);
}

#[test]
fn rk4_converges_at_fourth_order() {
    let params = PlantParams::default();
    let u = Input { thrust_n: 11.0, torque_body_nm: Vector3::new(0.05, -0.03, 0.02) };
    let d = Disturbance { force_world_n: Vector3::new(0.5, -0.2, 0.0), ..Default::default() };
    let integrate = |steps: usize| {
        let mut x = tumbling();
        let h = 1.0 / steps as f64;
        for _ in 0..steps {
            x = rk4_step(&params, &x, &u, &d, h);
        }
        x
    };
    let truth = integrate(20_000);
    let err = |x: State| (x.to_array().iter().zip(truth.to_array()).map(|(a, b)| (a - b).powi(2))).sum::<f64>().sqrt();
    let (e1, e2) = (err(integrate(50)), err(integrate(100)));
    let order = (e1 / e2).log2();
    assert!((3.8..4.3).contains(&order), "observed order {order} ({e1} / {e2})");
}

#[test]
fn hover_thrust_balances_gravity_and_tilt_accelerates_as_eq_10() {
    let params = PlantParams::default();
    let weight = params.mass_kg * params.gravity_mps2;
    let x = State { euler_rad: Vector3::new(0.0, 0.1, 0.0), ..Default::default() };
    let dx = model::derivative(&params, &x, &Input { thrust_n: weight, ..Default::default() }, &Disturbance::default());
    // (10): m ẍ = (cψ sθ cφ + sψ sφ) u1, m z̈ = −mg + cφ cθ u1.
    assert!((dx.d_vel.x - 0.1f64.sin() * weight / params.mass_kg).abs() < 1e-12);
    assert!((dx.d_vel.z - (0.1f64.cos() - 1.0) * params.gravity_mps2).abs() < 1e-12);
    // Positive roll pushes towards −y, as in (13).
    let x = State { euler_rad: Vector3::new(0.1, 0.0, 0.0), ..Default::default() };
    let dx = model::derivative(&params, &x, &Input { thrust_n: weight, ..Default::default() }, &Disturbance::default());
    assert!(dx.d_vel.y < 0.0);
}

#[test]
fn reduced_model_matches_full_model_near_hover() {
    let full = PlantParams::default();
    let reduced = PlantParams { model: Model::Reduced, ..Default::default() };
    let x = State {
        euler_rad: Vector3::new(1e-3, -2e-3, 1e-3),
        omega_body_rad_s: Vector3::new(1e-3, 1e-3, -1e-3),
        ..Default::default()
    };
    let u = Input { thrust_n: 9.81, torque_body_nm: Vector3::new(0.01, 0.02, -0.01) };
    let a = model::derivative(&full, &x, &u, &Disturbance::default());
    let b = model::derivative(&reduced, &x, &u, &Disturbance::default());
    assert!((a.d_omega - b.d_omega).norm() < 1e-5);
    assert!((a.d_euler - b.d_euler).norm() < 1e-5);
    assert!((a.d_vel - b.d_vel).norm() < 1e-12);
}

#[test]
fn rotor_layer_is_the_inverse_of_eq_9_and_clips_each_rotor() {
    let rotor =
        RotorParams { arm_length_m: 0.25, moment_per_thrust_m: 0.02, min_rotor_thrust_n: 0.0, max_rotor_thrust_n: 4.0 };
    let u = Input { thrust_n: 10.0, torque_body_nm: Vector3::new(0.1, -0.05, 0.01) };
    let f = rotor.rotor_thrusts_n(&u);
    assert!(f.iter().all(|fi| (0.0..=4.0).contains(fi)));
    let back = rotor.wrench(&f);
    assert!((back.thrust_n - u.thrust_n).abs() < 1e-12);
    assert!((back.torque_body_nm - u.torque_body_nm).norm() < 1e-12);
    // Asking more than four rotors can give saturates every rotor at its maximum.
    let clipped = rotor.saturate(&Input { thrust_n: 100.0, ..Default::default() });
    assert!((clipped.thrust_n - 16.0).abs() < 1e-12);
}

#[test]
fn bad_parameters_name_the_field() {
    let p = PlantParams { mass_kg: -1.0, ..Default::default() };
    assert!(matches!(Plant::new(p, State::default()), Err(PlantError::Param { field: "mass_kg", .. })));
    let p = PlantParams { substeps: 0, ..Default::default() };
    assert!(matches!(Plant::new(p, State::default()), Err(PlantError::Param { field: "substeps", .. })));
}

fn with_rotors(tau_up_s: f64, tau_down_s: f64) -> PlantParams {
    let rotors = rotors::RotorsParams { tau_up_s, tau_down_s, ..Default::default() };
    PlantParams { mass_kg: 0.5, inertia_kg_m2: [3.65e-3, 3.68e-3, 7.03e-3], rotors: Some(rotors), ..Default::default() }
}

#[test]
fn with_rotors_a_hover_command_holds_and_the_motors_start_at_hover_speed() {
    let p = with_rotors(0.005, 0.005);
    let mut plant = Plant::new(p.clone(), State::default()).expect("valid");
    let hover = (0.5 * 9.81 / (4.0 * 5.57e-6f64)).sqrt();
    let (speeds, _) = plant.rotor_speeds().expect("rotors");
    assert!(speeds.iter().all(|w| (w - hover).abs() < 1e-9), "{speeds:?}");
    let u = Input { thrust_n: 0.5 * 9.81, ..Input::default() };
    for _ in 0..1000 {
        plant.step(&u, &Disturbance::default(), 1e-3);
    }
    assert!(plant.state().to_array().iter().all(|v| v.abs() < 1e-9), "{:?}", plant.state());
    let (_, allocation) = plant.rotor_speeds().expect("rotors");
    assert_eq!(allocation.map(|a| a.saturation), Some(rotors::Saturation::None));
}

#[test]
fn a_thrust_step_climbs_as_the_motor_lags_closed_form_says() {
    // From hover speed ω0 the motors lag to ωc with τ: T(t) = 4 k (ωc + Δ e^{−t/τ})², Δ = ω0 − ωc,
    // and z(t) = (4k/m)[ωc² t²/2 + 2 ωc Δ τ (t − τ(1 − e^{−t/τ})) + Δ² (τ/2)(t − (τ/2)(1 − e^{−2t/τ}))] − g t²/2.
    for (tau_up, tau_down, factor) in [(0.02, 0.05, 1.3), (0.02, 0.05, 0.8)] {
        let p = with_rotors(tau_up, tau_down);
        let mut plant = Plant::new(p.clone(), State::default()).expect("valid");
        let (k, m, g): (f64, f64, f64) = (5.57e-6, 0.5, 9.81);
        let w0 = (m * g / (4.0 * k)).sqrt();
        let u = Input { thrust_n: factor * m * g, ..Input::default() };
        let wc = (factor * m * g / (4.0 * k)).sqrt();
        let tau = if wc > w0 { tau_up } else { tau_down };
        let delta = w0 - wc;
        for _ in 0..200 {
            plant.step(&u, &Disturbance::default(), 1e-3);
        }
        let t: f64 = 0.2;
        let e1 = 1.0 - (-t / tau).exp();
        let e2 = 1.0 - (-2.0 * t / tau).exp();
        let z = (4.0 * k / m)
            * (wc * wc * t * t / 2.0
                + 2.0 * wc * delta * tau * (t - tau * e1)
                + delta * delta * (tau / 2.0) * (t - (tau / 2.0) * e2))
            - g * t * t / 2.0;
        let got = plant.state().pos_world_m.z;
        assert!((got - z).abs() < 1e-9, "factor {factor}: z {got} against {z}");
        let (speeds, _) = plant.rotor_speeds().expect("rotors");
        assert!(speeds.iter().all(|w| (w - (wc + delta * (-t / tau).exp())).abs() < 1e-6), "{speeds:?}");
    }
}

#[test]
fn rotors_and_the_rotor_layer_are_not_both_given_and_rotor_errors_name_their_key() {
    let layer =
        RotorParams { arm_length_m: 0.2, moment_per_thrust_m: 0.02, min_rotor_thrust_n: 0.0, max_rotor_thrust_n: 5.0 };
    let both = PlantParams { rotor: Some(layer), ..with_rotors(0.01, 0.01) };
    assert_eq!(both.validate().map_err(|e| e.field_and_reason().0), Err("rotors".to_string()));
    let bad = with_rotors(0.01, -1.0);
    assert_eq!(bad.validate().map_err(|e| e.field_and_reason().0), Err("rotors.tau_down_s".to_string()));
}

#[test]
fn on_the_ground_it_neither_sinks_nor_bounces_and_friction_stops_it() {
    let params = PlantParams { ground: Some(Ground::default()), ..Default::default() };
    // Dropped from 0.5 m with no thrust, sliding at 1 m/s and yawing.
    let start = State {
        pos_world_m: Vector3::new(0.0, 0.0, 0.5),
        vel_world_mps: Vector3::new(1.0, 0.0, 0.0),
        euler_rad: Vector3::new(0.0, 0.0, 0.3),
        ..State::default()
    };
    let mut plant = Plant::new(params, start).expect("valid");
    let (mut landed, mut lowest) = (None, f64::INFINITY);
    for k in 0..2000 {
        plant.step(&Input::default(), &Disturbance::default(), 1e-3);
        let x = plant.state();
        lowest = lowest.min(x.pos_world_m.z);
        if landed.is_none() && x.pos_world_m.z == 0.0 {
            landed = Some((k, x.vel_world_mps.x));
        }
    }
    let (k, vx) = landed.expect("it lands");
    // Free fall: sqrt(2 h / g) = 0.319 s.
    assert!((k as f64 * 1e-3 - (2.0 * 0.5 / 9.81f64).sqrt()).abs() < 2e-3, "landed at tick {k}");
    assert_eq!(lowest, 0.0, "never below the ground");
    let x = plant.state();
    assert_eq!((x.pos_world_m.z, x.vel_world_mps.z), (0.0, 0.0), "no bounce");
    // Friction: the horizontal speed shrinks by 1 − β every period on the ground.
    let periods = 2000 - 1 - k;
    assert!((x.vel_world_mps.x - vx * 0.7f64.powi(periods)).abs() < 1e-12, "{}", x.vel_world_mps.x);
    assert_eq!((x.euler_rad.x, x.euler_rad.y, x.euler_rad.z), (0.0, 0.0, 0.3), "level, yaw kept");
    assert_eq!(x.omega_body_rad_s, Vector3::zeros(), "no spin");
    // At rest with a hover-short thrust it stays exactly where it is, and a yaw moment does
    // not turn it (static friction holds its heading).
    let before = *plant.state();
    let u = Input { thrust_n: 5.0, torque_body_nm: Vector3::new(0.0, 0.0, 0.5) };
    for _ in 0..500 {
        plant.step(&u, &Disturbance::default(), 1e-3);
    }
    assert_eq!(plant.state().pos_world_m, before.pos_world_m);
    assert_eq!(plant.state().euler_rad, before.euler_rad);
}

#[test]
fn motor_outputs_map_through_the_throttle_curve_and_the_battery_caps_the_reachable_speed() {
    let rotors = rotors::RotorsParams { throttle_quadratic: 0.5, speed_min_rad_s: 100.0, ..Default::default() };
    let p = PlantParams { rotors: Some(rotors), ..with_rotors(0.005, 0.005) };
    let mut plant = Plant::new(p.clone(), State::default()).expect("valid");
    let mut u = [0.0; rotors::MAX_ROTORS];
    u[..4].copy_from_slice(&[0.0, 0.25, 1.0, 7.0]);
    plant.step_command(&Command::MotorOutputs(u), &Disturbance::default(), 1e-3);
    // ω = ω_min + (ω_max − ω_min)((1 − a)u + a u²), u clamped to 0..1.
    let curve = |u: f64| 100.0 + 1400.0 * (0.5 * u + 0.5 * u * u);
    let report = plant.vehicle_report();
    assert_eq!(report.rotors, 4);
    assert_eq!(report.targets_rad_s[..4], [curve(0.0), curve(0.25), curve(1.0), curve(1.0)]);

    // With a battery the top speed is k_v V: the full-throttle target follows the sagging
    // voltage, and a speed command above it is capped and flagged.
    let p = PlantParams { battery: Some(battery::BatteryParams::default()), ..p };
    let mut plant = Plant::new(p, State::default()).expect("valid");
    let full = [1.0; rotors::MAX_ROTORS];
    plant.step_command(&Command::MotorOutputs(full), &Disturbance::default(), 1e-3);
    let v0 = 16.8 - 0.024 * 0.5; // the voltage before the first draw
    let r = plant.vehicle_report();
    assert!((r.targets_rad_s[0] - 1500.0 * v0 / 16.8).abs() < 1e-9, "{:?}", r.targets_rad_s);
    assert!(
        r.battery_v < v0 && r.battery_current_a > 0.5,
        "the load sags it: {} V, {} A",
        r.battery_v,
        r.battery_current_a
    );
    plant.step_command(&Command::RotorSpeeds([1500.0; rotors::MAX_ROTORS]), &Disturbance::default(), 1e-3);
    let r2 = plant.vehicle_report();
    assert!((r2.targets_rad_s[0] - 1500.0 * r.battery_v / 16.8).abs() < 1e-9);
    assert!(r2.flags & lockstep::samples::vehicle_flags::BATTERY_LIMITED != 0);
}

#[test]
fn motor_noise_is_a_pure_function_of_seed_tick_and_rotor() {
    let rotors = rotors::RotorsParams { noise_rad_s: 5.0, ..Default::default() };
    let p = PlantParams { rotors: Some(rotors), ..with_rotors(0.005, 0.005) };
    let fly = |seed: u64, from_tick: u64| {
        let mut plant = Plant::new(p.clone(), State::default()).expect("valid").with_seed(seed);
        plant.at_tick(from_tick);
        let mut targets = Vec::new();
        for _ in 0..2000 {
            plant.step_command(&Command::RotorSpeeds([600.0; rotors::MAX_ROTORS]), &Disturbance::default(), 1e-3);
            targets.push(plant.vehicle_report().targets_rad_s);
        }
        targets
    };
    let a = fly(1, 0);
    assert_eq!(a, fly(1, 0), "the same seed and ticks: the same draws");
    assert_ne!(a, fly(2, 0));
    assert_eq!(a[1000..], fly(1, 1000)[..1000], "a draw depends on its tick, not on what came before");
    let d: Vec<f64> = a.iter().flat_map(|t| t[..4].iter().map(|w| w - 600.0)).collect();
    let mean = d.iter().sum::<f64>() / d.len() as f64;
    let std = (d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / d.len() as f64).sqrt();
    assert!(mean.abs() < 0.2 && (std - 5.0).abs() < 0.2, "mean {mean}, std {std}");
    assert!(a.iter().all(|t| t[4..].iter().all(|w| *w == 0.0)), "unused rotors stay zero");
}

#[test]
fn landed_the_state_says_so_and_a_battery_without_rotors_is_refused() {
    let p = PlantParams { ground: Some(Ground::default()), ..with_rotors(0.005, 0.005) };
    let p = PlantParams {
        rotors: p.rotors.clone().map(|r| rotors::RotorsParams { initial_speed_rad_s: Some(0.0), ..r }),
        ..p
    };
    let mut plant = Plant::new(p, State::default()).expect("valid");
    plant.step_command(&Command::RotorSpeeds([0.0; rotors::MAX_ROTORS]), &Disturbance::default(), 1e-3);
    assert!(plant.vehicle_report().flags & lockstep::samples::vehicle_flags::GROUND_CONTACT != 0);
    let none = PlantParams { battery: Some(battery::BatteryParams::default()), ..Default::default() };
    assert_eq!(none.validate().map_err(|e| e.field_and_reason().0), Err("battery".to_string()));
    let bad = PlantParams {
        battery: Some(battery::BatteryParams { cells: 0, ..Default::default() }),
        ..with_rotors(0.005, 0.005)
    };
    assert_eq!(bad.validate().map_err(|e| e.field_and_reason().0), Err("battery.cells".to_string()));
}
