//! The zenoh shell of cmar: it runs `cmar_node::Node`s each in its own zenoh session,
//! reproducing the lockstep executor's schedule over the network, and opens routers and
//! observer sessions from `config/zenoh/*.json5`.
//!
//! This is the only crate that knows zenoh. Node logic never sees a zenoh type.

pub mod config;
pub mod executor;
pub mod memory;
pub mod observer;
pub mod scheduler;
pub mod service;
pub mod wire;

pub use config::{load_zenoh_config, ZenohConfigError};
pub use executor::{run_node, NodeHandle, RunOptions, RunReport};
pub use observer::Observer;
pub use scheduler::Clock;
