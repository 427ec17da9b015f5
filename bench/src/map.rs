//! `cmar bench map`: the cost of one frame's map update on a 30 m × 30 m house at 5 cm
//! (600 × 600 cells) — BEV integration, Voronoi graph rebuild, rooms, frontiers — against
//! the Python reference (`bench/voronoi_ref.py`: numpy, scipy, scikit-image, networkx) run
//! in the same command on the same maps, with an agreement check of their results.
//!
//! The house is a seeded 5 × 5 grid of 5.6 m rooms joined by 1 m doors (a random spanning
//! tree plus extra doors), with furniture; the maps are built from the frames the head
//! camera renders on a tour of it, never from the scene geometry.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use cmar_mapping::rooms::by_constriction;
use cmar_mapping::{GridGeometry, MapConfig, Mapper};
use cmar_msgs::CameraFrame;
use cmar_node::Params;
use cmar_perception::{CameraModel, SurfaceClass};
use cmar_sim::{Door, Object, ObjectKind, Room, Scene, Wall};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::eval::{integrate, map_by_tour, TourFrame};

#[derive(clap::Args, Debug)]
pub struct MapBenchArgs {
    /// Algorithm parameters (TOML).
    #[arg(long, default_value = "config/cmar.toml")]
    pub params: PathBuf,
    /// Seed of the generated house.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Time every k-th frame of the tour.
    #[arg(long, default_value_t = 8)]
    pub every: usize,
    /// How many of the timed frames are exported for the Python reference.
    #[arg(long, default_value_t = 8)]
    pub snapshots: usize,
    /// Python of the virtual environment `scripts/setup.sh` creates.
    #[arg(long, default_value = ".venv/bin/python")]
    pub python: PathBuf,
    #[arg(long, default_value = "bench/voronoi_ref.py")]
    pub reference: PathBuf,
    /// Where the snapshots are written.
    #[arg(long, default_value = "target/bench-map")]
    pub out: PathBuf,
    /// Skip the Python reference.
    #[arg(long)]
    pub no_python: bool,
}

/// Side of the benchmark map (metres): 600 cells at 5 cm.
const EXTENT_M: f64 = 30.0;
const ROOMS_PER_SIDE: usize = 5;
const ROOM_M: f64 = 5.6;
const DOOR_M: f64 = 1.0;
/// Share of the non-tree walls that get a door too.
const EXTRA_DOORS: f64 = 0.25;

/// The generated benchmark house.
pub fn grid_house(seed: u64) -> Result<Scene> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = ROOMS_PER_SIDE;
    let side = n as f64 * ROOM_M;
    let types = [
        "living_room",
        "kitchen",
        "bedroom",
        "bathroom",
        "office",
        "hallway",
    ];
    let mut rooms = Vec::new();
    for r in 0..n {
        for c in 0..n {
            let (x, y) = (c as f64 * ROOM_M, r as f64 * ROOM_M);
            rooms.push(Room {
                id: format!("room_{r}_{c}"),
                room_type: types[(r * n + c) % types.len()].to_string(),
                polygon: vec![
                    [x, y],
                    [x + ROOM_M, y],
                    [x + ROOM_M, y + ROOM_M],
                    [x, y + ROOM_M],
                ],
            });
        }
    }
    let mut walls = Vec::new();
    for k in 0..=n {
        let t = k as f64 * ROOM_M;
        for (from, to) in [([0.0, t], [side, t]), ([t, 0.0], [t, side])] {
            walls.push(Wall {
                from,
                to,
                thickness: 0.1,
                height: 2.5,
            });
        }
    }
    // Walls between neighbours: (room a, room b). A randomised spanning tree (Kruskal on
    // shuffled walls) keeps every room reachable; some other walls get a door too.
    let mut pairs: Vec<(usize, usize)> = Vec::new();
    for r in 0..n {
        for c in 0..n {
            if c + 1 < n {
                pairs.push((r * n + c, r * n + c + 1));
            }
            if r + 1 < n {
                pairs.push((r * n + c, (r + 1) * n + c));
            }
        }
    }
    for i in (1..pairs.len()).rev() {
        pairs.swap(i, rng.gen_range(0..=i));
    }
    let mut parent: Vec<usize> = (0..n * n).collect();
    fn find(p: &mut [usize], mut x: usize) -> usize {
        while p[x] != x {
            p[x] = p[p[x]];
            x = p[x];
        }
        x
    }
    let mut doors = Vec::new();
    for &(a, b) in &pairs {
        let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
        let tree = ra != rb;
        if tree {
            parent[ra] = rb;
        }
        if !(tree || rng.gen_bool(EXTRA_DOORS)) {
            continue;
        }
        let (ar, ac) = (a / n, a % n);
        let off = rng.gen_range(0.6..ROOM_M - 0.6 - DOOR_M);
        let segment = if b == a + 1 {
            let x = (ac + 1) as f64 * ROOM_M;
            let y = ar as f64 * ROOM_M + off;
            [[x, y], [x, y + DOOR_M]]
        } else {
            let y = (ar + 1) as f64 * ROOM_M;
            let x = ac as f64 * ROOM_M + off;
            [[x, y], [x + DOOR_M, y]]
        };
        doors.push(Door {
            id: format!("door_{a}_{b}"),
            segment,
            rooms: [rooms[a].id.clone(), rooms[b].id.clone()],
            openable: true,
            open: true,
        });
    }
    let mut objects = Vec::new();
    for (k, room) in rooms.iter().enumerate() {
        let [x, y] = room.polygon[0];
        // A table somewhere in the middle, a shelf against the south wall.
        let tx = x + rng.gen_range(1.8..ROOM_M - 1.8);
        let ty = y + rng.gen_range(1.8..ROOM_M - 1.8);
        objects.push(fixture(
            format!("table_{k}"),
            "table",
            [tx, ty, 0.375],
            [1.2, 0.8, 0.75],
        ));
        let sx = x + rng.gen_range(1.0..ROOM_M - 1.0);
        objects.push(fixture(
            format!("shelf_{k}"),
            "shelf",
            [sx, y + 0.3, 0.6],
            [1.0, 0.35, 1.2],
        ));
    }
    let scene = Scene {
        name: format!("grid_house_{seed}"),
        rooms,
        walls,
        doors,
        objects,
    };
    scene.validate().context("generated benchmark house")?;
    Ok(scene)
}

