//! The services of one run, created by the orchestrator before any component starts.
//!
//! Every pub-sub topic is paired with an event service of the same name: a producer notifies
//! after each send, a consumer sleeps on its listener. The orchestrator creates all of them up
//! front with buffers sized for its clock window, so no sample is lost at start-up and no buffer
//! ever overflows in lockstep (the tick counter in every sample would catch it if one did).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU32, Ordering};

use iceoryx2::config::Config;
use iceoryx2::prelude::*;

use lockstep::iox::{BusError, EventFactory, PubSubFactory, config, node, service_name};
use lockstep::samples::{
    ClockSample, CommandSample, EstimateSample, FrameHeader, HelloSample, MeasurementSample, Sample, StateSample,
};
use lockstep::{Input, Output, RuntimeError};

/// Sizes of the run's services.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BusSettings {
    /// How many ticks the orchestrator may publish ahead of the last completed one.
    pub window_ticks: usize,
    /// Upper bound on subscribers (and listeners) per topic.
    pub max_subscribers: usize,
    /// Upper bound on publishers (and notifiers) per topic.
    pub max_publishers: usize,
}

impl Default for BusSettings {
    fn default() -> Self {
        Self { window_ticks: 64, max_subscribers: 8, max_publishers: 4 }
    }
}

impl BusSettings {
    /// Buffer of every subscriber: the clock window plus slack for the end-of-run marker.
    pub fn buffer_size(&self) -> usize {
        self.window_ticks + 4
    }
}

/// One topic: its pub-sub service and its event service, kept alive by the orchestrator.
pub struct Topic<T: Sample> {
    /// The pub-sub service.
    pub pubsub: PubSubFactory<T>,
    /// The paired event service.
    pub event: EventFactory,
}

impl<T: Sample> Topic<T> {
    fn create(node: &Node<ipc::Service>, settings: &BusSettings) -> Result<Self, BusError> {
        let name = service_name(T::TOPIC)?;
        let err = |reason: String| BusError::Create { what: T::TOPIC.to_string(), reason };
        let pubsub = node
            .service_builder(&name)
            .publish_subscribe::<T>()
            .user_header::<FrameHeader>()
            .max_publishers(settings.max_publishers)
            .max_subscribers(settings.max_subscribers)
            .history_size(0)
            .subscriber_max_buffer_size(settings.buffer_size())
            .create()
            .map_err(|e| err(e.to_string()))?;
        let event = node
            .service_builder(&name)
            .event()
            .max_notifiers(settings.max_publishers)
            .max_listeners(settings.max_subscribers)
            .create()
            .map_err(|e| err(e.to_string()))?;
        Ok(Self { pubsub, event })
    }

    /// An input that waits on the topic's event (the orchestrator's inputs block).
    pub fn input(&self) -> Result<Input<T>, RuntimeError> {
        Input::host(&self.pubsub, Some(&self.event))
    }

    /// A passive input: polled, never waited on, so producers spend no notify on it.
    pub fn passive(&self) -> Result<Input<T>, RuntimeError> {
        Input::host(&self.pubsub, None)
    }

    /// An output on the topic.
    pub fn output(&self) -> Result<Output<T>, RuntimeError> {
        Output::host(&self.pubsub, &self.event)
    }

    /// How many subscribers are connected right now.
    pub fn subscribers(&self) -> usize {
        self.pubsub.dynamic_config().number_of_subscribers()
    }
}

/// All services of a run. Dropping it removes them (once no port uses them any more).
pub struct Bus {
    /// The node that owns the services.
    pub node: Node<ipc::Service>,
    /// The iceoryx2 configuration of the run.
    pub config: Config,
    /// The run's prefix.
    pub prefix: String,
    /// The settings the services were created with.
    pub settings: BusSettings,
    /// The clock.
    pub tick: Topic<ClockSample>,
    /// True state.
    pub state: Topic<StateSample>,
    /// Measurements.
    pub measurement: Topic<MeasurementSample>,
    /// Estimates.
    pub estimate: Topic<EstimateSample>,
    /// Commands.
    pub command: Topic<CommandSample>,
    /// Hello from each component.
    pub hello: Topic<HelloSample>,
}

