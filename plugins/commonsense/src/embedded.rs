//! The embedded backend (default, offline, deterministic): human placement knowledge
//! (Housekeep) where the table knows the names, MiniLM similarities where it does not, and
//! the functional-area prototypes. Question (c) is answered by ONE function,
//! [`EmbeddedReasoner::p_target`], for every kind of candidate, so planners that share this
//! backend differ only in the candidates they expose.

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex, OnceLock};

use cmar_node::params::CommonsenseParams;

use crate::areas::{self, PROTOTYPES};
use crate::embed::{cosine, Embeddings};
use crate::error::{CommonsenseError, Result};
use crate::needs;
use crate::normalize::{self, phrase, ReceptacleName};
use crate::placement::{PlacementTable, Profile};
use crate::prior::{self, PlaceKnowledge};
use crate::reasoner::Reasoner;
use crate::types::{
    Accounting, Answer, AreaFunction, AreaProposal, Candidate, Classified, ContainerInfo, Decision,
    ObjectRef, ObjectRole, Ranking, RoomLabel, Satisfaction, Source, Task,
};

pub struct EmbeddedReasoner {
    emb: Arc<Embeddings>,
    table: PlacementTable,
    cfg: CommonsenseParams,
    /// Whether the placement table is consulted (off: embeddings alone, for comparison).
    use_table: bool,
    table_objects: OnceLock<Vec<Arc<[f32]>>>,
    kinds: OnceLock<needs::Kinds>,
    profiles: Mutex<BTreeMap<String, Profile>>,
    accounting: Mutex<Accounting>,
}

fn cos01(c: f64) -> f64 {
    c.max(0.0)
}

impl EmbeddedReasoner {
    pub fn new(emb: Arc<Embeddings>, cfg: CommonsenseParams) -> Result<Self> {
        Ok(Self {
            emb,
            table: PlacementTable::knowledge(cfg.behavior_table)?,
            cfg,
            use_table: true,
            table_objects: OnceLock::new(),
            kinds: OnceLock::new(),
            profiles: Mutex::new(BTreeMap::new()),
            accounting: Mutex::new(Accounting::default()),
        })
    }

    /// Embeddings alone: the same scoring with the placement table switched off.
    pub fn embeddings_only(emb: Arc<Embeddings>, cfg: CommonsenseParams) -> Result<Self> {
        Ok(Self {
            use_table: false,
            ..Self::new(emb, cfg)?
        })
    }

    /// The kinds of things instructions ask for, built on first use.
    fn kinds(&self) -> Result<&needs::Kinds> {
        if let Some(k) = self.kinds.get() {
            return Ok(k);
        }
        let built = needs::Kinds::build(&self.emb)?;
        Ok(self.kinds.get_or_init(|| built))
    }

    pub fn embeddings(&self) -> &Arc<Embeddings> {
        &self.emb
    }

    pub fn table(&self) -> &PlacementTable {
        &self.table
    }

    fn cos(&self, a: &str, b: &str) -> Result<f64> {
        self.emb.cos(&phrase(a), &phrase(b))
    }

    /// P(correct place | object) per table slot: the object's row, or for an object the
    /// table lacks the softmax(cos / knn_temperature)-weighted mix of its `knn` nearest
    /// table objects by embedding.
    pub fn profile(&self, object: &str) -> Result<Option<Profile>> {
        if !self.use_table {
            return Ok(None);
        }
        let key = phrase(object);
        if let Some(p) = self.lock_profiles().get(&key) {
            return Ok(Some(p.clone()));
        }
        let profile = match normalize::object(object, |k| self.table.object_key(k)) {
            Some(k) => self
                .table
                .object_index(k)
                .map(|i| Profile(self.table.profile(i))),
            None => self.knn_profile(&key)?,
        };
        if let Some(p) = &profile {
            self.lock_profiles().insert(key, p.clone());
        }
        Ok(profile)
    }

