//! `summary.json`: what every run leaves in its folder, completed or not.

use std::path::Path;

use serde::Serialize;

use crate::supervisor::{ComponentReport, Status};
use crate::tally::{Metrics, Tally};

/// The metrics of `summary.json` that a run which did not fly reports as why (`"lost"`,
/// `"aborted"`, `"not settled"`, or `"open loop"` for a controller that tracks nothing).
pub const LOST_METRICS: [&str; 6] =
    ["rms_error_m", "max_error_m", "lateral_rms_error_m", "max_tilt_deg", "settled_max_tilt_deg", "max_command_rate"];

/// The summary of one run.
#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    /// Scenario name.
    pub scenario: String,
    /// Where the scenario came from (`builtin:<name>` or a path).
    pub origin: String,
    /// `multiprocess` or `inprocess`.
    pub mode: &'static str,
    /// `completed`, `aborted`, `interrupted` or `diverged`.
    pub status: Status,
    /// Why the run ended early, naming the role (or the quantity) and the tick.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// A `diverged` run: the tick, time, quantity, value and bound at which it was lost.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lost: Option<crate::envelope::Lost>,
    /// The scenario's seed.
    pub seed: u64,
    /// Ticks completed.
    pub ticks: u64,
    /// Ticks the scenario asked for.
    pub ticks_planned: u64,
    /// Simulated time covered, s.
    pub sim_time_s: f64,
    /// Wall time of the tick loop, s.
    pub wall_time_s: f64,
    /// Ticks per wall second.
    pub ticks_per_s: f64,
    /// Errors, tilt and command rates (flattened into the JSON: `settle_s`, `rms_error_m`,
    /// `max_error_m`, `lateral_rms_error_m`, `max_tilt_deg`, `settled_max_tilt_deg`,
    /// `max_command_rate`).
    #[serde(flatten)]
    pub metrics: Metrics,
    /// xxh3-128 over every sample of every tick, in tick order.
    pub trace_digest: String,
    /// The components (multi-process runs).
    pub components: Vec<ComponentReport>,
    /// Ticks each kind of fault affected (`delayed`, `drop`, `down`, `stall`, `sensor`).
    pub fault_counts: std::collections::BTreeMap<String, u64>,
    /// Per crash fault: when it was down and back, the bound it had to come back within, and
    /// how long after the restart it was inside for good (see [`crate::recovery`]).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub recovery: Vec<crate::recovery::Recovery>,
    /// What each component declared in its hello, as its bits (by role index); `summary.json`'s
    /// `capabilities`, by role: the command levels, and `reports_fc_state`, `firmware`,
    /// `open_loop`, `full_state` (`["undeclared"]` for one that declared nothing). The summary
    /// shows what applies to the run by these.
    #[serde(rename = "capabilities", serialize_with = "by_role")]
    pub declared: [u32; 3],
    /// Ticks commanded at the wrench level: `max_command_rate` measures those (0 for a firmware
    /// or a controller at the rotor level, whose summary shows no command rate).
    pub wrench_ticks: u64,
    /// What a flight controller in the loop said of itself: when it armed, how long it was armed,
    /// in failsafe, logging (runs with one only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub flight_controller: Option<crate::tally::FlightControllerTally>,
    /// Ticks each rotor's speed command was outside the motors' limits and clamped to them (by
    /// rotor; absent when none was).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub clamped_ticks: Vec<u64>,
    /// Fault and restart events, `tick: [source] message` (the first 1000; all of them are in
    /// the recordings).
    pub fault_events: Vec<String>,
    /// Real-time mode: deadline misses and tick latency percentiles.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub realtime: Option<crate::supervisor::RealtimeStats>,
    /// CPU time the hypervisor stole from this machine during the run (all cores), s: runs
    /// under steal are slower and miss deadlines for reasons outside the testbench.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cpu_steal_s: Option<f64>,
    /// The orchestrator's own peak resident set size, KiB.
    pub orchestrator_peak_rss_kib: Option<u64>,
    /// How the processes waited (`block`, `spin`, `hybrid:<µs>`).
    pub wait: String,
    /// The scheduling policy of the run's processes (`other`, or `fifo:<priority>`).
    pub sched: String,
    /// The recordings written (`mcap`, `rrd`), by kind.
    pub recordings: std::collections::BTreeMap<String, String>,
}

