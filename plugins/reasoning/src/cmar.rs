//! The CMAR planner (paper §III-B, §III-C) and its ablations. Each step it rebuilds the
//! F3DSG from what the robot has observed and picks a macro action — `explore(room)`
//! (a frontier), `open(room, door)`, `inspect(room, area)` or `done()` — by the shared
//! ranking rule ([`crate::choice`]). An `inspect` is decomposed into container visits
//! ordered by Eq. 3 (every container of the area, opened if closed); the visits of one
//! inspect count as one high-level step. For TR the memory of where the target was seen
//! comes first: its original area(s) by A* distance, original containers first inside
//! them, then the areas the Reasoner infers it was moved to.

use std::collections::{BTreeMap, BTreeSet};
use std::sync::Arc;

use cmar_commonsense::{Candidate as Cand, CandidateKind, Reasoner};
use cmar_msgs::{PathGoal, TaskKind};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::baselines::{doors, Menu};
use crate::choice;
use crate::container_order::{self, Remaining, Weights};
use crate::f3dsg::{centre_xy, GraphBuilder, SceneGraph};
use crate::oracle::PathOracle;
use crate::planner::{
    path_from_robot, target_text, usage_of, visit, visited, Action, Belief, Decision, PlanError,
    Planner, Usage, NOTHING_LEFT,
};

/// How the containers of an inspected area are ordered.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ContainerOrder {
    /// Eq. 3: distance, similarity, risk.
    Eq3,
    /// Seeded random order (ablation).
    Random,
    /// Nearest first by A* (ablation).
    Greedy,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CmarOptions {
    /// Eq. 2 area optimisation (off: "w/o area optimisation").
    pub optimise_areas: bool,
    pub order: ContainerOrder,
    pub weights: Weights,
    pub sigma: f64,
    pub seed: u64,
    /// Door-rooms with more containers are subdivided (0: never).
    pub open_layout_containers: usize,
}

impl CmarOptions {
    pub fn from_params(params: &cmar_node::Params) -> Self {
        let c = &params.cmar;
        Self {
            optimise_areas: true,
            order: ContainerOrder::Eq3,
            weights: Weights {
                alpha: c.alpha,
                beta: c.beta,
                gamma: c.gamma,
            },
            sigma: c.sigma,
            seed: params.planner.seed,
            open_layout_containers: c.open_layout_containers,
        }
    }
}

/// The area being inspected: its containers, and the ones to visit before the others
/// (the target's original containers, TR).
#[derive(Debug, Clone)]
struct Inspection {
    area: usize,
    containers: Vec<u32>,
    first: Vec<u32>,
}

pub struct CmarPlanner {
    name: String,
    opts: CmarOptions,
    builder: GraphBuilder,
    reasoner: Arc<dyn Reasoner>,
    rng: ChaCha8Rng,
    inspection: Option<Inspection>,
    /// Memory (§III-C): where each object was last known to be, container by container,
    /// from the first decision on (for NTS / TR that is the prior).
    remembered: Option<BTreeMap<u32, u32>>,
    /// TR: the target's original containers.
    originals: Vec<u32>,
    /// Changes seen against memory so far: (moved, missing, new).
    pub changes: (u32, u32, u32),
    calls: u32,
    last_graph: Option<SceneGraph>,
    /// A graph rebuilt since the node last took it.
    fresh_graph: bool,
}

impl CmarPlanner {
    pub fn new(name: &str, reasoner: Arc<dyn Reasoner>, opts: CmarOptions) -> Self {
        Self {
            name: name.to_string(),
            builder: GraphBuilder::new(reasoner.clone(), opts.optimise_areas, opts.sigma)
                .open_layouts(opts.open_layout_containers),
            reasoner,
            rng: ChaCha8Rng::seed_from_u64(opts.seed),
            opts,
            inspection: None,
            remembered: None,
            originals: Vec::new(),
            changes: (0, 0, 0),
            calls: 0,
            last_graph: None,
            fresh_graph: false,
        }
    }

    /// The latest scene graph, for reports.
    pub fn scene_graph(&self) -> Option<&SceneGraph> {
        self.last_graph.as_ref()
    }