    fn knn_profile(&self, key: &str) -> Result<Option<Profile>> {
        let names = self.table_object_embeddings()?;
        let v = self.emb.get(key)?;
        let mut near: Vec<(f64, usize)> = names
            .iter()
            .enumerate()
            .map(|(i, e)| (cosine(&v, e), i))
            .collect();
        // Highest cosine first; equal cosines keep table order (deterministic).
        near.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
        near.truncate(self.cfg.knn);
        let Some(top) = near.first().map(|n| n.0) else {
            return Ok(None);
        };
        let weights: Vec<f64> = near
            .iter()
            .map(|(c, _)| ((c - top) / self.cfg.knn_temperature).exp())
            .collect();
        let total: f64 = weights.iter().sum();
        let mut mix = vec![0.0; self.table.slots().len()];
        for ((_, i), w) in near.iter().zip(&weights) {
            for (m, p) in mix.iter_mut().zip(self.table.profile(*i)) {
                *m += w / total * p;
            }
        }
        Ok(Some(Profile(mix)))
    }

    fn table_object_embeddings(&self) -> Result<&Vec<Arc<[f32]>>> {
        if let Some(v) = self.table_objects.get() {
            return Ok(v);
        }
        let phrases: Vec<String> = self.table.objects().iter().map(|o| phrase(o)).collect();
        self.emb
            .prefetch(&phrases.iter().map(String::as_str).collect::<Vec<_>>())?;
        let v = phrases
            .iter()
            .map(|p| self.emb.get(p))
            .collect::<Result<Vec<_>>>()?;
        Ok(self.table_objects.get_or_init(|| v))
    }

