//! Algorithm and robot parameters from `config/cmar.toml`, with the paper's defaults.
//! A bad file is refused with the file, the field and the reason.

use std::path::Path;

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}: {reason}")]
pub struct ParamsError {
    pub file: String,
    pub reason: String,
}

/// Every tunable of the runtime, grouped as in `config/cmar.toml`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Params {
    pub robot: RobotParams,
    pub sim: SimParams,
    pub camera: CameraParams,
    pub fetch: FetchParams,
    pub map: MapParams,
    pub planner: PlannerParams,
    pub cmar: CmarParams,
    pub commonsense: CommonsenseParams,
    pub splits: SplitsParams,
    pub inspection: InspectionParams,
}

/// `[inspection]`: what actuation does with the head at the end of every goal that
/// leaves the robot at a place (a navigation, a reach, an open), the same for every
/// method: it looks up and comes back, so containers above the level camera's view (wall
/// and bathroom cabinets, shelf tops) get into a frame. The head's speed costs time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InspectionParams {
    /// Elevation of the optical axis above the horizon while looking up (degrees); 0:
    /// no look.
    pub look_up_deg: f64,
    /// A look that has not reached its target after this long ends anyway (seconds): a
    /// robot without joint feedback still searches.
    pub look_timeout_s: f64,
}

impl Default for InspectionParams {
    fn default() -> Self {
        Self {
            look_up_deg: 0.0,
            look_timeout_s: 5.0,
        }
    }
}

/// `[splits]`: the benchmark's worlds, fixed so every run uses the same houses.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SplitsParams {
    /// Seeds of the procedural houses every weight and threshold is tuned on.
    pub train: Vec<u64>,
    /// Seeds of the procedural test houses (the paper: 7).
    pub test: Vec<u64>,
    /// ProcTHOR houses file (relative to the repository) and how many of its houses form
    /// the `procthor` world.
    pub procthor_file: String,
    pub procthor_houses: usize,
}

