//! The protobuf messages of the MCAP channels, one per stream.
//!
//! Our own types derive `foxglove::Encode` (the schema is generated from the struct and embedded
//! in each file); the vehicle pose and the events use Foxglove's well-known schemas
//! (`foxglove.FrameTransform`, `foxglove.Log`) so that Foxglove's 3D panel and Rerun's importer
//! understand them. Every field of every wire sample is recorded, so a run can be rebuilt from its
//! MCAP alone, down to its trace digest.

use foxglove::Encode;
use trace::TickRecord;

/// Topics, in the order the channels are created.
pub mod topics {
    /// [`super::TrueState`].
    pub const STATE: &str = "/state";
    /// [`super::Measurement`].
    pub const MEASUREMENT: &str = "/measurement";
    /// [`super::Estimate`].
    pub const ESTIMATE: &str = "/estimate";
    /// [`super::Command`].
    pub const COMMAND: &str = "/command";
    /// [`super::Reference`].
    pub const REFERENCE: &str = "/reference";
    /// [`super::Disturbance`].
    pub const DISTURBANCE: &str = "/disturbance";
    /// [`super::TrackingError`].
    pub const TRACKING_ERROR: &str = "/tracking_error";
    /// [`super::HopTiming`].
    pub const TIMING: &str = "/timing";
    /// `foxglove.FrameTransform`, world → body.
    pub const POSE: &str = "/tf";
    /// `foxglove.Log`: faults and component events.
    pub const EVENTS: &str = "/events";
    /// [`super::FirmwareFrame`]: the flight controller's own log (Betaflight's blackbox), frame
    /// by frame, at the tick whose PID loop wrote it (runs with a firmware only).
    pub const FIRMWARE: &str = "/firmware/blackbox";
}

/// One main frame of the firmware's own log (`trace::FirmwareFrame`), in the log's units.
#[derive(Clone, Debug, Default, PartialEq, Encode)]
pub struct FirmwareFrame {
    /// The tick whose PID loop wrote it.
    pub tick: u64,
    /// The firmware's clock, µs.
    pub time_us: u64,
    /// Its loop count.
    pub loop_iteration: u64,
    /// Filtered gyro, deg/s (roll, pitch, yaw).
    pub gyro_dps: [f64; 3],
    /// Unfiltered gyro, deg/s.
    pub gyro_unfiltered_dps: [f64; 3],
    /// Rate setpoints, deg/s.
    pub setpoint_dps: [f64; 3],
    /// Throttle setpoint, 0..1000.
    pub throttle_setpoint: f64,
    /// P terms per axis.
    pub pid_p: [f64; 3],
    /// I terms.
    pub pid_i: [f64; 3],
    /// D terms.
    pub pid_d: [f64; 3],
    /// Feed-forward terms.
    pub pid_f: [f64; 3],
    /// Stick commands.
    pub rc_command: [f64; 4],
    /// Motor outputs as logged, its motor order and range.
    pub motor: [f64; 4],
}

impl From<&trace::FirmwareFrame> for FirmwareFrame {
    fn from(f: &trace::FirmwareFrame) -> Self {
        Self {
            tick: f.tick,
            time_us: f.time_us,
            loop_iteration: f.loop_iteration,
            gyro_dps: f.gyro_dps,
            gyro_unfiltered_dps: f.gyro_unfiltered_dps,
            setpoint_dps: f.setpoint_dps,
            throttle_setpoint: f.throttle_setpoint,
            pid_p: f.pid_p,
            pid_i: f.pid_i,
            pid_d: f.pid_d,
            pid_f: f.pid_f,
            rc_command: f.rc_command,
            motor: f.motor,
        }
    }
}

/// The plant's true state (`quadbench/state`).
#[derive(Clone, Debug, Default, PartialEq, Encode)]
pub struct TrueState {
    /// Tick.
    pub tick: u64,
    /// Status flags.
    pub status: u32,
    /// m, world.
    pub pos_world_m: [f64; 3],
    /// m/s, world.
    pub vel_world_mps: [f64; 3],
    /// (φ, θ, ψ), rad.
    pub euler_rad: [f64; 3],
    /// Body rates, rad/s.
    pub omega_body_rad_s: [f64; 3],
    /// m/s², world.
    pub acc_world_mps2: [f64; 3],
    /// Thrust applied over the last step, N.
    pub applied_thrust_n: f64,
    /// Torques applied over the last step, N·m.
    pub applied_torque_nm: [f64; 3],
    /// How many rotors (0: the paper's vehicle, on the wrench; the rotor fields are then empty).
    pub rotors: u32,
    /// Ground contact, the allocation's saturation, the battery's limits (bits of
    /// `lockstep::samples::vehicle_flags`).
    pub vehicle_flags: u32,
    /// Each rotor's speed, rad/s.
    pub rotor_speed_rad_s: Vec<f64>,
    /// What each motor was driven toward, rad/s.
    pub rotor_target_rad_s: Vec<f64>,
    /// The battery's terminal voltage, V.
    pub battery_v: f64,
    /// Its current, A.
    pub battery_current_a: f64,
    /// The charge drawn, mA·h.
    pub battery_used_mah: f64,
}

