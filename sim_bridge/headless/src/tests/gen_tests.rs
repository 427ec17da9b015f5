use cmar_node::Params;

use crate::gen::{generate, unreachable};
use crate::placement::{receptacle_type, PlacementModel};
use crate::scene::{ObjectKind, Placement, Scene};

fn model() -> PlacementModel {
    match PlacementModel::procthor() {
        Ok(m) => m,
        Err(e) => panic!("{e}"),
    }
}

fn house(seed: u64) -> Scene {
    match generate(seed, &model(), &Params::default().fetch) {
        Ok(s) => s,
        Err(e) => panic!("{e}"),
    }
}

#[test]
fn the_generator_is_deterministic_for_a_seed() {
    let a = house(7);
    let b = house(7);
    assert_eq!(a, b);
    assert_eq!(a.to_json(), b.to_json());
    let c = house(8);
    assert_ne!(
        a.to_json(),
        c.to_json(),
        "different seeds, different houses"
    );
}

/// Two rooms meet on an edge with no wall on it (an open layout).
fn open_neighbours(s: &Scene, a: &str, b: &str) -> bool {
    let (Some(ra), Some(rb)) = (
        s.rooms.iter().find(|r| r.room_type == a),
        s.rooms.iter().find(|r| r.room_type == b),
    ) else {
        return false;
    };
    // Midpoints of ra's edges that lie on rb's boundary and on no wall.
    let n = ra.polygon.len();
    (0..n).any(|i| {
        let (p, q) = (ra.polygon[i], ra.polygon[(i + 1) % n]);
        let m = [0.5 * (p[0] + q[0]), 0.5 * (p[1] + q[1])];
        let on_b = (0..rb.polygon.len()).any(|j| {
            let (u, v) = (rb.polygon[j], rb.polygon[(j + 1) % rb.polygon.len()]);
            crate::geom2::segment_distance(m, u, v) < 1e-6
        });
        let walled = s
            .walls
            .iter()
            .any(|w| crate::geom2::segment_distance(m, w.from, w.to) < 0.06);
        on_b && !walled
    })
}

#[test]
fn generated_houses_are_connected_furnished_and_realistic() {
    let fetch = Params::default().fetch;
    let mut room_counts = Vec::new();
    let mut open_layouts = 0;
    let mut walled_doors = 0;
    let mut container_types = std::collections::BTreeSet::new();
    for seed in 0..12 {
        let s = house(seed);
        assert!(
            (4..=10).contains(&s.rooms.len()),
            "seed {seed}: {} rooms",
            s.rooms.len()
        );
        room_counts.push(s.rooms.len());
        assert_eq!(
            unreachable(&s, &fetch),
            Vec::new(),
            "seed {seed}: everything reachable"
        );
        for r in &s.rooms {
            let area = crate::geom2::polygon_area(&r.polygon).abs();
            assert!(
                (5.0..=70.0).contains(&area),
                "seed {seed}: {} is {area:.1} m²",
                r.id
            );
        }
        if open_neighbours(&s, "kitchen", "living_room")
            || open_neighbours(&s, "dining_room", "living_room")
        {
            open_layouts += 1;
        }
        walled_doors += s.doors.len();
        for o in s.objects.iter().filter(|o| o.is_articulated()) {
            container_types.insert(o.category.clone());
        }
        // Every movable sits inside or on a real receptacle of the world model.
        let movables: Vec<_> = s
            .objects
            .iter()
            .filter(|o| o.kind == ObjectKind::Movable)
            .collect();
        assert!(
            movables.len() >= 10,
            "seed {seed}: only {} movables",
            movables.len()
        );
        for m in movables {
            let p = m.parent.as_deref().and_then(|p| s.object_index(p));
            let Some(p) = p else {
                panic!("seed {seed}: {} has no receptacle", m.id)
            };
            let host = &s.objects[p];
            assert!(
                receptacle_type(&host.category).is_some(),
                "{} on {}",
                m.id,
                host.category
            );
            if m.relation == Some(Placement::Inside) {
                assert!(host.is_articulated());
            }
        }
    }
    assert!(
        open_layouts >= 6,
        "open layouts in {open_layouts} of 12 houses"
    );
    assert!(
        walled_doors >= 12 * 2,
        "door-separated rooms: {walled_doors} doors"
    );
    assert!(
        room_counts.iter().min() < room_counts.iter().max(),
        "{room_counts:?}"
    );
    for c in [
        "fridge",
        "kitchen_cabinet",
        "tv_stand",
        "wardrobe",
        "dresser",
        "nightstand",
        "desk",
        "bathroom_cabinet",
    ] {
        assert!(
            container_types.contains(c),
            "no {c} in 12 houses: {container_types:?}"
        );
    }
}

#[test]
fn the_placement_model_follows_procthor_tables() {
    let m = model();
    // Fridges hold food, not books: straight from receptacles.json.
    assert!(m.weight("Egg", "Fridge", "kitchen") > 0.0);
    assert_eq!(m.weight("Book", "Fridge", "kitchen"), 0.0);
    // Room annotations: no laptops in ProcTHOR kitchens, some in bedrooms.
    assert_eq!(m.weight("Laptop", "Desk", "kitchen"), 0.0);
    assert!(m.weight("Laptop", "Desk", "bedroom") > 0.0);
    assert!(m.movable_types().iter().any(|t| t == "Mug"));
    assert!(!m.movable_types().iter().any(|t| t == "Fridge"));
    assert_eq!(crate::placement::category_of("CellPhone"), "cell_phone");
    assert_eq!(crate::placement::category_of("TVStand"), "tv_stand");
    assert_eq!(crate::placement::category_of("CD"), "cd");
}
