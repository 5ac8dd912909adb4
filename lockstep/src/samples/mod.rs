//! Every sample exchanged between the testbench's processes.
//!
//! Each type is `#[repr(C)]`, fixed size, made only of `u64`, `u32` and `f64` (arrays of them),
//! laid out so that there is no padding, and carries a `#[type_name]` that ends in the layout
//! version ([`LAYOUT_VERSION`]). iceoryx2 refuses to connect two ports whose type names differ,
//! and the runtime turns that refusal into a message naming both versions.
//!
//! Time on the wire is the integer tick `k` (and `t_ns = k · period_ns`); every sample starts with
//! the tick it belongs to, so a consumer can tell a fresh sample from a stale or lost one.

use iceoryx2::prelude::ZeroCopySend;

#[macro_use]
mod described;
mod command;
mod directives;
pub use command::*;
pub use described::{Described, Field, WireType, all_finite, first_non_finite};
pub use directives::*;

/// The version of the sample layouts below. Bump it on any change to a field's meaning,
/// order or type, and in every `#[type_name]`.
pub const LAYOUT_VERSION: u32 = 8;

wire! {
    /// The iceoryx2 user header of every sample: when it was published, in wall-clock time, and on
    /// a paced run's clock when the next tick is due. Timing lives here, outside the payload, so
    /// that it never enters the trace digest.
    #[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ZeroCopySend)]
    #[type_name("quadbench.Header.v2")]
    #[repr(C)]
    pub struct FrameHeader {
        /// `CLOCK_REALTIME` at publication, ns since the Unix epoch (comparable across processes).
        pub publish_wall_ns: u64,
        /// On the clock of a paced (real-time) run: when the next tick's clock sample is due,
        /// `CLOCK_REALTIME` ns, so that a component can sleep until just before it and meet it
        /// spinning (see [`crate::WaitStrategy`]). 0 on every other sample.
        pub next_due_wall_ns: u64,
    }
}

impl FrameHeader {
    /// A header stamped now.
    #[inline]
    pub fn now() -> Self {
        Self { publish_wall_ns: wall_ns(), next_due_wall_ns: 0 }
    }
}

/// `CLOCK_REALTIME` in ns since the Unix epoch (a vDSO read, no syscall). Only for timing
/// measurements, never for simulation.
#[inline]
pub fn wall_ns() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64)
}

/// A sample that belongs to one tick of the simulated clock.
pub trait Sample: Copy + core::fmt::Debug + ZeroCopySend + 'static {
    /// The iceoryx2 service (topic) the sample travels on.
    const TOPIC: &'static str;
    /// The tick this sample belongs to.
    fn tick(&self) -> u64;
    /// Turns this (earlier) output into the output of a stalled producer at tick `k`: restamped
    /// and flagged [`status::STALLED`]. False for samples a stall does not freeze (the clock,
    /// the plant's true state).
    fn restamp_stalled(&mut self, k: u64) -> bool {
        let _ = k;
        false
    }
}

/// A sample that travels on a faultable link (measurement, estimate, command). Which link is
/// the consumer's: see [`crate::InputOf::LINK`] (the command reaches the plant and the estimator
/// on two links).
pub trait LinkSample: Sample + Default {
    /// The `status` field.
    fn status_mut(&mut self) -> &mut u32;
    /// Re-labels the sample as belonging to tick `k`.
    fn set_tick(&mut self, k: u64);
    /// Applies sensor faults; `memory` is the consumer's last output per channel (stuck values).
    fn corrupt(&mut self, sensor: &SensorDirective, memory: &mut [f64; SENSOR_CHANNELS]) {
        let _ = (sensor, memory);
    }
}

/// Bit flags shared by all samples' `status` fields.
pub mod status {
    /// The producer did not get a fresh input for this tick and reused its last one.
    pub const STALE_INPUT: u32 = 1 << 0;
    /// The producer restarted cold since its previous sample.
    pub const REBOOTED: u32 = 1 << 1;
    /// The producer's input belonged to an earlier tick (a delayed, jittered or late link).
    pub const DELAYED_INPUT: u32 = 1 << 2;
    /// The producer was stalled: this is its previous output again, restamped.
    pub const STALLED: u32 = 1 << 3;
    /// The producer was down (crashed, not yet restarted): the orchestrator or the consumer
    /// stood in for it.
    pub const DOWN: u32 = 1 << 4;
    /// The estimate carries the full-state block (position, velocity, attitude, rates,
    /// acceleration), not only the tracking errors.
    pub const FULL_STATE: u32 = 1 << 5;
    /// The flags a component carries over from its input to its output.
    pub const INPUT_FLAGS: u32 = STALE_INPUT | DELAYED_INPUT;
}

