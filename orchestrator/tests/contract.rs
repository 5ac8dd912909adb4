//! The component runtime against a real bus: layout checks at connection, lockstep delivery,
//! and nothing left in shared memory.
#![allow(clippy::expect_used)]

use iceoryx2::prelude::ZeroCopySend;
use lockstep::samples::{CommandSample, Sample};
use lockstep::{OutputOf, Runtime, RuntimeError, role};
use orchestrator::bus::{Bus, BusSettings, unique_prefix};

/// A command sample as a component built against an older contract would declare it.
#[derive(Clone, Copy, Debug, Default, ZeroCopySend)]
#[type_name("quadbench.Command.v0")]
#[repr(C)]
struct OldCommand {
    tick: u64,
    thrust_n: f64,
}

impl Sample for OldCommand {
    const TOPIC: &'static str = CommandSample::TOPIC;
    fn tick(&self) -> u64 {
        self.tick
    }
}
impl OutputOf<role::Controller> for OldCommand {}

fn leftovers(prefix: &str) -> Vec<String> {
    std::fs::read_dir("/dev/shm")
        .map(|d| {
            d.flatten().map(|e| e.file_name().to_string_lossy().to_string()).filter(|n| n.starts_with(prefix)).collect()
        })
        .unwrap_or_default()
}

#[test]
fn a_component_built_against_another_layout_is_refused_naming_both_versions() {
    let prefix = unique_prefix();
    let bus = Bus::create(&prefix, BusSettings::default()).expect("bus");
    let rt = Runtime::<role::Controller>::connect(&prefix).expect("connect");
    let err = rt.output::<OldCommand>().err().expect("must be refused");
    let msg = err.to_string();
    assert!(matches!(err, RuntimeError::LayoutMismatch { .. }), "{msg}");
    assert!(msg.contains("quadbench.Command.v0") && msg.contains("quadbench.Command.v8"), "{msg}");
    // The right layout connects, and samples flow with their tick.
    let out = rt.output::<CommandSample>().expect("same layout");
    let mut input = bus.command.input().expect("input");
    out.publish(&CommandSample { tick: 3, thrust_n: 1.5, ..Default::default() }).expect("send");
    assert_eq!(input.wait_for(3).expect("receive").thrust_n, 1.5);
    out.publish(&CommandSample { tick: 9, ..Default::default() }).expect("send");
    assert!(matches!(input.wait_for(4), Err(RuntimeError::Desync { expected: 4, got: 9, .. })));
    drop((out, input, rt));
    bus.close();
    assert!(leftovers(&prefix).is_empty(), "{:?}", leftovers(&prefix));
}

#[test]
fn a_component_without_a_testbench_is_told_so() {
    let prefix = unique_prefix();
    let err = Runtime::<role::Plant>::connect(&prefix).err().expect("no bus");
    assert!(matches!(err, RuntimeError::NoSuchTopic { .. }), "{err}");
    let config = lockstep::iox::config(&prefix).expect("config");
    orchestrator::bus::cleanup_dead_nodes(&config);
    orchestrator::bus::remove_prefixed_files(&config, &prefix);
}
