//! # chadc-sitl
//!
//! A MAVLink-speaking software-in-the-loop quadrotor flown by the composite hierarchical
//! anti-disturbance controller (CHADC) of the paper in `shared/paper/chadc-quadrotor-2017.md`.
//!
//! # Layout
//!
//! - [`frames`]: the one conversion point between the paper's NWU/FLU frames and MAVLink's NED/FRD.
//! - [`plant`]: the paper's nonlinear model (Eq. 1-12), the rotor model and RK4.
//! - [`control`]: the observer (Eq. 30-37), CHADC (Eq. 38-53), the baselines, the [`control::Controller`] trait.
//! - [`sensors`]: what the IMU, magnetometer, barometer and GPS read, from the true state (telemetry only).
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
pub mod paper;
pub mod plan;
pub mod plant;
pub mod report;
pub mod runner;
pub mod sensors;
pub mod sim;
#[cfg(test)]
pub(crate) mod testutil;
pub mod time;
