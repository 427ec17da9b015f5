//! The BEV update against ray-cast frames whose geometry is known.

mod common;

use cmar_mapping::{Bev, MapConfig, Mapper, Traversal};
use cmar_msgs::{Cell, Pose2};
use cmar_node::Params;
use cmar_perception::CameraModel;
use common::{head_pose, Scene};

fn bev() -> Bev {
    Bev::new(MapConfig::from_params(&Params::default()).bev, [0.0, 0.0])
}

fn integrate(bev: &mut Bev, frame: &cmar_msgs::CameraFrame) {
    frame.check_shape().unwrap();
    let cam = CameraModel::new(&frame.intrinsics, &frame.camera_pose).unwrap();
    bev.integrate(frame, &cam);
}

/// Occupied at x or one cell either side (a face at x lies on a cell border).
fn occupied_near(bev: &Bev, x: f64, y: f64) -> bool {
    [-0.05, 0.0, 0.05]
        .iter()
        .any(|dx| bev.at([x + dx, y]) == Some(Cell::Occupied))
}

#[test]
fn a_wall_two_metres_ahead_is_occupied_and_the_floor_before_it_free() {
    let params = Params::default();
    for category in ["wall", "cupboard"] {
        let mut scene = Scene::new();
        scene.add(10, category, [2.0, -3.0, 0.0], [2.1, 3.0, 2.5]);
        let frame = scene.render(&params, head_pose(&params, 0.0, 0.0, 0.0), 1);
        let mut bev = bev();
        integrate(&mut bev, &frame);
        for k in -16..=16 {
            let y = k as f64 * 0.05;
            assert!(
                occupied_near(&bev, 2.0, y),
                "{category}: no obstacle at (2, {y})"
            );
            // Inside the horizontal field of view (58 degrees), between camera and wall.
            let half_fov = 0.9 * 29f64.to_radians().tan();
            for x in (4..36).map(|i| i as f64 * 0.05 + 0.025) {
                if y.abs() > x * half_fov {
                    continue;
                }
                assert_eq!(bev.at([x, y]), Some(Cell::Free), "{category}: ({x}, {y})");
            }
        }
        // Behind the wall stays unknown.
        assert_eq!(bev.at([2.5, 0.0]), Some(Cell::Unexplored));
        let g = *bev.geometry();
        let wall_cells = (0..g.len()).filter(|&i| bev.is_wall(i)).count();
        if category == "wall" {
            assert!(wall_cells > 30, "{wall_cells}");
        } else {
            assert_eq!(wall_cells, 0);
        }
        // The obstacle is inflated for planning, the free floor well before it is not.
        let i = g.index(g.cell_of([1.8, 0.0]));
        assert!(bev.inflated(i));
        assert!(!bev.inflated(g.index(g.cell_of([1.0, 0.0]))));
    }
}

#[test]
fn an_opened_door_stops_blocking_the_doorway() {
    let params = Params::default();
    let mut scene = Scene::new();
    scene
        .add(10, "wall", [2.0, -3.0, 0.0], [2.1, -0.5, 2.5])
        .add(10, "wall", [2.0, 0.5, 0.0], [2.1, 3.0, 2.5])
        .add(11, "wall", [4.0, -3.0, 0.0], [4.1, 3.0, 2.5]);
    let mut closed = Scene {
        solids: scene.solids.clone(),
        labels: scene.labels.clone(),
    };
    closed.add(20, "door", [2.0, -0.5, 0.0], [2.05, 0.5, 2.0]);
    // Opened: the panel swung through 90 degrees about its hinge at y = 0.5.
    scene.add(20, "door", [2.05, 0.45, 0.0], [3.05, 0.5, 2.0]);

    let mut mapper = Mapper::new(MapConfig::from_params(&params));
    mapper.set_robot(Pose2::new(0.0, 0.0, 0.0));
    let pose = head_pose(&params, 0.0, 0.0, 0.0);
    mapper
        .integrate_frame(&closed.render(&params, pose, 1))
        .unwrap();
    let bev = mapper.bev().unwrap();
    for y in [-0.3, 0.0, 0.3] {
        assert!(occupied_near(bev, 2.0, y), "closed door at y={y}");
    }
    let req = cmar_msgs::PathRequest {
        from: [0.0, 0.0],
        goal: cmar_msgs::PathGoal::Point([3.0, 0.0]),
    };
    let through_closed = mapper.path(&req).unwrap();

    mapper
        .integrate_frame(&scene.render(&params, pose, 2))
        .unwrap();
    let bev = mapper.bev().unwrap();
    for y in [-0.3, -0.1, 0.1] {
        for x in [1.975, 2.025] {
            assert_eq!(bev.at([x, y]), Some(Cell::Free), "old panel at ({x}, {y})");
        }
    }
    let through_open = mapper.path(&req).unwrap();
    let len = through_open.length.expect("a path through the doorway");
    assert!(len < 3.3, "{len}");
    // Before, the only way was through the unknown around the walls: much dearer, and
    // longer than the straight line.
    assert!(through_closed.length.is_none_or(|l| l > len));
}

