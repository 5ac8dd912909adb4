//! End-to-end fault injection: one multi-process run with every fault type, read back from its
//! MCAP, and each fault checked in the recorded samples against its schedule; the events in the
//! MCAP and the .rrd; the digest reproducible, equal in-process, and seed-dependent.
// Helpers outside #[test] functions panic on purpose too: a failed set-up is a failed test.
#![allow(clippy::expect_used)]

use std::path::Path;
use std::process::{Command, Stdio};

use lockstep::samples::status;
use lockstep::{EstimatorRole, EstimatorTick, View};
use serde_json::Value;
use trace::TickRecord;

mod common;
use common::TempDir;

const EXE: &str = env!("CARGO_BIN_EXE_quadbench");

/// Every fault type, each in its own window of a 3 s run so that each can be seen alone.
const ALL_FAULTS: &str = include_str!("all-faults.toml");

fn run(args: &[&str], out: &Path) -> Value {
    run_until_end(args, out, &[0])
}

/// A run that ends with one of `codes` (0 completed, 3 diverged); its summary.
fn run_until_end(args: &[&str], out: &Path, codes: &[i32]) -> Value {
    common::run_for_summary(args, out, codes)
}

fn scenario_file(dir: &TempDir, text: &str) -> String {
    let path = dir.path("all-faults.toml");
    std::fs::write(&path, text).expect("write scenario");
    path.display().to_string()
}

fn tick_of(t_s: f64) -> usize {
    (t_s * 1000.0).round() as usize
}

/// The scenario's fault schedule, as the orchestrator computes it.
fn directives(scenario: &str) -> Vec<lockstep::samples::FaultDirectives> {
    let s = orchestrator::scenario::load(scenario, &[]).expect("loads").scenario;
    let mut world = orchestrator::world::World::new(&s);
    (0..s.ticks()).map(|k| world.tick(k).faults).collect()
}

