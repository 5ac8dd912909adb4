//! The vehicle as flight software meets it, end to end: the built-in `takeoff-land` (landed with
//! its motors off, take off, a step, land) and a vehicle with every part on (rotors, motors with
//! noise, aerodynamics, ground, battery) flown multi-process and in-process to one digest.
// Helpers outside #[test] functions panic on purpose too: a failed set-up is a failed test.
#![allow(clippy::expect_used)]

use lockstep::samples::vehicle_flags;
use orchestrator::scenario::{self, Scenario};
use orchestrator::sim;
use orchestrator::tally::Tally;
use trace::TickRecord;

mod common;
use common::TempDir;

fn load(name: &str, sets: &[&str]) -> Scenario {
    let sets: Vec<String> = sets.iter().map(|s| (*s).to_string()).collect();
    scenario::load(name, &sets).expect("loads").scenario
}

fn fly(s: &Scenario) -> (String, Vec<TickRecord>) {
    let mut tally = Tally::new(s.settle_window_s());
    let mut records = Vec::new();
    let lost = sim::run(s, &mut tally, |r: &TickRecord| records.push(*r)).expect("runs").lost;
    assert_eq!(lost, None);
    (tally.digest(), records)
}

#[test]
fn takeoff_land_starts_landed_takes_off_tracks_and_lands_to_rest() {
    let (_, r) = fly(&load("takeoff-land", &[]));
    let at = |t_s: f64| &r[(t_s * 1000.0) as usize];
    let contact = |k: &TickRecord| k.state.vehicle_flags & vehicle_flags::GROUND_CONTACT != 0;
    // Landed, motors off, and held there until the thrust exceeds the weight.
    assert!(contact(at(0.0)) && at(0.0).state.rotor_speed_rad_s[..4] == [0.0; 4]);
    assert!(r.iter().all(|k| k.state.pos_world_m[2] >= 0.0), "never below the ground");
    let lift_off = r.iter().position(|k| !contact(k)).expect("it takes off") as f64 * 1e-3;
    assert!((1.0..2.0).contains(&lift_off), "lifts off at {lift_off} s, once the climb begins");
    // Up, across and back: within 2 cm of each point it stops at.
    for (t, p) in [(6.5, [0.0, 0.0, 1.0]), (11.5, [1.0, 0.0, 1.0]), (14.8, [0.0, 0.0, 1.0])] {
        let x = at(t).state.pos_world_m;
        let e = (0..3).map(|i| (x[i] - p[i]).powi(2)).sum::<f64>().sqrt();
        assert!(e < 0.02, "{e} m from {p:?} at {t} s");
    }
    // Landed again: on the ground, level, at rest, neither drifting nor spinning.
    let touchdown = (15_000..r.len()).find(|&k| contact(&r[k])).expect("it lands") as f64 * 1e-3;
    assert!(touchdown < 18.5, "touches down at {touchdown} s");
    let (a, b) = (at(19.0).state, r.last().expect("ticks").state);
    assert!(contact(at(19.0)) && contact(r.last().expect("ticks")));
    // The ground pushes and never pulls: the landed vehicle, its motors still at about the
    // hover thrust, rests on it lightly (about its 1 mm contact height, level to a hundredth of
    // a degree), and does not wander.
    assert!(r[19_000..].iter().all(|k| k.state.pos_world_m[2] <= 2e-3), "resting on the ground");
    assert!(b.euler_rad[0].abs() < 2e-4 && b.euler_rad[1].abs() < 2e-4, "level: {:?}", b.euler_rad);
    let drift = (0..2).map(|i| (b.pos_world_m[i] - a.pos_world_m[i]).abs()).fold(0.0, f64::max);
    assert!(drift < 1e-5 && (b.euler_rad[2] - a.euler_rad[2]).abs() < 1e-3, "drift {drift} m");
    println!("takeoff-land: lifts off at {lift_off:.3} s, touches down at {touchdown:.3} s");
}

#[test]
fn every_part_on_multiprocess_equals_inprocess_and_the_seed_moves_the_motor_noise() {
    // racer5: rotors, motors with noise, aerodynamics, the battery; the take-off flight's ground.
    let sets = [
        "duration_s=6",
        "plant.vehicle=racer5",
        "plant.rotors.noise_rad_s=5.0",
        "controller.model.mass_kg=0.6",
        "controller.model.inertia_kg_m2=[1.02e-3,1.33e-3,2.23e-3]",
        "controller.x.rho=0.0065",
        "controller.y.rho=0.0086",
        "controller.z.rho=1.2",
    ];
    let (digest, records) = fly(&load("takeoff-land", &sets));
    let last = records.last().expect("ticks");
    assert!(last.state.battery_v > 14.0 && last.measurement.battery_v == last.state.battery_v);
    let targets: Vec<f64> = records.iter().skip(3000).map(|r| r.state.rotor_target_rad_s[0]).collect();
    assert!(targets.windows(2).any(|w| w[0] != w[1]), "the noise moves the targets");
    let (other_seed, _) = fly(&load("takeoff-land", &[&sets[..], &["seed=2"]].concat()));
    assert_ne!(other_seed, digest, "another seed, other motor noise");
    let dir = TempDir::new("vehicle-mp");
    let mut args = vec!["run", "takeoff-land", "--no-record"];
    for s in &sets {
        args.extend(["--set", s]);
    }
    let summary = common::run_for_summary(&args, &dir.path("mp"), &[0]);
    assert_eq!(summary["mode"], "multiprocess");
    assert_eq!(summary["trace_digest"].as_str(), Some(digest.as_str()), "multi-process = in-process");
}

#[test]
fn racer5_at_full_throttle_settles_where_its_sagging_battery_caps_the_motors() {
    use plant::rotors::MAX_ROTORS;
    let s = load("paper-calm", &["plant.vehicle=racer5"]);
    let p = s.plant.clone();
    let (r, b) = (p.rotors.clone().expect("rotors"), p.battery.expect("battery"));
    let mut plant = plant::Plant::new(p, plant::State::default()).expect("valid");
    let full = plant::Command::MotorOutputs([1.0; MAX_ROTORS]);
    for _ in 0..2000 {
        plant.step_command(&full, &plant::Disturbance::default(), 1e-3);
    }
    let v = plant.vehicle_report();
    // The fixed point: ω = k_v V, P = 4 k_m ω³ / η, V = E − R (I_m + I_a), V I_m = P.
    let k_v = r.speed_max_rad_s / b.open_circuit_v(1.0);
    let e =
        b.open_circuit_v(plant.battery().expect("battery").charge()) - b.internal_resistance_ohm * b.avionics_current_a;
    let mut volts = e;
    for _ in 0..200 {
        let power = 4.0 * r.k_m_nm_per_rad2_s2 * (k_v * volts).powi(3) / b.efficiency;
        let disc = e * e - 4.0 * b.internal_resistance_ohm * power;
        volts = e - b.internal_resistance_ohm * 2.0 * power / (e + disc.sqrt());
    }
    println!(
        "racer5 at full throttle: {:.2} V ({volts:.2} V closed form), {:.1} A, rotors {:.0} rad/s of {:.0}",
        v.battery_v, v.battery_current_a, v.speeds_rad_s[0], r.speed_max_rad_s
    );
    assert!((v.battery_v - volts).abs() < 0.01, "{} V against {volts} V", v.battery_v);
    assert!((v.speeds_rad_s[0] - k_v * volts).abs() < 2.0, "{} rad/s", v.speeds_rad_s[0]);
    assert!(v.flags & vehicle_flags::BATTERY_LIMITED == 0, "u = 1 is the ceiling itself, not capped");
}
