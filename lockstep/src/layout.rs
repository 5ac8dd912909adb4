//! The wire layouts, described: every sample's iceoryx2 type name, size, alignment and each
//! field's name, offset and type, read from each type's one declaration ([`Described`]). `quadbench layouts` prints them as JSON, and the Python
//! runtime's mirrors are tested against that, so the two cannot drift apart unnoticed.

use core::mem::{align_of, size_of};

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
    pub ty: String,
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

/// The layout of one wire type, from its [`Described`] table.
pub fn of<T: Described + iceoryx2::prelude::ZeroCopySend>() -> TypeLayout {
    TypeLayout {
        rust: core::any::type_name::<T>().rsplit("::").next().unwrap_or_default(),
        type_name: type_name::<T>(),
        size: size_of::<T>(),
        align: align_of::<T>(),
        fields: T::FIELDS
            .iter()
            .map(|f| FieldLayout { name: f.name, offset: f.offset, size: f.size, ty: (f.rust_type)() })
            .collect(),
    }
}

/// Every type on the wire, nested types first.
pub fn all() -> Vec<TypeLayout> {
    vec![
        of::<FrameHeader>(),
        of::<LinkDirective>(),
        of::<RoleDirective>(),
        of::<SensorDirective>(),
        of::<VehicleDirective>(),
        of::<FaultDirectives>(),
        of::<ReferenceSample>(),
        of::<DisturbanceSample>(),
        of::<TickSample>(),
        of::<ClockSample>(),
        of::<StateSample>(),
        of::<MeasurementSample>(),
        of::<EstimateSample>(),
        of::<CommandSample>(),
        of::<HelloSample>(),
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
