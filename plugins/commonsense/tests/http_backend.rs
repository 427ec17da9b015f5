//! The OpenAI-compatible backend against a real chat-completions server on loopback:
//! good answers, malformed JSON, answers outside the action space, timeouts, 429 then
//! success, 500 forever (embedded fallback), and record/replay with the server off.

mod common;

use std::sync::Arc;
use std::time::{Duration, Instant};

use cmar_commonsense::{Candidate, CandidateKind, OpenAiReasoner, Reasoner, Source, Task};
use common::{last_user_message, llm_params, FakeLlm, Reply};

macro_rules! embedded_or_skip {
    () => {
        match common::embedded() {
            Some(r) => r,
            None => return,
        }
    };
}

fn task() -> Task {
    Task::Rank {
        target: "mug".into(),
        candidates: vec![
            Candidate::new("kitchen/cooking", CandidateKind::Area, "cooking")
                .in_room("kitchen")
                .with_containers(["CounterTop", "Cabinet"]),
            Candidate::new("bedroom/sleeping", CandidateKind::Area, "sleeping")
                .in_room("bedroom")
                .with_containers(["Bed", "Dresser"]),
            Candidate::new("explore/hallway", CandidateKind::Frontier, ""),
        ],
    }
}

const GOOD: &str = "{\"reasoning\": \"mugs are kept near the counter\", \"ranking\": [\"kitchen/cooking\", \"explore/hallway\", \"bedroom/sleeping\"]}";

fn ids(d: &cmar_commonsense::Decision) -> Vec<String> {
    match &d.answer {
        cmar_commonsense::Answer::Ranking(r) => r.ids().iter().map(|s| s.to_string()).collect(),
        other => panic!("not a ranking: {other:?}"),
    }
}

#[test]
fn a_good_answer_is_used_and_accounted() {
    let fb = embedded_or_skip!();
    let server = FakeLlm::start(Arc::new(|_, _| {
        Reply::Content(format!("```json\n{GOOD}\n```"))
    }));
    let llm = OpenAiReasoner::new(&llm_params(&server.base_url), Some(fb)).unwrap();
    let d = llm.decide(&task()).unwrap();
    assert_eq!(
        d.source,
        Source::Llm {
            model: "test-model".into()
        }
    );
    assert_eq!(
        ids(&d),
        ["kitchen/cooking", "explore/hallway", "bedroom/sleeping"]
    );
    let a = llm.accounting();
    assert_eq!((a.decisions, a.calls, a.retries, a.reasks), (1, 1, 0, 0));
    assert_eq!((a.prompt_tokens, a.completion_tokens), (100, 20));
    assert!(a.fallbacks.is_empty());
    // The request is a chat completion with the model, the system prompt and the options.
    let req = server.request(0);
    assert_eq!(req["model"], "test-model");
    assert_eq!(req["messages"][0]["role"], "system");
    let user = last_user_message(&req);
    assert!(user.contains("You are looking for: mug"), "{user}");
    assert!(
        user.contains("- kitchen/cooking: area \"cooking\" in the kitchen"),
        "{user}"
    );
    llm.reset_accounting();
    assert_eq!(llm.accounting().calls, 0);
}

#[test]
fn malformed_json_is_re_asked_with_the_error() {
    let fb = embedded_or_skip!();
    let server = FakeLlm::start(Arc::new(|n, _| {
        if n == 0 {
            Reply::Content("The mug is probably here: {\"ranking\": [\"kitchen/cooking\", }".into())
        } else {
            Reply::Content(GOOD.into())
        }
    }));
    let llm = OpenAiReasoner::new(&llm_params(&server.base_url), Some(fb)).unwrap();
    let d = llm.decide(&task()).unwrap();
    assert!(matches!(d.source, Source::Llm { .. }), "{:?}", d.source);
    assert_eq!(server.count(), 2);
    let feedback = last_user_message(&server.request(1));
    assert!(
        feedback.starts_with("Your answer is invalid:"),
        "{feedback}"
    );
    assert!(feedback.contains("not valid JSON"), "{feedback}");
    // The model's bad answer is part of the conversation it is re-asked in.
    let msgs = server.request(1)["messages"].as_array().unwrap().clone();
    assert_eq!(msgs[2]["role"], "assistant");
    assert_eq!(llm.accounting().reasks, 1);
}

#[test]
fn an_action_outside_the_action_space_is_refused_then_falls_back() {
    let fb = embedded_or_skip!();
    let bad = "{\"reasoning\": \"x\", \"ranking\": [\"garage/storage\", \"kitchen/cooking\", \"explore/hallway\", \"bedroom/sleeping\"]}";
    let server = FakeLlm::start(Arc::new(move |_, _| Reply::Content(bad.into())));
    let llm = OpenAiReasoner::new(&llm_params(&server.base_url), Some(fb.clone())).unwrap();
    let d = llm.decide(&task()).unwrap();
    // 1 question + 2 re-asks, each refused, then the embedded answer.
    assert_eq!(server.count(), 3);
    let feedback = last_user_message(&server.request(1));
    assert!(
        feedback.contains("`garage/storage` is not one of the candidates"),
        "{feedback}"
    );
    let Source::Fallback { reason } = &d.source else {
        panic!("{:?}", d.source)
    };
    assert!(reason.contains("garage/storage"), "{reason}");
    assert_eq!(d.answer, fb.decide(&task()).unwrap().answer);
    let a = llm.accounting();
    assert_eq!((a.reasks, a.fallbacks.len()), (2, 1));
    assert!(a.fallbacks[0].starts_with("rank:"), "{:?}", a.fallbacks);
}

