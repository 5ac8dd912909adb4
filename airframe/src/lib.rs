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

    use std::sync::OnceLock;

    /// The Hummingbird's preset, parsed once: where the defaults of `[plant.rotors]`, its
    /// `aero` and the inner loops' model come from (it is the vehicle the rotor model is for).
    fn hummingbird() -> &'static toml::Table {
        static TABLE: OnceLock<toml::Table> = OnceLock::new();
        // The file is compiled in and parsed by a test of this crate: an empty table could only
        // come from a broken build, and every number then reads NaN, which every check refuses.
        TABLE.get_or_init(|| HUMMINGBIRD.parse().unwrap_or_default())
    }

    /// The Hummingbird's value at the dotted `path` (`plant.rotors.k_eta_n_per_rad2_s2`).
    pub fn hummingbird_value(path: &str) -> Option<&'static toml::Value> {
        let mut keys = path.split('.');
        let first = hummingbird().get(keys.next()?)?;
        keys.try_fold(first, |v, k| v.get(k))
    }

    /// The Hummingbird's number at `path`; NaN where its file has none (refused by every check,
    /// naming the field).
    pub fn hummingbird_number(path: &str) -> f64 {
        match hummingbird_value(path) {
            Some(toml::Value::Float(v)) => *v,
            Some(toml::Value::Integer(v)) => *v as f64,
            _ => f64::NAN,
        }
    }

    /// The Hummingbird's `N` numbers at `path`.
    pub fn hummingbird_numbers<const N: usize>(path: &str) -> [f64; N] {
        let list = hummingbird_value(path).and_then(toml::Value::as_array);
        std::array::from_fn(|i| match list.and_then(|l| l.get(i)) {
            Some(toml::Value::Float(v)) => *v,
            Some(toml::Value::Integer(v)) => *v as f64,
            _ => f64::NAN,
        })
    }

    #[cfg(test)]
    mod tests {
        #[test]
        fn every_preset_file_parses_and_the_hummingbirds_numbers_are_read_from_it() {
            for file in [super::HUMMINGBIRD, super::CRAZYFLIE, super::RACER5] {
                assert!(file.parse::<toml::Table>().is_ok());
            }
            assert_eq!(super::hummingbird_number("plant.mass_kg"), 0.5);
            assert_eq!(super::hummingbird_numbers::<3>("plant.inertia_kg_m2"), [3.65e-3, 3.68e-3, 7.03e-3]);
            assert!(super::hummingbird_number("plant.rotors.no_such_key").is_nan());
        }
    }
}
