//! Prompts for questions (a)–(f), written from the paper's description (Fig. 3: area
//! partition from container names, coordinates and carried objects; Fig. 4: choose among
//! the offered options with chain-of-thought), each asking for one JSON object, and the
//! parsers that turn the model's JSON back into a structured [`Answer`].

use serde::Deserialize;

use crate::areas::purpose;
use crate::types::{
    Answer, AreaFunction, AreaProposal, Candidate, Classified, ObjectRole, Ranking, RoomLabel,
    Satisfaction, Scored, Task,
};

pub const SYSTEM: &str = "You are the commonsense reasoning module of a mobile robot that \
searches for objects in large homes by navigating and opening containers. You answer with \
one JSON object only, exactly in the format asked, with no text outside it.";

fn candidate_line(c: &Candidate) -> String {
    let kind = format!("{:?}", c.kind).to_lowercase();
    let mut s = format!("- {}: {kind} ", c.id);
    if !c.name.is_empty() {
        s.push_str(&format!("\"{}\"", c.name));
    }
    if let Some(r) = &c.room {
        s.push_str(&format!(" in the {r}"));
    }
    if !c.containers.is_empty() {
        s.push_str(&format!("; containers: {}", c.containers.join(", ")));
    }
    if !c.objects.is_empty() {
        s.push_str(&format!("; objects: {}", c.objects.join(", ")));
    }
    if let Some(d) = c.distance_m {
        s.push_str(&format!("; {d:.1} m away"));
    }
    s
}

const RANK_FORMAT: &str = "Answer JSON: {\"reasoning\": \"<one or two sentences>\", \
\"ranking\": [\"<id>\", ...]} listing every option id exactly once, most promising first.";

/// The user message of a task.
pub fn user_prompt(task: &Task) -> String {
    match task {
        Task::Classify { names } => format!(
            "Classify each of these scene objects as a container (furniture or an appliance \
             that other objects are placed on or in, e.g. a cabinet, fridge, table, shelf) or a \
             movable object (something a person picks up and carries).\nObjects: {}\n\
             Answer JSON: {{\"containers\": [\"<name>\", ...], \"movables\": [\"<name>\", ...]}} \
             with every name exactly once, spelled as given.",
            names.join(", ")
        ),
        Task::PartitionAreas { room, containers } => {
            let lines: Vec<String> = containers
                .iter()
                .map(|c| {
                    let carried = if c.carried.is_empty() {
                        "None".to_string()
                    } else {
                        c.carried.join(", ")
                    };
                    format!(
                        "- {}: {} at ({:.2}, {:.2}), carrying: {carried}",
                        c.id, c.name, c.position[0], c.position[1]
                    )
                })
                .collect();
            let functions: Vec<String> = AreaFunction::ALL
                .iter()
                .map(|f| format!("{} ({})", f.label(), purpose(*f)))
                .collect();
            format!(
                "Room: {room}. Its containers (id: name at (x, y) in metres, carrying the \
                 movable objects on or in it):\n{}\nCluster the containers into functional \
                 areas using both spatial proximity and semantic relations, infer the function \
                 of each area from this list: {}, and explain each division in one sentence.\n\
                 Answer JSON: {{\"areas\": [{{\"function\": \"<label>\", \"containers\": \
                 [\"<id>\", ...], \"reason\": \"<why>\"}}]}} with every container id in exactly \
                 one area.",
                lines.join("\n"),
                functions.join(", ")
            )
        }
        Task::Rank { target, candidates } => format!(
            "You are looking for: {target}.\nThese are the options you can choose from:\n{}\n\
             Think about where people usually keep a {target} and what each option contains, \
             then rank the options by how likely each leads to finding the {target}.\n{RANK_FORMAT}",
            candidates.iter().map(candidate_line).collect::<Vec<_>>().join("\n")
        ),
        Task::Relocate {
            object,
            original,
            candidates,
        } => format!(
            "The {object} has been moved by a person since the robot last saw it{}. It is no \
             longer there. These are the places it may be now:\n{}\nPeople move objects within \
             places of the same use (a TV remote moves between the table and the sofa). Rank \
             the places by how likely the {object} is there now.\n{RANK_FORMAT}",
            original
                .as_ref()
                .map(|o| format!(" (in {o})"))
                .unwrap_or_default(),
            candidates.iter().map(candidate_line).collect::<Vec<_>>().join("\n")
        ),
        Task::LabelRoom { objects, labels } => format!(
            "A room contains: {}.\nWhich type of room is it? Choose one of: {}.\n\
             Answer JSON: {{\"label\": \"<one of the room types, spelled as given>\", \
             \"confidence\": <number in [0, 1]>}}",
            objects.join(", "),
            labels.join(", ")
        ),
        Task::Satisfies {
            instruction,
            objects,
        } => format!(
            "A person says: \"{instruction}\".\nObjects the robot knows of (id: name):\n{}\n\
             For each object decide whether bringing it would satisfy the person.\n\
             Answer JSON: {{\"matches\": [{{\"id\": \"<id>\", \"satisfies\": true|false}}, ...]}} \
             with every id exactly once.",
            objects
                .iter()
                .map(|o| format!("- {}: {}", o.id, o.name))
                .collect::<Vec<_>>()
                .join("\n")
        ),
    }
}