    /// The table receptacles a scene name means: by spelling, or by the nearest table
    /// receptacle when its cosine reaches `receptacle_match_min`.
    fn receptacle_of(&self, name: &str) -> Result<Option<ReceptacleName>> {
        if let Some(r) = normalize::receptacle(name, self.table.receptacles()) {
            return Ok(Some(r));
        }
        let p = phrase(name);
        let mut best: Option<(f64, &'static str)> = None;
        for r in self.table.receptacles() {
            let c = self.emb.cos(&p, &phrase(r))?;
            if best.is_none_or(|(b, _)| c > b) {
                best = Some((c, *r));
            }
        }
        Ok(best
            .filter(|(c, _)| *c >= self.cfg.receptacle_match_min)
            .map(|(_, r)| ReceptacleName {
                room: None,
                receptacles: vec![r],
            }))
    }

    /// How likely `target` is on/in a container called `place` in `room`:
    /// table_weight · table + (1 − table_weight) · cos⁺ (the cosine alone when the table
    /// knows neither name).
    pub fn affinity(&self, target: &str, place: &str, room: Option<&str>) -> Result<f64> {
        let in_room = match room {
            Some(r) => format!("{} {}", phrase(r), phrase(place)),
            None => phrase(place),
        };
        let emb = cos01(self.emb.cos(&phrase(target), &in_room)?);
        let Some(profile) = self.profile(target)? else {
            return Ok(emb);
        };
        let Some(rn) = self.receptacle_of(place)? else {
            return Ok(emb);
        };
        let table_room = rn.room.or_else(|| room.and_then(normalize::room));
        let t = profile
            .place(&self.table, table_room, &rn.receptacles)
            // The table may not have this receptacle in this room: any room's.
            .or_else(|| profile.place(&self.table, None, &rn.receptacles));
        Ok(match t {
            Some(t) => self.cfg.table_weight * t + (1.0 - self.cfg.table_weight) * emb,
            None => emb,
        })
    }

    /// How well a room suits `target`: its best receptacle there, blended with the cosine.
    pub fn room_prior(&self, target: &str, room: &str) -> Result<f64> {
        let emb = cos01(self.cos(target, room)?);
        let t = match (self.profile(target)?, normalize::room(room)) {
            (Some(p), Some(r)) => p.room(&self.table, r),
            _ => None,
        };
        Ok(match t {
            Some(t) => self.cfg.table_weight * t + (1.0 - self.cfg.table_weight) * emb,
            None => emb,
        })
    }

    fn area_purpose(name: &str) -> String {
        match AreaFunction::from_label(name) {
            Some(f) => areas::purpose(f).to_string(),
            None => phrase(name),
        }
    }

    /// P(target | candidate), the one ranking function of question (c), over this
    /// backend's knowledge (see [`prior::p_target`]).
    pub fn p_target(&self, target: &str, c: &Candidate) -> Result<f64> {
        prior::p_target(self, &self.cfg, target, c)
    }

    fn rank(&self, target: &str, candidates: &[Candidate]) -> Result<Ranking> {
        prior::rank(self, &self.cfg, target, candidates)
    }

    fn relocate(
        &self,
        object: &str,
        original: Option<&str>,
        candidates: &[Candidate],
    ) -> Result<Ranking> {
        prior::relocate(self, &self.cfg, object, original, candidates)
    }

    /// The `[commonsense]` weights this backend ranks with.
    pub fn params(&self) -> &CommonsenseParams {
        &self.cfg
    }

    fn classify(&self, names: &[String]) -> Result<Vec<Classified>> {
        // Names the table knows, by name; the rest by their nearest vocabulary.
        let known = |name: &str| {
            if normalize::receptacle(name, self.table.receptacles()).is_some() {
                Some(ObjectRole::Container)
            } else if normalize::object(name, |k| self.table.object_key(k)).is_some() {
                Some(ObjectRole::Movable)
            } else {
                None
            }
        };
        let unknown: Vec<String> = names
            .iter()
            .filter(|n| known(n).is_none())
            .map(|n| phrase(n))
            .collect();
        let vocab_c: Vec<String> = self.table.receptacles().iter().map(|r| phrase(r)).collect();
        if !unknown.is_empty() {
            // One batched pass for every phrase the comparisons below need.
            let all: Vec<&str> = vocab_c.iter().chain(&unknown).map(String::as_str).collect();
            self.emb.prefetch(&all)?;
        }
        let mut out = Vec::with_capacity(names.len());
        for name in names {
            let role = match known(name) {
                Some(role) => role,
                None => {
                    // Furniture the table places things on, or the things.
                    let p = phrase(name);
                    let mut best_c = f64::MIN;
                    for v in &vocab_c {
                        best_c = best_c.max(self.emb.cos(&p, v)?);
                    }
                    let e = self.emb.get(&p)?;
                    let best_m = self
                        .table_object_embeddings()?
                        .iter()
                        .map(|o| cosine(&e, o))
                        .fold(f64::MIN, f64::max);
                    if best_c > best_m {
                        ObjectRole::Container
                    } else {
                        ObjectRole::Movable
                    }
                }
            };
            out.push(Classified {
                name: name.clone(),
                role,
            });
        }
        Ok(out)
    }

    /// Prototype score of a container: its name against the prototype's containers,
    /// plus `carried_weight` × its carried objects against the prototype's objects.
    fn function_of(&self, c: &ContainerInfo) -> Result<AreaFunction> {
        let name = phrase(&c.name);
        let mut best = (f64::MIN, AreaFunction::Other);
        for proto in PROTOTYPES {
            let mut s = f64::MIN;
            for ex in proto.containers {
                s = s.max(self.emb.cos(&name, ex)?);
            }
            if !c.carried.is_empty() {
                let mut sum = 0.0;
                for o in &c.carried {
                    let o = phrase(o);
                    let mut m = f64::MIN;
                    for ex in proto.objects {
                        m = m.max(self.emb.cos(&o, ex)?);
                    }
                    sum += m;
                }
                s += self.cfg.carried_weight * sum / c.carried.len() as f64;
            }
            if s > best.0 {
                best = (s, proto.function);
            }
        }
        Ok(best.1)
    }

    /// (b) Containers of one function that are linked by gaps below `area_link_m` form
    /// one area (single linkage), in the order of their first container.
    fn partition(&self, containers: &[ContainerInfo]) -> Result<Vec<AreaProposal>> {
        let functions = containers
            .iter()
            .map(|c| self.function_of(c))
            .collect::<Result<Vec<_>>>()?;
        let n = containers.len();
        let mut group: Vec<usize> = (0..n).collect();
        fn root(g: &mut [usize], mut i: usize) -> usize {
            while g[i] != i {
                g[i] = g[g[i]];
                i = g[i];
            }
            i
        }
        for i in 0..n {
            for j in (i + 1)..n {
                let (a, b) = (containers[i].position, containers[j].position);
                let d = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
                if functions[i] == functions[j] && d < self.cfg.area_link_m {
                    let (ri, rj) = (root(&mut group, i), root(&mut group, j));
                    group[ri.max(rj)] = ri.min(rj);
                }
            }
        }
        let mut areas: Vec<(usize, Vec<usize>)> = Vec::new();
        for i in 0..n {
            let r = root(&mut group, i);
            match areas.iter_mut().find(|(root, _)| *root == r) {
                Some((_, members)) => members.push(i),
                None => areas.push((r, vec![i])),
            }
        }
        Ok(areas
            .into_iter()
            .map(|(r, members)| {
                let f = functions[r];
                let names: Vec<String> = members
                    .iter()
                    .map(|&i| phrase(&containers[i].name))
                    .collect();
                let carried: Vec<String> = members
                    .iter()
                    .flat_map(|&i| containers[i].carried.iter().map(|o| phrase(o)))
                    .collect();
                let mut reason = format!(
                    "{} {} close together and typically used for {}",
                    names.join(", "),
                    if names.len() == 1 { "is" } else { "are" },
                    areas::purpose(f)
                );
                if !carried.is_empty() {
                    reason.push_str(&format!(" (holding {})", carried.join(", ")));
                }
                AreaProposal {
                    function: f,
                    reason,
                    containers: members.iter().map(|&i| containers[i].id.clone()).collect(),
                }
            })
            .collect())
    }

    /// (e) Mean suitability of the room for its objects: containers by whether the table
    /// has them in that room, movables by their room prior; softmax confidence.
    fn label_room(&self, objects: &[String], labels: &[String]) -> Result<RoomLabel> {
        if labels.is_empty() {
            return Err(CommonsenseError::InvalidTask(
                "label_room: no labels".into(),
            ));
        }
        let mut scores = Vec::with_capacity(labels.len());
        for label in labels {
            let table_room = normalize::room(label);
            let mut sum = 0.0;
            for o in objects {
                let emb = cos01(self.cos(o, label)?);
                let t = match (
                    normalize::receptacle(o, self.table.receptacles()),
                    table_room,
                ) {
                    (Some(rn), Some(r)) if self.use_table => Some(
                        if self
                            .table
                            .slots()
                            .iter()
                            .any(|s| s.room == r && rn.receptacles.contains(&s.receptacle))
                        {
                            1.0
                        } else {
                            0.0
                        },
                    ),
                    (None, Some(r)) => self.profile(o)?.and_then(|p| p.room(&self.table, r)),
                    _ => None,
                };
                sum += match t {
                    Some(t) => self.cfg.table_weight * t + (1.0 - self.cfg.table_weight) * emb,
                    None => emb,
                };
            }
            scores.push(sum / objects.len().max(1) as f64);
        }
        let top = scores.iter().copied().fold(f64::MIN, f64::max);
        let w: Vec<f64> = scores
            .iter()
            .map(|s| ((s - top) / self.cfg.room_temperature).exp())
            .collect();
        let total: f64 = w.iter().sum();
        // First label wins ties.
        let best = scores.iter().position(|s| *s == top).unwrap_or_default();
        Ok(RoomLabel {
            label: labels[best].clone(),
            p: w[best] / total,
        })
    }

    fn satisfies(&self, instruction: &str, objects: &[ObjectRef]) -> Result<Vec<Satisfaction>> {
        // "Find me a drink" asks for something to bring: furniture and containers (the
        // fridge that holds the drinks) are never the answer, however close their names.
        let names: Vec<String> = objects.iter().map(|o| o.name.clone()).collect();
        let roles = self.classify(&names)?;
        let need = needs::requested(instruction);
        let kinds = self.kinds()?;
        // A request for a kind ("food") is met by objects of that kind; a request for a
        // named thing ("the remote control") by objects close to that name.
        let (need_kind, need_fit) = kinds.nearest(&self.emb, &need)?;
        let by_kind = need_fit >= self.cfg.satisfy_threshold;
        objects
            .iter()
            .zip(roles)
            .map(|(o, c)| {
                let p = needs::spelled_out(&phrase(&o.name));
                let score = self.emb.cos(&need, &p)?;
                let fits = if by_kind {
                    kinds.nearest(&self.emb, &p)?.0 == need_kind
                } else {
                    score >= self.cfg.satisfy_threshold
                };
                Ok(Satisfaction {
                    id: o.id.clone(),
                    satisfies: c.role == ObjectRole::Movable && fits,
                    score,
                })
            })
            .collect()
    }

    /// Answers without touching the accounting (the LLM backends' fallback path).
    pub fn answer(&self, task: &Task) -> Result<Answer> {
        Ok(match task {
            Task::Classify { names } => Answer::Classes(self.classify(names)?),
            Task::PartitionAreas { containers, .. } => Answer::Areas(self.partition(containers)?),
            Task::Rank { target, candidates } => Answer::Ranking(self.rank(target, candidates)?),
            Task::Relocate {
                object,
                original,
                candidates,
            } => Answer::Ranking(self.relocate(object, original.as_deref(), candidates)?),
            Task::LabelRoom { objects, labels } => {
                Answer::RoomLabel(self.label_room(objects, labels)?)
            }
            Task::Satisfies {
                instruction,
                objects,
            } => Answer::Matches(self.satisfies(instruction, objects)?),
        })
    }

    fn lock_profiles(&self) -> std::sync::MutexGuard<'_, BTreeMap<String, Profile>> {
        self.profiles.lock().unwrap_or_else(|p| p.into_inner())
    }
}

