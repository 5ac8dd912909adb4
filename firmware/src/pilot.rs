//! The pilot: something has to move the sticks. A position loop that flies the firmware in
//! angle mode, as a documented, replaceable piece: roll and pitch stick from the horizontal
//! position error (a desired acceleration, then the tilt that gives it), throttle from the
//! altitude error around a hover throttle it learns (an integrator), yaw stick from the heading
//! error. Sticks in µs, 1000..2000; the AUX1 switch arms. Or, scripted: the sticks a test pilot
//! flies, point by point in time ([`StickPoint`]).

use serde::{Deserialize, Serialize};

use crate::RC_CHANNELS;

/// The sticks and switches, µs (1000..2000): roll, pitch, throttle, yaw, AUX1 (arm), ...
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Sticks {
    /// The channels.
    pub channels_us: [u16; RC_CHANNELS],
}

impl Default for Sticks {
    /// Sticks centred, throttle low, every switch low.
    fn default() -> Self {
        let mut channels_us = [1000; RC_CHANNELS];
        channels_us[0] = 1500;
        channels_us[1] = 1500;
        channels_us[3] = 1500;
        Self { channels_us }
    }
}

/// The pilot's gains and limits (`[controller.betaflight.pilot]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PilotParams {
    /// Horizontal position loop: natural frequency, rad/s. Default 2.
    pub position_omega_rad_s: f64,
    /// Its damping ratio. Default 1.
    pub position_zeta: f64,
    /// The firmware's `angle_limit` the full stick gives, deg. Default 60 (Betaflight's).
    pub angle_limit_deg: f64,
    /// The largest tilt the pilot asks for, deg. Default 25.
    pub max_tilt_deg: f64,
    /// Altitude loop, stick µs per m of error. Default 300.
    pub altitude_kp_us_per_m: f64,
    /// Stick µs per m/s of climb-rate error. Default 150.
    pub altitude_kd_us_per_mps: f64,
    /// Stick µs per m·s of error: learns the hover throttle. Default 150.
    pub altitude_ki_us_per_m_s: f64,
    /// The hover throttle it starts from, µs. Default 1300.
    pub hover_throttle_us: f64,
    /// Horizontal position loop's integral gain, 1/s³: the trim a pilot holds against a tilt
    /// the firmware's level is off by (its attitude comes from the estimator). Default 1.
    pub position_ki_per_s3: f64,
    /// The most acceleration that trim may ask for, m/s². Default 1.
    pub position_trim_max_mps2: f64,
    /// Trim is learned only this close to the setpoint, m (not while a step is being flown:
    /// it would wind up and overshoot). Default 0.2.
    pub position_trim_window_m: f64,
    /// Yaw stick µs per rad of heading error. Default 200.
    pub yaw_kp_us_per_rad: f64,
    /// When the pilot flips the arming switch, s. Default 0.5.
    pub arm_at_s: f64,
    /// When it disarms, s; when absent, once it has flown and sat landed for
    /// `disarm_after_landing_s` (with airmode, the default, the firmware keeps its full authority
    /// at low throttle, and its I-term winds up against a vehicle on the ground).
    pub disarm_at_s: Option<f64>,
    /// How long after touch-down it disarms, s. Default 0.5.
    pub disarm_after_landing_s: f64,
    /// Scripted sticks, as a test pilot flies them: when given, the sticks are these (each
    /// point held until the next) and the position loop is not used.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub script: Vec<StickPoint>,
}

/// One point of a stick script: from `at_s` on, these sticks (µs, 1000..2000) and the arming
/// switch.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StickPoint {
    /// s.
    pub at_s: f64,
    /// Roll, µs. Default 1500 (centred).
    #[serde(default = "centred")]
    pub roll_us: u16,
    /// Pitch, µs. Default 1500.
    #[serde(default = "centred")]
    pub pitch_us: u16,
    /// Throttle, µs. Default 1000 (low).
    #[serde(default = "low")]
    pub throttle_us: u16,
    /// Yaw, µs. Default 1500.
    #[serde(default = "centred")]
    pub yaw_us: u16,
    /// The arming switch (AUX1 high). Default false.
    #[serde(default)]
    pub armed: bool,
}

