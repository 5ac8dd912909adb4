//! Betaflight's SITL packets (`src/platform/SIMULATOR/target/SITL/target.h`), little-endian as
//! the x86-64 build lays them out, and the frames its `sitl.c` (`updateState`) reads them in.
//!
//! Frames. The firmware's comments mix NED and ENU; what it does with each field decides:
//! - gyroscope: it takes `(x, −y, −z)` of the packet, so the packet carries body rates in FRD
//!   (forward, right, down) for a body frame FLU internally, as the `betaflight` package's own
//!   simulator (`simulator.py`, `flu_to_frd`) sends them;
//! - accelerometer: it takes `−packet` (scaled to 256 per g), so the packet carries the negated
//!   specific force in the body frame (FLU): `(0, 0, −9.81)` level at rest;
//! - attitude: the firmware uses the simulator's quaternion as its own (`USE_IMU_CALC` is off in
//!   its SITL target), in the NED/FRD convention: ours (world z up, body FLU) with `y` and `z`
//!   negated. The package's `simulator.py` passes the FLU quaternion unchanged, and then the
//!   firmware's angle loop pushes a pitched vehicle further over: measured, a 10° nose-down
//!   attitude raised the rear motors (`sitl.c`'s Euler path says as much: "pitch was inverted");
//! - pressure, Pa, for its virtual barometer; position and velocity only for a virtual GPS (off).

/// Gravity as the firmware scales its accelerometer (`sitl.c`: 1 g = 9.80665 m/s²).
pub const STANDARD_GRAVITY_MPS2: f64 = 9.80665;
/// How many RC channels an `rc_packet` carries (`SIMULATOR_MAX_RC_CHANNELS`).
pub const RC_CHANNELS: usize = 16;
/// Sea-level pressure of the standard atmosphere, Pa.
const SEA_LEVEL_PA: f64 = 101_325.0;

/// The vehicle's state as the firmware takes it (`fdm_packet`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FdmPacket {
    /// Simulated time, s: the firmware scales its clock to these.
    pub timestamp_s: f64,
    /// Body rates, FRD, rad/s.
    pub gyro_frd_rad_s: [f64; 3],
    /// The negated specific force, body FLU, m/s².
    pub accel_neg_flu_mps2: [f64; 3],
    /// Attitude `(w, x, y, z)`.
    pub quat_wxyz: [f64; 4],
    /// Velocity, m/s (virtual GPS only).
    pub velocity_mps: [f64; 3],
    /// Position, m (virtual GPS only).
    pub position_m: [f64; 3],
    /// Static pressure, Pa (the virtual barometer).
    pub pressure_pa: f64,
}

impl FdmPacket {
    /// Its size on the wire: 18 doubles.
    pub const BYTES: usize = 18 * 8;

    /// The packet of a vehicle at `t_s` turning at `omega_flu` (body rates, FLU, rad/s) under the
    /// specific force `specific_force_flu` (m/s², body FLU), with attitude `quat_wxyz` (body to
    /// world, the world z up) at `altitude_m`.
    pub fn from_flu(
        t_s: f64,
        omega_flu: [f64; 3],
        specific_force_flu: [f64; 3],
        quat_flu_wxyz: [f64; 4],
        altitude_m: f64,
    ) -> Self {
        let [p, q, r] = omega_flu;
        let [w, x, y, z] = quat_flu_wxyz;
        Self {
            timestamp_s: t_s,
            gyro_frd_rad_s: [p, -q, -r],
            accel_neg_flu_mps2: specific_force_flu.map(|f| -f),
            quat_wxyz: [w, x, -y, -z],
            velocity_mps: [0.0; 3],
            position_m: [0.0; 3],
            pressure_pa: pressure_at(altitude_m),
        }
    }

    /// The bytes the firmware reads.
    pub fn encode(&self) -> [u8; Self::BYTES] {
        let mut out = [0u8; Self::BYTES];
        let values = std::iter::once(self.timestamp_s)
            .chain(self.gyro_frd_rad_s)
            .chain(self.accel_neg_flu_mps2)
            .chain(self.quat_wxyz)
            .chain(self.velocity_mps)
            .chain(self.position_m)
            .chain(std::iter::once(self.pressure_pa));
        for (chunk, v) in out.chunks_exact_mut(8).zip(values) {
            chunk.copy_from_slice(&v.to_le_bytes());
        }
        out
    }
}