#[test]
fn a_ray_over_a_low_box_does_not_erase_it() {
    let params = Params::default();
    let mut scene = Scene::new();
    scene.add(30, "box", [1.5, -0.3, 0.0], [1.8, 0.3, 0.4]).add(
        11,
        "wall",
        [4.0, -3.0, 0.0],
        [4.1, 3.0, 2.5],
    );
    let pose = head_pose(&params, 0.0, 0.0, 0.0);
    let full = scene.render(&params, pose, 1);
    let mut bev = bev();
    integrate(&mut bev, &full);
    assert!(occupied_near(&bev, 1.5, 0.0));
    // Only the rays that fly over the box to the back wall, high up.
    let mut high = full.clone();
    let cam = CameraModel::new(&high.intrinsics, &high.camera_pose).unwrap();
    let w = high.intrinsics.width;
    let seg = high.segmentation.to_vec();
    high.depth.modify(|depth| {
        for (i, d) in depth.iter_mut().enumerate() {
            let p = cam.point(i as u32 % w, i as u32 / w, *d as f64);
            if seg[i] != 11 || p[2] < 0.6 {
                *d = 0.0;
            }
        }
    });
    assert!(high.depth.iter().filter(|d| *d > 0.0).count() > 1000);
    integrate(&mut bev, &high);
    assert!(occupied_near(&bev, 1.5, 0.0));
    assert!(occupied_near(&bev, 1.5, 0.2));
}

#[test]
fn the_footprint_is_free_and_a_bad_frame_is_refused() {
    let params = Params::default();
    let mut mapper = Mapper::new(MapConfig::from_params(&params));
    let mut scene = Scene::new();
    scene.add(30, "box", [-0.1, -0.1, 0.0], [0.1, 0.1, 0.5]);
    mapper
        .integrate_frame(&scene.render(&params, head_pose(&params, -1.5, 0.0, 0.0), 1))
        .unwrap();
    // The box's near face, where the robot is about to stand (a stale obstacle).
    assert!(occupied_near(mapper.bev().unwrap(), -0.1, 0.0));
    mapper.set_robot(Pose2::new(0.0, 0.0, 0.0));
    let bev = mapper.bev().unwrap();
    for (x, y) in [(0.0, 0.0), (0.25, 0.0), (0.0, -0.25), (0.15, 0.15)] {
        assert_eq!(bev.at([x, y]), Some(Cell::Free), "({x}, {y})");
    }

    let mut bad = scene.render(&params, head_pose(&params, 0.0, 0.0, 0.0), 2);
    bad.depth.modify(|d| d.truncate(10));
    assert!(mapper.integrate_frame(&bad).is_err());
    let mut bad = scene.render(&params, head_pose(&params, 0.0, 0.0, 0.0), 3);
    bad.camera_pose.rotation = [f64::NAN; 4];
    assert!(mapper.integrate_frame(&bad).is_err());
}

#[test]
fn the_bev_message_is_the_explored_crop() {
    let params = Params::default();
    let mut scene = Scene::new();
    scene.add(10, "wall", [2.0, -3.0, 0.0], [2.1, 3.0, 2.5]);
    let mut bev = bev();
    assert_eq!(bev.to_msg(0.0).cells.len(), 0);
    integrate(
        &mut bev,
        &scene.render(&params, head_pose(&params, 0.0, 0.0, 0.0), 1),
    );
    let msg = bev.to_msg(1.0);
    assert_eq!(msg.cells.len(), (msg.width * msg.height) as usize);
    let cell = |x: f64, y: f64| {
        let c = ((x - msg.origin[0]) / msg.resolution).floor() as usize;
        let r = ((y - msg.origin[1]) / msg.resolution).floor() as usize;
        msg.cells[r * msg.width as usize + c]
    };
    assert_eq!(cell(1.0, 0.0), Cell::Free as u8);
    assert_eq!(bev.at([1.0, 0.0]), Some(Cell::Free));
    assert!(bev.explored_fraction() > 0.0 && bev.explored_fraction() <= 1.0);
}

#[test]
fn the_same_frames_give_the_same_map_and_topology() {
    let params = Params::default();
    let mut scene = Scene::new();
    scene
        .add(10, "wall", [3.0, -3.0, 0.0], [3.1, 3.0, 2.5])
        .add(30, "box", [1.5, -0.3, 0.0], [1.8, 0.3, 0.4]);
    let run = || {
        let mut mapper = Mapper::new(MapConfig::from_params(&params));
        for k in 0..8 {
            let yaw = k as f64 * 0.4;
            mapper.set_robot(Pose2::new(0.0, 0.0, yaw));
            let frame = scene.render(&params, head_pose(&params, 0.0, 0.0, yaw), k);
            mapper.integrate_frame(&frame).unwrap();
        }
        (mapper.bev_map(1.0).unwrap(), mapper.topology(1.0))
    };
    let (a, b) = (run(), run());
    assert_eq!(a, b);
    assert!(!a.1.frontiers.is_empty());
}

