use super::*;
use lockstep::View;
use lockstep::samples::TickSample;

/// A known flight: a level circle of radius 1 m at 0.5 rad/s, yawing slowly, with the
/// attitude that produces its acceleration (so the IMU's readings are consistent).
struct Flight {
    g: f64,
}

struct Truth {
    p: Vector3<f64>,
    v: Vector3<f64>,
    r: Matrix3<f64>,
    omega: Vector3<f64>,
    f: Vector3<f64>,
    euler: Vector3<f64>,
}

impl Flight {
    fn at(&self, t: f64) -> Truth {
        let w = 0.5;
        let p = Vector3::new((w * t).cos(), (w * t).sin(), 0.2 * t);
        let v = Vector3::new(-w * (w * t).sin(), w * (w * t).cos(), 0.2);
        let a = Vector3::new(-w * w * (w * t).cos(), -w * w * (w * t).sin(), 0.0);
        let attitude = |t: f64| {
            let a = Vector3::new(-w * w * (w * t).cos(), -w * w * (w * t).sin(), 0.0);
            let thrust = a + Vector3::new(0.0, 0.0, self.g);
            let yaw = 0.1 * t;
            // Body z along the thrust, yaw as given.
            let z = thrust.normalize();
            let x_c = Vector3::new(yaw.cos(), yaw.sin(), 0.0);
            let y = z.cross(&x_c).normalize();
            let x = y.cross(&z);
            Matrix3::from_columns(&[x, y, z])
        };
        let r = attitude(t);
        let h = 1e-5;
        let dr = (attitude(t + h) - attitude(t - h)) / (2.0 * h);
        let wx = r.transpose() * dr; // [ω]×
        let omega = Vector3::new(wx[(2, 1)], wx[(0, 2)], wx[(1, 0)]);
        let f = r.transpose() * (a + Vector3::new(0.0, 0.0, self.g));
        let rot = nalgebra::Rotation3::from_matrix_unchecked(r);
        let (phi, theta, psi) = rot.euler_angles();
        Truth { p, v, r, omega, f, euler: Vector3::new(phi, theta, psi) }
    }
}

/// Flies the filter over `seconds` with the given sensors; returns the worst errors after
/// `settle_s`: position m, velocity m/s, attitude rad, acceleration m/s².
fn fly(period_ticks: u64, latency_ticks: u64, pos_std: [f64; 3], params: &EkfParams, seconds: f64) -> [f64; 4] {
    let flight = Flight { g: 9.81 };
    let noise = lockstep::random::Stream::new(5, 1);
    let (bias_g, bias_a) = (Vector3::new(0.01, -0.01, 0.01), Vector3::new(0.05, 0.05, -0.05));
    let mut ekf = Ekf::new(params);
    let mut worst = [0.0f64; 4];
    let ticks = (seconds * 1000.0) as u64;
    for k in 0..ticks {
        let t = k as f64 * 1e-3;
        let truth = flight.at(t);
        let n = |lane: u64, s: f64| s * noise.normal(k, lane);
        let mut m = MeasurementSample { tick: k, fresh: fresh::GYRO | fresh::ACCEL, ..Default::default() };
        m.gyro_body_rad_s = (truth.omega + bias_g + Vector3::new(n(0, 0.005), n(1, 0.005), n(2, 0.005))).into();
        m.accel_body_mps2 = (truth.f + bias_a + Vector3::new(n(3, 0.05), n(4, 0.05), n(5, 0.05))).into();
        m.stamp_tick[2] = k;
        m.stamp_tick[3] = k;
        if k >= latency_ticks && (k - latency_ticks).is_multiple_of(period_ticks) {
            let s = k - latency_ticks;
            let then = flight.at(s as f64 * 1e-3);
            m.fresh |= fresh::POSITION | fresh::YAW;
            m.pos_world_m = [0, 1, 2].map(|i| then.p[i] + pos_std[i] * noise.normal(s, 10 + i as u64));
            m.yaw_rad = then.euler.z + 0.01 * noise.normal(s, 13);
            m.stamp_tick[0] = s;
            m.stamp_tick[1] = s;
        }
        let tick = EstimatorTick::from_wire(&TickSample { tick: k, period_ns: 1_000_000, ..Default::default() });
        let e = ekf.tick(&tick, &m);
        if t >= seconds - 10.0 {
            let est_r = nalgebra::Rotation3::from_euler_angles(e.euler_rad[0], e.euler_rad[1], e.euler_rad[2]);
            let attitude = (est_r.inverse() * nalgebra::Rotation3::from_matrix_unchecked(truth.r)).angle();
            let a = truth.r * truth.f - Vector3::new(0.0, 0.0, 9.81);
            let errs = [
                (Vector3::from(e.pos_world_m) - truth.p).norm(),
                (Vector3::from(e.vel_world_mps) - truth.v).norm(),
                attitude,
                (Vector3::from(e.acc_world_mps2) - a).norm(),
            ];
            for i in 0..4 {
                worst[i] = worst[i].max(errs[i]);
            }
        }
    }
    worst
}

