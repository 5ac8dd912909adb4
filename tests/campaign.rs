//! Campaigns end to end: the same index gives the same row however it is run (one index, shards,
//! a local pool, a real Slurm), a killed shard is resumed with no duplicate and no corrupt row,
//! and a bad campaign file is refused before anything runs.

#![allow(clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

mod common;
use common::TempDir;

const EXE: &str = env!("CARGO_BIN_EXE_quadbench");

/// A 12-run campaign of short flights: mass, wind amplitude and seed drawn per run.
const SMALL: &str = r#"
name = "small"
description = "twelve short flights for the tests"
scenario = "paper-wind-smc"
seed = 11
runs = 12
sets = ["duration_s=3"]

[[vary]]
key = "plant.mass_kg"
uniform = [0.8, 1.2]
relative = true

[[vary]]
key = "wind.amplitude_n"
uniform = [0.5, 2.0]
relative = true

[[vary]]
key = "seed"
seeds = true
"#;

fn quadbench(args: &[&str]) -> Output {
    Command::new(EXE).args(args).stdin(Stdio::null()).output().expect("quadbench runs")
}

fn ok(args: &[&str]) -> String {
    common::quadbench_ok(args)
}

fn write(dir: &TempDir, name: &str, text: &str) -> String {
    let path = dir.path(name);
    std::fs::write(&path, text).expect("write");
    path.display().to_string()
}

/// `results.csv` of a campaign folder (collected now), each row without its timing columns.
fn rows(out: &Path) -> Vec<String> {
    let o = quadbench(&["campaign", "collect", &out.display().to_string()]);
    assert!(o.status.code().is_some(), "collect ran");
    let mut reader = csv::Reader::from_path(out.join("results.csv")).expect("results.csv");
    let header: Vec<String> = reader.headers().expect("header").iter().map(String::from).collect();
    let timing: Vec<usize> = header
        .iter()
        .enumerate()
        .filter(|(_, h)| ["wall_time_s", "ticks_per_s"].contains(&h.as_str()))
        .map(|(i, _)| i)
        .collect();
    assert_eq!(timing.len(), 2, "{header:?}");
    reader
        .records()
        .map(|r| {
            let r = r.expect("a whole row");
            assert_eq!(r.len(), header.len(), "a whole row: {r:?}");
            r.iter().enumerate().filter(|(i, _)| !timing.contains(i)).map(|(_, c)| c).collect::<Vec<_>>().join("|")
        })
        .collect()
}

fn digest_of(summary: &Path) -> String {
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(summary).expect("summary")).expect("json");
    v["trace_digest"].as_str().expect("digest").to_string()
}

