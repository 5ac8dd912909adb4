//! What a run and a campaign leave for people to read, drawn from the files they wrote alone:
//! [`run`], a run's figures as SVG and its `report.md` from its MCAP; [`campaign`], a campaign's
//! `results.csv`, `report.md` and pictures from its folder; [`text`], a run's summary as the
//! terminal and `report.md` show it.
//!
//! Layering: above the orchestrator (it reads what the orchestrator's runs leave, through
//! `orchestrator::run::recorded` and `orchestrator::campaign::store`), below the command line.
#![warn(missing_docs)]

pub mod campaign;
pub mod run;
pub mod text;
