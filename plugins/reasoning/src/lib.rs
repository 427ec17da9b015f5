//! Reasoning: the `Planner` trait every search strategy implements (CMAR and the
//! baselines), the baseline planners, and `PlannerNode`, which turns a planner's
//! high-level decisions into actuation goals and owns the task's bookkeeping.

pub mod area_opt;
pub mod baselines;
pub mod choice;
pub mod cmar;
pub mod container_order;
pub mod f3dsg;
pub mod greedy;
pub mod grounding;
pub mod node;
pub mod oracle;
pub mod planner;
pub mod random;
pub mod registry;
pub mod target;

pub use cmar::{CmarOptions, CmarPlanner, ContainerOrder};
pub use greedy::GreedyPlanner;
pub use node::PlannerNode;
pub use oracle::{OracleError, PathOracle, TableOracle};
pub use planner::{
    candidates, Action, Belief, Blacklist, Candidate, Decision, Outcome, PlanError, Planner,
    StepRecord, Usage, NOTHING_LEFT,
};
pub use random::RandomPlanner;
pub use registry::{needs_reasoner, planner_by_name, UnknownPlanner, PLANNERS};
pub use target::{category_matches, first_seen_target, matches_target, normalize_category};
