//! The one decision rule of every reasoner-backed planner (ESC, MoMa-LLM, CMAR): among
//! candidates ranked by the Reasoner's P(target | candidate), take the best expected
//! find per metre: p / (1 + d / d_scale). Planners differ only in the candidates they
//! expose, never in how a ranking becomes a choice.

use std::collections::BTreeMap;

use cmar_commonsense::{Candidate, Reasoner};

use crate::planner::PlanError;

/// Path distance (metres) at which a candidate's value halves.
pub const DISTANCE_SCALE_M: f64 = 5.0;

/// The value of a candidate with probability `p` at path distance `d`.
pub fn value(p: f64, d: f64) -> f64 {
    p / (1.0 + d.max(0.0) / DISTANCE_SCALE_M)
}

/// Ranks `candidates` (each with its path distance set) for `target` and returns the index
/// of the best by [`value`], with its probability; ties go to the earlier candidate.
pub fn best(
    reasoner: &dyn Reasoner,
    target: &str,
    candidates: &[Candidate],
) -> Result<Option<(usize, f64)>, PlanError> {
    if candidates.is_empty() {
        return Ok(None);
    }
    let ranking = reasoner
        .rank(target, candidates)
        .map_err(|e| PlanError::Failed(format!("reasoner: {e}")))?;
    let p: BTreeMap<&str, f64> = ranking
        .ranked
        .iter()
        .map(|s| (s.id.as_str(), s.p))
        .collect();
    Ok(pick(candidates, |c| {
        p.get(c.id.as_str()).copied().unwrap_or(0.0)
    }))
}

/// The index of the best candidate by [`value`] under the probabilities `p_of`. Equal
/// values go to the nearer candidate, then to the earlier one: when the Reasoner gives
/// nothing a chance (P = 0 everywhere) the robot looks nearest first rather than at
/// whatever was listed first.
pub fn pick(candidates: &[Candidate], p_of: impl Fn(&Candidate) -> f64) -> Option<(usize, f64)> {
    let mut out: Option<(usize, f64, f64, f64)> = None;
    for (i, c) in candidates.iter().enumerate() {
        let p = p_of(c);
        let d = c.distance_m.unwrap_or(f64::INFINITY);
        let v = value(p, d);
        if out.is_none_or(|(_, _, best, best_d)| v > best || (v == best && d < best_d)) {
            out = Some((i, p, v, d));
        }
    }
    out.map(|(i, p, _, _)| (i, p))
}

#[cfg(test)]
mod tests {
    use super::*;
    use cmar_commonsense::CandidateKind;

    fn c(id: &str, d: f64) -> Candidate {
        let mut c = Candidate::new(id, CandidateKind::Container, id);
        c.distance_m = Some(d);
        c
    }

    #[test]
    fn a_likelier_candidate_wins_unless_it_is_much_farther() {
        let cands = [c("near", 1.0), c("far", 15.0)];
        // 0.3 / 1.2 = 0.25 against 0.6 / 4 = 0.15.
        let p = |x: &Candidate| if x.id == "near" { 0.3 } else { 0.6 };
        assert_eq!(pick(&cands, p).map(|(i, _)| i), Some(0));
        // 0.1 / 1.2 = 0.083 against 0.15.
        let p = |x: &Candidate| if x.id == "near" { 0.1 } else { 0.6 };
        assert_eq!(pick(&cands, p).map(|(i, _)| i), Some(1));
        assert_eq!(pick(&[], |_| 1.0), None);
    }

    #[test]
    fn with_no_chance_anywhere_the_nearest_goes_first() {
        let cands = [c("far", 9.0), c("near", 2.0), c("nearer", 2.0 - 1e-9)];
        assert_eq!(pick(&cands, |_| 0.0).map(|(i, _)| i), Some(2));
        let same = [c("a", 3.0), c("b", 3.0)];
        assert_eq!(
            pick(&same, |_| 0.0).map(|(i, _)| i),
            Some(0),
            "then the earlier"
        );
    }
}
