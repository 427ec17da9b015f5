//! Morphological thinning of a binary grid to a one-pixel-wide, 8-connected skeleton:
//! Guo & Hall's two-subiteration parallel algorithm (CACM 32(3), 1989) with the lookup
//! tables of scikit-image's `skimage.morphology.thin` (BSD-3-Clause, © the scikit-image
//! team), so the Python reference gets the very same skeleton. Unlike the reference,
//! which correlates the whole image twice per iteration, each subiteration here only
//! re-examines the current border: pixels that were candidates and the neighbours of
//! deleted ones, and keeps every pixel's neighbourhood code current as pixels go, which is
//! what keeps a rebuild within a few milliseconds.
//!
//! [`thin_tracked`] goes further when the mask is the next state of one it thinned
//! before (the map a few frames later): it keeps the subiteration in which every pixel was
//! deleted, and re-runs the algorithm only where the new mask's run can differ from the old
//! run's — the changed pixels at first, then, subiteration by subiteration, the pixels next
//! to any pixel present in one run and not the other. Everywhere else the old run's decision
//! is the new run's, since the algorithm is local: same 3 × 3 states, same decision. The
//! result is exactly the full run's (tested), and a frame that changes a few rooms costs
//! the pixels of those rooms, not of the house.

/// Neighbourhood codes whose centre pixel the first subiteration deletes (G1 ∧ G2 ∧ G3).
const G123: [u8; 37] = [
    14, 20, 22, 28, 30, 52, 54, 56, 60, 62, 80, 84, 86, 88, 92, 94, 112, 116, 118, 120, 124, 126,
    193, 208, 209, 212, 216, 217, 220, 224, 225, 240, 241, 244, 248, 249, 252,
];
/// ... and the second (G1 ∧ G2 ∧ G3').
const G123P: [u8; 37] = [
    5, 7, 13, 14, 15, 28, 29, 30, 31, 65, 67, 69, 71, 77, 79, 97, 99, 101, 103, 131, 133, 135, 141,
    143, 157, 159, 193, 195, 197, 199, 205, 207, 224, 225, 227, 229, 231,
];

fn table(codes: &[u8]) -> [bool; 256] {
    let mut t = [false; 256];
    for &c in codes {
        t[c as usize] = true;
    }
    t
}

/// Trace value of a pixel outside the mask. A pixel deleted in subiteration `k` has
/// `k + 1`, one in the skeleton `KEPT`: so it is present at the start of subiteration `k`
/// exactly when its value is greater than `k`.
const ABSENT: u32 = 0;
const KEPT: u32 = u32::MAX;

/// Where a traced mask lies on the grid: its first pixel's cell and its size.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Layout {
    origin: (i32, i32),
    w: usize,
    h: usize,
}

impl Layout {
    fn contains(&self, o: &Layout) -> bool {
        let (a, b) = (self.origin, o.origin);
        a.0 <= b.0
            && a.1 <= b.1
            && b.0 + o.w as i32 <= a.0 + self.w as i32
            && b.1 + o.h as i32 <= a.1 + self.h as i32
    }
}

/// Reusable buffers, and the trace of the last run.
#[derive(Debug, Clone, Default)]
pub struct ThinScratch {
    /// Per padded pixel of the last run: `ABSENT`, deletion subiteration + 1, or `KEPT`.
    trace: Vec<u32>,
    /// The last run's layout, when it was a tracked one.
    layout: Option<Layout>,
    /// The last trace moved into the new layout, during a tracked run.
    old: Vec<u32>,
    /// Pixels present in one run and not the other, and the ones to re-decide.
    differ: Vec<u32>,
    decide: Vec<u32>,
    /// `stamp[p] == tick`: `p` is already in this subiteration's `decide`.
    stamp: Vec<u32>,
    tick: u32,
    img: Vec<u8>,
    /// Neighbourhood code of every pixel, kept current as pixels are deleted, so testing a
    /// candidate is one lookup.
    code: Vec<u8>,
    mark: Vec<bool>,
    /// Per pixel, bit k: it failed subiteration k's test with its current code, so it
    /// fails again until a neighbour goes.
    failed: Vec<u8>,
    cand: Vec<u32>,
    keep: Vec<u32>,
    del: Vec<u32>,
}

