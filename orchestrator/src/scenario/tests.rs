use super::*;

#[test]
fn builtins_parse_and_match_the_paper() {
    for (name, _) in BUILTIN {
        let s = load(name, &[]).expect("builtin parses").scenario;
        assert_eq!(&s.name, name);
        if *name == "takeoff-land" || name.starts_with("betaflight-") {
            // The vehicle's: landed with its motors off, on rotors.
            assert_eq!(s.initial.pos_world_m, [0.0; 3]);
            assert!(
                s.plant.ground.is_some() && s.plant.rotors.as_ref().and_then(|r| r.initial_speed_rad_s) == Some(0.0)
            );
            if name.starts_with("betaflight-") {
                // Betaflight flies it: the firmware in the controller role, on racer5, told the
                // tick rate its loop runs at.
                assert_eq!(
                    (s.controller.kind, s.plant.vehicle),
                    (controller::ControllerKind::Betaflight, Some(plant::Vehicle::Racer5))
                );
                assert!(s.components.controller.command.is_none());
                let params = s.role_params(lockstep::Role::Controller);
                assert_eq!(params.get::<f64>("betaflight.tick_rate_hz").ok().flatten(), Some(s.rate_hz));
            }
            continue;
        }
        assert_eq!(s.initial.pos_world_m, [0.5, 0.0, 0.0]);
        if name.starts_with("paper-") {
            assert_eq!((s.duration_s, s.rate_hz, s.ticks()), (40.0, 1000.0, 40_000));
            assert!(s.faults.is_empty() && s.disturbances.is_empty(), "{name}");
        } else if name.ends_with("-wind") {
            // The sensor scenarios: the paper's case on realistic sensors and the stack for them.
            assert!(s.sensors.has_imu() && s.sensors.position.is_some(), "{name}");
            assert_eq!(s.wind, WindConfig::paper());
            assert_eq!(
                (s.estimator.kind, s.controller.kind),
                (estimator::EstimatorKind::Ekf, controller::ControllerKind::Model)
            );
        } else {
            assert!(!s.faults.is_empty() || !s.disturbances.is_empty(), "{name} shows off a fault family");
        }
    }
    let calm = load("paper-calm", &[]).expect("ok").scenario;
    assert!(!calm.controller.sliding_mode);
    assert_eq!(calm.wind, WindConfig::None);
    let smc = load("paper-wind-smc", &[]).expect("ok").scenario;
    assert!(smc.controller.sliding_mode);
    assert_eq!(smc.wind, WindConfig::paper());
}

#[test]
fn a_firmware_key_it_does_not_know_or_a_rate_it_cannot_run_at_is_refused_by_name() {
    let base = load("betaflight-hover", &[]).expect("ok").source;
    let typo = base.replace(
        "arm_at_s = 6.0",
        "arm_at_s = 6.0
arm_at = 6.0",
    );
    let e = parse("bf.toml", &typo).expect_err("unknown key");
    assert!(e.field.starts_with("controller.betaflight.pilot") && e.to_string().contains("arm_at"), "{e}");
    assert_eq!(e.line, typo.lines().position(|l| l == "arm_at = 6.0").map(|i| i + 1), "{e}");
    let e = load("betaflight-hover", &["rate_hz=3000".into()]).expect_err("3 kHz: 333.3 us a tick");
    assert!(e.to_string().contains("rate_hz") && e.to_string().contains("whole number"), "{e}");
    let e = load("betaflight-hover", &["controller.betaflight.blackbox=\"1/3\"".into()]).expect_err("no such rate");
    assert!(e.to_string().contains("controller.betaflight.blackbox"), "{e}");
    let e = load("betaflight-hover", &["controller.betaflight.cli=[\"save\"]".into()]).expect_err("save is ours");
    assert!(e.to_string().contains("controller.betaflight.cli"), "{e}");
}

