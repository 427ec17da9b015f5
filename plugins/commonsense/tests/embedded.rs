//! The embedded backend: MiniLM golden values (REFERENCE §5), the weight checks, and the
//! answers to (a)–(f) on names from real scenes.

mod common;

use std::time::Instant;

use cmar_commonsense::{
    AreaFunction, Candidate, CandidateKind, CommonsenseError, ContainerInfo, MiniLm, ObjectRef,
    ObjectRole, Reasoner,
};

macro_rules! embedded_or_skip {
    () => {
        match common::embedded() {
            Some(r) => r,
            None => return,
        }
    };
}

#[test]
fn golden_cosines_match_the_reference_within_a_hundredth() {
    let r = embedded_or_skip!();
    let e = r.embeddings();
    for (a, b, want) in [
        ("kitchen cabinet", "mug", 0.351),
        ("bathroom cabinet", "mug", 0.282),
        ("bookshelf", "mug", 0.218),
        ("bathroom cabinet", "toothbrush", 0.349),
    ] {
        let got = e.cos(a, b).unwrap();
        assert!(
            (got - want).abs() <= 0.01,
            "cos({a}, {b}) = {got:.4}, want {want}"
        );
    }
    let mug = e.get("mug").unwrap();
    assert_eq!(mug.len(), 384);
    for (got, want) in mug.iter().zip([-0.0611, 0.0892, -0.0223, 0.0776]) {
        assert!(
            (f64::from(*got) - want).abs() <= 0.01,
            "mug[..4] = {:?}",
            &mug[..4]
        );
    }
    let norm: f32 = mug.iter().map(|x| x * x).sum::<f32>().sqrt();
    assert!((norm - 1.0).abs() < 1e-4, "{norm}");
}

#[test]
fn embeddings_are_cached_and_deterministic() {
    let r = embedded_or_skip!();
    let e = r.embeddings();
    let a = e.embed_uncached("a phrase never embedded before").unwrap();
    let b = e.embed_uncached("a phrase never embedded before").unwrap();
    assert_eq!(a, b);
    let first = e.get("pantry shelf for the cat food").unwrap();
    let t = Instant::now();
    let again = e.get("pantry shelf for the cat food").unwrap();
    assert!(
        t.elapsed().as_micros() < 1000,
        "cached lookup took {:?}",
        t.elapsed()
    );
    assert!(std::sync::Arc::ptr_eq(&first, &again));
}

