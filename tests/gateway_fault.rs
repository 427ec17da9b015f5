//! The LLM gateway killed mid-search (fault d), across a real link. The deployment of
//! `tests/link_faults.rs` (the robot here, the laptop in a network namespace behind a
//! veth pair, TLS with access control, the ROS emulator and the example detector), with
//! the laptop's planner on `commonsense.backend = "gateway"` and the gateway as its own
//! process on the robot's side (`cmar peer llm-gateway`, identity `gateway`), in front of
//! a stand-in chat-completions server: it ranks the options it is offered in the order
//! offered, and answers any other question with a 503, so those fall back from the start.
//! Every question crosses the link to the gateway and back. Once the gateway has
//! answered, it is killed (SIGKILL); the planner's embedded fallback must answer from
//! then on, the search must end found, and the operator's `cmar task` must say the
//! fallback answered.
//!
//! Needs root (ip netns), roscore and the venv; without them it prints why and passes,
//! except under `CI=true`, where all must be there.

mod common;
#[path = "../plugins/commonsense/tests/common/mod.rs"]
mod fake_llm;
mod netns;

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use cmar_msgs::{Keys, Msg, TaskStatus};
use common::{cmar_cmd as cmar, Background as Proc};
use fake_llm::{last_user_message, FakeLlm, Reply};
use netns::deployment::{veth_or_skip, Deployment, Setup};

/// The option ids of a ranking prompt (its `- <id>: ...` lines; an id may hold a colon,
/// as `area:0` does), None for any other.
fn offered(prompt: &str) -> Option<Vec<String>> {
    let ranking = prompt.contains("These are the options you can choose from:")
        || prompt.contains("These are the places it may be now:");
    ranking.then(|| {
        prompt
            .lines()
            .filter_map(|l| {
                l.strip_prefix("- ")?
                    .split_once(": ")
                    .map(|(id, _)| id.to_string())
            })
            .collect()
    })
}

/// `config/cmar.toml` with the gateway backend, the gateway's LLM at `base_url`, and no
/// retries of a refused question.
fn gateway_params(base_url: &str) -> String {
    let text = std::fs::read_to_string(common::repo().join("config/cmar.toml")).unwrap();
    let mut out = text;
    for (from, to) in [
        (
            "backend = \"embedded\"",
            "backend = \"gateway\"".to_string(),
        ),
        (
            "llm_base_url = \"http://127.0.0.1:8000/v1\"",
            format!("llm_base_url = \"{base_url}\""),
        ),
        ("llm_retries = 3", "llm_retries = 0".to_string()),
    ] {
        assert!(
            out.contains(from),
            "config/cmar.toml no longer has `{from}`"
        );
        out = out.replacen(from, &to, 1);
    }
    out
}

#[test]
fn the_llm_gateway_killed_across_the_link_leaves_the_embedded_fallback_answering() {
    let Some((_serial, link)) = veth_or_skip() else {
        return;
    };
    let ranked = Arc::new(AtomicUsize::new(0));
    let counter = ranked.clone();
    let llm = FakeLlm::start(Arc::new(move |_, request| {
        match offered(&last_user_message(request)) {
            Some(ids) => {
                counter.fetch_add(1, Ordering::SeqCst);
                Reply::Content(
                    serde_json::json!({"reasoning": "stand-in: in the order offered", "ranking": ids})
                        .to_string(),
                )
            }
            None => Reply::Status(503, None),
        }
    }));
    let params = std::env::temp_dir().join(format!("cmar-gateway-{}.toml", std::process::id()));
    std::fs::write(&params, gateway_params(&llm.base_url)).unwrap();
    let params_s = params.display().to_string();
    let gateway_params_s = params_s.clone();
    let mut run = Deployment::start_with(
        link.ns(),
        link.robot_ip(),
        "gateway",
        Setup {
            top: format!("params = \"{params_s}\"\n"),
            before_laptop: Some(Box::new(move |certs, endpoint, dir| {
                let mut c = cmar();
                c.args(["peer", "llm-gateway", "--params", &gateway_params_s])
                    .arg("--certs")
                    .arg(certs)
                    .args(["--identity", "gateway", "--endpoint", endpoint]);
                Proc::spawn(c, "gateway", dir)
            })),
            ..Setup::default()
        },
    );

    // Once the planner has used an answer of the gateway's LLM (a question it asked that
    // the fallback did not answer), the gateway dies.
    let keys = Keys::new("fetch").unwrap();
    let (_watcher, (_sub, statuses)) = run.watch(&keys.task_status());
    let llm_answered = |s: &TaskStatus| s.reasoner_calls > s.fallbacks;
    let deadline = Instant::now() + Duration::from_secs(150);
    let mut before = None;
    while before.is_none() && Instant::now() < deadline {
        if let Ok(i) = statuses.recv_timeout(Duration::from_millis(200)) {
            before = match i.stamped.msg {
                Msg::TaskStatus(s) if llm_answered(&s) => Some(s),
                _ => None,
            };
        }
    }
    let before = before.unwrap_or_else(|| {
        panic!(
            "the planner never used an answer of the gateway\n{}",
            run.logs()
        )
    });
    run.extra.as_mut().expect("the gateway").kill();
    let killed = Instant::now();
    let (answered, asked) = (ranked.load(Ordering::SeqCst), llm.count());
    let out = run.wait_found(Duration::from_secs(320));
    let planner = std::fs::read_to_string(run.dir.join("laptop.log")).unwrap_or_default();
    let absent = planner
        .lines()
        .filter(|l| l.contains("falls back to embedded") && l.contains("absent"))
        .count();
    let late = planner
        .lines()
        .filter(|l| l.contains("falls back to embedded") && l.contains("no reply within"))
        .count();
    assert!(
        absent + late > 0,
        "nothing fell back for the gateway's absence\n{planner}"
    );
    assert!(
        out.contains("answered by the embedded fallback"),
        "`cmar task` does not say the fallback answered: {out}"
    );
    let told = std::fs::read_to_string(run.dir.join("task.log")).unwrap_or_default();
    assert!(
        told.contains("the embedded fallback has answered"),
        "{told}"
    );
    assert_eq!(
        llm.count(),
        asked,
        "the LLM was asked again after its gateway died"
    );
    eprintln!(
        "gateway killed after {answered} rankings ({asked} questions to its LLM; the planner \
         had asked {} and the fallback answered {}); then {absent} questions fell back for \
         its absence and {late} for want of a reply; the search ended {:.0} s after the \
         kill",
        before.reasoner_calls,
        before.fallbacks,
        killed.elapsed().as_secs_f64(),
    );
    run.stop();
    let _ = std::fs::remove_file(&params);
}
