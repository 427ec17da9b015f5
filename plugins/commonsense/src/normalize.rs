//! Name normalisation: scene categories (`CounterTop`, `GarbageCan`, `bottom_cabinet`,
//! `kitchen cabinet`, `Mug|surface|3|12`) become lower-case phrases, and phrases meet the
//! placement table's room, receptacle and object names.

/// `CounterTop` → `counter top`, `bottom_cabinet` → `bottom cabinet`,
/// `Mug|surface|3|12` → `mug`, `Chair_2` → `chair`.
pub fn phrase(name: &str) -> String {
    // ProcTHOR ids carry the type before the first `|`.
    let name = name.split('|').next().unwrap_or(name);
    let mut out = String::with_capacity(name.len() + 4);
    let mut prev: Option<char> = None;
    for c in name.chars() {
        let sep = matches!(c, '_' | '-' | ' ' | '.' | '/');
        if sep {
            out.push(' ');
        } else {
            // A capital after a lower-case letter or digit starts a word (CamelCase).
            if c.is_uppercase() && prev.is_some_and(|p| p.is_lowercase() || p.is_ascii_digit()) {
                out.push(' ');
            }
            out.extend(c.to_lowercase());
        }
        prev = Some(c);
    }
    let words: Vec<&str> = out
        .split_whitespace()
        .filter(|w| !w.chars().all(|c| c.is_ascii_digit()))
        .collect();
    words.join(" ")
}

/// The table spelling of a phrase: `counter top` → `counter_top`.
pub fn table_key(phrase: &str) -> String {
    phrase.replace(' ', "_")
}

/// Room names of the table and their common aliases (ProcTHOR room types included).
const ROOMS: &[(&str, &str)] = &[
    ("bathroom", "bathroom"),
    ("bath room", "bathroom"),
    ("toilet room", "bathroom"),
    ("restroom", "bathroom"),
    ("bedroom", "bedroom"),
    ("bed room", "bedroom"),
    ("childs room", "childs_room"),
    ("child room", "childs_room"),
    ("kids room", "childs_room"),
    ("nursery", "childs_room"),
    ("closet", "closet"),
    ("corridor", "corridor"),
    ("hallway", "corridor"),
    ("hall", "corridor"),
    ("dining room", "dining_room"),
    ("exercise room", "exercise_room"),
    ("gym", "exercise_room"),
    ("garage", "garage"),
    ("home office", "home_office"),
    ("office", "home_office"),
    ("study", "home_office"),
    ("kitchen", "kitchen"),
    ("living room", "living_room"),
    ("lounge", "living_room"),
    ("lobby", "lobby"),
    ("entrance", "lobby"),
    ("pantry room", "pantry_room"),
    ("pantry", "pantry_room"),
    ("playroom", "playroom"),
    ("play room", "playroom"),
    ("storage room", "storage_room"),
    ("television room", "television_room"),
    ("tv room", "television_room"),
    ("utility room", "utility_room"),
    ("laundry room", "utility_room"),
];

