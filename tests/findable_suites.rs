//! Every episode of every committed suite is findable: the scripted visit of
//! `cmar_sim::findable` (reach the target's container, open it, look with head and
//! torso) sees its target under the simulator's own rules. The suites are drawn as
//! `cmar bench` draws them: IOS on the train, test and ProcTHOR dev houses at the
//! committed sizes, NTS and TR on the test houses.

mod common;

use cmar_node::Params;
use cmar_sim::placement::PlacementModel;
use cmar_sim::Task;

#[test]
fn every_episode_of_every_split_passes_the_scripted_visit() {
    std::env::set_current_dir(common::repo()).expect("the repo root");
    let params = Params::load(std::path::Path::new("config/cmar.toml")).expect("params");
    let model = PlacementModel::procthor().expect("ProcTHOR's tables (scripts/setup.sh)");
    let suites: [(&str, Task, u8, usize); 5] = [
        ("train", Task::Ios, 1, 5),
        ("test", Task::Ios, 1, 25),
        ("procthor", Task::Ios, 1, 10),
        ("test", Task::Nts, 1, 15),
        ("test", Task::Tr, 1, 15),
    ];
    let mut checked = 0;
    let mut unfindable = Vec::new();
    for (split, task, level, per_house) in suites {
        let houses =
            cmar_harness::houses::resolve(&[split.to_string()], &params).expect("the houses");
        for (h, house) in houses.iter().enumerate() {
            let episodes =
                cmar_bench::suites::draw(house, h, task, level, per_house, 0, &model, &params)
                    .expect("the suite draws");
            for ep in &episodes {
                checked += 1;
                if let Err(e) = cmar_sim::findable::check(ep, &params) {
                    unfindable.push(format!(
                        "{split} {task:?} {} seed {}: {e}",
                        house.name, ep.seed
                    ));
                }
            }
        }
    }
    eprintln!(
        "{checked} episodes checked, {} unfindable",
        unfindable.len()
    );
    assert!(
        unfindable.is_empty(),
        "{} of {checked} episodes are unfindable:\n{}",
        unfindable.len(),
        unfindable.join("\n")
    );
}
