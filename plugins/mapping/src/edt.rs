//! Exact squared Euclidean distance transform of a binary grid (Felzenszwalb &
//! Huttenlocher's separable lower envelope of parabolas): for every cell, the squared
//! distance in cells to the nearest *background* cell. Integer-exact, so it agrees bit for
//! bit with `scipy.ndimage.distance_transform_edt` squared, which the Python reference uses.

/// Squared distance used for "no background cell in this line/grid".
pub const FAR: i64 = i64::MAX / 4;

/// Reusable buffers of one transform.
#[derive(Debug, Clone, Default)]
pub struct EdtScratch {
    col: Vec<i64>,
    f: Vec<i64>,
    d: Vec<i64>,
    v: Vec<usize>,
    z: Vec<f64>,
}

/// Writes into `out` (len `w * h`, row-major) the squared distance of each cell to the
/// nearest cell where `foreground` is false; cells beyond the grid do not count as
/// background (as in scipy). `FAR` where the grid holds no background at all.
pub fn squared_edt(
    foreground: &[bool],
    w: usize,
    h: usize,
    out: &mut Vec<i64>,
    s: &mut EdtScratch,
) {
    out.clear();
    out.resize(w * h, FAR);
    if w == 0 || h == 0 {
        return;
    }
    // Column pass: 1-D distance to the nearest background cell in the same column.
    s.col.clear();
    s.col.resize(w * h, FAR);
    for c in 0..w {
        let mut last: Option<usize> = None;
        for r in 0..h {
            let i = r * w + c;
            if !foreground[i] {
                last = Some(r);
            }
            if let Some(l) = last {
                s.col[i] = (r - l) as i64;
            }
        }
        last = None;
        for r in (0..h).rev() {
            let i = r * w + c;
            if !foreground[i] {
                last = Some(r);
            }
            if let Some(l) = last {
                s.col[i] = s.col[i].min((l - r) as i64);
            }
        }
    }
    // Row pass: lower envelope of the parabolas (x - q)^2 + col(q)^2.
    s.f.resize(w, FAR);
    s.d.resize(w, FAR);
    s.v.resize(w, 0);
    s.z.resize(w + 1, 0.0);
    for r in 0..h {
        for c in 0..w {
            let g = s.col[r * w + c];
            s.f[c] = if g >= FAR { FAR } else { g * g };
        }
        envelope(&s.f, &mut s.d, &mut s.v, &mut s.z);
        out[r * w..(r + 1) * w].copy_from_slice(&s.d[..w]);
    }
}

/// One-dimensional transform of sampled function `f` (FAR = +inf) into `d`.
fn envelope(f: &[i64], d: &mut [i64], v: &mut [usize], z: &mut [f64]) {
    let n = f.len();
    let mut k: isize = -1;
    for q in 0..n {
        if f[q] >= FAR {
            continue;
        }
        let fq = f[q] as f64 + (q * q) as f64;
        loop {
            if k < 0 {
                k = 0;
                v[0] = q;
                z[0] = f64::NEG_INFINITY;
                z[1] = f64::INFINITY;
                break;
            }
            let p = v[k as usize];
            let fp = f[p] as f64 + (p * p) as f64;
            let s = (fq - fp) / (2.0 * (q as f64 - p as f64));
            if s <= z[k as usize] {
                k -= 1;
                continue;
            }
            k += 1;
            v[k as usize] = q;
            z[k as usize] = s;
            z[k as usize + 1] = f64::INFINITY;
            break;
        }
    }
    if k < 0 {
        d.iter_mut().for_each(|x| *x = FAR);
        return;
    }
    let mut j = 0usize;
    for (x, dx) in d.iter_mut().enumerate().take(n) {
        while z[j + 1] < x as f64 {
            j += 1;
        }
        let p = v[j];
        let dd = x as i64 - p as i64;
        *dx = dd * dd + f[p];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_brute_force_on_a_scattered_grid() {
        let (w, h) = (23usize, 17usize);
        // A deterministic scatter of background cells.
        let fg: Vec<bool> = (0..w * h).map(|i| (i * 7919 + 13) % 37 != 0).collect();
        let mut out = Vec::new();
        squared_edt(&fg, w, h, &mut out, &mut EdtScratch::default());
        for r in 0..h {
            for c in 0..w {
                let mut best = FAR;
                for rr in 0..h {
                    for cc in 0..w {
                        if !fg[rr * w + cc] {
                            let (dr, dc) = (rr as i64 - r as i64, cc as i64 - c as i64);
                            best = best.min(dr * dr + dc * dc);
                        }
                    }
                }
                assert_eq!(out[r * w + c], best, "cell ({c}, {r})");
            }
        }
    }

    #[test]
    fn all_foreground_is_far() {
        let mut out = Vec::new();
        squared_edt(&[true; 6], 3, 2, &mut out, &mut EdtScratch::default());
        assert!(out.iter().all(|&d| d == FAR));
    }
}
