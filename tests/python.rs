//! Bring your own controller: the Python runtime and the Rust PID example against each other,
//! end to end (real processes, real shared memory), and every way a Python component can fail.
// Helpers outside #[test] functions panic on purpose too: a failed set-up is a failed test.
#![allow(clippy::expect_used)]

use std::path::Path;
use std::process::{Command, Output, Stdio};

use serde_json::Value;

mod common;
use common::{TempDir, shm_leftovers};

/// Runs `quadbench` with the tests' Python environment first in `PATH`; the orchestrator's pid
/// too, to look for its leftovers in shared memory.
fn quadbench(args: &[&str]) -> (Output, u32) {
    common::quadbench_with_python(args)
}

fn text(o: &Output) -> String {
    format!("{}\n{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

fn summary(dir: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).expect("summary.json")).expect("json")
}

/// A run that must complete; its summary.
fn fly(scenario: &str, out: &Path, sets: &[&str]) -> Value {
    let mut args = vec!["run", scenario, "--no-record", "--out", out.to_str().expect("utf-8")];
    for s in sets {
        args.extend(["--set", s]);
    }
    let (o, pid) = quadbench(&args);
    assert!(o.status.success(), "quadbench {args:?}:\n{}", text(&o));
    assert!(shm_leftovers(pid).is_empty(), "{:?}", shm_leftovers(pid));
    summary(out)
}

/// A run that must end before or during the flight with exit status `code`.
fn fail(scenario: &str, out: &Path, code: i32) -> (String, Option<Value>) {
    let (o, pid) = quadbench(&["run", scenario, "--no-record", "--out", out.to_str().expect("utf-8")]);
    assert_eq!(o.status.code(), Some(code), "{}", text(&o));
    assert!(shm_leftovers(pid).is_empty(), "{:?}", shm_leftovers(pid));
    let summary =
        std::fs::read_to_string(out.join("summary.json")).ok().map(|t| serde_json::from_str(&t).expect("json"));
    (text(&o), summary)
}

/// A run that must end `aborted` (exit 1): its reason, and what it printed.
fn aborted(scenario: &str, dir: &TempDir) -> (String, String) {
    let (out, summary) = fail(scenario, &dir.path("run"), 1);
    let summary = summary.expect("summary");
    assert_eq!(summary["status"], "aborted");
    (summary["reason"].as_str().expect("reason").to_string(), out)
}

fn build_rust_pid() {
    let o = Command::new(env!("CARGO"))
        .args(["build", "--release", "--quiet", "--workspace", "--bins"])
        .current_dir(common::root())
        .output()
        .expect("cargo runs");
    assert!(o.status.success(), "{}", text(&o));
}

fn example(path: &str) -> String {
    common::root().join(path).display().to_string()
}

/// The Python PID as a probe: it also opens the inputs `opens` makes (Python lines), and each
/// tick runs `record` (Python lines, with `f` the open `log` and `tick` the tick) before it
/// publishes its command.
fn pid_probe(log: &Path, opens: &str, record: &str) -> String {
    format!(
        r#"
import sys, quadbench
sys.path.insert(0, {examples:?})
from pid import Pid
rt = quadbench.Runtime.from_env("controller")
clock = rt.clock()
estimates = rt.input(quadbench.EstimateSample)
{opens}
commands = rt.output(quadbench.CommandSample)
pid = Pid(quadbench.Params.from_env())
rt.ready()
with open({log:?}, "a", buffering=1) as f:
    while (tick := clock.next_tick()) is not None:
{record}
        commands.publish(pid.step(tick, estimates.receive(tick)))
"#,
        examples = example("examples/python-pid"),
        log = log.display().to_string(),
    )
}

fn python_scenario(dir: &TempDir, name: &str, script: &str, extra: &str) -> String {
    common::python_scenario(dir, name, script, extra)
}

#[test]
fn the_python_mirrors_views_and_fault_arithmetic_agree_with_rust() {
    let dir = TempDir::new("py-contract");
    let (o, _) = quadbench(&["layouts"]);
    assert!(o.status.success(), "{}", text(&o));
    let layouts = dir.path("layouts.json");
    std::fs::write(&layouts, &o.stdout).expect("layouts");
    let script = common::root().join("tests/python_contract.py");
    let o = Command::new(common::python()).arg(&script).arg(&layouts).output().expect("python runs");
    assert!(o.status.success(), "{}", text(&o));
}

