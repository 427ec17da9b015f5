//! The reasoner's placement prior as a controlled variable. Question (c), "where is the
//! target likely?", is answered by ONE rule, [`p_target`], over a source of placement
//! knowledge ([`PlaceKnowledge`]): the embedded backend's (Housekeep + MiniLM) or the
//! world's own generating distribution (the oracle, built by the harness from the tables
//! the world generator samples from). [`PriorReasoner`] blends the two answers,
//! λ·oracle + (1 − λ)·embedded, per candidate, the same for every method; the questions
//! that are not about placement (classification, areas, room labels, instructions) are
//! the embedded backend's whatever the prior.

use std::fmt;
use std::str::FromStr;
use std::sync::Arc;

use cmar_node::params::CommonsenseParams;

use crate::embedded::EmbeddedReasoner;
use crate::error::{CommonsenseError, Result};
use crate::reasoner::Reasoner;
use crate::types::{Accounting, Answer, Candidate, CandidateKind, Decision, Ranking, Scored, Task};

/// Where an object is likely: the knowledge the ranking rule reads. Every score is in
/// 0..=1, 1 for the best place there is.
pub trait PlaceKnowledge: Send + Sync {
    /// How likely `target` is at (in or on) a container named `place` in `room`.
    fn affinity(&self, target: &str, place: &str, room: Option<&str>) -> Result<f64>;
    /// How well a room type suits `target`.
    fn room_prior(&self, target: &str, room: &str) -> Result<f64>;
    /// How well a functional area's label suits `target` (0 for a source without labels).
    fn area_term(&self, target: &str, label: &str) -> Result<f64>;
    /// How alike two names are, for objects seen near a candidate and for where a moved
    /// object went (0 for a source that knows only placements).
    fn similarity(&self, a: &str, b: &str) -> Result<f64>;
}

/// Noisy-or of independent chances: P(found via at least one term).
pub fn noisy_or(terms: impl IntoIterator<Item = f64>) -> f64 {
    1.0 - terms
        .into_iter()
        .map(|t| 1.0 - t.clamp(0.0, 1.0))
        .product::<f64>()
}

/// P(target | candidate), the one ranking function of question (c): a noisy-or of the
/// candidate's own term (container affinity, room prior, area purpose, object
/// co-occurrence, frontier prior) and of what it holds (member containers, carried or
/// nearby objects), each weighted from `[commonsense]`.
pub fn p_target(
    k: &dyn PlaceKnowledge,
    cfg: &CommonsenseParams,
    target: &str,
    c: &Candidate,
) -> Result<f64> {
    let mut terms = Vec::with_capacity(1 + c.containers.len() + c.objects.len());
    let room = match c.kind {
        CandidateKind::Room => Some(c.name.as_str()),
        _ => c.room.as_deref(),
    };
    terms.push(match c.kind {
        CandidateKind::Container => k.affinity(target, &c.name, room)?,
        CandidateKind::Room => cfg.room_weight * k.room_prior(target, &c.name)?,
        CandidateKind::Area => cfg.label_weight * k.area_term(target, &c.name)?,
        CandidateKind::Object => cfg.object_weight * k.similarity(target, &c.name)?,
        CandidateKind::Frontier => match room {
            Some(r) => cfg.frontier_weight * k.room_prior(target, r)?,
            None => cfg.unknown_prior,
        },
    });
    for container in &c.containers {
        terms.push(cfg.member_weight * k.affinity(target, container, room)?);
    }
    for object in &c.objects {
        terms.push(cfg.context_weight * k.similarity(target, object)?);
    }
    Ok(noisy_or(terms))
}

/// Sorts by estimate, highest first; stable, so equal estimates keep the caller's order.
fn ranking(mut scored: Vec<Scored>) -> Ranking {
    scored.sort_by(|a, b| b.p.total_cmp(&a.p));
    Ranking { ranked: scored }
}

/// Question (c) over `k`: every candidate scored by [`p_target`].
pub fn rank(
    k: &dyn PlaceKnowledge,
    cfg: &CommonsenseParams,
    target: &str,
    candidates: &[Candidate],
) -> Result<Ranking> {
    Ok(ranking(rank_scores(k, cfg, target, candidates)?))
}

/// The scores of [`rank`] in the caller's order.
fn rank_scores(
    k: &dyn PlaceKnowledge,
    cfg: &CommonsenseParams,
    target: &str,
    candidates: &[Candidate],
) -> Result<Vec<Scored>> {
    candidates
        .iter()
        .map(|c| {
            Ok(Scored {
                id: c.id.clone(),
                p: p_target(k, cfg, target, c)?,
            })
        })
        .collect()
}

/// (d) A moved object tends to stay within the function of its old place (the remote
/// moves between table and sofa): P(target | c) noisy-or'd with the similarity of c to
/// the original place; the original itself, already searched, gets 0.
pub fn relocate(
    k: &dyn PlaceKnowledge,
    cfg: &CommonsenseParams,
    object: &str,
    original: Option<&str>,
    candidates: &[Candidate],
) -> Result<Ranking> {
    Ok(ranking(relocate_scores(
        k, cfg, object, original, candidates,
    )?))
}

