//! The camera's acceleration structure: upright (yaw-only) boxes as parry3d cuboids,
//! bucketed in a uniform XY grid that a ray walks cell by cell (Amanatides–Woo DDA),
//! testing only the boxes of the cells it crosses and stopping at the first cell that
//! ends beyond the nearest hit. Houses are flat and wide, so a 2-D grid culls as well as
//! a tree and costs no allocation per ray.

use nalgebra::{Point3, Vector3};
use parry3d::query::{Ray, RayCast};
use parry3d::shape::Cuboid;

/// Grid cell size (metres): about one piece of furniture per cell.
const CELL: f32 = 0.5;

/// One upright box: centre, yaw about +z, half extents, and what it is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoxPart {
    pub centre: [f64; 3],
    pub yaw: f64,
    pub half: [f64; 3],
    pub instance: u32,
}

struct Part {
    centre: Vector3<f32>,
    cos: f32,
    sin: f32,
    shape: Cuboid,
    instance: u32,
}

pub struct BoxGrid {
    parts: Vec<Part>,
    origin: [f32; 2],
    nx: usize,
    ny: usize,
    /// Part indices of cell `c` are `items[starts[c]..starts[c + 1]]`.
    starts: Vec<u32>,
    items: Vec<u32>,
}

impl BoxGrid {
    pub fn new(boxes: &[BoxPart]) -> Self {
        let mut lo = [f32::MAX; 2];
        let mut hi = [f32::MIN; 2];
        let mut bounds = Vec::with_capacity(boxes.len());
        let parts: Vec<Part> = boxes
            .iter()
            .map(|b| {
                let (s, c) = b.yaw.sin_cos();
                // Footprint half extents along world x and y of the rotated box.
                let ex = (c.abs() * b.half[0] + s.abs() * b.half[1]) as f32;
                let ey = (s.abs() * b.half[0] + c.abs() * b.half[1]) as f32;
                let (x, y) = (b.centre[0] as f32, b.centre[1] as f32);
                let bb = ([x - ex, y - ey], [x + ex, y + ey]);
                for i in 0..2 {
                    lo[i] = lo[i].min(bb.0[i]);
                    hi[i] = hi[i].max(bb.1[i]);
                }
                bounds.push(bb);
                Part {
                    centre: Vector3::new(x, y, b.centre[2] as f32),
                    cos: c as f32,
                    sin: s as f32,
                    shape: Cuboid::new(Vector3::new(
                        b.half[0] as f32,
                        b.half[1] as f32,
                        b.half[2] as f32,
                    )),
                    instance: b.instance,
                }
            })
            .collect();
        if parts.is_empty() {
            lo = [0.0; 2];
            hi = [0.0; 2];
        }
        let nx = (((hi[0] - lo[0]) / CELL).ceil() as usize).max(1);
        let ny = (((hi[1] - lo[1]) / CELL).ceil() as usize).max(1);
        let mut cells: Vec<Vec<u32>> = vec![Vec::new(); nx * ny];
        for (k, (a, b)) in bounds.iter().enumerate() {
            let cx = |v: f32| (((v - lo[0]) / CELL) as usize).min(nx - 1);
            let cy = |v: f32| (((v - lo[1]) / CELL) as usize).min(ny - 1);
            for y in cy(a[1])..=cy(b[1]) {
                for x in cx(a[0])..=cx(b[0]) {
                    cells[y * nx + x].push(k as u32);
                }
            }
        }
        let mut starts = Vec::with_capacity(nx * ny + 1);
        let mut items = Vec::new();
        for c in &cells {
            starts.push(items.len() as u32);
            items.extend_from_slice(c);
        }
        starts.push(items.len() as u32);
        Self {
            parts,
            origin: lo,
            nx,
            ny,
            starts,
            items,
        }
    }

    pub fn len(&self) -> usize {
        self.parts.len()
    }

    pub fn is_empty(&self) -> bool {
        self.parts.is_empty()
    }

    fn hit_part(&self, k: usize, o: &Point3<f32>, d: &Vector3<f32>, max: f32) -> Option<f32> {
        let p = &self.parts[k];
        // Into the box's frame: a yaw-only rotation keeps lengths, so the toi carries over.
        let (c, s) = (p.cos, p.sin);
        let (rx, ry, rz) = (o.x - p.centre.x, o.y - p.centre.y, o.z - p.centre.z);
        let lo = Point3::new(c * rx + s * ry, -s * rx + c * ry, rz);
        let ld = Vector3::new(c * d.x + s * d.y, -s * d.x + c * d.y, d.z);
        p.shape.cast_local_ray(&Ray::new(lo, ld), max, true)
    }

