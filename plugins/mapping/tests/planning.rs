//! A* paths on painted grids: lengths, walls, snapping and object goals.

use cmar_mapping::{grid::bresenham, Bev, Goal, MapConfig, MapError, Mapper, Planner};
use cmar_msgs::{Aabb3, Cell, ObjectObservations, ObservedObject, PathGoal, PathRequest, Pose2};
use cmar_node::Params;

fn cfg() -> MapConfig {
    MapConfig::from_params(&Params::default())
}

/// Paints every cell whose centre lies in the rectangle.
fn paint(bev: &mut Bev, min: [f64; 2], max: [f64; 2], cell: Cell) {
    let g = *bev.geometry();
    let (lo, hi) = (g.cell_of(min), g.cell_of(max));
    for r in lo.1.max(0)..=hi.1.min(g.height as i32 - 1) {
        for c in lo.0.max(0)..=hi.0.min(g.width as i32 - 1) {
            let p = g.centre_of((c, r));
            if (min[0]..=max[0]).contains(&p[0]) && (min[1]..=max[1]).contains(&p[1]) {
                bev.set((c, r), cell);
            }
        }
    }
}

/// Marks as wall every cell whose centre satisfies `is_wall`.
fn paint_walls(bev: &mut Bev, is_wall: impl Fn([f64; 2]) -> bool) {
    let g = *bev.geometry();
    for r in 0..g.height as i32 {
        for c in 0..g.width as i32 {
            if is_wall(g.centre_of((c, r))) {
                bev.set_wall((c, r));
            }
        }
    }
}

fn free_bev() -> Bev {
    let mut bev = Bev::new(cfg().bev, [0.0, 0.0]);
    paint(&mut bev, [-10.0, -10.0], [10.0, 10.0], Cell::Free);
    bev
}

/// Every cell along every segment of the path, sampled every few centimetres.
fn crosses_blocked(bev: &Bev, waypoints: &[[f64; 2]]) -> bool {
    let g = bev.geometry();
    waypoints.windows(2).any(|w| {
        let d = (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]);
        let n = (d / 0.01).ceil() as usize + 1;
        (0..=n).any(|k| {
            let t = k as f64 / n as f64;
            let p = [
                w[0][0] + t * (w[1][0] - w[0][0]),
                w[0][1] + t * (w[1][1] - w[0][1]),
            ];
            let i = g.index(g.cell_of(p));
            bev.cell(i) == Cell::Occupied
        })
    })
}

#[test]
fn on_an_empty_grid_the_path_is_the_straight_line() {
    let mut planner = Planner::new(cfg().bev.resolution);
    let unexplored = Bev::new(cfg().bev, [0.0, 0.0]);
    for bev in [free_bev(), unexplored] {
        for (from, to) in [
            ([0.12, -0.07], [7.31, 4.13]),
            ([-3.0, 2.0], [5.0, -6.0]),
            ([0.0, 0.0], [0.0, 9.0]),
            ([1.0, 1.0], [1.01, 1.02]),
        ] {
            let reply = planner.plan(&bev, from, &Goal::Point(to));
            let len = reply.length.expect("a path");
            let straight = (to[0] - from[0]).hypot(to[1] - from[1]);
            assert!(
                (len - straight).abs() <= 0.05,
                "{from:?}->{to:?}: {len} vs {straight}"
            );
            assert_eq!(reply.waypoints.first(), Some(&from));
            assert_eq!(reply.waypoints.last(), Some(&to));
        }
    }
}

#[test]
fn no_path_goes_through_a_wall_and_one_goes_around_it() {
    let mut bev = free_bev();
    paint(&mut bev, [2.0, -3.0], [2.05, 3.0], Cell::Occupied);
    let mut planner = Planner::new(cfg().bev.resolution);
    let reply = planner.plan(&bev, [0.0, 0.0], &Goal::Point([4.0, 0.0]));
    let len = reply.length.expect("a way around");
    // Around the end of the wall: at least up 3.35 m and back down.
    let detour = 2.0 * (2.0f64.hypot(3.35));
    assert!(len >= detour - 0.05, "{len} < {detour}");
    assert!(len < detour + 1.0, "{len}");
    assert!(
        !crosses_blocked(&bev, &reply.waypoints),
        "{:?}",
        reply.waypoints
    );

    // A wall across the whole grid: no path at all.
    let g = *bev.geometry();
    let top = g.origin[1] + g.height as f64 * g.resolution;
    paint(&mut bev, [2.0, g.origin[1]], [2.05, top], Cell::Occupied);
    let reply = planner.plan(&bev, [0.0, 0.0], &Goal::Point([4.0, 0.0]));
    assert_eq!(reply.length, None);
    assert!(reply.waypoints.is_empty());
}

