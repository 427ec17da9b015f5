//! `cmar eval rooms`: Table II of the paper — Voronoi graph purity (Eq. 4) of the
//! door-based (MoMa-LLM), constriction-based (Hydra) and CMAR's area-refined room
//! segmentations against the scene's ground-truth rooms, and room classification
//! accuracy of the labelled ones (eval_segments.rs). The map is built the way the robot
//! builds it: frames the head camera renders on a tour of the house (a full turn at every
//! room's centre and on both sides of every door, all doors open) go through perception
//! and mapping; the F3DSG is built from what perception reported.

pub mod containers;
pub mod overlap;
pub mod segments;

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{Context, Result};
use cmar_commonsense::Reasoner;
use cmar_mapping::rooms::{by_constriction, by_doors, Segmentation};
use cmar_mapping::{MapConfig, Mapper, VoronoiGraph};
use cmar_msgs::{ObservedObject, Pose2};
use cmar_node::Params;
use cmar_perception::{Perception, SeenRule};
use cmar_reasoning::f3dsg::GraphBuilder;
use cmar_sim::geom2::point_in_polygon;
use cmar_sim::{Camera, Geometry, Scene, World};

#[derive(clap::Subcommand, Debug)]
pub enum EvalCommand {
    /// Table II: room segmentation purity on scene files.
    #[command(after_help = "Example: cmar eval rooms --houses test")]
    Rooms(RoomsArgs),
    /// Table I: container classification by the Reasoner against the scene files.
    #[command(after_help = "Example: cmar eval containers --houses test")]
    Containers(crate::eval::containers::ContainersArgs),
    /// Independence of the worlds and the reasoner: top-receptacle agreement.
    #[command(after_help = "Example: cmar eval overlap --verbose")]
    Overlap(crate::eval::overlap::OverlapArgs),
}

#[derive(clap::Args, Debug)]
pub struct RoomsArgs {
    /// Houses: `train`, `test`, `procthor` (the splits of `[splits]`), a `.jsonl.gz` of
    /// ProcTHOR houses or scene files (JSON); the fixture house when none is given.
    #[arg(long, num_args = 1.., value_delimiter = ',')]
    pub houses: Vec<String>,
    /// Algorithm parameters (TOML).
    #[arg(long, default_value = "config/cmar.toml")]
    pub params: PathBuf,
    /// Print the per-house rows too.
    #[arg(long)]
    pub verbose: bool,
}

/// Yaw step of the turns on the tour (degrees): the camera's re-render angle.
const TURN_STEP_DEG: f64 = 10.0;
/// Viewpoints beside a door, this far from its centre on either side (metres).
const DOOR_STANDOFF_M: f64 = 0.8;
/// Lattice step when looking for a free spot near a room's centroid (metres).
const SPOT_STEP_M: f64 = 0.2;

/// The tour's camera poses: a full turn in `TURN_STEP_DEG` steps at each viewpoint.
pub fn tour_poses(world: &World) -> Vec<Pose2> {
    let steps = (360.0 / TURN_STEP_DEG).round() as usize;
    tour_viewpoints(world)
        .into_iter()
        .flat_map(|p| {
            (0..steps).map(move |k| Pose2 {
                x: p[0],
                y: p[1],
                yaw: (k as f64 * TURN_STEP_DEG).to_radians(),
            })
        })
        .collect()
}

/// Where the tour stops: each room's free spot nearest its centroid, then both sides of
/// each door; only spots where the base does not collide.
pub fn tour_viewpoints(world: &World) -> Vec<[f64; 2]> {
    let scene = world.scene();
    let mut spots = Vec::new();
    for room in &scene.rooms {
        let n = room.polygon.len() as f64;
        let c = room
            .polygon
            .iter()
            .fold([0.0, 0.0], |a, p| [a[0] + p[0] / n, a[1] + p[1] / n]);
        let mut best: Option<(f64, [f64; 2])> = None;
        for i in -40i32..=40 {
            for j in -40i32..=40 {
                let p = [c[0] + i as f64 * SPOT_STEP_M, c[1] + j as f64 * SPOT_STEP_M];
                let d = (i * i + j * j) as f64;
                if best.is_some_and(|b| d >= b.0) {
                    continue;
                }
                if point_in_polygon(p, &room.polygon) && !world.collides_at(p) {
                    best = Some((d, p));
                }
            }
        }
        spots.extend(best.map(|b| b.1));
    }
    for d in &scene.doors {
        let [a, b] = d.segment;
        let (len, mid) = (
            (b[0] - a[0]).hypot(b[1] - a[1]).max(1e-9),
            [0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])],
        );
        let normal = [-(b[1] - a[1]) / len, (b[0] - a[0]) / len];
        for s in [-1.0, 1.0] {
            let p = [
                mid[0] + s * DOOR_STANDOFF_M * normal[0],
                mid[1] + s * DOOR_STANDOFF_M * normal[1],
            ];
            if !world.collides_at(p) {
                spots.push(p);
            }
        }
    }
    spots
}

