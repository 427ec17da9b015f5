//! Top-down pictures of a scene for reports and debugging: rooms tinted by type, the BEV
//! map underneath if given, walls, doors, furniture and movables, the driven path, opened
//! containers and highlighted targets. Drawing only; it never changes a scene.

use cmar_msgs::{BevMap, Cell, Pose2};
use image::{Rgb, RgbImage};

use crate::geom2::{point_in_polygon, Rect2};
use crate::scene::{ObjectKind, Scene};
use crate::structure::{Entity, Structure};

/// Pixels per metre.
pub const SCALE: f64 = 40.0;
/// Blank border around the house (metres).
pub const MARGIN: f64 = 0.5;
/// Ten colours told apart on white and on a dark map (Tableau 10), for series and ids
/// drawn side by side: the figures' methods, the Foxglove view's rooms and areas.
pub const TABLEAU_10: [[u8; 3]; 10] = [
    [31, 119, 180],
    [255, 127, 14],
    [44, 160, 44],
    [214, 39, 40],
    [148, 103, 189],
    [140, 86, 75],
    [227, 119, 194],
    [127, 127, 127],
    [188, 189, 34],
    [23, 190, 207],
];

struct Canvas {
    img: RgbImage,
    origin: [f64; 2],
    top: f64,
}

impl Canvas {
    /// World point to pixel centre (y flipped: north is up).
    fn px(&self, p: [f64; 2]) -> (f64, f64) {
        ((p[0] - self.origin[0]) * SCALE, (self.top - p[1]) * SCALE)
    }

    fn world(&self, x: u32, y: u32) -> [f64; 2] {
        [
            self.origin[0] + (x as f64 + 0.5) / SCALE,
            self.top - (y as f64 + 0.5) / SCALE,
        ]
    }

    fn put(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as u32) < self.img.width() && (y as u32) < self.img.height() {
            self.img.put_pixel(x as u32, y as u32, Rgb(c));
        }
    }

    /// Fills every pixel whose centre satisfies `inside`, within world bounds `lo..hi`.
    fn fill(&mut self, lo: [f64; 2], hi: [f64; 2], c: [u8; 3], inside: impl Fn([f64; 2]) -> bool) {
        let (x0, y1) = self.px(lo);
        let (x1, y0) = self.px(hi);
        let (w, h) = (self.img.width() as f64, self.img.height() as f64);
        let xs = x0.floor().clamp(0.0, w) as u32..x1.ceil().clamp(0.0, w) as u32;
        let ys = y0.floor().clamp(0.0, h) as u32..y1.ceil().clamp(0.0, h) as u32;
        for y in ys {
            for x in xs.clone() {
                if inside(self.world(x, y)) {
                    self.img.put_pixel(x, y, Rgb(c));
                }
            }
        }
    }

    fn rect(&mut self, r: &Rect2, c: [u8; 3]) {
        let (lo, hi) = r.bounds();
        self.fill(lo, hi, c, |p| r.contains(p));
    }

    fn outline(&mut self, r: &Rect2, c: [u8; 3]) {
        let k = r.corners();
        for i in 0..4 {
            self.line(k[i], k[(i + 1) % 4], c, 1);
        }
    }

    fn line(&mut self, a: [f64; 2], b: [f64; 2], c: [u8; 3], width: i64) {
        let (ax, ay) = self.px(a);
        let (bx, by) = self.px(b);
        let n = ((bx - ax).abs().max((by - ay).abs()).ceil() as usize).max(1);
        for i in 0..=n {
            let t = i as f64 / n as f64;
            let (x, y) = (ax + t * (bx - ax), ay + t * (by - ay));
            for dy in -(width / 2)..=(width / 2) {
                for dx in -(width / 2)..=(width / 2) {
                    self.put(x as i64 + dx, y as i64 + dy, c);
                }
            }
        }
    }

    fn disc(&mut self, p: [f64; 2], radius_m: f64, c: [u8; 3]) {
        let lo = [p[0] - radius_m, p[1] - radius_m];
        let hi = [p[0] + radius_m, p[1] + radius_m];
        self.fill(lo, hi, c, |q| (q[0] - p[0]).hypot(q[1] - p[1]) <= radius_m);
    }

    fn ring(&mut self, p: [f64; 2], radius_m: f64, c: [u8; 3]) {
        let inner = radius_m - 2.0 / SCALE;
        let lo = [p[0] - radius_m, p[1] - radius_m];
        let hi = [p[0] + radius_m, p[1] + radius_m];
        self.fill(lo, hi, c, |q| {
            let d = (q[0] - p[0]).hypot(q[1] - p[1]);
            d <= radius_m && d >= inner
        });
    }
}