#[test]
fn sensor_and_pairing_errors_name_the_field_and_line() {
    let src = "name = \"x\"\n[sensors.position]\npreset = \"mocap\"\nnoise_std = -0.001\n";
    let e = parse("s.toml", src).expect_err("negative noise");
    assert_eq!((e.line, e.field.as_str()), (Some(4), "sensors.position.noise_std"), "{e}");
    let e = parse("p.toml", "name = \"x\"\n[sensors.gyro]\npreset = \"mems\"\n").expect_err("unknown preset");
    assert_eq!(e.line, Some(3), "{e}");
    let e = parse("y.toml", "name = \"x\"\n[sensors.yaw]\nbias = [0.1, 0.0, 0.0]\n").expect_err("one axis");
    assert_eq!(e.field, "sensors.yaw.bias", "{e}");
    let e = parse("e.toml", "name = \"x\"\n[estimator]\nkind = \"ekf\"\n").expect_err("no IMU");
    assert_eq!((e.line, e.field.as_str()), (Some(3), "estimator.kind"), "{e}");
    assert!(e.message.contains("sensors.gyro"), "{e}");
    let e = parse("c.toml", "name = \"x\"\n[controller]\nkind = \"model\"\n").expect_err("no full state");
    assert_eq!((e.line, e.field.as_str()), (Some(3), "controller.kind"), "{e}");
}

#[test]
fn unknown_field_names_file_line_and_field() {
    let src = "name = \"x\"\n\n[controller.x]\nlambda = 3\nalpha9 = 1\n";
    let e = parse("my.toml", src).expect_err("must fail");
    assert_eq!(e.file, "my.toml");
    assert_eq!(e.line, Some(5));
    assert_eq!(e.field, "controller.x.alpha9");
    assert!(e.message.contains("unknown field"), "{e}");
    assert!(e.to_string().starts_with("my.toml:5: controller.x.alpha9:"), "{e}");
}

#[test]
fn invalid_values_name_their_line() {
    let src = "name = \"x\"\n[controller.y]\nalpha2 = 1.0\nalpha1 = 1.0\nalpha0 = 5.0\n";
    let e = parse("h.toml", src).expect_err("Hurwitz");
    assert_eq!((e.line, e.field.as_str()), (Some(5), "controller.y.alpha0"));
    let e = parse("d.toml", "name = \"x\"\nduration_s = -1\n").expect_err("negative");
    assert_eq!((e.line, e.field.as_str()), (Some(2), "duration_s"));
    let e = parse("t.toml", "name = \"x\"\nduration_s = \"long\"\n").expect_err("type");
    assert_eq!(e.line, Some(2));
    let e = parse("w.toml", "name = \"x\"\n[run]\nwait = \"busy\"\n").expect_err("wait");
    assert_eq!((e.line, e.field.as_str()), (Some(3), "run.wait"));
}

#[test]
fn sets_override_and_unknown_keys_list_the_valid_ones() {
    let l = load("paper-calm", &["duration_s=2".into(), "controller.x.rho=1.5".into()]).expect("ok");
    assert_eq!(l.scenario.duration_s, 2.0);
    assert_eq!(l.scenario.controller.x.rho, 1.5);
    let e = load("paper-calm", &["controller.x.rhoo=1".into()]).expect_err("unknown");
    assert_eq!(e.field, "controller.x.rhoo");
    assert!(e.message.contains("valid keys") && e.message.contains("controller.x.rho"), "{e}");
    let e = load("paper-calm", &["duration_s=-3".into()]).expect_err("invalid");
    assert_eq!(e.field, "duration_s");
    // Another kind of a tagged table starts from that kind's defaults.
    let l = load("paper-calm", &["reference.kind=figure_eight".into(), "reference.omega_rad_s=0.3".into()])
        .expect("switch kind");
    assert!(matches!(l.scenario.reference, ReferenceConfig::FigureEight { omega_rad_s, .. } if omega_rad_s == 0.3));
    let l = load("paper-wind", &["wind.kind=none".into()]).expect("switch wind off");
    assert_eq!(l.scenario.wind, WindConfig::None);
}