/// What a tour step hands to the caller: the frame, the pose it was taken from and what
/// perception made of it.
pub struct TourFrame<'a> {
    pub frame: &'a cmar_msgs::CameraFrame,
    pub pose: Pose2,
    pub objects: &'a cmar_msgs::ObjectObservations,
}

/// The robot's own use of a frame: objects, then pose, then the depth image.
pub fn integrate(mapper: &mut Mapper, t: &TourFrame<'_>) -> Result<()> {
    mapper.observe_objects(t.objects);
    mapper.set_robot(t.pose);
    mapper
        .integrate_frame(t.frame)
        .with_context(|| format!("mapping frame {}", t.frame.seq))?;
    Ok(())
}

/// Maps `scene` from a tour of camera frames (all doors open) into `mapper`: `step` is
/// called with every frame and must integrate it (see [`integrate`]). Returns the number
/// of frames.
pub fn map_by_tour(
    scene: &Scene,
    params: &Params,
    mapper: &mut Mapper,
    mut step: impl FnMut(&mut Mapper, &TourFrame<'_>) -> Result<()>,
) -> Result<usize> {
    let mut scene = scene.clone();
    for d in &mut scene.doors {
        d.open = true;
    }
    let (lo, hi) = scene.bounds();
    let centre = [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])];
    mapper.bev_or_create(centre);
    let world = World::new(
        scene,
        Pose2 {
            x: centre[0],
            y: centre[1],
            yaw: 0.0,
        },
        &params.fetch,
        &params.sim,
    );
    let geo = Geometry::build(&world);
    let camera = Camera::new(&params.camera);
    let mut perception = Perception::new(SeenRule::from_params(&params.camera));
    let mut seq = 0u64;
    for pose in tour_poses(&world) {
        let frame = camera.render(&geo, pose, seq, seq as f64 * params.sim.dt);
        seq += 1;
        let objects = perception
            .observe_frame(&frame, Some(pose))
            .with_context(|| format!("perceiving frame {seq}"))?;
        step(
            mapper,
            &TourFrame {
                frame: &frame,
                pose,
                objects: &objects,
            },
        )?;
    }
    Ok(seq as usize)
}

/// Eq. 4: purity(Ω, C) = (1/N) Σ_k max_j |ω_k ∩ c_j| over the nodes that lie in a
/// ground-truth room and were given a segment (N of them). Returns (purity, N).
pub fn purity(graph: &VoronoiGraph, seg: &Segmentation, scene: &Scene) -> (f64, usize) {
    let rooms = scene.rooms.len();
    let mut counts = vec![vec![0usize; rooms]; seg.rooms];
    let mut n = 0;
    for (node, r) in graph.nodes.iter().zip(&seg.room_of) {
        let (Some(r), Some(gt)) = (r, scene.room_at(node.position)) else {
            continue;
        };
        counts[*r as usize][gt] += 1;
        n += 1;
    }
    if n == 0 {
        return (0.0, 0);
    }
    let hit: usize = counts
        .iter()
        .map(|c| c.iter().copied().max().unwrap_or(0))
        .sum();
    (hit as f64 / n as f64, n)
}

/// One house's row.
#[derive(Debug, Clone)]
pub struct HouseResult {
    pub name: String,
    pub frames: usize,
    pub gt_rooms: usize,
    pub doors_seen: usize,
    pub nodes: usize,
    pub doors: (f64, usize, usize),
    pub constriction: (f64, usize, usize),
    pub refined: (f64, usize, usize),
    /// Room classification accuracy of the door-rooms and of the refined segments.
    pub doors_accuracy: f64,
    pub refined_accuracy: f64,
}

