//! Bad input to the disturbance generator — on `/clock` (negative, going back, undecodable)
//! and on `brake_state` (NaN, inf, negative or absurd speed and disc temperature, stale or
//! out-of-order stamps, undecodable), and in its configuration (no scenario, bad rates,
//! broken scenario files) — is rejected with a diagnostic, counted, and leaves the
//! generator's state untouched: afterwards it plays exactly what a generator that never
//! saw the bad input plays. Drives `run(config, scenario, io)` through its channels.

use brake_disturbance::{
    run, run_with_clock, DisturbanceInput, DisturbanceIo, DisturbanceNodeConfig, DisturbanceOutput,
    DisturbanceSample, TimingMode,
};
use brake_node::diagnostics::{Diagnostic, Level};
use brake_params::Validate;
use brake_plant_sim::scenario::Scenario;
use tokio::sync::mpsc;

/// mu depends on speed and disc temperature, so a wrongly applied `brake_state` shows.
const SCENARIO: &str = "
name: disturbance_bad_inputs
duration: 1.0
demand: {constant: {value: 1570.8}}
friction: {speed_temperature: {base: 0.38, speed_coefficient: -0.001, reference_speed: 20.0, temperature_coefficient: -0.0001, reference_temperature: 293.15}}
suspension_travel: {sinusoid: {offset: 0.0, amplitude: 0.004, frequency: 30.0}}
arm_length_change: {constant: {value: 0.0}}
";

fn wall() -> i64 {
    1_000_000_000_000
}

struct Harness {
    tx: mpsc::Sender<DisturbanceInput>,
    rx: mpsc::Receiver<DisturbanceOutput>,
    task: tokio::task::JoinHandle<anyhow::Result<u64>>,
}

fn start(mut cfg: DisturbanceNodeConfig) -> Harness {
    // Each rejection is looked at on its own here, so each must be reported.
    cfg.report_interval = 0.0;
    let scenario = Scenario::from_yaml(SCENARIO, "inline").unwrap();
    let (tx, inputs) = mpsc::channel(64);
    let (outputs, rx) = mpsc::channel(64);
    let task = tokio::spawn(run(
        cfg,
        scenario,
        DisturbanceIo {
            inputs,
            outputs,
            wall_clock: wall,
        },
    ));
    Harness { tx, rx, task }
}

fn cfg() -> DisturbanceNodeConfig {
    DisturbanceNodeConfig {
        scenario: "inline".into(),
        ..Default::default()
    }
}

