//! `brake_launch --units 2` runs two brake units side by side (inside a private network
//! namespace): both plants run the scenario to its end, the one recorder bags every step of
//! each unit, and each unit gets its own analysis report.

use crate::common::*;
use brake_test_kit::netns::rerun_test_in_netns;

#[test]
fn two_units_each_record_every_step() {
    if !rerun_test_in_netns(module_path!(), "two_units_each_record_every_step") {
        return;
    }
    let dir = scratch("two_units");
    let run = dir.join("run");
    let out = launch(&dir, &["--units", "2", "--run-dir", run.to_str().unwrap()]);
    assert_success(&out, &run.join("logs"));
    let stdout = String::from_utf8_lossy(&out.stdout);
    // Shown if an assertion below fails: the launcher's own word on an incomplete bag.
    for w in String::from_utf8_lossy(&out.stderr)
        .lines()
        .filter(|l| l.contains("warning"))
    {
        println!("{w}");
    }
    assert!(
        stdout.contains("the recorder has every step of 2 unit(s)"),
        "the launcher waits for each unit's last step before it stops the recorder:\n{stdout}"
    );
    let stamps = stamps(&run.join("bag"));
    for ns in ["/car1/bogie1/disc1", "/car1/bogie1/disc2"] {
        assert_unit_complete(&stamps, ns);
        // Each unit keeps its own clock, one tick per step.
        let clock = stamps
            .get(&format!("{ns}/clock"))
            .unwrap_or_else(|| panic!("no {ns}/clock"));
        assert!(clock.len() as i64 >= scenario_steps(), "{ns}/clock");
        assert!(
            stdout.contains(&format!("{ns}/brake_plant_sim finished, sim time 0.2000 s")),
            "progress names each plant's end:\n{stdout}"
        );
        let stem = ns.trim_start_matches('/').replace('/', "_");
        assert!(run.join("analysis").join(&stem).join("report.md").is_file());
        for node in ["brake_controller", "brake_disturbance", "brake_plant_sim"] {
            assert!(run.join(format!("logs/{stem}_{node}.log")).is_file());
        }
    }
    assert!(
        !stamps.contains_key("/brake/brake_state"),
        "no single-unit namespace"
    );
    assert!(
        !dir.join("out").exists(),
        "nothing outside the run directory"
    );
    println!("{stdout}");
}
