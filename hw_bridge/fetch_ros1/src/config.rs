//! The topic map: which ROS topics, frames and rates the bridge uses, and the base limits
//! it enforces, from `config/robots/fetch-ros1.toml`. The defaults are the Fetch's own
//! launch files (fetch_bringup, robot_controllers). Every field is optional; an unknown
//! field or a bad value is refused naming the field.

use std::path::Path;

use serde::{Deserialize, Serialize};

/// Hardware caps of the Fetch base (fetch_navigation, robot_controllers): no config may
/// ask the bridge to let more through.
pub const FETCH_MAX_LINEAR: f64 = 1.0;
pub const FETCH_MAX_ANGULAR: f64 = 1.5;
pub const FETCH_MAX_ACCEL_LINEAR: f64 = 0.75;
pub const FETCH_MAX_ACCEL_ANGULAR: f64 = 1.5;
/// The Fetch base controller ignores a command older than this (diff_drive_base.cpp).
pub const CONTROLLER_TIMEOUT_S: f64 = 0.25;

#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{file}: {reason}")]
    Parse { file: String, reason: String },
    #[error("{file}: `{field}` {problem}")]
    Invalid {
        file: String,
        field: &'static str,
        problem: String,
    },
}

#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FetchRos1Config {
    pub ros: RosSection,
    pub camera: CameraSection,
    pub pose: PoseSection,
    pub base: BaseSection,
    pub open: OpenSection,
    pub head: HeadSection,
    pub safety: SafetySection,
}

/// `[ros]`: how the bridge joins the ROS graph.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RosSection {
    /// The master's XML-RPC URI (`--ros-master` overrides it).
    pub master: String,
    /// The bridge's ROS node name.
    pub node_name: String,
}

impl Default for RosSection {
    fn default() -> Self {
        Self {
            master: "http://localhost:11311".into(),
            node_name: "cmar_bridge".into(),
        }
    }
}

/// Which depth stream feeds the camera frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CameraStream {
    /// `depth_registered` at the RGB image's 640 x 480.
    Full,
    /// `depth_downsample` at 160 x 120; RGB is box-filtered to that size.
    Downsampled,
}

/// `[camera]`: the head camera (openni2, `camera:=head_camera`, depth registration on).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraSection {
    pub stream: CameraStream,
    pub rgb: String,
    pub rgb_info: String,
    pub depth: String,
    pub depth_downsampled: String,
    pub depth_downsampled_info: String,
    /// The optical frame of the RGB image (x right, y down, z forward).
    pub optical_frame: String,
    /// Nominal frame rate (Hz), for the benchmark and the staleness message.
    pub rate_hz: f64,
    /// RGB and depth whose stamps differ by at most this much are one frame (seconds).
    pub pair_slop_s: f64,
}

impl Default for CameraSection {
    fn default() -> Self {
        Self {
            stream: CameraStream::Full,
            rgb: "/head_camera/rgb/image_raw".into(),
            rgb_info: "/head_camera/rgb/camera_info".into(),
            depth: "/head_camera/depth_registered/image_raw".into(),
            depth_downsampled: "/head_camera/depth_downsample/image_raw".into(),
            depth_downsampled_info: "/head_camera/depth_downsample/camera_info".into(),
            optical_frame: "head_camera_rgb_optical_frame".into(),
            rate_hz: 15.0,
            pair_slop_s: 0.02,
        }
    }
}

/// Where the robot's pose in the map comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PoseSource {
    /// `/odom`, composed with `map -> odom` from tf when AMCL publishes it.
    Odom,
    /// `map -> base_link` from tf alone.
    Tf,
}

/// `[pose]`: odometry and the transform tree.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PoseSection {
    pub source: PoseSource,
    pub odom: String,
    pub tf: String,
    pub tf_static: String,
    pub map_frame: String,
    pub odom_frame: String,
    pub base_frame: String,
}

impl Default for PoseSection {
    fn default() -> Self {
        Self {
            source: PoseSource::Odom,
            odom: "/odom".into(),
            tf: "/tf".into(),
            tf_static: "/tf_static".into(),
            map_frame: "map".into(),
            odom_frame: "odom".into(),
            base_frame: "base_link".into(),
        }
    }
}

/// `[base]`: the velocity command and the limits the bridge enforces on it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BaseSection {
    pub cmd_vel: String,
    /// The command is re-sent at this rate while moving (Hz, at least 10).
    pub rate_hz: f64,
    pub max_linear: f64,
    pub max_angular: f64,
    pub accel_linear: f64,
    pub accel_angular: f64,
}

