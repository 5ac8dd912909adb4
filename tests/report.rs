//! `quadbench report` and `run --report`: the figures are drawn from the MCAP alone (the same
//! figures from a folder holding only the MCAP, and from an MCAP recovered from the tick log),
//! every curve's points are samples of the MCAP as the mcap project's own reader reads it
//! (`tests/check_report.py`), and the run's own figures (sensors, rotors, fault marks) appear
//! when the run has them.

#![allow(clippy::expect_used)] // a test states what it expects

mod common;

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

const EXE: &str = env!("CARGO_BIN_EXE_quadbench");

fn quadbench(args: &[&str]) -> String {
    common::quadbench_ok(args)
}

/// `check_report.py` on a run folder: its output, after asserting it passed.
fn check(dir: &Path) -> String {
    let o = Command::new(common::python())
        .arg(common::root().join("tests/check_report.py"))
        .arg(dir)
        .output()
        .expect("python runs");
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(o.status.success(), "a figure's data are not the MCAP's:\n{text}\n{}", String::from_utf8_lossy(&o.stderr));
    text
}

/// The figures of a run folder, by file name.
fn figures(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    std::fs::read_dir(dir.join("report"))
        .expect("report folder")
        .flatten()
        .map(|e| (e.file_name().to_string_lossy().into_owned(), std::fs::read(e.path()).expect("figure")))
        .collect()
}

fn has_curve(checked: &str, file: &str, name: &str) -> bool {
    checked.lines().any(|l| l == format!("  curve {file} {name}"))
}

#[test]
fn the_report_draws_the_papers_figures_from_the_mcap_alone_and_every_point_is_the_mcaps() {
    let t = common::TempDir::new("report");
    let run = t.path("run");
    let out = quadbench(&[
        "run",
        "paper-wind-smc",
        "--set",
        "duration_s=8",
        "--keep-log",
        "--report",
        "--out",
        run.to_str().expect("utf-8"),
    ]);
    assert!(out.contains("report.md"), "{out}");
    let md = std::fs::read_to_string(run.join("report.md")).expect("report.md");
    let drawn = figures(&run);
    let paper = ["fig1-position-attitude.svg", "fig2-errors.svg", "fig3-path.svg", "fig4-inputs.svg"];
    for file in paper.iter().chain(&["derivatives.svg", "wind.svg", "timing.svg"]) {
        assert!(drawn.contains_key(*file), "{file} missing: {:?}", drawn.keys());
        assert!(md.contains(&format!("](report/{file})")), "report.md does not show {file}:\n{md}");
    }
    // No sensors, no rotors: not drawn.
    assert!(!drawn.contains_key("sensors.svg") && !drawn.contains_key("rotors.svg"), "{:?}", drawn.keys());
    // The paper's figures come first, under the summary with the run's digest.
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).expect("summary")).expect("json");
    let digest = summary["trace_digest"].as_str().expect("digest").to_string();
    assert!(md.contains(&digest), "{md}");
    assert!(md.find("## The paper's figures") < md.find("## Beyond the paper"), "{md}");
    let checked = check(&run);
    for (file, name) in [
        ("fig1-position-attitude.svg", "x (m)"),
        ("fig1-position-attitude.svg", "x_d (m)"),
        ("fig1-position-attitude.svg", "ψ_d (deg)"),
        ("fig2-errors.svg", "e_z (m)"),
        ("fig2-errors.svg", "e_ψ (deg)"),
        ("fig3-path.svg", "flown"),
        ("fig3-path.svg", "reference"),
        ("fig4-inputs.svg", "raw (N)"),
        ("fig4-inputs.svg", "applied (N·m)"),
        ("derivatives.svg", "true, differenced (m/s³)"),
        ("wind.svg", "x (N)"),
        ("timing.svg", "tick (µs)"),
    ] {
        assert!(has_curve(&checked, file, name), "{file} has no curve {name}:\n{checked}");
    }
    // From the MCAP alone: a folder with nothing else gives the same figures, byte for byte.
    let alone = t.path("alone");
    std::fs::create_dir_all(&alone).expect("folder");
    let mcap = run.join("paper-wind-smc.mcap");
    std::fs::copy(&mcap, alone.join("paper-wind-smc.mcap")).expect("copy");
    quadbench(&["report", alone.to_str().expect("utf-8")]);
    assert_eq!(figures(&alone), drawn, "the figures depend on more than the MCAP");
    // A run rebuilt from its tick log (what a crash leaves) gets the same figures.
    std::fs::remove_file(&mcap).expect("remove the MCAP");
    std::fs::remove_dir_all(run.join("report")).expect("remove the figures");
    quadbench(&["recover", run.to_str().expect("utf-8")]);
    quadbench(&["report", run.to_str().expect("utf-8")]);
    assert_eq!(figures(&run), drawn, "the recovered MCAP draws other figures");
}