#[test]
fn every_fault_happens_as_scheduled_in_the_recorded_samples() {
    let dir = TempDir::new("all");
    let file = scenario_file(&dir, ALL_FAULTS);
    let out = dir.path("mp");
    let summary = run(&["run", &file], &out);
    let mcap = summary["recordings"]["mcap"].as_str().expect("mcap").to_string();
    let rrd = summary["recordings"]["rrd"].as_str().expect("rrd").to_string();
    let recorded = recording::mcap_in::read(Path::new(&mcap)).expect("MCAP reads back");
    let r: &[TickRecord] = &recorded.ticks;
    assert_eq!(r.len(), 3000);
    let d = directives(&file);
    let x_err = |k: usize, src: usize| r[src].state.pos_world_m[0] - r[k].tick.reference.pos_m[0];

    // Delay 3 ticks on plant->estimator over [500, 1000): once caught up, the estimator's
    // input at k is the measurement of k − 3 (its x̃ is that position minus this reference).
    for k in 503..1000 {
        assert_eq!(r[k].estimate.x_err[0], x_err(k, k - 3), "delay at tick {k}");
        assert_eq!(r[k].measurement.pos_world_m, r[k - 3].state.pos_world_m, "recorded input at {k}");
        assert_ne!(r[k].estimate.status & status::DELAYED_INPUT, 0);
    }
    assert_eq!(r[1001].estimate.x_err[0], x_err(1001, 1001), "no delay after the window");

    // Jitter on estimator->controller over [1000, 1500): the controller said its input was
    // late exactly at the ticks the schedule lagged, and the lags were bounded and varied.
    let lags: Vec<u32> = (1000..1500).map(|k| d[k].links[1].lag_ticks).collect();
    assert!(lags.iter().all(|l| *l <= 3) && lags.contains(&3) && lags.contains(&0));
    for k in 1000..1500 {
        let late = r[k].command.status & status::DELAYED_INPUT != 0;
        assert_eq!(late, d[k].links[1].lag_ticks > 0, "jitter flag at tick {k}");
    }

    // Drops on controller->plant: at 1600 and 1650, and 5 % of [1700, 1900). A dropped command
    // k is replaced by the last one delivered, which the plant then applies over [t_k, t_k+1).
    let dropped: Vec<usize> =
        (1550..1950).filter(|&k| d[k].links[2].mode() == Some(lockstep::samples::Mode::Hold)).collect();
    assert!(dropped.contains(&1600) && dropped.contains(&1650) && dropped.len() > 4, "{dropped:?}");
    for &k in &dropped {
        let held = (0..k).rev().find(|j| !dropped.contains(j)).expect("an earlier command");
        assert_eq!(r[k + 1].state.applied_thrust_n, r[held].command.thrust_n, "drop at tick {k}");
        assert_ne!(r[k + 1].state.status & status::STALE_INPUT, 0);
    }
    let kept = 1601;
    assert_eq!(r[kept + 1].state.applied_thrust_n, r[kept].command.thrust_n);

    // Late measurement at 1950: the estimator still had 1949's.
    assert_eq!(r[1950].estimate.x_err[0], x_err(1950, 1949));
    assert_eq!(r[1951].estimate.x_err[0], x_err(1951, 1951));

    // Estimator stalled over [2000, 2050): its output frozen at 1999's, restamped.
    for k in 2000..2050 {
        assert_eq!((r[k].estimate.x_err, r[k].estimate.tick), (r[1999].estimate.x_err, k as u64), "stall {k}");
        assert_ne!(r[k].estimate.status & status::STALLED, 0);
    }
    assert_ne!(r[2050].estimate.x_err, r[1999].estimate.x_err);

    // Controller crash over [2100, 2200), hold: the plant applies the last command throughout,
    // then the restarted controller starts cold (its smoothing filter from zero thrust).
    for k in 2100..2200 {
        assert_ne!(r[k].command.status & status::DOWN, 0, "controller down at {k}");
        assert_eq!(r[k + 1].state.applied_thrust_n, r[2099].command.thrust_n, "held at {k}");
    }
    let cold = controller::ControllerParams::default().smoothing.rate_limit_per_s[0] * 1e-3 * (1.0 + 500e-6);
    assert!(r[2200].command.thrust_n <= cold + 1e-12, "cold restart: {}", r[2200].command.thrust_n);
    assert_eq!(r[2200].command.status & status::DOWN, 0);
    let controller_report =
        summary["components"].as_array().expect("components").iter().find(|c| c["role"] == "controller");
    assert_eq!(controller_report.expect("controller")["restarts"], 1);

    // Estimator crash over [2300, 2350): the controller held the last estimate; the restarted
    // estimator's first output is exactly that of a fresh estimator on its first measurement.
    for k in 2300..2350 {
        assert_ne!(r[k].estimate.status & status::DOWN, 0);
        assert_ne!(r[k].command.status & status::STALE_INPUT, 0, "controller held its input at {k}");
    }
    let s = orchestrator::scenario::load(&file, &[]).expect("loads").scenario;
    let mut fresh = estimator::OutputEstimator::new(&s.estimator).expect("estimator");
    let view = EstimatorTick::from_wire(&r[2350].tick);
    let first = fresh.step(&view, &r[2350].measurement);
    assert_eq!(
        (first.x_err, first.y_err, first.z_err),
        (r[2350].estimate.x_err, r[2350].estimate.y_err, r[2350].estimate.z_err)
    );

    // Sensor faults, seen in the measurement the estimator received against the true state.
    for k in tick_of(2.5)..tick_of(2.6) {
        let (m, p) = (r[k].measurement.pos_world_m, r[k].state.pos_world_m);
        assert!((m[1] - p[1] - 0.01).abs() < 1e-12 && m[0] == p[0] && m[2] == p[2], "bias at {k}");
    }
    for k in tick_of(2.6)..tick_of(2.7) {
        for i in 0..3 {
            let q = (r[k].state.pos_world_m[i] / 1e-3).round() * 1e-3;
            assert_eq!(r[k].measurement.pos_world_m[i], q, "quantized at {k}");
        }
    }
    let stuck_z = r[tick_of(2.7) - 1].measurement.pos_world_m[2];
    for k in tick_of(2.7)..tick_of(2.75) {
        assert_eq!(r[k].measurement.pos_world_m[2], stuck_z, "stuck at {k}");
    }
    assert_ne!(r[tick_of(2.75)].measurement.pos_world_m[2], stuck_z);
    let noise: Vec<f64> =
        (tick_of(2.8)..tick_of(2.9)).map(|k| r[k].measurement.pos_world_m[0] - r[k].state.pos_world_m[0]).collect();
    let sd = (noise.iter().map(|n| n * n).sum::<f64>() / noise.len() as f64).sqrt();
    assert!((5e-5..2e-4).contains(&sd), "noise σ {sd}");
    for k in tick_of(2.8)..tick_of(2.9) {
        assert_eq!(r[k].measurement.pos_world_m[1], r[k].state.pos_world_m[1], "y untouched");
    }
    // The same faults on the IMU's channels: the gyroscope's p biased by 0.02 rad/s on top of
    // its own 0.01 (mean of the reading minus the true rate over 100 ticks, σ 0.005: ±0.002),
    // its q stuck, the accelerometer's x ten times noisier (0.5 m/s² on its own 0.05: the
    // tick-to-tick difference's σ is √2 times that, 0.71 against 0.07).
    let gyro_err = |k: usize, i: usize| r[k].measurement.gyro_body_rad_s[i] - r[k].state.omega_body_rad_s[i];
    let mean = |v: Vec<f64>| v.iter().sum::<f64>() / v.len() as f64;
    let biased = mean((tick_of(2.5)..tick_of(2.6)).map(|k| gyro_err(k, 0)).collect());
    let before = mean((tick_of(2.4)..tick_of(2.5)).map(|k| gyro_err(k, 0)).collect());
    assert!((biased - before - 0.02).abs() < 3e-3, "gyro bias fault: {biased} against {before}");
    let stuck_q = r[tick_of(2.7) - 1].measurement.gyro_body_rad_s[1];
    for k in tick_of(2.7)..tick_of(2.75) {
        assert_eq!(r[k].measurement.gyro_body_rad_s[1], stuck_q, "gyro q stuck at {k}");
    }
    assert_ne!(r[tick_of(2.75)].measurement.gyro_body_rad_s[1], stuck_q);
    let step_sd = |from: f64, to: f64, i: usize| {
        let d: Vec<f64> = (tick_of(from)..tick_of(to))
            .map(|k| r[k].measurement.accel_body_mps2[i] - r[k - 1].measurement.accel_body_mps2[i])
            .collect();
        (d.iter().map(|x| x * x).sum::<f64>() / d.len() as f64).sqrt()
    };
    let (noisy, quiet, other) = (step_sd(2.8, 2.9, 0), step_sd(2.9, 3.0, 0), step_sd(2.8, 2.9, 1));
    assert!((0.5..1.0).contains(&noisy) && quiet < 0.1 && other < 0.1, "accel noise fault: {noisy}, {quiet}, {other}");

    // Every kind of fault, the kill and the restart are events in both recordings.
    let mut args = vec![verify_script(), mcap.clone(), rrd.clone(), out.join("summary.json").display().to_string()];
    for text in [
        "[fault/delay]",
        "[fault/jitter]",
        "[fault/drop]",
        "[fault/late]",
        "[fault/stall]",
        "[fault/drift]",
        "[fault/crash]",
        "[fault/sensor_bias]",
        "[fault/sensor_quantization]",
        "[fault/sensor_stuck]",
        "[fault/sensor_noise]",
        "[controller] killed",
        "[controller] restarted cold",
        "[estimator] restarted cold",
    ] {
        args.push(format!("--expect-event={text}"));
    }
    let o = Command::new(common::python()).args(&args).output().expect("python runs");
    assert!(o.status.success(), "{}\n{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(summary["fault_events"].as_array().expect("events").len() > 10);
    assert!(summary["fault_counts"]["down"].as_u64() == Some(150), "{}", summary["fault_counts"]);
}

fn verify_script() -> String {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/verify_recordings.py").display().to_string()
}

#[test]
fn with_every_fault_the_digest_repeats_matches_in_process_and_follows_the_seed() {
    let dir = TempDir::new("digest");
    // Every fault type and every seeded or stateful wind model at once.
    let winds = "\n[plant.drag]\nlinear_n_s_per_m = [0.3, 0.3, 0.3]\n\n[[disturbances]]\nkind = \"dryden\"\n\
                 intensity = \"light\"\n\n[[disturbances]]\nkind = \"gust\"\nstart_s = 0.5\nduration_s = 1.0\n\
                 peak_wind_mps = [2.0, 0.0, 0.0]\npeak_torque_nm = [0.0, 0.0, 0.02]\n\n[[disturbances]]\n\
                 kind = \"shear\"\nw20_mps = 3.0\n";
    let all = ALL_FAULTS.replacen("[[faults]]", &format!("{winds}\n[[faults]]"), 1);
    let file = scenario_file(&dir, &all);
    let a = run(&["run", &file, "--no-record"], &dir.path("a"));
    let b = run(&["run", &file, "--no-record"], &dir.path("b"));
    let inprocess = run(&["run", &file, "--no-record", "--inprocess"], &dir.path("c"));
    // This seed, with every wind model on top of every fault, loses the vehicle before the end:
    // that is an outcome too, with a digest.
    let other_seed =
        run_until_end(&["run", &file, "--no-record", "--inprocess", "--set", "seed=12"], &dir.path("d"), &[0, 3]);
    let no_drift = scenario_file(&dir, &all.replace("ppm = 500", "ppm = 0"));
    let without = run(&["run", &no_drift, "--no-record", "--inprocess"], &dir.path("e"));
    assert_eq!(a["trace_digest"], b["trace_digest"], "twice in a row");
    assert_eq!(a["trace_digest"], inprocess["trace_digest"], "multi-process vs in-process");
    assert_eq!(a["fault_counts"], inprocess["fault_counts"]);
    assert_ne!(a["trace_digest"], other_seed["trace_digest"], "another seed, other faults");
    // Clock drift reaches the process exactly as the in-process reference applies it.
    assert_ne!(a["trace_digest"], without["trace_digest"], "drift changes the trace");
}

#[test]
fn the_built_in_fault_scenarios_fly_and_match_in_process() {
    let dir = TempDir::new("builtins");
    for name in ["gusty-dryden", "lossy-link", "controller-reboot", "sensor-faults"] {
        let mp = run(&["run", name, "--no-record"], &dir.path(&format!("{name}-mp")));
        let ip = run(&["run", name, "--no-record", "--inprocess"], &dir.path(&format!("{name}-ip")));
        assert_eq!(mp["trace_digest"], ip["trace_digest"], "{name}");
        let lateral = mp["lateral_rms_error_m"].as_f64().expect("metric");
        assert!(lateral < 0.5, "{name}: lateral RMS {lateral} m");
    }
}

#[test]
fn check_rejects_bad_fault_declarations_naming_the_field() {
    // A good one is listed with its schedule in ticks.
    let o = Command::new(EXE).args(["check", "lossy-link"]).output().expect("runs");
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{text}");
    assert!(text.contains("faults[0]: drop on controller->plant with probability 0.1 per tick, from tick 0"), "{text}");
    assert!(text.contains("faults[3]: delay of 2 ticks on estimator->controller, ticks 10000..20000"), "{text}");
    assert!(text.contains("faults[4]: late plant->estimator sample at ticks 12000, 12500, 18250"), "{text}");
    let dir = TempDir::new("check");
    for (fault, field) in [
        ("kind = \"delay\"\nlink = \"radio\"\nticks = 1", "faults[0].link"),
        ("kind = \"delay\"\nlink = \"command\"\nticks = -2", "faults[0].ticks"),
        ("kind = \"drop\"\nlink = \"command\"\nprobability = 1.2", "faults[0].probability"),
        ("kind = \"crash\"\nrole = \"navigator\"\nat_s = 1\nrestart_after_ticks = 3", "faults[0].role"),
    ] {
        let path = dir.path("bad.toml");
        std::fs::write(&path, format!("name = \"bad\"\nduration_s = 2\n\n[[faults]]\n{fault}\n")).expect("write");
        let o = Command::new(EXE).args(["check", path.to_str().expect("utf-8")]).output().expect("runs");
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(err.contains("bad.toml:") && err.contains(field), "{fault}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
}

#[test]
fn the_sweep_covers_every_fault_family_and_measures_recovery() {
    let o = Command::new(EXE).args(["sweep", "--set", "duration_s=25"]).output().expect("runs");
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{text}\n{}", String::from_utf8_lossy(&o.stderr));
    for family in ["| none | fault-free", "| delay |", "| drop |", "| sensor noise |", "| dryden |", "| crash |"] {
        assert!(text.contains(family), "no {family} row:\n{text}");
    }
    let row = |needle: &str| text.lines().find(|l| l.contains(needle)).unwrap_or_else(|| panic!("no {needle}"));
    assert!(row("fault-free").ends_with("| flies |"), "{text}");
    assert!(row("1 ticks on controller->plant").ends_with("| flies |"), "{text}");
    // A held command through a 200 ms crash comes back, and the sweep says how fast.
    assert!(row("controller crash, hold").contains("recovered in"), "{text}");
    // Both estimators on every row: the paper's is lost on 5 % dropped measurements (the tick
    // and the quantity named), the observer flies them.
    let drops: Vec<&str> = row("5 % on plant->estimator").split('|').map(str::trim).collect();
    assert!(drops[5].starts_with("diverged at tick ") && drops[5].ends_with("tilt)"), "{drops:?}");
    assert_eq!(drops[8], "flies", "{drops:?}");
    for std_m in ["1e-9", "1e-8", "1e-7", "1e-6", "1e-5", "1e-4", "1e-3"] {
        row(&format!("σ = {std_m} m on x, y, z"));
    }
}

#[test]
fn a_lost_vehicle_ends_the_run_as_diverged_with_the_tick_and_quantity_and_finalized_recordings() {
    let dir = TempDir::new("lost");
    // The paper's estimator and 1 µm of measurement noise: the sweep's finding, lost within 2 s.
    let file = dir.path("noisy.toml");
    std::fs::write(
        &file,
        "name = \"noisy\"\nduration_s = 10.0\n[initial]\npos_world_m = [0.5, 0.0, 0.0]\n[reference]\nkind = \"helix\"\n\
         [wind]\nkind = \"paper\"\n[[faults]]\nkind = \"sensor_noise\"\nstd_m = 1e-6\nstd_rad = 1e-6\n",
    )
    .expect("scenario");
    let file = file.to_str().expect("utf-8");
    let mut ends = Vec::new();
    for (name, extra) in [("mp", None), ("ip", Some("--inprocess"))] {
        let out = dir.path(name);
        let mut args = vec!["run", file, "--out", out.to_str().expect("utf-8")];
        args.extend(extra);
        let o = Command::new(EXE).args(&args).stdin(Stdio::null()).output().expect("runs");
        assert_eq!(o.status.code(), Some(3), "diverged is exit code 3:\n{}", String::from_utf8_lossy(&o.stdout));
        let s: Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).expect("summary")).expect("json");
        assert_eq!(s["status"], "diverged");
        let reason = s["reason"].as_str().expect("reason");
        let tick = s["lost"]["tick"].as_u64().expect("lost tick");
        assert!(reason.starts_with(&format!("diverged at tick {tick} (t = ")), "{reason}");
        assert_eq!(s["lost"]["quantity"], "tilt", "{reason}");
        assert!(s["lost"]["value"].as_f64().expect("value") > 90.0);
        assert_eq!(s["ticks"].as_u64(), Some(tick + 1), "stopped at the tick it was lost");
        // Its metrics say lost, never null.
        for key in orchestrator::summary::LOST_METRICS {
            assert_eq!(s[key], "lost", "{key}");
        }
        // The recordings hold every tick up to the lost one, and are finalized.
        let mcap = s["recordings"]["mcap"].as_str().expect("mcap");
        let recorded = recording::mcap_in::read(Path::new(mcap)).expect("MCAP reads back");
        assert_eq!(recorded.ticks.len() as u64, tick + 1);
        let rrd = s["recordings"]["rrd"].as_str().expect("rrd");
        let o = Command::new(common::python()).args(["-m", "rerun", "rrd", "verify", rrd]).output().expect("rerun");
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        ends.push((tick, s["trace_digest"].clone()));
    }
    assert_eq!(ends[0], ends[1], "multi-process and in-process are lost at the same tick, same digest");
}

#[test]
fn the_observer_is_fed_back_the_command_alike_in_process_and_multi_process_and_survives_noise_and_drops() {
    let dir = TempDir::new("observer");
    let base = "name = \"observer\"\nduration_s = 40.0\n[initial]\npos_world_m = [0.5, 0.0, 0.0]\n\
                [reference]\nkind = \"helix\"\n[wind]\nkind = \"paper\"\n";
    let noisy = "[[faults]]\nkind = \"sensor_noise\"\nstd_m = 1e-6\nstd_rad = 1e-6\n";
    let drops = "[[faults]]\nkind = \"drop\"\nlink = \"plant->estimator\"\nprobability = 0.05\n\
                 [[faults]]\nkind = \"delay\"\nlink = \"controller->estimator\"\nticks = 2\nfrom_s = 3.0\nuntil_s = 4.0\n\
                 [[faults]]\nkind = \"crash\"\nrole = \"estimator\"\nat_s = 5.0\nrestart_after_ticks = 20\n";
    // The issue's bar: 3 mm of lateral RMS over 10-40 s with 1 µm of noise and with 5 % drops.
    for (name, faults, noise) in [("noisy", noisy, 1e-6), ("drops", drops, 0.0)] {
        let observer = dir.path(&format!("{name}-observer.toml"));
        let estimator = format!("[estimator]\nkind = \"observer\"\nobserver = {{ noise_std_m = {noise:e} }}\n");
        std::fs::write(&observer, format!("{base}{estimator}{faults}")).expect("scenario");
        let observer = observer.to_str().expect("utf-8");
        let mp = run(&["run", observer, "--no-record"], &dir.path(&format!("{name}-mp")));
        let ip = run(&["run", observer, "--no-record", "--inprocess"], &dir.path(&format!("{name}-ip")));
        assert_eq!(mp["trace_digest"], ip["trace_digest"], "{name}: the feedback path is the same code");
        let lateral = ip["lateral_rms_error_m"].as_f64().expect("metric");
        assert!(lateral <= 3e-3, "{name}: the observer flies, lateral RMS {lateral} m");
        // The paper's differentiator is lost on the same faults.
        let paper = dir.path(&format!("{name}-paper.toml"));
        std::fs::write(&paper, format!("{base}{faults}")).expect("scenario");
        let s = run_until_end(
            &["run", paper.to_str().expect("utf-8"), "--no-record", "--inprocess"],
            &dir.path(&format!("{name}-p")),
            &[3],
        );
        assert_eq!(s["status"], "diverged", "{name}");
    }
}

/// One in-process run of a built-in with `--set`s; its summary.
fn fly(dir: &TempDir, name: &str, scenario: &str, sets: &[&str]) -> Value {
    let mut args = vec!["run", scenario, "--no-record", "--inprocess"];
    for s in sets {
        args.extend(["--set", s]);
    }
    run(&args, &dir.path(name))
}

fn metric(s: &Value, path: &[&str]) -> f64 {
    path.iter().fold(s, |v, k| &v[k]).as_f64().unwrap_or_else(|| panic!("{path:?} in {s}"))
}

#[test]
fn the_observer_preset_meets_the_issue_figures_in_calm_wind_noise_and_altitude() {
    let dir = TempDir::new("observer-figures");
    let observer = ["estimator.kind=observer"];
    // Calm: within 2x of the paper's differentiator (about 1e-6 m).
    let paper = metric(&fly(&dir, "calm-paper", "paper-calm", &[]), &["lateral_rms_error_m"]);
    let calm = metric(&fly(&dir, "calm", "paper-calm", &observer), &["lateral_rms_error_m"]);
    assert!(calm <= 2.0 * paper && paper < 2e-6, "calm: observer {calm} m against the paper's {paper} m");
    // Wind with SMC, no noise: lateral at most 3 mm (the paper's: 14 mm), altitude at most 5 mm;
    // multi-process the same flight.
    let wind = fly(&dir, "wind", "paper-wind-smc", &observer);
    let mp = run(&["run", "paper-wind-smc", "--no-record", "--set", observer[0]], &dir.path("wind-mp"));
    assert_eq!(wind["trace_digest"], mp["trace_digest"]);
    let paper = fly(&dir, "wind-paper", "paper-wind-smc", &[]);
    assert!(metric(&wind, &["lateral_rms_error_m"]) <= 3e-3, "{wind}");
    assert!(metric(&paper, &["lateral_rms_error_m"]) > 1e-2, "the paper's estimator in the wind: {paper}");
    assert!(metric(&wind, &["rms_error_m", "z"]) <= 5e-3, "altitude: {wind}");
    assert!(metric(&paper, &["rms_error_m", "z"]) > 5e-2, "the paper's ρ1 = 0 leaves cm of altitude: {paper}");
    // The preset reached the controller process: its table has the preset's boundary layer and
    // altitude term, and the recorded scenario says so too.
    let params: toml::Table = std::fs::read_to_string(dir.path("wind-mp").join("params/controller.toml"))
        .expect("params")
        .parse()
        .expect("toml");
    assert_eq!(params["switching_gain"].as_float(), Some(4.0), "{params}");
    assert_eq!(params["z"]["rho"].as_float(), Some(2.0), "{params}");
    assert_eq!(params["z"]["switching_gain"].as_float(), Some(30.0), "{params}");
    let recorded = std::fs::read_to_string(dir.path("wind-mp").join("scenario.toml")).expect("scenario");
    assert!(recorded.contains("switching_gain = 4.0"), "{recorded}");
    // 0.1 mm of noise (and 0.1 mrad on ψ), three seeds: at most 3 cm.
    let noise = "faults=[{kind=\"sensor_noise\",std_m=1e-4,std_rad=1e-4}]";
    let mut digests = std::collections::BTreeSet::new();
    for seed in ["seed=1", "seed=2", "seed=3"] {
        let s = fly(
            &dir,
            &format!("noise-{seed}"),
            "paper-wind-smc",
            &["estimator.kind=observer", "estimator.observer.noise_std_m=1e-4", noise, seed],
        );
        assert_eq!(s["status"], "completed", "{s}");
        assert!(metric(&s, &["lateral_rms_error_m"]) <= 3e-2, "σ = 0.1 mm, {seed}: {s}");
        digests.insert(s["trace_digest"].to_string());
    }
    assert_eq!(digests.len(), 3, "each seed draws its own noise");
    // Opting out keeps the paper's controller (K = 20, ρ1 = 0): the altitude error comes back.
    let own =
        fly(&dir, "own", "paper-wind-smc", &["estimator.kind=observer", "estimator.observer.tune_controller=false"]);
    assert!(metric(&own, &["rms_error_m", "z"]) > 5e-2, "{own}");
}

#[test]
fn a_rotor_failure_reaches_a_python_plant_as_a_directive_on_its_clock() {
    // A swapped-in plant (Python) that turns its four rotors at 500 rad/s, held as the tick's
    // vehicle directive says (√scale of the top speed, 800 rad/s): the failure must reach it
    // from the scenario's [[faults]] alone, nothing in its parameters.
    let dir = TempDir::new("py-rotor-failure");
    let plant = r#"
import math, quadbench
from quadbench import wire
class Rotors(quadbench.Plant):
    def __init__(self, params):
        self.speeds = [500.0] * 4
    def output(self, tick):
        s = wire.StateSample(tick=tick.tick, rotors=4, rotor_speed_rad_s=self.speeds)
        return s, wire.MeasurementSample(tick=tick.tick)
    def advance(self, tick, command):
        self.speeds = [500.0] * 4
        for i in range(4):
            scale = tick.vehicle.failed(i)
            if scale is not None:
                self.speeds[i] = min(500.0, 800.0 * math.sqrt(scale))
    def reset(self):
        pass
quadbench.serve(Rotors)
"#;
    std::fs::write(dir.path("rotors.py"), plant).expect("script");
    let scenario = dir.path("failing.toml");
    std::fs::write(
        &scenario,
        "name = \"failing\"\nduration_s = 0.5\n[plant]\nvehicle = \"hummingbird\"\n\
         [components.plant]\ncommand = [\"python3\", \"rotors.py\"]\n[[faults]]\nkind = \"rotor_failure\"\nrotor = 2\nfrom_s = 0.2\nthrust_scale = 0.09\n",
    )
    .expect("scenario");
    let (o, _) = common::quadbench_with_python(&[
        "run",
        scenario.to_str().expect("utf-8"),
        "--out",
        dir.path("run").to_str().expect("utf-8"),
    ]);
    let text = format!("{}\n{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(o.status.success(), "{text}");
    let run = recording::mcap_in::read(&dir.path("run/failing.mcap")).expect("MCAP");
    // The directive of tick k acts over [t_k, t_{k+1}): seen in the state of tick k + 1.
    let from = 200;
    for r in &run.ticks {
        let w = r.state.rotor_speed_rad_s;
        let want_2 = if r.tick.tick > from { 800.0 * 0.09f64.sqrt() } else { 500.0 };
        assert_eq!([w[0], w[1], w[3]], [500.0; 3], "tick {}", r.tick.tick);
        assert!((w[2] - want_2).abs() < 1e-12, "tick {}: rotor 2 at {} rad/s, want {want_2}", r.tick.tick, w[2]);
    }
    assert!(run.events.iter().any(|e| e.tick == from && e.message.contains("rotor 2")), "{:?}", run.events);
}
