//! `cmar episode`: one object-search episode through the whole robot graph, under the
//! lockstep executor or over zenoh (every node in its own session), with the paper's
//! metrics computed from the bridge's ground truth.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use cmar_commonsense::Reasoner;
use cmar_msgs::{GroundTruth, Keys, Msg, Pose2, SimControl, SimReply, TaskState, TaskStatus};
use cmar_node::lockstep::StepOutcome;
use cmar_node::{Lockstep, Params};
use cmar_runtime::{Observer, RunOptions};
use cmar_sim::{Episode, Scene};
use serde::Serialize;
use zenoh::Wait;

use crate::graphs;

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Executor {
    /// All nodes in one thread over an in-memory bus (deterministic, fast).
    Lockstep,
    /// Every node in its own zenoh session, through an in-process router on loopback.
    Zenoh,
}

#[derive(clap::Args, Debug)]
pub struct EpisodeArgs {
    /// Scene file (JSON); the episode is drawn from it with --target and --seed.
    #[arg(long, default_value = "config/scenes/fixture_house.json")]
    pub scene: PathBuf,
    /// Target object category.
    #[arg(long, default_value = "mug")]
    pub target: String,
    /// An episode file instead of --scene/--target/--seed.
    #[arg(long)]
    pub episode: Option<PathBuf>,
    /// An open-vocabulary instruction instead of --target ("I am thirsty, find me a
    /// drink"): success is seeing any object that satisfies it.
    #[arg(long, conflicts_with = "episode")]
    pub instruction: Option<String>,
    /// The categories that satisfy --instruction (ground truth for the sim's success
    /// rule); by default looked up in --instructions.
    #[arg(long, value_delimiter = ',', requires = "instruction")]
    pub accept: Vec<String>,
    /// The ground-truth table of known instructions.
    #[arg(long, default_value = "config/instructions.toml")]
    pub instructions: PathBuf,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Planner: a method id of the benchmark (cmar, cmar-no-area-opt, cmar-random-order,
    /// cmar-greedy-order, moma-llm, moma-llm-hydra, moma-llm-f3dsg, esc, greedy, random).
    #[arg(long, default_value = "cmar")]
    pub planner: String,
    #[arg(long, value_enum, default_value = "lockstep")]
    pub executor: Executor,
    /// Print every decision and actuation status as it happens (lockstep).
    #[arg(long)]
    pub verbose: bool,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Draw the episode (BEV map, path, opened containers, targets) to this PNG.
    #[arg(long)]
    pub render: Option<PathBuf>,
    /// The embedded reasoner's placement prior, overriding `commonsense.prior`: embedded,
    /// oracle (the world generator's own tables) or mix:λ (λ·oracle + (1 − λ)·embedded).
    #[arg(long, value_name = "PRIOR")]
    pub prior: Option<cmar_commonsense::Prior>,
    /// Record every payload of the episode on the robot's keys into this MCAP file
    /// (`cmar record`'s format). Needs `--executor zenoh`: lockstep has no bus.
    #[arg(long, value_name = "FILE")]
    pub record: Option<PathBuf>,
    /// Serve the episode to the Foxglove app on this port of 127.0.0.1 (`cmar view`'s
    /// channels; 0 picks a free port). Needs `--executor zenoh`.
    #[arg(long, value_name = "PORT")]
    pub view: Option<u16>,
    /// With --view: before the robot starts, wait up to this many seconds for a Foxglove
    /// client to subscribe to every channel.
    #[arg(long, value_name = "SECONDS", requires = "view")]
    pub view_wait: Option<f64>,
    #[command(flatten)]
    pub net: crate::net::NetArgs,
}

/// The paper's metrics of one episode.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Outcome {
    pub success: bool,
    pub spl: f64,
    /// Object interactions: opening actions.
    pub oi: u32,
    /// Distance travelled (m).
    pub dt: f64,
    /// High-level decisions.
    pub steps: u32,
    pub ticks: u64,
    pub wall_s: f64,
    pub failure: Option<String>,
    pub shortest_path: Option<f64>,
    /// Scene ids of what the robot opened.
    pub opened: Vec<String>,
    pub reasoner_calls: u32,
    pub tokens: u64,
}

impl Outcome {
    /// The one-line human form: `success … SPL … OI … DT … (failure)`.
    pub fn line(&self) -> String {
        format!(
            "success {}  SPL {:.3}  OI {}  DT {:.2} m  steps {}  ticks {}  wall {:.2} s{}",
            self.success,
            self.spl,
            self.oi,
            self.dt,
            self.steps,
            self.ticks,
            self.wall_s,
            self.failure
                .as_ref()
                .map(|f| format!("  ({f})"))
                .unwrap_or_default()
        )
    }
}

