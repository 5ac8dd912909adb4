//! The commands, one module each.

pub mod bench;
pub mod campaign;
pub mod component;
pub mod firmware;
pub mod info;
pub mod inspect;
pub mod realtime;
pub mod report;
pub mod run;
pub mod study;
pub mod view;
