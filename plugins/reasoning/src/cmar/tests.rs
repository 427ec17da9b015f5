//! The CMAR planner against a fixed reasoner: TR order, inspections as one step, doors
//! worth the remembered areas behind them.

use super::*;
use crate::oracle::TableOracle;
use crate::planner::tests::belief;
use cmar_commonsense::{
    Accounting, Answer, AreaFunction, AreaProposal, Classified, CommonsenseError,
    Decision as Answered, ObjectRole, Ranking, RoomLabel, Satisfaction, Scored, Source, Task,
};
use cmar_msgs::{Aabb3, GraphNode, MapTopology, ObservedObject, TargetSpec};

/// A fixed reasoner: the listed names are containers, every room's containers form
/// one storage area, rankings follow `p` by candidate name (0.1 otherwise), and the
/// names with `p` of 0.5 or more satisfy any instruction.
pub struct StubReasoner {
    pub containers: Vec<&'static str>,
    pub p: Vec<(&'static str, f64)>,
}

impl Reasoner for StubReasoner {
    fn name(&self) -> String {
        "stub".into()
    }

    fn decide(&self, task: &Task) -> Result<Answered, CommonsenseError> {
        let p_of = |name: &str| {
            self.p
                .iter()
                .find(|(n, _)| *n == name)
                .map_or(0.1, |(_, p)| *p)
        };
        let answer = match task {
            Task::Classify { names } => Answer::Classes(
                names
                    .iter()
                    .map(|n| Classified {
                        name: n.clone(),
                        role: if self.containers.contains(&n.as_str()) {
                            ObjectRole::Container
                        } else {
                            ObjectRole::Movable
                        },
                    })
                    .collect(),
            ),
            Task::PartitionAreas { containers, .. } => Answer::Areas(vec![AreaProposal {
                function: AreaFunction::Storage,
                reason: "all together".into(),
                containers: containers.iter().map(|c| c.id.clone()).collect(),
            }]),
            // A candidate holding a listed container is worth that container.
            Task::Rank { candidates, .. } | Task::Relocate { candidates, .. } => {
                Answer::Ranking(Ranking {
                    ranked: candidates
                        .iter()
                        .map(|c| Scored {
                            id: c.id.clone(),
                            p: c.containers
                                .iter()
                                .filter(|k| self.p.iter().any(|(n, _)| n == k))
                                .map(|k| p_of(k))
                                .fold(p_of(&c.name), f64::max),
                        })
                        .collect(),
                })
            }
            Task::LabelRoom { labels, .. } => Answer::RoomLabel(RoomLabel {
                label: labels[0].clone(),
                p: 1.0,
            }),
            Task::Satisfies { objects, .. } => Answer::Matches(
                objects
                    .iter()
                    .map(|o| Satisfaction {
                        id: o.id.clone(),
                        satisfies: p_of(&o.name) >= 0.5,
                        score: p_of(&o.name),
                    })
                    .collect(),
            ),
        };
        Ok(Answered {
            answer,
            source: Source::Embedded,
        })
    }

    fn accounting(&self) -> Accounting {
        Accounting::default()
    }

