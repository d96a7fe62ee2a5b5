//! The quadrotor plant: the paper's full nonlinear model (Eq. 1-12), the rotor model (mixer,
//! effectiveness, limits, lag), ground contact and RK4. Knows nothing of controllers,
//! disturbance models, sockets or time beyond `dt`.

pub mod battery;
pub mod dynamics;
pub mod ground;
pub mod params;
pub mod rotors;
pub mod state;

pub use dynamics::{EulerTrig, derivative, rk4_step};
pub use ground::{Contact, GroundConfig, apply_contact};
pub use params::PlantParams;
pub use rotors::{RotorConfig, Rotors};
pub use state::PlantState;