    /// Memory and change events: on the first call the belief is memory; later, a
    /// remembered object carried by another container has moved, one whose container was
    /// visited without seeing it is missing, and a live object memory lacks is new.
    fn update_memory(&mut self, belief: &Belief, g: &SceneGraph) {
        match &self.remembered {
            None => {
                self.remembered = Some(g.support.clone());
                if belief.task == TaskKind::Tr {
                    let mut originals: Vec<u32> = g
                        .support
                        .iter()
                        .filter(|(m, _)| {
                            belief
                                .objects
                                .get(m)
                                .is_some_and(|o| belief.is_target(&o.category))
                        })
                        .map(|(_, c)| *c)
                        .collect();
                    originals.sort_unstable();
                    originals.dedup();
                    self.originals = originals;
                }
            }
            Some(memory) => {
                let mut moved = 0;
                let mut missing = 0;
                for (m, c) in memory {
                    match g.support.get(m) {
                        Some(now) if now != c && belief.objects.get(m).is_some_and(|o| o.seen) => {
                            moved += 1
                        }
                        _ if visited(belief, *c)
                            && belief.objects.get(m).is_some_and(|o| !o.seen) =>
                        {
                            missing += 1
                        }
                        _ => {}
                    }
                }
                let new = g.support.keys().filter(|m| !memory.contains_key(m)).count() as u32;
                self.changes = (moved, missing, new);
            }
        }
    }

    /// The next container of the running inspection, by the configured order.
    fn next_container(
        &mut self,
        belief: &Belief,
        oracle: &mut dyn PathOracle,
    ) -> Result<Option<Decision>, PlanError> {
        let Some(insp) = self.inspection.clone() else {
            return Ok(None);
        };
        let left = |list: &[u32]| -> Vec<u32> {
            list.iter()
                .copied()
                .filter(|&c| !visited(belief, c) && belief.objects.contains_key(&c))
                .collect()
        };
        let first = left(&insp.first);
        let pool = if first.is_empty() {
            left(&insp.containers)
        } else {
            first
        };
        let mut reachable = Vec::new();
        for c in pool {
            if let Some(d) = path_from_robot(belief, oracle, &PathGoal::Object(c))? {
                reachable.push((c, d));
            }
        }
        if reachable.is_empty() {
            self.inspection = None;
            return Ok(None);
        }
        let target = target_text(&belief.target);
        let chosen = match self.opts.order {
            ContainerOrder::Greedy => reachable
                .iter()
                .min_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)))
                .map(|x| x.0),
            ContainerOrder::Random => reachable.choose(&mut self.rng).map(|x| x.0),
            ContainerOrder::Eq3 => {
                // P_i: the Reasoner's P(target | container) (for the embedded backend the
                // placement table blended with the MiniLM cosine of name and target).
                let cands: Vec<Cand> = reachable
                    .iter()
                    .map(|(c, _)| {
                        Cand::new(
                            c.to_string(),
                            CandidateKind::Container,
                            &belief.objects[c].category,
                        )
                    })
                    .collect();
                self.calls += 1;
                let ranking = self
                    .reasoner
                    .rank(target, &cands)
                    .map_err(|e| PlanError::Failed(format!("reasoner: {e}")))?;
                let remaining: Vec<Remaining> = reachable
                    .iter()
                    .map(|&(c, d)| Remaining {
                        instance: c,
                        distance: d,
                        similarity: ranking.p_of(&c.to_string()).unwrap_or(0.0),
                    })
                    .collect();
                container_order::select(&remaining, self.opts.weights)
                    .map(|i| remaining[i].instance)
            }
        };
        let Some(c) = chosen else {
            return Ok(None);
        };
        let o = &belief.objects[&c];
        Ok(Some(
            Decision::new(
                visit(o),
                format!(
                    "inspect area {}: {} {c} next ({} left, {:?} order)",
                    insp.area,
                    o.category,
                    reachable.len(),
                    self.opts.order
                ),
            )
            .within_macro(),
        ))
    }

    /// Starts inspecting `area` and returns its first container visit.
    fn start_inspection(
        &mut self,
        g: &SceneGraph,
        area: usize,
        first: Vec<u32>,
        why: String,
        belief: &Belief,
        oracle: &mut dyn PathOracle,
    ) -> Result<Option<Decision>, PlanError> {
        self.inspection = Some(Inspection {
            area,
            containers: g.areas[area].containers.clone(),
            first,
        });
        Ok(self.next_container(belief, oracle)?.map(|d| {
            let reason = format!("{why}; {}", d.reason);
            Decision { reason, ..d }.counting()
        }))
    }

    fn area_candidate(g: &SceneGraph, belief: &Belief, a: usize) -> Cand {
        let area = &g.areas[a];
        let name = area.function.clone().unwrap_or_else(|| "area".into());
        let mut c = Cand::new(format!("area:{a}"), CandidateKind::Area, name)
            .with_containers(
                area.containers
                    .iter()
                    .map(|c| belief.objects[c].category.clone()),
            )
            .with_objects(
                area.containers
                    .iter()
                    .flat_map(|c| g.carried.get(c).cloned().unwrap_or_default())
                    .chain(area.others.iter().copied())
                    .filter_map(|m| belief.objects.get(&m).map(|o| o.category.clone())),
            );
        c.room = g.area_room_label(area.id).map(str::to_string);
        c
    }

    /// Areas with containers still to visit, with the A* distance to their nearest one.
    fn open_areas(
        g: &SceneGraph,
        belief: &Belief,
        oracle: &mut dyn PathOracle,
    ) -> Result<Vec<(usize, f64)>, PlanError> {
        let mut out = Vec::new();
        for area in &g.areas {
            let mut nearest: Option<f64> = None;
            for &c in &area.containers {
                if visited(belief, c) {
                    continue;
                }
                if let Some(d) = path_from_robot(belief, oracle, &PathGoal::Object(c))? {
                    nearest = Some(nearest.map_or(d, |n: f64| n.min(d)));
                }
            }
            if let Some(d) = nearest {
                out.push((area.id, d));
            }
        }
        Ok(out)
    }
}

