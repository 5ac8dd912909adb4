//! The fault sweep behind README's table: one scenario, flown in-process under one fault at a
//! time (delays, drops, a noise series, Dryden turbulence, a controller crash with each down
//! policy), each with the paper's differentiator and with the observer, with its lateral error
//! and whether and how fast it recovers.
//!
//! In-process on purpose: the multi-process run gives the same trace bit for bit (the end-to-end
//! tests hold it to that), and a sweep of forty runs then takes seconds.

use lockstep::Role;
use lockstep::samples::LinkId;

use estimator::EstimatorKind;

use crate::faults::{DownPolicy, FaultConfig};
use crate::scenario::Scenario;
use crate::sim::{self, SimError};
use crate::tally::Tally;
use crate::wind::{Intensity, WindConfig};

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
/// The noise series, m (and rad on ψ): from where the paper's differentiator is lost to where
/// the observer is.
const NOISE_SERIES_M: [f64; 7] = [1e-9, 1e-8, 1e-7, 1e-6, 1e-5, 1e-4, 1e-3];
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
    let mut tally = Tally::new(s.settle_window_s());
    let settle = s.settle_window_s();
    let mut lateral = Vec::with_capacity(s.ticks() as usize);
    let mut max_lateral_m = 0.0f64;
    let lost = sim::run(s, &mut tally, |r| {
        let e = (r.state.pos_world_m[0] - r.tick.reference.pos_m[0])
            .hypot(r.state.pos_world_m[1] - r.tick.reference.pos_m[1]);
        let e = if e.is_finite() { e } else { f64::INFINITY };
        if r.tick.t_s() >= settle {
            max_lateral_m = max_lateral_m.max(e);
        }
        lateral.push((r.tick.t_s(), e));
    })?;
    let m = tally.metrics();
    Ok(Flight { lost, lateral_rms_m: m.lateral_rms_error_m, max_lateral_m, max_tilt_deg: m.max_tilt_deg, lateral })
}

