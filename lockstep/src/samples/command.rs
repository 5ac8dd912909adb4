//! The controller's output ([`CommandSample`]) and what it may carry besides the command.

use iceoryx2::prelude::ZeroCopySend;

use super::{MAX_ROTORS, as_bytes, unless_zero_after};

wire! {
    /// The controller's output for `[t_k, t_{k+1})`, at the [`level`] it chooses, sample by sample:
    /// the wrench (the paper's: raw law and smoothed, applied command), each rotor's speed, or
    /// normalized motor outputs.
    #[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
    #[type_name("quadbench.Command.v8")]
    #[repr(C)]
    pub struct CommandSample {
        /// `k`.
        pub tick: u64,
        /// See [`status`].
        pub status: u32,
        /// What the command is: one of [`level`] (0, the wrench, is the default).
        pub level: u32,
        /// `ū1`, the thrust the plant must apply (after the smoothing filter (60)), N.
        pub thrust_n: f64,
        /// `(ū2, ū3, ū4)`, the torques the plant must apply, N·m.
        pub torque_nm: [f64; 3],
        /// `u1` of the control law (36), before smoothing, N.
        pub raw_thrust_n: f64,
        /// `(u2, u3, u4)` of the control law, before smoothing, N·m.
        pub raw_torque_nm: [f64; 3],
        /// Per rotor, at [`level::ROTOR_SPEEDS`]: rad/s; at [`level::MOTOR_OUTPUTS`]: 0..1
        /// (layout v6; all zero at the wrench level, and then outside the trace digest).
        pub rotor_cmd: [f64; MAX_ROTORS],
        /// The RC channels a flight controller in the loop flew on, µs (roll, pitch, throttle, yaw,
        /// AUX1..AUX4), recorded and never applied (layout v7; zero without one).
        pub rc_us: [u16; RC_CHANNELS],
        /// What that flight controller says of itself: [`fc_flags`] (layout v7; zero without one).
        pub fc_flags: u32,
        /// Reserved, zero (keeps the layout free of padding).
        pub reserved: u32,
    }
}

/// How many RC channels [`CommandSample::rc_us`] carries.
pub const RC_CHANNELS: usize = 8;

/// Bits of [`CommandSample::fc_flags`]: a flight controller's own state, as it reports it.
pub mod fc_flags {
    /// It reports its state (the other bits mean something).
    pub const REPORTED: u32 = 1 << 0;
    /// Armed.
    pub const ARMED: u32 = 1 << 1;
    /// In a self-levelling mode (Betaflight's ANGLE).
    pub const LEVELLING: u32 = 1 << 2;
    /// Its failsafe is active (its receiver heard no frame for too long).
    pub const FAILSAFE: u32 = 1 << 3;
    /// Its own flight log (a blackbox) is being written.
    pub const LOGGING: u32 = 1 << 4;
}

/// Values of [`CommandSample::level`]: what the plant is asked to do.
pub mod level {
    /// The wrench: `thrust_n` and `torque_nm` (allocated to the rotors when the vehicle has
    /// them).
    pub const WRENCH: u32 = 0;
    /// Each rotor's speed, rad/s, in `rotor_cmd` (the motors' controllers follow it, lagged,
    /// within their limits and the battery's).
    pub const ROTOR_SPEEDS: u32 = 1;
    /// Normalized motor outputs 0..1 in `rotor_cmd`, as an ESC takes them: mapped to a speed by
    /// the vehicle's throttle curve (`plant.rotors.throttle`).
    pub const MOTOR_OUTPUTS: u32 = 2;
    /// Every level, by name, as recordings and errors write them.
    pub const NAMES: [(u32, &str); 3] =
        [(WRENCH, "wrench"), (ROTOR_SPEEDS, "rotor_speeds"), (MOTOR_OUTPUTS, "motor_outputs")];

    /// The name of level `v`, if it is one.
    pub fn name(v: u32) -> Option<&'static str> {
        NAMES.iter().find(|(l, _)| *l == v).map(|(_, n)| *n)
    }
}

impl CommandSample {
    /// The bytes the trace digest covers: without the rotor block at the wrench level with
    /// nothing in it (so every digest of layout v5 holds).
    pub fn digest_bytes(&self) -> &[u8] {
        unless_zero_after(as_bytes(self), core::mem::offset_of!(CommandSample, rotor_cmd))
    }
}
