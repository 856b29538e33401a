//! `scripts/round_trip_budget.py` on a scheduler trace whose hops are known: a timer wakes
//! `rig`, which wakes `loop` in another process, which wakes `reader` back in the first;
//! a second timer wake-up of `rig` passes nothing on and must be counted as not followed.
//! The lines have the shape `perf sched timehist -w` prints (wake-ups, and switch-outs
//! with wait time, scheduling delay and run time in ms).

use std::process::Command;

const TRACE: &str = "\
   100.000000 [0000]  swapper                                   awakened: rig[11/10]
   100.000010 [0000]  rig[11/10]                                awakened: loop[21/20]
   100.000012 [0000]  rig[11/10]                   0.400      0.002      0.010
   100.000035 [0001]  loop[21/20]                               awakened: reader[12/10]
   100.000040 [0001]  loop[21/20]                  0.300      0.005      0.025
   100.000060 [0000]  reader[12/10]                0.450      0.005      0.020
   100.000500 [0000]  swapper                                   awakened: rig[11/10]
   100.000520 [0000]  rig[11/10]                   0.488      0.005      0.015
";

#[test]
fn the_budget_attributes_each_hop_of_a_known_trace() {
    let dir = std::env::temp_dir().join(format!("round_trip_budget_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let trace = dir.join("trace.txt");
    std::fs::write(&trace, TRACE).unwrap();
    let script = brake_test_kit::ros2_env::repo_root().join("scripts/round_trip_budget.py");
    let out = Command::new("python3")
        .arg(&script)
        .arg(&trace)
        .args(["--start", "rig", "--end", "reader", "--sides", "bench,node"])
        .output()
        .expect("python3");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // rig: woken at 0, on a CPU from 2 us, wakes loop at 10 us.
    assert!(
        text.contains("| 1 | rig (bench) | 2.0 | 8.0 | 0.0 | 10.0 |"),
        "{text}"
    );
    // loop: woken at 10, runs 15-40 us, wakes reader at 35 us.
    assert!(
        text.contains("| 2 | loop (node) | 5.0 | 20.0 | 0.0 | 25.0 |"),
        "{text}"
    );
    // reader: woken at 35, runs 40-60 us, the end of the round trip.
    assert!(
        text.contains("| 3 | reader (bench) | 5.0 | 20.0 | 0.0 | 25.0 |"),
        "{text}"
    );
    assert!(text.contains("**60.0**"), "{text}");
    assert!(
        text.contains("1 complete, 0 on other routes, 1 not followed"),
        "{text}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
