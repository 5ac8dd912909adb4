//! The plant's rotors and motors against a peer simulator nobody here wrote: RotorPy 3.0.0 (PyPI,
//! installed into the tests' Python environment by the test command's own set-up), flown open
//! loop through the same rotor-speed command sequence on its own integrator at tight tolerances.
//! What is compared is what the plant models so far: the rigid body, each rotor's thrust and drag
//! moment, the motor lag and the speed limits (no aerodynamics yet: RotorPy's `aero = False`).
// Helpers outside #[test] functions panic on purpose too: a failed set-up is a failed test.
#![allow(clippy::expect_used)]

use std::process::Command;

use plant::rotors::RotorsParams;
use plant::{Disturbance, Plant, PlantParams, State};
use serde_json::{Value, json};

mod common;

/// RotorPy's Hummingbird (`rotorpy/vehicles/hummingbird_params.py`), its rotors in its order.
// RotorPy writes 1/√2 as 0.70710678118; the same literal keeps the rotor positions bit-identical.
#[allow(clippy::approx_constant)]
fn hummingbird() -> (PlantParams, Vec<[f64; 3]>, Vec<f64>) {
    let (d, s) = (0.17, 0.70710678118);
    let positions = vec![[d * s, d * s, 0.0], [d * s, -d * s, 0.0], [-d * s, -d * s, 0.0], [-d * s, d * s, 0.0]];
    let directions = vec![1.0, -1.0, 1.0, -1.0];
    let rotors = RotorsParams { positions_m: positions.clone(), directions: directions.clone(), ..Default::default() };
    let params = PlantParams {
        mass_kg: 0.5,
        inertia_kg_m2: [3.65e-3, 3.68e-3, 7.03e-3],
        substeps: 16,
        rotors: Some(rotors),
        ..Default::default()
    };
    (params, positions, directions)
}

#[test]
fn open_loop_the_rotors_and_motors_fly_as_rotorpy_flies_them() {
    let (params, positions, directions) = hummingbird();
    let r = params.rotors.clone().expect("rotors");
    let dt = 1e-3;
    let hover = (params.mass_kg * 9.81 / (4.0 * r.k_eta_n_per_rad2_s2)).sqrt();
    // One second of commands: each rotor on its own sinusoid about hover (a climb, a roll and
    // pitch wobble and a yaw), and for 50 ms the two rotors of one diagonal past the top speed
    // (a climb and a yaw kick; the limit clips them), held per tick.
    let commands: Vec<Vec<f64>> = (0..1000)
        .map(|k| {
            let t = k as f64 * dt;
            (0..4)
                .map(|i| {
                    let f = [1.0, 1.7, 2.3, 3.1][i];
                    let a = [0.04, 0.03, 0.05, 0.02][i];
                    let step = if (400..450).contains(&k) && i % 2 == 0 { 3.3 } else { 1.0 };
                    hover * step * (1.05 + a * (std::f64::consts::TAU * f * t + i as f64).sin())
                })
                .collect()
        })
        .collect();

    let mut plant = Plant::new(params.clone(), State::default()).expect("valid plant");
    let mut ours = Vec::new();
    for c in &commands {
        plant.step_rotor_speeds(c, &Disturbance::default(), dt);
        let x = plant.state();
        let rot = plant::model::world_from_body(&x.euler_rad);
        let speeds = plant.rotor_speeds().expect("rotors").0.to_vec();
        ours.push((x.pos_world_m, rot, speeds));
    }

    let dir = common::TempDir::new("rotorpy");
    let case = json!({
        "mass": params.mass_kg, "inertia": params.inertia_kg_m2, "rotor_pos": positions,
        "rotor_directions": directions, "k_eta": r.k_eta_n_per_rad2_s2, "k_m": r.k_m_nm_per_rad2_s2,
        "tau_m": r.tau_up_s, "speed_min": r.speed_min_rad_s, "speed_max": r.speed_max_rad_s,
        "initial_speed": hover, "dt": dt, "commands": commands,
    });
    let (case_path, out_path) = (dir.path("case.json"), dir.path("rotorpy.json"));
    std::fs::write(&case_path, case.to_string()).expect("case");
    let o = Command::new(common::python())
        .arg(common::root().join("tests/rotorpy_open_loop.py"))
        .args([&case_path, &out_path])
        .output()
        .expect("python runs");
    assert!(o.status.success(), "RotorPy could not fly:\n{}", String::from_utf8_lossy(&o.stderr));
    let theirs: Vec<Value> = serde_json::from_str(&std::fs::read_to_string(&out_path).expect("out")).expect("json");
    assert_eq!(theirs.len(), ours.len());

    let (mut pos_err, mut rot_err, mut speed_err, mut moved, mut tilt) = (0.0f64, 0.0f64, 0.0f64, 0.0f64, 0.0f64);
    let top = ours.iter().flat_map(|o| o.2.iter().copied()).fold(0.0f64, f64::max);
    let num = |v: &Value| v.as_f64().expect("number");
    for ((p, rot, w), t) in ours.iter().zip(&theirs) {
        for i in 0..3 {
            pos_err = pos_err.max((p[i] - num(&t["pos"][i])).abs());
        }
        for i in 0..9 {
            rot_err = rot_err.max((rot[(i / 3, i % 3)] - num(&t["rot"][i])).abs());
        }
        for i in 0..4 {
            speed_err = speed_err.max((w[i] - num(&t["speeds"][i])).abs());
        }
        moved = moved.max(p.norm());
        tilt = tilt.max(rot[(2, 2)].clamp(-1.0, 1.0).acos());
    }
    println!(
        "against RotorPy over 1 s: position {pos_err:.3e} m, attitude (rotation matrix) {rot_err:.3e}, rotor speeds {speed_err:.3e} rad/s; the vehicle moved {moved:.2} m, tilted {:.1} deg, its top rotor speed {top:.1} rad/s",
        tilt.to_degrees()
    );
    assert!(moved > 0.5 && tilt > 0.2, "the sequence must exercise the vehicle: moved {moved} m, tilt {tilt} rad");
    assert!((top - r.speed_max_rad_s).abs() < 1.0, "the speed limit must be reached: top speed {top} rad/s");
    assert!(pos_err < 1e-6, "position differs from RotorPy's by {pos_err} m");
    assert!(rot_err < 1e-6, "attitude differs from RotorPy's by {rot_err}");
    assert!(speed_err < 1e-6, "rotor speeds differ from RotorPy's by {speed_err} rad/s");
}
