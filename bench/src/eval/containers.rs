//! `cmar eval containers`: Table I of the paper — how well the Reasoner's question (a)
//! sorts the non-movable objects of real scenes into containers, against the scene files'
//! ground truth (`kind: container`; pictures and windows left out, as in the paper).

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

/// Counts over the non-movable objects of `scenes`, given each category's predicted role.
pub fn confusion(scenes: &[Scene], role: &BTreeMap<String, ObjectRole>) -> Confusion {
    let mut c = Confusion::default();
    for o in scenes.iter().flat_map(|s| &s.objects) {
        if o.kind == ObjectKind::Movable || excluded(&o.category) {
            continue;
        }
        let actual = o.kind == ObjectKind::Container;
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

pub fn run(args: &ContainersArgs) -> Result<()> {
    let params = Params::load(&args.params)?;
    let scenes = cmar_harness::houses::resolve(&args.houses, &params)?;
    let reasoner = cmar_commonsense::from_params(&params.commonsense, None)?;
    let mut names: Vec<String> = scenes
        .iter()
        .flat_map(|s| &s.objects)
        .filter(|o| o.kind != ObjectKind::Movable)
        .map(|o| o.category.clone())
        .collect();
    names.sort();
    names.dedup();
    let role: BTreeMap<String, ObjectRole> = reasoner
        .classify(&names)?
        .into_iter()
        .map(|c| (c.name, c.role))
        .collect();
    let c = confusion(&scenes, &role);
    println!(
        "TABLE I  CONTAINER CLASSIFICATION  ({} houses, {} non-movable objects, {} categories, backend {})",
        scenes.len(),
        c.tp + c.fp + c.tn + c.r#fn,
        names.len(),
        reasoner.name()
    );
    println!(
        "paper accuracy (= recall) {:.3}   accuracy {:.3}   precision {:.3}   recall {:.3}   F1 {:.3}",
        c.paper_accuracy(),
        c.accuracy(),
        c.precision(),
        c.recall(),
        c.f1()
    );
    println!("TP {}  FP {}  TN {}  FN {}", c.tp, c.fp, c.tn, c.r#fn);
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
}
