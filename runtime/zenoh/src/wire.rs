//! The one codec path between `Stamped` messages and zenoh payloads, with the
//! counted, log-once-per-key rejection of payloads that do not decode.

use std::collections::BTreeMap;

use cmar_msgs::{codec, Format, Keys, Stamped};
use tracing::warn;
use zenoh::bytes::Encoding;

/// Encodes for a put or a reply: bincode, with the schema in the encoding.
pub fn to_wire(s: &Stamped) -> Result<(Encoding, Vec<u8>), codec::CodecError> {
    let (enc, bytes) = codec::encode(s, Format::Bincode)?;
    Ok((Encoding::from(enc.to_string().as_str()), bytes))
}

/// Counts and logs (once per key) payloads that were dropped.
#[derive(Debug, Default)]
pub struct RejectLog {
    per_key: BTreeMap<String, u64>,
}

impl RejectLog {
    /// Decodes a payload received on `key`; a payload that does not fit the key's
    /// contract is counted, logged the first time for that key, and dropped.
    pub fn decode(
        &mut self,
        node: &str,
        keys: &Keys,
        key: &str,
        encoding: &str,
        bytes: &[u8],
    ) -> Option<Stamped> {
        match codec::decode(encoding, bytes, keys.schema_of(key)) {
            Ok(s) => Some(s),
            Err(e) => {
                self.reject(node, key, &e.to_string());
                None
            }
        }
    }

    /// Counts a payload dropped on `key` for `reason`, logging the first one per key.
    pub fn reject(&mut self, node: &str, key: &str, reason: &str) {
        let n = self.per_key.entry(key.to_string()).or_insert(0);
        if *n == 0 {
            warn!(
                node,
                key, "dropping payload: {reason} (further drops on this key are counted silently)"
            );
        }
        *n += 1;
    }

    pub fn total(&self) -> u64 {
        self.per_key.values().sum()
    }

    pub fn per_key(&self) -> &BTreeMap<String, u64> {
        &self.per_key
    }
}
