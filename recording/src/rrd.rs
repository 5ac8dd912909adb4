//! The Rerun writer: timelines `sim_time` and `tick`, a 3D scene, time series sent column-wise,
//! events as a text log, and a default blueprint so the file opens laid out.
//!
//! Entity layout (what the viewer shows):
//! - `world`: Z up; `world/reference` the desired path, `world/trail` the flown path,
//!   `world/vehicle` the body (a box and two rotor arms) with its thrust arrow, `world/wind` the
//!   disturbance force at the vehicle.
//! - `errors/position` (x, y, z in m), `attitude` (roll, pitch, yaw in degrees),
//!   `commands/<channel>` (raw vs applied), `estimator/<axis>/d<n>` (estimate vs truth),
//!   `wind` (force, N), `timing` (hop latencies, µs), `events` (text log).
//! - With rotors ([`crate::VehicleView`]): `world/vehicle/arms` to the rotors' hubs and
//!   `world/vehicle/rotors` their blades, turning at a hundredth of their speed and coloured from
//!   green (idle) to red (top speed); `vehicle/rotors/<i>` each rotor's speed against the speed
//!   its motor is driven toward (rad/s), `vehicle/battery` (V, A), `vehicle/state` (ground
//!   contact 0/1, the allocation's saturation stage 0-3, the battery's limit 0/1).
//! - With a flight controller in the loop: `pilot/sticks` (the RC channels it flew on, µs),
//!   `pilot/firmware` (armed, angle mode, reporting: what the firmware says of itself, 0/1) and
//!   `pilot/motor_outputs` (its four outputs, 0..1); and its own log, once decoded
//!   (`pilot/blackbox/...`: [`RrdFile::firmware`]). The tab comes with a run whose commands say a
//!   flight controller reports its state (`fc_flags`), whatever component flies it.

use std::path::{Path, PathBuf};

use rerun::blueprint::components::{PanelState, PlayState};
use rerun::blueprint::{
    Blueprint, BlueprintPanel, Horizontal, SelectionPanel, Tabs, TextLogView, TimePanel, TimeSeriesView, Vertical,
};
use rerun::{RecordingStream, TimeColumn};
use trace::TickRecord;

use crate::{Event, Level, RecordingConfig, RecordingError};

#[path = "rrd_file.rs"]
mod file;
pub use file::RrdFile;
pub(crate) use file::shown;

/// Rows buffered before a column-wise send.
const FLUSH_ROWS: usize = 4096;
/// Length of a drawn rotor arm, m (display only).
const ARM_LENGTH_M: f32 = 0.25;
/// Drawn length of the thrust arrow per newton, m/N (display only).
const THRUST_ARROW_M_PER_N: f32 = 0.03;
/// The flight volume's margin around the reference path, a fraction of its largest extent.
const VOLUME_MARGIN: f32 = 0.3;
/// Drawn length of the wind arrow per newton, m/N (display only).
const WIND_ARROW_M_PER_N: f32 = 0.1;
/// Drawn blades turn at this fraction of the rotors' speed, so that the spin stays visible
/// between scene frames (display only).
const BLADE_SPIN_FRACTION: f64 = 0.01;
/// A drawn blade's half length, a fraction of the shortest arm (display only).
const BLADE_FRACTION_OF_ARM: f32 = 0.45;

/// Each rotor's series path (rotors are at most [`lockstep::samples::MAX_ROTORS`]).
const ROTOR_SERIES: [&str; lockstep::samples::MAX_ROTORS] = [
    "vehicle/rotors/1",
    "vehicle/rotors/2",
    "vehicle/rotors/3",
    "vehicle/rotors/4",
    "vehicle/rotors/5",
    "vehicle/rotors/6",
    "vehicle/rotors/7",
    "vehicle/rotors/8",
];

