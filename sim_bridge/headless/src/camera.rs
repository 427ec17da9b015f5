//! The ray-cast head camera: world geometry as parry3d cuboids in a uniform-grid
//! acceleration structure (`raycast`), and a pinhole camera on the robot that casts one
//! ray per pixel into it to produce depth, instance segmentation, flat-shaded RGB and
//! labels. Closed containers are solid boxes that hide their contents; open ones are
//! shells without their front face (local +x), so what is inside shows.

use cmar_msgs::{CameraFrame, HeadCommand, InstanceLabel, Intrinsics, JointState, Pose2, Pose3};
use cmar_node::params::CameraParams;
use nalgebra::{Matrix3, Point3, Rotation3, UnitQuaternion, Vector3};

use crate::raycast::{BoxGrid, BoxPart};
use crate::structure::{Entity, InstanceIds};
use crate::world::World;

/// Wall thickness of an open container's shell (metres), capped by the box's size.
const SHELL_THICKNESS: f64 = 0.02;

/// Everything the camera can hit, built from a world's current open/closed state.
pub struct Geometry {
    grid: BoxGrid,
    floor_id: u32,
    /// Label and colour by instance id (dense).
    labels: Vec<InstanceLabel>,
    colours: Vec<[u8; 3]>,
}

impl Geometry {
    pub fn build(world: &World) -> Self {
        let scene = world.scene();
        let ids = world.ids();
        let mut parts = Vec::new();
        let structure = world.structure();
        let panels = structure
            .panels
            .iter()
            .enumerate()
            .filter(|(j, _)| !world.is_door_open(*j))
            .map(|(_, s)| s);
        for s in structure.walls.iter().chain(panels) {
            let f = &s.footprint;
            parts.push(BoxPart {
                centre: [f.centre[0], f.centre[1], 0.5 * s.height],
                yaw: f.yaw,
                half: [f.half[0], f.half[1], 0.5 * s.height],
                instance: ids.id(s.entity),
            });
        }
        for (i, o) in scene.objects.iter().enumerate() {
            if world.is_hidden(i) {
                continue;
            }
            let instance = ids.id(Entity::Object(i));
            let h = [0.5 * o.size[0], 0.5 * o.size[1], 0.5 * o.size[2]];
            if !(o.is_articulated() && world.is_object_open(i)) {
                parts.push(BoxPart {
                    centre: o.position,
                    yaw: o.yaw,
                    half: h,
                    instance,
                });
                continue;
            }
            let t = SHELL_THICKNESS.min(0.5 * h[0].min(h[1]).min(h[2]));
            let ht = 0.5 * t;
            let shell = [
                // Back, sides, top, bottom: no front face (+x), so the inside shows.
                ([-h[0] + ht, 0.0, 0.0], [ht, h[1], h[2]]),
                ([0.0, h[1] - ht, 0.0], [h[0], ht, h[2]]),
                ([0.0, -h[1] + ht, 0.0], [h[0], ht, h[2]]),
                ([0.0, 0.0, h[2] - ht], [h[0], h[1], ht]),
                ([0.0, 0.0, -h[2] + ht], [h[0], h[1], ht]),
            ];
            let (sn, cs) = o.yaw.sin_cos();
            for (c, half) in shell {
                parts.push(BoxPart {
                    centre: [
                        o.position[0] + cs * c[0] - sn * c[1],
                        o.position[1] + sn * c[0] + cs * c[1],
                        o.position[2] + c[2],
                    ],
                    yaw: o.yaw,
                    half,
                    instance,
                });
            }
        }
        let (labels, colours) = labels_and_colours(world, ids);
        Self {
            grid: BoxGrid::new(&parts),
            floor_id: ids.id(Entity::Floor),
            labels,
            colours,
        }
    }

    /// The label of an instance id.
    pub fn label(&self, id: u32) -> Option<&InstanceLabel> {
        self.labels
            .get(id as usize)
            .filter(|l| id != 0 && l.instance == id)
    }

    /// Number of boxes the camera tests against.
    pub fn boxes(&self) -> usize {
        self.grid.len()
    }
}