/// Flags of [`TickSample::flags`].
pub mod tick_flags {
    /// No more ticks: every component finishes its loop and exits with status 0.
    pub const STOP: u32 = 1 << 0;
}

wire! {
    /// The desired trajectory at one tick, with its analytic derivatives (what (23), (30), (36) need).
    #[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
    #[type_name("quadbench.Reference.v8")]
    #[repr(C)]
    pub struct ReferenceSample {
        /// `ξ_d`, world frame, m.
        pub pos_m: [f64; 3],
        /// `ξ̇_d`, m/s.
        pub vel_mps: [f64; 3],
        /// `ξ̈_d`, m/s².
        pub acc_mps2: [f64; 3],
        /// `ξ_d⁽³⁾`, m/s³.
        pub jerk_mps3: [f64; 3],
        /// `ξ_d⁽⁴⁾`, m/s⁴.
        pub snap_mps4: [f64; 3],
        /// `ψ_d`, rad.
        pub yaw_rad: f64,
        /// `ψ̇_d`, rad/s.
        pub yaw_rate_rad_s: f64,
    }
}

wire! {
    /// External disturbances the orchestrator applies to the plant for one tick.
    ///
    /// Force-based models act directly (`force_world_n`); velocity-based ones (gusts, turbulence,
    /// shear) give the air's velocity, which the plant turns into a force through its drag model
    /// from its own airspeed. The air velocity at the vehicle's altitude `z` is
    /// `wind_world_mps + wind_shear_per_s · (z − wind_ref_altitude_m)`: the orchestrator publishes
    /// ahead of the vehicle, so it linearizes the altitude profile around the reference altitude.
    #[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
    #[type_name("quadbench.Disturbance.v8")]
    #[repr(C)]
    pub struct DisturbanceSample {
        /// Force in the world frame (the paper's wind `d_F`), N.
        pub force_world_n: [f64; 3],
        /// Torque in the body frame (`d_τ`), N·m.
        pub torque_body_nm: [f64; 3],
        /// Air velocity at `wind_ref_altitude_m`, world frame, m/s.
        pub wind_world_mps: [f64; 3],
        /// `∂v_wind/∂z`, world frame, 1/s.
        pub wind_shear_per_s: [f64; 3],
        /// The altitude `wind_world_mps` holds at, m.
        pub wind_ref_altitude_m: f64,
    }
}

wire! {
    /// One tick of the clock: the orchestrator publishes them ahead of time (a window of ticks, in
    /// [`ClockSample`] batches), every component consumes them. It is the only source of simulated
    /// time: components never read the wall clock.
    #[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
    #[type_name("quadbench.Tick.v8")]
    #[repr(C)]
    pub struct TickSample {
        /// `k`.
        pub tick: u64,
        /// `t_k = k · period_ns`, ns.
        pub t_ns: u64,
        /// The control period `T`, ns.
        pub period_ns: u64,
        /// See [`tick_flags`].
        pub flags: u32,
        /// Reserved, zero (keeps the layout free of padding).
        pub reserved: u32,
        /// The reference at `t_k`.
        pub reference: ReferenceSample,
        /// The disturbance acting on the plant over `[t_k, t_{k+1})`.
        pub disturbance: DisturbanceSample,
        /// The faults of this tick. Not part of the trace digest (their effects are): see
        /// [`TickSample::digest_bytes`].
        pub faults: FaultDirectives,
    }
}

impl TickSample {
    /// `t_k` in seconds.
    pub fn t_s(&self) -> f64 {
        self.t_ns as f64 * 1e-9
    }
    /// `T` in seconds, as the receiving role sees it (with its clock drift, if any).
    pub fn period_s(&self) -> f64 {
        self.period_ns as f64 * 1e-9 * (1.0 + self.faults.local_drift_ppm * 1e-6)
    }