/// The door an `open(door)` action acts on.
fn door_of(action: &Action) -> Option<u32> {
    match action {
        Action::Open { instance } | Action::Inspect { instance } => Some(*instance),
        _ => None,
    }
}

/// What each closed door leads to: every area with containers left to visit, none of
/// them reachable, goes to the door nearest to one of them. Why: a door scored as a
/// bare "door" (P ≈ 0.1) loses to every reachable area, so with memory of a kitchen
/// behind it CMAR first inspects everything else; scored by what lies behind it, it is
/// opened when that is the best bet.
fn behind_doors(
    g: &SceneGraph,
    belief: &Belief,
    reachable: &[(usize, f64)],
    door_actions: &[Action],
) -> BTreeMap<u32, Vec<usize>> {
    let doors: Vec<(u32, [f64; 2])> = door_actions
        .iter()
        .filter_map(door_of)
        .filter_map(|d| Some((d, centre_xy(&belief.objects.get(&d)?.bbox))))
        .collect();
    let mut behind: BTreeMap<u32, Vec<usize>> = BTreeMap::new();
    for area in &g.areas {
        if reachable.iter().any(|&(a, _)| a == area.id) {
            continue;
        }
        let left: Vec<[f64; 2]> = area
            .containers
            .iter()
            .filter(|&&c| !visited(belief, c))
            .filter_map(|c| Some(centre_xy(&belief.objects.get(c)?.bbox)))
            .collect();
        let nearest = doors
            .iter()
            .filter_map(|&(d, at)| {
                let gap = left
                    .iter()
                    .map(|p| (p[0] - at[0]).hypot(p[1] - at[1]))
                    .min_by(f64::total_cmp)?;
                Some((d, gap))
            })
            .min_by(|x, y| x.1.total_cmp(&y.1).then(x.0.cmp(&y.0)));
        if let Some((d, _)) = nearest {
            behind.entry(d).or_default().push(area.id);
        }
    }
    behind
}

/// A door candidate takes the room and containers of the areas behind it.
fn lead_to(c: &mut Cand, g: &SceneGraph, belief: &Belief, areas: &[usize]) {
    let containers = areas
        .iter()
        .filter_map(|&a| g.areas.get(a))
        .flat_map(|a| a.containers.iter())
        .filter(|&&k| !visited(belief, k))
        .filter_map(|k| belief.objects.get(k).map(|o| o.category.clone()));
    c.containers.extend(containers);
    c.room = areas
        .iter()
        .find_map(|&a| g.area_room_label(a))
        .map(str::to_string);
}

impl Planner for CmarPlanner {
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
        // A running inspect goes on with its next container.
        if self.inspection.is_some() {
            if let Some(d) = self.next_container(belief, oracle)? {
                return Ok(d);
            }
            self.inspection = None;
        }
        let calls_before = self.builder.calls;
        let g = self.builder.build(&belief.objects, &belief.topology)?;
        self.calls += self.builder.calls - calls_before;
        self.update_memory(belief, &g);
        self.fresh_graph = true;
        let areas = Self::open_areas(&g, belief, oracle)?;

        // TR: the original area(s) first, nearest first, original containers first.
        let originals: Vec<u32> = self
            .originals
            .iter()
            .copied()
            .filter(|&c| !visited(belief, c))
            .collect();
        if !originals.is_empty() {
            let original_areas: BTreeSet<usize> = originals
                .iter()
                .filter_map(|c| g.area_of.get(c).copied())
                .collect();
            if let Some(&(a, d)) = areas
                .iter()
                .filter(|(a, _)| original_areas.contains(a))
                .min_by(|x, y| x.1.total_cmp(&y.1).then(x.0.cmp(&y.0)))
            {
                let why = format!("the target was last seen in area {a} ({d:.1} m away)");
                let first: Vec<u32> = originals
                    .iter()
                    .copied()
                    .filter(|c| g.area_of.get(c) == Some(&a))
                    .collect();
                if let Some(dec) = self.start_inspection(&g, a, first, why, belief, oracle)? {
                    self.last_graph = Some(g);
                    return Ok(dec);
                }
            }
        }

