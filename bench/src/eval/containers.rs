//! `cmar eval containers`: Table I of the paper — how well the Reasoner's question (a)
//! sorts the objects of real scenes into containers and non-containers. Scored two ways:
//! the paper's, over every object (pictures and windows left out), where every
//! non-movable object counts as a container and every movable as a non-container; and
//! ours, over the non-movable objects alone, against the scene files' `kind: container`
//! (which also calls a sofa or a bed a fixture), the harder question of the two.

use std::collections::BTreeMap;

use anyhow::Result;
use cmar_commonsense::ObjectRole;
use cmar_node::Params;
use cmar_sim::{ObjectKind, Scene};

#[derive(clap::Args, Debug)]
pub struct ContainersArgs {
    /// Houses: test, train, procthor, a ProcTHOR .jsonl.gz or scene files, comma-separated.
    #[arg(long, default_value = "test", value_delimiter = ',')]
    pub houses: Vec<String>,
    #[arg(long, default_value = "config/cmar.toml")]
    pub params: std::path::PathBuf,
}

/// Confusion counts over objects (containers are the positive class).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Confusion {
    pub tp: usize,
    pub fp: usize,
    pub tn: usize,
    pub r#fn: usize,
}

impl Confusion {
    fn ratio(a: usize, b: usize) -> f64 {
        if b == 0 {
            f64::NAN
        } else {
            a as f64 / b as f64
        }
    }
    /// The paper's "accuracy": the share of actual containers predicted as containers.
    pub fn paper_accuracy(&self) -> f64 {
        self.recall()
    }
    pub fn accuracy(&self) -> f64 {
        Self::ratio(self.tp + self.tn, self.tp + self.tn + self.fp + self.r#fn)
    }
    pub fn precision(&self) -> f64 {
        Self::ratio(self.tp, self.tp + self.fp)
    }
    pub fn recall(&self) -> f64 {
        Self::ratio(self.tp, self.tp + self.r#fn)
    }
    pub fn f1(&self) -> f64 {
        let (p, r) = (self.precision(), self.recall());
        2.0 * p * r / (p + r)
    }
}

fn excluded(category: &str) -> bool {
    let c = category.to_ascii_lowercase();
    c.contains("picture") || c.contains("painting") || c.contains("window")
}

/// Counts over the objects of `scenes` that `truth` scores (`Some(is a container)`),
/// given each category's predicted role; pictures and windows are left out.
fn tally(
    scenes: &[Scene],
    role: &BTreeMap<String, ObjectRole>,
    truth: impl Fn(ObjectKind) -> Option<bool>,
) -> Confusion {
    let mut c = Confusion::default();
    for o in scenes.iter().flat_map(|s| &s.objects) {
        let Some(actual) = truth(o.kind).filter(|_| !excluded(&o.category)) else {
            continue;
        };
        let predicted = role.get(&o.category) == Some(&ObjectRole::Container);
        match (actual, predicted) {
            (true, true) => c.tp += 1,
            (false, true) => c.fp += 1,
            (false, false) => c.tn += 1,
            (true, false) => c.r#fn += 1,
        }
    }
    c
}

/// The paper's counts: over every object, the non-movables are the containers, the
/// movables the non-containers.
pub fn confusion_paper(scenes: &[Scene], role: &BTreeMap<String, ObjectRole>) -> Confusion {
    tally(scenes, role, |k| Some(k != ObjectKind::Movable))
}

/// Our counts over the non-movable objects: containers by the scene files' own `kind`.
pub fn confusion(scenes: &[Scene], role: &BTreeMap<String, ObjectRole>) -> Confusion {
    tally(scenes, role, |k| {
        (k != ObjectKind::Movable).then_some(k == ObjectKind::Container)
    })
}

pub fn run(args: &ContainersArgs) -> Result<()> {
    let params = Params::load(&args.params)?;
    let scenes = cmar_harness::houses::resolve(&args.houses, &params)?;
    let reasoner = cmar_commonsense::from_params(&params.commonsense, None)?;
    let mut names: Vec<String> = scenes
        .iter()
        .flat_map(|s| &s.objects)
        .filter(|o| !excluded(&o.category))
        .map(|o| o.category.clone())
        .collect();
    names.sort();
    names.dedup();
    let role: BTreeMap<String, ObjectRole> = reasoner
        .classify(&names)?
        .into_iter()
        .map(|c| (c.name, c.role))
        .collect();
    println!(
        "TABLE I  CONTAINER CLASSIFICATION  ({} houses, {} categories, backend {})",
        scenes.len(),
        names.len(),
        reasoner.name()
    );
    let rows = [
        (
            "the paper's: every object, non-movables are containers",
            confusion_paper(&scenes, &role),
        ),
        (
            "ours: non-movable objects, containers by the scene's kind",
            confusion(&scenes, &role),
        ),
    ];
    for (what, c) in rows {
        println!("{what} ({} objects)", c.tp + c.fp + c.tn + c.r#fn);
        println!(
            "  paper accuracy (= recall) {:.3}   accuracy {:.3}   precision {:.3}   recall {:.3}   F1 {:.3}",
            c.paper_accuracy(),
            c.accuracy(),
            c.precision(),
            c.recall(),
            c.f1()
        );
        println!("  TP {}  FP {}  TN {}  FN {}", c.tp, c.fp, c.tn, c.r#fn);
    }
    println!("paper (DeepSeek-V3): accuracy 0.944, precision 0.981, recall 0.944, F1 0.962");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_metrics_follow_the_confusion_counts() {
        let c = Confusion {
            tp: 8,
            fp: 2,
            tn: 6,
            r#fn: 4,
        };
        assert!((c.paper_accuracy() - 8.0 / 12.0).abs() < 1e-12);
        assert!((c.accuracy() - 14.0 / 20.0).abs() < 1e-12);
        assert!((c.precision() - 0.8).abs() < 1e-12);
        assert!((c.f1() - 2.0 * 0.8 * (8.0 / 12.0) / (0.8 + 8.0 / 12.0)).abs() < 1e-12);
    }

    #[test]
    fn the_fixture_house_is_counted_without_movables_and_pictures() {
        let scene = cmar_sim::fixture_house().expect("the fixture parses");
        let all_containers: BTreeMap<String, ObjectRole> = scene
            .objects
            .iter()
            .map(|o| (o.category.clone(), ObjectRole::Container))
            .collect();
        let c = confusion(std::slice::from_ref(&scene), &all_containers);
        let containers = scene
            .objects
            .iter()
            .filter(|o| o.kind == ObjectKind::Container)
            .count();
        assert_eq!(c.tp, containers);
        assert_eq!(c.r#fn, 0);
        assert_eq!(c.tn, 0);
    }

    #[test]
    fn the_paper_counts_movables_as_the_negatives() {
        let scene = cmar_sim::fixture_house().expect("the fixture parses");
        // A reasoner that calls the non-movables containers and nothing else.
        let perfect: BTreeMap<String, ObjectRole> = scene
            .objects
            .iter()
            .filter(|o| o.kind != ObjectKind::Movable)
            .map(|o| (o.category.clone(), ObjectRole::Container))
            .collect();
        let c = confusion_paper(std::slice::from_ref(&scene), &perfect);
        let movables = scene
            .objects
            .iter()
            .filter(|o| o.kind == ObjectKind::Movable && !excluded(&o.category))
            .count();
        assert!(movables > 0);
        assert_eq!((c.fp, c.r#fn, c.tn), (0, 0, movables), "{c:?}");
        assert_eq!(c.f1(), 1.0);
    }
}
