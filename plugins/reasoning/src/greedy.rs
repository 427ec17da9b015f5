//! The Greedy baseline (paper §IV-A): "selects the closest actionable target via A*
//! planning in the explored map" — the frontier or closed object with the shortest path.

use crate::oracle::PathOracle;
use crate::planner::{candidates, Action, Belief, Decision, PlanError, Planner, NOTHING_LEFT};

#[derive(Debug, Clone, Default)]
pub struct GreedyPlanner;

impl GreedyPlanner {
    pub fn new() -> Self {
        Self
    }
}

impl Planner for GreedyPlanner {
    fn name(&self) -> &str {
        "greedy"
    }

    fn decide(
        &mut self,
        belief: &Belief,
        oracle: &mut dyn PathOracle,
    ) -> Result<Decision, PlanError> {
        let from = belief.robot.xy();
        let all = candidates(belief);
        let total = all.len();
        let mut best = None;
        // Candidates come in a fixed order and only a strictly shorter path replaces the
        // incumbent, so ties go to the earlier candidate (frontiers before objects, lower
        // ids first) and the choice is reproducible.
        for c in all {
            let Some(length) = oracle.length(from, &c.path_goal())? else {
                continue;
            };
            if !length.is_finite() {
                continue;
            }
            if best.as_ref().is_none_or(|(l, _)| length < *l) {
                best = Some((length, c));
            }
        }
        Ok(match best {
            Some((length, c)) => Decision::new(
                c.action(),
                format!("{c} is the closest of {total} targets ({length:.2} m)"),
            ),
            None => Decision::new(
                Action::GiveUp(NOTHING_LEFT.into()),
                format!("none of {total} targets is reachable"),
            ),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::oracle::TableOracle;
    use crate::planner::tests::{belief, frontier, object};

    #[test]
    fn picks_the_nearer_target_by_path_length_not_straight_line() {
        // The frontier is closer as the crow flies but behind a wall.
        let b = belief(
            vec![frontier(1, [1.0, 0.0])],
            vec![object(10, "fridge", true, false)],
        );
        let mut oracle = TableOracle::new()
            .point([1.0, 0.0], Some(9.0))
            .object(10, Some(4.0));
        let d = GreedyPlanner::new().decide(&b, &mut oracle).unwrap();
        assert_eq!(d.action, Action::Open { instance: 10 });

        let mut oracle = TableOracle::new()
            .point([1.0, 0.0], Some(3.0))
            .object(10, Some(4.0));
        let d = GreedyPlanner::new().decide(&b, &mut oracle).unwrap();
        assert_eq!(d.action, Action::Explore { centre: [1.0, 0.0] });
    }

    #[test]
    fn skips_blacklisted_opened_and_unreachable_targets() {
        let mut b = belief(
            vec![frontier(1, [1.0, 0.0]), frontier(2, [8.0, 0.0])],
            vec![
                object(10, "fridge", true, false),
                object(11, "drawer", true, false),
            ],
        );
        b.blacklist.add_point([1.0, 0.0]);
        b.blacklist.add_object(10);
        b.opened.insert(11);
        let mut oracle = TableOracle::new()
            .point([1.0, 0.0], Some(1.0))
            .point([8.0, 0.0], Some(8.0))
            .object(10, Some(0.5))
            .object(11, Some(0.5));
        let d = GreedyPlanner::new().decide(&b, &mut oracle).unwrap();
        assert_eq!(d.action, Action::Explore { centre: [8.0, 0.0] });

        b.blacklist.add_point([8.0, 0.0]);
        let d = GreedyPlanner::new().decide(&b, &mut oracle).unwrap();
        assert_eq!(d.action, Action::GiveUp(NOTHING_LEFT.into()));

        let b = belief(vec![frontier(3, [2.0, 0.0])], vec![]);
        let mut oracle = TableOracle::new().point([2.0, 0.0], None);
        let d = GreedyPlanner::new().decide(&b, &mut oracle).unwrap();
        assert_eq!(d.action, Action::GiveUp(NOTHING_LEFT.into()));
    }

    #[test]
    fn ties_go_to_the_lower_frontier_id() {
        let b = belief(
            vec![frontier(7, [0.0, 2.0]), frontier(3, [2.0, 0.0])],
            vec![object(1, "fridge", true, false)],
        );
        let mut oracle = TableOracle::new().object(1, Some(2.0));
        let d = GreedyPlanner::new().decide(&b, &mut oracle).unwrap();
        assert_eq!(d.action, Action::Explore { centre: [2.0, 0.0] });
    }
}
