//! The codec's path for large payloads: camera frames and blobs are encoded as segments
//! that lend their pixel buffers to the transport, and decoded from a shared payload
//! with their pixels left in it (`Bytes::slice`), so a 1 MiB frame crosses a node
//! boundary without being copied by cmar. The bytes are exactly those of the generic
//! bincode path (`codec::encode` / `codec::decode`), with the same bounds and the same
//! invariants; tests and the fuzzer hold the two paths to the same answers.

use std::sync::Arc;

use bincode::Options;
use bytes::Bytes;

use crate::codec::{self, CodecError, Format, WireEncoding, MAX_PAYLOAD_BYTES};
use crate::geometry::Pose3;
use crate::keys::Schema;
use crate::msg::{Msg, Stamped};
use crate::pixels::Pixels;
use crate::types::{Blob, CameraFrame, InstanceLabel, Intrinsics};
use crate::validate;

/// Encodes in bincode as segments whose concatenation is `codec::encode`'s payload;
/// the large buffers of a camera frame or blob are shared, not copied.
pub fn encode_segments(s: &Stamped) -> Result<(WireEncoding, Vec<Bytes>), CodecError> {
    let enc = WireEncoding::new(Format::Bincode, s.msg.schema());
    let err = |e: bincode::Error| CodecError::Encode {
        schema: s.msg.schema().to_string(),
        reason: e.to_string(),
    };
    let opts = codec::bincode_options;
    let envelope = (s.tick, s.seq, s.source.as_str());
    let len = |n: usize| Bytes::copy_from_slice(&(n as u64).to_le_bytes());
    match &s.msg {
        Msg::CameraFrame(f) => {
            let head = (
                envelope,
                f.seq,
                f.stamp,
                f.intrinsics,
                f.camera_pose,
                f.rgb.len() as u64,
            );
            let head = opts().serialize(&head).map_err(err)?;
            let labels = opts().serialize(&f.labels).map_err(err)?;
            Ok((
                enc,
                vec![
                    head.into(),
                    f.rgb.clone(),
                    len(f.depth.len()),
                    f.depth.le_bytes().clone(),
                    len(f.segmentation.len()),
                    f.segmentation.le_bytes().clone(),
                    labels.into(),
                ],
            ))
        }
        Msg::Blob(b) => {
            let head = opts()
                .serialize(&(envelope, b.bytes.len() as u64))
                .map_err(err)?;
            Ok((enc, vec![head.into(), b.bytes.clone()]))
        }
        _ => {
            let (enc, bytes) = codec::encode(s, Format::Bincode)?;
            Ok((enc, vec![bytes.into()]))
        }
    }
}

/// Decodes a payload held in shared memory, given as the segments the transport
/// delivered it in (one, or the sender's segments, or fragments); camera frames and
/// blobs keep every buffer that lies within one segment where it is. Same answers as
/// `codec::decode` on the segments joined.
pub fn decode_shared(
    encoding: &str,
    segments: &[Bytes],
    expected: Option<Schema>,
) -> Result<Stamped, CodecError> {
    let enc = WireEncoding::parse(encoding)?;
    let total: usize = segments.iter().map(Bytes::len).sum();
    let fast = enc.format == Format::Bincode
        && matches!(enc.schema, Schema::CameraFrame | Schema::Blob)
        && expected.is_none_or(|e| e == enc.schema)
        && enc.version == enc.schema.version()
        && total <= MAX_PAYLOAD_BYTES;
    if !fast {
        return match segments {
            [one] => codec::decode(encoding, one, expected),
            _ => codec::decode(encoding, &segments.concat(), expected),
        };
    }
    let mut r = Cursor {
        segments,
        seg: 0,
        off: 0,
        left: total,
        schema: enc.schema,
    };
    let msg = match enc.schema {
        Schema::CameraFrame => {
            type Head = ((u64, u64, String), u64, f64, Intrinsics, Pose3);
            let ((tick, seq, source), fseq, stamp, intrinsics, camera_pose): Head = r.bincode()?;
            let rgb = r.counted(1)?;
            let depth = r.counted(4)?;
            let segmentation = r.counted(4)?;
            let labels: Vec<InstanceLabel> = r.bincode()?;
            r.end()?;
            let frame = CameraFrame {
                seq: fseq,
                stamp,
                intrinsics,
                camera_pose,
                rgb,
                depth: Pixels::from_le_bytes(depth),
                segmentation: Pixels::from_le_bytes(segmentation),
                labels,
            };
            Stamped {
                tick,
                seq,
                source,
                msg: Msg::CameraFrame(Arc::new(frame)),
            }
        }
        Schema::Blob => {
            let (tick, seq, source): (u64, u64, String) = r.bincode()?;
            let bytes = r.counted(1)?;
            r.end()?;
            Stamped {
                tick,
                seq,
                source,
                msg: Msg::Blob(Blob { bytes }),
            }
        }
        _ => unreachable!("only the fast schemas get here"),
    };
    validate::check(&msg.msg).map_err(|reason| CodecError::Invalid {
        schema: enc.schema.to_string(),
        reason,
    })?;
    Ok(msg)
}

