//! The lockstep link's two packets, bit for bit as the patch's `sitl_lockstep.h` lays them out
//! (packed, little-endian): a state packet in, one reply out, each followed by the UART1 bytes
//! it carries. And the frames the firmware reads its state in (`sitl.c`'s `applySensors`).
//!
//! Frames. The firmware's comments mix NED and ENU; what it does with each field decides:
//! - gyroscope: it takes `(x, −y, −z)` of the packet, so the packet carries body rates in FRD
//!   (forward, right, down) for a body frame FLU internally;
//! - accelerometer: it takes `−packet` (scaled to 256 per g), so the packet carries the negated
//!   specific force in the body frame (FLU): `(0, 0, −9.81)` level at rest;
//! - attitude: the firmware uses the simulator's quaternion as its own (`USE_IMU_CALC` is off in
//!   its SITL target), in the NED/FRD convention: ours (world z up, body FLU) with `y` and `z`
//!   negated (measured: the other way round a 10° nose-down attitude raised the rear motors);
//! - pressure, Pa, for its virtual barometer; position and velocity only for a virtual GPS (off).

use crate::{FcState, Imu, RC_CHANNELS};

/// Gravity as the firmware scales its accelerometer (`sitl.c`: 1 g = 9.80665 m/s²).
pub const STANDARD_GRAVITY_MPS2: f64 = 9.80665;
/// Sea-level pressure of the standard atmosphere, Pa.
const SEA_LEVEL_PA: f64 = 101_325.0;

/// `SITL_LOCKSTEP_MAGIC_IN`, "QSK1".
const MAGIC_IN: u32 = 0x314b_5351;
/// `SITL_LOCKSTEP_MAGIC_OUT`, "QSK2".
const MAGIC_OUT: u32 = 0x324b_5351;
/// The most UART1 bytes a state packet carries (`SITL_LOCKSTEP_UART_IN`).
pub const UART_IN_MAX: usize = 256;
/// The most a reply carries (`SITL_LOCKSTEP_UART_OUT`).
pub const UART_OUT_MAX: usize = 2048;

/// `sitlLockstepIn_t.flags`.
pub mod in_flags {
    /// The channels are a new RC frame (else the receiver heard nothing this time).
    pub const RC_FRAME: u32 = 1 << 0;
    /// The run is over: disarm, end the blackbox log, reply and exit.
    pub const SHUTDOWN: u32 = 1 << 1;
    /// No IMU sample this time: the sensors keep their last.
    pub const NO_IMU: u32 = 1 << 2;
}

/// `sitlLockstepOut_t.flags`.
pub mod out_flags {
    /// The mixer wrote the motors while the packet was served.
    pub const MOTORS: u32 = 1 << 0;
    /// Armed.
    pub const ARMED: u32 = 1 << 1;
    /// ANGLE mode.
    pub const ANGLE: u32 = 1 << 2;
    /// HORIZON mode.
    pub const HORIZON: u32 = 1 << 3;
    /// Failsafe is active.
    pub const FAILSAFE: u32 = 1 << 4;
    /// A blackbox log is open.
    pub const BLACKBOX: u32 = 1 << 5;
    /// Its last reply: it exits (after `save`, a reboot, or SHUTDOWN).
    pub const EXITING: u32 = 1 << 6;
    /// A task was still due after the pass limit.
    pub const BUSY: u32 = 1 << 7;
}

/// A state packet (`sitlLockstepIn_t`) before its UART bytes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StatePacket {
    /// [`in_flags`].
    pub flags: u32,
    /// Its number; the reply echoes it.
    pub seq: u64,
    /// The state's simulated time, µs; never decreasing.
    pub time_us: u64,
    /// Body rates, FRD, rad/s.
    pub gyro_frd_rad_s: [f64; 3],
    /// The negated specific force, body FLU, m/s².
    pub accel_neg_flu_mps2: [f64; 3],
    /// Attitude `(w, x, y, z)`, NED/FRD.
    pub quat_wxyz: [f64; 4],
    /// Velocity, m/s (virtual GPS only).
    pub velocity_mps: [f64; 3],
    /// Position, m (virtual GPS only).
    pub position_m: [f64; 3],
    /// Static pressure, Pa (the virtual barometer).
    pub pressure_pa: f64,
    /// RC channels, µs: roll, pitch, throttle, yaw, AUX1, ...
    pub channels_us: [u16; RC_CHANNELS],
}

impl StatePacket {
    /// Its fixed part on the wire.
    pub const BYTES: usize = 4 + 4 + 8 + 8 + 17 * 8 + 2 * RC_CHANNELS + 2;

