//! `cmar eval overlap`: how much the world's object placement (ProcTHOR's tables, which
//! populate every house) agrees with the reasoner's knowledge (the Housekeep table +
//! MiniLM of the embedded backend). They are independent sources by construction; this
//! measures how independent, as a figure: for every movable object type, the world's most
//! likely receptacle against the reasoner's ranking of the same receptacles.

use anyhow::Result;
use cmar_node::Params;
use cmar_sim::placement::{category_of, receptacle_categories, PlacementModel};

#[derive(clap::Args, Debug)]
pub struct OverlapArgs {
    #[arg(long, default_value = "config/cmar.toml")]
    pub params: std::path::PathBuf,
    /// Print one line per object type.
    #[arg(long)]
    pub verbose: bool,
}

pub fn run(args: &OverlapArgs) -> Result<()> {
    let params = Params::load(&args.params)?;
    let world = PlacementModel::procthor()?;
    let reasoner = cmar_commonsense::load_embedded(&params.commonsense)?;
    let receptacles = receptacle_categories();
    let (mut n, mut top1, mut top3) = (0usize, 0usize, 0usize);
    for object_type in world.movable_types() {
        // The world's favourite receptacle (any room: the room factor is the same for all).
        let weights: Vec<f64> = receptacles
            .iter()
            .map(|(_, t)| world.weight(object_type, t, "any"))
            .collect();
        let Some((w_best, _)) = weights
            .iter()
            .enumerate()
            .filter(|(_, w)| **w > 0.0)
            .max_by(|a, b| a.1.total_cmp(b.1).then(b.0.cmp(&a.0)))
        else {
            continue;
        };
        let object = category_of(object_type);
        let mut ranked: Vec<(usize, f64)> = receptacles
            .iter()
            .enumerate()
            .map(|(i, (c, _))| Ok((i, reasoner.affinity(&object, c, None)?)))
            .collect::<Result<_>>()?;
        ranked.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
        let rank = ranked
            .iter()
            .position(|(i, _)| *i == w_best)
            .unwrap_or(usize::MAX);
        n += 1;
        top1 += usize::from(rank == 0);
        top3 += usize::from(rank < 3);
        if args.verbose {
            println!(
                "{object:<24} world: {:<18} reasoner: {:<18} (world's pick ranked {})",
                receptacles[w_best].0,
                receptacles[ranked[0].0].0,
                rank + 1
            );
        }
    }
    let pct = |k: usize| 100.0 * k as f64 / n.max(1) as f64;
    println!(
        "world (ProcTHOR tables) vs reasoner ({}) over {} receptacle types, {n} object types:",
        if params.commonsense.behavior_table {
            "Housekeep + BEHAVIOR-1K + MiniLM"
        } else {
            "Housekeep + MiniLM"
        },
        receptacles.len()
    );
    println!(
        "  the world's top receptacle is the reasoner's top-1 for {top1} ({:.1} %), in its top-3 for {top3} ({:.1} %)",
        pct(top1),
        pct(top3)
    );
    Ok(())
}
