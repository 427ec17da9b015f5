//! The Voronoi graph, room segmentation, object nodes and frontier labels on painted maps.

use cmar_mapping::grid::supercover;
use cmar_mapping::rooms::{by_constriction, by_doors};
use cmar_mapping::voronoi::{build, GraphScratch};
use cmar_mapping::{Bev, MapConfig, Mapper, RoomSegmentation};
use cmar_msgs::{
    Aabb3, Cell, FrontierKind, ObjectObservations, ObservedObject, PathGoal, PathRequest, Pose2,
};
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

/// Two 4 m × 4 m rooms side by side, x in [0, 8], one 1 m door in the middle wall at
/// y in [1.5, 2.5]; walls one cell (5 cm) thick.
fn two_rooms(bev: &mut Bev) {
    paint(bev, [0.0, 0.0], [8.0, 4.0], Cell::Free);
    for (min, max) in [
        ([0.0, 0.0], [8.0, 0.05]),
        ([0.0, 3.95], [8.0, 4.0]),
        ([0.0, 0.0], [0.05, 4.0]),
        ([7.95, 0.0], [8.0, 4.0]),
        ([3.975, 0.0], [4.025, 1.5]),
        ([3.975, 2.5], [4.025, 4.0]),
    ] {
        paint(bev, min, max, Cell::Occupied);
    }
}

fn observed(instance: u32, category: &str, min: [f64; 3], max: [f64; 3]) -> ObservedObject {
    ObservedObject {
        instance,
        category: category.into(),
        bbox: Aabb3 { min, max },
        openable: false,
        open: false,
        pixels: 100,
        seen: true,
    }
}

#[test]
fn two_rooms_with_one_door_are_two_rooms() {
    let mut bev = Bev::new(cfg().bev, [4.0, 2.0]);
    two_rooms(&mut bev);
    let g = build(&bev, &mut GraphScratch::default());
    assert!(
        g.nodes.len() >= 6,
        "a graph spanning both rooms: {}",
        g.nodes.len()
    );
    let xs: Vec<f64> = g.nodes.iter().map(|n| n.position[0]).collect();
    assert!(xs.iter().any(|&x| x < 3.0) && xs.iter().any(|&x| x > 5.0));

    let seg = by_doors(&g, &[[4.0, 2.0]]);
    assert_eq!(seg.rooms, 2, "door-based: exactly two rooms");
    // Each room lies on one side of the wall.
    for side in 0..2u32 {
        let on_side: Vec<f64> = g
            .nodes
            .iter()
            .zip(&seg.room_of)
            .filter(|(_, r)| **r == Some(side))
            .map(|(n, _)| n.position[0])
            .collect();
        assert!(
            on_side.iter().all(|&x| x < 4.0) || on_side.iter().all(|&x| x > 4.0),
            "room {side} straddles the wall: {on_side:?}"
        );
    }
    // Without a door there is one room; the clearance baseline also finds the narrow
    // doorway.
    assert_eq!(by_doors(&g, &[]).rooms, 1);
    assert_eq!(by_constriction(&g).rooms, 2);
}

#[test]
fn no_edge_crosses_an_occupied_cell_and_every_object_node_is_reachable() {
    let mut mapper = Mapper::new(cfg());
    let bev = mapper.bev_or_create([4.0, 2.0]);
    two_rooms(bev);
    // Furniture, a diagonal one-cell wall and a thin pillar.
    paint(bev, [1.0, 1.0], [2.0, 1.6], Cell::Occupied);
    paint(bev, [5.5, 2.8], [7.0, 3.2], Cell::Occupied);
    paint(bev, [2.8, 3.0], [2.85, 3.05], Cell::Occupied);
    let g = *bev.geometry();
    for k in 0..30 {
        let p = [5.0 + 0.05 * k as f64, 0.3 + 0.05 * k as f64];
        bev.set(g.cell_of(p), Cell::Occupied);
    }
    mapper.set_robot(Pose2 {
        x: 3.0,
        y: 2.0,
        yaw: 0.0,
    });
    mapper.observe_objects(&ObjectObservations {
        stamp: 0.0,
        robot: Pose2 {
            x: 3.0,
            y: 2.0,
            yaw: 0.0,
        },
        objects: vec![
            observed(7, "table", [1.0, 1.0, 0.0], [2.0, 1.6, 0.75]),
            observed(8, "shelf", [5.5, 2.8, 0.0], [7.0, 3.2, 1.0]),
            observed(9, "door", [3.95, 1.5, 0.0], [4.05, 2.5, 2.0]),
        ],
        container_view: None,
    });
    let topo = mapper.rebuild_topology().cloned().expect("a map");
    let bev = mapper.bev().expect("a map");
    assert!(!topo.graph.edges.is_empty());
    for &(a, b, _) in &topo.graph.edges {
        let (ca, cb) = (
            topo.graph.nodes[a as usize].cell,
            topo.graph.nodes[b as usize].cell,
        );
        let clear = supercover(ca, cb, |xy| bev.get(xy) != Some(Cell::Occupied));
        assert!(
            clear,
            "edge {a}-{b} from {ca:?} to {cb:?} crosses an obstacle"
        );
    }
    assert_eq!(
        topo.segmentation.rooms, 2,
        "the door object splits the rooms"
    );
    let placed: Vec<u32> = topo.object_nodes.iter().map(|o| o.0).collect();
    assert_eq!(placed, vec![7, 8, 9]);
    for &(instance, node) in &topo.object_nodes {
        let n = &topo.graph.nodes[node as usize];
        let reply = mapper
            .path(&PathRequest {
                from: [3.0, 2.0],
                goal: PathGoal::Point(n.position),
            })
            .expect("a valid request");
        assert!(
            reply.length.is_some(),
            "node {node} of object {instance} unreachable"
        );
    }
    // The shelf on the right room's wall gets a node of the right room.
    let shelf_node = topo.object_nodes.iter().find(|o| o.0 == 8).map(|o| o.1);
    let shelf = &topo.graph.nodes[shelf_node.expect("placed") as usize];
    assert!(
        shelf.position[0] > 4.0,
        "shelf node at {:?}",
        shelf.position
    );
    // The message carries the same graph.
    let msg = mapper.topology(1.0);
    assert_eq!(msg.nodes.len(), topo.graph.nodes.len());
    assert_eq!(msg.rooms.len(), 2);
    assert_eq!(msg.object_nodes, topo.object_nodes);
}

