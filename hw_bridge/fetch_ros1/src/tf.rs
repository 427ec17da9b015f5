//! The transform tree from `/tf` and `/tf_static`: the latest transform of each child
//! frame to its parent, and lookups between any two frames of one tree (what tf2's
//! `lookupTransform(target, source, latest)` answers). Stamps are kept to tell how old an
//! answer is.

use std::collections::BTreeMap;

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};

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
    /// Pose of the child frame in the parent frame.
    transform: Isometry3<f64>,
    stamp: f64,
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
        self.edges.insert(
            child.to_string(),
            Edge {
                parent: parent.to_string(),
                transform,
                stamp,
            },
        );
        Ok(())
    }

    /// Whether `child` has a parent in the tree.
    pub fn has(&self, child: &str) -> bool {
        self.edges.contains_key(strip(child))
    }

    /// The chain from `frame` up to its root: (frame, pose of frame in root, oldest stamp).
    fn to_root(&self, frame: &str) -> Result<(String, Isometry3<f64>, f64), TfError> {
        let mut pose = Isometry3::identity();
        let mut stamp = f64::INFINITY;
        let mut at = frame.to_string();
        for _ in 0..=self.edges.len() {
            match self.edges.get(&at) {
                Some(e) => {
                    pose = e.transform * pose;
                    stamp = stamp.min(e.stamp);
                    at = e.parent.clone();
                }
                None => return Ok((at, pose, stamp)),
            }
        }
        Err(TfError::Loop(frame.to_string()))
    }

    /// The pose of `source` in `target` and the oldest stamp it was made of.
    pub fn lookup(&self, target: &str, source: &str) -> Result<(Isometry3<f64>, f64), TfError> {
        let (target, source) = (strip(target), strip(source));
        let (root_t, t_in_root, st) = self.to_root(target)?;
        let (root_s, s_in_root, ss) = self.to_root(source)?;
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
