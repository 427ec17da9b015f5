//! `PathOracle`: how a planner asks for A* path lengths without knowing who plans them.
//! The planner node implements it over `map/path` queries; tests use `TableOracle`.

use std::collections::BTreeMap;

use cmar_msgs::PathGoal;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("path query failed: {0}")]
pub struct OracleError(pub String);

/// A* path lengths on the current explored map.
pub trait PathOracle {
    /// Length of the shortest path from `from` to `goal`; `Ok(None)` when no path exists,
    /// or when the best path ends beyond reach of the goal object.
    fn length(&mut self, from: [f64; 2], goal: &PathGoal) -> Result<Option<f64>, OracleError>;
}

/// A fixed answer table, for planner tests here and in later crates. Points not in the
/// table get the straight-line distance; objects not in the table are unreachable.
#[derive(Debug, Clone, Default)]
pub struct TableOracle {
    pub points: Vec<([f64; 2], Option<f64>)>,
    pub objects: BTreeMap<u32, Option<f64>>,
    /// Queries answered so far.
    pub queries: u32,
}

impl TableOracle {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn point(mut self, p: [f64; 2], length: Option<f64>) -> Self {
        self.points.push((p, length));
        self
    }

    pub fn object(mut self, instance: u32, length: Option<f64>) -> Self {
        self.objects.insert(instance, length);
        self
    }
}

impl PathOracle for TableOracle {
    fn length(&mut self, from: [f64; 2], goal: &PathGoal) -> Result<Option<f64>, OracleError> {
        self.queries += 1;
        Ok(match goal {
            PathGoal::Point(p) => self
                .points
                .iter()
                .find(|(q, _)| (q[0] - p[0]).abs() < 1e-9 && (q[1] - p[1]).abs() < 1e-9)
                .map(|(_, l)| *l)
                .unwrap_or_else(|| {
                    Some(((p[0] - from[0]).powi(2) + (p[1] - from[1]).powi(2)).sqrt())
                }),
            PathGoal::Object(i) => self.objects.get(i).copied().flatten(),
        })
    }
}
