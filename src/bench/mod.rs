//! `cmar bench ios|nts|tr`: the paper's comparison as one command. Every method runs the
//! same seeded episodes under the lockstep executor (rayon over episodes); the summary is
//! a pure function of the inputs, so the same seed gives byte-identical summaries.

mod report;
mod stats;
mod suite;

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;

use crate::episode::{run_lockstep, Outcome};
use cmar_sim::Task;
pub use report::EpisodeRow;
pub use suite::{draw, relocation_stayed_in_room};

#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    /// Houses: test, train, procthor, a ProcTHOR .jsonl.gz or scene files, comma-separated.
    #[arg(long, default_value = "test", value_delimiter = ',')]
    pub houses: Vec<String>,
    /// Episodes per house (and level).
    #[arg(long, default_value_t = 25)]
    pub episodes: usize,
    /// NTS / TR memory levels, comma-separated.
    #[arg(long, default_value = "1,2,3", value_delimiter = ',')]
    pub levels: Vec<u8>,
    /// Methods, comma-separated, or `all`.
    #[arg(long, default_value = "all", value_delimiter = ',')]
    pub methods: Vec<String>,
    /// Worker threads (0: one per core).
    #[arg(long, default_value_t = 0)]
    pub jobs: usize,
    /// Seed of the episode suite and of the bootstrap.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output directory for summary.md, summary.json, episodes.csv, timing.json.
    #[arg(long, default_value = "results/bench")]
    pub out: PathBuf,
    #[arg(long, default_value = "config/cmar.toml")]
    pub params: PathBuf,
}

/// Methods, in the paper's table order.
pub use cmar_reasoning::PLANNERS as METHODS;

fn methods(requested: &[String]) -> Result<Vec<String>> {
    if requested.iter().any(|m| m == "all") {
        return Ok(METHODS.iter().map(|m| m.to_string()).collect());
    }
    for m in requested {
        if !METHODS.contains(&m.as_str()) {
            bail!("unknown method `{m}` (known: {})", METHODS.join(", "));
        }
    }
    Ok(requested.to_vec())
}

/// Methods that have no meaning under the embedded backend (they need an LLM).
fn needs_llm(method: &str) -> bool {
    method == "unstructured-llm"
}

pub fn run(task: Task, args: &BenchArgs) -> Result<()> {
    let params = crate::deploy::load_params(&args.params)?;
    let requested = methods(&args.methods)?;
    let embedded = params.commonsense.backend == "embedded";
    let (skipped, methods): (Vec<String>, Vec<String>) = requested
        .into_iter()
        .partition(|m| embedded && needs_llm(m));
    // One Reasoner for every episode: answers are deterministic and its embedding cache
    // is shared.
    let reasoner = match methods.iter().find(|m| cmar_reasoning::needs_reasoner(m)) {
        Some(m) => crate::graphs::reasoner_for(m, &params, None)?,
        None => None,
    };
    let houses = crate::houses::resolve(&args.houses, &params)?;
    let episodes = suite::suite(
        &houses,
        task,
        &args.levels,
        args.episodes,
        args.seed,
        &params,
    )?;
    let jobs: Vec<(usize, usize)> = (0..methods.len())
        .flat_map(|m| (0..episodes.len()).map(move |e| (m, e)))
        .collect();
    let bar = ProgressBar::new(jobs.len() as u64);
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} episodes  {per_sec}  eta {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.jobs)
        .build()
        .context("starting the worker pool")?;
    let started = Instant::now();
    let results: Vec<(usize, usize, Result<Outcome>)> = pool.install(|| {
        jobs.par_iter()
            .map(|&(m, e)| {
                let mut p = params.clone();
                // Seeded planners draw from the episode's own seed.
                p.planner.seed = episodes[e].episode.seed;
                let r = run_lockstep(
                    &p,
                    &episodes[e].episode,
                    &methods[m],
                    reasoner.clone(),
                    false,
                )
                .map(|(o, _)| o);
                bar.inc(1);
                (m, e, r)
            })
            .collect()
    });
    bar.finish_and_clear();
    let wall = started.elapsed().as_secs_f64();
    let mut rows = Vec::with_capacity(results.len());
    for (m, e, r) in results {
        let ep = &episodes[e];
        let outcome = r.with_context(|| format!("{} on {}", methods[m], ep.label))?;
        rows.push(EpisodeRow::new(&methods[m], ep, outcome));
    }
    // Method, then level, house and seed: the rows of two methods pair up episode by episode.
    rows.sort_by(|a, b| {
        (a.method_index(&methods), a.level, &a.house, a.seed).cmp(&(
            b.method_index(&methods),
            b.level,
            &b.house,
            b.seed,
        ))
    });
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let task_name = format!("{task:?}").to_lowercase();
    let mut report = report::Report::new(
        &task_name,
        &params.commonsense.backend,
        &methods,
        &rows,
        args.seed,
    );
    report.needs_llm = skipped;
    report::write_all(&args.out, &report, &rows, wall)?;
    println!("{}", report.markdown());
    println!(
        "{} episodes × {} methods in {wall:.1} s ({:.1} episodes/s); written to {}",
        episodes.len(),
        methods.len(),
        rows.len() as f64 / wall.max(1e-9),
        args.out.display()
    );
    Ok(())
}
