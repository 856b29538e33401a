//! Bad samples on every topic the controller subscribes (NaN, inf, negative or absurd
//! force, stale or out-of-order stamps, undecodable payloads) are rejected with a
//! diagnostic, counted, and leave the controller's state untouched; it keeps running.
//! Drives `run(config, io)` through its channels, no DDS needed.

use brake_controller::valve::{Feedback, ValveController};
use brake_controller_node::{
    run, ControllerInput, ControllerIo, ControllerNodeConfig, ControllerOutput, TimingMode,
};
use brake_node::diagnostics::{Diagnostic, Level};
use tokio::sync::{mpsc, watch};

fn fixed_clock() -> i64 {
    1_000_000_000_000
}

struct Harness {
    tx: mpsc::Sender<ControllerInput>,
    rx: mpsc::Receiver<ControllerOutput>,
    task: tokio::task::JoinHandle<anyhow::Result<brake_controller_node::ControllerSummary>>,
    _updates: watch::Sender<ControllerNodeConfig>,
}

fn start(mut cfg: ControllerNodeConfig) -> Harness {
    // Each rejection is looked at on its own here, so each must be reported.
    cfg.node.report_interval = 0.0;
    let (tx, inputs) = mpsc::channel(64);
    let (outputs, rx) = mpsc::channel(64);
    let (utx, updates) = watch::channel(cfg.clone());
    let task = tokio::spawn(run(
        cfg,
        ControllerIo {
            inputs,
            outputs,
            updates,
            wall_clock: fixed_clock,
        },
    ));
    Harness {
        tx,
        rx,
        task,
        _updates: utx,
    }
}

impl Harness {
    async fn send(&self, i: ControllerInput) {
        self.tx.send(i).await.unwrap();
    }
    /// The next command or status (the lockstep state published before each command,
    /// for a restarted controller, is skipped).
    async fn next(&mut self) -> ControllerOutput {
        loop {
            let o = tokio::time::timeout(std::time::Duration::from_secs(5), self.rx.recv())
                .await
                .expect("controller answered")
                .expect("channel open");
            if !matches!(o, ControllerOutput::State(_)) {
                return o;
            }
        }
    }
    async fn expect_rejection(&mut self, i: ControllerInput, words: &str) {
        self.send(i.clone()).await;
        match self.next().await {
            ControllerOutput::Diagnostic(Diagnostic {
                level,
                message,
                values,
            }) => {
                assert_eq!(level, Level::Warn, "{message}");
                assert!(
                    message.contains(words),
                    "{i:?}: diagnostic `{message}` lacks `{words}`"
                );
                assert!(values.iter().any(|(k, _)| k == "rejected"));
            }
            other => panic!("{i:?} was not rejected: {other:?}"),
        }
    }
}

#[tokio::test]
async fn every_kind_of_bad_sample_is_rejected_and_leaves_the_state_untouched() {
    let cfg = ControllerNodeConfig::default();
    let mut h = start(cfg.clone());
    use ControllerInput::*;
    h.expect_rejection(
        Demand {
            writer: Default::default(),
            stamp_ns: 0,
            force: f64::NAN,
        },
        "not a finite",
    )
    .await;
    h.expect_rejection(
        Demand {
            writer: Default::default(),
            stamp_ns: 0,
            force: f64::INFINITY,
        },
        "not a finite",
    )
    .await;
    h.expect_rejection(
        Demand {
            writer: Default::default(),
            stamp_ns: 0,
            force: -5.0,
        },
        "outside",
    )
    .await;
    h.expect_rejection(
        Demand {
            writer: Default::default(),
            stamp_ns: 0,
            force: 1e9,
        },
        "outside",
    )
    .await;
    h.expect_rejection(
        SupportingForce {
            stamp_ns: 1000,
            force: f64::NAN,
        },
        "not a finite",
    )
    .await;
    h.expect_rejection(
        SupportingForce {
            stamp_ns: 1000,
            force: f64::NEG_INFINITY,
        },
        "not a finite",
    )
    .await;
    h.expect_rejection(
        SupportingForce {
            stamp_ns: 1000,
            force: 1e12,
        },
        "outside",
    )
    .await;
    h.expect_rejection(
        Pressure {
            stamp_ns: 1000,
            pressure: f64::NAN,
        },
        "not a finite",
    )
    .await;
    h.expect_rejection(
        Malformed {
            topic: "force_demand".into(),
            message: "unexpected end of input".into(),
        },
        "cannot decode",
    )
    .await;
    h.expect_rejection(
        Malformed {
            topic: "supporting_force".into(),
            message: "unexpected end of input".into(),
        },
        "cannot decode",
    )
    .await;

    // Good samples after all that: the controller answers exactly as a fresh one would.
    let mut reference = ValveController::new(cfg.law_params()).unwrap();
    h.send(Demand {
        writer: Default::default(),
        stamp_ns: 0,
        force: 1570.8,
    })
    .await;
    for (k, fs) in [(1i64, 0.0), (2, 100.0), (3, 400.0)] {
        h.send(SupportingForce {
            stamp_ns: k * 50_000,
            force: fs,
        })
        .await;
        let want = reference.step(
            1570.8,
            &Feedback {
                supporting_force: fs,
                pressure: 0.0,
            },
            cfg.integration.step,
            cfg.integration.substeps,
        );
        match h.next().await {
            ControllerOutput::Command {
                stamp_ns,
                spool_position,
                ..
            } => {
                assert_eq!(stamp_ns, k * 50_000);
                assert_eq!(
                    spool_position, want.position,
                    "spool differs after rejected samples"
                );
            }
            other => panic!("expected a command, got {other:?}"),
        }
    }
    // Out of order: a stamp older than the last answered one.
    h.expect_rejection(
        SupportingForce {
            stamp_ns: 100_000,
            force: 500.0,
        },
        "before the last accepted",
    )
    .await;
    // A repeated stamp is the plant asking again: the same answer, no new step.
    h.send(SupportingForce {
        stamp_ns: 150_000,
        force: 400.0,
    })
    .await;
    assert!(matches!(
        h.next().await,
        ControllerOutput::Command {
            stamp_ns: 150_000,
            ..
        }
    ));
    drop(h.tx);
    let s = h.task.await.unwrap().unwrap();
    assert_eq!(
        s.steps, 3,
        "only the three good feedback samples stepped the spool"
    );
    assert_eq!(s.rejected, 11);
}

#[tokio::test]
async fn stale_samples_are_rejected_in_real_time_mode() {
    let mut cfg = ControllerNodeConfig::default();
    cfg.node.mode = TimingMode::RealTime;
    cfg.node.max_input_age = 0.01;
    cfg.integration.step = 0.5; // slow ticks: this test only looks at the input checks
    let mut h = start(cfg);
    // Let the first tick's command pass.
    assert!(matches!(h.next().await, ControllerOutput::Command { .. }));
    let now = fixed_clock();
    h.tx.send(ControllerInput::SupportingForce {
        stamp_ns: now - 50_000_000,
        force: 100.0,
    })
    .await
    .unwrap();
    h.tx.send(ControllerInput::SupportingForce {
        stamp_ns: now - 1_000_000,
        force: 100.0,
    })
    .await
    .unwrap();
    drop(h.tx);
    let s = h.task.await.unwrap().unwrap();
    assert_eq!(
        (s.accepted, s.rejected),
        (1, 1),
        "one stale sample rejected, one fresh accepted"
    );
}