/// Success needs the planner's done() *and* a target seen by the bridge's rule.
pub fn outcome(status: &TaskStatus, gt: &GroundTruth, wall_s: f64) -> Outcome {
    let failure = match &status.state {
        TaskState::Done { .. } if gt.target_seen => None,
        TaskState::Done { .. } => Some("done() without having seen the target".to_string()),
        TaskState::Failed(reason) => Some(reason.clone()),
        TaskState::Running => Some("still running at the tick limit".to_string()),
    };
    let success = failure.is_none();
    let spl = match (success, gt.shortest_path) {
        (true, Some(l)) => l / l.max(gt.distance_travelled).max(1e-9),
        _ => 0.0,
    };
    Outcome {
        success,
        spl,
        oi: gt.object_interactions,
        dt: gt.distance_travelled,
        steps: status.steps,
        ticks: gt.tick,
        wall_s,
        failure,
        shortest_path: gt.shortest_path,
        opened: gt.opened.clone(),
        reasoner_calls: status.reasoner_calls,
        tokens: status.tokens,
    }
}

/// What a lockstep run leaves for rendering.
pub struct Trace {
    pub trajectory: Vec<Pose2>,
    /// The planner's decisions in order, `step: action`.
    pub decisions: Vec<String>,
    pub bev: Option<Arc<cmar_msgs::BevMap>>,
    /// Scene ids of the containers opened, in the order they were opened (under
    /// lockstep; a zenoh run's trace is re-run under lockstep for its picture).
    pub opened: Vec<String>,
}

pub fn load_episode(args: &EpisodeArgs, params: &Params) -> Result<Episode> {
    match &args.episode {
        Some(path) => Ok(Episode::load(path)?),
        None => {
            let scene = Scene::load(&args.scene)?;
            let Some(text) = &args.instruction else {
                return Ok(Episode::ios(scene, &args.target, args.seed, &params.fetch)?);
            };
            let accepted = crate::instructions::accepted(text, &args.accept, &args.instructions)?;
            // The start is drawn away from the first accepted category in the scene.
            let first = accepted
                .iter()
                .find(|c| scene.has_category(c))
                .cloned()
                .ok_or_else(|| {
                    anyhow!(
                        "no object satisfying `{text}` ({}) is in {}",
                        accepted.join(", "),
                        args.scene.display()
                    )
                })?;
            let ep = Episode::ios(scene, &first, args.seed, &params.fetch)?;
            Ok(ep.with_instruction(text, &accepted)?)
        }
    }
}

fn terminal(status: &Option<TaskStatus>) -> bool {
    status.as_ref().is_some_and(|s| s.state.is_terminal())
}

