//! The perception core: one camera frame or one container view in, the observations of
//! the instances it showed out, with the instance memory updated. Pure and synchronous.

use cmar_msgs::{
    is_memory_stamp, Aabb3, CameraFrame, ContainerView, InstanceLabel, ObjectObservations,
    ObservedObject, Pose2,
};
use cmar_node::params::CameraParams;

use crate::camera::CameraModel;
use crate::error::PerceptionError;
use crate::labels::SurfaceClass;
use crate::memory::ObjectMemory;

/// The paper's observability rule: an instance is seen once at least `min_pixels` of its
/// pixels in one frame lie within `max_depth` metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeenRule {
    pub min_pixels: u32,
    pub max_depth: f64,
}

impl SeenRule {
    pub fn from_params(camera: &CameraParams) -> Self {
        Self {
            min_pixels: camera.seen_min_pixels,
            max_depth: camera.seen_max_depth,
        }
    }
}

/// Per-instance evidence gathered over one frame.
#[derive(Debug, Clone, Copy)]
struct Tally {
    bbox: Aabb3,
    pixels: u32,
    near: u32,
}

pub struct Perception {
    rule: SeenRule,
    memory: ObjectMemory,
}

impl Perception {
    pub fn new(rule: SeenRule) -> Self {
        Self {
            rule,
            memory: ObjectMemory::new(),
        }
    }

    pub fn memory(&self) -> &ObjectMemory {
        &self.memory
    }

    /// Back-projects every pixel with a depth, groups the points by instance and updates
    /// the memory. The observations list the object instances present in this frame, in
    /// id order, with their remembered (grown) boxes. `robot` defaults to the pose under
    /// the camera when no odometry is known.
    pub fn observe_frame(
        &mut self,
        frame: &CameraFrame,
        robot: Option<Pose2>,
    ) -> Result<ObjectObservations, PerceptionError> {
        let seq = frame.seq;
        frame
            .check_shape()
            .map_err(|reason| PerceptionError::Shape { seq, reason })?;
        let cam = CameraModel::new(&frame.intrinsics, &frame.camera_pose)
            .map_err(|reason| PerceptionError::Pose { seq, reason })?;

        // Labels sorted by id: a pixel finds its label by binary search, and the tallies
        // are a Vec parallel to it, so nothing here depends on hash order.
        let mut labels: Vec<&InstanceLabel> = frame
            .labels
            .iter()
            .filter(|l| l.instance != 0 && SurfaceClass::of(&l.category) == SurfaceClass::Object)
            .collect();
        labels.sort_by_key(|l| l.instance);
        labels.dedup_by_key(|l| l.instance);
        let mut tallies = vec![
            Tally {
                bbox: Aabb3::empty(),
                pixels: 0,
                near: 0,
            };
            labels.len()
        ];

        let width = frame.intrinsics.width;
        // Segmentation comes in runs of one id: remember the last lookup.
        let mut last: (u32, Option<usize>) = (0, None);
        for (i, (depth, id)) in frame
            .depth
            .iter()
            .zip(frame.segmentation.iter())
            .enumerate()
        {
            let d = depth as f64;
            if id == 0 || !(d.is_finite() && d > 0.0) {
                continue;
            }
            if id != last.0 {
                last = (id, labels.binary_search_by_key(&id, |l| l.instance).ok());
            }
            let Some(k) = last.1 else { continue };
            let (u, v) = ((i % width as usize) as u32, (i / width as usize) as u32);
            let t = &mut tallies[k];
            t.bbox.grow(cam.point(u, v, d));
            t.pixels += 1;
            if d <= self.rule.max_depth {
                t.near += 1;
            }
        }

        let memory = is_memory_stamp(frame.stamp);
        let mut objects = Vec::new();
        for (label, tally) in labels.iter().zip(&tallies) {
            if tally.pixels == 0 {
                continue;
            }
            let inst = self.memory.entry(label.instance, &label.category);
            inst.bbox = if !memory && !inst.live {
                // The first live look replaces what memory said: the object may have
                // moved since.
                tally.bbox
            } else {
                inst.bbox.union(&tally.bbox)
            };
            inst.live |= !memory;
            inst.max_pixels = inst.max_pixels.max(tally.pixels);
            inst.openable = label.openable;
            inst.open = label.open;
            inst.seen |= !memory && tally.near >= self.rule.min_pixels;
            objects.extend(self.memory.observed(label.instance, tally.pixels));
        }
        Ok(ObjectObservations {
            stamp: frame.stamp,
            robot: robot.unwrap_or_else(|| cam.ground_pose()),
            objects,
            container_view: None,
        })
    }

    /// A close inspection of one container: every object it shows is seen, and the
    /// container's open state is what the view says. The observations list the shown
    /// objects, then the container itself when it is remembered.
    pub fn observe_view(&mut self, view: &ContainerView, robot: Pose2) -> ObjectObservations {
        let memory = is_memory_stamp(view.stamp);
        let mut objects: Vec<ObservedObject> = Vec::new();
        let mut shown: Vec<u32> = Vec::new();
        for viewed in &view.objects {
            if viewed.instance == 0 || viewed.instance == view.container {
                continue;
            }
            let inst = self.memory.entry(viewed.instance, &viewed.category);
            if valid_box(&viewed.bbox) {
                inst.bbox = if !memory && !inst.live {
                    viewed.bbox
                } else {
                    inst.bbox.union(&viewed.bbox)
                };
            }
            inst.live |= !memory;
            inst.seen |= !memory;
            shown.push(viewed.instance);
        }
        shown.sort_unstable();
        shown.dedup();
        // A view has no pixels: report 0 rather than invent a count.
        objects.extend(shown.iter().filter_map(|&id| self.memory.observed(id, 0)));
        if let Some(container) = self.memory.get_mut(view.container) {
            // A remembered view says what is inside, not whether it is open now.
            if !memory {
                container.open = view.opened;
            }
            objects.extend(self.memory.observed(view.container, 0));
        }
        ObjectObservations {
            stamp: view.stamp,
            robot,
            objects,
            container_view: Some((view.container, view.opened)),
        }
    }
}

fn valid_box(b: &Aabb3) -> bool {
    !b.is_empty() && b.min.iter().chain(&b.max).all(|v| v.is_finite())
}
