//! Lifting detections to the world: each detection's pixels, back-projected with the
//! frame's depth, give a world box and the pixel evidence of the seen rule. A detection
//! with a mask owns exactly its mask's pixels; a box-only detection owns the pixels of
//! its box whose depth lies near the box's median depth, so the wall behind an object
//! does not stretch the object's box to the wall.

use cmar_msgs::{Aabb3, CameraFrame, Detections};

use crate::camera::CameraModel;

/// A box-only detection keeps the pixels within this many metres of its median depth,
/// or this fraction of the median when that is larger (depth noise grows with range).
const BOX_DEPTH_BAND_M: f64 = 0.15;
const BOX_DEPTH_BAND_FRACTION: f64 = 0.1;

/// What one detection's pixels showed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lifted {
    pub bbox: Aabb3,
    /// Pixels with a depth.
    pub pixels: u32,
    /// Of those, the ones within `max_depth` (the seen rule's range).
    pub near: u32,
}

impl Lifted {
    fn empty() -> Self {
        Self {
            bbox: Aabb3::empty(),
            pixels: 0,
            near: 0,
        }
    }

    #[inline]
    fn add(&mut self, p: [f64; 3], d: f64, max_depth: f64) {
        self.bbox.grow(p);
        self.pixels += 1;
        if d <= max_depth {
            self.near += 1;
        }
    }
}

/// Lifts the detections `keep` selects (indices into `dets.detections`), returning one
/// `Lifted` per kept index, in order. The caller has checked that `dets` is of `frame`
/// and has its size.
pub fn lift(
    frame: &CameraFrame,
    cam: &CameraModel,
    dets: &Detections,
    keep: &[usize],
    max_depth: f64,
) -> Vec<Lifted> {
    if dets.mask.is_empty() {
        keep.iter()
            .map(|&k| lift_box(frame, cam, dets.detections[k].bbox, max_depth))
            .collect()
    } else {
        lift_masked(frame, cam, dets, keep, max_depth)
    }
}

fn lift_masked(
    frame: &CameraFrame,
    cam: &CameraModel,
    dets: &Detections,
    keep: &[usize],
    max_depth: f64,
) -> Vec<Lifted> {
    // (mask id, slot) sorted by id: a pixel finds its slot by binary search.
    let mut slots: Vec<(u32, usize)> = keep
        .iter()
        .enumerate()
        .map(|(slot, &k)| (dets.detections[k].id, slot))
        .collect();
    slots.sort_unstable();
    let mut out = vec![Lifted::empty(); keep.len()];
    let width = frame.intrinsics.width as usize;
    // Masks come in runs of one id: remember the last lookup.
    let mut last: (u32, Option<usize>) = (0, None);
    for (i, (depth, id)) in frame.depth.iter().zip(dets.mask.iter()).enumerate() {
        let d = depth as f64;
        if id == 0 || !(d.is_finite() && d > 0.0) {
            continue;
        }
        if id != last.0 {
            let slot = slots.binary_search_by_key(&id, |s| s.0).ok();
            last = (id, slot.map(|j| slots[j].1));
        }
        let Some(slot) = last.1 else { continue };
        let (u, v) = ((i % width) as u32, (i / width) as u32);
        out[slot].add(cam.point(u, v, d), d, max_depth);
    }
    out
}

fn lift_box(frame: &CameraFrame, cam: &CameraModel, bbox: [u32; 4], max_depth: f64) -> Lifted {
    let width = frame.intrinsics.width as usize;
    let [u0, v0, u1, v1] = bbox;
    let depth_at = |u: u32, v: u32| -> Option<f64> {
        let d = frame.depth.get(v as usize * width + u as usize)? as f64;
        (d.is_finite() && d > 0.0).then_some(d)
    };
    let mut depths: Vec<f64> = (v0..v1)
        .flat_map(|v| (u0..u1).map(move |u| (u, v)))
        .filter_map(|(u, v)| depth_at(u, v))
        .collect();
    let mut out = Lifted::empty();
    if depths.is_empty() {
        return out;
    }
    // The lower median: on a tie between an object and what is behind it, the object
    // (in front) is what the detector boxed.
    let mid = (depths.len() - 1) / 2;
    let median = *depths.select_nth_unstable_by(mid, |a, b| a.total_cmp(b)).1;
    let band = BOX_DEPTH_BAND_M.max(BOX_DEPTH_BAND_FRACTION * median);
    for v in v0..v1 {
        for u in u0..u1 {
            if let Some(d) = depth_at(u, v).filter(|d| (d - median).abs() <= band) {
                out.add(cam.point(u, v, d), d, max_depth);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::optical_pose;
    use cmar_msgs::{Detection, Intrinsics};

    fn frame(depth: Vec<f32>, w: u32, h: u32) -> CameraFrame {
        CameraFrame {
            seq: 1,
            stamp: 0.0,
            intrinsics: Intrinsics::from_hfov(w, h, 1.0),
            camera_pose: optical_pose([0.0, 0.0, 1.0], 0.0, 0.0),
            rgb: vec![0; (3 * w * h) as usize].into(),
            depth: depth.into(),
            segmentation: Vec::<u32>::new().into(),
            labels: Vec::new(),
        }
    }

    fn det(id: u32, bbox: [u32; 4]) -> Detection {
        Detection {
            id,
            instance: None,
            category: "mug".into(),
            score: 0.9,
            bbox,
            openable: false,
            open: false,
        }
    }

    #[test]
    fn a_box_keeps_the_object_and_not_the_wall_behind_it() {
        // 4x4 image: the object (2 m) fills the centre 2x2, the wall (5 m) the rest.
        let mut depth = vec![5.0f32; 16];
        for i in [5, 6, 9, 10] {
            depth[i] = 2.0;
        }
        let f = frame(depth, 4, 4);
        let cam = CameraModel::new(&f.intrinsics, &f.camera_pose).unwrap();
        // A box one pixel too tall on each side: half its pixels are the wall.
        let dets = Detections {
            seq: 1,
            stamp: 0.0,
            width: 4,
            height: 4,
            detector: "test".into(),
            mask: Vec::<u32>::new().into(),
            detections: vec![det(1, [1, 0, 3, 4]), det(2, [1, 1, 3, 3])],
        };
        let lifted = lift(&f, &cam, &dets, &[0, 1], 3.0);
        for l in &lifted {
            assert_eq!((l.pixels, l.near), (4, 4));
            assert!(l.bbox.max[0] < 2.5, "no wall point: {:?}", l.bbox);
        }
        assert_eq!(lifted[0].bbox, lifted[1].bbox);
    }

    #[test]
    fn a_mask_owns_exactly_its_pixels() {
        let f = frame(vec![2.0; 16], 4, 4);
        let cam = CameraModel::new(&f.intrinsics, &f.camera_pose).unwrap();
        let mask: Vec<u32> = (0..16).map(|i| if i % 4 == 0 { 7 } else { 0 }).collect();
        let dets = Detections {
            seq: 1,
            stamp: 0.0,
            width: 4,
            height: 4,
            detector: "test".into(),
            mask: mask.into(),
            detections: vec![det(7, [0, 0, 1, 4]), det(8, [1, 1, 2, 2])],
        };
        let lifted = lift(&f, &cam, &dets, &[1, 0], 1.0);
        assert_eq!(lifted[0].pixels, 0, "id 8 has no mask pixels");
        assert_eq!((lifted[1].pixels, lifted[1].near), (4, 0));
        assert!((lifted[1].bbox.min[0] - 2.0).abs() < 1e-9);
    }
}