/// The JSON object inside a reply (models wrap it in code fences or prose).
fn json_object(text: &str) -> Result<&str, String> {
    let start = text.find('{');
    let end = text.rfind('}');
    match (start, end) {
        (Some(s), Some(e)) if s < e => Ok(&text[s..=e]),
        _ => Err("the answer contains no JSON object".into()),
    }
}

fn parse_as<T: for<'de> Deserialize<'de>>(text: &str) -> Result<T, String> {
    serde_json::from_str(json_object(text)?)
        .map_err(|e| format!("the answer is not valid JSON in the requested format: {e}"))
}

#[derive(Deserialize)]
struct ClassesJson {
    containers: Vec<String>,
    movables: Vec<String>,
}

#[derive(Deserialize)]
struct AreaJson {
    function: String,
    containers: Vec<String>,
    #[serde(default)]
    reason: String,
}

#[derive(Deserialize)]
struct AreasJson {
    areas: Vec<AreaJson>,
}

#[derive(Deserialize)]
struct RankJson {
    ranking: Vec<String>,
}

#[derive(Deserialize)]
struct LabelJson {
    label: String,
    confidence: f64,
}

#[derive(Deserialize)]
struct MatchJson {
    id: String,
    satisfies: bool,
}

#[derive(Deserialize)]
struct MatchesJson {
    matches: Vec<MatchJson>,
}

