//! The lockstep loop's three nodes as the lockstep DDS tests start them: each with the
//! parameters every such test gives it, plus the test's own (`extra`, `name:=value`).

use brake_test_kit::nodes::{spawn_node, Scratch};
use std::path::Path;
use std::process::Child;

/// `--ros-args` with `-p` before each of `params`.
fn ros_args<'a>(params: impl IntoIterator<Item = &'a str>) -> Vec<&'a str> {
    let mut args = vec!["--ros-args"];
    for p in params {
        args.extend(["-p", p]);
    }
    args
}

/// The plant: waits for the generator's first samples and for two `supporting_force`
/// readers (the controller and the test's), then runs `duration` [s] of sim time.
pub fn plant(dir: &Scratch, log: &str, duration: f64, extra: &[&str]) -> Child {
    let duration = format!("node.duration:={duration}");
    let params = [
        "node.wait_for_disturbance:=true",
        duration.as_str(),
        "node.wait_for_subscribers:=2",
    ];
    spawn_node(
        "brake_plant_sim",
        &ros_args(params.into_iter().chain(extra.iter().copied())),
        &dir.join(log),
    )
}

/// The controller: waits for the first demand before it answers a step.
pub fn controller(dir: &Scratch, log: &str, extra: &[&str]) -> Child {
    let params = ["node.wait_for_demand:=true"];
    spawn_node(
        "brake_controller",
        &ros_args(params.into_iter().chain(extra.iter().copied())),
        &dir.join(log),
    )
}

/// The disturbance generator on the scenario file `scenario`, logging to
/// `disturbance.log`.
pub fn disturbance(dir: &Scratch, scenario: &Path) -> Child {
    let sc = format!("scenario:={}", scenario.display());
    spawn_node(
        "brake_disturbance",
        &ros_args([sc.as_str()]),
        &dir.join("disturbance.log"),
    )
}

/// The last `lines` lines of each node log `<name>.log` in `dir`, each headed by its name.
pub fn log_tails(dir: &Scratch, names: &[&str], lines: usize) -> String {
    names
        .iter()
        .map(|n| {
            let text = std::fs::read_to_string(dir.join(format!("{n}.log"))).unwrap_or_default();
            let tail: Vec<_> = text.lines().rev().take(lines).collect();
            format!("--- {n}\n{}", tail.join("\n"))
        })
        .collect::<Vec<_>>()
        .join("\n")
}
