//! Recorder tests: one module per behaviour, linked into one test binary so the suite
//! links once per package.

mod clean_stop_drops_nothing;
#[allow(dead_code)]
mod common;
mod dead_reader_in_lockstep;
mod full_disk_stops_recording;
mod late_recorder_sees_step_zero;
mod pause_by_param_set;
mod record_lockstep_run;
mod recorder_restarted_mid_run;
mod selected_units_lz4_split_bag;
mod sigkill_then_recover;
mod sim_time_stamps_from_clock;
mod unwritable_output_stops_with_error;
mod use_sim_time_over_dds;
