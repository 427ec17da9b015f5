//! The planners by name: every method id of the benchmark, which of them ask the
//! Reasoner, and the one constructor the nodes, the benchmarks and the CLI share.

use std::sync::Arc;

use cmar_commonsense::Reasoner;
use cmar_node::Params;

use crate::baselines::{EscPlanner, MomaPlanner};
use crate::cmar::{CmarOptions, CmarPlanner, ContainerOrder};
use crate::greedy::GreedyPlanner;
use crate::planner::Planner;
use crate::random::RandomPlanner;

/// Every planner id, in the paper's table order.
pub const PLANNERS: &[&str] = &[
    "random",
    "greedy",
    "esc",
    "unstructured-llm",
    "moma-llm-hydra",
    "moma-llm",
    "cmar",
    "moma-llm-f3dsg",
    "cmar-no-area-opt",
    "cmar-random-order",
    "cmar-greedy-order",
];

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum UnknownPlanner {
    #[error("unknown planner `{0}` (known: {known})", known = PLANNERS.join(", "))]
    Unknown(String),
    #[error("planner `{0}` needs a reasoner: {1}")]
    NoReasoner(String, String),
    #[error("planner `{0}` needs an LLM backend (commonsense.backend = openai or gateway)")]
    NeedsLlm(String),
}

/// Whether planner `name` asks a Reasoner (and so needs one built).
pub fn needs_reasoner(name: &str) -> bool {
    !matches!(name, "random" | "greedy")
}

/// The planner named in a config or on a command line. Reasoner-backed planners use
/// `reasoner` (shared across episodes by benchmarks; its answers are deterministic).
pub fn planner_by_name(
    name: &str,
    params: &Params,
    reasoner: Option<Arc<dyn Reasoner>>,
) -> Result<Box<dyn Planner>, UnknownPlanner> {
    let need = || {
        reasoner
            .clone()
            .ok_or_else(|| UnknownPlanner::NoReasoner(name.to_string(), "none given".into()))
    };
    let cmar = |optimise_areas, order| {
        let mut o = CmarOptions::from_params(params);
        o.optimise_areas = optimise_areas;
        o.order = order;
        o
    };
    Ok(match name {
        "greedy" => Box::new(GreedyPlanner::new()),
        "random" => Box::new(RandomPlanner::from_params(params)),
        "cmar" => Box::new(CmarPlanner::new(
            name,
            need()?,
            cmar(true, ContainerOrder::Eq3),
        )),
        "cmar-no-area-opt" => Box::new(CmarPlanner::new(
            name,
            need()?,
            cmar(false, ContainerOrder::Eq3),
        )),
        "cmar-random-order" => Box::new(CmarPlanner::new(
            name,
            need()?,
            cmar(true, ContainerOrder::Random),
        )),
        "cmar-greedy-order" => Box::new(CmarPlanner::new(
            name,
            need()?,
            cmar(true, ContainerOrder::Greedy),
        )),
        "esc" => Box::new(EscPlanner::new(need()?)),
        "moma-llm" | "moma-llm-hydra" => Box::new(MomaPlanner::new(name, need()?, false, params)),
        "moma-llm-f3dsg" => Box::new(MomaPlanner::new(name, need()?, true, params)),
        "unstructured-llm" => {
            let r = need()?;
            if r.name() == "embedded" {
                return Err(UnknownPlanner::NeedsLlm(name.to_string()));
            }
            Box::new(MomaPlanner::unstructured(r, params))
        }
        other => return Err(UnknownPlanner::Unknown(other.to_string())),
    })
}
