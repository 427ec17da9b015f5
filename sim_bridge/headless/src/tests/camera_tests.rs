use cmar_msgs::Pose2;
use cmar_node::Params;

use super::box_room;
use crate::camera::{seen_instances, Camera, Geometry};
use crate::structure::Entity;
use crate::world::World;

fn world_with(objects: &str, start: Pose2) -> World {
    let p = Params::default();
    World::new(box_room(objects), start, &p.fetch, &p.sim)
}

const BLOCK: &str = r#"[{"id": "block", "category": "block", "position": [3.5, 2.0, 1.2],
    "size": [1.0, 2.0, 2.4], "kind": "fixture"}]"#;

#[test]
fn depth_of_a_box_straight_ahead_is_exact() {
    let world = world_with(BLOCK, Pose2::new(1.0, 2.0, 0.0));
    let geo = Geometry::build(&world);
    let block = world.ids().id(Entity::Object(0));
    let mut params = Params::default().camera;
    params.tilt_deg = 0.0;
    let cam = Camera::new(&params);
    let f = cam.render(&geo, world.pose(), 0, 0.0);
    assert!(f.check_shape().is_ok());
    let (w, h) = (params.width as usize, params.height as usize);
    let centre = (h / 2) * w + w / 2;
    // The block's front face is 2 m ahead: an untilted camera sees it at depth 2 everywhere.
    assert!(
        (f.depth.get(centre).unwrap() - 2.0).abs() < 0.01,
        "depth {}",
        f.depth.get(centre).unwrap()
    );
    assert_eq!(f.segmentation.get(centre).unwrap(), block);
    assert!(f
        .labels
        .iter()
        .any(|l| l.instance == block && l.category == "block"));

    // Tilted down: depth along the optical axis follows the pinhole geometry.
    let tilted = Camera::new(&Params::default().camera);
    let f = tilted.render(&geo, world.pose(), 1, 0.0);
    let th = Params::default().camera.tilt_deg.to_radians();
    let k = f.intrinsics;
    let (u, v) = (w / 2, h / 2);
    let dy = (v as f64 + 0.5 - k.cy) / k.fy;
    let expected = 2.0 / (th.cos() - dy * th.sin());
    let got = f.depth.get(v * w + u).unwrap() as f64;
    assert!(
        (got - expected).abs() < 0.01,
        "depth {got}, expected {expected}"
    );
    assert_eq!(f.segmentation.get(v * w + u).unwrap(), block);
    // The bottom rows see the floor in front of the block.
    let floor = world.ids().id(Entity::Floor);
    assert_eq!(f.segmentation.get((h - 1) * w + w / 2).unwrap(), floor);
}

#[test]
fn camera_pose_is_the_optical_frame() {
    let cam = Camera::new(&Params::default().camera);
    let pose = cam.pose(Pose2::new(1.0, 2.0, std::f64::consts::FRAC_PI_2));
    let [x, y, z, w] = pose.rotation;
    let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z));
    let forward = q * nalgebra::Vector3::z();
    // Facing +y (yaw 90°), tilted down: optical z points along +y and below the horizon.
    assert!(forward.y > 0.9 && forward.z < -0.3, "{forward:?}");
    let right = q * nalgebra::Vector3::x();
    assert!(right.x > 0.99, "{right:?}");
    assert!((pose.translation[2] - Params::default().camera.height_m).abs() < 1e-12);
    assert!((pose.translation[0] - 1.0).abs() < 1e-12 && (pose.translation[1] - 2.0).abs() < 1e-12);
}

#[test]
fn a_camera_mounted_ahead_of_the_base_moves_with_its_heading() {
    let mut p = Params::default().camera;
    p.forward_m = 0.17;
    let cam = Camera::new(&p);
    let t = cam
        .pose(Pose2::new(1.0, 2.0, std::f64::consts::FRAC_PI_2))
        .translation;
    assert!(
        (t[0] - 1.0).abs() < 1e-12 && (t[1] - 2.17).abs() < 1e-12,
        "{t:?}"
    );
}

const CABINET: &str = r#"[
    {"id": "cab", "category": "cabinet", "position": [2.0, 2.0, 0.4], "yaw": 3.14159265,
     "size": [0.5, 0.8, 0.8], "kind": "container", "articulation": "revolute"},
    {"id": "pot", "category": "pot", "position": [2.0, 2.0, 0.2], "size": [0.2, 0.3, 0.2],
     "kind": "movable", "parent": "cab", "relation": "inside"}
]"#;