#[test]
fn the_python_pid_flies_bit_for_bit_as_the_rust_pid() {
    build_rust_pid();
    let dir = TempDir::new("py-pid");
    let rust = fly(&example("examples/pid-controller/pid.toml"), &dir.path("rust"), &[]);
    let python = fly(&example("examples/python-pid/pid.toml"), &dir.path("python"), &[]);
    let again = fly(&example("examples/python-pid/pid.toml"), &dir.path("again"), &[]);
    assert_eq!(rust["trace_digest"], python["trace_digest"], "Rust PID vs Python PID");
    assert_eq!(python["trace_digest"], again["trace_digest"], "twice in a row");
    // It flies on estimates, not on the true state: the helix is tracked to within centimetres.
    let lateral = python["lateral_rms_error_m"].as_f64().expect("metric");
    assert!(lateral < 0.05, "lateral RMS {lateral} m");
    // The controller was handed its own parameter table, not the scenario.
    let params = std::fs::read_to_string(dir.path("python/params/controller.toml")).expect("params");
    assert!(params.contains("pos_omega_rad_s") && !params.contains("[plant") && !params.contains("wind"), "{params}");
}

#[test]
fn with_every_fault_and_a_controller_restart_the_python_pid_matches_the_rust_pid() {
    build_rust_pid();
    let dir = TempDir::new("py-faults");
    let faults = std::fs::read_to_string(common::root().join("tests/all-faults.toml")).expect("scenario");
    // The controller stalls too, so that the Python output's stall path is exercised.
    let stall = "\n[[faults]]\nkind = \"stall\"\nrole = \"controller\"\nfrom_s = 1.2\nduration_s = 0.05\n";
    let write = |name: &str, command: &str| {
        let path = dir.path(&format!("{name}.toml"));
        let body = faults.replacen("name = \"all-faults\"", &format!("name = \"{name}\""), 1) + stall;
        std::fs::write(&path, format!("{body}\n[components.controller]\ncommand = {command}\n")).expect("scenario");
        path.display().to_string()
    };
    let rust = write("rust", &format!("[\"{}\"]", example("target/release/pid-controller")));
    let python = write("python", &format!("[\"python3\", \"{}\"]", example("examples/python-pid/pid.py")));
    let a = fly(&rust, &dir.path("a"), &[]);
    let b = fly(&python, &dir.path("b"), &[]);
    let c = fly(&python, &dir.path("c"), &[]);
    assert_eq!(a["trace_digest"], b["trace_digest"], "Rust PID vs Python PID, every fault on");
    assert_eq!(b["trace_digest"], c["trace_digest"], "twice in a row");
    assert_eq!(a["fault_counts"], b["fault_counts"]);
    let restarts = |s: &Value| s["components"].as_array().expect("components")[2]["restarts"].as_u64();
    assert_eq!((restarts(&a), restarts(&b)), (Some(1), Some(1)), "the controller crashed and came back");
    for (kind, n) in b["fault_counts"].as_object().expect("counts") {
        assert!(n.as_u64().unwrap_or(0) > 0, "{kind} never happened");
    }
}

#[test]
fn a_python_mirror_with_a_field_missing_is_refused_at_connection_naming_both_types() {
    let dir = TempDir::new("py-layout");
    let script = r#"
import ctypes, quadbench
from quadbench import wire
class Estimate(ctypes.Structure):
    TOPIC = "quadbench/estimate"
    _fields_ = [f for f in wire.EstimateSample._fields_ if f[0] != "yaw_err"]
    @staticmethod
    def type_name():
        return "quadbench.Estimate.v8"
quadbench.runtime.INPUTS["controller"] = {Estimate: 1}
rt = quadbench.Runtime.from_env("controller")
rt.input(Estimate)
"#;
    let file = python_scenario(&dir, "layout", script, "");
    let (reason, out) = aborted(&file, &dir);
    assert!(reason.contains("controller") && reason.contains("before connecting"), "{reason}");
    // Both type names and both sizes.
    assert!(reason.contains("carries `quadbench.Estimate.v8` (232 bytes)"), "{reason}\n{out}");
    assert!(reason.contains("declares `quadbench.Estimate.v8` (216 bytes"), "{reason}\n{out}");
}

