//! Runners: headless batch runs ([`batch`]) and the real-time vehicle: [`station`] (one vehicle
//! and its links, sans-IO), [`live`] (its sockets, pacing and tlog), [`vehicle`] (the simulation
//! and autopilot stepped together), [`tlog_writer`] (the tlog on its own thread).
pub mod batch;
pub mod config;
pub mod live;
pub mod logs;
pub mod mission_batch;
pub mod station;
pub mod tlog_writer;
pub mod vehicle;

pub use config::VehicleConfig;
pub use live::{RunArgs, run};
