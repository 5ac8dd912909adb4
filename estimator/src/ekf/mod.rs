//! A full-state estimator: an error-state extended Kalman filter that fuses the IMU with the
//! position and yaw sensors (`estimator.kind = "ekf"`).
//!
//! Why an EKF and not a complementary filter: the law needs the acceleration and the attitude
//! consistent with each other to a few mrad while the gyroscope carries a bias that tilts an
//! integrated attitude by 0.01 rad/s, and a complementary filter has no way to learn that bias
//! from position alone (its correction gains are fixed, so the bias becomes a standing tilt error
//! of `b/k`); the EKF estimates both biases as states, and its gains follow the sensors' rates:
//! the same filter runs on 200 Hz motion capture and on 10 Hz GNSS.
//!
//! - **Nominal state**: position `p`, velocity `v` (world), attitude `q` (body to world), the
//!   gyroscope's bias `b_g` and the accelerometer's `b_a`. Propagated every tick by the IMU's
//!   latest reading (strapdown: `ṗ = v`, `v̇ = R (f − b_a) − g e₃`, `q̇ = q ⊗ (ω − b_g)/2`).
//! - **Error state** (15): `δp, δv, δθ, δb_g, δb_a`, with the attitude error in the world frame
//!   (`R = exp([δθ]×) R̂`): `δv̇ = −[R̂ f]× δθ − R̂ δb_a`, `δθ̇ = −R̂ δb_g`, the biases random
//!   walks. Discretized as `Φ = I + F T` at the tick rate, `Q` from the IMU's per-sample noise
//!   (`(σ T)²` on the velocity and the angle) and the biases' walks.
//! - **Updates**: position (`H = [I 0 0 0 0]`) and yaw (`∂ψ/∂δθ = (tan θ cos ψ, tan θ sin ψ, 1)`
//!   for a world-frame error of a yaw-pitch-roll attitude).
//! - **Latency**: every reading carries the tick it was sampled at. The filter keeps its state,
//!   covariance and the IMU reading of each of the last `history_ticks` ticks; a reading of tick
//!   `s < k` is applied at `s`, from the state there, and the ticks `s+1..=k` are propagated
//!   again (with any other reading filed at them): the estimate at `k` is what a filter that had
//!   the reading on time would hold.
//!
//! Tilt and the accelerometer's horizontal bias are not separable while the vehicle hovers (both
//! shift `R̂ (f − b_a)` the same way); the filter's covariance carries that, and what the
//! controller uses, the acceleration, is observable: it is pinned by the positions.

use lockstep::EstimatorTick;
use lockstep::frames::{self, wrap_pi};
use lockstep::samples::{EstimateSample, MeasurementSample, fresh, status};
use nalgebra::{Matrix3, SMatrix, SVector, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// 15 × 15.
type Cov = SMatrix<f64, 15, 15>;

/// The filter's noise model and start.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EkfParams {
    /// The gyroscope's white noise per sample, rad/s. Default 0.005 (the `mems-gyro` preset).
    pub gyro_noise_std_rad_s: f64,
    /// The accelerometer's white noise per sample, m/s². Default 0.05 (`mems-accel`).
    pub accel_noise_std_mps2: f64,
    /// The gyroscope bias's random walk, rad/s/√s. Default 1e-4.
    pub gyro_bias_walk_rad_s_per_sqrt_s: f64,
    /// The accelerometer bias's random walk, m/s²/√s. Default 1e-3.
    pub accel_bias_walk_mps2_per_sqrt_s: f64,
    /// The position sensor's noise per axis, m. Default 1 mm (`mocap`).
    pub position_noise_std_m: [f64; 3],
    /// The yaw sensor's noise, rad. Default 0.01 (`mocap-yaw`).
    pub yaw_noise_std_rad: f64,
    /// Standard deviations at the start: position m, velocity m/s, tilt rad, yaw rad, gyroscope
    /// bias rad/s, accelerometer bias m/s². Default (0.5, 0.5, 0.05, 0.1, 0.02, 0.1).
    pub initial_std: [f64; 6],
    /// How far back (ticks) a late reading is still applied; later ones are dropped. Default 256.
    pub history_ticks: u32,
    /// `g`, m/s². Default 9.81.
    pub gravity_mps2: f64,
    /// Where the vehicle is known to start, world frame, m (placed on a pad, say). Declared, the
    /// filter starts from it at its first tick and its estimate is valid at once; undeclared,
    /// it starts at its first position fix and says nothing of the state before it.
    pub initial_pos_world_m: Option<[f64; 3]>,
    /// The heading it is known to start at, rad (with `initial_pos_world_m`; default: the yaw
    /// sensor's first reading, else 0).
    pub initial_yaw_rad: Option<f64>,
}

