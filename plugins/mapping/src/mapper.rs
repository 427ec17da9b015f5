//! The mapping core: the BEV map, the object boxes perception reported, the robot pose,
//! and the queries over them (frontiers, topology, paths). Pure and synchronous; the
//! node shell only routes messages to it.
//!
//! The Voronoi graph, rooms and object nodes are rebuilt lazily: when a topology is
//! asked for, the map or the objects changed since the last rebuild, and at least
//! `map.graph_every_frames` frames were integrated since (or there is none yet).
//! Frontiers are extracted fresh every time and labelled with the last rebuild. Why:
//! a rebuild costs a few milliseconds and the episode benchmark integrates a frame every
//! 0.25 m or 10°; the planner only reads the topology when it decides, so with the
//! default 4 the graph is at most about 1 m of motion old while the per-frame cost is a
//! quarter of a rebuild.

use std::collections::BTreeMap;

use cmar_msgs::{
    Aabb3, BevMap, CameraFrame, Frontier, MapTopology, ObjectObservations, PathGoal, PathReply,
    PathRequest, Pose2,
};
use cmar_node::Params;
use cmar_perception::CameraModel;

use crate::bev::{Bev, BevConfig, FrameStats};
use crate::error::MapError;
use crate::footprints::SharedRegions;
use crate::frontier::{clusters, label_clusters, Cluster, FrontierScratch};
use crate::memory::MapMemory;
use crate::planner::{Goal, Planner};
use crate::rooms::RoomSegmentation;
use crate::topology::{ObjectPlace, Topology};
use crate::voronoi::GraphScratch;

/// Category of the objects whose centres are the doors of the room segmentation.
pub const DOOR_CATEGORY: &str = "door";

/// Side of the square map (metres). The grid is fixed so that no update ever moves or
/// re-allocates it; centred on the first pose, 40 m covers a start anywhere in the
/// largest iGibson or ProcTHOR house (about 20 m across), at 640 k cells (~12 MB with
/// every layer), which many episodes in parallel can afford.
pub const GRID_EXTENT_M: f64 = 40.0;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapConfig {
    pub bev: BevConfig,
    pub robot_radius: f64,
    /// How close the base must get to an object's box to act on it.
    pub reach: f64,
    pub segmentation: RoomSegmentation,
    /// Rebuild the graph at most once per this many integrated frames (at least 1).
    pub graph_every_frames: u32,
}

impl MapConfig {
    pub fn from_params(params: &Params) -> Self {
        Self {
            bev: BevConfig {
                resolution: params.map.resolution,
                extent_m: GRID_EXTENT_M,
                obstacle_min_z: params.map.obstacle_min_z,
                obstacle_max_z: params.map.obstacle_max_z,
                max_depth: params.camera.max_depth,
                inflation_radius: params.fetch.radius + params.map.inflation,
            },
            robot_radius: params.fetch.radius,
            reach: params.fetch.reach,
            segmentation: params.map.segmentation,
            graph_every_frames: params.map.graph_every_frames.max(1),
        }
    }
}

/// Centre of a box's footprint.
fn xy(b: &Aabb3) -> [f64; 2] {
    let c = b.centre();
    [c[0], c[1]]
}

pub struct Mapper {
    cfg: MapConfig,
    /// Created on the first pose or frame, centred there.
    bev: Option<Bev>,
    planner: Planner,
    scratch: FrontierScratch,
    objects: BTreeMap<u32, Aabb3>,
    /// Category and last viewpoint of each object.
    meta: BTreeMap<u32, (String, [f64; 2])>,
    /// Whether each door was open when perception last reported it.
    door_open: BTreeMap<u32, bool>,
    robot: Option<Pose2>,
    topo: Option<Topology>,
    /// (map revision, object revision) the topology was built for.
    topo_revision: Option<(u64, u64)>,
    objects_revision: u64,
    frames_since_topo: u32,
    graph_scratch: GraphScratch,
}

impl Mapper {
    pub fn new(cfg: MapConfig) -> Self {
        Self {
            cfg,
            bev: None,
            planner: Planner::new(cfg.bev.resolution),
            scratch: FrontierScratch::default(),
            objects: BTreeMap::new(),
            meta: BTreeMap::new(),
            door_open: BTreeMap::new(),
            robot: None,
            topo: None,
            topo_revision: None,
            objects_revision: 0,
            frames_since_topo: 0,
            graph_scratch: GraphScratch::default(),
        }
    }

    pub fn config(&self) -> &MapConfig {
        &self.cfg
    }

    pub fn bev(&self) -> Option<&Bev> {
        self.bev.as_ref()
    }

    /// What a restarted mapper needs to go on with this map (`memory`).
    pub fn memory(&self) -> MapMemory {
        MapMemory {
            grid: self.bev.as_ref().and_then(Bev::memory),
            objects: self.objects.clone(),
            meta: self.meta.clone(),
            door_open: self.door_open.clone(),
            robot: self.robot,
        }
    }