/// A model reply → the structured answer (not yet checked against the action space).
pub fn parse_reply(task: &Task, text: &str) -> Result<Answer, String> {
    Ok(match task {
        Task::Classify { names } => {
            let j: ClassesJson = parse_as(text)?;
            // Answer in the task's order; a name in neither list is left out, so the
            // validator reports it as missing.
            let mut out = Vec::new();
            for extra in j.containers.iter().chain(&j.movables) {
                if !names.contains(extra) {
                    out.push(Classified {
                        name: extra.clone(),
                        role: ObjectRole::Movable,
                    });
                }
            }
            for n in names {
                let c = j.containers.iter().filter(|x| *x == n).count();
                let m = j.movables.iter().filter(|x| *x == n).count();
                for _ in 0..c {
                    out.push(Classified {
                        name: n.clone(),
                        role: ObjectRole::Container,
                    });
                }
                for _ in 0..m {
                    out.push(Classified {
                        name: n.clone(),
                        role: ObjectRole::Movable,
                    });
                }
            }
            Answer::Classes(out)
        }
        Task::PartitionAreas { .. } => {
            let j: AreasJson = parse_as(text)?;
            let mut areas = Vec::with_capacity(j.areas.len());
            for a in j.areas {
                let function = AreaFunction::from_label(&a.function).ok_or_else(|| {
                    format!(
                        "`{}` is not one of the area functions: {}",
                        a.function,
                        AreaFunction::ALL.map(|f| f.label()).join(", ")
                    )
                })?;
                areas.push(AreaProposal {
                    function,
                    reason: a.reason,
                    containers: a.containers,
                });
            }
            Answer::Areas(areas)
        }
        Task::Rank { .. } | Task::Relocate { .. } => {
            let j: RankJson = parse_as(text)?;
            let n = j.ranking.len().max(1) as f64;
            // The model gives an order, not probabilities: a rank-derived estimate.
            Answer::Ranking(Ranking {
                ranked: j
                    .ranking
                    .into_iter()
                    .enumerate()
                    .map(|(i, id)| Scored {
                        id,
                        p: 1.0 - i as f64 / n,
                    })
                    .collect(),
            })
        }
        Task::LabelRoom { .. } => {
            let j: LabelJson = parse_as(text)?;
            Answer::RoomLabel(RoomLabel {
                label: j.label,
                p: j.confidence,
            })
        }
        Task::Satisfies { .. } => {
            let j: MatchesJson = parse_as(text)?;
            Answer::Matches(
                j.matches
                    .into_iter()
                    .map(|m| Satisfaction {
                        id: m.id,
                        satisfies: m.satisfies,
                        score: if m.satisfies { 1.0 } else { 0.0 },
                    })
                    .collect(),
            )
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::types::{CandidateKind, ContainerInfo};

    #[test]
    fn prompts_carry_the_action_space_and_the_format() {
        let t = Task::Rank {
            target: "mug".into(),
            candidates: vec![Candidate::new("kitchen/a1", CandidateKind::Area, "cooking")
                .in_room("kitchen")
                .with_containers(["stove", "counter"])],
        };
        let p = user_prompt(&t);
        assert!(
            p.contains("- kitchen/a1: area \"cooking\" in the kitchen; containers: stove, counter"),
            "{p}"
        );
        assert!(p.contains("\"ranking\""), "{p}");
        let t = Task::PartitionAreas {
            room: "kitchen".into(),
            containers: vec![ContainerInfo {
                id: "c1".into(),
                name: "fridge".into(),
                position: [1.0, 2.5],
                carried: vec![],
            }],
        };
        let p = user_prompt(&t);
        assert!(
            p.contains("- c1: fridge at (1.00, 2.50), carrying: None"),
            "{p}"
        );
        assert!(p.contains("food_storage"), "{p}");
    }

    #[test]
    fn replies_parse_inside_fences_and_errors_say_why() {
        let t = Task::Rank {
            target: "mug".into(),
            candidates: vec![],
        };
        let a = parse_reply(
            &t,
            "```json\n{\"reasoning\": \"x\", \"ranking\": [\"b\", \"a\"]}\n```",
        )
        .unwrap();
        let Answer::Ranking(r) = a else {
            panic!("{a:?}")
        };
        assert_eq!(r.ids(), ["b", "a"]);
        assert_eq!(r.ranked[0].p, 1.0);
        let e = parse_reply(&t, "I think the kitchen").unwrap_err();
        assert!(e.contains("no JSON"), "{e}");
        let e = parse_reply(&t, "{\"choice\": \"a\"}").unwrap_err();
        assert!(e.contains("ranking"), "{e}");
        let t = Task::PartitionAreas {
            room: "kitchen".into(),
            containers: vec![],
        };
        let e = parse_reply(
            &t,
            "{\"areas\": [{\"function\": \"partying\", \"containers\": []}]}",
        )
        .unwrap_err();
        assert!(e.contains("partying"), "{e}");
    }
}
