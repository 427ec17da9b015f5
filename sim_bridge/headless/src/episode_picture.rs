//! The picture of one episode (`cmar episode --render`): the top-down drawing of `render`
//! with what a person looks for in it. A header says what was searched for, by which
//! method, and how it ended; a legend says what each mark means. On the plan, each room
//! carries its type, each target its name, the start and the end of the path are
//! labelled, and the containers the robot opened are numbered in the order it opened them.

use cmar_msgs::{BevMap, Pose2};
use image::{Rgb, RgbImage};

use crate::font::{draw_label, draw_text, text_width, GLYPH_H};
use crate::render::{render_topdown, MARGIN, SCALE};
use crate::scene::Scene;
use crate::show::centroid;

/// Height of the header band (pixels): a title line and two legend lines.
const HEADER: u32 = 3 * (GLYPH_H + 6) + 6;

/// What the picture shows besides the scene.
pub struct EpisodeMarks<'a> {
    /// The driven path, in order.
    pub trajectory: &'a [Pose2],
    /// Scene ids of the containers opened, in the order they were opened.
    pub opened: &'a [String],
    /// Scene ids of the target objects.
    pub targets: &'a [String],
    /// The robot's final BEV map, drawn under the scene.
    pub bev: Option<&'a BevMap>,
    /// The header's first line: the search, the method and how it ended.
    pub title: &'a str,
}

/// The legend's lines, in the colours `render` draws with.
pub const LEGEND: [&str; 2] = [
    "red line = path, blue ring = start, red dot = end; magenta ring = target",
    "green X, numbered = opened, in order; blue = container, grey = fixture, orange = movable",
];

/// The labelled picture of an episode.
pub fn episode_picture(scene: &Scene, marks: &EpisodeMarks) -> RgbImage {
    let base = render_topdown(
        scene,
        marks.trajectory,
        marks.opened,
        marks.targets,
        marks.bev,
    );
    let (lo, hi) = scene.bounds();
    let origin = [lo[0] - MARGIN, hi[1] + MARGIN];
    let px = |p: [f64; 2]| {
        (
            (p[0] - origin[0]) * SCALE,
            (origin[1] - p[1]) * SCALE + HEADER as f64,
        )
    };
    let width = [marks.title, LEGEND[0], LEGEND[1]]
        .iter()
        .map(|t| text_width(t, 1) + 12)
        .max()
        .unwrap_or(0)
        .max(base.width());
    let mut img = RgbImage::from_pixel(width, base.height() + HEADER, Rgb([255, 255, 255]));
    image::imageops::overlay(&mut img, &base, 0, HEADER as i64);
    for r in &scene.rooms {
        let (x, y) = px(centroid(&r.polygon));
        draw_label(&mut img, x, y, &r.room_type, 2, [150, 20, 20]);
    }
    for (k, id) in marks.opened.iter().enumerate() {
        if let Some(o) = scene.objects.iter().find(|o| &o.id == id) {
            let (x, y) = px([o.position[0], o.position[1]]);
            draw_label(&mut img, x, y, &(k + 1).to_string(), 2, [0, 110, 0]);
        }
    }
    for id in marks.targets {
        if let Some(o) = scene.objects.iter().find(|o| &o.id == id) {
            let (x, y) = px([o.position[0], o.position[1]]);
            draw_label(&mut img, x, y - 16.0, &o.category, 1, [160, 0, 150]);
        }
    }
    if let (Some(first), Some(last)) = (marks.trajectory.first(), marks.trajectory.last()) {
        let (x, y) = px(first.xy());
        draw_label(&mut img, x, y + 14.0, "start", 1, [30, 30, 220]);
        let (x, y) = px(last.xy());
        draw_label(&mut img, x, y - 14.0, "end", 1, [160, 20, 20]);
    }
    draw_text(&mut img, 6, 6, marks.title, 1, [0, 0, 0]);
    for (i, line) in LEGEND.iter().enumerate() {
        let y = 6 + (i as i64 + 1) * (GLYPH_H as i64 + 6);
        draw_text(&mut img, 6, y, line, 1, [60, 60, 60]);
    }
    img
}

/// The ids in `snapshots` in the order each first appears: the containers open after
/// each of a run's open requests, flattened into the order they were opened.
pub fn first_appearances<'a>(snapshots: impl IntoIterator<Item = &'a [String]>) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for snapshot in snapshots {
        for id in snapshot {
            if !out.contains(id) {
                out.push(id.clone());
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_picture_has_its_header_and_numbers_the_opened_in_order() {
        let scene = crate::fixture_house().expect("the fixture house");
        let path = [Pose2::new(1.0, 5.6, 0.0), Pose2::new(6.0, 5.6, 0.0)];
        let opened = ["fridge".to_string()];
        let targets = ["mug".to_string()];
        let marks = EpisodeMarks {
            trajectory: &path,
            opened: &opened,
            targets: &targets,
            bev: None,
            title: "fixture_house: mug with cmar, success",
        };
        let img = episode_picture(&scene, &marks);
        let plain = render_topdown(&scene, &path, &opened, &targets, None);
        assert_eq!(img.height(), plain.height() + HEADER);
        let header_ink = (0..img.width())
            .flat_map(|x| (0..HEADER).map(move |y| (x, y)))
            .filter(|&(x, y)| img.get_pixel(x, y).0 != [255, 255, 255])
            .count();
        assert!(
            header_ink > 500,
            "the title and legend are written ({header_ink} px)"
        );
        let number_green = img.pixels().filter(|p| p.0 == [0, 110, 0]).count();
        assert!(number_green > 10, "the opened fridge is numbered");
        let target_label = img.pixels().filter(|p| p.0 == [160, 0, 150]).count();
        assert!(target_label > 10, "the target is named");
    }

    #[test]
    fn opened_order_is_first_appearance() {
        let a = ["fridge".to_string()];
        let b = ["fridge".to_string(), "cabinet_2".to_string()];
        let c = [
            "cabinet_2".to_string(),
            "drawer".to_string(),
            "fridge".to_string(),
        ];
        assert_eq!(
            first_appearances([&a[..], &b[..], &c[..]]),
            ["fridge", "cabinet_2", "drawer"]
        );
    }
}
