use super::*;

#[test]
fn builtins_parse_and_match_the_paper() {
    for (name, _) in BUILTIN {
        let s = load(name, &[]).expect("builtin parses").scenario;
        assert_eq!(&s.name, name);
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
