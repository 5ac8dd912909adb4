//! The layouts: no padding, versioned names, what the digest covers.

use super::*;
use core::mem::size_of;

#[test]
fn layouts_have_no_padding() {
    // Sum of field sizes equals the struct size: no padding bytes to hash or leak.
    assert_eq!(size_of::<ReferenceSample>(), 17 * 8);
    assert_eq!(size_of::<DisturbanceSample>(), 13 * 8);
    assert_eq!(size_of::<LinkDirective>(), 4 * 4);
    assert_eq!(size_of::<RoleDirective>(), 8 + 2 * 4);
    assert_eq!(size_of::<SensorDirective>(), 20 * 8 + 2 * 4);
    assert_eq!(size_of::<VehicleDirective>(), MAX_ROTORS * 8 + 2 * 4);
    assert_eq!(size_of::<FaultDirectives>(), 4 * 16 + 3 * 16 + 168 + 8 + 72);
    assert_eq!(size_of::<TickSample>(), 3 * 8 + 2 * 4 + 17 * 8 + 13 * 8 + 360);
    assert_eq!(size_of::<ClockSample>(), 8 + 2 * 4 + CLOCK_BATCH_TICKS * size_of::<TickSample>());
    assert_eq!(size_of::<StateSample>(), 8 + 2 * 4 + 19 * 8 + 2 * 4 + 19 * 8);
    assert_eq!(size_of::<MeasurementSample>(), 8 + 2 * 4 + 10 * 8 + 4 * 8 + 8);
    assert_eq!(size_of::<EstimateSample>(), 8 + 2 * 4 + 27 * 8);
    assert_eq!(size_of::<CommandSample>(), 8 + 2 * 4 + 8 * 8 + MAX_ROTORS * 8 + RC_CHANNELS * 2 + 2 * 4);
    assert_eq!(size_of::<HelloSample>(), 16);
}

#[test]
fn type_names_carry_the_layout_version() {
    use iceoryx2::prelude::ZeroCopySend;
    let suffix = format!(".v{LAYOUT_VERSION}");
    #[allow(unsafe_code)]
    // SAFETY: `type_name` only reads the constant set by `#[type_name]`.
    let names = unsafe {
        [
            <TickSample as ZeroCopySend>::type_name(),
            <ClockSample as ZeroCopySend>::type_name(),
            <StateSample as ZeroCopySend>::type_name(),
            <MeasurementSample as ZeroCopySend>::type_name(),
            <EstimateSample as ZeroCopySend>::type_name(),
            <CommandSample as ZeroCopySend>::type_name(),
        ]
    };
    for name in names {
        assert!(name.ends_with(&suffix), "{name}");
    }
}

#[test]
fn the_v6_blocks_enter_the_digest_only_when_they_carry_something() {
    // The paper's vehicle at the wrench level hashes exactly its v5 bytes.
    let c = CommandSample { tick: 3, thrust_n: 9.81, ..Default::default() };
    assert_eq!(c.digest_bytes().len(), core::mem::offset_of!(CommandSample, rotor_cmd));
    let mut speeds = c;
    speeds.level = level::ROTOR_SPEEDS;
    assert_eq!(speeds.digest_bytes().len(), core::mem::offset_of!(CommandSample, rotor_cmd));
    assert_ne!(speeds.digest_bytes(), c.digest_bytes(), "the level is in the v5 part (its reserved word)");
    speeds.rotor_cmd[7] = 1.0;
    assert_eq!(speeds.digest_bytes().len(), size_of::<CommandSample>());
    // The v7 flight-controller block is in the same tail: hashed when it carries something.
    let flown = CommandSample { rc_us: [1500; RC_CHANNELS], ..c };
    assert_eq!(flown.digest_bytes().len(), size_of::<CommandSample>());
    let reported = CommandSample { fc_flags: fc_flags::REPORTED, ..c };
    assert_ne!(reported.digest_bytes(), c.digest_bytes());
    let s = StateSample { tick: 1, ..Default::default() };
    assert_eq!(s.digest_bytes().len(), core::mem::offset_of!(StateSample, rotors));
    let s = StateSample { battery_used_mah: 1e-300, ..s };
    assert_eq!(s.digest_bytes().len(), size_of::<StateSample>());
    let m = MeasurementSample { battery_v: 16.8, ..Default::default() };
    assert_eq!(m.digest_bytes().len(), size_of::<MeasurementSample>());
    assert_eq!(MeasurementSample::default().digest_bytes().len(), size_of::<MeasurementSample>() - 8);
}

#[test]
fn bytes_cover_the_whole_sample() {
    let m = MeasurementSample { tick: 7, yaw_rad: 1.0, ..Default::default() };
    let b = as_bytes(&m);
    assert_eq!(b.len(), size_of::<MeasurementSample>());
    assert_eq!(&b[0..8], &7u64.to_ne_bytes());
}