/// The measurement as the estimator received it (after link and sensor faults).
#[derive(Clone, Debug, Default, PartialEq, Encode)]
pub struct Measurement {
    /// The tick it was used at.
    pub tick: u64,
    /// The tick the plant measured it at (earlier than `tick` on a delayed or held link).
    pub source_tick: u64,
    /// Status flags.
    pub status: u32,
    /// m, world.
    pub pos_world_m: [f64; 3],
    /// rad.
    pub yaw_rad: f64,
    /// Which readings were new this tick (bits: position, yaw, gyroscope, accelerometer).
    pub fresh: u32,
    /// Gyroscope, body rates, rad/s.
    pub gyro_body_rad_s: [f64; 3],
    /// Accelerometer, specific force in the body frame, m/s².
    pub accel_body_mps2: [f64; 3],
    /// The tick each reading was sampled at (position, yaw, gyroscope, accelerometer).
    pub stamp_tick: [u64; 4],
    /// The battery's voltage as read, V (0 without a battery).
    pub battery_v: f64,
}

/// The estimator's output (`quadbench/estimate`).
#[derive(Clone, Debug, Default, PartialEq, Encode)]
pub struct Estimate {
    /// Tick.
    pub tick: u64,
    /// Status flags.
    pub status: u32,
    /// (x̃, x̃', x̃'', x̃''').
    pub x_err: [f64; 4],
    /// (ỹ, ỹ', ỹ'', ỹ''').
    pub y_err: [f64; 4],
    /// (z̃, z̃').
    pub z_err: [f64; 2],
    /// (ψ̃, ψ̃').
    pub yaw_err: [f64; 2],
    /// A full-state estimate (status bit 5): position, m.
    pub pos_world_m: [f64; 3],
    /// Velocity, m/s.
    pub vel_world_mps: [f64; 3],
    /// (φ, θ, ψ), rad.
    pub euler_rad: [f64; 3],
    /// Body rates, rad/s.
    pub omega_body_rad_s: [f64; 3],
    /// Acceleration, world, m/s².
    pub acc_world_mps2: [f64; 3],
}

/// The controller's output, raw and applied (`quadbench/command`).
#[derive(Clone, Debug, Default, PartialEq, Encode)]
pub struct Command {
    /// Tick.
    pub tick: u64,
    /// Status flags.
    pub status: u32,
    /// Applied (smoothed) thrust, N.
    pub thrust_n: f64,
    /// Applied torques, N·m.
    pub torque_nm: [f64; 3],
    /// Raw law thrust, N.
    pub raw_thrust_n: f64,
    /// Raw law torques, N·m.
    pub raw_torque_nm: [f64; 3],
    /// The command level: 0 the wrench, 1 rotor speeds, 2 motor outputs.
    pub level: u32,
    /// Per rotor at levels 1 and 2 (rad/s, or 0..1); empty at the wrench level.
    pub rotor_cmd: Vec<f64>,
    /// The RC channels a flight controller in the loop flew on, µs; empty without one.
    pub rc_us: Vec<f64>,
    /// That flight controller's own state (`fc_flags`: reporting, armed, levelling).
    pub fc_flags: u32,
}

/// The clock and the reference of one tick.
#[derive(Clone, Debug, Default, PartialEq, Encode)]
pub struct Reference {
    /// Tick.
    pub tick: u64,
    /// `t_k`, ns.
    pub t_ns: u64,
    /// `T`, ns.
    pub period_ns: u64,
    /// Clock flags.
    pub flags: u32,
    /// m.
    pub pos_m: [f64; 3],
    /// m/s.
    pub vel_mps: [f64; 3],
    /// m/s².
    pub acc_mps2: [f64; 3],
    /// m/s³.
    pub jerk_mps3: [f64; 3],
    /// m/s⁴.
    pub snap_mps4: [f64; 3],
    /// rad.
    pub yaw_rad: f64,
    /// rad/s.
    pub yaw_rate_rad_s: f64,
}

