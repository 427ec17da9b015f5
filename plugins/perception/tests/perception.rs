//! Perception against synthetic frames whose geometry is known in closed form.

use std::sync::Arc;

use cmar_msgs::{
    Aabb3, CameraFrame, ContainerView, Detection, Detections, InstanceLabel, Intrinsics, Keys, Msg,
    Odometry, Pose2, Relation, ViewedObject,
};
use cmar_node::{lockstep::StepOutcome, Lockstep, Node, Params};
use cmar_perception::memory::FIRST_UNTRACKED;
use cmar_perception::{ground_truth, optical_pose, Perception, PerceptionNode, SeenRule};

const W: u32 = 160;
const H: u32 = 120;

fn intrinsics() -> Intrinsics {
    Intrinsics::from_hfov(W, H, 58f64.to_radians())
}

fn label(instance: u32, category: &str) -> InstanceLabel {
    InstanceLabel {
        instance,
        category: category.into(),
        openable: false,
        open: false,
    }
}

/// A frame from a level camera at `pos` heading `yaw`, painted by `paint(u, v)`.
fn frame(
    pos: [f64; 3],
    yaw: f64,
    labels: Vec<InstanceLabel>,
    paint: impl Fn(u32, u32) -> Option<(f32, u32)>,
) -> CameraFrame {
    let n = (W * H) as usize;
    let mut depth = vec![0.0; n];
    let mut segmentation = vec![0; n];
    for v in 0..H {
        for u in 0..W {
            if let Some((d, id)) = paint(u, v) {
                let i = (v * W + u) as usize;
                depth[i] = d;
                segmentation[i] = id;
            }
        }
    }
    CameraFrame {
        seq: 1,
        stamp: 0.5,
        intrinsics: intrinsics(),
        camera_pose: optical_pose(pos, yaw, 0.0),
        rgb: vec![0; 3 * n].into(),
        depth: depth.into(),
        segmentation: segmentation.into(),
        labels,
    }
}

fn rule() -> SeenRule {
    SeenRule::from_params(&Params::default().camera)
}

/// The first `count` pixels of a block starting at (80, 60), 10 pixels wide.
fn block(count: u32, u: u32, v: u32) -> bool {
    let (du, dv) = (u as i64 - 80, v as i64 - 60);
    (0..10).contains(&du) && dv >= 0 && ((dv * 10 + du) as u32) < count
}

#[test]
fn a_block_back_projects_to_its_world_box() {
    let mut p = Perception::new(rule());
    let f = frame([1.0, 2.0, 1.0], 0.0, vec![label(7, "mug")], |u, v| {
        block(100, u, v).then_some((2.0, 7))
    });
    let obs = p.observe_frame(&f, None).unwrap();
    assert_eq!(obs.objects.len(), 1);
    let o = &obs.objects[0];
    assert_eq!((o.instance, o.category.as_str(), o.pixels), (7, "mug", 100));

    // Closed form: pixel centre (u + 0.5, v + 0.5), depth 2 along world +x.
    let i = intrinsics();
    let lateral = |u: f64| -(u + 0.5 - i.cx) / i.fx * 2.0;
    let vertical = |v: f64| -(v + 0.5 - i.cy) / i.fy * 2.0;
    let expected = Aabb3 {
        min: [3.0, 2.0 + lateral(89.0), 1.0 + vertical(69.0)],
        max: [3.0, 2.0 + lateral(80.0), 1.0 + vertical(60.0)],
    };
    let cell = Params::default().map.resolution;
    for k in 0..3 {
        assert!((o.bbox.min[k] - expected.min[k]).abs() <= cell, "{o:?}");
        assert!((o.bbox.max[k] - expected.max[k]).abs() <= cell, "{o:?}");
    }
    // The pose under the camera stands in for odometry.
    assert!((obs.robot.x - 1.0).abs() < 1e-9 && (obs.robot.y - 2.0).abs() < 1e-9);
}