#[test]
fn bad_fault_declarations_name_the_fault_and_field() {
    let base = "name = \"x\"\nduration_s = 5\n[[faults]]\nkind = \"delay\"\nlink = \"command\"\nticks = 2\n";
    assert!(parse("f.toml", base).is_ok());
    for (fault, line, field, says) in [
        ("kind = \"drop\"\nlink = \"radio\"\nprobability = 0.1", 9, "faults[1].link", "unknown link"),
        ("kind = \"delay\"\nlink = \"measurement\"\nticks = -1", 10, "faults[1].ticks", "0..=512"),
        ("kind = \"drop\"\nlink = \"estimate\"\nprobability = 1.5", 10, "faults[1].probability", "[0, 1]"),
        ("kind = \"crash\"\nrole = \"gps\"\nat_s = 1\nrestart_after_ticks = 5", 9, "faults[1].role", "unknown role"),
        ("kind = \"crash\"\nrole = \"plant\"\nat_s = 1\nrestart_after_ticks = 5", 9, "faults[1].role", "cannot reboot"),
        ("kind = \"jitter\"\nlink = \"command\"\nmax_ticks = 3\nbogus = 1", 11, "faults[1].bogus", "unknown field"),
        ("kind = \"dly\"  # a typo\nlink = \"command\"\nticks = 2", 8, "faults[1].kind", "unknown variant"),
        ("kind = \"late\"\nlink = \"command\"\nat_s = [-9.0]", 10, "faults[1].at_s", "not negative"),
        (
            "kind = \"crash\"\nrole = \"controller\"\nat_s = 1\nrestart_after_ticks = 500\n[[faults]]\nkind = \"crash\"\nrole = \"controller\"\nat_s = 1.2\nrestart_after_ticks = 5",
            15,
            "faults[2].at_s",
            "still down",
        ),
    ] {
        let src = format!("{base}[[faults]]\n{fault}\n");
        let e = parse("f.toml", &src).expect_err(fault);
        assert_eq!((e.line, e.field.as_str()), (Some(line), field), "{e}");
        assert!(e.message.contains(says), "{e}");
    }
    let e = parse("w.toml", "name = \"x\"\n[wind]\nkind = \"dryden\"\n").expect_err("no drag");
    assert_eq!((e.line, e.field.as_str()), (Some(3), "wind.kind"), "{e}");
}

#[test]
fn resolved_toml_round_trips() {
    let s = load("paper-wind-smc", &[]).expect("ok").scenario;
    assert_eq!(parse("x", &s.to_toml()).expect("round trip"), s);
}

/// A scenario file in a folder of its own; removed on drop.
struct TempScenario(std::path::PathBuf);