#[test]
fn a_python_controller_that_raises_is_reported_with_its_role_tick_and_traceback() {
    let dir = TempDir::new("py-raise");
    let script = r#"
import quadbench
class Boom(quadbench.Controller):
    def step(self, tick, estimate):
        if tick.tick == 500:
            raise ValueError("gain schedule ran out at tick 500")
        return quadbench.CommandSample(tick=tick.tick, thrust_n=9.81)
    def reset(self):
        pass
quadbench.serve(Boom)
"#;
    let file = python_scenario(&dir, "raise", script, "");
    let (reason, _) = aborted(&file, &dir);
    assert!(reason.contains("controller") && reason.contains("exited with status 1"), "{reason}");
    assert!(reason.contains("last tick it completed: 499"), "{reason}");
    assert!(reason.contains("ValueError: gain schedule ran out at tick 500"), "{reason}");
    assert!(reason.contains("in step"), "the traceback's tail: {reason}");
}

#[test]
fn a_python_controller_that_never_says_ready_is_named_by_the_start_up_timeout() {
    let dir = TempDir::new("py-ready");
    let script = r#"
import time, quadbench
rt = quadbench.Runtime.from_env("controller")
rt.clock()
rt.input(quadbench.EstimateSample)
time.sleep(600)
"#;
    let file = python_scenario(&dir, "ready", script, "[run]\nstartup_timeout_s = 3.0\n");
    let (reason, _) = aborted(&file, &dir);
    assert!(reason.contains("start-up timeout: controller did not connect within 3 s"), "{reason}");
}

#[test]
fn a_missing_interpreter_package_or_module_is_reported_before_the_run_starts() {
    let dir = TempDir::new("py-missing");
    // A module the script imports that the environment does not have.
    let file = python_scenario(&dir, "module", "import quadbench\nimport no_such_module_here\n", "");
    let (out, summary) = fail(&file, &dir.path("module-run"), 2);
    assert!(summary.is_none(), "nothing ran");
    assert!(out.contains("components.controller.command") && out.contains("no_such_module_here"), "{out}");
    // An interpreter that is not there.
    let file = python_scenario(&dir, "interp", "import quadbench\n", "");
    let toml = std::fs::read_to_string(&file).expect("scenario").replace("\"python3\"", "\"python3.99\"");
    std::fs::write(&file, toml).expect("scenario");
    let (out, _) = fail(&file, &dir.path("interp-run"), 2);
    assert!(out.contains("`python3.99` is neither in PATH nor beside quadbench"), "{out}");
    // An interpreter without the quadbench package.
    let bare = dir.path("bare");
    let o = Command::new("python3").args(["-m", "venv", "--without-pip"]).arg(&bare).output().expect("venv");
    assert!(o.status.success(), "{}", text(&o));
    let file = python_scenario(&dir, "bare", "import quadbench\n", "");
    let toml = std::fs::read_to_string(&file)
        .expect("scenario")
        .replace("\"python3\"", &format!("\"{}\"", bare.join("bin/python3").display()));
    std::fs::write(&file, toml).expect("scenario");
    let (out, _) = fail(&file, &dir.path("bare-run"), 2);
    assert!(out.contains("the `quadbench` Python package is not installed"), "{out}");
    // A script that is not there.
    let file = python_scenario(&dir, "gone", "", "");
    std::fs::remove_file(dir.path("gone.py")).expect("rm");
    let (out, _) = fail(&file, &dir.path("gone-run"), 2);
    assert!(out.contains("gone.py") && out.contains("does not exist"), "{out}");
}

/// The code block of `lang` that follows `heading` in `doc` (the README, a guide page).
fn doc_block(doc: &str, heading: &str, lang: &str, nth: usize) -> String {
    let readme = std::fs::read_to_string(common::root().join(doc)).expect("the page");
    let section = &readme[readme.find(heading).expect("heading")..];
    let fence = format!("```{lang}\n");
    let mut rest = section;
    for _ in 0..nth {
        rest = &rest[rest.find(&fence).expect("block") + fence.len()..];
    }
    let start = rest.find(&fence).expect("block") + fence.len();
    let end = start + rest[start..].find("```").expect("end of block");
    rest[start..end].to_string()
}