#[test]
fn a_turned_camera_puts_the_box_where_it_looks() {
    let mut p = Perception::new(rule());
    let f = frame(
        [0.0, 0.0, 1.0],
        std::f64::consts::FRAC_PI_2,
        vec![label(3, "box")],
        |u, v| block(100, u, v).then_some((3.0, 3)),
    );
    let obs = p
        .observe_frame(&f, Some(Pose2::new(0.1, 0.0, 1.5)))
        .unwrap();
    let c = obs.objects[0].bbox.centre();
    assert!(c[0].abs() < 0.2 && (c[1] - 3.0).abs() < 0.05, "{c:?}");
    assert_eq!(obs.robot, Pose2::new(0.1, 0.0, 1.5));
}

#[test]
fn seen_needs_fifty_pixels_within_range_in_one_frame() {
    // The rule at the real camera's resolution (the config scales it to the render's).
    let rule = SeenRule {
        min_pixels: 50,
        ..rule()
    };
    let mut p = Perception::new(rule);
    let max = rule.max_depth as f32;
    let f49 = frame([0.0; 3], 0.0, vec![label(1, "cup")], |u, v| {
        block(49, u, v).then_some((2.0, 1))
    });
    assert!(!p.observe_frame(&f49, None).unwrap().objects[0].seen);

    // 60 pixels, but the last 11 lie beyond the seen depth: still 49 in range.
    let far = frame([0.0; 3], 0.0, vec![label(1, "cup")], |u, v| {
        let (du, dv) = (u as i64 - 80, v as i64 - 60);
        let k = dv * 10 + du;
        block(60, u, v).then_some((if k >= 49 { max + 0.5 } else { 2.0 }, 1))
    });
    let obs = p.observe_frame(&far, None).unwrap();
    assert!(!obs.objects[0].seen);
    assert_eq!(obs.objects[0].pixels, 60);

    let f50 = frame([0.0; 3], 0.0, vec![label(1, "cup")], |u, v| {
        block(50, u, v).then_some((2.0, 1))
    });
    assert!(p.observe_frame(&f50, None).unwrap().objects[0].seen);
    // Seen is sticky.
    let f5 = frame([0.0; 3], 0.0, vec![label(1, "cup")], |u, v| {
        block(5, u, v).then_some((2.0, 1))
    });
    let obs = p.observe_frame(&f5, None).unwrap();
    assert!(obs.objects[0].seen);
    assert_eq!(p.memory().get(1).unwrap().max_pixels, 60);
}

#[test]
fn walls_and_floors_are_not_objects_but_doors_are() {
    let mut p = Perception::new(rule());
    let labels = vec![label(1, "wall"), label(2, "floor"), label(3, "door")];
    let f = frame([0.0; 3], 0.0, labels, |u, _| Some((2.0, 1 + u % 3)));
    let obs = p.observe_frame(&f, None).unwrap();
    let ids: Vec<u32> = obs.objects.iter().map(|o| o.instance).collect();
    assert_eq!(ids, vec![3]);
    // Unlabelled ids and zero depth are skipped, not guessed.
    let f = frame([0.0; 3], 0.0, vec![], |_, _| Some((2.0, 9)));
    assert!(p.observe_frame(&f, None).unwrap().objects.is_empty());
}

