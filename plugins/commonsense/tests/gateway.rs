//! The edge gateway over zenoh: the robot's answers come through `cmar/llm/<name>/chat`
//! while the gateway's token is present; when the gateway is killed, or late, the next
//! decision falls back to the embedded backend within the deadline.

mod common;

use std::net::TcpListener;
use std::sync::Arc;
use std::time::{Duration, Instant};

use cmar_commonsense::{
    gateway_handler, Candidate, CandidateKind, GatewayReasoner, OpenAiReasoner, Reasoner, Source,
    Task,
};
use cmar_msgs::keys::{llm_alive, llm_chat};
use cmar_runtime::service::{Service, ServiceClient};
use common::{llm_params, FakeLlm, Reply};

macro_rules! embedded_or_skip {
    () => {
        match common::embedded() {
            Some(r) => r,
            None => return,
        }
    };
}

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn zenoh_config(listen: Option<u16>, connect: Option<u16>) -> zenoh::Config {
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", "\"peer\"").unwrap();
    c.insert_json5("scouting/multicast/enabled", "false")
        .unwrap();
    let eps = |p: Option<u16>| match p {
        Some(p) => format!("[\"tcp/127.0.0.1:{p}\"]"),
        None => "[]".into(),
    };
    c.insert_json5("listen/endpoints", &eps(listen)).unwrap();
    c.insert_json5("connect/endpoints", &eps(connect)).unwrap();
    c
}

fn task() -> Task {
    Task::Rank {
        target: "toothbrush".into(),
        candidates: vec![
            Candidate::new("a1", CandidateKind::Area, "hygiene").in_room("bathroom"),
            Candidate::new("a2", CandidateKind::Area, "cooking").in_room("kitchen"),
        ],
    }
}

fn gateway(name: &str, port: u16, base_url: &str) -> Service {
    let llm = Arc::new(OpenAiReasoner::new(&llm_params(base_url), None).unwrap());
    Service::open(
        zenoh_config(Some(port), None),
        &llm_chat(name).unwrap(),
        &llm_alive(name).unwrap(),
        gateway_handler(llm),
    )
    .unwrap()
}

#[test]
fn answers_through_zenoh_then_falls_back_within_the_deadline_when_killed() {
    let fb = embedded_or_skip!();
    // The LLM puts the cooking area first, unlike the embedded backend, so the source of
    // each answer is visible in the answer too.
    let server = FakeLlm::start(Arc::new(|_, _| {
        Reply::Content("{\"reasoning\": \"-\", \"ranking\": [\"a2\", \"a1\"]}".into())
    }));
    let port = free_port();
    let service = gateway("edge1", port, &server.base_url);
    let client = ServiceClient::open(
        zenoh_config(None, Some(port)),
        &llm_chat("edge1").unwrap(),
        &llm_alive("edge1").unwrap(),
    )
    .unwrap();
    assert!(
        client.wait_alive(Duration::from_secs(10)),
        "gateway token never seen"
    );
    let deadline = Duration::from_millis(1500);
    let robot = GatewayReasoner::new(client, deadline, fb.clone());

    let d = robot.decide(&task()).unwrap();
    assert_eq!(
        d.source,
        Source::Llm {
            model: "test-model".into()
        }
    );
    let r = robot
        .rank(
            "toothbrush",
            match &task() {
                Task::Rank { candidates, .. } => candidates,
                _ => unreachable!(),
            },
        )
        .unwrap();
    assert_eq!(r.ids(), ["a2", "a1"]);
    assert_eq!(server.count(), 2);
    let a = robot.accounting();
    assert_eq!((a.decisions, a.calls, a.prompt_tokens), (2, 2, 200));
    assert!(a.fallbacks.is_empty());

    // Kill the gateway mid-run: the next decision is the embedded one, within the deadline.
    service.close().unwrap();
    let t = Instant::now();
    let d = robot.decide(&task()).unwrap();
    let took = t.elapsed();
    let Source::Fallback { reason } = &d.source else {
        panic!("{:?}", d.source)
    };
    assert!(
        took <= deadline + Duration::from_millis(300),
        "fallback took {took:?}: {reason}"
    );
    assert_eq!(d.answer, fb.decide(&task()).unwrap().answer);
    assert_eq!(server.count(), 2);
    // Once the token is gone, decisions fall back at once.
    let gone = Instant::now();
    while robot.gateway_alive() && gone.elapsed() < Duration::from_secs(5) {
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(!robot.gateway_alive());
    let t = Instant::now();
    let d = robot.decide(&task()).unwrap();
    assert!(
        matches!(&d.source, Source::Fallback { reason } if reason.contains("absent")),
        "{:?}",
        d.source
    );
    assert!(
        t.elapsed() < Duration::from_millis(200),
        "{:?}",
        t.elapsed()
    );
    assert_eq!(robot.accounting().fallbacks.len(), 2);
}

#[test]
fn a_late_gateway_falls_back_at_the_deadline() {
    let fb = embedded_or_skip!();
    let server = FakeLlm::start(Arc::new(|_, _| {
        Reply::After(
            Duration::from_secs(3),
            Box::new(Reply::Content(
                "{\"reasoning\": \"-\", \"ranking\": [\"a2\", \"a1\"]}".into(),
            )),
        )
    }));
    let port = free_port();
    let _service = gateway("slow", port, &server.base_url);
    let client = ServiceClient::open(
        zenoh_config(None, Some(port)),
        &llm_chat("slow").unwrap(),
        &llm_alive("slow").unwrap(),
    )
    .unwrap();
    assert!(client.wait_alive(Duration::from_secs(10)));
    let deadline = Duration::from_millis(400);
    let robot = GatewayReasoner::new(client, deadline, fb);
    let t = Instant::now();
    let d = robot.decide(&task()).unwrap();
    let took = t.elapsed();
    let Source::Fallback { reason } = &d.source else {
        panic!("{:?}", d.source)
    };
    assert!(reason.contains("no reply within"), "{reason}");
    assert!(
        took >= deadline && took < deadline + Duration::from_millis(300),
        "{took:?}"
    );
}
