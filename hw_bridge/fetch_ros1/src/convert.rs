//! ROS 1 messages to cmar's and back: camera frames from a paired RGB and depth image
//! with the camera_info intrinsics and the optical frame's pose from tf, odometry in the
//! map frame, and the Twist that carries a velocity command. Pure functions.

use bytes::Bytes;
use cmar_msgs::{CameraFrame, Intrinsics, Odometry, Pixels, Pose2, Pose3};
use nalgebra::Isometry3;

use crate::image::{self, ImageError, RawImage};
use crate::ros::{geometry_msgs, nav_msgs, sensor_msgs, std_msgs};
use crate::tf::isometry;

/// Seconds of a ROS header stamp.
pub fn stamp(h: &std_msgs::Header) -> f64 {
    h.stamp.secs as f64 + h.stamp.nsecs as f64 * 1e-9
}

/// Unix seconds as a ROS stamp (the inverse of [`stamp`]).
pub fn ros_time(unix_s: f64) -> roslibrust::codegen::integral_types::Time {
    let secs = unix_s.floor();
    roslibrust::codegen::integral_types::Time {
        secs: secs as i32,
        nsecs: ((unix_s - secs) * 1e9) as i32,
    }
}

/// The wall clock in unix seconds, what ROS stamps count.
pub fn unix_now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// The fields of an image message, borrowed.
pub fn raw(img: &sensor_msgs::Image) -> RawImage<'_> {
    RawImage {
        width: img.width,
        height: img.height,
        encoding: &img.encoding,
        is_bigendian: img.is_bigendian != 0,
        step: img.step,
        data: &img.data,
    }
}

/// Pinhole intrinsics from a camera_info's K matrix (distortion is left to the driver's
/// rectification; the Fetch's openni2 images are close to pinhole).
pub fn intrinsics(info: &sensor_msgs::CameraInfo) -> Result<Intrinsics, String> {
    let k = &info.K;
    let (fx, fy, cx, cy) = (k[0], k[4], k[2], k[5]);
    if info.width == 0 || info.height == 0 {
        return Err(format!(
            "camera_info is {} x {}: no image",
            info.width, info.height
        ));
    }
    if !(fx.is_finite() && fy.is_finite() && fx > 0.0 && fy > 0.0) {
        return Err(format!(
            "camera_info has focal lengths {fx} and {fy}: not calibrated"
        ));
    }
    if !(cx.is_finite() && cy.is_finite()) {
        return Err(format!("camera_info has principal point ({cx}, {cy})"));
    }
    // ROS puts pixel (u, v)'s centre at (u, v); cmar at (u + 0.5, v + 0.5) (see
    // `Intrinsics`): the same principal point is half a pixel further in cmar's terms.
    Ok(Intrinsics {
        width: info.width,
        height: info.height,
        fx,
        fy,
        cx: cx + 0.5,
        cy: cy + 0.5,
    })
}

/// Intrinsics of the same camera after box-filtering by `factor`. In cmar's convention
/// pixel edges sit on integers, so every image coordinate simply divides by the factor.
pub fn scaled(i: Intrinsics, factor: u32) -> Intrinsics {
    let f = factor as f64;
    Intrinsics {
        width: i.width / factor,
        height: i.height / factor,
        fx: i.fx / f,
        fy: i.fy / f,
        cx: i.cx / f,
        cy: i.cy / f,
    }
}

pub fn pose3(iso: &Isometry3<f64>) -> Pose3 {
    let t = iso.translation.vector;
    let q = iso.rotation.quaternion();
    Pose3 {
        translation: [t.x, t.y, t.z],
        rotation: [q.i, q.j, q.k, q.w],
    }
}

/// The planar pose (x, y, yaw) of a 3D pose.
pub fn pose2(iso: &Isometry3<f64>) -> Pose2 {
    let t = iso.translation.vector;
    let (_, _, yaw) = iso.rotation.euler_angles();
    Pose2::new(t.x, t.y, yaw)
}

/// A camera frame from a paired RGB and depth image. Depth sets the frame's size: RGB at a
/// whole multiple of it is box-filtered down (the 160 x 120 downsampled stream), and the
/// intrinsics are scaled from RGB's camera_info unless `depth_intrinsics` are given.
/// A real frame has no segmentation: it is sent empty (no 1.2 MB of zeros at 640x480)
/// with no labels; objects come from a detector on `sensors/head_camera/detections`.
pub fn camera_frame(
    seq: u64,
    stamp: f64,
    rgb_msg: &sensor_msgs::Image,
    depth_msg: &sensor_msgs::Image,
    rgb_intrinsics: Intrinsics,
    depth_intrinsics: Option<Intrinsics>,
    camera_pose: Pose3,
) -> Result<CameraFrame, ImageError> {
    let rgb = image::rgb(&raw(rgb_msg))?;
    let depth = image::depth_m(&raw(depth_msg))?;
    let factor = image::scale_factor(
        (rgb_msg.width, rgb_msg.height),
        (depth_msg.width, depth_msg.height),
    )?;
    let rgb = image::downsample_rgb(&rgb, rgb_msg.width, rgb_msg.height, factor);
    let intrinsics = depth_intrinsics.unwrap_or_else(|| scaled(rgb_intrinsics, factor));
    let intrinsics = Intrinsics {
        width: depth_msg.width,
        height: depth_msg.height,
        ..intrinsics
    };
    Ok(CameraFrame {
        seq,
        stamp,
        intrinsics,
        camera_pose,
        rgb: Bytes::from(rgb),
        depth: Pixels::from(depth),
        segmentation: Pixels::from(Vec::<u32>::new()),
        labels: Vec::new(),
    })
}

