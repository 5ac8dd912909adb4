//! Every field of every sample a run records survives the MCAP and comes back bit for bit, read
//! from the wire's own table (`lockstep::samples::Described`): a field added to a sample and
//! forgotten by the MCAP writer or reader fails here, by name.
#![allow(clippy::expect_used)]

use lockstep::samples::{self, Described, DisturbanceSample, Field, MAX_ROTORS, ReferenceSample, Sample, TickSample};
use trace::TickRecord;

/// Fills every field of `s` with a value no other field holds (floats with a fraction, so an
/// integer path cannot fake them), leaving `keep` as it is.
fn fill<T: Sample + Described>(s: &mut T, seed: &mut u64, keep: &[&str]) {
    let mut bytes = samples::as_bytes(s).to_vec();
    fill_bytes(&mut bytes, 0, T::FIELDS, seed, keep);
    *s = samples::from_bytes(&bytes).expect("same length");
}

/// [`fill`] on the fields `fields` of a type at `base` in `bytes`.
fn fill_bytes(bytes: &mut [u8], base: usize, fields: &[Field], seed: &mut u64, keep: &[&str]) {
    for field in fields.iter().filter(|f| !keep.contains(&f.name) && f.name != "reserved") {
        let offset = base + field.offset;
        if field.f64s > 0 {
            for i in 0..field.f64s {
                *seed += 1;
                let at = offset + 8 * i;
                bytes[at..at + 8].copy_from_slice(&(*seed as f64 + 0.375).to_ne_bytes());
            }
        } else if (field.rust_type)().contains("Sample") {
            continue; // a nested sample: filled through its own table
        } else {
            // Integers, element by element at their width.
            let width = match (field.rust_type)().trim_start_matches('[') {
                t if t.starts_with("u16") => 2,
                t if t.starts_with("u32") => 4,
                _ => 8,
            };
            for at in (offset..offset + field.size).step_by(width) {
                *seed += 1;
                bytes[at..at + width].copy_from_slice(&seed.to_le_bytes()[..width]);
            }
        }
    }
}

/// The fields of `a` and `b` that differ.
fn differing<T: Sample + Described>(what: &str, a: &T, b: &T) -> Vec<String> {
    let (a, b) = (samples::as_bytes(a), samples::as_bytes(b));
    T::FIELDS
        .iter()
        .filter(|f: &&Field| a[f.offset..f.offset + f.size] != b[f.offset..f.offset + f.size])
        .map(|f| format!("{what}.{}", f.name))
        .collect()
}

#[test]
fn every_field_of_every_recorded_sample_comes_back_from_the_mcap_bit_for_bit() {
    let mut r = TickRecord::default();
    let mut seed = 0;
    // The reference and the disturbance, inside the tick (the fault directives are outside the
    // digest and not recorded as such: their effects are).
    let mut tick = samples::as_bytes(&r.tick).to_vec();
    let at = |name: &str| TickSample::FIELDS.iter().find(|f| f.name == name).expect("field").offset;
    fill_bytes(&mut tick, at("reference"), ReferenceSample::FIELDS, &mut seed, &[]);
    fill_bytes(&mut tick, at("disturbance"), DisturbanceSample::FIELDS, &mut seed, &[]);
    r.tick = samples::from_bytes(&tick).expect("same length");
    // The rotor block is recorded for the rotors the vehicle has: all of them here.
    fill(&mut r.state, &mut seed, &["tick", "rotors"]);
    r.state.rotors = MAX_ROTORS as u32;
    fill(&mut r.measurement, &mut seed, &["tick"]);
    fill(&mut r.estimate, &mut seed, &["tick"]);
    fill(&mut r.command, &mut seed, &["tick"]);
    r.tick.period_ns = 1_000_000;
    r.timing = trace::HopTiming { plant_ns: 11, estimator_ns: 12, controller_ns: 13, tick_ns: 14 };

    let dir = std::env::temp_dir().join(format!("qb-mcap-fields-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let path = dir.join("fields.mcap");
    let mut out = recording::mcap_out::McapOut::create(&path, &recording::RecordingConfig::default()).expect("create");
    out.tick(&r).expect("tick");
    out.finish().expect("finish");
    let back = recording::mcap_in::read(&path).expect("read");
    let _ = std::fs::remove_dir_all(&dir);
    let got = back.ticks.first().expect("one tick");

    let mut lost = differing("tick", &r.tick, &got.tick);
    lost.retain(|f| f != "tick.faults");
    lost.extend(differing("state", &r.state, &got.state));
    lost.extend(differing("measurement", &r.measurement, &got.measurement));
    lost.extend(differing("estimate", &r.estimate, &got.estimate));
    lost.extend(differing("command", &r.command, &got.command));
    assert!(lost.is_empty(), "not carried by the MCAP: {lost:?}");
    assert_eq!(got.timing, r.timing);
}
