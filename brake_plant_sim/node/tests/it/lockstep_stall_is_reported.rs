//! A lockstep plant that waits longer than `node.input_timeout` for a step's
//! `valve_command` says so on `/diagnostics` as an ERROR naming the sim time and the input
//! it waits for, and reports OK once the command came and the loop went on. Drives
//! `run(config, io)` through its channels; the report names the writers of the awaited
//! topic when the shell can list them.

use brake_node::diagnostics::Level;
use brake_plant_sim_node::plant::{
    run, run_with_writers, PlantInput, PlantNodeConfig, PlantOutput,
};
use tokio::sync::mpsc;

use crate::common::plant_io;

/// The next diagnostic the plant emits (skipping its repeated tick and outputs).
async fn next_diagnostic(
    rx: &mut mpsc::Receiver<PlantOutput>,
) -> brake_node::diagnostics::Diagnostic {
    loop {
        let o = tokio::time::timeout(std::time::Duration::from_secs(10), rx.recv())
            .await
            .expect("a diagnostic within 10 s")
            .expect("the plant is running");
        if let PlantOutput::Diagnostic(d) = o {
            return d;
        }
    }
}

#[tokio::test]
async fn a_stalled_lockstep_loop_reports_error_then_ok() {
    let mut cfg = PlantNodeConfig::default();
    cfg.node.duration = 2.0 * cfg.integration.step;
    // Two resend intervals (0.2 s each): short, so the test waits little.
    cfg.node.input_timeout = 0.4;
    let (tx, mut rx, io) = plant_io(1024);
    let task = tokio::spawn(run(cfg, io));
    let stalled = next_diagnostic(&mut rx).await;
    assert_eq!(stalled.level, Level::Error, "{stalled:?}");
    assert!(
        stalled.message.contains("stalled at t = 0 s") && stalled.message.contains("valve_command"),
        "{}",
        stalled.message
    );
    let value = |d: &brake_node::diagnostics::Diagnostic, k: &str| {
        d.values
            .iter()
            .find(|(key, _)| key == k)
            .map(|(_, v)| v.clone())
    };
    assert_eq!(
        value(&stalled, "waiting_for").as_deref(),
        Some("valve_command")
    );
    let waited: f64 = value(&stalled, "waited_s").unwrap().parse().unwrap();
    assert!(waited >= 0.4, "reported after input_timeout: {waited}");
    tx.send(PlantInput::Valve {
        stamp_ns: 0,
        spool_position: 0.0,
    })
    .await
    .unwrap();
    let resumed = next_diagnostic(&mut rx).await;
    assert_eq!(resumed.level, Level::Ok, "{resumed:?}");
    assert!(resumed.message.contains("resumed"), "{}", resumed.message);
    // The run goes on: the second step's command ends it.
    tx.send(PlantInput::Valve {
        stamp_ns: 50_000,
        spool_position: 0.0,
    })
    .await
    .unwrap();
    let summary = tokio::time::timeout(std::time::Duration::from_secs(10), task)
        .await
        .expect("the plant ends")
        .unwrap()
        .unwrap();
    assert_eq!(summary.steps, 2);
}

/// The stall report names who the plant waits on: the writers the shell sees on the awaited
/// topic, or that there is none.
#[tokio::test]
async fn the_stall_report_names_the_writers_of_the_awaited_topic() {
    for (writers, expected) in [
        (
            vec!["0f".repeat(16)],
            format!("valve_command: {}", "0f".repeat(16)),
        ),
        (vec![], "valve_command: no matched writer".to_string()),
    ] {
        let mut cfg = PlantNodeConfig::default();
        cfg.node.duration = cfg.integration.step;
        cfg.node.input_timeout = 0.2;
        let (tx, mut rx, io) = plant_io(1024);
        let lookup = move |topic: &str| {
            assert_eq!(topic, "valve_command", "asked for the awaited topic");
            writers.clone()
        };
        let task = tokio::spawn(run_with_writers(cfg, io, false, Some(Box::new(lookup))));
        let stalled = next_diagnostic(&mut rx).await;
        assert_eq!(stalled.level, Level::Error, "{stalled:?}");
        let named = stalled
            .values
            .iter()
            .find(|(k, _)| k == "writers")
            .map(|(_, v)| v.as_str());
        assert_eq!(named, Some(expected.as_str()), "{stalled:?}");
        drop(tx);
        let summary = tokio::time::timeout(std::time::Duration::from_secs(10), task)
            .await
            .expect("the plant ends once its inputs close")
            .unwrap()
            .unwrap();
        assert_eq!(summary.steps, 0, "no command, no step");
    }
}
