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
                read_role_sample(topic, &f, ticks.entry(tick).or_default());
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

/// One role's sample of a tick's record, from one message of `topic`, field by field through
/// its table (`Described::FIELDS`): a field added to a sample is read back with no line here.
fn read_role_sample(topic: &str, f: &Fields<'_>, record: &mut TickRecord) {
    match topic {
        topics::STATE => record.state = sample_of(f, &[]),
        // The message's `tick` is the record's; the sample's own is `source_tick`.
        topics::MEASUREMENT => record.measurement = sample_of(f, &[("tick", "source_tick")]),
        topics::ESTIMATE => record.estimate = sample_of(f, &[]),
        topics::COMMAND => record.command = sample_of(f, &[]),
        _ => {}
    }
}

/// A sample read from its message by its field table: each field from the message's field of
/// the same name (`renamed` maps a sample field to the message's name for it), converted to the
/// field's type; a list shorter than the field gives its first entries (the rotors a vehicle
/// has), the rest zero; a field the message does not carry (`reserved`) stays zero.
fn sample_of<T: lockstep::samples::Sample + lockstep::samples::Described + Default>(
    f: &Fields<'_>,
    renamed: &[(&str, &str)],
) -> T {
    let mut bytes = lockstep::samples::as_bytes(&T::default()).to_vec();
    for field in T::FIELDS {
        // A nested sample (width 0) is not one a role publishes.
        let width = field.scalar_bytes;
        if width == 0 {
            continue;
        }
        let name = renamed.iter().find(|(s, _)| *s == field.name).map_or(field.name, |(_, m)| *m);
        let Some(value) = f.0.get_field_by_name(name) else { continue };
        let values: &[Value] = match value.as_ref() {
            Value::List(items) => items,
            one => std::slice::from_ref(one),
        };
        for (i, v) in values.iter().take(field.size / width).enumerate() {
            let at = field.offset + i * width;
            let out = &mut bytes[at..at + width];
            match (width, field.f64s > 0) {
                (8, true) => out.copy_from_slice(&f64_of(v).to_ne_bytes()),
                (8, false) => out.copy_from_slice(&u64_of(v).to_ne_bytes()),
                (4, _) => out.copy_from_slice(&u32::try_from(u64_of(v)).unwrap_or(u32::MAX).to_ne_bytes()),
                // A stick's microseconds, carried as a number.
                _ => out.copy_from_slice(&(f64_of(v) as u16).to_ne_bytes()),
            }
        }
    }
    lockstep::samples::from_bytes(&bytes).unwrap_or_default()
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
