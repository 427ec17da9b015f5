//! The oracle placement prior: the world generator's own distribution, as placement
//! knowledge the reasoner's one ranking rule reads (`cmar_commonsense::prior`). The
//! generator fills every receptacle slot with draws of object types, each type drawn with
//! weight p_r(o) · w_R(o) (ProcTHOR's receptacle frequencies and room annotations,
//! `cmar_sim::placement`); so the chance that one draw at a receptacle of type r in a room
//! of type R is the target is that weight over the sum of every type's there. The oracle
//! answers with that chance, scaled so that the target's best place scores 1. It is built
//! from the tables alone and never sees a scene, so it cannot know where an episode put
//! the target: it knows what the world's placements are like, as a perfect reasoner would.
//! What the question does not carry it does not use (a receptacle's size, which sets how
//! many draws it gets), and it knows nothing of area labels or of which names are alike.

use std::collections::BTreeMap;
use std::sync::Mutex;

use cmar_commonsense::{PlaceKnowledge, Result};
use cmar_sim::placement::{receptacle_categories, receptacle_type, PlacementModel};

/// The room types the generator builds, for a question whose room is unknown.
const ROOM_TYPES: &[&str] = &[
    "kitchen",
    "living_room",
    "bedroom",
    "bathroom",
    "dining_room",
    "office",
    "hallway",
];

pub struct WorldPrior {
    model: PlacementModel,
    /// Σ over types of the weight at (receptacle type, room type): the draw's normaliser.
    totals: Mutex<BTreeMap<(String, String), f64>>,
}

/// A name as the tables spell it: lower case, words joined by `_`.
fn key(name: &str) -> String {
    name.trim().to_lowercase().replace([' ', '-'], "_")
}

impl WorldPrior {
    pub fn procthor() -> anyhow::Result<Self> {
        Ok(Self {
            model: PlacementModel::procthor()?,
            totals: Mutex::new(BTreeMap::new()),
        })
    }

    fn total(&self, receptacle: &str, room: &str) -> f64 {
        let mut totals = self.totals.lock().unwrap_or_else(|p| p.into_inner());
        *totals
            .entry((receptacle.to_string(), room.to_string()))
            .or_insert_with(|| {
                self.model
                    .movable_types()
                    .iter()
                    .map(|t| self.model.weight(t, receptacle, room))
                    .sum()
            })
    }

    /// The chance that one draw at a receptacle type in a room type is `object_type`.
    fn share(&self, object_type: &str, receptacle: &str, room: &str) -> f64 {
        let w = self.model.weight(object_type, receptacle, room);
        if w <= 0.0 {
            return 0.0;
        }
        w / self.total(receptacle, room)
    }

    /// The best share of `object_type` anywhere, over receptacle types and `rooms`.
    fn best_share(&self, object_type: &str, rooms: &[&str]) -> f64 {
        let mut best = 0.0f64;
        for (_, r) in receptacle_categories() {
            for room in rooms {
                best = best.max(self.share(object_type, r, room));
            }
        }
        best
    }

    /// The share of the target at `place` in `room` (any room type when unknown), scaled
    /// by the target's best share anywhere.
    fn scaled(&self, target: &str, place: Option<&str>, room: Option<&str>) -> f64 {
        let Some(object_type) = self.model.object_type(&key(target)) else {
            return 0.0;
        };
        let norm = self.best_share(object_type, ROOM_TYPES);
        if norm <= 0.0 {
            return 0.0;
        }
        let room = room.map(key);
        let rooms: Vec<&str> = match &room {
            Some(r) => vec![r.as_str()],
            None => ROOM_TYPES.to_vec(),
        };
        let share = match place {
            Some(p) => match receptacle_type(&key(p)) {
                Some(r) => rooms
                    .iter()
                    .map(|room| self.share(object_type, r, room))
                    .fold(0.0, f64::max),
                None => 0.0,
            },
            None => self.best_share(object_type, &rooms),
        };
        share / norm
    }
}

impl PlaceKnowledge for WorldPrior {
    fn affinity(&self, target: &str, place: &str, room: Option<&str>) -> Result<f64> {
        Ok(self.scaled(target, Some(place), room))
    }

    /// A room by its best receptacle for the target.
    fn room_prior(&self, target: &str, room: &str) -> Result<f64> {
        Ok(self.scaled(target, None, Some(room)))
    }

    fn area_term(&self, _target: &str, _label: &str) -> Result<f64> {
        Ok(0.0)
    }

