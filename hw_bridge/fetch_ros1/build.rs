//! Generates the Rust types of the vendored ROS 1 message definitions under `ros/` with
//! roslibrust's generator, offline: no ROS installation is needed to build.

use std::path::PathBuf;

fn main() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("ros");
    let (tokens, inputs) =
        roslibrust_codegen::find_and_generate_ros_messages_without_ros_package_path(vec![
            root.clone()
        ])
        .unwrap_or_else(|e| panic!("generating ROS types from {}: {e}", root.display()));
    let out = PathBuf::from(std::env::var("OUT_DIR").expect("cargo sets OUT_DIR"));
    std::fs::write(out.join("ros_types.rs"), tokens.to_string())
        .expect("writing the generated ROS types");
    println!("cargo:rerun-if-changed={}", root.display());
    for path in inputs {
        println!("cargo:rerun-if-changed={}", path.display());
    }
}
