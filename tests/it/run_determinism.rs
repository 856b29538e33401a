//! Model code is deterministic: two runs of the whole reproduction give byte-identical
//! results, and a scenario with a seeded random walk gives bit-identical traces.

use brake_analysis::paper::compute;
use brake_controller::closed_loop::run_scenario;
use brake_controller::valve::ControlMode;
use brake_plant_sim::disturbance::Profile;
use brake_plant_sim::scenario::Scenario;
use brake_system_tests::setup;

#[test]
fn two_reproductions_give_identical_results() {
    let s = setup();
    let (a, _) = compute(&s, |_| {}, || {}).unwrap();
    let (b, _) = compute(&s, |_| {}, || {}).unwrap();
    let (ja, jb) = (
        serde_json::to_string(&a).unwrap(),
        serde_json::to_string(&b).unwrap(),
    );
    assert!(ja.len() > 1000);
    assert_eq!(ja, jb);
}

#[test]
fn seeded_random_friction_gives_bit_identical_traces() {
    let s = setup();
    let mut sc = Scenario::with_demand(
        "random",
        0.5,
        Profile::Constant {
            value: s.demand_for_bar(40.0),
        },
        0.38,
    );
    sc.friction = Profile::RandomWalk {
        initial: 0.38,
        sigma: 0.2,
        sample_period: 0.005,
        min: 0.25,
        max: 0.45,
        seed: 99,
    };
    let run = || {
        let mut lp = s.build(ControlMode::Hydromechanical).unwrap();
        let start = lp.initial_state();
        run_scenario(&mut lp, &sc, start).unwrap().0
    };
    let (a, b) = (run(), run());
    let bits = |v: &Vec<f64>| v.iter().map(|x| x.to_bits()).collect::<Vec<u64>>();
    assert_eq!(bits(&a.supporting_force), bits(&b.supporting_force));
    assert_eq!(bits(&a.friction_coefficient), bits(&b.friction_coefficient));
    let spread = a.friction_coefficient.iter().cloned().fold(0.0, f64::max)
        - a.friction_coefficient.iter().cloned().fold(1.0, f64::min);
    assert!(spread > 0.02, "random walk barely moved: {spread}");
}