/// Thins `mask` (row-major `w * h`, true = foreground) in place. Cells beyond the grid
/// are background, as with scikit-image's `mode='constant'`.
pub fn thin(mask: &mut [bool], w: usize, h: usize, s: &mut ThinScratch) {
    s.layout = None;
    thin_recording(mask, w, h, s);
}

/// The neighbour offsets of a padded image of width `pw`. Bit k of a code is the
/// neighbour at offset `off[k]`, as skimage's correlation mask
/// [[8, 4, 2], [16, 0, 1], [32, 64, 128]] (rows are y); `off[k + 4] = -off[k]`.
fn offsets(pw: usize) -> [isize; 8] {
    let pwi = pw as isize;
    [1, 1 - pwi, -pwi, -1 - pwi, -1, pwi - 1, pwi, pwi + 1]
}

/// The full run, with every pixel's deletion subiteration written to `s.trace`.
fn thin_recording(mask: &mut [bool], w: usize, h: usize, s: &mut ThinScratch) {
    let luts = [table(&G123), table(&G123P)];
    let pw = w + 2;
    let len = pw * (h + 2);
    s.trace.clear();
    s.trace.resize(len, ABSENT);
    s.img.clear();
    s.img.resize(len, 0);
    s.code.clear();
    s.code.resize(len, 0);
    s.mark.clear();
    s.mark.resize(len, false);
    s.failed.clear();
    s.failed.resize(len, 0);
    s.cand.clear();
    for r in 0..h {
        let dst = &mut s.img[(r + 1) * pw + 1..(r + 1) * pw + 1 + w];
        for (d, &m) in dst.iter_mut().zip(&mask[r * w..(r + 1) * w]) {
            *d = m as u8;
        }
    }
    let off = offsets(pw);
    // Codes of the whole image, a row at a time (vectorisable).
    for r in 1..=h {
        let (up, mid, down) = (
            &s.img[(r - 1) * pw..r * pw],
            &s.img[r * pw..(r + 1) * pw],
            &s.img[(r + 1) * pw..(r + 2) * pw],
        );
        let out = &mut s.code[r * pw + 1..r * pw + 1 + w];
        for (c, o) in (1..=w).zip(out.iter_mut()) {
            *o = mid[c + 1]
                | up[c + 1] << 1
                | up[c] << 2
                | up[c - 1] << 3
                | mid[c - 1] << 4
                | down[c - 1] << 5
                | down[c] << 6
                | down[c + 1] << 7;
        }
    }
    for p in 0..len {
        if s.img[p] == 1 {
            s.trace[p] = KEPT;
            if s.code[p] != 255 {
                s.mark[p] = true;
                s.cand.push(p as u32);
            }
        }
    }
    let mut step = 0u32;
    loop {
        let mut changed = false;
        for (sub, lut) in luts.iter().enumerate() {
            step += 1;
            // Decide on the state before this subiteration (the algorithm is parallel),
            // then delete. A pixel that failed both tests with its current code leaves
            // the candidates until a neighbour goes: the skeleton would otherwise be
            // re-tested every subiteration to the end.
            s.del.clear();
            s.keep.clear();
            for &p in &s.cand {
                let q = p as usize;
                if lut[s.code[q] as usize] {
                    s.del.push(p);
                } else {
                    s.failed[q] |= 1 << sub;
                    if s.failed[q] == 3 {
                        s.mark[q] = false;
                    } else {
                        s.keep.push(p);
                    }
                }
            }
            if s.del.is_empty() {
                std::mem::swap(&mut s.cand, &mut s.keep);
                continue;
            }
            changed = true;
            for &p in &s.del {
                s.img[p as usize] = 0;
                s.trace[p as usize] = step;
            }
            for &p in &s.del {
                for (k, o) in off.iter().enumerate() {
                    let q = (p as isize + o) as usize;
                    s.code[q] &= !(1u8 << ((k + 4) & 7));
                    s.failed[q] = 0;
                    if s.img[q] == 1 && !s.mark[q] {
                        s.mark[q] = true;
                        s.keep.push(q as u32);
                    }
                }
            }
            std::mem::swap(&mut s.cand, &mut s.keep);
        }
        if !changed {
            break;
        }
    }
    for r in 0..h {
        let src = &s.img[(r + 1) * pw + 1..(r + 1) * pw + 1 + w];
        for (m, &v) in mask[r * w..(r + 1) * w].iter_mut().zip(src) {
            *m = v == 1;
        }
    }
}

