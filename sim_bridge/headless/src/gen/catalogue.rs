//! What furniture each room type gets: a catalogue of pieces with realistic sizes
//! (containers with doors or drawers, open receptacles, fixtures), where each stands
//! (against a wall or free in the middle) and how many a room has. `furnish` decides
//! where they go.

use crate::scene::{Articulation, ObjectKind};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Spot {
    Wall,
    Middle,
}

/// One kind of piece: sizes are depth (local x, away from the wall), width, height.
#[derive(Debug, Clone, Copy)]
pub(super) struct Piece {
    pub(super) category: &'static str,
    pub(super) kind: ObjectKind,
    pub(super) articulation: Articulation,
    pub(super) depth: f64,
    pub(super) width: (f64, f64),
    pub(super) height: f64,
    pub(super) spot: Spot,
    /// How many: `min..=max`, each beyond `min` with probability `p`.
    pub(super) min: usize,
    pub(super) max: usize,
    pub(super) p: f64,
}

const fn piece(
    category: &'static str,
    kind: ObjectKind,
    articulation: Articulation,
    size: (f64, (f64, f64), f64),
    spot: Spot,
    count: (usize, usize, f64),
) -> Piece {
    Piece {
        category,
        kind,
        articulation,
        depth: size.0,
        width: size.1,
        height: size.2,
        spot,
        min: count.0,
        max: count.1,
        p: count.2,
    }
}

use Articulation::{None as Fixed, Prismatic, Revolute};
use ObjectKind::{Container, Fixture};
use Spot::{Middle, Wall};

const KITCHEN: &[Piece] = &[
    piece(
        "fridge",
        Container,
        Revolute,
        (0.75, (0.7, 0.9), 1.8),
        Wall,
        (1, 1, 0.0),
    ),
    piece(
        "kitchen_cabinet",
        Container,
        Revolute,
        (0.6, (0.8, 1.2), 0.9),
        Wall,
        (2, 4, 0.7),
    ),
    piece(
        "kitchen_cabinet",
        Container,
        Prismatic,
        (0.6, (0.6, 0.9), 0.9),
        Wall,
        (1, 2, 0.5),
    ),
    piece(
        "sink",
        Fixture,
        Fixed,
        (0.6, (0.8, 1.0), 0.9),
        Wall,
        (1, 1, 0.0),
    ),
    piece(
        "shelving_unit",
        Fixture,
        Fixed,
        (0.35, (0.8, 1.0), 1.6),
        Wall,
        (0, 1, 0.3),
    ),
];
const DINING: &[Piece] = &[
    piece(
        "dining_table",
        Fixture,
        Fixed,
        (0.9, (1.4, 1.8), 0.75),
        Middle,
        (1, 1, 0.0),
    ),
    piece(
        "sideboard",
        Container,
        Revolute,
        (0.45, (1.2, 1.6), 0.85),
        Wall,
        (0, 1, 0.85),
    ),
    piece(
        "shelving_unit",
        Fixture,
        Fixed,
        (0.35, (0.8, 1.0), 1.6),
        Wall,
        (0, 1, 0.4),
    ),
];
const LIVING: &[Piece] = &[
    piece(
        "sofa",
        Fixture,
        Fixed,
        (0.9, (1.8, 2.2), 0.8),
        Wall,
        (1, 1, 0.0),
    ),
    piece(
        "tv_stand",
        Container,
        Prismatic,
        (0.45, (1.4, 1.8), 0.5),
        Wall,
        (1, 1, 0.0),
    ),
    piece(
        "coffee_table",
        Fixture,
        Fixed,
        (0.6, (1.0, 1.2), 0.45),
        Middle,
        (1, 1, 0.0),
    ),
    piece(
        "shelving_unit",
        Fixture,
        Fixed,
        (0.35, (0.8, 1.2), 1.8),
        Wall,
        (0, 1, 0.6),
    ),
    piece(
        "side_table",
        Container,
        Prismatic,
        (0.45, (0.45, 0.5), 0.55),
        Wall,
        (0, 2, 0.5),
    ),
    piece(
        "arm_chair",
        Fixture,
        Fixed,
        (0.8, (0.8, 0.85), 0.85),
        Wall,
        (0, 1, 0.4),
    ),
];
const BEDROOM: &[Piece] = &[
    piece(
        "bed",
        Fixture,
        Fixed,
        (2.05, (1.4, 1.8), 0.55),
        Wall,
        (1, 1, 0.0),
    ),
    piece(
        "wardrobe",
        Container,
        Revolute,
        (0.6, (1.2, 1.8), 2.0),
        Wall,
        (0, 1, 0.85),
    ),
    piece(
        "dresser",
        Container,
        Prismatic,
        (0.5, (1.0, 1.4), 0.9),
        Wall,
        (0, 1, 0.75),
    ),
    piece(
        "desk",
        Container,
        Prismatic,
        (0.65, (1.1, 1.3), 0.75),
        Wall,
        (0, 1, 0.3),
    ),
];
const BATHROOM: &[Piece] = &[
    piece(
        "toilet",
        Fixture,
        Fixed,
        (0.7, (0.4, 0.45), 0.4),
        Wall,
        (1, 1, 0.0),
    ),
    piece(
        "sink",
        Fixture,
        Fixed,
        (0.5, (0.6, 0.8), 0.85),
        Wall,
        (1, 1, 0.0),
    ),
    piece(
        "bathtub",
        Fixture,
        Fixed,
        (0.75, (1.6, 1.7), 0.55),
        Wall,
        (0, 1, 0.5),
    ),
];
const OFFICE: &[Piece] = &[
    piece(
        "desk",
        Container,
        Prismatic,
        (0.7, (1.2, 1.6), 0.75),
        Wall,
        (1, 1, 0.0),
    ),
    piece(
        "bookshelf",
        Fixture,
        Fixed,
        (0.35, (0.9, 1.1), 1.8),
        Wall,
        (1, 2, 0.6),
    ),
    piece(
        "filing_cabinet",
        Container,
        Prismatic,
        (0.6, (0.45, 0.5), 0.7),
        Wall,
        (0, 1, 0.7),
    ),
    piece(
        "arm_chair",
        Fixture,
        Fixed,
        (0.8, (0.8, 0.85), 0.85),
        Wall,
        (0, 1, 0.3),
    ),
];
pub(super) const NIGHTSTAND: Piece = piece(
    "nightstand",
    Container,
    Prismatic,
    (0.45, (0.45, 0.5), 0.55),
    Wall,
    (1, 2, 0.6),
);

pub(super) fn catalogue(room_type: &str) -> &'static [Piece] {
    match room_type {
        "kitchen" => KITCHEN,
        "dining_room" => DINING,
        "living_room" => LIVING,
        "bedroom" => BEDROOM,
        "bathroom" => BATHROOM,
        "office" => OFFICE,
        _ => &[],
    }
}
