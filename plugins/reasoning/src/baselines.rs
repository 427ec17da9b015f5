//! The reasoner-backed baselines of the paper's tables, each one a set of candidates for
//! the shared ranking rule ([`crate::choice`]) — so under one backend they differ only in
//! the structure and the action space they expose:
//! - ESC-Interactive: frontiers (by the room they are in and the objects near them) and
//!   closed openable objects, scored by object–room / object–receptacle co-occurrence;
//! - MoMa-LLM: a room-level scene graph, atomic actions explore(room) /
//!   go_to_and_open(object) / navigate(object); for TR it first goes to the remembered
//!   location (paper §IV-B). "w/ Hydra" is the same planner on a constriction-segmented
//!   map (the mapping node's config); "w/ F3DSG" ranks containers with their functional
//!   area as context, one atomic action at a time;
//! - Unstructured LLM: every object as a flat list, without rooms (an LLM backend only).

use std::sync::Arc;

use cmar_commonsense::{Candidate as Cand, CandidateKind, Reasoner};
use cmar_msgs::{PathGoal, TaskKind};

use crate::choice;
use crate::f3dsg::{centre_xy, GraphBuilder, SceneGraph};
use crate::oracle::PathOracle;
use crate::planner::{
    path_from_robot, target_text, usage_of, visit, visited, Action, Belief, Decision, PlanError,
    Planner, Usage, NOTHING_LEFT,
};

/// Objects within this distance of a frontier describe what lies there (ESC).
const NEAR_FRONTIER_M: f64 = 3.0;

/// The candidates of one decision and the action each one stands for.
#[derive(Default)]
pub(crate) struct Menu {
    pub(crate) cands: Vec<Cand>,
    pub(crate) actions: Vec<Action>,
}

impl Menu {
    fn push(&mut self, c: Cand, a: Action) {
        self.cands.push(c);
        self.actions.push(a);
    }

    /// The shared rule over the menu; `GiveUp` when it is empty.
    fn choose(self, reasoner: &dyn Reasoner, target: &str) -> Result<Decision, PlanError> {
        Ok(match choice::best(reasoner, target, &self.cands)? {
            Some((i, p)) => Decision::new(
                self.actions[i].clone(),
                format!(
                    "{} (P {p:.2}, {:.1} m) of {} candidates",
                    self.cands[i].id,
                    self.cands[i].distance_m.unwrap_or(f64::NAN),
                    self.cands.len()
                ),
            ),
            None => Decision::new(Action::GiveUp(NOTHING_LEFT.into()), "no candidate left"),
        })
    }
}

/// Frontier candidates: each reachable, not blacklisted frontier, with its room's label
/// and (`with_nearby`) the objects seen near it.
fn frontiers(
    belief: &Belief,
    oracle: &mut dyn PathOracle,
    g: Option<&SceneGraph>,
    with_nearby: bool,
    menu: &mut Menu,
) -> Result<(), PlanError> {
    for f in belief.frontiers() {
        if belief.blacklist.contains_point(f.centre) {
            continue;
        }
        let Some(d) = path_from_robot(belief, oracle, &PathGoal::Point(f.centre))? else {
            continue;
        };
        let mut c = Cand::new(format!("frontier:{}", f.id), CandidateKind::Frontier, "");
        c.room = g.and_then(|g| g.room_label(f.room)).map(str::to_string);
        if with_nearby {
            c = c.with_objects(
                belief
                    .objects
                    .values()
                    .filter(|o| !o.bbox.is_empty())
                    .filter(|o| {
                        let p = centre_xy(&o.bbox);
                        (p[0] - f.centre[0]).hypot(p[1] - f.centre[1]) <= NEAR_FRONTIER_M
                    })
                    .map(|o| o.category.clone()),
            );
        }
        c.distance_m = Some(d);
        menu.push(c, Action::Explore { centre: f.centre });
    }
    Ok(())
}

/// open(door): every closed door not yet tried, with its path distance.
pub(crate) fn doors(
    belief: &Belief,
    oracle: &mut dyn PathOracle,
    menu: &mut Menu,
) -> Result<(), PlanError> {
    for o in belief.objects.values() {
        let door = o.category.eq_ignore_ascii_case("door");
        if !door || !o.openable || o.open || visited(belief, o.instance) {
            continue;
        }
        let Some(d) = path_from_robot(belief, oracle, &PathGoal::Object(o.instance))? else {
            continue;
        };
        let mut c = Cand::new(
            format!("door:{}", o.instance),
            CandidateKind::Frontier,
            "door",
        );
        c.distance_m = Some(d);
        menu.push(c, visit(o));
    }
    Ok(())
}

/// ESC-Interactive.
pub struct EscPlanner {
    builder: GraphBuilder,
    calls: u32,
}

impl EscPlanner {
    pub fn new(reasoner: Arc<dyn Reasoner>) -> Self {
        Self {
            builder: GraphBuilder::new(reasoner, false, 0.0).rooms_only(),
            calls: 0,
        }
    }
}

impl Planner for EscPlanner {
    fn name(&self) -> &str {
        "esc"
    }

    fn decide(
        &mut self,
        belief: &Belief,
        oracle: &mut dyn PathOracle,
    ) -> Result<Decision, PlanError> {
        if belief.seen_target().is_some() {
            return Ok(Decision::new(Action::Done, "the target is in view"));
        }
        let before = self.builder.calls;
        let g = self.builder.build(&belief.objects, &belief.topology)?;
        self.calls += self.builder.calls - before + 1;
        let mut menu = Menu::default();
        frontiers(belief, oracle, Some(&g), true, &mut menu)?;
        // Operable objects: closed openables (containers and doors).
        for o in belief.objects.values() {
            if !o.openable || o.open || visited(belief, o.instance) {
                continue;
            }
            let Some(d) = path_from_robot(belief, oracle, &PathGoal::Object(o.instance))? else {
                continue;
            };
            let mut c = Cand::new(
                format!("object:{}", o.instance),
                CandidateKind::Container,
                &o.category,
            );
            c.room = g
                .room_label(g.room_of.get(&o.instance).copied())
                .map(str::to_string);
            c.distance_m = Some(d);
            menu.push(c, visit(o));
        }
        menu.choose(
            self.builder.reasoner().as_ref(),
            target_text(&belief.target),
        )
    }

