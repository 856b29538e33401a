//! With `use_sim_time`, the real-time controller takes its time from `/clock`
//! (rosgraph_msgs/Clock, here `ControllerInput::Clock`): commands are stamped with the sim
//! time, it steps once per period of sim time (not of the wall clock), input ages are
//! judged against sim time, and it stands still while the clock does. Drives
//! `run_with_clock` through its channels (the DDS wiring is in `over_the_wire.rs`).

use brake_controller_node::{
    run_with_clock, ControllerInput, ControllerIo, ControllerNodeConfig, ControllerOutput,
    TimingMode,
};
use brake_node::diagnostics::Diagnostic;
use std::time::Duration;
use tokio::sync::{mpsc, watch};

/// A wall clock 1000 s away from the sim times used here: any input judged against it
/// would be stale.
fn wall() -> i64 {
    1_000_000_000_000
}

const MS: i64 = 1_000_000;

async fn commands_within(
    rx: &mut mpsc::Receiver<ControllerOutput>,
    wait: Duration,
) -> (Vec<i64>, Vec<String>) {
    let (mut stamps, mut diags) = (Vec::new(), Vec::new());
    let end = tokio::time::Instant::now() + wait;
    while let Ok(Some(o)) = tokio::time::timeout_at(end, rx.recv()).await {
        match o {
            ControllerOutput::Command { stamp_ns, .. } => stamps.push(stamp_ns),
            ControllerOutput::Diagnostic(Diagnostic { message, .. }) => diags.push(message),
            ControllerOutput::State(_) => {}
            ControllerOutput::Quarantine(q) => panic!("no writer here sends bad samples: {q:?}"),
        }
    }
    (stamps, diags)
}

/// What came out until the first command (waiting at most `limit`) and 100 ms after it.
async fn first_commands(
    rx: &mut mpsc::Receiver<ControllerOutput>,
    limit: Duration,
) -> (Vec<i64>, Vec<String>) {
    let end = tokio::time::Instant::now() + limit;
    let (mut stamps, mut diags) = (Vec::new(), Vec::new());
    while stamps.is_empty() {
        match tokio::time::timeout_at(end, rx.recv()).await {
            Ok(Some(ControllerOutput::Command { stamp_ns, .. })) => stamps.push(stamp_ns),
            Ok(Some(ControllerOutput::Diagnostic(Diagnostic { message, .. }))) => {
                diags.push(message)
            }
            Ok(Some(ControllerOutput::State(_))) => {}
            _ => return (stamps, diags),
        }
    }
    let (c, d) = commands_within(rx, Duration::from_millis(100)).await;
    stamps.extend(c);
    diags.extend(d);
    (stamps, diags)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn real_time_mode_follows_the_sim_clock() {
    let mut cfg = ControllerNodeConfig::default();
    cfg.node.mode = TimingMode::RealTime;
    cfg.node.max_input_age = 0.05;
    cfg.integration.step = 0.001;
    // This test is about the clock: the 200 ms jump below must not count as a lost plant
    // (which stops the commands: tests in latency_fallback.rs and lib.rs).
    cfg.node.feedback_lost_age = 1.0;
    let (tx, inputs) = mpsc::channel(64);
    let (outputs, mut rx) = mpsc::channel(1024);
    let (_utx, updates) = watch::channel(cfg.clone());
    let task = tokio::spawn(run_with_clock(
        cfg,
        ControllerIo {
            inputs,
            outputs,
            updates,
            wall_clock: wall,
        },
        true,
    ));
    let t0 = 5_000 * MS;

    // No /clock yet: no period has passed, no command, however long the wall clock runs.
    let (c, _) = commands_within(&mut rx, Duration::from_millis(100)).await;
    assert!(c.is_empty(), "stepped without a clock: {c:?}");

    // The first /clock starts the periods: one command, stamped with the sim time. (The
    // node pre-solves delay margins before its loop runs, up to about 1 s: waited for.)
    tx.send(ControllerInput::Clock { stamp_ns: t0 })
        .await
        .unwrap();
    let (c, _) = first_commands(&mut rx, Duration::from_secs(20)).await;
    assert_eq!(c, vec![t0]);

    // Inputs stamped in sim time are fresh against the sim clock (against the wall clock
    // they would be 995 s old and rejected).
    tx.send(ControllerInput::Demand {
        writer: Default::default(),
        stamp_ns: t0,
        force: 1570.8,
    })
    .await
    .unwrap();
    tx.send(ControllerInput::SupportingForce {
        stamp_ns: t0 + MS / 2,
        force: 100.0,
    })
    .await
    .unwrap();
    // Half a period later: no step yet.
    tx.send(ControllerInput::Clock {
        stamp_ns: t0 + MS / 2,
    })
    .await
    .unwrap();
    let (c, d) = commands_within(&mut rx, Duration::from_millis(100)).await;
    assert!(c.is_empty(), "stepped before the period was over: {c:?}");
    assert!(d.is_empty(), "inputs rejected: {d:?}");
    // One period: one step, stamped with the clock.
    tx.send(ControllerInput::Clock { stamp_ns: t0 + MS })
        .await
        .unwrap();
    let (c, _) = commands_within(&mut rx, Duration::from_millis(100)).await;
    assert_eq!(c, vec![t0 + MS]);
    // The clock jumps 2.5 periods: one step at the new time (the passed period is missed,
    // not caught up in a burst).
    tx.send(ControllerInput::Clock {
        stamp_ns: t0 + 3 * MS + MS / 2,
    })
    .await
    .unwrap();
    let (c, _) = commands_within(&mut rx, Duration::from_millis(100)).await;
    assert_eq!(c, vec![t0 + 3 * MS + MS / 2]);

    // 200 ms of sim time later, feedback stamped 1 ms after the last accepted one is 199 ms
    // old in sim time: stale against the 50 ms limit.
    let t1 = t0 + 200 * MS;
    tx.send(ControllerInput::Clock { stamp_ns: t1 })
        .await
        .unwrap();
    let (c, _) = commands_within(&mut rx, Duration::from_millis(100)).await;
    assert_eq!(c, vec![t1]);
    tx.send(ControllerInput::SupportingForce {
        stamp_ns: t0 + MS,
        force: 100.0,
    })
    .await
    .unwrap();
    tx.send(ControllerInput::Clock { stamp_ns: t1 })
        .await
        .unwrap();
    let (c, d) = commands_within(&mut rx, Duration::from_millis(100)).await;
    assert!(c.is_empty(), "the same clock value stepped again: {c:?}");
    assert!(
        d.iter().any(|m| m.contains("s old")),
        "stale sim-time sample not rejected: {d:?}"
    );

    // The clock jumps back (a restarted simulation): the periods start again from there.
    tx.send(ControllerInput::Clock { stamp_ns: 2 * MS })
        .await
        .unwrap();
    let (c, _) = commands_within(&mut rx, Duration::from_millis(100)).await;
    assert_eq!(c, vec![2 * MS]);

    drop(tx);
    let s = task.await.unwrap().unwrap();
    assert_eq!(s.steps, 5, "one step per sim period that passed");
    assert_eq!((s.accepted, s.rejected), (2, 1));
}
