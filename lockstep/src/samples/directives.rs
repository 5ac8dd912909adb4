//! The fault directives the clock carries: what the consumer of each link gets, each role's
//! flags and clock error, and the sensor faults, as the orchestrator decided them for one tick.

use iceoryx2::prelude::ZeroCopySend;

use crate::Role;

wire! {
    /// What the consumer of one link gets at one tick, decided by the orchestrator (see
    /// [`crate::faults`]). The default is the nominal lockstep: the producer's sample of this tick.
    #[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ZeroCopySend)]
    #[type_name("quadbench.LinkDirective.v8")]
    #[repr(C)]
    pub struct LinkDirective {
        /// With [`Mode::Deliver`]: use the producer's sample of tick `k − lag_ticks`.
        pub lag_ticks: u32,
        /// A [`Mode`], as `u32`.
        pub mode: u32,
        /// A set of [`Cause`] bits: which faults made this directive (for status and events).
        pub cause: u32,
        /// Reserved, zero.
        pub reserved: u32,
    }
}

wire! {
    /// How one role runs at one tick.
    #[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
    #[type_name("quadbench.RoleDirective.v8")]
    #[repr(C)]
    pub struct RoleDirective {
        /// The error of the role's idea of the period, ppm: its integrators use `T (1 + ppm·1e-6)`.
        pub drift_ppm: f64,
        /// A set of [`RoleFlag`] bits.
        pub flags: u32,
        /// Reserved, zero.
        pub reserved: u32,
    }
}

/// How many measured channels a sensor fault can act on: position (3), yaw, gyroscope (3),
/// accelerometer (3).
pub const SENSOR_CHANNELS: usize = 10;

wire! {
    /// Sensor faults on the measured channels (position, yaw, gyroscope, accelerometer) at one tick.
    #[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
    #[type_name("quadbench.SensorDirective.v8")]
    #[repr(C)]
    pub struct SensorDirective {
        /// Added to each channel (bias plus this tick's noise), in [`SENSOR_CHANNELS`] order:
        /// x, y, z m; ψ rad; gyroscope p, q, r rad/s; accelerometer x, y, z m/s².
        pub offset: [f64; SENSOR_CHANNELS],
        /// Quantization step of each channel (0: none), same order and units.
        pub quantum: [f64; SENSOR_CHANNELS],
        /// Bit `i` set: channel `i` repeats its previous value (stuck sensor).
        pub stuck_mask: u32,
        /// Reserved, zero.
        pub reserved: u32,
    }
}

wire! {
    /// The vehicle's own faults at one tick, which the plant carries out over `[t_k, t_{k+1})`
    /// (every plant: built in, swapped in, Python; see [`crate::PlantTick::vehicle`]). All zero:
    /// nothing has failed.
    #[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
    #[type_name("quadbench.VehicleDirective.v8")]
    #[repr(C)]
    pub struct VehicleDirective {
        /// What is left of each failed rotor's largest thrust, in [0, 1] (0: the motor stopped;
        /// its speed is held at or below `√scale ·` the top speed, thrust going as its square).
        pub rotor_thrust_scale: [f64; crate::samples::MAX_ROTORS],
        /// Bit `i`: rotor `i` has failed, to `rotor_thrust_scale[i]`.
        pub failed_rotors: u32,
        /// Reserved, zero.
        pub reserved: u32,
    }
}

impl VehicleDirective {
    /// What is left of rotor `i`'s largest thrust, if it has failed.
    pub fn failed(&self, i: usize) -> Option<f64> {
        (i < crate::samples::MAX_ROTORS && self.failed_rotors & (1 << i) != 0).then(|| self.rotor_thrust_scale[i])
    }

    /// Rotor `i` failed to `thrust_scale` (the smaller, if it had already failed).
    pub fn fail(&mut self, i: usize, thrust_scale: f64) {
        if i < crate::samples::MAX_ROTORS {
            let left = self.failed(i).map_or(thrust_scale, |s| s.min(thrust_scale));
            self.rotor_thrust_scale[i] = left;
            self.failed_rotors |= 1 << i;
        }
    }
}

wire! {
    /// Every fault the orchestrator schedules for one tick. All zero is the nominal run.
    #[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
    #[type_name("quadbench.Faults.v8")]
    #[repr(C)]
    pub struct FaultDirectives {
        /// Per link, indexed by [`LinkId::index`].
        pub links: [LinkDirective; 4],
        /// Per role, indexed by [`crate::Role`].
        pub roles: [RoleDirective; 3],
        /// Sensor faults on the measurement link.
        pub sensor: SensorDirective,
        /// The receiving role's `drift_ppm`, filled in by its [`crate::Clock`]: what
        /// [`TickSample::period_s`] uses.
        pub local_drift_ppm: f64,
        /// The vehicle's own faults (a failed rotor), for the plant (layout v8).
        pub vehicle: VehicleDirective,
    }
}

