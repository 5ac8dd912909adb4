//! The run's randomness lives in `lockstep::random` (the plant's sensors draw from it too, in
//! their own process); re-exported here for the world's streams.

pub use lockstep::random::Stream;