/// The vehicle series (runs with [`crate::VehicleView`]): one per rotor, then the battery and
/// the state flags, in the order of [`RrdOut::vehicle_rows`].
fn vehicle_series(rotors: usize, flight_controller: bool) -> Vec<Series> {
    let mut v: Vec<Series> =
        ROTOR_SERIES[..rotors].iter().map(|p| Series::new(p, &["speed (rad/s)", "target (rad/s)"])).collect();
    v.push(Series::new("vehicle/battery", &["voltage (V)", "current (A)"]));
    v.push(Series::new(
        "vehicle/state",
        &[
            "ground contact",
            "saturation stage",
            "battery limited",
            "rotors clamped (speed commands outside the limits)",
        ],
    ));
    if flight_controller {
        v.push(Series::new("pilot/sticks", &["roll (µs)", "pitch (µs)", "throttle (µs)", "yaw (µs)", "AUX1 (µs)"]));
        v.push(Series::new("pilot/firmware", &["armed", "angle mode", "reporting"]));
        v.push(Series::new(
            "pilot/motor_outputs",
            &["front-left (0..1)", "front-right (0..1)", "rear-right (0..1)", "rear-left (0..1)"],
        ));
    }
    v
}

/// One time-series entity: `width` scalars per row, named.
struct Series {
    path: &'static str,
    names: &'static [&'static str],
    values: Vec<f64>,
}