#[test]
fn the_same_index_gives_the_same_row_run_alone_sharded_or_in_a_pool() {
    let dir = TempDir::new("campaign-same");
    let file = write(&dir, "small.toml", SMALL);
    let (a, b) = (dir.path("a"), dir.path("b"));
    for out in [&a, &b] {
        ok(&["campaign", "run", &file, "--out", &out.display().to_string(), "--index", "7"]);
    }
    let (da, db) = (digest_of(&a.join("runs/7/summary.json")), digest_of(&b.join("runs/7/summary.json")));
    assert_eq!(da, db);
    assert_eq!(rows(&a), rows(&b));
    assert_eq!(rows(&a).len(), 1);

    let local = dir.path("local");
    ok(&["campaign", "local", &file, "--out", &local.display().to_string(), "-j", "2"]);
    let sharded = dir.path("sharded");
    for k in 0..3 {
        ok(&["campaign", "run", &file, "--out", &sharded.display().to_string(), "--shard", &format!("{k}/3")]);
    }
    let (l, s) = (rows(&local), rows(&sharded));
    assert_eq!(l.len(), 12);
    assert_eq!(l, s, "local pool and three shards");
    assert!(l[7].contains(&da), "index 7 has the same digest everywhere");
    let distinct: std::collections::BTreeSet<&str> = l.iter().map(|r| r.split('|').nth(1).unwrap_or("")).collect();
    let completed = l.iter().filter(|r| r.contains("|completed|")).count();
    assert!(l.iter().all(|r| r.contains("|completed|") || r.contains("|diverged|diverged at tick")), "{l:#?}");
    assert!(completed >= 9, "{l:#?}");
    assert!(distinct.len() > 1, "the runs differ");

    // The reproduce command of the report flies index 7 alone with the same digest.
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(local.join("runs/7/summary.json")).expect("summary"))
            .expect("json");
    let reproduce = v["campaign"]["reproduce"].as_str().expect("reproduce").to_string();
    let line = format!(
        "{EXE}{} --no-record --out {}",
        reproduce.strip_prefix("quadbench").expect("a quadbench command"),
        dir.path("reproduce").display()
    );
    let o = Command::new("sh").args(["-c", &line]).stdin(Stdio::null()).output().expect("sh");
    assert!(o.status.success(), "{line}: {}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(digest_of(&dir.path("reproduce/summary.json")), da);
    // A campaign's run folder says what flew, like any run's: its scenario.toml flies the same.
    let run7 = local.join("runs/7");
    for role in ["plant", "estimator", "controller"] {
        assert!(run7.join(format!("params/{role}.toml")).is_file(), "runs/7/params/{role}.toml");
    }
    let resolved = run7.join("scenario.toml").display().to_string();
    let o = quadbench(&[
        "run",
        &resolved,
        "--inprocess",
        "--no-record",
        "--out",
        &dir.path("resolved").display().to_string(),
    ]);
    assert!(matches!(o.status.code(), Some(0 | 3)), "completed or diverged as in the campaign: {o:?}");
    assert_eq!(digest_of(&dir.path("resolved/summary.json")), da, "runs/7/scenario.toml");

    // The report: its pictures exist and are SVG with data in them.
    let report = std::fs::read_to_string(local.join("report.md")).expect("report.md");
    let rate =
        format!("Success rate: {:.1} %** ({completed} of 12 collected runs completed", 100.0 * completed as f64 / 12.0);
    assert!(report.contains(&rate), "{rate}\n{report}");
    for pic in [
        "report/hist-lateral_rms_error_m.svg",
        "report/success-plant_mass_kg.svg",
        "report/scatter-max_tilt_deg-wind_amplitude_n.svg",
    ] {
        assert!(report.contains(pic), "{pic} in the report");
        let svg = std::fs::read_to_string(local.join(pic)).expect(pic);
        assert!(svg.starts_with("<svg") && svg.matches("<rect").count() + svg.matches("<circle").count() > 5, "{pic}");
    }
}

