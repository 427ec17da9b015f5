//! Wire codecs. A payload is the envelope header (tick, seq, source) followed by the
//! body, in bincode's legacy layout (fixed-width little-endian, the layout the Python
//! bridge mirrors) or in JSON. The encoding string names format, schema and version:
//! `application/bincode;cmar.Odometry/2` or `application/json;cmar.Odometry/2`.
//!
//! Decoding is bounded by the payload: bincode's limit is the payload's own length, so a
//! length prefix is checked against the bytes that are left before anything is
//! allocated (a forged `u64::MAX` string length costs nothing), JSON is held to the same
//! size and to serde_json's nesting limit, and a body that decodes must then pass its
//! schema's invariants (`validate`). A payload from the network can be refused; it can
//! never take a node down.

use std::sync::Arc;

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use bincode::Options;

use crate::keys::Schema;
use crate::msg::{Msg, Stamped};
use crate::types::*;
use crate::validate;

/// No payload of the contract is larger (a 4K camera frame is about 150 MiB raw; the
/// Fetch's head camera sends 3.4 MiB). Larger payloads are refused unread.
pub const MAX_PAYLOAD_BYTES: usize = 256 << 20;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    Bincode,
    Json,
}

impl Format {
    fn mime(self) -> &'static str {
        match self {
            Format::Bincode => "application/bincode",
            Format::Json => "application/json",
        }
    }
}

/// A parsed encoding string.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WireEncoding {
    pub format: Format,
    pub schema: Schema,
    pub version: u16,
}

impl WireEncoding {
    pub fn new(format: Format, schema: Schema) -> Self {
        Self {
            format,
            schema,
            version: schema.version(),
        }
    }

    pub fn parse(text: &str) -> Result<Self, CodecError> {
        let bad = || CodecError::Encoding(text.to_string());
        let (mime, schema) = text.split_once(';').ok_or_else(bad)?;
        let format = match mime {
            "application/bincode" => Format::Bincode,
            "application/json" => Format::Json,
            _ => return Err(bad()),
        };
        let (schema, version) = Schema::parse(schema).ok_or_else(bad)?;
        Ok(Self {
            format,
            schema,
            version,
        })
    }
}

impl std::fmt::Display for WireEncoding {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{};{}/{}",
            self.format.mime(),
            self.schema.name(),
            self.version
        )
    }
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CodecError {
    #[error("unknown encoding `{0}` (expected application/bincode;cmar.<Schema>/<version> or application/json;...)")]
    Encoding(String),
    #[error("schema {got} where the contract says {expected}")]
    WrongSchema { expected: String, got: String },
    #[error("schema version {got} of {schema}, this build speaks {supported}")]
    Version {
        schema: String,
        got: u16,
        supported: u16,
    },
    #[error("payload does not decode as {schema}: {reason}")]
    Body { schema: String, reason: String },
    #[error("{schema} payload breaks the schema: {reason}")]
    Invalid { schema: String, reason: String },
    #[error("payload of {bytes} bytes is over the {limit}-byte limit")]
    TooLarge { bytes: usize, limit: usize },
    #[error("cannot encode {schema}: {reason}")]
    Encode { schema: String, reason: String },
}

/// bincode's fixed-width little-endian layout (bincode 1's default serde layout, which
/// the Python bridge mirrors).
pub(crate) fn bincode_options() -> impl Options {
    bincode::DefaultOptions::new()
        .with_fixint_encoding()
        .with_little_endian()
}

/// A node's own state in the contract's bincode layout (the bytes of a `NodeMemory`).
pub fn encode_value<T: Serialize>(value: &T) -> Result<Vec<u8>, String> {
    bincode_options()
        .serialize(value)
        .map_err(|e| e.to_string())
}

/// Reads back [`encode_value`]'s bytes, every length bounded by the bytes there are and
/// nothing left over.
pub fn decode_value<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, String> {
    bincode_options()
        .with_limit(bytes.len() as u64)
        .reject_trailing_bytes()
        .deserialize(bytes)
        .map_err(|e| e.to_string())
}

#[derive(Serialize)]
struct WireOut<'a, T> {
    tick: u64,
    seq: u64,
    source: &'a str,
    body: &'a T,
}

#[derive(Deserialize)]
struct WireIn<T> {
    tick: u64,
    seq: u64,
    source: String,
    body: T,
}

