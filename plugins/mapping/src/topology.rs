//! The navigation topology derived from one map state: the Voronoi graph, its rooms,
//! the graph node of every object, and the room footprints (`footprints`) that decide
//! whether a frontier leads out of its room. Built at once by [`Topology::build`]; the mapper keeps
//! it until the next rebuild and labels each frame's fresh frontiers with it.

use std::collections::BTreeMap;

use cmar_msgs::{Cell, Frontier, FrontierKind, GraphEdge, GraphNode, MapRoom, MapTopology};

use crate::bev::Bev;
use crate::footprints::{Footprints, SharedRegions};
use crate::rooms::{by_constriction, by_doors, distances, RoomSegmentation, Segmentation};
use crate::voronoi::{build_deferred, set_clearances, GraphScratch, VoronoiGraph};

/// MoMa-LLM: an object is attached to a node within this distance (metres) ...
pub const OBJECT_NODE_RADIUS_M: f64 = 2.5;
/// ... scored by graph distance from the viewpoint's node plus (object–node distance)^1.3.
pub const OBJECT_DISTANCE_EXPONENT: f64 = 1.3;

/// An object as the topology needs it: where it is, and where it was seen from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectPlace {
    pub instance: u32,
    pub centre: [f64; 2],
    pub viewpoint: [f64; 2],
}

/// Everything mapping derives from the graph at one rebuild.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Topology {
    pub graph: VoronoiGraph,
    pub segmentation: Segmentation,
    pub room_centres: Vec<[f64; 2]>,
    /// (instance, node), by instance.
    pub object_nodes: Vec<(u32, u32)>,
    footprints: Footprints,
}

impl Topology {
    /// The graph of `bev`, its rooms by `mode` (doors: centres of seen door objects), and
    /// the node of each object; `regions` are `bev`'s unexplored regions, which another
    /// thread may be flooding meanwhile.
    pub fn build(
        bev: &Bev,
        objects: &[ObjectPlace],
        doors: &[[f64; 2]],
        mode: RoomSegmentation,
        scratch: &mut GraphScratch,
        regions: &SharedRegions<'_>,
    ) -> Self {
        // On the calling thread, which has just integrated the frame and holds the map in
        // its cache: handing the floods to other threads was slower on two cores than doing
        // them here one after another. Only the object nodes, which need nothing but the
        // graph, and the node clearances, which need only the map, are handed to the pool
        // while the rooms and their footprints are found.
        let (mut graph, clearances) = build_deferred(bev, scratch);
        // The constriction rooms are cut by clearance: then it is needed first.
        let deferred = !matches!(mode, RoomSegmentation::Constriction);
        if !deferred {
            clearances.fill(&mut graph);
        }
        let (mut object_nodes, mut clearance) = (Vec::new(), None);
        let (segmentation, footprints) = rayon::in_place_scope(|s| {
            s.spawn(|_| object_nodes = assign_objects(&graph, objects));
            if deferred {
                s.spawn(|_| clearance = Some(clearances.compute()));
            }
            let segmentation = match mode {
                RoomSegmentation::Doors => by_doors(&graph, doors),
                RoomSegmentation::Constriction => by_constriction(&graph),
            };
            let footprints = Footprints::build(regions.take(), &graph, &segmentation);
            (segmentation, footprints)
        });
        if let Some(clearance) = clearance {
            set_clearances(&mut graph, clearance);
        }
        let room_centres = centres(&graph, &segmentation);
        Self {
            graph,
            segmentation,
            room_centres,
            object_nodes,
            footprints,
        }
    }

    /// The room of the node nearest to `p` among nodes in a room.
    pub fn room_at(&self, p: [f64; 2]) -> Option<u32> {
        let mut best: Option<(f64, u32)> = None;
        for (n, r) in self.graph.nodes.iter().zip(&self.segmentation.room_of) {
            if let Some(r) = r {
                let d = (n.position[0] - p[0]).powi(2) + (n.position[1] - p[1]).powi(2);
                if best.is_none_or(|b| d < b.0) {
                    best = Some((d, *r));
                }
            }
        }
        best.map(|b| b.1)
    }

