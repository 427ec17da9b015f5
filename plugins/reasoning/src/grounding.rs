//! Grounding open-vocabulary instructions (paper §IV-D: "I am thirsty, find me a drink"):
//! each observed category is put to the Reasoner's question (f) once, and the categories
//! it judges to satisfy the instruction become the target. Every planner searches with
//! the same grounding, so an instruction episode measures the search, not the matcher.

use std::collections::{BTreeMap, BTreeSet};
use std::sync::Arc;

use cmar_commonsense::{ObjectRef, Reasoner};
use cmar_msgs::ObservedObject;

use crate::f3dsg::is_structure;
use crate::target::normalize_category;

/// The judgements so far, keyed by normalised category.
pub struct Grounding {
    reasoner: Arc<dyn Reasoner>,
    judged: BTreeMap<String, bool>,
    satisfying: BTreeSet<String>,
}

impl Grounding {
    pub fn new(reasoner: Arc<dyn Reasoner>) -> Self {
        Self {
            reasoner,
            judged: BTreeMap::new(),
            satisfying: BTreeSet::new(),
        }
    }

    /// Forgets every judgement (a new task, possibly a new instruction).
    pub fn reset(&mut self) {
        self.judged.clear();
        self.satisfying.clear();
    }

    /// The normalised categories judged to satisfy the instruction.
    pub fn satisfying(&self) -> &BTreeSet<String> {
        &self.satisfying
    }

    /// Judges every category among `objects` not judged yet, in one question, and returns
    /// the ones newly found to satisfy. A failed question leaves them unjudged, so the
    /// next observation asks again.
    pub fn update<'o>(
        &mut self,
        instruction: &str,
        objects: impl IntoIterator<Item = &'o ObservedObject>,
    ) -> Result<Vec<String>, String> {
        let mut fresh: BTreeMap<String, String> = BTreeMap::new();
        for o in objects {
            let key = normalize_category(&o.category);
            // Doors and walls are never what a person asks for.
            if is_structure(&o.category) {
                continue;
            }
            if !key.is_empty() && !self.judged.contains_key(&key) {
                fresh.entry(key).or_insert_with(|| o.category.clone());
            }
        }
        if fresh.is_empty() {
            return Ok(Vec::new());
        }
        let refs: Vec<ObjectRef> = fresh
            .iter()
            .map(|(key, name)| ObjectRef {
                id: key.clone(),
                name: name.clone(),
            })
            .collect();
        let answers = self
            .reasoner
            .satisfies(instruction, &refs)
            .map_err(|e| format!("grounding `{instruction}`: {e}"))?;
        let mut new = Vec::new();
        for a in answers {
            if let Some(name) = fresh.get(&a.id) {
                if a.satisfies {
                    self.satisfying.insert(a.id.clone());
                    new.push(name.clone());
                }
                self.judged.insert(a.id, a.satisfies);
            }
        }
        Ok(new)
    }
}