    /// The bytes the trace digest covers: clock, reference and disturbance, not the directives.
    pub fn digest_bytes(&self) -> &[u8] {
        &as_bytes(self)[..core::mem::offset_of!(TickSample, faults)]
    }
    /// Whether this is the end-of-run marker.
    pub fn is_stop(&self) -> bool {
        self.flags & tick_flags::STOP != 0
    }
}

/// At most how many ticks one [`ClockSample`] carries.
pub const CLOCK_BATCH_TICKS: usize = 16;

wire! {
    /// What the clock topic carries: up to [`CLOCK_BATCH_TICKS`] consecutive ticks in one sample.
    ///
    /// The orchestrator publishes the clock a window ahead of the components, so it has many ticks
    /// to hand out at once; one sample per tick cost it a loan, a send and a reclaim each (its
    /// largest share of work per tick, 42 % in its profile) and every component a receive per tick.
    /// Measured against one tick per sample (`paper-wind-smc`, recording on, seven sets of
    /// interleaved rounds, median ticks/s): −4 to +11 %, +3 % on average, at the edge of the
    /// noise of the 2-core VM it was measured on; it stays for the work it removes. A batch ends early at a crash barrier (no tick past it may be out) and at
    /// the end of the run; a paced run sends one tick per sample, when it is due, and its header
    /// says when the next one is.
    #[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
    #[type_name("quadbench.Clock.v8")]
    #[repr(C)]
    pub struct ClockSample {
        /// The tick of `ticks[0]`.
        pub tick: u64,
        /// How many of `ticks` are in use, 1 to [`CLOCK_BATCH_TICKS`].
        pub count: u32,
        /// Reserved, zero.
        pub reserved: u32,
        /// Ticks `tick`, `tick + 1`, …: the first `count` are the batch, the rest are zero.
        pub ticks: [TickSample; CLOCK_BATCH_TICKS],
    }
}

impl Default for ClockSample {
    fn default() -> Self {
        Self { tick: 0, count: 0, reserved: 0, ticks: [TickSample::default(); CLOCK_BATCH_TICKS] }
    }
}

impl ClockSample {
    /// A batch of one tick (the end-of-run marker, say).
    pub fn single(tick: TickSample) -> Self {
        let mut batch = Self { tick: tick.tick, count: 1, ..Self::default() };
        batch.ticks[0] = tick;
        batch
    }

    /// The ticks of the batch.
    pub fn batch(&self) -> &[TickSample] {
        &self.ticks[..(self.count as usize).min(CLOCK_BATCH_TICKS)]
    }
}

wire! {
    /// The plant's full true state at `t_k` (for recording and for full-state controllers).
    #[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
    #[type_name("quadbench.State.v8")]
    #[repr(C)]
    pub struct StateSample {
        /// `k`.
        pub tick: u64,
        /// See [`status`].
        pub status: u32,
        /// Reserved, zero.
        pub reserved: u32,
        /// `ξ`, world frame, m.
        pub pos_world_m: [f64; 3],
        /// `ξ̇`, world frame, m/s.
        pub vel_world_mps: [f64; 3],
        /// `η = (φ, θ, ψ)`, rad.
        pub euler_rad: [f64; 3],
        /// `ω = (p, q, r)`, body frame, rad/s.
        pub omega_body_rad_s: [f64; 3],
        /// `ξ̈` at `t_k` under the input and the disturbance of the last step, world frame, m/s².
        pub acc_world_mps2: [f64; 3],
        /// Thrust applied over `[t_{k−1}, t_k)` (after the rotor layer), N.
        pub applied_thrust_n: f64,
        /// Torques applied over `[t_{k−1}, t_k)`, N·m.
        pub applied_torque_nm: [f64; 3],
        /// The vehicle block (layout v6; all zero on a vehicle without rotors, and then outside
        /// the trace digest: see [`StateSample::digest_bytes`]). How many rotors the vehicle has.
        pub rotors: u32,
        /// See [`vehicle_flags`]: ground contact, the allocation's saturation, the battery's state.
        pub vehicle_flags: u32,
        /// Each rotor's speed at `t_k`, rad/s (the first [`StateSample::rotors`]).
        pub rotor_speed_rad_s: [f64; MAX_ROTORS],
        /// The speed each motor was driven toward over `[t_{k−1}, t_k)`, rad/s: the command after
        /// the command level's conversion, the allocation, the battery's ceiling, the limits and
        /// the motor noise.
        pub rotor_target_rad_s: [f64; MAX_ROTORS],
        /// The battery's terminal voltage at `t_k`, V (0 without a battery).
        pub battery_v: f64,
        /// The current drawn from the battery over the last period, A.
        pub battery_current_a: f64,
        /// The charge drawn since the start, mA·h.
        pub battery_used_mah: f64,
    }
}

