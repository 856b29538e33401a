//! The model is put on the recording's time base by the first change of the demand: a
//! recording that starts late (recorder started after the nodes, or a real-time run whose
//! stamps start at an arbitrary time) still lines up with the scenario, step for step.

use brake_analysis::experiments::Setup;
use brake_analysis::recorded::{analyze, compare_with_model, AnalysisOptions, RecordedRun};

#[test]
fn late_start_is_aligned_by_the_first_demand_change() {
    let setup = Setup::default();
    let sc = crate::common::scenario("paper_steps.yaml");
    let full = crate::common::model_run(&setup, &sc, setup.plant.integration.step);
    // Drop the first 20 ms and restart the clock, as `from_bag` does for a bag whose first
    // brake_state sample is stamped 20 ms into the scenario.
    let k = full.t.partition_point(|&t| t < 0.02);
    let late = RecordedRun {
        start_stamp_ns: 1_797_000_000_020_000_000,
        t: full.t[k..].iter().map(|t| t - full.t[k]).collect(),
        demand: full.demand[k..].to_vec(),
        supporting_force: full.supporting_force[k..].to_vec(),
        pressure: full.pressure[k..].to_vec(),
        friction_coefficient: full.friction_coefficient[k..].to_vec(),
        brake_torque: full.brake_torque[k..].to_vec(),
        spool_position: full.spool_position[k..].to_vec(),
        ..full.clone()
    };
    let a = analyze(&late, &setup).unwrap();
    let (c, model) = compare_with_model(&late, &sc, &setup, &AnalysisOptions::default()).unwrap();
    // The first step (to 10 bar at 0.05 s) is at 0.03 s in the recording.
    assert!((c.time_offset + 0.02).abs() < 1e-9, "{}", c.time_offset);
    assert!((model.t[0] + 0.02).abs() < 1e-9);
    // It is the same model run, so once aligned nothing differs: not the demand, and F_S
    // only by the rounding of the shifted time axis.
    assert_eq!(c.max_abs_demand_difference, 0.0, "{c:?}");
    assert!(c.max_abs_fs_difference < 1e-6, "{c:?}");
    assert!(
        c.compared_span.start == 0.0
            && (c.compared_span.end - late.t[late.len() - 1]).abs() < 1e-12
    );
    assert_eq!(a.steps.len(), 8);
    for (r, m) in a.steps.iter().zip(&c.model.steps) {
        assert!((r.time - m.time).abs() < 1e-9, "{r:?} {m:?}");
        assert!((r.metrics.rise_ms - m.metrics.rise_ms).abs() < 1e-6);
        assert!((r.metrics.settling_ms - m.metrics.settling_ms).abs() < 1e-6);
    }
}

#[test]
fn without_alignment_the_demand_difference_gives_it_away() {
    // A recording of another scenario: the first step at the same time (so no shift), the
    // later ones 0.1 s late. The demand difference, a whole step, shows it; the report
    // warns on it.
    let setup = Setup::default();
    let sc = crate::common::scenario("paper_steps.yaml");
    let mut other = sc.clone();
    if let brake_plant_sim::disturbance::Profile::Steps { points } = &mut other.demand {
        for p in points.iter_mut().skip(2) {
            p[0] += 0.1;
        }
    }
    let run = crate::common::model_run(&setup, &other, 1e-3);
    let (c, _) = compare_with_model(&run, &sc, &setup, &AnalysisOptions::default()).unwrap();
    assert_eq!(c.time_offset, 0.0);
    assert!(c.max_abs_demand_difference > 1000.0, "{c:?}");
}

#[test]
fn a_recording_that_lost_its_tail_says_by_how_much() {
    // The whole run reaches the scenario's end; one cut at 1.5 s (a
    // bag whose last samples never arrived) ends at least 0.5 s early, and the report
    // says so.
    let setup = Setup::default();
    let sc = crate::common::scenario("paper_steps.yaml");
    let full = crate::common::model_run(&setup, &sc, 1e-3);
    let (c, _) = compare_with_model(&full, &sc, &setup, &AnalysisOptions::default()).unwrap();
    assert_eq!(c.recording_ends_early_by, 0.0, "{c:?}");
    let k = full.t.partition_point(|&t| t <= 1.5);
    let short = RecordedRun {
        t: full.t[..k].to_vec(),
        demand: full.demand[..k].to_vec(),
        supporting_force: full.supporting_force[..k].to_vec(),
        pressure: full.pressure[..k].to_vec(),
        friction_coefficient: full.friction_coefficient[..k].to_vec(),
        brake_torque: full.brake_torque[..k].to_vec(),
        spool_position: full.spool_position[..k].to_vec(),
        ..full.clone()
    };
    let (c, model) = compare_with_model(&short, &sc, &setup, &AnalysisOptions::default()).unwrap();
    let expected = sc.duration - short.t[k - 1];
    assert!(
        (c.recording_ends_early_by - expected).abs() < 1e-12 && expected >= 0.5 - 2e-3,
        "{} vs {expected}",
        c.recording_ends_early_by
    );
    let dir = brake_test_kit::nodes::scratch("tail_report");
    let report = brake_analysis::recorded::BagReport {
        source: "run/bag".into(),
        recorded: analyze(&short, &setup).unwrap(),
        model: Some(c),
        setup: setup.clone(),
    };
    brake_analysis::recorded::write_report(dir.path(), &report, &short, Some(&model)).unwrap();
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(md.contains("shorter than the scenario"), "{md}");
}
