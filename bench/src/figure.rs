//! The prior sweep's figure: SPL, OI and DT against the oracle's share λ, one line per
//! method with its 95 % interval as a bar at each λ, in three panels side by side, drawn
//! to a PNG with the scene pictures' bitmap font (`cmar_sim::font`). A chart library's
//! text needs a TrueType font from the system or the repository; this one needs none.

use std::path::Path;

use anyhow::{Context, Result};
use image::{Rgb, RgbImage};

use cmar_sim::font::{draw_text, text_width, GLYPH_H};

use crate::report::MethodSummary;

/// One method's summaries at each λ of the sweep, in λ order.
pub struct Series {
    pub method: String,
    pub points: Vec<(f64, MethodSummary)>,
}

const PANEL_W: u32 = 360;
const PANEL_H: u32 = 300;
const MARGIN_L: u32 = 56;
const MARGIN_R: u32 = 16;
const MARGIN_T: u32 = 34;
const MARGIN_B: u32 = 40;
const LEGEND_W: u32 = 190;
const BACKGROUND: [u8; 3] = [255, 255, 255];
const INK: [u8; 3] = [40, 40, 40];
const GRID: [u8; 3] = [225, 225, 225];
/// Distinguishable on white, in the order methods come.
const COLOURS: &[[u8; 3]] = &cmar_sim::render::TABLEAU_10;

/// A metric of the figure: its title and how to read it from a summary.
struct Metric {
    title: &'static str,
    value: fn(&MethodSummary) -> (f64, [f64; 2]),
}

const METRICS: [Metric; 3] = [
    Metric {
        title: "SPL x100 (higher is better)",
        value: |m| (100.0 * m.spl, [100.0 * m.spl_ci[0], 100.0 * m.spl_ci[1]]),
    },
    Metric {
        title: "OI (lower is better)",
        value: |m| (m.oi, m.oi_ci),
    },
    Metric {
        title: "DT m (lower is better)",
        value: |m| (m.dt, m.dt_ci),
    },
];

/// Writes the figure of `series` to `path`, titled `title`.
pub fn write(path: &Path, title: &str, series: &[Series]) -> Result<()> {
    let width = 3 * PANEL_W + LEGEND_W;
    let height = PANEL_H + 28;
    let mut img = RgbImage::from_pixel(width, height, Rgb(BACKGROUND));
    draw_text(&mut img, 10, 8, title, 2, INK);
    for (k, metric) in METRICS.iter().enumerate() {
        panel(&mut img, k as u32 * PANEL_W, 28, metric, series);
    }
    // The legend: a swatch and the method's name.
    let x = 3 * PANEL_W + 8;
    for (i, s) in series.iter().enumerate() {
        let y = 28 + MARGIN_T + i as u32 * 18;
        fill(&mut img, x, y, 14, 8, colour(i));
        draw_text(&mut img, (x + 20) as i64, y as i64, &s.method, 1, INK);
    }
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    img.save(path)
        .with_context(|| format!("writing {}", path.display()))
}

fn colour(i: usize) -> [u8; 3] {
    COLOURS[i % COLOURS.len()]
}

