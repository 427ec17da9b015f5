//! Image buffers that a payload can lend without a copy. A received camera frame's depth
//! and segmentation stay where zenoh put them: `Pixels<T>` holds their little-endian
//! bytes (a shared `Bytes`, at whatever alignment they arrived) and reads values out of
//! them, and a frame built by a camera hands its `Vec<T>` to the encoder the same way.
//! Its serde form is a sequence of `T`, exactly `Vec<T>`'s, so the wire layout is the
//! one the Python bridge and the golden bytes know.

use std::fmt;
use std::marker::PhantomData;

use bytes::Bytes;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// A pixel value that is plain little-endian bytes on the wire.
pub trait Pixel: bytemuck::Pod + Send + Sync + PartialEq + fmt::Debug {
    fn from_le(bytes: [u8; 4]) -> Self;
}

impl Pixel for f32 {
    fn from_le(bytes: [u8; 4]) -> Self {
        f32::from_le_bytes(bytes)
    }
}

impl Pixel for u32 {
    fn from_le(bytes: [u8; 4]) -> Self {
        u32::from_le_bytes(bytes)
    }
}

/// Row-major pixels of one image channel.
#[derive(Clone)]
pub struct Pixels<T: Pixel> {
    /// `len() * 4` little-endian bytes.
    bytes: Bytes,
    _t: PhantomData<T>,
}

/// A `Vec<T>` seen as its bytes, so `Bytes` can own it without copying.
struct VecBytes<T: Pixel>(Vec<T>);

impl<T: Pixel> AsRef<[u8]> for VecBytes<T> {
    fn as_ref(&self) -> &[u8] {
        bytemuck::cast_slice(&self.0)
    }
}

impl<T: Pixel> Pixels<T> {
    /// Wraps little-endian pixel bytes (a slice of a received payload, say).
    ///
    /// # Panics
    /// If the length is not a whole number of pixels; the codec checks it first.
    pub fn from_le_bytes(bytes: Bytes) -> Self {
        assert_eq!(bytes.len() % 4, 0, "pixel bytes must be whole pixels");
        Self {
            bytes,
            _t: PhantomData,
        }
    }

    /// The little-endian bytes, shared.
    pub fn le_bytes(&self) -> &Bytes {
        &self.bytes
    }

    pub fn len(&self) -> usize {
        self.bytes.len() / 4
    }

    pub fn is_empty(&self) -> bool {
        self.bytes.is_empty()
    }

    /// The pixel at `i`, if there is one.
    pub fn get(&self, i: usize) -> Option<T> {
        let b = self.bytes.get(4 * i..4 * i + 4)?;
        Some(T::from_le([b[0], b[1], b[2], b[3]]))
    }

    /// Every pixel in order (unaligned little-endian loads: as fast as a slice's).
    pub fn iter(&self) -> impl ExactSizeIterator<Item = T> + '_ {
        self.bytes
            .chunks_exact(4)
            .map(|b| T::from_le([b[0], b[1], b[2], b[3]]))
    }

    pub fn to_vec(&self) -> Vec<T> {
        self.iter().collect()
    }

    /// Changes the pixels (a copy, since a shared buffer is read-only).
    pub fn modify(&mut self, f: impl FnOnce(&mut Vec<T>)) {
        let mut v = self.to_vec();
        f(&mut v);
        *self = Self::from(v);
    }
}

impl<T: Pixel> From<Vec<T>> for Pixels<T> {
    fn from(v: Vec<T>) -> Self {
        // The in-memory layout is the wire's on a little-endian host; elsewhere, swap.
        let v = if cfg!(target_endian = "little") {
            v
        } else {
            v.into_iter()
                .map(|p| {
                    let mut b: [u8; 4] = bytemuck::cast(p);
                    b.reverse();
                    bytemuck::cast(b)
                })
                .collect()
        };
        Self {
            bytes: Bytes::from_owner(VecBytes(v)),
            _t: PhantomData,
        }
    }
}

impl<T: Pixel> FromIterator<T> for Pixels<T> {
    fn from_iter<I: IntoIterator<Item = T>>(iter: I) -> Self {
        Self::from(iter.into_iter().collect::<Vec<T>>())
    }
}

impl<T: Pixel> PartialEq for Pixels<T> {
    fn eq(&self, other: &Self) -> bool {
        self.bytes == other.bytes
    }
}

impl<T: Pixel> fmt::Debug for Pixels<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Pixels<{}>[{}]", std::any::type_name::<T>(), self.len())
    }
}

impl<T: Pixel + Serialize> Serialize for Pixels<T> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.iter())
    }
}

impl<'de, T: Pixel + Deserialize<'de>> Deserialize<'de> for Pixels<T> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        Vec::<T>::deserialize(d).map(Self::from)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_read_back_at_any_alignment() {
        let v: Vec<f32> = (0..10).map(|i| i as f32 * 0.5).collect();
        let mut raw = vec![0xAAu8];
        raw.extend(v.iter().flat_map(|x| x.to_le_bytes()));
        let shared = Bytes::from(raw).slice(1..);
        let p: Pixels<f32> = Pixels::from_le_bytes(shared);
        assert_eq!(p.to_vec(), v);
        assert_eq!(p.get(3), Some(1.5));
        assert_eq!(p.get(10), None);
        assert_eq!(p, Pixels::from(v));
    }

    #[test]
    fn a_vec_is_lent_without_a_copy() {
        let v: Vec<u32> = vec![1, 2, 3];
        let ptr = v.as_ptr() as *const u8;
        let p = Pixels::from(v);
        assert_eq!(p.le_bytes().as_ptr(), ptr);
    }
}
