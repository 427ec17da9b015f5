//! The structured questions (a)–(f) a planner asks and the answers every backend gives.
//! These are also the wire form of the edge gateway and the key of the replay cache, so
//! they are plain serde data with a fixed field order.

use serde::{Deserialize, Serialize};

/// (a) Whether a scene object is a container (furniture/appliance that holds things) or a
/// movable object (paper §III-A: the sets C and M).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObjectRole {
    Container,
    Movable,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Classified {
    pub name: String,
    pub role: ObjectRole,
}

/// (b) Functions a functional area can have (paper Fig. 3); `Other` is the paper's "None"
/// of merged single-container areas.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AreaFunction {
    FoodStorage,
    Cooking,
    Dining,
    Relaxation,
    Sleeping,
    Work,
    Hygiene,
    Laundry,
    Storage,
    Play,
    Other,
}

impl AreaFunction {
    pub const ALL: [AreaFunction; 11] = [
        AreaFunction::FoodStorage,
        AreaFunction::Cooking,
        AreaFunction::Dining,
        AreaFunction::Relaxation,
        AreaFunction::Sleeping,
        AreaFunction::Work,
        AreaFunction::Hygiene,
        AreaFunction::Laundry,
        AreaFunction::Storage,
        AreaFunction::Play,
        AreaFunction::Other,
    ];

    /// The label as written in prompts and answers, e.g. `food_storage`.
    pub fn label(self) -> &'static str {
        match self {
            AreaFunction::FoodStorage => "food_storage",
            AreaFunction::Cooking => "cooking",
            AreaFunction::Dining => "dining",
            AreaFunction::Relaxation => "relaxation",
            AreaFunction::Sleeping => "sleeping",
            AreaFunction::Work => "work",
            AreaFunction::Hygiene => "hygiene",
            AreaFunction::Laundry => "laundry",
            AreaFunction::Storage => "storage",
            AreaFunction::Play => "play",
            AreaFunction::Other => "other",
        }
    }

    pub fn from_label(label: &str) -> Option<Self> {
        let l = label.trim().to_ascii_lowercase().replace([' ', '-'], "_");
        Self::ALL.into_iter().find(|f| f.label() == l)
    }
}

/// A container as the area partition sees it: name, position on the floor, carried objects
/// (empty for the paper's isolated containers).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ContainerInfo {
    pub id: String,
    pub name: String,
    /// x, y on the floor (metres).
    pub position: [f64; 2],
    pub carried: Vec<String>,
}

/// One functional area of a partition: its function, why, and the ids of its containers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AreaProposal {
    pub function: AreaFunction,
    pub reason: String,
    pub containers: Vec<String>,
}

/// (c) What a candidate of a decision is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CandidateKind {
    Room,
    Area,
    Container,
    Object,
    Frontier,
}

/// A candidate of a decision, described by what is known about it. Planners differ only in
/// the candidates they build; every one is scored by the same P(target | candidate).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Candidate {
    /// The action-space id the answer must use.
    pub id: String,
    pub kind: CandidateKind,
    /// Container/object name, room type, area function label; empty for a frontier.
    pub name: String,
    /// Room type the candidate is in or leads to, when known.
    pub room: Option<String>,
    /// Containers of a room or area.
    pub containers: Vec<String>,
    /// Movable objects carried by or seen near the candidate.
    pub objects: Vec<String>,
    /// Path distance from the robot (metres), when known; shown to an LLM, not scored.
    pub distance_m: Option<f64>,
}

impl Candidate {
    pub fn new(id: impl Into<String>, kind: CandidateKind, name: impl Into<String>) -> Self {
        Self {
            id: id.into(),
            kind,
            name: name.into(),
            room: None,
            containers: Vec::new(),
            objects: Vec::new(),
            distance_m: None,
        }
    }

    pub fn in_room(mut self, room: impl Into<String>) -> Self {
        self.room = Some(room.into());
        self
    }

    pub fn with_containers<S: Into<String>>(mut self, c: impl IntoIterator<Item = S>) -> Self {
        self.containers = c.into_iter().map(Into::into).collect();
        self
    }