fn panel(img: &mut RgbImage, x0: u32, y0: u32, metric: &Metric, series: &[Series]) {
    let (left, top) = (x0 + MARGIN_L, y0 + MARGIN_T);
    let (w, h) = (PANEL_W - MARGIN_L - MARGIN_R, PANEL_H - MARGIN_T - MARGIN_B);
    let tw = text_width(metric.title, 1);
    draw_text(
        img,
        (left + w / 2) as i64 - tw as i64 / 2,
        (y0 + 12) as i64,
        metric.title,
        1,
        INK,
    );
    // Value range over every point and interval, padded, from a round number.
    let values = series
        .iter()
        .flat_map(|s| s.points.iter())
        .flat_map(|(_, m)| {
            let (v, ci) = (metric.value)(m);
            [v, ci[0], ci[1]]
        })
        .filter(|v| v.is_finite());
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    let (lo, hi) = if lo.is_finite() { (lo, hi) } else { (0.0, 1.0) };
    let step = nice_step((hi - lo).max(1e-9) / 4.0);
    let (lo, hi) = ((lo / step).floor() * step, (hi / step).ceil() * step);
    let y_of = |v: f64| top as f64 + h as f64 * (1.0 - (v - lo) / (hi - lo).max(1e-9));
    let x_of = |l: f64| left as f64 + w as f64 * l.clamp(0.0, 1.0);
    // Grid lines and tick labels.
    let mut v = lo;
    while v <= hi + step * 0.5 {
        let y = y_of(v).round() as u32;
        hline(img, left, left + w, y, GRID);
        let label = if step >= 1.0 {
            format!("{v:.0}")
        } else {
            format!("{v:.2}")
        };
        let lw = text_width(&label, 1) as i64;
        draw_text(
            img,
            left as i64 - 6 - lw,
            y as i64 - GLYPH_H as i64 / 2,
            &label,
            1,
            INK,
        );
        v += step;
    }
    for l in [0.0, 0.25, 0.5, 0.75, 1.0] {
        let x = x_of(l).round() as u32;
        vline(img, x, top, top + h, GRID);
        let label = format!("{l}");
        let lw = text_width(&label, 1) as i64;
        draw_text(img, x as i64 - lw / 2, (top + h + 6) as i64, &label, 1, INK);
    }
    let axis = "oracle share (lambda)";
    let aw = text_width(axis, 1) as i64;
    draw_text(
        img,
        (left + w / 2) as i64 - aw / 2,
        (top + h + 20) as i64,
        axis,
        1,
        INK,
    );
    hline(img, left, left + w, top + h, INK);
    vline(img, left, top, top + h, INK);
    // Each method: its interval bars, then the line through its values.
    for (i, s) in series.iter().enumerate() {
        let c = colour(i);
        // Methods side by side at each λ, so that their bars do not hide each other.
        let nudge = (i as f64 - (series.len() as f64 - 1.0) / 2.0) * 2.0;
        let mut last: Option<(f64, f64)> = None;
        for (l, m) in &s.points {
            let (v, ci) = (metric.value)(m);
            let x = x_of(*l) + nudge;
            vline(
                img,
                x.round() as u32,
                y_of(ci[1]).round() as u32,
                y_of(ci[0]).round() as u32,
                c,
            );
            let y = y_of(v);
            fill(img, x.round() as u32 - 2, y.round() as u32 - 2, 5, 5, c);
            if let Some((px, py)) = last {
                line(img, px, py, x, y, c);
            }
            last = Some((x, y));
        }
    }
}

/// 1, 2 or 5 times a power of ten, at least `raw`.
fn nice_step(raw: f64) -> f64 {
    let p = 10f64.powf(raw.log10().floor());
    [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .map(|m| m * p)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * p)
}

fn put(img: &mut RgbImage, x: i64, y: i64, c: [u8; 3]) {
    if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, Rgb(c));
    }
}

fn fill(img: &mut RgbImage, x: u32, y: u32, w: u32, h: u32, c: [u8; 3]) {
    for dy in 0..h {
        for dx in 0..w {
            put(img, (x + dx) as i64, (y + dy) as i64, c);
        }
    }
}

fn hline(img: &mut RgbImage, x0: u32, x1: u32, y: u32, c: [u8; 3]) {
    for x in x0..=x1 {
        put(img, x as i64, y as i64, c);
    }
}

fn vline(img: &mut RgbImage, x: u32, y0: u32, y1: u32, c: [u8; 3]) {
    for y in y0.min(y1)..=y0.max(y1) {
        put(img, x as i64, y as i64, c);
    }
}

/// A line two pixels thick, sampled densely enough to leave no gaps.
fn line(img: &mut RgbImage, x0: f64, y0: f64, x1: f64, y1: f64, c: [u8; 3]) {
    let n = ((x1 - x0).abs().max((y1 - y0).abs()).ceil() as usize).max(1);
    for k in 0..=n {
        let t = k as f64 / n as f64;
        let (x, y) = (x0 + t * (x1 - x0), y0 + t * (y1 - y0));
        put(img, x.round() as i64, y.round() as i64, c);
        put(img, x.round() as i64, y.round() as i64 + 1, c);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steps_are_round_numbers() {
        assert_eq!(nice_step(0.3), 0.5);
        assert_eq!(nice_step(3.0), 5.0);
        assert_eq!(nice_step(12.0), 20.0);
        assert_eq!(nice_step(1.0), 1.0);
    }
}