#[test]
fn contents_of_a_closed_container_show_only_once_open() {
    let mut world = world_with(CABINET, Pose2::new(1.0, 2.0, 0.0));
    let cam = Camera::new(&Params::default().camera);
    let cab = world.ids().id(Entity::Object(0));
    let pot = world.ids().id(Entity::Object(1));
    let f = cam.render(&Geometry::build(&world), world.pose(), 0, 0.0);
    assert!(f.segmentation.iter().any(|s| s == cab));
    assert!(
        !f.segmentation.iter().any(|s| s == pot),
        "the pot shows through a closed door"
    );
    let label = f
        .labels
        .iter()
        .find(|l| l.instance == cab)
        .expect("cabinet labelled");
    assert!(label.openable && !label.open);

    assert!(world.open(cab).is_ok());
    let f = cam.render(&Geometry::build(&world), world.pose(), 1, 0.0);
    let pixels = f.segmentation.iter().filter(|&i| i == pot).count();
    assert!(pixels > 50, "only {pixels} pot pixels once open");
    let label = f
        .labels
        .iter()
        .find(|l| l.instance == cab)
        .expect("cabinet labelled");
    assert!(label.open);
    assert!(seen_instances(&f, 50, 5.0).contains(&pot));
}

#[test]
fn renders_the_fixture_fast_enough() {
    let Ok(scene) = crate::fixture_house() else {
        panic!("fixture invalid")
    };
    let p = Params::default();
    let world = World::new(scene, Pose2::new(2.0, 2.5, 0.3), &p.fetch, &p.sim);
    let geo = Geometry::build(&world);
    let cam = Camera::new(&p.camera);
    let n = 40;
    let t0 = std::time::Instant::now();
    let mut hits = 0;
    for i in 0..n {
        let yaw = i as f64 * std::f64::consts::TAU / n as f64;
        let f = cam.render(&geo, Pose2::new(2.0, 2.5, yaw), i as u64, 0.0);
        hits += f.segmentation.iter().filter(|&s| s != 0).count();
    }
    let per_frame = t0.elapsed().as_secs_f64() / n as f64;
    if let Ok(out) = std::env::var("CMAR_SIM_FRAME") {
        // A look into the kitchen, for eyeballing the camera.
        let f = cam.render(&geo, Pose2::new(2.0, 2.5, std::f64::consts::PI), 0, 0.0);
        let img =
            image::RgbImage::from_raw(f.intrinsics.width, f.intrinsics.height, f.rgb.to_vec())
                .expect("rgb has width * height pixels");
        img.save(&out).expect("write the frame");
    }
    eprintln!(
        "render: {:.3} ms per {}x{} frame",
        per_frame * 1e3,
        p.camera.width,
        p.camera.height
    );
    assert!(hits > 0);
    // Only an optimised build says anything about speed (the target is < 5 ms).
    if !cfg!(debug_assertions) {
        assert!(per_frame < 0.02, "{:.1} ms per frame", per_frame * 1e3);
    }
}

/// A wall shelf 1.7–1.9 m up with a cup on it, 1.5 m in front of the robot.
const HIGH_SHELF: &str = r#"[
    {"id": "shelf", "category": "shelf", "position": [2.65, 2.0, 1.75], "yaw": 3.14159265,
     "size": [0.3, 0.8, 0.1], "kind": "container"},
    {"id": "cup", "category": "cup", "position": [2.65, 2.0, 1.85], "size": [0.1, 0.1, 0.1],
     "kind": "movable", "parent": "shelf", "relation": "on_top"}
]"#;

#[test]
fn a_head_tilted_up_sees_a_high_shelf_that_the_level_head_misses() {
    let world = world_with(HIGH_SHELF, Pose2::new(1.0, 2.0, 0.0));
    let geo = Geometry::build(&world);
    let cup = world.ids().id(Entity::Object(1));
    let p = Params::default().camera;
    let cam = Camera::new(&p);
    let sees_cup = |head: &cmar_msgs::JointState| {
        let f = cam.render_with(&geo, world.pose(), head, 0, 0.0);
        seen_instances(&f, 1, p.max_depth).contains(&cup)
    };
    let rest = cam.rest();
    assert!(!sees_cup(&rest), "the head at rest already sees the cup");
    let level = cmar_msgs::JointState { tilt: 0.0, ..rest };
    assert!(!sees_cup(&level), "the level head already sees the cup");
    // 20° up: the top of the view is ~42° above the horizon, 1.4 m up at 1.6 m.
    let up = cmar_msgs::JointState {
        tilt: -20f64.to_radians(),
        ..rest
    };
    assert!(sees_cup(&up), "the head tilted up misses the cup");
    // The torso raises the camera as well: 0.386 m up, the head level.
    let lifted = cmar_msgs::JointState {
        torso: cmar_msgs::TORSO_MAX,
        tilt: -10f64.to_radians(),
        ..rest
    };
    let pose = cam.pose_with(world.pose(), &lifted);
    assert!((pose.translation[2] - p.height_m - cmar_msgs::TORSO_MAX).abs() < 1e-12);
    // Panned a quarter turn left, the camera looks along +y.
    let panned = cmar_msgs::JointState {
        pan: std::f64::consts::FRAC_PI_2,
        tilt: 0.0,
        ..rest
    };
    let [x, y, z, w] = cam.pose_with(world.pose(), &panned).rotation;
    let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z));
    let forward = q * nalgebra::Vector3::z();
    assert!(forward.y > 0.999, "{forward:?}");
}
