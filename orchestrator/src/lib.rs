//! The orchestrator: scenarios, the world (clock, reference, wind), the in-process reference
//! loop, the multi-process supervisor, and what a run leaves behind (metrics, digest, summary).
//!
//! ```
//! use orchestrator::{scenario, sim, trace::Tally};
//! let s = scenario::load("paper-calm", &["duration_s=0.5".to_string()]).unwrap().scenario;
//! let mut tally = Tally::new(s.settle_window_s());
//! sim::run(&s, &mut tally, |_| {}).unwrap();
//! assert_eq!(tally.ticks(), 500);
//! ```
//!
//! Layering: the top of the stack. It depends on the contract, the role crates and nothing above.
#![warn(missing_docs)]

pub mod assemble;
pub mod bus;
pub mod envelope;
pub mod faults;
pub mod field;
pub mod random;
pub mod reference;
pub mod scenario;
pub mod sim;
pub mod summary;
pub mod supervisor;
pub mod sweep;
pub mod tally;
pub mod time;
pub mod wind;
pub mod world;

use trace::TickRecord;

/// What a run reports to while it runs: every completed tick in order, events, progress.
pub trait Observer {
    /// A completed tick.
    fn tick(&mut self, record: &TickRecord);
    /// A component or fault event.
    fn event(&mut self, event: trace::Event) {
        let _ = event;
    }
    /// Ticks completed so far (called now and then).
    fn progress(&mut self, ticks: u64) {
        let _ = ticks;
    }
}
