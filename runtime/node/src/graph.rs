//! The static wiring of one robot: its nodes in rank order (the order they run within a
//! tick) and who feeds whom. Both executors schedule from this one description.
//!
//! An edge from a lower-ranked to a higher-ranked node is *same-tick*: the consumer at
//! tick k waits for the producer's tick k. Any other edge (feedback, such as actuation ->
//! bridge) is *delayed*: the consumer at tick k reads the producer's tick k - 1.

use zenoh_keyexpr::keyexpr;

use crate::node::{NodeSpec, Role};

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum GraphError {
    #[error("node `{0}` is declared twice")]
    Duplicate(String),
    #[error("node `{node}`: `{key}` is not a valid key-expression: {reason}")]
    BadKey {
        node: String,
        key: String,
        reason: String,
    },
    #[error("robot node `{node}` may not use `{key}`: `sim/**` is for bridges and metrics only")]
    GroundTruthAccess { node: String, key: String },
    #[error("`{key}` is served by both `{a}` and `{b}`")]
    TwoServers { key: String, a: String, b: String },
}

/// How one node depends on another.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Upstream {
    pub node: usize,
    /// True when the consumer reads the producer's previous tick.
    pub delayed: bool,
    /// The producer's publications that the consumer subscribes to.
    pub keys: Vec<String>,
}

#[derive(Debug, Clone)]
pub struct Graph {
    specs: Vec<NodeSpec>,
    upstreams: Vec<Vec<Upstream>>,
    sim_root: String,
}

fn parse<'a>(node: &str, key: &'a str) -> Result<&'a keyexpr, GraphError> {
    keyexpr::new(key).map_err(|e| GraphError::BadKey {
        node: node.to_string(),
        key: key.to_string(),
        reason: e.to_string(),
    })
}

/// Whether two key-expressions intersect, by zenoh's own rules.
pub fn intersects(a: &str, b: &str) -> bool {
    match (keyexpr::new(a), keyexpr::new(b)) {
        (Ok(a), Ok(b)) => a.intersects(b),
        _ => false,
    }
}

impl Graph {
    /// Validates the specs (given in rank order) and derives the schedule. `sim_all` is
    /// the robot's `sim/**` key-expression.
    pub fn new(specs: Vec<NodeSpec>, sim_all: &str) -> Result<Self, GraphError> {
        let sim = parse("graph", sim_all)?;
        for (i, s) in specs.iter().enumerate() {
            if specs[..i].iter().any(|o| o.name == s.name) {
                return Err(GraphError::Duplicate(s.name.clone()));
            }
            let used = s
                .subscribes
                .iter()
                .chain(&s.publishes)
                .chain(&s.queryables)
                .chain(&s.queries);
            for key in used {
                let ke = parse(&s.name, key)?;
                if s.role == Role::Robot && ke.intersects(sim) {
                    return Err(GraphError::GroundTruthAccess {
                        node: s.name.clone(),
                        key: key.clone(),
                    });
                }
            }
            for q in &s.queryables {
                for o in &specs[..i] {
                    if o.queryables.iter().any(|k| intersects(k, q)) {
                        return Err(GraphError::TwoServers {
                            key: q.clone(),
                            a: o.name.clone(),
                            b: s.name.clone(),
                        });
                    }
                }
            }
        }
        let upstreams = (0..specs.len())
            .map(|c| {
                (0..specs.len())
                    .filter(|&p| p != c)
                    .filter_map(|p| {
                        let keys: Vec<String> = specs[p]
                            .publishes
                            .iter()
                            .filter(|k| specs[c].subscribes.iter().any(|s| intersects(s, k)))
                            .cloned()
                            .collect();
                        (!keys.is_empty()).then_some(Upstream {
                            node: p,
                            delayed: p >= c,
                            keys,
                        })
                    })
                    .collect()
            })
            .collect();
        Ok(Self {
            specs,
            upstreams,
            sim_root: sim_all.to_string(),
        })
    }

    pub fn len(&self) -> usize {
        self.specs.len()
    }

    pub fn is_empty(&self) -> bool {
        self.specs.is_empty()
    }

    pub fn specs(&self) -> &[NodeSpec] {
        &self.specs
    }

    pub fn spec(&self, i: usize) -> &NodeSpec {
        &self.specs[i]
    }

    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.specs.iter().position(|s| s.name == name)
    }

    pub fn upstreams(&self, i: usize) -> &[Upstream] {
        &self.upstreams[i]
    }

    /// A source has no same-tick upstream: it starts each tick (the bridge, the clock).
    pub fn is_source(&self, i: usize) -> bool {
        self.upstreams[i].iter().all(|u| u.delayed)
    }

    /// The node serving queries on `key`.
    pub fn server_of(&self, key: &str) -> Option<usize> {
        self.specs
            .iter()
            .position(|s| s.queryables.iter().any(|q| intersects(q, key)))
    }

    /// Whether `node` subscribes to `key`.
    pub fn subscribes(&self, node: usize, key: &str) -> bool {
        self.specs[node]
            .subscribes
            .iter()
            .any(|s| intersects(s, key))
    }

    /// Whether `key` is one of `node`'s passive subscriptions.
    pub fn is_passive(&self, node: usize, key: &str) -> bool {
        self.specs[node].passive.iter().any(|s| intersects(s, key))
    }

    /// The tick a query from `client` at `tick` may require of the server of `key`.
    pub fn required_tick(&self, client: usize, key: &str, tick: u64) -> u64 {
        match self.server_of(key) {
            Some(server) if server < client => tick,
            _ => tick.saturating_sub(1),
        }
    }

    pub fn sim_root(&self) -> &str {
        &self.sim_root
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(name: &str, role: Role) -> NodeSpec {
        NodeSpec::new(name, role)
    }

    #[test]
    fn ranks_give_same_tick_and_delayed_edges() {
        let g = Graph::new(
            vec![
                spec("sim", Role::Bridge)
                    .publish("cmar/r/sensors/odom")
                    .subscribe("cmar/r/actuation/*"),
                spec("map", Role::Robot)
                    .subscribe("cmar/r/sensors/**")
                    .serve("cmar/r/map/path"),
                spec("act", Role::Robot)
                    .subscribe("cmar/r/sensors/odom")
                    .publish("cmar/r/actuation/cmd_vel")
                    .query("cmar/r/map/path"),
            ],
            "cmar/r/sim/**",
        )
        .unwrap();
        assert!(g.is_source(0));
        assert!(!g.is_source(1));
        assert_eq!(g.upstreams(0)[0].node, 2);
        assert!(g.upstreams(0)[0].delayed);
        assert!(!g.upstreams(2)[0].delayed);
        assert_eq!(g.required_tick(2, "cmar/r/map/path", 5), 5);
        assert_eq!(g.required_tick(0, "cmar/r/map/path", 5), 4);
    }

    #[test]
    fn robot_nodes_cannot_reach_ground_truth() {
        let err = Graph::new(
            vec![spec("planner", Role::Robot).subscribe("cmar/r/**")],
            "cmar/r/sim/**",
        )
        .unwrap_err();
        assert!(matches!(err, GraphError::GroundTruthAccess { .. }));
        let err = Graph::new(
            vec![spec("planner", Role::Robot).query("cmar/r/sim/ground_truth")],
            "cmar/r/sim/**",
        )
        .unwrap_err();
        assert!(matches!(err, GraphError::GroundTruthAccess { .. }));
        assert!(Graph::new(
            vec![spec("sim", Role::Bridge).serve("cmar/r/sim/ground_truth")],
            "cmar/r/sim/**"
        )
        .is_ok());
    }
}