#[test]
fn a_shard_killed_mid_run_is_completed_by_running_it_again() {
    let dir = TempDir::new("campaign-kill");
    // Longer flights, so that the kill lands while a run is being flown.
    let file = write(&dir, "small.toml", &SMALL.replace("duration_s=3", "duration_s=30"));
    let out = dir.path("out");
    let out_s = out.display().to_string();
    let mut child = Command::new(EXE)
        .args(["campaign", "run", &file, "--out", &out_s, "--shard", "0/1"])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn");
    let deadline = Instant::now() + Duration::from_secs(120);
    let done = |i: u64| out.join(format!("runs/{i}/summary.json")).exists();
    while (0..12).filter(|i| done(*i)).count() < 3 {
        assert!(Instant::now() < deadline, "three runs did not finish in time");
        assert!(child.try_wait().expect("try_wait").is_none(), "the shard ended before it was killed");
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().expect("SIGKILL");
    child.wait().expect("reaped");
    let before = (0..12).filter(|i| done(*i)).count();
    assert!((3..12).contains(&before), "killed mid-campaign: {before} done");
    let collected = quadbench(&["campaign", "collect", &out_s]);
    assert_eq!(collected.status.code(), Some(4), "collect says runs are missing");
    let listing = String::from_utf8_lossy(&collected.stdout);
    assert!(listing.contains(&format!("missing {before}: quadbench campaign run")), "{listing}");

    let again = ok(&["campaign", "run", &file, "--out", &out_s, "--shard", "0/1"]);
    let _ = again;
    let resumed = rows(&out);
    assert_eq!(resumed.len(), 12, "every run, once");
    let indices: Vec<&str> = resumed.iter().map(|r| r.split('|').next().unwrap_or("")).collect();
    assert_eq!(indices, (0..12).map(|i| i.to_string()).collect::<Vec<_>>(), "no duplicate, none missing");
    let clean = dir.path("clean");
    ok(&["campaign", "local", &file, "--out", &clean.display().to_string(), "-j", "2"]);
    assert_eq!(resumed, rows(&clean), "the resumed campaign equals one run without a kill");
    let leftovers: Vec<PathBuf> = std::fs::read_dir(out.join("runs"))
        .expect("runs")
        .flat_map(|d| std::fs::read_dir(d.expect("entry").path()).expect("run dir"))
        .map(|e| e.expect("entry").path())
        .filter(|p| p.file_name().is_some_and(|n| n.to_string_lossy().contains(".tmp-")))
        .collect();
    assert!(leftovers.len() <= 1, "at most the killed run's temporary file: {leftovers:?}");
}

#[test]
fn the_sweep_is_the_fault_sweep_campaign_its_table_is_the_collected_report_and_a_rerun_of_it_is_the_same() {
    let dir = TempDir::new("sweep");
    let out = dir.path("sweep");
    let out_s = out.display().to_string();
    // Rebased: a scenario file of the user's, and a shorter flight for every run.
    let scenario = write(
        &dir,
        "mine.toml",
        "name = \"mine\"\nduration_s = 40\n[reference]\nkind = \"helix\"\n[wind]\nkind = \"paper\"\n[controller]\nsliding_mode = true\n[initial]\npos_world_m = [0.5, 0.0, 0.0]\n",
    );
    let table = ok(&["sweep", &scenario, "--set", "duration_s=25", "--set", "seed=1", "--out", &out_s, "-j", "2"]);
    // The same table comes out of `campaign collect` on the folder the sweep left.
    ok(&["campaign", "collect", &out_s]);
    let report = std::fs::read_to_string(out.join("report.md")).expect("report");
    let collected: String = report
        .lines()
        .skip_while(|l| !l.starts_with("| group | case "))
        .take_while(|l| l.starts_with('|'))
        .map(|l| format!("{l}\n"))
        .collect();
    assert_eq!(collected, table, "the sweep prints the campaign's case table");
    assert_eq!(table.lines().count(), 2 + 38, "38 cases:\n{table}");
    // Each crash row's verdict comes from its own run: its summary says when it was back.
    let rows = rows(&out);
    let crash: Vec<&String> = rows.iter().filter(|r| r.contains("controller crash, hold")).collect();
    assert_eq!(crash.len(), 2, "{crash:?}");
    let summary = |i: u64| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(out.join(format!("runs/{i}/summary.json"))).expect("summary"))
            .expect("json")
    };
    let run70 = summary(70);
    assert_eq!(run70["campaign"]["values"]["case"], "200 ms controller crash, hold");
    let recovery = &run70["recovery"][0];
    assert_eq!(recovery["role"], "controller");
    assert!(recovery["recovered_after_s"].as_f64().is_some_and(|t| t > 0.0 && t < 2.0), "{recovery}");
    // Its reproduce command (the rebased scenario, the case's sets) flies it alone, same digest.
    let reproduce = run70["campaign"]["reproduce"].as_str().expect("reproduce").to_string();
    assert!(reproduce.starts_with(&format!("quadbench run {scenario} --inprocess")), "{reproduce}");
    let alone = dir.path("alone");
    let o = Command::new("sh")
        .arg("-c")
        .arg(format!("{} --out {} --no-record", reproduce.replacen("quadbench", EXE, 1), alone.display()))
        .output()
        .expect("sh");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(digest_of(&alone.join("summary.json")), run70["trace_digest"].as_str().expect("digest"));
    // Rerunning an index into the folder skips it; the same campaign with other sets is refused.
    let before = std::fs::read_to_string(out.join("runs/3/summary.json")).expect("run 3");
    let run_3 = |sets: &[&str]| {
        let mut args = vec!["campaign", "run", "fault-sweep", "--scenario", &scenario, "--out", &out_s, "--index", "3"];
        args.extend(sets.iter().flat_map(|s| ["--set", *s]));
        quadbench(&args)
    };
    assert!(run_3(&["duration_s=25", "seed=1"]).status.success());
    let after = std::fs::read_to_string(out.join("runs/3/summary.json")).expect("run 3");
    assert_eq!(after, before, "skipped, not flown again");
    let o = run_3(&["duration_s=5"]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("holds another campaign"), "{o:?}");
    // The Slurm tasks fly the same rebased campaign.
    let slurm_out = dir.path("slurm").display().to_string();
    ok(&["campaign", "slurm", "fault-sweep", "--scenario", &scenario, "--set", "duration_s=25", "--out", &slurm_out]);
    let script = std::fs::read_to_string(dir.path("slurm").join("campaign.sbatch")).expect("script");
    assert!(script.contains(&format!("run fault-sweep --scenario {scenario} --set duration_s=25 --out")), "{script}");
}

