//! The node abstraction of cmar and the deterministic lockstep executor.
//!
//! A node is plain synchronous Rust: it declares the keys it subscribes to, publishes and
//! serves, and reacts to inputs tick by tick. It never sees a zenoh type; the same node
//! runs under the lockstep executor here and under the zenoh executor in `cmar-runtime`.

pub mod diag;
pub mod graph;
pub mod lockstep;
pub mod node;
pub mod params;

pub use graph::{Graph, GraphError};
pub use lockstep::Lockstep;
pub use node::{memory_of, Ctx, Input, Node, NodeError, NodeSpec, QueryError, QueryPort, Role};
pub use params::{Params, ParamsError};
