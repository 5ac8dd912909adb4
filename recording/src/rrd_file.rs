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

/// The layout as the run's first tick shows it: a flight controller's tab when the commands say
/// one reports its state, the Sensors tab when the scenario declares sensors or the plant
/// measures its IMU.
pub(crate) fn shown(config: &mut RecordingConfig, first: &TickRecord) {
    if let Some(v) = config.vehicle.as_mut() {
        v.flight_controller |= first.command.fc_flags & lockstep::samples::fc_flags::REPORTED != 0;
    }
    if config.sensors.is_some_and(|v| !v.shown(first)) {
        config.sensors = None;
    }
}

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

    fn open(&mut self, first: Option<&TickRecord>) -> Result<&mut RrdOut, RecordingError> {
        if let Some((path, mut config)) = self.pending.take() {
            match first {
                Some(first) => shown(&mut config, first),
                // No tick: only what the scenario declares.
                None => config.sensors = config.sensors.filter(|v| v.declared),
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
        self.open(Some(r))?.tick(r)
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
        if let Some((_, config)) = self.pending.as_mut()
            && let Some(v) = config.vehicle.as_mut()
        {
            v.flight_controller = true;
        }
        let out = self.open(None)?;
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
        self.open(None)?;
        match self.out.take() {
            Some(out) => out.finish(),
            None => Err(RecordingError::Thread("the .rrd writer is gone".into())),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{SensorView, VehicleView};
    use lockstep::samples::{fc_flags, fresh};

    #[test]
    fn the_layout_follows_the_declared_sensors_and_what_the_first_tick_reports() {
        let undeclared = SensorView { gravity_mps2: 9.81, declared: false };
        let vehicle = VehicleView {
            positions_m: vec![[0.1, 0.1, 0.0]; 4],
            directions: vec![1.0, -1.0, 1.0, -1.0],
            speed_max_rad_s: 1500.0,
            flight_controller: false,
        };
        let config = RecordingConfig { sensors: Some(undeclared), vehicle: Some(vehicle), ..Default::default() };
        let mut first = TickRecord::default();
        let layout = |first: &TickRecord, config: &RecordingConfig| {
            let mut c = config.clone();
            shown(&mut c, first);
            (c.sensors.is_some(), c.vehicle.is_some_and(|v| v.flight_controller))
        };
        assert_eq!(layout(&first, &config), (false, false), "no sensors declared, none measured, no firmware");
        first.measurement.fresh = fresh::POSITION;
        assert_eq!(layout(&first, &config), (false, false), "a position fix alone is no IMU");
        first.measurement.fresh = fresh::GYRO;
        assert_eq!(layout(&first, &config), (true, false), "a plant that measures its gyro");
        first.command.fc_flags = fc_flags::REPORTED;
        assert_eq!(layout(&first, &config), (true, true), "a flight controller that reports its state");
        let declared = RecordingConfig { sensors: Some(SensorView { declared: true, ..undeclared }), ..config };
        assert!(layout(&TickRecord::default(), &declared).0, "declared sensors show whatever comes");
    }
}
