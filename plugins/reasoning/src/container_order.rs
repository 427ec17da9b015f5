//! The paper's Eq. 3: which container of an area to visit next. Each remaining container
//! scores S_i = α·D̃_i + β·P̃_i + γ·Π_{k≠i}(1 − P_k): D̃ is the A* distance normalised
//! over the remaining set (1 nearest, 0 farthest), P̃ the name–target similarity
//! normalised the same way (1 most similar), and the product is the risk that the target
//! is in none of the others. The best score is visited; then the distances are measured
//! again from there.

/// One container still to visit: its A* distance from where the robot is (or will be)
/// and the similarity of its name to the target (SBERT cosine, clamped to [0, 1] for the
/// risk term).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Remaining {
    pub instance: u32,
    pub distance: f64,
    pub similarity: f64,
}

/// α, β, γ of Eq. 3c (the paper: 0.4, 0.4, 0.2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Weights {
    pub alpha: f64,
    pub beta: f64,
    pub gamma: f64,
}

/// (v − min) / (max − min); every value is 1 when they are all equal (nothing tells
/// them apart, and a constant does not change the ranking).
fn normalised(values: &[f64]) -> Vec<f64> {
    let lo = values.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    values
        .iter()
        .map(|v| if hi > lo { (v - lo) / (hi - lo) } else { 1.0 })
        .collect()
}

/// S_i for every remaining container (Eq. 3a–3c), in input order.
pub fn scores(remaining: &[Remaining], w: Weights) -> Vec<f64> {
    let d: Vec<f64> = remaining.iter().map(|r| r.distance).collect();
    let p: Vec<f64> = remaining.iter().map(|r| r.similarity).collect();
    let d_norm: Vec<f64> = normalised(&d).into_iter().map(|x| 1.0 - x).collect();
    let d_norm = if d_norm.iter().all(|&x| x == 0.0) {
        // All distances equal: normalised() gave 1, so 1 − 1 = 0 for all; keep it 1.
        vec![1.0; d.len()]
    } else {
        d_norm
    };
    let p_norm = normalised(&p);
    let miss: Vec<f64> = p.iter().map(|&x| 1.0 - x.clamp(0.0, 1.0)).collect();
    (0..remaining.len())
        .map(|i| {
            let risk: f64 = miss
                .iter()
                .enumerate()
                .filter(|&(k, _)| k != i)
                .map(|(_, m)| m)
                .product();
            w.alpha * d_norm[i] + w.beta * p_norm[i] + w.gamma * risk
        })
        .collect()
}

/// Eq. 3d: the index of the best container; ties go to the earlier one.
pub fn select(remaining: &[Remaining], w: Weights) -> Option<usize> {
    let s = scores(remaining, w);
    let mut best: Option<usize> = None;
    for (i, v) in s.iter().enumerate() {
        if best.is_none_or(|b| *v > s[b]) {
            best = Some(i);
        }
    }
    best
}

/// The whole visiting order of `containers` from `start`: Eq. 3 step by step, with the
/// distances of each step measured from the container chosen before (`distance(from,
/// to)`, `from = None` for the robot's start).
pub fn order(
    containers: &[(u32, f64)],
    w: Weights,
    mut distance: impl FnMut(Option<u32>, u32) -> f64,
) -> Vec<u32> {
    let mut left: Vec<(u32, f64)> = containers.to_vec();
    let mut at = None;
    let mut out = Vec::with_capacity(left.len());
    while !left.is_empty() {
        let remaining: Vec<Remaining> = left
            .iter()
            .map(|&(instance, similarity)| Remaining {
                instance,
                distance: distance(at, instance),
                similarity,
            })
            .collect();
        let Some(i) = select(&remaining, w) else {
            break;
        };
        let (chosen, _) = left.remove(i);
        out.push(chosen);
        at = Some(chosen);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const PAPER: Weights = Weights {
        alpha: 0.4,
        beta: 0.4,
        gamma: 0.2,
    };

    fn r(instance: u32, distance: f64, similarity: f64) -> Remaining {
        Remaining {
            instance,
            distance,
            similarity,
        }
    }

    #[test]
    fn scores_match_a_worked_example() {
        // Three containers for "milk": fridge (6 m, 0.8), cabinet (2 m, 0.3), drawer
        // (4 m, 0.1).
        //   D̃: D_min 2, D_max 6 → fridge 1 − 4/4 = 0, cabinet 1 − 0 = 1, drawer 1 − 2/4 = 0.5
        //   P̃: P_min 0.1, P_max 0.8 → fridge 1, cabinet 0.2/0.7 = 0.285714…, drawer 0
        //   risk: fridge (1 − .3)(1 − .1) = 0.63, cabinet (.2)(.9) = 0.18,
        //         drawer (.2)(.7) = 0.14
        //   S: fridge 0.4·0 + 0.4·1 + 0.2·0.63 = 0.526
        //      cabinet 0.4·1 + 0.4·0.285714 + 0.2·0.18 = 0.550286
        //      drawer 0.4·0.5 + 0 + 0.2·0.14 = 0.228
        let rem = [r(1, 6.0, 0.8), r(2, 2.0, 0.3), r(3, 4.0, 0.1)];
        let s = scores(&rem, PAPER);
        let expected = [0.526, 0.4 + 0.4 * (0.2 / 0.7) + 0.036, 0.228];
        for (got, want) in s.iter().zip(expected) {
            assert!((got - want).abs() < 1e-9, "{s:?}");
        }
        assert_eq!(select(&rem, PAPER), Some(1));
        // With more weight on semantics the fridge wins.
        let semantic = Weights {
            alpha: 0.2,
            beta: 0.6,
            gamma: 0.2,
        };
        assert_eq!(select(&rem, semantic), Some(0));
    }

    #[test]
    fn equal_values_normalise_to_one_and_ties_go_first() {
        let rem = [r(7, 3.0, 0.5), r(8, 3.0, 0.5)];
        let s = scores(&rem, PAPER);
        // 0.4·1 + 0.4·1 + 0.2·0.5
        assert!((s[0] - 0.9).abs() < 1e-12 && (s[1] - 0.9).abs() < 1e-12);
        assert_eq!(select(&rem, PAPER), Some(0));
        assert_eq!(select(&[], PAPER), None);
    }

    #[test]
    fn the_order_measures_each_step_from_the_previous_container() {
        // Containers on a line at x = 1, 5, 6 with equal similarity: from the robot at 0
        // the nearest first, then from there the next nearest.
        let xs: [(u32, f64); 3] = [(1, 1.0), (2, 5.0), (3, 6.0)];
        let pos = |i: u32| xs.iter().find(|(j, _)| *j == i).unwrap().1;
        let order = order(&[(3, 0.2), (1, 0.2), (2, 0.2)], PAPER, |from, to| {
            (from.map_or(0.0_f64, pos) - pos(to)).abs()
        });
        assert_eq!(order, vec![1, 2, 3]);
    }
}
