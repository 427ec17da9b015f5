//! Running the robot graph: which nodes make it (`graphs`), one episode under the
//! lockstep or the zenoh executor with its metrics (`episode`), the pybullet bridge as a
//! child process (`pybullet`), the LLM gateway peer (`llm_gateway`), the zenoh configs a
//! process uses (`net`), the secure deployment's certificates (`certs`) and TLS and
//! access-control settings (`secure`), the two machines of a deployment (`roles`, from
//! the file `deploy_config` reads) and the operator's task and status (`operator`), and
//! the house sets and instruction table the commands read.
//! The layers depend one way: `net` ← `llm_gateway` ← `graphs` ← `episode` ← `pybullet`.

pub mod certs;
pub mod contract;
pub mod deploy_config;
pub mod episode;
pub mod graphs;
pub mod hardware;
pub mod houses;
pub mod instructions;
pub mod llm_gateway;
pub mod memory_cmd;
pub mod memory_store;
pub mod net;
pub mod operator;
pub mod pybullet;
pub mod record;
pub mod replay;
pub mod resimulate;
pub mod roles;
pub mod secure;
pub mod sim_ros;
pub mod sim_ros_head;
pub mod view;
pub mod view_convert;
pub mod world_prior;

pub use net::NetArgs;