fn centred() -> u16 {
    1500
}

fn low() -> u16 {
    1000
}

impl PilotParams {
    /// Checks the script: in time order, every stick within 1000..2000 µs.
    pub fn validate(&self) -> Result<(), String> {
        for (i, q) in self.script.iter().enumerate() {
            if !q.at_s.is_finite() || self.script[..i].iter().any(|e| e.at_s >= q.at_s) {
                return Err(format!("pilot.script[{i}].at_s: the points must be in time order, got {}", q.at_s));
            }
            for (name, v) in
                [("roll_us", q.roll_us), ("pitch_us", q.pitch_us), ("throttle_us", q.throttle_us), ("yaw_us", q.yaw_us)]
            {
                if !(1000..=2000).contains(&v) {
                    return Err(format!("pilot.script[{i}].{name}: must lie in 1000..2000 us, got {v}"));
                }
            }
        }
        Ok(())
    }
}

impl StickPoint {
    /// As an RC packet (the other channels low).
    pub fn rc(&self) -> Sticks {
        let mut rc = Sticks::default();
        rc.channels_us[..4].copy_from_slice(&[self.roll_us, self.pitch_us, self.throttle_us, self.yaw_us]);
        rc.channels_us[4] = if self.armed { 2000 } else { 1000 };
        rc
    }
}

impl Default for PilotParams {
    fn default() -> Self {
        Self {
            position_omega_rad_s: 2.0,
            position_zeta: 1.0,
            angle_limit_deg: 60.0,
            max_tilt_deg: 25.0,
            altitude_kp_us_per_m: 300.0,
            altitude_kd_us_per_mps: 150.0,
            altitude_ki_us_per_m_s: 150.0,
            hover_throttle_us: 1300.0,
            position_ki_per_s3: 1.0,
            position_trim_max_mps2: 1.0,
            position_trim_window_m: 0.2,
            yaw_kp_us_per_rad: 200.0,
            arm_at_s: 0.5,
            disarm_at_s: None,
            disarm_after_landing_s: 0.5,
            script: Vec::new(),
        }
    }
}

/// What the pilot sees: the estimate and the reference, world frame (z up), at `t_s`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Seen {
    /// s.
    pub t_s: f64,
    /// Estimated position, velocity, m, m/s.
    pub pos_m: [f64; 3],
    /// m/s.
    pub vel_mps: [f64; 3],
    /// Estimated heading, rad.
    pub yaw_rad: f64,
    /// Where to be, m; how fast, m/s; the feed-forward acceleration, m/s².
    pub ref_pos_m: [f64; 3],
    /// m/s.
    pub ref_vel_mps: [f64; 3],
    /// m/s².
    pub ref_acc_mps2: [f64; 3],
    /// The heading to hold, rad.
    pub ref_yaw_rad: f64,
}

/// The pilot's state: the learned hover throttle and horizontal trim, and where the flight is.
#[derive(Clone, Debug)]
pub struct Pilot {
    p: PilotParams,
    integral_m_s: f64,
    trim_mps2: [f64; 2],
    flown: bool,
    landed_at_s: Option<f64>,
    disarmed: bool,
}

/// Where the flight is, as the pilot sees it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    /// Switch low: before arming, or after the flight.
    Disarmed,
    /// Armed, throttle held low (the arming hold, or on the ground).
    ArmedIdle,
    /// Flying the reference.
    Flying,
}

/// Below this height (the reference's and the vehicle's) the pilot is on the ground, m.
const GROUND_M: f64 = 0.02;
/// Above this height the vehicle has flown, m.
const FLOWN_M: f64 = 0.2;
/// How long the throttle stays low after the arming switch, s.
const ARMING_HOLD_S: f64 = 0.3;
/// g, for the tilt of a desired acceleration.
const GRAVITY_MPS2: f64 = 9.81;

