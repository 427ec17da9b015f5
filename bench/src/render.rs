//! `cmar bench render`: the head camera's frame time. Renders the evaluation tour (each
//! room's centre spot and both sides of each door, a full turn in the camera's re-render
//! steps) of every house, times each frame, and prints a checksum of every depth and
//! segmentation pixel, so that a change to the ray caster can be shown to be exact.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;
use cmar_msgs::Pose2;
use cmar_node::Params;
use cmar_sim::camera::{Camera, Geometry};
use cmar_sim::World;

use crate::eval::tour_poses;
use cmar_harness::houses;

#[derive(clap::Args, Debug)]
pub struct RenderBenchArgs {
    /// Algorithm parameters (TOML): the camera's size, field of view and mounting.
    #[arg(long, default_value = "config/cmar.toml")]
    pub params: PathBuf,
    /// Houses: test, train, procthor, a ProcTHOR .jsonl.gz or scene files, comma-separated.
    #[arg(long, default_value = "test", value_delimiter = ',')]
    pub houses: Vec<String>,
    /// Tours per house: more give steadier timings (the checksum covers one).
    #[arg(long, default_value_t = 1)]
    pub repeat: usize,
}

/// FNV-1a over the bytes it is fed: a stable checksum, the same on every machine.
struct Fnv(u64);

impl Fnv {
    fn feed(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0 ^ b as u64).wrapping_mul(0x100_0000_01b3);
        }
    }
}

pub fn run(args: &RenderBenchArgs) -> Result<()> {
    let params = Params::load(&args.params)?;
    let scenes = houses::resolve(&args.houses, &params)?;
    let camera = Camera::new(&params.camera);
    let mut times = Vec::new();
    let mut sum = Fnv(0xcbf2_9ce4_8422_2325);
    let mut rays = 0usize;
    for scene in scenes {
        let name = scene.name.clone();
        let world = World::new(scene, Pose2::default(), &params.fetch, &params.sim);
        let geo = Geometry::build(&world);
        let poses = tour_poses(&world);
        for round in 0..args.repeat.max(1) {
            for &pose in &poses {
                let t0 = Instant::now();
                let frame = camera.render(&geo, pose, 0, 0.0);
                times.push(t0.elapsed().as_secs_f64() * 1e3);
                rays += frame.depth.len();
                if round == 0 {
                    for (d, s) in frame.depth.iter().zip(frame.segmentation.iter()) {
                        sum.feed(&d.to_bits().to_le_bytes());
                        sum.feed(&s.to_le_bytes());
                    }
                }
            }
        }
        println!(
            "{name}: {} boxes, {} frames a tour",
            geo.boxes(),
            poses.len()
        );
    }
    let total: f64 = times.iter().sum();
    times.sort_by(f64::total_cmp);
    let at = |q: f64| times[((times.len() - 1) as f64 * q).round() as usize];
    println!(
        "{} frames of {} x {}: per frame p50 {:.3} ms, p90 {:.3} ms; {:.1} M rays/s",
        times.len(),
        params.camera.width,
        params.camera.height,
        at(0.5),
        at(0.9),
        rays as f64 / total / 1e3,
    );
    println!(
        "checksum of the first tour's depth and segmentation: {:016x}",
        sum.0
    );
    Ok(())
}
