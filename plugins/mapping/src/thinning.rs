//! Morphological thinning of a binary grid to a one-pixel-wide, 8-connected skeleton:
//! Guo & Hall's two-subiteration parallel algorithm (CACM 32(3), 1989) with the lookup
//! tables of scikit-image's `skimage.morphology.thin` (BSD-3-Clause, © the scikit-image
//! team), so the Python reference gets the very same skeleton. Unlike the reference,
//! which correlates the whole image twice per iteration, each subiteration here only
//! re-examines the current border: pixels that were candidates and the neighbours of
//! deleted ones, and keeps every pixel's neighbourhood code current as pixels go, which is
//! what keeps a rebuild within a few milliseconds.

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

/// Reusable buffers.
#[derive(Debug, Clone, Default)]
pub struct ThinScratch {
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
    let luts = [table(&G123), table(&G123P)];
    let pw = w + 2;
    let len = pw * (h + 2);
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
    // Bit k of a code is the neighbour at offset OFF[k], as skimage's correlation mask
    // [[8, 4, 2], [16, 0, 1], [32, 64, 128]] (rows are y); OFF[k + 4] = -OFF[k].
    let pwi = pw as isize;
    let off: [isize; 8] = [1, 1 - pwi, -pwi, -1 - pwi, -1, pwi - 1, pwi, pwi + 1];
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
        if s.img[p] == 1 && s.code[p] != 255 {
            s.mark[p] = true;
            s.cand.push(p as u32);
        }
    }
    loop {
        let mut changed = false;
        for (sub, lut) in luts.iter().enumerate() {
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
}