#[test]
fn motion_capture_with_biased_imu_tracks_position_velocity_attitude_and_acceleration() {
    // mocap-wind's sensors: 200 Hz, 1 mm, 5 ms late; IMU biased on every axis.
    let [p, v, att, acc] = fly(5, 5, [1e-3; 3], &EkfParams::default(), 30.0);
    eprintln!("mocap: worst position {p} m, velocity {v} m/s, attitude {att} rad, acceleration {acc} m/s²");
    // Bounds (worst over the last 10 s): 3 mm, 2 cm/s, 20 mrad (the tilt the horizontal
    // accelerometer bias hides, |b_a|/g ≈ 7 mrad, plus noise), 0.3 m/s² (the acceleration is the reading, rotated: its
    // error is the accelerometer's noise, whose 3-axis norm peaks near 5 σ = 0.25 over
    // 10 000 samples).
    assert!(p < 3e-3, "position {p}");
    assert!(v < 0.02, "velocity {v}");
    assert!(att < 0.02, "attitude {att}");
    assert!(acc < 0.3, "acceleration {acc}");
}

#[test]
fn gnss_late_and_slow_still_converges_because_late_readings_are_replayed() {
    let params = EkfParams { position_noise_std_m: [0.02, 0.02, 0.05], ..Default::default() };
    // 10 Hz, 100 ms late, 2 cm / 5 cm.
    let [p, v, att, acc] = fly(100, 100, [0.02, 0.02, 0.05], &params, 40.0);
    eprintln!("gnss: worst position {p} m, velocity {v} m/s, attitude {att} rad, acceleration {acc} m/s²");
    assert!(p < 0.05, "position {p}");
    assert!(v < 0.05, "velocity {v}");
    assert!(att < 0.03, "attitude {att}");
    // Without the replay (history too short for 100 ms), the late readings are dropped
    // and the filter drifts away on the biased IMU.
    let short = EkfParams { history_ticks: 50, ..params };
    let [p_short, ..] = fly(100, 100, [0.02, 0.02, 0.05], &short, 40.0);
    assert!(p_short > 1.0, "without the readings, position error {p_short}");
}

#[test]
fn a_held_reading_is_applied_once_and_errors_are_refused_by_key() {
    let mut ekf = Ekf::new(&EkfParams::default());
    let tick = |k| EstimatorTick::from_wire(&TickSample { tick: k, period_ns: 1_000_000, ..Default::default() });
    let mut m = MeasurementSample { fresh: fresh::POSITION, pos_world_m: [1.0, 0.0, 0.0], ..Default::default() };
    ekf.tick(&tick(0), &m);
    m.pos_world_m = [2.0, 0.0, 0.0];
    m.tick = 1;
    m.stamp_tick[0] = 0; // the same reading again (a held link), now with other values
    let e = ekf.tick(&tick(1), &m);
    assert!((e.pos_world_m[0] - 1.0).abs() < 1e-3, "{:?}", e.pos_world_m);
    assert_eq!(e.status & status::FULL_STATE, status::FULL_STATE);
    let bad = EkfParams { yaw_noise_std_rad: 0.0, ..Default::default() };
    assert_eq!(bad.validate().expect_err("refused").field, "yaw_noise_std_rad");
}
#[test]
fn the_estimate_is_full_state_only_from_its_first_position_fix_or_a_declared_start() {
    let tick = |k| EstimatorTick::from_wire(&TickSample { tick: k, period_ns: 1_000_000, ..Default::default() });
    let imu_only = |k| MeasurementSample { tick: k, fresh: fresh::GYRO | fresh::ACCEL, ..Default::default() };
    // The vehicle 1 m out; its first fix comes at tick 5 (a slow, late sensor).
    let mut ekf = Ekf::new(&EkfParams::default());
    for k in 0..5 {
        let e = ekf.tick(&tick(k), &imu_only(k));
        assert_eq!(e.status & status::FULL_STATE, 0, "tick {k}: nothing is known yet");
        assert_eq!(e.pos_world_m, [0.0; 3]);
    }
    let mut fix = imu_only(5);
    fix.fresh |= fresh::POSITION;
    fix.pos_world_m = [1.0, 0.0, 0.5];
    fix.stamp_tick[0] = 5;
    let e = ekf.tick(&tick(5), &fix);
    assert_eq!(e.status & status::FULL_STATE, status::FULL_STATE);
    assert_eq!(e.pos_world_m, [1.0, 0.0, 0.5], "it starts where the fix says, not at the origin");
    // Declared: valid from the first tick, where it was declared.
    let declared = EkfParams { initial_pos_world_m: Some([1.0, 0.0, 0.5]), ..Default::default() };
    let e = Ekf::new(&declared).tick(&tick(0), &imu_only(0));
    assert_eq!(e.status & status::FULL_STATE, status::FULL_STATE);
    assert_eq!(e.pos_world_m, [1.0, 0.0, 0.5]);
    let yaw_alone = EkfParams { initial_yaw_rad: Some(0.5), ..Default::default() };
    assert_eq!(yaw_alone.validate().expect_err("refused").field, "initial_yaw_rad");
    let far = EkfParams { initial_pos_world_m: Some([0.0, f64::NAN, 0.0]), ..Default::default() };
    assert_eq!(far.validate().expect_err("refused").field, "initial_pos_world_m[1]");
}
