//! A component's bad output is named at the tick it arrives, and blamed on the role that
//! published it (real processes: small Python controllers that misbehave one way each).
// Helpers outside #[test] functions panic on purpose too: a failed set-up is a failed test.
#![allow(clippy::expect_used)]

use std::path::Path;

use serde_json::Value;

mod common;
use common::{TempDir, python_scenario, shm_leftovers};

/// A run that must end with exit status `code`: what it printed, and its summary.
fn fail(scenario: &str, out: &Path, code: i32) -> (String, Value) {
    let (o, pid) =
        common::quadbench_with_python(&["run", scenario, "--no-record", "--out", out.to_str().expect("utf-8")]);
    let text = format!("{}\n{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert_eq!(o.status.code(), Some(code), "{text}");
    assert!(shm_leftovers(pid).is_empty(), "{:?}", shm_leftovers(pid));
    let summary = std::fs::read_to_string(out.join("summary.json")).expect("summary.json");
    (text, serde_json::from_str(&summary).expect("json"))
}

#[test]
fn a_python_controller_that_sends_a_nan_thrust_is_named_at_that_tick_with_no_metrics() {
    let dir = TempDir::new("py-nan");
    let script = r#"
import math, quadbench
class Nan(quadbench.Controller):
    def step(self, tick, estimate):
        thrust = math.nan if tick.tick == 300 else 9.81
        return quadbench.CommandSample(tick=tick.tick, thrust_n=thrust, raw_thrust_n=thrust)
    def reset(self):
        pass
quadbench.serve(Nan)
"#;
    let file = python_scenario(&dir, "nan", script, "");
    let (out, summary) = fail(&file, &dir.path("run"), 1);
    assert_eq!(summary["status"], "aborted", "the controller's fault, not the vehicle's");
    let reason = summary["reason"].as_str().expect("reason");
    assert!(reason.starts_with("controller: published command.thrust_n = NaN at tick 300 (t = 0.300 s)"), "{reason}");
    assert_eq!(summary["ticks"], 301, "recorded up to the tick it arrived, not one more");
    assert_eq!(summary["rms_error_m"], "aborted", "no error metrics for a run that did not fly");
    assert!(out.contains("metrics                  aborted") && !out.contains("RMS "), "{out}");
}

#[test]
fn a_python_controller_that_stamps_the_wrong_tick_is_named_at_once() {
    let dir = TempDir::new("py-tick");
    let script = r#"
import quadbench
class Ahead(quadbench.Controller):
    def step(self, tick, estimate):
        k = tick.tick + (5 if tick.tick >= 200 else 0)
        return quadbench.CommandSample(tick=k, thrust_n=9.81, raw_thrust_n=9.81)
    def reset(self):
        pass
quadbench.serve(Ahead)
"#;
    let file = python_scenario(&dir, "tick", script, "[run]\nwatchdog_s = 60.0\n");
    let (_, summary) = fail(&file, &dir.path("run"), 1);
    let reason = summary["reason"].as_str().expect("reason");
    assert!(
        reason.starts_with("controller: published a command stamped tick 205 where tick 200 was due"),
        "named as it arrived, not by the watchdog: {reason}"
    );
    assert_eq!(summary["ticks"], 200, "every tick before it recorded");
}

/// A Python controller at the rotor-speed level that sends `speeds` (rad/s) for the first 50
/// ticks, then the Hummingbird's hover speed.
fn rotor_speed_controller(speeds: &str) -> String {
    format!(
        r#"
import quadbench
class Speeds(quadbench.Controller):
    LEVELS = (quadbench.wire.LEVEL_ROTOR_SPEEDS,)
    def step(self, tick, estimate):
        w = {speeds} if tick.tick < 50 else [650.0] * 4
        # A plain list, as the README shows.
        return quadbench.CommandSample(tick=tick.tick, level=quadbench.wire.LEVEL_ROTOR_SPEEDS, rotor_cmd=w)
    def reset(self):
        pass
quadbench.serve(Speeds)
"#
    )
}

#[test]
fn a_speed_the_motors_cannot_turn_at_is_clamped_and_said_and_one_no_esc_takes_ends_the_run() {
    let dir = TempDir::new("py-clamp");
    let vehicle = "[plant]\nvehicle = \"hummingbird\"\n";
    // Too fast: clamped to the motors' top speed, as an ESC does; counted per rotor and said.
    let file = python_scenario(&dir, "fast", &rotor_speed_controller("[1e300, 650.0, 650.0, 2000.0]"), vehicle);
    let (o, _) = common::quadbench_with_python(&["run", &file, "--out", dir.path("fast").to_str().expect("utf-8")]);
    let text = format!("{}\n{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path("fast/summary.json")).expect("summary")).expect("json");
    assert_eq!(summary["clamped_ticks"], serde_json::json!([50, 0, 0, 50]), "{text}");
    assert!(text.contains("warning: rotor speed commands outside the motors' limits, clamped to them: rotor 0 on 50 ticks, rotor 3 on 50 ticks"), "{text}");
    let mcap = recording::mcap_in::read(&dir.path("fast/fast.mcap")).expect("MCAP");
    assert!(
        mcap.events.iter().any(|e| e.message.contains("rotor 0, 3") && e.message.contains("clamped")),
        "an event in the recording"
    );
    let flags = mcap.ticks[10].state.vehicle_flags;
    assert_eq!(
        flags & (lockstep::samples::vehicle_flags::clamped(0) | lockstep::samples::vehicle_flags::clamped(3)),
        lockstep::samples::vehicle_flags::clamped(0) | lockstep::samples::vehicle_flags::clamped(3)
    );
    // A negative speed: no ESC's, the run ends, naming the controller, the rotor and the tick.
    let file = python_scenario(&dir, "negative", &rotor_speed_controller("[650.0, -500.0, 650.0, 650.0]"), vehicle);
    let (_, summary) = fail(&file, &dir.path("negative"), 1);
    let reason = summary["reason"].as_str().expect("reason");
    assert!(reason.starts_with("controller: published command.rotor_cmd[1] = -500 at tick 0"), "{reason}");
}

/// One test component for every role: a plant that holds still, an estimator that estimates
/// nothing, a controller that asks for the hover thrust, each of which publishes a NaN in one
/// named float field (`argv`: field, index) at tick 3.
const POISONER: &str = r#"
import math, sys, quadbench
from quadbench import wire
ROLE, SAMPLE, FIELD, INDEX = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
def poison(tick, sample, name):
    if name == SAMPLE and tick.tick == 3:
        value = getattr(sample, FIELD)
        if isinstance(value, float):
            setattr(sample, FIELD, math.nan)
        else:
            value[INDEX] = math.nan
    return sample
class Plant(quadbench.Plant):
    def output(self, tick):
        state = poison(tick, wire.StateSample(tick=tick.tick), "state")
        return state, poison(tick, wire.MeasurementSample(tick=tick.tick), "measurement")
    def advance(self, tick, command):
        pass
    def reset(self):
        pass
class Estimator(quadbench.Estimator):
    def step(self, tick, measurement):
        return poison(tick, wire.EstimateSample(tick=tick.tick), "estimate")
    def reset(self):
        pass
class Controller(quadbench.Controller):
    def step(self, tick, estimate):
        return poison(tick, wire.CommandSample(tick=tick.tick, thrust_n=9.81, raw_thrust_n=9.81), "command")
    def reset(self):
        pass
quadbench.serve({"plant": Plant, "estimator": Estimator, "controller": Controller}[ROLE])
"#;

#[test]
fn a_nan_in_any_float_field_of_any_published_sample_aborts_the_run_naming_the_role_and_field_at_its_tick() {
    // The fields come from the wire's own table (`quadbench layouts`), not a list in this test:
    // a float field added to a sample is poisoned here too.
    let layouts: Value = serde_json::from_str(&common::quadbench_ok(&["layouts"])).expect("layouts JSON");
    let owners = [
        ("StateSample", "plant", "state"),
        ("MeasurementSample", "plant", "measurement"),
        ("EstimateSample", "estimator", "estimate"),
        ("CommandSample", "controller", "command"),
    ];
    let mut cases = Vec::new();
    for (rust, role, sample) in owners {
        let layout = layouts.as_array().expect("array").iter().find(|t| t["rust"] == rust).expect(rust);
        for f in layout["fields"].as_array().expect("fields") {
            let (name, ty) = (f["name"].as_str().expect("name"), f["type"].as_str().expect("type"));
            if ty == "f64" {
                cases.push((role, sample, name.to_string(), None));
            } else if let Some(n) = ty.strip_prefix("[f64; ").and_then(|t| t.strip_suffix(']')) {
                // The last element, so that the index is seen to be named.
                cases.push((role, sample, name.to_string(), Some(n.parse::<usize>().expect("length") - 1)));
            }
        }
    }
    assert!(cases.len() >= 31, "{} float fields", cases.len());
    let dir = TempDir::new("py-nan-fields");
    std::fs::write(dir.path("poison.py"), POISONER).expect("script");
    // Two at a time: each is three processes, one of them Python.
    let failures: Vec<String> = std::thread::scope(|scope| {
        let chunks: Vec<_> = cases.chunks(cases.len().div_ceil(2)).collect();
        let handles: Vec<_> = chunks
            .into_iter()
            .map(|chunk| {
                let dir = &dir;
                scope.spawn(move || {
                    let mut failures = Vec::new();
                    for (role, sample, field, index) in chunk {
                        let tag = format!("{sample}-{field}");
                        let toml = format!(
                            "name = \"{tag}\"\nduration_s = 0.05\n[components.{role}]\ncommand = [\"python3\", \"poison.py\", \"{role}\", \"{sample}\", \"{field}\", \"{}\"]\n",
                            index.unwrap_or(0)
                        );
                        let file = dir.path(&format!("{tag}.toml"));
                        std::fs::write(&file, toml).expect("scenario");
                        let out = dir.path(&tag);
                        let (o, pid) = common::quadbench_with_python(&[
                            "run", file.to_str().expect("utf-8"), "--no-record", "--out", out.to_str().expect("utf-8"),
                        ]);
                        let text = String::from_utf8_lossy(&o.stderr).to_string();
                        let summary: Value = std::fs::read_to_string(out.join("summary.json"))
                            .ok()
                            .and_then(|s| serde_json::from_str(&s).ok())
                            .unwrap_or(Value::Null);
                        let named = match index {
                            Some(i) => format!("{sample}.{field}[{i}]"),
                            None => format!("{sample}.{field}"),
                        };
                        let want = format!("{role}: published {named} = NaN at tick 3 ");
                        let reason = summary["reason"].as_str().unwrap_or_default();
                        if o.status.code() != Some(1)
                            || summary["status"] != "aborted"
                            || !reason.starts_with(&want)
                            || summary["ticks"] != 4
                            || !shm_leftovers(pid).is_empty()
                        {
                            failures.push(format!("{named}: want \"{want}…\", got {summary}\n{text}"));
                        }
                    }
                    failures
                })
            })
            .collect();
        handles.into_iter().flat_map(|h| h.join().expect("thread")).collect()
    });
    assert!(failures.is_empty(), "{} of {} fields not named:\n{}", failures.len(), cases.len(), failures.join("\n"));
}

/// A Python controller at the rotor-speed level: `class_body` declares (or not) what it does.
fn declaring_controller(class_body: &str) -> String {
    format!(
        r#"
import quadbench
class Speeds(quadbench.Controller):
{class_body}
    def step(self, tick, estimate):
        return quadbench.CommandSample(tick=tick.tick, level=quadbench.wire.LEVEL_ROTOR_SPEEDS, rotor_cmd=[650.0] * 4)
    def reset(self):
        pass
quadbench.serve(Speeds)
"#
    )
}

#[test]
fn what_a_component_declares_in_its_hello_decides_the_level_check_and_what_its_summary_shows() {
    let dir = TempDir::new("py-declared");
    let vehicle = "[plant]\nvehicle = \"hummingbird\"\n";
    // A level it did not declare: named at the first such command, with what it did declare.
    let file = python_scenario(&dir, "undeclared", &declaring_controller("    pass"), vehicle);
    let (_, summary) = fail(&file, &dir.path("undeclared"), 1);
    let reason = summary["reason"].as_str().expect("reason");
    assert!(
        reason.starts_with("controller: published command.level = rotor_speeds at tick 0")
            && reason.contains("a level it did not declare (it declared wrench)"),
        "{reason}"
    );
    assert_eq!(summary["capabilities"]["controller"], serde_json::json!(["wrench"]));

    // Declared, on a plant that flies only the wrench: refused before the first tick, naming both.
    let rotors = "    LEVELS = (quadbench.wire.LEVEL_ROTOR_SPEEDS,)";
    let file = python_scenario(&dir, "rotorless", &declaring_controller(rotors), "");
    let (_, summary) = fail(&file, &dir.path("rotorless"), 1);
    let reason = summary["reason"].as_str().expect("reason");
    assert!(
        reason.starts_with(
            "the controller sends rotor_speeds commands and the plant flies only wrench: the vehicle has no rotors"
        ),
        "{reason}"
    );
    assert_eq!(summary["ticks"], 0, "nothing flown");

    // Open loop, declared: the summary measures no tracking and shows no wrench rates.
    let open = format!("{rotors}\n    OPEN_LOOP = True");
    let file = python_scenario(&dir, "open", &declaring_controller(&open), vehicle);
    let (o, _) = common::quadbench_with_python(&[
        "run",
        &file,
        "--no-record",
        "--out",
        dir.path("open").to_str().expect("utf-8"),
    ]);
    let text = String::from_utf8_lossy(&o.stdout).to_string();
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path("open/summary.json")).expect("summary")).expect("json");
    assert_eq!(summary["status"], "completed", "{text}");
    assert_eq!(summary["rms_error_m"], "open loop", "{summary}");
    assert_eq!(summary["capabilities"]["controller"], serde_json::json!(["rotor_speeds", "open_loop"]));
    assert_eq!(summary["wrench_ticks"], 0);
    assert!(text.contains("metrics                  open loop (the controller declared it flies open loop"), "{text}");
    assert!(!text.contains("RMS ") && !text.contains("max command rate"), "{text}");
}
