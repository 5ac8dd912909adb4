use super::file::{parse, vehicle_seed};
use super::*;
use crate::reference::ReferenceConfig;

const PAIR: &str = r#"name = "pair"
duration_s = 2.0
seed = 5

[fleet]
radius_m = 0.4

[reference]
kind = "helix"
center_m = [0.0, 0.0, 1.0]

[[vehicles]]
name = "a"
offset_m = [1.0, 2.0, 0.0]

[[vehicles]]
name = "b"
radius_m = 0.1
seed = 9
plant.mass_kg = 1.5
[[vehicles.faults]]
kind = "crash"
role = "controller"
at_s = 1.0
restart_after_ticks = 10
"#;

fn pair(sets: &[&str]) -> Result<Fleet, ScenarioError> {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    parse("pair.toml", PAIR, &sets)
}

#[test]
fn a_vehicle_takes_the_top_level_and_sets_its_own_keys() {
    let f = pair(&[]).expect("parses");
    let (a, b) = (&f.vehicles[0].loaded.scenario, &f.vehicles[1].loaded.scenario);
    assert_eq!((a.name.as_str(), b.name.as_str()), ("a", "b"));
    assert_eq!((a.plant.mass_kg, b.plant.mass_kg), (1.0, 1.5));
    assert_eq!((f.vehicles[0].radius_m, f.vehicles[1].radius_m), (0.4, 0.1));
    assert!(a.faults.is_empty() && b.faults.len() == 1, "faults are each vehicle's own");
    assert_eq!((a.seed, b.seed), (vehicle_seed(5, 0), 9), "a seed of its own unless it sets one");
    assert_eq!(f.ticks(), 2000);
}

#[test]
fn the_offset_moves_the_reference_and_the_start() {
    let f = pair(&[]).expect("parses");
    let a = &f.vehicles[0].loaded.scenario;
    let ReferenceConfig::Helix { center_m, .. } = a.reference else { panic!("a helix") };
    assert_eq!(center_m, [1.0, 2.0, 1.0]);
    assert_eq!(a.initial.pos_world_m, [1.0, 2.0, 0.0]);
    let b = &f.vehicles[1].loaded.scenario;
    assert_eq!(b.initial.pos_world_m, [0.0; 3], "no offset, no move");
}

#[test]
fn no_two_vehicles_nor_neighbouring_seeds_draw_alike() {
    let seeds: Vec<u64> = (0..16).flat_map(|i| (0..4).map(move |s| vehicle_seed(s, i))).collect();
    let mut unique = seeds.clone();
    unique.sort_unstable();
    unique.dedup();
    assert_eq!(unique.len(), seeds.len());
    assert!(seeds.iter().all(|s| *s <= i64::MAX as u64), "a TOML integer");
}

#[test]
fn a_set_reaches_every_vehicle_or_the_one_it_names() {
    let f = pair(&["plant.mass_kg=2.0", "vehicles.a.plant.gravity_mps2=9.8"]).expect("parses");
    let (a, b) = (&f.vehicles[0].loaded.scenario, &f.vehicles[1].loaded.scenario);
    assert_eq!((a.plant.mass_kg, b.plant.mass_kg), (2.0, 2.0), "a set is the user's last word");
    assert_eq!((a.plant.gravity_mps2, b.plant.gravity_mps2), (9.8, 9.81));
    // The fleet's seed is what each vehicle's own is drawn from; a vehicle's own seed stays.
    let reseeded = pair(&["seed=6"]).expect("parses");
    assert_eq!(reseeded.vehicles[0].loaded.scenario.seed, vehicle_seed(6, 0));
    assert_eq!(reseeded.vehicles[1].loaded.scenario.seed, 9);
    let e = pair(&["vehicles.c.seed=1"]).expect_err("no vehicle c");
    assert!(e.message.contains("the vehicles are a, b"), "{e}");
    let e = pair(&["vehicles.a.duration_s=1.0"]).expect_err("the clock is the fleet's");
    assert_eq!(e.file, "--set vehicles.a.duration_s=1.0");
}