impl Default for EkfParams {
    fn default() -> Self {
        Self {
            gyro_noise_std_rad_s: 0.005,
            accel_noise_std_mps2: 0.05,
            gyro_bias_walk_rad_s_per_sqrt_s: 1e-4,
            accel_bias_walk_mps2_per_sqrt_s: 1e-3,
            position_noise_std_m: [1e-3; 3],
            yaw_noise_std_rad: 0.01,
            initial_std: [0.5, 0.5, 0.05, 0.1, 0.02, 0.1],
            history_ticks: 256,
            gravity_mps2: 9.81,
            initial_pos_world_m: None,
            initial_yaw_rad: None,
        }
    }
}

/// Why an EKF configuration is refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("estimator.ekf.{field}: {reason}")]
pub struct EkfError {
    /// The key under `[estimator.ekf]`, with its index for an array (`initial_std[2]`).
    pub field: String,
    /// What is wrong.
    pub reason: String,
}

/// The smallest standard deviation the filter accepts: below it a variance underflows (its
/// square is 1e-24), and a filter that sure of anything stops listening to its sensors.
const STD_MIN: f64 = 1e-12;

impl EkfParams {
    /// Every noise positive (a zero would make the filter claim certainty it does not have) and
    /// no larger than anything a sensor on a vehicle could mean: the variances must stay finite
    /// through the covariance's products, which a 1e300 does not.
    pub fn validate(&self) -> Result<(), EkfError> {
        let within = |field: String, v: f64, max: f64| {
            if v.is_finite() && (STD_MIN..=max).contains(&v) {
                Ok(())
            } else {
                Err(EkfError { field, reason: format!("must lie in [{STD_MIN:e}, {max}], got {v}") })
            }
        };
        let one = |field: &str, v: f64, max: f64| within(field.to_string(), v, max);
        one("gyro_noise_std_rad_s", self.gyro_noise_std_rad_s, 10.0)?;
        one("accel_noise_std_mps2", self.accel_noise_std_mps2, 100.0)?;
        one("gyro_bias_walk_rad_s_per_sqrt_s", self.gyro_bias_walk_rad_s_per_sqrt_s, 1.0)?;
        one("accel_bias_walk_mps2_per_sqrt_s", self.accel_bias_walk_mps2_per_sqrt_s, 10.0)?;
        for (i, v) in self.position_noise_std_m.iter().enumerate() {
            within(format!("position_noise_std_m[{i}]"), *v, 1e3)?;
        }
        one("yaw_noise_std_rad", self.yaw_noise_std_rad, std::f64::consts::PI)?;
        // Position m, velocity m/s, tilt rad, yaw rad, gyro bias rad/s, accelerometer bias m/s².
        let initial_max = [1e3, 1e2, std::f64::consts::PI, std::f64::consts::PI, 10.0, 100.0];
        for (i, (v, max)) in self.initial_std.iter().zip(initial_max).enumerate() {
            within(format!("initial_std[{i}]"), *v, max)?;
        }
        if !(self.gravity_mps2.is_finite() && (0.1..=100.0).contains(&self.gravity_mps2)) {
            return Err(EkfError {
                field: "gravity_mps2".into(),
                reason: format!("must lie in [0.1, 100] m/s², got {}", self.gravity_mps2),
            });
        }
        if !(2..=100_000).contains(&self.history_ticks) {
            return Err(EkfError {
                field: "history_ticks".into(),
                reason: format!("must lie in 2..=100000, got {}", self.history_ticks),
            });
        }
        for (i, v) in self.initial_pos_world_m.iter().flatten().enumerate() {
            if !(v.is_finite() && v.abs() <= 1e6) {
                return Err(EkfError {
                    field: format!("initial_pos_world_m[{i}]"),
                    reason: format!("must be finite, at most 1e6 m from the origin, got {v}"),
                });
            }
        }
        if let Some(yaw) = self.initial_yaw_rad {
            if !(yaw.is_finite() && yaw.abs() <= 2.0 * std::f64::consts::PI) {
                return Err(EkfError {
                    field: "initial_yaw_rad".into(),
                    reason: format!("must lie in ±2π, got {yaw}"),
                });
            }
            if self.initial_pos_world_m.is_none() {
                return Err(EkfError {
                    field: "initial_yaw_rad".into(),
                    reason: "declares a start, which needs initial_pos_world_m too".into(),
                });
            }
        }
        Ok(())
    }
}

