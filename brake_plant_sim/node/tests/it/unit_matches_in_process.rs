//! The composed unit (`brake_unit`'s core, driven through its channels in lockstep) is the
//! in-process coupled model: fed a scenario's demand, mu, dy and dx per step as the
//! disturbance generator sends them, its F_S, p and spool position equal
//! `brake_controller::closed_loop::run_scenario`'s at every step to 1e-9 relative. The
//! split loop (valve and plant each holding the other's signal for a period) differs from
//! both by far more, so the comparison tells the two apart.

use crate::common::plant_io;
use brake_controller::closed_loop::{run_scenario, BrakeLoop, ScenarioSignals};
use brake_node::input_guard::WriterId;
use brake_plant_sim::scenario::Scenario;
use brake_plant_sim_node::plant::{run_unit, PlantInput, PlantOutput};
use brake_plant_sim_node::unit::UnitNodeConfig;

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1.0)
}

#[tokio::test]
async fn a_composed_unit_in_lockstep_is_the_in_process_coupled_model() {
    let scenario_text = crate::common::check_scenario("unit_check", 0.1);
    let scenario = Scenario::from_yaml(&scenario_text, "inline").unwrap();
    let mut unit = UnitNodeConfig::default();
    unit.node.wait_for_disturbance = true;
    unit.node.duration = scenario.duration;
    unit.unit.wait_for_demand = true;
    unit.unit.publish_rate = 0.0;
    let cfg = unit.plant_config();
    let plant_params = cfg.plant_params();
    let (reference, _) = {
        let mut lp = BrakeLoop::new(plant_params.clone(), unit.law_params()).unwrap();
        let start = lp.initial_state();
        run_scenario(&mut lp, &scenario, start).unwrap()
    };
    let steps = reference.len() - 1; // the reference also records the end state
    assert_eq!(steps, 2000);

    let (tx, mut rx, io) = plant_io(64);
    let task = tokio::spawn(run_unit(cfg, unit.valve(), io, false));
    let mut signals = ScenarioSignals::new(&scenario, &plant_params);
    let at_rest = brake_plant_sim::plant::Plant::new(plant_params.clone())
        .unwrap()
        .initial_state();
    let mut got = Vec::new();
    while let Some(o) = rx.recv().await {
        match o {
            // The disturbance generator's answer to each tick (these profiles do not
            // depend on speed or temperature, so the state they are sampled at is moot).
            PlantOutput::Clock { stamp_ns } => {
                let u = signals.inputs(stamp_ns as f64 * 1e-9, &at_rest).unwrap();
                for i in [
                    PlantInput::Friction {
                        stamp_ns,
                        friction_coefficient: u.friction_coefficient,
                    },
                    PlantInput::Suspension {
                        stamp_ns,
                        suspension_travel: u.suspension_travel,
                        arm_length_change: u.arm_length_change,
                    },
                    PlantInput::Demand {
                        writer: WriterId([7; 16]),
                        stamp_ns,
                        force: u.demand,
                    },
                ] {
                    if tx.send(i).await.is_err() {
                        break;
                    }
                }
            }
            PlantOutput::State {
                stamp_ns,
                outputs,
                inputs,
                ..
            } => got.push((stamp_ns, outputs, inputs)),
            PlantOutput::Diagnostic(d) => panic!("unexpected status: {d:?}"),
            other => panic!("unexpected output: {other:?}"),
        }
    }
    let summary = task.await.unwrap().unwrap();
    assert_eq!(summary.steps as usize, steps);
    assert_eq!(got.len(), steps, "one state per step");
    let mut worst = 0.0f64;
    for (k, (stamp, o, u)) in got.iter().enumerate() {
        assert_eq!(*stamp, k as i64 * 50_000, "step {k} stamp");
        for (what, a, b) in [
            ("F_S", o.supporting_force, reference.supporting_force[k]),
            ("p", o.pressure, reference.pressure[k]),
            ("F_N", o.normal_force, reference.normal_force[k]),
            // Spool travel in um, so that 1e-9 is judged against 1 um, not 1 m.
            (
                "y",
                u.spool_position * 1e6,
                reference.spool_position[k] * 1e6,
            ),
        ] {
            let r = rel(a, b);
            worst = worst.max(r);
            assert!(r <= 1e-9, "step {k}: {what} {a} vs in-process {b}");
        }
    }
    // The run went somewhere: F_S near the ramped demand at the end (6 % above it in this
    // scenario, whose support arm has grown 3 mm and whose mu swings at 50 Hz).
    let last = got.last().unwrap().1.supporting_force;
    assert!(
        (last - 1570.8).abs() < 0.1 * 1570.8,
        "F_S at the end {last}"
    );
    // The split loop is another model: its one-period hold shows in F_S.
    let split =
        brake_controller::split_loop::split_trace(plant_params, unit.law_params(), &scenario)
            .unwrap();
    let apart = (0..steps)
        .map(|k| rel(split.supporting_force[k], reference.supporting_force[k]))
        .fold(0.0, f64::max);
    assert!(apart > 1e-4, "split and coupled loops agree to {apart}");
    println!("composed unit: {steps} steps, worst relative difference {worst:e}; split loop differs by up to {apart:e}");
}
