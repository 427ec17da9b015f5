//! The `Reasoner` trait: every place where the paper calls an LLM goes through it, with
//! structured questions and answers only (no free text crosses it).

use crate::error::{CommonsenseError, Result};
use crate::types::{
    Accounting, Answer, AreaProposal, Candidate, Classified, ContainerInfo, Decision, ObjectRef,
    Ranking, RoomLabel, Satisfaction, Task,
};

pub trait Reasoner: Send + Sync {
    /// Backend name for logs and reports, e.g. `embedded`, `openai:deepseek-chat`.
    fn name(&self) -> String;

    /// Answers one question. An answer always matches the task (its kind, its ids).
    fn decide(&self, task: &Task) -> Result<Decision>;

    /// Accounting since the last reset (one episode).
    fn accounting(&self) -> Accounting;

    fn reset_accounting(&self);

    /// (a) containers vs movables.
    fn classify(&self, names: &[String]) -> Result<Vec<Classified>> {
        match self
            .decide(&Task::Classify {
                names: names.to_vec(),
            })?
            .answer
        {
            Answer::Classes(c) => Ok(c),
            other => Err(wrong(self, "classify", &other)),
        }
    }

    /// (b) functional areas of a room's containers (paper Fig. 3).
    fn partition_areas(
        &self,
        room: &str,
        containers: &[ContainerInfo],
    ) -> Result<Vec<AreaProposal>> {
        match self
            .decide(&Task::PartitionAreas {
                room: room.to_string(),
                containers: containers.to_vec(),
            })?
            .answer
        {
            Answer::Areas(a) => Ok(a),
            other => Err(wrong(self, "partition_areas", &other)),
        }
    }

    /// (c) candidates ranked by P(target | candidate).
    fn rank(&self, target: &str, candidates: &[Candidate]) -> Result<Ranking> {
        match self
            .decide(&Task::Rank {
                target: target.to_string(),
                candidates: candidates.to_vec(),
            })?
            .answer
        {
            Answer::Ranking(r) => Ok(r),
            other => Err(wrong(self, "rank", &other)),
        }
    }

    /// (d) where a relocated object may be now.
    fn relocate(
        &self,
        object: &str,
        original: Option<&str>,
        candidates: &[Candidate],
    ) -> Result<Ranking> {
        match self
            .decide(&Task::Relocate {
                object: object.to_string(),
                original: original.map(str::to_string),
                candidates: candidates.to_vec(),
            })?
            .answer
        {
            Answer::Ranking(r) => Ok(r),
            other => Err(wrong(self, "relocate", &other)),
        }
    }

    /// (e) room label from its objects, among `labels`.
    fn label_room(&self, objects: &[String], labels: &[String]) -> Result<RoomLabel> {
        match self
            .decide(&Task::LabelRoom {
                objects: objects.to_vec(),
                labels: labels.to_vec(),
            })?
            .answer
        {
            Answer::RoomLabel(l) => Ok(l),
            other => Err(wrong(self, "label_room", &other)),
        }
    }

    /// (f) which objects satisfy an open-vocabulary instruction.
    fn satisfies(&self, instruction: &str, objects: &[ObjectRef]) -> Result<Vec<Satisfaction>> {
        match self
            .decide(&Task::Satisfies {
                instruction: instruction.to_string(),
                objects: objects.to_vec(),
            })?
            .answer
        {
            Answer::Matches(m) => Ok(m),
            other => Err(wrong(self, "satisfies", &other)),
        }
    }
}

fn wrong<R: Reasoner + ?Sized>(r: &R, task: &'static str, answer: &Answer) -> CommonsenseError {
    CommonsenseError::WrongAnswer {
        backend: r.name(),
        task,
        answer: answer.kind(),
    }
}
