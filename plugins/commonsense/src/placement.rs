//! The human placement table derived from Housekeep (Kant et al., ECCV 2022, MIT):
//! for each object, how many of 10 annotators ranked each room|receptacle a correct place
//! (`data/housekeep/`), optionally extended by rows for objects Housekeep lacks from
//! BEHAVIOR-1K's activity definitions (`data/behavior/`, in Housekeep's columns). Both are
//! compiled in, so nothing is read at run time.

use std::collections::BTreeMap;

use crate::error::{CommonsenseError, Result};

/// The knowledge table (train objects).
const TRAIN: &str = include_str!("../../../data/housekeep/placements.tsv");
/// Objects held out of the knowledge table: read only by the evaluation.
const HELDOUT: &str = include_str!("../../../data/housekeep/heldout.tsv");
/// Rows for objects neither Housekeep file has, from BEHAVIOR-1K's initial states.
const BEHAVIOR: &str = include_str!("../../../data/behavior/placements.tsv");

/// A room|receptacle column.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Slot {
    pub room: &'static str,
    pub receptacle: &'static str,
}

#[derive(Debug, Clone)]
pub struct PlacementTable {
    annotators: u32,
    slots: Vec<Slot>,
    objects: Vec<&'static str>,
    /// votes[object][slot]
    votes: Vec<Vec<u8>>,
    index: BTreeMap<&'static str, usize>,
    receptacles: Vec<&'static str>,
    rooms: Vec<&'static str>,
}

impl PlacementTable {
    /// The table the embedded reasoner knows.
    pub fn train() -> Result<Self> {
        Self::parse(TRAIN)
    }

    /// The held-out objects (evaluation ground truth; never consulted by the reasoner).
    pub fn heldout() -> Result<Self> {
        Self::parse(HELDOUT)
    }

    /// The knowledge table: Housekeep's train objects, and with `behavior` also
    /// BEHAVIOR-1K's rows for the objects Housekeep lacks.
    pub fn knowledge(behavior: bool) -> Result<Self> {
        let train = Self::train()?;
        if behavior {
            train.extended(Self::parse(BEHAVIOR)?)
        } else {
            Ok(train)
        }
    }

    /// This table with `more`'s rows appended. The two must have the same columns and
    /// scale, and share no object (a row is one source's word, never a blend).
    pub fn extended(mut self, more: Self) -> Result<Self> {
        let err = |reason: String| CommonsenseError::Table { line: 0, reason };
        if more.slots != self.slots || more.annotators != self.annotators {
            return Err(err(
                "an extra table must have the same columns and scale".into()
            ));
        }
        for (name, row) in more.objects.into_iter().zip(more.votes) {
            if self.index.insert(name, self.objects.len()).is_some() {
                return Err(err(format!("{name}: in both tables")));
            }
            self.objects.push(name);
            self.votes.push(row);
        }
        Ok(self)
    }

    pub fn parse(text: &'static str) -> Result<Self> {
        let err = |line: usize, reason: String| CommonsenseError::Table { line, reason };
        let mut lines = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.starts_with('#') && !l.trim().is_empty());
        let (n, first) = lines.next().ok_or_else(|| err(0, "empty table".into()))?;
        let annotators = first
            .strip_prefix("annotators\t")
            .and_then(|v| v.trim().parse::<u32>().ok())
            .filter(|a| *a > 0)
            .ok_or_else(|| err(n + 1, "expected `annotators\\t<count>`".into()))?;
        let (n, header) = lines.next().ok_or_else(|| err(n + 1, "no header".into()))?;
        let mut cols = header.split('\t');
        if cols.next() != Some("object") {
            return Err(err(n + 1, "header must start with `object`".into()));
        }
        let mut slots = Vec::new();
        for c in cols {
            let (room, receptacle) = c
                .split_once('|')
                .ok_or_else(|| err(n + 1, format!("column `{c}` is not room|receptacle")))?;
            slots.push(Slot { room, receptacle });
        }
        let mut objects = Vec::new();
        let mut votes = Vec::new();
        let mut index = BTreeMap::new();
        for (n, line) in lines {
            let mut cells = line.split('\t');
            let name = cells.next().unwrap_or_default();
            let row: Vec<u8> = cells
                .map(|c| c.trim().parse::<u8>())
                .collect::<std::result::Result<_, _>>()
                .map_err(|e| err(n + 1, format!("{name}: {e}")))?;
            if row.len() != slots.len() {
                return Err(err(
                    n + 1,
                    format!("{name}: {} cells for {} columns", row.len(), slots.len()),
                ));
            }
            if row.iter().any(|v| u32::from(*v) > annotators) {
                return Err(err(n + 1, format!("{name}: more votes than annotators")));
            }
            if index.insert(name, objects.len()).is_some() {
                return Err(err(n + 1, format!("{name}: listed twice")));
            }
            objects.push(name);
            votes.push(row);
        }
        let mut receptacles: Vec<&'static str> = slots.iter().map(|s| s.receptacle).collect();
        receptacles.sort_unstable();
        receptacles.dedup();
        let mut rooms: Vec<&'static str> = slots.iter().map(|s| s.room).collect();
        rooms.sort_unstable();
        rooms.dedup();
        Ok(Self {
            annotators,
            slots,
            objects,
            votes,
            index,
            receptacles,
            rooms,
        })
    }

    pub fn objects(&self) -> &[&'static str] {
        &self.objects
    }

    pub fn slots(&self) -> &[Slot] {
        &self.slots
    }

    /// Distinct receptacle keys, sorted.
    pub fn receptacles(&self) -> &[&'static str] {
        &self.receptacles
    }

    /// Distinct room keys, sorted.
    pub fn rooms(&self) -> &[&'static str] {
        &self.rooms
    }

    pub fn object_index(&self, key: &str) -> Option<usize> {
        self.index.get(key).copied()
    }

    pub fn object_key(&self, key: &str) -> Option<&'static str> {
        self.index.get(key).map(|&i| self.objects[i])
    }

    /// Fraction of annotators who ranked each slot a correct place for object `i`.
    pub fn profile(&self, i: usize) -> Vec<f64> {
        let a = f64::from(self.annotators);
        self.votes[i].iter().map(|v| f64::from(*v) / a).collect()
    }
}

