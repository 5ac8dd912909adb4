//! Live viewing: a Rerun viewer, or Foxglove over its WebSocket protocol, fed from the tick log
//! as it grows, decimated to what a viewer takes (about 100 Hz for the series, 30 Hz for the 3D
//! scene in Rerun), by one thread per viewer at idle priority.
//!
//! The lockstep never waits for it: the log is its queue, the thread reads it when the cores
//! have time, and when it has fallen behind it drops the oldest rows and sends the newest
//! ([`MAX_BEHIND_ROWS`]). A viewer that is not there is found before anything is sent (the
//! address does not answer) and costs a warning; one that goes away mid-run costs a warning at
//! the end. Nothing of it is in the trace digest, and the saved files are complete regardless.

use std::net::ToSocketAddrs;
use std::path::PathBuf;
use std::time::Duration;

use crossbeam_channel::Receiver;

#[cfg(feature = "foxglove-live")]
use crate::foxglove_live::FoxgloveOut;
use crate::rrd::RrdOut;
use crate::ticklog::{Entry, LogReader};
use crate::{RecordingConfig, RecordingError};

/// Where the live stream goes.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum LiveTarget {
    /// Start a viewer (`rerun` on `PATH`) and stream to it.
    Spawn,
    /// Stream to a running viewer or gRPC proxy at this URL (`rerun+http://HOST:PORT/proxy`).
    Connect(String),
    /// Serve Foxglove's WebSocket protocol at `HOST:PORT` (the MCAP's channels and schemas).
    Foxglove(String),
}

/// Where a live stream goes, being sent.
trait LiveSink {
    fn tick(&mut self, r: &trace::TickRecord) -> Result<(), RecordingError>;
    fn event(&mut self, e: &crate::Event) -> Result<(), RecordingError>;
    fn flush(&mut self) -> Result<(), RecordingError>;
    fn finish(self: Box<Self>) -> Result<(), RecordingError>;
}

impl LiveSink for RrdOut {
    fn tick(&mut self, r: &trace::TickRecord) -> Result<(), RecordingError> {
        RrdOut::tick(self, r)
    }
    fn event(&mut self, e: &crate::Event) -> Result<(), RecordingError> {
        RrdOut::event(self, e)
    }
    fn flush(&mut self) -> Result<(), RecordingError> {
        RrdOut::flush(self)
    }
    fn finish(self: Box<Self>) -> Result<(), RecordingError> {
        RrdOut::finish(*self).map(|_| ())
    }
}

#[cfg(feature = "foxglove-live")]
impl LiveSink for FoxgloveOut {
    fn tick(&mut self, r: &trace::TickRecord) -> Result<(), RecordingError> {
        FoxgloveOut::tick(self, r);
        Ok(())
    }
    fn event(&mut self, e: &crate::Event) -> Result<(), RecordingError> {
        FoxgloveOut::event(self, e);
        Ok(())
    }
    fn flush(&mut self) -> Result<(), RecordingError> {
        Ok(())
    }
    fn finish(self: Box<Self>) -> Result<(), RecordingError> {
        FoxgloveOut::finish(*self);
        Ok(())
    }
}

/// Series rows per second of simulated time the viewer gets.
pub const SERIES_HZ: f64 = 100.0;
/// 3D scene updates per second of simulated time.
pub const SCENE_HZ: f64 = 30.0;
/// Behind by more rows than this, the stream skips ahead to the newest (0.5 s at 100 Hz).
pub const MAX_BEHIND_ROWS: usize = 50;
/// Rows sent at a time.
const FLUSH_ROWS: usize = 10;
/// How long the thread sleeps when it has caught up and hears nothing.
const FOLLOW_WAIT: Duration = Duration::from_millis(20);
/// How long a viewer's address may take to answer.
const CONNECT_TIMEOUT: Duration = Duration::from_millis(500);

/// `host:port` of a `rerun+http://host:port/proxy` URL.
fn address(url: &str) -> Option<String> {
    let rest = url.split_once("://").map_or(url, |(_, r)| r);
    Some(rest.split('/').next()?.to_string()).filter(|a| !a.is_empty())
}

/// Whether something listens at the URL's address.
fn answers(url: &str) -> bool {
    address(url)
        .and_then(|a| a.to_socket_addrs().ok())
        .into_iter()
        .flatten()
        .any(|addr| std::net::TcpStream::connect_timeout(&addr, CONNECT_TIMEOUT).is_ok())
}

/// Follows `log` and streams it to `target` until `flushed` closes (the run is over); warns on
/// standard error instead of failing.
pub(crate) fn stream(target: LiveTarget, log: PathBuf, config: RecordingConfig, flushed: Receiver<()>) {
    if let Err(e) = try_stream(&target, &log, &config, &flushed) {
        eprintln!("warning: live view: {e}; the run and its files go on without it");
        // Keep the writer's channel drained so that nothing waits on us.
        while flushed.recv().is_ok() {}
    }
}

