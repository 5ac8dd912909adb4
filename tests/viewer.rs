//! The headline run in both Rerun viewers, headless: the pinned one (the SDK's version, every
//! view of its layout alone against an empty control) and PyPI's newest (the file's own layout
//! and each view it shows, against the same file emptied of data); `tests/render_views.py`.
//!
//! A binary of their own, so that no other test loads the two cores while the software renderer
//! draws: beside the recording tests, the pinned viewer's events view was once caught still
//! loading in all five of its pictures (alone it renders at once). They take turns too.
#![allow(clippy::expect_used)]

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use serde_json::Value;

const EXE: &str = env!("CARGO_BIN_EXE_quadbench");

static ONE_VIEWER: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("quadbench-viewer-{name}-{}", std::process::id()));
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

fn assert_ok(o: &std::process::Output, what: &str) {
    assert!(
        o.status.success(),
        "{what} failed ({}):\n{}\n{}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

fn recordings_of(s: &Value) -> (String, String) {
    let mcap = s["recordings"]["mcap"].as_str().expect("mcap recorded").to_string();
    let rrd = s["recordings"]["rrd"].as_str().expect("rrd recorded").to_string();
    (mcap, rrd)
}

#[test]
fn the_viewer_opens_the_rrd_on_the_story_and_every_view_shows_data_rendered_headless() {
    let _turn = ONE_VIEWER.lock().unwrap_or_else(|e| e.into_inner());
    // Mesa's software Vulkan, installed here if missing (root): without it there is no picture.
    let install = common::root().join("tests/viewer/install.sh");
    let o = Command::new("sh").arg(&install).output().expect("sh");
    assert!(
        o.status.success(),
        "LAVAPIPE COULD NOT BE INSTALLED: the viewer cannot render headless: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let dir = temp_dir("viewer");
    let out = dir.join("run");
    assert_ok(&run(&["run", "paper-wind-smc", "--out", out.to_str().expect("utf-8")]), "the headline run");
    let (_, rrd) = recordings_of(&summary(&out));
    let pictures = dir.join("pictures");
    let script = common::root().join("tests/render_views.py");
    let o = Command::new(common::python())
        .arg(&script)
        .arg(&rrd)
        .arg(&pictures)
        .env("PATH", common::path_with_python())
        .output()
        .expect("python runs");
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(o.status.success(), "a picture shows no data:\n{text}\n{}", String::from_utf8_lossy(&o.stderr));
    for view in ["layout", "vehicle", "tracking-error", "attitude", "commands", "estimator", "wind", "timing", "events"]
    {
        assert!(text.lines().any(|l| l.starts_with(&format!("{view}: ")) && l.ends_with(" ok")), "{view}:\n{text}");
        let png = pictures.join(format!("{view}.png"));
        let bytes = std::fs::read(&png).expect("picture");
        assert!(bytes.starts_with(b"\x89PNG") && bytes.len() > 50_000, "{}", png.display());
    }
    // A blank view is told apart: the controls rendered over nothing have less colour.
    assert!(text.lines().filter(|l| l.starts_with("control ")).count() == 3, "{text}");
    keep_picture(&pictures.join("layout.png"), "headline-rerun-0.36.3.png");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Keeps a picture a test took in `target/pictures/` (the README's come from there).
fn keep_picture(png: &Path, name: &str) {
    let kept = common::root().join("target/pictures");
    std::fs::create_dir_all(&kept).expect("target/pictures");
    std::fs::copy(png, kept.join(name)).expect("keep the picture");
}

#[test]
fn the_newest_viewer_on_pypi_opens_the_rrd_on_the_story_too_once_its_chunks_are_in() {
    let _turn = ONE_VIEWER.lock().unwrap_or_else(|e| e.into_inner());
    let install = common::root().join("tests/viewer/install.sh");
    let o = Command::new("sh").arg(&install).output().expect("sh");
    assert!(o.status.success(), "LAVAPIPE COULD NOT BE INSTALLED: {}", String::from_utf8_lossy(&o.stderr));
    let dir = temp_dir("viewer-newest");
    let out = dir.join("run");
    assert_ok(&run(&["run", "paper-wind-smc", "--out", out.to_str().expect("utf-8")]), "the headline run");
    let (_, rrd) = recordings_of(&summary(&out));
    let env = common::python_env_newest_rerun();
    let mut path = vec![env.join("bin")];
    path.extend(std::env::split_paths(&std::env::var_os("PATH").unwrap_or_default()));
    let pictures = dir.join("pictures");
    let o = Command::new(env.join("bin/python"))
        .arg(common::root().join("tests/render_views.py"))
        .arg(&rrd)
        .arg(&pictures)
        .env("PATH", std::env::join_paths(path).expect("PATH"))
        .output()
        .expect("python runs");
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(o.status.success(), "a picture shows no data:\n{text}\n{}", String::from_utf8_lossy(&o.stderr));
    let version = common::NEWEST_RERUN[0].trim_start_matches("rerun-sdk==");
    assert!(text.contains(&format!("viewer: rerun {version}")), "{text}");
    // What it shows of the file's own layout: the 3D scene, the front tab and the events.
    for view in ["layout", "vehicle", "tracking-error", "events"] {
        assert!(text.lines().any(|l| l.starts_with(&format!("{view}: ")) && l.ends_with(" ok")), "{view}:\n{text}");
    }
    keep_picture(&pictures.join("layout.png"), &format!("headline-rerun-{version}.png"));
    let _ = std::fs::remove_dir_all(&dir);
}