/// Reads segments front to back as one payload, every length checked against what is
/// left.
struct Cursor<'a> {
    segments: &'a [Bytes],
    seg: usize,
    off: usize,
    left: usize,
    schema: Schema,
}

impl std::io::Read for Cursor<'_> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        self.skip_exhausted();
        let Some(s) = self.segments.get(self.seg) else {
            return Ok(0);
        };
        let n = buf.len().min(s.len() - self.off);
        buf[..n].copy_from_slice(&s[self.off..self.off + n]);
        self.advance(n);
        Ok(n)
    }
}

impl Cursor<'_> {
    fn err(&self, reason: String) -> CodecError {
        CodecError::Body {
            schema: self.schema.to_string(),
            reason,
        }
    }

    fn at(&self) -> usize {
        self.segments.iter().map(Bytes::len).sum::<usize>() - self.left
    }

    fn skip_exhausted(&mut self) {
        while self.seg < self.segments.len() && self.off == self.segments[self.seg].len() {
            self.seg += 1;
            self.off = 0;
        }
    }

    fn advance(&mut self, n: usize) {
        self.off += n;
        self.left -= n;
    }

    /// A bincode value, bounded by the bytes left.
    fn bincode<T: serde::de::DeserializeOwned>(&mut self) -> Result<T, CodecError> {
        let limit = self.left as u64;
        codec::bincode_options()
            .with_limit(limit)
            .deserialize_from(&mut *self)
            .map_err(|e| self.err(e.to_string()))
    }

    /// A `u64` count of `size`-byte elements and their bytes: shared with the payload
    /// when they lie in one segment, joined into a buffer of their own when not.
    fn counted(&mut self, size: usize) -> Result<Bytes, CodecError> {
        let mut len = [0u8; 8];
        if self.left < 8 {
            return Err(self.err(format!(
                "payload ends inside a length at byte {}",
                self.at()
            )));
        }
        std::io::Read::read_exact(self, &mut len).map_err(|e| self.err(e.to_string()))?;
        let n = u64::from_le_bytes(len);
        let room = self.left / size;
        if n > room as u64 {
            return Err(self.err(format!(
                "length {n} at byte {} is more than the {room} elements left",
                self.at() - 8
            )));
        }
        let bytes = n as usize * size;
        self.skip_exhausted();
        if bytes == 0 {
            return Ok(Bytes::new());
        }
        let s = &self.segments[self.seg];
        if s.len() - self.off >= bytes {
            let out = s.slice(self.off..self.off + bytes);
            self.advance(bytes);
            return Ok(out);
        }
        // Joined segment by segment into a buffer that is never zeroed first: a pass
        // over a megabyte is a tenth of a frame's latency.
        let mut out = Vec::with_capacity(bytes);
        while out.len() < bytes {
            self.skip_exhausted();
            let Some(s) = self.segments.get(self.seg) else {
                return Err(self.err(format!(
                    "payload ends inside a buffer at byte {}",
                    self.at()
                )));
            };
            let n = (bytes - out.len()).min(s.len() - self.off);
            out.extend_from_slice(&s[self.off..self.off + n]);
            self.advance(n);
        }
        Ok(out.into())
    }

    fn end(&self) -> Result<(), CodecError> {
        match self.left {
            0 => Ok(()),
            n => Err(self.err(format!("{n} trailing bytes after the message"))),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::samples;

    #[test]
    fn segments_concatenate_to_the_generic_payload_and_decode_alike() {
        for schema in Schema::ALL {
            let s = samples::stamped(schema);
            let (enc, generic) = codec::encode(&s, Format::Bincode).unwrap();
            let (enc2, parts) = encode_segments(&s).unwrap();
            assert_eq!(enc, enc2);
            assert_eq!(parts.concat(), generic, "{schema}");
            let back = decode_shared(&enc.to_string(), &[generic.into()], Some(schema)).unwrap();
            assert_eq!(back, s, "{schema}");
            // As the sender's segments, and cut at every byte into two.
            let back = decode_shared(&enc.to_string(), &parts, Some(schema)).unwrap();
            assert_eq!(back, s, "{schema}");
            let joined = parts.concat();
            for cut in 0..=joined.len() {
                let two = [
                    Bytes::copy_from_slice(&joined[..cut]),
                    Bytes::copy_from_slice(&joined[cut..]),
                ];
                let back = decode_shared(&enc.to_string(), &two, Some(schema)).unwrap();
                assert_eq!(back, s, "{schema} cut at {cut}");
            }
        }
    }

    #[test]
    fn a_decoded_frame_keeps_its_pixels_in_the_payload() {
        let s = samples::stamped(Schema::CameraFrame);
        let (enc, bytes) = codec::encode(&s, Format::Bincode).unwrap();
        let payload = Bytes::from(bytes);
        let range = payload.as_ptr_range();
        let back = decode_shared(&enc.to_string(), std::slice::from_ref(&payload), None).unwrap();
        let Msg::CameraFrame(f) = back.msg else {
            panic!()
        };
        for buf in [&f.rgb, f.depth.le_bytes(), f.segmentation.le_bytes()] {
            assert!(range.contains(&buf.as_ptr()), "a buffer was copied");
        }
    }
}
