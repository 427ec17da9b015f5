//! The world state of one episode: the scene, which objects and doors are open, and the
//! kinematic Fetch (differential drive with velocity and acceleration limits, a circular
//! footprint that collides with walls, closed doors and furniture). It also keeps the
//! ground-truth counters of the metrics: distance, object interactions, collisions, seen.
//! No rendering and no messages here.

use std::collections::BTreeSet;

use cmar_msgs::{ArticulateAction, CmdVel, Pose2};
use cmar_node::params::{FetchParams, SimParams};

use crate::geom2::{wrap_angle, Rect2};
use crate::scene::{ObjectKind, Placement, Scene};
use crate::structure::{Entity, InstanceIds, Structure};

/// Furniture whose box starts below this height blocks the base (metres); higher boxes
/// (wall cabinets, counter slabs over base units) are overhangs the base drives under.
pub const FOOTPRINT_MAX_BOTTOM: f64 = 0.4;

/// Why an open or close request was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ArticulateError {
    #[error("instance {0} does not exist")]
    Unknown(u32),
    #[error("`{0}` cannot be opened or closed")]
    NotArticulated(String),
    #[error("`{0}` is already in that state")]
    AlreadyThere(String),
    #[error("`{id}` is {distance:.2} m from the footprint, beyond reach")]
    OutOfReach { id: String, distance: f64 },
    #[error("closing `{0}` would hit the robot")]
    Blocked(String),
}

/// Whether a drive step moved the robot.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepResult {
    Moved,
    /// The move was refused: the footprint would have hit something.
    Collided,
}

#[derive(Debug, Clone)]
pub struct World {
    scene: Scene,
    ids: InstanceIds,
    structure: Structure,
    fetch: FetchParams,
    dt: f64,
    object_open: Vec<bool>,
    door_open: Vec<bool>,
    /// Static obstacles (walls, door frames, furniture footprints).
    obstacles: Vec<Rect2>,
    pose: Pose2,
    linear: f64,
    angular: f64,
    distance: f64,
    interactions: u32,
    collisions: u32,
    seen: BTreeSet<usize>,
    /// Objects not in the world at all (an episode's prior: before a new object came).
    absent: Vec<bool>,
}

/// Footprints that block the base, whatever is open: walls, frames, low furniture.
pub fn static_obstacles(scene: &Scene, structure: &Structure) -> Vec<Rect2> {
    let walls = structure.walls.iter().map(|s| s.footprint);
    let furniture = scene
        .objects
        .iter()
        .filter(|o| o.kind != ObjectKind::Movable && o.bottom() < FOOTPRINT_MAX_BOTTOM)
        .map(|o| o.footprint());
    walls.chain(furniture).collect()
}

impl World {
    pub fn new(scene: Scene, start: Pose2, fetch: &FetchParams, sim: &SimParams) -> Self {
        let structure = Structure::new(&scene);
        let obstacles = static_obstacles(&scene, &structure);
        let n_objects = scene.objects.len();
        Self {
            ids: InstanceIds::new(&scene),
            object_open: scene.objects.iter().map(|o| o.open).collect(),
            door_open: scene.doors.iter().map(|d| d.open).collect(),
            structure,
            obstacles,
            scene,
            fetch: fetch.clone(),
            dt: sim.dt,
            pose: start,
            linear: 0.0,
            angular: 0.0,
            distance: 0.0,
            interactions: 0,
            collisions: 0,
            seen: BTreeSet::new(),
            absent: vec![false; n_objects],
        }
    }

    pub fn scene(&self) -> &Scene {
        &self.scene
    }
    pub fn ids(&self) -> &InstanceIds {
        &self.ids
    }
    pub fn structure(&self) -> &Structure {
        &self.structure
    }
    pub fn pose(&self) -> Pose2 {
        self.pose
    }
    pub fn velocity(&self) -> (f64, f64) {
        (self.linear, self.angular)
    }
    pub fn distance_travelled(&self) -> f64 {
        self.distance
    }
    pub fn object_interactions(&self) -> u32 {
        self.interactions
    }
    pub fn collisions(&self) -> u32 {
        self.collisions
    }
    pub fn is_object_open(&self, i: usize) -> bool {
        self.object_open[i]
    }
    pub fn is_door_open(&self, j: usize) -> bool {
        self.door_open[j]
    }
    pub fn is_stopped(&self) -> bool {
        self.linear == 0.0 && self.angular == 0.0
    }