fn labels_and_colours(world: &World, ids: &InstanceIds) -> (Vec<InstanceLabel>, Vec<[u8; 3]>) {
    let scene = world.scene();
    let n = ids.end() as usize;
    let mut labels = vec![
        InstanceLabel {
            instance: 0,
            category: String::new(),
            openable: false,
            open: false,
        };
        n
    ];
    let mut set = |e: Entity, category: &str, openable: bool, open: bool| {
        let id = ids.id(e);
        labels[id as usize] = InstanceLabel {
            instance: id,
            category: category.to_string(),
            openable,
            open,
        };
    };
    for (i, o) in scene.objects.iter().enumerate() {
        set(
            Entity::Object(i),
            &o.category,
            o.is_articulated(),
            world.is_object_open(i),
        );
    }
    for (j, d) in scene.doors.iter().enumerate() {
        set(Entity::Door(j), "door", d.openable, world.is_door_open(j));
    }
    for w in 0..scene.walls.len() {
        set(Entity::Wall(w), "wall", false, false);
    }
    set(Entity::Floor, "floor", false, false);
    let colours = labels
        .iter()
        .map(|l| category_colour(&l.category))
        .collect();
    (labels, colours)
}

/// A stable colour per category (FNV-1a hash), with fixed ones for the structure.
pub fn category_colour(category: &str) -> [u8; 3] {
    match category {
        "floor" => [150, 140, 125],
        "wall" => [220, 215, 200],
        "door" => [140, 90, 50],
        _ => {
            let mut h: u32 = 0x811c_9dc5;
            for b in category.bytes() {
                h ^= b as u32;
                h = h.wrapping_mul(0x0100_0193);
            }
            [
                64 + (h & 0x7f) as u8 + 32,
                64 + ((h >> 8) & 0x7f) as u8 + 32,
                64 + ((h >> 16) & 0x7f) as u8 + 32,
            ]
        }
    }
}

/// The head camera: intrinsics, mounting and the per-pixel rays in the optical frame.
pub struct Camera {
    intrinsics: Intrinsics,
    height: f64,
    rest: HeadCommand,
    forward: f64,
    max_depth: f32,
    /// Unit ray directions in the optical frame, row-major.
    rays: Vec<Vector3<f32>>,
}

impl Camera {
    pub fn new(p: &CameraParams) -> Self {
        let intrinsics = Intrinsics::from_hfov(p.width, p.height, p.hfov_deg.to_radians());
        let mut rays = Vec::with_capacity(intrinsics.pixels());
        for v in 0..p.height {
            for u in 0..p.width {
                let x = (u as f64 + 0.5 - intrinsics.cx) / intrinsics.fx;
                let y = (v as f64 + 0.5 - intrinsics.cy) / intrinsics.fy;
                rays.push(Vector3::new(x, y, 1.0).normalize().cast::<f32>());
            }
        }
        Self {
            intrinsics,
            height: p.height_m,
            rest: p.rest_head(),
            forward: p.forward_m,
            max_depth: p.max_depth as f32,
            rays,
        }
    }

    pub fn intrinsics(&self) -> &Intrinsics {
        &self.intrinsics
    }

    /// The head at rest: pan 0, the mount's tilt, the torso down.
    pub fn rest(&self) -> JointState {
        let r = self.rest;
        JointState {
            stamp: 0.0,
            pan: r.pan,
            tilt: r.tilt,
            torso: r.torso,
        }
    }

    /// Optical-frame-to-world rotation and translation for a robot pose and head joints.
    /// The pan and tilt axes pass through the camera (the Fetch's are a few centimetres
    /// off it, which the simulator leaves out); the torso lifts it.
    fn extrinsics_with(&self, robot: Pose2, head: &JointState) -> (Rotation3<f64>, Vector3<f64>) {
        // Optical axes in the body frame (x forward, y left, z up) before tilting:
        // x right = -y, y down = -z, z forward = +x.
        let mount = Rotation3::from_matrix_unchecked(Matrix3::new(
            0.0, 0.0, 1.0, //
            -1.0, 0.0, 0.0, //
            0.0, -1.0, 0.0,
        ));
        // A positive rotation about +y pitches +x (forward) down.
        let tilt = Rotation3::from_axis_angle(&Vector3::y_axis(), head.tilt);
        let pan = Rotation3::from_axis_angle(&Vector3::z_axis(), head.pan);
        let yaw = Rotation3::from_axis_angle(&Vector3::z_axis(), robot.yaw);
        let (s, c) = robot.yaw.sin_cos();
        (
            yaw * pan * tilt * mount,
            Vector3::new(
                robot.x + self.forward * c,
                robot.y + self.forward * s,
                self.height + head.torso,
            ),
        )
    }