/// The base's odometry in the map frame: `map_from_odom` composed with the odometry pose
/// (identity when no localisation runs), with the body velocities.
pub fn odometry(
    msg: &nav_msgs::Odometry,
    map_from_odom: Option<&Isometry3<f64>>,
    stamp: f64,
) -> Result<Odometry, String> {
    let p = &msg.pose.pose;
    let base = isometry(
        [p.position.x, p.position.y, p.position.z],
        [
            p.orientation.x,
            p.orientation.y,
            p.orientation.z,
            p.orientation.w,
        ],
    )
    .ok_or("odometry pose is not finite or its quaternion is zero")?;
    let pose = match map_from_odom {
        Some(m) => m * base,
        None => base,
    };
    let (linear, angular) = (msg.twist.twist.linear.x, msg.twist.twist.angular.z);
    if !(linear.is_finite() && angular.is_finite()) {
        return Err(format!(
            "odometry twist is not finite ({linear}, {angular})"
        ));
    }
    Ok(Odometry {
        stamp,
        pose: pose2(&pose),
        linear,
        angular,
    })
}

/// The Twist for a base command: only `linear.x` and `angular.z` are used by the Fetch.
pub fn twist(v: [f64; 2]) -> geometry_msgs::Twist {
    geometry_msgs::Twist {
        linear: geometry_msgs::Vector3 {
            x: v[0],
            y: 0.0,
            z: 0.0,
        },
        angular: geometry_msgs::Vector3 {
            x: 0.0,
            y: 0.0,
            z: v[1],
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image(w: u32, h: u32, encoding: &str, bpp: u32, fill: u8) -> sensor_msgs::Image {
        sensor_msgs::Image {
            width: w,
            height: h,
            encoding: encoding.into(),
            step: w * bpp,
            data: vec![fill; (w * h * bpp) as usize],
            ..Default::default()
        }
    }

    fn info(w: u32, h: u32) -> sensor_msgs::CameraInfo {
        let mut i = sensor_msgs::CameraInfo {
            width: w,
            height: h,
            ..Default::default()
        };
        i.K = [525.0, 0.0, 319.5, 0.0, 525.0, 239.5, 0.0, 0.0, 1.0];
        i
    }

    #[test]
    fn full_and_downsampled_frames_have_consistent_sizes() {
        let rgb = image(640, 480, "bgr8", 3, 10);
        let depth = image(640, 480, "16UC1", 2, 0);
        let k = intrinsics(&info(640, 480)).unwrap();
        let f = camera_frame(1, 2.0, &rgb, &depth, k, None, Pose3::default()).unwrap();
        f.check_shape().unwrap();
        assert_eq!(f.intrinsics.fx, 525.0);
        // ROS's 319.5 is the centre of pixel 319.5 counted from pixel centres: cmar counts
        // from pixel edges, so the principal point is the image's middle, 320.
        assert_eq!((f.intrinsics.cx, f.intrinsics.cy), (320.0, 240.0));
        let small = image(160, 120, "32FC1", 4, 0);
        let f = camera_frame(2, 2.0, &rgb, &small, k, None, Pose3::default()).unwrap();
        f.check_shape().unwrap();
        assert_eq!((f.intrinsics.width, f.intrinsics.fx), (160, 525.0 / 4.0));
        assert!((f.intrinsics.cx - 80.0).abs() < 1e-9);
        let odd = image(150, 120, "32FC1", 4, 0);
        assert!(camera_frame(3, 2.0, &rgb, &odd, k, None, Pose3::default()).is_err());
    }

    #[test]
    fn uncalibrated_camera_info_is_refused() {
        assert!(intrinsics(&sensor_msgs::CameraInfo {
            width: 640,
            height: 480,
            ..Default::default()
        })
        .unwrap_err()
        .contains("not calibrated"));
    }

    #[test]
    fn odometry_composes_with_localisation() {
        let mut o = nav_msgs::Odometry::default();
        o.pose.pose.position.x = 1.0;
        o.pose.pose.orientation.w = 1.0;
        o.twist.twist.linear.x = 0.3;
        let m = isometry(
            [0.0, 5.0, 0.0],
            [
                0.0,
                0.0,
                (0.25f64 * std::f64::consts::PI).sin(),
                (0.25f64 * std::f64::consts::PI).cos(),
            ],
        )
        .unwrap();
        let odom = odometry(&o, Some(&m), 3.0).unwrap();
        assert!((odom.pose.x).abs() < 1e-9 && (odom.pose.y - 6.0).abs() < 1e-9);
        assert!((odom.pose.yaw - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
        assert_eq!(odom.linear, 0.3);
        o.pose.pose.orientation.w = 0.0;
        assert!(odometry(&o, None, 3.0).is_err());
    }
}