/// The standard atmosphere's pressure at `altitude_m` above sea level (the troposphere's
/// barometric formula), Pa.
pub fn pressure_at(altitude_m: f64) -> f64 {
    SEA_LEVEL_PA * (1.0 - 2.255_77e-5 * altitude_m).powf(5.255_88)
}

/// RC channels as the firmware takes them (`rc_packet`): 1000..2000 µs each, AETR then AUX.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RcPacket {
    /// The channels: roll, pitch, throttle, yaw, AUX1, AUX2, ...
    pub channels_us: [u16; RC_CHANNELS],
}

impl Default for RcPacket {
    /// Sticks centred, throttle low, every switch low.
    fn default() -> Self {
        let mut channels_us = [1000; RC_CHANNELS];
        channels_us[0] = 1500;
        channels_us[1] = 1500;
        channels_us[3] = 1500;
        Self { channels_us }
    }
}

impl RcPacket {
    /// Its size on the wire: a double and 16 `u16`.
    pub const BYTES: usize = 8 + 2 * RC_CHANNELS;

    /// The bytes the firmware reads, stamped `t_s`.
    pub fn encode(&self, t_s: f64) -> [u8; Self::BYTES] {
        let mut out = [0u8; Self::BYTES];
        out[..8].copy_from_slice(&t_s.to_le_bytes());
        for (chunk, c) in out[8..].chunks_exact_mut(2).zip(self.channels_us) {
            chunk.copy_from_slice(&c.to_le_bytes());
        }
        out
    }
}

/// The firmware's four motor outputs (`servo_packet`), 0..1 (−1..1 in 3D mode).
pub fn decode_motors(bytes: &[u8]) -> Option<[f32; 4]> {
    if bytes.len() < 16 {
        return None;
    }
    let mut m = [0f32; 4];
    for (v, chunk) in m.iter_mut().zip(bytes.chunks_exact(4)) {
        *v = f32::from_le_bytes([chunk[0], chunk[1], chunk[2], chunk[3]]);
    }
    Some(m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn packets_are_laid_out_as_target_h_and_the_frames_as_sitl_c_reads_them() {
        let p = FdmPacket::from_flu(1.5, [0.1, 0.2, 0.3], [0.0, 0.0, 9.80665], [1.0, 0.0, 0.0, 0.0], 0.0);
        let b = p.encode();
        let at = |i: usize| f64::from_le_bytes(b[8 * i..8 * i + 8].try_into().expect("8 bytes"));
        assert_eq!(at(0), 1.5);
        // sitl.c takes (x, −y, −z) of the gyroscope back: (p, q, r) of the body, FLU.
        assert_eq!([at(1), -at(2), -at(3)], [0.1, 0.2, 0.3]);
        // and −accelerometer: +1 g on z, level at rest.
        assert_eq!([-at(4), -at(5), -at(6)], [0.0, 0.0, 9.80665]);
        assert_eq!([at(7), at(8), at(9), at(10)], [1.0, 0.0, 0.0, 0.0]);
        let tilted = FdmPacket::from_flu(0.0, [0.0; 3], [0.0; 3], [0.9, 0.1, 0.2, 0.3], 0.0);
        assert_eq!(tilted.quat_wxyz, [0.9, 0.1, -0.2, -0.3], "NED/FRD: y and z negated");
        assert_eq!(at(17), 101_325.0);
        assert!((pressure_at(100.0) - 100_129.0).abs() < 1.0, "{}", pressure_at(100.0));
        let rc = RcPacket::default().encode(2.0);
        assert_eq!(rc.len(), 40);
        assert_eq!(u16::from_le_bytes([rc[12], rc[13]]), 1000, "throttle low");
        assert_eq!(u16::from_le_bytes([rc[8], rc[9]]), 1500, "roll centred");
        let m: Vec<u8> = [0.25f32, 0.5, 0.75, 1.0].iter().flat_map(|v| v.to_le_bytes()).collect();
        assert_eq!(decode_motors(&m), Some([0.25, 0.5, 0.75, 1.0]));
        assert_eq!(decode_motors(&m[..15]), None);
    }
}