    /// Camera-to-world pose of the optical frame, the head at rest.
    pub fn pose(&self, robot: Pose2) -> Pose3 {
        self.pose_with(robot, &self.rest())
    }

    /// Camera-to-world pose of the optical frame for a robot pose and head joints.
    pub fn pose_with(&self, robot: Pose2, head: &JointState) -> Pose3 {
        let (rot, t) = self.extrinsics_with(robot, head);
        let q = UnitQuaternion::from_rotation_matrix(&rot);
        let c = q.coords; // nalgebra stores [i, j, k, w]
        Pose3 {
            translation: [t.x, t.y, t.z],
            rotation: [c[0], c[1], c[2], c[3]],
        }
    }

    /// Renders one frame from the robot pose, the head at rest.
    pub fn render(&self, geo: &Geometry, robot: Pose2, seq: u64, stamp: f64) -> CameraFrame {
        self.render_with(geo, robot, &self.rest(), seq, stamp)
    }

    /// Renders one frame from the robot pose and head joints.
    pub fn render_with(
        &self,
        geo: &Geometry,
        robot: Pose2,
        head: &JointState,
        seq: u64,
        stamp: f64,
    ) -> CameraFrame {
        let (rot, t) = self.extrinsics_with(robot, head);
        let rot: Matrix3<f32> = rot.matrix().cast::<f32>();
        let origin = Point3::new(t.x as f32, t.y as f32, t.z as f32);
        let n = self.intrinsics.pixels();
        let mut depth = vec![0f32; n];
        let mut seg = vec![0u32; n];
        let mut rgb = vec![0u8; 3 * n];
        let mut present = vec![false; geo.labels.len()];
        let mut scratch = geo.grid.scratch();
        let view = geo.grid.viewpoint(origin);
        for (k, ray) in self.rays.iter().enumerate() {
            let dir = rot * ray;
            // Depth is along the optical axis: the ray's z in the optical frame scales it.
            let t_max = self.max_depth / ray.z;
            let t_floor = if dir.z < 0.0 {
                -origin.z / dir.z
            } else {
                f32::INFINITY
            };
            let limit = t_max.min(t_floor);
            let hit = match geo.grid.cast(&view, dir, limit, &mut scratch, k as u32) {
                Some(h) => Some(h),
                None if t_floor <= t_max => Some((t_floor, geo.floor_id)),
                None => None,
            };
            let Some((toi, id)) = hit else { continue };
            let d = toi * ray.z;
            depth[k] = d;
            seg[k] = id;
            if let Some(p) = present.get_mut(id as usize) {
                *p = true;
            }
            let shade = 1.0 - 0.5 * (d / self.max_depth).min(1.0);
            let c = geo.colours.get(id as usize).copied().unwrap_or([255; 3]);
            for ch in 0..3 {
                rgb[3 * k + ch] = (c[ch] as f32 * shade) as u8;
            }
        }
        let labels = present
            .iter()
            .enumerate()
            .filter(|(_, &p)| p)
            .map(|(id, _)| geo.labels[id].clone())
            .collect();
        CameraFrame {
            seq,
            stamp,
            intrinsics: self.intrinsics,
            camera_pose: self.pose_with(robot, head),
            rgb: rgb.into(),
            depth: depth.into(),
            segmentation: seg.into(),
            labels,
        }
    }
}

/// Instances with at least `min_pixels` pixels within `max_depth` in a frame: the
/// paper's "seen" rule.
pub fn seen_instances(frame: &CameraFrame, min_pixels: u32, max_depth: f64) -> Vec<u32> {
    let mut counts: std::collections::BTreeMap<u32, u32> = std::collections::BTreeMap::new();
    // Neighbouring pixels mostly show the same instance: count runs, then add them up.
    let mut run = (0u32, 0u32);
    for (d, id) in frame.depth.iter().zip(frame.segmentation.iter()) {
        if id != 0 && d > 0.0 && (d as f64) <= max_depth {
            if id != run.0 {
                if run.1 > 0 {
                    *counts.entry(run.0).or_insert(0) += run.1;
                }
                run = (id, 0);
            }
            run.1 += 1;
        }
    }
    if run.1 > 0 {
        *counts.entry(run.0).or_insert(0) += run.1;
    }
    counts
        .into_iter()
        .filter(|(_, c)| *c >= min_pixels)
        .map(|(id, _)| id)
        .collect()
}
