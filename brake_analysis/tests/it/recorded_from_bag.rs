//! `RecordedRun::from_bag` reads back what a bag holds: a bag written with `BagWriter` the
//! way the lockstep nodes publish (the split loop's exchange, brake_state repeated as a plant
//! asking again) gives the written series exactly, picks the unit by namespace, falls back to
//! `valve_command.set_force` without `force_demand`, and analyses like the model it came from.

use brake_analysis::experiments::Setup;
use brake_analysis::recorded::{
    analyze, compare_with_model, AnalysisOptions, DemandSource, RecordedError, RecordedRun,
};
use brake_plant_sim::disturbance::Profile;
use brake_plant_sim::scenario::Scenario;

/// Released -> 50 bar at 10 ms -> 10 bar at 0.15 s, 0.3 s in all, mu constant.
fn short_steps(setup: &Setup) -> Scenario {
    let points = vec![
        [0.0, 0.0],
        [0.01, setup.demand_for_bar(50.0)],
        [0.15, setup.demand_for_bar(10.0)],
    ];
    Scenario::with_demand("short_steps", 0.3, Profile::Steps { points }, setup.mu0)
}

#[test]
fn bag_round_trips_and_compares_with_the_model() {
    let setup = Setup::default();
    let sc = short_steps(&setup);
    let dir = crate::common::tmp("roundtrip");
    let w = crate::common::write_split_bag(
        &dir,
        &setup,
        &sc,
        &["/car1/bogie1/disc1", "/car1/bogie1/disc2"],
        true,
    );

    // Default: the first unit in sorted order; `namespace` spellings normalise.
    let run = RecordedRun::from_bag(&dir, None).unwrap();
    assert_eq!(run.namespace, "/car1/bogie1/disc1");
    let again = RecordedRun::from_bag(&dir, Some("car1/bogie1/disc2/")).unwrap();
    assert_eq!(again.namespace, "/car1/bogie1/disc2");
    // The .mcap file alone works too.
    let file = dir.join(format!(
        "{}_0.mcap",
        dir.file_name().unwrap().to_string_lossy()
    ));
    assert_eq!(RecordedRun::from_bag(&file, None).unwrap().t, run.t);

    // Duplicated samples collapse: one sample per period, values as written.
    assert_eq!(run.demand_source, DemandSource::ForceDemand);
    assert_eq!(run.len(), w.t.len());
    assert_eq!(run.start_stamp_ns, 0);
    for i in 0..run.len() {
        assert!((run.t[i] - w.t[i]).abs() < 1e-12);
        assert_eq!(run.demand[i], w.demand[i]);
        assert_eq!(run.supporting_force[i], w.supporting_force[i]);
        assert_eq!(run.pressure[i], w.pressure[i]);
        assert_eq!(run.spool_position[i], w.spool_position[i]);
    }

    // The split loop (what the nodes run) against the coupled model of the same scenario:
    // the zero-order hold adds about one exchange period (50 us) of feedback delay, so the
    // step metrics agree closely and the F_S traces differ only during the transients.
    let a = analyze(&run, &setup).unwrap();
    assert_eq!(a.steps.len(), 2, "{:#?}", a.steps);
    let (c, model) = compare_with_model(&run, &sc, &setup, &AnalysisOptions::default()).unwrap();
    assert_eq!(c.model.steps.len(), 2);
    assert!(c.max_abs_demand_difference == 0.0, "{c:?}");
    // The split loop records periods 0..n-1, the model 0..=n.
    assert!(c.time_offset == 0.0 && c.compared_span.start == 0.0);
    assert!((c.compared_span.end - run.t[run.len() - 1]).abs() < 1e-12);
    assert_eq!(model.len(), run.len() + 1);
    for (r, m) in a.steps.iter().zip(&c.model.steps) {
        let (r, m) = (&r.metrics, &m.metrics);
        // Measured: rise 11.85 vs 11.80 ms, the rest equal to the sample.
        assert!((r.rise_ms - m.rise_ms).abs() <= 0.15, "{r:?} {m:?}");
        assert!(
            (r.overshoot_pct - m.overshoot_pct).abs() < 0.05,
            "{r:?} {m:?}"
        );
        assert!((r.settling_ms - m.settling_ms).abs() <= 0.5, "{r:?} {m:?}");
        assert!(
            (r.ss_error_pct - m.ss_error_pct).abs() < 1e-4,
            "{r:?} {m:?}"
        );
    }
    // A signal delayed by one period differs from itself by at most its steepest change
    // over a period; the hold is not a pure delay, so allow twice that. The steepest change
    // is at pad contact in the step from released, where the difference peaks too.
    let steepest = model
        .supporting_force
        .windows(2)
        .map(|w| (w[1] - w[0]).abs())
        .fold(0.0, f64::max);
    println!(
        "max |dF_S| {} N at {} s, rms {} N; steepest model change per period {} N",
        c.max_abs_fs_difference, c.max_abs_fs_difference_time, c.rms_fs_difference, steepest
    );
    assert!(
        c.max_abs_fs_difference > 0.0 && c.max_abs_fs_difference < 2.0 * steepest,
        "{c:?}"
    );
    assert!(
        (0.01..0.05).contains(&c.max_abs_fs_difference_time),
        "{c:?}"
    );
    // Settled, both sit at the same steady state.
    let last = run.len() - 1;
    assert!((run.supporting_force[last] - model.supporting_force[last]).abs() < 0.01);
}

#[test]
fn without_force_demand_the_set_force_stands_in() {
    let setup = Setup::default();
    let sc = short_steps(&setup);
    let dir = crate::common::tmp("setforce");
    let w = crate::common::write_split_bag(&dir, &setup, &sc, &["/brake"], false);
    let run = RecordedRun::from_bag(&dir, Some("/brake")).unwrap();
    assert_eq!(run.demand_source, DemandSource::ValveCommandSetForce);
    // set_force carries the pilot's release-bias compensation (10 N by default) ...
    let bias = setup.controller.spool.release_bias_force;
    let i = run.t.partition_point(|&t| t < 0.1);
    assert!((run.demand[i] - (w.demand[i] + bias)).abs() < 1e-9);
    // ... which the analysis takes out again, so the steps are those of F_S,set.
    let a = analyze(&run, &setup).unwrap();
    assert_eq!(a.steps.len(), 2);
    assert!(
        (a.steps[0].to - setup.demand_for_bar(50.0)).abs() < 1e-9,
        "{:?}",
        a.steps[0]
    );
    assert!((a.steps[1].to - setup.demand_for_bar(10.0)).abs() < 1e-9);
}

#[test]
fn wrong_namespace_names_the_units_there() {
    let setup = Setup::default();
    let dir = crate::common::tmp("namespace");
    crate::common::write_split_bag(&dir, &setup, &short_steps(&setup), &["/brake"], true);
    let e = RecordedRun::from_bag(&dir, Some("/car9")).unwrap_err();
    assert!(matches!(e, RecordedError::UnknownNamespace { .. }), "{e:?}");
    let msg = e.to_string();
    assert!(msg.contains("/car9") && msg.contains("/brake"), "{msg}");
}
