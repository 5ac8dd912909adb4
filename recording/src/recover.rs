//! The recordings rebuilt from the tick log a crash of the orchestrator left.

use std::collections::BTreeMap;
use std::path::Path;

use crate::{Output, RecordingError, RecordingFiles, ticklog};

/// What [`recover`] rebuilt.
#[derive(Clone, Debug, Default)]
pub struct Recovered {
    /// The files, as a finished recording gives them.
    pub files: RecordingFiles,
    /// Complete ticks in the log.
    pub ticks: u64,
    /// The last complete tick, if any.
    pub last_tick: Option<u64>,
}

/// Rebuilds the MCAP and the `.rrd` a tick log describes (next to it), up to its last complete
/// tick: what a crash of the orchestrator leaves recoverable. The MCAP gets a
/// `quadbench.result` metadata record with status `recovered` and the tick count. Both files
/// are converted at once, one thread each.
pub fn recover(log: &Path) -> Result<Recovered, RecordingError> {
    let header = ticklog::LogReader::open(log)?.header;
    let dir = log.parent().unwrap_or(Path::new("."));
    let config = header.config(dir);
    let outputs = [config.mcap.clone().map(Output::Mcap), config.rrd.clone().map(Output::Rrd)];
    let counted = std::sync::Mutex::new((0u64, None));
    let results: Vec<Result<RecordingFiles, RecordingError>> = std::thread::scope(|scope| {
        let handles: Vec<_> = outputs
            .into_iter()
            .flatten()
            .enumerate()
            .map(|(i, output)| {
                let (config, counted) = (&config, &counted);
                scope.spawn(move || {
                    let mut reader = ticklog::LogReader::open(log)?;
                    let mut sink = output.create(config)?;
                    let (mut ticks, mut last) = (0u64, None);
                    reader.poll(&mut |entry| {
                        if let ticklog::Entry::Tick(r) = &entry {
                            ticks += 1;
                            last = Some(r.tick.tick);
                        }
                        sink.apply(entry)
                    })?;
                    let result: BTreeMap<String, String> = [
                        ("status", "recovered".to_string()),
                        ("ticks", ticks.to_string()),
                        ("recovered_from", log.display().to_string()),
                    ]
                    .into_iter()
                    .map(|(k, v)| (k.to_string(), v))
                    .collect();
                    sink.apply(ticklog::Entry::Metadata("quadbench.result".into(), result))?;
                    if i == 0
                        && let Ok(mut c) = counted.lock()
                    {
                        *c = (ticks, last);
                    }
                    sink.finish()
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().unwrap_or_else(|_| Err(RecordingError::Thread("panicked".into()))))
            .collect()
    });
    let mut out = Recovered::default();
    for r in results {
        let f = r?;
        out.files.mcap = out.files.mcap.or(f.mcap);
        out.files.rrd = out.files.rrd.or(f.rrd);
    }
    (out.ticks, out.last_tick) = counted.into_inner().unwrap_or_default();
    Ok(out)
}
