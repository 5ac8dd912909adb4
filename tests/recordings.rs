//! Recordings read back with independent tools: the Python `mcap` reader with protobuf decoding,
//! and rerun-sdk 0.36.3 (`rerun rrd verify` and a dataframe query), from the tests' own Python
//! environment (`common::python_env`).
// Helpers outside #[test] functions panic on purpose too: a failed set-up is a failed test.
#![allow(clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use serde_json::Value;

mod common;

const EXE: &str = env!("CARGO_BIN_EXE_quadbench");

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("quadbench-rec-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

fn summary(dir: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).expect("summary.json")).expect("json")
}

fn run(args: &[&str]) -> std::process::Output {
    Command::new(EXE).args(args).stdin(Stdio::null()).output().expect("quadbench runs")
}

fn python(args: &[&str]) -> std::process::Output {
    Command::new(common::python()).args(args).output().expect("python runs")
}

fn assert_ok(o: &std::process::Output, what: &str) {
    assert!(
        o.status.success(),
        "{what} failed ({}):\n{}\n{}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

fn verify_script() -> String {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/verify_recordings.py").display().to_string()
}

fn rrd_verify(rrd: &str) {
    let o = python(&["-m", "rerun", "rrd", "verify", rrd]);
    assert_ok(&o, &format!("rerun rrd verify {rrd}"));
}

fn recordings_of(s: &Value) -> (String, String) {
    let mcap = s["recordings"]["mcap"].as_str().expect("mcap recorded").to_string();
    let rrd = s["recordings"]["rrd"].as_str().expect("rrd recorded").to_string();
    (mcap, rrd)
}

#[test]
fn a_run_writes_an_mcap_and_an_rrd_that_independent_readers_accept() {
    let dir = temp_dir("full");
    let out = dir.join("run");
    let o = run(&["run", "paper-wind-smc", "--set", "duration_s=12", "--out", out.to_str().expect("utf-8")]);
    assert_ok(&o, "quadbench run");
    let s = summary(&out);
    let (mcap, rrd) = recordings_of(&s);
    let summary_path = out.join("summary.json").display().to_string();
    assert_ok(&python(&[&verify_script(), &mcap, &rrd, &summary_path]), "verify_recordings.py");
    rrd_verify(&rrd);

    // `inspect` recomputes the digest from the MCAP alone: every field was recorded losslessly.
    let o = run(&["inspect", &mcap]);
    assert_ok(&o, "quadbench inspect");
    let text = String::from_utf8_lossy(&o.stdout);
    let digest = s["trace_digest"].as_str().expect("digest");
    assert!(text.contains(digest), "inspect does not reproduce digest {digest}:\n{text}");
    assert!(text.contains("digest recomputed from the MCAP matches the run's"), "{text}");
    assert!(text.contains("scenario.toml") && text.contains("git_revision"), "{text}");

    // `export-rrd` rebuilds a viewable .rrd from the MCAP with the same content.
    let exported = out.join("exported.rrd").display().to_string();
    assert_ok(&run(&["export-rrd", &mcap, "-o", &exported]), "quadbench export-rrd");
    rrd_verify(&exported);
    assert_ok(&python(&[&verify_script(), &mcap, &exported, &summary_path]), "verify exported rrd");

    // Rerun's own MCAP importer reads the MCAP (LZ4 chunks, protobuf schemas) too.
    let converted = out.join("converted.rrd").display().to_string();
    assert_ok(&python(&["-m", "rerun", "mcap", "convert", &mcap, "-o", &converted]), "rerun mcap convert");
    rrd_verify(&converted);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_interrupted_run_still_leaves_finalized_recordings() {
    let dir = temp_dir("sigint");
    let out = dir.join("run");
    let mut child = Command::new(EXE)
        .args(["run", "paper-calm", "--set", "duration_s=3600", "--out", out.to_str().expect("utf-8")])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn");
    // Interrupt once the run has recorded a few chunks of ticks.
    common::wait_until_recording_grows(&out.join("paper-calm.qbticks"), 3, Duration::from_secs(60));
    assert!(Command::new("kill").args(["-INT", &child.id().to_string()]).status().expect("kill").success());
    let status = child.wait().expect("wait");
    assert_eq!(status.code(), Some(130));
    let s = summary(&out);
    assert_eq!(s["status"], "interrupted");
    let (mcap, rrd) = recordings_of(&s);
    let summary_path = out.join("summary.json").display().to_string();
    assert_ok(&python(&[&verify_script(), &mcap, &rrd, &summary_path, "--partial"]), "verify interrupted run");
    rrd_verify(&rrd);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_sigkilled_orchestrator_leaves_a_tick_log_that_recover_turns_into_the_recordings_up_to_its_last_tick() {
    let dir = temp_dir("sigkill");
    let out = dir.join("run");
    let mut child = Command::new(EXE)
        .args(["run", "paper-wind-smc", "--set", "duration_s=3600", "--out", out.to_str().expect("utf-8")])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn");
    let log = out.join("paper-wind-smc.qbticks");
    // Thirty buffers are about 1400 ticks.
    common::wait_until_recording_grows(&log, 30, Duration::from_secs(60));
    child.kill().expect("SIGKILL");
    child.wait().expect("wait");
    // What the kill left: the log, and recordings no reader would finish.
    let o = run(&["recover", out.to_str().expect("utf-8")]);
    assert_ok(&o, "recover");
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    let ticks: u64 = text
        .split(" complete ticks")
        .next()
        .and_then(|head| head.rsplit(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no tick count: {text}"));
    assert!(ticks > 1000, "{text}");
    let digest = text
        .lines()
        .find_map(|l| l.trim().strip_prefix("trace digest"))
        .and_then(|l| l.split_whitespace().next())
        .unwrap_or_else(|| panic!("no digest: {text}"))
        .to_string();
    // The same scenario in-process, cut at the same tick: the same samples, bit for bit.
    let cut = dir.join("cut");
    let o = run(&[
        "run",
        "paper-wind-smc",
        "--inprocess",
        "--no-record",
        "--set",
        &format!("duration_s={}", ticks as f64 / 1000.0),
        "--out",
        cut.to_str().expect("utf-8"),
    ]);
    assert_ok(&o, "the cut in-process run");
    assert_eq!(summary(&cut)["ticks"], ticks);
    assert_eq!(summary(&cut)["trace_digest"], digest.as_str(), "{text}");
    // And the files are whole: the MCAP finalized (its digest recomputed by `inspect`), the
    // .rrd accepted by Rerun's own verifier.
    let mcap = out.join("paper-wind-smc.mcap");
    let o = run(&["inspect", mcap.to_str().expect("utf-8")]);
    assert_ok(&o, "inspect");
    let inspected = String::from_utf8_lossy(&o.stdout);
    assert!(inspected.contains("(finalized)") && inspected.contains(&digest), "{inspected}");
    rrd_verify(out.join("paper-wind-smc.rrd").to_str().expect("utf-8"));
    let _ = std::fs::remove_dir_all(&dir);
}

/// The tests that render with the viewer take turns (the headline's two viewer tests have a
/// binary of their own, `tests/viewer.rs`, so that nothing else loads the cores beside them): two software renderers at once on two cores
/// (beside the other tests) load a file slowly enough that the picture is taken before the
/// events are in (seen: the events view blank three times).
static ONE_VIEWER: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// A TCP port nothing listens on right now.
fn free_port() -> u16 {
    let l = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    l.local_addr().expect("addr").port()
}

#[test]
fn live_viewing_with_no_viewer_warns_and_changes_nothing_and_a_viewer_gets_the_run_decimated() {
    let dir = temp_dir("live");
    let port = free_port();
    let url = format!("rerun+http://127.0.0.1:{port}/proxy");
    let fly = |name: &str, live: Option<&str>| {
        let out = dir.join(name);
        let mut args = vec!["run", "paper-wind-smc", "--inprocess", "--set", "duration_s=10", "--out"];
        args.push(out.to_str().expect("utf-8"));
        if let Some(url) = live {
            args.extend(["--live", url]);
        }
        let o = run(&args);
        assert_ok(&o, name);
        (summary(&out), String::from_utf8_lossy(&o.stderr).into_owned())
    };
    let (plain, _) = fly("plain", None);
    // Nobody at the address: a warning, the same flight, the files whole.
    let (alone, stderr) = fly("no-viewer", Some(&url));
    assert!(stderr.contains("warning: live view") && stderr.contains(&url), "{stderr}");
    assert_eq!(alone["trace_digest"], plain["trace_digest"]);
    assert_eq!(alone["status"], "completed");
    rrd_verify(alone["recordings"]["rrd"].as_str().expect("rrd"));
    // A receiver (Rerun's own, saving what it gets): it gets the run at about 100 Hz.
    let received = dir.join("received.rrd");
    let mut receiver = Command::new(common::python_env().join("bin/rerun"))
        .args(["--test-receive", "--bind", "127.0.0.1", "--port", &port.to_string(), "--save"])
        .arg(&received)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("rerun receiver");
    let deadline = std::time::Instant::now() + Duration::from_secs(30);
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(std::time::Instant::now() < deadline, "the receiver did not listen");
        std::thread::sleep(Duration::from_millis(50));
    }
    let (watched, stderr) = fly("viewer", Some(&url));
    assert!(!stderr.contains("warning: live view"), "{stderr}");
    assert_eq!(watched["trace_digest"], plain["trace_digest"], "not in the digest");
    std::thread::sleep(Duration::from_millis(500));
    // `bin/rerun` is pip's wrapper, which runs the viewer binary as its child: that child
    // first, or it outlives the test (seen: one left listening per run of the suite).
    let _ = Command::new("pkill").args(["-P", &receiver.id().to_string()]).status();
    let _ = receiver.kill();
    let _ = receiver.wait();
    let o = python(&["-m", "rerun", "rrd", "stats", received.to_str().expect("utf-8")]);
    let stats = String::from_utf8_lossy(&o.stdout).into_owned();
    let count = |key: &str| -> u64 {
        let line = stats.lines().find(|l| l.trim_start().starts_with(key)).unwrap_or_else(|| panic!("{key}:\n{stats}"));
        // Thousands are grouped with a (narrow) space.
        let digits: String = line.split('=').nth(1).unwrap_or("").chars().filter(char::is_ascii_digit).collect();
        digits.parse().unwrap_or_else(|_| panic!("a count in {line:?}"))
    };
    // 10 s at 100 Hz is at most about 1000 rows per series, 18 series (the full rate would be
    // 10 000 each). On a busy machine the idle-priority stream falls behind and drops the oldest
    // rows, so fewer arrive: what must hold is that data did (25 rows are static) and that it
    // was decimated.
    let rows = count("num_rows =");
    assert!((200..30_000).contains(&rows), "{rows} rows received:\n{stats}");
    assert!(stats.contains("/errors/lateral:"), "no tracking error received:\n{stats}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn foxglove_live_serves_the_mcap_channels_to_a_websocket_client_and_changes_nothing() {
    let dir = temp_dir("foxglove");
    let port = free_port();
    // The client first (it retries until the server listens), then a paced run to watch.
    let client = Command::new(common::python())
        .arg(common::root().join("tests/foxglove_client.py"))
        .args([&port.to_string(), "60"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("python client");
    let out = dir.join("run");
    let addr = format!("127.0.0.1:{port}");
    // Paced (4 × real time: 2 s), so that the idle-priority stream has the cores' idle time.
    let o = run(&[
        "run",
        "paper-wind-smc",
        "--realtime",
        "4",
        "--set",
        "duration_s=8",
        "--foxglove",
        &addr,
        "--out",
        out.to_str().expect("utf-8"),
    ]);
    assert_ok(&o, "the run served to Foxglove");
    let got = client.wait_with_output().expect("client");
    let text = String::from_utf8_lossy(&got.stdout).into_owned();
    assert!(got.status.success(), "{text}\n{}", String::from_utf8_lossy(&got.stderr));
    let v: Value = serde_json::from_str(text.trim()).unwrap_or_else(|e| panic!("{e}: {text}"));
    assert_eq!(v["server"], "quadbench", "{v}");
    for topic in ["/state", "/tf", "/tracking_error", "/command"] {
        let n = v["topics"][topic].as_u64().unwrap_or(0);
        // 8 s at 100 Hz is 800: a client that subscribes late gets fewer, and the stream runs at
        // idle priority, so beside busy cores it drops the oldest and sends a handful (9 seen
        // with a busy loop on each core); but data flows, and never more than the run made.
        assert!((1..=1000).contains(&n), "{topic}: {n} messages\n{v}");
        assert_eq!(v["encodings"][topic], "protobuf", "{v}");
    }
    // The run is the run: same digest as without the server.
    let plain = dir.join("plain");
    assert_ok(
        &run(&[
            "run",
            "paper-wind-smc",
            "--inprocess",
            "--set",
            "duration_s=8",
            "--no-record",
            "--out",
            plain.to_str().expect("utf-8"),
        ]),
        "the same run unwatched",
    );
    assert_eq!(summary(&out)["trace_digest"], summary(&plain)["trace_digest"]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_vehicle_with_rotors_and_a_battery_is_recorded_losslessly_and_its_rotors_are_drawn() {
    let _turn = ONE_VIEWER.lock().unwrap_or_else(|e| e.into_inner());
    let install = common::root().join("tests/viewer/install.sh");
    let o = Command::new("sh").arg(&install).output().expect("sh");
    assert!(o.status.success(), "LAVAPIPE COULD NOT BE INSTALLED: {}", String::from_utf8_lossy(&o.stderr));
    let dir = temp_dir("rotors");
    let out = dir.join("run");
    let o = run(&[
        "run",
        "paper-calm",
        "--set",
        "duration_s=6",
        "--set",
        "plant.vehicle=racer5",
        "--set",
        "controller.model.mass_kg=0.6",
        "--set",
        "controller.model.inertia_kg_m2=[1.02e-3,1.33e-3,2.23e-3]",
        "--out",
        out.to_str().expect("utf-8"),
    ]);
    assert_ok(&o, "a racer5 run");
    let s = summary(&out);
    let (mcap, rrd) = recordings_of(&s);
    rrd_verify(&rrd);
    // Rotor speeds and targets, the battery and the command level are in the MCAP: the digest
    // (which covers them on this vehicle) is recomputed from it alone.
    let o = run(&["inspect", &mcap]);
    assert_ok(&o, "quadbench inspect");
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("digest recomputed from the MCAP matches the run's"), "{text}");
    let o = python(&[
        "-c",
        &format!(
            "from mcap_protobuf.decoder import DecoderFactory\nfrom mcap.reader import make_reader\n\
             r = make_reader(open('{mcap}', 'rb'), decoder_factories=[DecoderFactory()])\n\
             s = [m for _, _, _, m in r.iter_decoded_messages(topics=['/state'])]\n\
             last = s[-1]\nprint(last.rotors, len(last.rotor_speed_rad_s), round(last.battery_v, 3), round(s[0].battery_v, 3), last.battery_used_mah)"
        ),
    ]);
    assert_ok(&o, "reading /state with mcap's own reader");
    let fields: Vec<f64> =
        String::from_utf8_lossy(&o.stdout).split_whitespace().map(|v| v.parse().expect("number")).collect();
    assert_eq!(&fields[..2], &[4.0, 4.0], "four rotors, four speeds: {fields:?}");
    assert!(fields[2] > 14.0 && fields[2] < fields[3] + 1e-9, "the 4S pack sags and discharges: {fields:?}");
    assert!(fields[4] > 1.0, "charge drawn, mA·h: {fields:?}");
    // The Vehicle tab's rotor speeds and the 3D view with its rotors show data.
    let pictures = dir.join("pictures");
    let o = Command::new(common::python())
        .arg(common::root().join("tests/render_views.py"))
        .args([std::path::Path::new(&rrd), &pictures])
        .arg("vehicle,rotors")
        .env("PATH", common::path_with_python())
        .output()
        .expect("python runs");
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(o.status.success(), "a picture shows no data:\n{text}\n{}", String::from_utf8_lossy(&o.stderr));
    assert!(text.lines().any(|l| l.starts_with("rotors: ") && l.ends_with(" ok")), "{text}");
    let _ = std::fs::remove_dir_all(&dir);
}