/// At most how many rotors a vehicle has (the length of the rotor arrays on the wire).
pub const MAX_ROTORS: usize = 8;

/// Bits of [`StateSample::vehicle_flags`].
pub mod vehicle_flags {
    /// The vehicle rests on (or touches) the ground.
    pub const GROUND_CONTACT: u32 = 1 << 0;
    /// The allocation scaled the yaw torque down (the first thing given up).
    pub const SATURATED_YAW: u32 = 1 << 1;
    /// The allocation scaled roll and pitch down too.
    pub const SATURATED_ROLL_PITCH: u32 = 1 << 2;
    /// Even the thrust could not be met: rotors clipped at their limits.
    pub const SATURATED_THRUST: u32 = 1 << 3;
    /// A rotor's target was above the speed the battery's voltage can reach, and capped.
    pub const BATTERY_LIMITED: u32 = 1 << 4;
    /// The battery is empty (its open-circuit voltage at the cut-off).
    pub const BATTERY_EMPTY: u32 = 1 << 5;
    /// Rotor `i`'s speed command was outside the motors' limits and clamped to them (bit 8 + i,
    /// one per rotor up to `MAX_ROTORS`): what an ESC does, and what the testbench counts.
    pub const CLAMPED_ROTOR_0: u32 = 1 << 8;

    /// The bit of [`CLAMPED_ROTOR_0`] for rotor `i`.
    pub const fn clamped(i: usize) -> u32 {
        CLAMPED_ROTOR_0 << i
    }
}

impl StateSample {
    /// The attitude as the quaternion `(x, y, z, w)` of `R = Rz(ψ) Ry(θ) Rx(φ)`, body to world
    /// ([`crate::frames::quaternion_xyzw`]). The wire carries the Euler angles, which the
    /// digest covers; every reader gets the quaternion from this one function.
    pub fn quaternion_xyzw(&self) -> [f64; 4] {
        crate::frames::quaternion_xyzw(self.euler_rad)
    }

    /// The bytes the trace digest covers: the whole sample, or, when the vehicle block is all
    /// zero (the paper's vehicle, no rotors), the part before it, so that every digest of layout
    /// v5 holds.
    pub fn digest_bytes(&self) -> &[u8] {
        unless_zero_after(as_bytes(self), core::mem::offset_of!(StateSample, rotors))
    }
}

/// `bytes` without its tail from `from` on when that tail is all zero: a block a later layout
/// added is hashed only when it carries something.
pub(crate) fn unless_zero_after(bytes: &[u8], from: usize) -> &[u8] {
    if bytes[from..].iter().all(|b| *b == 0) { &bytes[..from] } else { bytes }
}

wire! {
    /// What the plant's sensors report at `t_k`: position and yaw (the paper's output feedback) and,
    /// when the scenario declares one, an IMU. Each reading is the latest the sensor has delivered by
    /// `t_k`: `fresh` says which were delivered this tick, `stamp_tick` when each was sampled (a
    /// sensor's latency and rate make it older than `tick`). The paper's setting, the default, is
    /// position and yaw sampled exactly every tick (both fresh, stamped `tick`) and no IMU (zeros).
    #[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
    #[type_name("quadbench.Measurement.v8")]
    #[repr(C)]
    pub struct MeasurementSample {
        /// `k`.
        pub tick: u64,
        /// See [`status`].
        pub status: u32,
        /// See [`fresh`]: the readings delivered this tick.
        pub fresh: u32,
        /// Measured `(x, y, z)`, world frame, m.
        pub pos_world_m: [f64; 3],
        /// Measured `ψ`, rad.
        pub yaw_rad: f64,
        /// Gyroscope: body rates `(p, q, r)`, rad/s.
        pub gyro_body_rad_s: [f64; 3],
        /// Accelerometer: specific force (non-gravitational acceleration) in the body frame, m/s².
        pub accel_body_mps2: [f64; 3],
        /// The tick each reading was sampled at: position, yaw, gyroscope, accelerometer (the
        /// order of [`fresh::ALL`]).
        pub stamp_tick: [u64; 4],
        /// The battery's voltage as the flight controller reads it, V (layout v6; zero without a
        /// battery, and then outside the trace digest). Sampled every tick, flagged
        /// [`fresh::BATTERY`].
        pub battery_v: f64,
    }
}

