//! `cmar bench commonsense`: MiniLM embedding latency per phrase (goal < 10 ms), the cost
//! of a cached lookup, and top-1/top-3 receptacle accuracy on the Housekeep objects held
//! out of the placement table, for the embedded backend and for embeddings alone.

use std::path::PathBuf;

use anyhow::{Context, Result};
use cmar_node::Params;

#[derive(clap::Args, Debug)]
pub struct CommonsenseArgs {
    /// Algorithm parameters (TOML): the `[commonsense]` section.
    #[arg(long, default_value = "config/cmar.toml")]
    pub params: PathBuf,
    /// Distinct phrases timed for the embedding latency.
    #[arg(long, default_value_t = 200)]
    pub phrases: usize,
    /// Cached lookups timed.
    #[arg(long, default_value_t = 100_000)]
    pub lookups: usize,
    /// Share of annotators from which a room|receptacle counts as a correct place.
    #[arg(long, default_value_t = 0.5)]
    pub min_share: f64,
    /// Also write the figures as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

pub fn run(args: &CommonsenseArgs) -> Result<()> {
    let params = Params::load(&args.params)?;
    let report = cmar_commonsense::bench::run(
        &params.commonsense,
        args.phrases,
        args.lookups,
        args.min_share,
    )?;
    println!("{report}");
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(&report)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}
