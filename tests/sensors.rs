//! Sensors as a vehicle has them (issue 15): the built-in `mocap-wind` and `gnss-wind` flown by
//! the full-state EKF and the model-based law, the paper's stack lost on the same sensors, each
//! sensor's statistics in a recorded flight against what was declared, and the estimator against
//! the truth.
// Helpers outside #[test] functions panic on purpose too: a failed set-up is a failed test.
#![allow(clippy::expect_used)]

use std::process::Command;

use lockstep::samples::fresh;
use orchestrator::scenario::{self, Scenario};
use orchestrator::sim;
use orchestrator::tally::{Metrics, Tally};
use serde_json::Value;
use trace::TickRecord;

mod common;
use common::TempDir;

fn load(name: &str, sets: &[&str]) -> Scenario {
    let sets: Vec<String> = sets.iter().map(|s| (*s).to_string()).collect();
    scenario::load(name, &sets).expect("builtin loads").scenario
}

/// An in-process flight: whether it was lost, its metrics and digest, and every record.
fn fly(s: &Scenario) -> (Option<orchestrator::envelope::Lost>, Metrics, String, Vec<TickRecord>) {
    let mut tally = Tally::new(s.settle_window_s());
    let mut records = Vec::new();
    let lost = sim::run(s, &mut tally, |r: &TickRecord| records.push(*r)).expect("runs").lost;
    (lost, tally.metrics(), tally.digest(), records)
}

fn quadbench(args: &[&str], out: &std::path::Path, code: i32) -> Value {
    common::run_for_summary(args, out, &[code])
}

#[test]
fn mocap_wind_flies_within_1_5_cm_on_three_seeds_and_multiprocess_equals_inprocess() {
    let mut digests = Vec::new();
    for seed in [1, 2, 3] {
        let s = load("mocap-wind", &[&format!("seed={seed}")]);
        let (lost, m, digest, _) = fly(&s);
        assert_eq!(lost, None, "seed {seed}");
        eprintln!("mocap-wind seed {seed}: lateral RMS {:.4} m", m.lateral_rms_error_m);
        assert!(m.lateral_rms_error_m <= 0.015, "seed {seed}: lateral RMS {} m", m.lateral_rms_error_m);
        digests.push(digest);
    }
    // The noise is the seed's: three seeds, three flights.
    assert!(digests[0] != digests[1] && digests[1] != digests[2], "{digests:?}");
    // Multi-process, recorded: the same digest as in-process, and the MCAP's recomputed one too.
    let dir = TempDir::new("mocap-wind");
    let summary = quadbench(&["run", "mocap-wind"], &dir.path("mp"), 0);
    assert_eq!(summary["status"], "completed");
    assert_eq!(summary["mode"], "multiprocess");
    assert_eq!(summary["trace_digest"].as_str(), Some(digests[0].as_str()));
    let mcap = summary["recordings"]["mcap"].as_str().expect("mcap");
    let run = recording::mcap_in::read(std::path::Path::new(mcap)).expect("MCAP reads");
    let mut tally = Tally::new(10.0);
    for r in &run.ticks {
        tally.add(r, &orchestrator::flight::Derived::of(r));
    }
    assert_eq!(tally.digest(), digests[0], "the MCAP holds every sensor reading bit for bit");

    // The .rrd: Rerun's own verifier accepts it, and its Sensors view, rendered by the viewer
    // headless, shows data (against the same view over nothing).
    let rrd = summary["recordings"]["rrd"].as_str().expect("rrd");
    let python = |args: &[&str]| {
        Command::new(common::python()).args(args).env("PATH", common::path_with_python()).output().expect("python")
    };
    let o = python(&["-m", "rerun", "rrd", "verify", rrd]);
    assert!(o.status.success(), "rerun rrd verify: {}", String::from_utf8_lossy(&o.stderr));
    let install = common::root().join("tests/viewer/install.sh");
    let o = Command::new("sh").arg(&install).output().expect("sh");
    assert!(o.status.success(), "LAVAPIPE COULD NOT BE INSTALLED: {}", String::from_utf8_lossy(&o.stderr));
    let script = common::root().join("tests/render_views.py");
    let pictures = dir.path("pictures");
    let o = python(&[script.to_str().expect("utf-8"), rrd, pictures.to_str().expect("utf-8"), "sensors,estimator"]);
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(o.status.success(), "{text}\n{}", String::from_utf8_lossy(&o.stderr));
    assert!(text.lines().any(|l| l.starts_with("sensors: ") && l.ends_with(" ok")), "{text}");
}

