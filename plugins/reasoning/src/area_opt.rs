//! The paper's Eq. 2: optimisation of the functional areas a Reasoner proposed. Containers
//! far from every area-mate, and single-container areas near another container, move to the
//! area of their nearest container; isolated single containers stay. The decisions are all
//! taken from the *initial* assignment first (phase one) and applied together (phase two),
//! so the result does not depend on the order in which containers are processed.

use std::collections::{BTreeMap, BTreeSet};

/// One area before or after optimisation: its function label (`None` for a merge of
/// single-container areas) and its members, as indices into the container list.
#[derive(Debug, Clone, PartialEq)]
pub struct AreaSet {
    /// The area's index in the initial proposal (the smallest one for merged singles).
    pub index: usize,
    pub function: Option<String>,
    pub members: Vec<usize>,
}

/// What phase one decided for one container.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Move {
    Keep,
    /// Join the initial area of this container (its nearest neighbour).
    JoinAreaOf(usize),
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// Eq. 2 over `positions` (one per container) and the initial `areas` (every container in
/// exactly one; indices not in any area are ignored). `sigma` is the distance threshold.
/// Returns the optimised areas in order of their initial index, empty ones removed.
pub fn optimise(positions: &[[f64; 2]], areas: &[AreaSet], sigma: f64) -> Vec<AreaSet> {
    // A_i(c): initial area (position in `areas`) of every container.
    let mut area_of: BTreeMap<usize, usize> = BTreeMap::new();
    for (a, area) in areas.iter().enumerate() {
        for &c in &area.members {
            area_of.insert(c, a);
        }
    }
    let containers: Vec<usize> = area_of.keys().copied().collect();
    let size = |a: usize| areas[a].members.len();

    // Phase one: every decision from the initial assignment only.
    let nearest = |c: usize| -> Option<usize> {
        containers
            .iter()
            .copied()
            .filter(|&o| o != c)
            // Ties go to the lexicographically smaller position (then index): a rule
            // on the geometry, so relabelling the containers does not change it.
            .min_by(|&x, &y| {
                dist(positions[c], positions[x])
                    .total_cmp(&dist(positions[c], positions[y]))
                    .then(positions[x][0].total_cmp(&positions[y][0]))
                    .then(positions[x][1].total_cmp(&positions[y][1]))
                    .then(x.cmp(&y))
            })
    };
    let decide = |c: usize| -> Move {
        let a = area_of[&c];
        let phi1 = size(a) > 1
            && areas[a]
                .members
                .iter()
                .any(|&o| o != c && dist(positions[c], positions[o]) < sigma);
        let phi2 = size(a) == 1
            && containers
                .iter()
                .all(|&o| o == c || dist(positions[c], positions[o]) >= sigma);
        if phi1 || phi2 {
            return Move::Keep;
        }
        match nearest(c) {
            Some(n) if area_of[&n] != a => Move::JoinAreaOf(n),
            _ => Move::Keep,
        }
    };
    let moves: Vec<(usize, Move)> = containers.iter().map(|&c| (c, decide(c))).collect();

    // Phase two: apply every move at once.
    let mut new_area: BTreeMap<usize, usize> = area_of.clone();
    // Single-container areas that merge with each other, as a union-find over areas.
    let mut parent: Vec<usize> = (0..areas.len()).collect();
    fn root(p: &mut [usize], mut i: usize) -> usize {
        while p[i] != i {
            p[i] = p[p[i]];
            i = p[i];
        }
        i
    }
    for &(c, m) in &moves {
        if let Move::JoinAreaOf(n) = m {
            let (from, to) = (area_of[&c], area_of[&n]);
            new_area.insert(c, to);
            if size(from) == 1 && size(to) == 1 {
                let (ra, rb) = (root(&mut parent, from), root(&mut parent, to));
                // The root is the area with the smaller initial index.
                let (keep, drop) = if areas[ra].index <= areas[rb].index {
                    (ra, rb)
                } else {
                    (rb, ra)
                };
                parent[drop] = keep;
            }
        }
    }
    // Merged singles gather in the group's smallest initial index, function None.
    let mut merged: BTreeSet<usize> = BTreeSet::new();
    for a in 0..areas.len() {
        let r = root(&mut parent, a);
        if r != a {
            merged.insert(r);
        }
    }
    let mut members: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
    for (&c, &a) in &new_area {
        let a = if size(a) == 1 {
            root(&mut parent, a)
        } else {
            a
        };
        members.entry(a).or_default().push(c);
    }
    let mut out: Vec<AreaSet> = members
        .into_iter()
        .map(|(a, mut m)| {
            m.sort_unstable();
            AreaSet {
                index: areas[a].index,
                function: if merged.contains(&a) {
                    None
                } else {
                    areas[a].function.clone()
                },
                members: m,
            }
        })
        .collect();
    out.sort_by_key(|a| a.index);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn area(index: usize, function: &str, members: &[usize]) -> AreaSet {
        AreaSet {
            index,
            function: Some(function.into()),
            members: members.to_vec(),
        }
    }

    /// Every permutation of `v` (small inputs only).
    fn permutations(v: &[usize]) -> Vec<Vec<usize>> {
        if v.len() <= 1 {
            return vec![v.to_vec()];
        }
        let mut out = Vec::new();
        for i in 0..v.len() {
            let mut rest = v.to_vec();
            let x = rest.remove(i);
            for mut p in permutations(&rest) {
                p.insert(0, x);
                out.push(p);
            }
        }
        out
    }

    /// Relabels containers by `perm` (container i becomes perm[i]), optimises, and maps
    /// the result back, so results can be compared across processing orders.
    fn optimise_permuted(
        positions: &[[f64; 2]],
        areas: &[AreaSet],
        sigma: f64,
        perm: &[usize],
    ) -> Vec<(usize, Option<String>, Vec<usize>)> {
        let mut pos = vec![[0.0; 2]; positions.len()];
        for (i, &p) in perm.iter().enumerate() {
            pos[p] = positions[i];
        }
        let relabelled: Vec<AreaSet> = areas
            .iter()
            .map(|a| AreaSet {
                members: a.members.iter().map(|&c| perm[c]).collect(),
                ..a.clone()
            })
            .collect();
        let mut inverse = vec![0; perm.len()];
        for (i, &p) in perm.iter().enumerate() {
            inverse[p] = i;
        }
        let mut out: Vec<_> = optimise(&pos, &relabelled, sigma)
            .into_iter()
            .map(|a| {
                let mut m: Vec<usize> = a.members.iter().map(|&c| inverse[c]).collect();
                m.sort_unstable();
                (a.index, a.function, m)
            })
            .collect();
        out.sort();
        out
    }

    #[test]
    fn a_far_member_of_a_multi_area_moves_to_its_nearest_neighbours_area() {
        // Kitchen cabinets 0, 1 together; 2 was put in the kitchen area but stands by the
        // sofa area (3, 4), 8 m away from the other cabinets.
        let pos = [[0.0, 0.0], [1.0, 0.0], [9.0, 0.0], [9.5, 1.0], [10.0, 0.0]];
        let areas = [
            area(0, "cooking", &[0, 1, 2]),
            area(1, "relaxation", &[3, 4]),
        ];
        let out = optimise(&pos, &areas, 5.0);
        assert_eq!(
            out,
            vec![
                area(0, "cooking", &[0, 1]),
                area(1, "relaxation", &[2, 3, 4])
            ]
        );
    }

    #[test]
    fn an_isolated_single_stays_and_a_near_single_joins_the_nearest_area() {
        // 3 is alone and 7 m from everything: Φ2 keeps it. 4 is alone but 1 m from 1.
        let pos = [[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [10.0, 5.0], [1.0, 1.0]];
        let areas = [
            area(0, "cooking", &[0, 1, 2]),
            area(1, "storage", &[3]),
            area(2, "dining", &[4]),
        ];
        let out = optimise(&pos, &areas, 5.0);
        assert_eq!(
            out,
            vec![area(0, "cooking", &[0, 1, 2, 4]), area(1, "storage", &[3])]
        );
    }

    #[test]
    fn singles_that_merge_keep_the_smallest_index_with_no_function() {
        // Two single-container areas 1 m apart, far from the rest: they would swap areas
        // if applied naively; they merge into area 1 (the smaller index), function None.
        let pos = [[0.0, 0.0], [1.0, 0.0], [20.0, 0.0], [21.0, 0.0]];
        let areas = [
            area(0, "cooking", &[0, 1]),
            area(1, "storage", &[2]),
            area(2, "laundry", &[3]),
        ];
        let out = optimise(&pos, &areas, 5.0);
        assert_eq!(
            out,
            vec![
                area(0, "cooking", &[0, 1]),
                AreaSet {
                    index: 1,
                    function: None,
                    members: vec![2, 3]
                }
            ]
        );
    }

    #[test]
    fn a_chain_resolves_from_the_initial_assignment() {
        // 0 (single) is nearest to 1; 1 is far from its area-mate 2 and nearest to 3.
        // Phase one: 0 joins 1's *initial* area B while 1 joins 3's area C (and the far
        // 2 joins C too). Not a cascade: 0 does not follow 1 into C.
        let pos = [[0.0, 0.0], [1.5, 0.0], [12.0, 0.0], [2.5, 0.0], [3.5, 1.0]];
        let areas = [
            area(0, "A", &[0]),
            area(1, "B", &[1, 2]),
            area(2, "C", &[3, 4]),
        ];
        let out = optimise(&pos, &areas, 2.0);
        assert_eq!(out, vec![area(1, "B", &[0]), area(2, "C", &[1, 2, 3, 4])]);
    }

    #[test]
    fn the_result_is_the_same_for_every_container_processing_order() {
        let pos = [
            [0.0, 0.0],
            [1.5, 0.0],
            [12.0, 0.0],
            [3.0, 0.0],
            [3.5, 1.0],
            [20.0, 0.0],
        ];
        let areas = [
            area(0, "A", &[0]),
            area(1, "B", &[1, 2]),
            area(2, "C", &[3, 4]),
            area(3, "D", &[5]),
        ];
        let ids: Vec<usize> = (0..pos.len()).collect();
        let reference = optimise_permuted(&pos, &areas, 2.0, &ids);
        for perm in permutations(&ids) {
            assert_eq!(optimise_permuted(&pos, &areas, 2.0, &perm), reference);
        }
        // And the areas' own listing order does not matter either.
        let mut reversed: Vec<AreaSet> = areas.to_vec();
        reversed.reverse();
        let mut a = optimise(&pos, &reversed, 2.0);
        a.sort_by_key(|x| x.index);
        let mut b = optimise(&pos, &areas, 2.0);
        b.sort_by_key(|x| x.index);
        assert_eq!(a, b);
    }
}
