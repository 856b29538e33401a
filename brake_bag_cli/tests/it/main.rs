//! brake_bag command tests: one module per behaviour, linked into one test binary so the suite
//! links once per package.

mod bad_bags_give_clear_errors;
#[allow(dead_code)]
mod common;
mod controller_against_recorded_plant;
mod play_selection_and_pace;
mod play_truncated_bag;
mod record_replay_record;
mod regress_reproduces_a_recorded_run;