/// A faultable link: the index of [`FaultDirectives::links`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum LinkId {
    /// plant → estimator (the measurement).
    Measurement = 0,
    /// estimator → controller (the estimate).
    Estimate = 1,
    /// controller → plant (the command).
    Command = 2,
    /// controller → estimator (the command, one tick late: what a model-based estimator is
    /// driven by).
    Feedback = 3,
}

/// By name (`plant->estimator`, ...), as scenarios write it; what the link carries
/// (`measurement`, ...) is read too.
impl serde::Serialize for LinkId {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

impl<'de> serde::Deserialize<'de> for LinkId {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let name = String::deserialize(d)?;
        LinkId::from_name(&name).ok_or_else(|| {
            let links = LinkId::ALL.map(LinkId::name).join(", ");
            serde::de::Error::custom(format!("unknown link `{name}`; links: {links}"))
        })
    }
}

impl LinkId {
    /// Every link, in tick order.
    pub const ALL: [LinkId; 4] = [LinkId::Measurement, LinkId::Estimate, LinkId::Command, LinkId::Feedback];

    /// The index into [`FaultDirectives::links`].
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The name used in scenarios and events (`plant->estimator`, ...).
    pub const fn name(self) -> &'static str {
        match self {
            LinkId::Measurement => "plant->estimator",
            LinkId::Estimate => "estimator->controller",
            LinkId::Command => "controller->plant",
            LinkId::Feedback => "controller->estimator",
        }
    }

    /// Parses a link's name or the name of what it carries (`measurement`, `estimate`, `command`).
    pub fn from_name(name: &str) -> Option<LinkId> {
        LinkId::ALL.into_iter().find(|l| l.name() == name || l.carries() == name)
    }

    /// What the link carries: `measurement`, `estimate`, `command`.
    pub const fn carries(self) -> &'static str {
        match self {
            LinkId::Measurement => "measurement",
            LinkId::Estimate => "estimate",
            LinkId::Command => "command",
            LinkId::Feedback => "feedback",
        }
    }

    /// The role that publishes on the link.
    pub const fn producer(self) -> Role {
        match self {
            LinkId::Measurement => Role::Plant,
            LinkId::Estimate => Role::Estimator,
            LinkId::Command | LinkId::Feedback => Role::Controller,
        }
    }

    /// The role whose input the link is.
    pub const fn consumer(self) -> Role {
        match self {
            LinkId::Measurement => Role::Estimator,
            LinkId::Estimate => Role::Controller,
            LinkId::Command => Role::Plant,
            LinkId::Feedback => Role::Estimator,
        }
    }
}

impl core::fmt::Display for LinkId {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

/// What the consumer of a link gets ([`LinkDirective::mode`] on the wire).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// Use the producer's sample of tick `k − lag_ticks`.
    Deliver = 0,
    /// Nothing new arrived: use the last sample again (marked stale).
    Hold = 1,
    /// Use an all-zero sample (marked stale and down): e.g. thrust cut while the controller is down.
    Cut = 2,
}

impl Mode {
    /// The mode with wire value `v`, if it is one.
    pub const fn from_wire(v: u32) -> Option<Mode> {
        match v {
            0 => Some(Mode::Deliver),
            1 => Some(Mode::Hold),
            2 => Some(Mode::Cut),
            _ => None,
        }
    }
}

/// Which fault made a link directive ([`LinkDirective::cause`] is a set of these bits).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Cause {
    /// A dropped sample.
    Drop = 1 << 0,
    /// A fixed delay.
    Delay = 1 << 1,
    /// A random, order-preserving delay.
    Jitter = 1 << 2,
    /// One sample missed its deadline.
    Late = 1 << 3,
    /// The producer is down.
    Down = 1 << 4,
}

/// How a role runs at a tick ([`RoleDirective::flags`] is a set of these bits).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RoleFlag {
    /// The role produces nothing new: it repeats its last output.
    Stalled = 1 << 0,
    /// The role's process is down (killed, not yet restarted).
    Down = 1 << 1,
}

impl LinkDirective {
    /// The directive's mode; `None` for a value this layout does not define.
    pub const fn mode(&self) -> Option<Mode> {
        Mode::from_wire(self.mode)
    }
    /// Whether `cause` contributed to this directive.
    pub const fn has(&self, cause: Cause) -> bool {
        self.cause & cause as u32 != 0
    }
}

impl RoleDirective {
    /// Whether `flag` is set.
    pub const fn has(&self, flag: RoleFlag) -> bool {
        self.flags & flag as u32 != 0
    }
}

impl FaultDirectives {
    /// The directive of one link.
    pub const fn link(&self, link: LinkId) -> &LinkDirective {
        &self.links[link.index()]
    }
    /// The directive of one role.
    pub const fn role(&self, role: Role) -> &RoleDirective {
        &self.roles[role as usize]
    }
}