/// The nominal state.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Nominal {
    p: Vector3<f64>,
    v: Vector3<f64>,
    q: UnitQuaternion<f64>,
    b_g: Vector3<f64>,
    b_a: Vector3<f64>,
}

impl Nominal {
    /// At the origin, level, heading `psi_rad`, no bias.
    fn level(p: Vector3<f64>, psi_rad: f64) -> Self {
        Self {
            p,
            v: Vector3::zeros(),
            q: UnitQuaternion::from_euler_angles(0.0, 0.0, psi_rad),
            b_g: Vector3::zeros(),
            b_a: Vector3::zeros(),
        }
    }
}

/// An IMU reading: body rates rad/s, specific force m/s².
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Imu {
    gyro: Vector3<f64>,
    accel: Vector3<f64>,
}

/// What the filter remembers of one tick.
#[derive(Clone, Debug)]
struct Slot {
    tick: u64,
    imu: Imu,
    position: Option<Vector3<f64>>,
    yaw: Option<f64>,
    x: Nominal,
    p: Cov,
}

/// The filter.
#[derive(Clone, Debug)]
pub struct Ekf {
    params: EkfParams,
    /// Process noise per tick (diagonal), set from the first tick's period.
    q_diag: Option<SVector<f64, 15>>,
    x: Nominal,
    p: Cov,
    imu: Imu,
    history: Vec<Option<Slot>>,
    /// The first tick the filter ran (readings from before it are dropped).
    start: Option<u64>,
    /// The state it started from (what a reading of the first tick is replayed from).
    start_state: (Nominal, Cov),
    /// The newest stamp applied per sensor (a held reading is not applied twice).
    last_stamp: [Option<u64>; 2],
    /// Readings that came too late for the history (for the curious: not in the output).
    dropped: u64,
}

impl Ekf {
    /// A filter that has seen nothing.
    pub fn new(params: &EkfParams) -> Self {
        Self {
            params: *params,
            q_diag: None,
            x: Nominal::level(Vector3::zeros(), 0.0),
            p: Cov::zeros(),
            imu: Imu::default(),
            history: vec![None; params.history_ticks as usize],
            start: None,
            start_state: (Nominal::level(Vector3::zeros(), 0.0), Cov::zeros()),
            last_stamp: [None; 2],
            dropped: 0,
        }
    }

    /// Back to having seen nothing.
    pub fn reset(&mut self) {
        *self = Self::new(&self.params);
    }