impl Bus {
    /// Removes the run's services, then whatever dead processes of the run left behind, then
    /// every remaining file of the prefix (iceoryx2 keeps a small management file per prefix).
    pub fn close(self) {
        let (config, prefix) = (self.config.clone(), self.prefix.clone());
        drop(self);
        cleanup_dead_nodes(&config);
        remove_prefixed_files(&config, &prefix);
    }

    /// Creates every service of a run under `prefix`; fails if any already exists.
    pub fn create(prefix: &str, settings: BusSettings) -> Result<Self, BusError> {
        let config = config(prefix)?;
        let node = node(&config, "orchestrator")?;
        Ok(Self {
            tick: Topic::create(&node, &settings)?,
            state: Topic::create(&node, &settings)?,
            measurement: Topic::create(&node, &settings)?,
            estimate: Topic::create(&node, &settings)?,
            command: Topic::create(&node, &settings)?,
            hello: Topic::create(&node, &settings)?,
            node,
            config,
            prefix: prefix.to_string(),
            settings,
        })
    }
}

/// Removes what dead processes of this prefix left behind (shared memory, sockets, node files).
/// Returns how many dead nodes were cleaned.
pub fn cleanup_dead_nodes(config: &Config) -> usize {
    let mut cleaned = 0;
    let _ = Node::<ipc::Service>::list(config, |state| {
        if let NodeState::Dead(view) = state
            && view.try_remove_stale_resources().is_ok()
        {
            cleaned += 1;
        }
        CallbackProgression::Continue
    });
    cleaned
}

/// A run-unique iceoryx2 prefix: `qb<pid>_<n>_`, so parallel runs never see each other.
pub fn unique_prefix() -> String {
    static COUNTER: AtomicU32 = AtomicU32::new(0);
    format!("qb{}_{}_", std::process::id(), COUNTER.fetch_add(1, Ordering::Relaxed))
}

/// The folders where iceoryx2 keeps the files of a run (shared memory and its runtime folder).
fn resource_dirs(bus_config: &Config) -> Vec<PathBuf> {
    let root = bus_config.global.root_path().to_string();
    vec![PathBuf::from("/dev/shm"), PathBuf::from(root)]
}

/// Removes every file whose name starts with `prefix` from iceoryx2's folders (recursively).
pub fn remove_prefixed_files(bus_config: &Config, prefix: &str) -> usize {
    fn walk(dir: &Path, prefix: &str, removed: &mut usize) {
        let Ok(entries) = std::fs::read_dir(dir) else { return };
        for entry in entries.flatten() {
            let path = entry.path();
            let name = entry.file_name();
            let is_ours = name.to_string_lossy().starts_with(prefix);
            match entry.file_type() {
                Ok(t) if t.is_dir() => walk(&path, prefix, removed),
                Ok(_) if is_ours && std::fs::remove_file(&path).is_ok() => *removed += 1,
                _ => {}
            }
        }
    }
    let mut removed = 0;
    for dir in resource_dirs(bus_config) {
        walk(&dir, prefix, &mut removed);
    }
    removed
}

/// Removes what earlier runs left behind whose orchestrator is dead (e.g. it was SIGKILLed).
pub fn sweep_dead_runs(bus_config: &Config) -> usize {
    let mut prefixes = std::collections::BTreeSet::new();
    for dir in resource_dirs(bus_config) {
        collect_prefixes(&dir, &mut prefixes);
    }
    let mut removed = 0;
    for (prefix, pid) in prefixes {
        if !Path::new(&format!("/proc/{pid}")).exists() {
            removed += remove_prefixed_files(bus_config, &prefix);
        }
    }
    removed
}

fn collect_prefixes(dir: &Path, out: &mut std::collections::BTreeSet<(String, u32)>) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for entry in entries.flatten() {
        if entry.file_type().map(|t| t.is_dir()).unwrap_or(false) {
            collect_prefixes(&entry.path(), out);
            continue;
        }
        let name = entry.file_name().to_string_lossy().to_string();
        // qb<pid>_<n>_...
        if let Some(rest) = name.strip_prefix("qb") {
            let mut parts = rest.splitn(3, '_');
            if let (Some(pid), Some(n), Some(_)) = (parts.next(), parts.next(), parts.next())
                && let (Ok(pid), true) = (pid.parse::<u32>(), n.chars().all(|c| c.is_ascii_digit()) && !n.is_empty())
            {
                out.insert((format!("qb{pid}_{n}_"), pid));
            }
        }
    }
}