/// Tours one house and scores every segmentation on the same graph.
pub fn evaluate_house(
    scene: &Scene,
    params: &Params,
    reasoner: &Arc<dyn Reasoner>,
) -> Result<HouseResult> {
    let mut mapper = Mapper::new(MapConfig::from_params(params));
    let mut objects: BTreeMap<u32, ObservedObject> = BTreeMap::new();
    let frames = map_by_tour(scene, params, &mut mapper, |m, t| {
        for o in &t.objects.objects {
            objects.insert(o.instance, o.clone());
        }
        integrate(m, t)
    })?;
    let doors = mapper.doors();
    let topo = mapper
        .rebuild_topology()
        .context("the tour mapped nothing")?;
    let g = &topo.graph;
    let d = by_doors(g, &doors);
    let c = by_constriction(g);
    let (pd, nd) = purity(g, &d, scene);
    let (pc, nc) = purity(g, &c, scene);
    // The F3DSG over the door-rooms, as CMAR builds it, with open layouts subdivided.
    let mut door_topology = topo.to_msg(0.0, Vec::new(), 0.0);
    for (n, r) in door_topology.nodes.iter_mut().zip(&d.room_of) {
        n.room = *r;
    }
    let graph = GraphBuilder::new(reasoner.clone(), true, params.cmar.sigma)
        .open_layouts(params.cmar.open_layout_containers)
        .build(&objects, &door_topology)
        .map_err(|e| anyhow::anyhow!("building the F3DSG: {e}"))?;
    let labelled_doors = crate::eval::segments::door_rooms(&d, &graph);
    let refined = crate::eval::segments::area_refined(g, &d, &graph, &objects);
    let (pr, nr) = purity(g, &refined.seg, scene);
    Ok(HouseResult {
        name: scene.name.clone(),
        frames,
        gt_rooms: scene.rooms.len(),
        doors_seen: doors.len(),
        nodes: g.nodes.len(),
        doors: (pd, d.rooms, nd),
        constriction: (pc, c.rooms, nc),
        refined: (pr, refined.seg.rooms, nr),
        doors_accuracy: crate::eval::segments::classification_accuracy(g, &labelled_doors, scene),
        refined_accuracy: crate::eval::segments::classification_accuracy(g, &refined, scene),
    })
}

pub fn run(cmd: &EvalCommand) -> Result<()> {
    let args = match cmd {
        EvalCommand::Rooms(args) => args,
        EvalCommand::Containers(args) => return crate::eval::containers::run(args),
        EvalCommand::Overlap(args) => return crate::eval::overlap::run(args),
    };
    let params = Params::load(&args.params)?;
    let scenes = if args.houses.is_empty() {
        vec![cmar_sim::fixture_house()?]
    } else {
        cmar_harness::houses::resolve(&args.houses, &params)?
    };
    let reasoner = cmar_harness::graphs::build_reasoner(&params, None)?;
    let mut results = Vec::new();
    for scene in &scenes {
        results
            .push(evaluate_house(scene, &params, &reasoner).with_context(|| scene.name.clone())?);
    }
    if args.verbose || results.len() > 1 {
        println!(
            "{:<24} {:>6} {:>4} {:>5} {:>6} {:>14} {:>14} {:>14} {:>9}",
            "house",
            "frames",
            "GT",
            "doors",
            "nodes",
            "doors p/rooms",
            "constr p/rooms",
            "CMAR p/rooms",
            "acc d/C"
        );
        for r in &results {
            println!(
                "{:<24} {:>6} {:>4} {:>5} {:>6} {:>8.3}/{:<5} {:>8.3}/{:<5} {:>8.3}/{:<5} {:.2}/{:.2}",
                r.name,
                r.frames,
                r.gt_rooms,
                r.doors_seen,
                r.nodes,
                r.doors.0,
                r.doors.1,
                r.constriction.0,
                r.constriction.1,
                r.refined.0,
                r.refined.1,
                r.doors_accuracy,
                r.refined_accuracy
            );
        }
        println!();
    }
    let mean = |f: &dyn Fn(&HouseResult) -> f64| {
        results.iter().map(f).sum::<f64>() / results.len().max(1) as f64
    };
    let names: Vec<&str> = results.iter().map(|r| r.name.as_str()).collect();
    println!(
        "TABLE II  ROOM SEGMENTATION EVALUATION  ({} house(s): {})",
        results.len(),
        names.join(", ")
    );
    println!(
        "{:<30} {:<28} Room Classification Accuracy ↑",
        "Approach", "Voronoi graph purity ↑"
    );
    println!(
        "{:<30} {:<28} -",
        "Hydra (constriction)",
        format!("{:.3}", mean(&|r| r.constriction.0))
    );
    println!(
        "{:<30} {:<28} {:.3}",
        "MoMa-LLM (doors)",
        format!("{:.3}", mean(&|r| r.doors.0)),
        mean(&|r| r.doors_accuracy)
    );
    println!(
        "{:<30} {:<28} {:.3}",
        "Ours (CMAR area-refined)",
        format!("{:.3}", mean(&|r| r.refined.0)),
        mean(&|r| r.refined_accuracy)
    );
    println!(
        "(room labels: commonsense backend `{}`; accuracy = share of graph nodes whose \
         segment label is the type of the ground-truth room they lie in)",
        reasoner.name()
    );
    println!("paper: Hydra 0.562 / -, MoMa-LLM 0.615 / 0.276, Ours 0.911 / 0.593");
    Ok(())
}
