//! The airframe, at the bottom of the stack so that every role shares one description of it: the
//! rotors (geometry, thrust and drag per rotor, the motors' lag and limits, the allocation of a
//! wrench to rotor speeds with its priority policy, RotorPy's rotor aerodynamics), the rotation
//! `R(η)` body to world, and the named vehicles' preset files. The plant integrates it, the
//! inner loops mix for it, the recordings draw it; none of them needs another's crate for it.
//! Depends on no workspace crate.

pub mod frames;
pub mod rotors;

/// The named vehicles' preset files (`plant.vehicle = "..."`), with their sources in their
/// comments: the one place a vehicle's numbers are written.
pub mod presets {
    /// RotorPy 3.0.0's AscTec Hummingbird.
    pub const HUMMINGBIRD: &str = include_str!("../vehicles/hummingbird.toml");
    /// RotorPy 3.0.0's Crazyflie 2.0.
    pub const CRAZYFLIE: &str = include_str!("../vehicles/crazyflie.toml");
    /// A 5-inch racing quad, for Betaflight in the loop.
    pub const RACER5: &str = include_str!("../vehicles/racer5.toml");
}
