//! `cmar`: the command line of the cmar robot runtime. Wiring only: every capability
//! lives in a library crate (runtime/, plugins/, sim_bridge/).

mod bench;
mod bench_fuzz;
mod bench_map;
mod bench_render;
mod bench_transport;
mod bridge_cmd;
mod commonsense_cmd;
mod deploy;
mod episode;
mod eval_cmd;
mod eval_containers;
mod eval_overlap;
mod eval_segments;
mod graphs;
mod houses;
mod instructions;
mod llm_gateway;
mod scene_cmd;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// CMAR-search robot runtime: find objects in large, changing homes.
#[derive(Parser)]
#[command(name = "cmar", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// Options shared by the commands that open zenoh sessions.
#[derive(clap::Args, Clone, Debug)]
pub struct NetArgs {
    /// Algorithm parameters (TOML).
    #[arg(long, default_value = "config/cmar.toml")]
    pub params: PathBuf,
    /// Zenoh configuration directory (router.json5, robot-peer.json5, edge-peer.json5).
    #[arg(long, default_value = "config/zenoh")]
    pub zenoh_dir: PathBuf,
    /// Router endpoint, replacing the configured one (e.g. tcp/127.0.0.1:7447).
    #[arg(long)]
    pub endpoint: Option<String>,
}

#[derive(Subcommand)]
enum Command {
    /// Run a zenoh router (listening where config/zenoh/router.json5 says).
    Router {
        #[command(flatten)]
        net: NetArgs,
    },
    /// Run one node of a graph as its own process, in its own zenoh session.
    Peer(deploy::PeerArgs),
    /// Run every node of a graph, each in its own zenoh session, plus an in-process router.
    Up(deploy::UpArgs),
    /// Run one object-search episode through the whole robot graph.
    Episode(episode::EpisodeArgs),
    /// Scene files.
    #[command(subcommand)]
    Scene(scene_cmd::SceneCommand),
    /// Episode files: seeded IOS / NTS / TR suites.
    #[command(subcommand)]
    Episodes(scene_cmd::EpisodesCommand),
    /// The paper's evaluation tables on scene files.
    #[command(subcommand)]
    Eval(eval_cmd::EvalCommand),
    /// Benchmarks.
    #[command(subcommand)]
    Bench(BenchCommand),
}

#[derive(Subcommand)]
enum BenchCommand {
    /// Table III: interactive object search, every method on the same seeded episodes.
    Ios(bench::BenchArgs),
    /// Table IV: search for a new object in a known house, per memory level.
    Nts(bench::BenchArgs),
    /// Table V: re-find a relocated object, per memory level.
    Tr(bench::BenchArgs),
    /// Two runs of one suite side by side: identical rows and paired differences per method.
    Compare(bench::compare::CompareArgs),
    /// Zenoh transport: latency and throughput of raw zenoh and of the cmar executor.
    Transport(bench_transport::TransportArgs),
    /// Mapping: one frame's BEV update, Voronoi rebuild, rooms and frontiers, against the
    /// Python reference.
    Map(bench_map::MapBenchArgs),
    /// Head camera: frame time on each house's tour, and a checksum of the frames.
    Render(bench_render::RenderBenchArgs),
    /// Commonsense: embedding latency and receptacle ranking accuracy.
    Commonsense(commonsense_cmd::CommonsenseArgs),
    /// Decoders and parsers under seeded mutations: panics, aborts, the slowest decode.
    Fuzz(bench_fuzz::FuzzArgs),
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")),
        )
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Router { net } => deploy::router(&net),
        Command::Peer(args) => deploy::peer(&args),
        Command::Up(args) => deploy::up(&args),
        Command::Episode(args) => episode::run(&args),
        Command::Scene(cmd) => scene_cmd::run(&cmd),
        Command::Episodes(cmd) => scene_cmd::run_episodes(&cmd),
        Command::Eval(cmd) => eval_cmd::run(&cmd),
        Command::Bench(BenchCommand::Transport(args)) => bench_transport::run(&args),
        Command::Bench(BenchCommand::Ios(args)) => bench::run(cmar_sim::Task::Ios, &args),
        Command::Bench(BenchCommand::Nts(args)) => bench::run(cmar_sim::Task::Nts, &args),
        Command::Bench(BenchCommand::Tr(args)) => bench::run(cmar_sim::Task::Tr, &args),
        Command::Bench(BenchCommand::Compare(args)) => bench::compare::run(&args),
        Command::Bench(BenchCommand::Map(args)) => bench_map::run(&args),
        Command::Bench(BenchCommand::Render(args)) => bench_render::run(&args),
        Command::Bench(BenchCommand::Commonsense(args)) => commonsense_cmd::run(&args),
        Command::Bench(BenchCommand::Fuzz(args)) => bench_fuzz::run(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
