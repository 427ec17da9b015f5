//! Pinhole back-projection: a pixel and its depth to a world point, through the frame's
//! `Intrinsics` and camera-to-world `camera_pose` (optical frame: x right, y down,
//! z forward; quaternion `[x, y, z, w]`). Mapping back-projects through this too, so the
//! two nodes can never disagree on where a pixel lies.
//!
//! Convention: pixel `(u, v)` is sampled at its centre, `(u + 0.5, v + 0.5)`, and depth is
//! measured along the optical axis, as `CameraFrame` documents.

use cmar_msgs::{Intrinsics, Pose2, Pose3};

/// A validated camera: intrinsics and the rotation as a matrix, ready for per-pixel use.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraModel {
    intrinsics: Intrinsics,
    /// Columns are the optical x, y, z axes expressed in the world frame.
    axes: [[f64; 3]; 3],
    translation: [f64; 3],
}

impl CameraModel {
    /// Refuses non-finite or degenerate intrinsics and non-unit-normalisable rotations.
    pub fn new(intrinsics: &Intrinsics, pose: &Pose3) -> Result<Self, String> {
        let Intrinsics { fx, fy, cx, cy, .. } = *intrinsics;
        if !(fx.is_finite() && fy.is_finite() && fx > 0.0 && fy > 0.0) {
            return Err(format!(
                "focal lengths must be positive, got fx={fx} fy={fy}"
            ));
        }
        if !(cx.is_finite() && cy.is_finite()) {
            return Err(format!("principal point must be finite, got ({cx}, {cy})"));
        }
        if pose.translation.iter().any(|v| !v.is_finite()) {
            return Err(format!("translation {:?} is not finite", pose.translation));
        }
        let axes = rotation_axes(pose.rotation)?;
        Ok(Self {
            intrinsics: *intrinsics,
            axes,
            translation: pose.translation,
        })
    }

    pub fn intrinsics(&self) -> &Intrinsics {
        &self.intrinsics
    }

    /// The optical centre in the world.
    pub fn position(&self) -> [f64; 3] {
        self.translation
    }

    /// The world-frame direction of pixel `(u, v)` scaled so that its optical-z component
    /// is 1: multiplying by the pixel's depth gives the offset from the optical centre.
    #[inline]
    pub fn ray(&self, u: u32, v: u32) -> [f64; 3] {
        let i = &self.intrinsics;
        let a = (u as f64 + 0.5 - i.cx) / i.fx;
        let b = (v as f64 + 0.5 - i.cy) / i.fy;
        let [ex, ey, ez] = self.axes;
        [
            a * ex[0] + b * ey[0] + ez[0],
            a * ex[1] + b * ey[1] + ez[1],
            a * ex[2] + b * ey[2] + ez[2],
        ]
    }

    /// The world point of pixel `(u, v)` at `depth` metres along the optical axis.
    #[inline]
    pub fn point(&self, u: u32, v: u32, depth: f64) -> [f64; 3] {
        let r = self.ray(u, v);
        let t = self.translation;
        [
            t[0] + depth * r[0],
            t[1] + depth * r[1],
            t[2] + depth * r[2],
        ]
    }

    /// A planar pose under the camera: its position, and the yaw of its forward axis
    /// projected on the floor (a fallback for when no odometry has arrived yet).
    pub fn ground_pose(&self) -> Pose2 {
        let f = self.axes[2];
        // Looking straight down leaves no horizontal forward: use the image's up instead.
        let (fx, fy) = if f[0].hypot(f[1]) > 1e-6 {
            (f[0], f[1])
        } else {
            (-self.axes[1][0], -self.axes[1][1])
        };
        Pose2::new(self.translation[0], self.translation[1], fy.atan2(fx))
    }
}

/// The optical axes of a quaternion `[x, y, z, w]`, normalised first.
fn rotation_axes(q: [f64; 4]) -> Result<[[f64; 3]; 3], String> {
    let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    if !(n.is_finite() && n > 1e-9) {
        return Err(format!("rotation {q:?} is not a usable quaternion"));
    }
    let [x, y, z, w] = q.map(|v| v / n);
    // Column k of the rotation matrix is the image of basis vector k.
    Ok([
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y + w * z),
            2.0 * (x * z - w * y),
        ],
        [
            2.0 * (x * y - w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z + w * x),
        ],
        [
            2.0 * (x * z + w * y),
            2.0 * (y * z - w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ])
}

