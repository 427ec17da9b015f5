//! The emulator episode end to end through a real roscore: `cmar sim-ros`'s emulator
//! behind the Fetch's ROS 1 topics (the head looking up at each place through
//! point_head), the example Python detector relaying its ground
//! truth, and the hardware bridge with the robot nodes searching by the wall clock. The
//! episode must succeed as the same episode does in the headless sim under lockstep,
//! opening the TV stand's drawer the remote is in, within three times the headless
//! distance; how closely it agrees is printed (`cmar bench sim-ros` measures it).
//!
//! Without `roscore` or the venv's Python this prints why and passes, except under
//! `CI=true`, where both must be there (`scripts/setup.sh` installs them).

mod common;

use cmar_bench::sim_ros::agrees;
use cmar_harness::episode::run_lockstep;
use cmar_harness::sim_ros::{run_episode, RosEpisodeOptions};
use cmar_harness::NetArgs;
use cmar_node::Params;
use cmar_sim::{Episode, Scene};

#[test]
fn an_episode_through_roscore_and_the_emulator_finds_the_target_as_the_headless_sim_does() {
    let Some(python) = common::ros_and_venv_python() else {
        return;
    };
    let _serial = common::serial();
    std::env::set_current_dir(common::repo()).expect("the repo root");
    // With the look at each place on, so that the head and torso go through ROS too.
    let mut params = Params::load(std::path::Path::new("config/cmar.toml")).expect("params");
    params.inspection.look_up_deg = 20.0;
    let scene =
        Scene::load(std::path::Path::new("config/scenes/fixture_house.json")).expect("scene");
    let (target, seed) = ("remote", 3);
    let episode = Episode::ios(scene, target, seed, &params.fetch).expect("episode");
    let (headless, _) = run_lockstep(&params, &episode, "greedy", None, false).expect("headless");
    let net = NetArgs::plain("config/cmar.toml".into(), "config/zenoh".into());
    let options = RosEpisodeOptions {
        planner: "greedy".into(),
        python,
        camera_every_tick: false,
        timeout_s: 300.0,
    };
    let run = run_episode(episode, &params, &net, &options).expect("the episode through ROS");
    let ros = run.outcome;
    // Every look is two point_head goals (up, then back), each answered when the
    // emulator's joints reach it: the bridge turned HeadCommands into goals and
    // /joint_states back into the JointStates that end actuation's looks.
    let (reached, other) = run.head_goals;
    eprintln!("  head goals reached {reached}, ended otherwise {other}");
    assert!(
        reached >= 2,
        "no look went through point_head: {reached} reached, {other} otherwise"
    );
    eprintln!(
        "{target}/{seed}\n  headless {}\n  ROS      {}",
        headless.line(),
        ros.line()
    );
    assert_eq!(ros.shortest_path, headless.shortest_path);
    assert!(
        ros.success && headless.success,
        "the remote is found: {ros:?}"
    );
    assert!(
        ros.opened.iter().any(|id| id == "tv_stand"),
        "the remote is in the TV stand's drawer: {ros:?}"
    );
    // Agreement by the pybullet bridge's rule (OI within 1, DT within 30 %) is measured by
    // `cmar bench sim-ros`, not asserted: by the wall clock the planner's decisions depend
    // on timing, and the same episode's distance varies from run to run (README). A
    // search that wanders far past the headless one's says something is broken.
    eprintln!("  agrees by the pybullet rule: {}", agrees(&headless, &ros));
    assert!(
        ros.dt < 3.0 * headless.dt,
        "DT {:.2} m against the headless {:.2} m",
        ros.dt,
        headless.dt
    );
}