    /// Whether a footprint circle at `p` hits a wall, a closed door or furniture.
    pub fn collides_at(&self, p: [f64; 2]) -> bool {
        let r = self.fetch.radius;
        self.obstacles.iter().any(|o| o.distance(p) < r)
            || self
                .structure
                .panels
                .iter()
                .enumerate()
                .any(|(j, s)| !self.door_open[j] && s.footprint.distance(p) < r)
    }

    /// One tick of the differential drive: clamp the command to the velocity limits,
    /// slew towards it within the acceleration limits, integrate over `dt`.
    pub fn step(&mut self, cmd: CmdVel) -> StepResult {
        let f = &self.fetch;
        let dt = self.dt;
        let want_v = finite_or_zero(cmd.linear).clamp(-f.max_linear, f.max_linear);
        let want_w = finite_or_zero(cmd.angular).clamp(-f.max_angular, f.max_angular);
        let dv = f.accel_linear * dt;
        let dw = f.accel_angular * dt;
        let v = self.linear + (want_v - self.linear).clamp(-dv, dv);
        let w = self.angular + (want_w - self.angular).clamp(-dw, dw);
        // Midpoint heading: second-order accurate for the arc, exact for straight lines.
        let mid = self.pose.yaw + 0.5 * w * dt;
        let next = Pose2::new(
            self.pose.x + v * dt * mid.cos(),
            self.pose.y + v * dt * mid.sin(),
            wrap_angle(self.pose.yaw + w * dt),
        );
        let moved = v * dt;
        // A step is at most max_linear * dt; checking its midpoint too keeps a thin
        // obstacle from being jumped even with a coarse dt.
        let half = [0.5 * (self.pose.x + next.x), 0.5 * (self.pose.y + next.y)];
        if moved != 0.0 && (self.collides_at(next.xy()) || self.collides_at(half)) {
            // The translation is refused; turning in place never moves a round footprint,
            // so the rotation still happens and the base can turn away from the obstacle.
            self.pose.yaw = wrap_angle(self.pose.yaw + w * dt);
            self.linear = 0.0;
            self.angular = w;
            self.collisions += 1;
            return StepResult::Collided;
        }
        self.pose = next;
        self.linear = v;
        self.angular = w;
        self.distance += moved.abs();
        StepResult::Moved
    }

    /// Distance from the robot's footprint to an entity's footprint (metres, ≥ 0).
    pub fn reach_distance(&self, e: Entity) -> Option<f64> {
        let rect = match e {
            Entity::Object(i) => self.scene.objects.get(i)?.footprint(),
            Entity::Door(j) => self.structure.panels.get(j)?.footprint,
            _ => return None,
        };
        Some((rect.distance(self.pose.xy()) - self.fetch.radius).max(0.0))
    }

    /// Opens an articulated container or an openable door within reach.
    pub fn open(&mut self, instance: u32) -> Result<Entity, ArticulateError> {
        self.articulate(instance, ArticulateAction::Open)
    }

    pub fn close(&mut self, instance: u32) -> Result<Entity, ArticulateError> {
        self.articulate(instance, ArticulateAction::Close)
    }