/// A pale tint per room type.
fn room_tint(room_type: &str) -> [u8; 3] {
    match room_type {
        "kitchen" => [250, 240, 210],
        "dining" | "dining_room" => [245, 230, 230],
        "living" | "living_room" => [230, 245, 230],
        "bedroom" => [230, 235, 250],
        "bathroom" => [220, 245, 250],
        "hallway" | "corridor" => [238, 238, 238],
        "office" => [245, 235, 250],
        _ => [240, 240, 235],
    }
}

/// Draws the scene from above; `opened` and `highlight` are scene object ids.
pub fn render_topdown(
    scene: &Scene,
    trajectory: &[Pose2],
    opened: &[String],
    highlight: &[String],
    bev: Option<&BevMap>,
) -> RgbImage {
    let (lo, hi) = scene.bounds();
    let origin = [lo[0] - MARGIN, lo[1] - MARGIN];
    let top = hi[1] + MARGIN;
    let w = ((hi[0] + MARGIN - origin[0]) * SCALE).ceil().max(1.0) as u32;
    let h = ((top - origin[1]) * SCALE).ceil().max(1.0) as u32;
    let mut cv = Canvas {
        img: RgbImage::from_pixel(w, h, Rgb([255, 255, 255])),
        origin,
        top,
    };
    for r in &scene.rooms {
        let mut rlo = [f64::MAX; 2];
        let mut rhi = [f64::MIN; 2];
        for p in &r.polygon {
            for i in 0..2 {
                rlo[i] = rlo[i].min(p[i]);
                rhi[i] = rhi[i].max(p[i]);
            }
        }
        cv.fill(rlo, rhi, room_tint(&r.room_type), |p| {
            point_in_polygon(p, &r.polygon)
        });
    }
    if let Some(bev) = bev {
        draw_bev(&mut cv, bev);
    }
    let structure = Structure::new(scene);
    for s in &structure.walls {
        let c = match s.entity {
            Entity::Door(_) => [120, 70, 30],
            _ => [60, 60, 60],
        };
        cv.rect(&s.footprint, c);
    }
    for (j, d) in scene.doors.iter().enumerate() {
        let panel = &structure.panels[j];
        if d.open {
            cv.outline(&panel.footprint, [120, 70, 30]);
        } else {
            cv.rect(&panel.footprint, [170, 100, 40]);
        }
    }
    // Furniture first, movables on top, so small things stay visible.
    for kind in [
        ObjectKind::Fixture,
        ObjectKind::Container,
        ObjectKind::Movable,
    ] {
        for o in scene.objects.iter().filter(|o| o.kind == kind) {
            let fp = o.footprint();
            match kind {
                ObjectKind::Fixture => cv.rect(&fp, [185, 175, 160]),
                ObjectKind::Container => {
                    cv.rect(&fp, [120, 150, 200]);
                    // A stroke on the front (local +x) shows which way it opens.
                    if o.is_articulated() {
                        let a = fp.to_world([fp.half[0], -fp.half[1]]);
                        let b = fp.to_world([fp.half[0], fp.half[1]]);
                        cv.line(a, b, [30, 60, 140], 3);
                    }
                }
                ObjectKind::Movable => {
                    cv.disc([o.position[0], o.position[1]], 0.06, [230, 120, 20])
                }
            }
            if opened.contains(&o.id) {
                cv.outline(&fp, [0, 170, 0]);
                let k = fp.corners();
                cv.line(k[0], k[2], [0, 170, 0], 1);
                cv.line(k[1], k[3], [0, 170, 0], 1);
            }
            if highlight.contains(&o.id) {
                cv.ring([o.position[0], o.position[1]], 0.25, [220, 0, 200]);
            }
        }
    }
    for pair in trajectory.windows(2) {
        cv.line(pair[0].xy(), pair[1].xy(), [220, 30, 30], 3);
    }
    if let Some(last) = trajectory.last() {
        cv.disc(last.xy(), 0.15, [220, 30, 30]);
        let tip = [last.x + 0.3 * last.yaw.cos(), last.y + 0.3 * last.yaw.sin()];
        cv.line(last.xy(), tip, [120, 0, 0], 3);
    }
    if let Some(first) = trajectory.first() {
        cv.ring(first.xy(), 0.15, [30, 30, 220]);
    }
    cv.img
}

fn draw_bev(cv: &mut Canvas, bev: &BevMap) {
    let res = bev.resolution;
    if !(res.is_finite() && res > 0.0) || bev.cells.len() < (bev.width * bev.height) as usize {
        return;
    }
    for row in 0..bev.height {
        for col in 0..bev.width {
            let cell = bev.cells[(row * bev.width + col) as usize];
            let c = if cell == Cell::Free as u8 {
                [205, 225, 205]
            } else if cell == Cell::Occupied as u8 {
                [130, 130, 150]
            } else {
                continue;
            };
            let lo = [
                bev.origin[0] + col as f64 * res,
                bev.origin[1] + row as f64 * res,
            ];
            let hi = [lo[0] + res, lo[1] + res];
            cv.fill(lo, hi, c, |_| true);
        }
    }
}