    /// The packet of `imu` (none: it was lost) at `time_us`, with the sticks `rc` if a new RC
    /// frame came (else the firmware hears nothing from its receiver this time).
    pub fn new(seq: u64, time_us: u64, imu: Option<&Imu>, rc: Option<&[u16; RC_CHANNELS]>) -> Self {
        let mut flags = 0;
        let imu = imu.copied().unwrap_or_else(|| {
            flags |= in_flags::NO_IMU;
            Imu::at_rest()
        });
        let [p, q, r] = imu.gyro_flu_rad_s;
        let [w, x, y, z] = imu.attitude_wxyz;
        let channels_us = match rc {
            Some(c) => {
                flags |= in_flags::RC_FRAME;
                *c
            }
            None => [0; RC_CHANNELS],
        };
        Self {
            flags,
            seq,
            time_us,
            gyro_frd_rad_s: [p, -q, -r],
            accel_neg_flu_mps2: imu.specific_force_flu_mps2.map(|f| -f),
            quat_wxyz: [w, x, -y, -z],
            velocity_mps: [0.0; 3],
            position_m: [0.0; 3],
            pressure_pa: pressure_at(imu.altitude_m),
            channels_us,
        }
    }

    /// The bytes the firmware reads: the fixed part, then `uart`.
    pub fn encode(&self, uart: &[u8], out: &mut Vec<u8>) {
        out.clear();
        out.extend_from_slice(&MAGIC_IN.to_le_bytes());
        out.extend_from_slice(&self.flags.to_le_bytes());
        out.extend_from_slice(&self.seq.to_le_bytes());
        out.extend_from_slice(&self.time_us.to_le_bytes());
        let doubles = self
            .gyro_frd_rad_s
            .iter()
            .chain(&self.accel_neg_flu_mps2)
            .chain(&self.quat_wxyz)
            .chain(&self.velocity_mps)
            .chain(&self.position_m)
            .chain(std::iter::once(&self.pressure_pa));
        for v in doubles {
            out.extend_from_slice(&v.to_le_bytes());
        }
        for c in self.channels_us {
            out.extend_from_slice(&c.to_le_bytes());
        }
        out.extend_from_slice(&(uart.len() as u16).to_le_bytes());
        out.extend_from_slice(uart);
    }
}

/// A reply (`sitlLockstepOut_t`) before its UART bytes.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Reply {
    /// [`out_flags`].
    pub flags: u32,
    /// The state packet it answers.
    pub seq: u64,
    /// The firmware's clock, µs.
    pub time_us: u64,
    /// Motor outputs as `servo_packet` has them: 0..1, in `sitl.c`'s order (QUAD X motors 2, 3,
    /// 4, 1).
    pub motors: [f32; 4],
    /// Why it will not arm (`armingDisableFlags_e` bits).
    pub arming_disable_flags: u32,
    /// `flightModeFlags`.
    pub flight_mode_flags: u32,
    /// Gyro task runs since boot.
    pub gyro_cycles: u32,
    /// PID task runs since boot.
    pub pid_cycles: u32,
    /// Tasks run while the packet was served.
    pub tasks_run: u32,
    /// UART1 bytes lost so far.
    pub uart_dropped: u32,
    /// How many UART1 bytes follow.
    pub uart_len: u16,
}

impl Reply {
    /// Its fixed part on the wire.
    pub const BYTES: usize = 4 + 4 + 8 + 8 + 4 * 4 + 6 * 4 + 2;

    /// The fixed part, if it is one.
    pub fn decode(b: &[u8; Self::BYTES]) -> Option<Self> {
        let u32_at = |i: usize| u32::from_le_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
        let u64_at = |i: usize| u64::from_le_bytes(b[i..i + 8].try_into().unwrap_or_default());
        if u32_at(0) != MAGIC_OUT {
            return None;
        }
        let mut motors = [0f32; 4];
        for (k, m) in motors.iter_mut().enumerate() {
            *m = f32::from_bits(u32_at(24 + 4 * k));
        }
        let uart_len = u16::from_le_bytes([b[64], b[65]]);
        (usize::from(uart_len) <= UART_OUT_MAX).then_some(Self {
            flags: u32_at(4),
            seq: u64_at(8),
            time_us: u64_at(16),
            motors,
            arming_disable_flags: u32_at(40),
            flight_mode_flags: u32_at(44),
            gyro_cycles: u32_at(48),
            pid_cycles: u32_at(52),
            tasks_run: u32_at(56),
            uart_dropped: u32_at(60),
            uart_len,
        })
    }