impl TempScenario {
    fn new(tag: &str, source: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("quadbench-scenario-{tag}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let path = dir.join("s.toml");
        std::fs::write(&path, source).expect("write");
        Self(path)
    }
    fn load(&self, sets: &[&str]) -> Loaded {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        load(self.0.to_str().expect("utf-8"), &sets).expect("loads")
    }
}

impl Drop for TempScenario {
    fn drop(&mut self) {
        if let Some(dir) = self.0.parent() {
            let _ = std::fs::remove_dir_all(dir);
        }
    }
}

fn keys(l: &Loaded) -> Vec<&str> {
    l.presets.iter().map(|c| c.key.as_str()).collect()
}

#[test]
fn the_observer_preset_fills_only_what_the_file_and_the_sets_leave_unset() {
    let f = TempScenario::new(
        "observer",
        "name = \"obs\"\n[estimator]\nkind = \"observer\"\n[estimator.observer]\nnoise_std_m = 0.0\n[controller.z]\nrho = 1.5\n",
    );
    let defaults = ControllerParams::default();
    // The file's own z.rho is kept; the preset fills the two keys it left unset.
    let l = f.load(&[]);
    assert_eq!(l.scenario.controller.z.rho, 1.5);
    assert_eq!((l.scenario.controller.switching_gain, l.scenario.controller.z.switching_gain), (4.0, Some(30.0)));
    assert_eq!(keys(&l), ["controller.switching_gain", "controller.z.switching_gain"]);
    // The run's message: `tune_controller = false` keeps the user's gains and fills nothing.
    let l = f.load(&["estimator.observer.tune_controller=false"]);
    assert_eq!(l.scenario.controller.z.rho, 1.5, "the file's value, not the preset's 2");
    assert_eq!(l.scenario.controller.switching_gain, defaults.switching_gain);
    assert_eq!(l.scenario.controller.z.switching_gain, None);
    assert!(l.presets.is_empty(), "{:?}", l.presets);
    // A --set counts like the file, before or after the kind.
    let l = f.load(&["controller.switching_gain=7"]);
    assert_eq!((l.scenario.controller.switching_gain, l.scenario.controller.z.rho), (7.0, 1.5));
    assert_eq!(keys(&l), ["controller.z.switching_gain"]);
    assert!(l.scenario.to_toml().contains("rho = 1.5"), "the resolved scenario says what flies");
}

#[test]
fn the_observer_preset_fills_the_same_whatever_the_order_of_the_sets() {
    let expect = |l: &Loaded| {
        assert_eq!(l.scenario.estimator.kind, estimator::EstimatorKind::Observer);
        assert_eq!(l.scenario.controller.z.rho, 1.5, "the set's, not the preset's");
        assert_eq!(l.scenario.controller.z.switching_gain, Some(30.0), "the preset's");
        assert_eq!(keys(l), ["controller.switching_gain", "controller.z.switching_gain"]);
    };
    let sets = |s: &[&str]| s.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    expect(&load("paper-wind-smc", &sets(&["estimator.kind=observer", "controller.z.rho=1.5"])).expect("loads"));
    expect(&load("paper-wind-smc", &sets(&["controller.z.rho=1.5", "estimator.kind=observer"])).expect("loads"));
    // Without the user's z.rho the preset sets it too.
    let l = load("paper-wind-smc", &sets(&["estimator.kind=observer"])).expect("loads");
    assert_eq!(l.scenario.controller.z.rho, 2.0);
    assert_eq!(keys(&l).len(), 3);
}

#[test]
fn a_sensor_preset_fills_the_keys_its_table_leaves_unset_and_the_model_is_the_same() {
    let src = "name = \"x\"\n[sensors.position]\npreset = \"gnss\"\nlatency_ticks = 3\n";
    let raw: Scenario = toml::from_str(src).expect("parses");
    let before = raw.sensors.resolve(raw.rate_hz).expect("resolves");
    let s = parse("s.toml", src).expect("valid");
    assert_eq!(s.sensors.resolve(s.rate_hz).expect("resolves"), before);
    let p = s.sensors.position.expect("declared");
    assert_eq!((p.latency_ticks, p.period_ticks), (Some(3), Some(100)), "the user's latency, the preset's 10 Hz");
    let f = TempScenario::new("sensor", src);
    let l = f.load(&[]);
    assert!(keys(&l).contains(&"sensors.position.noise_std") && !keys(&l).contains(&"sensors.position.latency_ticks"));
}

#[test]
fn a_vehicle_preset_fills_the_plant_field_by_field_and_every_preset_parses() {
    let sets = |s: &[&str]| s.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    let l = load("paper-calm", &sets(&["plant.rotors.tau_up_s=0.01", "plant.vehicle=hummingbird"])).expect("loads");
    let p = &l.scenario.plant;
    let r = p.rotors.as_ref().expect("the preset's rotors");
    assert_eq!((p.mass_kg, p.inertia_kg_m2), (0.5, [3.65e-3, 3.68e-3, 7.03e-3]));
    assert_eq!((r.tau_up_s, r.tau_down_s, r.k_eta_n_per_rad2_s2), (0.01, 0.005, 5.57e-6), "the user's tau_up kept");
    assert!(r.aero.is_some());
    assert!(keys(&l).contains(&"plant.mass_kg") && !keys(&l).contains(&"plant.rotors.tau_up_s"));
    // The paper's vehicle is the default and fills nothing.
    assert!(load("paper-calm", &[]).expect("loads").presets.is_empty());
    for (vehicle, source) in VEHICLES {
        let table: toml::Table = toml::from_str(source).expect("a preset parses");
        let mut s = load("paper-calm", &[]).expect("loads").scenario;
        s.plant.vehicle = Some(*vehicle);
        let filled = s.fill_presets(|_| false);
        assert_eq!(filled.len(), sets::leaves(&table).len(), "{vehicle:?}: every key of its preset is set");
        s.validate().expect("a preset flies a valid plant");
    }
}

/// The vehicle the cases below start from (`H` in issue 35's list).
const H: &str = "name = \"r\"\nduration_s = 1\n[plant]\nvehicle = \"hummingbird\"\n";

/// What `check` says of `H` with `extra` (and `sets`): `(file, line, field, message)`.
fn refused(extra: &str, sets: &[&str]) -> (String, Option<usize>, String, String) {
    let dir = std::env::temp_dir().join(format!("qb-refused-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let path = dir.join(format!("{:x}.toml", xxhash_rust::xxh3::xxh3_64(format!("{extra}{sets:?}").as_bytes())));
    std::fs::write(&path, format!("{H}{extra}")).expect("write");
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let e = load(path.to_str().expect("utf-8"), &sets).expect_err(extra);
    let _ = std::fs::remove_file(&path);
    let file = if e.file.starts_with("--set ") { "--set".to_string() } else { "file".to_string() };
    (file, e.line, e.field, e.message)
}

/// A scenario's extra lines and `--set`s, and the refusal they must give: where (`file` or
/// `--set`), the line, the field, and a part of the reason.
type Refusal = (&'static str, &'static [&'static str], (&'static str, Option<usize>, &'static str, &'static str));

/// Issue 35's numbered cases, each refused by the field the user wrote.
const REFUSALS: &[Refusal] = &[
    // 1. A rotor the vehicle does not have, in the file or by --set.
    (
        "[[faults]]\nkind = \"rotor_failure\"\nrotor = 5\nfrom_s = 0.1\n",
        &[],
        ("file", Some(7), "faults[0].rotor", "has 4 rotors"),
    ),
    (
        "",
        &["faults=[{kind=\"rotor_failure\", rotor=5, from_s=0.1}]"],
        ("--set", None, "faults[0].rotor", "has 4 rotors"),
    ),
    // 2. A lag too fast for the integration step, and the substeps it would need.
    (
        "[plant.rotors]\ntau_up_s = 1e-5\ntau_down_s = 1e-5\n",
        &[],
        ("file", Some(6), "plant.rotors.tau_up_s", "plant.substeps >= 40"),
    ),
    ("[plant.rotors]\ntau_up_s = 5e-5\n", &[], ("file", Some(6), "plant.rotors.tau_up_s", "plant.substeps >= 8")),
    ("mass_kg = 1e-6\n", &[], ("file", Some(5), "plant.mass_kg", "outside")),
    ("[plant.rotors]\narm_length_m = 1e5\n", &[], ("file", Some(6), "plant.rotors.arm_length_m", "10 m")),
    // 3. Arrays too long.
    (
        "[initial]\npos_world_m = [0.5, 0, 0, 7]\n",
        &[],
        ("file", Some(6), "initial.pos_world_m", "takes 3 values, got 4"),
    ),
    (
        "[plant.rotors]\npositions_m = [[0.1, 0.1, 0, 9], [0.1, -0.1, 0], [-0.1, -0.1, 0], [-0.1, 0.1, 0]]\ndirections = [1.0, -1.0, 1.0, -1.0]\n",
        &[],
        ("file", Some(6), "plant.rotors.positions_m[0]", "takes 3 values, got 4"),
    ),
    (
        "[plant.rotors.aero]\nparasitic_drag_n_per_mps2 = [1, 2, 3, 4]\n",
        &[],
        ("file", Some(6), "plant.rotors.aero.parasitic_drag_n_per_mps2", "takes 3 values"),
    ),
    // 4. A table as a positional array.
    ("ground = [5.0, 0.3, true]\n", &[], ("file", Some(5), "plant.ground", "is a table")),
    ("rotors = []\n", &[], ("file", Some(5), "plant.rotors", "is a table")),
    ("battery = [1, 0.001]\n", &[], ("file", Some(5), "plant.battery", "is a table")),
    // 5. The ground.
    ("[plant.ground]\ncontact_height_m = 5\n", &[], ("file", Some(6), "plant.ground.contact_height_m", "[0, 0.05]")),
    (
        "[plant.ground]\n[initial]\npos_world_m = [0, 0, -1]\n",
        &[],
        ("file", Some(7), "initial.pos_world_m", "below the ground"),
    ),
    // 6. Spins without rotors to spin.
    (
        "[plant.rotors]\ndirections = [1.0, 1.0]\n",
        &[],
        ("file", Some(6), "plant.rotors.directions", "without positions_m"),
    ),
    // 8. The battery's physics.
    (
        "[plant.battery]\ninternal_resistance_ohm = 0\n",
        &[],
        ("file", Some(6), "plant.battery.internal_resistance_ohm", "positive"),
    ),
    ("[plant.battery]\ncell_empty_v = 0\n", &[], ("file", Some(6), "plant.battery.cell_empty_v", "positive")),
    (
        "[plant.battery]\navionics_current_a = 1e4\n",
        &[],
        ("file", Some(6), "plant.battery.avionics_current_a", "terminal voltage"),
    ),
    ("[plant.battery]\ncells = 1000\n", &[], ("file", Some(6), "plant.battery.cells", "1..=24")),
    (
        "[plant.battery]\nspeed_per_volt_rad_s_per_v = 1.0\n[plant.rotors]\nspeed_min_rad_s = 100\n",
        &[],
        ("file", Some(6), "plant.battery.speed_per_volt_rad_s_per_v", "below their speed_min_rad_s"),
    ),
    // 9. The field, not a value or a header, at the line or the --set that gave it.
    ("[plant.rotors]\ntau_up_s = \"abc\"\n", &[], ("file", Some(6), "plant.rotors.tau_up_s", "invalid type")),
    (
        "[[faults]]\nkind = \"rotor_failure\"\nrotor = -1\nfrom_s = 0.1\n",
        &[],
        ("file", Some(7), "faults[0].rotor", "-1"),
    ),
    (
        "[reference]\nkind = \"waypoints\"\npoints = [\n  { at_s = 0.0, pos_m = [0, 0, 0] },\n  { at_s = 1.0, pos_m = [0, 0] },\n]\n",
        &[],
        ("file", Some(9), "reference.points[1].pos_m", "invalid length 2"),
    ),
    ("rotors = {}\n[plant.rotors]\ntau_up_s = 0.01\n", &[], ("file", Some(6), "plant.rotors", "duplicate key")),
    ("ground = true\n", &[], ("file", Some(5), "plant.ground", "invalid type")),
    ("rotor = {  }\n", &[], ("file", Some(5), "plant.rotor", "missing field")),
    (
        "[plant.ground]\n",
        &["plant.ground.friction_beta=2"],
        ("--set", None, "plant.ground.friction_beta", "[0.1, 0.5]"),
    ),
    (
        "[plant.rotors]\nspeed_min_rad_s = 2000\n",
        &[],
        ("file", Some(6), "plant.rotors.speed_min_rad_s", "speed_max_rad_s = 1500"),
    ),
    // What the suite's fuzzer found flew as NaN: drag too stiff for the step, air beyond any
    // storm's, a sensor noise whose variance overflows.
    (
        "[plant.drag]\nlinear_n_s_per_m = [1e6, 0, 0]\n",
        &[],
        ("file", Some(6), "plant.drag.linear_n_s_per_m[0]", "plant.substeps >= "),
    ),
    (
        "[wind]\nkind = \"constant\"\nwind_world_mps = [0, 1e300, 0]\n",
        &[],
        ("file", Some(7), "wind.wind_world_mps[1]", "[-120, 120] m/s"),
    ),
    (
        "[estimator]\nkind = \"ekf\"\n[estimator.ekf]\nposition_noise_std_m = [2e305, 0.02, 0.05]\n",
        &[],
        ("file", Some(8), "estimator.ekf.position_noise_std_m[0]", "must lie in"),
    ),
];

#[test]
fn what_check_accepts_flies_as_written_and_each_refusal_names_the_field_the_user_wrote() {
    for (extra, sets, (file, line, field, says)) in REFUSALS {
        let got = refused(extra, sets);
        assert_eq!((got.0.as_str(), got.1, got.2.as_str()), (*file, *line, *field), "{extra:?} {sets:?}: {}", got.3);
        assert!(got.3.contains(says), "{extra:?}: {} (wanted {says:?})", got.3);
    }
    // 7. Moving air acts on a vehicle through its rotors' aerodynamics.
    let windy = format!("{H}[wind]\nkind = \"constant\"\nwind_world_mps = [3, 0, 0]\n");
    parse("w.toml", &windy).expect("a constant wind on the Hummingbird, whose rotors feel the airspeed");
    // Only the kind that flies is checked: the observer's bandwidth bound does not refuse a slow
    // rate that the paper's differentiators fly.
    load("paper-calm", &["rate_hz=50".into()]).expect("the differentiators at 50 Hz");
    let e = load("paper-calm", &["rate_hz=50".into(), "estimator.kind=\"observer\"".into()]).expect_err("the observer");
    assert!(e.field.starts_with("estimator.observer"), "{e}");
}