impl Default for SplitsParams {
    fn default() -> Self {
        Self {
            train: (1..=8).collect(),
            test: (101..=107).collect(),
            procthor_file: "data/procthor/houses-dev.jsonl.gz".into(),
            procthor_houses: 20,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotParams {
    /// Robot id: the `<robot>` chunk of every key.
    pub id: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimParams {
    /// Simulated seconds per tick.
    pub dt: f64,
    /// Ticks after which an episode is cut off as a failure.
    pub max_ticks: u64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraParams {
    pub width: u32,
    pub height: u32,
    pub hfov_deg: f64,
    /// Maximum depth the camera returns (metres).
    pub max_depth: f64,
    /// A new frame is rendered after this much translation (metres) ...
    pub render_every_m: f64,
    /// ... or this much rotation (degrees) ...
    pub render_every_deg: f64,
    /// ... or, when positive, this much time (seconds): a camera stream that a bridge's
    /// staleness rule can watch (the ROS emulator). 0 (the benchmarks): off.
    pub render_every_s: f64,
    /// An instance is seen with at least this many pixels ...
    pub seen_min_pixels: u32,
    /// ... within this depth (metres).
    pub seen_max_depth: f64,
    /// Head camera height above the floor with the torso down (metres).
    pub height_m: f64,
    /// Downward tilt of the head camera (degrees).
    pub tilt_deg: f64,
    /// How far ahead of the base centre the camera sits (metres; the real Fetch head
    /// camera: 0.17).
    pub forward_m: f64,
}

impl CameraParams {
    /// The head at rest, as every method's camera sees while driving: pan 0, the mount's
    /// tilt, the torso down.
    pub fn rest_head(&self) -> cmar_msgs::HeadCommand {
        cmar_msgs::HeadCommand {
            pan: 0.0,
            tilt: self.tilt_deg.to_radians(),
            torso: 0.0,
        }
        .clamped()
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FetchParams {
    pub radius: f64,
    pub max_linear: f64,
    pub max_angular: f64,
    pub accel_linear: f64,
    pub accel_angular: f64,
    /// How close the base must get to an object to reach or open it (metres from its box).
    pub reach: f64,
    /// Head pan and tilt speed limit (rad/s; fetch_description: 1.57).
    pub head_speed: f64,
    /// Torso lift speed limit (m/s; fetch_description: 0.1).
    pub torso_speed: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MapParams {
    /// BEV cell size (metres).
    pub resolution: f64,
    /// Obstacle inflation for planning (metres, added to the robot radius).
    pub inflation: f64,
    /// Points between these heights are obstacles (metres).
    pub obstacle_min_z: f64,
    pub obstacle_max_z: f64,
    /// Room segmentation of the Voronoi graph: MoMa-LLM's door-based cut, or Hydra's
    /// constriction-based one (the "MoMa-LLM w/ Hydra" baseline).
    pub segmentation: RoomSegmentation,
    /// The Voronoi graph and rooms are rebuilt at most once per this many integrated
    /// frames (and whenever a topology is asked for after a change, see mapping).
    pub graph_every_frames: u32,
}

/// How mapping splits its Voronoi graph into rooms.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RoomSegmentation {
    #[default]
    Doors,
    Constriction,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlannerParams {
    /// High-level decisions before the episode ends as a failure (MoMa-LLM: 50).
    pub step_limit: u32,
    /// Consecutive failed actions after which the planner calls done().
    pub max_consecutive_failures: u32,
    /// Seed of planners that draw random choices.
    pub seed: u64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CmarParams {
    /// Eq. 2: distance threshold σ (metres): 5 in simulation, 3 in the real world.
    pub sigma: f64,
    /// Eq. 3 weights.
    pub alpha: f64,
    pub beta: f64,
    pub gamma: f64,
    /// A door-room with more containers than this is an open layout and is subdivided.
    pub open_layout_containers: usize,
}

/// `[commonsense]`: the reasoner behind every commonsense question (plugins/commonsense).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CommonsenseParams {
    /// "embedded" (offline, default), "openai" (HTTP) or "gateway" (edge peer over zenoh).
    pub backend: String,
    /// The placement prior of the embedded backend's question (c): "embedded", "oracle"
    /// (the world generator's own tables) or "mix:λ" (λ·oracle + (1 − λ)·embedded).
    pub prior: String,
    /// MiniLM folder; empty: `$CMAR_CACHE/minilm`, else `.cache/minilm` of the repo.
    pub model_dir: String,
    /// Container affinity: weight of the human placement table against the embedding.
    pub table_weight: f64,
    /// A scene name matches a table receptacle by embedding from this cosine up.
    pub receptacle_match_min: f64,
    /// Objects missing from the table borrow the votes of this many nearest table objects ...
    pub knn: usize,
    /// ... weighted by softmax(cosine / knn_temperature).
    pub knn_temperature: f64,
    /// Noisy-or weights of the terms of P(target | candidate): carried/nearby objects,
    pub context_weight: f64,
    /// member containers of a room or area,
    pub member_weight: f64,
    /// the room prior of a room,
    pub room_weight: f64,
    /// the room prior of a frontier in a room of known type (what may lie beyond it:
    /// the room's best place, which is often already in view as an area or container),
    pub frontier_weight: f64,
    /// an area's function label,
    pub label_weight: f64,
    /// an object candidate's co-occurrence with the target,
    pub object_weight: f64,
    /// and the prior of a frontier into an unknown room.
    pub unknown_prior: f64,
    /// Whether the placement knowledge also holds BEHAVIOR-1K's rows for the objects
    /// Housekeep lacks (their initial states in 1016 household activities).
    pub behavior_table: bool,
    /// Containers of one function closer than this (metres) form one area.
    pub area_link_m: f64,
    /// Area partition: weight of the carried objects against the container name.
    pub carried_weight: f64,
    /// Room labels: softmax temperature of the confidence.
    pub room_temperature: f64,
    /// An object satisfies an instruction when the request is the closest kind of thing to
    /// its name and at least this close (cosine).
    pub satisfy_threshold: f64,
    /// OpenAI-compatible endpoint (base URL up to `/v1`), model and sampling.
    pub llm_base_url: String,
    pub llm_model: String,
    /// Environment variable holding the API key (the key itself is never logged).
    pub llm_api_key_env: String,
    pub llm_timeout_s: f64,
    /// Retries of 429/5xx/timeouts, with exponential backoff from `llm_backoff_ms`.
    pub llm_retries: u32,
    pub llm_backoff_ms: u64,
    /// Re-asks of an invalid answer (with the error as feedback) before falling back.
    pub llm_reask: u32,
    pub llm_temperature: f64,
    pub llm_max_tokens: u32,
    /// Record/replay cache of LLM calls: "off", "record", "replay" or "auto".
    pub replay: String,
    pub replay_dir: String,
    /// Edge gateway `cmar/llm/<gateway_name>/chat` and the robot's deadline for an answer.
    pub gateway_name: String,
    pub gateway_deadline_ms: u64,
    /// Seconds added to every question, as an LLM's round trip would (0: none): what an
    /// edge LLM costs a search, measured with any backend.
    pub round_trip_s: f64,
}

impl Default for CommonsenseParams {
    fn default() -> Self {
        Self {
            backend: "embedded".into(),
            prior: "embedded".into(),
            model_dir: String::new(),
            table_weight: 0.7,
            receptacle_match_min: 0.6,
            knn: 5,
            knn_temperature: 0.05,
            context_weight: 0.3,
            member_weight: 0.5,
            room_weight: 0.6,
            frontier_weight: 0.6,
            label_weight: 0.3,
            object_weight: 0.5,
            unknown_prior: 0.1,
            behavior_table: false,
            area_link_m: 3.0,
            carried_weight: 0.5,
            room_temperature: 0.05,
            satisfy_threshold: 0.3,
            llm_base_url: "http://127.0.0.1:8000/v1".into(),
            llm_model: "deepseek-chat".into(),
            llm_api_key_env: "CMAR_LLM_API_KEY".into(),
            llm_timeout_s: 30.0,
            llm_retries: 3,
            llm_backoff_ms: 500,
            llm_reask: 2,
            llm_temperature: 0.0,
            llm_max_tokens: 1024,
            replay: "off".into(),
            replay_dir: ".cache/llm-replay".into(),
            gateway_name: "deepseek".into(),
            gateway_deadline_ms: 8000,
            round_trip_s: 0.0,
        }
    }
}

impl Default for RobotParams {
    fn default() -> Self {
        Self { id: "fetch".into() }
    }
}

impl Default for SimParams {
    fn default() -> Self {
        Self {
            dt: 0.1,
            max_ticks: 20_000,
        }
    }
}

impl Default for CameraParams {
    fn default() -> Self {
        Self {
            width: 160,
            height: 120,
            hfov_deg: 58.0,
            max_depth: 5.0,
            render_every_m: 0.25,
            render_every_deg: 10.0,
            render_every_s: 0.0,
            seen_min_pixels: 3,
            seen_max_depth: 5.0,
            height_m: 1.06,
            tilt_deg: 20.0,
            forward_m: 0.0,
        }
    }
}

impl Default for FetchParams {
    fn default() -> Self {
        Self {
            radius: 0.30,
            max_linear: 1.0,
            max_angular: 1.5,
            accel_linear: 0.35,
            accel_angular: 0.8,
            reach: 0.8,
            head_speed: 1.57,
            torso_speed: 0.1,
        }
    }
}

impl Default for MapParams {
    fn default() -> Self {
        Self {
            resolution: 0.05,
            inflation: 0.05,
            obstacle_min_z: 0.05,
            obstacle_max_z: 1.2,
            segmentation: RoomSegmentation::Doors,
            graph_every_frames: 4,
        }
    }
}

impl Default for PlannerParams {
    fn default() -> Self {
        Self {
            step_limit: 50,
            max_consecutive_failures: 3,
            seed: 0,
        }
    }
}

impl Default for CmarParams {
    fn default() -> Self {
        Self {
            sigma: 5.0,
            alpha: 0.4,
            beta: 0.4,
            gamma: 0.2,
            open_layout_containers: 5,
        }
    }
}

impl Params {
    /// Parses TOML text; `file` names the source in errors.
    pub fn from_toml(text: &str, file: &str) -> Result<Self, ParamsError> {
        let params: Params = toml::from_str(text).map_err(|e| ParamsError {
            file: file.to_string(),
            reason: e.to_string().trim_end().to_string(),
        })?;
        params.validate().map_err(|reason| ParamsError {
            file: file.to_string(),
            reason,
        })?;
        Ok(params)
    }

    pub fn load(path: &Path) -> Result<Self, ParamsError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ParamsError {
            file: file.clone(),
            reason: e.to_string(),
        })?;
        Self::from_toml(&text, &file)
    }

    /// Range checks that serde cannot express; the error names the field.
    pub fn validate(&self) -> Result<(), String> {
        let positive = [
            ("sim.dt", self.sim.dt),
            ("camera.hfov_deg", self.camera.hfov_deg),
            ("camera.max_depth", self.camera.max_depth),
            ("camera.render_every_m", self.camera.render_every_m),
            ("camera.render_every_deg", self.camera.render_every_deg),
            ("camera.height_m", self.camera.height_m),
            ("fetch.radius", self.fetch.radius),
            ("fetch.max_linear", self.fetch.max_linear),
            ("fetch.max_angular", self.fetch.max_angular),
            ("fetch.accel_linear", self.fetch.accel_linear),
            ("fetch.accel_angular", self.fetch.accel_angular),
            ("fetch.reach", self.fetch.reach),
            ("fetch.head_speed", self.fetch.head_speed),
            ("fetch.torso_speed", self.fetch.torso_speed),
            ("inspection.look_timeout_s", self.inspection.look_timeout_s),
            ("map.resolution", self.map.resolution),
            ("cmar.sigma", self.cmar.sigma),
        ];
        for (field, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{field}: must be a positive number, got {v}"));
            }
        }
        let up = self.inspection.look_up_deg;
        let max_up = -cmar_msgs::HEAD_TILT_MIN.to_degrees();
        if !(up.is_finite() && (0.0..=max_up).contains(&up)) {
            return Err(format!(
                "inspection.look_up_deg: must be 0 (off) up to the head's {max_up:.1}, got {up}"
            ));
        }
        let tilt = self.camera.tilt_deg;
        let (lo, hi) = (
            cmar_msgs::HEAD_TILT_MIN.to_degrees(),
            cmar_msgs::HEAD_TILT_MAX.to_degrees(),
        );
        if !(tilt.is_finite() && (lo..=hi).contains(&tilt)) {
            return Err(format!(
                "camera.tilt_deg: must be within the head's range {lo:.1}..={hi:.1}, got {tilt}"
            ));
        }
        let every_s = self.camera.render_every_s;
        if !(every_s.is_finite() && every_s >= 0.0) {
            return Err(format!(
                "camera.render_every_s: must be 0 (off) or a positive number, got {every_s}"
            ));
        }
        for (field, v, limit) in [
            (
                "fetch.max_linear",
                self.fetch.max_linear,
                cmar_msgs::validate::MAX_LINEAR_SPEED,
            ),
            (
                "fetch.max_angular",
                self.fetch.max_angular,
                cmar_msgs::validate::MAX_ANGULAR_SPEED,
            ),
        ] {
            if v > limit {
                return Err(format!(
                    "{field}: {v} is over the Fetch base's limit of {limit}"
                ));
            }
        }
        if self.camera.width == 0 || self.camera.height == 0 {
            return Err("camera.width, camera.height: must be at least 1 pixel".into());
        }
        if self.camera.hfov_deg >= 180.0 {
            return Err(format!(
                "camera.hfov_deg: must be below 180, got {}",
                self.camera.hfov_deg
            ));
        }
        for (field, v) in [
            ("cmar.alpha", self.cmar.alpha),
            ("cmar.beta", self.cmar.beta),
            ("cmar.gamma", self.cmar.gamma),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(format!("{field}: must lie in [0, 1], got {v}"));
            }
        }
        if self.planner.step_limit == 0 {
            return Err("planner.step_limit: must be at least 1".into());
        }
        self.validate_commonsense()?;
        cmar_msgs::Keys::new(&self.robot.id).map_err(|e| format!("robot.id: {e}"))?;
        Ok(())
    }
}

impl Params {
    fn validate_commonsense(&self) -> Result<(), String> {
        let c = &self.commonsense;
        if !["embedded", "openai", "gateway"].contains(&c.backend.as_str()) {
            return Err(format!(
                "commonsense.backend: must be embedded, openai or gateway, got {:?}",
                c.backend
            ));
        }
        if !["off", "record", "replay", "auto"].contains(&c.replay.as_str()) {
            return Err(format!(
                "commonsense.replay: must be off, record, replay or auto, got {:?}",
                c.replay
            ));
        }
        for (field, v) in [
            ("commonsense.table_weight", c.table_weight),
            ("commonsense.context_weight", c.context_weight),
            ("commonsense.member_weight", c.member_weight),
            ("commonsense.room_weight", c.room_weight),
            ("commonsense.frontier_weight", c.frontier_weight),
            ("commonsense.label_weight", c.label_weight),
            ("commonsense.object_weight", c.object_weight),
            ("commonsense.unknown_prior", c.unknown_prior),
            ("commonsense.carried_weight", c.carried_weight),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(format!("{field}: must lie in [0, 1], got {v}"));
            }
        }
        for (field, v) in [
            ("commonsense.knn_temperature", c.knn_temperature),
            ("commonsense.room_temperature", c.room_temperature),
            ("commonsense.area_link_m", c.area_link_m),
            ("commonsense.llm_timeout_s", c.llm_timeout_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{field}: must be a positive number, got {v}"));
            }
        }
        if c.knn == 0 {
            return Err("commonsense.knn: must be at least 1".into());
        }
        if !(c.round_trip_s.is_finite() && (0.0..=60.0).contains(&c.round_trip_s)) {
            return Err(format!(
                "commonsense.round_trip_s: must lie in [0, 60] seconds, got {}",
                c.round_trip_s
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_papers() {
        let p = Params::from_toml("", "cmar.toml").unwrap();
        assert_eq!(p.cmar.sigma, 5.0);
        assert_eq!((p.cmar.alpha, p.cmar.beta, p.cmar.gamma), (0.4, 0.4, 0.2));
    }

    #[test]
    fn commonsense_section_parses_and_is_checked() {
        let p =
            Params::from_toml("[commonsense]\nbackend = \"openai\"\nknn = 3\n", "x.toml").unwrap();
        assert_eq!(
            (p.commonsense.backend.as_str(), p.commonsense.knn),
            ("openai", 3)
        );
        assert_eq!(p.commonsense.table_weight, 0.7);
        let e = Params::from_toml("[commonsense]\nbackend = \"oracle\"\n", "x.toml").unwrap_err();
        assert!(e.to_string().contains("commonsense.backend"), "{e}");
        let e = Params::from_toml("[commonsense]\nreplay = \"maybe\"\n", "x.toml").unwrap_err();
        assert!(e.to_string().contains("commonsense.replay"), "{e}");
        let e = Params::from_toml("[commonsense]\nround_trip_s = -1.5\n", "x.toml").unwrap_err();
        assert!(e.to_string().contains("commonsense.round_trip_s"), "{e}");
        let e = Params::from_toml("[commonsense]\ntable_weight = 2.0\n", "x.toml").unwrap_err();
        assert!(e.to_string().contains("commonsense.table_weight"), "{e}");
    }

    #[test]
    fn errors_name_file_and_field() {
        let e = Params::from_toml("[cmar]\nsigma = \"far\"\n", "x.toml").unwrap_err();
        assert!(e.to_string().starts_with("x.toml:"), "{e}");
        assert!(e.to_string().contains("sigma"), "{e}");
        let e = Params::from_toml("[cmar]\nsigmaa = 1.0\n", "x.toml").unwrap_err();
        assert!(e.to_string().contains("sigmaa"), "{e}");
        let e = Params::from_toml("[map]\nresolution = -1.0\n", "x.toml").unwrap_err();
        assert!(e.to_string().contains("map.resolution"), "{e}");
    }

    #[test]
    fn head_and_inspection_fields_are_checked_against_the_joints() {
        let p = Params::from_toml("[inspection]\nlook_up_deg = 20.0\n", "x.toml").unwrap();
        assert_eq!(p.inspection.look_up_deg, 20.0);
        for (text, field) in [
            (
                "[inspection]\nlook_up_deg = 60.0\n",
                "inspection.look_up_deg",
            ),
            (
                "[inspection]\nlook_up_deg = -5.0\n",
                "inspection.look_up_deg",
            ),
            (
                "[inspection]\nlook_timeout_s = 0.0\n",
                "inspection.look_timeout_s",
            ),
            ("[camera]\ntilt_deg = 90.0\n", "camera.tilt_deg"),
            ("[fetch]\nhead_speed = -1.0\n", "fetch.head_speed"),
            ("[fetch]\ntorso_speed = 0.0\n", "fetch.torso_speed"),
            ("[inspection]\nlook_down = 1.0\n", "look_down"),
        ] {
            let e = Params::from_toml(text, "x.toml").unwrap_err().to_string();
            assert!(e.contains(field), "{text:?}: {e}");
        }
    }
}
