//! A lockstep run of plant, controller and disturbance generator (as in
//! `lockstep_matches_in_process`) with a test node beside it that records F_S and
//! `/diagnostics` and, once the loop is under way, lets a fault inject samples from its
//! own (second) writers.

use brake_msgs::standard::DiagnosticArray;
use brake_msgs::SupportingForce;
use brake_node::env::DiscoveryRange;
use brake_node::ros::reliable_qos;
use brake_plant_sim::scenario::Scenario;
use brake_test_kit::dds::{runtime, test_node};
use brake_test_kit::nodes::{scratch, spawn_node, Procs};
use futures::StreamExt;
use ros2_client::{MessageTypeName, Name, Node};
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

pub const SCENARIO: &str = "
name: ingress_check
duration: 0.1
demand: {ramp: {start_time: 0.0, duration: 0.02, from: 0.0, to: 1570.8}}
friction: {sinusoid: {offset: 0.36, amplitude: 0.02, frequency: 50.0}}
suspension_travel: {sinusoid: {offset: 0.0, amplitude: 0.004, frequency: 30.0}}
arm_length_change: {ramp: {start_time: 0.0, duration: 0.1, from: 0.0, to: 0.003}}
";
pub const STEPS: usize = 2000;

/// What a run gave.
pub struct Outcome {
    /// F_S per step stamp [ns] from the plant (sim stamps only) [N].
    pub force: BTreeMap<i64, f64>,
    /// Every `/diagnostics` status: (level, message, values joined).
    pub diagnostics: Vec<(u8, String, String)>,
    /// The in-process reference F_S per step [N].
    pub reference: Vec<f64>,
    /// Each node's log.
    pub logs: BTreeMap<&'static str, String>,
    /// Steps the run has.
    pub steps: usize,
}

/// A fault: called with the test node before the loop starts (so its writers match in
/// time); the future it returns is started once `after_steps` steps were seen and runs
/// beside the recording until it ends (awaited for at most 30 s after the run).
pub type Fault =
    Box<dyn FnOnce(&mut Node) -> std::pin::Pin<Box<dyn std::future::Future<Output = ()> + Send>>>;

/// Runs the loop of [`SCENARIO`] and injects `fault` once `after_steps` steps were seen.
pub fn run(tag: &str, after_steps: usize, fault: Fault, extra_controller: &[&str]) -> Outcome {
    run_scenario(
        tag,
        Loop {
            scenario: SCENARIO,
            duration: 0.1,
            extra_controller,
            extra_plant: &[],
        },
        after_steps,
        fault,
    )
}

/// The loop a fault is injected into.
pub struct Loop<'a> {
    /// Scenario YAML the disturbance generator plays.
    pub scenario: &'a str,
    /// The plant's `node.duration` [s]; the run has duration / 50 us steps.
    pub duration: f64,
    pub extra_controller: &'a [&'a str],
    pub extra_plant: &'a [&'a str],
}

