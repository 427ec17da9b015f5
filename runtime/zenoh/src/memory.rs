//! A node's memory across restarts under the zenoh executor. When the node starts, its
//! memory is asked back from the robot's store on `memory/<node>`; while it runs, what
//! `Node::memory` gives is put there whenever it changed (at most once per period), and
//! once more when the node stops.
//!
//! Nothing is saved before the store has answered: a node that started while the store
//! was out of reach would otherwise overwrite the memory kept there with an empty one. A
//! saved memory the node cannot read stops the node with the reason, rather than run it
//! on part of it or save over it.

use std::sync::mpsc::{channel, Receiver, RecvTimeoutError, Sender};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::{anyhow, bail, Result};
use cmar_msgs::{Keys, Msg, NodeMemory, Schema, Stamped};
use cmar_node::Node;
use tracing::{info, warn};
use zenoh::pubsub::Publisher;
use zenoh::qos::CongestionControl;
use zenoh::{Session, Wait};

use crate::wire::{decode_sample, to_wire};

/// How long a node waits for the store's answer when it starts, and between asks.
const ASK_TIMEOUT: Duration = Duration::from_secs(3);

/// What the store answered about one node.
enum Answer {
    Saved(NodeMemory),
    /// The store holds nothing for the node (the store replies version 0).
    Nothing,
    Failed(String),
}

/// The `NodeMemory` a sample carries (a node's put, or the store's reply).
pub fn node_memory(sample: &zenoh::sample::Sample) -> Result<NodeMemory, String> {
    match decode_sample(sample, Some(Schema::NodeMemory)) {
        Ok(Stamped {
            msg: Msg::NodeMemory(m),
            ..
        }) => Ok(m),
        Ok(other) => Err(format!(
            "{} where a memory was expected",
            other.msg.schema()
        )),
        Err(e) => Err(e.to_string()),
    }
}

pub struct MemoryLink {
    node: String,
    key: String,
    every: Duration,
    publisher: Publisher<'static>,
    tx: Sender<Answer>,
    answers: Receiver<Answer>,
    answered: bool,
    asked_at: Instant,
    /// The node's memory when it started: restoring is only for a node still in it.
    initial: Option<(u16, Vec<u8>)>,
    saved: Option<(u16, Vec<u8>)>,
    checked_at: Instant,
}

impl MemoryLink {
    /// Links `node` to the store when it keeps memory (None otherwise), and restores
    /// what the store holds for it, waiting up to a few seconds for the answer.
    pub fn start(
        session: &Session,
        keys: &Keys,
        node: &mut dyn Node,
        every: Duration,
    ) -> Result<Option<Self>> {
        let Some(initial) = node.memory() else {
            return Ok(None);
        };
        let name = node.spec().name;
        let key = keys.memory(&name)?;
        let publisher = session
            .declare_publisher(key.clone())
            .congestion_control(CongestionControl::Block)
            .wait()
            .map_err(|e| anyhow!("node {name}: publishing on {key}: {e}"))?;
        let (tx, answers) = channel();
        let now = Instant::now();
        let mut link = Self {
            node: name,
            key,
            every,
            publisher,
            tx,
            answers,
            answered: false,
            asked_at: now,
            initial: Some(initial),
            saved: None,
            checked_at: now,
        };
        link.ask(session);
        match link.answers.recv_timeout(ASK_TIMEOUT) {
            Ok(answer) => link.apply(answer, node)?,
            Err(RecvTimeoutError::Timeout | RecvTimeoutError::Disconnected) => warn!(
                node = %link.node,
                key = %link.key,
                "no memory store answered; starting empty, and saving nothing until one does"
            ),
        }
        Ok(Some(link))
    }

    fn ask(&mut self, session: &Session) {
        self.asked_at = Instant::now();
        let tx = self.tx.clone();
        let sent = session
            .get(self.key.clone())
            .timeout(ASK_TIMEOUT)
            .callback(move |reply| {
                let answer = match reply.result() {
                    Ok(sample) => match node_memory(sample) {
                        Ok(m) if m.version == 0 => Answer::Nothing,
                        Ok(m) => Answer::Saved(m),
                        Err(e) => Answer::Failed(e),
                    },
                    Err(e) => {
                        Answer::Failed(String::from_utf8_lossy(&e.payload().to_bytes()).into())
                    }
                };
                let _ = tx.send(answer);
            })
            .wait();
        if let Err(e) = sent {
            warn!(node = %self.node, key = %self.key, "asking for the saved memory: {e}");
        }
    }

    fn apply(&mut self, answer: Answer, node: &mut dyn Node) -> Result<()> {
        match answer {
            Answer::Nothing => {
                info!(node = %self.node, "no memory saved yet; starting empty");
                self.answered = true;
            }
            Answer::Saved(m) if m.node != self.node => {
                warn!(node = %self.node, "the store answered with the memory of {}", m.node);
            }
            Answer::Saved(m) => {
                self.answered = true;
                if node.memory() != self.initial {
                    // The node has learnt since it started: what it knows now is newer.
                    warn!(
                        node = %self.node,
                        "the store answered late; this node's own memory replaces the saved one"
                    );
                    return Ok(());
                }
                match node.restore(m.version, &m.bytes) {
                    Ok(what) => {
                        info!(node = %self.node, bytes = m.bytes.len(), "memory restored: {what}");
                        self.saved = Some((m.version, m.bytes.to_vec()));
                    }
                    Err(e) => bail!(
                        "node {}: the saved memory (version {}, {} bytes) cannot be restored: \
                         {e}. It is kept as it is; `cmar memory clear --node {}` discards it",
                        self.node,
                        m.version,
                        m.bytes.len(),
                        self.node
                    ),
                }
            }
            Answer::Failed(reason) => {
                warn!(node = %self.node, key = %self.key, "asking for the saved memory: {reason}")
            }
        }
        Ok(())
    }

    /// Between ticks: takes a late answer, asks again while unanswered, and saves the
    /// node's memory when it changed and the period is up.
    pub fn poll(&mut self, session: &Session, node: &mut dyn Node) -> Result<()> {
        while let Ok(answer) = self.answers.try_recv() {
            if !self.answered {
                self.apply(answer, node)?;
            }
        }
        if !self.answered {
            if self.asked_at.elapsed() >= ASK_TIMEOUT {
                self.ask(session);
            }
            return Ok(());
        }
        if self.checked_at.elapsed() >= self.every {
            self.save(node);
        }
        Ok(())
    }

    /// Saves now if the memory changed (when the node stops).
    pub fn flush(&mut self, node: &mut dyn Node) {
        if self.answered {
            self.save(node);
        }
    }

    fn save(&mut self, node: &mut dyn Node) {
        self.checked_at = Instant::now();
        let Some(memory) = node.memory() else {
            return;
        };
        if self.saved.as_ref() == Some(&memory) {
            return;
        }
        let saved_unix_ms = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| d.as_millis() as u64);
        let stamped = Stamped {
            tick: 0,
            seq: 0,
            source: self.node.clone(),
            msg: Msg::NodeMemory(NodeMemory {
                node: self.node.clone(),
                version: memory.0,
                saved_unix_ms,
                bytes: memory.1.clone().into(),
            }),
        };
        let put = to_wire(&stamped)
            .map_err(|e| e.to_string())
            .and_then(|(enc, bytes)| {
                self.publisher
                    .put(bytes)
                    .encoding(enc)
                    .wait()
                    .map_err(|e| e.to_string())
            });
        match put {
            Ok(()) => self.saved = Some(memory),
            Err(e) => warn!(node = %self.node, key = %self.key, "saving memory: {e}"),
        }
    }
}