    fn similarity(&self, _a: &str, _b: &str) -> Result<f64> {
        Ok(0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cmar_commonsense::{
        load_embedded, prior, Answer, Candidate, CandidateKind, Prior, PriorReasoner, Reasoner,
        Task,
    };
    use cmar_sim::scene::ObjectKind;
    use rand::SeedableRng;
    use std::sync::Arc;

    fn params() -> cmar_node::Params {
        let repo = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let mut p = crate::net::load_params(&repo.join("config/cmar.toml")).unwrap();
        if p.commonsense.model_dir.is_empty() {
            p.commonsense.model_dir = repo.join(".cache/minilm").display().to_string();
        }
        p
    }

    /// Questions like the planners ask: containers, an area, rooms and frontiers.
    fn questions() -> Vec<Task> {
        let container = |id: &str, name: &str, room: &str| {
            Candidate::new(id, CandidateKind::Container, name).in_room(room)
        };
        let mut area =
            Candidate::new("area:0", CandidateKind::Area, "food storage").in_room("kitchen");
        area.containers = vec!["fridge".into(), "kitchen_cabinet".into()];
        let mut room = Candidate::new("room:1", CandidateKind::Room, "bedroom");
        room.containers = vec!["dresser".into(), "nightstand".into()];
        let candidates = vec![
            container("1", "fridge", "kitchen"),
            container("2", "sofa", "living_room"),
            container("3", "desk", "bedroom"),
            container("4", "toilet", "bathroom"),
            area,
            room,
            Candidate::new("frontier:0", CandidateKind::Frontier, "").in_room("bathroom"),
            Candidate::new("frontier:1", CandidateKind::Frontier, ""),
        ];
        ["egg", "cell_phone", "soap_bottle", "book"]
            .into_iter()
            .flat_map(|t| {
                [
                    Task::Rank {
                        target: t.into(),
                        candidates: candidates.clone(),
                    },
                    Task::Relocate {
                        object: t.into(),
                        original: Some("2".into()),
                        candidates: candidates.clone(),
                    },
                ]
            })
            .collect()
    }

    /// `mix:0` answers as the embedded backend does and `mix:1` as the oracle alone,
    /// answer for answer; in between each estimate is the blend.
    #[test]
    fn mix_0_is_embedded_and_mix_1_is_the_oracle() {
        let p = params();
        let embedded = load_embedded(&p.commonsense).unwrap();
        let world = Arc::new(WorldPrior::procthor().unwrap());
        let with = |prior| PriorReasoner::new(embedded.clone(), world.clone(), prior);
        let ranking = |d: cmar_commonsense::Decision| match d.answer {
            Answer::Ranking(r) => r,
            other => panic!("not a ranking: {other:?}"),
        };
        let cfg = &p.commonsense;
        for task in questions() {
            let own = embedded.decide(&task).unwrap();
            assert_eq!(
                with(Prior::Mix(0.0)).decide(&task).unwrap(),
                own,
                "{task:?}"
            );
            let oracle = match &task {
                Task::Rank { target, candidates } => {
                    prior::rank(&*world, cfg, target, candidates).unwrap()
                }
                Task::Relocate {
                    object,
                    original,
                    candidates,
                } => {
                    prior::relocate(&*world, cfg, object, original.as_deref(), candidates).unwrap()
                }
                _ => unreachable!(),
            };
            assert_eq!(
                ranking(with(Prior::Mix(1.0)).decide(&task).unwrap()),
                oracle
            );
            assert_eq!(ranking(with(Prior::Oracle).decide(&task).unwrap()), oracle);
            let half = ranking(with(Prior::Mix(0.5)).decide(&task).unwrap());
            let own = ranking(own);
            for s in &half.ranked {
                let want = 0.5 * oracle.p_of(&s.id).unwrap() + 0.5 * own.p_of(&s.id).unwrap();
                assert!((s.p - want).abs() < 1e-12, "{}: {} vs {want}", s.id, s.p);
            }
        }
        // Non-placement questions stay the embedded backend's.
        let classify = Task::Classify {
            names: vec!["fridge".into(), "mug".into()],
        };
        assert_eq!(
            with(Prior::Oracle).decide(&classify).unwrap(),
            embedded.decide(&classify).unwrap()
        );
    }

    /// The oracle's answers do not move when the target does: it is built from the
    /// generator's tables and never sees the episode's scene.
    #[test]
    fn the_oracle_never_reads_where_the_target_is() {
        let p = params();
        let model = PlacementModel::procthor().unwrap();
        let house = crate::houses::resolve(&["test".into()], &p)
            .unwrap()
            .remove(0);
        let ep = cmar_sim::suites::episode(&house, cmar_sim::episode::Task::Ios, 1, 3, &model, &p)
            .unwrap();
        let mut scene = ep.scene.clone();
        let target = scene
            .objects
            .iter()
            .position(|o| o.category == ep.target)
            .unwrap();
        // The questions a planner would ask in this house: each receptacle, by its room.
        let candidates: Vec<Candidate> = scene
            .objects
            .iter()
            .enumerate()
            .filter(|(_, o)| o.kind != ObjectKind::Movable)
            .map(|(i, o)| {
                let room = scene
                    .room_at([o.position[0], o.position[1]])
                    .map(|r| scene.rooms[r].room_type.clone())
                    .unwrap_or_default();
                Candidate::new(i.to_string(), CandidateKind::Container, &o.category).in_room(room)
            })
            .collect();
        let world = WorldPrior::procthor().unwrap();
        let ask = || prior::rank(&world, &p.commonsense, &ep.target, &candidates).unwrap();
        let before = ask();
        let was = scene.parent_of(target);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        model
            .relocate(&mut scene, target, &mut rng)
            .expect("a new place");
        assert_ne!(scene.parent_of(target), was, "the target moved");
        assert_eq!(ask(), before);
    }

    #[test]
    fn the_oracle_knows_where_the_world_puts_things() {
        let w = WorldPrior::procthor().unwrap();
        let fridge = w.affinity("egg", "fridge", Some("kitchen")).unwrap();
        let sofa = w.affinity("egg", "sofa", Some("living_room")).unwrap();
        assert!(fridge > sofa, "egg: fridge {fridge} vs sofa {sofa}");
        assert!((0.0..=1.0).contains(&fridge));
        let best = ROOM_TYPES
            .iter()
            .map(|r| w.room_prior("egg", r).unwrap())
            .fold(0.0, f64::max);
        assert!(
            (best - 1.0).abs() < 1e-12,
            "the best place scores 1, got {best}"
        );
        assert_eq!(w.affinity("unicorn", "fridge", None).unwrap(), 0.0);
        assert_eq!(w.affinity("egg", "spaceship", None).unwrap(), 0.0);
    }
}
