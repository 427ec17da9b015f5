//! `cmar bench ios|nts|tr`: the paper's comparison as one command. Every method runs the
//! same seeded episodes under the lockstep executor (rayon over episodes); the summary is
//! a pure function of the inputs, so the same seed gives byte-identical summaries. With
//! `--shard K/N` a run does its share of the jobs and leaves the summaries to
//! `cmar bench merge` (`shard`).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;

pub use crate::report::EpisodeRow;
pub use crate::suite::{draw, relocation_stayed_in_room};
use cmar_commonsense::{Accounting, EmbeddedReasoner, OpenAiReasoner, Reasoner};
use cmar_harness::episode::{run_lockstep, Outcome};
use cmar_node::params::CommonsenseParams;
use cmar_sim::Task;
use std::sync::Arc;

#[derive(clap::Args, Debug, Clone)]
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
    /// Reasoner backend, overriding the parameters' `commonsense.backend`: embedded
    /// (offline), openai (the configured OpenAI-compatible server) or replay (its recorded
    /// answers from `commonsense.replay_dir`, offline). A question the LLM path cannot
    /// answer gets the embedded answer, and the summary counts those.
    #[arg(long, value_enum)]
    pub backend: Option<Backend>,
    /// The embedded reasoner's placement prior, overriding `commonsense.prior`: embedded,
    /// oracle (the world generator's own ProcTHOR tables, asked about what the robot has
    /// observed) or mix:λ (λ·oracle + (1 − λ)·embedded). The summary names it.
    #[arg(long, value_name = "PRIOR")]
    pub prior: Option<cmar_commonsense::Prior>,
    /// Runs the suite once per oracle share λ (0 = embedded, 1 = oracle, mix:λ between),
    /// each into `--out`/lambda-λ, then writes `--out`/<task>.png (SPL, OI and DT against
    /// λ for every method, with 95 % intervals) and `--out`/sweep.md.
    #[arg(long, value_delimiter = ',', value_name = "λ,...", conflicts_with_all = ["prior", "shard"])]
    pub prior_sweep: Vec<f64>,
    /// Run only shard K of N (1 ≤ K ≤ N: every N-th job of the suite), writing
    /// `shard.json` to --out for `cmar bench merge`.
    #[arg(long, value_name = "K/N")]
    pub shard: Option<crate::shard::Shard>,
}

/// The reasoner behind every commonsense question of a benchmark run.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Backend {
    Embedded,
    Openai,
    Replay,
}

impl Backend {
    /// Sets `commonsense.backend`, and for replay `commonsense.replay` too.
    pub fn apply(self, c: &mut CommonsenseParams) {
        let (backend, replay) = match self {
            Backend::Embedded => ("embedded", None),
            Backend::Openai => ("openai", None),
            Backend::Replay => ("openai", Some("replay")),
        };
        c.backend = backend.to_string();
        if let Some(r) = replay {
            c.replay = r.to_string();
        }
    }
}

/// Where each episode's reasoner comes from. Embedded answers are deterministic and
/// cheap to share, with one embedding cache for every episode. An LLM backend gets a
/// reasoner per episode around one shared embedded fallback, so that an episode's
/// accounting (its tokens, its fallbacks) is its own when episodes run in parallel.
enum Reasoners {
    None,
    Shared(Arc<dyn Reasoner>),
    PerEpisode {
        cfg: Box<CommonsenseParams>,
        fallback: Arc<EmbeddedReasoner>,
    },
}

impl Reasoners {
    fn new(params: &cmar_node::Params) -> Result<Self> {
        let cfg = &params.commonsense;
        Ok(match cfg.backend.as_str() {
            "embedded" => Reasoners::Shared(cmar_harness::graphs::build_reasoner(params, None)?),
            "openai" => Reasoners::PerEpisode {
                cfg: Box::new(cfg.clone()),
                fallback: cmar_commonsense::load_embedded(cfg)?,
            },
            other => bail!(
                "commonsense.backend = {other}: the benchmark runs embedded, openai or \
                 replay (a gateway needs the deployed graph, `cmar up`)"
            ),
        })
    }