impl Series {
    fn new(path: &'static str, names: &'static [&'static str]) -> Self {
        Self { path, names, values: Vec::with_capacity(FLUSH_ROWS * names.len()) }
    }
}

/// The series logged every tick, in a fixed order (see [`RrdOut::tick`]).
fn all_series() -> Vec<Series> {
    vec![
        Series::new("errors/position", &["x (m)", "y (m)", "z (m)"]),
        Series::new("errors/lateral", &["lateral (m)"]),
        Series::new("attitude", &["roll (deg)", "pitch (deg)", "yaw (deg)"]),
        Series::new("commands/thrust", &["raw (N)", "applied (N)"]),
        Series::new("commands/roll_torque", &["raw (N·m)", "applied (N·m)"]),
        Series::new("commands/pitch_torque", &["raw (N·m)", "applied (N·m)"]),
        Series::new("commands/yaw_torque", &["raw (N·m)", "applied (N·m)"]),
        Series::new("estimator/x/d1", &["estimate (m/s)", "true (m/s)"]),
        Series::new("estimator/x/d2", &["estimate (m/s²)", "true (m/s²)"]),
        Series::new("estimator/x/d3", &["estimate (m/s³)", "true, finite difference (m/s³)"]),
        Series::new("estimator/y/d1", &["estimate (m/s)", "true (m/s)"]),
        Series::new("estimator/y/d2", &["estimate (m/s²)", "true (m/s²)"]),
        Series::new("estimator/y/d3", &["estimate (m/s³)", "true, finite difference (m/s³)"]),
        Series::new("estimator/z/d1", &["estimate (m/s)", "true (m/s)"]),
        Series::new("estimator/yaw/d1", &["estimate (rad/s)", "true (rad/s)"]),
        Series::new("wind", &["x (N)", "y (N)", "z (N)"]),
        Series::new("air", &["x (m/s)", "y (m/s)", "z (m/s)"]),
        Series::new("timing", &["plant (µs)", "estimator (µs)", "controller (µs)", "tick (µs)"]),
    ]
}

/// The sensor series (runs with [`crate::SensorView`]), in the order of [`RrdOut::sensor_rows`].
fn sensor_series() -> Vec<Series> {
    vec![
        Series::new("sensors/position", &["x error (m)", "y error (m)", "z error (m)"]),
        Series::new("sensors/yaw", &["measured (rad)", "true (rad)"]),
        Series::new("sensors/gyro/p", &["p measured (rad/s)", "p true (rad/s)"]),
        Series::new("sensors/gyro/q", &["q measured (rad/s)", "q true (rad/s)"]),
        Series::new("sensors/gyro/r", &["r measured (rad/s)", "r true (rad/s)"]),
        Series::new("sensors/accel/x", &["x measured (m/s²)", "x true specific force (m/s²)"]),
        Series::new("sensors/accel/y", &["y measured (m/s²)", "y true specific force (m/s²)"]),
        Series::new("sensors/accel/z", &["z measured (m/s²)", "z true specific force (m/s²)"]),
        Series::new("estimator/attitude/roll", &["roll estimate (deg)", "roll true (deg)"]),
        Series::new("estimator/attitude/pitch", &["pitch estimate (deg)", "pitch true (deg)"]),
        Series::new("estimator/attitude/yaw", &["yaw estimate (deg)", "yaw true (deg)"]),
        Series::new("estimator/rates/p", &["p estimate (rad/s)", "p true (rad/s)"]),
        Series::new("estimator/rates/q", &["q estimate (rad/s)", "q true (rad/s)"]),
        Series::new("estimator/rates/r", &["r estimate (rad/s)", "r true (rad/s)"]),
    ]
}

/// An open `.rrd`.
pub struct RrdOut {
    path: PathBuf,
    rec: RecordingStream,
    series: Vec<Series>,
    times_s: Vec<f64>,
    ticks: Vec<i64>,
    scene_every: u64,
    trail: Vec<[f32; 3]>,
    previous_acc: Option<[f64; 3]>,
    /// Events logged so far: the `event` timeline, one step per event, so that events at the
    /// same simulated time stay separate rows.
    events: i64,
    /// Rows buffered before a column-wise send.
    flush_rows: usize,
    /// Streaming to a viewer: finishing waits for it only so long.
    live: bool,
    /// The tick of `previous_acc`.
    previous_tick: u64,
    /// The sensors against the truth, when the run has them.
    sensors: Option<(crate::SensorView, Vec<Series>)>,
    /// The rotors, when the vehicle has them: the view, its series, each blade's drawn angle.
    vehicle: Option<(crate::VehicleView, Vec<Series>, Vec<f64>)>,
}

/// How long finishing a live stream waits for the viewer to take what is queued.
const LIVE_FLUSH_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(2);

/// The layout the `.rrd` opens on: the 3D scene the full height of the window (a helix climbs
/// far more than it turns: 20 m against 2 m in `paper-wind-smc`), the time series in tabs and
/// the events under them; on the `sim_time` timeline at real-time speed (a 40 s run plays in
/// 40 s), with the cursor at the end so that every series shows the whole run, and the side
/// panels folded away.
fn blueprint(sensors: bool, vehicle: bool, flight_controller: bool) -> Blueprint {
    let series = |name: &str, origin: &str| TimeSeriesView::new(name).with_origin(origin);
    let mut tabs: Vec<rerun::blueprint::ContainerLike> = vec![
        series("Tracking error", "/errors").into(),
        series("Attitude", "/attitude").into(),
        series("Commands", "/commands").into(),
        series("Estimator", "/estimator").into(),
    ];
    if sensors {
        tabs.push(series("Sensors", "/sensors").into());
    }
    if vehicle {
        tabs.push(
            Vertical::new([
                series("Rotor speeds", "/vehicle/rotors").into(),
                series("Battery", "/vehicle/battery").into(),
                series("Contact and saturation", "/vehicle/state").into(),
            ])
            .with_name("Vehicle")
            .with_row_shares([2.0, 1.0, 1.0])
            .into(),
        );
    }
    if flight_controller {
        tabs.push(
            Vertical::new([
                series("Sticks", "/pilot/sticks").into(),
                series("Firmware", "/pilot/firmware").into(),
                series("Motor outputs", "/pilot/motor_outputs").into(),
                series("Blackbox: gyro and setpoint", "/pilot/blackbox/rates").into(),
                series("Blackbox: PID terms", "/pilot/blackbox/pid").into(),
            ])
            .with_name("Flight controller")
            .with_row_shares([2.0, 1.0, 2.0, 2.0, 2.0])
            .into(),
        );
    }
    tabs.extend([series("Wind", "/wind").into(), series("Timing", "/timing").into()]);
    Blueprint::new(
        Horizontal::new([
            rerun::blueprint::Spatial3DView::new("Vehicle").with_origin("/world").into(),
            Vertical::new([Tabs::new(tabs).into(), TextLogView::new("Events").with_origin("/events").into()])
                .with_row_shares([3.0, 1.0])
                .into(),
        ])
        .with_column_shares([2.0, 3.0]),
    )
    .with_time_panel(
        TimePanel::new()
            .with_timeline("sim_time")
            .with_playback_speed(1.0)
            .with_play_state(PlayState::Following)
            .with_state(PanelState::Collapsed),
    )
    .with_blueprint_panel(BlueprintPanel::new().with_state(PanelState::Collapsed))
    .with_selection_panel(SelectionPanel::new().with_state(PanelState::Collapsed))
}

/// The flight volume's box, translucent grey: it gives the 3D view's camera the whole flight.
pub(crate) fn volume_box(center: [f32; 3], half: [f32; 3]) -> rerun::Boxes3D {
    rerun::Boxes3D::from_centers_and_half_sizes([center], [half])
        .with_colors([rerun::Color::from_unmultiplied_rgba(160, 160, 160, 90)])
        .with_radii([0.01])
}

/// The smallest box around `points`, `(low, high)`.
fn bounds(points: &[[f32; 3]]) -> Option<([f32; 3], [f32; 3])> {
    let first = *points.first()?;
    Some(
        points.iter().fold((first, first), |(lo, hi), p| {
            ([0, 1, 2].map(|i| lo[i].min(p[i])), [0, 1, 2].map(|i| hi[i].max(p[i])))
        }),
    )
}

impl RrdOut {
    /// Creates the file and logs the static scene.
    pub fn create(path: &Path, config: &RecordingConfig) -> Result<Self, RecordingError> {
        let err = |e: String| RecordingError::Rerun { path: path.to_path_buf(), reason: e };
        let rec = rerun::RecordingStreamBuilder::new("quadbench")
            .with_default_blueprint(blueprint(
                config.sensors.is_some(),
                config.vehicle.is_some(),
                config.vehicle.as_ref().is_some_and(|v| v.flight_controller),
            ))
            .save(path)
            .map_err(|e| err(e.to_string()))?;
        let scene_every = if config.scene_every_ticks == 0 { 20 } else { config.scene_every_ticks };
        Self::on(rec, path.to_path_buf(), config, FLUSH_ROWS, scene_every, false)
    }

