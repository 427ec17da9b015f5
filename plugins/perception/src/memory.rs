//! The instance memory: everything perception has ever learnt about each instance id,
//! kept in id order (a `BTreeMap`) so that every output built from it is deterministic.

use std::collections::BTreeMap;

use cmar_msgs::{Aabb3, ObservedObject};

/// One remembered instance.
#[derive(Debug, Clone, PartialEq)]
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

#[derive(Debug, Clone, Default, PartialEq)]
pub struct ObjectMemory {
    instances: BTreeMap<u32, Instance>,
}

impl ObjectMemory {
    pub fn new() -> Self {
        Self::default()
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
