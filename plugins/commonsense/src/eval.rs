//! Evaluation on the Housekeep objects held out of the knowledge table: rank all 128
//! room|receptacle slots for each object with a backend's P(target | candidate) and count
//! how often a slot most annotators call correct comes first (top-1) or in the top 3.

use crate::error::Result;
use crate::normalize::phrase;
use crate::placement::PlacementTable;
use crate::reasoner::Reasoner;
use crate::types::{Candidate, CandidateKind};

#[derive(Debug, Clone, PartialEq)]
pub struct PlacementScore {
    /// Objects with at least one correct slot (the others cannot be scored).
    pub objects: usize,
    pub top1: f64,
    pub top3: f64,
}

/// The slots as container candidates: id `room|receptacle`, in the slot's room.
pub fn slot_candidates(table: &PlacementTable) -> Vec<Candidate> {
    table
        .slots()
        .iter()
        .map(|s| {
            Candidate::new(
                format!("{}|{}", s.room, s.receptacle),
                CandidateKind::Container,
                s.receptacle,
            )
            .in_room(s.room)
        })
        .collect()
}

/// A slot is correct for an object when at least `min_share` of the annotators said so.
pub fn placement_accuracy(
    reasoner: &dyn Reasoner,
    eval: &PlacementTable,
    min_share: f64,
) -> Result<PlacementScore> {
    let candidates = slot_candidates(eval);
    let (mut n, mut top1, mut top3) = (0usize, 0usize, 0usize);
    for (i, object) in eval.objects().iter().enumerate() {
        let profile = eval.profile(i);
        let correct: Vec<&str> = candidates
            .iter()
            .zip(&profile)
            .filter(|(_, p)| **p >= min_share)
            .map(|(c, _)| c.id.as_str())
            .collect();
        if correct.is_empty() {
            continue;
        }
        n += 1;
        let ranking = reasoner.rank(&phrase(object), &candidates)?;
        let ids = ranking.ids();
        if ids.first().is_some_and(|id| correct.contains(id)) {
            top1 += 1;
        }
        if ids.iter().take(3).any(|id| correct.contains(id)) {
            top3 += 1;
        }
    }
    let frac = |k: usize| if n == 0 { 0.0 } else { k as f64 / n as f64 };
    Ok(PlacementScore {
        objects: n,
        top1: frac(top1),
        top3: frac(top3),
    })
}