impl Harness {
    async fn next(&mut self) -> DisturbanceOutput {
        tokio::time::timeout(std::time::Duration::from_secs(5), self.rx.recv())
            .await
            .expect("generator answered")
            .expect("channel open")
    }
    async fn sample_at(&mut self, stamp_ns: i64) -> DisturbanceSample {
        self.tx
            .send(DisturbanceInput::Clock { stamp_ns })
            .await
            .unwrap();
        match self.next().await {
            DisturbanceOutput::Sample(s) => s,
            other => panic!("expected a sample, got {other:?}"),
        }
    }
    async fn expect_rejection(&mut self, i: DisturbanceInput, words: &str) {
        self.tx.send(i.clone()).await.unwrap();
        match self.next().await {
            DisturbanceOutput::Diagnostic(Diagnostic {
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

const MS: i64 = 1_000_000;

fn state(stamp_ns: i64, speed: f64, temperature: f64) -> DisturbanceInput {
    DisturbanceInput::PlantState {
        stamp_ns,
        speed,
        temperature,
    }
}

#[tokio::test]
async fn bad_clock_and_plant_state_are_rejected_and_leave_the_state_untouched() {
    // The reference: a generator that only ever sees the good inputs.
    let mut r = start(cfg());
    let r1 = r.sample_at(MS).await;
    r.tx.send(state(MS, 30.0, 400.0)).await.unwrap();
    let r2 = r.sample_at(2 * MS).await;
    let r3 = r.sample_at(3 * MS).await;
    drop(r.tx);
    assert_eq!(r.task.await.unwrap().unwrap(), 3);

    let mut h = start(cfg());
    assert_eq!(h.sample_at(MS).await, r1);
    use DisturbanceInput::*;
    h.expect_rejection(Clock { stamp_ns: MS / 2 }, "before the last accepted")
        .await;
    h.expect_rejection(
        Malformed {
            topic: "/clock".into(),
            message: "unexpected end of input".into(),
        },
        "cannot decode",
    )
    .await;
    h.tx.send(state(MS, 30.0, 400.0)).await.unwrap();
    for (bad, words) in [
        (state(MS, f64::NAN, 400.0), "not a finite"),
        (state(MS, f64::INFINITY, 400.0), "not a finite"),
        (state(MS, 30.0, f64::NAN), "not a finite"),
        (state(MS, 30.0, f64::NEG_INFINITY), "not a finite"),
        (state(MS, 1e6, 400.0), "outside"),
        (state(MS, -1.0, 400.0), "outside"),
        (state(MS, 30.0, -5.0), "outside"),
        (state(MS, 30.0, 1e5), "outside"),
        (state(MS / 2, 30.0, 400.0), "before the last accepted"),
        (
            Malformed {
                topic: "brake_state".into(),
                message: "payload longer than the message type".into(),
            },
            "cannot decode",
        ),
    ] {
        h.expect_rejection(bad, words).await;
    }
    // Only the good plant state counts: the same mu as the reference.
    assert_eq!(h.sample_at(2 * MS).await, r2);
    // A repeated tick (the plant asking again) repeats the answer.
    assert_eq!(h.sample_at(2 * MS).await, r2);
    assert_eq!(h.sample_at(3 * MS).await, r3);
    drop(h.tx);
    assert_eq!(h.task.await.unwrap().unwrap(), 4);
}

#[tokio::test]
async fn stale_plant_state_is_rejected_in_real_time_mode() {
    let mut c = cfg();
    c.mode = TimingMode::RealTime;
    c.publish_rate = 0.5; // one sample every 2 s: this test only looks at the input checks
    c.max_input_age = 0.01;
    let mut h = start(c);
    // The first tick fires at once.
    assert!(matches!(h.next().await, DisturbanceOutput::Sample(_)));
    h.expect_rejection(state(wall() - 50 * MS, 30.0, 400.0), "s old")
        .await;
    h.tx.send(state(wall() - MS, 30.0, 400.0)).await.unwrap();
    // /clock is not an input in real time: ignored, not rejected.
    h.tx.send(DisturbanceInput::Clock { stamp_ns: -1 })
        .await
        .unwrap();
    drop(h.tx);
    h.task.await.unwrap().unwrap();
}

#[test]
fn bad_configuration_is_refused_before_the_node_starts() {
    assert!(
        DisturbanceNodeConfig::default().validate().is_err(),
        "no scenario"
    );
    for rate in [0.0, -1.0, f64::NAN, f64::INFINITY, 1e9] {
        let mut c = cfg();
        c.publish_rate = rate;
        assert!(c.validate().is_err(), "publish_rate {rate} accepted");
    }
    for age in [0.0, -1.0, f64::NAN] {
        let mut c = cfg();
        c.max_input_age = age;
        assert!(c.validate().is_err(), "max_input_age {age} accepted");
    }
    assert!(cfg().validate().is_ok());
    // Scenario files: not YAML, unknown profile, unknown field.
    for bad in [
        "name: [unclosed",
        "name: x\nfriction: {wobble: {value: 1.0}}",
        "name: x\nfriction: {constant: {value: 0.3, extra: 1}}",
    ] {
        assert!(
            Scenario::from_yaml(bad, "bad.yaml").is_err(),
            "scenario accepted: {bad}"
        );
    }
}

#[tokio::test]
async fn scenario_friction_outside_0_1_is_not_published() {
    let text = SCENARIO.replace("base: 0.38", "base: 1.5");
    // A speed/temperature profile is only known to leave [0, 1] when it is sampled.
    let scenario = Scenario::from_yaml(&text, "inline").unwrap();
    let (tx, inputs) = mpsc::channel(8);
    let (outputs, mut rx) = mpsc::channel(8);
    let task = tokio::spawn(run(
        cfg(),
        scenario,
        DisturbanceIo {
            inputs,
            outputs,
            wall_clock: wall,
        },
    ));
    tx.send(DisturbanceInput::Clock { stamp_ns: MS })
        .await
        .unwrap();
    match rx.recv().await.unwrap() {
        DisturbanceOutput::Diagnostic(Diagnostic { level, message, .. }) => {
            assert_eq!(level, Level::Error);
            assert!(message.contains("left [0, 1]"), "{message}");
        }
        other => panic!("mu 1.5 published: {other:?}"),
    }
    drop(tx);
    assert_eq!(task.await.unwrap().unwrap(), 0);
}

#[tokio::test]
async fn real_time_with_use_sim_time_samples_on_the_clock() {
    let mut c = cfg();
    c.mode = TimingMode::RealTime;
    c.publish_rate = 1000.0;
    let scenario = Scenario::from_yaml(SCENARIO, "inline").unwrap();
    let (tx, inputs) = mpsc::channel(64);
    let (outputs, mut rx) = mpsc::channel(64);
    let task = tokio::spawn(run_with_clock(
        c,
        scenario,
        DisturbanceIo {
            inputs,
            outputs,
            wall_clock: wall,
        },
        true,
    ));
    // Without a clock nothing is sampled (the wall-clock ticker would sample at once).
    assert!(
        tokio::time::timeout(std::time::Duration::from_millis(100), rx.recv())
            .await
            .is_err(),
        "sampled without /clock"
    );
    for t in [
        10 * MS,
        10 * MS + MS / 2,
        11 * MS,
        11 * MS + MS / 5,
        12 * MS,
    ] {
        tx.send(DisturbanceInput::Clock { stamp_ns: t })
            .await
            .unwrap();
    }
    let mut stamps = Vec::new();
    while let Ok(Some(o)) =
        tokio::time::timeout(std::time::Duration::from_millis(100), rx.recv()).await
    {
        if let DisturbanceOutput::Sample(x) = o {
            stamps.push(x.stamp_ns);
        }
    }
    assert_eq!(
        stamps,
        vec![10 * MS, 11 * MS, 12 * MS],
        "one sample per 1 ms of sim time"
    );
    drop(tx);
    assert_eq!(task.await.unwrap().unwrap(), 3);
}