    /// Readings dropped because they were older than the history.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    fn slot_index(&self, tick: u64) -> usize {
        (tick % self.history.len() as u64) as usize
    }

    fn slot(&self, tick: u64) -> Option<&Slot> {
        self.history[self.slot_index(tick)].as_ref().filter(|s| s.tick == tick)
    }

    /// The state the filter starts from: the declared start, else the first position fix (the
    /// filter does not start without one of them: [`Ekf::step`]).
    fn initial(&self, m: &MeasurementSample) -> (Nominal, Cov) {
        let [sp, sv, tilt, yaw, bg, ba] = self.params.initial_std;
        let p = match self.params.initial_pos_world_m {
            Some(p) => Vector3::from(p),
            None => Vector3::from(m.pos_world_m),
        };
        let sensed_yaw = m.is_fresh(fresh::YAW).then_some(m.yaw_rad);
        let psi = self.params.initial_yaw_rad.or(sensed_yaw).unwrap_or(0.0);
        let x = Nominal::level(p, psi);
        let diag = SVector::<f64, 15>::from_iterator(
            [sp, sp, sp, sv, sv, sv, tilt, tilt, yaw, bg, bg, bg, ba, ba, ba].iter().map(|s| s * s),
        );
        (x, Cov::from_diagonal(&diag))
    }

    fn process_noise(&self, dt_s: f64) -> SVector<f64, 15> {
        let p = &self.params;
        let v = (p.accel_noise_std_mps2 * dt_s).powi(2);
        let a = (p.gyro_noise_std_rad_s * dt_s).powi(2);
        let bg = p.gyro_bias_walk_rad_s_per_sqrt_s.powi(2) * dt_s;
        let ba = p.accel_bias_walk_mps2_per_sqrt_s.powi(2) * dt_s;
        SVector::<f64, 15>::from_iterator([0.0, 0.0, 0.0, v, v, v, a, a, a, bg, bg, bg, ba, ba, ba])
    }

    /// Strapdown propagation over one tick with the IMU reading of its end.
    fn propagate(x: &mut Nominal, p: &mut Cov, imu: &Imu, dt_s: f64, g: f64, q_diag: &SVector<f64, 15>) {
        let omega = imu.gyro - x.b_g;
        let f = imu.accel - x.b_a;
        let r = x.q.to_rotation_matrix().into_inner();
        let rf = r * f;
        let a = rf - Vector3::new(0.0, 0.0, g);
        x.p += x.v * dt_s + 0.5 * a * dt_s * dt_s;
        x.v += a * dt_s;
        x.q *= UnitQuaternion::from_scaled_axis(omega * dt_s);

        let mut phi = Cov::identity();
        phi.fixed_view_mut::<3, 3>(0, 3).copy_from(&(Matrix3::identity() * dt_s));
        phi.fixed_view_mut::<3, 3>(3, 6).copy_from(&(-rf.cross_matrix() * dt_s));
        phi.fixed_view_mut::<3, 3>(3, 12).copy_from(&(-r * dt_s));
        phi.fixed_view_mut::<3, 3>(6, 9).copy_from(&(-r * dt_s));
        *p = phi * *p * phi.transpose();
        for i in 0..15 {
            p[(i, i)] += q_diag[i];
        }
    }

    /// Injects an error-state correction into the nominal state.
    fn inject(x: &mut Nominal, dx: &SVector<f64, 15>) {
        x.p += dx.fixed_rows::<3>(0);
        x.v += dx.fixed_rows::<3>(3);
        x.q = UnitQuaternion::from_scaled_axis(dx.fixed_rows::<3>(6).into_owned()) * x.q;
        x.b_g += dx.fixed_rows::<3>(9);
        x.b_a += dx.fixed_rows::<3>(12);
    }

    fn update_position(x: &mut Nominal, p: &mut Cov, z: &Vector3<f64>, std_m: &[f64; 3]) {
        let r = Matrix3::from_diagonal(&Vector3::from(*std_m).map(|s| s * s));
        let s = p.fixed_view::<3, 3>(0, 0) + r;
        let Some(s_inv) = s.try_inverse() else { return };
        let k = p.fixed_view::<15, 3>(0, 0) * s_inv;
        let dx = k * (z - x.p);
        let kh_p = k * p.fixed_view::<3, 15>(0, 0);
        *p -= kh_p;
        symmetrize(p);
        Self::inject(x, &dx);
    }

    fn update_yaw(x: &mut Nominal, p: &mut Cov, z_rad: f64, std_rad: f64) {
        let (_, theta, psi) = x.q.euler_angles();
        let mut h = SVector::<f64, 15>::zeros();
        let t = theta.tan();
        h[6] = t * psi.cos();
        h[7] = t * psi.sin();
        h[8] = 1.0;
        let ph = *p * h;
        let s = h.dot(&ph) + std_rad * std_rad;
        let k = ph / s;
        let innovation = wrap_pi(z_rad - psi);
        let dx = k * innovation;
        *p -= k * ph.transpose();
        symmetrize(p);
        Self::inject(x, &dx);
    }

    fn apply(&self, x: &mut Nominal, p: &mut Cov, position: Option<Vector3<f64>>, yaw: Option<f64>) {
        if let Some(z) = position {
            Self::update_position(x, p, &z, &self.params.position_noise_std_m);
        }
        if let Some(z) = yaw {
            Self::update_yaw(x, p, z, self.params.yaw_noise_std_rad);
        }
    }

    /// One tick: propagate with the IMU, take the new readings (re-propagating from a late
    /// one's tick), and return the estimate.
    pub fn tick(&mut self, tick: &EstimatorTick, m: &MeasurementSample) -> EstimateSample {
        let k = tick.tick;
        let dt_s = tick.period_s;
        let g = self.params.gravity_mps2;
        if m.is_fresh(fresh::GYRO) {
            self.imu.gyro = Vector3::from(m.gyro_body_rad_s);
        }
        if m.is_fresh(fresh::ACCEL) {
            self.imu.accel = Vector3::from(m.accel_body_mps2);
        }
        let q_diag = match self.q_diag {
            Some(q) => q,
            None => *self.q_diag.insert(self.process_noise(dt_s)),
        };
        let start = match self.start {
            Some(s) => s,
            // Nothing to start from yet: no declared start and no position fix. The estimate
            // says so (no full state) rather than put the vehicle at the origin.
            None if self.params.initial_pos_world_m.is_none() && !m.is_fresh(fresh::POSITION) => {
                return EstimateSample {
                    tick: tick.tick,
                    status: m.status & status::INPUT_FLAGS,
                    ..EstimateSample::default()
                };
            }
            None => {
                (self.x, self.p) = self.initial(m);
                self.start_state = (self.x, self.p);
                self.start = Some(k);
                // What the first tick delivered is the start itself (a reading taken earlier
                // still counts as one: nothing better is known).
                for (bit, i) in [(fresh::POSITION, 0), (fresh::YAW, 1)] {
                    if m.is_fresh(bit) {
                        self.last_stamp[i] = Some(m.stamp_tick[i]);
                    }
                }
                k
            }
        };
        if k > start {
            Self::propagate(&mut self.x, &mut self.p, &self.imu, dt_s, g, &q_diag);
        }
        let index = self.slot_index(k);
        self.history[index] = Some(Slot { tick: k, imu: self.imu, position: None, yaw: None, x: self.x, p: self.p });

        // New readings, filed at the tick they were sampled at.
        let mut earliest: Option<u64> = None;
        let readings = [(fresh::POSITION, 0usize), (fresh::YAW, 1usize)];
        for (bit, i) in readings {
            let stamp = m.stamp_tick[i];
            if !m.is_fresh(bit) || self.last_stamp[i].is_some_and(|last| stamp <= last) || stamp > k {
                continue;
            }
            self.last_stamp[i] = Some(stamp);
            // A reading from before the filter's start, or older than the history, is dropped.
            let index = self.slot_index(stamp);
            let Some(slot) = self.history[index].as_mut().filter(|s| s.tick == stamp && stamp >= start) else {
                self.dropped += 1;
                continue;
            };
            if i == 0 {
                slot.position = Some(Vector3::from(m.pos_world_m));
            } else {
                slot.yaw = Some(m.yaw_rad);
            }
            earliest = Some(earliest.map_or(stamp, |e: u64| e.min(stamp)));
        }
        if let Some(s) = earliest {
            self.replay_from(s, k, dt_s, &q_diag);
        }
        self.estimate(tick, m)
    }

    /// Re-runs ticks `s..=k` from the state after tick `s − 1` (or the start), applying every
    /// reading filed.
    fn replay_from(&mut self, s: u64, k: u64, dt_s: f64, q_diag: &SVector<f64, 15>) {
        let g = self.params.gravity_mps2;
        let from_start = self.start == Some(s);
        let (mut x, mut p) = if from_start {
            self.start_state
        } else {
            let Some(before) = self.slot(s - 1) else { return };
            (before.x, before.p)
        };
        for j in s..=k {
            let index = self.slot_index(j);
            let Some(slot) = self.history[index].as_ref().filter(|slot| slot.tick == j) else { return };
            let (imu, position, yaw) = (slot.imu, slot.position, slot.yaw);
            if !(from_start && j == s) {
                Self::propagate(&mut x, &mut p, &imu, dt_s, g, q_diag);
            }
            self.apply(&mut x, &mut p, position, yaw);
            if let Some(slot) = self.history[index].as_mut() {
                (slot.x, slot.p) = (x, p);
            }
        }
        (self.x, self.p) = (x, p);
    }

    fn estimate(&self, tick: &EstimatorTick, m: &MeasurementSample) -> EstimateSample {
        let x = &self.x;
        let r = x.q.to_rotation_matrix().into_inner();
        let omega = self.imu.gyro - x.b_g;
        let acc = r * (self.imu.accel - x.b_a) - Vector3::new(0.0, 0.0, self.params.gravity_mps2);
        let (phi, theta, psi) = x.q.euler_angles();
        // η̇ = Ω_B ω (3): the yaw rate of body rates.
        let psi_rate = frames::euler_rates(phi.sin_cos(), theta.tan(), theta.cos(), omega.into())[2];
        let rf = &tick.reference;
        let err = |i: usize| [x.p[i] - rf.pos_m[i], x.v[i] - rf.vel_mps[i], acc[i] - rf.acc_mps2[i], 0.0];
        EstimateSample {
            tick: tick.tick,
            status: (m.status & status::INPUT_FLAGS) | status::FULL_STATE,
            reserved: 0,
            x_err: err(0),
            y_err: err(1),
            z_err: [x.p.z - rf.pos_m[2], x.v.z - rf.vel_mps[2]],
            yaw_err: [wrap_pi(psi - rf.yaw_rad), psi_rate - rf.yaw_rate_rad_s],
            pos_world_m: x.p.into(),
            vel_world_mps: x.v.into(),
            euler_rad: [phi, theta, psi],
            omega_body_rad_s: omega.into(),
            acc_world_mps2: acc.into(),
        }
    }
}

fn symmetrize(p: &mut Cov) {
    let t = p.transpose();
    *p = 0.5 * (*p + t);
}

#[cfg(test)]
mod tests;
