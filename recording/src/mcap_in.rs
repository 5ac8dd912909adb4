//! Reads a run back from its MCAP alone, decoding each message by reflection on the schema the
//! file embeds (as Foxglove and Rerun do), so any quadbench trace can be inspected or re-exported.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use prost_reflect::{DescriptorPool, DynamicMessage, MessageDescriptor, Value};
use trace::{HopTiming, TickRecord};

use crate::messages::topics;
use crate::{Event, Level};

/// Why a trace could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The file could not be read.
    #[error("{path}: {reason}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What failed.
        reason: String,
    },
    /// The file is not a valid MCAP, or a message does not decode with its schema.
    #[error("{path}: {reason}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
}

/// A run as read from its MCAP.
#[derive(Debug, Default)]
pub struct McapRun {
    /// The `quadbench` metadata record (what the run was).
    pub metadata: BTreeMap<String, String>,
    /// The `quadbench.result` metadata record (how it ended), if the run got that far.
    pub result: BTreeMap<String, String>,
    /// Attachments, by name.
    pub attachments: BTreeMap<String, Vec<u8>>,
    /// Every tick, rebuilt from the per-stream channels, in tick order.
    pub ticks: Vec<TickRecord>,
    /// The events.
    pub events: Vec<Event>,
    /// The firmware's own log (`/firmware/blackbox`), frame by frame, in file order.
    pub firmware: Vec<trace::FirmwareFrame>,
    /// Messages per topic.
    pub message_counts: BTreeMap<String, u64>,
    /// Whether the file ends with its summary section and footer (it was finalized).
    pub finalized: bool,
}

fn f64_of(v: &Value) -> f64 {
    match v {
        Value::F64(x) => *x,
        Value::F32(x) => f64::from(*x),
        Value::U64(x) => *x as f64,
        Value::U32(x) => f64::from(*x),
        Value::I64(x) => *x as f64,
        Value::I32(x) => f64::from(*x),
        _ => 0.0,
    }
}

fn u64_of(v: &Value) -> u64 {
    match v {
        Value::U64(x) => *x,
        Value::U32(x) => u64::from(*x),
        Value::I64(x) => u64::try_from(*x).unwrap_or(0),
        Value::I32(x) | Value::EnumNumber(x) => u64::try_from(*x).unwrap_or(0),
        _ => 0,
    }
}

struct Fields<'a>(&'a DynamicMessage);

impl Fields<'_> {
    fn u64(&self, name: &str) -> u64 {
        self.0.get_field_by_name(name).map_or(0, |v| u64_of(&v))
    }
    fn u32(&self, name: &str) -> u32 {
        u32::try_from(self.u64(name)).unwrap_or(u32::MAX)
    }
    fn f64(&self, name: &str) -> f64 {
        self.0.get_field_by_name(name).map_or(0.0, |v| f64_of(&v))
    }
    /// A repeated field as `N` values (missing ones zero), each read by `of`.
    fn list<T: Copy + Default, const N: usize>(&self, name: &str, of: fn(&Value) -> T) -> [T; N] {
        let mut out = [T::default(); N];
        if let Some(v) = self.0.get_field_by_name(name)
            && let Value::List(items) = v.as_ref()
        {
            for (o, item) in out.iter_mut().zip(items) {
                *o = of(item);
            }
        }
        out
    }
    fn u64_array<const N: usize>(&self, name: &str) -> [u64; N] {
        self.list(name, u64_of)
    }
    fn array<const N: usize>(&self, name: &str) -> [f64; N] {
        self.list(name, f64_of)
    }
    fn string(&self, name: &str) -> String {
        match self.0.get_field_by_name(name).as_deref() {
            Some(Value::String(s)) => s.clone(),
            _ => String::new(),
        }
    }
}