    /// A live stream to a viewer, `label` naming it in errors: the same entities and layout as
    /// the file, sent `flush_rows` rows at a time, the scene every `scene_every` ticks.
    pub fn live(
        builder: rerun::RecordingStreamBuilder,
        connect: impl FnOnce(rerun::RecordingStreamBuilder) -> rerun::RecordingStreamResult<RecordingStream>,
        label: &str,
        config: &RecordingConfig,
        flush_rows: usize,
        scene_every: u64,
    ) -> Result<Self, RecordingError> {
        let rec = connect(builder.with_default_blueprint(blueprint(
            config.sensors.is_some(),
            config.vehicle.is_some(),
            config.vehicle.as_ref().is_some_and(|v| v.flight_controller),
        )))
        .map_err(|e| RecordingError::Rerun { path: label.into(), reason: e.to_string() })?;
        Self::on(rec, label.into(), config, flush_rows, scene_every, true)
    }

    fn on(
        rec: RecordingStream,
        path: PathBuf,
        config: &RecordingConfig,
        flush_rows: usize,
        scene_every: u64,
        live: bool,
    ) -> Result<Self, RecordingError> {
        rec.set_log_time_enabled(false);
        let out = Self {
            path,
            rec,
            series: all_series(),
            times_s: Vec::with_capacity(flush_rows),
            ticks: Vec::with_capacity(flush_rows),
            scene_every: scene_every.max(1),
            trail: Vec::new(),
            previous_acc: None,
            events: 0,
            flush_rows: flush_rows.max(1),
            live,
            previous_tick: 0,
            sensors: config.sensors.map(|v| (v, sensor_series())),
            vehicle: config.vehicle.clone().map(|v| {
                let n = v.positions_m.len().min(lockstep::samples::MAX_ROTORS);
                let series = vehicle_series(n, v.flight_controller);
                (v, series, vec![0.0; n])
            }),
        };
        out.static_scene(config).map_err(|e| out.error(e))?;
        Ok(out)
    }

