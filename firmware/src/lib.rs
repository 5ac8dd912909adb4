//! Real flight firmware in the loop (issue 27's first layer): Betaflight 4.6.0's software-in-the-loop
//! build, run as a child process and spoken to over its own protocol.
//!
//! - [`protocol`]: the packets of `src/platform/SIMULATOR/target/SITL/target.h` (`fdm_packet` in,
//!   `rc_packet` in, `servo_packet` out), bit for bit, and the frames the firmware expects.
//! - [`sitl`]: the firmware as a child: started in a folder of its own (its `eeprom.bin` and its
//!   log land there), ready when its first serial port listens, configured through its CLI
//!   (`save` writes the EEPROM and reboots it: it is started again), and stepped in lockstep: one
//!   state packet out, one motor packet back, when built with `SIMULATOR_GYROPID_SYNC`.
//!
//! - [`msp`]: the firmware's own report of itself (`MSP_STATUS`: armed, its modes, its PID
//!   cycle), read without blocking.
//! - [`pilot`]: the sticks, from a position loop in angle mode (replaceable).
//! - `betaflight-bridge` (the binary): the controller-role component with the firmware as its
//!   child.
//!
//! Layering: depends on the contract (`lockstep`) only.
#![warn(missing_docs)]

pub mod msp;
pub mod pilot;
pub mod protocol;
pub mod sitl;
