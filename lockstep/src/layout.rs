//! The wire layouts, described: every sample's iceoryx2 type name, size, alignment and each
//! field's name, offset and type. `quadbench layouts` prints them as JSON, and the Python
//! runtime's mirrors are tested against that, so the two cannot drift apart unnoticed.

use core::mem::{align_of, offset_of, size_of};

use serde::Serialize;

use crate::runtime::type_name;
use crate::samples::*;

/// One field of a sample.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct FieldLayout {
    /// Its name.
    pub name: &'static str,
    /// Its offset, bytes.
    pub offset: usize,
    /// Its size, bytes.
    pub size: usize,
    /// Its Rust type (`u64`, `[f64; 3]`, `ReferenceSample`, `[LinkDirective; 3]`).
    #[serde(rename = "type")]
    pub ty: &'static str,
}

/// One sample type.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct TypeLayout {
    /// The Rust type.
    pub rust: &'static str,
    /// The iceoryx2 type name (what a peer must declare).
    pub type_name: String,
    /// `size_of`, bytes.
    pub size: usize,
    /// `align_of`, bytes.
    pub align: usize,
    /// Every field, in order.
    pub fields: Vec<FieldLayout>,
}

macro_rules! layout {
    ($t:ident { $($f:ident : $ty:ty),* $(,)? }) => {
        TypeLayout {
            rust: stringify!($t),
            type_name: type_name::<$t>(),
            size: size_of::<$t>(),
            align: align_of::<$t>(),
            fields: vec![$(FieldLayout {
                name: stringify!($f),
                offset: offset_of!($t, $f),
                size: size_of::<$ty>(),
                ty: stringify!($ty),
            }),*],
        }
    };
}

/// Every type on the wire, nested types first.
pub fn all() -> Vec<TypeLayout> {
    vec![
        layout!(FrameHeader { publish_wall_ns: u64, next_due_wall_ns: u64 }),
        layout!(LinkDirective { lag_ticks: u32, mode: u32, cause: u32, reserved: u32 }),
        layout!(RoleDirective { drift_ppm: f64, flags: u32, reserved: u32 }),
        layout!(SensorDirective { offset: [f64; 10], quantum: [f64; 10], stuck_mask: u32, reserved: u32 }),
        layout!(FaultDirectives {
            links: [LinkDirective; 4],
            roles: [RoleDirective; 3],
            sensor: SensorDirective,
            local_drift_ppm: f64,
        }),
        layout!(ReferenceSample {
            pos_m: [f64; 3],
            vel_mps: [f64; 3],
            acc_mps2: [f64; 3],
            jerk_mps3: [f64; 3],
            snap_mps4: [f64; 3],
            yaw_rad: f64,
            yaw_rate_rad_s: f64,
        }),
        layout!(DisturbanceSample {
            force_world_n: [f64; 3],
            torque_body_nm: [f64; 3],
            wind_world_mps: [f64; 3],
            wind_shear_per_s: [f64; 3],
            wind_ref_altitude_m: f64,
        }),
        layout!(TickSample {
            tick: u64,
            t_ns: u64,
            period_ns: u64,
            flags: u32,
            reserved: u32,
            reference: ReferenceSample,
            disturbance: DisturbanceSample,
            faults: FaultDirectives,
        }),
        layout!(ClockSample { tick: u64, count: u32, reserved: u32, ticks: [TickSample; 16] }),
        layout!(StateSample {
            tick: u64,
            status: u32,
            reserved: u32,
            pos_world_m: [f64; 3],
            vel_world_mps: [f64; 3],
            euler_rad: [f64; 3],
            omega_body_rad_s: [f64; 3],
            acc_world_mps2: [f64; 3],
            applied_thrust_n: f64,
            applied_torque_nm: [f64; 3],
            rotors: u32,
            vehicle_flags: u32,
            rotor_speed_rad_s: [f64; 8],
            rotor_target_rad_s: [f64; 8],
            battery_v: f64,
            battery_current_a: f64,
            battery_used_mah: f64,
        }),
        layout!(MeasurementSample {
            tick: u64,
            status: u32,
            fresh: u32,
            pos_world_m: [f64; 3],
            yaw_rad: f64,
            gyro_body_rad_s: [f64; 3],
            accel_body_mps2: [f64; 3],
            stamp_tick: [u64; 4],
            battery_v: f64,
        }),
        layout!(EstimateSample {
            tick: u64,
            status: u32,
            reserved: u32,
            x_err: [f64; 4],
            y_err: [f64; 4],
            z_err: [f64; 2],
            yaw_err: [f64; 2],
            pos_world_m: [f64; 3],
            vel_world_mps: [f64; 3],
            euler_rad: [f64; 3],
            omega_body_rad_s: [f64; 3],
            acc_world_mps2: [f64; 3],
        }),
        layout!(CommandSample {
            tick: u64,
            status: u32,
            level: u32,
            thrust_n: f64,
            torque_nm: [f64; 3],
            raw_thrust_n: f64,
            raw_torque_nm: [f64; 3],
            rotor_cmd: [f64; 8],
            rc_us: [u16; 8],
            fc_flags: u32,
            reserved: u32,
        }),
        layout!(HelloSample { role: u32, layout_version: u32, pid: u32, reserved: u32 }),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_field_is_listed_and_there_is_no_padding() {
        // Fields back to back from offset 0 up to the size: none missing, none padded.
        for t in all() {
            let mut at = 0;
            for f in &t.fields {
                assert_eq!(f.offset, at, "{}.{}", t.rust, f.name);
                at += f.size;
            }
            assert_eq!(at, t.size, "{}", t.rust);
        }
    }
}