/// The disturbance over one tick.
#[derive(Clone, Debug, Default, PartialEq, Encode)]
pub struct Disturbance {
    /// Tick.
    pub tick: u64,
    /// N, world.
    pub force_world_n: [f64; 3],
    /// N·m, body.
    pub torque_body_nm: [f64; 3],
    /// Air velocity at `wind_ref_altitude_m`, m/s, world.
    pub wind_world_mps: [f64; 3],
    /// ∂v_wind/∂z, 1/s.
    pub wind_shear_per_s: [f64; 3],
    /// m.
    pub wind_ref_altitude_m: f64,
}

/// True position minus reference.
#[derive(Clone, Debug, Default, PartialEq, Encode)]
pub struct TrackingError {
    /// Tick.
    pub tick: u64,
    /// m.
    pub x_m: f64,
    /// m.
    pub y_m: f64,
    /// m.
    pub z_m: f64,
    /// sqrt(x² + y²), m.
    pub lateral_m: f64,
    /// ψ − ψ_d, rad.
    pub yaw_rad: f64,
}

/// Wall-clock latencies of one tick (not part of the trace digest).
#[derive(Clone, Debug, Default, PartialEq, Encode)]
pub struct HopTiming {
    /// Tick.
    pub tick: u64,
    /// µs.
    pub plant_us: f64,
    /// µs.
    pub estimator_us: f64,
    /// µs.
    pub controller_us: f64,
    /// µs.
    pub tick_us: f64,
}

pub use lockstep::frames::quaternion_xyzw;

/// The messages of one tick.
pub struct TickMessages {
    /// `/state`.
    pub state: TrueState,
    /// `/measurement`.
    pub measurement: Measurement,
    /// `/estimate`.
    pub estimate: Estimate,
    /// `/command`.
    pub command: Command,
    /// `/reference`.
    pub reference: Reference,
    /// `/disturbance`.
    pub disturbance: Disturbance,
    /// `/tracking_error`.
    pub tracking_error: TrackingError,
    /// `/timing`.
    pub timing: HopTiming,
    /// `/tf`.
    pub pose: foxglove::schemas::FrameTransform,
}

impl TickMessages {
    /// Every message of a tick.
    pub fn from_record(r: &TickRecord) -> Self {
        let (s, m, e, c, t) = (&r.state, &r.measurement, &r.estimate, &r.command, &r.tick);
        let err = [0, 1, 2].map(|i| s.pos_world_m[i] - t.reference.pos_m[i]);
        let q = quaternion_xyzw(s.euler_rad);
        let us = |ns: u64| ns as f64 * 1e-3;
        Self {
            state: true_state(s),
            measurement: measurement(t.tick, m),
            estimate: estimate(e),
            command: command(c),
            reference: Reference {
                tick: t.tick,
                t_ns: t.t_ns,
                period_ns: t.period_ns,
                flags: t.flags,
                pos_m: t.reference.pos_m,
                vel_mps: t.reference.vel_mps,
                acc_mps2: t.reference.acc_mps2,
                jerk_mps3: t.reference.jerk_mps3,
                snap_mps4: t.reference.snap_mps4,
                yaw_rad: t.reference.yaw_rad,
                yaw_rate_rad_s: t.reference.yaw_rate_rad_s,
            },
            disturbance: Disturbance {
                tick: t.tick,
                force_world_n: t.disturbance.force_world_n,
                torque_body_nm: t.disturbance.torque_body_nm,
                wind_world_mps: t.disturbance.wind_world_mps,
                wind_shear_per_s: t.disturbance.wind_shear_per_s,
                wind_ref_altitude_m: t.disturbance.wind_ref_altitude_m,
            },
            tracking_error: TrackingError {
                tick: t.tick,
                x_m: err[0],
                y_m: err[1],
                z_m: err[2],
                lateral_m: err[0].hypot(err[1]),
                yaw_rad: s.euler_rad[2] - t.reference.yaw_rad,
            },
            timing: HopTiming {
                tick: t.tick,
                plant_us: us(r.timing.plant_ns),
                estimator_us: us(r.timing.estimator_ns),
                controller_us: us(r.timing.controller_ns),
                tick_us: us(r.timing.tick_ns),
            },
            pose: foxglove::schemas::FrameTransform {
                timestamp: Some(timestamp(t.t_ns)),
                parent_frame_id: "world".into(),
                child_frame_id: "body".into(),
                translation: Some(foxglove::schemas::Vector3 {
                    x: s.pos_world_m[0],
                    y: s.pos_world_m[1],
                    z: s.pos_world_m[2],
                }),
                rotation: Some(foxglove::schemas::Quaternion { x: q[0], y: q[1], z: q[2], w: q[3] }),
            },
        }
    }
}