    fn static_scene(&self, config: &RecordingConfig) -> rerun::RecordingStreamResult<()> {
        let rec = &self.rec;
        rec.log_static("world", &rerun::ViewCoordinates::RIGHT_HAND_Z_UP())?;
        let path: Vec<[f32; 3]> = config.reference_path.iter().map(|p| p.map(|v| v as f32)).collect();
        let volume = bounds(&path);
        rec.log_static(
            "world/reference",
            &rerun::LineStrips3D::new([path]).with_colors([rerun::Color::from_rgb(80, 160, 255)]),
        )?;
        // The flight volume: the reference path's box, with a margin. It also gives the 3D
        // view's automatic camera (which no blueprint API sets in 0.36) the whole flight to frame,
        // with room for the vehicle's excursions and the start offset.
        if let Some((lo, hi)) = volume {
            let pad = (0..3).map(|i| hi[i] - lo[i]).fold(0.0f32, f32::max) * VOLUME_MARGIN;
            let center = [0, 1, 2].map(|i| 0.5 * (lo[i] + hi[i]));
            let half = [0, 1, 2].map(|i| 0.5 * (hi[i] - lo[i]) + pad);
            rec.log_static("world/volume", &volume_box(center, half))?;
        }
        rec.log_static(
            "world/vehicle/body",
            &rerun::Boxes3D::from_half_sizes([(0.06, 0.06, 0.02)]).with_colors([rerun::Color::from_rgb(230, 230, 230)]),
        )?;
        let a = ARM_LENGTH_M;
        let arms = match &self.vehicle {
            // The real geometry: an arm from the centre to each hub.
            Some((v, _, _)) => rerun::LineStrips3D::new(
                v.positions_m.iter().map(|p| [[0.0, 0.0, 0.0], p.map(|c| c as f32)]).collect::<Vec<_>>(),
            ),
            None => rerun::LineStrips3D::new([[[-a, 0.0, 0.0], [a, 0.0, 0.0]], [[0.0, -a, 0.0], [0.0, a, 0.0]]]),
        };
        rec.log_static("world/vehicle/arms", &arms.with_colors([rerun::Color::from_rgb(255, 140, 0)]))?;
        let vehicle_series = self.vehicle.iter().flat_map(|(_, s, _)| s);
        for s in self.series.iter().chain(self.sensors.iter().flat_map(|(_, s)| s)).chain(vehicle_series) {
            rec.log_static(s.path, &rerun::SeriesLines::new().with_names(s.names.iter().copied()))?;
        }
        Ok(())
    }