#[test]
fn a_refusal_names_the_field_where_it_was_written() {
    let own = PAIR.replace("plant.mass_kg = 1.5", "plant.mass_kg = -1.5");
    let e = parse("pair.toml", &own, &[]).expect_err("refused");
    let line = own.lines().position(|l| l.contains("-1.5")).expect("there") + 1;
    assert_eq!((e.field.as_str(), e.line), ("vehicles[1].plant.mass_kg", Some(line)), "{e}");
    assert!(e.message.ends_with("(vehicle b)"), "{e}");
    // The top level's key, at its line, for the vehicle that took it from there.
    let top = PAIR.replace("center_m = [0.0, 0.0, 1.0]", "center_m = [0.0, nan, 1.0]");
    let e = parse("pair.toml", &top, &[]).expect_err("refused");
    let line = top.lines().position(|l| l.contains("nan")).expect("there") + 1;
    assert_eq!((e.field.as_str(), e.line), ("reference.center_m", Some(line)), "{e}");
    // A vehicle's fault, in its own [[vehicles.faults]].
    let fault = PAIR.replace("restart_after_ticks = 10", "restart_after_ticks = 0");
    let e = parse("pair.toml", &fault, &[]).expect_err("refused");
    assert!(e.field.starts_with("vehicles[1].faults[0]"), "{e}");
    for (bad, field) in [
        (PAIR.replace("name = \"b\"", "name = \"a\""), "vehicles[1].name"),
        (PAIR.replace("radius_m = 0.1", "radius_m = -0.1"), "vehicles[1].radius_m"),
        (PAIR.replace("offset_m = [1.0, 2.0, 0.0]", "offset_m = [1.0]"), "vehicles[0].offset_m"),
        (PAIR.replace("name = \"b\"", "name = \"b\"\nrate_hz = 500.0"), "vehicles[1].rate_hz"),
    ] {
        let e = parse("pair.toml", &bad, &[]).expect_err(field);
        assert_eq!(e.field, field, "{e}");
        assert!(e.line.is_some(), "{e}");
    }
}

#[test]
fn two_spheres_that_touch_collide_and_the_closest_pair_is_kept() {
    let mut i = Interactions::new(vec!["a".into(), "b".into(), "c".into()], vec![0.25, 0.25, 0.1], 1e-3);
    let far = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 3.0, 0.0]];
    assert!(i.judge(0, &far, &far).is_none());
    let near = [[0.0, 0.0, 0.0], [0.6, 0.0, 0.0], [0.0, 3.0, 0.0]];
    assert!(i.judge(1, &near, &near).is_none(), "0.6 m apart: their spheres (0.5 m) do not touch");
    let min = i.min_separation.clone().expect("kept");
    assert_eq!((min.vehicles.clone(), min.tick), (["a".to_string(), "b".to_string()], 1));
    let touching = [[0.0, 0.0, 0.0], [0.49, 0.0, 0.0], [0.0, 3.0, 0.0]];
    let e = i.judge(2, &touching, &touching).expect("a collision");
    assert_eq!(e.status, crate::flight::Status::Collided);
    assert!(e.reason.contains("vehicles a and b collided at tick 2"), "{}", e.reason);
    assert_eq!(i.collision.as_ref().map(|c| c.tick), Some(2));
}

#[test]
fn a_file_without_vehicles_is_one_scenario_and_every_built_in_fleet_loads() {
    assert!(matches!(load("paper-calm", &[]), Ok(Plan::One(_))));
    for name in builtin_names() {
        let Ok(Plan::Fleet(f)) = load(name, &[]) else { panic!("{name} loads as a fleet") };
        assert!(f.vehicles.len() >= 2, "{name}");
    }
}