fn fixture(id: String, category: &str, position: [f64; 3], size: [f64; 3]) -> Object {
    Object {
        id,
        category: category.into(),
        position,
        yaw: 0.0,
        size,
        kind: ObjectKind::Fixture,
        articulation: Default::default(),
        open: false,
        parent: None,
        relation: None,
    }
}

/// Writes a little-endian NumPy `.npy` file.
fn write_npy(path: &Path, descr: &str, shape: &[usize], bytes: &[u8]) -> Result<()> {
    let shape_s = match shape {
        [n] => format!("({n},)"),
        _ => format!(
            "({})",
            shape
                .iter()
                .map(|s| s.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    let mut header =
        format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape_s}, }}");
    let total = 10 + header.len() + 1;
    header.push_str(&" ".repeat((64 - total % 64) % 64));
    header.push('\n');
    let mut f = std::fs::File::create(path).with_context(|| path.display().to_string())?;
    f.write_all(b"\x93NUMPY\x01\x00")?;
    f.write_all(&(header.len() as u16).to_le_bytes())?;
    f.write_all(header.as_bytes())?;
    f.write_all(bytes)?;
    Ok(())
}

fn cells_of(mapper: &Mapper) -> Vec<u8> {
    match mapper.bev() {
        Some(b) => (0..b.geometry().len()).map(|i| b.cell(i) as u8).collect(),
        None => Vec::new(),
    }
}

/// One timed frame as the reference needs it.
struct Snapshot<'a> {
    before: &'a [u8],
    after: &'a [u8],
    frame: &'a CameraFrame,
    robot: [f64; 2],
    doors: &'a [[f64; 2]],
}

/// Writes a snapshot: the map before and after the frame, its back-projected points.
fn export(dir: &Path, g: &GridGeometry, s: &Snapshot<'_>, params: &Params) -> Result<()> {
    std::fs::create_dir_all(dir)?;
    let frame = s.frame;
    let shape = [g.height as usize, g.width as usize];
    write_npy(&dir.join("before.npy"), "|u1", &shape, s.before)?;
    write_npy(&dir.join("after.npy"), "|u1", &shape, s.after)?;
    let cam = CameraModel::new(&frame.intrinsics, &frame.camera_pose)
        .map_err(|e| anyhow::anyhow!("frame {}: {e}", frame.seq))?;
    let (mut pts, mut classes) = (Vec::new(), Vec::new());
    let w = frame.intrinsics.width as usize;
    for (i, (d, id)) in frame
        .depth
        .iter()
        .zip(frame.segmentation.iter())
        .enumerate()
    {
        let d = d as f64;
        if !(d.is_finite() && d > 0.0) {
            continue;
        }
        let class = frame
            .labels
            .iter()
            .find(|l| l.instance == id)
            .map_or(SurfaceClass::Object, |l| SurfaceClass::of(&l.category));
        let clipped = d > params.camera.max_depth;
        let p = cam.point(
            (i % w) as u32,
            (i / w) as u32,
            d.min(params.camera.max_depth),
        );
        pts.extend(p.iter().flat_map(|v| v.to_le_bytes()));
        classes.push(if clipped {
            3u8
        } else {
            match class {
                SurfaceClass::Object => 0,
                SurfaceClass::Wall => 1,
                SurfaceClass::Floor => 2,
            }
        });
    }
    write_npy(&dir.join("points.npy"), "<f8", &[classes.len(), 3], &pts)?;
    write_npy(&dir.join("classes.npy"), "|u1", &[classes.len()], &classes)?;
    let meta = serde_json::json!({
        "origin": g.origin,
        "resolution": g.resolution,
        "camera": cam.position(),
        "robot": s.robot,
        "doors": s.doors,
        "obstacle_min_z": params.map.obstacle_min_z,
        "obstacle_max_z": params.map.obstacle_max_z,
    });
    std::fs::write(dir.join("meta.json"), meta.to_string())?;
    Ok(())
}

