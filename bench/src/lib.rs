//! `cmar bench` and `cmar eval`: the paper's suites (`suites`, with their seeded episodes
//! in `suite`, statistics in `stats`, reports in `report` and run-to-run comparisons in
//! `compare`, sharded runs and their merge in `shard`), the paper's evaluation tables (`eval`), and the benchmarks of the parts:
//! transport, mapping, the head camera, commonsense, the decoders (`fuzz`) and the
//! hardware bridge against a real roscore (`hardware`), the MCAP recorder (`record`) and the
//! Foxglove viewer's cost to an episode (`view`).

pub mod commonsense;
pub mod compare;
pub mod eval;
pub mod figure;
pub mod fuzz;
pub mod hardware;
pub mod map;
pub mod record;
pub mod render;
pub mod report;
pub mod robot_cpu;
pub mod shard;
pub mod sim_ros;
mod stats;
pub mod stop_trials;
mod suite;
pub mod suites;
pub mod sweep;
pub mod transport;
pub mod view;
