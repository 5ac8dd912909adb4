//! The paper's three cases on the in-process loop (issue 2's "what it must show").
// A failed set-up is a failed test.
#![allow(clippy::expect_used)]

use orchestrator::scenario::{self, Scenario};
use orchestrator::sim;
use orchestrator::tally::{Metrics, Tally};
use trace::TickRecord;

struct Outcome {
    /// Where the vehicle was lost, if it was.
    lost: Option<orchestrator::envelope::Lost>,
    metrics: Metrics,
    digest: String,
    /// Largest |Δ applied command| per tick over the run, per channel.
    max_step: [f64; 4],
    /// Mean altitude error over the settled window, m.
    mean_z_error_m: f64,
}

fn run(s: &Scenario) -> Outcome {
    let mut tally = Tally::new(s.settle_window_s());
    let mut prev = [0.0f64; 4];
    let mut max_step = [0.0f64; 4];
    let (mut z_sum, mut z_n) = (0.0, 0u64);
    let lost = sim::run(s, &mut tally, |r: &TickRecord| {
        let u = [r.command.thrust_n, r.command.torque_nm[0], r.command.torque_nm[1], r.command.torque_nm[2]];
        for i in 0..4 {
            max_step[i] = max_step[i].max((u[i] - prev[i]).abs());
        }
        prev = u;
        if r.tick.t_s() >= s.settle_window_s() {
            z_sum += r.state.pos_world_m[2] - r.tick.reference.pos_m[2];
            z_n += 1;
        }
    })
    .expect("scenario runs")
    .lost;
    Outcome { lost, metrics: tally.metrics(), digest: tally.digest(), max_step, mean_z_error_m: z_sum / z_n as f64 }
}

fn builtin(name: &str) -> Scenario {
    scenario::load(name, &[]).expect("builtin").scenario
}

#[test]
fn paper_calm_converges_with_a_small_altitude_offset() {
    let s = builtin("paper-calm");
    let o = run(&s);
    assert_eq!(o.lost, None);
    let m = &o.metrics;
    assert!(m.lateral_rms_error_m < 1e-3, "lateral RMS {} m", m.lateral_rms_error_m);
    // The model simplification (cos φ cos θ < 1) leaves a small altitude offset: not zero.
    let z = o.mean_z_error_m.abs();
    assert!(
        (1e-4..1e-3).contains(&z) || (1e-4..1e-3).contains(&m.rms_error_m.z),
        "altitude offset {} m (rms {})",
        o.mean_z_error_m,
        m.rms_error_m.z
    );
    // The tilt stays below 3° once settled. The start-up transient (thrust ramping up from zero
    // through the smoothing filter while the cold filters converge) peaks higher: see docs/paper.md.
    assert!(m.settled_max_tilt_deg < 3.0, "settled tilt {}", m.settled_max_tilt_deg);
    assert!(m.max_tilt_deg < 10.0, "start-up tilt {}", m.max_tilt_deg);
}

#[test]
fn paper_wind_does_not_converge_and_smc_fixes_it() {
    let wind = run(&builtin("paper-wind"));
    let smc = run(&builtin("paper-wind-smc"));
    assert_eq!((&wind.lost, &smc.lost), (&None, &None));
    assert!(wind.metrics.lateral_rms_error_m > 0.02, "FLC+SMF in wind: {}", wind.metrics.lateral_rms_error_m);
    assert!(
        smc.metrics.lateral_rms_error_m * 3.0 <= wind.metrics.lateral_rms_error_m,
        "SMC {} vs FLC {}",
        smc.metrics.lateral_rms_error_m,
        wind.metrics.lateral_rms_error_m
    );
}

#[test]
fn applied_commands_never_change_faster_than_rho_u() {
    for name in ["paper-calm", "paper-wind", "paper-wind-smc"] {
        let s = builtin(name);
        let o = run(&s);
        assert_eq!(o.lost, None);
        assert_eq!(o.lost, None);
        let dt = 1.0 / s.rate_hz;
        for (i, step) in o.max_step.iter().enumerate() {
            let limit = s.controller.smoothing.rate_limit_per_s[i] * dt;
            assert!(*step <= limit * (1.0 + 1e-12), "{name} channel {i}: {step} > {limit}");
        }
        assert!(o.metrics.max_command_rate.thrust_n_per_s <= s.controller.smoothing.rate_limit_per_s[0] * (1.0 + 1e-9));
    }
}

