//! # chadc-sitl
//!
//! A MAVLink-speaking software-in-the-loop quadrotor flown by the composite hierarchical
//! anti-disturbance controller (CHADC) of *Composite Hierarchical Anti-Disturbance Control of a
//! Quadrotor UAV in the Presence of Matched and Mismatched Disturbances* (J. Intell. Robot.
//! Syst., 2017). Design decisions: `docs/design.md`; module map: `docs/ARCHITECTURE.md`.
//!
//! # Layout
//!
//! One line per module; `docs/ARCHITECTURE.md` says what each owns and must never import.
//!
//! The pure simulation core (no sockets, no tokio, no wall clock, no MAVLink; a test checks):
//! - [`time`]: simulation time, an integer count of microseconds.
//! - [`frames`]: the one conversion point between the paper's NWU/FLU frames and MAVLink's
//!   NED/FRD, and geodetic <-> local about home.
//! - [`plant`]: the paper's nonlinear model (Eq. 1-12), the rotor model (mixer, effectiveness,
//!   limits, lag), ground contact and RK4.
//! - [`disturbance`]: gusts (Eq. 19), von Karman turbulence (Eq. 20-22), drag (Eq. 23-25), the
//!   rotor-failure schedule.
//! - [`control`]: the observer (Eq. 30-37), CHADC (Eq. 38-53), the SMC and DOFL baselines, the
//!   attitude sliding-mode law, the list of laws with [`control::build`], the
//!   [`control::Controller`] trait and the reference trajectory generator.
//! - [`sensors`]: what the IMU, magnetometer, barometer and GPS read, from the true state.
//! - [`sim`]: one tick, top to bottom: controller -> rotors -> wind -> plant.
//! - [`autopilot`]: PX4-style commands, modes, arming, landing detection, mission execution,
//!   offboard, failure injection and the parameter table; time passed in.
//!
//! Around it:
//! - [`config`]: the typed scenario file (TOML) every run is configured from.
//! - [`plan`]: mission items and the QGC `.plan` / `.waypoints` loaders.
//! - [`link`]: MAVLink, sans-IO (the only module that imports `mavlink`): framing, commands,
//!   parameters, the mission protocol, telemetry streams, the tlog format.
//! - [`runner`]: the live vehicle (the sans-IO [`runner::station`] and its sockets and pacing in
//!   [`runner::live`]) and headless batch runs.
//! - [`report`]: the streamed CSV, summary JSON, min/max envelopes and figures, the `sim` output.
//! - [`sweep`]: Monte Carlo and parameter sweeps on every core, shards and merge.
//! - [`paper`], [`bench`]: the `paper` and `bench` commands.
//!
//! # Frames and units
//!
//! SI units everywhere, radians for angles. Everything in the simulation core is in the paper's
//! frame (x north, y west, z up; body x forward, y left, z up). Names carry their frame where it
//! is not the paper's (`pos_ned_m`). Simulation time is an integer count of microseconds.

// The maths indexes parallel arrays by equation index (d_j, l_j, beta_j); iterator chains would
// hide the correspondence with the paper.
#![allow(clippy::needless_range_loop)]

pub mod autopilot;
pub mod bench;
pub mod config;
pub mod control;
pub mod disturbance;
pub mod frames;
pub mod link;
pub mod nav;
pub mod paper;
pub mod plan;
pub mod plant;
pub mod report;
pub mod runner;
pub mod sensors;
pub mod sim;
pub mod sweep;
#[cfg(test)]
pub(crate) mod testutil;
pub mod time;