impl Default for BaseSection {
    fn default() -> Self {
        Self {
            cmd_vel: "/cmd_vel".into(),
            rate_hz: 20.0,
            max_linear: FETCH_MAX_LINEAR,
            max_angular: FETCH_MAX_ANGULAR,
            accel_linear: FETCH_MAX_ACCEL_LINEAR,
            accel_angular: 0.8,
        }
    }
}

/// `[open]`: the lab's open-container skill, a ROS action (cmar_msgs/OpenContainer).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OpenSection {
    /// The action's namespace: its goal, cancel, status, feedback and result topics.
    pub action: String,
    /// A goal without a result after this long is cancelled and reported failed (seconds).
    pub timeout_s: f64,
}

impl Default for OpenSection {
    fn default() -> Self {
        Self {
            action: "/cmar/open_container".into(),
            timeout_s: 60.0,
        }
    }
}

/// The Fetch's head turns at most this fast (fetch.urdf's velocity limit, rad/s).
pub const FETCH_MAX_HEAD_VELOCITY: f64 = 1.57;
/// The torso lifts at most this fast (m/s).
pub const FETCH_MAX_TORSO_SPEED: f64 = 0.1;

/// `[head]`: the head and torso controllers (robot_controllers) and `/joint_states`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HeadSection {
    /// The head's control_msgs/PointHead action.
    pub point_head: String,
    /// The torso's control_msgs/FollowJointTrajectory action.
    pub torso: String,
    pub joint_states: String,
    pub pan_joint: String,
    pub tilt_joint: String,
    pub torso_joint: String,
    /// The frame whose x axis PointHead aims (the Fetch's controller aims the tilt link).
    pub pointing_frame: String,
    /// How far along the commanded direction the aimed-at point lies (m).
    pub look_distance_m: f64,
    /// PointHead's `max_velocity` (rad/s).
    pub max_velocity: f64,
    /// The torso trajectory's speed (m/s): its duration is the lift over this.
    pub torso_speed: f64,
    /// Joint states go to cmar at most this often (Hz).
    pub joint_states_rate_hz: f64,
    /// A head or torso goal without a result after this long is cancelled (seconds).
    pub timeout_s: f64,
}

impl Default for HeadSection {
    fn default() -> Self {
        Self {
            point_head: "/head_controller/point_head".into(),
            torso: "/torso_controller/follow_joint_trajectory".into(),
            joint_states: "/joint_states".into(),
            pan_joint: "head_pan_joint".into(),
            tilt_joint: "head_tilt_joint".into(),
            torso_joint: "torso_lift_joint".into(),
            pointing_frame: "head_tilt_link".into(),
            look_distance_m: 2.0,
            max_velocity: 1.0,
            torso_speed: FETCH_MAX_TORSO_SPEED,
            joint_states_rate_hz: 20.0,
            timeout_s: 10.0,
        }
    }
}

/// `[safety]`: when the bridge stops the base by itself.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetySection {
    /// No command from actuation for this long: a zero Twist, then silence (seconds).
    pub command_timeout_s: f64,
    /// A camera or odometry stream older than this stops motion (seconds).
    pub sensor_timeout_s: f64,
}

impl Default for SafetySection {
    fn default() -> Self {
        Self {
            command_timeout_s: CONTROLLER_TIMEOUT_S,
            sensor_timeout_s: 1.0,
        }
    }
}

