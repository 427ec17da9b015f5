//! The instance memory: everything perception has ever learnt about each instance id,
//! kept in id order (a `BTreeMap`) so that every output built from it is deterministic.
//! It is what perception saves to the robot's store and takes back after a restart.

use std::collections::BTreeMap;

use cmar_msgs::codec::{decode_value, encode_value};
use cmar_msgs::{Aabb3, ObservedObject};
use serde::{Deserialize, Serialize};

/// The layout of a saved [`ObjectMemory`]; a change of any field is a new version.
pub const MEMORY_VERSION: u16 = 1;

/// One remembered instance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Instance {
    pub category: String,
    /// World box grown from every point ever observed (and every box a view showed).
    pub bbox: Aabb3,
    /// Largest pixel count in any one frame.
    pub max_pixels: u32,
    pub openable: bool,
    pub open: bool,
    /// Sticky: once seen by the paper's rule, always seen.
    pub seen: bool,
    /// Observed live in this episode (not only remembered from an earlier visit).
    pub live: bool,
}

/// Ids perception gives the detections no detector tracked start here, above any
/// simulator's instance ids.
pub const FIRST_UNTRACKED: u32 = 1 << 31;
/// An untracked detection is the remembered instance of its category whose box, grown by
/// this margin, holds the detection's centre (the nearest such one).
const ASSOCIATION_MARGIN_M: f64 = 0.3;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObjectMemory {
    instances: BTreeMap<u32, Instance>,
    next_untracked: u32,
}

impl Default for ObjectMemory {
    fn default() -> Self {
        Self {
            instances: BTreeMap::new(),
            next_untracked: FIRST_UNTRACKED,
        }
    }
}

impl ObjectMemory {
    pub fn new() -> Self {
        Self::default()
    }

    /// The bytes saved at [`MEMORY_VERSION`].
    pub fn encode(&self) -> Result<Vec<u8>, String> {
        encode_value(self)
    }

    /// A saved memory read back whole, or why not: another version, bytes that do not
    /// decode, or a box with a NaN.
    pub fn decode(version: u16, bytes: &[u8]) -> Result<Self, String> {
        if version != MEMORY_VERSION {
            return Err(format!(
                "perception's memory is version {version}; this build reads version \
                 {MEMORY_VERSION}"
            ));
        }
        let m: Self = decode_value(bytes).map_err(|e| format!("perception's memory: {e}"))?;
        for (id, inst) in &m.instances {
            if inst
                .bbox
                .min
                .iter()
                .chain(&inst.bbox.max)
                .any(|v| v.is_nan())
            {
                return Err(format!("perception's memory: instance {id} has a NaN box"));
            }
        }
        Ok(m)
    }

    /// One line for logs and `cmar memory show`.
    pub fn summary(&self) -> String {
        let seen = self.instances.values().filter(|i| i.seen).count();
        format!("{} instances, {seen} seen", self.instances.len())
    }

    pub fn get(&self, instance: u32) -> Option<&Instance> {
        self.instances.get(&instance)
    }

    pub fn len(&self) -> usize {
        self.instances.len()
    }

    pub fn is_empty(&self) -> bool {
        self.instances.is_empty()
    }

    /// Every instance, in id order.
    pub fn iter(&self) -> impl Iterator<Item = (u32, &Instance)> {
        self.instances.iter().map(|(k, v)| (*k, v))
    }

    /// The instance `id`, created empty under `category` if it is new. A known instance
    /// takes the latest category: labels come from ground-truth segmentation.
    pub fn entry(&mut self, id: u32, category: &str) -> &mut Instance {
        let inst = self.instances.entry(id).or_insert_with(|| Instance {
            category: category.to_string(),
            bbox: Aabb3::empty(),
            max_pixels: 0,
            openable: false,
            open: false,
            seen: false,
            live: false,
        });
        if inst.category != category {
            inst.category = category.to_string();
        }
        inst
    }

