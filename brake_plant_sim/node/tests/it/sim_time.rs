//! With `use_sim_time`, the real-time plant takes its time from `/clock`
//! (`PlantInput::Clock`): it stands still without a clock, steps when a period of sim
//! time has passed, integrates every period that passed, stamps its outputs with the
//! clock, and judges input ages against it. Drives `run_with_clock` through its channels.

use brake_plant_sim_node::plant::{
    run_with_clock, PlantInput, PlantNodeConfig, PlantOutput, TimingMode,
};
use std::time::Duration;
use tokio::sync::mpsc;

use crate::common::plant_io;

/// A wall clock 1000 s away from the sim times used here.
fn wall() -> i64 {
    1_000_000_000_000
}

const MS: i64 = 1_000_000;

async fn states_within(rx: &mut mpsc::Receiver<PlantOutput>, wait: Duration) -> (Vec<i64>, usize) {
    let (mut stamps, mut diags) = (Vec::new(), 0);
    let end = tokio::time::Instant::now() + wait;
    while let Ok(Some(o)) = tokio::time::timeout_at(end, rx.recv()).await {
        match o {
            PlantOutput::State { stamp_ns, .. } => stamps.push(stamp_ns),
            PlantOutput::Diagnostic(_) => diags += 1,
            PlantOutput::Clock { .. } => panic!("a real-time plant does not publish /clock"),
            PlantOutput::HeldControllerState(_) => {
                panic!("a real-time plant holds no controller state")
            }
            PlantOutput::Quarantine(q) => panic!("no writer here sends bad samples: {q:?}"),
        }
    }
    (stamps, diags)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn real_time_plant_follows_the_sim_clock() {
    let mut cfg = PlantNodeConfig::default();
    cfg.node.mode = TimingMode::RealTime;
    cfg.integration.step = 0.001;
    cfg.integration.substeps = 20;
    let (tx, mut rx, mut io) = plant_io(1024);
    io.wall_clock = wall;
    let task = tokio::spawn(run_with_clock(cfg, io, true));
    let t0 = 7_000 * MS;
    let (s, _) = states_within(&mut rx, Duration::from_millis(100)).await;
    assert!(s.is_empty(), "stepped without a clock: {s:?}");
    tx.send(PlantInput::Clock { stamp_ns: t0 }).await.unwrap();
    let (s, _) = states_within(&mut rx, Duration::from_millis(100)).await;
    assert_eq!(s, vec![t0]);
    // A valve command stamped in sim time is fresh against the sim clock (995 s old
    // against the wall clock).
    tx.send(PlantInput::Valve {
        stamp_ns: t0,
        spool_position: 1e-5,
    })
    .await
    .unwrap();
    tx.send(PlantInput::Clock {
        stamp_ns: t0 + MS / 2,
    })
    .await
    .unwrap();
    let (s, d) = states_within(&mut rx, Duration::from_millis(100)).await;
    assert!(s.is_empty(), "stepped before the period was over: {s:?}");
    assert_eq!(d, 0, "the sim-time valve command was rejected");
    tx.send(PlantInput::Clock { stamp_ns: t0 + MS })
        .await
        .unwrap();
    // The clock jumps 3 periods: one output, three periods integrated.
    tx.send(PlantInput::Clock {
        stamp_ns: t0 + 4 * MS,
    })
    .await
    .unwrap();
    let (s, _) = states_within(&mut rx, Duration::from_millis(100)).await;
    assert_eq!(s, vec![t0 + MS, t0 + 4 * MS]);
    // A command 100 ms old in sim time is stale (limit 50 ms).
    tx.send(PlantInput::Clock {
        stamp_ns: t0 + 200 * MS,
    })
    .await
    .unwrap();
    let _ = states_within(&mut rx, Duration::from_millis(100)).await;
    tx.send(PlantInput::Valve {
        stamp_ns: t0 + 100 * MS,
        spool_position: 1e-5,
    })
    .await
    .unwrap();
    let (_, d) = states_within(&mut rx, Duration::from_millis(100)).await;
    assert_eq!(d, 1, "stale sim-time command not rejected");
    drop(tx);
    let sum = task.await.unwrap().unwrap();
    // Steps: t0 (1), t0 + 1 ms (1), t0 + 4 ms (3), t0 + 200 ms (196).
    assert_eq!(sum.steps, 1 + 1 + 3 + 196);
    assert_eq!((sum.accepted, sum.rejected), (1, 1));
}
