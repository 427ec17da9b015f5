//! The operator's side of a running robot: send a task and follow it to its end
//! (`cmar task`, and the search of `cmar up --bridge fetch-ros1`), and see what is up
//! (`cmar status`). Both are zenoh clients of the robot's router, by default as the
//! deployment's `laptop` identity, which the access-control rules let publish tasks.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{bail, Result};
use cmar_msgs::{Keys, Msg, TargetSpec, TaskKind, TaskRequest, TaskState, TaskStatus};
use cmar_runtime::Observer;

use crate::deploy_config::{DeployConfig, DeployFile};
use crate::net::NetArgs;

/// Which deployment a command talks to.
#[derive(clap::Args, Clone, Debug)]
pub struct DeployTarget {
    #[command(flatten)]
    pub file: DeployFile,
    /// The identity this command connects as (its certificate in the file's certs).
    #[arg(long, default_value = "laptop")]
    pub identity: String,
    /// The robot's router, instead of the file's laptop.connect (on the robot itself:
    /// tls/localhost:7447).
    #[arg(long)]
    pub endpoint: Option<String>,
}

impl DeployTarget {
    /// The file, checked, and the network options of this command.
    pub fn open(&self) -> Result<(DeployConfig, NetArgs)> {
        let cfg = self.file.load()?;
        let endpoint = self.endpoint.as_deref().unwrap_or(&cfg.laptop.connect);
        let net = cfg.net(endpoint, &self.identity);
        Ok((cfg, net))
    }
}

#[derive(clap::Args, Clone, Debug)]
pub struct TaskArgs {
    /// What to find: an object category (`find the remote` and `remote` are the same
    /// task). Leave it out with --instruction.
    pub words: Vec<String>,
    /// A free-form instruction for the planner's reasoner to ground instead of a
    /// category ("I need something to drink from").
    #[arg(long, conflicts_with = "words")]
    pub instruction: Option<String>,
    /// Send the task and exit without following it.
    #[arg(long)]
    pub no_wait: bool,
    /// Give up following after this many seconds (the robot keeps searching).
    #[arg(long, default_value_t = 600.0)]
    pub timeout: f64,
    /// The planner's step limit (default: planner.step_limit of the file's params).
    #[arg(long)]
    pub step_limit: Option<u32>,
    #[command(flatten)]
    pub deploy: DeployTarget,
}

#[derive(clap::Args, Clone, Debug)]
pub struct StatusArgs {
    /// How long to listen for the nodes, the task and the base's safety status.
    #[arg(long, default_value_t = 3.0)]
    pub wait: f64,
    #[command(flatten)]
    pub deploy: DeployTarget,
}

/// The target a command line names: a leading "find", "the", "a" or "an" is dropped.
pub fn target_of(words: &[String], instruction: Option<&str>) -> Result<TargetSpec> {
    if let Some(text) = instruction {
        if text.trim().is_empty() {
            bail!("--instruction is empty");
        }
        return Ok(TargetSpec::Instruction(text.trim().to_string()));
    }
    let words: Vec<&str> = words
        .iter()
        .flat_map(|w| w.split_whitespace())
        .skip_while(|w| matches!(w.to_lowercase().as_str(), "find" | "the" | "a" | "an"))
        .collect();
    if words.is_empty() {
        bail!("name what to find (cmar task remote) or give --instruction");
    }
    Ok(TargetSpec::Category(words.join(" ")))
}

/// `cmar task`: sends the task and, unless --no-wait, follows it to its end; a search
/// that ends failed is an error (exit status 1), so scripts can tell.
pub fn task(args: &TaskArgs) -> Result<()> {
    let (cfg, net) = args.deploy.open()?;
    let params = crate::net::load_params(&cfg.params)?;
    let keys = Keys::new(&params.robot.id)?;
    let request = TaskRequest {
        task: TaskKind::Ios,
        target: target_of(&args.words, args.instruction.as_deref())?,
        step_limit: args.step_limit.unwrap_or(params.planner.step_limit),
    };
    let observer = Observer::open(crate::net::edge_config(&net)?, keys.clone(), "operator")?;
    let stop = crate::net::shutdown_flag()?;
    if args.no_wait {
        observer.put(&keys.task_request(), Msg::TaskRequest(request.clone()))?;
        println!("sent: {}", describe(&request.target));
        return Ok(());
    }
    let names = crate::roles::graph_names(&params, &cfg.planner)?;
    crate::episode::wait_alive(&observer, &names, Duration::from_secs(30))?;
    let status = follow_task(&observer, &keys, request, args.timeout, &stop)?;
    match status.state {
        TaskState::Failed(_) => bail!("the search failed"),
        _ => Ok(()),
    }
}

fn describe(target: &TargetSpec) -> String {
    match target {
        TargetSpec::Category(c) => format!("find `{c}`"),
        TargetSpec::Instruction(i) => format!("instruction {i:?}"),
    }
}

