//! The cmar data flow as plain data: message types, the key-expression contract and the
//! wire codecs. This crate knows nothing of zenoh, so every plugin can depend on it and
//! stay quick to build and test.

pub mod codec;
pub mod fuzz;
pub mod geometry;
pub mod keys;
pub mod msg;
pub mod pixels;
pub mod samples;
pub mod shared;
pub mod types;
pub mod validate;

pub use bytes::Bytes;
pub use codec::{decode, encode, CodecError, Format, WireEncoding};
pub use geometry::{Aabb3, Pose2, Pose3};
pub use keys::{Keys, Schema};
pub use msg::{Msg, Stamped};
pub use pixels::Pixels;
pub use shared::{decode_shared, encode_segments};
pub use types::*;
