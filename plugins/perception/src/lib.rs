//! Perception: camera frames and container views to world-frame object instances.
//!
//! A pure core ([`Perception`]) that remembers every instance a ground-truth-segmentation
//! camera has shown, and a thin [`PerceptionNode`] shell over it. Only what such a camera
//! gives ever leaves this crate: category, box, pixel evidence, openable/open; never an
//! object's kind, parent or contents beyond what a container view shows.

pub mod camera;
pub mod error;
pub mod labels;
pub mod memory;
pub mod node;
pub mod perceive;

pub use camera::{optical_pose, CameraModel};
pub use error::PerceptionError;
pub use labels::{SurfaceClass, FLOOR, WALL};
pub use memory::{Instance, ObjectMemory};
pub use node::PerceptionNode;
pub use perceive::{Perception, SeenRule};
