//! The summary of a run as text: what `run` and `inspect` print, what `report.md` quotes.

use std::fmt::Write;
use std::path::Path;

use orchestrator::summary::Summary;

/// The summary of a run whose files are in `dir`, as the terminal shows it.
pub fn of(s: &Summary, dir: &Path) -> String {
    let mut text = String::new();
    write(&mut text, s, dir);
    text
}

/// Appends [`of`] to `out` (`report.md` quotes it).
pub fn write(out: &mut String, s: &Summary, dir: &Path) {
    let status = s.status.headline();
    let _ = writeln!(
        out,
        "{} ({}): {status}, {}/{} ticks, {:.3} s simulated in {:.3} s wall ({:.0} ticks/s, {})",
        s.scenario, s.origin, s.ticks, s.ticks_planned, s.sim_time_s, s.wall_time_s, s.ticks_per_s, s.mode
    );
    if let Some(reason) = &s.reason {
        let _ = writeln!(out, "  reason: {reason}");
    }
    if !s.clamped_ticks.is_empty() {
        let per: Vec<String> = s
            .clamped_ticks
            .iter()
            .enumerate()
            .filter(|(_, n)| **n > 0)
            .map(|(i, n)| format!("rotor {i} on {n} ticks"))
            .collect();
        let _ = writeln!(
            out,
            "  warning: rotor speed commands outside the motors' limits, clamped to them: {}",
            per.join(", ")
        );
    }
    write_metrics(out, s);
    if let Some(fc) = &s.flight_controller {
        let armed = match fc.first_armed_tick {
            Some(k) => format!("armed at tick {k} and on {} of its {} ticks", fc.armed_ticks, fc.reported_ticks),
            None => format!("never armed in {} ticks", fc.reported_ticks),
        };
        let _ = writeln!(
            out,
            "  flight controller        {armed}; failsafe on {} ticks; its log written on {} ticks",
            fc.failsafe_ticks, fc.logging_ticks
        );
    }
    if let Some(rt) = &s.realtime {
        let _ = writeln!(
            out,
            "  real time ×{}            {} deadline misses; tick latency p50 {:.1} µs, p99 {:.1} µs, p99.9 {:.1} µs, max {:.1} µs",
            rt.factor, rt.deadline_misses, rt.p50_us, rt.p99_us, rt.p999_us, rt.max_us
        );
    }
    if let Some(steal) = s.cpu_steal_s.filter(|st| *st > 0.0) {
        let _ = writeln!(
            out,
            "  CPU stolen by the host   {steal:.2} s (a virtual machine's neighbours: slower, and misses)"
        );
    }
    for r in &s.recovery {
        let after = match r.recovered_after_s {
            Some(t) => format!("back within {:.1} cm {t:.2} s after its restart", r.bound_m * 100.0),
            None => format!("not back within {:.1} cm for {} s by the end", r.bound_m * 100.0, r.hold_s),
        };
        let _ = writeln!(out, "  recovery                 {} down {:.2}-{:.2} s: {after}", r.role, r.down_s, r.back_s);
    }
    let _ = writeln!(out, "  trace digest             {}", s.trace_digest);
    let _ = writeln!(out, "  files                    {}", dir.join("summary.json").display());
    for path in s.recordings.values() {
        let _ = writeln!(out, "                           {path}");
    }
}

/// The tracking metrics, or why the run has none.
fn write_metrics(out: &mut String, s: &Summary) {
    if let Some(why) = s.no_metrics() {
        let because = match why {
            "lost" => "the vehicle left the envelope: no flight to measure",
            "aborted" => "a component failed: no flight to measure",
            "open loop" => "the controller declared it flies open loop: no tracking to measure",
            _ => "it stopped before the settled window began: no flight to measure",
        };
        let _ = writeln!(out, "  metrics                  {why} ({because})");
    } else {
        let m = &s.metrics;
        let _ = writeln!(out, "  error over {:.1} s .. end        x            y            z", m.settle_s);
        for (name, v) in [("RMS", &m.rms_error_m), ("max", &m.max_error_m)] {
            let _ = writeln!(out, "    {name:<24} {:>10.6} m {:>10.6} m {:>10.6} m", v.x, v.y, v.z);
        }
        let _ = writeln!(out, "  lateral RMS error        {:.6} m", m.lateral_rms_error_m);
        let _ = writeln!(
            out,
            "  max tilt                 {:.2} deg (settled: {:.2} deg)",
            m.max_tilt_deg, m.settled_max_tilt_deg
        );
        // The rates of the wrench: a controller at the rotor level or a firmware sends none.
        if s.wrench_ticks > 0 {
            let r = &m.max_command_rate;
            let _ = writeln!(
                out,
                "  max command rate         thrust {:.1} N/s, torques {:.1} / {:.1} / {:.1} N·m/s",
                r.thrust_n_per_s, r.roll_torque_nm_per_s, r.pitch_torque_nm_per_s, r.yaw_torque_nm_per_s
            );
        }
    }
}

/// A fleet's run as the terminal shows it: how it ended, the closest two vehicles came, and
/// one line per vehicle.
pub fn fleet(s: &orchestrator::run::FleetSummary, dir: &Path) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{} ({}): {}, {} vehicles, {}/{} ticks in {:.3} s wall ({:.0} ticks/s, {:.0} vehicle ticks/s, {})",
        s.fleet,
        s.origin,
        s.status.headline(),
        s.vehicles.len(),
        s.ticks,
        s.ticks_planned,
        s.wall_time_s,
        s.ticks_per_s,
        s.vehicle_ticks_per_s,
        s.mode
    );
    if let Some(reason) = &s.reason {
        let _ = writeln!(out, "  reason: {reason}");
    }
    if let Some(p) = &s.min_separation {
        let _ = writeln!(
            out,
            "  min separation           {:.3} m ({} and {}, tick {}, t = {:.3} s)",
            p.distance_m, p.vehicles[0], p.vehicles[1], p.tick, p.t_s
        );
    }
    let _ = writeln!(out, "  fleet digest             {}", s.fleet_digest);
    let _ = writeln!(
        out,
        "  {:<12} {:<10} {:>10} {:>10} {:>9}  trace digest",
        "vehicle", "status", "lat. RMS", "z RMS", "tilt"
    );
    for v in &s.vehicles {
        let _ = writeln!(
            out,
            "  {:<12} {:<10} {:>8.4} m {:>8.4} m {:>7.2}°  {}",
            v.name,
            v.status.name(),
            v.lateral_rms_error_m,
            v.rms_error_m.z,
            v.max_tilt_deg,
            v.trace_digest
        );
    }
    let _ = writeln!(out, "  folder                   {}", dir.display());
    out
}
