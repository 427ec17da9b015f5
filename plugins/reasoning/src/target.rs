//! Target matching: which observed categories count as the searched-for target.
//! Matching is by normalised name only; it never consults ground truth.

use std::collections::BTreeMap;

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

/// Whether `category` is an instance of `target`. Instruction targets need a reasoner to
/// ground them and match nothing yet (the planners give up on them with a clear reason).
pub fn matches_target(target: &TargetSpec, category: &str) -> bool {
    match target {
        TargetSpec::Category(name) => category_matches(name, category),
        TargetSpec::Instruction(_) => false,
    }
}

/// The lowest instance of the target that has been seen by the paper's rule, if any.
/// Lowest, so that two targets seen on the same tick give a reproducible answer.
pub fn first_seen_target(
    target: &TargetSpec,
    objects: &BTreeMap<u32, ObservedObject>,
) -> Option<u32> {
    objects
        .values()
        .find(|o| o.seen && matches_target(target, &o.category))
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
    fn instruction_targets_match_nothing_yet() {
        let t = TargetSpec::Instruction("something to drink".into());
        assert!(!matches_target(&t, "something to drink"));
        let t = TargetSpec::Category("Mug".into());
        assert!(matches_target(&t, "mug"));
    }
}