/// As [`thin`], for a mask whose first pixel is grid cell `origin`: when the last run was
/// a tracked one over a layout this one contains, only the pixels whose run can differ are
/// re-decided (module doc); otherwise a full run. The result is the same either way.
pub fn thin_tracked(
    mask: &mut [bool],
    w: usize,
    h: usize,
    origin: (i32, i32),
    s: &mut ThinScratch,
) {
    let layout = Layout { origin, w, h };
    match s.layout {
        Some(last) if layout.contains(&last) => {
            move_trace(&last, &layout, s);
            rethin(mask, w, h, s);
        }
        _ => thin_recording(mask, w, h, s),
    }
    s.layout = Some(layout);
}

/// Moves the last trace into `s.old`, laid out as `to` (which contains `from`); the cells
/// new to the layout were beyond the last mask, so absent from it.
fn move_trace(from: &Layout, to: &Layout, s: &mut ThinScratch) {
    let len = (to.w + 2) * (to.h + 2);
    s.old.clear();
    if from == to {
        std::mem::swap(&mut s.old, &mut s.trace);
    } else {
        s.old.resize(len, ABSENT);
        let (dx, dy) = (
            (from.origin.0 - to.origin.0) as usize,
            (from.origin.1 - to.origin.1) as usize,
        );
        let (fpw, tpw) = (from.w + 2, to.w + 2);
        for r in 0..from.h {
            let src = &s.trace[(r + 1) * fpw + 1..(r + 1) * fpw + 1 + from.w];
            let at = (r + 1 + dy) * tpw + 1 + dx;
            s.old[at..at + from.w].copy_from_slice(src);
        }
    }
    if s.stamp.len() != len {
        s.stamp.clear();
        s.stamp.resize(len, 0);
        s.tick = 0;
    }
}

