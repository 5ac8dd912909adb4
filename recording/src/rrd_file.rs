//! The `.rrd` file a recording writes: opened at its first tick, so that the layout follows
//! what the components report (a flight controller's tab when the commands say one reports its
//! state), not what a command line was called; and the firmware's own log, once decoded.

use std::path::{Path, PathBuf};

use rerun::TimeColumn;
use trace::{FirmwareFrame, TickRecord};

use super::RrdOut;
use crate::{Event, RecordingConfig, RecordingError};

/// The firmware log's series: `(entity, names, the frame's values)`.
type FrameSeries = (&'static str, [&'static str; 4], fn(&FirmwareFrame) -> [f64; 4]);

const FIRMWARE_SERIES: [FrameSeries; 6] = [
    ("pilot/blackbox/rates/roll", ["gyro (deg/s)", "unfiltered (deg/s)", "setpoint (deg/s)", ""], |f| {
        [f.gyro_dps[0], f.gyro_unfiltered_dps[0], f.setpoint_dps[0], f64::NAN]
    }),
    ("pilot/blackbox/rates/pitch", ["gyro (deg/s)", "unfiltered (deg/s)", "setpoint (deg/s)", ""], |f| {
        [f.gyro_dps[1], f.gyro_unfiltered_dps[1], f.setpoint_dps[1], f64::NAN]
    }),
    ("pilot/blackbox/rates/yaw", ["gyro (deg/s)", "unfiltered (deg/s)", "setpoint (deg/s)", ""], |f| {
        [f.gyro_dps[2], f.gyro_unfiltered_dps[2], f.setpoint_dps[2], f64::NAN]
    }),
    ("pilot/blackbox/pid/roll", ["P", "I", "D", "F"], |f| [f.pid_p[0], f.pid_i[0], f.pid_d[0], f.pid_f[0]]),
    ("pilot/blackbox/pid/pitch", ["P", "I", "D", "F"], |f| [f.pid_p[1], f.pid_i[1], f.pid_d[1], f.pid_f[1]]),
    ("pilot/blackbox/pid/yaw", ["P", "I", "D", "F"], |f| [f.pid_p[2], f.pid_i[2], f.pid_d[2], f.pid_f[2]]),
];

/// A `.rrd` being written: waiting for its first tick, then open.
pub struct RrdFile {
    pending: Option<(PathBuf, RecordingConfig)>,
    out: Option<RrdOut>,
    /// Events before the first tick, logged once the file is open.
    early: Vec<Event>,
    /// The ticks' period, s (a firmware frame is logged at its tick's time).
    period_s: f64,
}

impl RrdFile {
    /// The file, to be opened at the first tick (its folder is checked now: a bad path fails
    /// before the run starts).
    pub fn create(path: &Path, config: &RecordingConfig) -> Result<Self, RecordingError> {
        std::fs::File::create(path)
            .map_err(|e| RecordingError::Io { path: path.to_path_buf(), reason: e.to_string() })?;
        Ok(Self { pending: Some((path.to_path_buf(), config.clone())), out: None, early: Vec::new(), period_s: 0.0 })
    }

    fn open(&mut self, flight_controller: bool) -> Result<&mut RrdOut, RecordingError> {
        if let Some((path, mut config)) = self.pending.take() {
            if let Some(v) = config.vehicle.as_mut() {
                v.flight_controller |= flight_controller;
            }
            let mut out = RrdOut::create(&path, &config)?;
            for e in self.early.drain(..) {
                out.event(&e)?;
            }
            self.out = Some(out);
        }
        self.out.as_mut().ok_or_else(|| RecordingError::Thread("the .rrd writer is gone".into()))
    }

    /// One tick (the first opens the file).
    pub fn tick(&mut self, r: &TickRecord) -> Result<(), RecordingError> {
        self.period_s = r.tick.period_s();
        let reports = r.command.fc_flags & lockstep::samples::fc_flags::REPORTED != 0;
        self.open(reports)?.tick(r)
    }

    /// An event.
    pub fn event(&mut self, e: &Event) -> Result<(), RecordingError> {
        match &mut self.out {
            Some(out) => out.event(e),
            None => {
                self.early.push(e.clone());
                Ok(())
            }
        }
    }

    /// The firmware's own log, each frame at its tick's time, sent column-wise.
    pub fn firmware(&mut self, frames: &[FirmwareFrame]) -> Result<(), RecordingError> {
        let period_s = self.period_s;
        let out = self.open(true)?;
        let times = || {
            [
                TimeColumn::new_duration_secs("sim_time", frames.iter().map(|f| f.tick as f64 * period_s)),
                TimeColumn::new_sequence("tick", frames.iter().map(|f| f.tick as i64)),
            ]
        };
        for (path, names, values) in FIRMWARE_SERIES {
            let width = names.iter().filter(|n| !n.is_empty()).count();
            let rows = frames.iter().flat_map(|f| values(f).into_iter().take(width));
            let err = |e: rerun::RecordingStreamError| out.error(e);
            out.stream()
                .log_static(path, &rerun::SeriesLines::new().with_names(names.into_iter().take(width)))
                .map_err(err)?;
            let columns = rerun::Scalars::new(rows)
                .columns(std::iter::repeat_n(width, frames.len()))
                .map_err(|e| out.error(e))?;
            out.stream().send_columns(path, times(), columns).map_err(|e| out.error(e))?;
        }
        Ok(())
    }

    /// Closes the file (an empty one if no tick came).
    pub fn finish(mut self) -> Result<PathBuf, RecordingError> {
        self.open(false)?;
        match self.out.take() {
            Some(out) => out.finish(),
            None => Err(RecordingError::Thread("the .rrd writer is gone".into())),
        }
    }
}