impl Pilot {
    /// A pilot with `p`.
    pub fn new(p: PilotParams) -> Self {
        Self { p, integral_m_s: 0.0, trim_mps2: [0.0; 2], flown: false, landed_at_s: None, disarmed: false }
    }

    /// Where the flight is now (after the last [`Self::sticks`]).
    pub fn phase(&self, rc: &Sticks) -> Phase {
        if rc.channels_us[4] < 1500 {
            Phase::Disarmed
        } else if rc.channels_us[2] <= 1000 {
            Phase::ArmedIdle
        } else {
            Phase::Flying
        }
    }

    /// The sticks for what it sees, over `period_s`.
    pub fn sticks(&mut self, s: &Seen, period_s: f64) -> Sticks {
        let p = &self.p;
        if !p.script.is_empty() {
            // The last point at or before now; before the first, sticks at rest, disarmed.
            let point = p.script.iter().rev().find(|q| q.at_s <= s.t_s + 1e-9);
            return point.map_or_else(Sticks::default, StickPoint::rc);
        }
        let mut rc = Sticks::default();
        let on_ground = s.ref_pos_m[2] <= GROUND_M && s.pos_m[2] <= GROUND_M;
        self.flown |= s.pos_m[2] > FLOWN_M;
        self.landed_at_s = match (self.flown && on_ground, self.landed_at_s) {
            (true, None) => Some(s.t_s),
            (true, at) => at,
            (false, _) => None,
        };
        let landed_long = self.landed_at_s.is_some_and(|at| s.t_s - at >= p.disarm_after_landing_s);
        self.disarmed |= match p.disarm_at_s {
            Some(t) => s.t_s >= t,
            None => landed_long,
        };
        if s.t_s < p.arm_at_s || self.disarmed {
            return rc;
        }
        rc.channels_us[4] = 2000;
        // The firmware arms only with the throttle low: hold it there a moment first. And on the
        // ground, before take-off and after touch-down, the throttle stays low: a flight
        // controller's I-term winds up against a vehicle that cannot turn (Betaflight resets it
        // at low throttle), and a pilot does not hover a vehicle into the ground.
        if s.t_s < p.arm_at_s + ARMING_HOLD_S || on_ground {
            return rc;
        }
        let (kp, kd) = (p.position_omega_rad_s.powi(2), 2.0 * p.position_zeta * p.position_omega_rad_s);
        let acc =
            |i: usize| s.ref_acc_mps2[i] + kp * (s.ref_pos_m[i] - s.pos_m[i]) + kd * (s.ref_vel_mps[i] - s.vel_mps[i]);
        let (ex, ey) = (s.ref_pos_m[0] - s.pos_m[0], s.ref_pos_m[1] - s.pos_m[1]);
        if ex.hypot(ey) < p.position_trim_window_m {
            for (trim, e) in self.trim_mps2.iter_mut().zip([ex, ey]) {
                *trim = (*trim + p.position_ki_per_s3 * e * period_s)
                    .clamp(-p.position_trim_max_mps2, p.position_trim_max_mps2);
            }
        }
        let (ax, ay) = (acc(0) + self.trim_mps2[0], acc(1) + self.trim_mps2[1]);
        // Into the heading's frame: forward and left.
        let (sy, cy) = s.yaw_rad.sin_cos();
        let (fwd, left) = (cy * ax + sy * ay, -sy * ax + cy * ay);
        let limit = p.max_tilt_deg.to_radians();
        let pitch_fwd = (fwd / GRAVITY_MPS2).atan().clamp(-limit, limit); // nose down to go forward
        let roll_right = (-left / GRAVITY_MPS2).atan().clamp(-limit, limit); // roll right to go right
        let stick = |angle: f64| (1500.0 + 500.0 * angle / p.angle_limit_deg.to_radians()).clamp(1000.0, 2000.0);
        rc.channels_us[0] = stick(roll_right) as u16;
        rc.channels_us[1] = stick(pitch_fwd) as u16;
        let ez = s.ref_pos_m[2] - s.pos_m[2];
        let ez_dot = s.ref_vel_mps[2] - s.vel_mps[2];
        self.integral_m_s += ez * period_s;
        // The climb's own acceleration, fed forward: thrust goes about as the square of the
        // throttle above its floor, so a fraction a/g more thrust is a/(2g) more throttle.
        let feed_forward_us = (p.hover_throttle_us - 1000.0) * s.ref_acc_mps2[2] / (2.0 * GRAVITY_MPS2);
        let throttle = p.hover_throttle_us
            + feed_forward_us
            + p.altitude_kp_us_per_m * ez
            + p.altitude_kd_us_per_mps * ez_dot
            + p.altitude_ki_us_per_m_s * self.integral_m_s;
        rc.channels_us[2] = throttle.clamp(1000.0, 2000.0) as u16;
        let yaw_err = lockstep::frames::wrap_pi(s.ref_yaw_rad - s.yaw_rad);
        // Yaw stick right turns the nose right (clockwise from above): a negative ψ error.
        rc.channels_us[3] = (1500.0 - p.yaw_kp_us_per_rad * yaw_err).clamp(1000.0, 2000.0) as u16;
        rc
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn seen(t_s: f64, z_m: f64) -> Seen {
        Seen { t_s, pos_m: [0.0, 0.0, z_m], ref_pos_m: [0.0, 0.0, 1.0], ..Seen::default() }
    }

    #[test]
    fn a_script_is_flown_point_by_point_and_holds_each_point() {
        let script = vec![
            StickPoint { at_s: 1.0, roll_us: 1500, pitch_us: 1500, throttle_us: 1000, yaw_us: 1500, armed: true },
            StickPoint { at_s: 2.0, roll_us: 1600, pitch_us: 1450, throttle_us: 1400, yaw_us: 1500, armed: true },
        ];
        let p = PilotParams { script, ..PilotParams::default() };
        p.validate().expect("valid");
        let mut pilot = Pilot::new(p);
        assert_eq!(pilot.sticks(&seen(0.5, 0.0), 1e-3), Sticks::default(), "before the first point: at rest");
        let armed = pilot.sticks(&seen(1.5, 0.0), 1e-3);
        assert_eq!((armed.channels_us[2], armed.channels_us[4]), (1000, 2000));
        let up = pilot.sticks(&seen(2.0, 0.0), 1e-3);
        assert_eq!(up.channels_us[..5], [1600, 1450, 1400, 1500, 2000]);
        assert_eq!(pilot.phase(&up), Phase::Flying);
    }

    #[test]
    fn a_script_out_of_order_or_out_of_range_is_refused_by_name() {
        let q = |at_s, throttle_us| StickPoint {
            at_s,
            roll_us: 1500,
            pitch_us: 1500,
            throttle_us,
            yaw_us: 1500,
            armed: false,
        };
        let p = PilotParams { script: vec![q(2.0, 1000), q(1.0, 1000)], ..PilotParams::default() };
        assert!(p.validate().unwrap_err().starts_with("pilot.script[1].at_s"));
        let p = PilotParams { script: vec![q(1.0, 2500)], ..PilotParams::default() };
        assert!(p.validate().unwrap_err().starts_with("pilot.script[0].throttle_us"));
    }

    #[test]
    fn the_position_pilot_arms_with_the_throttle_low_and_then_climbs() {
        let mut pilot = Pilot::new(PilotParams { arm_at_s: 1.0, ..PilotParams::default() });
        let before = pilot.sticks(&seen(0.5, 0.0), 1e-3);
        assert_eq!(pilot.phase(&before), Phase::Disarmed);
        let hold = pilot.sticks(&seen(1.1, 0.0), 1e-3);
        assert_eq!(pilot.phase(&hold), Phase::ArmedIdle, "the arming hold");
        let climb = pilot.sticks(&seen(1.5, 0.0), 1e-3);
        assert_eq!(pilot.phase(&climb), Phase::Flying);
        assert!(climb.channels_us[2] > 1300, "1 m below the setpoint: more than the hover throttle");
    }
}