/// The Hummingbird, told to the controller, with its sliding-mode gains scaled to it: the
/// lateral torque gains by its inertia (4 N·m was set for 0.62 kg·m², it has 3.65e-3), the
/// altitude's by its mass.
const HUMMINGBIRD: [&str; 6] = [
    "plant.vehicle=hummingbird",
    "controller.model.mass_kg=0.5",
    "controller.model.inertia_kg_m2=[3.65e-3,3.68e-3,7.03e-3]",
    "controller.x.rho=0.0235",
    "controller.y.rho=0.0235",
    "controller.z.rho=1.0",
];

#[test]
fn the_ekf_and_model_based_stack_flies_mocap_wind_on_the_hummingbird_with_motors() {
    // The paper's wind force as it is (twice the acceleration on half the mass) and scaled to
    // the vehicle's mass (the paper's acceleration).
    for (wind, bound_m) in [(&[][..], 0.02), (&["wind.bias_n=[0.75,1.25]", "wind.amplitude_n=[1.25,0.75]"][..], 0.01)] {
        let sets: Vec<&str> = HUMMINGBIRD.iter().chain(wind).copied().collect();
        let s = load("mocap-wind", &sets);
        assert!(s.plant.rotors.as_ref().is_some_and(|r| r.aero.is_some()), "rotors, motors and aerodynamics");
        let (lost, m, _, records) = fly(&s);
        assert_eq!(lost, None, "{wind:?}");
        eprintln!(
            "mocap-wind on the Hummingbird {wind:?}: lateral RMS {:.4} m, z RMS {:.5} m, settled tilt {:.1} deg",
            m.lateral_rms_error_m, m.rms_error_m.z, m.settled_max_tilt_deg
        );
        assert!(m.lateral_rms_error_m <= bound_m, "{wind:?}: lateral RMS {} m", m.lateral_rms_error_m);
        // The motors did the flying: the rotor speeds move with the wind, under their limit.
        let speeds: Vec<f64> =
            records.iter().skip(10_000).flat_map(|r| r.state.rotor_speed_rad_s[..4].to_vec()).collect();
        let (lo, hi) = speeds.iter().fold((f64::INFINITY, 0.0f64), |(a, b), w| (a.min(*w), b.max(*w)));
        assert!(hi - lo > 50.0 && hi < 1500.0, "rotor speeds {lo}..{hi} rad/s");
    }
}

#[test]
fn gnss_wind_flies_within_5_cm_on_three_seeds() {
    for seed in [1, 2, 3] {
        let (lost, m, _, _) = fly(&load("gnss-wind", &[&format!("seed={seed}")]));
        assert_eq!(lost, None, "seed {seed}");
        eprintln!("gnss-wind seed {seed}: lateral RMS {:.4} m", m.lateral_rms_error_m);
        assert!(m.lateral_rms_error_m <= 0.05, "seed {seed}: lateral RMS {} m", m.lateral_rms_error_m);
    }
}

#[test]
fn the_papers_stack_diverges_on_motion_capture() {
    // The paper's differentiator and law, and the model-based observer of issue 2, on the same
    // sensors: both lost, with the status that says so.
    let dir = TempDir::new("paper-on-mocap");
    for (i, kind) in ["differentiator", "observer"].into_iter().enumerate() {
        let out = dir.path(&format!("run{i}"));
        let kind_set = format!("estimator.kind={kind}");
        let summary = quadbench(
            &["run", "mocap-wind", "--inprocess", "--no-record", "--set", &kind_set, "--set", "controller.kind=paper"],
            &out,
            3,
        );
        assert_eq!(summary["status"], "diverged", "{kind}: {summary}");
    }
}