impl MeasurementSample {
    /// The bytes the trace digest covers: without the battery's reading when there is none.
    pub fn digest_bytes(&self) -> &[u8] {
        unless_zero_after(as_bytes(self), core::mem::offset_of!(MeasurementSample, battery_v))
    }

    /// Whether reading `bit` (one of [`fresh`]) was delivered this tick.
    #[inline]
    pub fn is_fresh(&self, bit: u32) -> bool {
        self.fresh & bit != 0
    }
}

/// Bits of [`MeasurementSample::fresh`], in the order of [`MeasurementSample::stamp_tick`].
pub mod fresh {
    /// Position.
    pub const POSITION: u32 = 1 << 0;
    /// Yaw.
    pub const YAW: u32 = 1 << 1;
    /// Gyroscope.
    pub const GYRO: u32 = 1 << 2;
    /// Accelerometer.
    pub const ACCEL: u32 = 1 << 3;
    /// Every sensor, in stamp order.
    pub const ALL: [u32; 4] = [POSITION, YAW, GYRO, ACCEL];
    /// The battery's voltage (stamped with the sample's own tick).
    pub const BATTERY: u32 = 1 << 4;
}

wire! {
    /// The estimator's output (57)-(58): tracking errors and their estimated derivatives, and, from
    /// a full-state estimator (flagged [`status::FULL_STATE`]), the vehicle's estimated state.
    #[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
    #[type_name("quadbench.Estimate.v8")]
    #[repr(C)]
    pub struct EstimateSample {
        /// `k`.
        pub tick: u64,
        /// See [`status`].
        pub status: u32,
        /// Reserved, zero.
        pub reserved: u32,
        /// `(x̃, x̃'ₑ, x̃''ₑ, x̃'''ₑ)`: m, m/s, m/s², m/s³.
        pub x_err: [f64; 4],
        /// `(ỹ, ỹ'ₑ, ỹ''ₑ, ỹ'''ₑ)`.
        pub y_err: [f64; 4],
        /// `(z̃, z̃'ₑ)`.
        pub z_err: [f64; 2],
        /// `(ψ − ψ_d, ψ̇ₑ − ψ̇_d)`: rad, rad/s.
        pub yaw_err: [f64; 2],
        /// Estimated `ξ`, world frame, m (full state only, as the rest of this block).
        pub pos_world_m: [f64; 3],
        /// Estimated `ξ̇`, m/s.
        pub vel_world_mps: [f64; 3],
        /// Estimated `(φ, θ, ψ)`, rad.
        pub euler_rad: [f64; 3],
        /// Estimated body rates, rad/s.
        pub omega_body_rad_s: [f64; 3],
        /// Estimated `ξ̈` (everything that accelerates the vehicle, the wind included), m/s².
        pub acc_world_mps2: [f64; 3],
    }
}

wire! {
    /// Sent once by every component when all its ports are open: the orchestrator starts the clock
    /// only when each role has said hello with the layout version it was built against.
    /// This type's layout never changes (its name has no version) so that a mismatch can be reported.
    #[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
    #[type_name("quadbench.Hello")]
    #[repr(C)]
    pub struct HelloSample {
        /// The role's index, see [`crate::Role`].
        pub role: u32,
        /// The [`LAYOUT_VERSION`] the component was built against.
        pub layout_version: u32,
        /// The component's process id.
        pub pid: u32,
        /// What it declares it does: bits of [`capabilities`] (0: a component that declares
        /// nothing, taken to do anything its role may).
        pub capabilities: u32,
    }
}

