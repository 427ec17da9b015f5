use cmar_msgs::Msg;
use cmar_node::lockstep::StepOutcome;
use cmar_node::{Lockstep, Params};

use crate::episode::{Episode, Task};
use crate::gen::generate;
use crate::placement::{receptacle_type, PlacementModel};
use crate::prior::known_objects;
use crate::scene::{ObjectKind, Placement, Scene};
use crate::suites::{episode, visible_after_turn};
use crate::{Camera, SimNode};

fn model() -> PlacementModel {
    match PlacementModel::procthor() {
        Ok(m) => m,
        Err(e) => panic!("{e}"),
    }
}

fn house(seed: u64) -> Scene {
    match generate(seed, &model(), &Params::default().fetch) {
        Ok(s) => s,
        Err(e) => panic!("{e}"),
    }
}

fn draw(h: &Scene, task: Task, level: u8, seed: u64) -> Episode {
    match episode(h, task, level, seed, &model(), &Params::default()) {
        Ok(e) => e,
        Err(e) => panic!("{e}"),
    }
}

/// The target's instances all sit in or on a receptacle of the world model.
fn on_real_receptacles(ep: &Episode) {
    let s = &ep.scene;
    let targets: Vec<usize> = (0..s.objects.len())
        .filter(|&i| s.objects[i].category == ep.target)
        .collect();
    assert!(!targets.is_empty());
    for i in targets {
        let p = s.parent_of(i);
        let Some(p) = p else {
            panic!("{} has no receptacle", s.objects[i].id)
        };
        assert_ne!(s.objects[p].kind, ObjectKind::Movable);
        assert!(
            receptacle_type(&s.objects[p].category).is_some(),
            "{}",
            s.objects[p].category
        );
        if s.objects[i].relation == Some(Placement::Inside) {
            assert!(s.objects[p].is_articulated());
        }
    }
}

#[test]
fn episode_generation_is_deterministic_for_a_seed() {
    let h = house(3);
    for (task, level) in [(Task::Ios, 1), (Task::Nts, 2), (Task::Tr, 3)] {
        let a = draw(&h, task, level, 11);
        let b = draw(&h, task, level, 11);
        assert_eq!(a.to_json(), b.to_json(), "{task:?}");
    }
    // Movables are re-sampled per episode: two seeds, two distributions.
    let a = draw(&h, Task::Ios, 1, 1);
    let b = draw(&h, Task::Ios, 1, 2);
    let movables = |e: &Episode| -> Vec<(String, Option<String>)> {
        e.scene
            .objects
            .iter()
            .filter(|o| o.kind == ObjectKind::Movable)
            .map(|o| (o.category.clone(), o.parent.clone()))
            .collect()
    };
    assert_ne!(movables(&a), movables(&b));
}

