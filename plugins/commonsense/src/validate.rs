//! Checks an answer against its task's schema and action space: the answer kind fits the
//! task, every id is one the task offered, each exactly once, numbers in range. The error
//! text is fed back to the LLM when it is re-asked.

use std::collections::BTreeSet;

use crate::types::{Answer, Task};

fn exactly_once<'a>(
    what: &str,
    offered: impl IntoIterator<Item = &'a str>,
    answered: impl IntoIterator<Item = &'a str>,
) -> Result<(), String> {
    let offered: BTreeSet<&str> = offered.into_iter().collect();
    let mut seen = BTreeSet::new();
    for id in answered {
        if !offered.contains(id) {
            return Err(format!(
                "`{id}` is not one of the {what} offered: choose only among {}",
                offered
                    .iter()
                    .map(|s| format!("`{s}`"))
                    .collect::<Vec<_>>()
                    .join(", ")
            ));
        }
        if !seen.insert(id) {
            return Err(format!("`{id}` appears more than once"));
        }
    }
    if let Some(missing) = offered.iter().find(|id| !seen.contains(*id)) {
        return Err(format!(
            "`{missing}` is missing: list every one of the {what} once"
        ));
    }
    Ok(())
}

fn unit(what: &str, v: f64) -> Result<(), String> {
    if v.is_finite() && (0.0..=1.0).contains(&v) {
        Ok(())
    } else {
        Err(format!("{what} must be a number in [0, 1], got {v}"))
    }
}

/// `Ok` when `answer` is a valid answer to `task`.
pub fn check(task: &Task, answer: &Answer) -> Result<(), String> {
    match (task, answer) {
        (Task::Classify { names }, Answer::Classes(c)) => exactly_once(
            "names",
            names.iter().map(String::as_str),
            c.iter().map(|c| c.name.as_str()),
        ),
        (Task::PartitionAreas { containers, .. }, Answer::Areas(areas)) => {
            if let Some(a) = areas.iter().find(|a| a.containers.is_empty()) {
                return Err(format!("area `{}` has no containers", a.function.label()));
            }
            exactly_once(
                "containers",
                containers.iter().map(|c| c.id.as_str()),
                areas
                    .iter()
                    .flat_map(|a| a.containers.iter().map(String::as_str)),
            )
        }
        (Task::Rank { candidates, .. }, Answer::Ranking(r))
        | (Task::Relocate { candidates, .. }, Answer::Ranking(r)) => {
            exactly_once(
                "candidates",
                candidates.iter().map(|c| c.id.as_str()),
                r.ranked.iter().map(|s| s.id.as_str()),
            )?;
            for s in &r.ranked {
                unit(&format!("the estimate of `{}`", s.id), s.p)?;
            }
            if r.ranked.windows(2).any(|w| w[0].p < w[1].p) {
                return Err("the ranking must list the most probable first".into());
            }
            Ok(())
        }
        (Task::LabelRoom { labels, .. }, Answer::RoomLabel(l)) => {
            if !labels.contains(&l.label) {
                return Err(format!(
                    "`{}` is not one of the labels offered: {}",
                    l.label,
                    labels.join(", ")
                ));
            }
            unit("the confidence", l.p)
        }
        (Task::Satisfies { objects, .. }, Answer::Matches(m)) => exactly_once(
            "objects",
            objects.iter().map(|o| o.id.as_str()),
            m.iter().map(|m| m.id.as_str()),
        ),
        (task, answer) => Err(format!(
            "a {} task needs a different answer than {}",
            task.kind(),
            answer.kind()
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::types::{Candidate, CandidateKind, Ranking, Scored};

    fn rank_task() -> Task {
        Task::Rank {
            target: "mug".into(),
            candidates: vec![
                Candidate::new("a1", CandidateKind::Area, "cooking"),
                Candidate::new("a2", CandidateKind::Area, "sleeping"),
            ],
        }
    }

    fn ranking(ids: &[(&str, f64)]) -> Answer {
        Answer::Ranking(Ranking {
            ranked: ids
                .iter()
                .map(|(id, p)| Scored {
                    id: id.to_string(),
                    p: *p,
                })
                .collect(),
        })
    }

    #[test]
    fn rankings_must_cover_the_action_space_once() {
        let t = rank_task();
        assert_eq!(check(&t, &ranking(&[("a1", 0.8), ("a2", 0.1)])), Ok(()));
        let e = check(&t, &ranking(&[("a1", 0.8), ("a9", 0.1)])).unwrap_err();
        assert!(e.contains("`a9` is not one of the candidates"), "{e}");
        let e = check(&t, &ranking(&[("a1", 0.8)])).unwrap_err();
        assert!(e.contains("`a2` is missing"), "{e}");
        let e = check(&t, &ranking(&[("a1", 0.8), ("a1", 0.1)])).unwrap_err();
        assert!(e.contains("more than once"), "{e}");
        let e = check(&t, &ranking(&[("a2", 0.1), ("a1", 0.8)])).unwrap_err();
        assert!(e.contains("most probable first"), "{e}");
        let e = check(&t, &ranking(&[("a1", 1.5), ("a2", 0.1)])).unwrap_err();
        assert!(e.contains("[0, 1]"), "{e}");
    }

    #[test]
    fn the_answer_kind_must_fit_the_task() {
        let e = check(
            &rank_task(),
            &Answer::RoomLabel(crate::types::RoomLabel {
                label: "kitchen".into(),
                p: 1.0,
            }),
        )
        .unwrap_err();
        assert!(e.contains("rank task"), "{e}");
    }
}