#[test]
fn a_run_out_of_wall_time_is_ended_by_the_run_loop_as_timeout_with_its_recordings_whole() {
    let dir = TempDir::new("campaign-timeout");
    let file = write(&dir, "small.toml", SMALL);
    let out = dir.path("out");
    let out_s = out.display().to_string();
    // A nanosecond: the run loop, which reads the wall clock every 64 ticks from tick 0, ends
    // the run at tick 0 or, should the clock not have moved yet, at tick 64.
    ok(&["campaign", "run", &file, "--out", &out_s, "--index", "3", "--timeout-s", "1e-9", "--record"]);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("runs/3/summary.json")).expect("summary"))
            .expect("json");
    assert_eq!(summary["status"], "timeout", "{summary}");
    let reason = summary["reason"].as_str().expect("a reason");
    assert!(
        ["at tick 0", "at tick 63"]
            .iter()
            .any(|t| reason == format!("timed out after 0.000000001 s of wall time, {t}")),
        "{reason}"
    );
    // The run loop ended it: its recording is finalized and says so.
    let mcap = out.join("runs/3/paper-wind-smc.mcap");
    let inspected = ok(&["inspect", &mcap.display().to_string()]);
    assert!(inspected.contains("(finalized)"), "{inspected}");
    assert!(inspected.contains("TIMED OUT"), "{inspected}");
    // `collect` reads it back as a result, not a missing run.
    let o = quadbench(&["campaign", "collect", &out_s]);
    let csv = std::fs::read_to_string(out.join("results.csv")).expect("results.csv");
    assert!(csv.lines().any(|l| l.starts_with("3,") && l.contains(",timeout,")), "{csv}");
    assert_eq!(o.status.code(), Some(4), "the other eleven are missing");
    let bad = quadbench(&["campaign", "run", &file, "--out", &out_s, "--index", "4", "--timeout-s=-1"]);
    let stderr = String::from_utf8_lossy(&bad.stderr);
    assert!(
        !bad.status.success() && stderr.contains("--timeout-s: a run's wall time must be positive, got -1"),
        "{stderr}"
    );
    assert!(!out.join("runs/4/summary.json").exists());
}

#[test]
fn a_bad_campaign_file_is_refused_before_anything_runs() {
    let dir = TempDir::new("campaign-bad");
    for (change, line, field) in [
        (("runs = 12", "runs = 12\nworkers = 3"), 7, "workers"),
        (("uniform = [0.8, 1.2]", "normal = { mean = 1.0, std = 0.1 }"), 11, "vary[0].normal"),
        (("uniform = [0.5, 2.0]\nrelative = true", "values = []"), 16, "vary[1].values"),
        (("uniform = [0.8, 1.2]\nrelative = true", "uniform = [-1.0, 1.0]"), 11, "vary[0].uniform"),
    ] {
        let text = SMALL.replace(change.0, change.1);
        assert_ne!(text, SMALL, "{change:?} changes the file");
        let file = write(&dir, "bad.toml", &text);
        let out = dir.path("bad-out");
        let o = quadbench(&["campaign", "local", &file, "--out", &out.display().to_string()]);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{stderr}");
        assert!(stderr.contains(&format!("{file}:{line}: {field}:")), "{change:?}: {stderr}");
        assert!(!out.exists(), "nothing was created or run");
    }
}

/// A single-node Slurm on this machine (munged, slurmctld, slurmd) with the repository's
/// `tests/slurm/slurm.conf`, in a folder of its own; stopped when dropped.
struct Slurm {
    dir: PathBuf,
    conf: PathBuf,
}