#[test]
fn a_run_with_sensors_rotors_and_crashes_gets_their_figures_and_the_crashes_marked() {
    let t = common::TempDir::new("report-own");
    // Motion capture and a MEMS IMU: the sensors' figure.
    let sensed = t.path("mocap");
    quadbench(&[
        "run",
        "mocap-wind",
        "--inprocess",
        "--set",
        "duration_s=4",
        "--report",
        "--out",
        sensed.to_str().expect("utf-8"),
    ]);
    assert!(figures(&sensed).contains_key("sensors.svg"));
    let checked = check(&sensed);
    assert!(has_curve(&checked, "sensors.svg", "reading (rad/s)"), "{checked}");
    // A vehicle with rotors: their figure.
    let rotors = t.path("rotors");
    quadbench(&[
        "run",
        "takeoff-land",
        "--inprocess",
        "--set",
        "duration_s=5",
        "--out",
        rotors.to_str().expect("utf-8"),
    ]);
    quadbench(&["report", rotors.to_str().expect("utf-8")]);
    let checked = check(&rotors);
    assert!(has_curve(&checked, "rotors.svg", "rotor 3 (rad/s)") && has_curve(&checked, "rotors.svg", "voltage (V)"));
    // A controller crash and an estimator reboot: marked on the time axes and listed.
    let crashed = t.path("reboot");
    quadbench(&[
        "run",
        "controller-reboot",
        "--set",
        "duration_s=23",
        "--report",
        "--out",
        crashed.to_str().expect("utf-8"),
    ]);
    let errors = String::from_utf8(figures(&crashed)["fig2-errors.svg"].clone()).expect("utf-8");
    // The crash at 15 s and the restart 200 ms later, on each of the four panels.
    for t in ["15", "15.2", "22"] {
        let marked = errors.matches(&format!(r#"class="mark" data-t="{t}""#)).count();
        assert!(marked >= 4, "{marked} marks at {t} s:\n{}", &errors[..errors.len().min(3000)]);
    }
    let md = std::fs::read_to_string(crashed.join("report.md")).expect("report.md");
    assert!(md.contains("## Events") && md.contains("| controller |"), "{md}");
    check(&crashed);
}

#[test]
fn view_opens_the_runs_rrd_in_the_viewer_it_is_given_and_says_when_that_viewer_is_not_the_pinned_one() {
    let t = common::TempDir::new("view");
    let run = t.path("run");
    quadbench(&["run", "paper-calm", "--inprocess", "--set", "duration_s=1", "--out", run.to_str().expect("utf-8")]);
    // A stand-in viewer: answers --version as rerun does, and writes down what it was asked to open.
    let fake = t.path("rerun");
    let opened = t.path("opened");
    std::fs::write(
        &fake,
        format!(
            "#!/bin/sh\nif [ \"$1\" = --version ]; then echo 'rerun-cli 0.46.1 [rustc 1.90]'; exit 0; fi\necho \"$@\" > {}\n",
            opened.display()
        ),
    )
    .expect("stand-in");
    Command::new("chmod").arg("+x").arg(&fake).status().expect("chmod");
    let out = quadbench(&["view", run.to_str().expect("utf-8"), "--viewer", fake.to_str().expect("utf-8")]);
    assert!(out.contains("in rerun 0.46.1") && out.contains("written for rerun 0.36.3"), "{out}");
    let asked = std::fs::read_to_string(&opened).expect("the viewer was started");
    assert_eq!(asked.trim(), run.join("paper-calm.rrd").to_str().expect("utf-8"));
    // A folder with no .rrd is named, with what to do instead.
    let empty = t.path("empty");
    std::fs::create_dir_all(&empty).expect("folder");
    let o = Command::new(EXE).args(["view", empty.to_str().expect("utf-8")]).output().expect("runs");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("no .rrd file (*.rrd) here") && err.contains("export-rrd"), "{err}");
}

#[test]
fn a_recorded_campaign_run_gets_its_report_from_its_mcap() {
    let t = common::TempDir::new("report-campaign");
    let file = t.path("tiny.toml");
    std::fs::write(
        &file,
        "name = \"tiny\"\nscenario = \"paper-wind-smc\"\nseed = 3\nruns = 2\n\n[[vary]]\nkey = \"wind.amplitude_n\"\nuniform = [0.5, 1.0]\nrelative = true\n",
    )
    .expect("campaign file");
    let out = t.path("campaign");
    quadbench(&[
        "campaign",
        "local",
        file.to_str().expect("utf-8"),
        "--set",
        "duration_s=12",
        "--record",
        "--out",
        out.to_str().expect("utf-8"),
    ]);
    let run = out.join("runs/1");
    quadbench(&["report", run.to_str().expect("utf-8")]);
    let checked = check(&run);
    assert!(has_curve(&checked, "wind.svg", "x (N)"), "{checked}");
    // Its own wind: run 1's amplitude differs from run 0's, and the figures show it.
    let run0 = out.join("runs/0");
    quadbench(&["report", run0.to_str().expect("utf-8")]);
    assert_ne!(figures(&run)["wind.svg"], figures(&run0)["wind.svg"]);
}
