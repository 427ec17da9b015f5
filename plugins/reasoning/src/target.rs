//! Target matching: which observed categories count as the searched-for target.
//! Matching is by normalised name only; it never consults ground truth.

use std::collections::{BTreeMap, BTreeSet};

use cmar_msgs::{ObservedObject, TargetSpec};

/// Lower-case alphanumerics only, so `CounterTop`, `counter top` and `counter_top` agree.
pub fn normalize_category(name: &str) -> String {
    name.chars()
        .filter(|c| c.is_alphanumeric())
        .flat_map(char::to_lowercase)
        .collect()
}

/// Case- and separator-insensitive category equality. Empty names never match: a blank
/// label is missing data, not a wildcard.
pub fn category_matches(a: &str, b: &str) -> bool {
    let a = normalize_category(a);
    !a.is_empty() && a == normalize_category(b)
}

/// Whether `category` is an instance of `target`. An instruction matches the categories a
/// Reasoner judged to satisfy it (`grounded`, normalised names; the planner node keeps
/// it up to date as objects come into view), and nothing before.
pub fn matches_target(target: &TargetSpec, grounded: &BTreeSet<String>, category: &str) -> bool {
    match target {
        TargetSpec::Category(name) => category_matches(name, category),
        TargetSpec::Instruction(_) => grounded.contains(&normalize_category(category)),
    }
}

/// The lowest instance of the target that has been seen by the paper's rule, if any.
/// Lowest, so that two targets seen on the same tick give a reproducible answer.
pub fn first_seen_target(
    target: &TargetSpec,
    grounded: &BTreeSet<String>,
    objects: &BTreeMap<u32, ObservedObject>,
) -> Option<u32> {
    objects
        .values()
        .find(|o| o.seen && matches_target(target, grounded, &o.category))
        .map(|o| o.instance)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_match_across_case_and_separators() {
        assert!(category_matches("CounterTop", "counter top"));
        assert!(category_matches("counter_top", "COUNTER-TOP"));
        assert!(category_matches("apple", "Apple"));
        assert!(!category_matches("apple", "pineapple"));
        assert!(!category_matches("", ""));
        assert_eq!(normalize_category("Coffee_Maker 2"), "coffeemaker2");
    }

    #[test]
    fn instructions_match_only_what_was_grounded() {
        let t = TargetSpec::Instruction("something to drink".into());
        let none = BTreeSet::new();
        assert!(!matches_target(&t, &none, "something to drink"));
        assert!(!matches_target(&t, &none, "milk"));
        let grounded: BTreeSet<String> = [normalize_category("Milk")].into();
        assert!(matches_target(&t, &grounded, "milk"));
        assert!(!matches_target(&t, &grounded, "fridge"));
        let t = TargetSpec::Category("Mug".into());
        assert!(matches_target(&t, &none, "mug"));
    }
}