/// The sink that starts before the first tick (Foxglove's server), if the target has one; a
/// target this build cannot serve is refused.
fn sink_at_start(target: &LiveTarget, label: &str) -> Result<Option<Box<dyn LiveSink>>, RecordingError> {
    let sink: Option<Box<dyn LiveSink>> = match target {
        #[cfg(feature = "foxglove-live")]
        LiveTarget::Foxglove(addr) => Some(Box::new(FoxgloveOut::start(addr)?)),
        #[cfg(not(feature = "foxglove-live"))]
        LiveTarget::Foxglove(addr) => {
            return Err(RecordingError::Io {
                path: addr.into(),
                reason: "this quadbench was built without Foxglove's WebSocket server (feature `foxglove-live`, on by default)".into(),
            });
        }
        _ if !crate::RRD => {
            return Err(RecordingError::Rerun { path: label.into(), reason: crate::RRD_NOT_BUILT.into() });
        }
        _ => None,
    };
    Ok(sink)
}

/// Every how many ticks of `period_s` a series and the 3D scene are sent.
fn decimation(period_s: f64) -> (u64, u64) {
    let series = ((1.0 / SERIES_HZ) / period_s).round().max(1.0) as u64;
    let scene = (((1.0 / SCENE_HZ) / period_s / series as f64).round().max(1.0) as u64) * series;
    (series, scene)
}

/// The Rerun stream, once the first ticks have come: the layout as the first tick shows it (as
/// the file's), the scene every `scene` ticks.
#[cfg(feature = "rrd")]
fn rerun_sink(
    target: &LiveTarget,
    label: &str,
    config: &RecordingConfig,
    first: Option<&Entry>,
    scene: u64,
) -> Result<Box<dyn LiveSink>, RecordingError> {
    let mut shown = config.clone();
    if let Some(Entry::Tick(first)) = first {
        crate::rrd::shown(&mut shown, first);
    }
    let builder = rerun::RecordingStreamBuilder::new("quadbench");
    let out = match target {
        LiveTarget::Connect(url) => {
            RrdOut::live(builder, |b| b.connect_grpc_opts(url.clone()), label, &shown, FLUSH_ROWS, scene)?
        }
        _ => RrdOut::live(builder, |b| b.spawn(), label, &shown, FLUSH_ROWS, scene)?,
    };
    Ok(Box::new(out))
}

fn try_stream(
    target: &LiveTarget,
    log: &std::path::Path,
    config: &RecordingConfig,
    flushed: &Receiver<()>,
) -> Result<(), RecordingError> {
    let label = match target {
        LiveTarget::Spawn => "a spawned viewer".to_string(),
        LiveTarget::Connect(url) | LiveTarget::Foxglove(url) => url.clone(),
    };
    if let LiveTarget::Connect(url) = target
        && !answers(url)
    {
        return Err(RecordingError::Rerun {
            path: url.into(),
            reason: "no viewer answers there (start one with `rerun`, or give --live alone to spawn one)".into(),
        });
    }
    #[cfg(not(feature = "rrd"))]
    let _ = (config, FLUSH_ROWS); // what the Rerun stream would be built with
    let mut reader = LogReader::open(log)?;
    // Foxglove's server listens at once, so that a client can connect before the first tick.
    let mut sink = sink_at_start(target, &label)?;
    let mut rows: Vec<Entry> = Vec::new();
    let mut every: Option<(u64, u64)> = None;
    loop {
        let over = matches!(flushed.recv_timeout(FOLLOW_WAIT), Err(crossbeam_channel::RecvTimeoutError::Disconnected));
        let mut events = Vec::new();
        reader.poll(&mut |entry| {
            match &entry {
                Entry::Tick(r) => {
                    // Decimation in ticks: the rate is known from the first tick after 0.
                    if every.is_none() && r.tick.tick > 0 {
                        every = Some(decimation(r.tick.t_s() / r.tick.tick as f64));
                    }
                    if r.tick.tick.is_multiple_of(every.map_or(1, |(s, _)| s)) {
                        rows.push(entry);
                    }
                }
                Entry::Event(_) => events.push(entry),
                Entry::Metadata(..) | Entry::Firmware(_) => {}
            }
            Ok(())
        })?;
        if rows.len() > MAX_BEHIND_ROWS {
            rows.drain(..rows.len() - MAX_BEHIND_ROWS);
        }
        #[cfg(feature = "rrd")]
        if sink.is_none() && (every.is_some() || over) {
            sink = Some(rerun_sink(target, &label, config, rows.first(), every.unwrap_or((1, 1)).1)?);
        }
        if let Some(out) = sink.as_mut() {
            for entry in events.drain(..).chain(rows.drain(..)) {
                match entry {
                    Entry::Tick(r) => out.tick(&r)?,
                    Entry::Event(e) => out.event(&e)?,
                    Entry::Metadata(..) | Entry::Firmware(_) => {}
                }
            }
            out.flush()?;
        }
        if over {
            break;
        }
    }
    if let Some(out) = sink {
        out.finish()?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_address_of_a_viewer_url_and_a_closed_port_does_not_answer() {
        assert_eq!(address("rerun+http://127.0.0.1:9876/proxy").as_deref(), Some("127.0.0.1:9876"));
        assert_eq!(address("localhost:1234").as_deref(), Some("localhost:1234"));
        let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
        let port = listener.local_addr().expect("addr").port();
        assert!(answers(&format!("rerun+http://127.0.0.1:{port}/proxy")));
        drop(listener);
        assert!(!answers(&format!("rerun+http://127.0.0.1:{port}/proxy")));
    }
}
