//! The services of one run, created by the orchestrator before any component starts.
//!
//! Every pub-sub topic is paired with an event service of the same name: a producer notifies
//! after each send, a consumer sleeps on its listener. The orchestrator creates all of them up
//! front with buffers sized for its clock window, so no sample is lost at start-up and no buffer
//! ever overflows in lockstep (the tick counter in every sample would catch it if one did).

use iceoryx2::config::Config;
use iceoryx2::prelude::*;

use crate::samples::{
    CommandSample, EstimateSample, HelloSample, MeasurementSample, Sample, StateSample, TickSample,
};

/// Why the run's services could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    /// The prefix is not a valid file name part.
    #[error("invalid iceoryx2 prefix `{prefix}`: {reason}")]
    Prefix {
        /// The prefix.
        prefix: String,
        /// What iceoryx2 said.
        reason: String,
    },
    /// iceoryx2 refused to create a node, service or port.
    #[error("cannot set up `{what}`: {reason}")]
    Create {
        /// The node, service or port.
        what: String,
        /// What iceoryx2 said.
        reason: String,
    },
}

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
        Self { window_ticks: 32, max_subscribers: 8, max_publishers: 4 }
    }
}

impl BusSettings {
    /// Buffer of every subscriber: the clock window plus slack for the end-of-run marker.
    pub fn buffer_size(&self) -> usize {
        self.window_ticks + 4
    }
}

/// The iceoryx2 configuration of a run: defaults (no config file is read, so a machine-wide
/// file cannot change a run) with the run's prefix.
pub fn config(prefix: &str) -> Result<Config, BusError> {
    let mut config = Config::default();
    config.global.prefix = FileName::new(prefix.as_bytes())
        .map_err(|e| BusError::Prefix { prefix: prefix.to_string(), reason: format!("{e:?}") })?;
    Ok(config)
}

/// A node on the run's bus.
pub fn node(config: &Config, name: &str) -> Result<Node<ipc::Service>, BusError> {
    let node_name: NodeName = name
        .try_into()
        .map_err(|e| BusError::Create { what: format!("node name {name}"), reason: format!("{e:?}") })?;
    NodeBuilder::new()
        .name(&node_name)
        .config(config)
        // Components get SIGTERM only from the orchestrator, which then cleans up after them.
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| BusError::Create { what: format!("node {name}"), reason: format!("{e:?}") })
}

pub(crate) fn service_name(topic: &str) -> Result<ServiceName, BusError> {
    topic
        .try_into()
        .map_err(|e| BusError::Create { what: format!("service name {topic}"), reason: format!("{e:?}") })
}

type PubSub<T> = iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>;
type Event = iceoryx2::service::port_factory::event::PortFactory<ipc::Service>;

/// One topic: its pub-sub service and its event service, kept alive by the orchestrator.
pub struct Topic<T: Sample> {
    /// The pub-sub service.
    pub pubsub: PubSub<T>,
    /// The paired event service.
    pub event: Event,
}

impl<T: Sample> Topic<T> {
    fn create(node: &Node<ipc::Service>, settings: &BusSettings) -> Result<Self, BusError> {
        let name = service_name(T::TOPIC)?;
        let err = |reason: String| BusError::Create { what: T::TOPIC.to_string(), reason };
        let pubsub = node
            .service_builder(&name)
            .publish_subscribe::<T>()
            .max_publishers(settings.max_publishers)
            .max_subscribers(settings.max_subscribers)
            .history_size(0)
            .subscriber_max_buffer_size(settings.buffer_size())
            .create()
            .map_err(|e| err(format!("{e:?}")))?;
        let event = node
            .service_builder(&name)
            .event()
            .max_notifiers(settings.max_publishers)
            .max_listeners(settings.max_subscribers)
            .create()
            .map_err(|e| err(format!("{e:?}")))?;
        Ok(Self { pubsub, event })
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
    pub tick: Topic<TickSample>,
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
        if let NodeState::Dead(view) = state {
            if view.try_remove_stale_resources().is_ok() {
                cleaned += 1;
            }
        }
        CallbackProgression::Continue
    });
    cleaned
}
