//! The plant's rotors and motors against a peer simulator nobody here wrote: RotorPy 3.0.0 (PyPI,
//! installed into the tests' Python environment by the test command's own set-up), flown open
//! loop through the same rotor-speed command sequence on its own integrator at tight tolerances.
//! Compared: the rigid body, each rotor's thrust and drag moment, the motor lag and the speed
//! limits, the aerodynamics (calm, constant and sinusoidal wind), the ground contact; the vehicle
//! presets against RotorPy's parameter files; and RotorPy's `SE3Control`, imported unmodified,
//! flying the circle in quadbench (on the EKF's estimate from realistic sensors) against the same
//! controller in RotorPy's own simulation.
// Helpers outside #[test] functions panic on purpose too: a failed set-up is a failed test.
#![allow(clippy::expect_used)]

use std::process::Command;

use nalgebra::Vector3;
use plant::rotors::{Aero, RotorsParams};
use plant::{Disturbance, Plant, PlantParams, State};
use serde_json::{Value, json};

mod common;

/// One of RotorPy's own vehicles (`rotorpy/vehicles/<name>_params.py`, read from the installed
/// package, so both sides fly the same numbers), its rotors in RotorPy's order, with its
/// aerodynamics (kept off by the caller where RotorPy flies with `aero = False`).
fn rotorpy_vehicle(name: &str) -> (PlantParams, Vec<[f64; 3]>, Vec<f64>) {
    let script = format!(
        "import json, numpy as np\nfrom rotorpy.vehicles.{name}_params import quad_params as q\n\
         print(json.dumps({{k: (v.tolist() if isinstance(v, np.ndarray) else \
         ({{r: p.tolist() for r, p in v.items()}} if isinstance(v, dict) else v)) for k, v in q.items()}}))"
    );
    let o = Command::new(common::python()).args(["-c", &script]).output().expect("python runs");
    assert!(o.status.success(), "RotorPy's {name} parameters:\n{}", String::from_utf8_lossy(&o.stderr));
    let q: Value = serde_json::from_slice(&o.stdout).expect("json");
    let num = |k: &str| q[k].as_f64().unwrap_or(0.0);
    let rotors = q["rotor_pos"].as_object().expect("rotor_pos");
    let positions: Vec<[f64; 3]> =
        rotors.values().map(|p| [0, 1, 2].map(|i| p[i].as_f64().expect("a coordinate"))).collect();
    let directions: Vec<f64> =
        q["rotor_directions"].as_array().expect("directions").iter().filter_map(Value::as_f64).collect();
    let aero = Aero {
        parasitic_drag_n_per_mps2: [num("c_Dx"), num("c_Dy"), num("c_Dz")],
        rotor_drag_kg_per_rad: num("k_d"),
        induced_inflow_kg_per_rad: num("k_z"),
        translational_lift_n_per_mps2: num("k_h"),
        flapping_kg_m_per_rad: num("k_flap"),
    };
    let rotors = RotorsParams {
        positions_m: positions.clone(),
        directions: directions.clone(),
        k_eta_n_per_rad2_s2: num("k_eta"),
        k_m_nm_per_rad2_s2: num("k_m"),
        tau_up_s: num("tau_m"),
        tau_down_s: num("tau_m"),
        speed_min_rad_s: num("rotor_speed_min"),
        speed_max_rad_s: num("rotor_speed_max"),
        aero: Some(aero),
        ..Default::default()
    };
    let params = PlantParams {
        mass_kg: num("mass"),
        inertia_kg_m2: [num("Ixx"), num("Iyy"), num("Izz")],
        substeps: 16,
        rotors: Some(rotors),
        ..Default::default()
    };
    (params, positions, directions)
}

/// The wind of tick `k`, world frame, m/s.
type Wind = fn(f64) -> [f64; 3];

