//! Table II's third row and its classification column: CMAR's area-refined segmentation
//! (paper §IV: door-rooms with more than five containers are subdivided by labelling their
//! functional areas as rooms, and every Voronoi node of such a room joins the part of
//! its nearest container) and room classification accuracy (the share of graph nodes
//! whose segment's label is the ground-truth type of the room they lie in).

use std::collections::BTreeMap;

use cmar_mapping::rooms::Segmentation;
use cmar_mapping::VoronoiGraph;
use cmar_msgs::ObservedObject;
use cmar_reasoning::f3dsg::{centre_xy, SceneGraph};
use cmar_reasoning::normalize_category;
use cmar_sim::Scene;

/// A segmentation with a label per segment (`None`: the graph has no label for it).
pub struct Labelled {
    pub seg: Segmentation,
    pub labels: Vec<Option<String>>,
}

/// The door-rooms as they are, labelled by the F3DSG's room layer (question (e) over each
/// room's objects — MoMa-LLM's room labels).
pub fn door_rooms(door: &Segmentation, graph: &SceneGraph) -> Labelled {
    let labels = (0..door.rooms as u32)
        .map(|r| graph.room_label(Some(r)).map(str::to_string))
        .collect();
    Labelled {
        seg: door.clone(),
        labels,
    }
}

/// The door-rooms with every subdivided one (areas carrying `sub_room`) split into its
/// labelled parts; a node of a split room joins the part of its nearest container.
pub fn area_refined(
    nodes: &VoronoiGraph,
    door: &Segmentation,
    graph: &SceneGraph,
    objects: &BTreeMap<u32, ObservedObject>,
) -> Labelled {
    // Per split door-room: (container centre, part label) of every container.
    let mut parts: BTreeMap<u32, Vec<([f64; 2], String)>> = BTreeMap::new();
    for a in &graph.areas {
        let (Some(room), Some(label)) = (a.room, &a.sub_room) else {
            continue;
        };
        for c in &a.containers {
            if let Some(o) = objects.get(c) {
                parts
                    .entry(room)
                    .or_default()
                    .push((centre_xy(&o.bbox), label.clone()));
            }
        }
    }
    let mut ids: BTreeMap<(u32, Option<String>), u32> = BTreeMap::new();
    let mut labels = Vec::new();
    let mut room_of = Vec::with_capacity(door.room_of.len());
    for (node, r) in nodes.nodes.iter().zip(&door.room_of) {
        let Some(r) = *r else {
            room_of.push(None);
            continue;
        };
        let part = parts.get(&r).and_then(|cs| {
            cs.iter()
                .min_by(|a, b| dist(a.0, node.position).total_cmp(&dist(b.0, node.position)))
                .map(|(_, l)| l.clone())
        });
        let key = (r, part.clone());
        let next = ids.len() as u32;
        let id = *ids.entry(key).or_insert_with(|| {
            labels.push(part.or_else(|| graph.room_label(Some(r)).map(str::to_string)));
            next
        });
        room_of.push(Some(id));
    }
    Labelled {
        seg: Segmentation {
            rooms: ids.len(),
            room_of,
        },
        labels,
    }
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// Room classification accuracy: over the nodes in a ground-truth room that have a
/// segment, the share whose segment label names that room's type (case and separators
/// aside: `living_room` = `LivingRoom`). Unlabelled segments count as wrong.
pub fn classification_accuracy(nodes: &VoronoiGraph, l: &Labelled, scene: &Scene) -> f64 {
    let mut n = 0usize;
    let mut hit = 0usize;
    for (node, r) in nodes.nodes.iter().zip(&l.seg.room_of) {
        let (Some(r), Some(gt)) = (r, scene.room_at(node.position)) else {
            continue;
        };
        n += 1;
        let truth = normalize_category(&scene.rooms[gt].room_type);
        if l.labels[*r as usize]
            .as_deref()
            .is_some_and(|label| normalize_category(label) == truth)
        {
            hit += 1;
        }
    }
    if n == 0 {
        0.0
    } else {
        hit as f64 / n as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cmar_mapping::GraphVertex;
    use cmar_msgs::Aabb3;
    use cmar_reasoning::f3dsg::{GraphArea, GraphRoom};

    fn container(instance: u32, x: f64) -> ObservedObject {
        ObservedObject {
            instance,
            category: "cabinet".into(),
            bbox: Aabb3 {
                min: [x - 0.3, 0.0, 0.0],
                max: [x + 0.3, 0.6, 0.9],
            },
            openable: true,
            open: false,
            pixels: 100,
            seen: true,
        }
    }

    fn area(id: usize, containers: Vec<u32>, sub_room: Option<&str>) -> GraphArea {
        GraphArea {
            id,
            room: Some(0),
            function: None,
            reason: String::new(),
            containers,
            others: Vec::new(),
            sub_room: sub_room.map(str::to_string),
        }
    }

    #[test]
    fn an_open_layout_room_splits_at_its_containers_and_keeps_its_labels() {
        // One door-room along x = 0..10 (11 nodes): a kitchen part around x = 1, a living
        // part around x = 9; a second door-room (node at x = 20) is left as it is.
        let mut nodes: Vec<GraphVertex> = (0..=10)
            .map(|x| GraphVertex {
                position: [x as f64, 0.0],
                cell: (x, 0),
                clearance: 1.0,
            })
            .collect();
        nodes.push(GraphVertex {
            position: [20.0, 0.0],
            cell: (20, 0),
            clearance: 1.0,
        });
        let graph = VoronoiGraph {
            nodes,
            edges: Vec::new(),
        };
        let mut room_of = vec![Some(0); 11];
        room_of.push(Some(1));
        let door = Segmentation { room_of, rooms: 2 };
        let objects: BTreeMap<u32, ObservedObject> = [(1, 1.0), (2, 2.0), (3, 9.0)]
            .map(|(i, x)| (i, container(i, x)))
            .into();
        let sg = SceneGraph {
            rooms: vec![
                GraphRoom {
                    id: Some(0),
                    label: "living_room".into(),
                    areas: vec![0, 1],
                },
                GraphRoom {
                    id: Some(1),
                    label: "bedroom".into(),
                    areas: vec![],
                },
            ],
            areas: vec![
                area(0, vec![1, 2], Some("kitchen")),
                area(1, vec![3], Some("living_room")),
            ],
            ..SceneGraph::default()
        };
        let refined = area_refined(&graph, &door, &sg, &objects);
        assert_eq!(refined.seg.rooms, 3);
        let label_of = |node: usize| {
            refined.labels[refined.seg.room_of[node].unwrap() as usize]
                .clone()
                .unwrap()
        };
        // Nearest container decides: x <= 5 is nearer cabinet 2 (x = 2) than cabinet 3.
        for x in 0..=5 {
            assert_eq!(label_of(x), "kitchen", "node at x = {x}");
        }
        for x in 6..=10 {
            assert_eq!(label_of(x), "living_room", "node at x = {x}");
        }
        assert_eq!(label_of(11), "bedroom");
        let plain = door_rooms(&door, &sg);
        assert_eq!(
            plain.labels,
            [Some("living_room".into()), Some("bedroom".into())]
        );
    }
}