/// Sends `request` and prints the planner's decisions, the base's safety changes and the
/// end, which it returns: the planner's first terminal status after this task began.
/// The planner repeats its last status every tick and a status names no task, so a
/// terminal status counts only once this task has been seen running (or it ended at
/// step 0: refused at once).
pub fn follow_task(
    observer: &Observer,
    keys: &Keys,
    request: TaskRequest,
    timeout_s: f64,
    stop: &AtomicBool,
) -> Result<TaskStatus> {
    let (_sub, statuses) = observer.subscribe(&keys.task_status())?;
    let (_ssub, safety) = observer.subscribe(&keys.safety_status())?;
    let (_psub, plans) = observer.subscribe(&keys.plan())?;
    let what = describe(&request.target);
    observer.put(&keys.task_request(), Msg::TaskRequest(request))?;
    eprintln!("cmar: {what}");
    let started = Instant::now();
    let limit = Duration::from_secs_f64(timeout_s);
    let mut running = false;
    let mut fallbacks = 0;
    loop {
        if stop.load(Ordering::SeqCst) {
            bail!("interrupted (the robot goes on with the task)");
        }
        if started.elapsed() > limit {
            bail!("the search did not end within {limit:?}");
        }
        for input in safety.try_iter() {
            if let Msg::Safety(s) = input.stamped.msg {
                eprintln!(
                    "cmar: base {}",
                    if s.stopped {
                        format!("held: {}", s.reason)
                    } else {
                        "released".to_string()
                    }
                );
            }
        }
        for input in plans.try_iter() {
            if let Msg::PlanDecision(d) = &input.stamped.msg {
                eprintln!("  {}", crate::episode::decision_line(d));
            }
        }
        let Ok(input) = statuses.recv_timeout(Duration::from_millis(50)) else {
            continue;
        };
        let Msg::TaskStatus(s) = input.stamped.msg else {
            continue;
        };
        if running && s.fallbacks > fallbacks {
            fallbacks = s.fallbacks;
            eprintln!(
                "cmar: the embedded fallback has answered {fallbacks} of {} reasoner \
                 questions (the LLM was absent, late or wrong)",
                s.reasoner_calls
            );
        }
        match &s.state {
            TaskState::Running => running = true,
            _ if !running && s.steps > 0 => {} // the previous task's end, repeated
            TaskState::Done { instance } => {
                println!(
                    "done: found (instance {instance:?}) after {} steps, {:.1} s{}",
                    s.steps,
                    started.elapsed().as_secs_f64(),
                    reasoner_use(&s)
                );
                return Ok(s);
            }
            TaskState::Failed(why) => {
                println!("failed after {} steps: {why}{}", s.steps, reasoner_use(&s));
                return Ok(s);
            }
        }
    }
}

/// What a task asked of its reasoner, as `cmar task` and `cmar status` print it: nothing
/// when it asked nothing.
fn reasoner_use(s: &TaskStatus) -> String {
    match (s.reasoner_calls, s.fallbacks) {
        (0, 0) => String::new(),
        (calls, 0) => format!("; {calls} reasoner calls"),
        (calls, f) => format!("; {calls} reasoner calls, {f} answered by the embedded fallback"),
    }
}

/// `cmar status`: which of the deployment's nodes are alive (and the detector), the
/// latest task status and the base's safety status. Exit status 1 when a node of the
/// graph is missing.
pub fn status(args: &StatusArgs) -> Result<()> {
    let (cfg, net) = args.deploy.open()?;
    let params = crate::net::load_params(&cfg.params)?;
    let keys = Keys::new(&params.robot.id)?;
    let observer = Observer::open(crate::net::edge_config(&net)?, keys.clone(), "status")?;
    let (_sub, statuses) = observer.subscribe(&keys.task_status())?;
    let (_ssub, safety) = observer.subscribe(&keys.safety_status())?;
    let wait = Duration::from_secs_f64(args.wait.max(0.5));
    let alive = observer.alive_nodes(wait)?;
    let names = crate::roles::graph_names(&params, &cfg.planner)?;
    let up = names.iter().filter(|n| alive.contains(n)).count();
    println!(
        "nodes: {up}/{} alive on {}",
        names.len(),
        net.endpoint.as_deref().unwrap_or("?")
    );
    for n in &names {
        println!(
            "  {n:<12} {}",
            if alive.contains(n) {
                "alive"
            } else {
                "MISSING"
            }
        );
    }
    for n in alive.iter().filter(|n| !names.contains(n)) {
        println!("  {n:<12} alive (outside the graph)");
    }
    // Both are published every tick while the nodes run; wait a little for one of each.
    let deadline = Instant::now() + wait;
    let (mut task, mut base) = (None, None);
    while Instant::now() < deadline && (task.is_none() || base.is_none()) {
        for input in statuses.try_iter() {
            if let Msg::TaskStatus(s) = input.stamped.msg {
                task = Some(s);
            }
        }
        for input in safety.try_iter() {
            if let Msg::Safety(s) = input.stamped.msg {
                base = Some(s);
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    match task {
        Some(s) => println!(
            "task: {} after {} steps{}",
            match &s.state {
                TaskState::Running => "running".to_string(),
                TaskState::Done { instance } => format!("done: found (instance {instance:?})"),
                TaskState::Failed(why) => format!("failed: {why}"),
            },
            s.steps,
            reasoner_use(&s)
        ),
        None => println!("task: no status heard"),
    }
    match base {
        Some(s) if s.stopped => println!("base: held: {}", s.reason),
        Some(_) => println!("base: free"),
        None => println!("base: no safety status heard"),
    }
    if up < names.len() {
        bail!(
            "{} of {} nodes are not alive",
            names.len() - up,
            names.len()
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn words(s: &str) -> Vec<String> {
        s.split(' ').map(String::from).collect()
    }

    #[test]
    fn a_leading_find_the_is_dropped() {
        let t = target_of(&words("find the remote"), None).unwrap();
        assert_eq!(t, TargetSpec::Category("remote".into()));
        let t = target_of(&words("toilet paper"), None).unwrap();
        assert_eq!(t, TargetSpec::Category("toilet paper".into()));
        let t = target_of(&[], Some(" something to drink from ")).unwrap();
        assert_eq!(t, TargetSpec::Instruction("something to drink from".into()));
        assert!(target_of(&words("find the"), None).is_err());
        assert!(target_of(&[], Some("  ")).is_err());
    }
}
