//! Units and frames of the contract's number fields, for `docs/CONTRACT.md` and the
//! registry. serde-reflection sees types, not doc comments, so they are stated here once;
//! a test fails when a number field of a schema has no entry, or an entry names a field
//! that is not there, so a new field cannot reach the document undescribed.

/// `(type, field, unit and frame)`. A variant's field is `Variant.field`; a newtype
/// variant's payload is the variant's name alone.
pub const UNITS: &[(&str, &str, &str)] = &[
    ("Aabb3", "min", "metres, world frame (Z up), the lowest corner"),
    ("Aabb3", "max", "metres, world frame (Z up), the highest corner"),
    ("ActuationStatus", "driven", "metres driven since the goal started"),
    ("BevMap", "stamp", STAMP),
    ("BevMap", "resolution", "metres per cell"),
    ("BevMap", "origin", "metres, world frame: the outer corner of cell (0, 0)"),
    ("CameraFrame", "stamp", STAMP),
    ("CameraFrame", "depth", "metres along the optical axis, 0 where nothing was hit"),
    ("CmdVel", "linear", "m/s forward, base frame"),
    ("CmdVel", "angular", "rad/s about Z, counter-clockwise positive"),
    ("ContainerView", "stamp", STAMP),
    ("Detection", "score", "confidence in 0..=1"),
    ("Detections", "stamp", "the stamp of the camera frame they are of"),
    ("Frontier", "centre", "metres, world frame"),
    ("GoalKind", "Navigate.target", "metres, world frame"),
    ("GoalKind", "Navigate.tolerance", "metres from the target"),
    ("GoalKind", "Turn.angle", "radians, relative to the current heading, counter-clockwise positive"),
    ("GraphEdge", "length", "metres"),
    ("GraphNode", "position", "metres, world frame"),
    ("GroundTruth", "distance_travelled", "metres"),
    ("GroundTruth", "shortest_path", "metres, start to the nearest target"),
    ("HeadCommand", "pan", "radians, left positive (±1.57)"),
    ("HeadCommand", "tilt", "radians, down positive (−0.76…1.45)"),
    ("HeadCommand", "torso", "metres of lift above the lowest position (0…0.386)"),
    ("Intrinsics", "fx", "pixels"),
    ("Intrinsics", "fy", "pixels"),
    ("Intrinsics", "cx", "pixels from the left edge"),
    ("Intrinsics", "cy", "pixels from the top edge"),
    ("JointState", "stamp", STAMP),
    ("JointState", "pan", "radians, left positive"),
    ("JointState", "tilt", "radians, down positive"),
    ("JointState", "torso", "metres of lift above the lowest position"),
    ("MapRoom", "centre", "metres, world frame"),
    ("MapTopology", "stamp", STAMP),
    ("MapTopology", "explored_fraction", "0..=1 of the map's bounding cells"),
    ("ObjectObservations", "stamp", STAMP),
    ("Odometry", "stamp", STAMP),
    ("Odometry", "linear", "m/s forward, base frame"),
    ("Odometry", "angular", "rad/s about Z, counter-clockwise positive"),
    ("PathGoal", "Point", "metres, world frame"),
    ("PathReply", "length", "metres along the path; none when there is no path"),
    ("PathReply", "waypoints", "metres, world frame, from the start"),
    ("PathRequest", "from", "metres, world frame"),
    ("Pose2", "x", "metres, world (map) frame"),
    ("Pose2", "y", "metres, world (map) frame"),
    ("Pose2", "yaw", "radians from +x, counter-clockwise positive"),
    ("Pose3", "translation", "metres, world frame"),
    ("Pose3", "rotation", "unit quaternion [x, y, z, w], body to world; a camera's body frame is its optical frame (x right, y down, z forward)"),
    ("Safety", "stamp", "wall-clock seconds of the sender"),
];

const STAMP: &str = "seconds of the bridge's clock (sim time in the simulators)";

/// The unit and frame of `field` of `type_name`, when it has one.
pub fn unit_of(type_name: &str, field: &str) -> Option<&'static str> {
    UNITS
        .iter()
        .find(|(t, f, _)| *t == type_name && *f == field)
        .map(|(_, _, u)| *u)
}
