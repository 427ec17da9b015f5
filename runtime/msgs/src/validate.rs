//! The invariants a decoded message must hold before any node sees it: what the wire
//! layout alone cannot promise. A payload can decode cleanly and still carry a NaN pose,
//! an image whose buffers disagree with its size, or a velocity no Fetch can drive; each
//! is refused here, naming the field and the problem, so no node has to guard against it.

use crate::geometry::{Aabb3, Pose2, Pose3};
use crate::msg::Msg;
use crate::types::*;

/// The Fetch base's hardware limits (REFERENCE §3): a `CmdVel` beyond them is refused.
pub const MAX_LINEAR_SPEED: f64 = 1.0;
pub const MAX_ANGULAR_SPEED: f64 = 1.5;
/// The largest image side any camera of the contract sends (a 4K sensor fits).
pub const MAX_IMAGE_SIDE: u32 = 8192;
/// The largest BEV side in cells (at 5 cm, 1.6 km).
pub const MAX_MAP_SIDE: u32 = 32_768;

/// Checks every invariant of `msg`; the error names the first field that breaks one.
pub fn check(msg: &Msg) -> Result<(), String> {
    match msg {
        Msg::CameraFrame(f) => camera_frame(f),
        Msg::Odometry(o) => odometry(o),
        Msg::ContainerView(v) => container_view(v),
        Msg::ObjectObservations(o) => observations(o),
        Msg::BevMap(m) => bev_map(m),
        Msg::MapTopology(t) => topology(t),
        Msg::PathRequest(r) => path_request(r),
        Msg::PathReply(r) => path_reply(r),
        Msg::ActuationGoal(g) => goal(g),
        Msg::CmdVel(c) => cmd_vel(c),
        Msg::ActuationStatus(s) => finite_non_negative("driven", s.driven),
        Msg::GroundTruth(g) => ground_truth(g),
        Msg::Safety(s) => stamp(s.stamp),
        Msg::Detections(d) => detections(d),
        Msg::HeadCommand(h) => head_command(h),
        Msg::JointState(j) => {
            stamp(j.stamp)?;
            all_finite("joints", &[j.pan, j.tilt, j.torso])
        }
        Msg::NodeMemory(m) if m.node.is_empty() => Err("node is empty".into()),
        Msg::NodeMemory(_) => Ok(()),
        Msg::PlanDecision(_)
        | Msg::SceneGraph(_)
        | Msg::Articulate(_)
        | Msg::TaskRequest(_)
        | Msg::TaskStatus(_)
        | Msg::SimControl(_)
        | Msg::SimReply(_)
        | Msg::Blob(_)
        | Msg::TickDone(_) => Ok(()),
    }
}

fn finite(what: &str, v: f64) -> Result<(), String> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(format!("{what} is {v}, not a finite number"))
    }
}

fn finite_non_negative(what: &str, v: f64) -> Result<(), String> {
    finite(what, v)?;
    if v < 0.0 {
        return Err(format!("{what} is {v}, below zero"));
    }
    Ok(())
}

fn all_finite(what: &str, vs: &[f64]) -> Result<(), String> {
    for (i, v) in vs.iter().enumerate() {
        finite(&format!("{what}[{i}]"), *v)?;
    }
    Ok(())
}

/// A stamp is seconds of the run; memory stamps are negative (`MEMORY_STAMP`).
fn stamp(v: f64) -> Result<(), String> {
    finite("stamp", v)
}

fn pose2(what: &str, p: &Pose2) -> Result<(), String> {
    all_finite(what, &[p.x, p.y, p.yaw])
}

fn pose3(what: &str, p: &Pose3) -> Result<(), String> {
    all_finite(&format!("{what}.translation"), &p.translation)?;
    all_finite(&format!("{what}.rotation"), &p.rotation)?;
    let norm = p.rotation.iter().map(|q| q * q).sum::<f64>().sqrt();
    if (norm - 1.0).abs() > 1e-3 {
        return Err(format!(
            "{what}.rotation has norm {norm}, not a unit quaternion"
        ));
    }
    Ok(())
}

/// Boxes may be empty (`Aabb3::empty`, min above max) but never NaN or infinite.
fn aabb(what: &str, b: &Aabb3) -> Result<(), String> {
    all_finite(&format!("{what}.min"), &b.min)?;
    all_finite(&format!("{what}.max"), &b.max)
}

fn point(what: &str, p: &[f64; 2]) -> Result<(), String> {
    all_finite(what, p)
}

fn image_size(width: u32, height: u32) -> Result<(), String> {
    if width == 0 || height == 0 || width > MAX_IMAGE_SIDE || height > MAX_IMAGE_SIDE {
        return Err(format!(
            "image size {width}x{height} outside 1..={MAX_IMAGE_SIDE}"
        ));
    }
    Ok(())
}

