//! Parameter values that would break the loop end the controller at start-up with an exit
//! code and a message naming the parameter, from `-p` and from a `--params-file` alike
//! (the admission check of `brake_controller::admission` runs in the config's validate).

use brake_test_kit::netns::rerun_test_in_netns;
use brake_test_kit::nodes::exit_code_and_stderr;

/// Runs the controller binary with `args`; returns (exit code, stderr).
fn run(args: &[&str]) -> (i32, String) {
    exit_code_and_stderr(env!("CARGO_BIN_EXE_brake_controller"), args)
}

#[test]
fn unstable_spool_values_end_the_controller_naming_the_parameter() {
    if !rerun_test_in_netns(
        module_path!(),
        "unstable_spool_values_end_the_controller_naming_the_parameter",
    ) {
        return;
    }
    let cases = [
        (
            "spool.moving_mass",
            "1e-3",
            "outside RK4's stability region",
        ),
        (
            "spool.spring_stiffness",
            "1e12",
            "outside RK4's stability region",
        ),
        (
            "spool.max_set_pressure",
            "1e30",
            "the nominal plant can produce at all",
        ),
        ("spool.damping", "0.0", "the closed loop is unstable"),
    ];
    let dir = brake_test_kit::nodes::scratch("bad_params");
    for (name, value, reason) in cases {
        let (code, err) = run(&["--ros-args", "-p", &format!("{name}:={value}")]);
        assert_ne!(code, 0, "-p {name}:={value}\n{err}");
        assert!(
            err.contains(name) && err.contains(reason),
            "-p {name}:={value}\n{err}"
        );

        let (group, field) = name.split_once('.').unwrap();
        let file = dir.join(format!("{field}.yaml"));
        std::fs::write(
            &file,
            format!("/**:\n  ros__parameters:\n    {group}:\n      {field}: {value}\n"),
        )
        .unwrap();
        let (code, err) = run(&["--ros-args", "--params-file", file.to_str().unwrap()]);
        assert_ne!(code, 0, "--params-file {name}: {value}\n{err}");
        assert!(
            err.contains(name) && err.contains(reason),
            "--params-file {name}: {value}\n{err}"
        );
    }
}
