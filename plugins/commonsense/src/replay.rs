//! Record/replay cache of LLM calls on disk, keyed by the sha256 of the request (model,
//! messages, sampling), so a benchmark run with an LLM replays offline bit-for-bit.
//! One JSON file per request holds the request itself (checked on lookup) and the reply.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::error::{CommonsenseError, Result};
use crate::http::{ChatReply, ChatRequest};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReplayMode {
    /// Always ask the server; record nothing.
    Off,
    /// Always ask the server; record every reply.
    Record,
    /// Never ask the server: a request without a recording fails (and falls back).
    Replay,
    /// Use a recording when there is one, else ask and record.
    Auto,
}

impl ReplayMode {
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "off" => Ok(Self::Off),
            "record" => Ok(Self::Record),
            "replay" => Ok(Self::Replay),
            "auto" => Ok(Self::Auto),
            other => Err(CommonsenseError::Config(format!(
                "commonsense.replay: `{other}` is not off, record, replay or auto"
            ))),
        }
    }

    fn reads(self) -> bool {
        matches!(self, Self::Replay | Self::Auto)
    }

    fn writes(self) -> bool {
        matches!(self, Self::Record | Self::Auto)
    }

    /// Whether a miss may be sent to the server.
    pub fn calls(self) -> bool {
        self != Self::Replay
    }
}

#[derive(Serialize, Deserialize)]
struct Entry {
    request: ChatRequest,
    reply: ChatReply,
}

pub struct ReplayCache {
    dir: PathBuf,
    mode: ReplayMode,
}

impl ReplayCache {
    pub fn new(dir: impl Into<PathBuf>, mode: ReplayMode) -> Self {
        Self {
            dir: dir.into(),
            mode,
        }
    }

    pub fn mode(&self) -> ReplayMode {
        self.mode
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The request's key: sha256 of its JSON (serde writes fields in declaration order).
    pub fn key(req: &ChatRequest) -> Result<String> {
        let bytes = serde_json::to_vec(req).map_err(|e| CommonsenseError::Replay(e.to_string()))?;
        Ok(Sha256::digest(&bytes)
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect())
    }

    fn path(&self, req: &ChatRequest) -> Result<PathBuf> {
        Ok(self.dir.join(format!("{}.json", Self::key(req)?)))
    }

    /// The recorded reply to `req`, when the mode reads recordings and one exists.
    pub fn lookup(&self, req: &ChatRequest) -> Result<Option<ChatReply>> {
        if !self.mode.reads() {
            return Ok(None);
        }
        let path = self.path(req)?;
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(CommonsenseError::Replay(format!("{}: {e}", path.display()))),
        };
        let entry: Entry = serde_json::from_str(&text)
            .map_err(|e| CommonsenseError::Replay(format!("{}: {e}", path.display())))?;
        if entry.request != *req {
            return Err(CommonsenseError::Replay(format!(
                "{}: recorded for a different request",
                path.display()
            )));
        }
        Ok(Some(entry.reply))
    }

    /// Records `reply` when the mode writes (atomically: write then rename).
    pub fn store(&self, req: &ChatRequest, reply: &ChatReply) -> Result<()> {
        if !self.mode.writes() {
            return Ok(());
        }
        let err =
            |e: std::io::Error| CommonsenseError::Replay(format!("{}: {e}", self.dir.display()));
        std::fs::create_dir_all(&self.dir).map_err(err)?;
        let path = self.path(req)?;
        let entry = Entry {
            request: req.clone(),
            reply: reply.clone(),
        };
        let text = serde_json::to_string_pretty(&entry)
            .map_err(|e| CommonsenseError::Replay(e.to_string()))?;
        let tmp = path.with_extension("json.tmp");
        std::fs::write(&tmp, text).map_err(err)?;
        std::fs::rename(&tmp, &path).map_err(err)
    }
}
