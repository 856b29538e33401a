//! Real-time mode supervises the age of the F_S feedback against the delay margin at the
//! operating point: a fresh feedback keeps the hydromechanical law; a delay near the
//! margin raises an error diagnostic and holds the model's feedforward spool position
//! (MODE_SAFE_FALLBACK); a second of fresh feedback closes the loop again.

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

/// Feeds F_S samples of the given age for `n` ticks of the fake clock and returns the
/// commands' modes and the diagnostic levels seen.
async fn feed(
    tx: &mpsc::Sender<ControllerInput>,
    rx: &mut mpsc::Receiver<ControllerOutput>,
    age_ns: i64,
    n: usize,
    step_ns: i64,
) -> (Vec<u8>, Vec<Level>, f64) {
    let (mut modes, mut levels, mut y) = (Vec::new(), Vec::new(), f64::NAN);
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
        while let Ok(o) = rx.try_recv() {
            match o {
                ControllerOutput::Command {
                    mode,
                    spool_position,
                    ..
                } => {
                    modes.push(mode);
                    y = spool_position;
                }
                ControllerOutput::Diagnostic(Diagnostic { level, .. }) => levels.push(level),
            }
        }
    }
    (modes, levels, y)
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

    // Fresh feedback (0.1 ms old): the hydromechanical law, no warning.
    let (modes, levels, _) = feed(&tx, &mut rx, 100_000, 100, 1_000_000).await;
    assert!(
        !modes.is_empty()
            && modes
                .iter()
                .all(|m| *m == brake_msgs::ValveCommand::MODE_HYDROMECHANICAL),
        "{modes:?}"
    );
    assert!(levels.iter().all(|l| *l == Level::Ok), "{levels:?}");

    // Feedback 0.9 x margin old: error diagnostic and the feedforward spool position.
    let late = (0.9 * margin.delay_margin * 1e9) as i64;
    let (modes, levels, y) = feed(&tx, &mut rx, late, 100, 1_000_000).await;
    assert!(
        levels.contains(&Level::Error),
        "no error diagnostic: {levels:?} {modes:?}"
    );
    assert_eq!(
        modes.last(),
        Some(&brake_msgs::ValveCommand::MODE_SAFE_FALLBACK)
    );
    assert!(
        (y - margin.feedforward_spool).abs() < 1e-12,
        "held spool {y} vs feedforward {}",
        margin.feedforward_spool
    );

    // Fresh again: the loop closes after one second of calm (fake time runs 10 ms per sample).
    let (modes, _, _) = feed(&tx, &mut rx, 100_000, 200, 10_000_000).await;
    assert_eq!(
        modes.last(),
        Some(&brake_msgs::ValveCommand::MODE_HYDROMECHANICAL),
        "did not recover"
    );
    drop(tx);
    task.await.unwrap().unwrap();
}
