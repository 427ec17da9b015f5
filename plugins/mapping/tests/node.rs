//! The mapping node on the lockstep bus, behind perception, as in the robot graph.

mod common;

use std::sync::Arc;

use cmar_mapping::MappingNode;
use cmar_msgs::{Cell, Keys, Msg, Odometry, PathGoal, PathRequest, Pose2};
use cmar_node::{Lockstep, Node, Params};
use cmar_perception::{ground_truth, PerceptionNode};
use common::{head_pose, Scene};

fn bus(keys: &Keys, params: &Params) -> Lockstep {
    let nodes: Vec<Box<dyn Node>> = vec![
        Box::new(PerceptionNode::new(keys, params)),
        Box::new(MappingNode::new(keys, params)),
    ];
    Lockstep::new(nodes, &keys.sim_all()).unwrap()
}

fn room() -> Scene {
    let mut scene = Scene::new();
    scene
        .add(10, "wall", [4.0, -4.0, 0.0], [4.1, 4.0, 2.5])
        .add(10, "wall", [-4.0, 2.0, 0.0], [4.0, 2.1, 2.5])
        .add(30, "cabinet", [2.5, -0.4, 0.0], [3.0, 0.4, 0.9]);
    scene
}

fn odom(x: f64, y: f64, yaw: f64) -> Msg {
    Msg::Odometry(Odometry {
        pose: Pose2::new(x, y, yaw),
        ..Odometry::default()
    })
}

#[test]
fn a_frame_gives_one_map_and_topology_and_paths_to_what_perception_saw() {
    let params = Params::default();
    let keys = Keys::new("fetch").unwrap();
    let mut bus = bus(&keys, &params);
    let (bev_tap, topo_tap) = (bus.tap(&keys.bev()), bus.tap(&keys.topology()));
    let frame = room().render(&params, head_pose(&params, 0.0, 0.0, 0.0), 1);
    let detections = ground_truth::detections(&frame);
    bus.inject(&keys.head_camera_frame(), Msg::CameraFrame(Arc::new(frame)));
    bus.inject(
        &keys.head_camera_detections(),
        Msg::Detections(Arc::new(detections)),
    );
    bus.inject(&keys.odom(), odom(0.0, 0.0, 0.0));
    bus.step();
    assert_eq!(bus.errors(), 0);

    let bevs = bus.drain_tap(bev_tap);
    assert_eq!(bevs.len(), 1);
    let Msg::BevMap(bev) = bevs[0].msg() else {
        panic!("not a map")
    };
    let occupied = bev
        .cells
        .iter()
        .filter(|c| **c == Cell::Occupied as u8)
        .count();
    let free = bev.cells.iter().filter(|c| **c == Cell::Free as u8).count();
    assert!(
        occupied > 50 && free > 500,
        "{occupied} occupied, {free} free"
    );

    let topos = bus.drain_tap(topo_tap);
    assert_eq!(topos.len(), 1);
    let Msg::MapTopology(topo) = topos[0].msg() else {
        panic!("not a topology")
    };
    assert!(!topo.frontiers.is_empty());
    assert!(topo.explored_fraction > 0.0 && topo.explored_fraction <= 1.0);

    let reply = bus
        .query(
            &keys.path(),
            Some(Msg::PathRequest(PathRequest {
                from: [0.0, 0.0],
                goal: PathGoal::Object(30),
            })),
        )
        .unwrap();
    let Msg::PathReply(reply) = reply else {
        panic!("not a reply")
    };
    let len = reply.length.expect("a path to the cabinet");
    assert!((1.8..2.6).contains(&len), "{len} {reply:?}");

    // A tick with odometry only publishes nothing new.
    bus.inject(&keys.odom(), odom(0.1, 0.0, 0.0));
    bus.step();
    assert!(bus.drain_tap(bev_tap).is_empty());
    assert!(bus.drain_tap(topo_tap).is_empty());
}

#[test]
fn a_malformed_frame_is_an_input_error_not_a_panic() {
    let params = Params::default();
    let keys = Keys::new("fetch").unwrap();
    let node = MappingNode::new(&keys, &params);
    let mut bus = Lockstep::new(vec![Box::new(node) as Box<dyn Node>], &keys.sim_all()).unwrap();
    let bev_tap = bus.tap(&keys.bev());
    let mut frame = room().render(&params, head_pose(&params, 0.0, 0.0, 0.0), 1);
    frame.rgb.clear();
    bus.inject(&keys.head_camera_frame(), Msg::CameraFrame(Arc::new(frame)));
    bus.step();
    assert_eq!(bus.errors(), 1);
    assert!(bus.drain_tap(bev_tap).is_empty());
    // A query of the wrong schema is refused too.
    assert!(bus.query(&keys.path(), Some(odom(0.0, 0.0, 0.0))).is_err());
    assert!(bus.query(&keys.path(), None).is_err());
    // Before any map, a path query says "no path" rather than failing.
    let reply = bus
        .query(
            &keys.path(),
            Some(Msg::PathRequest(PathRequest {
                from: [0.0, 0.0],
                goal: PathGoal::Point([1.0, 0.0]),
            })),
        )
        .unwrap();
    assert_eq!(reply, Msg::PathReply(cmar_msgs::PathReply::none()));
}
