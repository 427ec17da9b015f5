//! Faults across a real link between the robot and a laptop (the faults a, b, c
//! and e). Each test makes a network namespace for the laptop: the robot's side runs
//! here and `cmar deploy laptop` inside the namespace, so its only way to the robot is
//! that link (`netns::deployment`).
//!
//! - A cut: a veth pair whose laptop end goes down for 2 s while the base moves, several
//!   times in one search (`CMAR_LINK_CUTS`, default 3). The robot must brake by itself
//!   each time (the planner's status goes silent; actuation brakes and holds), stay
//!   still while the link is down, and the same search must end found once it is back.
//!   Each cut prints when the braking ramp began and when the base stood still.
//! - A narrow link: the veth pair shaped to `NARROW_KBIT` each way (`tc qdisc ... tbf`);
//!   the search must end found.
//! - Latency and loss: two TUN devices joined by the test's own forwarder, 100 ms each
//!   way and 2 % of the packets dropped each way; the search must end found.
//! - The robot's router killed and started again: every peer must re-join it.
//! - The laptop killed (SIGKILL) and started again in its namespace: its planner takes
//!   back its objects, map and task from the robot's memory store across the link, and
//!   the same search ends found.
//!
//! The LLM gateway killed (fault d) is `tests/gateway_fault.rs`, on the same deployment.
//!
//! Needs root (ip netns, /dev/net/tun), roscore and the venv; without them it prints why
//! and passes, except under `CI=true`, where all must be there.

mod common;
mod netns;

use std::time::{Duration, Instant};

use cmar_msgs::{Keys, Msg};
use netns::deployment::{can_run, skip_without_namespace, veth_or_skip, Deployment, NAMES};

/// The narrow link's rate each way, kbit/s (`CMAR_LINK_KBIT` to try another).
const NARROW_KBIT: u32 = 500;

/// The variable `name` parsed, else `default`.
fn env_or<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name)
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

/// How hard the base is commanded: linear plus angular magnitude.
fn effort(m: &Msg) -> f64 {
    match m {
        Msg::CmdVel(c) => c.linear.abs() + c.angular.abs(),
        _ => 0.0,
    }
}

/// Of commands `(since the cut, effort)` while the link was down: when the final braking
/// ramp began (the first of the strictly falling run that ends at a standstill) and when
/// the base stood still; None when it never stood still.
fn braking(samples: &[(Duration, f64)]) -> Option<(Duration, Duration)> {
    let still = samples.iter().position(|&(_, v)| v < 1e-9)?;
    let mut start = still;
    while start > 0 && samples[start - 1].1 > samples[start].1 {
        start -= 1;
    }
    // The ramp's first command is the first one below what was commanded before it.
    let onset = samples[(start + 1).min(still)].0;
    Some((onset, samples[still].0))
}

#[test]
fn a_cut_laptop_link_stops_the_base_every_time_and_the_search_ends_found() {
    let Some((_serial, link)) = veth_or_skip() else {
        return;
    };
    let cuts: usize = env_or("CMAR_LINK_CUTS", 3);
    let run = Deployment::start(link.ns(), link.robot_ip(), "cut", false);
    // Watch the base's commands from the robot's side.
    let keys = Keys::new("fetch").unwrap();
    let (_watcher, (_sub, cmds)) = run.watch(&keys.cmd_vel());
    let mut measured = Vec::new();
    for n in 0..cuts {
        // Until the base has been commanded to move for 10 commands in a row.
        let deadline = Instant::now() + Duration::from_secs(if n == 0 { 90 } else { 40 });
        let mut moving_for = 0;
        while moving_for < 10 && Instant::now() < deadline {
            if let Ok(i) = cmds.recv_timeout(Duration::from_secs(1)) {
                let moving = effort(&i.stamped.msg) > 0.05;
                moving_for = if moving { moving_for + 1 } else { 0 };
            }
        }
        if moving_for < 10 {
            // The search ended (or stands still) before this cut: what was cut is measured.
            assert!(n > 0, "the base never moved\n{}", run.logs());
            break;
        }
        while cmds.try_recv().is_ok() {}
        assert!(link.set_laptop_side(false), "cutting the link");
        let cut = Instant::now();
        let mut samples = Vec::new();
        while cut.elapsed() < Duration::from_secs(2) {
            if let Ok(i) = cmds.recv_timeout(Duration::from_millis(50)) {
                samples.push((cut.elapsed(), effort(&i.stamped.msg)));
            }
        }
        assert!(link.set_laptop_side(true), "restoring the link");
        let (onset, still) = braking(&samples).unwrap_or_else(|| {
            panic!(
                "cut {n}: the base did not stop within 2 s\n{samples:?}\n{}",
                run.logs()
            )
        });
        let after: f64 = samples
            .iter()
            .filter(|(t, _)| *t > still)
            .map(|(_, v)| *v)
            .fold(0.0, f64::max);
        assert!(
            after < 1e-9,
            "cut {n}: the base was commanded to move again ({after}) while the link was down"
        );
        eprintln!(
            "cut {n}: braking from {:.3} s, standstill at {:.3} s",
            onset.as_secs_f64(),
            still.as_secs_f64()
        );
        measured.push(onset.as_secs_f64());
    }
    measured.sort_by(f64::total_cmp);
    eprintln!(
        "{} cuts: braking began after {:.3} s at most, median {:.3} s",
        measured.len(),
        measured.last().copied().unwrap_or(f64::NAN),
        measured[measured.len() / 2]
    );
    run.ends_found(Duration::from_secs(300));
}

