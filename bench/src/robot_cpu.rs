//! The robot-side CPU per camera frame, on one core: what the Fetch's GPU-less computer
//! spends on each RGB-D frame of its head camera in the hardware bridge (ROS images to a
//! `CameraFrame`), perception (lifting a detector's boxes and masks with the depth) and
//! mapping (the BEV update, the Voronoi graph, rooms and frontiers, the map message).
//! The frames are the headless camera's renders of a house's evaluation tour at the
//! Fetch's 640 x 480 and at the 160 x 120 downsampled stream, sent as the Fetch's drivers
//! send them (`rgb8` with `16UC1` millimetres at full size, `32FC1` metres downsampled);
//! the detections are the ground truth's, as a detector on another machine would deliver
//! them (their cost is the detector's, not the robot's). Everything runs on a one-thread
//! rayon pool, so the wall time per frame is one core's CPU time.

use std::time::Instant;

use anyhow::{anyhow, Context, Result};
use cmar_fetch_ros1::convert;
use cmar_fetch_ros1::ros::{sensor_msgs, std_msgs};
use cmar_mapping::{MapConfig, Mapper};
use cmar_msgs::{CameraFrame, Pose2};
use cmar_node::Params;
use cmar_perception::{ground_truth, Perception, SeenRule};
use cmar_sim::camera::{Camera, Geometry};
use cmar_sim::{Scene, World};

use crate::eval::tour_poses;
use crate::stats::percentile;

/// Per-frame times (seconds) of one resolution, in tour order.
pub struct CpuPerFrame {
    pub width: u32,
    pub height: u32,
    pub bridge: Vec<f64>,
    pub perception: Vec<f64>,
    pub mapping: Vec<f64>,
    pub total: Vec<f64>,
}

impl CpuPerFrame {
    /// One line: medians and the p99 of the total against the 15 Hz budget.
    pub fn line(&self) -> String {
        let med = |v: &[f64]| {
            let mut v = v.to_vec();
            v.sort_by(f64::total_cmp);
            1e3 * percentile(&v, 0.5)
        };
        let mut total = self.total.clone();
        total.sort_by(f64::total_cmp);
        format!(
            "{} x {}: bridge {:.2} ms + perception {:.2} ms + mapping {:.2} ms = {:.2} ms per frame (median; p99 {:.2} ms; n = {}); budget at 15 Hz 66.7 ms",
            self.width,
            self.height,
            med(&self.bridge),
            med(&self.perception),
            med(&self.mapping),
            med(&self.total),
            1e3 * percentile(&total, 0.99),
            total.len(),
        )
    }
}

/// The images the Fetch's drivers would send for `frame`.
fn ros_images(frame: &CameraFrame, millimetres: bool) -> (sensor_msgs::Image, sensor_msgs::Image) {
    let k = frame.intrinsics;
    let header = std_msgs::Header {
        frame_id: "head_camera_rgb_optical_frame".into(),
        ..Default::default()
    };
    let rgb = sensor_msgs::Image {
        header: header.clone(),
        width: k.width,
        height: k.height,
        encoding: "rgb8".into(),
        step: 3 * k.width,
        data: frame.rgb.to_vec(),
        ..Default::default()
    };
    let (encoding, step, data): (&str, u32, Vec<u8>) = if millimetres {
        let mm = frame
            .depth
            .iter()
            .flat_map(|d| ((d * 1000.0).round().clamp(0.0, 65535.0) as u16).to_le_bytes());
        ("16UC1", 2 * k.width, mm.collect())
    } else {
        let m = frame.depth.iter().flat_map(|d| d.to_le_bytes());
        ("32FC1", 4 * k.width, m.collect())
    };
    let depth = sensor_msgs::Image {
        header,
        width: k.width,
        height: k.height,
        encoding: encoding.into(),
        step,
        data,
        ..Default::default()
    };
    (rgb, depth)
}

/// Times the tour of `scene` at `width` x `height`.
pub fn measure(params: &Params, scene: Scene, width: u32, height: u32) -> Result<CpuPerFrame> {
    let mut params = params.clone();
    params.camera.width = width;
    params.camera.height = height;
    // The seen rule's pixel count is for the benchmark's 160 x 120 render: scale it.
    let scale = (width * height) as f64 / (160.0 * 120.0);
    params.camera.seen_min_pixels = (params.camera.seen_min_pixels as f64 * scale).round() as u32;
    let world = World::new(scene, Pose2::default(), &params.fetch, &params.sim);
    let geometry = Geometry::build(&world);
    let camera = Camera::new(&params.camera);
    let poses = tour_poses(&world);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .context("a one-thread pool")?;
    let mut out = CpuPerFrame {
        width,
        height,
        bridge: Vec::new(),
        perception: Vec::new(),
        mapping: Vec::new(),
        total: Vec::new(),
    };
    let mut perception = Perception::new(SeenRule::from_params(&params.camera));
    let mut mapper = Mapper::new(MapConfig::from_params(&params));
    let millimetres = width >= 640;
    pool.install(|| -> Result<()> {
        for (seq, &pose) in poses.iter().enumerate() {
            let rendered = camera.render(&geometry, pose, seq as u64, seq as f64 * 0.1);
            let detections = ground_truth::detections(&rendered);
            let (rgb, depth) = ros_images(&rendered, millimetres);
            let t0 = Instant::now();
            let frame = convert::camera_frame(
                rendered.seq,
                rendered.stamp,
                &rgb,
                &depth,
                rendered.intrinsics,
                None,
                rendered.camera_pose,
            )
            .map_err(|e| anyhow!("converting frame {seq}: {e}"))?;
            let t1 = Instant::now();
            let obs = perception
                .observe(&frame, &detections, Some(pose))
                .map_err(|e| anyhow!("perceiving frame {seq}: {e}"))?;
            let t2 = Instant::now();
            mapper.set_robot(pose);
            mapper.observe_objects(&obs);
            mapper
                .integrate_frame(&frame)
                .map_err(|e| anyhow!("mapping frame {seq}: {e}"))?;
            let topology = mapper.topology(frame.stamp);
            let bev = mapper.bev_map(frame.stamp);
            let t3 = Instant::now();
            std::hint::black_box((topology, bev));
            out.bridge.push((t1 - t0).as_secs_f64());
            out.perception.push((t2 - t1).as_secs_f64());
            out.mapping.push((t3 - t2).as_secs_f64());
            out.total.push((t3 - t0).as_secs_f64());
        }
        Ok(())
    })?;
    Ok(out)
}