fn verdict(f: &Flight) -> String {
    match &f.lost {
        Some(lost) => format!("diverged at tick {} ({:.2} s, {})", lost.tick, lost.t_s, lost.quantity),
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

/// How one estimator fared on one row.
#[derive(Clone, Debug, PartialEq)]
pub struct Outcome {
    /// Lateral RMS error over the settled window, m.
    pub lateral_rms_m: f64,
    /// Largest lateral error over the settled window, m.
    pub max_lateral_m: f64,
    /// Largest tilt over the run, degrees.
    pub max_tilt_deg: f64,
    /// `flies`, `diverged at … s (quantity)`, `recovered in … s`, `not recovered`.
    pub verdict: String,
    /// Whether the vehicle was lost (its metrics are then not those of a flight).
    pub lost: bool,
}

/// One row of the table: a fault, flown with the paper's differentiator and with the observer.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    /// The fault family (`delay`, `drop`, ...).
    pub family: &'static str,
    /// The variant (`3 ticks on controller->plant`, ...).
    pub variant: String,
    /// With the scenario's own estimator settings, `estimator.kind = "differentiator"`.
    pub differentiator: Outcome,
    /// With `estimator.kind = "observer"` and its preset (told the row's noise, if any);
    /// `None` where the row is about the differentiator alone.
    pub observer: Option<Outcome>,
}

/// A row to fly: how it changes the base scenario.
struct Case {
    family: &'static str,
    variant: String,
    edit: Box<dyn Fn(&mut Scenario)>,
    /// Only meaningful for the differentiator (its own gains).
    differentiator_only: bool,
    /// A crash row: when the crashed role is back, s.
    restart_s: Option<f64>,
}

fn case(family: &'static str, variant: String, edit: impl Fn(&mut Scenario) + 'static) -> Case {
    Case { family, variant, edit: Box::new(edit), differentiator_only: false, restart_s: None }
}

/// The cases of the table, in order.
fn cases(base: &Scenario) -> Vec<Case> {
    let mut cases = vec![case("none", "fault-free".into(), |_| {})];
    for link in [LinkId::Command, LinkId::Measurement] {
        for ticks in 1..=5 {
            cases.push(case("delay", format!("{ticks} ticks on {link}"), move |s| {
                s.faults.push(FaultConfig::Delay { link, ticks, from_s: 0.0, until_s: None });
            }));
        }
    }
    for link in [LinkId::Command, LinkId::Measurement, LinkId::Estimate] {
        for percent in [1.0, 5.0, 10.0, 20.0] {
            cases.push(case("drop", format!("{percent} % on {link}"), move |s| {
                let probability = percent / 100.0;
                s.faults.push(FaultConfig::Drop { link, probability, at_s: vec![], from_s: 0.0, until_s: None });
            }));
        }
    }
    for std_m in NOISE_SERIES_M {
        cases.push(case("sensor noise", format!("σ = {std_m:e} m on x, y, z and {std_m:e} rad on ψ"), move |s| {
            s.faults.push(noise(std_m));
            // The observer is told the noise it gets (its preset follows it); the
            // differentiator has no such knob.
            s.estimator.observer.noise_std_m = std_m;
        }));
    }
    // The same noise with a lower-bandwidth differentiator: what its K trades.
    for std_m in [1e-7, 1e-6] {
        let mut c = case("sensor noise", format!("σ = {std_m:e} m, differentiator K = {LOW_BANDWIDTH_K}"), move |s| {
            s.faults.push(noise(std_m));
            if let differentiator::DifferentiatorConfig::Smf(p) = &mut s.estimator.differentiator {
                p.k = LOW_BANDWIDTH_K;
            }
        });
        c.differentiator_only = true;
        cases.push(c);
    }
    let drag = |s: &mut Scenario| s.plant.drag.linear_n_s_per_m = [TURBULENCE_DRAG_N_S_PER_M; 3];
    cases.push(case("dryden", format!("none (drag {TURBULENCE_DRAG_N_S_PER_M} N·s/m only)"), drag));
    for intensity in [Intensity::Light, Intensity::Moderate, Intensity::Severe] {
        let name = format!("{intensity:?} (W20 = {:.1} m/s)", intensity.w20_mps()).to_lowercase();
        cases.push(case("dryden", name, move |s| {
            drag(s);
            s.disturbances.push(WindConfig::Dryden {
                intensity,
                w20_mps: None,
                origin_agl_m: 10.0,
                direction_deg: 0.0,
                airspeed_mps: None,
            });
        }));
    }
    let down_ticks = i64::try_from(crate::time::tick_at(CRASH_DOWN_S, base.rate_hz)).unwrap_or(i64::MAX);
    for policy in [DownPolicy::Hold, DownPolicy::Cut] {
        if CRASH_AT_S + CRASH_DOWN_S >= base.duration_s {
            break;
        }
        let name = format!("{} ms controller crash, {policy:?}", (CRASH_DOWN_S * 1e3).round()).to_lowercase();
        let mut c = case("crash", name, move |s| {
            s.faults.push(FaultConfig::Crash {
                role: Role::Controller,
                at_s: CRASH_AT_S,
                restart_after_ticks: down_ticks,
                down_policy: policy,
            });
        });
        c.restart_s = Some(CRASH_AT_S + CRASH_DOWN_S);
        cases.push(c);
    }
    cases
}

fn noise(std_m: f64) -> FaultConfig {
    FaultConfig::SensorNoise {
        std_m,
        std_rad: std_m,
        channels: crate::faults::all_channels(),
        from_s: 0.0,
        until_s: None,
    }
}

/// Flies `base` under each fault of the table, one at a time, once with the paper's
/// differentiator and once with the observer and its preset.
pub fn fault_table(base: &Scenario) -> Result<Vec<Row>, SimError> {
    let mut paper = base.clone();
    paper.estimator.kind = EstimatorKind::Differentiator;
    let mut observer = base.clone();
    observer.estimator.kind = EstimatorKind::Observer;
    // The preset is applied again after each row's edit: the noise rows change what it gives.
    observer.apply_presets();
    let nominal = [fly(&paper)?, fly(&observer)?];
    let fly_case = |c: &Case, i: usize, base: &Scenario| -> Result<Outcome, SimError> {
        let mut s = base.clone();
        (c.edit)(&mut s);
        s.apply_presets();
        let f = fly(&s)?;
        let bound_m = (RECOVERY_FACTOR * nominal[i].max_lateral_m).max(RECOVERY_FLOOR_M);
        let verdict = match (&f.lost, c.restart_s.map(|t| recovery_s(&f, t, bound_m))) {
            (Some(_), _) | (None, None) => verdict(&f),
            (None, Some(Some(t))) => format!("recovered in {t:.2} s (within {:.1} cm)", bound_m * 100.0),
            (None, Some(None)) => format!("not recovered (not back within {:.1} cm)", bound_m * 100.0),
        };
        Ok(Outcome {
            lateral_rms_m: f.lateral_rms_m,
            max_lateral_m: f.max_lateral_m,
            max_tilt_deg: f.max_tilt_deg,
            verdict,
            lost: f.lost.is_some(),
        })
    };
    let mut rows = Vec::new();
    for c in cases(base) {
        let differentiator = fly_case(&c, 0, &paper)?;
        let observer = if c.differentiator_only { None } else { Some(fly_case(&c, 1, &observer)?) };
        rows.push(Row { family: c.family, variant: c.variant, differentiator, observer });
    }
    Ok(rows)
}

/// The rows as a Markdown table.
pub fn markdown(rows: &[Row]) -> String {
    let mut out = String::from(
        "| fault | variant | differentiator: lateral RMS (m) | max tilt (deg) | outcome | observer: lateral RMS (m) | max tilt (deg) | outcome |\n",
    );
    out.push_str("|---|---|---|---|---|---|---|---|\n");
    let cells = |o: Option<&Outcome>| match o {
        None => "| — | — | — ".to_string(),
        Some(o) if o.lost => format!("| lost | lost | {} ", o.verdict),
        Some(o) => format!("| {:.2e} | {:.1} | {} ", o.lateral_rms_m, o.max_tilt_deg, o.verdict),
    };
    for r in rows {
        out.push_str(&format!(
            "| {} | {} {}{}|\n",
            r.family,
            r.variant,
            cells(Some(&r.differentiator)),
            cells(r.observer.as_ref())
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