/// Flies the same commands through the plant and through RotorPy; the largest differences in
/// position (m), rotation matrix and rotor speeds (rad/s), how far the vehicle moved (m), how
/// far it tilted (rad) and its top rotor speed (rad/s).
fn against_rotorpy(
    name: &str,
    params: &PlantParams,
    rotor_order: (&[[f64; 3]], &[f64]),
    wind: Wind,
    wobble: f64,
) -> [f64; 6] {
    let r = params.rotors.clone().expect("rotors");
    let hover = (params.mass_kg * 9.81 / (4.0 * r.k_eta_n_per_rad2_s2)).sqrt();
    // One second of commands: each rotor on its own sinusoid about hover (a climb, a roll and
    // pitch wobble of `wobble` times the amplitudes, and a yaw), and for 50 ms the two rotors of
    // one diagonal commanded past the top speed (a climb and a yaw kick; the limit clips them),
    // held per tick.
    let commands: Vec<Vec<f64>> = (0..1000)
        .map(|k| {
            let t = k as f64 * DT;
            (0..4)
                .map(|i| {
                    let f = [1.0, 1.7, 2.3, 3.1][i];
                    let a = wobble * [0.04, 0.03, 0.05, 0.02][i];
                    let step = if (400..450).contains(&k) && i % 2 == 0 { 3.3 } else { 1.0 };
                    hover * step * (1.05 + a * (std::f64::consts::TAU * f * t + i as f64).sin())
                })
                .collect()
        })
        .collect();
    let e = fly_both(name, params, rotor_order, hover, &commands, wind);
    let asked = commands.iter().flatten().copied().fold(0.0f64, f64::max);
    assert!(e[3] > 0.5 && e[4] > 0.2, "{name}: the sequence must exercise the vehicle: {e:?}");
    assert!(asked > r.speed_max_rad_s && e[5] <= r.speed_max_rad_s, "{name}: commands past the limit, clipped: {e:?}");
    e
}

/// The control period both fly at, s.
const DT: f64 = 1e-3;