/// The camera-to-world pose of an optical frame at `translation` whose forward axis has
/// heading `yaw` (radians, about world Z) and is tilted down by `tilt` radians, with no
/// roll: what a pan-tilt head such as the Fetch's produces. Handy for bridges and tests.
pub fn optical_pose(translation: [f64; 3], yaw: f64, tilt: f64) -> Pose3 {
    let (sy, cy) = yaw.sin_cos();
    let (st, ct) = tilt.sin_cos();
    let forward = [ct * cy, ct * sy, -st];
    let right = [sy, -cy, 0.0];
    // down = forward × right keeps the frame right-handed (x right, y down, z forward).
    let down = [
        forward[1] * right[2] - forward[2] * right[1],
        forward[2] * right[0] - forward[0] * right[2],
        forward[0] * right[1] - forward[1] * right[0],
    ];
    Pose3 {
        translation,
        rotation: quaternion_of([right, down, forward]),
    }
}

/// Shepperd's method: the unit quaternion `[x, y, z, w]` of a rotation given by columns.
fn quaternion_of(cols: [[f64; 3]; 3]) -> [f64; 4] {
    let m = |r: usize, c: usize| cols[c][r];
    let trace = m(0, 0) + m(1, 1) + m(2, 2);
    if trace > 0.0 {
        let s = 2.0 * (trace + 1.0).sqrt();
        [
            (m(2, 1) - m(1, 2)) / s,
            (m(0, 2) - m(2, 0)) / s,
            (m(1, 0) - m(0, 1)) / s,
            0.25 * s,
        ]
    } else if m(0, 0) > m(1, 1) && m(0, 0) > m(2, 2) {
        let s = 2.0 * (1.0 + m(0, 0) - m(1, 1) - m(2, 2)).sqrt();
        [
            0.25 * s,
            (m(0, 1) + m(1, 0)) / s,
            (m(0, 2) + m(2, 0)) / s,
            (m(2, 1) - m(1, 2)) / s,
        ]
    } else if m(1, 1) > m(2, 2) {
        let s = 2.0 * (1.0 + m(1, 1) - m(0, 0) - m(2, 2)).sqrt();
        [
            (m(0, 1) + m(1, 0)) / s,
            0.25 * s,
            (m(1, 2) + m(2, 1)) / s,
            (m(0, 2) - m(2, 0)) / s,
        ]
    } else {
        let s = 2.0 * (1.0 + m(2, 2) - m(0, 0) - m(1, 1)).sqrt();
        [
            (m(0, 2) + m(2, 0)) / s,
            (m(1, 2) + m(2, 1)) / s,
            0.25 * s,
            (m(1, 0) - m(0, 1)) / s,
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: [f64; 3], b: [f64; 3]) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-9)
    }

    #[test]
    fn optical_pose_round_trips_through_the_quaternion() {
        let pose = optical_pose([1.0, 2.0, 1.0], 0.7, 0.3);
        let cam = CameraModel::new(&Intrinsics::from_hfov(4, 4, 1.0), &pose).unwrap();
        let (sy, cy) = 0.7f64.sin_cos();
        let (st, ct) = 0.3f64.sin_cos();
        assert!(close(cam.axes[2], [ct * cy, ct * sy, -st]));
        assert!(close(cam.axes[0], [sy, -cy, 0.0]));
        assert!((cam.ground_pose().yaw - 0.7).abs() < 1e-9);
    }

    #[test]
    fn centre_pixel_lies_on_the_optical_axis() {
        // 2x2 image: the optical axis passes through the corner shared by all 4 pixels,
        // so check a 1x1 image whose single pixel centre is the principal point.
        let intr = Intrinsics::from_hfov(1, 1, 1.0);
        let cam = CameraModel::new(&intr, &optical_pose([0.0, 0.0, 1.0], 0.0, 0.0)).unwrap();
        assert!(close(cam.point(0, 0, 2.0), [2.0, 0.0, 1.0]));
    }

    #[test]
    fn bad_poses_and_intrinsics_are_refused() {
        let intr = Intrinsics::from_hfov(4, 4, 1.0);
        let zero = Pose3 {
            translation: [0.0; 3],
            rotation: [0.0; 4],
        };
        assert!(CameraModel::new(&intr, &zero).is_err());
        let nan = Pose3 {
            translation: [f64::NAN, 0.0, 0.0],
            ..Pose3::default()
        };
        assert!(CameraModel::new(&intr, &nan).is_err());
        let mut bad = intr;
        bad.fx = 0.0;
        assert!(CameraModel::new(&bad, &Pose3::default()).is_err());
    }
}
