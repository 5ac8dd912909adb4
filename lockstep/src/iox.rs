//! The few iceoryx2 set-up steps a component shares with the orchestrator: the run's
//! configuration (its prefix), a node on it, service names.

use iceoryx2::config::Config;
use iceoryx2::prelude::*;

/// Why iceoryx2 could not be set up.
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

/// Lets iceoryx2 log only errors: its warnings (e.g. that no config file was found, which is on
/// purpose here) would otherwise land in every component's log.
pub fn quiet_logs() {
    set_log_level(LogLevel::Error);
}

/// The iceoryx2 configuration of a run: defaults (no config file is read, so a machine-wide
/// file cannot change a run) with the run's prefix.
pub fn config(prefix: &str) -> Result<Config, BusError> {
    quiet_logs();
    let mut config = Config::default();
    config.global.prefix = FileName::new(prefix.as_bytes())
        .map_err(|e| BusError::Prefix { prefix: prefix.to_string(), reason: e.to_string() })?;
    Ok(config)
}

/// A node on the run's bus.
pub fn node(config: &Config, name: &str) -> Result<Node<ipc::Service>, BusError> {
    let node_name = NodeName::new(name)
        .map_err(|e| BusError::Create { what: format!("node name {name}"), reason: e.to_string() })?;
    NodeBuilder::new()
        .name(&node_name)
        .config(config)
        // Components get SIGTERM only from the orchestrator, which then cleans up after them.
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| BusError::Create { what: format!("node {name}"), reason: e.to_string() })
}

/// The iceoryx2 service name of a topic.
pub fn service_name(topic: &str) -> Result<ServiceName, BusError> {
    ServiceName::new(topic)
        .map_err(|e| BusError::Create { what: format!("service name {topic}"), reason: e.to_string() })
}

/// A pub-sub service of the run (every sample carries a [`crate::samples::FrameHeader`]).
pub type PubSubFactory<T> =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, crate::samples::FrameHeader>;
/// The event service paired with a topic.
pub type EventFactory = iceoryx2::service::port_factory::event::PortFactory<ipc::Service>;
