//! Each wire type described once: [`wire!`] declares the struct and, from the same field list,
//! its table ([`Described::FIELDS`]: every field's name, offset, size, type and how many `f64`s
//! it holds). The layout check (`quadbench layouts`, which the Python mirrors are tested
//! against), the finiteness check of every float a component publishes ([`first_non_finite`])
//! and the recordings' round-trip tests all read that table, so a field added to a sample is
//! seen by each of them without another list to keep in step.

/// A type that may appear in a wire sample: a scalar, an array of them, or another wire type.
pub trait WireType {
    /// How many `f64` values it holds, back to back from its first byte (0 for integers and for
    /// nested samples, which belong to whoever wrote them: the orchestrator's clock, say).
    const F64S: usize = 0;
    /// The width of its scalar, bytes (of each element for an array; 0 for a nested sample).
    const SCALAR_BYTES: usize = 0;
    /// Its Rust name, array lengths as numbers (`[f64; 8]`, `ReferenceSample`).
    fn rust_name() -> String;
}

macro_rules! scalar {
    ($($t:ty),*) => {$(
        impl WireType for $t {
            const SCALAR_BYTES: usize = core::mem::size_of::<$t>();
            fn rust_name() -> String {
                stringify!($t).to_string()
            }
        }
    )*};
}
scalar!(u16, u32, u64);

impl WireType for f64 {
    const F64S: usize = 1;
    const SCALAR_BYTES: usize = 8;
    fn rust_name() -> String {
        "f64".to_string()
    }
}

impl<T: WireType, const N: usize> WireType for [T; N] {
    const F64S: usize = T::F64S * N;
    const SCALAR_BYTES: usize = T::SCALAR_BYTES;
    fn rust_name() -> String {
        format!("[{}; {N}]", T::rust_name())
    }
}

/// One field of a wire type, as [`wire!`] declared it.
#[derive(Clone, Copy, Debug)]
pub struct Field {
    /// Its name.
    pub name: &'static str,
    /// Its offset, bytes.
    pub offset: usize,
    /// Its size, bytes.
    pub size: usize,
    /// How many `f64`s it holds from `offset` (0: not a float field).
    pub f64s: usize,
    /// The width of its scalar (each element's, for an array), bytes; 0 for a nested sample.
    pub scalar_bytes: usize,
    /// Its Rust type's name.
    pub rust_type: fn() -> String,
}

/// A wire type with its field table.
pub trait Described: WireType {
    /// Every field, in declaration order.
    const FIELDS: &'static [Field];
}

/// Declares a `#[repr(C)]` wire struct (its attributes and doc comments as written) and its
/// [`Described`] table from the one field list.
macro_rules! wire {
    (
        $(#[$meta:meta])*
        pub struct $name:ident {
            $( $(#[$fmeta:meta])* pub $field:ident : $ty:ty ),* $(,)?
        }
    ) => {
        $(#[$meta])*
        pub struct $name {
            $( $(#[$fmeta])* pub $field: $ty ),*
        }

        impl $crate::samples::WireType for $name {
            fn rust_name() -> String {
                stringify!($name).to_string()
            }
        }

        impl $crate::samples::Described for $name {
            const FIELDS: &'static [$crate::samples::Field] = &[$(
                $crate::samples::Field {
                    name: stringify!($field),
                    offset: core::mem::offset_of!($name, $field),
                    size: core::mem::size_of::<$ty>(),
                    f64s: <$ty as $crate::samples::WireType>::F64S,
                    scalar_bytes: <$ty as $crate::samples::WireType>::SCALAR_BYTES,
                    rust_type: <$ty as $crate::samples::WireType>::rust_name,
                }
            ),*];
        }
    };
}

/// Reads the `i`th `f64` of `field` from a sample's bytes.
fn f64_at(bytes: &[u8], field: &Field, i: usize) -> f64 {
    let at = field.offset + 8 * i;
    bytes.get(at..at + 8).and_then(|b| <[u8; 8]>::try_from(b).ok()).map_or(f64::NAN, f64::from_ne_bytes)
}

/// Whether every float of `sample` is finite: `x · 0` is 0 for a finite `x` and NaN otherwise, so
/// the sum is 0 exactly when all are (branch-free, for every tick; [`first_non_finite`] names
/// the culprit after).
pub fn all_finite<T: Described + super::Sample>(sample: &T) -> bool {
    let bytes = super::as_bytes(sample);
    let mut zero = 0.0;
    for field in T::FIELDS.iter().filter(|f| f.f64s > 0) {
        // One slice per field, its f64s back to back (no bounds check per number).
        let Some(run) = bytes.get(field.offset..field.offset + 8 * field.f64s) else { return false };
        for b in run.chunks_exact(8) {
            zero += f64::from_ne_bytes(<[u8; 8]>::try_from(b).unwrap_or([0xff; 8])) * 0.0;
        }
    }
    zero == 0.0
}

/// The first float of `sample` that is not finite: its field, with its index in an array field
/// (`rotor_cmd[2]`), and its value.
pub fn first_non_finite<T: Described + super::Sample>(sample: &T) -> Option<(String, f64)> {
    let bytes = super::as_bytes(sample);
    T::FIELDS.iter().find_map(|field| {
        let (i, v) = (0..field.f64s).map(|i| (i, f64_at(bytes, field, i))).find(|(_, v)| !v.is_finite())?;
        let name = if field.size == 8 { field.name.to_string() } else { format!("{}[{i}]", field.name) };
        Some((name, v))
    })
}
