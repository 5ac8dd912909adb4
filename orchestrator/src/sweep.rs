//! The fault sweep behind README's table: one scenario, flown in-process under one fault at a
//! time (delays, drops, sensor noise, Dryden turbulence, a controller crash with each down
//! policy), with its lateral error and whether and how fast it recovers.
//!
//! In-process on purpose: the multi-process run gives the same trace bit for bit (the end-to-end
//! tests hold it to that), and a sweep of forty runs then takes seconds.

use lockstep::Role;

use crate::faults::{DownPolicy, FaultConfig};
use crate::scenario::Scenario;
use crate::sim::{self, SimError};
use crate::trace::Recorder;
use crate::wind::{Intensity, WindConfig};

/// One row of the table.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    /// The fault family (`delay`, `drop`, ...).
    pub family: &'static str,
    /// The variant (`3 ticks on controller->plant`, ...).
    pub variant: String,
    /// Lateral RMS error over the settled window, m.
    pub lateral_rms_m: f64,
    /// Largest lateral error over the settled window, m.
    pub max_lateral_m: f64,
    /// Largest tilt over the run, degrees.
    pub max_tilt_deg: f64,
    /// `flies`, `diverged at … s (quantity)`, `recovered in … s`, `not recovered`.
    pub outcome: String,
    /// Whether the vehicle was lost (its metrics are then not those of a flight).
    pub lost: bool,
}

/// When the crash rows crash the controller, s into the run (inside the settled window).
const CRASH_AT_S: f64 = 20.0;
/// How long the crashed controller is down, s.
const CRASH_DOWN_S: f64 = 0.2;
/// Recovered: back within this factor of the fault-free run's worst settled lateral error...
const RECOVERY_FACTOR: f64 = 2.0;
/// ...(but at least this, m)...
const RECOVERY_FLOOR_M: f64 = 0.01;
/// ...and staying there this long, s.
const RECOVERY_HOLD_S: f64 = 1.0;
/// The SMF boundary-layer gain of the low-bandwidth noise rows (the paper's is 20).
const LOW_BANDWIDTH_K: f64 = 5.0;
/// Drag of the turbulence rows: Dryden moves the air, which pushes through drag only.
const TURBULENCE_DRAG_N_S_PER_M: f64 = 0.3;

struct Flight {
    /// Where the vehicle was lost, if it was (the flight stopped there).
    lost: Option<crate::envelope::Lost>,
    lateral_rms_m: f64,
    max_lateral_m: f64,
    max_tilt_deg: f64,
    /// Per tick: (t, lateral error).
    lateral: Vec<(f64, f64)>,
}

fn fly(s: &Scenario) -> Result<Flight, SimError> {
    let mut recorder = Recorder::new(s.settle_window_s());
    let settle = s.settle_window_s();
    let mut lateral = Vec::with_capacity(s.ticks() as usize);
    let mut max_lateral_m = 0.0f64;
    let lost = sim::run(s, &mut recorder, |r| {
        let e = (r.state.pos_world_m[0] - r.tick.reference.pos_m[0])
            .hypot(r.state.pos_world_m[1] - r.tick.reference.pos_m[1]);
        let e = if e.is_finite() { e } else { f64::INFINITY };
        if r.tick.t_s() >= settle {
            max_lateral_m = max_lateral_m.max(e);
        }
        lateral.push((r.tick.t_s(), e));
    })?;
    let m = recorder.metrics();
    Ok(Flight { lost, lateral_rms_m: m.lateral_rms_error_m, max_lateral_m, max_tilt_deg: m.max_tilt_deg, lateral })
}

fn outcome(f: &Flight) -> String {
    match &f.lost {
        Some(lost) => format!("diverged at {:.2} s ({})", lost.t_s, lost.quantity),
        None => "flies".into(),
    }
}

/// Seconds after `from_s` until the lateral error is within `bound_m` and stays there for
/// [`RECOVERY_HOLD_S`]; `None` if it never does.
fn recovery_s(f: &Flight, from_s: f64, bound_m: f64) -> Option<f64> {
    let mut inside_since: Option<f64> = None;
    for &(t, e) in f.lateral.iter().filter(|(t, _)| *t >= from_s) {
        match (e <= bound_m, inside_since) {
            (true, None) => inside_since = Some(t),
            (false, _) => inside_since = None,
            (true, Some(since)) if t - since >= RECOVERY_HOLD_S => return Some(since - from_s),
            _ => {}
        }
    }
    None
}