/// The true state's message.
fn true_state(s: &lockstep::samples::StateSample) -> TrueState {
    let rotors = (s.rotors as usize).min(lockstep::samples::MAX_ROTORS);
    TrueState {
        tick: s.tick,
        status: s.status,
        pos_world_m: s.pos_world_m,
        vel_world_mps: s.vel_world_mps,
        euler_rad: s.euler_rad,
        omega_body_rad_s: s.omega_body_rad_s,
        acc_world_mps2: s.acc_world_mps2,
        applied_thrust_n: s.applied_thrust_n,
        applied_torque_nm: s.applied_torque_nm,
        rotors: s.rotors,
        vehicle_flags: s.vehicle_flags,
        rotor_speed_rad_s: s.rotor_speed_rad_s[..rotors].to_vec(),
        rotor_target_rad_s: s.rotor_target_rad_s[..rotors].to_vec(),
        battery_v: s.battery_v,
        battery_current_a: s.battery_current_a,
        battery_used_mah: s.battery_used_mah,
    }
}

/// The measurement's message, in the record of tick `tick`.
fn measurement(tick: u64, m: &lockstep::samples::MeasurementSample) -> Measurement {
    Measurement {
        tick,
        source_tick: m.tick,
        status: m.status,
        pos_world_m: m.pos_world_m,
        yaw_rad: m.yaw_rad,
        fresh: m.fresh,
        gyro_body_rad_s: m.gyro_body_rad_s,
        accel_body_mps2: m.accel_body_mps2,
        stamp_tick: m.stamp_tick,
        battery_v: m.battery_v,
    }
}

/// The estimate's message.
fn estimate(e: &lockstep::samples::EstimateSample) -> Estimate {
    Estimate {
        tick: e.tick,
        status: e.status,
        x_err: e.x_err,
        y_err: e.y_err,
        z_err: e.z_err,
        yaw_err: e.yaw_err,
        pos_world_m: e.pos_world_m,
        vel_world_mps: e.vel_world_mps,
        euler_rad: e.euler_rad,
        omega_body_rad_s: e.omega_body_rad_s,
        acc_world_mps2: e.acc_world_mps2,
    }
}

/// The command's message: its rotor commands up to the last one set, its sticks if it has any.
fn command(c: &lockstep::samples::CommandSample) -> Command {
    Command {
        tick: c.tick,
        status: c.status,
        thrust_n: c.thrust_n,
        torque_nm: c.torque_nm,
        raw_thrust_n: c.raw_thrust_n,
        raw_torque_nm: c.raw_torque_nm,
        level: c.level,
        rotor_cmd: c.rotor_cmd[..c.rotor_cmd.iter().rposition(|w| *w != 0.0).map_or(0, |i| i + 1)].to_vec(),
        rc_us: if c.rc_us == [0; lockstep::samples::RC_CHANNELS] {
            Vec::new()
        } else {
            c.rc_us.iter().map(|v| f64::from(*v)).collect()
        },
        fc_flags: c.fc_flags,
    }
}

/// An event as `foxglove.Log`, at its simulated time (the MCAP's `/events`, Foxglove's live one).
pub fn log(e: &crate::Event) -> foxglove::schemas::Log {
    use foxglove::schemas::log::Level as L;
    let level = match e.level {
        crate::Level::Info => L::Info,
        crate::Level::Warning => L::Warning,
        crate::Level::Error => L::Error,
    };
    foxglove::schemas::Log {
        timestamp: Some(timestamp(e.t_ns)),
        level: level as i32,
        message: e.message.clone(),
        name: e.source.clone(),
        file: String::new(),
        line: 0,
    }
}

/// A Foxglove timestamp from simulated nanoseconds.
pub fn timestamp(t_ns: u64) -> foxglove::schemas::Timestamp {
    foxglove::schemas::Timestamp::new((t_ns / 1_000_000_000) as u32, (t_ns % 1_000_000_000) as u32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quaternion_matches_the_rotation_convention() {
        // Pure yaw by 90°: (0, 0, sin 45°, cos 45°).
        let q = quaternion_xyzw([0.0, 0.0, core::f64::consts::FRAC_PI_2]);
        let h = core::f64::consts::FRAC_1_SQRT_2;
        assert!((q[2] - h).abs() < 1e-15 && (q[3] - h).abs() < 1e-15 && q[0] == 0.0 && q[1] == 0.0);
        let q = quaternion_xyzw([0.3, -0.2, 1.0]);
        assert!((q.iter().map(|v| v * v).sum::<f64>() - 1.0).abs() < 1e-15);
    }

    #[test]
    fn schemas_are_protobuf_with_their_own_names() {
        let schema = TrueState::get_schema().expect("schema");
        assert_eq!(schema.encoding, "protobuf");
        assert!(schema.name.ends_with("TrueState"), "{}", schema.name);
        assert_eq!(TrueState::get_message_encoding(), "protobuf");
    }
}