#[test]
fn a_search_over_100_ms_each_way_and_2_percent_loss_ends_found() {
    if !can_run() {
        return;
    }
    let _serial = common::serial();
    let Some(link) = netns::Lossy::make(Duration::from_millis(100), 0.02, 7) else {
        return skip_without_namespace();
    };
    let started = Instant::now();
    let run = Deployment::start(link.ns(), link.robot_ip(), "lossy", false);
    let robot_log = run.ends_found(Duration::from_secs(300));
    let holds = robot_log.matches("the planner is silent").count();
    let (sent, lost) = (
        link.counts
            .forwarded
            .load(std::sync::atomic::Ordering::Relaxed),
        link.counts
            .dropped
            .load(std::sync::atomic::Ordering::Relaxed),
    );
    eprintln!(
        "lossy link: {sent} packets through, {lost} dropped ({:.1} %), {holds} holds for a \
         silent planner, {:.1} s in all",
        100.0 * lost as f64 / (sent + lost).max(1) as f64,
        started.elapsed().as_secs_f64()
    );
    assert!(lost > 0, "the link dropped nothing");
}

#[test]
fn a_search_over_a_narrow_link_ends_found() {
    let Some((_serial, link)) = veth_or_skip() else {
        return;
    };
    let kbit: u32 = env_or("CMAR_LINK_KBIT", NARROW_KBIT);
    assert!(link.shape(kbit), "shaping the link with tc tbf");
    let started = Instant::now();
    let run = Deployment::start(link.ns(), link.robot_ip(), "narrow", false);
    let robot_log = run.ends_found(Duration::from_secs(300));
    let holds = robot_log.matches("the planner is silent").count();
    let [(to_laptop, lost_out), (to_robot, lost_in)] = link.shaped();
    eprintln!(
        "narrow link, {kbit} kbit/s each way: found in {:.1} s; {:.1} MB to the laptop and \
         {:.1} MB back, {lost_out} and {lost_in} packets dropped by the shapers; {holds} holds \
         for a silent planner",
        started.elapsed().as_secs_f64(),
        to_laptop as f64 / 1e6,
        to_robot as f64 / 1e6
    );
    assert!(to_laptop > 0, "nothing went through the shaper");
}

#[test]
fn a_router_killed_and_restarted_is_rejoined_by_every_peer_and_the_search_ends_found() {
    let Some((_serial, link)) = veth_or_skip() else {
        return;
    };
    let mut run = Deployment::start(link.ns(), link.robot_ip(), "router", true);
    run.first_decision();
    // SIGKILL, as a crash; back 2 s later on the same address.
    run.router.as_mut().expect("a separate router").kill();
    let killed = Instant::now();
    std::thread::sleep(Duration::from_secs(2));
    run.router = Some(Deployment::router(&run.file, &run.dir, "router2"));
    common::router_listening(&run.endpoint, &run.dir, &NAMES);
    let back = Instant::now();
    assert!(
        common::eventually(Duration::from_secs(60), || run.all_back()),
        "not every peer re-joined the restarted router\n{}",
        run.logs()
    );
    eprintln!(
        "router restarted {:.1} s after the kill; all five nodes and the task heard again \
         {:.1} s after that",
        back.duration_since(killed).as_secs_f64(),
        back.elapsed().as_secs_f64()
    );
    run.ends_found(Duration::from_secs(300));
}

#[test]
fn a_laptop_crashed_across_the_link_takes_its_memory_back_and_the_search_ends_found() {
    let Some((_serial, link)) = veth_or_skip() else {
        return;
    };
    let mut run = Deployment::start(link.ns(), link.robot_ip(), "crash", false);
    run.first_decision();
    run.crash_laptop();
    let crashed = Instant::now();
    assert!(
        common::eventually(Duration::from_secs(60), || run.all_back()),
        "the restarted laptop was not heard again\n{}",
        run.logs()
    );
    let heard = crashed.elapsed();
    let restarted = std::fs::read_to_string(run.dir.join("laptop2.log")).unwrap_or_default();
    let restored = restarted
        .lines()
        .find(|l| l.contains("memory restored"))
        .unwrap_or_else(|| panic!("the new planner restored nothing\n{}", run.logs()))
        .to_string();
    assert!(
        restored.contains("objects") && restored.contains("Running"),
        "{restored}"
    );
    eprintln!(
        "laptop killed and started again across the link: all five nodes and the task heard \
         {:.1} s after the kill; {restored}",
        heard.as_secs_f64()
    );
    run.ends_found(Duration::from_secs(300));
}
