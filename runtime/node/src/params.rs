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
    /// ... or this much rotation (degrees).
    pub render_every_deg: f64,
    /// An instance is seen with at least this many pixels ...
    pub seen_min_pixels: u32,
    /// ... within this depth (metres).
    pub seen_max_depth: f64,
    /// Head camera height above the floor with the torso down (metres).
    pub height_m: f64,
    /// Downward tilt of the head camera (degrees).
    pub tilt_deg: f64,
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
            seen_min_pixels: 50,
            seen_max_depth: 5.0,
            height_m: 1.06,
            tilt_deg: 20.0,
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
        }
    }
}

impl Default for MapParams {
    fn default() -> Self {
        Self {
            resolution: 0.05,
            inflation: 0.10,
            obstacle_min_z: 0.05,
            obstacle_max_z: 1.2,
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
            ("map.resolution", self.map.resolution),
            ("cmar.sigma", self.cmar.sigma),
        ];
        for (field, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{field}: must be a positive number, got {v}"));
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
        cmar_msgs::Keys::new(&self.robot.id).map_err(|e| format!("robot.id: {e}"))?;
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
    fn errors_name_file_and_field() {
        let e = Params::from_toml("[cmar]\nsigma = \"far\"\n", "x.toml").unwrap_err();
        assert!(e.to_string().starts_with("x.toml:"), "{e}");
        assert!(e.to_string().contains("sigma"), "{e}");
        let e = Params::from_toml("[cmar]\nsigmaa = 1.0\n", "x.toml").unwrap_err();
        assert!(e.to_string().contains("sigmaa"), "{e}");
        let e = Params::from_toml("[map]\nresolution = -1.0\n", "x.toml").unwrap_err();
        assert!(e.to_string().contains("map.resolution"), "{e}");
    }
}