#[test]
fn same_scenario_twice_gives_a_bit_identical_trace() {
    let s = scenario::load("paper-wind-smc", &["duration_s=5".into()]).expect("ok").scenario;
    let (a, b) = (run(&s), run(&s));
    assert_eq!(a.digest, b.digest);
    // And the digest does see the physics: another wind phase gives another trace.
    let other = scenario::load("paper-wind-smc", &["duration_s=5".into(), "wind.bias_n=[1.5, 2.4]".into()])
        .expect("ok")
        .scenario;
    assert_ne!(run(&other).digest, a.digest);
}

#[test]
fn the_readme_scenario_example_parses_and_flies() {
    let readme = include_str!("../../docs/scenario-file.md");
    let start = readme.find("```toml\nname = \"my-case\"").expect("docs/scenario-file.md has the scenario example")
        + "```toml\n".len();
    let end = start + readme[start..].find("```").expect("closed block");
    let s = scenario::parse("docs/scenario-file.md", &readme[start..end]).expect("the example is a valid scenario");
    let o = run(&s);
    assert_eq!(o.lost, None);
    assert!(
        o.metrics.lateral_rms_error_m < 0.05,
        "the scenario-file example: lateral RMS {}",
        o.metrics.lateral_rms_error_m
    );
}

#[test]
fn levant_flies_with_its_own_lipschitz_bound_on_z_and_yaw() {
    let levant = |l: f64| format!("{{ kind = \"levant\", lipschitz = {l} }}");
    let with = |z_yaw: Option<f64>| {
        let mut sets = vec![
            "duration_s=20".to_string(),
            "estimator.differentiator.kind=levant".to_string(),
            "estimator.differentiator.lipschitz=1000".to_string(),
        ];
        if let Some(l) = z_yaw {
            sets.push(format!("estimator.z_yaw={}", levant(l)));
        }
        scenario::load("paper-calm", &sets).expect("loads").scenario
    };
    // One L for every chain: the first derivatives of z and ψ chatter by λ₀·L·T and it diverges.
    let single = run(&with(None));
    assert!(single.lost.is_some(), "one L for all chains: {}", single.metrics.lateral_rms_error_m);
    // L = 5 on the once-differentiated chains: it tracks the helix.
    let split = run(&with(Some(5.0)));
    assert_eq!(split.lost, None);
    let split = split.metrics;
    assert!(split.lateral_rms_error_m < 0.05, "{}", split.lateral_rms_error_m);
    assert!(split.settled_max_tilt_deg < 10.0, "{}", split.settled_max_tilt_deg);
}

/// The share of settled ticks where the x loop's sliding term is saturated, `|tanh(K s3)| > 0.9`,
/// with `s3` of (50) computed from the estimate the controller got, and the median `|s3|`.
fn x_sliding_saturation(s: &Scenario) -> (f64, f64) {
    let g = &s.controller.x;
    let k = g.switching_gain.unwrap_or(s.controller.switching_gain);
    let mut abs_s = Vec::new();
    let mut tally = Tally::new(s.settle_window_s());
    let lost = sim::run(s, &mut tally, |r: &TickRecord| {
        if r.tick.t_s() >= s.settle_window_s() {
            let [x, x1, x2, x3] = r.estimate.x_err;
            abs_s.push((x3 + g.alpha2 * x2 + g.alpha1 * x1 + g.alpha0 * x).abs()); // (50)
        }
    })
    .expect("runs")
    .lost;
    assert!(lost.is_none(), "{lost:?}");
    let saturated = abs_s.iter().filter(|v| (k * **v).tanh() > 0.9).count() as f64 / abs_s.len() as f64;
    abs_s.sort_by(f64::total_cmp);
    (saturated, abs_s[abs_s.len() / 2])
}

#[test]
fn with_the_papers_k_the_sliding_term_is_a_switch_and_the_observer_preset_keeps_it_in_the_layer() {
    // docs/paper.md's finding: with K = 20 the sliding variable is outside the boundary layer nearly all
    // the time (the SMC acts as a rate-limited switch); the observer's preset (K = 4) keeps it in.
    let (paper, paper_median) = x_sliding_saturation(&builtin("paper-wind-smc"));
    assert!(paper > 0.9, "saturated {:.1} % of the ticks, median |s| {paper_median}", paper * 100.0);
    assert!(paper_median > 1.0 / 20.0, "median |s| {paper_median} is outside the 1/K layer");
    let observer = scenario::load("paper-wind-smc", &["estimator.kind=observer".into()]).expect("loads").scenario;
    assert_eq!(observer.controller.switching_gain, 4.0, "the preset applied");
    let (preset, preset_median) = x_sliding_saturation(&observer);
    assert!(preset < 0.05, "saturated {:.1} % with the preset, median |s| {preset_median}", preset * 100.0);
}
