//! An OpenAI-compatible chat-completions client (DeepSeek-V3 as in the paper, vLLM,
//! Ollama, llama.cpp server): one POST to `<base>/chat/completions`, 429/5xx/timeouts
//! retried with exponential backoff (honouring `Retry-After`). Built on reqwest's
//! blocking client without TLS: plain http (loopback, a LAN server, the gateway); https
//! needs the crate's `tls` feature. The API key is sent as a bearer token and never logged.

use std::time::Duration;

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub struct ChatMessage {
    pub role: String,
    pub content: String,
}

impl ChatMessage {
    pub fn new(role: &str, content: impl Into<String>) -> Self {
        Self {
            role: role.into(),
            content: content.into(),
        }
    }
}

/// The request body; also the replay cache's key (fixed field order).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ChatRequest {
    pub model: String,
    pub messages: Vec<ChatMessage>,
    pub temperature: f64,
    pub max_tokens: u32,
}

/// What the replay cache records of a reply.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ChatReply {
    pub content: String,
    pub prompt_tokens: u64,
    pub completion_tokens: u64,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum HttpError {
    #[error("HTTP {status} after {attempts} attempt(s): {body}")]
    Status {
        status: u16,
        body: String,
        attempts: u32,
    },
    #[error("no answer within {timeout:?} after {attempts} attempt(s)")]
    Timeout { timeout: Duration, attempts: u32 },
    #[error("transport error after {attempts} attempt(s): {reason}")]
    Transport { reason: String, attempts: u32 },
    #[error("not a chat-completions reply: {0}")]
    Protocol(String),
    #[error("client: {0}")]
    Client(String),
}

impl HttpError {
    /// Requests sent before giving up.
    pub fn attempts(&self) -> u32 {
        match self {
            HttpError::Status { attempts, .. }
            | HttpError::Timeout { attempts, .. }
            | HttpError::Transport { attempts, .. } => *attempts,
            HttpError::Protocol(_) => 1,
            HttpError::Client(_) => 0,
        }
    }
}

#[derive(Deserialize)]
struct WireMessage {
    content: Option<String>,
}

#[derive(Deserialize)]
struct WireChoice {
    message: WireMessage,
}

#[derive(Deserialize, Default)]
struct WireUsage {
    #[serde(default)]
    prompt_tokens: u64,
    #[serde(default)]
    completion_tokens: u64,
}

#[derive(Deserialize)]
struct WireReply {
    choices: Vec<WireChoice>,
    #[serde(default)]
    usage: Option<WireUsage>,
}

pub struct ChatClient {
    http: reqwest::blocking::Client,
    url: String,
    api_key: Option<String>,
    timeout: Duration,
    retries: u32,
    backoff: Duration,
}

impl std::fmt::Debug for ChatClient {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ChatClient")
            .field("url", &self.url)
            .field("api_key", &self.api_key.as_ref().map(|_| "<redacted>"))
            .field("timeout", &self.timeout)
            .field("retries", &self.retries)
            .finish()
    }
}

/// Longest `Retry-After` honoured.
const MAX_RETRY_AFTER: Duration = Duration::from_secs(30);

impl ChatClient {
    pub fn new(
        base_url: &str,
        api_key: Option<String>,
        timeout: Duration,
        retries: u32,
        backoff: Duration,
    ) -> Result<Self, HttpError> {
        let http = reqwest::blocking::Client::builder()
            .timeout(timeout)
            .build()
            .map_err(|e| HttpError::Client(e.to_string()))?;
        Ok(Self {
            http,
            url: format!("{}/chat/completions", base_url.trim_end_matches('/')),
            api_key,
            timeout,
            retries,
            backoff,
        })
    }

    pub fn url(&self) -> &str {
        &self.url
    }

    /// Sends the request, retrying what may succeed later; returns the reply and the
    /// number of requests sent.
    pub fn chat(&self, req: &ChatRequest) -> Result<(ChatReply, u32), HttpError> {
        let mut attempt = 0u32;
        loop {
            attempt += 1;
            let mut wait = self.backoff.saturating_mul(1 << (attempt - 1).min(16));
            let err = match self.once(req) {
                Ok(reply) => return Ok((reply, attempt)),
                Err(Once::Final(e)) => return Err(e),
                Err(Once::Retry(e, retry_after)) => {
                    if let Some(after) = retry_after {
                        wait = wait.max(after.min(MAX_RETRY_AFTER));
                    }
                    e
                }
            };
            if attempt > self.retries {
                return Err(match err {
                    HttpError::Status { status, body, .. } => HttpError::Status {
                        status,
                        body,
                        attempts: attempt,
                    },
                    HttpError::Timeout { timeout, .. } => HttpError::Timeout {
                        timeout,
                        attempts: attempt,
                    },
                    HttpError::Transport { reason, .. } => HttpError::Transport {
                        reason,
                        attempts: attempt,
                    },
                    other => other,
                });
            }
            tracing::debug!(url = %self.url, attempt, "retrying in {wait:?}: {err}");
            std::thread::sleep(wait);
        }
    }

    fn once(&self, req: &ChatRequest) -> Result<ChatReply, Once> {
        let mut r = self.http.post(&self.url).json(req);
        if let Some(key) = &self.api_key {
            r = r.bearer_auth(key);
        }
        let resp = r.send().map_err(|e| self.transport(e))?;
        let status = resp.status();
        let retry_after = resp
            .headers()
            .get(reqwest::header::RETRY_AFTER)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.trim().parse::<u64>().ok())
            .map(Duration::from_secs);
        let body = resp.text().map_err(|e| self.transport(e))?;
        if status.as_u16() == 429 || status.is_server_error() {
            return Err(Once::Retry(
                HttpError::Status {
                    status: status.as_u16(),
                    body: clip(&body),
                    attempts: 1,
                },
                retry_after,
            ));
        }
        if !status.is_success() {
            return Err(Once::Final(HttpError::Status {
                status: status.as_u16(),
                body: clip(&body),
                attempts: 1,
            }));
        }
        let wire: WireReply = serde_json::from_str(&body)
            .map_err(|e| Once::Final(HttpError::Protocol(format!("{e}: {}", clip(&body)))))?;
        let content = wire
            .choices
            .into_iter()
            .next()
            .and_then(|c| c.message.content)
            .ok_or_else(|| {
                Once::Final(HttpError::Protocol("no choices[0].message.content".into()))
            })?;
        let usage = wire.usage.unwrap_or_default();
        Ok(ChatReply {
            content,
            prompt_tokens: usage.prompt_tokens,
            completion_tokens: usage.completion_tokens,
        })
    }

    fn transport(&self, e: reqwest::Error) -> Once {
        if e.is_timeout() {
            Once::Retry(
                HttpError::Timeout {
                    timeout: self.timeout,
                    attempts: 1,
                },
                None,
            )
        } else if e.is_builder() {
            Once::Final(HttpError::Client(e.to_string()))
        } else {
            // Connection refused/reset: the server may be restarting.
            Once::Retry(
                HttpError::Transport {
                    reason: e.to_string(),
                    attempts: 1,
                },
                None,
            )
        }
    }
}

enum Once {
    Retry(HttpError, Option<Duration>),
    Final(HttpError),
}

fn clip(s: &str) -> String {
    const MAX: usize = 300;
    if s.len() <= MAX {
        s.to_string()
    } else {
        let mut end = MAX;
        while !s.is_char_boundary(end) {
            end -= 1;
        }
        format!("{}…", &s[..end])
    }
}