/// The scores of [`relocate`] in the caller's order.
fn relocate_scores(
    k: &dyn PlaceKnowledge,
    cfg: &CommonsenseParams,
    object: &str,
    original: Option<&str>,
    candidates: &[Candidate],
) -> Result<Vec<Scored>> {
    let orig = original.and_then(|id| candidates.iter().find(|c| c.id == id));
    let mut scored = Vec::with_capacity(candidates.len());
    for c in candidates {
        let p = match orig {
            Some(o) if o.id == c.id => 0.0,
            Some(o) => {
                let near = cfg.context_weight * k.similarity(&c.name, &o.name)?;
                noisy_or([p_target(k, cfg, object, c)?, near])
            }
            None => p_target(k, cfg, object, c)?,
        };
        scored.push(Scored {
            id: c.id.clone(),
            p,
        });
    }
    Ok(scored)
}

/// Which placement knowledge answers question (c): `embedded`, `oracle` or `mix:λ`
/// (λ·oracle + (1 − λ)·embedded, λ in 0..=1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Prior {
    Embedded,
    Oracle,
    Mix(f64),
}

impl Prior {
    /// The oracle's share λ.
    pub fn lambda(self) -> f64 {
        match self {
            Prior::Embedded => 0.0,
            Prior::Oracle => 1.0,
            Prior::Mix(l) => l,
        }
    }
}

impl FromStr for Prior {
    type Err = CommonsenseError;

    fn from_str(s: &str) -> Result<Self> {
        let bad = |why: &str| {
            CommonsenseError::Config(format!(
                "prior `{s}`: {why} (expected embedded, oracle or mix:λ with λ in 0..=1)"
            ))
        };
        match s {
            "embedded" => Ok(Prior::Embedded),
            "oracle" => Ok(Prior::Oracle),
            _ => {
                let l = s
                    .strip_prefix("mix:")
                    .ok_or_else(|| bad("unknown prior"))?
                    .parse::<f64>()
                    .map_err(|_| bad("λ is not a number"))?;
                if (0.0..=1.0).contains(&l) {
                    Ok(Prior::Mix(l))
                } else {
                    Err(bad("λ is outside 0..=1"))
                }
            }
        }
    }
}

impl fmt::Display for Prior {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Prior::Embedded => write!(f, "embedded"),
            Prior::Oracle => write!(f, "oracle"),
            Prior::Mix(l) => write!(f, "mix:{l}"),
        }
    }
}

/// The embedded backend with its placement answers blended with another knowledge
/// source's: for rank and relocate, each candidate's estimate is λ·other + (1 − λ)·own,
/// then the ranking is sorted again (stable, in the caller's order). Every other question
/// is the embedded backend's, and so is the accounting (one decision per question).
pub struct PriorReasoner {
    embedded: Arc<EmbeddedReasoner>,
    oracle: Arc<dyn PlaceKnowledge>,
    prior: Prior,
}

impl PriorReasoner {
    pub fn new(
        embedded: Arc<EmbeddedReasoner>,
        oracle: Arc<dyn PlaceKnowledge>,
        prior: Prior,
    ) -> Self {
        Self {
            embedded,
            oracle,
            prior,
        }
    }

    /// The oracle's scores (in the caller's order) blended into the embedded ranking,
    /// candidate by candidate, then sorted as the embedded ranking is: at λ = 0 the
    /// estimates and their order are the embedded answer's exactly, at λ = 1 the oracle's.
    fn blend(&self, own: &Ranking, theirs: Vec<Scored>) -> Ranking {
        let l = self.prior.lambda();
        let scored = theirs
            .into_iter()
            .map(|s| {
                let mine = own.p_of(&s.id).unwrap_or(0.0);
                Scored {
                    p: l * s.p + (1.0 - l) * mine,
                    id: s.id,
                }
            })
            .collect();
        ranking(scored)
    }

    /// The oracle's scores of a placement question, in the caller's candidate order.
    fn oracle_scores(&self, task: &Task) -> Result<Option<Vec<Scored>>> {
        let cfg = self.embedded.params();
        let k = &*self.oracle;
        Ok(match task {
            Task::Rank { target, candidates } => Some(rank_scores(k, cfg, target, candidates)?),
            Task::Relocate {
                object,
                original,
                candidates,
            } => Some(relocate_scores(
                k,
                cfg,
                object,
                original.as_deref(),
                candidates,
            )?),
            _ => None,
        })
    }
}

impl Reasoner for PriorReasoner {
    fn name(&self) -> String {
        format!("embedded, prior {}", self.prior)
    }

    fn decide(&self, task: &Task) -> Result<Decision> {
        let mut decision = self.embedded.decide(task)?;
        if let (Answer::Ranking(own), Some(theirs)) = (&decision.answer, self.oracle_scores(task)?)
        {
            decision.answer = Answer::Ranking(self.blend(own, theirs));
        }
        Ok(decision)
    }

    fn accounting(&self) -> Accounting {
        self.embedded.accounting()
    }

    fn reset_accounting(&self) {
        self.embedded.reset_accounting()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn priors_parse_and_print() {
        assert_eq!("embedded".parse::<Prior>().unwrap(), Prior::Embedded);
        assert_eq!("oracle".parse::<Prior>().unwrap(), Prior::Oracle);
        assert_eq!("mix:0.25".parse::<Prior>().unwrap(), Prior::Mix(0.25));
        assert_eq!(Prior::Mix(0.25).to_string(), "mix:0.25");
        for bad in ["mix:1.5", "mix:x", "mix:-0.1", "housekeep"] {
            let e = bad.parse::<Prior>().unwrap_err().to_string();
            assert!(e.contains(bad), "{e}");
        }
    }

    #[test]
    fn noisy_or_combines_chances() {
        assert!((noisy_or([0.5, 0.5]) - 0.75).abs() < 1e-12);
        assert_eq!(noisy_or([]), 0.0);
        assert_eq!(noisy_or([2.0]), 1.0, "terms are clamped");
    }
}
