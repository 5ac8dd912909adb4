//! What a run produces, as plain data: every sample of one tick with its wall-clock timing
//! ([`TickRecord`]), and the run's events ([`Event`]). The orchestrator produces both; the
//! recordings consume them. Nothing here encodes anything, so describing an event needs no
//! recording library.
//!
//! Layering: depends on the contract (`lockstep`) only.
#![warn(missing_docs)]

use lockstep::samples::{CommandSample, EstimateSample, MeasurementSample, StateSample, TickSample};

/// Wall-clock latencies of one tick, ns (zero where unknown). Never part of the trace digest.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct HopTiming {
    /// From the moment the plant could start tick `k` (tick and previous command both published)
    /// to its measurement being published.
    pub plant_ns: u64,
    /// Measurement published → estimate published.
    pub estimator_ns: u64,
    /// Estimate published → command published.
    pub controller_ns: u64,
    /// The whole tick: plant start → command published.
    pub tick_ns: u64,
}

impl HopTiming {
    /// Latencies from publication stamps (ns): when the plant could start, and the three outputs.
    pub fn from_stamps(start_ns: u64, measurement_ns: u64, estimate_ns: u64, command_ns: u64) -> Self {
        Self {
            plant_ns: measurement_ns.saturating_sub(start_ns),
            estimator_ns: estimate_ns.saturating_sub(measurement_ns),
            controller_ns: command_ns.saturating_sub(estimate_ns),
            tick_ns: command_ns.saturating_sub(start_ns),
        }
    }
}

/// Every sample of one tick.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TickRecord {
    /// The clock sample (reference and disturbance).
    pub tick: TickSample,
    /// True state at `t_k`.
    pub state: StateSample,
    /// Measurement at `t_k` (as the estimator received it).
    pub measurement: MeasurementSample,
    /// Estimate at `t_k`.
    pub estimate: EstimateSample,
    /// Command for `[t_k, t_{k+1})`.
    pub command: CommandSample,
    /// Wall-clock latencies (not hashed).
    pub timing: HopTiming,
}

/// How bad an event is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Level {
    /// Informational (a component started, the run ended).
    Info,
    /// Something the user should notice (a fault was injected).
    Warning,
    /// Something failed (a component crashed).
    Error,
}

/// A fault or component event at a simulated time.
#[derive(Clone, Debug, PartialEq)]
pub struct Event {
    /// Simulated time, ns.
    pub t_ns: u64,
    /// The tick it belongs to.
    pub tick: u64,
    /// How bad.
    pub level: Level,
    /// Who (a role, `orchestrator`, `fault`).
    pub source: String,
    /// What happened.
    pub message: String,
}
