//! Runners: headless batch runs ([`batch`]) and the real-time vehicle: [`station`] (one vehicle
//! and its links, sans-IO), [`live`] (the command line, identities and tlogs), [`fleet`] (the tick threads: sockets, pacing, receive budget), [`wait`] (a thread's one timer and its sockets), [`vehicle`] (the simulation
//! and autopilot stepped together), [`tlog_writer`] (every tlog on one writer thread).
pub mod batch;
pub mod config;
pub mod fleet;
pub mod follow_line;
pub mod live;
pub mod logs;
pub mod mission_batch;
pub mod nav_hover;
pub mod station;
pub mod tlog_writer;
pub mod vehicle;
pub mod wait;

pub use config::VehicleConfig;
pub use live::{RunArgs, run};