fn enc<T: Serialize>(s: &Stamped, body: &T, format: Format) -> Result<Vec<u8>, CodecError> {
    let wire = WireOut {
        tick: s.tick,
        seq: s.seq,
        source: &s.source,
        body,
    };
    let err = |e: String| CodecError::Encode {
        schema: s.msg.schema().to_string(),
        reason: e,
    };
    match format {
        Format::Bincode => bincode_options()
            .serialize(&wire)
            .map_err(|e| err(e.to_string())),
        Format::Json => serde_json::to_vec(&wire).map_err(|e| err(e.to_string())),
    }
}

/// Encodes a stamped message; returns the encoding string and the payload bytes.
pub fn encode(s: &Stamped, format: Format) -> Result<(WireEncoding, Vec<u8>), CodecError> {
    let bytes = match &s.msg {
        Msg::CameraFrame(b) => enc(s, b.as_ref(), format),
        Msg::Odometry(b) => enc(s, b, format),
        Msg::ContainerView(b) => enc(s, b, format),
        Msg::ObjectObservations(b) => enc(s, b, format),
        Msg::BevMap(b) => enc(s, b.as_ref(), format),
        Msg::MapTopology(b) => enc(s, b.as_ref(), format),
        Msg::PathRequest(b) => enc(s, b, format),
        Msg::PathReply(b) => enc(s, b, format),
        Msg::PlanDecision(b) => enc(s, b, format),
        Msg::SceneGraph(b) => enc(s, b.as_ref(), format),
        Msg::ActuationGoal(b) => enc(s, b, format),
        Msg::CmdVel(b) => enc(s, b, format),
        Msg::Articulate(b) => enc(s, b, format),
        Msg::ActuationStatus(b) => enc(s, b, format),
        Msg::TaskRequest(b) => enc(s, b, format),
        Msg::TaskStatus(b) => enc(s, b, format),
        Msg::SimControl(b) => enc(s, b, format),
        Msg::SimReply(b) => enc(s, b, format),
        Msg::GroundTruth(b) => enc(s, b, format),
        Msg::Blob(b) => enc(s, b, format),
        Msg::TickDone(b) => enc(s, b, format),
        Msg::Safety(b) => enc(s, b, format),
        Msg::Detections(b) => enc(s, b.as_ref(), format),
        Msg::HeadCommand(b) => enc(s, b, format),
        Msg::JointState(b) => enc(s, b, format),
        Msg::NodeMemory(b) => enc(s, b, format),
    }?;
    Ok((WireEncoding::new(format, s.msg.schema()), bytes))
}

fn dec<T: DeserializeOwned>(
    bytes: &[u8],
    enc: WireEncoding,
    wrap: impl FnOnce(T) -> Msg,
) -> Result<Stamped, CodecError> {
    let err = |reason: String| CodecError::Body {
        schema: enc.schema.to_string(),
        reason,
    };
    let wire: WireIn<T> = match enc.format {
        // The limit is the payload itself: every length is checked against what is left.
        Format::Bincode => bincode_options()
            .with_limit(bytes.len() as u64)
            .reject_trailing_bytes()
            .deserialize(bytes)
            .map_err(|e| err(e.to_string()))?,
        Format::Json => serde_json::from_slice(bytes).map_err(|e| err(e.to_string()))?,
    };
    let msg = wrap(wire.body);
    validate::check(&msg).map_err(|reason| CodecError::Invalid {
        schema: enc.schema.to_string(),
        reason,
    })?;
    Ok(Stamped {
        tick: wire.tick,
        seq: wire.seq,
        source: wire.source,
        msg,
    })
}

