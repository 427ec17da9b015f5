//! Request/reply services outside the node graph (the LLM gateway on an edge box): a
//! queryable answered on a worker thread, announced by a liveliness token, and the client
//! that watches the token and calls the service with a deadline.
//!
//! Payloads are opaque bytes here; the service and its clients agree on their schema. No
//! zenoh type crosses this API except the `zenoh::Config` a session is opened from.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::channel;
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use zenoh::sample::SampleKind;
use zenoh::{Session, Wait};

/// What a service answers to one request: the reply payload, or an error text that the
/// caller receives as a remote error.
pub type ServiceHandler = Box<dyn Fn(&[u8]) -> Result<Vec<u8>, String> + Send + 'static>;

/// Encoding of service payloads on the wire.
pub const SERVICE_ENCODING: &str = "application/json";

#[derive(Debug, thiserror::Error)]
pub enum ServiceError {
    #[error("zenoh: {0}")]
    Zenoh(String),
    #[error("no liveliness token on {0}: the service is absent")]
    Absent(String),
    #[error("{key}: no reply within {deadline:?}")]
    Late { key: String, deadline: Duration },
    #[error("{key}: the service answered with an error: {reason}")]
    Remote { key: String, reason: String },
}

fn z(what: &str, key: &str, e: impl std::fmt::Display) -> ServiceError {
    ServiceError::Zenoh(format!("{what} {key}: {e}"))
}

/// A running service: its session, queryable, token and worker thread.
pub struct Service {
    session: Session,
    key: String,
    queryable: Option<zenoh::query::Queryable<()>>,
    token: Option<zenoh::liveliness::LivelinessToken>,
    worker: Option<JoinHandle<()>>,
}

impl Service {
    /// Opens a session and serves `key`; the token on `alive_key` is declared last, so a
    /// client that sees it can call at once.
    pub fn open(
        config: zenoh::Config,
        key: &str,
        alive_key: &str,
        handler: ServiceHandler,
    ) -> Result<Self, ServiceError> {
        let session = zenoh::open(config)
            .wait()
            .map_err(|e| z("opening a session for", key, e))?;
        // Requests go to one worker thread: an LLM call takes seconds and must not block
        // zenoh's callback threads. Requests are answered in arrival order.
        let (tx, rx) = channel::<zenoh::query::Query>();
        let queryable = session
            .declare_queryable(key)
            .callback(move |query| {
                let _ = tx.send(query);
            })
            .wait()
            .map_err(|e| z("serving", key, e))?;
        let reply_key = key.to_string();
        let worker = std::thread::Builder::new()
            .name(format!("service {key}"))
            .spawn(move || {
                for query in rx {
                    let request = query
                        .payload()
                        .map(|p| p.to_bytes().into_owned())
                        .unwrap_or_default();
                    let sent = match handler(&request) {
                        Ok(reply) => query
                            .reply(reply_key.as_str(), reply)
                            .encoding(SERVICE_ENCODING)
                            .wait(),
                        Err(reason) => query.reply_err(reason).wait(),
                    };
                    if let Err(e) = sent {
                        tracing::warn!(key = %reply_key, "reply not sent: {e}");
                    }
                }
            })
            .map_err(|e| z("starting the worker of", key, e))?;
        let token = session
            .liveliness()
            .declare_token(alive_key)
            .wait()
            .map_err(|e| z("declaring liveliness token", alive_key, e))?;
        Ok(Self {
            session,
            key: key.to_string(),
            queryable: Some(queryable),
            token: Some(token),
            worker: Some(worker),
        })
    }

    pub fn key(&self) -> &str {
        &self.key
    }

    /// Withdraws the token and the queryable and closes the session. A request being
    /// answered is abandoned (its worker ends when the handler returns).
    pub fn close(mut self) -> Result<(), ServiceError> {
        self.shutdown()
    }

    fn shutdown(&mut self) -> Result<(), ServiceError> {
        if let Some(token) = self.token.take() {
            token
                .undeclare()
                .wait()
                .map_err(|e| z("withdrawing the token of", &self.key, e))?;
        }
        if let Some(q) = self.queryable.take() {
            q.undeclare()
                .wait()
                .map_err(|e| z("withdrawing", &self.key, e))?;
        }
        // The worker's channel is closed with the queryable; it is not joined, since it
        // may be inside a long handler call.
        self.worker.take();
        self.session
            .close()
            .wait()
            .map_err(|e| z("closing the session of", &self.key, e))
    }
}

impl Drop for Service {
    fn drop(&mut self) {
        if self.token.is_some() {
            let _ = self.shutdown();
        }
    }
}

/// The caller's side: watches the service's liveliness token and sends requests.
pub struct ServiceClient {
    session: Session,
    key: String,
    alive_key: String,
    alive: Arc<AtomicBool>,
    _watch: zenoh::pubsub::Subscriber<()>,
}

impl ServiceClient {
    pub fn open(config: zenoh::Config, key: &str, alive_key: &str) -> Result<Self, ServiceError> {
        let session = zenoh::open(config)
            .wait()
            .map_err(|e| z("opening a session for", key, e))?;
        let alive = Arc::new(AtomicBool::new(false));
        let flag = alive.clone();
        let watch = session
            .liveliness()
            .declare_subscriber(alive_key)
            .history(true)
            .callback(move |sample| {
                flag.store(sample.kind() == SampleKind::Put, Ordering::SeqCst);
            })
            .wait()
            .map_err(|e| z("watching liveliness of", alive_key, e))?;
        Ok(Self {
            session,
            key: key.to_string(),
            alive_key: alive_key.to_string(),
            alive,
            _watch: watch,
        })
    }

    pub fn key(&self) -> &str {
        &self.key
    }

    /// Whether the service's token is present now (no network round trip).
    pub fn alive(&self) -> bool {
        self.alive.load(Ordering::SeqCst)
    }

    /// Waits up to `timeout` for the token; returns whether it is present.
    pub fn wait_alive(&self, timeout: Duration) -> bool {
        let end = Instant::now() + timeout;
        while !self.alive() && Instant::now() < end {
            std::thread::sleep(Duration::from_millis(5));
        }
        self.alive()
    }

    /// Sends `request` and waits at most `deadline` for the reply.
    pub fn call(&self, request: &[u8], deadline: Duration) -> Result<Vec<u8>, ServiceError> {
        if !self.alive() {
            return Err(ServiceError::Absent(self.alive_key.clone()));
        }
        let end = Instant::now() + deadline;
        let replies = self
            .session
            .get(self.key.as_str())
            .payload(request.to_vec())
            .encoding(SERVICE_ENCODING)
            .timeout(deadline)
            .wait()
            .map_err(|e| z("querying", &self.key, e))?;
        let late = || ServiceError::Late {
            key: self.key.clone(),
            deadline,
        };
        let reply = match replies.recv_deadline(end) {
            Ok(Some(reply)) => reply,
            Ok(None) | Err(_) => return Err(late()),
        };
        match reply.into_result() {
            Ok(sample) => Ok(sample.payload().to_bytes().into_owned()),
            Err(e) => Err(ServiceError::Remote {
                key: self.key.clone(),
                reason: String::from_utf8_lossy(&e.payload().to_bytes()).into_owned(),
            }),
        }
    }

    pub fn close(self) -> Result<(), ServiceError> {
        self.session
            .close()
            .wait()
            .map_err(|e| z("closing the session of", &self.key, e))
    }
}