impl Slurm {
    fn start(dir: &Path) -> Result<Self, String> {
        for tool in ["munged", "slurmctld", "slurmd", "sbatch", "sinfo", "scontrol"] {
            if which(tool).is_none() {
                install_slurm()?;
                break;
            }
        }
        let cpus = Command::new("slurmd")
            .arg("-C")
            .output()
            .map_err(|e| format!("slurmd -C: {e}"))
            .map(|o| String::from_utf8_lossy(&o.stdout).into_owned())?
            .split_whitespace()
            .find_map(|w| w.strip_prefix("CPUs=").map(String::from))
            .ok_or("slurmd -C did not say how many CPUs this node has")?;
        for sub in ["state", "spool"] {
            std::fs::create_dir_all(dir.join(sub)).map_err(|e| e.to_string())?;
        }
        let template =
            std::fs::read_to_string(common::root().join("tests/slurm/slurm.conf")).map_err(|e| e.to_string())?;
        let conf = dir.join("slurm.conf");
        let text = template.replace("@DIR@", &dir.display().to_string()).replace("@CPUS@", &cpus);
        std::fs::write(&conf, text).map_err(|e| e.to_string())?;
        let slurm = Slurm { dir: dir.to_path_buf(), conf };
        // A leftover of an earlier run on the same ports would answer instead of ours.
        let _ = slurm.command("scontrol").arg("shutdown").output();
        let d = |f: &str| dir.join(f).display().to_string();
        slurm.daemon(
            "munged",
            &[
                "--force",
                "--socket",
                &d("munge.sock"),
                "--pid-file",
                &d("munged.pid"),
                "--log-file",
                &d("munged.log"),
                "--seed-file",
                &d("munged.seed"),
            ],
        )?;
        slurm.daemon("slurmctld", &["-f", &d("slurm.conf")])?;
        slurm.daemon("slurmd", &["-f", &d("slurm.conf"), "-N", "quadbench"])?;
        let deadline = Instant::now() + Duration::from_secs(60);
        loop {
            let state = slurm
                .command("sinfo")
                .args(["-h", "-o", "%T"])
                .output()
                .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string());
            if matches!(&state, Ok(s) if s == "idle") {
                return Ok(slurm);
            }
            if Instant::now() > deadline {
                let log = std::fs::read_to_string(dir.join("slurmctld.log")).unwrap_or_default();
                let tail: Vec<&str> = log.lines().rev().take(15).collect();
                return Err(format!(
                    "the node did not become idle within 60 s (sinfo: {state:?}); slurmctld.log ends:\n{}",
                    tail.into_iter().rev().collect::<Vec<_>>().join("\n")
                ));
            }
            std::thread::sleep(Duration::from_millis(250));
        }
    }

    fn command(&self, program: &str) -> Command {
        let mut c = Command::new(program);
        c.env("SLURM_CONF", &self.conf);
        c
    }

    fn daemon(&self, program: &str, args: &[&str]) -> Result<(), String> {
        let o = self.command(program).args(args).output().map_err(|e| format!("{program}: {e}"))?;
        if !o.status.success() {
            return Err(format!(
                "{program} {args:?} failed ({}): {}",
                o.status,
                String::from_utf8_lossy(&o.stderr).trim()
            ));
        }
        Ok(())
    }
}

impl Drop for Slurm {
    fn drop(&mut self) {
        let _ = self.command("scontrol").arg("shutdown").output();
        std::thread::sleep(Duration::from_millis(500));
        for pidfile in ["slurmd.pid", "slurmctld.pid", "munged.pid"] {
            if let Ok(pid) = std::fs::read_to_string(self.dir.join(pidfile)) {
                let _ = Command::new("kill").arg(pid.trim()).status();
            }
        }
    }
}

fn which(tool: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .chain(["/usr/sbin", "/sbin"].map(PathBuf::from))
        .map(|d| d.join(tool))
        .find(|p| p.is_file())
}

/// Debian's Slurm and munge, as `.ci/run` installs them (the test command does its own set-up).
fn install_slurm() -> Result<(), String> {
    let o = Command::new("sh")
        .arg(common::root().join("tests/slurm/install.sh"))
        .output()
        .map_err(|e| format!("tests/slurm/install.sh: {e}"))?;
    if !o.status.success() {
        return Err(format!("installing Slurm failed: {}", String::from_utf8_lossy(&o.stderr).trim()));
    }
    Ok(())
}

