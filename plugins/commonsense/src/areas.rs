//! Functional-area prototypes (paper Fig. 3): for each function, what it is for and the
//! containers and objects typical of it. The embedded backend assigns containers to the
//! prototype they resemble most; the LLM prompts list the same labels.

use crate::types::AreaFunction;

pub struct Prototype {
    pub function: AreaFunction,
    /// What the area is for, as a phrase (embedded, and shown to the LLM).
    pub purpose: &'static str,
    pub containers: &'static [&'static str],
    pub objects: &'static [&'static str],
}

pub const PROTOTYPES: &[Prototype] = &[
    Prototype {
        function: AreaFunction::FoodStorage,
        purpose: "storing food and drinks",
        containers: &[
            "fridge",
            "refrigerator",
            "freezer",
            "pantry shelf",
            "kitchen cabinet",
        ],
        objects: &["milk", "cereal", "canned food", "fruit", "eggs", "juice"],
    },
    Prototype {
        function: AreaFunction::Cooking,
        purpose: "preparing and cooking meals",
        containers: &[
            "stove",
            "oven",
            "microwave",
            "counter top",
            "cooktop",
            "toaster",
            "coffee machine",
            "kitchen sink",
            "dishwasher",
        ],
        objects: &["pan", "pot", "spatula", "knife", "cutting board", "kettle"],
    },
    Prototype {
        function: AreaFunction::Dining,
        purpose: "eating meals at a table",
        containers: &["dining table", "dining chair", "sideboard"],
        objects: &["plate", "bowl", "cup", "fork", "napkin", "glass"],
    },
    Prototype {
        function: AreaFunction::Relaxation,
        purpose: "relaxing and watching television",
        containers: &["sofa", "armchair", "coffee table", "tv stand", "television"],
        objects: &["remote control", "magazine", "cushion", "newspaper"],
    },
    Prototype {
        function: AreaFunction::Sleeping,
        purpose: "sleeping and dressing",
        containers: &["bed", "nightstand", "dresser", "wardrobe"],
        objects: &["pillow", "alarm clock", "blanket", "clothes"],
    },
    Prototype {
        function: AreaFunction::Work,
        purpose: "working and studying at a desk",
        containers: &["desk", "office chair", "bookshelf", "filing cabinet"],
        objects: &["laptop", "pen", "notebook", "keyboard", "book"],
    },
    Prototype {
        function: AreaFunction::Hygiene,
        purpose: "washing and personal hygiene",
        containers: &[
            "toilet",
            "bathroom sink",
            "bathtub",
            "shower",
            "bathroom cabinet",
            "towel rack",
        ],
        objects: &["toothbrush", "soap", "shampoo", "towel", "toilet paper"],
    },
    Prototype {
        function: AreaFunction::Laundry,
        purpose: "washing and drying clothes",
        containers: &[
            "washing machine",
            "dryer",
            "laundry hamper",
            "ironing board",
        ],
        objects: &["detergent", "dirty clothes", "iron"],
    },
    Prototype {
        function: AreaFunction::Storage,
        purpose: "storing household items",
        containers: &[
            "shelf",
            "closet",
            "cabinet",
            "chest",
            "drawer",
            "storage box",
        ],
        objects: &["tools", "boxes", "spare light bulbs", "cleaning supplies"],
    },
    Prototype {
        function: AreaFunction::Play,
        purpose: "children playing with toys",
        containers: &["toy chest", "play table", "piano"],
        objects: &["toy", "board game", "ball", "puzzle"],
    },
];

/// The prototype of a function (`Other` has none).
pub fn prototype(f: AreaFunction) -> Option<&'static Prototype> {
    PROTOTYPES.iter().find(|p| p.function == f)
}

/// What an area with this function is for, as a phrase.
pub fn purpose(f: AreaFunction) -> &'static str {
    prototype(f).map_or("miscellaneous use", |p| p.purpose)
}
