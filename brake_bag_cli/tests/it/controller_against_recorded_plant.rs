//! The controller run against recorded plant data: `brake_bag play` publishes only a bag's
//! plant-side topics (supporting_force, pressure, force_demand), remapped into another
//! namespace, with `/clock` from the bag time; a live controller there answers them, and its
//! valve commands equal the ones recorded in the original run, stamp for stamp.

use brake_bag::BagReader;
use brake_msgs::ValveCommand;
use brake_test_kit::netns::{rerun_test_in_netns, sibling_binary};
use brake_test_kit::nodes::Procs;
use std::collections::BTreeMap;
use std::process::{Command, Stdio};

fn commands(bag: &std::path::Path, topic: &str) -> BTreeMap<i64, f64> {
    BagReader::open(bag)
        .unwrap()
        .messages()
        .map(|m| m.unwrap())
        .filter(|m| m.topic == topic)
        .map(|m| {
            let c: ValveCommand = brake_bag::decode_cdr(&m.data).unwrap();
            (
                c.header.stamp.sec as i64 * 1_000_000_000 + c.header.stamp.nanosec as i64,
                c.spool_position,
            )
        })
        .collect()
}

#[test]
fn a_controller_fed_from_a_bag_answers_as_it_did_live() {
    if !rerun_test_in_netns(
        module_path!(),
        "a_controller_fed_from_a_bag_answers_as_it_did_live",
    ) {
        return;
    }
    let tmp = brake_test_kit::nodes::scratch("bag_cli_rig");
    let dir = tmp.path().to_path_buf();
    let (first, recorded) = crate::common::record_lockstep_run(&dir, "live");
    let live = commands(&first, "/brake/valve_command");
    assert!(live.len() >= 1000, "{recorded}");

    let replay_bag = dir.join("replayed");
    let mut recorder = Procs::from(vec![Command::new(sibling_binary("brake_recorder"))
        .args([
            "--ros-args",
            "-r",
            "__ns:=/rig",
            "-r",
            "__node:=recorder_rig",
            "-p",
            &format!("output:={}", replay_bag.display()),
            "-p",
            "topics:=valve_command,/clock",
        ])
        .stdout(Stdio::piped())
        .stderr(crate::common::log(&dir, "recorder_rig"))
        .spawn()
        .unwrap()]);
    let _controller = Procs::from(vec![Command::new(sibling_binary("brake_controller"))
        .args([
            "--ros-args",
            "-r",
            "__ns:=/rig",
            "-p",
            "node.wait_for_demand:=true",
        ])
        .stderr(crate::common::log(&dir, "controller_rig"))
        .spawn()
        .unwrap()]);
    let played = crate::common::play(
        &dir,
        "play_rig",
        &first,
        &[
            "--regex",
            "^/brake/(supporting_force|pressure|force_demand)$",
            "--remap",
            "/brake/supporting_force:=/rig/supporting_force",
            "/brake/pressure:=/rig/pressure",
            "/brake/force_demand:=/rig/force_demand",
            "--clock",
            "100",
            "--wait-for-subscribers",
            "1",
            "--delay",
            "1.0",
            "--answer-topic",
            "/rig/valve_command",
            // Shared CI machines stall processes for a second at times; resends go on.
            "--answer-timeout",
            "10",
        ],
    );
    assert_eq!(played["unanswered"].as_u64(), Some(0), "{played}");
    std::thread::sleep(std::time::Duration::from_millis(500));
    let summary = crate::common::stop_recorder(&dir, "recorder_rig", &mut recorder.0[0]);
    let answered = commands(&replay_bag, "/rig/valve_command");
    let missing: Vec<&i64> = live.keys().filter(|s| !answered.contains_key(s)).collect();
    assert!(
        missing.is_empty(),
        "{} of {} commands missing, first {:?}\n{summary}\n{}",
        missing.len(),
        live.len(),
        &missing[..missing.len().min(10)],
        crate::common::tail(&dir, "controller_rig")
    );
    for (stamp, y) in &live {
        assert_eq!(answered.get(stamp), Some(y), "command at {stamp} ns");
    }
    // /clock carried the bag's time: inside the bag's span and never going back.
    let info = BagReader::open(&first).unwrap().info().unwrap();
    let clocks: Vec<u64> = BagReader::open(&replay_bag)
        .unwrap()
        .messages()
        .map(|m| m.unwrap())
        .filter(|m| m.topic == "/clock")
        .map(|m| m.publish_time)
        .collect();
    assert!(clocks.len() >= 5, "{} clock messages", clocks.len());
    assert!(clocks.windows(2).all(|w| w[0] <= w[1]));
    assert!(
        clocks
            .iter()
            .all(|&c| c >= info.start_ns && c <= info.end_ns + 50_000_000),
        "{clocks:?} outside {}..{}",
        info.start_ns,
        info.end_ns
    );
    println!(
        "controller against recorded plant data: {} commands identical ({} steps resent)",
        live.len(),
        played["resent"]
    );
}
