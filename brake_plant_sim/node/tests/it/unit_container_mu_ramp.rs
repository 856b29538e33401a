//! A container of four composed units driven by the disturbance generator's container mode
//! (the same `container.*` layout): each unit gets the scenario's demand (50 bar of set
//! pressure) and a friction coefficient of its own, a ramp from 0.34 to 0.42 over 10 s
//! plus a random walk reseeded per unit. While its mu moves, each unit's F_S must stay
//! within 2 % of the demand over 2 s (the paper's point: the torque follows the demand
//! whatever the pads do), and the units' mu must differ (per-unit seeds). Functional, not
//! timed: the window is sought within 30 s of start.

use super::lockstep_rig::log_tails;
use brake_node::env::DiscoveryRange;
use brake_test_kit::dds::{runtime, test_node};
use brake_test_kit::netns::rerun_test_in_netns;
use brake_test_kit::nodes::{scratch, spawn_node, Procs};
use futures::StreamExt;
use std::time::{Duration, Instant};

const DEMAND: f64 = 1570.8;

const SCENARIO: &str = "
name: train_mu_ramp
duration: 60.0
demand: {constant: {value: 1570.8}}
friction:
  sum:
    - {ramp: {start_time: 0.0, duration: 10.0, from: 0.34, to: 0.42}}
    - {random_walk: {initial: 0.0, sigma: 0.02, sample_period: 0.01, min: -0.02, max: 0.02, seed: 11}}
";

const LAYOUT: [&str; 6] = [
    "-p",
    "container.cars:=1",
    "-p",
    "container.bogies_per_car:=2",
    "-p",
    "container.discs_per_bogie:=2",
];

#[test]
fn each_unit_of_a_container_holds_its_demand_while_its_own_mu_ramps() {
    if !rerun_test_in_netns(
        module_path!(),
        "each_unit_of_a_container_holds_its_demand_while_its_own_mu_ramps",
    ) {
        return;
    }
    let dir = scratch("unit_container_mu");
    let scenario = dir.join("scenario.yaml");
    std::fs::write(&scenario, SCENARIO).unwrap();
    let sc = format!("scenario:={}", scenario.display());
    let namespaces: Vec<String> = (0..4)
        .map(|i| format!("/car1/bogie{}/disc{}", i / 2 + 1, i % 2 + 1))
        .collect();
    let outcome = runtime().block_on(async {
        let (_ctx, mut node) = test_node("unit_mu_probe", DiscoveryRange::Subnet);
        let subs = crate::common::brake_state_readers(&mut node, &namespaces);
        let mut streams: Vec<_> = subs.iter().map(|s| Box::pin(s.async_stream())).collect();
        let mut unit_args = vec!["--ros-args", "-p", "node.mode:=real_time"];
        unit_args.extend(LAYOUT);
        let mut gen_args = vec![
            "--ros-args",
            "-p",
            sc.as_str(),
            "-p",
            "mode:=real_time",
            "-p",
            "publish_rate:=200.0",
        ];
        gen_args.extend(LAYOUT);
        let _procs = Procs::from(vec![
            spawn_node("brake_unit", &unit_args, &dir.join("unit.log")),
            spawn_node("brake_disturbance", &gen_args, &dir.join("disturbance.log")),
        ]);
        let begin = Instant::now();
        // Per unit: (receipt, F_S, mu).
        let mut seen: Vec<Vec<(Instant, f64, f64)>> = vec![Vec::new(); namespaces.len()];
        let window = Duration::from_secs(2);
        while begin.elapsed() < Duration::from_secs(30) {
            for (i, s) in streams.iter_mut().enumerate() {
                while let Ok(Some(Ok((m, _)))) =
                    tokio::time::timeout(Duration::from_millis(1), s.next()).await
                {
                    seen[i].push((Instant::now(), m.supporting_force, m.friction_coefficient));
                }
            }
            let now = Instant::now();
            let recent = |i: usize| -> Vec<(f64, f64)> {
                seen[i]
                    .iter()
                    .filter(|(t, _, _)| *t + window >= now)
                    .map(|(_, f, m)| (*f, *m))
                    .collect()
            };
            let held = (0..namespaces.len()).all(|i| {
                let r = recent(i);
                let (lo, hi) = r.iter().fold((f64::MAX, f64::MIN), |(a, b), (_, m)| {
                    (a.min(*m), b.max(*m))
                });
                seen[i].first().is_some_and(|(t, _, _)| *t + window <= now)
                    && r.len() >= 100
                    && hi - lo >= 0.01
                    && r.iter().all(|(f, _)| (f - DEMAND).abs() <= 0.02 * DEMAND)
            });
            if held {
                let mu: Vec<Vec<f64>> = (0..namespaces.len())
                    .map(|i| recent(i).iter().map(|x| x.1).collect())
                    .collect();
                return Ok(mu);
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        Err(namespaces
            .iter()
            .zip(&seen)
            .map(|(ns, s)| {
                format!(
                    "{ns}: {} states, last (F_S, mu) {:?}",
                    s.len(),
                    s.last().map(|x| (x.1, x.2))
                )
            })
            .collect::<Vec<_>>()
            .join("; "))
    });
    let logs = || log_tails(&dir, &["unit", "disturbance"], 15);
    let mu = outcome.unwrap_or_else(|e| {
        panic!(
            "not every unit held its demand while mu moved: {e}\n{}",
            logs()
        )
    });
    // Per-unit seeds: the walks differ, so the units' mean mu over the window differ.
    let means: Vec<f64> = mu
        .iter()
        .map(|m| m.iter().sum::<f64>() / m.len() as f64)
        .collect();
    for i in 1..means.len() {
        assert!(
            (means[i] - means[0]).abs() > 1e-4,
            "units 0 and {i} saw the same mu ({:.5} vs {:.5}): not reseeded per unit",
            means[0],
            means[i]
        );
    }
}