    /// The id of an untracked detection of `category` whose points span `bbox`: the
    /// nearest remembered instance of the category whose grown box holds the box's
    /// centre, else a fresh id.
    pub fn associate(&mut self, category: &str, bbox: &Aabb3) -> u32 {
        let c = centre(bbox);
        let near = self
            .instances
            .iter()
            .filter(|(_, i)| i.category.eq_ignore_ascii_case(category) && !i.bbox.is_empty())
            .filter(|(_, i)| {
                (0..3).all(|a| {
                    c[a] >= i.bbox.min[a] - ASSOCIATION_MARGIN_M
                        && c[a] <= i.bbox.max[a] + ASSOCIATION_MARGIN_M
                })
            })
            .map(|(&id, i)| {
                let d = centre(&i.bbox);
                (id, (0..3).map(|a| (c[a] - d[a]).powi(2)).sum::<f64>())
            })
            .min_by(|a, b| a.1.total_cmp(&b.1));
        if let Some((id, _)) = near {
            return id;
        }
        let id = self.next_untracked;
        self.next_untracked = self.next_untracked.saturating_add(1);
        id
    }

    pub fn get_mut(&mut self, instance: u32) -> Option<&mut Instance> {
        self.instances.get_mut(&instance)
    }

    /// The message form of a remembered instance; `pixels` is this input's count.
    pub fn observed(&self, instance: u32, pixels: u32) -> Option<ObservedObject> {
        let inst = self.instances.get(&instance)?;
        Some(ObservedObject {
            instance,
            category: inst.category.clone(),
            bbox: inst.bbox,
            openable: inst.openable,
            open: inst.open,
            pixels,
            seen: inst.seen,
        })
    }
}

fn centre(b: &Aabb3) -> [f64; 3] {
    [0, 1, 2].map(|a| 0.5 * (b.min[a] + b.max[a]))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn boxed(min: [f64; 3], max: [f64; 3]) -> Aabb3 {
        Aabb3 { min, max }
    }

    #[test]
    fn untracked_detections_join_the_nearest_instance_of_their_category() {
        let mut m = ObjectMemory::new();
        let a = m.associate("mug", &boxed([0.0; 3], [0.1; 3]));
        assert_eq!(a, FIRST_UNTRACKED);
        m.entry(a, "mug").bbox = boxed([0.0; 3], [0.1; 3]);
        // Nearby and the same category: the same mug.
        assert_eq!(m.associate("Mug", &boxed([0.2; 3], [0.3; 3])), a);
        // Another category at the same place, or the same one far away: new instances.
        let b = m.associate("bowl", &boxed([0.0; 3], [0.1; 3]));
        assert_eq!(b, FIRST_UNTRACKED + 1);
        let c = m.associate("mug", &boxed([2.0; 3], [2.1; 3]));
        assert_eq!(c, FIRST_UNTRACKED + 2);
    }

    #[test]
    fn a_saved_memory_reads_back_whole_or_not_at_all() {
        let mut m = ObjectMemory::new();
        let a = m.associate("mug", &boxed([0.0; 3], [0.1; 3]));
        let inst = m.entry(a, "mug");
        inst.bbox = boxed([0.0; 3], [0.1; 3]);
        inst.seen = true;
        m.entry(5, "fridge").openable = true;
        let bytes = m.encode().unwrap();
        let back = ObjectMemory::decode(MEMORY_VERSION, &bytes).unwrap();
        assert_eq!(back, m);
        assert_eq!(back.summary(), "2 instances, 1 seen");
        // The untracked ids go on where they were.
        let mut back = back;
        assert_eq!(
            back.associate("bowl", &boxed([5.0; 3], [5.1; 3])),
            FIRST_UNTRACKED + 1
        );
        let err = ObjectMemory::decode(MEMORY_VERSION + 1, &bytes).unwrap_err();
        assert!(err.contains("version 2"), "{err}");
        assert!(ObjectMemory::decode(MEMORY_VERSION, &bytes[..bytes.len() - 1]).is_err());
    }
}