    /// Nearest hit before `max` along `o + t d`: `(t, instance)`. `seen` is scratch space
    /// (one stamp per part) reused across rays; `stamp` must differ for every ray.
    pub fn cast(
        &self,
        o: Point3<f32>,
        d: Vector3<f32>,
        max: f32,
        seen: &mut [u32],
        stamp: u32,
    ) -> Option<(f32, u32)> {
        if self.parts.is_empty() {
            return None;
        }
        let (gx, gy) = (o.x - self.origin[0], o.y - self.origin[1]);
        let (w, h) = (self.nx as f32 * CELL, self.ny as f32 * CELL);
        // Clip the ray's XY projection to the grid.
        let mut t0 = 0f32;
        let mut t1 = max;
        for (p, v, size) in [(gx, d.x, w), (gy, d.y, h)] {
            if v.abs() < 1e-12 {
                if p < 0.0 || p > size {
                    return None;
                }
            } else {
                let (a, b) = ((0.0 - p) / v, (size - p) / v);
                t0 = t0.max(a.min(b));
                t1 = t1.min(a.max(b));
            }
        }
        if t0 > t1 {
            return None;
        }
        let (sx, sy) = (gx + t0 * d.x, gy + t0 * d.y);
        let mut ix = ((sx / CELL) as isize).clamp(0, self.nx as isize - 1);
        let mut iy = ((sy / CELL) as isize).clamp(0, self.ny as isize - 1);
        let step_x: isize = if d.x >= 0.0 { 1 } else { -1 };
        let step_y: isize = if d.y >= 0.0 { 1 } else { -1 };
        let next = |i: isize, step: isize| (i + (step > 0) as isize) as f32 * CELL;
        let dt_x = if d.x.abs() > 1e-12 {
            CELL / d.x.abs()
        } else {
            f32::INFINITY
        };
        let dt_y = if d.y.abs() > 1e-12 {
            CELL / d.y.abs()
        } else {
            f32::INFINITY
        };
        let mut tx = if d.x.abs() > 1e-12 {
            (next(ix, step_x) - gx) / d.x
        } else {
            f32::INFINITY
        };
        let mut ty = if d.y.abs() > 1e-12 {
            (next(iy, step_y) - gy) / d.y
        } else {
            f32::INFINITY
        };
        let mut best: Option<(f32, u32)> = None;
        let mut best_t = max;
        loop {
            let c = iy as usize * self.nx + ix as usize;
            let (a, b) = (self.starts[c] as usize, self.starts[c + 1] as usize);
            for &k in &self.items[a..b] {
                let k = k as usize;
                if seen[k] == stamp {
                    continue;
                }
                seen[k] = stamp;
                if let Some(t) = self.hit_part(k, &o, &d, best_t) {
                    if t < best_t {
                        best_t = t;
                        best = Some((t, self.parts[k].instance));
                    }
                }
            }
            let exit = tx.min(ty);
            // Everything beyond this cell is farther than the hit, or than the ray goes.
            if best_t <= exit || exit >= t1 {
                return best;
            }
            if tx < ty {
                ix += step_x;
                tx += dt_x;
            } else {
                iy += step_y;
                ty += dt_y;
            }
            if ix < 0 || iy < 0 || ix >= self.nx as isize || iy >= self.ny as isize {
                return best;
            }
        }
    }

    /// Scratch space for `cast`.
    pub fn scratch(&self) -> Vec<u32> {
        vec![u32::MAX; self.parts.len()]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn grid_walk_finds_the_same_hit_as_testing_every_box() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let boxes: Vec<BoxPart> = (0..60)
            .map(|i| BoxPart {
                centre: [
                    rng.gen_range(0.0..8.0),
                    rng.gen_range(0.0..6.0),
                    rng.gen_range(0.0..2.0),
                ],
                yaw: rng.gen_range(-3.0..3.0),
                half: [
                    rng.gen_range(0.05..1.5),
                    rng.gen_range(0.02..0.5),
                    rng.gen_range(0.05..1.0),
                ],
                instance: i + 1,
            })
            .collect();
        let grid = BoxGrid::new(&boxes);
        let mut scratch = grid.scratch();
        for k in 0..2000u32 {
            let o = Point3::new(
                rng.gen_range(-1.0..9.0),
                rng.gen_range(-1.0..7.0),
                rng.gen_range(0.2..1.5),
            );
            let d = Vector3::new(
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-0.5..0.5),
            )
            .normalize();
            let got = grid.cast(o, d, 6.0, &mut scratch, k);
            let brute = (0..grid.len())
                .filter_map(|p| {
                    grid.hit_part(p, &o, &d, 6.0)
                        .map(|t| (t, grid.parts[p].instance))
                })
                .min_by(|a, b| a.0.total_cmp(&b.0));
            match (got, brute) {
                (None, None) => {}
                (Some(a), Some(b)) => assert!((a.0 - b.0).abs() < 1e-5, "ray {k}: {a:?} vs {b:?}"),
                other => panic!("ray {k}: {other:?}"),
            }
        }
    }
}
