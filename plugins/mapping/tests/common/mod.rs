//! A tiny ray-cast scene for tests: a floor plane and labelled boxes, rendered into a
//! `CameraFrame` through the same `CameraModel` the nodes use.

#![allow(dead_code)]

use cmar_msgs::{CameraFrame, InstanceLabel, Intrinsics, Pose3};
use cmar_node::Params;
use cmar_perception::{optical_pose, CameraModel};

pub const FLOOR_ID: u32 = 1;

#[derive(Clone)]
pub struct Solid {
    pub id: u32,
    pub min: [f64; 3],
    pub max: [f64; 3],
}

pub struct Scene {
    pub solids: Vec<Solid>,
    pub labels: Vec<InstanceLabel>,
}

pub fn label(instance: u32, category: &str) -> InstanceLabel {
    InstanceLabel {
        instance,
        category: category.into(),
        openable: false,
        open: false,
    }
}

impl Scene {
    pub fn new() -> Self {
        Self {
            solids: Vec::new(),
            labels: vec![label(FLOOR_ID, "floor")],
        }
    }

    pub fn add(&mut self, id: u32, category: &str, min: [f64; 3], max: [f64; 3]) -> &mut Self {
        self.solids.push(Solid { id, min, max });
        if !self.labels.iter().any(|l| l.instance == id) {
            self.labels.push(label(id, category));
        }
        self
    }

    /// Nearest hit along `o + t d`: (t, id).
    fn cast(&self, o: [f64; 3], d: [f64; 3]) -> Option<(f64, u32)> {
        let mut best: Option<(f64, u32)> = None;
        if d[2] < -1e-12 {
            let t = -o[2] / d[2];
            if t > 0.0 {
                best = Some((t, FLOOR_ID));
            }
        }
        for s in &self.solids {
            let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
            let mut ok = true;
            for k in 0..3 {
                if d[k].abs() < 1e-12 {
                    if o[k] < s.min[k] || o[k] > s.max[k] {
                        ok = false;
                        break;
                    }
                    continue;
                }
                let (a, b) = ((s.min[k] - o[k]) / d[k], (s.max[k] - o[k]) / d[k]);
                t0 = t0.max(a.min(b));
                t1 = t1.min(a.max(b));
            }
            if ok && t0 <= t1 && t0 > 0.0 && best.is_none_or(|b| t0 < b.0) {
                best = Some((t0, s.id));
            }
        }
        best
    }

    /// Renders a frame seen from `pose`, depth capped like the camera's.
    pub fn render(&self, params: &Params, pose: Pose3, seq: u64) -> CameraFrame {
        let c = &params.camera;
        let intrinsics = Intrinsics::from_hfov(c.width, c.height, c.hfov_deg.to_radians());
        let cam = CameraModel::new(&intrinsics, &pose).expect("test pose");
        let n = intrinsics.pixels();
        let mut depth = vec![0.0f32; n];
        let mut segmentation = vec![0u32; n];
        for v in 0..c.height {
            for u in 0..c.width {
                let i = (v * c.width + u) as usize;
                if let Some((t, id)) = self.cast(cam.position(), cam.ray(u, v)) {
                    if t <= c.max_depth {
                        depth[i] = t as f32;
                        segmentation[i] = id;
                    }
                }
            }
        }
        CameraFrame {
            seq,
            stamp: seq as f64 * 0.1,
            intrinsics,
            camera_pose: pose,
            rgb: vec![0; 3 * n].into(),
            depth: depth.into(),
            segmentation: segmentation.into(),
            labels: self.labels.clone(),
        }
    }
}

/// The Fetch head camera above base pose (x, y, yaw), tilted as configured.
pub fn head_pose(params: &Params, x: f64, y: f64, yaw: f64) -> Pose3 {
    optical_pose(
        [x, y, params.camera.height_m],
        yaw,
        params.camera.tilt_deg.to_radians(),
    )
}