    /// Buffers the time series of one tick; logs the 3D scene every `scene_every_ticks`.
    pub fn tick(&mut self, r: &TickRecord) -> Result<(), RecordingError> {
        let (s, t, e, c) = (&r.state, &r.tick, &r.estimate, &r.command);
        let reference = &t.reference;
        let err = [0, 1, 2].map(|i| s.pos_world_m[i] - reference.pos_m[i]);
        let vel_err = [0, 1, 2].map(|i| s.vel_world_mps[i] - reference.vel_mps[i]);
        let acc_err = [0, 1, 2].map(|i| s.acc_world_mps2[i] - reference.acc_mps2[i]);
        let period_s = t.period_s();
        // The plant reports no jerk: a backward difference of its acceleration stands in (over
        // the ticks since the last row: one in the file, more in a decimated live stream).
        let span_s = period_s * t.tick.saturating_sub(self.previous_tick).max(1) as f64;
        let jerk_err = match self.previous_acc {
            Some(prev) => [0, 1, 2].map(|i| (s.acc_world_mps2[i] - prev[i]) / span_s - reference.jerk_mps3[i]),
            None => [f64::NAN; 3],
        };
        self.previous_acc = Some(s.acc_world_mps2);
        self.previous_tick = t.tick;
        let yaw_rate = s.omega_body_rad_s[2]; // ψ̇ ≈ r near level flight; display only
        let us = |ns: u64| ns as f64 * 1e-3;
        let rows: [&[f64]; 18] = [
            &err,
            &[err[0].hypot(err[1])],
            &s.euler_rad.map(f64::to_degrees),
            &[c.raw_thrust_n, c.thrust_n],
            &[c.raw_torque_nm[0], c.torque_nm[0]],
            &[c.raw_torque_nm[1], c.torque_nm[1]],
            &[c.raw_torque_nm[2], c.torque_nm[2]],
            &[e.x_err[1], vel_err[0]],
            &[e.x_err[2], acc_err[0]],
            &[e.x_err[3], jerk_err[0]],
            &[e.y_err[1], vel_err[1]],
            &[e.y_err[2], acc_err[1]],
            &[e.y_err[3], jerk_err[1]],
            &[e.z_err[1], vel_err[2]],
            &[e.yaw_err[1], yaw_rate - reference.yaw_rate_rad_s],
            &t.disturbance.force_world_n,
            &t.disturbance.wind_world_mps,
            &[us(r.timing.plant_ns), us(r.timing.estimator_ns), us(r.timing.controller_ns), us(r.timing.tick_ns)],
        ];
        for (series, row) in self.series.iter_mut().zip(rows) {
            series.values.extend_from_slice(row);
        }
        if let Some((view, series)) = &mut self.sensors {
            for (series, row) in series.iter_mut().zip(Self::sensor_rows(view, r)) {
                series.values.extend_from_slice(&row[..series.names.len()]);
            }
        }
        if let Some((_, series, blades)) = &mut self.vehicle {
            let n = blades.len();
            for (series, row) in series.iter_mut().zip(Self::vehicle_rows(r, n)) {
                series.values.extend_from_slice(&row[..series.names.len()]);
            }
            for (i, angle) in blades.iter_mut().enumerate() {
                *angle += BLADE_SPIN_FRACTION * s.rotor_speed_rad_s[i] * period_s;
            }
        }
        self.times_s.push(t.t_s());
        self.ticks.push(t.tick as i64);
        let pos = s.pos_world_m.map(|v| v as f32);
        if t.tick.is_multiple_of(self.scene_every) {
            self.trail.push(pos);
            self.scene(r, pos).map_err(|e| self.error(e))?;
        }
        if self.ticks.len() >= self.flush_rows {
            self.flush()?;
        }
        Ok(())
    }

    /// Each sensor's held reading against the truth it measures, and the estimated attitude and
    /// rates against the true ones (zeros from an estimator without a full state).
    fn sensor_rows(view: &crate::SensorView, r: &TickRecord) -> [[f64; 3]; 14] {
        let (s, m, e) = (&r.state, &r.measurement, &r.estimate);
        let rot = airframe::frames::world_from_body(&nalgebra::Vector3::from(s.euler_rad));
        let acc = nalgebra::Vector3::from(s.acc_world_mps2) + nalgebra::Vector3::new(0.0, 0.0, view.gravity_mps2);
        let specific = rot.transpose() * acc;
        // The position as the consumer holds it against where the vehicle is now: noise, bias,
        // the sensor's latency and its rate all show. The others: (measured or estimated, true).
        // Until the sensor has delivered its first reading there is nothing to compare.
        let none_yet =
            !m.is_fresh(lockstep::samples::fresh::POSITION) && m.stamp_tick[0] == 0 && m.pos_world_m == [0.0; 3];
        let p = [0, 1, 2].map(|i| if none_yet { f64::NAN } else { m.pos_world_m[i] - s.pos_world_m[i] });
        let pair = |a: f64, b: f64| [a, b, 0.0];
        let g = |i: usize| pair(m.gyro_body_rad_s[i], s.omega_body_rad_s[i]);
        let a = |i: usize| pair(m.accel_body_mps2[i], specific[i]);
        let att = |i: usize| pair(e.euler_rad[i].to_degrees(), s.euler_rad[i].to_degrees());
        let w = |i: usize| pair(e.omega_body_rad_s[i], s.omega_body_rad_s[i]);
        let yaw = pair(m.yaw_rad, s.euler_rad[2]);
        [p, yaw, g(0), g(1), g(2), a(0), a(1), a(2), att(0), att(1), att(2), w(0), w(1), w(2)]
    }

