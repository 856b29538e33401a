//! `brake_analysis paper --out DIR` writes every promised artefact, and the command line
//! answers bad input with a message and a non-zero exit code, never a panic.

use std::path::Path;
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_brake_analysis"))
}

/// A path `name` that does not exist yet in a temporary directory removed on drop.
fn tmp(name: &str) -> (tempfile::TempDir, std::path::PathBuf) {
    let root = tempfile::tempdir().unwrap();
    let path = root.path().join(name);
    (root, path)
}

#[test]
fn paper_writes_figures_csv_report_and_results() {
    let (_tmp, out) = tmp("paper");
    let st = bin().args(["paper", "--out"]).arg(&out).status().unwrap();
    assert!(st.success());
    for f in [
        "fig04_alpha.png",
        "fig05b_test_rig.png",
        "fig09a_steps.png",
        "fig09b_mu_ramp.png",
        "fig10_bode.png",
        "fig10_bode_amplitude.png",
    ] {
        let bytes = std::fs::read(out.join(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{f} is not a PNG");
        assert!(bytes.len() > 20_000, "{f} is suspiciously small");
    }
    let results: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    for key in [
        "pct_dy_minus_12mm",
        "pct_dy_plus_20mm",
        "pct_dx_minus_10mm",
        "pct_dx_plus_10mm",
    ] {
        assert!(results["alpha"][key].is_f64(), "alpha.{key}");
    }
    let row_keys: &[(&str, &[&str])] = &[
        (
            "steps",
            &[
                "from_bar",
                "to_bar",
                "rise_ms",
                "overshoot_pct",
                "settling_ms",
                "ss_error_pct",
            ],
        ),
        (
            "mu_ramp",
            &["p_set_bar", "closed_loop_max_dev_pct", "open_loop_dev_pct"],
        ),
        ("bode", &["p_set_bar", "peak_hz", "peak_db", "bandwidth_hz"]),
        (
            "linear",
            &[
                "p_set_bar",
                "a3",
                "a2",
                "a1",
                "a0",
                "stable",
                "delay_margin_ms",
            ],
        ),
    ];
    for (list, keys) in row_keys {
        let rows = results[list]
            .as_array()
            .unwrap_or_else(|| panic!("{list} missing"));
        assert!(!rows.is_empty(), "{list} empty");
        for k in *keys {
            assert!(!rows[0][k].is_null(), "{list}[0].{k} missing");
        }
    }
    assert_eq!(results["steps"].as_array().unwrap().len(), 8);
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("![bode](fig10_bode.png)") && report.contains("delay margin"));
    let csv = std::fs::read_to_string(out.join("csv/fig09a_steps.csv")).unwrap();
    assert!(csv.starts_with("time_s,demand_n,pressure_pa"));
    assert!(
        csv.lines().count() > 40_000,
        "steps CSV holds every 50 us sample"
    );
}

fn fails_with(args: &[&str], expect: &str) {
    let o = bin().args(args).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{args:?} succeeded");
    assert_ne!(o.status.code(), Some(101), "{args:?} panicked: {err}");
    assert!(
        err.contains(expect),
        "{args:?}: stderr lacks `{expect}`: {err}"
    );
}

#[test]
fn bad_command_lines_fail_cleanly() {
    let fixtures = concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/fixtures/invalid");
    fails_with(&["paper"], "--out");
    fails_with(&["linear", "--p-set-bar", "fifty"], "fifty");
    fails_with(&["linear", "--p-set-bar", "NaN"], "--p-set-bar");
    fails_with(&["linear", "--p-set-bar", "50", "--mu", "1.5"], "--mu");
    fails_with(
        &[
            "linear",
            "--p-set-bar",
            "50",
            "--plant-params",
            "/nonexistent/params.yaml",
        ],
        "/nonexistent/params.yaml",
    );
    let bad = format!("{fixtures}/plant_zero_mass.yaml");
    fails_with(
        &["linear", "--p-set-bar", "50", "--plant-params", &bad],
        "caliper.piston_mass",
    );
    let bad = format!("{fixtures}/scenario_mu_above_one.yaml");
    fails_with(
        &["simulate", "--scenario", &bad, "--out", "/tmp/unused.csv"],
        "friction",
    );
    // Values inside each field's range whose product would allocate 1e10 samples: refused
    // before any allocation, with the count named (this used to abort with rc 134).
    let (_huge, huge) = tmp("huge.yaml");
    std::fs::write(
        &huge,
        "name: huge\nduration: 1000.0\nrecord_period: 1.0e-7\n\
         demand: {constant: {value: 1000.0}}\nfriction: {constant: {value: 0.38}}\n",
    )
    .unwrap();
    let (_csv_dir, csv) = tmp("huge.csv");
    fails_with(
        &[
            "simulate",
            "--scenario",
            huge.to_str().unwrap(),
            "--out",
            csv.to_str().unwrap(),
        ],
        "1.000e10 recorded samples",
    );
    assert!(!csv.exists(), "a refused scenario wrote {}", csv.display());
    let (_tmp, out) = tmp("unwritable");
    std::fs::write(&out, "a file, not a directory").unwrap();
    let o = out.join("sub");
    fails_with(
        &["paper", "--out", o.to_str().unwrap()],
        &out.display().to_string(),
    );
    assert!(Path::new(fixtures).exists());
}

#[test]
fn simulate_writes_the_scenario_trace() {
    let scenario = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../launch_scripts/scenarios/mu_ramp_50bar.yaml"
    );
    let (_tmp, out) = tmp("sim.csv");
    let o = bin()
        .args(["simulate", "--scenario", scenario, "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(&out).unwrap();
    let last: Vec<f64> = csv
        .lines()
        .last()
        .unwrap()
        .split(',')
        .map(|v| v.parse().unwrap())
        .collect();
    // F_S held at 50 bar demand (1570.8 N) at the end of the ramp, mu 0.28.
    assert!(
        (last[5] - 1570.8).abs() < 0.02 * 1570.8,
        "final F_S {}",
        last[5]
    );
    assert!((last[7] - 0.28).abs() < 1e-9, "final mu {}", last[7]);
}
