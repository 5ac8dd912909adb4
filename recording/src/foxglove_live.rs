//! Foxglove's live WebSocket protocol (the `foxglove` crate's server): the MCAP's channels, with
//! their schemas, served as the run goes, on a context of their own (not the crate's default,
//! so nothing else logged in the process reaches it). The server's queue per client drops the
//! oldest message when full: a slow client never holds anything back.

use std::sync::Arc;

use foxglove::websocket::Capability;
use foxglove::{Channel, ChannelBuilder, Context, PartialMetadata, WebSocketServer, WebSocketServerHandle};
use trace::TickRecord;

use crate::messages::{self, TickMessages, topics};
use crate::{Event, RecordingError};

/// The channels of one tick, and the events.
struct Channels {
    state: Channel<messages::TrueState>,
    measurement: Channel<messages::Measurement>,
    estimate: Channel<messages::Estimate>,
    command: Channel<messages::Command>,
    reference: Channel<messages::Reference>,
    disturbance: Channel<messages::Disturbance>,
    tracking_error: Channel<messages::TrackingError>,
    timing: Channel<messages::HopTiming>,
    pose: Channel<foxglove::schemas::FrameTransform>,
    events: Channel<foxglove::schemas::Log>,
}

/// A Foxglove WebSocket server with the run's channels.
pub(crate) struct FoxgloveOut {
    server: WebSocketServerHandle,
    channels: Channels,
    _context: Arc<Context>,
}

impl FoxgloveOut {
    /// Starts serving at `HOST:PORT`; refused (the port taken, a bad address) with the reason.
    pub(crate) fn start(addr: &str) -> Result<Self, RecordingError> {
        let bad = |reason: String| RecordingError::Io { path: addr.into(), reason };
        let (host, port) = addr.rsplit_once(':').ok_or_else(|| bad("expected HOST:PORT".into()))?;
        let port: u16 = port.parse().map_err(|_| bad(format!("`{port}` is not a port")))?;
        let context = Context::new();
        let server = WebSocketServer::new()
            .name("quadbench")
            .bind(host, port)
            .capabilities([Capability::Time])
            .context(&context)
            .start_blocking()
            .map_err(|e| bad(format!("cannot serve Foxglove's WebSocket protocol: {e}")))?;
        let ch = |topic: &str| ChannelBuilder::new(topic).context(&context);
        let channels = Channels {
            state: ch(topics::STATE).build(),
            measurement: ch(topics::MEASUREMENT).build(),
            estimate: ch(topics::ESTIMATE).build(),
            command: ch(topics::COMMAND).build(),
            reference: ch(topics::REFERENCE).build(),
            disturbance: ch(topics::DISTURBANCE).build(),
            tracking_error: ch(topics::TRACKING_ERROR).build(),
            timing: ch(topics::TIMING).build(),
            pose: ch(topics::POSE).build(),
            events: ch(topics::EVENTS).build(),
        };
        eprintln!("live: Foxglove WebSocket server on ws://{host}:{port} (open it in Foxglove: Open connection)");
        Ok(Self { server, channels, _context: context })
    }

    /// Every message of one tick, at its simulated time, and the server's clock moved on.
    pub(crate) fn tick(&mut self, r: &TickRecord) {
        let t = r.tick.t_ns;
        let at = PartialMetadata { log_time: Some(t) };
        let m = TickMessages::from_record(r);
        let c = &self.channels;
        c.state.log_with_meta(&m.state, at);
        c.measurement.log_with_meta(&m.measurement, at);
        c.estimate.log_with_meta(&m.estimate, at);
        c.command.log_with_meta(&m.command, at);
        c.reference.log_with_meta(&m.reference, at);
        c.disturbance.log_with_meta(&m.disturbance, at);
        c.tracking_error.log_with_meta(&m.tracking_error, at);
        c.timing.log_with_meta(&m.timing, at);
        c.pose.log_with_meta(&m.pose, at);
        self.server.broadcast_time(t);
    }

    /// An event as `foxglove.Log`.
    pub(crate) fn event(&mut self, e: &Event) {
        self.channels.events.log_with_meta(&messages::log(e), PartialMetadata { log_time: Some(e.t_ns) });
    }

    /// Stops serving (the clients are told).
    pub(crate) fn finish(self) {
        self.server.stop().wait_blocking();
    }
}