impl FetchRos1Config {
    /// Reads and checks a topic-map file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError::Parse {
            file: file.clone(),
            reason: e.to_string(),
        })?;
        Self::from_toml(&text, &file)
    }

    /// Parses and checks a topic map; `file` names it in errors.
    pub fn from_toml(text: &str, file: &str) -> Result<Self, ConfigError> {
        let config: Self = toml::from_str(text).map_err(|e| ConfigError::Parse {
            file: file.to_string(),
            reason: e.to_string().trim_end().to_string(),
        })?;
        config.check(file)?;
        Ok(config)
    }

    /// The depth topic and its camera_info for the configured stream.
    pub fn depth_topics(&self) -> (&str, Option<&str>) {
        match self.camera.stream {
            CameraStream::Full => (&self.camera.depth, None),
            CameraStream::Downsampled => (
                &self.camera.depth_downsampled,
                Some(&self.camera.depth_downsampled_info),
            ),
        }
    }

    fn check(&self, file: &str) -> Result<(), ConfigError> {
        let bad = |field: &'static str, problem: String| ConfigError::Invalid {
            file: file.to_string(),
            field,
            problem,
        };
        if !self.ros.master.starts_with("http://") {
            return Err(bad(
                "ros.master",
                format!("must be an http:// URI, got {:?}", self.ros.master),
            ));
        }
        if !is_ros_name(&self.ros.node_name) {
            return Err(bad(
                "ros.node_name",
                format!(
                    "must be a plain ROS name (letters, digits, `_`), got {:?}",
                    self.ros.node_name
                ),
            ));
        }
        let topics: [(&'static str, &str); 14] = [
            ("camera.rgb", &self.camera.rgb),
            ("camera.rgb_info", &self.camera.rgb_info),
            ("camera.depth", &self.camera.depth),
            ("camera.depth_downsampled", &self.camera.depth_downsampled),
            (
                "camera.depth_downsampled_info",
                &self.camera.depth_downsampled_info,
            ),
            ("pose.odom", &self.pose.odom),
            ("pose.tf", &self.pose.tf),
            ("pose.tf_static", &self.pose.tf_static),
            ("base.cmd_vel", &self.base.cmd_vel),
            ("open.action", &self.open.action),
            ("head.point_head", &self.head.point_head),
            ("head.torso", &self.head.torso),
            ("head.joint_states", &self.head.joint_states),
            (
                "camera.optical_frame",
                &format!("/{}", self.camera.optical_frame),
            ),
        ];
        for (field, topic) in topics {
            if !is_topic(topic) {
                return Err(bad(
                    field,
                    format!("must be a global ROS name like /a/b, got {topic:?}"),
                ));
            }
        }
        for (field, frame) in [
            ("pose.map_frame", &self.pose.map_frame),
            ("pose.odom_frame", &self.pose.odom_frame),
            ("pose.base_frame", &self.pose.base_frame),
            ("head.pan_joint", &self.head.pan_joint),
            ("head.tilt_joint", &self.head.tilt_joint),
            ("head.torso_joint", &self.head.torso_joint),
            ("head.pointing_frame", &self.head.pointing_frame),
        ] {
            if !is_ros_name(frame) {
                return Err(bad(field, format!("must be a frame id, got {frame:?}")));
            }
        }
        positive(self.camera.rate_hz, "camera.rate_hz", &bad)?;
        if !(self.camera.pair_slop_s >= 0.0 && self.camera.pair_slop_s < 1.0 / self.camera.rate_hz)
        {
            return Err(bad(
                "camera.pair_slop_s",
                format!(
                    "must be at least 0 and shorter than one frame ({:.3} s), got {}",
                    1.0 / self.camera.rate_hz,
                    self.camera.pair_slop_s
                ),
            ));
        }
        if !(self.base.rate_hz.is_finite() && self.base.rate_hz >= 10.0) {
            return Err(bad(
                "base.rate_hz",
                format!(
                    "must be at least 10 Hz (the base drops a command older than {CONTROLLER_TIMEOUT_S} s), got {}",
                    self.base.rate_hz
                ),
            ));
        }
        capped(
            self.base.max_linear,
            FETCH_MAX_LINEAR,
            "base.max_linear",
            &bad,
        )?;
        capped(
            self.base.max_angular,
            FETCH_MAX_ANGULAR,
            "base.max_angular",
            &bad,
        )?;
        capped(
            self.base.accel_linear,
            FETCH_MAX_ACCEL_LINEAR,
            "base.accel_linear",
            &bad,
        )?;
        capped(
            self.base.accel_angular,
            FETCH_MAX_ACCEL_ANGULAR,
            "base.accel_angular",
            &bad,
        )?;
        positive(self.open.timeout_s, "open.timeout_s", &bad)?;
        capped(
            self.head.max_velocity,
            FETCH_MAX_HEAD_VELOCITY,
            "head.max_velocity",
            &bad,
        )?;
        capped(
            self.head.torso_speed,
            FETCH_MAX_TORSO_SPEED,
            "head.torso_speed",
            &bad,
        )?;
        if !(self.head.look_distance_m.is_finite()
            && (0.5..=10.0).contains(&self.head.look_distance_m))
        {
            return Err(bad(
                "head.look_distance_m",
                format!(
                    "must be in [0.5, 10] m (beyond the head's offsets, within the room), got {}",
                    self.head.look_distance_m
                ),
            ));
        }
        positive(
            self.head.joint_states_rate_hz,
            "head.joint_states_rate_hz",
            &bad,
        )?;
        positive(self.head.timeout_s, "head.timeout_s", &bad)?;
        if !(self.safety.command_timeout_s > 0.0
            && self.safety.command_timeout_s <= CONTROLLER_TIMEOUT_S)
        {
            return Err(bad(
                "safety.command_timeout_s",
                format!(
                    "must be in (0, {CONTROLLER_TIMEOUT_S}] s, got {}",
                    self.safety.command_timeout_s
                ),
            ));
        }
        if !(self.safety.sensor_timeout_s > 0.0 && self.safety.sensor_timeout_s <= 5.0) {
            return Err(bad(
                "safety.sensor_timeout_s",
                format!("must be in (0, 5] s, got {}", self.safety.sensor_timeout_s),
            ));
        }
        Ok(())
    }
}