        // Candidates of the macro action: areas to inspect, frontiers to explore, closed
        // doors to open.
        let mut cands: Vec<Cand> = Vec::new();
        let mut actions: Vec<(Option<usize>, Action)> = Vec::new();
        for &(a, d) in &areas {
            let mut c = Self::area_candidate(&g, belief, a);
            c.distance_m = Some(d);
            cands.push(c);
            actions.push((Some(a), Action::Inspect { instance: 0 }));
        }
        let room_label = |r: Option<u32>| g.room_label(r).map(str::to_string);
        for f in belief.frontiers() {
            if belief.blacklist.contains_point(f.centre) {
                continue;
            }
            let Some(d) = path_from_robot(belief, oracle, &PathGoal::Point(f.centre))? else {
                continue;
            };
            let mut c = Cand::new(format!("frontier:{}", f.id), CandidateKind::Frontier, "");
            c.room = f.room.and_then(|r| room_label(Some(r)));
            c.distance_m = Some(d);
            cands.push(c);
            actions.push((None, Action::Explore { centre: f.centre }));
        }
        let mut closed = Menu::default();
        doors(belief, oracle, &mut closed)?;
        let behind = behind_doors(&g, belief, &areas, &closed.actions);
        for (mut c, a) in closed.cands.into_iter().zip(closed.actions) {
            if let Some(hidden) = door_of(&a).and_then(|d| behind.get(&d)) {
                lead_to(&mut c, &g, belief, hidden);
            }
            cands.push(c);
            actions.push((None, a));
        }
        let target = target_text(&belief.target).to_string();
        // TR after the original areas: the Reasoner's relocation estimate for areas.
        let relocation = belief.task == TaskKind::Tr && !self.originals.is_empty();
        self.calls += 1;
        let best = if relocation {
            let original = self
                .originals
                .first()
                .and_then(|c| g.area_of.get(c))
                .map(|a| format!("area:{a}"));
            let ranking = self
                .reasoner
                .relocate(&target, original.as_deref(), &cands)
                .map_err(|e| PlanError::Failed(format!("reasoner: {e}")))?;
            choice::pick(&cands, |c| ranking.p_of(&c.id).unwrap_or(0.0))
        } else {
            choice::best(self.reasoner.as_ref(), &target, &cands)?
        };
        let Some((i, p)) = best else {
            self.last_graph = Some(g);
            return Ok(Decision::new(
                Action::GiveUp(NOTHING_LEFT.into()),
                "no area, frontier or door left",
            ));
        };
        let why = format!(
            "{} (P {:.2}, {:.1} m) of {} candidates",
            cands[i].id,
            p,
            cands[i].distance_m.unwrap_or(f64::NAN),
            cands.len()
        );
        let decision = match &actions[i] {
            (Some(a), _) => {
                self.start_inspection(&g, *a, Vec::new(), format!("inspect {why}"), belief, oracle)?
            }
            (None, action) => Some(Decision::new(action.clone(), why)),
        };
        self.last_graph = Some(g);
        Ok(decision.unwrap_or_else(|| {
            Decision::new(
                Action::GiveUp(NOTHING_LEFT.into()),
                "the chosen area has no reachable container",
            )
        }))
    }

    fn take_scene_graph(&mut self) -> Option<cmar_msgs::SceneGraphMsg> {
        if !std::mem::take(&mut self.fresh_graph) {
            return None;
        }
        let g = self.last_graph.as_ref()?;
        let (moved, missing, new) = self.changes;
        Some(cmar_msgs::SceneGraphMsg {
            step: 0,
            rooms: g
                .rooms
                .iter()
                .map(|r| cmar_msgs::SceneGraphRoom {
                    id: r.id,
                    label: r.label.clone(),
                    areas: r.areas.iter().map(|&a| a as u32).collect(),
                })
                .collect(),
            areas: g
                .areas
                .iter()
                .map(|a| cmar_msgs::SceneGraphArea {
                    id: a.id as u32,
                    room: a.room,
                    function: a.function.clone(),
                    reason: a.reason.clone(),
                    containers: a.containers.clone(),
                    others: a.others.clone(),
                })
                .collect(),
            support: g.support.iter().map(|(m, c)| (*m, *c)).collect(),
            moved,
            missing,
            new,
        })
    }

    fn usage(&self) -> Usage {
        usage_of(self.calls, self.reasoner.as_ref())
    }
}

#[cfg(test)]
pub(crate) mod tests;