impl Summary {
    /// Builds a summary from a tally and the run's facts.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        scenario: &crate::scenario::Scenario,
        origin: &str,
        mode: &'static str,
        status: Status,
        reason: Option<String>,
        tally: &Tally,
        wall_time_s: f64,
        components: Vec<ComponentReport>,
    ) -> Self {
        let ticks = tally.ticks();
        Self {
            scenario: scenario.name.clone(),
            origin: origin.to_string(),
            mode,
            status,
            reason,
            lost: None,
            seed: scenario.seed,
            ticks,
            ticks_planned: scenario.ticks(),
            sim_time_s: ticks as f64 * scenario.period_ns() as f64 * 1e-9,
            wall_time_s,
            ticks_per_s: if wall_time_s > 0.0 { ticks as f64 / wall_time_s } else { 0.0 },
            metrics: tally.metrics(),
            trace_digest: tally.digest(),
            components,
            fault_counts: Default::default(),
            recovery: tally.recoveries(),
            clamped_ticks: tally.clamped_ticks(),
            declared: [0; 3],
            wrench_ticks: tally.wrench_ticks(),
            flight_controller: tally.flight_controller(),
            fault_events: Vec::new(),
            realtime: None,
            cpu_steal_s: None,
            orchestrator_peak_rss_kib: crate::supervisor::peak_rss_kib(std::process::id()),
            wait: scenario.run.wait_strategy().name(),
            sched: "other".into(),
            recordings: Default::default(),
        }
    }

    /// The summary of a run from its report and its tally: the one way an ending becomes a
    /// summary, for every way of running.
    pub fn of_report(
        scenario: &crate::scenario::Scenario,
        origin: &str,
        mode: &'static str,
        report: crate::flight::Report,
        tally: &Tally,
    ) -> Self {
        let mut s = Self::new(
            scenario,
            origin,
            mode,
            report.status,
            report.reason,
            tally,
            report.wall_time_s,
            report.components,
        );
        s.realtime = report.realtime;
        s.fault_counts = report.fault_counts;
        s.lost = report.lost;
        s.declare(report.declared);
        s
    }

    /// Records what each role declared in its hello (by role index).
    pub fn declare(&mut self, declared: [u32; 3]) {
        self.declared = declared;
    }

    /// Whether the controller declared that it flies open loop (no tracking to measure).
    pub fn open_loop(&self) -> bool {
        self.declared[lockstep::Role::Controller as usize] & lockstep::samples::capabilities::OPEN_LOOP != 0
    }

    /// Why the run's error metrics measure no flight, if they do not: `"lost"` (diverged),
    /// `"aborted"`, or `"not settled"` (stopped before the settled window began).
    pub fn no_metrics(&self) -> Option<&'static str> {
        match self.status {
            _ if self.lost.is_some() => Some("lost"),
            Status::Diverged => Some("lost"),
            Status::Aborted => Some("aborted"),
            Status::Collided => Some("collided"),
            _ if self.open_loop() => Some("open loop"),
            _ if self.sim_time_s <= self.metrics.settle_s => Some("not settled"),
            _ => None,
        }
    }

    /// The summary as JSON. The error metrics of a run that did not fly say why instead
    /// ([`Summary::no_metrics`]): they are not the metrics of a flight (and never `null`).
    pub fn to_json(&self) -> serde_json::Value {
        let mut v = serde_json::to_value(self).unwrap_or_default();
        if let Some(why) = self.no_metrics() {
            for key in LOST_METRICS {
                if let Some(x) = v.get_mut(key) {
                    *x = why.into();
                }
            }
        }
        v
    }

    /// Writes `summary.json` into `dir`.
    pub fn write(&self, dir: &Path) -> std::io::Result<()> {
        let json = serde_json::to_string_pretty(&self.to_json()).map_err(std::io::Error::other)?;
        std::fs::write(dir.join("summary.json"), json + "\n")
    }
}

/// The hellos' bits as `summary.json` gives them: each role's declared capabilities by name.
fn by_role<S: serde::Serializer>(declared: &[u32; 3], out: S) -> Result<S::Ok, S::Error> {
    use serde::ser::SerializeMap;
    let mut map = out.serialize_map(Some(declared.len()))?;
    let mut roles = lockstep::Role::ALL;
    // In the roles' names' order, as the map it replaces had them.
    roles.sort_by_key(|r| r.name());
    for r in roles {
        map.serialize_entry(r.name(), &lockstep::samples::capabilities::names(declared[r as usize]))?;
    }
    map.end()
}
