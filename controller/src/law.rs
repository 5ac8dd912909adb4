//! The sliding/inversion block both controller kinds share: the gains, the sliding term (59),
//! the thrust (36) and the torque inversions (23), (30), (34). The kinds differ only in where
//! the tracking errors' derivatives and the attitude come from (see `paper` and
//! `model_based`); what they do with them is written here once.
//!
//! A kind with no disturbance estimate passes zero for it and one for the tilt: `a − 0` and
//! `a / 1` are exact, so the paper's law is the same to the bit as when it was written alone.

use lockstep::samples::ReferenceSample;

use crate::ControllerParams;

/// The paper's law with its gains.
#[derive(Clone, Debug)]
pub struct Law {
    /// The parameters it was built from.
    pub p: ControllerParams,
    /// `(k_z1, k_z0)`, `(k_ψ1, k_ψ0)`, `(k_x3..k_x0)`, `(k_y3..k_y0)`.
    k_z: [f64; 2],
    k_yaw: [f64; 2],
    k_x: [f64; 4],
    k_y: [f64; 4],
}

/// The thrust's own derivatives as the law uses them: `u1`, `u̇1`, `ü1`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Thrust {
    /// `u1`, N.
    pub u1_n: f64,
    /// `u̇1`, N/s.
    pub d1: f64,
    /// `ü1`, N/s².
    pub d2: f64,
}

/// One lateral axis as the inversion takes it: the tracking error and its first three
/// derivatives, the attitude angle that drives it and its rate, and the second derivative of
/// the external acceleration on the axis (zero when not estimated).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lateral {
    /// `(ẽ, ẽ', ẽ'', ẽ''')`.
    pub err: [f64; 4],
    /// θ for x, φ for y, rad.
    pub angle_rad: f64,
    /// Its rate, rad/s.
    pub angle_rate_rad_s: f64,
    /// `d̈` on the axis, m/s⁴.
    pub disturbance_d2: f64,
}

impl Law {
    /// The law of `p` (validated by the caller).
    pub fn new(p: &ControllerParams) -> Self {
        Self { p: p.clone(), k_z: p.z.pd(), k_yaw: p.yaw.pd(), k_x: p.x.k(), k_y: p.y.k() }
    }

    /// `−ρ tanh(K s)` with the loop's `K` (or the controller's), or zero when the sliding-mode
    /// parts are off (the FLC+SMF case).
    #[inline]
    fn sliding(&self, rho: f64, loop_k: Option<f64>, s: f64) -> f64 {
        let k = loop_k.unwrap_or(self.p.switching_gain);
        if self.p.sliding_mode { -rho * (k * s).tanh() } else { 0.0 }
    }

    /// Thrust (36) with `u1s = −ρ1 sign(s1)`, `s1 = z̃' + α_z0 z̃` (38), (40); `d_z` the external
    /// vertical acceleration, m/s², and `tilt` the `cos φ cos θ` it is divided by.
    pub fn thrust(&self, r: &ReferenceSample, [z, z1]: [f64; 2], d_z: f64, tilt: f64) -> f64 {
        let m = self.p.model.mass_kg;
        let g = self.p.model.gravity_mps2;
        let k_g = self.p.thrust_authority * m * g;
        let u1s = self.sliding(self.p.z.rho, self.p.z.switching_gain, z1 + self.p.z.alpha0 * z);
        (m * g + k_g * ((m / k_g) * (r.acc_mps2[2] - self.k_z[0] * z1 - self.k_z[1] * z - d_z) + u1s / k_g).tanh())
            / tilt
    }

    /// Pitch torque `u3` driving x: (23) with the fourth-order loop (24), its sliding variable
    /// (50) and term (52).
    pub fn pitch(&self, r: &ReferenceSample, x: &Lateral, u: &Thrust) -> f64 {
        let m = self.p.model.mass_kg;
        let iy = self.p.model.inertia_kg_m2[1];
        let [e, e1, e2, e3] = x.err;
        let [k3, k2, k1, k0] = self.k_x;
        let u_x = -k3 * e3 - k2 * e2 - k1 * e1 - k0 * e; // (24)
        let s3 = e3 + self.p.x.alpha2 * e2 + self.p.x.alpha1 * e1 + self.p.x.alpha0 * e; // (50)
        let u3s = self.sliding(self.p.x.rho, self.p.x.switching_gain, s3); // (52)
        let (theta, theta_d1) = (x.angle_rad, x.angle_rate_rad_s);
        (iy / u.u1_n) * (m * r.snap_mps4[0] - m * x.disturbance_d2 - 2.0 * theta_d1 * u.d1 - theta * u.d2 + m * u_x)
            + u3s // (23)
    }