fn positive(
    v: f64,
    field: &'static str,
    bad: &dyn Fn(&'static str, String) -> ConfigError,
) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(bad(field, format!("must be a positive number, got {v}")))
    }
}

fn capped(
    v: f64,
    cap: f64,
    field: &'static str,
    bad: &dyn Fn(&'static str, String) -> ConfigError,
) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 && v <= cap {
        Ok(())
    } else {
        Err(bad(
            field,
            format!("must be in (0, {cap}] (the Fetch's limit), got {v}"),
        ))
    }
}

fn is_ros_name(s: &str) -> bool {
    !s.is_empty()
        && s.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
        && !s.starts_with(|c: char| c.is_ascii_digit())
}

fn is_topic(s: &str) -> bool {
    s.len() > 1 && s.starts_with('/') && !s.ends_with('/') && s[1..].split('/').all(is_ros_name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_fetch_launch_files() {
        let c = FetchRos1Config::from_toml("", "empty.toml").unwrap();
        assert_eq!(c.camera.rgb, "/head_camera/rgb/image_raw");
        assert_eq!(
            c.depth_topics().0,
            "/head_camera/depth_registered/image_raw"
        );
        assert_eq!(c.base.cmd_vel, "/cmd_vel");
        assert_eq!(c.safety.command_timeout_s, 0.25);
    }

    #[test]
    fn the_shipped_file_loads() {
        let path =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/robots/fetch-ros1.toml");
        let c = FetchRos1Config::load(&path).unwrap();
        assert_eq!(c, FetchRos1Config::default());
    }

    #[test]
    fn unknown_fields_are_refused_by_name() {
        let e = FetchRos1Config::from_toml("[base]\ncmd_vell = \"/x\"\n", "t.toml").unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains("t.toml") && msg.contains("cmd_vell"), "{msg}");
        let e = FetchRos1Config::from_toml("[basee]\n", "t.toml").unwrap_err();
        assert!(e.to_string().contains("basee"), "{e}");
    }

    #[test]
    fn bad_values_name_the_field() {
        let cases = [
            ("[base]\nmax_linear = 2.0\n", "base.max_linear"),
            ("[base]\naccel_linear = -1\n", "base.accel_linear"),
            ("[base]\nrate_hz = 4.0\n", "base.rate_hz"),
            ("[base]\ncmd_vel = \"cmd_vel\"\n", "base.cmd_vel"),
            ("[camera]\nrgb = \"/a//b\"\n", "camera.rgb"),
            ("[camera]\npair_slop_s = 0.5\n", "camera.pair_slop_s"),
            ("[camera]\nrate_hz = nan\n", "camera.rate_hz"),
            (
                "[safety]\ncommand_timeout_s = 0.5\n",
                "safety.command_timeout_s",
            ),
            ("[ros]\nmaster = \"localhost:11311\"\n", "ros.master"),
            ("[pose]\nmap_frame = \"map frame\"\n", "pose.map_frame"),
            ("[open]\ntimeout_s = 0\n", "open.timeout_s"),
            ("[head]\nmax_velocity = 3.0\n", "head.max_velocity"),
            ("[head]\ntorso_speed = 0.5\n", "head.torso_speed"),
            ("[head]\nlook_distance_m = 0.1\n", "head.look_distance_m"),
            ("[head]\npoint_head = \"point_head\"\n", "head.point_head"),
            ("[head]\ntilt_joint = \"head tilt\"\n", "head.tilt_joint"),
            ("[head]\ntimeout_s = -1\n", "head.timeout_s"),
        ];
        for (text, field) in cases {
            let e = FetchRos1Config::from_toml(text, "t.toml").unwrap_err();
            let msg = e.to_string();
            assert!(msg.contains(&format!("`{field}`")), "{text:?}: {msg}");
        }
        let e = FetchRos1Config::from_toml("[pose]\nsource = \"gps\"\n", "t.toml").unwrap_err();
        assert!(e.to_string().contains("gps"), "{e}");
    }
}