    /// What the firmware says of itself.
    pub fn state(&self) -> FcState {
        let has = |f: u32| self.flags & f != 0;
        FcState {
            time_us: self.time_us,
            armed: has(out_flags::ARMED),
            levelling: has(out_flags::ANGLE) || has(out_flags::HORIZON),
            failsafe: has(out_flags::FAILSAFE),
            logging: has(out_flags::BLACKBOX),
            arming_disable_flags: self.arming_disable_flags,
            pid_cycles: u64::from(self.pid_cycles),
        }
    }
}

/// The standard atmosphere's pressure at `altitude_m` above sea level (the troposphere's
/// barometric formula), Pa.
pub fn pressure_at(altitude_m: f64) -> f64 {
    SEA_LEVEL_PA * (1.0 - 2.255_77e-5 * altitude_m).powf(5.255_88)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_state_packet_is_laid_out_as_the_patch_reads_it_in_its_frames() {
        let imu = Imu {
            gyro_flu_rad_s: [0.1, 0.2, 0.3],
            specific_force_flu_mps2: [0.0, 0.0, 9.80665],
            attitude_wxyz: [0.9, 0.1, 0.2, 0.3],
            altitude_m: 0.0,
        };
        let rc = [1500u16; RC_CHANNELS];
        let mut b = Vec::new();
        StatePacket::new(7, 1_000, Some(&imu), Some(&rc)).encode(b"#", &mut b);
        assert_eq!(b.len(), StatePacket::BYTES + 1);
        assert_eq!(StatePacket::BYTES, 194, "sizeof(sitlLockstepIn_t)");
        let u32_at = |i: usize| u32::from_le_bytes(b[i..i + 4].try_into().expect("4"));
        let f64_at = |i: usize| f64::from_le_bytes(b[i..i + 8].try_into().expect("8"));
        assert_eq!((u32_at(0), u32_at(4)), (MAGIC_IN, in_flags::RC_FRAME));
        assert_eq!(u64::from_le_bytes(b[16..24].try_into().expect("8")), 1_000);
        // sitl.c takes (x, −y, −z) of the gyroscope back: (p, q, r) of the body, FLU.
        assert_eq!([f64_at(24), -f64_at(32), -f64_at(40)], [0.1, 0.2, 0.3]);
        // and −accelerometer: +1 g on z, level at rest.
        assert_eq!([-f64_at(48), -f64_at(56), -f64_at(64)], [0.0, 0.0, 9.80665]);
        assert_eq!([f64_at(72), f64_at(80), f64_at(88), f64_at(96)], [0.9, 0.1, -0.2, -0.3], "NED/FRD");
        assert_eq!(f64_at(152), 101_325.0);
        assert_eq!(u16::from_le_bytes([b[192], b[193]]), 1, "one UART byte follows");
        assert_eq!(b[194], b'#');
        let mut lost = Vec::new();
        StatePacket::new(8, 2_000, None, None).encode(&[], &mut lost);
        assert_eq!(u32::from_le_bytes(lost[4..8].try_into().expect("4")), in_flags::NO_IMU, "no IMU, no RC frame");
        assert!((pressure_at(100.0) - 100_129.0).abs() < 1.0, "{}", pressure_at(100.0));
    }

    #[test]
    fn a_reply_is_read_as_the_patch_lays_it_out_and_anything_else_is_refused() {
        assert_eq!(Reply::BYTES, 66, "sizeof(sitlLockstepOut_t)");
        let mut b = [0u8; Reply::BYTES];
        b[..4].copy_from_slice(&MAGIC_OUT.to_le_bytes());
        b[4..8].copy_from_slice(&(out_flags::ARMED | out_flags::ANGLE).to_le_bytes());
        b[8..16].copy_from_slice(&9u64.to_le_bytes());
        b[16..24].copy_from_slice(&7_499_000u64.to_le_bytes());
        for (k, m) in [0.25f32, 0.5, 0.75, 1.0].iter().enumerate() {
            b[24 + 4 * k..28 + 4 * k].copy_from_slice(&m.to_le_bytes());
        }
        b[52..56].copy_from_slice(&7000u32.to_le_bytes());
        b[64..66].copy_from_slice(&12u16.to_le_bytes());
        let r = Reply::decode(&b).expect("a reply");
        assert_eq!(
            (r.seq, r.time_us, r.motors, r.pid_cycles, r.uart_len),
            (9, 7_499_000, [0.25, 0.5, 0.75, 1.0], 7000, 12)
        );
        let s = r.state();
        assert!(s.armed && s.levelling && !s.failsafe && !s.logging);
        b[0] = 0;
        assert_eq!(Reply::decode(&b), None, "not a reply");
    }
}
