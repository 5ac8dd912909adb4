//! The baseline the testbench is measured against: a bare iceoryx2 ring of `n` processes that pass
//! one token around, written against iceoryx2 directly (no clock, no runtime, no recording), with
//! the same wait strategies as the runtime. `quadbench bench` runs it side by side with the
//! testbench, each member a process of its own (`quadbench ring-member`).

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use iceoryx2::prelude::*;

use lockstep::WaitStrategy;
use lockstep::iox::{self as bus, BusError};

/// The token.
#[derive(Clone, Copy, Debug, Default, ZeroCopySend)]
#[type_name("quadbench.Ring.v1")]
#[repr(C)]
pub struct RingSample {
    /// Cycle number.
    pub seq: u64,
}

/// What can go wrong in a ring member.
#[derive(Debug, thiserror::Error)]
pub enum RingError {
    /// iceoryx2 set-up.
    #[error(transparent)]
    Bus(#[from] BusError),
    /// iceoryx2 at run time.
    #[error("ring: {0}")]
    Io(String),
    /// The other members did not connect in time.
    #[error("ring: the other members did not connect within 20 s")]
    Timeout,
    /// A member process could not start or failed.
    #[error("ring member: {0}")]
    Member(String),
}

fn io(e: impl core::fmt::Display) -> RingError {
    RingError::Io(e.to_string())
}

/// Runs member `index` of an `members`-process ring under `prefix` for `cycles` cycles; member 0
/// injects the token and returns the measured cycles per second (the others return 0).
pub fn member(prefix: &str, index: usize, members: usize, cycles: u64, wait: WaitStrategy) -> Result<f64, RingError> {
    let config = bus::config(prefix)?;
    let node = bus::node(&config, &format!("ring{index}"))?;
    let open = |i: usize| -> Result<_, RingError> {
        let name = bus::service_name(&format!("ring/{i}"))?;
        let pubsub = node
            .service_builder(&name)
            .publish_subscribe::<RingSample>()
            .max_publishers(2)
            .max_subscribers(2)
            .subscriber_max_buffer_size(4)
            .history_size(0)
            .open_or_create()
            .map_err(io)?;
        let event = node.service_builder(&name).event().open_or_create().map_err(io)?;
        Ok((pubsub, event))
    };
    let (in_pubsub, in_event) = open(index)?;
    let (out_pubsub, out_event) = open((index + 1) % members)?;
    let subscriber = in_pubsub.subscriber_builder().create().map_err(io)?;
    let listener = in_event.listener_builder().create().map_err(io)?;
    let publisher = out_pubsub.publisher_builder().create().map_err(io)?;
    let notifier = out_event.notifier_builder().create().map_err(io)?;

    let send = |seq: u64| -> Result<(), RingError> {
        publisher.loan_uninit().map_err(io)?.write_payload(RingSample { seq }).send().map_err(io)?;
        if !matches!(wait, WaitStrategy::Spin) {
            notifier.notify().map_err(io)?;
        }
        Ok(())
    };
    let receive = || -> Result<u64, RingError> {
        let spin_until = match wait {
            WaitStrategy::Block => None,
            WaitStrategy::Spin => Some(Instant::now() + Duration::from_secs(3600)),
            WaitStrategy::Hybrid { spin } => Some(Instant::now() + spin),
        };
        loop {
            if let Some(s) = subscriber.receive().map_err(io)? {
                return Ok(s.seq);
            }
            match spin_until {
                Some(until) if Instant::now() < until => std::thread::yield_now(),
                _ => {
                    listener.timed_wait(|_| {}, Duration::from_millis(100)).map_err(io)?;
                }
            }
        }
    };

    if index != 0 {
        loop {
            let seq = receive()?;
            send(seq)?;
            if seq >= cycles {
                return Ok(0.0);
            }
        }
    }
    // Member 0 waits until every member is subscribed, warms up, then times the cycles.
    await_members(members, |i| Ok(open(i)?.0.dynamic_config().number_of_subscribers() >= 1))?;
    let warmup = (cycles / 10).max(1);
    let mut started = Instant::now();
    for seq in 1..=cycles {
        if seq == warmup {
            started = Instant::now();
        }
        send(seq)?;
        receive()?;
    }
    Ok((cycles - warmup + 1) as f64 / started.elapsed().as_secs_f64())
}

/// Waits until `subscribed(i)` holds for every member `i`, for [`CONNECT_TIMEOUT`] at most.
fn await_members(members: usize, subscribed: impl Fn(usize) -> Result<bool, RingError>) -> Result<(), RingError> {
    let deadline = Instant::now() + CONNECT_TIMEOUT;
    loop {
        let mut all = true;
        for i in 0..members {
            all &= subscribed(i)?;
        }
        if all {
            return Ok(());
        }
        if Instant::now() > deadline {
            return Err(RingError::Timeout);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// How long the members get to connect.
const CONNECT_TIMEOUT: Duration = Duration::from_secs(20);

/// A ring of `members` processes (`exe ring-member ...`) passing the token `cycles` times with
/// `wait`; member 0's cycles per second. Its iceoryx2 files are removed after it.
pub fn fly(exe: &Path, members: usize, cycles: u64, wait: WaitStrategy) -> Result<f64, RingError> {
    let prefix = crate::bus::unique_prefix();
    let mut children = Vec::new();
    for index in (0..members).rev() {
        let child = Command::new(exe)
            .args(["ring-member", "--prefix", &prefix, "--index", &index.to_string()])
            .args(["--members", &members.to_string(), "--cycles", &cycles.to_string(), "--wait", &wait.name()])
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .spawn()
            .map_err(|e| RingError::Member(format!("cannot start one: {e}")))?;
        children.push(child);
    }
    let mut rate = None;
    for child in children {
        let o = child.wait_with_output().map_err(io)?;
        if !o.status.success() {
            return Err(RingError::Member(format!("failed: {}", o.status)));
        }
        let text = String::from_utf8_lossy(&o.stdout);
        if let Some(v) = text.lines().find_map(|l| l.strip_prefix("cycles_per_s ")) {
            rate = v.trim().parse().ok();
        }
    }
    if let Ok(config) = bus::config(&prefix) {
        crate::bus::cleanup_dead_nodes(&config);
        crate::bus::remove_prefixed_files(&config, &prefix);
    }
    rate.ok_or_else(|| RingError::Member("member 0 printed no rate".into()))
}