#[test]
fn the_guide_s_python_controller_runs_as_written_in_under_40_lines() {
    let dir = TempDir::new("py-readme");
    let script = doc_block("docs/components.md", "## Write a controller in Python", "python", 0);
    let scenario = doc_block("docs/components.md", "## Write a controller in Python", "toml", 0);
    assert!(script.lines().count() < 40, "{} lines", script.lines().count());
    std::fs::write(dir.path("hover.py"), &script).expect("script");
    std::fs::write(dir.path("hover.toml"), &scenario).expect("scenario");
    let s = fly(dir.path("hover.toml").to_str().expect("utf-8"), &dir.path("run"), &[]);
    assert_eq!(s["status"], "completed");
    // It holds the hover altitude on the estimates (and, with no roll or pitch torque, the spot).
    let z = s["rms_error_m"]["z"].as_f64().expect("metric");
    assert!(z < 0.01, "altitude RMS {z} m");
    assert!(s["lateral_rms_error_m"].as_f64().expect("metric") < 1e-3);
}

#[test]
fn a_python_controller_that_asks_for_measurements_gets_what_the_rust_estimator_got() {
    let dir = TempDir::new("py-probe");
    let probe_log = dir.path("probe.txt");
    // The Python PID, which also opens the measurement input and writes down what it received.
    let script = pid_probe(
        &probe_log,
        "measurements = rt.input(quadbench.MeasurementSample)",
        r#"        m = measurements.receive(tick)
        p = m.pos_world_m
        imu = " ".join(repr(v) for v in [*m.gyro_body_rad_s, *m.accel_body_mps2])
        f.write(f"{tick.tick} {m.tick} {m.status} {p[0]!r} {p[1]!r} {p[2]!r} {m.yaw_rad!r} {imu}\n")"#,
    );
    std::fs::write(dir.path("probe.py"), script).expect("script");
    let faults = std::fs::read_to_string(common::root().join("tests/all-faults.toml")).expect("scenario");
    let file = dir.path("probe.toml");
    std::fs::write(&file, format!("{faults}\n[components.controller]\ncommand = [\"python3\", \"probe.py\"]\n"))
        .expect("scenario");
    let out = dir.path("run");
    let (o, pid) = quadbench(&["run", file.to_str().expect("utf-8"), "--out", out.to_str().expect("utf-8")]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(shm_leftovers(pid).is_empty());
    let mcap = summary(&out)["recordings"]["mcap"].as_str().expect("mcap").to_string();
    let recorded = recording::mcap_in::read(Path::new(&mcap)).expect("MCAP reads back");
    let log = std::fs::read_to_string(&probe_log).expect("probe log");
    let mut seen = Vec::new();
    for line in log.lines() {
        let f: Vec<&str> = line.split(' ').collect();
        let k: usize = f[0].parse().expect("tick");
        let m = &recorded.ticks[k].measurement;
        let num = |i: usize| f[i].parse::<f64>().expect("number");
        // Bit for bit: delays, late samples, sensor bias, quantization, stuck and noise alike.
        assert_eq!(f[1].parse::<u64>().ok(), Some(m.tick), "source tick at {k}");
        assert_eq!(f[2].parse::<u32>().ok(), Some(m.status), "status at {k}");
        let got = [num(3), num(4), num(5), num(6)].map(f64::to_bits);
        let want = [m.pos_world_m[0], m.pos_world_m[1], m.pos_world_m[2], m.yaw_rad].map(f64::to_bits);
        assert_eq!(got, want, "measurement at tick {k}");
        // And the IMU's channels, with their bias, stuck and noise faults.
        let got: Vec<u64> = (7..13).map(|i| num(i).to_bits()).collect();
        let want: Vec<u64> = m.gyro_body_rad_s.iter().chain(&m.accel_body_mps2).map(|v| v.to_bits()).collect();
        assert_eq!(got, want, "IMU at tick {k}");
        seen.push(k);
    }
    // Every window of a measurement fault was seen (the controller was down over [2100, 2200)).
    for k in [503, 999, 1950, 2550, 2650, 2720, 2850] {
        assert!(seen.contains(&k), "tick {k} not received");
    }
    assert!(!seen.contains(&2150), "a killed controller receives nothing");
}

#[test]
fn a_python_estimator_fed_back_the_command_and_a_python_plant_run_on_the_shared_serve_loops() {
    let dir = TempDir::new("py-roles");
    // An estimator that only forms the tracking errors (57) and writes down the command it is
    // fed back, and a plant that stands still and writes down the command it was given.
    let estimator = format!(
        r#"
import quadbench
class Errors(quadbench.Estimator):
    FEEDBACK = True
    def __init__(self, params):
        self.log = open({log:?}, "w", buffering=1)
    def feedback(self, tick, c):
        self.log.write(f"{{tick.tick}} {{c.tick}} {{c.status}} {{c.thrust_n!r}}\n")
    def step(self, tick, m):
        r = tick.reference
        return quadbench.EstimateSample(
            tick=tick.tick,
            status=m.status & quadbench.status.INPUT_FLAGS,
            x_err=(m.pos_world_m[0] - r.pos_m[0], 0.0, 0.0, 0.0),
            y_err=(m.pos_world_m[1] - r.pos_m[1], 0.0, 0.0, 0.0),
            z_err=(m.pos_world_m[2] - r.pos_m[2], 0.0),
            yaw_err=(m.yaw_rad - r.yaw_rad, 0.0),
        )
    def reset(self):
        pass
quadbench.serve(Errors)
"#,
        log = dir.path("feedback.txt").display().to_string()
    );
    let plant = format!(
        r#"
import quadbench
class Still(quadbench.Plant):
    def __init__(self, params):
        self.pos = tuple(float(v) for v in params.get("initial.pos_world_m", [0.0, 0.0, 0.0]))
        self.log = open({log:?}, "w", buffering=1)
    def output(self, tick):
        s = quadbench.StateSample(tick=tick.tick, pos_world_m=self.pos)
        m = quadbench.MeasurementSample(tick=tick.tick, pos_world_m=self.pos)
        return s, m
    def advance(self, tick, command):
        self.log.write(f"{{tick.tick}} {{command.tick}} {{command.thrust_n!r}}\n")
    def reset(self):
        pass
quadbench.serve(Still)
"#,
        log = dir.path("plant.txt").display().to_string()
    );
    std::fs::write(dir.path("errors.py"), estimator).expect("script");
    std::fs::write(dir.path("still.py"), plant).expect("script");
    let file = dir.path("roles.toml");
    std::fs::write(
        &file,
        "name = \"roles\"\nduration_s = 0.5\n[initial]\npos_world_m = [0.5, 0.0, 0.0]\n\
         [[faults]]\nkind = \"stall\"\nrole = \"estimator\"\nfrom_s = 0.2\nduration_s = 0.01\n\
         [[faults]]\nkind = \"delay\"\nlink = \"controller->estimator\"\nticks = 3\nfrom_s = 0.1\nuntil_s = 0.2\n\
         [[faults]]\nkind = \"drop\"\nlink = \"controller->estimator\"\nat_s = [0.3]\n\
         [components.estimator]\ncommand = [\"python3\", \"errors.py\"]\n\
         [components.plant]\ncommand = [\"python3\", \"still.py\"]\n",
    )
    .expect("scenario");
    let out = dir.path("run");
    let (o, pid) = quadbench(&["run", file.to_str().expect("utf-8"), "--out", out.to_str().expect("utf-8")]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(shm_leftovers(pid).is_empty());
    let mcap = summary(&out)["recordings"]["mcap"].as_str().expect("mcap").to_string();
    let r = recording::mcap_in::read(Path::new(&mcap)).expect("MCAP reads back").ticks;
    assert_eq!(r.len(), 500);
    for (k, t) in r.iter().enumerate() {
        assert_eq!(t.state.pos_world_m, [0.5, 0.0, 0.0], "the Python plant's state at {k}");
        let stalled = (200..210).contains(&k);
        // Stalled: the estimate of tick 199 again, restamped and flagged.
        let src = if stalled { 199 } else { k };
        let want = r[src].measurement.pos_world_m[0] - r[src].tick.reference.pos_m[0];
        assert_eq!(t.estimate.x_err[0].to_bits(), want.to_bits(), "the Python estimate at {k}");
        assert_eq!(t.estimate.status & lockstep::samples::status::STALLED != 0, stalled, "stall flag at {k}");
    }
    // The plant integrates over tick k−1 with the command of tick k−1, as the contract says.
    let log = std::fs::read_to_string(dir.path("plant.txt")).expect("plant log");
    let lines: Vec<&str> = log.lines().collect();
    assert_eq!(lines.len(), 499);
    for line in lines {
        let f: Vec<&str> = line.split(' ').collect();
        let k: usize = f[0].parse().expect("tick");
        assert_eq!(f[1].parse::<usize>().ok(), Some(k), "command of the tick advanced over");
        assert_eq!(f[2].parse::<f64>().ok(), Some(r[k].command.thrust_n), "command at {k}");
    }
    // The estimator was fed back the command of the tick before, through its own link's faults:
    // three ticks late over [100, 200), the one dropped at 300 held (stale).
    let log = std::fs::read_to_string(dir.path("feedback.txt")).expect("feedback log");
    let fed: Vec<(usize, usize, u32, f64)> = log
        .lines()
        .map(|l| {
            let f: Vec<&str> = l.split(' ').collect();
            (
                f[0].parse().expect("tick"),
                f[1].parse().expect("tick"),
                f[2].parse().expect("status"),
                f[3].parse().expect("thrust"),
            )
        })
        .collect();
    assert_eq!(fed.len(), 499);
    let status = lockstep::samples::status::DELAYED_INPUT;
    for &(j, src, flags, thrust) in &fed {
        assert_eq!(thrust.to_bits(), r[src].command.thrust_n.to_bits(), "fed back at {j}");
        match j {
            103..=199 => assert_eq!((src, flags & status != 0), (j - 3, true), "delayed at {j}"),
            300 => {
                assert_eq!((src, flags & lockstep::samples::status::STALE_INPUT != 0), (299, true), "dropped at {j}")
            }
            200..=299 | 301.. | 0..=99 => assert_eq!((src, flags), (j, 0), "nominal at {j}"),
            _ => {}
        }
    }
}

/// The same spins, the same decisions: a long mixed sequence of spin phases (fast, within the
/// ring's own contention, and overrunning a time slice) fed to `lockstep::SpinGovernor` and to
/// the Python runtime's `SpinGovernor` with the same clock.
#[test]
fn the_python_spin_governor_decides_as_the_rust_one() {
    use std::time::{Duration, Instant};
    // (elapsed µs, clock advance µs) per wait: phases of idle and of a busy machine.
    let mut events = Vec::new();
    let mut x: u64 = 12345;
    for k in 0..20_000u64 {
        x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        let busy = (k / 2500) % 2 == 1;
        let r = (x >> 33) % 100;
        let elapsed = match (busy, r) {
            (true, 0..=59) => 3_000 + r * 10,
            (_, 0..=4) => 600,
            (false, 5) => 1_500,
            _ => 10 + r % 40,
        };
        events.push((elapsed, elapsed + 30));
    }
    let budget = Duration::from_micros(50);
    let t0 = Instant::now();
    let mut now_us = 0u64;
    let mut g = lockstep::SpinGovernor::default();
    let mut rust = String::with_capacity(events.len());
    for (elapsed, advance) in &events {
        let now = t0 + Duration::from_micros(now_us);
        if g.should_spin_at(now) {
            g.spun_at(Duration::from_micros(*elapsed), budget, now);
            rust.push('s');
        } else {
            rust.push('b');
        }
        now_us += advance;
    }
    let list: Vec<String> = events.iter().map(|(e, a)| format!("({e},{a})")).collect();
    let script = format!(
        "from quadbench.runtime import SpinGovernor\n\
         g = SpinGovernor()\nnow = 0\nout = []\n\
         for e, a in [{}]:\n    t = now * 1000\n    if g.should_spin(t):\n        g.spun(e * 1000, 50_000, t)\n        out.append('s')\n    else:\n        out.append('b')\n    now += a\n\
         print(''.join(out))\n",
        list.join(",")
    );
    let mut child = Command::new(common::python())
        .arg("-")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("python");
    {
        use std::io::Write;
        child.stdin.take().expect("stdin").write_all(script.as_bytes()).expect("script");
    }
    let o = child.wait_with_output().expect("python ran");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let python = String::from_utf8_lossy(&o.stdout).trim().to_string();
    assert!(rust.contains('b') && rust.contains("ssss"), "the sequence exercises both: {}", &rust[..200]);
    assert_eq!(python.len(), rust.len());
    let first_difference = rust.chars().zip(python.chars()).position(|(a, b)| a != b);
    assert_eq!(first_difference, None, "the decisions part at wait {first_difference:?}");
}

#[test]
fn on_a_paced_run_the_clock_says_when_the_next_tick_is_due_and_not_otherwise() {
    let dir = TempDir::new("py-paced");
    // The Python PID, writing down for each clock sample the tick and when the next one is due
    // (the header a hybrid wait sleeps ahead of).
    let script = |log: &Path| pid_probe(log, "", "        f.write(f\"{tick.tick} {clock.input.next_due_wall_ns}\\n\")");
    let dues = |name: &str, pace: &[&str]| -> (Vec<u64>, Value) {
        let log = dir.path(&format!("{name}.txt"));
        let scenario = python_scenario(&dir, name, &script(&log), "[reference]\nkind = \"helix\"\n");
        let out = dir.path(name);
        let mut args = vec!["run", scenario.as_str(), "--no-record", "--out", out.to_str().expect("utf-8")];
        args.extend(pace);
        let (o, pid) = quadbench(&args);
        assert!(o.status.success(), "{}", text(&o));
        assert!(shm_leftovers(pid).is_empty());
        let text = std::fs::read_to_string(&log).expect("log");
        let dues = text.lines().map(|l| l.split(' ').nth(1).and_then(|v| v.parse().ok()).expect("due")).collect();
        (dues, summary(&out))
    };
    let (free, unpaced) = dues("free", &[]);
    assert_eq!(free.len(), 2000);
    assert!(free.iter().all(|&d| d == 0), "an unpaced clock carries no due time");
    let (paced, s) = dues("paced", &["--realtime", "1"]);
    assert_eq!(s["trace_digest"], unpaced["trace_digest"], "pacing and waking ahead change no bit");
    // Each sample but the last says when the next is due: one period apart on the wall clock
    // (the schedule is absolute; no pause happens in a run without crashes).
    let steps: Vec<i64> = paced.windows(2).map(|w| w[1] as i64 - w[0] as i64).collect();
    assert!(paced.iter().all(|&d| d > 0), "a paced clock carries its due times");
    let off: Vec<&i64> = steps.iter().filter(|&&d| (d - 1_000_000).abs() > 1).collect();
    assert!(off.is_empty(), "{} of {} steps not one period: {:?}", off.len(), steps.len(), &off[..off.len().min(5)]);
}

#[test]
fn the_readme_s_rotor_speed_controller_flies_the_hummingbird_as_written() {
    // What a newcomer copies from the README: the script and the scenario, as they stand there.
    let dir = TempDir::new("py-readme-rotors");
    let script = doc_block("README.md", "### Write a controller in Python", "python", 0);
    let scenario = doc_block("README.md", "### Write a controller in Python", "toml", 0);
    std::fs::write(dir.path("rotors.py"), &script).expect("script");
    std::fs::write(dir.path("rotors.toml"), &scenario).expect("scenario");
    let (o, _) = quadbench(&[
        "run",
        dir.path("rotors.toml").to_str().expect("utf-8"),
        "--out",
        dir.path("run").to_str().expect("utf-8"),
    ]);
    let text = format!("{}\n{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(o.status.success(), "{text}");
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path("run/summary.json")).expect("summary")).expect("json");
    // From half a metre out, it holds the point (the README says within 3 mm RMS).
    let lateral = s["lateral_rms_error_m"].as_f64().expect("metric");
    assert!(lateral < 0.003, "lateral RMS {lateral} m\n{text}");
    assert_eq!(s["capabilities"]["controller"], serde_json::json!(["rotor_speeds"]));
    assert_eq!(s["wrench_ticks"], 0);
    assert!(!text.contains("max command rate"), "no wrench, no wrench rates: {text}");
}
