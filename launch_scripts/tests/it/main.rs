//! Launcher tests: one module per behaviour, linked into one test binary so the suite
//! links once per package.

#[allow(dead_code)]
mod common;
mod help_and_version_touch_nothing;
mod launch_files_are_valid;
mod launch_no_record;
mod launch_run_dir;
mod launch_stops_all_when_a_node_fails;
mod launch_stops_on_sigint;
mod launch_two_units;