impl EstimateSample {
    /// The estimated attitude as the quaternion `(x, y, z, w)` of `R(η)`, body to world, as
    /// [`StateSample::quaternion_xyzw`] (meaningful with [`status::FULL_STATE`]).
    pub fn quaternion_xyzw(&self) -> [f64; 4] {
        crate::frames::quaternion_xyzw(self.euler_rad)
    }
}

/// Bits of [`HelloSample::capabilities`].
pub mod capabilities;

macro_rules! ticked {
    ($ty:ty, $topic:expr) => {
        impl Sample for $ty {
            const TOPIC: &'static str = $topic;
            #[inline]
            fn tick(&self) -> u64 {
                self.tick
            }
        }
    };
}

macro_rules! ticked_status {
    ($ty:ty, $topic:expr) => {
        impl Sample for $ty {
            const TOPIC: &'static str = $topic;
            #[inline]
            fn tick(&self) -> u64 {
                self.tick
            }
            fn restamp_stalled(&mut self, k: u64) -> bool {
                self.tick = k;
                self.status |= status::STALLED;
                true
            }
        }
    };
}

ticked!(ClockSample, "quadbench/tick");
// A tick travels inside a `ClockSample` on the clock's topic; it is a `Sample` for the trace
// (its bytes are hashed and logged), not a payload of its own.
ticked!(TickSample, "quadbench/tick");
ticked!(StateSample, "quadbench/state");
ticked_status!(MeasurementSample, "quadbench/measurement");
ticked_status!(EstimateSample, "quadbench/estimate");
ticked_status!(CommandSample, "quadbench/command");

macro_rules! linked {
    ($ty:ty $(, $corrupt:path)?) => {
        impl LinkSample for $ty {
            fn status_mut(&mut self) -> &mut u32 {
                &mut self.status
            }
            fn set_tick(&mut self, k: u64) {
                self.tick = k;
            }
            $(
                fn corrupt(&mut self, sensor: &SensorDirective, memory: &mut [f64; SENSOR_CHANNELS]) {
                    $corrupt(self, sensor, memory)
                }
            )?
        }
    };
}

// The measurement's link is implemented in `crate::faults`, where its sensor faults are applied
// with every other fault (so that the samples know nothing of the faults).
linked!(EstimateSample);
linked!(CommandSample);

/// The service that carries [`HelloSample`]s.
pub const HELLO_TOPIC: &str = "quadbench/hello";

impl Sample for HelloSample {
    const TOPIC: &'static str = HELLO_TOPIC;
    /// Hello belongs to no tick.
    fn tick(&self) -> u64 {
        0
    }
}

/// Views a sample as the bytes it is on the wire (for hashing and recording).
pub fn as_bytes<T: Sample>(sample: &T) -> &[u8] {
    bytes_of(sample)
}

/// Reads a sample back from the bytes [`as_bytes`] gave (`None` if the length is not the
/// sample's): what a tick log holds.
pub fn from_bytes<T: Sample>(bytes: &[u8]) -> Option<T> {
    if bytes.len() != core::mem::size_of::<T>() {
        return None;
    }
    #[allow(unsafe_code)]
    // SAFETY: the length is the sample's; every `Sample` is `repr(C)` and made only of `u32`,
    // `u64` and `f64` fields with no padding, so any bit pattern is a valid value, and
    // `read_unaligned` needs no alignment of `bytes`.
    Some(unsafe { core::ptr::read_unaligned(bytes.as_ptr().cast::<T>()) })
}

/// The `#[type_name]` of a sample (its layout version in it), for files that carry samples.
pub fn type_name<T: Sample>() -> &'static str {
    #[allow(unsafe_code)]
    // SAFETY: `type_name` only reads the constant set by `#[type_name]`.
    unsafe {
        <T as ZeroCopySend>::type_name()
    }
}

#[allow(unsafe_code)]
fn bytes_of<T: Sample>(sample: &T) -> &[u8] {
    // SAFETY: every `Sample` in this module is `repr(C)`, `Copy`, made only of `u32`, `u64` and
    // `f64` fields ordered so that there is no padding (checked by `layouts_have_no_padding`), so
    // all of its bytes are initialized and the slice lives no longer than the borrow.
    unsafe { core::slice::from_raw_parts((sample as *const T).cast::<u8>(), core::mem::size_of::<T>()) }
}

#[cfg(test)]
mod tests;