    /// Each rotor's (speed, target), then the battery's (voltage, current), then (contact,
    /// saturation stage, battery limited, how many rotors' commands were clamped).
    fn vehicle_rows(r: &TickRecord, rotors: usize) -> impl Iterator<Item = [f64; 5]> {
        use lockstep::samples::{fc_flags as fc, vehicle_flags as f};
        let (s, c) = (r.state, r.command);
        let flag = |bit: u32| f64::from(u8::from(s.vehicle_flags & bit != 0));
        let fc_flag = |bit: u32| f64::from(u8::from(c.fc_flags & bit != 0));
        let stage = flag(f::SATURATED_YAW) + flag(f::SATURATED_ROLL_PITCH) + flag(f::SATURATED_THRUST);
        let clamped =
            (0..lockstep::samples::MAX_ROTORS).filter(|i| s.vehicle_flags & f::clamped(*i) != 0).count() as f64;
        let per_rotor = (0..rotors).map(move |i| [s.rotor_speed_rad_s[i], s.rotor_target_rad_s[i], 0.0, 0.0, 0.0]);
        let rc = c.rc_us.map(f64::from);
        let u = c.rotor_cmd;
        // Taken only as far as each series is wide (the pilot's only with a flight controller).
        per_rotor.chain([
            [s.battery_v, s.battery_current_a, 0.0, 0.0, 0.0],
            [flag(f::GROUND_CONTACT), stage, flag(f::BATTERY_LIMITED), clamped, 0.0],
            [rc[0], rc[1], rc[2], rc[3], rc[4]],
            [fc_flag(fc::ARMED), fc_flag(fc::LEVELLING), fc_flag(fc::REPORTED), 0.0, 0.0],
            [u[0], u[1], u[2], u[3], 0.0],
        ])
    }

    /// The stream, for the firmware's log ([`RrdFile::firmware`]).
    fn stream(&self) -> &RecordingStream {
        &self.rec
    }

    fn error(&self, e: impl ToString) -> RecordingError {
        RecordingError::Rerun { path: self.path.clone(), reason: e.to_string() }
    }

    fn scene(&self, r: &TickRecord, pos: [f32; 3]) -> rerun::RecordingStreamResult<()> {
        let rec = &self.rec;
        rec.set_duration_secs("sim_time", r.tick.t_s());
        rec.set_time_sequence("tick", r.tick.tick as i64);
        let q = crate::messages::quaternion_xyzw(r.state.euler_rad).map(|v| v as f32);
        rec.log("world/vehicle", &rerun::Transform3D::from_translation_rotation(pos, rerun::Quaternion::from_xyzw(q)))?;
        rec.log(
            "world/vehicle/thrust",
            &rerun::Arrows3D::from_vectors([[0.0, 0.0, r.state.applied_thrust_n as f32 * THRUST_ARROW_M_PER_N]])
                .with_colors([rerun::Color::from_rgb(255, 60, 60)]),
        )?;
        if let Some((v, _, blades)) = &self.vehicle {
            self.blades(v, blades, r)?;
        }
        let f = r.tick.disturbance.force_world_n.map(|v| v as f32 * WIND_ARROW_M_PER_N);
        rec.log(
            "world/wind",
            &rerun::Arrows3D::from_vectors([f])
                .with_origins([pos])
                .with_colors([rerun::Color::from_rgb(120, 220, 120)]),
        )?;
        Ok(())
    }