#[test]
fn a_fully_explored_map_has_no_frontier() {
    let mut mapper = Mapper::new(cfg());
    two_rooms(mapper.bev_or_create([4.0, 2.0]));
    mapper.set_robot(Pose2 {
        x: 2.0,
        y: 2.0,
        yaw: 0.0,
    });
    assert!(mapper.frontiers().is_empty());
    let msg = mapper.topology(0.0);
    assert!(msg.frontiers.is_empty());
    assert!(!msg.nodes.is_empty());
}

#[test]
fn frontiers_lead_out_through_an_open_door_and_stay_within_a_hole() {
    let mut mapper = Mapper::new(cfg());
    let bev = mapper.bev_or_create([4.0, 2.0]);
    two_rooms(bev);
    // The right room is unseen beyond the doorway; the left one has an unseen pocket.
    paint(bev, [4.03, 0.05], [7.95, 3.95], Cell::Unexplored);
    paint(bev, [1.0, 2.6], [1.6, 3.2], Cell::Unexplored);
    mapper.set_robot(Pose2 {
        x: 2.0,
        y: 2.0,
        yaw: 0.0,
    });
    mapper.observe_objects(&ObjectObservations {
        stamp: 0.0,
        robot: Pose2 {
            x: 2.0,
            y: 2.0,
            yaw: 0.0,
        },
        objects: vec![observed(9, "door", [3.95, 1.5, 0.0], [4.05, 2.5, 2.0])],
        container_view: None,
    });
    let msg = mapper.topology(0.0);
    assert_eq!(msg.frontiers.len(), 2, "{:?}", msg.frontiers);
    let door = msg
        .frontiers
        .iter()
        .find(|f| f.centre[0] > 3.5)
        .expect("the doorway frontier");
    let pocket = msg
        .frontiers
        .iter()
        .find(|f| f.centre[0] < 2.0)
        .expect("the pocket frontier");
    assert_eq!(door.kind, FrontierKind::LeadingOut);
    assert_eq!(pocket.kind, FrontierKind::Within);
    assert!(pocket.room.is_some());
    assert_eq!(pocket.room, msg.rooms.first().map(|r| r.id));
}

#[test]
fn the_config_selects_the_segmentation() {
    let mut params = Params::default();
    params.map.segmentation = RoomSegmentation::Constriction;
    let mut mapper = Mapper::new(MapConfig::from_params(&params));
    two_rooms(mapper.bev_or_create([4.0, 2.0]));
    // No door object at all: only the constriction cut can split the rooms.
    let topo = mapper.rebuild_topology().expect("a map");
    assert_eq!(topo.segmentation.rooms, 2);
}

/// The rebuild finds the node clearances in the pool while it cuts the door rooms: the
/// graph it keeps is the graph the plain build gives, clearances included.
#[test]
fn the_rebuild_fills_in_the_clearances() {
    let mut mapper = Mapper::new(cfg());
    two_rooms(mapper.bev_or_create([4.0, 2.0]));
    let want = build(mapper.bev().expect("a map"), &mut GraphScratch::default());
    let topo = mapper.rebuild_topology().expect("a map");
    assert!(!topo.graph.nodes.is_empty());
    assert!(topo
        .graph
        .nodes
        .iter()
        .all(|n| n.clearance > 0.0 && n.clearance < 2.0));
    assert_eq!(topo.graph, want);
}

/// One scratch through a map that grows, changes and shrinks its explored box: every
/// graph is the graph a fresh scratch builds (the scratch keeps per-cell state between
/// rebuilds: the thinning's trace and the skeleton's vertex ids).
#[test]
fn a_reused_scratch_builds_what_a_fresh_one_does() {
    let mut bev = Bev::new(cfg().bev, [4.0, 2.0]);
    let mut kept = GraphScratch::default();
    let steps: [(&[f64; 2], &[f64; 2], Cell); 5] = [
        (&[0.0, 0.0], &[3.0, 3.0], Cell::Free),
        (&[0.0, 0.0], &[8.0, 4.0], Cell::Free),
        (&[2.0, 1.0], &[2.5, 1.4], Cell::Occupied),
        (&[5.0, 0.0], &[8.0, 4.0], Cell::Unexplored),
        (&[0.0, 2.0], &[1.0, 4.0], Cell::Unexplored),
    ];
    for (k, (min, max, cell)) in steps.into_iter().enumerate() {
        paint(&mut bev, *min, *max, cell);
        let reused = build(&bev, &mut kept);
        let fresh = build(&bev, &mut GraphScratch::default());
        assert!(!fresh.nodes.is_empty(), "step {k}: a graph");
        assert_eq!(reused, fresh, "step {k}");
    }
}