    /// The reasoner of one episode of `method`, none if it needs none.
    fn for_episode(&self, method: &str) -> Result<Option<Arc<dyn Reasoner>>> {
        if !cmar_reasoning::needs_reasoner(method) {
            return Ok(None);
        }
        Ok(match self {
            Reasoners::None => None,
            Reasoners::Shared(r) => Some(r.clone()),
            Reasoners::PerEpisode { cfg, fallback } => {
                Some(Arc::new(OpenAiReasoner::new(cfg, Some(fallback.clone()))?))
            }
        })
    }

    /// Whether an episode's reasoner is its own, so its accounting is the episode's.
    fn per_episode(&self) -> bool {
        matches!(self, Reasoners::PerEpisode { .. })
    }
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
    if args.prior_sweep.is_empty() {
        run_one(task, args).map(|_| ())
    } else {
        crate::sweep::run(task, args)
    }
}

/// One suite; its report, unless it ran as a shard.
pub fn run_one(task: Task, args: &BenchArgs) -> Result<Option<crate::report::Report>> {
    let mut params = cmar_harness::net::load_params(&args.params)?;
    if let Some(b) = args.backend {
        b.apply(&mut params.commonsense);
    }
    if let Some(prior) = args.prior {
        params.commonsense.prior = prior.to_string();
    }
    let requested = methods(&args.methods)?;
    let embedded = params.commonsense.backend == "embedded";
    let (skipped, methods): (Vec<String>, Vec<String>) = requested
        .into_iter()
        .partition(|m| embedded && needs_llm(m));
    let reasoners = if methods.iter().any(|m| cmar_reasoning::needs_reasoner(m)) {
        Reasoners::new(&params)?
    } else {
        Reasoners::None
    };
    let houses = cmar_harness::houses::resolve(&args.houses, &params)?;
    let episodes = crate::suite::suite(
        &houses,
        task,
        &args.levels,
        args.episodes,
        args.seed,
        &params,
    )?;
    let all_jobs: Vec<(usize, usize)> = (0..methods.len())
        .flat_map(|m| (0..episodes.len()).map(move |e| (m, e)))
        .collect();
    let jobs: Vec<(usize, usize)> = match args.shard {
        Some(s) => all_jobs
            .iter()
            .enumerate()
            .filter(|(i, _)| s.owns(*i))
            .map(|(_, j)| *j)
            .collect(),
        None => all_jobs.clone(),
    };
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
    type Run = (Outcome, Option<Accounting>);
    let results: Vec<(usize, usize, Result<Run>)> = pool.install(|| {
        jobs.par_iter()
            .map(|&(m, e)| {
                let mut p = params.clone();
                // Seeded planners draw from the episode's own seed.
                p.planner.seed = episodes[e].episode.seed;
                let r = reasoners.for_episode(&methods[m]).and_then(|reasoner| {
                    let own = reasoner.clone().filter(|_| reasoners.per_episode());
                    let (o, _) =
                        run_lockstep(&p, &episodes[e].episode, &methods[m], reasoner, false)?;
                    Ok((o, own.map(|r| r.accounting())))
                });
                bar.inc(1);
                (m, e, r)
            })
            .collect()
    });
    bar.finish_and_clear();
    let wall = started.elapsed().as_secs_f64();
    let mut rows = Vec::with_capacity(results.len());
    let mut answers: Option<crate::report::Answers> = None;
    for (m, e, r) in results {
        let ep = &episodes[e];
        // An episode's own reasoner (LLM runs): the planner's token count, already in the
        // outcome, is this episode's alone, and its answers add up to the run's.
        let (outcome, accounting) = r.with_context(|| format!("{} on {}", methods[m], ep.label))?;
        if let Some(a) = accounting {
            answers.get_or_insert_with(Default::default).add(&a);
        }
        rows.push(EpisodeRow::new(&methods[m], ep, outcome));
    }
    if let Some(a) = answers.as_ref().filter(|a| a.fallbacks > 0) {
        eprintln!(
            "warning: {} of {} answers came from the embedded fallback, not the LLM \
             (summary.md says so)",
            a.fallbacks, a.decisions
        );
    }
    let task_name = format!("{task:?}").to_lowercase();
    // Say where a replayed run's answers came from: not from a live server.
    let backend = match (
        params.commonsense.backend.as_str(),
        params.commonsense.replay.as_str(),
    ) {
        (b, "replay") => format!("{b} (replayed from {})", params.commonsense.replay_dir),
        (b, _) => b.to_string(),
    };
    // Every table names its prior; the default's is the backend's own, as ever.
    let backend = match params.commonsense.prior.as_str() {
        "embedded" => backend,
        prior => format!("{backend} · prior: {prior}"),
    };
    if let Some(shard) = args.shard {
        let n = rows.len();
        let file = crate::shard::ShardFile {
            format: crate::shard::FORMAT,
            fingerprint: crate::shard::fingerprint(&task_name, args, &methods, &params)?,
            shard,
            jobs: all_jobs.len(),
            task: task_name,
            backend,
            methods,
            needs_llm: skipped,
            seed: args.seed,
            answers,
            wall_s: wall,
            row_wall_s: rows.iter().map(|r| r.wall_s).collect(),
            rows,
        };
        let path = file.write(&args.out)?;
        println!(
            "shard {}/{}: {n} of {} jobs in {wall:.1} s; written to {} (join the shards with \
             `cmar bench merge DIR... --out DIR`)",
            shard.k,
            shard.n,
            all_jobs.len(),
            path.display()
        );
        return Ok(None);
    }
    let n = rows.len();
    let report = write_suite(
        &args.out, &task_name, &backend, &methods, skipped, answers, rows, args.seed, wall,
    )?;
    println!("{}", report.markdown());
    println!(
        "{} episodes × {} methods in {wall:.1} s ({:.1} episodes/s); written to {}",
        episodes.len(),
        methods.len(),
        n as f64 / wall.max(1e-9),
        args.out.display()
    );
    Ok(Some(report))
}

