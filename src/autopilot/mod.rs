//! The autopilot: PX4-style commands, flight modes, arming, takeoff / landing, Return,
//! mission execution ([`mission_exec`]), offboard, failure injection and the vehicle's
//! parameter table.
//!
//! [`commander`] holds the [`Autopilot`] (the state every mode shares, and the step); the
//! active mode and its own data are [`mode_state`], the land detector every mode uses is
//! [`land_detector`], the offboard setpoint stream is [`offboard`], and everything the
//! autopilot tells the outside goes through one [`events::EventQueue`].
//!
//! Pure logic with time passed in: it never touches sockets, tokio, the wall clock or the
//! MAVLink wire format (the link decodes MAVLink into [`VehicleCommand`]), and it never steps the
//! simulation (the runner's vehicle does, with the [`DriveRequest`] it yields).

pub mod actuators;
pub mod command;
pub mod commander;
pub mod events;
pub mod failsafe;
pub mod follow;
pub mod gain_table;
pub mod geofence;
pub mod land_detector;
pub mod manual;
pub mod mission_exec;
pub mod mode;
pub mod mode_state;
pub mod nav_failsafe;
pub mod offboard;
pub mod orbit;
pub mod params;
pub mod rtl;

pub use command::{CommandOutcome, CommandResult, VehicleCommand};
pub use commander::{Autopilot, DriveRequest, VehicleView};
pub use events::{AutopilotEvent, EventQueue, Severity};
pub use mode::{FlightMode, LandedState};
pub use mode_state::ModeState;
pub use params::{Param, ParamKind, ParamTable, ParamValue};