/// Scene receptacle phrases → table receptacles. A phrase may mean several
/// (a `cabinet` is a bottom or a top cabinet).
const RECEPTACLES: &[(&str, &[&str])] = &[
    ("counter top", &["counter"]),
    ("countertop", &["counter"]),
    ("counter", &["counter"]),
    ("kitchen island", &["counter"]),
    ("island", &["counter"]),
    ("cabinet", &["bottom_cabinet", "top_cabinet"]),
    ("cupboard", &["bottom_cabinet", "top_cabinet"]),
    ("bottom cabinet", &["bottom_cabinet"]),
    ("base cabinet", &["bottom_cabinet"]),
    ("top cabinet", &["top_cabinet"]),
    ("wall cabinet", &["top_cabinet"]),
    ("upper cabinet", &["top_cabinet"]),
    ("tv stand", &["bottom_cabinet"]),
    ("tvstand", &["bottom_cabinet"]),
    ("sideboard", &["bottom_cabinet"]),
    ("drawer", &["chest", "bottom_cabinet"]),
    ("dresser", &["chest"]),
    ("chest of drawers", &["chest"]),
    ("chest", &["chest"]),
    ("night stand", &["console_table"]),
    ("nightstand", &["console_table"]),
    ("side table", &["console_table"]),
    ("console table", &["console_table"]),
    ("fridge", &["fridge"]),
    ("refrigerator", &["fridge"]),
    ("sofa", &["sofa"]),
    ("couch", &["sofa"]),
    ("arm chair", &["sofa_chair"]),
    ("armchair", &["sofa_chair"]),
    ("sofa chair", &["sofa_chair"]),
    ("chair", &["chair"]),
    ("office chair", &["office_chair"]),
    ("desk chair", &["office_chair"]),
    ("stool", &["stool"]),
    ("table", &["table"]),
    ("dining table", &["table"]),
    ("desk", &["table"]),
    ("coffee table", &["coffee_table"]),
    ("shelf", &["shelf"]),
    ("shelves", &["shelf"]),
    ("shelving unit", &["shelf"]),
    ("bookshelf", &["shelf"]),
    ("book shelf", &["shelf"]),
    ("bookcase", &["shelf"]),
    ("bed", &["bed"]),
    ("toilet", &["toilet"]),
    ("sink", &["sink"]),
    ("sink basin", &["sink"]),
    ("bathtub", &["bathtub"]),
    ("bathtub basin", &["bathtub"]),
    ("bath tub", &["bathtub"]),
    ("bath", &["bathtub"]),
    ("microwave", &["microwave"]),
    ("oven", &["oven"]),
    ("stove", &["stove"]),
    ("stove burner", &["stove"]),
    ("cooktop", &["cooktop"]),
    ("dishwasher", &["dishwasher"]),
    ("coffee machine", &["coffee_machine"]),
    ("washing machine", &["washer"]),
    ("washer", &["washer"]),
    ("dryer", &["dryer"]),
    ("clothes dryer", &["dryer"]),
    ("laundry hamper", &["basket"]),
    ("hamper", &["basket"]),
    ("basket", &["basket"]),
    ("carpet", &["carpet"]),
    ("rug", &["carpet"]),
    ("floor", &["carpet"]),
    ("piano", &["piano"]),
    ("treadmill", &["treadmill"]),
    ("loudspeaker", &["loudspeaker"]),
    ("speaker system", &["speaker_system"]),
];

/// Scene object phrases → table objects where the spellings differ.
const OBJECTS: &[(&str, &str)] = &[
    ("garbage can", "waste_basket"),
    ("trash can", "waste_basket"),
    ("waste bin", "waste_basket"),
    ("bin", "waste_basket"),
    ("remote", "remote_control"),
    ("tv remote", "remote_control"),
    ("coffee maker", "coffeemaker"),
    ("frying pan", "pan"),
    ("pot", "dutch_oven"),
    ("bottle", "water_bottle"),
    ("toothbrush", "toothbrush_pack"),
    ("soap bar", "soap_dish"),
    ("spray bottle", "bleach_cleanser"),
    ("teddy bear", "stuffed_toy"),
    ("basketball", "toy_basketball"),
    ("dish sponge", "sponge"),
    ("pillow", "pillow"),
    ("house plant", "plant"),
    ("houseplant", "plant"),
];

/// A room phrase → the table's room, e.g. `LivingRoom` → `living_room`.
pub fn room(name: &str) -> Option<&'static str> {
    let p = phrase(name);
    ROOMS.iter().find(|(alias, _)| *alias == p).map(|(_, r)| *r)
}

/// A receptacle as the table knows it: the room its name states, if any
/// (`kitchen cabinet`), and the table receptacles it may be.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ReceptacleName {
    pub room: Option<&'static str>,
    pub receptacles: Vec<&'static str>,
}

