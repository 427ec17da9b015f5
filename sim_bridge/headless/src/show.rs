//! `scene show`: the picture a person checks a house with — the top-down drawing of
//! `render` (rooms tinted by type, walls, doors, containers with their opening front,
//! fixtures, movables) plus labels: each room's type, each piece of furniture's
//! category, and a header with the house's name and counts.

use image::{Rgb, RgbImage};

use crate::font::{draw_label, draw_text, GLYPH_H};
use crate::geom2::polygon_area;
use crate::render::{render_topdown, MARGIN, SCALE};
use crate::scene::{ObjectKind, Scene};

/// Height of the header band (pixels).
const HEADER: u32 = 40;

/// The labelled picture of `scene`.
pub fn show(scene: &Scene) -> RgbImage {
    let base = render_topdown(scene, &[], &[], &[], None);
    let (lo, hi) = scene.bounds();
    let origin = [lo[0] - MARGIN, hi[1] + MARGIN];
    let px = |p: [f64; 2]| {
        (
            (p[0] - origin[0]) * SCALE,
            (origin[1] - p[1]) * SCALE + HEADER as f64,
        )
    };
    let mut img = RgbImage::from_pixel(
        base.width().max(520),
        base.height() + HEADER,
        Rgb([255, 255, 255]),
    );
    image::imageops::overlay(&mut img, &base, 0, HEADER as i64);
    for o in scene
        .objects
        .iter()
        .filter(|o| o.kind != ObjectKind::Movable && o.parent.is_none())
    {
        let (x, y) = px([o.position[0], o.position[1]]);
        let colour = if o.kind == ObjectKind::Container {
            [20, 40, 120]
        } else {
            [70, 60, 50]
        };
        draw_label(&mut img, x, y, &short(&o.category), 1, colour);
    }
    for r in &scene.rooms {
        let c = centroid(&r.polygon);
        let (x, y) = px(c);
        draw_label(&mut img, x, y - 12.0, &r.room_type, 2, [150, 20, 20]);
    }
    let count = |k| scene.objects.iter().filter(|o| o.kind == k).count();
    let title = format!(
        "{}: {} rooms, {} doors, {} containers, {} fixtures, {} movables",
        scene.name,
        scene.rooms.len(),
        scene.doors.len(),
        count(ObjectKind::Container),
        count(ObjectKind::Fixture),
        count(ObjectKind::Movable)
    );
    draw_text(&mut img, 6, 6, &title, 1, [0, 0, 0]);
    let legend =
        "blue = container (dark stroke = front), grey = fixture, orange = movable, brown = door";
    draw_text(
        &mut img,
        6,
        10 + GLYPH_H as i64 + 6,
        legend,
        1,
        [60, 60, 60],
    );
    img
}

/// A category short enough to label a piece of furniture.
fn short(category: &str) -> String {
    let s = category
        .replace("kitchen_", "k_")
        .replace("_cabinet", "_cab");
    s.chars().take(12).collect()
}

/// Area centroid of a simple polygon (vertex mean if degenerate).
pub(crate) fn centroid(poly: &[[f64; 2]]) -> [f64; 2] {
    let a = polygon_area(poly);
    let n = poly.len();
    if a.abs() < 1e-9 || n == 0 {
        let k = n.max(1) as f64;
        return [
            poly.iter().map(|p| p[0]).sum::<f64>() / k,
            poly.iter().map(|p| p[1]).sum::<f64>() / k,
        ];
    }
    let (mut cx, mut cy) = (0.0, 0.0);
    for i in 0..n {
        let (p, q) = (poly[i], poly[(i + 1) % n]);
        let cross = p[0] * q[1] - q[0] * p[1];
        cx += (p[0] + q[0]) * cross;
        cy += (p[1] + q[1]) * cross;
    }
    [cx / (6.0 * a), cy / (6.0 * a)]
}
