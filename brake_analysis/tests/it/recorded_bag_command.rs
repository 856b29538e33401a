//! `brake_analysis bag BAG --out DIR --scenario YAML` on a recorded sweep writes the report,
//! `analysis.json` and the figures, recorded next to the model; bad input gives a message
//! and a non-zero exit code, never a panic.

use brake_analysis::experiments::Setup;
use std::path::Path;
use std::process::{Command, Output};

fn bag_cmd(args: &[&std::ffi::OsStr]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_brake_analysis"))
        .arg("bag")
        .args(args)
        .output()
        .unwrap()
}

fn scenario_path(file: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../launch_scripts/scenarios")
        .join(file)
}

#[test]
fn sweep_bag_report_has_recorded_and_model_columns() {
    let setup = Setup::default();
    let sc = crate::common::scenario("sweep_50bar.yaml");
    let bag = crate::common::tmp("cmd_sweep_bag");
    crate::common::write_split_bag(&bag, &setup, &sc, &["/brake"], true);
    let out = crate::common::tmp("cmd_sweep_out");
    let yaml = scenario_path("sweep_50bar.yaml");
    let o = bag_cmd(&[
        bag.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--scenario".as_ref(),
        yaml.as_os_str(),
    ]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(stdout.contains("16 sine segments"), "{stdout}");
    for f in ["response.png", "error.png", "bode.png"] {
        let bytes = std::fs::read(out.join(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{f}");
    }
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("analysis.json")).unwrap()).unwrap();
    // analysis.json reads back into the report types.
    let back: brake_analysis::recorded::BagReport =
        serde_json::from_str(&std::fs::read_to_string(out.join("analysis.json")).unwrap()).unwrap();
    assert_eq!(back.recorded.sweeps.len(), 1);
    assert!(back.model.is_some());
    let rec = &j["recorded"]["sweeps"][0];
    let model = &j["model"]["model"]["sweeps"][0];
    assert_eq!(rec["points"].as_array().unwrap().len(), 16);
    assert_eq!(model["points"].as_array().unwrap().len(), 16);
    // The nodes' split loop applies the spool position the controller reached at t_k+1 to
    // the plant over the whole period [t_k, t_k+1]: half a period (25 us) earlier than the
    // coupled model, while the held F_S costs nothing extra at these frequencies. The
    // recording therefore leads the model by 360 f dt / 2 degrees at equal gain (measured:
    // 0.045 deg at 5 Hz ... 2.25 deg at 250 Hz, gains within 0.003 dB).
    let dt = setup.plant.integration.step;
    for (r, m) in rec["points"]
        .as_array()
        .unwrap()
        .iter()
        .zip(model["points"].as_array().unwrap())
    {
        let f = r["frequency_hz"].as_f64().unwrap();
        let lead = r["phase_deg"].as_f64().unwrap() - m["phase_deg"].as_f64().unwrap();
        let expected = 360.0 * f * dt / 2.0;
        assert!(
            (lead - expected).abs() < 0.05 * expected,
            "{f} Hz: lead {lead} deg vs {expected}"
        );
        let dg = r["gain_db"].as_f64().unwrap() - m["gain_db"].as_f64().unwrap();
        assert!(dg.abs() < 0.01, "{f} Hz: {dg} dB");
    }
    for key in ["peak_hz", "bandwidth_hz"] {
        let (a, b) = (rec[key].as_f64().unwrap(), model[key].as_f64().unwrap());
        assert!((a / b - 1.0).abs() < 1e-3, "{key}: {a} vs {b}");
    }
    assert!((rec["peak_db"].as_f64().unwrap() - model["peak_db"].as_f64().unwrap()).abs() < 0.01);
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    for s in [
        "## Step responses",
        "## Error response in steady periods",
        "## Frequency response",
        "| recorded |",
        "| model |",
        "gain, model [dB]",
        "![bode](bode.png)",
    ] {
        assert!(md.contains(s), "report.md lacks {s}:\n{md}");
    }
    assert!(!md.contains("Warning"), "{md}");
}

fn assert_clean_failure(o: &Output, expect: &str) {
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "succeeded: {stderr}");
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(
        stderr.contains("error:") && stderr.contains(expect),
        "{stderr}"
    );
}

#[test]
fn bad_input_exits_with_a_message() {
    let out = crate::common::tmp("cmd_bad_out");
    let missing = crate::common::tmp("cmd_missing_bag");
    assert_clean_failure(
        &bag_cmd(&[missing.as_os_str(), "--out".as_ref(), out.as_os_str()]),
        &missing.display().to_string(),
    );
    let junk = crate::common::tmp("cmd_junk.mcap");
    std::fs::write(&junk, vec![0u8; 4096]).unwrap();
    assert_clean_failure(
        &bag_cmd(&[junk.as_os_str(), "--out".as_ref(), out.as_os_str()]),
        "not an MCAP file",
    );

    let setup = Setup::default();
    let sc = crate::common::scenario("mu_ramp_50bar.yaml");
    let mut short = sc.clone();
    short.duration = 0.05;
    let bag = crate::common::tmp("cmd_ns_bag");
    crate::common::write_split_bag(&bag, &setup, &short, &["/brake"], true);
    assert_clean_failure(
        &bag_cmd(&[
            bag.as_os_str(),
            "--out".as_ref(),
            out.as_os_str(),
            "--namespace".as_ref(),
            "/car1/bogie1/disc1".as_ref(),
        ]),
        "namespaces with `brake_state`: /brake",
    );
    let bad_yaml = crate::common::tmp("cmd_bad.yaml");
    std::fs::write(&bad_yaml, "name: x\nduration: -1\n").unwrap();
    assert_clean_failure(
        &bag_cmd(&[
            bag.as_os_str(),
            "--out".as_ref(),
            out.as_os_str(),
            "--scenario".as_ref(),
            bad_yaml.as_os_str(),
        ]),
        "cmd_bad.yaml",
    );
    assert_clean_failure(
        &bag_cmd(&[
            bag.as_os_str(),
            "--out".as_ref(),
            out.as_os_str(),
            "--demand-tolerance=-1".as_ref(),
        ]),
        "--demand-tolerance",
    );
    assert!(!out.exists(), "a failed run must not leave a report");
}
