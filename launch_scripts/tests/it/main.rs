//! Launcher tests: one module per behaviour, linked into one test binary so the suite
//! links once per package.

#[allow(dead_code)]
mod common;
mod launch_files_are_valid;
mod launch_no_record;
mod launch_run_dir;
mod launch_secure;
mod launch_secure_attacks;
mod launch_stops_all_when_a_node_fails;
mod launch_stops_on_sigint;
mod launch_train;
mod launch_two_units;
mod usage_errors;