/// Flies `base` under each fault of the table, one at a time.
pub fn fault_table(base: &Scenario) -> Result<Vec<Row>, SimError> {
    let mut rows = Vec::new();
    let nominal = fly(base)?;
    let row = |family, variant: String, f: &Flight, outcome: String| Row {
        family,
        variant,
        lateral_rms_m: f.lateral_rms_m,
        max_lateral_m: f.max_lateral_m,
        max_tilt_deg: f.max_tilt_deg,
        outcome,
        lost: f.lost.is_some(),
    };
    rows.push(row("none", "fault-free".into(), &nominal, outcome(&nominal)));
    let with = |faults: Vec<FaultConfig>| {
        let mut s = base.clone();
        s.faults.extend(faults);
        s
    };
    let window = |link: &str| (link.to_string(), 0.0, None);
    for link in ["controller->plant", "plant->estimator"] {
        for ticks in 1..=5 {
            let (link, from_s, until_s) = window(link);
            let f = fly(&with(vec![FaultConfig::Delay { link: link.clone(), ticks, from_s, until_s }]))?;
            rows.push(row("delay", format!("{ticks} ticks on {link}"), &f, outcome(&f)));
        }
    }
    for link in ["controller->plant", "plant->estimator", "estimator->controller"] {
        for percent in [1.0, 5.0, 10.0, 20.0] {
            let (link, from_s, until_s) = window(link);
            let drop =
                FaultConfig::Drop { link: link.clone(), probability: percent / 100.0, at_s: vec![], from_s, until_s };
            let f = fly(&with(vec![drop]))?;
            rows.push(row("drop", format!("{percent} % on {link}"), &f, outcome(&f)));
        }
    }
    let noise = |std_m: f64| FaultConfig::SensorNoise {
        std_m,
        std_rad: std_m,
        channels: crate::faults::all_channels(),
        from_s: 0.0,
        until_s: None,
    };
    for std_m in [1e-8, 1e-7, 1e-6, 1e-4] {
        let f = fly(&with(vec![noise(std_m)]))?;
        rows.push(row("sensor noise", format!("σ = {std_m:e} m on x, y, z and {std_m:e} rad on ψ"), &f, outcome(&f)));
    }
    // The same noise with a lower-bandwidth estimator: what K trades.
    for std_m in [1e-7, 1e-6] {
        let mut s = with(vec![noise(std_m)]);
        if let differentiator::DifferentiatorConfig::Smf(p) = &mut s.estimator.differentiator {
            p.k = LOW_BANDWIDTH_K;
        }
        let f = fly(&s)?;
        rows.push(row("sensor noise", format!("σ = {std_m:e} m, estimator K = {LOW_BANDWIDTH_K}"), &f, outcome(&f)));
    }
    let mut dragged = base.clone();
    dragged.plant.drag.linear_n_s_per_m = [TURBULENCE_DRAG_N_S_PER_M; 3];
    let f = fly(&dragged)?;
    rows.push(row("dryden", format!("none (drag {TURBULENCE_DRAG_N_S_PER_M} N·s/m only)"), &f, outcome(&f)));
    for intensity in [Intensity::Light, Intensity::Moderate, Intensity::Severe] {
        let mut s = dragged.clone();
        s.disturbances.push(WindConfig::Dryden {
            intensity,
            w20_mps: None,
            origin_agl_m: 10.0,
            direction_deg: 0.0,
            airspeed_mps: None,
        });
        let f = fly(&s)?;
        let name = format!("{intensity:?} (W20 = {:.1} m/s)", intensity.w20_mps()).to_lowercase();
        rows.push(row("dryden", name, &f, outcome(&f)));
    }
    let bound_m = (RECOVERY_FACTOR * nominal.max_lateral_m).max(RECOVERY_FLOOR_M);
    let down_ticks = (CRASH_DOWN_S * base.rate_hz).round() as i64;
    for policy in [DownPolicy::Hold, DownPolicy::Cut] {
        if CRASH_AT_S + CRASH_DOWN_S >= base.duration_s {
            break;
        }
        let crash = FaultConfig::Crash {
            role: Role::Controller.name().into(),
            at_s: CRASH_AT_S,
            restart_after_ticks: down_ticks,
            down_policy: policy,
        };
        let f = fly(&with(vec![crash]))?;
        let restart_s = CRASH_AT_S + CRASH_DOWN_S;
        let verdict = match (&f.lost, recovery_s(&f, restart_s, bound_m)) {
            (Some(_), _) => outcome(&f),
            (_, Some(t)) => format!("recovered in {t:.2} s (within {:.1} cm)", bound_m * 100.0),
            (_, None) => format!("not recovered (not back within {:.1} cm)", bound_m * 100.0),
        };
        let name = format!("{} ms controller crash, {policy:?}", (CRASH_DOWN_S * 1e3).round()).to_lowercase();
        rows.push(row("crash", name, &f, verdict));
    }
    Ok(rows)
}

/// The rows as a Markdown table.
pub fn markdown(rows: &[Row]) -> String {
    let mut out = String::from("| fault | variant | lateral RMS (m) | max lateral (m) | max tilt (deg) | outcome |\n");
    out.push_str("|---|---|---|---|---|---|\n");
    for r in rows {
        if r.lost {
            out.push_str(&format!("| {} | {} | lost | lost | lost | {} |\n", r.family, r.variant, r.outcome));
            continue;
        }
        out.push_str(&format!(
            "| {} | {} | {:.2e} | {:.2e} | {:.1} | {} |\n",
            r.family, r.variant, r.lateral_rms_m, r.max_lateral_m, r.max_tilt_deg, r.outcome
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovery_needs_the_error_to_stay_inside_for_the_hold_time() {
        let lateral: Vec<(f64, f64)> = (0..4000)
            .map(|k| (k as f64 * 1e-3, if (1000..1500).contains(&k) || k == 2000 { 1.0 } else { 0.0 }))
            .collect();
        let f = Flight { lost: None, lateral_rms_m: 0.0, max_lateral_m: 0.0, max_tilt_deg: 0.0, lateral };
        // Out from 1.0 to 1.5 s and once at 2.0 s: inside for good from 2.001 s.
        let t = recovery_s(&f, 1.0, 0.5).expect("recovers");
        assert!((t - 1.001).abs() < 1e-9, "{t}");
        assert_eq!(recovery_s(&f, 3.5, 0.5), None, "not enough run left to hold 1 s");
    }
}
