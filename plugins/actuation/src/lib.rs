//! Actuation: executes goals as cmd_vel and articulation requests within the Fetch limits.
//! `controller` is the pure motion core (no bus, no time source); `node` drives it.

pub mod controller;
pub mod node;

pub use controller::{control, ControlState, Gains, Limits, Mode};
pub use node::{ActuationNode, Tuning};