/// Decodes a payload. `expected` is the schema the key's contract names: a payload of
/// another schema or version is refused before its bytes are read.
pub fn decode(
    encoding: &str,
    bytes: &[u8],
    expected: Option<Schema>,
) -> Result<Stamped, CodecError> {
    let enc = WireEncoding::parse(encoding)?;
    if bytes.len() > MAX_PAYLOAD_BYTES {
        return Err(CodecError::TooLarge {
            bytes: bytes.len(),
            limit: MAX_PAYLOAD_BYTES,
        });
    }
    if let Some(expected) = expected {
        if expected != enc.schema {
            return Err(CodecError::WrongSchema {
                expected: expected.to_string(),
                got: format!("{}/{}", enc.schema.name(), enc.version),
            });
        }
    }
    if enc.version != enc.schema.version() {
        return Err(CodecError::Version {
            schema: enc.schema.name().to_string(),
            got: enc.version,
            supported: enc.schema.version(),
        });
    }
    match enc.schema {
        Schema::CameraFrame => dec(bytes, enc, |b: CameraFrame| Msg::CameraFrame(Arc::new(b))),
        Schema::Odometry => dec(bytes, enc, Msg::Odometry),
        Schema::ContainerView => dec(bytes, enc, Msg::ContainerView),
        Schema::ObjectObservations => dec(bytes, enc, Msg::ObjectObservations),
        Schema::BevMap => dec(bytes, enc, |b: BevMap| Msg::BevMap(Arc::new(b))),
        Schema::MapTopology => dec(bytes, enc, |b: MapTopology| Msg::MapTopology(Arc::new(b))),
        Schema::PathRequest => dec(bytes, enc, Msg::PathRequest),
        Schema::PathReply => dec(bytes, enc, Msg::PathReply),
        Schema::PlanDecision => dec(bytes, enc, Msg::PlanDecision),
        Schema::SceneGraph => dec(bytes, enc, |b: SceneGraphMsg| Msg::SceneGraph(Arc::new(b))),
        Schema::ActuationGoal => dec(bytes, enc, Msg::ActuationGoal),
        Schema::CmdVel => dec(bytes, enc, Msg::CmdVel),
        Schema::Articulate => dec(bytes, enc, Msg::Articulate),
        Schema::ActuationStatus => dec(bytes, enc, Msg::ActuationStatus),
        Schema::TaskRequest => dec(bytes, enc, Msg::TaskRequest),
        Schema::TaskStatus => dec(bytes, enc, Msg::TaskStatus),
        Schema::SimControl => dec(bytes, enc, Msg::SimControl),
        Schema::SimReply => dec(bytes, enc, Msg::SimReply),
        Schema::GroundTruth => dec(bytes, enc, Msg::GroundTruth),
        Schema::Blob => dec(bytes, enc, Msg::Blob),
        Schema::TickDone => dec(bytes, enc, Msg::TickDone),
        Schema::Safety => dec(bytes, enc, Msg::Safety),
        Schema::Detections => dec(bytes, enc, |b: Detections| Msg::Detections(Arc::new(b))),
        Schema::HeadCommand => dec(bytes, enc, Msg::HeadCommand),
        Schema::JointState => dec(bytes, enc, Msg::JointState),
        Schema::NodeMemory => dec(bytes, enc, Msg::NodeMemory),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Pose2;

    fn odom() -> Stamped {
        Stamped {
            tick: 7,
            seq: 3,
            source: "sim".into(),
            msg: Msg::Odometry(Odometry {
                stamp: 0.7,
                pose: Pose2::new(1.0, -2.0, 0.5),
                linear: 0.25,
                angular: -0.1,
            }),
        }
    }

    #[test]
    fn bincode_and_json_round_trip() {
        for format in [Format::Bincode, Format::Json] {
            let (enc, bytes) = encode(&odom(), format).unwrap();
            let back = decode(&enc.to_string(), &bytes, Some(Schema::Odometry)).unwrap();
            assert_eq!(back, odom());
        }
    }

    #[test]
    fn bincode_layout_is_fixed_width_little_endian() {
        let (_, bytes) = encode(&odom(), Format::Bincode).unwrap();
        // tick u64, seq u64, source (u64 length + bytes), then four f64 and the pose.
        assert_eq!(&bytes[0..8], &7u64.to_le_bytes());
        assert_eq!(&bytes[8..16], &3u64.to_le_bytes());
        assert_eq!(&bytes[16..24], &3u64.to_le_bytes());
        assert_eq!(&bytes[24..27], b"sim");
        assert_eq!(&bytes[27..35], &0.7f64.to_le_bytes());
        assert_eq!(bytes.len(), 27 + 6 * 8);
    }

    #[test]
    fn garbage_wrong_schema_and_trailing_bytes_are_errors() {
        let (enc, mut bytes) = encode(&odom(), Format::Bincode).unwrap();
        assert!(matches!(
            decode(&enc.to_string(), &bytes, Some(Schema::CmdVel)),
            Err(CodecError::WrongSchema { .. })
        ));
        assert!(matches!(
            decode(&enc.to_string(), &[1, 2, 3], None),
            Err(CodecError::Body { .. })
        ));
        assert!(matches!(
            decode("text/plain", &bytes, None),
            Err(CodecError::Encoding(_))
        ));
        assert!(matches!(
            decode("application/bincode;cmar.Odometry/99", &bytes, None),
            Err(CodecError::Version { .. })
        ));
        bytes.push(0);
        assert!(matches!(
            decode(&enc.to_string(), &bytes, None),
            Err(CodecError::Body { .. })
        ));
    }
}
