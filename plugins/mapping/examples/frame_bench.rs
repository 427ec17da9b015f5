//! Times the per-frame work of perception and mapping on a ray-cast house, and a few
//! path queries. Run: `cargo run --release -p cmar-mapping --example frame_bench`.

#[path = "../tests/common/mod.rs"]
mod common;

use std::time::{Duration, Instant};

use cmar_mapping::{MapConfig, Mapper};
use cmar_msgs::{PathGoal, PathRequest, Pose2};
use cmar_node::Params;
use cmar_perception::{Perception, SeenRule};
use common::{head_pose, Scene};

fn house() -> Scene {
    let mut s = Scene::new();
    let wall = |s: &mut Scene, min: [f64; 2], max: [f64; 2]| {
        s.add(2, "wall", [min[0], min[1], 0.0], [max[0], max[1], 2.5]);
    };
    // 12 x 8 m, three rooms, doorways 1 m wide.
    wall(&mut s, [-2.0, -4.0], [10.0, -3.9]);
    wall(&mut s, [-2.0, 3.9], [10.0, 4.0]);
    wall(&mut s, [-2.0, -4.0], [-1.9, 4.0]);
    wall(&mut s, [9.9, -4.0], [10.0, 4.0]);
    wall(&mut s, [4.0, -4.0], [4.1, -0.5]);
    wall(&mut s, [4.0, 0.5], [4.1, 4.0]);
    wall(&mut s, [4.1, 1.0], [7.0, 1.1]);
    wall(&mut s, [8.0, 1.0], [10.0, 1.1]);
    for (id, (x, y, w, d, h)) in (100..).zip([
        (1.0, 3.0, 1.2, 0.6, 0.9),
        (2.5, -3.3, 0.8, 0.5, 1.8),
        (-1.5, 0.0, 0.5, 2.0, 0.45),
        (6.0, -2.0, 1.5, 0.8, 0.75),
        (9.2, 2.5, 0.6, 1.5, 1.0),
        (1.5, 0.5, 0.3, 0.3, 0.5),
    ]) {
        s.add(id, "furniture", [x, y, 0.0], [x + w, y + d, h]);
    }
    s
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

fn main() {
    let params = Params::default();
    let scene = house();
    let mut poses = Vec::new();
    for k in 0..36 {
        poses.push(Pose2::new(0.0, 0.0, k as f64 * 10f64.to_radians()));
    }
    for k in 0..60 {
        let x = k as f64 * 0.15;
        poses.push(Pose2::new(x, -0.0, 0.2 * (k as f64 * 0.3).sin()));
    }
    let frames: Vec<_> = poses
        .iter()
        .enumerate()
        .map(|(k, p)| scene.render(&params, head_pose(&params, p.x, p.y, p.yaw), k as u64))
        .collect();

    let mut mapper = Mapper::new(MapConfig::from_params(&params));
    let mut perception = Perception::new(SeenRule::from_params(&params.camera));
    let (mut t_map, mut t_front, mut t_msg, mut t_perc) = (
        Duration::ZERO,
        Duration::ZERO,
        Duration::ZERO,
        Duration::ZERO,
    );
    let mut worst = Duration::ZERO;
    let mut frontiers = 0;
    let (mut rays, mut points) = (0u64, 0u64);
    for (pose, frame) in poses.iter().zip(&frames) {
        let t0 = Instant::now();
        let obs = perception.observe_frame(frame, Some(*pose)).expect("frame");
        let t1 = Instant::now();
        mapper.set_robot(*pose);
        mapper.observe_objects(&obs);
        let stats = mapper.integrate_frame(frame).expect("frame");
        rays += stats.rays as u64;
        points += stats.points as u64;
        let t2 = Instant::now();
        let topo = mapper.topology(frame.stamp);
        let t3 = Instant::now();
        let bev = mapper.bev_map(frame.stamp).expect("map");
        let t4 = Instant::now();
        frontiers = topo.frontiers.len();
        t_perc += t1 - t0;
        t_map += t2 - t1;
        t_front += t3 - t2;
        t_msg += t4 - t3;
        worst = worst.max(t4 - t1);
        std::hint::black_box(bev);
    }
    let n = frames.len() as f64;
    println!(
        "{} frames {}x{}: perception {:.3} ms, map update {:.3} ms, frontiers {:.3} ms, bev msg {:.3} ms per frame (mapping worst {:.3} ms); {} frontiers, explored {:.0}%",
        frames.len(),
        params.camera.width,
        params.camera.height,
        ms(t_perc) / n,
        ms(t_map) / n,
        ms(t_front) / n,
        ms(t_msg) / n,
        ms(worst),
        frontiers,
        100.0 * mapper.bev().map_or(0.0, |b| b.explored_fraction()),
    );

    println!(
        "per frame: {} points, {} carved rays",
        points / frames.len() as u64,
        rays / frames.len() as u64
    );
    let from = [poses[poses.len() - 1].x, 0.0];
    for (name, goal) in [
        ("point in explored space", PathGoal::Point([1.0, 2.0])),
        ("point through a doorway", PathGoal::Point([8.5, 3.0])),
        ("point deep in the unknown", PathGoal::Point([-1.0, -3.5])),
        ("object (table)", PathGoal::Object(103)),
        ("object (cupboard)", PathGoal::Object(101)),
    ] {
        let req = PathRequest { from, goal };
        let t0 = Instant::now();
        let first = mapper.path(&req).expect("query");
        let t1 = Instant::now();
        let again = mapper.path(&req).expect("query");
        let t2 = Instant::now();
        assert_eq!(first, again);
        println!(
            "path to {name}: {:?} m, {} waypoints, {:.2} ms (first, with component labelling), {:.2} ms (cached)",
            first.length.map(|l| (l * 100.0).round() / 100.0),
            first.waypoints.len(),
            ms(t1 - t0),
            ms(t2 - t1),
        );
    }

    // Worst case for A*: a long query through space that is all unknown (cost 501 per
    // cell against a heuristic of 1 per cell, so the search floods a disk).
    let mut fresh = Mapper::new(MapConfig::from_params(&params));
    fresh.set_robot(Pose2::new(0.0, 0.0, 0.0));
    for d in [2.0, 5.0, 10.0] {
        let req = PathRequest {
            from: [0.0, 0.0],
            goal: PathGoal::Point([d, 0.3 * d]),
        };
        let t0 = Instant::now();
        let reply = fresh.path(&req).expect("query");
        println!(
            "path through {d} m of unknown: {:?} m, {:.2} ms",
            reply.length.map(|l| (l * 100.0).round() / 100.0),
            ms(t0.elapsed())
        );
    }
}