#[test]
fn every_generated_episode_has_a_reachable_hidden_target_on_a_receptacle() {
    let params = Params::default();
    let camera = Camera::new(&params.camera);
    let mut same_room = 0;
    let mut relocations = 0;
    for hs in [0u64, 5] {
        let h = house(hs);
        for (task, level) in [
            (Task::Ios, 1),
            (Task::Nts, 1),
            (Task::Nts, 3),
            (Task::Tr, 1),
            (Task::Tr, 2),
            (Task::Tr, 3),
        ] {
            for seed in 0..2 {
                let ep = draw(&h, task, level, 100 * hs + seed);
                let what = format!("house {hs} {task:?} L{level} seed {seed}");
                let sp = ep.shortest_path(&params.fetch);
                assert!(sp.is_some_and(|l| l > 0.0), "{what}: reachable");
                assert_eq!(
                    sp, ep.shortest_path,
                    "{what}: the file's path is the ground truth"
                );
                assert!(
                    !visible_after_turn(&ep.scene, ep.start, &ep.target, &params),
                    "{what}: hidden"
                );
                on_real_receptacles(&ep);
                let start_room = ep.scene.room_at(ep.start.xy());
                for o in ep.scene.objects.iter().filter(|o| o.category == ep.target) {
                    assert_ne!(
                        ep.scene.room_at([o.position[0], o.position[1]]),
                        start_room,
                        "{what}"
                    );
                }
                match task {
                    Task::Ios => assert!(ep.prior.is_none()),
                    Task::Nts => {
                        let Some(prior) = &ep.prior else {
                            panic!("{what}: prior")
                        };
                        // Every instance of the target is new: absent from the prior.
                        let n = ep
                            .scene
                            .objects
                            .iter()
                            .filter(|o| o.category == ep.target)
                            .count();
                        assert_eq!(prior.before.len(), n);
                        assert!(prior.before.iter().all(|b| b.placed.is_none()));
                    }
                    Task::Tr => {
                        let Some(prior) = &ep.prior else {
                            panic!("{what}: prior")
                        };
                        let Some(change) = &ep.change else {
                            panic!("{what}: change")
                        };
                        assert_ne!(change.from_parent, change.to_parent, "{what}: it moved");
                        relocations += 1;
                        same_room += change.same_room() as usize;
                        // The target was known to the robot before it moved.
                        let before = match prior.world_before(&ep.scene, &params.fetch, &params.sim)
                        {
                            Ok(w) => w,
                            Err(e) => panic!("{e}"),
                        };
                        let i = ep.scene.object_index(&change.object).unwrap_or(usize::MAX);
                        assert!(
                            known_objects(&before, prior, &camera, &params.camera).contains(&i),
                            "{what}"
                        );
                        let containers = ep
                            .scene
                            .objects
                            .iter()
                            .filter(|o| o.is_articulated())
                            .count();
                        let want = match level {
                            1 => 0,
                            2 => containers.div_ceil(2),
                            _ => containers,
                        };
                        assert_eq!(prior.known_containers.len(), want, "{what}");
                    }
                }
            }
        }
    }
    eprintln!("{same_room} of {relocations} relocations stayed in their room");
}

#[test]
fn the_prior_reaches_the_robot_as_frames_and_container_views_at_tick_0() {
    let params = Params::default();
    let h = house(2);
    let ep = draw(&h, Task::Tr, 3, 4);
    let Some(prior) = ep.prior.clone() else {
        panic!("prior")
    };
    let keys = match cmar_msgs::Keys::new(&params.robot.id) {
        Ok(k) => k,
        Err(e) => panic!("{e}"),
    };
    let sim = match SimNode::with_episode(params.clone(), ep.clone()) {
        Ok(s) => s,
        Err(e) => panic!("{e}"),
    };
    let mut ls = match Lockstep::new(vec![Box::new(sim)], &keys.sim_all()) {
        Ok(l) => l,
        Err(e) => panic!("{e}"),
    };
    let frames = ls.tap(&keys.head_camera_frame());
    let views = ls.tap(&keys.container_view());
    assert_eq!(ls.step(), StepOutcome::Ticked(0));
    let frames: Vec<_> = ls.drain_tap(frames);
    let views: Vec<_> = ls.drain_tap(views);
    // One frame per tour pose, then the start frame.
    assert_eq!(frames.len(), prior.tour.len() + 1);
    assert_eq!(views.len(), prior.known_containers.len());
    // The moved object shows where it was, in the view of its old container.
    let Some(change) = &ep.change else {
        panic!("change")
    };
    let moved_id = ep.scene.object_index(&change.object).map(|i| i as u32 + 1);
    let old_parent = change
        .from_parent
        .as_deref()
        .and_then(|p| ep.scene.object_index(p))
        .map(|i| i as u32 + 1);
    for v in &views {
        let Msg::ContainerView(v) = &v.stamped.msg else {
            panic!("a container view")
        };
        let holds = v.objects.iter().any(|o| Some(o.instance) == moved_id);
        if Some(v.container) == old_parent {
            assert!(holds, "the old container shows the object");
        } else if change
            .to_parent
            .as_deref()
            .and_then(|p| ep.scene.object_index(p))
            .map(|i| i as u32 + 1)
            == Some(v.container)
        {
            assert!(!holds, "the new container does not show it yet");
        }
    }
    // Nothing of the prior counts as seen in this episode.
    match ls.query(&keys.ground_truth(), None) {
        Ok(Msg::GroundTruth(gt)) => assert!(!gt.target_seen, "the prior is not this episode"),
        other => panic!("{other:?}"),
    }
}
