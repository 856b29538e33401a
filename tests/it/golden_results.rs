//! Change detector: the reproduction's numbers match the committed golden file
//! `golden/paper_results.json` (regenerate with `scripts/regenerate_golden.sh` after a
//! deliberate model change). The golden file is the code's own output, so it proves nothing
//! about the physics; the physics is checked by the behaviour tests (for the step dynamics:
//! `step_response_physics.rs`). The tolerance sits above numerical noise (see `tolerance`).

use brake_analysis::paper::compute;
use brake_system_tests::setup;
use serde_json::Value;

/// What counts as a change. Rise and settling times come from threshold crossings on the
/// 50 us sample grid: a last-bit libm difference can move a crossing by one sample, so
/// they may move by two samples (0.1 ms). Everything else is a continuous function of the
/// parameters: 1e-6 relative is a million times the f64 rounding of these computations yet
/// far below any deliberate model change (which moves results by 1e-3 or more).
fn tolerance(path: &str, a: f64, b: f64) -> f64 {
    if path.ends_with(".rise_ms") || path.ends_with(".settling_ms") {
        0.1
    } else {
        1e-6 * a.abs().max(b.abs()) + 1e-12
    }
}

fn compare(path: &str, golden: &Value, fresh: &Value, mismatches: &mut Vec<String>) {
    match (golden, fresh) {
        (Value::Number(a), Value::Number(b)) => {
            let (a, b) = (a.as_f64().unwrap(), b.as_f64().unwrap());
            if (a - b).abs() > tolerance(path, a, b) {
                mismatches.push(format!("{path}: golden {a}, now {b}"));
            }
        }
        (Value::Array(a), Value::Array(b)) if a.len() == b.len() => {
            for (i, (x, y)) in a.iter().zip(b).enumerate() {
                compare(&format!("{path}[{i}]"), x, y, mismatches);
            }
        }
        (Value::Object(a), Value::Object(b)) if a.len() == b.len() => {
            for (k, x) in a {
                match b.get(k) {
                    Some(y) => compare(&format!("{path}.{k}"), x, y, mismatches),
                    None => mismatches.push(format!("{path}.{k}: missing now")),
                }
            }
        }
        (a, b) if a == b => {}
        (a, b) => mismatches.push(format!("{path}: golden {a}, now {b}")),
    }
}

#[test]
fn reproduction_matches_the_golden_results() {
    let golden: Value = serde_json::from_str(include_str!("../golden/paper_results.json")).unwrap();
    let (results, _) = compute(&setup(), |_| {}, || {}).unwrap();
    let fresh = serde_json::to_value(&results).unwrap();
    let mut mismatches = Vec::new();
    compare("results", &golden, &fresh, &mut mismatches);
    assert!(
        mismatches.is_empty(),
        "{} values moved (run scripts/regenerate_golden.sh if intended):\n{}",
        mismatches.len(),
        mismatches.join("\n")
    );
}
