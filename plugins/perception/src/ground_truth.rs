//! The ground-truth detector: a simulated frame's instance segmentation read as
//! `Detections`, what a perfect detector would report. The simulator bridges publish it
//! on the detection key, so simulated and real frames reach perception the same way;
//! the pybullet bridge's `cmar_pybullet/detections.py` applies the same rule.

use cmar_msgs::{CameraFrame, Detection, Detections};

use crate::labels::SurfaceClass;

/// `detector` of the ground-truth detections.
pub const GROUND_TRUTH: &str = "ground-truth";

/// One detection per labelled object instance with pixels in the frame, in id order:
/// its id and instance are the segmentation id, its box the pixels' bounds, its score 1.
/// Walls and floor are not objects and are left out; the mask is the segmentation itself
/// (shared, not copied).
pub fn detections(frame: &CameraFrame) -> Detections {
    let width = frame.intrinsics.width;
    let mut labels: Vec<_> = frame
        .labels
        .iter()
        .filter(|l| l.instance != 0 && SurfaceClass::of(&l.category) == SurfaceClass::Object)
        .collect();
    labels.sort_by_key(|l| l.instance);
    labels.dedup_by_key(|l| l.instance);
    // Pixel bounds per label, [u0, v0, u1, v1] with u1/v1 exclusive; u0 > u1 while empty.
    let mut bounds = vec![[u32::MAX, u32::MAX, 0, 0]; labels.len()];
    if width > 0 {
        let mut last: (u32, Option<usize>) = (0, None);
        for (i, id) in frame.segmentation.iter().enumerate() {
            if id == 0 {
                continue;
            }
            if id != last.0 {
                last = (id, labels.binary_search_by_key(&id, |l| l.instance).ok());
            }
            let Some(k) = last.1 else { continue };
            let (u, v) = ((i % width as usize) as u32, (i / width as usize) as u32);
            let b = &mut bounds[k];
            b[0] = b[0].min(u);
            b[1] = b[1].min(v);
            b[2] = b[2].max(u + 1);
            b[3] = b[3].max(v + 1);
        }
    }
    let detections = labels
        .iter()
        .zip(&bounds)
        .filter(|(_, b)| b[0] < b[2])
        .map(|(l, b)| Detection {
            id: l.instance,
            instance: Some(l.instance),
            category: l.category.clone(),
            score: 1.0,
            bbox: *b,
            openable: l.openable,
            open: l.open,
        })
        .collect();
    Detections {
        seq: frame.seq,
        stamp: frame.stamp,
        width,
        height: frame.intrinsics.height,
        detector: GROUND_TRUTH.into(),
        mask: frame.segmentation.clone(),
        detections,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cmar_msgs::{InstanceLabel, Intrinsics, Pose3};

    fn label(instance: u32, category: &str) -> InstanceLabel {
        InstanceLabel {
            instance,
            category: category.into(),
            openable: instance == 3,
            open: false,
        }
    }

    #[test]
    fn objects_with_pixels_become_boxed_detections_in_id_order() {
        // 4x3 image: id 3 in column 1 rows 0-1, id 2 at (3, 2), wall id 1 elsewhere.
        let seg = vec![1, 3, 1, 1, 1, 3, 1, 1, 1, 1, 1, 2];
        let frame = CameraFrame {
            seq: 9,
            stamp: 2.5,
            intrinsics: Intrinsics::from_hfov(4, 3, 1.0),
            camera_pose: Pose3::default(),
            rgb: vec![0; 36].into(),
            depth: vec![1.0; 12].into(),
            segmentation: seg.into(),
            labels: vec![
                label(3, "cabinet"),
                label(1, "Wall"),
                label(2, "mug"),
                label(7, "absent"),
            ],
        };
        let d = detections(&frame);
        assert_eq!((d.seq, d.stamp, d.width, d.height), (9, 2.5, 4, 3));
        assert_eq!(d.mask, frame.segmentation);
        let got: Vec<_> = d
            .detections
            .iter()
            .map(|x| (x.id, x.instance, x.category.as_str(), x.bbox, x.openable))
            .collect();
        assert_eq!(
            got,
            vec![
                (2, Some(2), "mug", [3, 2, 4, 3], false),
                (3, Some(3), "cabinet", [1, 0, 2, 2], true),
            ]
        );
        assert!(cmar_msgs::validate::check(&cmar_msgs::Msg::Detections(d.into())).is_ok());
    }
}