/// Sorts a whole suite's rows, summarises them and writes the run's files to `out`: the
/// one way both an unsharded run and a merge of shards end, so their files are the same.
#[allow(clippy::too_many_arguments)]
pub fn write_suite(
    out: &std::path::Path,
    task: &str,
    backend: &str,
    methods: &[String],
    needs_llm: Vec<String>,
    answers: Option<crate::report::Answers>,
    mut rows: Vec<EpisodeRow>,
    seed: u64,
    wall_s: f64,
) -> Result<crate::report::Report> {
    // Method, then level, house and seed: the rows of two methods pair up episode by episode.
    rows.sort_by(|a, b| {
        (a.method_index(methods), a.level, &a.house, a.seed).cmp(&(
            b.method_index(methods),
            b.level,
            &b.house,
            b.seed,
        ))
    });
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let mut report = crate::report::Report::new(task, backend, methods, &rows, seed);
    report.needs_llm = needs_llm;
    report.answers = answers;
    crate::report::write_all(out, &report, &rows, wall_s)?;
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        args: BenchArgs,
    }

    fn backend_after(flag: &[&str]) -> (String, String) {
        let cli = Cli::try_parse_from(["bench"].iter().chain(flag)).unwrap();
        let mut c = CommonsenseParams {
            backend: "gateway".into(),
            ..CommonsenseParams::default()
        };
        if let Some(b) = cli.args.backend {
            b.apply(&mut c);
        }
        (c.backend, c.replay)
    }

    #[test]
    fn the_backend_flag_overrides_the_parameters() {
        let pair = |a: &str, b: &str| (a.to_string(), b.to_string());
        assert_eq!(backend_after(&[]), pair("gateway", "off"));
        assert_eq!(
            backend_after(&["--backend", "embedded"]),
            pair("embedded", "off")
        );
        assert_eq!(
            backend_after(&["--backend", "openai"]),
            pair("openai", "off")
        );
        assert_eq!(
            backend_after(&["--backend", "replay"]),
            pair("openai", "replay")
        );
        assert!(Cli::try_parse_from(["bench", "--backend", "oracle"]).is_err());
    }
}
