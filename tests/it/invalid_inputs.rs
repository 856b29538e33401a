//! Bad parameter and scenario files give an error that names the offending field, never a
//! panic and never a silent clamp. Each file in `fixtures/invalid/` starts with
//! `# expect: <text>`; its prefix says what it is (`plant_`, `controller_`, `scenario_`).
//! Bad values at run time (mu leaving [0, 1]) stop the run with the time and the value.

use brake_controller::closed_loop::{run_scenario, SimError};
use brake_controller::valve::ControlMode;
use brake_controller::ControllerParams;
use brake_params::load_ros_parameters;
use brake_plant_sim::disturbance::Profile;
use brake_plant_sim::scenario::Scenario;
use brake_plant_sim::PlantParams;
use brake_system_tests::setup;
use std::path::Path;

fn load(name: &str, text: &str) -> Result<(), String> {
    let r = if name.starts_with("plant_") {
        load_ros_parameters::<PlantParams>(text, "brake_plant_sim", name).map(|_| ())
    } else if name.starts_with("controller_") {
        load_ros_parameters::<ControllerParams>(text, "brake_controller", name).map(|_| ())
    } else if name.starts_with("scenario_") {
        Scenario::from_yaml(text, name).map(|_| ())
    } else {
        panic!("fixture {name} has no known prefix");
    };
    r.map_err(|e| e.to_string())
}

#[test]
fn every_invalid_fixture_is_rejected_with_its_field_named() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/invalid");
    let mut count = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().to_string();
        let text = std::fs::read_to_string(&path).unwrap();
        let expect = text
            .lines()
            .next()
            .and_then(|l| l.strip_prefix("# expect: "))
            .unwrap_or_else(|| panic!("{name}: no expect line"));
        match load(&name, &text) {
            Ok(()) => panic!("{name} was accepted"),
            Err(msg) => {
                assert!(
                    msg.contains(expect),
                    "{name}: error does not name `{expect}`: {msg}"
                );
                assert!(
                    msg.contains(&name),
                    "{name}: error does not name the file: {msg}"
                );
            }
        }
        count += 1;
    }
    assert!(count >= 20, "only {count} fixtures");
}

#[test]
fn valid_values_next_to_invalid_ones_still_load() {
    let ok = "brake_plant_sim:\n  ros__parameters:\n    hydraulics: {supply_pressure: 1.2e7}\n";
    let p: PlantParams = load_ros_parameters(ok, "brake_plant_sim", "inline").unwrap();
    assert_eq!(p.hydraulics.supply_pressure, 1.2e7);
    // Everything not given keeps its default.
    assert_eq!(p.caliper, PlantParams::default().caliper);
    // Namespaced and wildcard node keys are found too.
    let ns = "/car1/bogie1/brake_plant_sim:\n  ros__parameters: {}\n";
    load_ros_parameters::<PlantParams>(ns, "brake_plant_sim", "inline").unwrap();
    let wild = "/**:\n  ros__parameters: {}\n";
    load_ros_parameters::<PlantParams>(wild, "brake_plant_sim", "inline").unwrap();
}

#[test]
fn friction_leaving_its_range_at_run_time_stops_with_time_and_value() {
    let s = setup();
    let mut sc = Scenario::with_demand("hot", 2.0, Profile::Constant { value: 1000.0 }, 0.38);
    // Valid on load (no static bound), but mu = 0.38 - 0.5 t turns negative at 0.76 s.
    sc.friction = Profile::Sum(vec![
        Profile::Constant { value: 0.38 },
        Profile::SpeedTemperature {
            base: 0.0,
            speed_coefficient: 0.0,
            reference_speed: 0.0,
            temperature_coefficient: 0.0,
            reference_temperature: 293.15,
        },
        Profile::Ramp {
            start_time: 0.0,
            duration: 2.0,
            from: 0.0,
            to: -1.0,
        },
    ]);
    let mut lp = s.build(ControlMode::Hydromechanical).unwrap();
    let start = lp.initial_state();
    match run_scenario(&mut lp, &sc, start) {
        Err(SimError::FrictionOutOfRange { time, value }) => {
            assert!(
                (time - 0.76).abs() < 1e-3 && value < 0.0,
                "t {time} mu {value}"
            );
        }
        other => panic!("expected FrictionOutOfRange, got {:?}", other.map(|_| ())),
    }
}

#[test]
fn demands_beyond_the_pilot_stage_are_rejected() {
    let s = setup();
    let sc = Scenario::with_demand("huge", 0.1, Profile::Constant { value: 1e5 }, 0.38);
    let mut lp = s.build(ControlMode::Hydromechanical).unwrap();
    let start = lp.initial_state();
    let e = run_scenario(&mut lp, &sc, start)
        .map(|_| ())
        .unwrap_err()
        .to_string();
    assert!(e.contains("100000") && e.contains("exceeds"), "{e}");
}
