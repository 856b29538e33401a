//! The parameter and scenario files shipped in `launch_scripts/` load, and the default
//! parameter files state exactly the built-in defaults (so the two cannot drift apart).

use brake_controller::ControllerParams;
use brake_params::load_ros_parameters;
use brake_plant_sim::scenario::Scenario;
use brake_plant_sim::PlantParams;
use std::path::Path;

fn root() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../launch_scripts"))
}

#[test]
fn default_parameter_files_equal_the_built_in_defaults() {
    let text = std::fs::read_to_string(root().join("params/brake_plant_sim.yaml")).unwrap();
    let p: PlantParams =
        load_ros_parameters(&text, "brake_plant_sim", "brake_plant_sim.yaml").unwrap();
    assert_eq!(p, PlantParams::default());
    let text = std::fs::read_to_string(root().join("params/brake_controller.yaml")).unwrap();
    let c: ControllerParams =
        load_ros_parameters(&text, "brake_controller", "brake_controller.yaml").unwrap();
    assert_eq!(c.spool, ControllerParams::default().spool);
    assert_eq!(c.mode, ControllerParams::default().mode);
}

#[test]
fn every_shipped_scenario_loads() {
    let mut n = 0;
    for entry in std::fs::read_dir(root().join("scenarios")).unwrap() {
        let path = entry.unwrap().path();
        let text = std::fs::read_to_string(&path).unwrap();
        Scenario::from_yaml(&text, &path.display().to_string()).unwrap_or_else(|e| panic!("{e}"));
        n += 1;
    }
    assert!(n >= 3, "only {n} scenarios");
}
