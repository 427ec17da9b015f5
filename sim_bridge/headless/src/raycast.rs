//! The camera's acceleration structure: upright (yaw-only) boxes as parry3d cuboids,
//! bucketed in a uniform XY grid that a ray walks cell by cell (Amanatides–Woo DDA),
//! testing only the boxes of the cells it crosses and stopping at the first cell that
//! ends beyond the nearest hit. Houses are flat and wide, so a 2-D grid culls as well as
//! a tree and costs no allocation per ray.

use nalgebra::{Point3, Vector3};
#[cfg(test)]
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

impl Part {
    /// A point in the part's frame.
    #[inline]
    fn local_point(&self, o: &Point3<f32>) -> Point3<f32> {
        let (c, s) = (self.cos, self.sin);
        let (rx, ry, rz) = (
            o.x - self.centre.x,
            o.y - self.centre.y,
            o.z - self.centre.z,
        );
        Point3::new(c * rx + s * ry, -s * rx + c * ry, rz)
    }

    /// A direction in the part's frame: a yaw-only rotation keeps lengths, so times
    /// carry over, and keeps z.
    #[inline]
    fn local_dir(&self, d: &Vector3<f32>) -> Vector3<f32> {
        let (c, s) = (self.cos, self.sin);
        Vector3::new(c * d.x + s * d.y, -s * d.x + c * d.y, d.z)
    }
}

/// One axis of parry's slab test: narrows `[tmin, tmax]` to the slab whose offsets from
/// the ray's origin are `[lo - o, hi - o]`, for `1 / direction` `inv`; `None` once it is
/// empty.
#[inline]
fn slab(tmin: &mut f32, tmax: &mut f32, offsets: [f32; 2], inv: f32) -> Option<()> {
    let mut near = offsets[0] * inv;
    let mut far = offsets[1] * inv;
    if near > far {
        std::mem::swap(&mut near, &mut far);
    }
    *tmin = tmin.max(near);
    *tmax = tmax.min(far);
    (*tmin <= *tmax).then_some(())
}

/// A frame's camera origin and, per part, the offsets of its three slabs from it in the
/// part's frame (`[lo - o, hi - o]` for x, y, z): the ray-independent half of the test.
pub struct Viewpoint {
    origin: Point3<f32>,
    offsets: Vec<[[f32; 2]; 3]>,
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

    /// parry's ray cast against the part's cuboid (solid), by parry's own formula.
    #[cfg(test)]
    fn hit_part_parry(&self, k: usize, o: &Point3<f32>, d: &Vector3<f32>, max: f32) -> Option<f32> {
        let p = &self.parts[k];
        let ray = Ray::new(p.local_point(o), p.local_dir(d));
        p.shape.cast_local_ray(&ray, max, true)
    }

    /// The same slab test as [`Cuboid::cast_local_ray`] (solid): each axis's near and far
    /// times computed by the same float operations, so the same result to the bit. It is
    /// written out because a ray meets many parts and a frame's rays share their origin:
    /// each part's slab offsets (`lo - o` of every axis, in the part's frame) are computed
    /// once per frame ([`Viewpoint`]), `1 / d.z` once per ray (a yaw keeps the z axis), and
    /// z goes first, which rejects most parts (the floor and tabletops below the ray,
    /// shelves above it) before the direction is rotated. The slabs' order does not
    /// matter: the entry time is the largest near time, the exit the smallest far time,
    /// and once entry passes exit it stays past.
    #[inline]
    fn hit_part(
        &self,
        k: usize,
        view: &Viewpoint,
        d: &Vector3<f32>,
        inv_dz: f32,
        max: f32,
    ) -> Option<f32> {
        let p = &self.parts[k];
        let off = &view.offsets[k];
        let mut tmin = 0f32;
        let mut tmax = max;
        // The origin is inside slab i exactly when its offsets have opposite signs:
        // `lo - o > 0` is `o < lo` and `hi - o < 0` is `o > hi`, to the bit.
        if d.z == 0.0 {
            if off[2][0] > 0.0 || off[2][1] < 0.0 {
                return None;
            }
        } else {
            slab(&mut tmin, &mut tmax, off[2], inv_dz)?;
        }
        let ld = p.local_dir(d);
        for i in 0..2 {
            if ld[i] == 0.0 {
                if off[i][0] > 0.0 || off[i][1] < 0.0 {
                    return None;
                }
            } else {
                slab(&mut tmin, &mut tmax, off[i], 1.0 / ld[i])?;
            }
        }
        Some(tmin)
    }