/// P(a correct place | object) per slot: a table row, or a mixture of rows (an object the
/// table lacks, from its nearest table objects).
#[derive(Debug, Clone, PartialEq)]
pub struct Profile(pub Vec<f64>);

impl Profile {
    /// The best slot value among `receptacles`, in `room` if given (a `cabinet` is whichever
    /// cabinet suits the object better).
    pub fn place(
        &self,
        table: &PlacementTable,
        room: Option<&str>,
        receptacles: &[&str],
    ) -> Option<f64> {
        table
            .slots()
            .iter()
            .zip(&self.0)
            .filter(|(s, _)| {
                receptacles.contains(&s.receptacle) && room.is_none_or(|r| s.room == r)
            })
            .map(|(_, p)| *p)
            .reduce(f64::max)
    }

    /// How well the room suits the object: its best receptacle there.
    pub fn room(&self, table: &PlacementTable, room: &str) -> Option<f64> {
        table
            .slots()
            .iter()
            .zip(&self.0)
            .filter(|(s, _)| s.room == room)
            .map(|(_, p)| *p)
            .reduce(f64::max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derived_tables_parse_and_split_the_objects() {
        let train = PlacementTable::train().unwrap();
        let held = PlacementTable::heldout().unwrap();
        assert_eq!(train.objects().len() + held.objects().len(), 269);
        assert_eq!(held.objects().len(), 53);
        assert_eq!(train.slots().len(), 128);
        assert_eq!(train.slots(), held.slots());
        for o in held.objects() {
            assert!(train.object_index(o).is_none(), "{o} is in both tables");
        }
        assert!(train.receptacles().contains(&"bottom_cabinet"));
        assert!(train.rooms().contains(&"kitchen"));
    }

    #[test]
    fn behavior_rows_extend_housekeep_without_overlap() {
        let train = PlacementTable::train().unwrap();
        let held = PlacementTable::heldout().unwrap();
        let both = PlacementTable::knowledge(true).unwrap();
        assert!(both.objects().len() > train.objects().len());
        assert_eq!(both.slots(), train.slots());
        for o in held.objects() {
            assert!(both.object_index(o).is_none(), "held-out {o} is known");
        }
        // A Housekeep row is unchanged; BEHAVIOR's activities keep eggs in the fridge.
        let i = |t: &PlacementTable, o| t.object_index(o).unwrap();
        assert_eq!(
            train.profile(i(&train, "apple")),
            both.profile(i(&both, "apple"))
        );
        assert!(train.object_index("egg").is_none());
        let egg = Profile(both.profile(i(&both, "egg")));
        assert_eq!(egg.place(&both, Some("kitchen"), &["fridge"]), Some(1.0));
        let twice = PlacementTable::train()
            .unwrap()
            .extended(PlacementTable::train().unwrap());
        assert!(twice.unwrap_err().to_string().contains("in both tables"));
    }

    #[test]
    fn votes_read_as_fractions() {
        let t = PlacementTable::train().unwrap();
        // Housekeep annotators put apples in the kitchen, not in the bathtub.
        let apple = Profile(t.profile(t.object_index("apple").unwrap()));
        let fridge = apple.place(&t, Some("kitchen"), &["fridge"]).unwrap();
        let tub = apple.place(&t, Some("bathroom"), &["bathtub"]).unwrap();
        assert!(fridge > tub, "fridge {fridge} vs bathtub {tub}");
        assert!((0.0..=1.0).contains(&fridge));
        assert!(apple.room(&t, "kitchen").unwrap() > apple.room(&t, "garage").unwrap());
        assert_eq!(apple.place(&t, Some("kitchen"), &["no_such"]), None);
    }

    #[test]
    fn malformed_tables_are_refused_with_the_line() {
        let e =
            PlacementTable::parse("annotators\t10\nobject\tkitchen|fridge\nmug\t11\n").unwrap_err();
        assert!(e.to_string().contains("line 3"), "{e}");
        let e = PlacementTable::parse("annotators\t10\nobject\tkitchen\n").unwrap_err();
        assert!(e.to_string().contains("room|receptacle"), "{e}");
        let e = PlacementTable::parse("annotators\t10\nobject\tkitchen|fridge\nmug\t1\t2\n")
            .unwrap_err();
        assert!(e.to_string().contains("cells"), "{e}");
    }
}