/// Reads an MCAP written by quadbench.
pub fn read(path: &Path) -> Result<McapRun, ReadError> {
    let bytes = std::fs::read(path).map_err(|e| ReadError::Io { path: path.to_path_buf(), reason: e.to_string() })?;
    let format = |reason: String| ReadError::Format { path: path.to_path_buf(), reason };
    let mut run = McapRun { finalized: matches!(mcap::Summary::read(&bytes), Ok(Some(_))), ..McapRun::default() };
    for record in mcap::read::LinearReader::new(&bytes).map_err(|e| format(e.to_string()))? {
        match record.map_err(|e| format(e.to_string()))? {
            mcap::records::Record::Metadata(m) if m.name == "quadbench" => run.metadata = m.metadata,
            mcap::records::Record::Metadata(m) if m.name == "quadbench.result" => run.result = m.metadata,
            mcap::records::Record::Attachment { header, data, .. } => {
                run.attachments.insert(header.name, data.into_owned());
            }
            _ => {}
        }
    }
    let mut descriptors: HashMap<u16, MessageDescriptor> = HashMap::new();
    let mut ticks: BTreeMap<u64, TickRecord> = BTreeMap::new();
    let mut event_logs = Vec::new();
    for message in mcap::MessageStream::new(&bytes).map_err(|e| format(e.to_string()))? {
        let message = message.map_err(|e| format(e.to_string()))?;
        let topic = message.channel.topic.as_str();
        *run.message_counts.entry(topic.to_string()).or_default() += 1;
        let Some(schema) = &message.channel.schema else { continue };
        let descriptor = match descriptors.get(&schema.id) {
            Some(d) => d.clone(),
            None => {
                let pool = DescriptorPool::decode(schema.data.as_ref())
                    .map_err(|e| format(format!("schema {}: {e}", schema.name)))?;
                let d = pool
                    .get_message_by_name(&schema.name)
                    .ok_or_else(|| format(format!("schema {} has no message of that name", schema.name)))?;
                descriptors.insert(schema.id, d.clone());
                d
            }
        };
        let msg =
            DynamicMessage::decode(descriptor, message.data.as_ref()).map_err(|e| format(format!("{topic}: {e}")))?;
        let f = Fields(&msg);
        let tick = f.u64("tick");
        match topic {
            topics::REFERENCE | topics::DISTURBANCE | topics::TIMING => {
                read_tick_sample(topic, tick, &f, ticks.entry(tick).or_default());
            }
            topics::STATE | topics::MEASUREMENT | topics::ESTIMATE | topics::COMMAND => {
                read_role_sample(topic, tick, &f, ticks.entry(tick).or_default());
            }
            topics::FIRMWARE => run.firmware.push(firmware_frame(tick, &f)),
            topics::EVENTS => {
                let level = match f.u64("level") {
                    4 | 5 => Level::Error,
                    3 => Level::Warning,
                    _ => Level::Info,
                };
                event_logs.push((message.log_time, level, f.string("name"), f.string("message")));
            }
            _ => {}
        }
    }
    run.ticks = ticks.into_values().collect();
    let period_ns = run.ticks.first().map_or(1, |t| t.tick.period_ns.max(1));
    run.events = event_logs
        .into_iter()
        .map(|(t_ns, level, source, message)| Event { t_ns, tick: t_ns / period_ns, level, source, message })
        .collect();
    Ok(run)
}

/// The clock sample's part of a tick's record (reference, disturbance) and its hop timing, from
/// one message of `topic`.
fn read_tick_sample(topic: &str, tick: u64, f: &Fields<'_>, record: &mut TickRecord) {
    match topic {
        topics::REFERENCE => {
            let t = &mut record.tick;
            t.tick = tick;
            t.t_ns = f.u64("t_ns");
            t.period_ns = f.u64("period_ns");
            t.flags = f.u32("flags");
            t.reference.pos_m = f.array("pos_m");
            t.reference.vel_mps = f.array("vel_mps");
            t.reference.acc_mps2 = f.array("acc_mps2");
            t.reference.jerk_mps3 = f.array("jerk_mps3");
            t.reference.snap_mps4 = f.array("snap_mps4");
            t.reference.yaw_rad = f.f64("yaw_rad");
            t.reference.yaw_rate_rad_s = f.f64("yaw_rate_rad_s");
        }
        topics::DISTURBANCE => {
            let d = &mut record.tick.disturbance;
            d.force_world_n = f.array("force_world_n");
            d.torque_body_nm = f.array("torque_body_nm");
            d.wind_world_mps = f.array("wind_world_mps");
            d.wind_shear_per_s = f.array("wind_shear_per_s");
            d.wind_ref_altitude_m = f.f64("wind_ref_altitude_m");
        }
        topics::TIMING => {
            let ns = |name: &str| (f.f64(name) * 1e3).round() as u64;
            record.timing = HopTiming {
                plant_ns: ns("plant_us"),
                estimator_ns: ns("estimator_us"),
                controller_ns: ns("controller_us"),
                tick_ns: ns("tick_us"),
            };
        }
        _ => {}
    }
}