#[test]
fn a_campaign_on_a_real_slurm_gives_the_rows_of_a_local_one() {
    let dir = TempDir::new("campaign-slurm");
    let slurm = match Slurm::start(&dir.path("slurm")) {
        Ok(s) => s,
        Err(why) => panic!("SLURM COULD NOT START, so this test cannot check anything: {why}"),
    };
    let file = write(&dir, "small.toml", SMALL);
    let out = dir.path("on-slurm");
    let o = slurm
        .command(EXE)
        .args([
            "campaign",
            "slurm",
            &file,
            "--out",
            &out.display().to_string(),
            "--parallel",
            "2",
            "--submit",
            "--wait",
        ])
        .stdin(Stdio::null())
        .output()
        .expect("quadbench runs");
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "campaign slurm --submit --wait: {stdout}\n{}", String::from_utf8_lossy(&o.stderr));
    assert!(stdout.contains("submitted job"), "{stdout}");
    let script = std::fs::read_to_string(out.join("campaign.sbatch")).expect("the script");
    assert!(script.contains("#SBATCH --array=0-11%2"), "{script}");
    let on_slurm = rows(&out);
    let local = dir.path("local");
    ok(&["campaign", "local", &file, "--out", &local.display().to_string(), "-j", "2"]);
    assert_eq!(on_slurm.len(), 12, "every array task left its row");
    assert_eq!(on_slurm, rows(&local), "Slurm and the local pool: the same rows");
    let logs = std::fs::read_dir(out.join("slurm")).expect("task logs").count();
    assert_eq!(logs, 12, "one log per array task");

    // Betaflight's robustness study on the same Slurm, two tasks at a time: every firmware on
    // its run's clock, with no port of its own, so that any number fly side by side.
    ok(&["firmware", "build", "betaflight"]);
    let bf = dir.path("betaflight-on-slurm");
    let o = slurm
        .command(EXE)
        // Four array tasks, each a shard of 36 runs: a task's start costs more than a run.
        .args(["campaign", "slurm", "betaflight-robustness", "--out", &bf.display().to_string(), "--parallel", "2"])
        .args(["--max-tasks", "4"])
        .args(["--submit", "--wait"])
        .stdin(Stdio::null())
        .output()
        .expect("quadbench runs");
    assert!(o.status.success(), "betaflight-robustness on Slurm: {}", String::from_utf8_lossy(&o.stderr));
    // The Slurm rows against the small campaign's local pool are checked above; here the
    // study's own rows and report are collected from the Slurm folder (no second pool of 144).
    let on_slurm = rows(&bf);
    assert_eq!(on_slurm.len(), 144, "every run left its row");
    // Flown one at a time, the same digests: the runs side by side did not touch each other.
    let alone = dir.path("betaflight-alone");
    for index in [0u64, 5, 34, 35, 70, 143] {
        ok(&[
            "campaign",
            "run",
            "betaflight-robustness",
            "--out",
            &alone.display().to_string(),
            "--index",
            &index.to_string(),
        ]);
        let run = format!("runs/{index}/summary.json");
        assert_eq!(
            digest_of(&alone.join(&run)),
            digest_of(&bf.join(&run)),
            "run {index} alone and two at a time on Slurm"
        );
    }
    // What the study says (the report's case table): on three rotors' worth of thrust and a
    // tenth of the fourth's the firmware cannot hold 1 m, whatever the air and the IMU; with 12 %
    // it holds in every condition flown.
    let report = std::fs::read_to_string(bf.join("report.md")).expect("report.md");
    let row =
        |label: &str| report.lines().find(|l| l.contains(&format!("| {label} |"))).unwrap_or_default().to_string();
    for imu in ["IMU as declared", "IMU noise x4", "10 % of IMU samples lost"] {
        assert_eq!(row(&format!("{imu}, rotor at 10 %")).matches("0 of 2 fly").count(), 4, "{imu}, 10 %:\n{report}");
        assert_eq!(row(&format!("{imu}, rotor at 12 %")).matches("2 of 2 fly").count(), 4, "{imu}, 12 %:\n{report}");
    }
    drop(slurm);
}