    /// Opens or closes an articulated container or an openable door within reach.
    /// Every successful open is an object interaction; closing is not.
    pub fn articulate(
        &mut self,
        instance: u32,
        action: ArticulateAction,
    ) -> Result<Entity, ArticulateError> {
        let open = action == ArticulateAction::Open;
        let e = self
            .ids
            .entity(instance)
            .ok_or(ArticulateError::Unknown(instance))?;
        let (id, articulated, state) = match e {
            Entity::Object(i) => {
                let o = &self.scene.objects[i];
                (o.id.clone(), o.is_articulated(), self.object_open[i])
            }
            Entity::Door(j) => {
                let d = &self.scene.doors[j];
                (d.id.clone(), d.openable, self.door_open[j])
            }
            Entity::Wall(_) | Entity::Floor => {
                return Err(ArticulateError::NotArticulated(format!(
                    "instance {instance}"
                )))
            }
        };
        if !articulated {
            return Err(ArticulateError::NotArticulated(id));
        }
        if state == open {
            return Err(ArticulateError::AlreadyThere(id));
        }
        let distance = self.reach_distance(e).unwrap_or(f64::INFINITY);
        if distance > self.fetch.reach {
            return Err(ArticulateError::OutOfReach { id, distance });
        }
        match e {
            Entity::Object(i) => self.object_open[i] = open,
            Entity::Door(j) => {
                if !open
                    && self.structure.panels[j].footprint.distance(self.pose.xy())
                        < self.fetch.radius
                {
                    return Err(ArticulateError::Blocked(id));
                }
                self.door_open[j] = open;
            }
            _ => {}
        }
        if open {
            self.interactions += 1;
        }
        Ok(e)
    }

    /// Objects directly inside or on top of object `i`, in scene order.
    pub fn children(&self, i: usize, relation: Placement) -> Vec<usize> {
        let id = &self.scene.objects[i].id;
        self.scene
            .objects
            .iter()
            .enumerate()
            .filter(|(_, o)| o.parent.as_ref() == Some(id) && o.relation == Some(relation))
            .map(|(k, _)| k)
            .collect()
    }

    /// Whether the robot has *reached* object `i`: stopped, within reach, and facing the
    /// nearest point of its footprint within ±`facing_rad`.
    pub fn has_reached(&self, i: usize, facing_rad: f64) -> bool {
        if !self.is_stopped() {
            return false;
        }
        let Some(d) = self.reach_distance(Entity::Object(i)) else {
            return false;
        };
        if d > self.fetch.reach {
            return false;
        }
        let fp = self.scene.objects[i].footprint();
        let p = fp.closest_point(self.pose.xy());
        let (dx, dy) = (p[0] - self.pose.x, p[1] - self.pose.y);
        if dx.hypot(dy) < 1e-9 {
            return true;
        }
        wrap_angle(dy.atan2(dx) - self.pose.yaw).abs() <= facing_rad
    }

    /// Takes object `i` out of the world (or puts it back): the camera and container
    /// views no longer show it. Used for the world as it was before a new object came.
    pub fn set_absent(&mut self, i: usize, absent: bool) {
        if let Some(a) = self.absent.get_mut(i) {
            *a = absent;
        }
    }

    pub fn is_absent(&self, i: usize) -> bool {
        self.absent.get(i).copied().unwrap_or(false)
    }

    /// Whether a movable is hidden from the camera: inside a closed container, or absent.
    pub fn is_hidden(&self, i: usize) -> bool {
        self.is_absent(i)
            || (self.scene.objects[i].relation == Some(Placement::Inside)
                && self
                    .scene
                    .parent_of(i)
                    .is_some_and(|p| !self.object_open[p]))
    }

    pub fn mark_seen(&mut self, i: usize) {
        self.seen.insert(i);
    }

    /// Indices of the objects seen so far, ascending.
    pub fn seen(&self) -> &BTreeSet<usize> {
        &self.seen
    }

    /// Ids of the seen objects, sorted.
    pub fn seen_ids(&self) -> Vec<String> {
        let mut ids: Vec<String> = self
            .seen
            .iter()
            .map(|&i| self.scene.objects[i].id.clone())
            .collect();
        ids.sort();
        ids
    }

    pub fn category_seen(&self, category: &str) -> bool {
        self.seen
            .iter()
            .any(|&i| self.scene.objects[i].category == category)
    }
}

fn finite_or_zero(v: f64) -> f64 {
    if v.is_finite() {
        v
    } else {
        0.0
    }
}
