//! With `ModelKind::Split` the comparison model is the loop split as the lockstep nodes run
//! it, so a recording of the node suite must match it sample for sample: any difference is
//! a fault of the recording (lost or reordered samples, wrong stamps), not of the model.

use brake_analysis::experiments::Setup;
use brake_analysis::recorded::{compare_with_model, AnalysisOptions, ModelKind, RecordedRun};

#[test]
fn split_loop_bag_equals_the_split_model_and_not_the_coupled_one() {
    let setup = Setup::default();
    let sc = crate::common::scenario("paper_steps.yaml");
    let dir = crate::common::tmp("split_model");
    crate::common::write_split_bag(&dir, &setup, &sc, &["/brake"], true);
    let run = RecordedRun::from_bag(&dir, None).unwrap();
    let split = AnalysisOptions {
        model: ModelKind::Split,
        ..AnalysisOptions::default()
    };
    let (c, _) = compare_with_model(&run, &sc, &setup, &split).unwrap();
    assert_eq!(c.kind, ModelKind::Split);
    // CDR carries f64 exactly; only the time axes differ, by rounding (k 50000 ns 1e-9 on
    // the bag's side, k dt on the model's: ~1e-16 s), which the interpolation turns into
    // ~1e-16 s times the steepest F_S slope (~1e6 N/s) at most, i.e. ~1e-10 N.
    assert!(c.max_abs_fs_difference < 1e-9, "{c:?}");
    assert_eq!(c.max_abs_demand_difference, 0.0, "{c:?}");
    // The coupled model differs by the hold, at the steepest part of the steps (tens of N).
    let (coupled, _) = compare_with_model(&run, &sc, &setup, &AnalysisOptions::default()).unwrap();
    assert!(coupled.max_abs_fs_difference > 1.0, "{coupled:?}");
}