fn detections(d: &Detections) -> Result<(), String> {
    stamp(d.stamp)?;
    image_size(d.width, d.height)?;
    d.check_shape()?;
    let mut ids: Vec<u32> = Vec::with_capacity(d.detections.len());
    for (i, det) in d.detections.iter().enumerate() {
        if det.id == 0 {
            return Err(format!("detections[{i}].id is 0, which marks no detection"));
        }
        if !(det.score.is_finite() && (0.0..=1.0).contains(&det.score)) {
            return Err(format!(
                "detections[{i}].score is {}, not in 0..=1",
                det.score
            ));
        }
        let [u0, v0, u1, v1] = det.bbox;
        if u0 >= u1 || v0 >= v1 || u1 > d.width || v1 > d.height {
            return Err(format!(
                "detections[{i}].bbox {:?} is empty or outside the {}x{} image",
                det.bbox, d.width, d.height
            ));
        }
        ids.push(det.id);
    }
    ids.sort_unstable();
    if let Some(w) = ids.windows(2).find(|w| w[0] == w[1]) {
        return Err(format!("detection id {} appears twice", w[0]));
    }
    Ok(())
}

fn camera_frame(f: &CameraFrame) -> Result<(), String> {
    stamp(f.stamp)?;
    let k = &f.intrinsics;
    image_size(k.width, k.height)?;
    all_finite("intrinsics", &[k.fx, k.fy, k.cx, k.cy])?;
    if k.fx <= 0.0 || k.fy <= 0.0 {
        return Err(format!(
            "focal lengths {} and {} must be positive",
            k.fx, k.fy
        ));
    }
    pose3("camera_pose", &f.camera_pose)?;
    f.check_shape()?;
    if let Some((i, d)) = f
        .depth
        .iter()
        .enumerate()
        .find(|(_, d)| !d.is_finite() || *d < 0.0)
    {
        return Err(format!(
            "depth[{i}] is {d}, not a distance (0 means no hit)"
        ));
    }
    Ok(())
}

fn odometry(o: &Odometry) -> Result<(), String> {
    stamp(o.stamp)?;
    pose2("pose", &o.pose)?;
    finite("linear", o.linear)?;
    finite("angular", o.angular)
}

fn container_view(v: &ContainerView) -> Result<(), String> {
    stamp(v.stamp)?;
    for (i, o) in v.objects.iter().enumerate() {
        aabb(&format!("objects[{i}].bbox"), &o.bbox)?;
    }
    Ok(())
}

fn observations(o: &ObjectObservations) -> Result<(), String> {
    stamp(o.stamp)?;
    pose2("robot", &o.robot)?;
    for (i, ob) in o.objects.iter().enumerate() {
        aabb(&format!("objects[{i}].bbox"), &ob.bbox)?;
    }
    Ok(())
}

fn bev_map(m: &BevMap) -> Result<(), String> {
    stamp(m.stamp)?;
    finite("resolution", m.resolution)?;
    if m.resolution <= 0.0 {
        return Err(format!("resolution {} must be positive", m.resolution));
    }
    point("origin", &m.origin)?;
    if m.width > MAX_MAP_SIDE || m.height > MAX_MAP_SIDE {
        return Err(format!(
            "map size {}x{} over {MAX_MAP_SIDE} cells a side",
            m.width, m.height
        ));
    }
    let n = m.width as usize * m.height as usize;
    if m.cells.len() != n {
        return Err(format!(
            "cells has {} bytes, expected {}x{} = {n}",
            m.cells.len(),
            m.width,
            m.height
        ));
    }
    if let Some(i) = m.cells.iter().position(|&c| c > Cell::Occupied as u8) {
        return Err(format!(
            "cells[{i}] is {}, not a cell state (0..=2)",
            m.cells[i]
        ));
    }
    Ok(())
}

fn topology(t: &MapTopology) -> Result<(), String> {
    stamp(t.stamp)?;
    for (i, n) in t.nodes.iter().enumerate() {
        point(&format!("nodes[{i}].position"), &n.position)?;
    }
    for (i, e) in t.edges.iter().enumerate() {
        finite_non_negative(&format!("edges[{i}].length"), e.length)?;
    }
    for (i, r) in t.rooms.iter().enumerate() {
        point(&format!("rooms[{i}].centre"), &r.centre)?;
    }
    for (i, f) in t.frontiers.iter().enumerate() {
        point(&format!("frontiers[{i}].centre"), &f.centre)?;
    }
    finite_non_negative("explored_fraction", t.explored_fraction)
}

fn path_request(r: &PathRequest) -> Result<(), String> {
    point("from", &r.from)?;
    match &r.goal {
        PathGoal::Point(p) => point("goal", p),
        PathGoal::Object(_) => Ok(()),
    }
}

fn path_reply(r: &PathReply) -> Result<(), String> {
    if let Some(l) = r.length {
        finite_non_negative("length", l)?;
    }
    for (i, w) in r.waypoints.iter().enumerate() {
        point(&format!("waypoints[{i}]"), w)?;
    }
    Ok(())
}

