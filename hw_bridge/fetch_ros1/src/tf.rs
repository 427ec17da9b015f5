//! The transform tree from `/tf` and `/tf_static`: a short history of each child frame's
//! transform to its parent, and lookups between any two frames of one tree, either the
//! latest (tf2's `lookupTransform(target, source, Time(0))`) or at a stamp, interpolated
//! between the transforms either side of it (what a camera image needs: it arrives tens
//! of milliseconds after the instant it shows, and the base has moved since). Stamps are
//! kept to tell how old an answer is.

use std::collections::{BTreeMap, VecDeque};

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};

/// Seconds of history kept per frame: a camera image older than this is posed with the
/// oldest transform kept.
pub const HISTORY_S: f64 = 2.0;
/// At most this many transforms per frame (a 1 kHz publisher would fill 2 s with 2000).
const HISTORY_MAX: usize = 256;

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TfError {
    #[error("no transform connects `{target}` and `{from}`")]
    Unconnected { target: String, from: String },
    #[error("the transform `{parent}` -> `{child}` is not a finite rigid motion")]
    NotFinite { parent: String, child: String },
    #[error("the tree has a loop through `{0}`")]
    Loop(String),
}

#[derive(Debug, Clone)]
struct Edge {
    parent: String,
    /// Poses of the child frame in the parent frame, oldest first, stamps increasing.
    history: VecDeque<(f64, Isometry3<f64>)>,
}

impl Edge {
    fn latest(&self) -> (f64, Isometry3<f64>) {
        *self.history.back().expect("an edge has a transform")
    }

    /// The transform at `stamp`: interpolated between the two either side, the oldest
    /// before the history, the latest after it (never extrapolated).
    fn at(&self, stamp: f64) -> (f64, Isometry3<f64>) {
        let h = &self.history;
        let after = h.partition_point(|(s, _)| *s < stamp);
        if after == h.len() {
            return self.latest();
        }
        if after == 0 {
            return h[0];
        }
        let ((s0, a), (s1, b)) = (h[after - 1], h[after]);
        let f = if s1 > s0 {
            (stamp - s0) / (s1 - s0)
        } else {
            1.0
        };
        let t = a.translation.vector.lerp(&b.translation.vector, f);
        let r = a.rotation.slerp(&b.rotation, f);
        (stamp, Isometry3::from_parts(Translation3::from(t), r))
    }
}

#[derive(Debug, Clone, Default)]
pub struct TfTree {
    edges: BTreeMap<String, Edge>,
}

/// A rigid motion from a ROS translation and (x, y, z, w) rotation; `None` if not finite
/// or the quaternion has no length.
pub fn isometry(t: [f64; 3], q: [f64; 4]) -> Option<Isometry3<f64>> {
    if !t.iter().chain(q.iter()).all(|v| v.is_finite()) {
        return None;
    }
    let quat = Quaternion::new(q[3], q[0], q[1], q[2]);
    if quat.norm() < 1e-9 {
        return None;
    }
    Some(Isometry3::from_parts(
        Translation3::new(t[0], t[1], t[2]),
        UnitQuaternion::from_quaternion(quat),
    ))
}

impl TfTree {
    /// Records the pose of `child` in `parent` (frame ids without a leading `/`).
    pub fn set(
        &mut self,
        parent: &str,
        child: &str,
        t: [f64; 3],
        q: [f64; 4],
        stamp: f64,
    ) -> Result<(), TfError> {
        let (parent, child) = (strip(parent), strip(child));
        let transform = isometry(t, q).ok_or_else(|| TfError::NotFinite {
            parent: parent.to_string(),
            child: child.to_string(),
        })?;
        let edge = self.edges.entry(child.to_string()).or_insert_with(|| Edge {
            parent: parent.to_string(),
            history: VecDeque::new(),
        });
        if edge.parent != parent {
            // Re-parented: the old history describes another edge.
            edge.parent = parent.to_string();
            edge.history.clear();
        }
        // A stamp older than the latest (a restarted publisher, a clock jump) starts over.
        if edge.history.back().is_some_and(|(s, _)| stamp < *s) {
            edge.history.clear();
        }
        edge.history.push_back((stamp, transform));
        while edge.history.len() > HISTORY_MAX
            || edge
                .history
                .front()
                .is_some_and(|(s, _)| *s < stamp - HISTORY_S)
        {
            edge.history.pop_front();
        }
        Ok(())
    }

    /// Whether `child` has a parent in the tree.
    pub fn has(&self, child: &str) -> bool {
        self.edges.contains_key(strip(child))
    }

    /// The chain from `frame` up to its root at `when` (`None`: the latest): (root, pose
    /// of frame in root, oldest stamp used).
    fn to_root(
        &self,
        frame: &str,
        when: Option<f64>,
    ) -> Result<(String, Isometry3<f64>, f64), TfError> {
        let mut pose = Isometry3::identity();
        let mut stamp = f64::INFINITY;
        let mut at = frame.to_string();
        for _ in 0..=self.edges.len() {
            match self.edges.get(&at) {
                Some(e) => {
                    let (s, transform) = when.map_or_else(|| e.latest(), |w| e.at(w));
                    pose = transform * pose;
                    stamp = stamp.min(s);
                    at = e.parent.clone();
                }
                None => return Ok((at, pose, stamp)),
            }
        }
        Err(TfError::Loop(frame.to_string()))
    }

