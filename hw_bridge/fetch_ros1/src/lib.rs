//! The Fetch's ROS 1 stack as a cmar bridge: the same keys the simulator bridges publish
//! and obey, from and to a real robot (or anything that answers on its topics).
//!
//! Pure parts, tested without ROS: the topic map (`config`), image decoding (`image`),
//! RGB/depth pairing (`pairing`), the transform tree (`tf`), message conversion
//! (`convert`), the head and torso goals (`head`) and the safety rules (`safety`). The
//! one ROS shell (`shell`) runs roslibrust on its own tokio runtime; `node` is the cmar
//! node the executor runs.

pub mod config;
pub mod convert;
pub mod head;
pub mod image;
pub mod node;
pub mod pairing;
pub mod ros;
pub mod rosmaster;
pub mod safety;
pub mod shell;
pub mod tf;

pub use config::{ConfigError, FetchRos1Config};
pub use node::FetchRos1Node;
pub use shell::{Link, Shell};