impl Reasoner for EmbeddedReasoner {
    fn name(&self) -> String {
        if self.use_table {
            "embedded".into()
        } else {
            "embeddings-only".into()
        }
    }

    fn decide(&self, task: &Task) -> Result<Decision> {
        let answer = self.answer(task)?;
        lock(&self.accounting).decisions += 1;
        Ok(Decision {
            answer,
            source: Source::Embedded,
        })
    }

    fn accounting(&self) -> Accounting {
        lock(&self.accounting).clone()
    }

    fn reset_accounting(&self) {
        *lock(&self.accounting) = Accounting::default();
    }
}

/// Housekeep's placements and MiniLM's similarities, as the ranking rule reads them.
impl PlaceKnowledge for EmbeddedReasoner {
    fn affinity(&self, target: &str, place: &str, room: Option<&str>) -> Result<f64> {
        EmbeddedReasoner::affinity(self, target, place, room)
    }

    fn room_prior(&self, target: &str, room: &str) -> Result<f64> {
        EmbeddedReasoner::room_prior(self, target, room)
    }

    fn area_term(&self, target: &str, label: &str) -> Result<f64> {
        Ok(cos01(self.cos(target, &Self::area_purpose(label))?))
    }

    fn similarity(&self, a: &str, b: &str) -> Result<f64> {
        Ok(cos01(self.cos(a, b)?))
    }
}

pub(crate) fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}
