//! The built-in inner loops in both languages: `quadbench.inner` (pure Python) against
//! `controller::inner` (Rust).
// Helpers outside #[test] functions panic on purpose too: a failed set-up is a failed test.
#![allow(clippy::expect_used)]

use std::process::Command;

use serde_json::Value;

mod common;

/// The inner loops of `quadbench.inner` and `controller::inner` give the same rotor speeds, to
/// round-off, for rate and attitude commands alike, saturated or not.
#[test]
fn python_inner_loops_match_the_rust_ones() {
    use controller::inner::{InnerLoop, InnerParams, rotation};
    use nalgebra::Vector3;
    let rust = InnerLoop::new(&InnerParams::default()).expect("valid");
    // (thrust N, desired rates or attitude, body rates, attitude): a gentle case, a yaw that
    // must give, a roll that must give.
    let cases = [
        (4.9, [0.3, -0.2, 0.5], [0.1, 0.05, -0.2], [0.05, -0.1, 0.3]),
        (4.9, [0.0, 0.0, 40.0], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0]),
        (9.0, [60.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.6, 0.0, 0.0]),
    ];
    let mut expected = Vec::new();
    for (t, des, w, att) in cases {
        let (des, w, att) = (Vector3::from(des), Vector3::from(w), Vector3::from(att));
        let a = rust.rates(t, &des, &w);
        let b = rust.attitude(t, &rotation(&att), &rotation(&(att * 0.5)), &w, &Vector3::zeros());
        expected.push((
            a.speeds().to_vec(),
            b.speeds().to_vec(),
            format!("{:?}", a.saturation),
            format!("{:?}", b.saturation),
        ));
    }
    let script = format!(
        "import json\nfrom quadbench.inner import InnerLoop, rotation\nl = InnerLoop()\nout = []\n\
         for t, des, w, att in {cases}:\n    a = l.rates(t, des, w)\n    half = [v * 0.5 for v in att]\n    \
         b = l.attitude(t, rotation(att), rotation(half), w)\n    out.append([a[0], b[0], a[2], b[2]])\nprint(json.dumps(out))",
        cases = serde_json::to_string(&cases.map(|(t, d, w, a)| (t, d, w, a))).expect("json")
    );
    let o = Command::new(common::python()).args(["-c", &script]).output().expect("python runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let theirs: Value = serde_json::from_slice(&o.stdout).expect("json");
    let names = |s: &str| match s {
        "None" => "none",
        "Yaw" => "yaw",
        "RollPitch" => "roll_pitch",
        _ => "thrust",
    };
    let mut saturations = Vec::new();
    for (i, (a, b, sa, sb)) in expected.iter().enumerate() {
        let t = &theirs[i];
        for (k, (ours, py)) in [(a, &t[0]), (b, &t[1])].into_iter().enumerate() {
            for (j, w) in ours.iter().enumerate() {
                let p = py[j].as_f64().expect("speed");
                assert!((w - p).abs() <= 1e-9 * w.abs().max(1.0), "case {i} loop {k} rotor {j}: Rust {w}, Python {p}");
            }
        }
        assert_eq!((t[2].as_str(), t[3].as_str()), (Some(names(sa)), Some(names(sb))), "case {i}");
        saturations.push(sa.clone());
    }
    assert!(
        saturations.iter().any(|s| s == "Yaw") && saturations.iter().any(|s| s == "RollPitch"),
        "the cases reach both saturation stages: {saturations:?}"
    );
}
