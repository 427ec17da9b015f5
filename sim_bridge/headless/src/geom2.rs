//! Planar geometry the sim shares between collision, planning and drawing: oriented
//! rectangles (footprints of walls, doors and furniture) and the point queries on them.
//! Pure functions on plain values; nothing here knows about scenes.

/// Wraps an angle to (-π, π].
pub fn wrap_angle(a: f64) -> f64 {
    let mut a = a % std::f64::consts::TAU;
    if a > std::f64::consts::PI {
        a -= std::f64::consts::TAU;
    } else if a <= -std::f64::consts::PI {
        a += std::f64::consts::TAU;
    }
    a
}

/// An oriented rectangle: centre, half extents along its local x and y, yaw of local x.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rect2 {
    pub centre: [f64; 2],
    pub half: [f64; 2],
    pub yaw: f64,
}

impl Rect2 {
    pub fn new(centre: [f64; 2], half: [f64; 2], yaw: f64) -> Self {
        Self { centre, half, yaw }
    }

    /// The rectangle covering a segment `a -> b` with the given full thickness.
    pub fn from_segment(a: [f64; 2], b: [f64; 2], thickness: f64) -> Self {
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let len = (dx * dx + dy * dy).sqrt();
        Self {
            centre: [0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])],
            half: [0.5 * len, 0.5 * thickness],
            yaw: dy.atan2(dx),
        }
    }

    /// `p` in the rectangle's local frame.
    pub fn to_local(&self, p: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.yaw.sin_cos();
        let (dx, dy) = (p[0] - self.centre[0], p[1] - self.centre[1]);
        [c * dx + s * dy, -s * dx + c * dy]
    }

    pub fn to_world(&self, l: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.yaw.sin_cos();
        [
            self.centre[0] + c * l[0] - s * l[1],
            self.centre[1] + s * l[0] + c * l[1],
        ]
    }

    /// The point of the rectangle (boundary or interior) nearest to `p`.
    pub fn closest_point(&self, p: [f64; 2]) -> [f64; 2] {
        let l = self.to_local(p);
        self.to_world([
            l[0].clamp(-self.half[0], self.half[0]),
            l[1].clamp(-self.half[1], self.half[1]),
        ])
    }

    /// Euclidean distance from `p` to the rectangle, 0 inside.
    pub fn distance(&self, p: [f64; 2]) -> f64 {
        let l = self.to_local(p);
        let dx = (l[0].abs() - self.half[0]).max(0.0);
        let dy = (l[1].abs() - self.half[1]).max(0.0);
        (dx * dx + dy * dy).sqrt()
    }

    pub fn contains(&self, p: [f64; 2]) -> bool {
        let l = self.to_local(p);
        l[0].abs() <= self.half[0] && l[1].abs() <= self.half[1]
    }

    /// The four corners, counter-clockwise.
    pub fn corners(&self) -> [[f64; 2]; 4] {
        let [hx, hy] = self.half;
        [
            self.to_world([-hx, -hy]),
            self.to_world([hx, -hy]),
            self.to_world([hx, hy]),
            self.to_world([-hx, hy]),
        ]
    }

    /// Axis-aligned bounds `(min, max)`.
    pub fn bounds(&self) -> ([f64; 2], [f64; 2]) {
        let mut lo = [f64::MAX; 2];
        let mut hi = [f64::MIN; 2];
        for c in self.corners() {
            for i in 0..2 {
                lo[i] = lo[i].min(c[i]);
                hi[i] = hi[i].max(c[i]);
            }
        }
        (lo, hi)
    }
}

/// Even-odd point-in-polygon test.
pub fn point_in_polygon(p: [f64; 2], poly: &[[f64; 2]]) -> bool {
    let mut inside = false;
    let n = poly.len();
    for i in 0..n {
        let a = poly[i];
        let b = poly[(i + 1) % n];
        if (a[1] > p[1]) != (b[1] > p[1]) {
            let x = a[0] + (p[1] - a[1]) / (b[1] - a[1]) * (b[0] - a[0]);
            if p[0] < x {
                inside = !inside;
            }
        }
    }
    inside
}

/// Signed area (positive counter-clockwise).
pub fn polygon_area(poly: &[[f64; 2]]) -> f64 {
    let n = poly.len();
    let mut s = 0.0;
    for i in 0..n {
        let a = poly[i];
        let b = poly[(i + 1) % n];
        s += a[0] * b[1] - b[0] * a[1];
    }
    0.5 * s
}

/// Distance from `p` to the segment `a -> b`.
pub fn segment_distance(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (qx, qy) = (a[0] + t * dx, a[1] + t * dy);
    ((p[0] - qx).powi(2) + (p[1] - qy).powi(2)).sqrt()
}

/// The axis-aligned bounds `(min, max)` of a polygon's vertices.
pub fn polygon_bounds(poly: &[[f64; 2]]) -> ([f64; 2], [f64; 2]) {
    let mut lo = [f64::MAX; 2];
    let mut hi = [f64::MIN; 2];
    for p in poly {
        for i in 0..2 {
            lo[i] = lo[i].min(p[i]);
            hi[i] = hi[i].max(p[i]);
        }
    }
    (lo, hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rect_distance_respects_yaw() {
        let r = Rect2::new([1.0, 1.0], [1.0, 0.1], std::f64::consts::FRAC_PI_2);
        // Rotated 90°: the long side runs along world y.
        assert!(r.contains([1.0, 1.9]));
        assert!(!r.contains([1.9, 1.0]));
        assert!((r.distance([2.0, 1.0]) - 0.9).abs() < 1e-9);
        assert!((wrap_angle(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-9);
    }

    #[test]
    fn polygon_queries() {
        let sq = [[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]];
        assert!(point_in_polygon([1.0, 1.0], &sq));
        assert!(!point_in_polygon([3.0, 1.0], &sq));
        assert!((polygon_area(&sq) - 4.0).abs() < 1e-12);
        assert!((segment_distance([1.0, 1.0], [0.0, 0.0], [2.0, 0.0]) - 1.0).abs() < 1e-12);
    }
}