    /// Every part's slab offsets seen from `o`: what all of a frame's rays share.
    pub fn viewpoint(&self, o: Point3<f32>) -> Viewpoint {
        let offsets = self
            .parts
            .iter()
            .map(|p| {
                let lo = p.local_point(&o);
                let h = p.shape.half_extents;
                [
                    [-h.x - lo.x, h.x - lo.x],
                    [-h.y - lo.y, h.y - lo.y],
                    [-h.z - lo.z, h.z - lo.z],
                ]
            })
            .collect();
        Viewpoint { origin: o, offsets }
    }

    /// Nearest hit before `max` along `o + t d`, `o` the viewpoint's origin: `(t,
    /// instance)`. `seen` is scratch space (one stamp per part) reused across rays; `stamp`
    /// must differ for every ray.
    pub fn cast(
        &self,
        view: &Viewpoint,
        d: Vector3<f32>,
        max: f32,
        seen: &mut [u32],
        stamp: u32,
    ) -> Option<(f32, u32)> {
        if self.parts.is_empty() {
            return None;
        }
        let o = view.origin;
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
        let inv_dz = 1.0 / d.z;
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
                if let Some(t) = self.hit_part(k, view, &d, inv_dz, best_t) {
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

    /// `n` upright boxes over `area` (z centres 0..2 m), half extents up to `half_max`,
    /// at random yaws except where `unrotated(i)`.
    fn random_boxes(
        rng: &mut ChaCha8Rng,
        n: u32,
        area: [f64; 2],
        half_max: [f64; 3],
        unrotated: impl Fn(u32) -> bool,
    ) -> Vec<BoxPart> {
        (0..n)
            .map(|i| BoxPart {
                centre: [
                    rng.gen_range(0.0..area[0]),
                    rng.gen_range(0.0..area[1]),
                    rng.gen_range(0.0..2.0),
                ],
                yaw: if unrotated(i) {
                    0.0
                } else {
                    rng.gen_range(-3.0..3.0)
                },
                half: [
                    rng.gen_range(0.05..half_max[0]),
                    rng.gen_range(0.02..half_max[1]),
                    rng.gen_range(0.05..half_max[2]),
                ],
                instance: i + 1,
            })
            .collect()
    }

    #[test]
    fn grid_walk_finds_the_same_hit_as_testing_every_box() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let boxes = random_boxes(&mut rng, 60, [8.0, 6.0], [1.5, 0.5, 1.0], |_| false);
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
            let got = grid.cast(&grid.viewpoint(o), d, 6.0, &mut scratch, k);
            let brute = (0..grid.len())
                .filter_map(|p| {
                    grid.hit_part_parry(p, &o, &d, 6.0)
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

    #[test]
    fn the_written_out_slab_test_is_parrys_to_the_bit() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        // Axis-aligned boxes too, as most furniture is.
        let boxes = random_boxes(&mut rng, 40, [4.0, 4.0], [1.0; 3], |i| i % 3 == 0);
        let grid = BoxGrid::new(&boxes);
        let mut hits = 0;
        for k in 0..4000 {
            let o = Point3::new(
                rng.gen_range(-1.0..5.0),
                rng.gen_range(-1.0..5.0),
                rng.gen_range(0.0..2.0),
            );
            let mut d = Vector3::new(
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
            );
            // Directions along the axes and in the horizontal plane: the zero branches.
            match k % 5 {
                0 => d.z = 0.0,
                1 => d.x = 0.0,
                2 => (d.x, d.y) = (0.0, 0.0),
                _ => {}
            }
            if d.norm() < 1e-3 {
                continue;
            }
            let d = d.normalize();
            let max = rng.gen_range(0.5..8.0);
            let view = grid.viewpoint(o);
            for p in 0..grid.len() {
                let ours = grid.hit_part(p, &view, &d, 1.0 / d.z, max);
                let parry = grid.hit_part_parry(p, &o, &d, max);
                hits += ours.is_some() as usize;
                assert_eq!(
                    ours.map(f32::to_bits),
                    parry.map(f32::to_bits),
                    "ray {k} part {p}"
                );
            }
        }
        assert!(hits > 1000, "enough rays hit: {hits}");
    }
}
