//! The ROS 1 message types the bridge speaks, generated at build time from the vendored
//! definitions in `hw_bridge/fetch_ros1/ros/` (see its NOTICE.md). Each type carries the
//! md5 sum and full definition that TCPROS checks at connection time.

#![allow(
    clippy::all,
    non_snake_case,
    non_camel_case_types,
    unused_imports,
    dead_code
)]

include!(concat!(env!("OUT_DIR"), "/ros_types.rs"));
