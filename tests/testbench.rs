//! End-to-end tests: the real `quadbench` binary, real component processes, real shared memory.
// Helpers outside #[test] functions panic on purpose too: a failed set-up is a failed test.
#![allow(clippy::expect_used)]

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

mod common;
use common::{TempDir, shm_leftovers};

const EXE: &str = env!("CARGO_BIN_EXE_quadbench");

/// Kills the child on drop, so a failing test leaves no process behind.
struct Guard(Child);

impl Drop for Guard {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn quadbench(args: &[&str]) -> Output {
    Command::new(EXE).args(args).stdin(Stdio::null()).output().expect("quadbench runs")
}

fn summary(dir: &Path) -> Value {
    let text = std::fs::read_to_string(dir.join("summary.json")).expect("summary.json written");
    serde_json::from_str(&text).expect("summary.json is JSON")
}

fn run_ok(args: &[&str], out: &Path) -> Value {
    let mut all = args.to_vec();
    let out_s = out.to_str().expect("utf-8 path");
    all.extend(["--out", out_s]);
    let o = quadbench(&all);
    assert!(
        o.status.success(),
        "quadbench {all:?} failed:\n{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    summary(out)
}

fn process_alive(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat")).map(|s| !s.contains(") Z ")).unwrap_or(false)
}

/// Starts a long run with `-v` and returns it with the pids of its components, once it ticks.
fn start_long_run(out: &Path, extra: &[&str]) -> (Guard, Vec<(String, u32)>) {
    let mut args = vec!["run", "paper-calm", "-v", "--set", "duration_s=3600", "--out", out.to_str().expect("utf-8")];
    args.extend(extra);
    let mut child = Command::new(EXE)
        .args(&args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn");
    let stderr = child.stderr.take().expect("stderr");
    let mut pids = Vec::new();
    let mut lines = BufReader::new(stderr).lines();
    for line in lines.by_ref().map_while(Result::ok) {
        // "started controller (pid 1234): ..."
        if let Some(rest) = line.strip_prefix("started ") {
            let role = rest.split(' ').next().unwrap_or_default().to_string();
            let pid =
                rest.split("(pid ").nth(1).and_then(|r| r.split(')').next()).and_then(|p| p.parse().ok()).expect("pid");
            pids.push((role, pid));
            if pids.len() == 3 {
                break;
            }
        }
    }
    assert_eq!(pids.len(), 3, "all three components started");
    // Keep reading stderr so the orchestrator never writes into a closed pipe.
    std::thread::spawn(move || lines.map_while(Result::ok).for_each(drop));
    // Until it ticks: its recording grows.
    common::wait_until_recording_grows(&out.join("paper-calm.qbticks"), 2, Duration::from_secs(60));
    (Guard(child), pids)
}

fn wait_exit(guard: &mut Guard, timeout: Duration) -> std::process::ExitStatus {
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(status) = guard.0.try_wait().expect("try_wait") {
            return status;
        }
        assert!(Instant::now() < deadline, "orchestrator did not exit in time");
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn signal(pid: u32, sig: &str) {
    let ok = Command::new("kill").args([sig, &pid.to_string()]).status().expect("kill runs").success();
    assert!(ok, "kill {sig} {pid}");
}

#[test]
fn multiprocess_matches_inprocess_bit_for_bit_for_the_paper_cases() {
    let tmp = TempDir::new("digest");
    for name in ["paper-calm", "paper-wind", "paper-wind-smc"] {
        let a = run_ok(&["run", name], &tmp.path(&format!("{name}-a")));
        let b = run_ok(&["run", name], &tmp.path(&format!("{name}-b")));
        let reference = run_ok(&["run", name, "--inprocess"], &tmp.path(&format!("{name}-in")));
        assert_eq!(a["status"], "completed");
        assert_eq!(a["ticks"], 40_000);
        assert_eq!(a["mode"], "multiprocess");
        assert_eq!(a["trace_digest"], reference["trace_digest"], "{name}: multi-process vs in-process");
        assert_eq!(a["trace_digest"], b["trace_digest"], "{name}: twice in a row");
        assert_eq!(a["rms_error_m"], reference["rms_error_m"]);
        assert_eq!(a["components"].as_array().map(Vec::len), Some(3));
    }
}

#[test]
fn every_run_folder_says_what_flew_and_flying_it_again_gives_the_same_digest() {
    let tmp = TempDir::new("folder");
    let sets = ["--set", "duration_s=2.0", "--set", "controller.x.rho=3.5", "--no-record"];
    for (mode, extra) in [("inprocess", &["--inprocess"][..]), ("multiprocess", &[][..])] {
        let out = tmp.path(mode);
        let args: Vec<&str> = ["run", "paper-wind-smc"].iter().chain(&sets).chain(extra).copied().collect();
        let first = run_ok(&args, &out);
        assert_eq!(first["mode"], mode);
        let resolved = std::fs::read_to_string(out.join("scenario.toml")).expect("scenario.toml");
        assert!(resolved.contains("rho = 3.5") && resolved.contains("duration_s = 2.0"), "{resolved}");
        for role in ["plant", "estimator", "controller"] {
            let params = std::fs::read_to_string(out.join(format!("params/{role}.toml"))).expect("params");
            assert!(!params.is_empty(), "params/{role}.toml");
        }
        // The recorded scenario, flown as it is, is the same run.
        let file = out.join("scenario.toml").display().to_string();
        let again = run_ok(&["run", &file, "--inprocess", "--no-record"], &tmp.path(&format!("{mode}-again")));
        assert_eq!(again["trace_digest"], first["trace_digest"], "{mode}: the recorded scenario.toml");
    }
}

#[test]
fn swapped_in_pid_controller_flies_the_helix() {
    let build = Command::new(env!("CARGO"))
        .args(["build", "-p", "pid-controller"])
        .args(if cfg!(debug_assertions) { &[][..] } else { &["--release"][..] })
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .status()
        .expect("cargo runs");
    assert!(build.success());
    let profile = if cfg!(debug_assertions) { "debug" } else { "release" };
    // The scenario's relative command points at target/release; write one for this profile.
    let tmp = TempDir::new("pid");
    let bin = Path::new(env!("CARGO_MANIFEST_DIR")).join("target").join(profile).join("pid-controller");
    let src = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/pid-controller/pid.toml"))
        .expect("pid.toml");
    let scenario = src.replace("../../target/release/pid-controller", bin.to_str().expect("utf-8"));
    let file = tmp.path("pid.toml");
    std::fs::write(&file, scenario).expect("write");
    let s = run_ok(&["run", file.to_str().expect("utf-8")], &tmp.path("out"));
    assert_eq!(s["status"], "completed");
    let controller = &s["components"][2];
    assert_eq!(controller["role"], "controller");
    assert!(controller["command"][0].as_str().is_some_and(|c| c.ends_with("pid-controller")), "{controller}");
    assert_eq!(controller["exit"], "exit 0");
    let lateral = s["lateral_rms_error_m"].as_f64().expect("number");
    assert!(lateral < 0.02, "PID lateral RMS {lateral}");
}

#[test]
fn killing_a_component_aborts_naming_the_role_signal_and_tick() {
    let tmp = TempDir::new("kill");
    let out = tmp.path("out");
    let (mut guard, pids) = start_long_run(&out, &[]);
    let orchestrator = guard.0.id();
    let (_, controller) = pids.iter().find(|(r, _)| r == "controller").cloned().expect("controller");
    signal(controller, "-KILL");
    let status = wait_exit(&mut guard, Duration::from_secs(20));
    assert_eq!(status.code(), Some(1));
    let mut stdout = String::new();
    std::io::Read::read_to_string(guard.0.stdout.as_mut().expect("stdout"), &mut stdout).expect("read");
    assert!(stdout.contains(&format!("controller (pid {controller}) was killed by signal 9 (SIGKILL)")), "{stdout}");
    assert!(stdout.contains("last tick it completed: "), "{stdout}");
    let s = summary(&out);
    assert_eq!(s["status"], "aborted");
    assert!(s["ticks"].as_u64().expect("ticks") > 0);
    assert!(s["reason"].as_str().expect("reason").contains("controller"));
    // The recordings of the aborted run are finalized and carry the abort as an event.
    let mcap = s["recordings"]["mcap"].as_str().expect("mcap written");
    let o = quadbench(&["inspect", mcap]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success() && text.contains("(finalized)"), "{text}");
    assert!(text.contains("was killed by signal 9"), "{text}");
    for (role, pid) in &pids {
        assert!(!process_alive(*pid), "{role} (pid {pid}) still running");
    }
    assert_eq!(shm_leftovers(orchestrator), Vec::<String>::new());
}

#[test]
fn a_stalled_component_is_caught_by_the_watchdog() {
    let tmp = TempDir::new("stall");
    let out = tmp.path("out");
    let (mut guard, pids) = start_long_run(&out, &["--set", "run.watchdog_s=1"]);
    let (_, estimator) = pids.iter().find(|(r, _)| r == "estimator").cloned().expect("estimator");
    signal(estimator, "-STOP");
    let status = wait_exit(&mut guard, Duration::from_secs(20));
    assert_eq!(status.code(), Some(1));
    let s = summary(&out);
    assert_eq!(s["status"], "aborted");
    let reason = s["reason"].as_str().expect("reason");
    assert!(reason.starts_with("watchdog: estimator produced nothing for tick"), "{reason}");
    for (role, pid) in &pids {
        assert!(!process_alive(*pid), "{role} (pid {pid}) still running");
    }
}

#[test]
fn sigint_stops_everything_and_still_writes_the_summary() {
    let tmp = TempDir::new("sigint");
    let out = tmp.path("out");
    let (mut guard, pids) = start_long_run(&out, &[]);
    let orchestrator = guard.0.id();
    signal(orchestrator, "-INT");
    let status = wait_exit(&mut guard, Duration::from_secs(20));
    assert_eq!(status.code(), Some(130));
    let s = summary(&out);
    assert_eq!(s["status"], "interrupted");
    assert!(s["ticks"].as_u64().expect("ticks") > 100);
    for (role, pid) in &pids {
        assert!(!process_alive(*pid), "{role} (pid {pid}) still running");
    }
    assert_eq!(shm_leftovers(orchestrator), Vec::<String>::new());
}

#[test]
fn two_testbenches_in_parallel_do_not_see_each_other() {
    let tmp = TempDir::new("parallel");
    let spawn = |name: &str, out: &Path| {
        Command::new(EXE)
            .args(["run", name, "--set", "duration_s=10", "--out", out.to_str().expect("utf-8")])
            .stdout(Stdio::null())
            .spawn()
            .expect("spawn")
    };
    let (out_a, out_b) = (tmp.path("a"), tmp.path("b"));
    let mut a = Guard(spawn("paper-calm", &out_a));
    let mut b = Guard(spawn("paper-wind-smc", &out_b));
    let (pid_a, pid_b) = (a.0.id(), b.0.id());
    assert!(wait_exit(&mut a, Duration::from_secs(60)).success());
    assert!(wait_exit(&mut b, Duration::from_secs(60)).success());
    let in_a = run_ok(&["run", "paper-calm", "--set", "duration_s=10", "--inprocess"], &tmp.path("a-in"));
    let in_b = run_ok(&["run", "paper-wind-smc", "--set", "duration_s=10", "--inprocess"], &tmp.path("b-in"));
    assert_eq!(summary(&out_a)["trace_digest"], in_a["trace_digest"]);
    assert_eq!(summary(&out_b)["trace_digest"], in_b["trace_digest"]);
    assert_ne!(in_a["trace_digest"], in_b["trace_digest"]);
    assert_eq!(shm_leftovers(pid_a), Vec::<String>::new());
    assert_eq!(shm_leftovers(pid_b), Vec::<String>::new());
}

#[test]
fn malformed_scenarios_name_file_line_and_field() {
    let tmp = TempDir::new("bad");
    let file = tmp.path("bad.toml");
    std::fs::write(&file, "name = \"bad\"\n[controller.x]\nalpha9 = 1.0\n").expect("write");
    let o = quadbench(&["check", file.to_str().expect("utf-8")]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("bad.toml:3: controller.x.alpha9: unknown field"), "{err}");

    let o = quadbench(&["check", "paper-calm", "--set", "controller.x.rhoo=1"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        err.contains("controller.x.rhoo") && err.contains("valid keys") && err.contains("controller.x.rho\n"),
        "{err}"
    );

    std::fs::write(&file, "name = \"bad\"\n[components.controller]\ncommand = [\"./no-such-controller\"]\n")
        .expect("write");
    let out = tmp.path("never");
    let o = quadbench(&["run", file.to_str().expect("utf-8"), "--out", out.to_str().expect("utf-8")]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("components.controller.command") && err.contains("no-such-controller"), "{err}");
    assert!(!out.join("logs").exists(), "nothing may start");
}

#[test]
fn cli_lists_and_checks_the_builtins() {
    let o = quadbench(&["scenarios"]);
    let text = String::from_utf8_lossy(&o.stdout);
    for name in ["paper-calm", "paper-wind", "paper-wind-smc"] {
        assert!(text.contains(name), "{text}");
        assert!(quadbench(&["check", name]).status.success());
    }
}

#[test]
fn every_wait_strategy_gives_the_same_trace() {
    let tmp = TempDir::new("wait");
    let reference =
        run_ok(&["run", "paper-wind-smc", "--set", "duration_s=4", "--inprocess", "--no-record"], &tmp.path("in"));
    for wait in ["block", "spin", "hybrid", "hybrid:10"] {
        let s =
            run_ok(&["run", "paper-wind-smc", "--set", "duration_s=4", "--wait", wait, "--no-record"], &tmp.path(wait));
        assert_eq!(s["wait"], if wait == "hybrid" { "hybrid:50" } else { wait });
        assert_eq!(s["trace_digest"], reference["trace_digest"], "wait {wait}");
        for c in s["components"].as_array().expect("components") {
            assert!(c["peak_rss_kib"].as_u64().is_some_and(|k| k > 0), "{c}");
        }
    }
}

#[test]
fn a_paced_run_reports_deadlines_and_latency_percentiles() {
    let tmp = TempDir::new("realtime");
    // 2 s of simulated time at 4x real time: half a second of wall time.
    let s = run_ok(&["run", "paper-calm", "--set", "duration_s=2", "--realtime", "4", "--no-record"], &tmp.path("rt"));
    assert_eq!(s["status"], "completed");
    let wall = s["wall_time_s"].as_f64().expect("wall");
    // Paced: it cannot finish before its schedule (the last tick is due at 1999 ms / 4).
    assert!(wall >= 1.999 / 4.0, "finished ahead of the wall clock: {wall} s");
    let rt = &s["realtime"];
    assert_eq!(rt["factor"], 4.0);
    let (p50, p99, p999, max) =
        (rt["p50_us"].as_f64(), rt["p99_us"].as_f64(), rt["p999_us"].as_f64(), rt["max_us"].as_f64());
    let (p50, p99, p999, max) = (p50.expect("p50"), p99.expect("p99"), p999.expect("p999"), max.expect("max"));
    assert!(0.0 < p50 && p50 <= p99 && p99 <= p999 && p999 <= max, "{rt}");
    assert!(rt["deadline_misses"].as_u64().is_some_and(|m| m <= 2000), "{rt}");
    // Pacing does not change the physics.
    let free = run_ok(&["run", "paper-calm", "--set", "duration_s=2", "--no-record"], &tmp.path("free"));
    assert_eq!(s["trace_digest"], free["trace_digest"]);
}

#[test]
fn sched_fifo_runs_every_process_real_time_or_says_why_not() {
    let tmp = TempDir::new("fifo");
    let out = tmp.path("fifo");
    let o = quadbench(&[
        "run",
        "paper-calm",
        "--set",
        "duration_s=1",
        "--realtime",
        "4",
        "--sched-fifo",
        "10",
        "--no-record",
        "-v",
        "--out",
        out.to_str().expect("utf-8"),
    ]);
    let root = std::fs::read_to_string("/proc/self/status")
        .map(|s| s.lines().any(|l| l.starts_with("Uid:") && l.split_whitespace().nth(2) == Some("0")))
        .unwrap_or(false);
    if root {
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let s = summary(&out);
        assert_eq!(s["sched"], "fifo:10");
        assert_eq!(s["status"], "completed");
    } else {
        assert_eq!(o.status.code(), Some(2));
        assert!(String::from_utf8_lossy(&o.stderr).contains("CAP_SYS_NICE"));
    }
    let o = quadbench(&[
        "run",
        "paper-calm",
        "--sched-fifo",
        "0",
        "--no-record",
        "--out",
        tmp.path("bad").to_str().expect("utf-8"),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("1..=99"));
}
