//! The `.rrd` writer of a build without the Rerun SDK (`--no-default-features`): it cannot be
//! made, and says which feature would make it. A run of such a build writes the MCAP only (which
//! Rerun's viewer and Foxglove open too).

use std::convert::Infallible;
use std::path::{Path, PathBuf};

use trace::TickRecord;

use crate::{Event, RRD_NOT_BUILT, RecordingConfig, RecordingError};

/// Never made: every method is unreachable.
pub struct RrdOut(Infallible);

impl RrdOut {
    /// Always the error [`RRD_NOT_BUILT`].
    pub fn create(path: &Path, _config: &RecordingConfig) -> Result<Self, RecordingError> {
        Err(RecordingError::Rerun { path: path.to_path_buf(), reason: RRD_NOT_BUILT.into() })
    }
    /// Unreachable.
    pub fn tick(&mut self, _r: &TickRecord) -> Result<(), RecordingError> {
        match self.0 {}
    }
    /// Unreachable.
    pub fn flush(&mut self) -> Result<(), RecordingError> {
        match self.0 {}
    }
    /// Unreachable.
    pub fn event(&mut self, _e: &Event) -> Result<(), RecordingError> {
        match self.0 {}
    }
    /// Unreachable.
    pub fn finish(self) -> Result<PathBuf, RecordingError> {
        match self.0 {}
    }
}

/// The file writer of a build without the SDK: the same unreachable writer.
pub type RrdFile = RrdOut;

impl RrdOut {
    /// Unreachable.
    pub fn firmware(&mut self, _frames: &[trace::FirmwareFrame]) -> Result<(), RecordingError> {
        match self.0 {}
    }
}
