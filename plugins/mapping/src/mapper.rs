//! The mapping core: the BEV map, the object boxes perception reported, the robot pose,
//! and the queries over them (frontiers, topology, paths). Pure and synchronous; the
//! node shell only routes messages to it.

use std::collections::BTreeMap;

use cmar_msgs::{
    Aabb3, BevMap, CameraFrame, Frontier, MapTopology, ObjectObservations, PathGoal, PathReply,
    PathRequest, Pose2,
};
use cmar_node::Params;
use cmar_perception::CameraModel;

use crate::bev::{Bev, BevConfig, FrameStats};
use crate::error::MapError;
use crate::frontier::{extract, FrontierScratch};
use crate::planner::{Goal, Planner};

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
        }
    }
}

pub struct Mapper {
    cfg: MapConfig,
    /// Created on the first pose or frame, centred there.
    bev: Option<Bev>,
    planner: Planner,
    scratch: FrontierScratch,
    objects: BTreeMap<u32, Aabb3>,
    robot: Option<Pose2>,
}

impl Mapper {
    pub fn new(cfg: MapConfig) -> Self {
        Self {
            cfg,
            bev: None,
            planner: Planner::new(cfg.bev.resolution),
            scratch: FrontierScratch::default(),
            objects: BTreeMap::new(),
            robot: None,
        }
    }

    pub fn config(&self) -> &MapConfig {
        &self.cfg
    }

    pub fn bev(&self) -> Option<&Bev> {
        self.bev.as_ref()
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
                self.objects.insert(o.instance, o.bbox);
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
        let bev = self.bev_or_create([p[0], p[1]]);
        let stats = bev.integrate(frame, &cam);
        // The frame cannot have seen an obstacle where the robot stands.
        if let Some(pose) = robot {
            bev.clear_footprint(pose, radius);
        }
        Ok(stats)
    }

    /// Frontiers reachable from the robot (from the map centre before any pose).
    pub fn frontiers(&mut self) -> Vec<Frontier> {
        let Some(bev) = &self.bev else {
            return Vec::new();
        };
        let from = match self.robot {
            Some(pose) => pose.xy(),
            None => {
                let g = bev.geometry();
                g.centre_of(((g.width / 2) as i32, (g.height / 2) as i32))
            }
        };
        extract(bev, from, &mut self.scratch)
    }

    /// The topology message: frontiers and exploration progress (graph and rooms come
    /// with the Voronoi stage).
    pub fn topology(&mut self, stamp: f64) -> MapTopology {
        let frontiers = self.frontiers();
        MapTopology {
            stamp,
            frontiers,
            explored_fraction: self.bev.as_ref().map_or(0.0, |b| b.explored_fraction()),
            ..MapTopology::default()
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
            None => PathReply {
                length: None,
                waypoints: Vec::new(),
            },
        })
    }
}