    /// Each rotor's blade at its hub, at its drawn angle (turning the way the rotor spins),
    /// green at rest to red at the top speed.
    fn blades(&self, v: &crate::VehicleView, angles: &[f64], r: &TickRecord) -> rerun::RecordingStreamResult<()> {
        let arm = v.positions_m.iter().map(|p| p[0].hypot(p[1]) as f32).fold(f32::INFINITY, f32::min);
        let half = BLADE_FRACTION_OF_ARM * if arm.is_finite() { arm } else { ARM_LENGTH_M };
        let mut strips = Vec::with_capacity(angles.len());
        let mut colors = Vec::with_capacity(angles.len());
        for (i, angle) in angles.iter().enumerate() {
            let a = (v.directions[i] * angle) as f32;
            let (sa, ca) = a.sin_cos();
            let hub = v.positions_m[i].map(|c| c as f32);
            let tip = [half * ca, half * sa, 0.0];
            strips.push([[hub[0] - tip[0], hub[1] - tip[1], hub[2]], [hub[0] + tip[0], hub[1] + tip[1], hub[2]]]);
            let level = (r.state.rotor_speed_rad_s[i] / v.speed_max_rad_s.max(f64::MIN_POSITIVE)).clamp(0.0, 1.0);
            colors.push(rerun::Color::from_rgb((255.0 * level) as u8, (255.0 * (1.0 - level)) as u8, 40));
        }
        self.rec.log("world/vehicle/rotors", &rerun::LineStrips3D::new(strips).with_colors(colors).with_radii([0.006]))
    }

    /// Sends the buffered rows now.
    pub fn flush(&mut self) -> Result<(), RecordingError> {
        if self.ticks.is_empty() {
            return Ok(());
        }
        let rows = self.ticks.len();
        let vehicle = self.vehicle.iter_mut().flat_map(|(_, s, _)| s.iter_mut());
        for s in self.series.iter_mut().chain(self.sensors.iter_mut().flat_map(|(_, s)| s.iter_mut())).chain(vehicle) {
            let width = s.names.len();
            let times = [
                TimeColumn::new_duration_secs("sim_time", self.times_s.iter().copied()),
                TimeColumn::new_sequence("tick", self.ticks.iter().copied()),
            ];
            let columns = rerun::Scalars::new(s.values.drain(..))
                .columns(std::iter::repeat_n(width, rows))
                .map_err(|e| RecordingError::Rerun { path: self.path.clone(), reason: e.to_string() })?;
            self.rec
                .send_columns(s.path, times, columns)
                .map_err(|e| RecordingError::Rerun { path: self.path.clone(), reason: e.to_string() })?;
        }
        self.times_s.clear();
        self.ticks.clear();
        Ok(())
    }

    /// Logs an event as a text log line at its simulated time.
    pub fn event(&mut self, e: &Event) -> Result<(), RecordingError> {
        let level = match e.level {
            Level::Info => rerun::TextLogLevel::INFO,
            Level::Warning => rerun::TextLogLevel::WARN,
            Level::Error => rerun::TextLogLevel::ERROR,
        };
        self.rec.set_duration_secs("sim_time", e.t_ns as f64 * 1e-9);
        self.rec.set_time_sequence("tick", e.tick as i64);
        self.rec.set_time_sequence("event", self.events);
        self.events += 1;
        self.rec
            .log("events", &rerun::TextLog::new(format!("[{}] {}", e.source, e.message)).with_level(level))
            .map_err(|err| self.error(err))?;
        self.rec.disable_timeline("event");
        Ok(())
    }

    /// Sends what is buffered, the flown trail, and closes the file with its footer.
    pub fn finish(mut self) -> Result<PathBuf, RecordingError> {
        self.flush()?;
        let trail = std::mem::take(&mut self.trail);
        self.rec
            .log_static(
                "world/trail",
                &rerun::LineStrips3D::new([trail]).with_colors([rerun::Color::from_rgb(255, 220, 0)]),
            )
            .map_err(|e| self.error(e))?;
        if self.live {
            // A viewer that went away must not hold the run: what it did not take is dropped.
            let _ = self.rec.flush_with_timeout(LIVE_FLUSH_TIMEOUT);
        } else {
            self.rec.flush_blocking().map_err(|e| self.error(e))?;
        }
        let path = self.path.clone();
        // Dropping the stream closes the file sink, which writes the footer.
        drop(self.rec);
        Ok(path)
    }
}