fn goal(g: &ActuationGoal) -> Result<(), String> {
    match &g.kind {
        GoalKind::Navigate { target, tolerance } => {
            point("target", target)?;
            finite_non_negative("tolerance", *tolerance)
        }
        GoalKind::Turn { angle } => finite("angle", *angle),
        GoalKind::Reach { .. } | GoalKind::Open { .. } | GoalKind::Stop => Ok(()),
    }
}

fn cmd_vel(c: &CmdVel) -> Result<(), String> {
    finite("linear", c.linear)?;
    finite("angular", c.angular)?;
    // A hair of slack for float round-off in a controller that clamps to the limit.
    if c.linear.abs() > MAX_LINEAR_SPEED + 1e-9 {
        return Err(format!(
            "linear {} m/s over the base's {MAX_LINEAR_SPEED} m/s",
            c.linear
        ));
    }
    if c.angular.abs() > MAX_ANGULAR_SPEED + 1e-9 {
        return Err(format!(
            "angular {} rad/s over the base's {MAX_ANGULAR_SPEED} rad/s",
            c.angular
        ));
    }
    Ok(())
}

/// Targets outside the joints' ranges are refused: the sender computed them wrong, and
/// clamping them silently would point the camera somewhere it did not ask for.
fn head_command(h: &HeadCommand) -> Result<(), String> {
    all_finite("head", &[h.pan, h.tilt, h.torso])?;
    let within = |what: &str, v: f64, lo: f64, hi: f64| {
        if v < lo - 1e-9 || v > hi + 1e-9 {
            Err(format!("{what} {v} outside the joint's range {lo}..={hi}"))
        } else {
            Ok(())
        }
    };
    within("pan", h.pan, -HEAD_PAN_LIMIT, HEAD_PAN_LIMIT)?;
    within("tilt", h.tilt, HEAD_TILT_MIN, HEAD_TILT_MAX)?;
    within("torso", h.torso, 0.0, TORSO_MAX)
}

fn ground_truth(g: &GroundTruth) -> Result<(), String> {
    pose2("robot", &g.robot)?;
    finite_non_negative("distance_travelled", g.distance_travelled)?;
    if let Some(s) = g.shortest_path {
        finite_non_negative("shortest_path", s)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    fn frame(w: u32, h: u32) -> CameraFrame {
        let n = (w * h) as usize;
        CameraFrame {
            seq: 0,
            stamp: 0.0,
            intrinsics: Intrinsics::from_hfov(w, h, 1.0),
            camera_pose: Pose3::default(),
            rgb: vec![0; 3 * n].into(),
            depth: vec![1.0; n].into(),
            segmentation: vec![0; n].into(),
            labels: Vec::new(),
        }
    }

    #[test]
    fn a_well_formed_frame_passes_and_each_broken_invariant_is_named() {
        assert_eq!(check(&Msg::CameraFrame(Arc::new(frame(4, 3)))), Ok(()));
        let mut f = frame(4, 3);
        f.rgb.truncate(f.rgb.len() - 1);
        let e = check(&Msg::CameraFrame(Arc::new(f))).unwrap_err();
        assert!(e.contains("rgb has 35 bytes, expected 36"), "{e}");
        let mut f = frame(4, 3);
        f.depth.modify(|d| d[5] = f32::NAN);
        let e = check(&Msg::CameraFrame(Arc::new(f))).unwrap_err();
        assert!(e.contains("depth[5]"), "{e}");
        let mut f = frame(4, 3);
        f.camera_pose.rotation = [0.0; 4];
        let e = check(&Msg::CameraFrame(Arc::new(f))).unwrap_err();
        assert!(e.contains("unit quaternion"), "{e}");
    }

    #[test]
    fn nan_poses_and_fast_commands_are_refused() {
        let odom = Odometry {
            pose: Pose2::new(f64::NAN, 0.0, 0.0),
            ..Odometry::default()
        };
        let e = check(&Msg::Odometry(odom)).unwrap_err();
        assert!(e.contains("pose[0] is NaN"), "{e}");
        let fast = CmdVel {
            linear: 3.0,
            angular: 0.0,
        };
        let e = check(&Msg::CmdVel(fast)).unwrap_err();
        assert!(e.contains("over the base's"), "{e}");
        let ok = CmdVel {
            linear: -MAX_LINEAR_SPEED,
            angular: MAX_ANGULAR_SPEED,
        };
        assert_eq!(check(&Msg::CmdVel(ok)), Ok(()));
    }

    #[test]
    fn a_map_whose_cells_disagree_with_its_size_is_refused() {
        let m = BevMap {
            stamp: 0.0,
            resolution: 0.05,
            origin: [0.0, 0.0],
            width: 3,
            height: 2,
            cells: vec![0; 5],
        };
        let e = check(&Msg::BevMap(Arc::new(m.clone()))).unwrap_err();
        assert!(e.contains("expected 3x2 = 6"), "{e}");
        let mut bad = m;
        bad.cells = vec![0, 1, 2, 3, 0, 0];
        let e = check(&Msg::BevMap(Arc::new(bad))).unwrap_err();
        assert!(e.contains("cells[3] is 3"), "{e}");
    }
}
