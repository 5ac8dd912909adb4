//! What a run produces, as plain data: every sample of one tick with its wall-clock timing
//! ([`TickRecord`]), and the run's events ([`Event`]). The orchestrator produces both; the
//! recordings consume them. Nothing here encodes anything, so describing an event needs no
//! recording library.
//!
//! Layering: depends on the contract (`lockstep`) only.
#![warn(missing_docs)]

use lockstep::samples::{self, CommandSample, EstimateSample, MeasurementSample, StateSample, TickSample};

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

const SAMPLE_BYTES: [usize; 5] = [
    size_of::<TickSample>(),
    size_of::<StateSample>(),
    size_of::<MeasurementSample>(),
    size_of::<EstimateSample>(),
    size_of::<CommandSample>(),
];

impl TickRecord {
    /// The length of [`TickRecord::encode`]'s bytes: the five samples as they are on the wire,
    /// then the four timings (little-endian `u64`).
    pub const BYTES: usize =
        SAMPLE_BYTES[0] + SAMPLE_BYTES[1] + SAMPLE_BYTES[2] + SAMPLE_BYTES[3] + SAMPLE_BYTES[4] + 4 * 8;

    /// What each part of the encoding is, in order: `(type name, bytes)`, for a file's header.
    pub fn layout() -> [(&'static str, usize); 6] {
        [
            (samples::type_name::<TickSample>(), SAMPLE_BYTES[0]),
            (samples::type_name::<StateSample>(), SAMPLE_BYTES[1]),
            (samples::type_name::<MeasurementSample>(), SAMPLE_BYTES[2]),
            (samples::type_name::<EstimateSample>(), SAMPLE_BYTES[3]),
            (samples::type_name::<CommandSample>(), SAMPLE_BYTES[4]),
            ("quadbench.HopTiming.v1", 32),
        ]
    }

    /// Appends the record's bytes (no encoding: the samples' own bytes) to `out`.
    pub fn encode(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(samples::as_bytes(&self.tick));
        out.extend_from_slice(samples::as_bytes(&self.state));
        out.extend_from_slice(samples::as_bytes(&self.measurement));
        out.extend_from_slice(samples::as_bytes(&self.estimate));
        out.extend_from_slice(samples::as_bytes(&self.command));
        let t = &self.timing;
        for v in [t.plant_ns, t.estimator_ns, t.controller_ns, t.tick_ns] {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }

    /// The record [`TickRecord::encode`] wrote, bit for bit; `None` if `bytes` is not
    /// [`TickRecord::BYTES`] long.
    pub fn decode(bytes: &[u8]) -> Option<Self> {
        if bytes.len() != Self::BYTES {
            return None;
        }
        let mut at = 0;
        let mut part = |n: usize| {
            let p = &bytes[at..at + n];
            at += n;
            p
        };
        let tick = samples::from_bytes(part(SAMPLE_BYTES[0]))?;
        let state = samples::from_bytes(part(SAMPLE_BYTES[1]))?;
        let measurement = samples::from_bytes(part(SAMPLE_BYTES[2]))?;
        let estimate = samples::from_bytes(part(SAMPLE_BYTES[3]))?;
        let command = samples::from_bytes(part(SAMPLE_BYTES[4]))?;
        let mut ns = [0u64; 4];
        for v in &mut ns {
            *v = u64::from_le_bytes(part(8).try_into().ok()?);
        }
        let timing = HopTiming { plant_ns: ns[0], estimator_ns: ns[1], controller_ns: ns[2], tick_ns: ns[3] };
        Some(Self { tick, state, measurement, estimate, command, timing })
    }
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

/// One main frame of a flight controller's own log (Betaflight's blackbox), as its decoder read
/// it and joined to the tick whose PID loop wrote it. The units are the log's own: rates and
/// setpoints in deg/s, PID terms and commands in the firmware's fixed-point scale, motors in its
/// motor-output range.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FirmwareFrame {
    /// The tick whose PID loop wrote it.
    pub tick: u64,
    /// The firmware's clock, µs.
    pub time_us: u64,
    /// Its PID loop's count.
    pub loop_iteration: u64,
    /// Filtered gyro (`gyroADC`), deg/s: roll, pitch, yaw.
    pub gyro_dps: [f64; 3],
    /// Unfiltered gyro (`gyroUnfilt`), deg/s.
    pub gyro_unfiltered_dps: [f64; 3],
    /// Rate setpoints (`setpoint[0..3]`), deg/s.
    pub setpoint_dps: [f64; 3],
    /// Throttle setpoint (`setpoint[3]`), 0..1000.
    pub throttle_setpoint: f64,
    /// P, I, D and feed-forward terms per axis (`axisP`, `axisI`, `axisD`, `axisF`; absent: 0).
    pub pid_p: [f64; 3],
    /// I terms.
    pub pid_i: [f64; 3],
    /// D terms.
    pub pid_d: [f64; 3],
    /// Feed-forward terms.
    pub pid_f: [f64; 3],
    /// Stick commands (`rcCommand[0..4]`).
    pub rc_command: [f64; 4],
    /// Motor outputs as logged (`motor[0..4]`), the firmware's own motor order and range.
    pub motor: [f64; 4],
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_record_decodes_to_itself_bit_for_bit() {
        let mut r = TickRecord::default();
        r.tick.tick = 7;
        r.tick.t_ns = 7_000_000;
        r.state.pos_world_m = [1.0, -2.5, f64::from_bits(0x7ff8_dead_beef_0001)];
        r.command.thrust_n = 9.81;
        r.timing = HopTiming { plant_ns: 1, estimator_ns: 2, controller_ns: 3, tick_ns: 6 };
        let mut bytes = Vec::new();
        r.encode(&mut bytes);
        assert_eq!(bytes.len(), TickRecord::BYTES);
        let back = TickRecord::decode(&bytes).expect("decodes");
        let mut again = Vec::new();
        back.encode(&mut again);
        assert_eq!(again, bytes, "bit for bit, a NaN payload included");
        assert_eq!(back.timing, r.timing);
        assert!(TickRecord::decode(&bytes[1..]).is_none());
        assert_eq!(TickRecord::layout().iter().map(|(_, n)| n).sum::<usize>(), TickRecord::BYTES);
    }
}