    /// The latest pose of `source` in `target` and the oldest stamp it was made of.
    pub fn lookup(&self, target: &str, source: &str) -> Result<(Isometry3<f64>, f64), TfError> {
        self.lookup_when(target, source, None)
    }

    /// The pose of `source` in `target` at `stamp`, each transform of the chain
    /// interpolated there (a frame published once, such as a static one, is taken as it
    /// is), and the oldest stamp it was made of.
    pub fn lookup_at(
        &self,
        target: &str,
        source: &str,
        stamp: f64,
    ) -> Result<(Isometry3<f64>, f64), TfError> {
        self.lookup_when(target, source, Some(stamp))
    }

    fn lookup_when(
        &self,
        target: &str,
        source: &str,
        when: Option<f64>,
    ) -> Result<(Isometry3<f64>, f64), TfError> {
        let (target, source) = (strip(target), strip(source));
        let (root_t, t_in_root, st) = self.to_root(target, when)?;
        let (root_s, s_in_root, ss) = self.to_root(source, when)?;
        if root_t != root_s {
            return Err(TfError::Unconnected {
                target: target.to_string(),
                from: source.to_string(),
            });
        }
        Ok((t_in_root.inverse() * s_in_root, st.min(ss)))
    }
}

fn strip(frame: &str) -> &str {
    frame.strip_prefix('/').unwrap_or(frame)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    fn yaw(a: f64) -> [f64; 4] {
        [0.0, 0.0, (a / 2.0).sin(), (a / 2.0).cos()]
    }

    #[test]
    fn composes_a_chain_and_its_inverse() {
        let mut tf = TfTree::default();
        tf.set("map", "odom", [1.0, 0.0, 0.0], yaw(FRAC_PI_2), 1.0)
            .unwrap();
        tf.set("odom", "base_link", [2.0, 0.0, 0.0], yaw(0.0), 2.0)
            .unwrap();
        tf.set("/base_link", "head", [0.0, 0.0, 1.0], yaw(0.0), 0.0)
            .unwrap();
        let (p, stamp) = tf.lookup("map", "head").unwrap();
        // odom is turned 90 degrees: base_link's 2 m along odom x is 2 m along map y.
        let t = p.translation.vector;
        assert!((t.x - 1.0).abs() < 1e-9 && (t.y - 2.0).abs() < 1e-9 && (t.z - 1.0).abs() < 1e-9);
        assert_eq!(stamp, 0.0);
        let (inv, _) = tf.lookup("head", "map").unwrap();
        assert!(((inv * p).translation.vector.norm()) < 1e-9);
    }

    #[test]
    fn a_lookup_at_a_stamp_interpolates_between_the_transforms_either_side() {
        let mut tf = TfTree::default();
        tf.set("odom", "base_link", [0.0; 3], yaw(0.0), 10.0)
            .unwrap();
        tf.set("odom", "base_link", [1.0, 0.0, 0.0], yaw(FRAC_PI_2), 11.0)
            .unwrap();
        // A static camera mount, published once long before.
        tf.set("base_link", "cam", [0.5, 0.0, 1.0], yaw(0.0), 0.0)
            .unwrap();
        let (p, _) = tf.lookup_at("odom", "cam", 10.5).unwrap();
        let t = p.translation.vector;
        // Half way: base at x 0.5 turned 45 degrees, the camera 0.5 m ahead of it.
        let h = 0.5 * std::f64::consts::FRAC_1_SQRT_2;
        assert!(
            (t.x - (0.5 + h)).abs() < 1e-9 && (t.y - h).abs() < 1e-9,
            "{t}"
        );
        assert!((p.rotation.angle() - std::f64::consts::FRAC_PI_4).abs() < 1e-9);
        // Outside the history: the nearest end, never extrapolated.
        let (late, _) = tf.lookup_at("odom", "base_link", 12.0).unwrap();
        assert!((late.translation.vector.x - 1.0).abs() < 1e-9);
        let (early, _) = tf.lookup_at("odom", "base_link", 9.0).unwrap();
        assert!(early.translation.vector.x.abs() < 1e-9);
        // The latest is what `lookup` gives.
        assert_eq!(
            tf.lookup("odom", "cam").unwrap().0,
            tf.lookup_at("odom", "cam", 99.0).unwrap().0
        );
    }

    #[test]
    fn disconnected_frames_and_bad_transforms_are_errors() {
        let mut tf = TfTree::default();
        tf.set("odom", "base_link", [0.0; 3], yaw(0.0), 0.0)
            .unwrap();
        let e = tf.lookup("map", "base_link").unwrap_err();
        assert!(matches!(e, TfError::Unconnected { .. }), "{e}");
        assert!(tf
            .set("a", "b", [f64::NAN, 0.0, 0.0], yaw(0.0), 0.0)
            .is_err());
        assert!(tf.set("a", "b", [0.0; 3], [0.0; 4], 0.0).is_err());
        tf.set("x", "y", [0.0; 3], yaw(0.0), 0.0).unwrap();
        tf.set("y", "x", [0.0; 3], yaw(0.0), 0.0).unwrap();
        assert!(matches!(tf.lookup("map", "x"), Err(TfError::Loop(_))));
    }
}
