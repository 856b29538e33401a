//! A writer that sends nothing but rejected demands, many a second, is quarantined: the
//! controller reports it (ERROR naming the writer) and hands the verdict to its shell,
//! which has DDS discard the writer's samples (over DDS in
//! `brake_plant_sim/node/tests/it/rejection_flood.rs`). A writer with one accepted demand
//! in the second, or rejections that depend on the controller's clock, quarantine nobody.
//! Drives `run(config, io)` through its channels, no DDS needed.

use brake_controller_node::{
    run, ControllerInput, ControllerIo, ControllerNodeConfig, ControllerOutput,
};
use brake_node::diagnostics::Level;
use brake_node::input_guard::WriterId;
use tokio::sync::{mpsc, watch};

fn fixed_clock() -> i64 {
    1_000_000_000_000
}

/// Sends `inputs` to a controller with `cfg` and collects everything it answers.
async fn outputs_for(
    cfg: ControllerNodeConfig,
    inputs: Vec<ControllerInput>,
) -> Vec<ControllerOutput> {
    let (tx, rx_inputs) = mpsc::channel(inputs.len().max(1));
    let (outputs, mut rx) = mpsc::channel(inputs.len() * 2 + 64);
    let (_utx, updates) = watch::channel(cfg.clone());
    let task = tokio::spawn(run(
        cfg,
        ControllerIo {
            inputs: rx_inputs,
            outputs,
            updates,
            wall_clock: fixed_clock,
        },
    ));
    for i in inputs {
        tx.send(i).await.unwrap();
    }
    drop(tx);
    let mut seen = vec![];
    while let Some(o) = rx.recv().await {
        seen.push(o);
    }
    task.await.unwrap().unwrap();
    seen
}

fn nan_from(writer: WriterId) -> ControllerInput {
    ControllerInput::Demand {
        writer,
        stamp_ns: 0,
        force: f64::NAN,
    }
}

fn quarantines(out: &[ControllerOutput]) -> Vec<&brake_node::ingress::Quarantined> {
    out.iter()
        .filter_map(|o| match o {
            ControllerOutput::Quarantine(q) => Some(q),
            _ => None,
        })
        .collect()
}

#[tokio::test]
async fn a_writer_of_only_rejected_demands_is_quarantined_and_reported() {
    let babbler = WriterId([0xbb; 16]);
    let out = outputs_for(
        ControllerNodeConfig::default(),
        (0..1500).map(|_| nan_from(babbler)).collect(),
    )
    .await;
    let q = quarantines(&out);
    // 1500 within well under a second: one verdict, at the default 1000th rejection.
    assert_eq!(q.len(), 1, "{q:?}");
    assert_eq!(
        (q[0].writer, q[0].rejected, q[0].reason),
        (babbler, 1000, "not_finite")
    );
    assert!(q[0].topic.ends_with("force_demand"), "{q:?}");
    assert_eq!(q[0].duration, std::time::Duration::from_secs(5));
    let report = out
        .iter()
        .find_map(|o| match o {
            ControllerOutput::Diagnostic(d) if d.message.starts_with("quarantined writer") => {
                Some(d)
            }
            _ => None,
        })
        .expect("the quarantine is reported");
    assert_eq!(report.level, Level::Error);
    assert!(
        report.message.contains(&babbler.to_string()),
        "{}",
        report.message
    );
}

#[tokio::test]
async fn a_writer_with_a_valid_demand_or_a_limit_of_zero_is_not_quarantined() {
    let w = WriterId([0x11; 16]);
    let mut inputs = vec![ControllerInput::Demand {
        writer: w,
        stamp_ns: 0,
        force: 1000.0,
    }];
    inputs.extend((0..1500).map(|_| nan_from(w)));
    assert!(quarantines(&outputs_for(ControllerNodeConfig::default(), inputs).await).is_empty());
    let mut off = ControllerNodeConfig::default();
    off.node.quarantine.rejections = 0;
    let out = outputs_for(off, (0..1500).map(|_| nan_from(w)).collect()).await;
    assert!(quarantines(&out).is_empty());
}

#[test]
fn a_quarantine_of_no_duration_is_refused() {
    let mut cfg = ControllerNodeConfig::default();
    cfg.node.quarantine.duration = 0.0;
    let e = cfg.validate().unwrap_err().to_string();
    assert!(e.contains("node.quarantine.duration"), "{e}");
}