#[test]
fn starts_and_goals_inside_the_inflation_are_snapped_out() {
    let mut bev = free_bev();
    paint(&mut bev, [1.0, -2.0], [1.05, 2.0], Cell::Occupied);
    let mut planner = Planner::new(cfg().bev.resolution);
    // Start 0.15 m from the wall, goal on the wall itself.
    let reply = planner.plan(&bev, [0.85, 0.0], &Goal::Point([1.0, 0.5]));
    let len = reply.length.expect("snapped");
    assert!(len < 1.0, "{len}");
    let end = reply.waypoints.last().unwrap();
    assert!(end[0] < 1.0 - 0.3, "{end:?}");
    // A goal deep inside a large obstacle is refused, not moved across the map.
    paint(&mut bev, [4.0, -4.0], [8.0, 4.0], Cell::Occupied);
    let reply = planner.plan(&bev, [0.0, 0.0], &Goal::Point([6.0, 0.0]));
    assert_eq!(reply.length, None);
}

fn observed(instance: u32, bbox: Aabb3) -> ObjectObservations {
    ObjectObservations {
        stamp: 0.0,
        robot: Pose2::default(),
        objects: vec![ObservedObject {
            instance,
            category: "cabinet".into(),
            bbox,
            openable: true,
            open: false,
            pixels: 100,
            seen: true,
        }],
        container_view: None,
    }
}

/// A mapper whose map is free floor 20 m across, the robot at the origin.
fn mapper_on_free_floor() -> Mapper {
    let mut mapper = Mapper::new(cfg());
    mapper.set_robot(Pose2::new(0.0, 0.0, 0.0));
    let bev = mapper.bev_or_create([0.0, 0.0]);
    paint(bev, [-10.0, -10.0], [10.0, 10.0], Cell::Free);
    mapper
}

/// Observes object `instance` with the box `min`..`max` (z from 0 to 0.9 m) and plans
/// from the origin to it.
fn path_to_box(
    mapper: &mut Mapper,
    instance: u32,
    min: [f64; 2],
    max: [f64; 2],
) -> cmar_msgs::PathReply {
    let bbox = Aabb3 {
        min: [min[0], min[1], 0.0],
        max: [max[0], max[1], 0.9],
    };
    mapper.observe_objects(&observed(instance, bbox));
    mapper
        .path(&PathRequest {
            from: [0.0, 0.0],
            goal: PathGoal::Object(instance),
        })
        .unwrap()
}

#[test]
fn an_object_goal_ends_next_to_its_box_on_the_near_side() {
    let mut mapper = mapper_on_free_floor();
    let bev = mapper.bev_or_create([0.0, 0.0]);
    // A cabinet against a wall that runs along x = 3.6 .. 3.65.
    paint(bev, [3.6, -4.0], [3.65, 4.0], Cell::Occupied);
    paint(bev, [3.0, -0.4], [3.6, 0.4], Cell::Occupied);
    let (min, max) = ([3.0, -0.4], [3.6, 0.4]);
    let reply = path_to_box(&mut mapper, 30, min, max);
    let len = reply.length.expect("a path to the cabinet");
    let end = *reply.waypoints.last().unwrap();
    let reach = Params::default().fetch.reach;
    let dx = (min[0] - end[0]).max(end[0] - max[0]).max(0.0);
    let dy = (min[1] - end[1]).max(end[1] - max[1]).max(0.0);
    let d = dx.hypot(dy);
    assert!(d <= reach, "{end:?} is {d} m from the box");
    // Near-nearest reachable: just outside the inflation, in front of the cabinet.
    assert!(d < 0.35 + 0.15 + 0.05, "{end:?} is {d} m from the box");
    assert!(end[0] < 3.0, "{end:?}");
    assert!((len - 2.6).abs() < 0.3, "{len}");
    assert!(reply.reaches, "{reply:?}");

    let unknown = mapper.path(&PathRequest {
        from: [0.0, 0.0],
        goal: PathGoal::Object(99),
    });
    assert_eq!(unknown, Err(MapError::UnknownObject(99)));
    let bad = mapper.path(&PathRequest {
        from: [f64::NAN, 0.0],
        goal: PathGoal::Point([1.0, 0.0]),
    });
    assert!(matches!(bad, Err(MapError::BadRequest(_))));
}