#[test]
fn a_timeout_is_retried_then_falls_back_in_bounded_time() {
    let fb = embedded_or_skip!();
    let server = FakeLlm::start(Arc::new(|_, _| {
        Reply::After(
            Duration::from_secs(3),
            Box::new(Reply::Content(GOOD.into())),
        )
    }));
    let mut p = llm_params(&server.base_url);
    p.llm_timeout_s = 0.3;
    p.llm_retries = 1;
    let llm = OpenAiReasoner::new(&p, Some(fb)).unwrap();
    let t = Instant::now();
    let d = llm.decide(&task()).unwrap();
    let took = t.elapsed();
    let Source::Fallback { reason } = &d.source else {
        panic!("{:?}", d.source)
    };
    assert!(reason.contains("no answer within"), "{reason}");
    assert!(took < Duration::from_millis(1500), "took {took:?}");
    let a = llm.accounting();
    assert_eq!((a.calls, a.retries), (2, 1));
}

#[test]
fn too_many_requests_then_success() {
    let fb = embedded_or_skip!();
    let server = FakeLlm::start(Arc::new(|n, _| {
        if n < 2 {
            Reply::Status(429, Some(0))
        } else {
            Reply::Content(GOOD.into())
        }
    }));
    let llm = OpenAiReasoner::new(&llm_params(&server.base_url), Some(fb)).unwrap();
    let d = llm.decide(&task()).unwrap();
    assert!(matches!(d.source, Source::Llm { .. }), "{:?}", d.source);
    assert_eq!(ids(&d)[0], "kitchen/cooking");
    assert_eq!(server.count(), 3);
    let a = llm.accounting();
    assert_eq!((a.calls, a.retries, a.reasks), (3, 2, 0));
}

#[test]
fn server_errors_forever_fall_back_to_embedded() {
    let fb = embedded_or_skip!();
    let server = FakeLlm::start(Arc::new(|_, _| Reply::Status(500, None)));
    let llm = OpenAiReasoner::new(&llm_params(&server.base_url), Some(fb.clone())).unwrap();
    let d = llm.decide(&task()).unwrap();
    let Source::Fallback { reason } = &d.source else {
        panic!("{:?}", d.source)
    };
    assert!(reason.contains("HTTP 500 after 3 attempt(s)"), "{reason}");
    assert_eq!(server.count(), 3);
    assert_eq!(d.answer, fb.decide(&task()).unwrap().answer);
    // A body that is not chat-completions JSON is not retried.
    let garbage = FakeLlm::start(Arc::new(|_, _| Reply::Garbage));
    let llm = OpenAiReasoner::new(&llm_params(&garbage.base_url), Some(fb)).unwrap();
    let d = llm.decide(&task()).unwrap();
    let Source::Fallback { reason } = &d.source else {
        panic!("{:?}", d.source)
    };
    assert!(reason.contains("not a chat-completions reply"), "{reason}");
    assert_eq!(garbage.count(), 1);
    // Without a fallback the failure is an error value.
    let none = OpenAiReasoner::new(&llm_params(&server.base_url), None).unwrap();
    assert!(none.decide(&task()).is_err());
}

#[test]
fn a_recorded_run_replays_identically_with_the_server_off() {
    let fb = embedded_or_skip!();
    let dir = std::env::temp_dir().join(format!("cmar-replay-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    // First reply of each conversation is invalid, so the recording holds a re-ask too.
    let server = FakeLlm::start(Arc::new(|_, req| {
        if req["messages"].as_array().map_or(0, |m| m.len()) == 2
            && last_user_message(req).contains("mug")
        {
            Reply::Content("no idea".into())
        } else if last_user_message(req).contains("room contains") {
            Reply::Content("{\"label\": \"kitchen\", \"confidence\": 0.9}".into())
        } else {
            Reply::Content(GOOD.into())
        }
    }));
    let tasks = [
        task(),
        Task::LabelRoom {
            objects: vec!["Fridge".into(), "Pan".into()],
            labels: vec!["kitchen".into(), "bedroom".into()],
        },
    ];
    let mut p = llm_params(&server.base_url);
    p.replay = "record".into();
    p.replay_dir = dir.display().to_string();
    let rec = OpenAiReasoner::new(&p, Some(fb.clone())).unwrap();
    let recorded: Vec<_> = tasks.iter().map(|t| rec.decide(t).unwrap()).collect();
    assert!(
        recorded
            .iter()
            .all(|d| matches!(d.source, Source::Llm { .. })),
        "{recorded:?}"
    );
    let calls = server.count();
    assert_eq!(calls, 3);
    server.stop();

    p.replay = "replay".into();
    let rep = OpenAiReasoner::new(&p, Some(fb)).unwrap();
    let replayed: Vec<_> = tasks.iter().map(|t| rep.decide(t).unwrap()).collect();
    assert_eq!(replayed, recorded);
    let (a, b) = (rec.accounting(), rep.accounting());
    assert_eq!(b.calls, 0);
    assert_eq!(b.replay_hits, 3);
    assert_eq!((a.prompt_tokens, a.reasks), (b.prompt_tokens, b.reasks));
    // A request never recorded falls back, deterministically, without a server.
    let other = Task::Classify {
        names: vec!["Mug".into()],
    };
    let d = rep.decide(&other).unwrap();
    let Source::Fallback { reason } = &d.source else {
        panic!("{:?}", d.source)
    };
    assert!(reason.contains("no recording"), "{reason}");
    std::fs::remove_dir_all(&dir).unwrap();
}
