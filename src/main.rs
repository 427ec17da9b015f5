//! `cmar`: the command line of the cmar robot runtime. Wiring only: every capability
//! lives in a library crate (runtime/, plugins/, sim_bridge/).

mod bench_transport;
mod deploy;
mod episode;
mod graphs;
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
    /// Benchmarks.
    #[command(subcommand)]
    Bench(BenchCommand),
}

#[derive(Subcommand)]
enum BenchCommand {
    /// Zenoh transport: latency and throughput of raw zenoh and of the cmar executor.
    Transport(bench_transport::TransportArgs),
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
        Command::Bench(BenchCommand::Transport(args)) => bench_transport::run(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
