//! Real-time mode supervises the age of the F_S feedback against the delay margin at the
//! operating point: feedback never received holds the model's feedforward spool position
//! (MODE_SAFE_FALLBACK) with an ERROR; fresh feedback keeps the hydromechanical law; a
//! window of delays near the margin raises an ERROR and holds the feedforward position; a
//! window (1 s) of fresh feedback closes the loop again; feedback gone for longer than
//! `node.feedback_lost_age` stops the commands (the plant's watchdog takes over).

use brake_controller_node::latency::estimate;
use brake_controller_node::{
    run, ControllerInput, ControllerIo, ControllerNodeConfig, ControllerOutput, TimingMode,
};
use brake_node::diagnostics::{Diagnostic, Level};
use std::sync::atomic::{AtomicI64, Ordering};
use tokio::sync::{mpsc, watch};

static NOW: AtomicI64 = AtomicI64::new(1_000_000_000_000);

fn clock() -> i64 {
    NOW.load(Ordering::SeqCst)
}

const DEMAND: f64 = 1570.8;

/// What came out while feeding: the commands' modes with the fake time they were seen at
/// [ns], the diagnostics, and the last spool position.
#[derive(Debug, Default)]
struct Seen {
    modes: Vec<(u8, i64)>,
    diagnostics: Vec<Diagnostic>,
    y: f64,
}

impl Seen {
    fn levels(&self) -> Vec<Level> {
        self.diagnostics.iter().map(|d| d.level).collect()
    }
}

fn drain(rx: &mut mpsc::Receiver<ControllerOutput>, seen: &mut Seen) {
    while let Ok(o) = rx.try_recv() {
        match o {
            ControllerOutput::Command {
                mode,
                spool_position,
                ..
            } => {
                seen.modes.push((mode, NOW.load(Ordering::SeqCst)));
                seen.y = spool_position;
            }
            ControllerOutput::Diagnostic(d) => seen.diagnostics.push(d),
            ControllerOutput::State(_) => {}
            ControllerOutput::Quarantine(q) => panic!("no writer here sends bad samples: {q:?}"),
        }
    }
}

