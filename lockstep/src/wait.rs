//! How a component waits for its inputs, and how it notices that its run is gone.

use std::time::Duration;

use crate::RuntimeError;

/// How a consumer waits for its next sample.
///
/// On a machine with fewer cores than busy processes, a pure busy-wait would starve the process
/// that holds the token, so every spinning wait yields the core (`sched_yield`) between polls.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WaitStrategy {
    /// Sleep on the topic's iceoryx2 event until the producer notifies. Lowest CPU, highest latency.
    Block,
    /// Poll the subscriber, yielding the core between polls; producers skip the notify syscall.
    Spin,
    /// Poll and yield for up to `spin` (wall time), then sleep on the event.
    Hybrid {
        /// How long to spin before blocking.
        spin: Duration,
    },
}

impl Default for WaitStrategy {
    fn default() -> Self {
        WaitStrategy::Hybrid { spin: Duration::from_micros(50) }
    }
}

impl WaitStrategy {
    /// Parses `block`, `spin`, `hybrid` or `hybrid:<µs>`.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "block" => Some(WaitStrategy::Block),
            "spin" => Some(WaitStrategy::Spin),
            "hybrid" => Some(WaitStrategy::default()),
            _ => s
                .strip_prefix("hybrid:")
                .and_then(|us| us.parse::<u64>().ok())
                .map(|us| WaitStrategy::Hybrid { spin: Duration::from_micros(us) }),
        }
    }

    /// The inverse of [`WaitStrategy::parse`].
    pub fn name(&self) -> String {
        match self {
            WaitStrategy::Block => "block".into(),
            WaitStrategy::Spin => "spin".into(),
            WaitStrategy::Hybrid { spin } => format!("hybrid:{}", spin.as_micros()),
        }
    }

    /// From `QUADBENCH_WAIT`, the default (hybrid) when unset.
    pub fn from_env() -> Result<Self, RuntimeError> {
        match std::env::var(crate::ENV_WAIT) {
            Err(_) => Ok(Self::default()),
            Ok(v) => Self::parse(&v).ok_or(RuntimeError::Env {
                var: crate::ENV_WAIT,
                reason: format!("`{v}` is not block, spin, hybrid or hybrid:<µs>"),
            }),
        }
    }

    /// Whether producers must notify (someone may be asleep on the event).
    pub(crate) fn notifies(&self) -> bool {
        !matches!(self, WaitStrategy::Spin)
    }
}

/// Polls between liveness checks when spinning.
pub(crate) const SPIN_POLLS_PER_CHECK: u32 = 1 << 14;

#[derive(Clone, Copy, Debug)]
pub(crate) struct Liveness {
    /// The orchestrator's pid; `None` in the orchestrator itself.
    pub parent_pid: Option<u32>,
    pub poll: Duration,
    pub wait: WaitStrategy,
}

impl Liveness {
    pub(crate) fn check(&self) -> Result<(), RuntimeError> {
        match self.parent_pid {
            Some(pid) if std::os::unix::process::parent_id() != pid => Err(RuntimeError::OrchestratorGone(pid)),
            _ => Ok(()),
        }
    }
}
