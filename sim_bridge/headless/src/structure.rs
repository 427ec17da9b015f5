//! The built structure of a scene: instance ids of everything the camera can see, and
//! the walls with their door openings cut out (jambs and door panels included). Collision,
//! planning and the camera all read this one derivation, so they never disagree.

use crate::geom2::Rect2;
use crate::scene::Scene;

/// Something in the world that has an instance id.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Entity {
    Object(usize),
    Door(usize),
    Wall(usize),
    Floor,
}

/// Dense instance ids: objects `1..=n`, then doors, then walls, then the floor.
/// 0 stays free for "nothing" in segmentation images.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct InstanceIds {
    objects: u32,
    doors: u32,
    walls: u32,
}

impl InstanceIds {
    pub fn new(scene: &Scene) -> Self {
        Self {
            objects: scene.objects.len() as u32,
            doors: scene.doors.len() as u32,
            walls: scene.walls.len() as u32,
        }
    }

    pub fn id(&self, e: Entity) -> u32 {
        match e {
            Entity::Object(i) => 1 + i as u32,
            Entity::Door(i) => 1 + self.objects + i as u32,
            Entity::Wall(i) => 1 + self.objects + self.doors + i as u32,
            Entity::Floor => 1 + self.objects + self.doors + self.walls,
        }
    }

    pub fn entity(&self, id: u32) -> Option<Entity> {
        let mut k = id.checked_sub(1)?;
        if k < self.objects {
            return Some(Entity::Object(k as usize));
        }
        k -= self.objects;
        if k < self.doors {
            return Some(Entity::Door(k as usize));
        }
        k -= self.doors;
        if k < self.walls {
            return Some(Entity::Wall(k as usize));
        }
        (k == self.walls).then_some(Entity::Floor)
    }

    /// One past the largest id.
    pub fn end(&self) -> u32 {
        self.id(Entity::Floor) + 1
    }
}

/// An upright box standing on the floor: a wall piece, a door jamb or a door panel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Slab {
    pub footprint: Rect2,
    pub height: f64,
    pub entity: Entity,
}

/// Width of the door frame on either side of an opening. The frame carries the door's
/// instance id, so an open door stays visible (mapping finds rooms by their doors).
pub const JAMB_WIDTH: f64 = 0.05;
/// Thickness of a door panel, when its wall is thicker.
const PANEL_THICKNESS: f64 = 0.04;

#[derive(Debug, Clone, PartialEq)]
pub struct Structure {
    /// Wall pieces (entity `Wall`) and door frames (entity `Door`): always solid.
    pub walls: Vec<Slab>,
    /// One panel per door, in door order: solid while the door is closed.
    pub panels: Vec<Slab>,
}

impl Structure {
    pub fn new(scene: &Scene) -> Self {
        let mut walls = Vec::new();
        let mut panels = Vec::new();
        let mut cuts: Vec<Vec<(f64, f64, usize)>> = vec![Vec::new(); scene.walls.len()];
        for (j, d) in scene.doors.iter().enumerate() {
            let host = scene.host_wall(d);
            let (thickness, height) = match host {
                Some(w) => (scene.walls[w].thickness, scene.walls[w].height),
                // Validation refuses doors off walls; this only keeps the type total.
                None => (PANEL_THICKNESS, 2.0),
            };
            panels.push(Slab {
                footprint: Rect2::from_segment(
                    d.segment[0],
                    d.segment[1],
                    thickness.min(PANEL_THICKNESS),
                ),
                height,
                entity: Entity::Door(j),
            });
            if let Some(w) = host {
                let wall = &scene.walls[w];
                let s0 = along(wall.from, wall.to, d.segment[0]);
                let s1 = along(wall.from, wall.to, d.segment[1]);
                cuts[w].push((s0.min(s1), s0.max(s1), j));
            }
        }
        for (w, wall) in scene.walls.iter().enumerate() {
            let len = dist(wall.from, wall.to);
            let mut pieces: Vec<(f64, f64, Entity)> = Vec::new();
            let mut c = cuts[w].clone();
            c.sort_by(|a, b| a.0.total_cmp(&b.0));
            let mut at = 0.0;
            for (lo, hi, j) in c {
                let frame_lo = (lo - JAMB_WIDTH).max(0.0);
                let frame_hi = (hi + JAMB_WIDTH).min(len);
                if frame_lo > at {
                    pieces.push((at, frame_lo, Entity::Wall(w)));
                }
                pieces.push((frame_lo.max(at), lo.max(at), Entity::Door(j)));
                pieces.push((hi.max(at), frame_hi, Entity::Door(j)));
                at = at.max(frame_hi);
            }
            if at < len {
                pieces.push((at, len, Entity::Wall(w)));
            }
            for (a, b, entity) in pieces {
                if b - a < 1e-4 {
                    continue;
                }
                walls.push(Slab {
                    footprint: Rect2::from_segment(
                        lerp(wall.from, wall.to, a / len),
                        lerp(wall.from, wall.to, b / len),
                        wall.thickness,
                    ),
                    height: wall.height,
                    entity,
                });
            }
        }
        Self { walls, panels }
    }
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// Distance of `p`'s projection along `a -> b` from `a`.
fn along(a: [f64; 2], b: [f64; 2], p: [f64; 2]) -> f64 {
    let len = dist(a, b);
    ((p[0] - a[0]) * (b[0] - a[0]) + (p[1] - a[1]) * (b[1] - a[1])) / len
}

fn lerp(a: [f64; 2], b: [f64; 2], t: f64) -> [f64; 2] {
    [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]
}