/// Runs `lp` and injects `fault` once `after_steps` steps were seen.
pub fn run_scenario(tag: &str, lp: Loop<'_>, after_steps: usize, fault: Fault) -> Outcome {
    let steps = (lp.duration / 50e-6).round() as usize;
    let dir = scratch(&format!("ingress_{tag}"));
    let scenario_path = dir.join("scenario.yaml");
    std::fs::write(&scenario_path, lp.scenario).unwrap();
    let scenario = Scenario::from_yaml(lp.scenario, "inline").unwrap();
    let reference = brake_controller::split_loop::split_trace(
        Default::default(),
        Default::default(),
        &scenario,
    )
    .unwrap()
    .supporting_force;
    let (force, diagnostics) = runtime().block_on(async {
        let (_ctx, mut node) = test_node("ingress_test", DiscoveryRange::Subnet);
        let topic = node
            .create_topic(
                &Name::new("/brake", "supporting_force").unwrap(),
                MessageTypeName::new("brake_msgs", "SupportingForce"),
                &reliable_qos(),
            )
            .unwrap();
        let sub = node
            .create_subscription::<SupportingForce>(&topic, None)
            .unwrap();
        let dtopic = node
            .create_topic(
                &Name::new("/", "diagnostics").unwrap(),
                MessageTypeName::new("diagnostic_msgs", "DiagnosticArray"),
                &reliable_qos(),
            )
            .unwrap();
        let dsub = node
            .create_subscription::<DiagnosticArray>(&dtopic, None)
            .unwrap();
        let diags = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
        let d2 = diags.clone();
        let dtask = tokio::spawn(async move {
            let mut s = Box::pin(dsub.async_stream());
            while let Some(Ok((m, _))) = s.next().await {
                for st in m.status {
                    let v = st
                        .values
                        .iter()
                        .map(|kv| format!("{}={}", kv.key, kv.value))
                        .collect::<Vec<_>>()
                        .join(" ");
                    d2.lock().unwrap().push((st.level, st.message, v));
                }
            }
        });
        let fault = fault;
        let sc = scenario_path.to_str().unwrap();
        let mut cargs = vec!["--ros-args", "-p", "node.wait_for_demand:=true"];
        cargs.extend_from_slice(lp.extra_controller);
        let duration = format!("node.duration:={}", lp.duration);
        let mut pargs = vec![
            "--ros-args",
            "-p",
            "node.wait_for_disturbance:=true",
            "-p",
            &duration,
            "-p",
            "node.wait_for_subscribers:=2",
        ];
        pargs.extend_from_slice(lp.extra_plant);
        let _procs = Procs::from(vec![
            spawn_node("brake_controller", &cargs, &dir.join("controller.log")),
            spawn_node(
                "brake_disturbance",
                &["--ros-args", "-p", &format!("scenario:={sc}")],
                &dir.join("disturbance.log"),
            ),
            spawn_node("brake_plant_sim", &pargs, &dir.join("plant.log")),
        ]);
        let mut fault = Some(fault(&mut node));
        let mut injector = None;
        let mut got = BTreeMap::new();
        let mut plant = None;
        let mut stream = Box::pin(sub.async_stream());
        let deadline = Instant::now() + Duration::from_secs(120);
        while got.len() < steps && Instant::now() < deadline {
            match tokio::time::timeout(Duration::from_secs(10), stream.next()).await {
                Ok(Some(Ok((m, info)))) => {
                    // The plant is the first writer seen (the faults start later); a
                    // rogue writer's samples are not steps of this run.
                    let w = brake_node::ros::writer_of(&info);
                    if *plant.get_or_insert(w) == w {
                        got.insert(m.header.stamp.as_nanos(), m.force);
                    }
                }
                Ok(Some(Err(_))) => {}
                _ => break,
            }
            if got.len() >= after_steps {
                if let Some(f) = fault.take() {
                    injector = Some(tokio::spawn(f));
                }
            }
        }
        // Let the last statuses arrive.
        tokio::time::sleep(Duration::from_millis(1500)).await;
        // A fault that ends on its own is awaited (at most 30 s), so what it saw is
        // complete; one still running then is stopped.
        if let Some(mut i) = injector {
            if tokio::time::timeout(Duration::from_secs(30), &mut i)
                .await
                .is_err()
            {
                i.abort();
            }
        }
        dtask.abort();
        let d = diags.lock().unwrap().clone();
        (got, d)
    });
    let logs = ["plant", "controller", "disturbance"]
        .into_iter()
        .map(|n| {
            (
                n,
                std::fs::read_to_string(dir.join(format!("{n}.log"))).unwrap_or_default(),
            )
        })
        .collect();
    Outcome {
        force,
        diagnostics,
        reference,
        logs,
        steps,
    }
}

impl Outcome {
    pub fn tail(&self) -> String {
        self.logs
            .iter()
            .map(|(n, l)| {
                let t: Vec<_> = l.lines().rev().take(12).collect();
                format!("--- {n}\n{}", t.join("\n"))
            })
            .collect::<Vec<_>>()
            .join("\n")
    }

    /// Every step arrived and the final F_S is within `rel` of the undisturbed run.
    pub fn assert_final_within(&self, rel: f64) {
        assert_eq!(self.force.len(), self.steps, "steps seen\n{}", self.tail());
        let last = *self.force.values().last().unwrap();
        let r = *self.reference.last().unwrap();
        assert!(r > 1000.0, "the reference run applied the brake: {r}");
        assert!(
            (last - r).abs() <= rel * r,
            "final F_S {last} N vs undisturbed {r} N\n{}",
            self.tail()
        );
    }
}

/// A publisher of `M` on `/brake/<topic>` announcing type `pkg/msg/ty`.
pub fn publisher<M: serde::Serialize>(
    node: &mut Node,
    topic: &str,
    pkg: &str,
    ty: &str,
) -> ros2_client::Publisher<M> {
    let t = node
        .create_topic(
            &Name::new("/brake", topic).unwrap(),
            MessageTypeName::new(pkg, ty),
            &reliable_qos(),
        )
        .unwrap();
    node.create_publisher(&t, None).unwrap()
}

/// The writer GUID as the nodes print it.
pub fn guid_text<M: serde::Serialize>(p: &ros2_client::Publisher<M>) -> String {
    brake_node::input_guard::WriterId(p.guid().to_bytes()).to_string()
}

/// Runs the loop of [`SCENARIO`] with a second writer beside it: a publisher of `M` on
/// `/brake/<topic>` announcing type `brake_msgs/msg/<ty>` that, from step 300 on, sends
/// `count` samples `sample(i)` (i = 0, 1, ...), `period` apart. Returns the run and that
/// writer's GUID as the nodes print it.
pub fn run_with_second_writer<M>(
    tag: &str,
    topic: &'static str,
    ty: &'static str,
    count: i64,
    period: Duration,
    sample: impl Fn(i64) -> M + Send + 'static,
) -> (Outcome, String)
where
    M: serde::Serialize + Send + Sync + 'static,
{
    let guid = std::sync::Arc::new(std::sync::Mutex::new(String::new()));
    let g2 = guid.clone();
    let out = run(
        tag,
        300,
        Box::new(move |node| {
            let p = publisher::<M>(node, topic, "brake_msgs", ty);
            *g2.lock().unwrap() = guid_text(&p);
            Box::pin(async move {
                for i in 0..count {
                    let _ = p.async_publish(sample(i)).await;
                    tokio::time::sleep(period).await;
                }
            })
        }),
        &[],
    );
    let guid = guid.lock().unwrap().clone();
    (out, guid)
}
