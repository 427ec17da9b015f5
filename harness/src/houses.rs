//! House sets named on the command line: `train` and `test` (the procedural splits of
//! `[splits]`), `procthor` (the configured ProcTHOR houses, imported), a `.jsonl.gz` file
//! of ProcTHOR houses (all of them), or scene files (JSON), comma-separated.

use std::path::Path;

use anyhow::{Context, Result};
use cmar_node::Params;
use cmar_sim::placement::PlacementModel;
use cmar_sim::procthor::{import_index, read_houses, AssetDb};
use cmar_sim::Scene;

/// The procedural house of `seed`, generated with the world placement model.
pub fn procedural(seed: u64, model: &PlacementModel, params: &Params) -> Result<Scene> {
    cmar_sim::gen::generate(seed, model, &params.fetch)
        .with_context(|| format!("generating the procedural house of seed {seed}"))
}

/// Imports the first `limit` houses (all when `None`) of a ProcTHOR `.jsonl.gz` file.
pub fn procthor(path: &Path, limit: Option<usize>) -> Result<Vec<Scene>> {
    let houses = read_houses(path)?;
    let db = AssetDb::load(&AssetDb::default_path())
        .context("loading ProcTHOR's asset database (run scripts/setup.sh)")?;
    let n = limit.unwrap_or(houses.len()).min(houses.len());
    (0..n).map(|i| Ok(import_index(&houses, i, &db)?)).collect()
}

/// Every house of the comma-separated `specs`, in order.
pub fn resolve(specs: &[String], params: &Params) -> Result<Vec<Scene>> {
    let mut out = Vec::new();
    let mut model = None;
    let mut model = || -> Result<PlacementModel> {
        if model.is_none() {
            model = Some(PlacementModel::procthor()?);
        }
        Ok(model.clone().expect("set above"))
    };
    for spec in specs {
        match spec.as_str() {
            "train" | "test" => {
                let seeds = if spec == "train" {
                    &params.splits.train
                } else {
                    &params.splits.test
                };
                let m = model()?;
                for &seed in seeds {
                    out.push(procedural(seed, &m, params)?);
                }
            }
            "procthor" => out.extend(procthor(
                Path::new(&params.splits.procthor_file),
                Some(params.splits.procthor_houses),
            )?),
            path if path.ends_with(".jsonl.gz") => out.extend(procthor(Path::new(path), None)?),
            path => {
                out.push(Scene::load(Path::new(path)).with_context(|| format!("loading {path}"))?)
            }
        }
    }
    Ok(out)
}