/// The same `commands` (one per tick) through the plant and through RotorPy, the motors at
/// `start` rad/s: the differences and the flight's size (see [`against_rotorpy`]).
fn fly_both(
    name: &str,
    params: &PlantParams,
    rotor_order: (&[[f64; 3]], &[f64]),
    start: f64,
    commands: &[Vec<f64>],
    wind: Wind,
) -> [f64; 6] {
    let r = params.rotors.clone().expect("rotors");
    let dt = DT;
    let winds: Vec<[f64; 3]> = (0..commands.len()).map(|k| wind(k as f64 * dt)).collect();

    let mut params = params.clone();
    if let Some(r) = &mut params.rotors {
        r.initial_speed_rad_s = Some(start);
    }
    let mut plant = Plant::new(params.clone(), State::default()).expect("valid plant");
    let mut ours = Vec::new();
    for (c, w) in commands.iter().zip(&winds) {
        let d = Disturbance { wind_world_mps: Vector3::from(*w), ..Disturbance::default() };
        plant.step_rotor_speeds(c, &d, dt);
        let x = plant.state();
        let rot = plant::model::world_from_body(&x.euler_rad);
        let speeds = plant.rotor_speeds().expect("rotors").0.to_vec();
        ours.push((x.pos_world_m, rot, speeds));
    }

    let dir = common::TempDir::new(&format!("rotorpy-{}", name.replace([' ', ','], "-")));
    let aero = r.aero.map(|a| {
        json!({
            "c_D": a.parasitic_drag_n_per_mps2, "k_d": a.rotor_drag_kg_per_rad, "k_z": a.induced_inflow_kg_per_rad,
            "k_h": a.translational_lift_n_per_mps2, "k_flap": a.flapping_kg_m_per_rad,
        })
    });
    let case = json!({
        "mass": params.mass_kg, "inertia": params.inertia_kg_m2, "rotor_pos": rotor_order.0,
        "rotor_directions": rotor_order.1, "k_eta": r.k_eta_n_per_rad2_s2, "k_m": r.k_m_nm_per_rad2_s2,
        "tau_m": r.tau_up_s, "speed_min": r.speed_min_rad_s, "speed_max": r.speed_max_rad_s, "aero": aero,
        "initial_speed": start, "dt": dt, "commands": commands, "winds": winds, "ground": params.ground.is_some(),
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

    let mut e = [0.0f64; 6];
    let num = |v: &Value| v.as_f64().expect("number");
    for ((p, rot, w), t) in ours.iter().zip(&theirs) {
        for i in 0..3 {
            e[0] = e[0].max((p[i] - num(&t["pos"][i])).abs());
        }
        for i in 0..9 {
            e[1] = e[1].max((rot[(i / 3, i % 3)] - num(&t["rot"][i])).abs());
        }
        for i in 0..4 {
            e[2] = e[2].max((w[i] - num(&t["speeds"][i])).abs());
            e[5] = e[5].max(w[i]);
        }
        e[3] = e[3].max(p.norm());
        e[4] = e[4].max(rot[(2, 2)].clamp(-1.0, 1.0).acos());
    }
    println!(
        "{name}: against RotorPy over {} s: position {:.3e} m, attitude (rotation matrix) {:.3e}, rotor speeds {:.3e} rad/s; the vehicle moved {:.2} m, tilted {:.1} deg, its top rotor speed {:.1} rad/s",
        commands.len() as f64 * dt,
        e[0],
        e[1],
        e[2],
        e[3],
        e[4].to_degrees(),
        e[5]
    );
    e
}

fn still(_: f64) -> [f64; 3] {
    [0.0; 3]
}

/// The vehicles, and how hard the sequence wobbles each (the Crazyflie's inertia is 250 times
/// smaller: a fifth of the wobble keeps its tilt that of the Hummingbird's).
const VEHICLES: [(&str, f64); 2] = [("hummingbird", 1.0), ("crazyflie", 0.2)];

#[test]
fn open_loop_the_rotors_and_motors_fly_as_rotorpy_flies_them() {
    for (vehicle, wobble) in VEHICLES {
        let (mut params, positions, directions) = rotorpy_vehicle(vehicle);
        if let Some(r) = &mut params.rotors {
            r.aero = None;
        }
        let name = format!("{vehicle}, no aerodynamics");
        let e = against_rotorpy(&name, &params, (&positions, &directions), still, wobble);
        assert!(e[0] < 1e-6, "{vehicle}: position differs from RotorPy's by {} m", e[0]);
        assert!(e[1] < 1e-6, "{vehicle}: attitude differs from RotorPy's by {}", e[1]);
        assert!(e[2] < 1e-6, "{vehicle}: rotor speeds differ from RotorPy's by {} rad/s", e[2]);
    }
}

#[test]
fn with_aerodynamics_in_a_constant_and_a_sinusoidal_wind_too() {
    for (vehicle, wobble) in VEHICLES {
        let (mut params, positions, directions) = rotorpy_vehicle(vehicle);
        if let Some(a) = params.rotors.as_mut().and_then(|r| r.aero.as_mut()) {
            // Neither vehicle has a flapping moment, nor the Crazyflie a translational lift: give
            // them some, so that every term is exercised (the Hummingbird keeps its own k_h).
            if a.translational_lift_n_per_mps2 == 0.0 {
                a.translational_lift_n_per_mps2 = a.rotor_drag_kg_per_rad * 10.0;
            }
            a.flapping_kg_m_per_rad = a.rotor_drag_kg_per_rad * 0.01;
        }
        let winds: [(&str, Wind); 3] = [
            ("calm", still),
            ("a constant wind", |_| [3.0, -1.5, 0.5]),
            ("a sinusoidal wind", |t| [4.0 * (2.0 * t).sin(), 2.0 * (3.0 * t).cos(), 0.5 * (5.0 * t).sin()]),
        ];
        for (wind_name, wind) in winds {
            let name = format!("{vehicle}, aerodynamics, {wind_name}");
            let e = against_rotorpy(&name, &params, (&positions, &directions), wind, wobble);
            assert!(e[0] < 1e-6 && e[1] < 1e-6 && e[2] < 1e-6, "{name}: {e:?}");
        }
    }
}

#[test]
fn landed_with_the_motors_off_it_takes_off_as_rotorpy_says() {
    for (vehicle, _) in VEHICLES {
        let (mut params, positions, directions) = rotorpy_vehicle(vehicle);
        // RotorPy's contact exactly: it lets a yaw moment turn a landed vehicle, and holds a
        // rising one under its contact height.
        params.ground = Some(plant::Ground { hold_heading: false, hold_rising: true, ..plant::Ground::default() });
        let hover =
            (params.mass_kg * 9.81 / (4.0 * params.rotors.as_ref().expect("rotors").k_eta_n_per_rad2_s2)).sqrt();
        // Motors off on the ground; a ramp to 1.25 x hover over 0.8 s, a little more on one side
        // (a roll moment the ground holds level until the vehicle lifts), held to 1.5 s.
        let commands: Vec<Vec<f64>> = (0..1500)
            .map(|k| {
                let ramp = (k as f64 / 800.0).min(1.0);
                (0..4).map(|i| hover * 1.25 * ramp * if i == 0 { 1.01 } else { 1.0 }).collect()
            })
            .collect();
        let name = format!("{vehicle}, take-off from the ground");
        let e = fly_both(&name, &params, (&positions, &directions), 0.0, &commands, still);
        assert!(e[3] > 0.1, "{name}: it must take off: {e:?}");
        assert!(e[0] < 1e-4, "{name}: position differs from RotorPy's by {} m", e[0]);
    }
}

#[test]
fn the_vehicle_presets_are_rotorpys_own_numbers() {
    for (vehicle, _) in VEHICLES {
        let (theirs, positions, directions) = rotorpy_vehicle(vehicle);
        let sets = vec![format!("plant.vehicle={vehicle}")];
        let ours = orchestrator::scenario::load("paper-calm", &sets).expect("the preset loads").scenario.plant;
        assert_eq!((ours.mass_kg, ours.inertia_kg_m2), (theirs.mass_kg, theirs.inertia_kg_m2), "{vehicle}");
        let (o, t) = (ours.rotors.expect("rotors"), theirs.rotors.expect("rotors"));
        assert_eq!(
            (
                o.k_eta_n_per_rad2_s2,
                o.k_m_nm_per_rad2_s2,
                o.tau_up_s,
                o.tau_down_s,
                o.speed_min_rad_s,
                o.speed_max_rad_s
            ),
            (
                t.k_eta_n_per_rad2_s2,
                t.k_m_nm_per_rad2_s2,
                t.tau_up_s,
                t.tau_down_s,
                t.speed_min_rad_s,
                t.speed_max_rad_s
            ),
            "{vehicle}"
        );
        assert_eq!(o.aero, t.aero, "{vehicle}");
        // The same rotors in the same order (so a RotorPy controller's rotor i is ours), each
        // spinning the same way.
        let built = plant::rotors::Rotors::new(&o).expect("valid");
        assert_eq!(built.count(), positions.len(), "{vehicle}");
        for (i, p) in built.positions().iter().enumerate() {
            let q = positions[i];
            assert!((0..3).all(|k| (p[k] - q[k]).abs() < 1e-9), "{vehicle}: rotor {i} at {p:?}, RotorPy's at {q:?}");
            assert_eq!(built.directions()[i], directions[i], "{vehicle}: rotor {i}'s spin");
        }
    }
}

/// RotorPy's SE3Control flown unmodified: `examples/rotorpy-se3/` (its controller and its peer
/// mode, which flies the same scenario file in RotorPy's own simulation).
#[test]
fn rotorpy_se3_control_flown_unmodified_in_quadbench_tracks_as_in_rotorpy() {
    let dir = common::TempDir::new("rotorpy-se3");
    let example = common::root().join("examples/rotorpy-se3");
    let scenario = example.join("circle.toml");
    let peer_path = dir.path("rotorpy.json");
    // RotorPy's own flight alongside ours (two cores).
    let peer = Command::new(common::python())
        .arg(example.join("se3.py"))
        .arg("--peer")
        .args([&scenario, &peer_path])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("python starts");
    let out = dir.path("out");
    let (o, _) = common::quadbench_with_python(&[
        "run",
        scenario.to_str().expect("utf-8"),
        "--no-record",
        "--out",
        out.to_str().expect("utf-8"),
    ]);
    assert!(
        o.status.success(),
        "quadbench with RotorPy's SE3Control:\n{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).expect("summary")).expect("json");
    let peer = peer.wait_with_output().expect("peer runs");
    assert!(peer.status.success(), "RotorPy's own flight:\n{}", String::from_utf8_lossy(&peer.stderr));
    let theirs: Value = serde_json::from_str(&std::fs::read_to_string(&peer_path).expect("peer out")).expect("json");

    let num = |v: &Value| v.as_f64().expect("number");
    let ours_axes = ["x", "y", "z"].map(|a| num(&summary["rms_error_m"][a]));
    let theirs_axes = [0, 1, 2].map(|i| num(&theirs["rms_error_m"][i]));
    let norm = |a: [f64; 3]| a.iter().map(|v| v * v).sum::<f64>().sqrt();
    let (ours, peer_rms) = (norm(ours_axes), norm(theirs_axes));
    println!(
        "SE3Control on the circle, RMS position error after the settling window: quadbench (EKF on mocap + MEMS IMU) {ours:.5} m {ours_axes:?}, RotorPy (true state) {peer_rms:.5} m {theirs_axes:?}: {:+.1} %; RotorPy's flight took {:.1} s wall",
        100.0 * (ours / peer_rms - 1.0),
        num(&theirs["wall_time_s"])
    );
    assert!(peer_rms > 0.01, "the circle is hard enough to leave an error to compare: {peer_rms} m");
    assert!((ours / peer_rms - 1.0).abs() <= 0.10, "quadbench {ours} m against RotorPy's {peer_rms} m");
}