/// Results of the Rust pipeline on one timed frame.
#[derive(Debug, Clone, Default)]
struct Sample {
    frame: usize,
    bev_ms: f64,
    /// Graph, door rooms, object nodes and labelled frontiers.
    graph_ms: f64,
    /// The constriction segmentation (Hydra baseline), for the agreement check.
    constriction_ms: f64,
    nodes: usize,
    door_rooms: usize,
    constriction_rooms: usize,
    frontiers: usize,
    explored: usize,
}

impl Sample {
    fn total(&self) -> f64 {
        self.bev_ms + self.graph_ms + self.constriction_ms
    }
}

fn percentile(v: &[f64], q: f64) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    crate::stats::percentile(&s, q)
}

pub fn run(args: &MapBenchArgs) -> Result<()> {
    let params = Params::load(&args.params)?;
    let scene = grid_house(args.seed)?;
    let mut cfg = MapConfig::from_params(&params);
    cfg.bev.extent_m = EXTENT_M;
    let mut mapper = Mapper::new(cfg);
    let every = args.every.max(1);
    let mut samples: Vec<Sample> = Vec::new();
    let mut count = 0usize;
    // Snapshots need the map before the frame: taken for every timed frame, kept for the
    // ones exported (chosen after the tour, so spread over it).
    #[allow(clippy::type_complexity)] // one tuple per timed frame, local to this loop
    let mut pending: Vec<(
        usize,
        Vec<u8>,
        CameraFrame,
        Vec<u8>,
        [f64; 2],
        Vec<[f64; 2]>,
    )> = Vec::new();
    let frames = map_by_tour(&scene, &params, &mut mapper, |m, t: &TourFrame<'_>| {
        count += 1;
        if !count.is_multiple_of(every) {
            return integrate(m, t);
        }
        let before = if args.no_python {
            Vec::new()
        } else {
            cells_of(m)
        };
        let t0 = Instant::now();
        integrate(m, t)?;
        let t1 = Instant::now();
        // The graph, door rooms and object nodes, with the frontiers found alongside and
        // labelled after: what the mapping node does when a rebuild is due.
        let frontiers = m.rebuild_with_frontiers().len();
        let t2 = Instant::now();
        let topo = m.current_topology().context("no map")?;
        let (nodes, door_rooms) = (topo.graph.nodes.len(), topo.segmentation.rooms);
        let constriction_rooms = by_constriction(&topo.graph).rooms;
        let t3 = Instant::now();
        let ms = |a: Instant, b: Instant| (b - a).as_secs_f64() * 1e3;
        samples.push(Sample {
            frame: count,
            bev_ms: ms(t0, t1),
            graph_ms: ms(t1, t2),
            constriction_ms: ms(t2, t3),
            nodes,
            door_rooms,
            constriction_rooms,
            frontiers,
            explored: m.bev().map_or(0, |b| b.explored_cells()),
        });
        if !args.no_python {
            let after = cells_of(m);
            let robot = m.robot().map_or([0.0; 2], |p| p.xy());
            pending.push((count, before, t.frame.clone(), after, robot, m.doors()));
        }
        Ok(())
    })?;
    let g = *mapper.bev().context("no map")?.geometry();
    println!(
        "house {}: {} rooms, {} doors; tour of {frames} frames; map {}x{} cells at {} m",
        scene.name,
        scene.rooms.len(),
        scene.doors.len(),
        g.width,
        g.height,
        g.resolution
    );
    let col = |f: &dyn Fn(&Sample) -> f64| samples.iter().map(f).collect::<Vec<f64>>();
    println!(
        "rust, {} timed frames: per frame p50 {:.2} ms p90 {:.2} ms (bev {:.2}, graph + door rooms + frontiers {:.2}, constriction rooms {:.2} p50)",
        samples.len(),
        percentile(&col(&|s| s.total()), 0.5),
        percentile(&col(&|s| s.total()), 0.9),
        percentile(&col(&|s| s.bev_ms), 0.5),
        percentile(&col(&|s| s.graph_ms), 0.5),
        percentile(&col(&|s| s.constriction_ms), 0.5),
    );
    if let Some(last) = samples.last() {
        println!(
            "final map: {} explored cells, {} graph nodes, {} door rooms, {} constriction rooms, {} frontiers",
            last.explored, last.nodes, last.door_rooms, last.constriction_rooms, last.frontiers
        );
    }
    if args.no_python {
        return Ok(());
    }

    // Export a spread of the timed frames and run the reference on them.
    let k = args.snapshots.clamp(1, pending.len().max(1));
    let picks: Vec<usize> = (0..k).map(|i| ((i + 1) * pending.len()) / k - 1).collect();
    if args.out.exists() {
        std::fs::remove_dir_all(&args.out).with_context(|| args.out.display().to_string())?;
    }
    let mut exported: Vec<&Sample> = Vec::new();
    for (n, &p) in picks.iter().enumerate() {
        let (frame_no, before, frame, after, _robot, _doors) = &pending[p];
        let dir = args.out.join(format!("snap_{n:02}_frame_{frame_no:05}"));
        let snap = Snapshot {
            before,
            after,
            frame,
            robot: pending[p].4,
            doors: &pending[p].5,
        };
        export(&dir, &g, &snap, &params)?;
        exported.push(
            samples
                .iter()
                .find(|s| s.frame == *frame_no)
                .context("sample")?,
        );
    }
    let out = Command::new(&args.python)
        .arg(&args.reference)
        .arg(&args.out)
        .output()
        .with_context(|| {
            format!(
                "running {} {}",
                args.python.display(),
                args.reference.display()
            )
        })?;
    if !out.status.success() {
        bail!(
            "python reference failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let py: Vec<serde_json::Value> = text
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(serde_json::from_str)
        .collect::<Result<_, _>>()
        .context("parsing the reference's output")?;
    if py.len() != exported.len() {
        bail!(
            "reference answered {} of {} snapshots",
            py.len(),
            exported.len()
        );
    }
    println!();
    println!(
        "{:<28} {:>9} {:>9} {:>7} {:>6}/{:<6} {:>5}/{:<5} {:>5}/{:<5} {:>5}/{:<5}",
        "snapshot",
        "rust ms",
        "py ms",
        "ratio",
        "nodes",
        "py",
        "door",
        "py",
        "cons",
        "py",
        "front",
        "py"
    );
    let (mut rust_t, mut py_t) = (Vec::new(), Vec::new());
    let mut disagreements = Vec::new();
    for (s, p) in exported.iter().zip(&py) {
        let get = |k: &str| p.get(k).and_then(|v| v.as_f64()).unwrap_or(f64::NAN);
        let name = p
            .get("name")
            .and_then(|v| v.as_str())
            .unwrap_or("?")
            .to_string();
        let (pt, pn) = (get("total_ms"), get("nodes"));
        rust_t.push(s.total());
        py_t.push(pt);
        println!(
            "{:<28} {:>9.2} {:>9.1} {:>6.0}x {:>6}/{:<6} {:>5}/{:<5} {:>5}/{:<5} {:>5}/{:<5}",
            name,
            s.total(),
            pt,
            pt / s.total(),
            s.nodes,
            pn,
            s.door_rooms,
            get("door_rooms"),
            s.constriction_rooms,
            get("constriction_rooms"),
            s.frontiers,
            get("frontiers"),
        );
        let node_gap = (s.nodes as f64 - pn).abs() / (s.nodes.max(1) as f64);
        if node_gap > 0.05 {
            disagreements.push(format!(
                "{name}: graph nodes {} vs {pn} ({:.1} %)",
                s.nodes,
                100.0 * node_gap
            ));
        }
        if s.door_rooms as f64 != get("door_rooms") {
            disagreements.push(format!(
                "{name}: door rooms {} vs {}",
                s.door_rooms,
                get("door_rooms")
            ));
        }
        if s.constriction_rooms as f64 != get("constriction_rooms") {
            disagreements.push(format!(
                "{name}: constriction rooms {} vs {}",
                s.constriction_rooms,
                get("constriction_rooms")
            ));
        }
    }
    let (r50, p50) = (percentile(&rust_t, 0.5), percentile(&py_t, 0.5));
    println!();
    println!(
        "same {} maps: rust p50 {:.2} ms, python p50 {:.1} ms, ratio {:.0}x (goal >= 20x); rust goal p50 < 10 ms: {}",
        rust_t.len(),
        r50,
        p50,
        p50 / r50,
        if r50 < 10.0 { "met" } else { "NOT met" }
    );
    if disagreements.is_empty() {
        println!("agreement: same door and constriction room counts, graph nodes within 5 % on every map");
    } else {
        println!("DISAGREEMENT ({}):", disagreements.len());
        for d in &disagreements {
            println!("  {d}");
        }
    }
    Ok(())
}