/// Mean and standard deviation.
fn moments(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    (mean, (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt())
}

#[test]
fn each_sensor_in_a_recorded_flight_has_the_declared_rate_latency_noise_and_bias() {
    let (_, _, _, r) = fly(&load("mocap-wind", &[]));
    // Position: 200 Hz (fresh every 5th tick from tick 5), 5 ticks late, σ = 1 mm per axis.
    let fresh_pos: Vec<&TickRecord> = r.iter().filter(|t| t.measurement.is_fresh(fresh::POSITION)).collect();
    assert_eq!(fresh_pos.len(), 7999, "40 s at 200 Hz, the first reading delivered at 5 ms");
    assert!(fresh_pos.iter().all(|t| t.tick.tick % 5 == 0 && t.measurement.stamp_tick[0] == t.tick.tick - 5));
    for axis in 0..3 {
        // Against the truth when it was taken: noise only, σ within 5 % over 7999 samples.
        let late: Vec<f64> = fresh_pos
            .iter()
            .map(|t| t.measurement.pos_world_m[axis] - r[(t.tick.tick - 5) as usize].state.pos_world_m[axis])
            .collect();
        let (mean, sd) = moments(&late);
        assert!((sd / 1e-3 - 1.0).abs() < 0.05, "position axis {axis}: σ {sd}");
        assert!(mean.abs() < 5.0 * 1e-3 / (late.len() as f64).sqrt(), "position axis {axis}: mean {mean}");
        // Against the truth of the tick it is delivered at it is worse by the 5 ms of motion
        // (the helix moves at ~0.5 m/s): the latency is real.
        let now: Vec<f64> =
            fresh_pos.iter().map(|t| t.measurement.pos_world_m[axis] - t.state.pos_world_m[axis]).collect();
        let (_, sd_now) = moments(&now);
        if axis < 2 {
            assert!(sd_now > 1.5 * sd, "axis {axis}: {sd_now} against {sd}");
        }
    }
    // Gyroscope: every tick, σ = 0.005 rad/s, a constant bias of 0.01 rad/s per axis (the mean
    // of 40 000 samples: within 1.5e-3, 19 standard errors, which leaves room for the bias of
    // the mean of a non-stationary truth); accelerometer likewise with 0.05 and 0.05 against the
    // true specific force Rᵀ (ξ̈ + g e₃).
    let g = 9.81;
    for axis in 0..3 {
        let gyro: Vec<f64> =
            r.iter().map(|t| t.measurement.gyro_body_rad_s[axis] - t.state.omega_body_rad_s[axis]).collect();
        let (mean, sd) = moments(&gyro);
        assert!((sd / 0.005 - 1.0).abs() < 0.05, "gyro axis {axis}: σ {sd}");
        assert!((mean - 0.01).abs() < 1.5e-3, "gyro axis {axis}: bias {mean}");
        let accel: Vec<f64> = r
            .iter()
            .map(|t| {
                let [phi, theta, psi] = t.state.euler_rad;
                let rot = nalgebra::Rotation3::from_euler_angles(phi, theta, psi);
                let f = rot.inverse() * (nalgebra::Vector3::from(t.state.acc_world_mps2) + nalgebra::Vector3::z() * g);
                t.measurement.accel_body_mps2[axis] - f[axis]
            })
            .collect();
        let (mean, sd) = moments(&accel);
        assert!((sd / 0.05 - 1.0).abs() < 0.05, "accel axis {axis}: σ {sd}");
        assert!((mean - 0.05).abs() < 0.015, "accel axis {axis}: bias {mean}");
    }
    assert!(r.iter().all(|t| t.measurement.is_fresh(fresh::GYRO) && t.measurement.is_fresh(fresh::ACCEL)));
}

#[test]
fn the_ekf_tracks_the_true_state_of_the_flight_with_the_imu_biases_present() {
    // Over 10-40 s of mocap-wind (biased gyroscope and accelerometer, wind, 5 ms late mocap),
    // RMS per axis (measured: 0.2 mm, 1.0 mm/s, 0.3-0.8 mrad, 5.0e-3 rad/s; the bounds leave
    // 2.5× or more): position ≤ 0.5 mm (the sensor's own σ is 1 mm), velocity ≤ 3 mm/s, attitude
    // ≤ 3 mrad (what the accelerometer's 0.05 m/s² bias would tilt if it were not learned is
    // 5 mrad), body rates ≤ 5.5e-3 rad/s (the gyroscope's white noise is 5e-3 and passes through:
    // what is left beside it, the bias not learned, is under 2.3e-3 of the 0.01).
    let (_, _, _, r) = fly(&load("mocap-wind", &[]));
    let settled: Vec<&TickRecord> = r.iter().filter(|t| t.tick.t_s() >= 10.0).collect();
    let rms = |f: &dyn Fn(&TickRecord) -> f64| {
        (settled.iter().map(|t| f(t).powi(2)).sum::<f64>() / settled.len() as f64).sqrt()
    };
    for i in 0..3 {
        let p = rms(&|t| t.estimate.pos_world_m[i] - t.state.pos_world_m[i]);
        let v = rms(&|t| t.estimate.vel_world_mps[i] - t.state.vel_world_mps[i]);
        let a = rms(&|t| t.estimate.euler_rad[i] - t.state.euler_rad[i]);
        let w = rms(&|t| t.estimate.omega_body_rad_s[i] - t.state.omega_body_rad_s[i]);
        eprintln!("axis {i}: position {p:.2e} m, velocity {v:.2e} m/s, attitude {a:.2e} rad, rate {w:.2e} rad/s");
        assert!(p <= 5e-4, "position axis {i}: {p}");
        assert!(v <= 3e-3, "velocity axis {i}: {v}");
        assert!(a <= 3e-3, "attitude axis {i}: {a}");
        assert!(w <= 5.5e-3, "rate axis {i}: {w}");
    }
    assert!(settled.iter().all(|t| t.estimate.status & lockstep::samples::status::FULL_STATE != 0));
}

#[test]
fn the_stack_keeps_within_1_5_cm_to_5_mm_of_noise_50_ms_and_20_hz_but_not_a_0_2_accelerometer() {
    // Rows of the built-in campaign `sensor-sweep` (README "How much worse the sensors may get"),
    // seed 1, the filter told of the noise as the campaign's cases do.
    for sets in [
        &["sensors.position.noise_std = 0.005", "estimator.ekf.position_noise_std_m = [0.005, 0.005, 0.005]"][..],
        &["sensors.position.latency_ticks = 50", "sensors.yaw.latency_ticks = 50"][..],
        &["sensors.position.period_ticks = 50", "sensors.yaw.period_ticks = 50"][..],
    ] {
        let (lost, m, _, _) = fly(&load("mocap-wind", sets));
        assert_eq!(lost, None, "{sets:?}");
        assert!(m.lateral_rms_error_m <= 0.015, "{sets:?}: lateral RMS {} m", m.lateral_rms_error_m);
    }
    let (lost, _, _, _) =
        fly(&load("mocap-wind", &["sensors.accel.noise_std = 0.2", "estimator.ekf.accel_noise_std_mps2 = 0.2"]));
    assert!(lost.is_some(), "an accelerometer four times noisier is where the stack ends");
}

#[test]
fn the_ekf_says_nothing_of_the_state_before_its_first_fix_and_the_law_holds_level_meanwhile() {
    use lockstep::samples::status;
    // One metre out, on GNSS whose first fix arrives 100 ms late: the estimate used to put the
    // vehicle at the origin for those 100 ticks, and the law flew toward a 1 m error.
    // gnss-wind without its declared start (it declares where it starts): the filter must wait.
    let source = std::fs::read_to_string(common::root().join("orchestrator/scenarios/gnss-wind.toml")).expect("toml");
    let undeclared = source.replace(", initial_pos_world_m = [0.5, 0.0, 0.0]", "");
    assert_ne!(undeclared, source, "gnss-wind declares its start");
    let mut s = scenario::parse("gnss-wind, start undeclared", &undeclared).expect("valid");
    s.initial.pos_world_m = [1.0, 0.0, 0.0];
    s.duration_s = 2.0;
    let (lost, _, _, records) = fly(&s);
    assert_eq!(lost, None);
    let first = records.iter().position(|r| r.estimate.status & status::FULL_STATE != 0).expect("a fix");
    assert_eq!(first, 100, "valid at the first fix (10 Hz, 100 ms late), not before");
    for r in &records[..first] {
        assert_eq!(r.estimate.pos_world_m, [0.0; 3], "tick {}: no state claimed", r.tick.tick);
        assert_eq!(r.command.raw_torque_nm, [0.0; 3], "tick {}: held level", r.tick.tick);
        assert!(r.command.raw_thrust_n > 0.0, "tick {}: at the weight", r.tick.tick);
    }
    let r = &records[first];
    let off = (0..3).map(|i| (r.estimate.pos_world_m[i] - r.state.pos_world_m[i]).powi(2)).sum::<f64>().sqrt();
    assert!(off < 0.1, "at its first fix the estimate is {off} m from the truth (it was 1 m)");
    // Declared where it starts, the filter is valid from tick 0, there.
    let declared = load(
        "gnss-wind",
        &["initial.pos_world_m=[1.0, 0.0, 0.0]", "duration_s=0.5", "estimator.ekf.initial_pos_world_m=[1.0, 0.0, 0.0]"],
    );
    assert_eq!(declared.estimator.ekf.initial_pos_world_m, Some([1.0, 0.0, 0.0]));
    let (_, _, _, records) = fly(&declared);
    assert_ne!(records[0].estimate.status & status::FULL_STATE, 0);
    assert_eq!(records[0].estimate.pos_world_m, [1.0, 0.0, 0.0]);
}