/// The tracked run proper: `s.old` holds the old run's trace in this layout.
fn rethin(mask: &mut [bool], w: usize, h: usize, s: &mut ThinScratch) {
    let luts = [table(&G123), table(&G123P)];
    let pw = w + 2;
    let off = offsets(pw);
    s.trace.clear();
    s.trace.resize(pw * (h + 2), ABSENT);
    s.differ.clear();
    // The old run deletes nothing from subiteration `old_done` on.
    let mut old_done = 0u32;
    // Row slices zipped, not indices: this pass runs over every pixel of the crop, and
    // with the scratch's buffers borrowed apart it compiles to a tight loop.
    let (old, trace, differ) = (&s.old, &mut s.trace, &mut s.differ);
    for r in 0..h {
        let start = (r + 1) * pw + 1;
        let row = old[start..start + w]
            .iter()
            .zip(&mut trace[start..start + w])
            .zip(&mask[r * w..(r + 1) * w]);
        for (c, ((&was, t), &is)) in row.enumerate() {
            if was != KEPT {
                old_done = old_done.max(was);
            }
            // Present in both: the old decisions stand until shown otherwise. New: not
            // deleted yet.
            *t = match (is, was != ABSENT) {
                (true, true) => was,
                (true, false) => KEPT,
                (false, _) => ABSENT,
            };
            if is != (was != ABSENT) {
                differ.push((start + c) as u32);
            }
        }
    }
    let mut step = 0u32;
    let mut quiet = 0;
    // Subiteration `step`: pixels whose 3 × 3 states at its start are the same in both
    // runs decide the same, so only the pixels at or next to a difference are re-decided.
    // A trace value only ever changes between two values greater than `step`, so writing
    // in place keeps every pixel's state at the start of the subiteration readable, as
    // the parallel algorithm needs.
    while !s.differ.is_empty() {
        if s.tick == u32::MAX {
            s.stamp.iter_mut().for_each(|t| *t = 0);
            s.tick = 0;
        }
        s.tick += 1;
        let tick = s.tick;
        s.decide.clear();
        for &p in &s.differ {
            let p = p as usize;
            for q in std::iter::once(p).chain(off.iter().map(|&o| (p as isize + o) as usize)) {
                if s.stamp[q] != tick {
                    s.stamp[q] = tick;
                    s.decide.push(q as u32);
                }
            }
        }
        let lut = &luts[(step & 1) as usize];
        let mut deleted = false;
        for &p in &s.decide {
            let p = p as usize;
            let was = s.trace[p];
            if was <= step {
                continue;
            }
            let mut code = 0u8;
            for (k, &o) in off.iter().enumerate() {
                code |= ((s.trace[(p as isize + o) as usize] > step) as u8) << k;
            }
            if lut[code as usize] {
                s.trace[p] = step + 1;
                deleted = true;
            } else if was == step + 1 {
                // The old run deleted it here; this one keeps it for now.
                s.trace[p] = KEPT;
            }
        }
        step += 1;
        s.differ.clear();
        for &p in &s.decide {
            if (s.old[p as usize] > step) != (s.trace[p as usize] > step) {
                s.differ.push(p);
            }
        }
        // Two quiet subiterations after the old run's last deletion: a fixed point of
        // both tests, where the full run stops too.
        quiet = if deleted { 0 } else { quiet + 1 };
        if quiet >= 2 && step >= old_done + 2 {
            break;
        }
    }
    for r in 0..h {
        let src = &s.trace[(r + 1) * pw + 1..(r + 1) * pw + 1 + w];
        for (m, &v) in mask[r * w..(r + 1) * w].iter_mut().zip(src) {
            *m = v == KEPT;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::N8_CCW;

    /// The docstring example of `skimage.morphology.thin`.
    #[test]
    fn reproduces_scikit_image_example() {
        let rows = [
            "0100000", "0011100", "0011100", "0011100", "0011100", "0011100", "0000000",
        ];
        let want = [
            "0100000", "0010000", "0001000", "0001000", "0001000", "0000000", "0000000",
        ];
        let mut m: Vec<bool> = rows
            .iter()
            .flat_map(|r| r.bytes().map(|b| b == b'1'))
            .collect();
        thin(&mut m, 7, 7, &mut ThinScratch::default());
        let got: Vec<String> = m
            .chunks(7)
            .map(|r| r.iter().map(|&b| if b { '1' } else { '0' }).collect())
            .collect();
        assert_eq!(got, want);
    }

    #[test]
    fn a_bar_thins_to_a_connected_line() {
        let (w, h) = (40, 9);
        let mut m: Vec<bool> = (0..w * h)
            .map(|i| {
                let (c, r) = (i % w, i / w);
                (2..38).contains(&c) && (2..7).contains(&r)
            })
            .collect();
        thin(&mut m, w, h, &mut ThinScratch::default());
        let rows: Vec<usize> = (0..h).filter(|r| (0..w).any(|c| m[r * w + c])).collect();
        assert_eq!(rows, vec![4], "one line through the middle of the bar");
        let n = m.iter().filter(|&&b| b).count();
        assert!(n >= 30, "long enough: {n}");
    }

    /// scikit-image's `thin` as written there: whole-image passes until nothing changes.
    fn thin_by_full_passes(mask: &mut [bool], w: usize, h: usize) {
        let luts = [table(&G123), table(&G123P)];
        let at = |m: &[bool], c: isize, r: isize| {
            c >= 0
                && r >= 0
                && (c as usize) < w
                && (r as usize) < h
                && m[r as usize * w + c as usize]
        };
        loop {
            let mut changed = false;
            for lut in &luts {
                let before = mask.to_vec();
                for r in 0..h as isize {
                    for c in 0..w as isize {
                        if !before[r as usize * w + c as usize] {
                            continue;
                        }
                        let code = N8_CCW.iter().enumerate().fold(0u8, |acc, (k, &(dc, dr))| {
                            acc | (at(&before, c + dc as isize, r + dr as isize) as u8) << k
                        });
                        if lut[code as usize] {
                            mask[r as usize * w + c as usize] = false;
                            changed = true;
                        }
                    }
                }
            }
            if !changed {
                break;
            }
        }
    }

    #[test]
    fn matches_whole_image_passes_on_random_blobs() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut scratch = ThinScratch::default();
        for _ in 0..40 {
            let (w, h) = (rng.gen_range(5..60), rng.gen_range(5..60));
            // Unions of rectangles with holes: rooms, furniture, doorways.
            let mut m = vec![false; w * h];
            for k in 0..rng.gen_range(1..8) {
                let (c0, r0) = (rng.gen_range(0..w), rng.gen_range(0..h));
                let (c1, r1) = (rng.gen_range(c0..w), rng.gen_range(r0..h));
                for r in r0..=r1 {
                    for c in c0..=c1 {
                        m[r * w + c] = k % 3 != 2;
                    }
                }
            }
            let mut want = m.clone();
            thin_by_full_passes(&mut want, w, h);
            thin(&mut m, w, h, &mut scratch);
            assert_eq!(m, want, "{w} x {h}");
        }
    }

    /// Rectangles painted on (`k % 3 != 2`) or off a `w × h` mask.
    fn paint_rects(m: &mut [bool], w: usize, h: usize, n: usize, rng: &mut impl rand::Rng) {
        for k in 0..n {
            let (c0, r0) = (rng.gen_range(0..w), rng.gen_range(0..h));
            let (c1, r1) = (
                rng.gen_range(c0..w.min(c0 + 25)),
                rng.gen_range(r0..h.min(r0 + 25)),
            );
            for r in r0..=r1 {
                for c in c0..=c1 {
                    m[r * w + c] = k % 3 != 2;
                }
            }
        }
    }

    /// A map growing frame by frame: every tracked run equals the full run on the same
    /// crop, in its skeleton and in its whole trace (which the next run builds on), when
    /// the crop grows, stays, or shrinks (a full run then).
    #[test]
    fn tracked_runs_match_full_runs_on_a_changing_map() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let (gw, gh) = (90usize, 80usize);
        for _ in 0..6 {
            let mut map = vec![false; gw * gh];
            let mut tracked = ThinScratch::default();
            let mut full = ThinScratch::default();
            let (mut c0, mut r0, mut c1, mut r1) = (40usize, 35usize, 50usize, 45usize);
            for frame in 0..25 {
                // Grow the crop now and then, shrink it rarely.
                if rng.gen_bool(0.4) {
                    c0 = c0.saturating_sub(rng.gen_range(0..6));
                    r0 = r0.saturating_sub(rng.gen_range(0..6));
                    c1 = (c1 + rng.gen_range(0..6)).min(gw - 1);
                    r1 = (r1 + rng.gen_range(0..6)).min(gh - 1);
                } else if rng.gen_bool(0.05) {
                    c1 = (c1 - 1).max(c0);
                }
                let (w, h) = (c1 - c0 + 1, r1 - r0 + 1);
                let mut crop = vec![false; w * h];
                // A few small edits inside the crop, sometimes a big one.
                let n = if rng.gen_bool(0.2) { 6 } else { 2 };
                paint_rects(&mut crop, w, h, n, &mut rng);
                for r in 0..h {
                    for c in 0..w {
                        let g = (r0 + r) * gw + c0 + c;
                        map[g] = if rng.gen_bool(0.8) {
                            map[g] || crop[r * w + c]
                        } else {
                            crop[r * w + c]
                        };
                    }
                }
                let mut got: Vec<bool> = (0..w * h)
                    .map(|i| map[(r0 + i / w) * gw + c0 + i % w])
                    .collect();
                let mut want = got.clone();
                let mut reference = got.clone();
                thin_tracked(&mut got, w, h, (c0 as i32, r0 as i32), &mut tracked);
                thin(&mut want, w, h, &mut full);
                thin_by_full_passes(&mut reference, w, h);
                assert_eq!(want, reference, "frame {frame}");
                assert_eq!(got, want, "frame {frame}: {w} x {h}");
                assert_eq!(tracked.trace, full.trace, "frame {frame}: trace");
            }
        }
    }
}