    fn usage(&self) -> Usage {
        usage_of(self.calls, self.builder.reasoner().as_ref())
    }
}

/// MoMa-LLM and its variants (see the module doc).
pub struct MomaPlanner {
    name: String,
    builder: GraphBuilder,
    /// Rank containers with their functional area as context (w/ F3DSG).
    areas: bool,
    /// No rooms at all: the flat object list (Unstructured LLM).
    flat: bool,
    remembered: Option<Vec<u32>>,
    calls: u32,
}

impl MomaPlanner {
    pub fn new(
        name: &str,
        reasoner: Arc<dyn Reasoner>,
        areas: bool,
        params: &cmar_node::Params,
    ) -> Self {
        let builder = GraphBuilder::new(reasoner, true, params.cmar.sigma)
            .open_layouts(params.cmar.open_layout_containers);
        Self {
            name: name.to_string(),
            builder: if areas { builder } else { builder.rooms_only() },
            areas,
            flat: false,
            remembered: None,
            calls: 0,
        }
    }

    pub fn unstructured(reasoner: Arc<dyn Reasoner>, params: &cmar_node::Params) -> Self {
        Self {
            name: "unstructured-llm".into(),
            flat: true,
            ..Self::new("unstructured-llm", reasoner, false, params)
        }
    }
}

impl Planner for MomaPlanner {
    fn name(&self) -> &str {
        &self.name
    }

    fn decide(
        &mut self,
        belief: &Belief,
        oracle: &mut dyn PathOracle,
    ) -> Result<Decision, PlanError> {
        if belief.seen_target().is_some() {
            return Ok(Decision::new(Action::Done, "the target is in view"));
        }
        let before = self.builder.calls;
        let g = self.builder.build(&belief.objects, &belief.topology)?;
        self.calls += self.builder.calls - before + 1;
        // TR: first to the remembered location (paper §IV-B).
        let remembered = self.remembered.get_or_insert_with(|| {
            if belief.task != TaskKind::Tr {
                return Vec::new();
            }
            g.support
                .iter()
                .filter(|(m, _)| {
                    belief
                        .objects
                        .get(m)
                        .is_some_and(|o| belief.is_target(&o.category))
                })
                .map(|(_, c)| *c)
                .collect()
        });
        if let Some(&c) = remembered.iter().find(|&&c| !visited(belief, c)) {
            if let Some(o) = belief.objects.get(&c) {
                return Ok(Decision::new(
                    visit(o),
                    format!("the target was last seen at {} {c}", o.category),
                ));
            }
        }
        let mut menu = Menu::default();
        if self.flat {
            frontiers(belief, oracle, None, false, &mut menu)?;
        } else {
            // explore(room): a room's nearest frontier stands for the room.
            let mut rooms = Menu::default();
            frontiers(belief, oracle, Some(&g), false, &mut rooms)?;
            for (c, a) in rooms.cands.into_iter().zip(rooms.actions) {
                let room = belief
                    .frontiers()
                    .iter()
                    .find(|f| format!("frontier:{}", f.id) == c.id)
                    .and_then(|f| f.room);
                let members: Vec<String> = g
                    .rooms
                    .iter()
                    .find(|r| r.id == room && room.is_some())
                    .map(|r| {
                        r.areas
                            .iter()
                            .flat_map(|&a| g.areas[a].containers.iter())
                            .filter_map(|i| belief.objects.get(i).map(|o| o.category.clone()))
                            .collect()
                    })
                    .unwrap_or_default();
                let c = match (&c.room, room) {
                    (Some(label), Some(_)) => {
                        let mut r = Cand::new(c.id.clone(), CandidateKind::Room, label.clone())
                            .with_containers(members);
                        r.distance_m = c.distance_m;
                        r
                    }
                    _ => c,
                };
                menu.push(c, a);
            }
        }
        // go_to_and_open(object) / navigate(object): every container not yet visited.
        for &ci in g.area_of.keys() {
            if visited(belief, ci) {
                continue;
            }
            let o = &belief.objects[&ci];
            let Some(d) = path_from_robot(belief, oracle, &PathGoal::Object(ci))? else {
                continue;
            };
            let mut c = Cand::new(
                format!("object:{ci}"),
                CandidateKind::Container,
                &o.category,
            );
            if !self.flat {
                let label = match self.areas {
                    true => g.area_room_label(g.area_of[&ci]),
                    false => g.room_label(g.room_of.get(&ci).copied()),
                };
                c.room = label.map(str::to_string);
            }
            if self.areas {
                let area = &g.areas[g.area_of[&ci]];
                c = c.with_objects(
                    area.containers
                        .iter()
                        .flat_map(|k| g.carried.get(k).cloned().unwrap_or_default())
                        .filter_map(|m| belief.objects.get(&m).map(|o| o.category.clone())),
                );
            }
            c.distance_m = Some(d);
            menu.push(c, visit(o));
        }
        doors(belief, oracle, &mut menu)?;
        menu.choose(
            self.builder.reasoner().as_ref(),
            target_text(&belief.target),
        )
    }

    fn usage(&self) -> Usage {
        usage_of(self.calls, self.builder.reasoner().as_ref())
    }
}