/// Resolves a scene receptacle name against the table's receptacles, stripping a room
/// prefix (`kitchen cabinet` → room kitchen, bottom/top cabinet). `known` lists the table's
/// receptacle keys: a name already spelled as one (`bottom_cabinet`) resolves to itself.
pub fn receptacle(name: &str, known: &[&'static str]) -> Option<ReceptacleName> {
    let p = phrase(name);
    let lookup = |s: &str| -> Option<Vec<&'static str>> {
        if let Some((_, r)) = RECEPTACLES.iter().find(|(alias, _)| *alias == s) {
            return Some(r.to_vec());
        }
        let key = table_key(s);
        known
            .iter()
            .find(|k| **k == key)
            .map(|k| vec![*k])
            .or_else(|| {
                s.strip_suffix('s').and_then(|single| {
                    RECEPTACLES
                        .iter()
                        .find(|(alias, _)| *alias == single)
                        .map(|(_, r)| r.to_vec())
                })
            })
    };
    if let Some(r) = lookup(&p) {
        return Some(ReceptacleName {
            room: None,
            receptacles: r,
        });
    }
    // Longest room prefix first: "living room shelf" before "living".
    let mut rooms: Vec<&(&str, &str)> = ROOMS.iter().collect();
    rooms.sort_by_key(|(alias, _)| std::cmp::Reverse(alias.len()));
    for (alias, table_room) in rooms {
        if let Some(rest) = p.strip_prefix(alias).and_then(|r| r.strip_prefix(' ')) {
            if let Some(r) = lookup(rest) {
                return Some(ReceptacleName {
                    room: Some(table_room),
                    receptacles: r,
                });
            }
        }
    }
    None
}

/// A scene object name → the table object key it is, if the table knows it under this
/// name, a listed alias or a singular form.
pub fn object<'a>(name: &str, known: impl Fn(&str) -> Option<&'a str>) -> Option<&'a str> {
    let p = phrase(name);
    if let Some(k) = known(&table_key(&p)) {
        return Some(k);
    }
    if let Some((_, alias)) = OBJECTS.iter().find(|(a, _)| *a == p) {
        if let Some(k) = known(alias) {
            return Some(k);
        }
    }
    for suffix in ["es", "s"] {
        if let Some(single) = p.strip_suffix(suffix) {
            if let Some(k) = known(&table_key(single)) {
                return Some(k);
            }
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    const KNOWN: &[&str] = &[
        "bottom_cabinet",
        "top_cabinet",
        "counter",
        "fridge",
        "shelf",
    ];

    #[test]
    fn scene_spellings_become_phrases() {
        assert_eq!(phrase("CounterTop"), "counter top");
        assert_eq!(phrase("GarbageCan"), "garbage can");
        assert_eq!(phrase("bottom_cabinet"), "bottom cabinet");
        assert_eq!(phrase("kitchen cabinet"), "kitchen cabinet");
        assert_eq!(phrase("Mug|surface|3|12"), "mug");
        assert_eq!(phrase("Chair_2"), "chair");
        assert_eq!(phrase("TVStand"), "tvstand");
        assert_eq!(phrase("LivingRoom"), "living room");
    }

    #[test]
    fn receptacles_meet_the_table() {
        let r = receptacle("CounterTop", KNOWN).unwrap();
        assert_eq!((r.room, r.receptacles), (None, vec!["counter"]));
        let r = receptacle("bottom_cabinet", KNOWN).unwrap();
        assert_eq!(r.receptacles, vec!["bottom_cabinet"]);
        let r = receptacle("kitchen cabinet", KNOWN).unwrap();
        assert_eq!(r.room, Some("kitchen"));
        assert_eq!(r.receptacles, vec!["bottom_cabinet", "top_cabinet"]);
        let r = receptacle("Bathroom Shelves", KNOWN).unwrap();
        assert_eq!((r.room, r.receptacles), (Some("bathroom"), vec!["shelf"]));
        assert_eq!(receptacle("GarbageCan", KNOWN), None);
        assert_eq!(receptacle("spaceship", KNOWN), None);
    }

    #[test]
    fn objects_and_rooms_meet_the_table() {
        let table = ["waste_basket", "mug", "apple", "remote_control"];
        let known = |k: &str| table.iter().find(|t| **t == k).copied();
        assert_eq!(object("GarbageCan", known), Some("waste_basket"));
        assert_eq!(object("Mug", known), Some("mug"));
        assert_eq!(object("apples", known), Some("apple"));
        assert_eq!(object("RemoteControl", known), Some("remote_control"));
        assert_eq!(object("Toaster", known), None);
        assert_eq!(room("LivingRoom"), Some("living_room"));
        assert_eq!(room("Kitchen"), Some("kitchen"));
        assert_eq!(room("laundry room"), Some("utility_room"));
        assert_eq!(room("attic"), None);
    }
}