/// Feeds F_S samples of the given age for `n` ticks of the fake clock and returns what
/// came out.
async fn feed(
    tx: &mpsc::Sender<ControllerInput>,
    rx: &mut mpsc::Receiver<ControllerOutput>,
    age_ns: i64,
    n: usize,
    step_ns: i64,
) -> Seen {
    let mut seen = Seen {
        y: f64::NAN,
        ..Default::default()
    };
    for _ in 0..n {
        // Stamp the sample for the next fake instant, let it arrive, then move the clock
        // there: every tick sees this sample at most `age_ns` old.
        let next = NOW.load(Ordering::SeqCst) + step_ns;
        tx.send(ControllerInput::SupportingForce {
            stamp_ns: next - age_ns,
            force: DEMAND,
        })
        .await
        .unwrap();
        tokio::time::sleep(std::time::Duration::from_micros(300)).await;
        NOW.store(next, Ordering::SeqCst);
        // Let at least one tick (0.2 ms period) see the moved clock with this sample.
        tokio::time::sleep(std::time::Duration::from_micros(300)).await;
        drain(rx, &mut seen);
    }
    seen
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn delay_near_the_margin_falls_back_and_recovers() {
    let mut cfg = ControllerNodeConfig::default();
    cfg.node.mode = TimingMode::RealTime;
    cfg.node.max_input_age = 1.0;
    // The fake clock moves to a sample's instant only after the sample arrived.
    cfg.node.max_future_stamp = 1.0;
    cfg.integration.step = 0.0002;
    let margin = estimate(&cfg.law_params(), DEMAND, 0.38).unwrap();
    assert!(
        (1e-3..3e-3).contains(&margin.delay_margin),
        "delay margin {}",
        margin.delay_margin
    );
    let (tx, inputs) = mpsc::channel(1024);
    let (outputs, mut rx) = mpsc::channel(65536);
    let (_utx, updates) = watch::channel(cfg.clone());
    let task = tokio::spawn(run(
        cfg,
        ControllerIo {
            inputs,
            outputs,
            updates,
            wall_clock: clock,
        },
    ));
    tx.send(ControllerInput::Demand {
        writer: Default::default(),
        stamp_ns: 0,
        force: DEMAND,
    })
    .await
    .unwrap();
    use brake_msgs::ValveCommand as V;

    // No feedback yet: held at the feedforward position, ERROR naming the topic. (The
    // node pre-solves delay margins before its loop runs, up to about 1 s: waited for.)
    let mut seen = Seen::default();
    let start = std::time::Instant::now();
    while seen.modes.is_empty() && start.elapsed() < std::time::Duration::from_secs(20) {
        tokio::time::sleep(std::time::Duration::from_millis(5)).await;
        drain(&mut rx, &mut seen);
    }
    tokio::time::sleep(std::time::Duration::from_millis(20)).await;
    drain(&mut rx, &mut seen);
    assert!(
        !seen.modes.is_empty() && seen.modes.iter().all(|m| m.0 == V::MODE_SAFE_FALLBACK),
        "{:?}",
        seen.modes
    );
    assert!((seen.y - margin.feedforward_spool).abs() < 0.02 * margin.feedforward_spool.abs());
    assert!(
        seen.diagnostics
            .iter()
            .any(|d| d.level == Level::Error
                && d.message.contains("supporting_force never received")),
        "{:?}",
        seen.diagnostics
    );
    // With no feedback there is no operating point: the report names no margin (it said
    // "beyond the NaN ms delay margin").
    assert!(
        seen.diagnostics.iter().all(|d| !d.message.contains("NaN")),
        "{:?}",
        seen.diagnostics
    );

    // Fresh feedback (0.1 ms old): the hydromechanical law from the first sample on, OK.
    // The OK status comes with the next once-a-second report (a rise in level is sent at
    // once, a fall waits for it: `StatusGate`), so 1.1 s of samples.
    let seen = feed(&tx, &mut rx, 100_000, 1_100, 1_000_000).await;
    let first = seen
        .modes
        .iter()
        .position(|m| m.0 == V::MODE_HYDROMECHANICAL)
        .expect("loop never closed");
    assert!(
        seen.modes[first..]
            .iter()
            .all(|m| m.0 == V::MODE_HYDROMECHANICAL),
        "{:?}",
        seen.modes
    );
    assert_eq!(
        seen.levels().last(),
        Some(&Level::Ok),
        "{:?}",
        seen.diagnostics
    );

    // Feedback 0.9 x margin old (effective delay 0.9 x margin + 0.1 ms): the window's p99
    // is over the fallback share: ERROR and the feedforward spool position.
    let late = (0.9 * margin.delay_margin * 1e9) as i64;
    let seen = feed(&tx, &mut rx, late, 100, 1_000_000).await;
    assert!(
        seen.levels().contains(&Level::Error),
        "no error diagnostic: {:?} {:?}",
        seen.diagnostics,
        seen.modes
    );
    assert_eq!(seen.modes.last().map(|m| m.0), Some(V::MODE_SAFE_FALLBACK));
    // The margin cache's bucket (2 % of demand) was pre-solved at its centre demand, up
    // to 1 % off this one: its feedforward spool within 2 %.
    assert!(
        (seen.y - margin.feedforward_spool).abs() < 0.02 * margin.feedforward_spool.abs(),
        "held spool {} vs feedforward {}",
        seen.y,
        margin.feedforward_spool
    );

    // Fresh again: the loop closes when the late samples have left the 1 s window (fake
    // time runs 10 ms per sample), not before 0.98 s, not after 1.05 s.
    let t_fresh = NOW.load(Ordering::SeqCst);
    let seen = feed(&tx, &mut rx, 100_000, 200, 10_000_000).await;
    assert_eq!(
        seen.modes.last().map(|m| m.0),
        Some(V::MODE_HYDROMECHANICAL),
        "did not recover"
    );
    let closed = seen
        .modes
        .iter()
        .find(|m| m.0 == V::MODE_HYDROMECHANICAL)
        .unwrap()
        .1;
    let after = (closed - t_fresh) as f64 * 1e-9;
    assert!(
        (0.98..=1.05).contains(&after),
        "closed {after} s after the fault"
    );

    // The plant stops: 0.2 s without F_S is beyond the 0.1 s lost age: no commands at all,
    // ERROR "plant lost" naming the topic and its age.
    NOW.fetch_add(200_000_000, Ordering::SeqCst);
    tokio::time::sleep(std::time::Duration::from_millis(20)).await;
    let mut change = Seen::default();
    drain(&mut rx, &mut change);
    assert!(
        change
            .diagnostics
            .iter()
            .any(|d| d.level == Level::Error
                && d.message.contains("plant lost: supporting_force 20")),
        "{:?}",
        change.diagnostics
    );
    tokio::time::sleep(std::time::Duration::from_millis(20)).await;
    let mut seen = Seen::default();
    drain(&mut rx, &mut seen);
    assert!(
        seen.modes.is_empty(),
        "commanded while lost: {:?}",
        seen.modes
    );
    // And back: the first fresh sample commands again.
    let seen = feed(&tx, &mut rx, 100_000, 5, 1_000_000).await;
    assert!(
        !seen.modes.is_empty(),
        "no command after the plant came back"
    );
    drop(tx);
    task.await.unwrap().unwrap();
}
