//! The built-in inner loops in both languages, `quadbench.inner` (pure Python) against
//! `controller::inner` (Rust), and the attitude's quaternion (`quaternion_xyzw()`).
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

/// The quaternion of the state and the estimate: Python's `quaternion_xyzw()` gives the Rust
/// one's bits, over angles of every quadrant (the wire carries the Euler angles only).
#[test]
fn the_python_quaternion_of_a_state_and_an_estimate_is_the_rust_one_bit_for_bit() {
    let mut x: u64 = 777;
    let mut angle = || {
        x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((x >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 4.0 * std::f64::consts::PI
    };
    let eulers: Vec<[f64; 3]> = (0..500).map(|_| [angle(), angle(), angle()]).collect();
    let rust: Vec<String> = eulers
        .iter()
        .enumerate()
        .map(|(i, e)| {
            let q = if i % 2 == 0 {
                lockstep::samples::StateSample { euler_rad: *e, ..Default::default() }.quaternion_xyzw()
            } else {
                lockstep::samples::EstimateSample { euler_rad: *e, ..Default::default() }.quaternion_xyzw()
            };
            q.iter().map(|v| format!("{:016x}", v.to_bits())).collect::<Vec<_>>().join(" ")
        })
        .collect();
    let list: Vec<String> = eulers.iter().map(|e| format!("({:?},{:?},{:?})", e[0], e[1], e[2])).collect();
    let script = format!(
        "import struct, quadbench\n\
         for i, e in enumerate([{}]):\n\
         \x20   s = quadbench.StateSample(euler_rad=e) if i % 2 == 0 else quadbench.EstimateSample(euler_rad=e)\n\
         \x20   print(' '.join('%016x' % struct.unpack('<Q', struct.pack('<d', v))[0] for v in s.quaternion_xyzw()))\n",
        list.join(",")
    );
    let o = Command::new(common::python()).args(["-c", &script]).output().expect("python runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let python: Vec<String> = String::from_utf8_lossy(&o.stdout).lines().map(str::to_string).collect();
    assert_eq!(python.len(), rust.len());
    for (i, (p, r)) in python.iter().zip(&rust).enumerate() {
        assert_eq!(p, r, "euler {:?}", eulers[i]);
    }
}
