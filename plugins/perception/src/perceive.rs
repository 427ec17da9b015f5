//! The perception core: one camera frame or one container view in, the observations of
//! the instances it showed out, with the instance memory updated. Pure and synchronous.

use cmar_msgs::{
    is_memory_stamp, Aabb3, CameraFrame, ContainerView, Detections, ObjectObservations,
    ObservedObject, Pose2,
};
use cmar_node::params::CameraParams;

use crate::camera::CameraModel;
use crate::error::PerceptionError;
use crate::ground_truth;
use crate::labels::SurfaceClass;
use crate::lift::lift;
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

    /// Replaces what is remembered (a memory restored after a restart).
    pub fn restore_memory(&mut self, memory: ObjectMemory) {
        self.memory = memory;
    }

    /// A simulated frame through its ground-truth detections (`ground_truth`): what the
    /// node does when a simulator bridge publishes both.
    pub fn observe_frame(
        &mut self,
        frame: &CameraFrame,
        robot: Option<Pose2>,
    ) -> Result<ObjectObservations, PerceptionError> {
        self.observe(frame, &ground_truth::detections(frame), robot)
    }

    /// Lifts the detections of one frame with its depth and updates the memory. The
    /// observations list the object instances detected in this frame, in the
    /// detections' order, with their remembered (grown) boxes. `robot` defaults to the
    /// pose under the camera when no odometry is known.
    pub fn observe(
        &mut self,
        frame: &CameraFrame,
        dets: &Detections,
        robot: Option<Pose2>,
    ) -> Result<ObjectObservations, PerceptionError> {
        let seq = frame.seq;
        frame
            .check_shape()
            .map_err(|reason| PerceptionError::Shape { seq, reason })?;
        let cam = CameraModel::new(&frame.intrinsics, &frame.camera_pose)
            .map_err(|reason| PerceptionError::Pose { seq, reason })?;
        check_pairing(frame, dets)?;

        // Surfaces are the map's business, whoever labelled them; a detection id seen
        // twice counts once.
        let mut keep: Vec<usize> = (0..dets.detections.len())
            .filter(|&k| SurfaceClass::of(&dets.detections[k].category) == SurfaceClass::Object)
            .collect();
        keep.sort_by_key(|&k| dets.detections[k].id);
        keep.dedup_by_key(|k| dets.detections[*k].id);
        keep.sort_unstable();
        let lifted = lift(frame, &cam, dets, &keep, self.rule.max_depth);

        let memory = is_memory_stamp(frame.stamp);
        let mut objects = Vec::new();
        for (&k, tally) in keep.iter().zip(&lifted) {
            if tally.pixels == 0 {
                continue;
            }
            let det = &dets.detections[k];
            let id = match det.instance {
                Some(id) => id,
                None => self.memory.associate(&det.category, &tally.bbox),
            };
            let inst = self.memory.entry(id, &det.category);
            inst.bbox = if !memory && !inst.live {
                // The first live look replaces what memory said: the object may have
                // moved since.
                tally.bbox
            } else {
                inst.bbox.union(&tally.bbox)
            };
            inst.live |= !memory;
            inst.max_pixels = inst.max_pixels.max(tally.pixels);
            inst.openable = det.openable;
            inst.open = det.open;
            inst.seen |= !memory && tally.near >= self.rule.min_pixels;
            objects.extend(self.memory.observed(id, tally.pixels));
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

/// Detections belong to the frame of their seq and stamp, at the frame's size.
fn check_pairing(frame: &CameraFrame, dets: &Detections) -> Result<(), PerceptionError> {
    let seq = frame.seq;
    let mismatch = |reason: String| Err(PerceptionError::Detections { seq, reason });
    if dets.seq != frame.seq || dets.stamp != frame.stamp {
        return mismatch(format!(
            "detections are of frame {} at {} s, not of this one at {} s",
            dets.seq, dets.stamp, frame.stamp
        ));
    }
    let k = &frame.intrinsics;
    if (dets.width, dets.height) != (k.width, k.height) {
        return mismatch(format!(
            "detections are {}x{} but the frame is {}x{}: scale boxes and masks to the frame",
            dets.width, dets.height, k.width, k.height
        ));
    }
    dets.check_shape()
        .map_err(|reason| PerceptionError::Detections { seq, reason })?;
    if let Some(d) = dets.detections.iter().find(|d| {
        let [u0, v0, u1, v1] = d.bbox;
        u0 >= u1 || v0 >= v1 || u1 > k.width || v1 > k.height
    }) {
        return mismatch(format!(
            "detection {} has box {:?} outside the {}x{} frame",
            d.id, d.bbox, k.width, k.height
        ));
    }
    Ok(())
}