/// The map keeps how a path may cross each cell as cells change; after any sequence of
/// changes it must be what the cell and its occupied neighbours within the inflation
/// radius say, computed from scratch.
#[test]
fn each_cells_traversal_follows_the_cells_and_the_inflation() {
    let mut cfg = MapConfig::from_params(&Params::default()).bev;
    cfg.extent_m = 3.0;
    for radius in [0.0, 0.05, 0.12] {
        cfg.inflation_radius = radius;
        let mut bev = Bev::new(cfg, [0.0, 0.0]);
        let g = *bev.geometry();
        let r_cells = radius / g.resolution + 1e-9;
        let mut state = 12345u64;
        for step in 0..4000 {
            // A linear congruential walk over cells and states: occupied cells come and
            // go (opened doors, cleared obstacles), walls too, some cells back to unknown.
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let i = (state >> 33) as usize % g.len();
            let xy = g.cell_at(i);
            match (state >> 20) % 7 {
                0 | 1 => bev.set(xy, Cell::Occupied),
                2 => bev.set_wall(xy),
                3 => bev.set(xy, Cell::Unexplored),
                _ => bev.set(xy, Cell::Free),
            };
            if step % 500 != 499 {
                continue;
            }
            for j in 0..g.len() {
                let (c, r) = g.cell_at(j);
                let k = r_cells.floor() as i32;
                let inflated = (-k..=k).any(|dy| {
                    (-k..=k).any(|dx| {
                        (dx * dx + dy * dy) as f64 <= r_cells * r_cells
                            && bev.get((c + dx, r + dy)) == Some(Cell::Occupied)
                    })
                });
                let want = match bev.cell(j) {
                    Cell::Occupied => Traversal::Forbidden,
                    _ if inflated => Traversal::Forbidden,
                    Cell::Free => Traversal::Free,
                    Cell::Unexplored => Traversal::Unexplored,
                };
                assert_eq!(
                    bev.traversal(j),
                    want,
                    "radius {radius} step {step} cell {j}"
                );
            }
        }
    }
}

#[test]
fn a_map_restored_from_its_memory_is_the_same_map_to_every_layer() {
    let params = Params::default();
    let mut scene = Scene::new();
    scene.add(10, "wall", [2.0, -3.0, 0.0], [2.1, 3.0, 2.5]);
    scene.add(11, "cupboard", [1.0, 0.8, 0.0], [1.4, 1.2, 0.9]);
    let mut mapper = Mapper::new(MapConfig::from_params(&params));
    mapper.set_robot(Pose2::default());
    for yaw in [0.0, 0.6, -0.6] {
        let frame = scene.render(&params, head_pose(&params, 0.0, 0.0, yaw), 1);
        mapper.integrate_frame(&frame).unwrap();
    }
    let saved = mapper.memory();
    let bytes = saved.encode().unwrap();
    let mut back = Mapper::new(MapConfig::from_params(&params));
    back.restore(cmar_mapping::MapMemory::decode(cmar_mapping::MEMORY_VERSION, &bytes).unwrap())
        .unwrap();
    let (a, b) = (mapper.bev().unwrap(), back.bev().unwrap());
    assert_eq!(a.geometry(), b.geometry());
    assert_eq!(a.cells(), b.cells());
    assert_eq!(a.explored_cells(), b.explored_cells());
    assert_eq!(a.bounds(), b.bounds());
    for i in 0..a.geometry().len() {
        assert_eq!(a.is_wall(i), b.is_wall(i), "wall {i}");
        assert_eq!(a.inflated(i), b.inflated(i), "inflation {i}");
        assert_eq!(a.traversal(i), b.traversal(i), "passage {i}");
        if a.cell(i) == Cell::Occupied {
            assert_eq!(a.span(i), b.span(i), "heights {i}");
        }
    }
    assert!(a.cells().iter().filter(|&&c| c == Cell::Occupied).count() > 30);
    assert_eq!(
        back.memory(),
        saved,
        "saving what was restored gives the same memory"
    );

    // Made with another resolution: refused whole, the mapper left as it was.
    let mut coarse = params.clone();
    coarse.map.resolution *= 2.0;
    let mut other = Mapper::new(MapConfig::from_params(&coarse));
    let err = other.restore(saved.clone()).unwrap_err();
    assert!(err.contains("the parameters make"), "{err}");
    assert!(other.bev().is_none());
    let err =
        cmar_mapping::MapMemory::decode(cmar_mapping::MEMORY_VERSION + 1, &bytes).unwrap_err();
    assert!(err.contains("version 2"), "{err}");
}