    /// Replaces this mapper's map and objects with `m`, checked whole first; the
    /// topology is built again at the next update.
    pub fn restore(&mut self, m: MapMemory) -> Result<(), String> {
        let bev = match &m.grid {
            Some(g) => Some(Bev::from_memory(self.cfg.bev, g)?),
            None => None,
        };
        let finite = |b: &Aabb3| b.min.iter().chain(&b.max).all(|v| v.is_finite());
        if let Some((id, _)) = m.objects.iter().find(|(_, b)| !finite(b)) {
            return Err(format!("the saved box of object {id} is not finite"));
        }
        self.bev = bev;
        self.objects = m.objects;
        self.meta = m.meta;
        self.door_open = m.door_open;
        self.robot = m.robot;
        self.objects_revision += 1;
        self.topo = None;
        self.topo_revision = None;
        Ok(())
    }

    /// The map, created centred on `centre` if there is none yet.
    pub fn bev_or_create(&mut self, centre: [f64; 2]) -> &mut Bev {
        let cfg = self.cfg.bev;
        self.bev.get_or_insert_with(|| Bev::new(cfg, centre))
    }

    pub fn robot(&self) -> Option<Pose2> {
        self.robot
    }

    /// A new base pose: its footprint is free. Returns the cells that changed.
    pub fn set_robot(&mut self, pose: Pose2) -> u32 {
        self.robot = Some(pose);
        let radius = self.cfg.robot_radius;
        self.bev_or_create(pose.xy()).clear_footprint(pose, radius)
    }

    /// Remembers the boxes of the observed objects (perception sends grown boxes).
    pub fn observe_objects(&mut self, obs: &ObjectObservations) {
        for o in &obs.objects {
            if !o.bbox.is_empty() && o.bbox.min.iter().chain(&o.bbox.max).all(|v| v.is_finite()) {
                if self.objects.insert(o.instance, o.bbox) != Some(o.bbox) {
                    self.objects_revision += 1;
                }
                let viewpoint = if obs.robot.x.is_finite() && obs.robot.y.is_finite() {
                    obs.robot.xy()
                } else {
                    xy(&o.bbox)
                };
                self.meta
                    .insert(o.instance, (o.category.clone(), viewpoint));
                if o.category.eq_ignore_ascii_case(DOOR_CATEGORY) {
                    self.note_door(o.instance, o.open, &o.bbox);
                }
            }
        }
    }

    /// A door reported open that was last reported closed: its panel no longer blocks
    /// the doorway, so the cells its box covers are cleared (walls kept). Why not wait
    /// for the frames: the one frame after an open passes few rays through the cells at
    /// the doorway's ends, too few to clear them, and with the inflation those cells
    /// alone keep a 0.9 m doorway shut.
    fn note_door(&mut self, instance: u32, open: bool, bbox: &Aabb3) {
        let was_closed = self.door_open.insert(instance, open) == Some(false);
        if open && was_closed {
            if let Some(bev) = self.bev.as_mut() {
                let (min, max) = ([bbox.min[0], bbox.min[1]], [bbox.max[0], bbox.max[1]]);
                bev.clear_obstacles_in(min, max);
            }
        }
    }

    pub fn object(&self, instance: u32) -> Option<&Aabb3> {
        self.objects.get(&instance)
    }

    /// Integrates one depth frame; refuses a frame whose images have the wrong size or
    /// whose camera is unusable.
    pub fn integrate_frame(&mut self, frame: &CameraFrame) -> Result<FrameStats, MapError> {
        let seq = frame.seq;
        frame
            .check_shape()
            .map_err(|reason| MapError::Shape { seq, reason })?;
        let cam = CameraModel::new(&frame.intrinsics, &frame.camera_pose)
            .map_err(|reason| MapError::Camera { seq, reason })?;
        let p = cam.position();
        let (robot, radius) = (self.robot, self.cfg.robot_radius);
        self.frames_since_topo = self.frames_since_topo.saturating_add(1);
        let bev = self.bev_or_create([p[0], p[1]]);
        let stats = bev.integrate(frame, &cam);
        // The frame cannot have seen an obstacle where the robot stands.
        if let Some(pose) = robot {
            bev.clear_footprint(pose, radius);
        }
        Ok(stats)
    }

    /// Centres of the door objects perception reported.
    pub fn doors(&self) -> Vec<[f64; 2]> {
        self.meta
            .iter()
            .filter(|(_, (category, _))| category == DOOR_CATEGORY)
            .filter_map(|(id, _)| self.objects.get(id).map(xy))
            .collect()
    }

    /// The objects as the topology places them (doors included: MoMa-LLM makes closed
    /// doors objects of their room).
    pub fn object_places(&self) -> Vec<ObjectPlace> {
        self.objects
            .iter()
            .map(|(&instance, b)| ObjectPlace {
                instance,
                centre: xy(b),
                viewpoint: self.meta.get(&instance).map_or(xy(b), |m| m.1),
            })
            .collect()
    }

    /// Rebuilds the graph, rooms and object nodes now, whatever the schedule.
    pub fn rebuild_topology(&mut self) -> Option<&Topology> {
        self.rebuild(false);
        self.topo.as_ref()
    }

