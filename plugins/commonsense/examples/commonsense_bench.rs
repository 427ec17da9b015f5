//! The figures of `cmar bench commonsense`, runnable before the CLI is wired:
//! `cargo run --profile ci -p cmar-commonsense --example commonsense_bench [config/cmar.toml]`.

use cmar_node::Params;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "config/cmar.toml".into());
    let params = Params::load(std::path::Path::new(&path))?;
    let report = cmar_commonsense::bench::run(&params.commonsense, 200, 100_000, 0.5)?;
    println!("{report}");
    Ok(())
}