#[test]
fn an_object_behind_a_closed_door_gets_a_path_that_does_not_reach_it() {
    let mut mapper = mapper_on_free_floor();
    let bev = mapper.bev_or_create([0.0, 0.0]);
    // A closed room x 2 .. 6, y -2 .. 2 (its door shut: the walls are unbroken).
    paint(bev, [2.0, -2.0], [6.0, -1.95], Cell::Occupied);
    paint(bev, [2.0, 1.95], [6.0, 2.0], Cell::Occupied);
    paint(bev, [2.0, -2.0], [2.05, 2.0], Cell::Occupied);
    paint(bev, [5.95, -2.0], [6.0, 2.0], Cell::Occupied);
    // A cabinet in its middle, more than reach from any cell outside.
    let reply = path_to_box(&mut mapper, 31, [3.8, -0.3], [4.2, 0.3]);
    // Actuation can still drive as close as the map allows: to the wall.
    let end = *reply.waypoints.last().expect("a path towards the room");
    assert!(end[0] < 2.0, "{end:?}");
    assert!(reply.length.is_some());
    assert!(!reply.reaches, "{reply:?}");
}

/// A door observation: the box `min`..`max` (2 m tall), open or closed.
fn door(instance: u32, min: [f64; 2], max: [f64; 2], open: bool) -> ObjectObservations {
    let mut obs = observed(
        instance,
        Aabb3 {
            min: [min[0], min[1], 0.0],
            max: [max[0], max[1], 2.0],
        },
    );
    obs.objects[0].category = "door".into();
    obs.objects[0].open = open;
    obs
}

#[test]
fn an_opened_door_opens_the_doorway_on_the_map() {
    let mut mapper = mapper_on_free_floor();
    let bev = mapper.bev_or_create([0.0, 0.0]);
    let g = *bev.geometry();
    // A room x 2 .. 6, y -2 .. 2 with wall cells all round, and a 0.9 m doorway in its
    // west wall (y -0.45 .. 0.45) shut by a panel the frames marked occupied.
    let doorway = |p: [f64; 2]| p[0] <= 2.05 && (-0.45..=0.45).contains(&p[1]);
    paint_walls(bev, |p| {
        let in_box = (2.0..=6.0).contains(&p[0]) && (-2.0..=2.0).contains(&p[1]);
        let inner = (2.05..=5.95).contains(&p[0]) && (-1.95..=1.95).contains(&p[1]);
        in_box && !inner && !doorway(p)
    });
    paint(bev, [2.0, -0.45], [2.05, 0.45], Cell::Occupied);
    let (door_min, door_max) = ([2.0, -0.5], [2.05, 0.5]);
    mapper.observe_objects(&door(40, door_min, door_max, false));
    let shut = path_to_box(&mut mapper, 31, [3.8, -0.3], [4.2, 0.3]);
    assert!(!shut.reaches, "{shut:?}");

    mapper.observe_objects(&door(40, door_min, door_max, true));
    let bev = mapper.bev().unwrap();
    for r in 0..g.height as i32 {
        for c in 0..g.width as i32 {
            let p = g.centre_of((c, r));
            let i = g.index((c, r));
            if p[0] <= 2.05 && p[0] >= 2.0 && (-0.45..=0.45).contains(&p[1]) {
                assert_ne!(bev.cell(i), Cell::Occupied, "doorway cell {p:?}");
            }
            // The walls either side of the doorway stand.
            if (2.0..=2.05).contains(&p[0]) && (0.55..=2.0).contains(&p[1]) {
                assert!(bev.is_wall(i), "wall cell {p:?}");
            }
        }
    }
    let open = path_to_box(&mut mapper, 31, [3.8, -0.3], [4.2, 0.3]);
    assert!(open.reaches, "{open:?}");
    let end = *open.waypoints.last().unwrap();
    assert!(end[0] > 2.05, "{end:?}");
}