/// Runs an episode under the lockstep executor.
/// `reasoner`: a shared Reasoner (benchmarks); `None` builds the configured one.
pub fn run_lockstep(
    params: &Params,
    episode: &Episode,
    planner: &str,
    reasoner: Option<Arc<dyn Reasoner>>,
    verbose: bool,
) -> Result<(Outcome, Trace)> {
    let started = Instant::now();
    let keys = Keys::new(&params.robot.id)?;
    let nodes = graphs::robot_nodes(&keys, params, Some(episode.clone()), planner, reasoner)?;
    let mut bus = Lockstep::new(nodes, &keys.sim_all())?;
    let status_tap = bus.tap(&keys.task_status());
    let odom_tap = bus.tap(&keys.odom());
    let bev_tap = bus.tap(&keys.bev());
    let plan_tap = bus.tap(&keys.plan());
    let articulate_tap = bus.tap(&keys.articulate());
    // What was open at each open request: the order containers were opened in.
    let mut open_snapshots: Vec<Vec<String>> = Vec::new();
    let log_taps = if verbose {
        vec![
            bus.tap(&keys.plan()),
            bus.tap(&keys.goal()),
            bus.tap(&keys.actuation_status()),
            bus.tap(&keys.cmd_vel()),
            bus.tap(&keys.odom()),
        ]
    } else {
        Vec::new()
    };
    let mut status = None;
    let mut trace = Trace {
        trajectory: Vec::new(),
        decisions: Vec::new(),
        bev: None,
        opened: Vec::new(),
    };
    loop {
        let step = bus.step();
        for input in bus.drain_tap(status_tap) {
            if let Msg::TaskStatus(s) = input.stamped.msg {
                status = Some(s);
            }
        }
        for input in bus.drain_tap(odom_tap) {
            if let Msg::Odometry(o) = input.stamped.msg {
                trace.trajectory.push(o.pose);
            }
        }
        if !bus.drain_tap(articulate_tap).is_empty() {
            if let Ok(Msg::GroundTruth(gt)) = bus.query(&keys.ground_truth(), None) {
                open_snapshots.push(gt.opened.clone());
            }
        }
        for input in bus.drain_tap(plan_tap) {
            if let Msg::PlanDecision(d) = &input.stamped.msg {
                trace.decisions.push(decision_line(d));
            }
        }
        for &tap in &log_taps {
            for input in bus.drain_tap(tap) {
                eprintln!(
                    "tick {:>5} {:<22} {:?}",
                    input.stamped.tick,
                    input.key.rsplit('/').take(2).collect::<Vec<_>>().join("<"),
                    input.stamped.msg
                );
            }
        }
        if let Some(input) = bus.drain_tap(bev_tap).pop() {
            if let Msg::BevMap(b) = input.stamped.msg {
                trace.bev = Some(b);
            }
        }
        match step {
            StepOutcome::Ticked(_) if !terminal(&status) => {}
            _ => break,
        }
    }
    // One more tick lets the bridge see the terminal status and freeze its metrics.
    bus.step();
    let gt = match bus.query(&keys.ground_truth(), None)? {
        Msg::GroundTruth(gt) => gt,
        other => bail!("ground truth answered with {}", other.schema()),
    };
    let status = status.ok_or_else(|| anyhow!("the planner never reported a task status"))?;
    open_snapshots.push(gt.opened.clone());
    trace.opened =
        cmar_sim::episode_picture::first_appearances(open_snapshots.iter().map(|s| s.as_slice()));
    Ok((
        outcome(&status, &gt, started.elapsed().as_secs_f64()),
        trace,
    ))
}

/// A decision as the episode traces list it.
pub fn decision_line(d: &cmar_msgs::PlanDecision) -> String {
    format!("{}: {}", d.step, d.action)
}

/// Runs an episode over zenoh: an in-process router, every node in its own session, and
/// a supervisor session that resets the bridge, waits for the end and reads the metrics.
pub fn run_zenoh(args: &EpisodeArgs, params: &Params, episode: &Episode) -> Result<Outcome> {
    let mut net = args.net.clone();
    let port = net
        .endpoint
        .is_none()
        .then(crate::net::free_port)
        .transpose()?;
    if let Some(port) = port {
        net.endpoint = Some(format!("tcp/127.0.0.1:{port}"));
    }
    let _router = crate::net::open_router(&net)?;
    let keys = Keys::new(&params.robot.id)?;
    // Recording starts before any node, so the file holds the episode from tick 0.
    let recording = match &args.record {
        Some(path) => {
            let session = zenoh::open(crate::net::edge_config(&net)?)
                .wait()
                .map_err(|e| anyhow!("opening the recorder's zenoh session: {e}"))?;
            let exprs = crate::record::default_keys(&keys);
            let recorder =
                crate::record::Recorder::start(&session, &exprs, path, &params.robot.id)?;
            // What `cmar replay --into` needs to re-run a node as it ran.
            let text = toml::to_string(params).context("writing the parameters as TOML")?;
            recorder.attach(
                crate::record::PARAMS_ATTACHMENT,
                "application/toml",
                text.into_bytes(),
            )?;
            recorder.attach(
                crate::record::PLANNER_ATTACHMENT,
                "text/plain",
                args.planner.clone().into_bytes(),
            )?;
            Some((session, recorder))
        }
        None => None,
    };
    let viewing = match args.view {
        Some(port) => Some(start_view(&net, &keys, port, args.view_wait)?),
        None => None,
    };
    // The wall time counts from here: a viewer's wait for its client is not the episode's.
    let started = Instant::now();
    let nodes = graphs::robot_nodes(
        &keys,
        params,
        None,
        &args.planner,
        graphs::reasoner_for(&args.planner, params, Some(&args.net))?,
    )?;
    let (graph, names) = graphs::graph_of(&keys, &nodes)?;
    let stop = Arc::new(AtomicBool::new(false));
    let handles = graphs::start_all(nodes, &graph, &keys, &net, &RunOptions::default(), &stop)?;
    let result = supervise(&net, &keys, &names, episode, params, started);
    stop.store(true, Ordering::SeqCst);
    for h in handles {
        h.join()?;
    }
    if let (Some((_session, recorder)), Some(path)) = (recording, &args.record) {
        let counts = recorder.finish()?;
        eprintln!(
            "{}",
            crate::record::describe(&counts, path, started.elapsed().as_secs_f64())
        );
    }
    if let Some((_session, viewer)) = viewing {
        eprintln!("{}", crate::view::describe(&viewer.finish()?, None));
    }
    result
}

