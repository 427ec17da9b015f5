//! The Random baseline (paper §IV-A): "uniform random selection among available actions
//! (frontiers and closed objects)", seeded from `planner.seed` so runs reproduce.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::oracle::PathOracle;
use crate::planner::{candidates, Action, Belief, Decision, PlanError, Planner, NOTHING_LEFT};

#[derive(Debug, Clone)]
pub struct RandomPlanner {
    rng: ChaCha8Rng,
}

impl RandomPlanner {
    pub fn new(seed: u64) -> Self {
        Self {
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }

    pub fn from_params(params: &cmar_node::Params) -> Self {
        Self::new(params.planner.seed)
    }
}

impl Planner for RandomPlanner {
    fn name(&self) -> &str {
        "random"
    }

    fn decide(
        &mut self,
        belief: &Belief,
        oracle: &mut dyn PathOracle,
    ) -> Result<Decision, PlanError> {
        let from = belief.robot.xy();
        // "Available" actions are the reachable ones: drawing an unreachable target would
        // only burn a step and count towards the consecutive-failure limit.
        let mut available = Vec::new();
        for c in candidates(belief) {
            if oracle
                .length(from, &c.path_goal())?
                .is_some_and(f64::is_finite)
            {
                available.push(c);
            }
        }
        if available.is_empty() {
            return Ok(Decision::new(
                Action::GiveUp(NOTHING_LEFT.into()),
                "no reachable frontier or closed object",
            ));
        }
        let n = available.len();
        let c = available.swap_remove(self.rng.gen_range(0..n));
        Ok(Decision::new(
            c.action(),
            format!("{c} drawn uniformly from {n} targets"),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::oracle::TableOracle;
    use crate::planner::tests::{belief, frontier, object};

    fn draws(seed: u64) -> Vec<Action> {
        let b = belief(
            (1..=5).map(|i| frontier(i, [i as f64, 0.0])).collect(),
            vec![
                object(10, "fridge", true, false),
                object(11, "drawer", true, false),
            ],
        );
        let mut oracle = TableOracle::new().object(10, Some(1.0)).object(11, None);
        let mut p = RandomPlanner::new(seed);
        (0..30)
            .map(|_| p.decide(&b, &mut oracle).unwrap().action)
            .collect()
    }

    #[test]
    fn is_deterministic_for_a_seed() {
        assert_eq!(draws(7), draws(7));
        assert_ne!(draws(7), draws(8));
    }

    #[test]
    fn draws_only_available_targets_and_covers_them() {
        let d = draws(3);
        // Object 11 is unreachable and never drawn; the six others all come up in 30 draws.
        assert!(!d.contains(&Action::Open { instance: 11 }));
        assert!(d.contains(&Action::Open { instance: 10 }));
        for i in 1..=5 {
            assert!(d.contains(&Action::Explore {
                centre: [i as f64, 0.0]
            }));
        }
    }

    #[test]
    fn gives_up_when_nothing_is_available() {
        let b = belief(vec![], vec![object(10, "fridge", true, true)]);
        let d = RandomPlanner::new(0)
            .decide(&b, &mut TableOracle::new())
            .unwrap();
        assert_eq!(d.action, Action::GiveUp(NOTHING_LEFT.into()));
    }
}
