use cmar_msgs::{CmdVel, Pose2};
use cmar_node::Params;

use super::box_room;
use crate::structure::Entity;
use crate::world::{ArticulateError, StepResult, World};

#[test]
fn the_robot_does_not_pass_through_a_wall() {
    let p = Params::default();
    let mut world = World::new(box_room("[]"), Pose2::new(5.0, 2.0, 0.0), &p.fetch, &p.sim);
    let mut collided = false;
    for _ in 0..200 {
        let before = world.pose();
        if world.step(CmdVel {
            linear: 1.0,
            angular: 0.0,
        }) == StepResult::Collided
        {
            collided = true;
            assert_eq!(world.pose(), before, "a refused move leaves the pose");
            assert_eq!(world.velocity(), (0.0, 0.0));
        }
        assert!(
            world.pose().x <= 6.0 - 0.05 - p.fetch.radius + 1e-9,
            "{:?}",
            world.pose()
        );
    }
    assert!(collided);
    assert!(world.collisions() > 0);
}

#[test]
fn cmd_vel_is_clamped_to_the_limits() {
    let p = Params::default();
    let f = &p.fetch;
    let mut world = World::new(box_room("[]"), Pose2::new(0.5, 2.0, 0.0), f, &p.sim);
    let (mut v0, mut w0) = (0.0, 0.0);
    for _ in 0..40 {
        world.step(CmdVel {
            linear: 10.0,
            angular: 10.0,
        });
        let (v, w) = world.velocity();
        assert!(v <= f.max_linear + 1e-12 && w <= f.max_angular + 1e-12);
        assert!(v - v0 <= f.accel_linear * p.sim.dt + 1e-12);
        assert!(w - w0 <= f.accel_angular * p.sim.dt + 1e-12);
        (v0, w0) = (v, w);
    }
    // Turning in place never collides, so the angular limit is reached.
    let mut world = World::new(box_room("[]"), Pose2::new(3.0, 2.0, 0.0), f, &p.sim);
    for _ in 0..40 {
        world.step(CmdVel {
            linear: 0.0,
            angular: -10.0,
        });
    }
    assert_eq!(world.velocity().1, -f.max_angular);
    // Non-finite commands are treated as a stop, not integrated.
    world.step(CmdVel {
        linear: f64::NAN,
        angular: f64::NAN,
    });
    assert!(world.pose().x.is_finite());
}

const CAB: &str = r#"[{"id": "cab", "category": "cabinet", "position": [2.0, 2.0, 0.4],
    "yaw": 3.14159265, "size": [0.5, 0.8, 0.8], "kind": "container", "articulation": "revolute"},
    {"id": "table", "category": "table", "position": [4.5, 2.0, 0.375], "size": [1.0, 0.8, 0.75],
    "kind": "fixture"}]"#;

#[test]
fn open_needs_reach_and_counts_interactions() {
    let p = Params::default();
    let mut far = World::new(box_room(CAB), Pose2::new(0.4, 0.4, 0.0), &p.fetch, &p.sim);
    let cab = far.ids().id(Entity::Object(0));
    let table = far.ids().id(Entity::Object(1));
    assert!(matches!(
        far.open(cab),
        Err(ArticulateError::OutOfReach { .. })
    ));
    let mut near = World::new(box_room(CAB), Pose2::new(1.0, 2.0, 0.0), &p.fetch, &p.sim);
    assert!(near.open(cab).is_ok());
    assert!(near.is_object_open(0));
    assert!(matches!(
        near.open(cab),
        Err(ArticulateError::AlreadyThere(_))
    ));
    assert!(matches!(
        near.open(table),
        Err(ArticulateError::NotArticulated(_))
    ));
    assert!(near.close(cab).is_ok());
    assert_eq!(
        near.object_interactions(),
        1,
        "closing is not an interaction"
    );
    assert!(matches!(
        near.open(9999),
        Err(ArticulateError::Unknown(9999))
    ));
    // Facing the cabinet while stopped is reaching it; facing away is not.
    assert!(near.has_reached(0, 60f64.to_radians()));
    let behind = World::new(box_room(CAB), Pose2::new(1.0, 2.0, 3.0), &p.fetch, &p.sim);
    assert!(!behind.has_reached(0, 60f64.to_radians()));
}

#[test]
fn closed_doors_block_and_open_doors_let_through() {
    let Ok(scene) = crate::fixture_house() else {
        panic!("fixture invalid")
    };
    let p = Params::default();
    let j = scene
        .doors
        .iter()
        .position(|d| d.id == "door_bedroom")
        .expect("fixture has the bedroom door");
    // In the hallway below the closed bedroom door, facing it.
    let start = Pose2::new(2.5, 5.6, std::f64::consts::FRAC_PI_2);
    let mut world = World::new(scene, start, &p.fetch, &p.sim);
    for _ in 0..60 {
        world.step(CmdVel {
            linear: 0.5,
            angular: 0.0,
        });
    }
    assert!(world.pose().y < 6.2, "drove through a closed door");
    let door = world.ids().id(Entity::Door(j));
    assert!(world.open(door).is_ok());
    assert_eq!(
        world.object_interactions(),
        1,
        "doors count as interactions"
    );
    for _ in 0..60 {
        world.step(CmdVel {
            linear: 0.5,
            angular: 0.0,
        });
    }
    assert!(
        world.pose().y > 6.5,
        "the open door should let the robot in: {:?}",
        world.pose()
    );
}