    fn reset_accounting(&self) {}
}

fn boxed(
    instance: u32,
    category: &str,
    min: [f64; 3],
    max: [f64; 3],
    openable: bool,
) -> ObservedObject {
    ObservedObject {
        instance,
        category: category.into(),
        bbox: Aabb3 { min, max },
        openable,
        open: false,
        pixels: 0,
        seen: false,
    }
}

fn planner(reasoner: StubReasoner) -> CmarPlanner {
    let params = cmar_node::Params::default();
    CmarPlanner::new(
        "cmar",
        Arc::new(reasoner),
        CmarOptions::from_params(&params),
    )
}

#[test]
fn tr_inspects_the_original_container_before_any_other() {
    // The remembered mug sat in the far cabinet (10); a nearer, more likely-looking
    // drawer (11) stands by the robot.
    let mut b = belief(vec![], vec![]);
    b.task = TaskKind::Tr;
    b.target = TargetSpec::Category("mug".into());
    for o in [
        boxed(10, "cabinet", [8.0, 0.0, 0.0], [9.0, 0.6, 0.9], true),
        boxed(11, "drawer", [1.0, 0.0, 0.0], [1.5, 0.5, 0.8], true),
        boxed(20, "mug", [8.3, 0.2, 0.3], [8.4, 0.3, 0.4], false),
    ] {
        b.objects.insert(o.instance, o);
    }
    let stub = StubReasoner {
        containers: vec!["cabinet", "drawer"],
        p: vec![("drawer", 0.9), ("cabinet", 0.2)],
    };
    let mut p = planner(stub);
    let mut oracle = TableOracle::new()
        .object(10, Some(9.0))
        .object(11, Some(1.0));
    let d = p.decide(&b, &mut oracle).unwrap();
    assert_eq!(d.action, Action::Open { instance: 10 }, "{}", d.reason);
    assert!(d.counts_as_step);
    // The graph goes out once per rebuild: the mug on the cabinet, one storage area.
    let g = p.take_scene_graph().expect("a fresh scene graph");
    assert_eq!(g.support, vec![(20, 10)]);
    assert_eq!(g.areas.len(), 1);
    assert_eq!(g.areas[0].containers, vec![10, 11]);
    assert!(p.take_scene_graph().is_none());
    // Once it is opened (and the mug not there), the rest of the house follows.
    b.opened.insert(10);
    b.blacklist.add_object(10);
    let d = p.decide(&b, &mut oracle).unwrap();
    assert_eq!(d.action, Action::Open { instance: 11 }, "{}", d.reason);

    // The same house as IOS: the likelier drawer comes first.
    b.task = TaskKind::Ios;
    b.opened.clear();
    b.blacklist = Default::default();
    let stub = StubReasoner {
        containers: vec!["cabinet", "drawer"],
        p: vec![("drawer", 0.9), ("cabinet", 0.2)],
    };
    let d = planner(stub).decide(&b, &mut oracle).unwrap();
    assert_eq!(d.action, Action::Open { instance: 11 }, "{}", d.reason);
}

#[test]
fn an_inspect_visits_every_container_of_the_area_as_one_step() {
    let mut b = belief(vec![], vec![]);
    b.target = TargetSpec::Category("mug".into());
    for o in [
        boxed(10, "cabinet", [0.0, 0.0, 0.0], [1.0, 0.6, 0.9], true),
        boxed(11, "drawer", [1.2, 0.0, 0.0], [1.7, 0.5, 0.8], true),
        boxed(12, "table", [2.0, 0.0, 0.0], [3.0, 1.0, 0.75], false),
    ] {
        b.objects.insert(o.instance, o);
    }
    let stub = StubReasoner {
        containers: vec!["cabinet", "drawer", "table"],
        p: vec![],
    };
    let mut p = planner(stub);
    let mut oracle = TableOracle::new()
        .object(10, Some(2.0))
        .object(11, Some(3.0))
        .object(12, Some(4.0));
    let mut visited = Vec::new();
    for k in 0..3 {
        let d = p.decide(&b, &mut oracle).unwrap();
        assert_eq!(d.counts_as_step, k == 0, "{}", d.reason);
        let instance = match d.action {
            Action::Open { instance } | Action::Inspect { instance } => instance,
            other => panic!("{other}"),
        };
        b.blacklist.add_object(instance);
        visited.push(instance);
    }
    visited.sort_unstable();
    assert_eq!(visited, vec![10, 11, 12]);
    // Nothing left: no frontier either.
    let d = p.decide(&b, &mut oracle).unwrap();
    assert!(matches!(d.action, Action::GiveUp(_)));
}

#[test]
fn a_closed_door_is_worth_the_remembered_area_behind_it() {
    // Two rooms: the robot's, with a drawer; behind a closed door, a remembered
    // fridge no path reaches while the door is shut.
    let mut b = belief(vec![], vec![]);
    b.target = TargetSpec::Category("milk".into());
    let mut door = boxed(30, "door", [4.0, -0.45, 0.0], [4.05, 0.45, 2.0], true);
    door.seen = true;
    for o in [
        boxed(10, "drawer", [1.0, 0.0, 0.0], [1.5, 0.5, 0.8], true),
        boxed(11, "fridge", [8.0, 0.0, 0.0], [8.8, 0.7, 1.8], true),
        door,
    ] {
        b.objects.insert(o.instance, o);
    }
    b.topology = Arc::new(MapTopology {
        nodes: vec![
            GraphNode {
                id: 0,
                position: [1.0, 1.0],
                room: Some(0),
            },
            GraphNode {
                id: 1,
                position: [8.0, 1.0],
                room: Some(1),
            },
        ],
        object_nodes: vec![(10, 0), (11, 1), (30, 0)],
        ..MapTopology::default()
    });
    let stub = || StubReasoner {
        containers: vec!["drawer", "fridge"],
        p: vec![("fridge", 0.9), ("drawer", 0.2)],
    };
    let mut oracle = TableOracle::new()
        .object(10, Some(2.0))
        .object(11, None)
        .object(30, Some(3.0));
    let d = planner(stub()).decide(&b, &mut oracle).unwrap();
    assert_eq!(d.action, Action::Open { instance: 30 }, "{}", d.reason);

    // With nothing remembered behind it, the door is a bare door again.
    b.objects.remove(&11);
    let d = planner(stub()).decide(&b, &mut oracle).unwrap();
    assert_eq!(d.action, Action::Open { instance: 10 }, "{}", d.reason);
}