#[test]
fn a_malformed_frame_is_refused_not_a_panic() {
    let mut p = Perception::new(rule());
    let mut f = frame([0.0; 3], 0.0, vec![], |_, _| None);
    f.depth.modify(|d| {
        d.pop();
    });
    assert!(p.observe_frame(&f, None).is_err());
    let mut f = frame([0.0; 3], 0.0, vec![], |_, _| None);
    f.camera_pose.rotation = [0.0; 4];
    assert!(p.observe_frame(&f, None).is_err());

    // The node refuses it as an input error.
    let keys = Keys::new("r").unwrap();
    let node = PerceptionNode::new(&keys, &Params::default());
    let mut bus = Lockstep::new(vec![Box::new(node) as Box<dyn Node>], &keys.sim_all()).unwrap();
    let tap = bus.tap(&keys.objects());
    let mut bad = frame([0.0; 3], 0.0, vec![], |_, _| None);
    bad.segmentation.modify(|s| s.truncate(3));
    bus.inject(&keys.head_camera_frame(), Msg::CameraFrame(Arc::new(bad)));
    assert_eq!(bus.step(), StepOutcome::Ticked(0));
    assert_eq!(bus.errors(), 1);
    assert!(bus.drain_tap(tap).is_empty());
}

#[test]
fn a_container_view_shows_its_contents_and_open_state() {
    let mut p = Perception::new(rule());
    let mut drawer = label(5, "drawer");
    drawer.openable = true;
    let f = frame([0.0; 3], 0.0, vec![drawer], |u, v| {
        block(100, u, v).then_some((1.0, 5))
    });
    p.observe_frame(&f, None).unwrap();
    let view = ContainerView {
        stamp: 2.0,
        container: 5,
        opened: true,
        objects: vec![ViewedObject {
            instance: 11,
            category: "spoon".into(),
            bbox: Aabb3 {
                min: [1.0, 0.0, 0.5],
                max: [1.1, 0.1, 0.55],
            },
            relation: Relation::Inside,
        }],
    };
    let obs = p.observe_view(&view, Pose2::default());
    assert_eq!(obs.container_view, Some((5, true)));
    let ids: Vec<(u32, bool, bool)> = obs
        .objects
        .iter()
        .map(|o| (o.instance, o.seen, o.open))
        .collect();
    assert_eq!(ids, vec![(11, true, false), (5, true, true)]);
    assert!(p.memory().get(5).unwrap().openable);
}

#[test]
fn the_node_stamps_the_ticks_odometry_on_each_frame() {
    let keys = Keys::new("r").unwrap();
    let node = PerceptionNode::new(&keys, &Params::default());
    let mut bus = Lockstep::new(vec![Box::new(node) as Box<dyn Node>], &keys.sim_all()).unwrap();
    let tap = bus.tap(&keys.objects());
    let f = frame([0.0, 0.0, 1.0], 0.0, vec![label(4, "chair")], |u, v| {
        block(100, u, v).then_some((2.0, 4))
    });
    let dets = ground_truth::detections(&f);
    bus.inject(&keys.head_camera_frame(), Msg::CameraFrame(Arc::new(f)));
    bus.inject(
        &keys.head_camera_detections(),
        Msg::Detections(Arc::new(dets)),
    );
    let odom = Odometry {
        pose: Pose2::new(0.2, -0.1, 0.3),
        ..Odometry::default()
    };
    bus.inject(&keys.odom(), Msg::Odometry(odom));
    bus.step();
    let out = bus.drain_tap(tap);
    assert_eq!(out.len(), 1);
    match out[0].msg() {
        Msg::ObjectObservations(obs) => {
            assert_eq!(obs.robot, odom.pose);
            assert_eq!(obs.objects[0].instance, 4);
            assert_eq!(obs.container_view, None);
        }
        other => panic!("unexpected {other:?}"),
    }
}

/// What a real camera sends: no segmentation, no labels, depth only.
fn real(mut f: CameraFrame) -> CameraFrame {
    f.segmentation = Vec::<u32>::new().into();
    f.labels.clear();
    f
}

/// A box-only detection of the 10 x 10 block at (80, 60), untracked.
fn boxed_mug(f: &CameraFrame) -> Detections {
    Detections {
        seq: f.seq,
        stamp: f.stamp,
        width: W,
        height: H,
        detector: "open-vocabulary".into(),
        mask: Vec::<u32>::new().into(),
        detections: vec![Detection {
            id: 1,
            instance: None,
            category: "mug".into(),
            score: 0.8,
            bbox: [78, 58, 92, 72],
            openable: false,
            open: false,
        }],
    }
}