/// One role's sample of a tick's record, from one message of `topic`.
fn read_role_sample(topic: &str, tick: u64, f: &Fields<'_>, record: &mut TickRecord) {
    match topic {
        topics::STATE => {
            let s = &mut record.state;
            s.tick = tick;
            s.status = f.u32("status");
            s.pos_world_m = f.array("pos_world_m");
            s.vel_world_mps = f.array("vel_world_mps");
            s.euler_rad = f.array("euler_rad");
            s.omega_body_rad_s = f.array("omega_body_rad_s");
            s.acc_world_mps2 = f.array("acc_world_mps2");
            s.applied_thrust_n = f.f64("applied_thrust_n");
            s.applied_torque_nm = f.array("applied_torque_nm");
            s.rotors = f.u32("rotors");
            s.vehicle_flags = f.u32("vehicle_flags");
            s.rotor_speed_rad_s = f.array("rotor_speed_rad_s");
            s.rotor_target_rad_s = f.array("rotor_target_rad_s");
            s.battery_v = f.f64("battery_v");
            s.battery_current_a = f.f64("battery_current_a");
            s.battery_used_mah = f.f64("battery_used_mah");
        }
        topics::MEASUREMENT => {
            let m = &mut record.measurement;
            m.tick = f.u64("source_tick");
            m.status = f.u32("status");
            m.pos_world_m = f.array("pos_world_m");
            m.yaw_rad = f.f64("yaw_rad");
            m.fresh = f.u32("fresh");
            m.gyro_body_rad_s = f.array("gyro_body_rad_s");
            m.accel_body_mps2 = f.array("accel_body_mps2");
            m.stamp_tick = f.u64_array("stamp_tick");
            m.battery_v = f.f64("battery_v");
        }
        topics::ESTIMATE => {
            let e = &mut record.estimate;
            e.tick = tick;
            e.status = f.u32("status");
            e.x_err = f.array("x_err");
            e.y_err = f.array("y_err");
            e.z_err = f.array("z_err");
            e.yaw_err = f.array("yaw_err");
            e.pos_world_m = f.array("pos_world_m");
            e.vel_world_mps = f.array("vel_world_mps");
            e.euler_rad = f.array("euler_rad");
            e.omega_body_rad_s = f.array("omega_body_rad_s");
            e.acc_world_mps2 = f.array("acc_world_mps2");
        }
        topics::COMMAND => {
            let c = &mut record.command;
            c.tick = tick;
            c.status = f.u32("status");
            c.thrust_n = f.f64("thrust_n");
            c.torque_nm = f.array("torque_nm");
            c.raw_thrust_n = f.f64("raw_thrust_n");
            c.raw_torque_nm = f.array("raw_torque_nm");
            c.level = f.u32("level");
            c.rotor_cmd = f.array("rotor_cmd");
            let rc: [f64; lockstep::samples::RC_CHANNELS] = f.array("rc_us");
            c.rc_us = rc.map(|v| v as u16);
            c.fc_flags = f.u32("fc_flags");
        }
        _ => {}
    }
}

/// A firmware's blackbox frame, joined to `tick`.
fn firmware_frame(tick: u64, f: &Fields<'_>) -> trace::FirmwareFrame {
    trace::FirmwareFrame {
        tick,
        time_us: f.u64("time_us"),
        loop_iteration: f.u64("loop_iteration"),
        gyro_dps: f.array("gyro_dps"),
        gyro_unfiltered_dps: f.array("gyro_unfiltered_dps"),
        setpoint_dps: f.array("setpoint_dps"),
        throttle_setpoint: f.f64("throttle_setpoint"),
        pid_p: f.array("pid_p"),
        pid_i: f.array("pid_i"),
        pid_d: f.array("pid_d"),
        pid_f: f.array("pid_f"),
        rc_command: f.array("rc_command"),
        motor: f.array("motor"),
    }
}