    /// As [`Self::rebuild_topology`], and the frontiers labelled with the new topology:
    /// their clusters are found in the thread pool while this thread rebuilds the topology.
    pub fn rebuild_with_frontiers(&mut self) -> Vec<Frontier> {
        match self.rebuild(true) {
            Some(found) => self.label(&found),
            None => Vec::new(),
        }
    }

    /// The rebuild, with the frontier clusters when asked for.
    fn rebuild(&mut self, with_frontiers: bool) -> Option<Vec<Cluster>> {
        let places = self.object_places();
        let doors = self.doors();
        let from = self.frontier_origin()?;
        let bev = self.bev.as_ref()?;
        let (mode, graph_scratch, scratch) = (
            self.cfg.segmentation,
            &mut self.graph_scratch,
            &mut self.scratch,
        );
        let mut found = None;
        let regions = SharedRegions::new(bev);
        // The topology on this thread (see `Topology::build`); in the pool meanwhile, what
        // needs only the map: the unexplored regions, then the frontier clusters.
        let topo = rayon::in_place_scope(|s| {
            s.spawn(|_| {
                regions.prefetch();
                if with_frontiers {
                    found = Some(clusters(bev, from, scratch));
                }
            });
            Topology::build(bev, &places, &doors, mode, graph_scratch, &regions)
        });
        self.topo = Some(topo);
        self.topo_revision = Some((bev.revision(), self.objects_revision));
        self.frames_since_topo = 0;
        found
    }

    /// The last rebuilt topology, if any.
    pub fn current_topology(&self) -> Option<&Topology> {
        self.topo.as_ref()
    }

    /// Whether the schedule in the module doc asks for a rebuild.
    fn rebuild_due(&self) -> bool {
        let Some(bev) = &self.bev else { return false };
        let revision = (bev.revision(), self.objects_revision);
        self.topo.is_none()
            || (self.topo_revision != Some(revision)
                && self.frames_since_topo >= self.cfg.graph_every_frames)
    }

    /// Where the frontiers are reached from: the robot, or the map centre before any pose.
    fn frontier_origin(&self) -> Option<[f64; 2]> {
        let bev = self.bev.as_ref()?;
        Some(match self.robot {
            Some(pose) => pose.xy(),
            None => {
                let g = bev.geometry();
                g.centre_of(((g.width / 2) as i32, (g.height / 2) as i32))
            }
        })
    }

    /// Labels clusters with the last topology (all `Within`, no room, before the first).
    fn label(&self, found: &[Cluster]) -> Vec<Frontier> {
        let Some(bev) = &self.bev else {
            return Vec::new();
        };
        let topo = self.topo.as_ref();
        label_clusters(bev, found, |cells, medoid| match topo {
            Some(t) => t.label_frontier(bev, cells, medoid),
            None => (cmar_msgs::FrontierKind::Within, None),
        })
    }

    /// Frontiers reachable from the robot (from the map centre before any pose),
    /// labelled with the last topology (all `Within`, no room, before the first).
    pub fn frontiers(&mut self) -> Vec<Frontier> {
        let (Some(bev), Some(from)) = (&self.bev, self.frontier_origin()) else {
            return Vec::new();
        };
        let found = clusters(bev, from, &mut self.scratch);
        self.label(&found)
    }

    /// The topology message: the graph, rooms and object nodes (rebuilt when due), the
    /// fresh frontiers and exploration progress.
    pub fn topology(&mut self, stamp: f64) -> MapTopology {
        let frontiers = if self.rebuild_due() {
            self.rebuild_with_frontiers()
        } else {
            self.frontiers()
        };
        let explored = self.bev.as_ref().map_or(0.0, |b| b.explored_fraction());
        match &self.topo {
            Some(t) => t.to_msg(stamp, frontiers, explored),
            None => MapTopology {
                stamp,
                frontiers,
                explored_fraction: explored,
                ..MapTopology::default()
            },
        }
    }

    pub fn bev_map(&self, stamp: f64) -> Option<BevMap> {
        self.bev.as_ref().map(|b| b.to_msg(stamp))
    }

    /// Answers a path query on the current map.
    pub fn path(&mut self, req: &PathRequest) -> Result<PathReply, MapError> {
        if req.from.iter().any(|v| !v.is_finite()) {
            return Err(MapError::BadRequest(format!(
                "start {:?} is not finite",
                req.from
            )));
        }
        let goal = match req.goal {
            PathGoal::Point(p) => {
                if p.iter().any(|v| !v.is_finite()) {
                    return Err(MapError::BadRequest(format!("goal {p:?} is not finite")));
                }
                Goal::Point(p)
            }
            PathGoal::Object(id) => {
                let b = self.objects.get(&id).ok_or(MapError::UnknownObject(id))?;
                Goal::Footprint {
                    min: [b.min[0], b.min[1]],
                    max: [b.max[0], b.max[1]],
                    reach: self.cfg.reach,
                }
            }
        };
        Ok(match &self.bev {
            Some(bev) => self.planner.plan(bev, req.from, &goal),
            None => PathReply::none(),
        })
    }
}