    pub fn with_objects<S: Into<String>>(mut self, o: impl IntoIterator<Item = S>) -> Self {
        self.objects = o.into_iter().map(Into::into).collect();
        self
    }
}

/// A candidate id with the backend's estimate of P(target | candidate) in [0, 1].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scored {
    pub id: String,
    pub p: f64,
}

/// Every candidate once, most probable first (ties keep the input order).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Ranking {
    pub ranked: Vec<Scored>,
}

impl Ranking {
    pub fn best(&self) -> Option<&Scored> {
        self.ranked.first()
    }

    pub fn ids(&self) -> Vec<&str> {
        self.ranked.iter().map(|s| s.id.as_str()).collect()
    }

    pub fn p_of(&self, id: &str) -> Option<f64> {
        self.ranked.iter().find(|s| s.id == id).map(|s| s.p)
    }
}

/// (e) A room label with the backend's confidence.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RoomLabel {
    pub label: String,
    pub p: f64,
}

/// (f) An object the instruction may be about.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObjectRef {
    pub id: String,
    pub name: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Satisfaction {
    pub id: String,
    pub satisfies: bool,
    pub score: f64,
}

/// One commonsense question, (a)–(f).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "task", rename_all = "snake_case")]
pub enum Task {
    /// (a) containers vs movables.
    Classify { names: Vec<String> },
    /// (b) functional areas of one room's containers (paper Fig. 3).
    PartitionAreas {
        room: String,
        containers: Vec<ContainerInfo>,
    },
    /// (c) rank the candidates of a decision for the target (paper Fig. 4).
    Rank {
        target: String,
        candidates: Vec<Candidate>,
    },
    /// (d) where a relocated object may be now; `original` is the id of the candidate
    /// it was last seen in (already inspected, so ranked last).
    Relocate {
        object: String,
        original: Option<String>,
        candidates: Vec<Candidate>,
    },
    /// (e) the room type its objects suggest, among `labels`.
    LabelRoom {
        objects: Vec<String>,
        labels: Vec<String>,
    },
    /// (f) which objects satisfy an open-vocabulary instruction.
    Satisfies {
        instruction: String,
        objects: Vec<ObjectRef>,
    },
}

impl Task {
    pub fn kind(&self) -> &'static str {
        match self {
            Task::Classify { .. } => "classify",
            Task::PartitionAreas { .. } => "partition_areas",
            Task::Rank { .. } => "rank",
            Task::Relocate { .. } => "relocate",
            Task::LabelRoom { .. } => "label_room",
            Task::Satisfies { .. } => "satisfies",
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "answer", content = "value", rename_all = "snake_case")]
pub enum Answer {
    Classes(Vec<Classified>),
    Areas(Vec<AreaProposal>),
    Ranking(Ranking),
    RoomLabel(RoomLabel),
    Matches(Vec<Satisfaction>),
}

impl Answer {
    pub fn kind(&self) -> &'static str {
        match self {
            Answer::Classes(_) => "classes",
            Answer::Areas(_) => "areas",
            Answer::Ranking(_) => "ranking",
            Answer::RoomLabel(_) => "room_label",
            Answer::Matches(_) => "matches",
        }
    }
}

/// Who produced an answer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "source", rename_all = "snake_case")]
pub enum Source {
    Embedded,
    /// A language model (directly, or through the replay cache or the gateway).
    Llm {
        model: String,
    },
    /// The LLM path failed; the embedded backend answered. `reason` says why.
    Fallback {
        reason: String,
    },
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Decision {
    pub answer: Answer,
    pub source: Source,
}

/// Per-episode accounting of a backend.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Accounting {
    /// Questions answered.
    pub decisions: u64,
    /// HTTP or gateway requests sent (including retries and re-asks).
    pub calls: u64,
    pub retries: u64,
    pub reasks: u64,
    pub replay_hits: u64,
    pub prompt_tokens: u64,
    pub completion_tokens: u64,
    /// Decisions the embedded backend answered instead, with the reason of each.
    pub fallbacks: Vec<String>,
}
