//! The one codec path between `Stamped` messages and zenoh payloads, with the
//! counted, log-once-per-key rejection of payloads that do not decode.

use std::collections::BTreeMap;

use cmar_msgs::{codec, Bytes, Keys, Stamped};
use tracing::warn;
use zenoh::bytes::{Encoding, ZBytes};

/// Encodes for a put or a reply: bincode, with the schema in the encoding. A camera
/// frame's or blob's buffers become slices of the payload, not copies.
pub fn to_wire(s: &Stamped) -> Result<(Encoding, ZBytes), codec::CodecError> {
    let (enc, segments) = cmar_msgs::encode_segments(s)?;
    let payload = match <[Bytes; 1]>::try_from(segments) {
        Ok([one]) => ZBytes::from(one),
        Err(segments) => {
            let mut w = ZBytes::writer();
            for segment in segments {
                w.append(ZBytes::from(segment));
            }
            w.finish()
        }
    };
    Ok((Encoding::from(enc.to_string().as_str()), payload))
}

/// Decodes a received sample (a put or a reply) by its encoding; `expected` as for
/// `cmar_msgs::decode_shared`.
pub fn decode_sample(
    sample: &zenoh::sample::Sample,
    expected: Option<cmar_msgs::Schema>,
) -> Result<Stamped, codec::CodecError> {
    let bytes = shared_payload(sample.payload());
    cmar_msgs::decode_shared(&sample.encoding().to_string(), &bytes, expected)
}

/// The payload's slices as zenoh delivered them, each lent to `Bytes` as it is.
pub fn shared_payload(payload: &ZBytes) -> Vec<Bytes> {
    (0..payload.slices().count())
        .map(|i| Bytes::from_owner(SliceOf(payload.clone(), i)))
        .collect()
}

/// Slice `i` of a `ZBytes` (`Bytes::from_owner` reads it once, when it takes it).
struct SliceOf(ZBytes, usize);

impl AsRef<[u8]> for SliceOf {
    fn as_ref(&self) -> &[u8] {
        self.0.slices().nth(self.1).unwrap_or(&[])
    }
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
        bytes: &[Bytes],
    ) -> Option<Stamped> {
        match cmar_msgs::decode_shared(encoding, bytes, keys.schema_of(key)) {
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
