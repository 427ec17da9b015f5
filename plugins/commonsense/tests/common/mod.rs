//! Test support: the embedded backend when the MiniLM weights are installed, and a tiny
//! chat-completions server on loopback written with std::net.
#![allow(dead_code)]

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, OnceLock};
use std::thread::JoinHandle;
use std::time::Duration;

use cmar_commonsense::{model_dir, EmbeddedReasoner, Embeddings};
use cmar_node::params::CommonsenseParams;

/// The embedded backend, loaded once per test binary; `None` (with a message saying how to
/// install the weights) when they are absent. `.ci/run` installs them, so CI runs these.
pub fn embedded() -> Option<Arc<EmbeddedReasoner>> {
    static SHARED: OnceLock<Option<Arc<EmbeddedReasoner>>> = OnceLock::new();
    SHARED
        .get_or_init(|| {
            let dir = model_dir("");
            if !dir.join("model.safetensors").exists() {
                eprintln!(
                    "SKIPPED: MiniLM weights not installed at {} (run `bash scripts/setup.sh`)",
                    dir.display()
                );
                return None;
            }
            let emb =
                Arc::new(Embeddings::load(&dir).expect("MiniLM weights present but unloadable"));
            Some(Arc::new(
                EmbeddedReasoner::new(emb, CommonsenseParams::default()).expect("placement table"),
            ))
        })
        .clone()
}

/// What the fake server does with request number `n` (0-based) and its JSON body.
#[derive(Clone, Debug)]
pub enum Reply {
    /// 200 with this assistant message content.
    Content(String),
    /// This status with a JSON error body; `retry_after` seconds if given.
    Status(u16, Option<u64>),
    /// Wait, then answer.
    After(Duration, Box<Reply>),
    /// 200 with a body that is not chat-completions JSON.
    Garbage,
}

pub type Script = Arc<dyn Fn(usize, &serde_json::Value) -> Reply + Send + Sync>;

pub struct FakeLlm {
    pub base_url: String,
    stop: Arc<AtomicBool>,
    pub requests: Arc<Mutex<Vec<serde_json::Value>>>,
    served: Arc<AtomicUsize>,
    thread: Option<JoinHandle<()>>,
}

impl FakeLlm {
    pub fn start(script: Script) -> Self {
        let listener = TcpListener::bind("127.0.0.1:0").expect("bind loopback");
        let addr = listener.local_addr().expect("local addr");
        listener.set_nonblocking(true).expect("nonblocking");
        let stop = Arc::new(AtomicBool::new(false));
        let requests = Arc::new(Mutex::new(Vec::new()));
        let served = Arc::new(AtomicUsize::new(0));
        let (s, r, n) = (stop.clone(), requests.clone(), served.clone());
        let thread = std::thread::spawn(move || {
            while !s.load(Ordering::SeqCst) {
                match listener.accept() {
                    Ok((stream, _)) => {
                        let (script, r, n) = (script.clone(), r.clone(), n.clone());
                        std::thread::spawn(move || serve(stream, &script, &r, &n));
                    }
                    Err(_) => std::thread::sleep(Duration::from_millis(2)),
                }
            }
        });
        Self {
            base_url: format!("http://{addr}/v1"),
            stop,
            requests,
            served,
            thread: Some(thread),
        }
    }

    /// Requests received so far.
    pub fn count(&self) -> usize {
        self.served.load(Ordering::SeqCst)
    }

    pub fn request(&self, i: usize) -> serde_json::Value {
        self.requests.lock().unwrap()[i].clone()
    }

    /// Stops listening: later connections are refused.
    pub fn stop(mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            t.join().unwrap();
        }
    }
}

impl Drop for FakeLlm {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
    }
}

fn serve(
    mut stream: TcpStream,
    script: &Script,
    requests: &Mutex<Vec<serde_json::Value>>,
    served: &AtomicUsize,
) {
    stream.set_nonblocking(false).ok();
    let mut reader = BufReader::new(stream.try_clone().expect("clone stream"));
    let mut length = 0usize;
    let mut first = String::new();
    if reader.read_line(&mut first).is_err() || !first.starts_with("POST /v1/chat/completions") {
        let _ = stream
            .write_all(b"HTTP/1.1 404 Not Found\r\ncontent-length: 0\r\nconnection: close\r\n\r\n");
        return;
    }
    loop {
        let mut line = String::new();
        if reader.read_line(&mut line).is_err() || line == "\r\n" || line.is_empty() {
            break;
        }
        let lower = line.to_ascii_lowercase();
        if let Some(v) = lower.strip_prefix("content-length:") {
            length = v.trim().parse().unwrap_or(0);
        }
    }
    let mut body = vec![0; length];
    if reader.read_exact(&mut body).is_err() {
        return;
    }
    let json: serde_json::Value = serde_json::from_slice(&body).unwrap_or(serde_json::Value::Null);
    let n = {
        let mut r = requests.lock().unwrap();
        r.push(json.clone());
        r.len() - 1
    };
    served.fetch_add(1, Ordering::SeqCst);
    let mut reply = script(n, &json);
    while let Reply::After(d, next) = reply {
        std::thread::sleep(d);
        reply = *next;
    }
    let (status, extra, body) = match reply {
        Reply::Content(content) => (
            200,
            String::new(),
            serde_json::json!({
                "id": format!("cmpl-{n}"),
                "object": "chat.completion",
                "choices": [{"index": 0, "message": {"role": "assistant", "content": content}, "finish_reason": "stop"}],
                "usage": {"prompt_tokens": 100, "completion_tokens": 20, "total_tokens": 120}
            })
            .to_string(),
        ),
        Reply::Status(code, retry_after) => (
            code,
            retry_after.map(|s| format!("retry-after: {s}\r\n")).unwrap_or_default(),
            serde_json::json!({"error": {"message": "scripted failure"}}).to_string(),
        ),
        Reply::Garbage => (200, String::new(), "<html>gateway error</html>".to_string()),
        Reply::After(..) => unreachable!(),
    };
    let head = format!(
        "HTTP/1.1 {status} X\r\ncontent-type: application/json\r\ncontent-length: {}\r\n{extra}connection: close\r\n\r\n",
        body.len()
    );
    let _ = stream.write_all(head.as_bytes());
    let _ = stream.write_all(body.as_bytes());
    let _ = stream.flush();
}

/// `[commonsense]` pointing at `base_url`, with short timeouts for tests.
pub fn llm_params(base_url: &str) -> CommonsenseParams {
    CommonsenseParams {
        backend: "openai".into(),
        llm_base_url: base_url.into(),
        llm_model: "test-model".into(),
        llm_timeout_s: 2.0,
        llm_retries: 2,
        llm_backoff_ms: 10,
        llm_reask: 2,
        llm_api_key_env: "CMAR_TEST_NO_SUCH_KEY".into(),
        ..CommonsenseParams::default()
    }
}

/// The last user message of a recorded request.
pub fn last_user_message(req: &serde_json::Value) -> String {
    req["messages"]
        .as_array()
        .and_then(|m| m.iter().rev().find(|m| m["role"] == "user"))
        .and_then(|m| m["content"].as_str())
        .unwrap_or_default()
        .to_string()
}