    /// Kind and room of a frontier cluster (grid cells, its medoid): its room is the
    /// room nearest its medoid; it leads out when any unexplored 4-neighbour of its cells
    /// lies outside that room's hole-filled footprint.
    pub fn label_frontier(
        &self,
        bev: &Bev,
        cells: &[u32],
        medoid: usize,
    ) -> (FrontierKind, Option<u32>) {
        let geom = bev.geometry();
        let room = self.room_at(geom.centre_of(geom.cell_at(medoid)));
        let out = cells.iter().any(|&i| {
            let (c, r) = geom.cell_at(i as usize);
            [(1, 0), (-1, 0), (0, 1), (0, -1)].iter().any(|(dc, dr)| {
                geom.index_checked((c + dc, r + dr)).is_some_and(|j| {
                    bev.cell(j) == Cell::Unexplored && self.footprints.leads_out(bev, j, room)
                })
            })
        });
        let kind = if out {
            FrontierKind::LeadingOut
        } else {
            FrontierKind::Within
        };
        (kind, room)
    }

    /// The topology message.
    pub fn to_msg(
        &self,
        stamp: f64,
        frontiers: Vec<Frontier>,
        explored_fraction: f64,
    ) -> MapTopology {
        let nodes = self
            .graph
            .nodes
            .iter()
            .enumerate()
            .map(|(i, n)| GraphNode {
                id: i as u32,
                position: n.position,
                room: self.segmentation.room_of[i],
            })
            .collect();
        let edges = self
            .graph
            .edges
            .iter()
            .map(|&(a, b, length)| GraphEdge { a, b, length })
            .collect();
        let mut members: Vec<Vec<u32>> = vec![Vec::new(); self.segmentation.rooms];
        for (i, r) in self.segmentation.room_of.iter().enumerate() {
            if let Some(r) = r {
                members[*r as usize].push(i as u32);
            }
        }
        let rooms = members
            .into_iter()
            .enumerate()
            .map(|(id, nodes)| MapRoom {
                id: id as u32,
                centre: self.room_centres[id],
                nodes,
            })
            .collect();
        MapTopology {
            stamp,
            nodes,
            edges,
            rooms,
            frontiers,
            object_nodes: self.object_nodes.clone(),
            explored_fraction,
        }
    }
}

/// Each room's centre: its node nearest to the mean of its nodes.
fn centres(g: &VoronoiGraph, seg: &Segmentation) -> Vec<[f64; 2]> {
    let mut sum = vec![[0.0f64; 3]; seg.rooms];
    for (n, r) in g.nodes.iter().zip(&seg.room_of) {
        if let Some(r) = r {
            let s = &mut sum[*r as usize];
            s[0] += n.position[0];
            s[1] += n.position[1];
            s[2] += 1.0;
        }
    }
    let mut best = vec![(f64::INFINITY, [0.0, 0.0]); seg.rooms];
    for (n, r) in g.nodes.iter().zip(&seg.room_of) {
        if let Some(r) = r {
            let s = sum[*r as usize];
            let m = [s[0] / s[2], s[1] / s[2]];
            let d = (n.position[0] - m[0]).powi(2) + (n.position[1] - m[1]).powi(2);
            let b = &mut best[*r as usize];
            if d < b.0 {
                *b = (d, n.position);
            }
        }
    }
    best.into_iter().map(|b| b.1).collect()
}

/// MoMa-LLM's object-to-node assignment: among nodes within `OBJECT_NODE_RADIUS_M`, the
/// lowest graph distance from the node nearest the viewpoint plus the object–node
/// distance to the power 1.3; objects far from every node get none.
pub fn assign_objects(g: &VoronoiGraph, objects: &[ObjectPlace]) -> Vec<(u32, u32)> {
    let adj = g.adjacency();
    // One Dijkstra per distinct viewpoint node.
    let mut from: BTreeMap<u32, Vec<f64>> = BTreeMap::new();
    let mut out = Vec::new();
    for o in objects {
        let Some(vp) = g.nearest(o.viewpoint) else {
            return Vec::new();
        };
        let dist = from.entry(vp).or_insert_with(|| distances(&adj, vp));
        let mut best: Option<(f64, u32)> = None;
        for (i, n) in g.nodes.iter().enumerate() {
            let (dx, dy) = (n.position[0] - o.centre[0], n.position[1] - o.centre[1]);
            // Cheap rejection first; the exact test below decides.
            if dx * dx + dy * dy > 1.001 * OBJECT_NODE_RADIUS_M * OBJECT_NODE_RADIUS_M {
                continue;
            }
            let d = dx.hypot(dy);
            if d > OBJECT_NODE_RADIUS_M || !dist[i].is_finite() {
                continue;
            }
            let score = dist[i] + d.powf(OBJECT_DISTANCE_EXPONENT);
            if best.is_none_or(|b| score < b.0) {
                best = Some((score, i as u32));
            }
        }
        if let Some((_, node)) = best {
            out.push((o.instance, node));
        }
    }
    out.sort_unstable();
    out
}
