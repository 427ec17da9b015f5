//! Perception: camera frames and container views to world-frame object instances.
//!
//! A pure core ([`Perception`]) that lifts each frame's detections (a detector's, or a
//! simulator's ground truth read by [`ground_truth`]) to world boxes and remembers every
//! instance they showed, and a thin [`PerceptionNode`] shell over it. Only what a
//! detector gives ever leaves this crate: category, box, pixel evidence, openable/open;
//! never an object's kind, parent or contents beyond what a container view shows.

pub mod camera;
pub mod error;
pub mod ground_truth;
pub mod labels;
pub mod lift;
pub mod memory;
pub mod node;
pub mod perceive;

pub use camera::{optical_pose, CameraModel};
pub use error::PerceptionError;
pub use labels::{SurfaceClass, FLOOR, WALL};
pub use memory::{Instance, ObjectMemory, MEMORY_VERSION};
pub use node::PerceptionNode;
pub use perceive::{Perception, SeenRule};
