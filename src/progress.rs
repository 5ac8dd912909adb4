//! A progress bar that appears only on runs longer than a second, and only on a terminal.

use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

pub struct Bar {
    bar: ProgressBar,
    started: Instant,
    shown: bool,
}

impl Bar {
    pub fn new(total: u64) -> Self {
        let bar = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::hidden());
        if let Ok(style) = ProgressStyle::with_template("{bar:40} {pos}/{len} ticks  {per_sec}  eta {eta}") {
            bar.set_style(style);
        }
        Self { bar, started: Instant::now(), shown: false }
    }

    pub fn set(&mut self, ticks: u64) {
        if !self.shown && self.started.elapsed() > Duration::from_secs(1) {
            self.bar.set_draw_target(ProgressDrawTarget::stderr());
            self.shown = true;
        }
        self.bar.set_position(ticks);
    }

    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

impl orchestrator::run::Reporter for Bar {
    fn progress(&mut self, ticks: u64) {
        self.set(ticks);
    }
    fn say(&mut self, line: &str) {
        // Above the bar, which draws itself again below.
        self.bar.suspend(|| eprintln!("{line}"));
    }
}