#[test]
fn missing_or_corrupt_weights_say_how_to_fetch_them() {
    let dir = std::env::temp_dir().join(format!("cmar-minilm-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let err = MiniLm::load(&dir.join("nowhere")).err().unwrap();
    assert!(
        matches!(err, CommonsenseError::ModelMissing { .. }),
        "{err}"
    );
    assert!(err.to_string().contains("bash scripts/setup.sh"), "{err}");
    std::fs::write(dir.join("model.safetensors"), b"not the weights").unwrap();
    let err = MiniLm::load(&dir).err().unwrap();
    assert!(
        matches!(err, CommonsenseError::ModelCorrupt { .. }),
        "{err}"
    );
    assert!(err.to_string().contains("bash scripts/setup.sh"), "{err}");
    assert!(err.to_string().contains("53aa5117"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn one_ranking_function_orders_containers_rooms_areas_and_frontiers() {
    let r = embedded_or_skip!();
    // Containers: human placements put a mug in the kitchen, a toothbrush in the bathroom.
    let cabinets = [
        Candidate::new("k", CandidateKind::Container, "kitchen cabinet"),
        Candidate::new("b", CandidateKind::Container, "bathroom cabinet"),
        Candidate::new("s", CandidateKind::Container, "Bed"),
    ];
    assert_eq!(r.rank("Mug", &cabinets).unwrap().ids()[0], "k");
    assert_eq!(r.rank("toothbrush", &cabinets).unwrap().ids()[0], "b");
    // Rooms.
    let rooms = [
        Candidate::new("r1", CandidateKind::Room, "Bedroom"),
        Candidate::new("r2", CandidateKind::Room, "Kitchen"),
        Candidate::new("r3", CandidateKind::Room, "Bathroom"),
    ];
    assert_eq!(r.rank("apple", &rooms).unwrap().ids()[0], "r2");
    assert_eq!(r.rank("pillow", &rooms).unwrap().ids()[0], "r1");
    // Areas, by function and members.
    let areas = [
        Candidate::new("a1", CandidateKind::Area, "hygiene")
            .in_room("Bathroom")
            .with_containers(["Toilet", "SinkBasin"]),
        Candidate::new("a2", CandidateKind::Area, "food_storage")
            .in_room("Kitchen")
            .with_containers(["Fridge", "CounterTop"]),
    ];
    let ranked = r.rank("apple", &areas).unwrap();
    assert_eq!(ranked.ids(), ["a2", "a1"]);
    assert!(ranked.ranked.iter().all(|s| (0.0..=1.0).contains(&s.p)));
    // Frontiers: into a kitchen beats into the unknown for an apple.
    let frontiers = [
        Candidate::new("f1", CandidateKind::Frontier, ""),
        Candidate::new("f2", CandidateKind::Frontier, "").in_room("Kitchen"),
    ];
    assert_eq!(r.rank("apple", &frontiers).unwrap().ids()[0], "f2");
    // Carried objects raise a container: a shelf holding cups for a mug.
    let shelves = [
        Candidate::new("s1", CandidateKind::Container, "shelf").with_objects(["book"]),
        Candidate::new("s2", CandidateKind::Container, "shelf").with_objects(["cup", "plate"]),
    ];
    assert_eq!(r.rank("mug", &shelves).unwrap().ids()[0], "s2");
    // Deterministic.
    assert_eq!(r.rank("apple", &areas).unwrap(), ranked);
}

#[test]
fn classifies_scene_names_into_containers_and_movables() {
    let r = embedded_or_skip!();
    let names: Vec<String> = [
        "CounterTop",
        "Fridge",
        "bottom_cabinet",
        "Dresser",
        "Mug",
        "Apple",
        "RemoteControl",
        "Toothbrush",
        "Wardrobe",
        "Spatula",
    ]
    .map(String::from)
    .to_vec();
    let classes = r.classify(&names).unwrap();
    let role = |n: &str| classes.iter().find(|c| c.name == n).unwrap().role;
    for c in [
        "CounterTop",
        "Fridge",
        "bottom_cabinet",
        "Dresser",
        "Wardrobe",
    ] {
        assert_eq!(role(c), ObjectRole::Container, "{c}");
    }
    for m in ["Mug", "Apple", "RemoteControl", "Toothbrush", "Spatula"] {
        assert_eq!(role(m), ObjectRole::Movable, "{m}");
    }
}

#[test]
fn partitions_containers_into_functional_areas() {
    let r = embedded_or_skip!();
    let c = |id: &str, name: &str, x: f64, y: f64, carried: &[&str]| ContainerInfo {
        id: id.into(),
        name: name.into(),
        position: [x, y],
        carried: carried.iter().map(|s| s.to_string()).collect(),
    };
    let containers = [
        c("c1", "Fridge", 0.0, 0.0, &[]),
        c("c2", "StoveBurner", 1.0, 0.0, &["Pan"]),
        c("c3", "Microwave", 1.5, 0.5, &[]),
        c("c4", "Sofa", 6.0, 4.0, &["RemoteControl"]),
        c("c5", "CoffeeTable", 6.5, 3.0, &["Book"]),
        c("c6", "Toilet", 20.0, 20.0, &[]),
    ];
    let areas = r.partition_areas("LivingRoom", &containers).unwrap();
    let area_of = |id: &str| {
        areas
            .iter()
            .find(|a| a.containers.iter().any(|c| c == id))
            .unwrap()
    };
    assert_eq!(area_of("c1").function, AreaFunction::FoodStorage);
    assert_eq!(area_of("c2").function, AreaFunction::Cooking);
    assert_eq!(area_of("c2").containers, ["c2", "c3"]);
    assert_eq!(area_of("c4").function, AreaFunction::Relaxation);
    assert_eq!(area_of("c4").containers, ["c4", "c5"]);
    assert_eq!(area_of("c6").function, AreaFunction::Hygiene);
    assert!(
        area_of("c4").reason.contains("relaxing"),
        "{}",
        area_of("c4").reason
    );
    let total: usize = areas.iter().map(|a| a.containers.len()).sum();
    assert_eq!(total, containers.len());
}

#[test]
fn labels_rooms_and_relocates_and_reads_instructions() {
    let r = embedded_or_skip!();
    let labels: Vec<String> = ["Kitchen", "LivingRoom", "Bedroom", "Bathroom"]
        .map(String::from)
        .to_vec();
    let room = |objs: &[&str]| {
        r.label_room(
            &objs.iter().map(|s| s.to_string()).collect::<Vec<_>>(),
            &labels,
        )
        .unwrap()
    };
    assert_eq!(room(&["Bed", "Pillow", "AlarmClock"]).label, "Bedroom");
    assert_eq!(room(&["Toilet", "Towel", "SoapBar"]).label, "Bathroom");
    let k = room(&["Fridge", "StoveBurner", "Pan", "Apple"]);
    assert_eq!(k.label, "Kitchen");
    assert!(k.p > 0.25 && k.p <= 1.0, "{k:?}");
    assert_eq!(
        room(&["Sofa", "RemoteControl", "Television"]).label,
        "LivingRoom"
    );

    // (d) the remote left the coffee table: the sofa (same use) before the bathtub.
    let places = [
        Candidate::new("coffee", CandidateKind::Container, "CoffeeTable").in_room("LivingRoom"),
        Candidate::new("tub", CandidateKind::Container, "Bathtub").in_room("Bathroom"),
        Candidate::new("sofa", CandidateKind::Container, "Sofa").in_room("LivingRoom"),
    ];
    let moved = r
        .relocate("RemoteControl", Some("coffee"), &places)
        .unwrap();
    assert_eq!(moved.ids(), ["sofa", "tub", "coffee"]);
    assert_eq!(moved.p_of("coffee"), Some(0.0));

    // (f) "I am thirsty": drinks yes, tools and toothbrushes no.
    let objs: Vec<ObjectRef> = [
        ("o1", "WaterBottle"),
        ("o2", "Hammer"),
        ("o3", "sparkling_water"),
        ("o4", "Toothbrush"),
    ]
    .map(|(id, name)| ObjectRef {
        id: id.into(),
        name: name.into(),
    })
    .to_vec();
    let m = r.satisfies("I am thirsty, find me a drink", &objs).unwrap();
    let yes: Vec<&str> = m
        .iter()
        .filter(|s| s.satisfies)
        .map(|s| s.id.as_str())
        .collect();
    assert_eq!(yes, ["o1", "o3"], "{m:?}");
}

#[test]
fn instructions_are_grounded_to_movables_only() {
    let r = embedded_or_skip!();
    let names = [
        "milk",
        "water_bottle",
        "cereal",
        "bread",
        "apple",
        "egg",
        "fridge",
        "microwave",
        "counter",
        "sofa",
        "book",
        "toothbrush",
        "sock",
        "remote",
        "spoon",
        "plate",
        "tv",
        "tv_stand",
    ];
    let objs: Vec<ObjectRef> = names
        .iter()
        .map(|n| ObjectRef {
            id: n.to_string(),
            name: n.to_string(),
        })
        .collect();
    let yes = |instruction: &str| -> Vec<String> {
        let m = r.satisfies(instruction, &objs).unwrap();
        eprintln!("{instruction}: {m:?}");
        m.into_iter()
            .filter(|s| s.satisfies)
            .map(|s| s.id)
            .collect()
    };
    let drink = yes("I am thirsty, find me a drink");
    for want in ["milk", "water_bottle"] {
        assert!(drink.contains(&want.to_string()), "drink: {drink:?}");
    }
    let food = yes("I am hungry, find me some food");
    // Not "apple": MiniLM reads it as the brand (electronics 0.55, food 0.48).
    for want in ["cereal", "bread", "egg"] {
        assert!(food.contains(&want.to_string()), "food: {food:?}");
    }
    let read = yes("I want to read something");
    assert_eq!(read, ["book"]);
    let never = [
        "fridge",
        "microwave",
        "counter",
        "sofa",
        "sock",
        "toothbrush",
        "spoon",
        "plate",
        "tv",
    ];
    for never in never {
        assert!(!drink.contains(&never.to_string()), "drink: {drink:?}");
        assert!(!food.contains(&never.to_string()), "food: {food:?}");
    }
}

#[test]
fn a_batch_embeds_each_phrase_as_alone() {
    let r = embedded_or_skip!();
    let e = r.embeddings();
    let texts = [
        "mug",
        "kitchen cabinet",
        "a very long phrase about a bedside table lamp",
    ];
    let batch = e.embed_batch_uncached(&texts).unwrap();
    for (t, b) in texts.iter().zip(&batch) {
        let single = e.embed_uncached(t).unwrap();
        let cos = cmar_commonsense::embed::cosine(&single, b);
        assert!(cos > 0.9999, "{t}: cosine {cos} between batched and single");
    }
    e.prefetch(&texts).unwrap();
    assert!(e.cached() >= texts.len());
}