/// The Foxglove viewer of `--view`, attached before any node starts.
fn start_view(
    net: &crate::net::NetArgs,
    keys: &Keys,
    port: u16,
    wait: Option<f64>,
) -> Result<(zenoh::Session, crate::view::Viewer)> {
    let session = zenoh::open(crate::net::edge_config(net)?)
        .wait()
        .map_err(|e| anyhow!("opening the viewer's zenoh session: {e}"))?;
    let mut viewer = crate::view::Viewer::serve(
        keys,
        &crate::view::ViewOptions {
            host: "127.0.0.1".into(),
            port,
            mcap: None,
            max_rate: crate::view::DEFAULT_MAX_RATE,
        },
    )?;
    viewer.attach(&session)?;
    eprintln!(
        "Foxglove WebSocket server on ws://127.0.0.1:{}",
        viewer.port()
    );
    if let Some(seconds) = wait {
        if !viewer.wait_subscribed(Duration::from_secs_f64(seconds)) {
            eprintln!("no Foxglove client subscribed within {seconds} s; starting anyway");
        }
    }
    Ok((session, viewer))
}

pub fn supervise(
    net: &crate::net::NetArgs,
    keys: &Keys,
    names: &[String],
    episode: &Episode,
    params: &Params,
    started: Instant,
) -> Result<Outcome> {
    let observer = Observer::open(crate::net::edge_config(net)?, keys.clone(), "supervisor")?;
    wait_alive(&observer, names, Duration::from_secs(30))?;
    let (_sub, statuses) = observer.subscribe(&keys.task_status())?;
    let (_lsub, lost) = liveliness_losses(&observer, keys)?;
    let reply = observer.query(
        &keys.sim_control(),
        Some(Msg::SimControl(SimControl::Reset {
            episode_json: episode.to_json(),
        })),
        Duration::from_secs(10),
    )?;
    if let Msg::SimReply(SimReply::Error(e)) = reply {
        bail!("the bridge refused the episode: {e}");
    }
    // Wall-clock guard: generous, an episode over loopback runs faster than real time.
    let limit = Duration::from_secs_f64((params.sim.max_ticks as f64 * params.sim.dt).max(60.0));
    let mut status: Option<TaskStatus> = None;
    while !terminal(&status) {
        if started.elapsed() > limit {
            bail!("episode did not end within {limit:?}");
        }
        if let Ok(node) = lost.try_recv() {
            if !names.contains(&node) {
                // A node outside the graph (a dashboard, a map watcher, a task client)
                // comes and goes as it likes; the episode does not hang on it.
                tracing::info!(node = %node, "a node outside the graph left");
                continue;
            }
            let gt = ground_truth(&observer, keys).unwrap_or_default();
            let status = TaskStatus {
                state: TaskState::Failed(format!("node `{node}` lost its liveliness")),
                steps: status.map(|s| s.steps).unwrap_or(0),
                reasoner_calls: 0,
                tokens: 0,
                fallbacks: 0,
            };
            return Ok(outcome(&status, &gt, started.elapsed().as_secs_f64()));
        }
        if let Ok(input) = statuses.recv_timeout(Duration::from_millis(20)) {
            if let Msg::TaskStatus(s) = input.stamped.msg {
                status = Some(s);
            }
        }
    }
    // The bridge freezes its metrics at the tick after the terminal status.
    let status = status.ok_or_else(|| anyhow!("no task status"))?;
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let gt = ground_truth(&observer, keys)?;
        if gt.finished || Instant::now() > deadline {
            let _ = observer.query(
                &keys.sim_control(),
                Some(Msg::SimControl(SimControl::Stop)),
                Duration::from_secs(5),
            );
            return Ok(outcome(&status, &gt, started.elapsed().as_secs_f64()));
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Waits until every node of `names` has declared its liveliness token.
pub fn wait_alive(observer: &Observer, names: &[String], within: Duration) -> Result<()> {
    let deadline = Instant::now() + within;
    loop {
        let alive = observer.alive_nodes(Duration::from_millis(500))?;
        if names.iter().all(|n| alive.contains(n)) {
            return Ok(());
        }
        if Instant::now() > deadline {
            bail!("nodes did not come up: expected {names:?}, alive {alive:?}");
        }
    }
}

fn ground_truth(observer: &Observer, keys: &Keys) -> Result<GroundTruth> {
    match observer.query(&keys.ground_truth(), None, Duration::from_secs(5))? {
        Msg::GroundTruth(gt) => Ok(gt),
        other => bail!("ground truth answered with {}", other.schema()),
    }
}

/// Names of nodes whose liveliness token disappears.
fn liveliness_losses(
    observer: &Observer,
    keys: &Keys,
) -> Result<(
    zenoh::pubsub::Subscriber<()>,
    std::sync::mpsc::Receiver<String>,
)> {
    let (tx, rx) = std::sync::mpsc::channel();
    let k = keys.clone();
    let sub = observer
        .session()
        .liveliness()
        .declare_subscriber(keys.alive_all())
        .callback(move |sample| {
            if sample.kind() == zenoh::sample::SampleKind::Delete {
                if let Some(node) = k.node_of(sample.key_expr().as_str(), "alive") {
                    let _ = tx.send(node.to_string());
                }
            }
        })
        .wait()
        .map_err(|e| anyhow!("watching liveliness: {e}"))?;
    Ok((sub, rx))
}

pub fn run(args: &EpisodeArgs) -> Result<()> {
    run_with(args, args.executor)
}

pub fn run_with(args: &EpisodeArgs, executor: Executor) -> Result<()> {
    let mut params = crate::net::load_params(&args.net.params)?;
    if let Some(prior) = args.prior {
        params.commonsense.prior = prior.to_string();
    }
    let episode = load_episode(args, &params)?;
    if args.record.is_some() && executor != Executor::Zenoh {
        bail!("--record needs --executor zenoh: the lockstep executor has no bus to record");
    }
    if args.view.is_some() && executor != Executor::Zenoh {
        bail!("--view needs --executor zenoh: the lockstep executor has no bus to watch");
    }
    let (outcome, trace) = match executor {
        Executor::Lockstep => {
            let (o, t) = run_lockstep(&params, &episode, &args.planner, None, args.verbose)?;
            (o, Some(t))
        }
        Executor::Zenoh => (run_zenoh(args, &params, &episode)?, None),
    };
    if let Some(path) = &args.render {
        let trace = match trace {
            Some(t) => t,
            None => run_lockstep(&params, &episode, &args.planner, None, false)?.1,
        };
        // No wall time: the same episode draws the same picture.
        let title = format!(
            "{}: {} with {} - {}, SPL {:.3}, OI {}, DT {:.2} m{}",
            episode.scene.name,
            asked(&episode),
            args.planner,
            if outcome.success {
                "found"
            } else {
                "not found"
            },
            outcome.spl,
            outcome.oi,
            outcome.dt,
            outcome
                .failure
                .as_ref()
                .map(|f| format!(" ({f})"))
                .unwrap_or_default()
        );
        render(&episode, &trace, &title, path)?;
    }
    if args.json {
        println!("{}", serde_json::to_string(&outcome)?);
    } else {
        println!(
            "{} {} from ({:.2}, {:.2}) with {} over {:?}",
            episode.scene.name,
            asked(&episode),
            episode.start.x,
            episode.start.y,
            args.planner,
            executor
        );
        println!("{}", outcome.line());
    }
    Ok(())
}

fn render(episode: &Episode, trace: &Trace, title: &str, path: &PathBuf) -> Result<()> {
    let targets: Vec<String> = episode
        .scene
        .objects
        .iter()
        .filter(|o| o.category == episode.target)
        .map(|o| o.id.clone())
        .collect();
    let img = cmar_sim::episode_picture::episode_picture(
        &episode.scene,
        &cmar_sim::episode_picture::EpisodeMarks {
            trajectory: &trace.trajectory,
            opened: &trace.opened,
            targets: &targets,
            bev: trace.bev.as_deref(),
            title,
        },
    );
    img.save(path)
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// What the episode asks for, as the episode commands print it.
pub fn asked(episode: &Episode) -> String {
    match &episode.instruction {
        Some(text) => format!(
            "instruction {text:?} (accepts {})",
            episode.accepted().join(", ")
        ),
        None => format!("target {:?}", episode.target),
    }
}
