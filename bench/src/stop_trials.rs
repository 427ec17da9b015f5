//! Stop latency when the command stream ends the way it does on a robot, with the bridge
//! running as a node in its own zenoh session: the actuation peer killed (a separate
//! process, SIGKILL), and the zenoh session cut (the router gone). Each trial runs
//! commands for half a second and ends them; the latency is from the last command on
//! the network (as a bench observer received it) to the zero Twist at the robot side's
//! `/cmd_vel`. `cmar bench pulse` is the stand-in actuation peer: it publishes a constant
//! command at 10 Hz until it is killed.

use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::Receiver;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use cmar_fetch_ros1::{FetchRos1Config, FetchRos1Node, Shell};
use cmar_harness::{graphs, net, NetArgs};
use cmar_msgs::{CmdVel, Keys, Msg};
use cmar_node::{Input, Node};
use cmar_runtime::{Clock, Observer, RunOptions};

/// Twists the robot side received: (when, linear, angular).
pub type Twists = Arc<Mutex<Vec<(Instant, f64, f64)>>>;

/// `cmar bench pulse` options.
#[derive(clap::Args, Debug)]
pub struct PulseArgs {
    /// The robot whose `actuation/cmd_vel` to publish on.
    #[arg(long, default_value = "fetch")]
    pub robot: String,
    /// Forward speed of the command (m/s).
    #[arg(long, default_value_t = 0.3)]
    pub linear: f64,
    #[command(flatten)]
    pub net: NetArgs,
}

/// Publishes a constant command at 10 Hz until killed.
pub fn pulse(args: &PulseArgs) -> Result<()> {
    let keys = Keys::new(&args.robot)?;
    let observer = Observer::open(net::edge_config(&args.net)?, keys.clone(), "actuation")?;
    loop {
        // A cut router makes a put fail until the session is back: keep trying.
        let _ = observer.put(
            &keys.cmd_vel(),
            Msg::CmdVel(CmdVel {
                linear: args.linear,
                angular: 0.0,
            }),
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

pub struct StopFigures {
    pub killed: Vec<f64>,
    pub cut: Vec<f64>,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// The last arrival among `cmds` so far, updating `last`.
fn drain_last(cmds: &Receiver<Input>, last: &mut Option<Instant>) {
    while cmds.try_recv().is_ok() {
        *last = Some(Instant::now());
    }
}

/// Drains `cmds` every millisecond for `span`, so each command's arrival is known to a
/// millisecond.
fn watch(cmds: &Receiver<Input>, last: &mut Option<Instant>, span: Duration) {
    let until = Instant::now() + span;
    while Instant::now() < until {
        drain_last(cmds, last);
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// Waits until the robot side receives a moving Twist after `since`.
fn wait_moving(twists: &Twists, since: Instant, within: Duration) -> Result<()> {
    let deadline = Instant::now() + within;
    while Instant::now() < deadline {
        if lock(twists).iter().any(|(t, v, _)| *t > since && *v > 0.0) {
            return Ok(());
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    bail!("no moving Twist reached the robot side within {within:?}")
}

/// The first zero Twist after `after`, waiting up to 2 s.
fn wait_zero(twists: &Twists, after: Instant) -> Result<Instant> {
    let deadline = Instant::now() + Duration::from_secs(2);
    loop {
        let found = lock(twists)
            .iter()
            .find(|(t, v, w)| *t > after && *v == 0.0 && *w == 0.0)
            .map(|(t, _, _)| *t);
        if let Some(t) = found {
            return Ok(t);
        }
        if Instant::now() > deadline {
            bail!("no zero Twist within 2 s of the last command");
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

fn spawn_pulse(endpoint: &str, robot: &str) -> Result<Child> {
    let exe = std::env::current_exe().context("finding the cmar binary")?;
    Command::new(exe)
        .args(["bench", "pulse", "--robot", robot, "--endpoint", endpoint])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .context("starting the pulse peer")
}

/// Runs `trials` of each kind against the bridge on `config`'s master; `twists` is the
/// robot side's record.
pub fn run(config: &FetchRos1Config, twists: &Twists, trials: usize) -> Result<StopFigures> {
    let robot = "fetch";
    let keys = Keys::new(robot)?;
    let endpoint = format!("tcp/127.0.0.1:{}", net::free_port()?);
    let net = NetArgs {
        endpoint: Some(endpoint.clone()),
        ..NetArgs::plain("config/cmar.toml".into(), "config/zenoh".into())
    };
    let mut router = Some(net::open_router(&net)?);
    let (mut shell, link) = Shell::start(config.clone())?;
    let nodes: Vec<Box<dyn Node>> = vec![Box::new(FetchRos1Node::new(robot, link)?)];
    let (graph, _) = graphs::graph_of(&keys, &nodes)?;
    let stop: Arc<AtomicBool> = Arc::default();
    let options = RunOptions {
        clock: Clock::WallClock,
        ..RunOptions::default()
    };
    let handles = graphs::start_all(nodes, &graph, &keys, &net, &options, &stop)?;
    let observer = Observer::open(net::edge_config(&net)?, keys.clone(), "bench")?;
    let (_sub, cmds) = observer.subscribe(&keys.cmd_vel())?;

    let result = (|| -> Result<StopFigures> {
        let mut figures = StopFigures {
            killed: Vec::new(),
            cut: Vec::new(),
        };
        // The actuation peer killed.
        for _ in 0..trials {
            let started = Instant::now();
            let mut child = spawn_pulse(&endpoint, robot)?;
            let moving = wait_moving(twists, started, Duration::from_secs(15));
            let mut last = None;
            if moving.is_ok() {
                watch(&cmds, &mut last, Duration::from_millis(500));
            }
            let _ = child.kill();
            let _ = child.wait();
            moving?;
            // Commands already on their way still arrive: take the last of them.
            watch(&cmds, &mut last, Duration::from_millis(20));
            let last = last.ok_or_else(|| anyhow!("no command reached the observer"))?;
            figures
                .killed
                .push(wait_zero(twists, last)?.duration_since(last).as_secs_f64());
            std::thread::sleep(Duration::from_millis(300));
            while cmds.try_recv().is_ok() {}
        }
        // The session cut: one pulse peer throughout, the router closed and reopened.
        let mut child = spawn_pulse(&endpoint, robot)?;
        let cut = (|| -> Result<Vec<f64>> {
            let mut cut = Vec::new();
            for _ in 0..trials {
                if router.is_none() {
                    router = Some(net::open_router(&net)?);
                }
                let started = Instant::now();
                wait_moving(twists, started, Duration::from_secs(15))?;
                let mut last = None;
                watch(&cmds, &mut last, Duration::from_millis(500));
                drop(router.take());
                let cut_at = Instant::now();
                drain_last(&cmds, &mut last);
                let last = last.unwrap_or(cut_at);
                cut.push(wait_zero(twists, last)?.duration_since(last).as_secs_f64());
                while cmds.try_recv().is_ok() {}
            }
            Ok(cut)
        })();
        let _ = child.kill();
        let _ = child.wait();
        figures.cut = cut?;
        Ok(figures)
    })();
    stop.store(true, Ordering::SeqCst);
    // The executor's threads stop with the flag; a session without its router may take
    // its reconnect period to notice.
    if router.is_none() {
        router = net::open_router(&net).ok();
    }
    for h in handles {
        h.join()?;
    }
    shell.stop();
    drop(router);
    result
}