#[test]
fn a_real_frame_with_a_box_only_detection_gives_a_world_object() {
    let mut p = Perception::new(rule());
    // The mug at 2 m in front of a wall at 4 m: the box is 2 px too large all round.
    let f = real(frame([0.0, 0.0, 1.0], 0.0, vec![], |u, v| {
        Some(if block(100, u, v) { (2.0, 1) } else { (4.0, 0) })
    }));
    let obs = p.observe(&f, &boxed_mug(&f), None).unwrap();
    assert_eq!(obs.objects.len(), 1);
    let o = &obs.objects[0];
    assert_eq!(
        (o.instance, o.category.as_str(), o.pixels),
        (FIRST_UNTRACKED, "mug", 100)
    );
    assert!(o.seen, "100 pixels at 2 m pass the seen rule");
    assert!(
        (o.bbox.min[0] - 2.0).abs() < 1e-6 && (o.bbox.max[0] - 2.0).abs() < 1e-6,
        "the box lies on the mug's face, not the wall: {:?}",
        o.bbox
    );
    // The same mug seen again from a little to the side is the same instance.
    let f2 = real(frame([0.0, 0.05, 1.0], 0.0, vec![], |u, v| {
        Some(if block(100, u, v) { (2.0, 1) } else { (4.0, 0) })
    }));
    let again = p.observe(&f2, &boxed_mug(&f2), None).unwrap();
    assert_eq!(again.objects[0].instance, FIRST_UNTRACKED);
    assert_eq!(p.memory().len(), 1);
}

#[test]
fn detections_must_be_of_their_frame() {
    let mut p = Perception::new(rule());
    let f = real(frame([0.0; 3], 0.0, vec![], |_, _| Some((2.0, 0))));
    let mut other = boxed_mug(&f);
    other.seq += 1;
    let e = p.observe(&f, &other, None).unwrap_err().to_string();
    assert!(e.contains("not of this one"), "{e}");
    let mut small = boxed_mug(&f);
    small.width = W / 2;
    let e = p.observe(&f, &small, None).unwrap_err().to_string();
    assert!(e.contains("scale boxes"), "{e}");
}

#[test]
fn the_node_pairs_late_detections_with_an_earlier_frame_and_refuses_unknown_ones() {
    let keys = Keys::new("r").unwrap();
    let node = PerceptionNode::new(&keys, &Params::default());
    let mut bus = Lockstep::new(vec![Box::new(node) as Box<dyn Node>], &keys.sim_all()).unwrap();
    let tap = bus.tap(&keys.objects());
    let f = real(frame([0.0, 0.0, 1.0], 0.0, vec![], |u, v| {
        Some(if block(100, u, v) { (2.0, 1) } else { (4.0, 0) })
    }));
    let dets = boxed_mug(&f);
    // The frame alone: nothing to report yet.
    bus.inject(&keys.head_camera_frame(), Msg::CameraFrame(Arc::new(f)));
    bus.step();
    assert!(bus.drain_tap(tap).is_empty());
    // The detector's answer a tick later finds its frame.
    bus.inject(
        &keys.head_camera_detections(),
        Msg::Detections(Arc::new(dets.clone())),
    );
    bus.step();
    let out = bus.drain_tap(tap);
    assert_eq!(out.len(), 1);
    let Msg::ObjectObservations(obs) = out[0].msg() else {
        panic!("not observations")
    };
    assert_eq!(obs.objects[0].category, "mug");
    assert_eq!(bus.errors(), 0);
    // Detections of a frame perception never received are an input error.
    let mut stray = dets;
    stray.seq = 99;
    bus.inject(
        &keys.head_camera_detections(),
        Msg::Detections(Arc::new(stray)),
    );
    bus.step();
    assert_eq!(bus.errors(), 1);
    assert!(bus.drain_tap(tap).is_empty());
}