    /// Roll torque `u2` driving y: (30) with (31), its sliding variable and term (54) (signs as
    /// in docs/control-law.md).
    pub fn roll(&self, r: &ReferenceSample, y: &Lateral, u: &Thrust) -> f64 {
        let m = self.p.model.mass_kg;
        let ix = self.p.model.inertia_kg_m2[0];
        let [e, e1, e2, e3] = y.err;
        let [k3, k2, k1, k0] = self.k_y;
        let u_y = -k3 * e3 - k2 * e2 - k1 * e1 - k0 * e; // (31)
        let s2 = e3 + self.p.y.alpha2 * e2 + self.p.y.alpha1 * e1 + self.p.y.alpha0 * e; // (54)
        let u2s = self.sliding(self.p.y.rho, self.p.y.switching_gain, s2); // (54)
        let (phi, phi_d1) = (y.angle_rad, y.angle_rate_rad_s);
        -(ix / u.u1_n) * (m * r.snap_mps4[1] - m * y.disturbance_d2 + 2.0 * phi_d1 * u.d1 + phi * u.d2 + m * u_y) - u2s // (30)
    }

    /// Yaw torque `u4`: the PD (34) with `u4s = −ρ4 sign(s4)`, `s4 = ψ̇ + α_ψ0 ψ` (45)-(46), on the
    /// yaw error and its rate.
    pub fn yaw(&self, [psi, psi1]: [f64; 2]) -> f64 {
        let iz = self.p.model.inertia_kg_m2[2];
        let u4s = self.sliding(self.p.yaw.rho, self.p.yaw.switching_gain, psi1 + self.p.yaw.alpha0 * psi);
        -iz * self.k_yaw[0] * psi1 - iz * self.k_yaw[1] * psi + u4s
    }
}

/// The smoothing filter (60) on the four commands, and the slope it gave them.
#[derive(Clone, Debug, Default)]
pub struct Smoother {
    /// `ū_i`, the smoothed commands (60); zero at start.
    pub smoothed: [f64; 4],
    /// `ū̇_i` over the last step.
    pub smoothed_rate: [f64; 4],
}

impl Smoother {
    /// Forward Euler of (60): `ū[k+1] = ū[k] − T ρ_u tanh(μ (ū[k] − u[k]))`. The published
    /// command is `ū[k+1]`, so each applied channel moves by at most `ρ_u T` a tick.
    pub fn smooth(&mut self, p: &crate::SmoothingParams, raw: &[f64; 4], dt_s: f64) -> [f64; 4] {
        let before = self.smoothed;
        if !p.enabled {
            self.smoothed = *raw;
        } else {
            for i in 0..4 {
                self.smoothed[i] -= dt_s * p.rate_limit_per_s[i] * (p.mu[i] * (self.smoothed[i] - raw[i])).tanh();
            }
        }
        self.smoothed_rate = [0, 1, 2, 3].map(|i| (self.smoothed[i] - before[i]) / dt_s);
        self.smoothed
    }

    /// Holds the applied command at `value`, at rest (what the vehicle gets while the law has no
    /// state to act on): the law then starts from it.
    pub fn hold(&mut self, value: [f64; 4]) -> [f64; 4] {
        self.smoothed = value;
        self.smoothed_rate = [0.0; 4];
        value
    }
}

/// The command sample of a tick: the applied (smoothed) command and the raw law's, with the
/// estimate's input flags passed on.
pub fn command(
    tick: &lockstep::ControllerTick,
    estimate: &lockstep::samples::EstimateSample,
    raw: &[f64; 4],
    applied: &[f64; 4],
) -> lockstep::samples::CommandSample {
    lockstep::samples::CommandSample {
        tick: tick.tick,
        status: estimate.status & lockstep::samples::status::INPUT_FLAGS,
        level: lockstep::samples::level::WRENCH,
        thrust_n: applied[0],
        torque_nm: [applied[1], applied[2], applied[3]],
        raw_thrust_n: raw[0],
        raw_torque_nm: [raw[1], raw[2], raw[3]],
        ..lockstep::samples::CommandSample::default()
    }
}
