//! Frontiers on painted grids.

use cmar_mapping::{frontier::extract, Bev, FrontierScratch, MapConfig};
use cmar_msgs::{Cell, FrontierKind};
use cmar_node::Params;

fn bev() -> Bev {
    Bev::new(MapConfig::from_params(&Params::default()).bev, [0.0, 0.0])
}

fn paint(bev: &mut Bev, min: [f64; 2], max: [f64; 2], cell: Cell) {
    let g = *bev.geometry();
    let (lo, hi) = (g.cell_of(min), g.cell_of(max));
    for r in lo.1.max(0)..=hi.1.min(g.height as i32 - 1) {
        for c in lo.0.max(0)..=hi.0.min(g.width as i32 - 1) {
            let p = g.centre_of((c, r));
            if (min[0]..=max[0]).contains(&p[0]) && (min[1]..=max[1]).contains(&p[1]) {
                bev.set((c, r), cell);
            }
        }
    }
}

#[test]
fn a_fully_explored_map_has_no_frontier() {
    let mut bev = bev();
    let g = *bev.geometry();
    for r in 0..g.height as i32 {
        for c in 0..g.width as i32 {
            bev.set((c, r), Cell::Free);
        }
    }
    paint(&mut bev, [2.0, -3.0], [2.05, 3.0], Cell::Occupied);
    let mut s = FrontierScratch::default();
    assert!(extract(&bev, [0.0, 0.0], &mut s).is_empty());
    assert_eq!(bev.explored_fraction(), 1.0);
}

#[test]
fn a_partly_explored_map_has_frontiers_at_its_boundary() {
    let mut bev = bev();
    paint(&mut bev, [-2.0, -2.0], [2.0, 2.0], Cell::Free);
    // A wall on the east side: no frontier there, since it touches an obstacle.
    paint(&mut bev, [1.98, -2.1], [2.1, 2.1], Cell::Occupied);
    let mut s = FrontierScratch::default();
    let fs = extract(&bev, [0.0, 0.0], &mut s);
    assert!(!fs.is_empty());
    let total: u32 = fs.iter().map(|f| f.cells).sum();
    assert!(total > 150, "{total}");
    for f in &fs {
        assert_eq!(f.kind, FrontierKind::Within);
        let [x, y] = f.centre;
        let on_edge = (x.abs() - 2.0).abs() < 0.1 || (y.abs() - 2.0).abs() < 0.1;
        assert!(on_edge && x < 1.9, "{f:?}");
    }
    // Deterministic: the same map gives the same frontiers.
    assert_eq!(extract(&bev, [0.0, 0.0], &mut s), fs);
}

#[test]
fn frontiers_out_of_reach_and_slivers_are_dropped() {
    let mut bev = bev();
    // The robot's room is closed by walls; a second, unreachable free patch has a
    // boundary with the unknown.
    paint(&mut bev, [-1.0, -1.0], [1.0, 1.0], Cell::Free);
    for (min, max) in [
        ([-1.1, -1.1], [1.1, -0.98]),
        ([-1.1, 0.98], [1.1, 1.1]),
        ([-1.1, -1.1], [-0.98, 1.1]),
        ([0.98, -1.1], [1.1, 1.1]),
    ] {
        paint(&mut bev, min, max, Cell::Occupied);
    }
    paint(&mut bev, [4.0, 4.0], [5.0, 5.0], Cell::Free);
    let mut s = FrontierScratch::default();
    assert!(extract(&bev, [0.0, 0.0], &mut s).is_empty());
    assert!(!extract(&bev, [4.5, 4.5], &mut s).is_empty());
    // A patch of 2 x 2 cells is a sliver, not a frontier.
    let mut tiny = self::bev();
    paint(&mut tiny, [0.0, 0.0], [0.1, 0.1], Cell::Free);
    assert!(extract(&tiny, [0.0, 0.0], &mut s).is_empty());
}