#[test]
fn an_object_is_not_reached_through_a_wall() {
    let mut mapper = mapper_on_free_floor();
    let bev = mapper.bev_or_create([0.0, 0.0]);
    // A wall along x = 3.5 .. 3.55 with an opening at y 3 .. 4, and a desk right
    // behind it: within arm's reach across the wall, but the way is round by the gap.
    paint_walls(bev, |p| {
        (3.5..=3.55).contains(&p[0]) && !(3.0..=4.0).contains(&p[1])
    });
    paint(bev, [3.6, -0.5], [4.3, 0.5], Cell::Occupied);
    let reply = path_to_box(&mut mapper, 32, [3.6, -0.5], [4.3, 0.5]);
    assert!(reply.reaches, "{reply:?}");
    let end = *reply.waypoints.last().unwrap();
    assert!(end[0] > 3.55, "reached through the wall from {end:?}");
    // Round by the opening: up to y = 3 and back down, not the 3 m straight across.
    let len = reply.length.unwrap();
    assert!(len > 7.0, "{len}");
}

#[test]
fn known_free_space_is_preferred_to_the_unknown() {
    // A free corridor that bends, through unexplored space: the path keeps to it.
    let mut bev = Bev::new(cfg().bev, [0.0, 0.0]);
    paint(&mut bev, [-0.5, -0.5], [5.5, 0.5], Cell::Free);
    paint(&mut bev, [4.5, -0.5], [5.5, 5.5], Cell::Free);
    let mut planner = Planner::new(cfg().bev.resolution);
    let reply = planner.plan(&bev, [0.0, 0.0], &Goal::Point([5.0, 5.0]));
    let len = reply.length.unwrap();
    // Cutting the inside corner of the 1 m corridor: 2 * hypot(4.5, 0.5) = 9.06 m.
    assert!((9.0..9.5).contains(&len), "{len}");
    // Every cell each segment runs through (its Bresenham line) is known free.
    let g = *bev.geometry();
    for w in reply.waypoints.windows(2) {
        bresenham(g.cell_of(w[0]), g.cell_of(w[1]), |xy, _, _| {
            assert_eq!(bev.get(xy), Some(Cell::Free), "{w:?} at {xy:?}");
            true
        });
    }
}

/// The planner remembers replies within a map state: a remembered reply must be the one
/// a fresh planner gives, also after a change to the wall layer alone (occupied cells
/// seen to be wall), which changes what an arm reaches but no cell.
#[test]
fn a_remembered_reply_is_a_fresh_planners_reply() {
    let mut bev = free_bev();
    let res = bev.geometry().resolution;
    // A desk in a block of furniture, within reach only across a thin wall (with an
    // opening far off); the wall is first only occupied.
    let in_wall = |p: [f64; 2]| (3.5..=3.55).contains(&p[0]) && !(3.0..=4.0).contains(&p[1]);
    let g = *bev.geometry();
    for r in 0..g.height as i32 {
        for c in 0..g.width as i32 {
            if in_wall(g.centre_of((c, r))) {
                bev.set((c, r), Cell::Occupied);
            }
        }
    }
    paint(&mut bev, [3.6, -1.5], [5.3, 1.5], Cell::Occupied);
    let goal = Goal::Footprint {
        min: [3.6, -0.5],
        max: [4.3, 0.5],
        reach: 0.8,
    };
    let mut planner = Planner::new(res);
    let across = planner.plan(&bev, [0.0, 0.0], &goal);
    assert!(across.reaches, "{across:?}");
    assert_eq!(across, Planner::new(res).plan(&bev, [0.0, 0.0], &goal));
    assert_eq!(across, planner.plan(&bev, [0.0, 0.0], &goal));
    paint_walls(&mut bev, in_wall);
    let walled = planner.plan(&bev, [0.0, 0.0], &goal);
    assert!(!walled.reaches, "{walled:?}");
    assert_eq!(walled, Planner::new(res).plan(&bev, [0.0, 0.0], &goal));
}
