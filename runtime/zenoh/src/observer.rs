//! An observer session: a participant outside the node graph (a supervisor, a test, an
//! operator console) that subscribes, publishes and queries with the same codec.

use std::sync::mpsc::{channel, Receiver};
use std::time::Duration;

use anyhow::{anyhow, Context, Result};
use cmar_msgs::{codec, Format, Keys, Msg, Stamped};
use cmar_node::Input;
use zenoh::{Session, Wait};

use crate::wire::to_wire;

pub struct Observer {
    session: Session,
    keys: Keys,
    name: String,
}

impl Observer {
    pub fn open(config: zenoh::Config, keys: Keys, name: &str) -> Result<Self> {
        let session = zenoh::open(config)
            .wait()
            .map_err(|e| anyhow!("opening zenoh session for {name}: {e}"))?;
        Ok(Self {
            session,
            keys,
            name: name.to_string(),
        })
    }

    pub fn keys(&self) -> &Keys {
        &self.keys
    }

    pub fn session(&self) -> &Session {
        &self.session
    }

    fn stamp(&self, msg: Msg) -> Stamped {
        Stamped {
            tick: 0,
            seq: 0,
            source: self.name.clone(),
            msg,
        }
    }

    /// Publishes one message (bincode).
    pub fn put(&self, key: &str, msg: Msg) -> Result<()> {
        let (enc, bytes) = to_wire(&self.stamp(msg))?;
        self.session
            .put(key, bytes)
            .encoding(enc)
            .wait()
            .map_err(|e| anyhow!("put on {key}: {e}"))
    }

    /// Queries `key` and decodes the first reply.
    pub fn query(&self, key: &str, request: Option<Msg>, timeout: Duration) -> Result<Msg> {
        let mut get = self.session.get(key).timeout(timeout);
        if let Some(req) = request {
            let (enc, bytes) = to_wire(&self.stamp(req))?;
            get = get.payload(bytes).encoding(enc);
        }
        let replies = get.wait().map_err(|e| anyhow!("query on {key}: {e}"))?;
        let reply = replies
            .recv()
            .map_err(|_| anyhow!("query on {key}: no reply within {timeout:?}"))?;
        match reply.result() {
            Ok(sample) => {
                let bytes = sample.payload().to_bytes();
                let s = codec::decode(&sample.encoding().to_string(), &bytes, None)
                    .with_context(|| format!("reply on {key}"))?;
                Ok(s.msg)
            }
            Err(e) => Err(anyhow!(
                "query on {key} answered with an error: {}",
                String::from_utf8_lossy(&e.payload().to_bytes())
            )),
        }
    }

    /// Subscribes to `keyexpr`; decodable samples arrive on the returned channel.
    pub fn subscribe(
        &self,
        keyexpr: &str,
    ) -> Result<(zenoh::pubsub::Subscriber<()>, Receiver<Input>)> {
        let (tx, rx) = channel();
        let sub = self
            .session
            .declare_subscriber(keyexpr)
            .callback(move |sample| {
                let key = sample.key_expr().as_str().to_string();
                let bytes = sample.payload().to_bytes();
                if let Ok(stamped) = codec::decode(&sample.encoding().to_string(), &bytes, None) {
                    let _ = tx.send(Input { key, stamped });
                }
            })
            .wait()
            .map_err(|e| anyhow!("subscribing to {keyexpr}: {e}"))?;
        Ok((sub, rx))
    }

    /// The nodes whose liveliness tokens are present now.
    pub fn alive_nodes(&self, timeout: Duration) -> Result<Vec<String>> {
        let replies = self
            .session
            .liveliness()
            .get(self.keys.alive_all())
            .timeout(timeout)
            .wait()
            .map_err(|e| anyhow!("liveliness query: {e}"))?;
        let mut nodes = Vec::new();
        while let Ok(reply) = replies.recv() {
            if let Ok(sample) = reply.result() {
                if let Some(n) = self.keys.node_of(sample.key_expr().as_str(), "alive") {
                    nodes.push(n.to_string());
                }
            }
        }
        nodes.sort();
        nodes.dedup();
        Ok(nodes)
    }

    /// Publishes raw bytes with an arbitrary encoding (fault-injection tests).
    pub fn put_raw(&self, key: &str, encoding: &str, bytes: Vec<u8>) -> Result<()> {
        self.session
            .put(key, bytes)
            .encoding(encoding)
            .wait()
            .map_err(|e| anyhow!("put on {key}: {e}"))
    }

    /// JSON-encoded put, as a non-Rust peer would send.
    pub fn put_json(&self, key: &str, msg: Msg) -> Result<()> {
        let (enc, bytes) = codec::encode(&self.stamp(msg), Format::Json)?;
        self.put_raw(key, &enc.to_string(), bytes)
    }
}
