//! Plant node tests: one module per behaviour, linked into one test binary so the suite
//! links once per package.

mod across_hosts;
mod bad_inputs;
#[allow(dead_code)]
mod common;
mod ingress_rig;
mod lockstep_controller_restart;
mod lockstep_matches_in_process;
mod lockstep_plant_restart;
mod lockstep_repeats_the_tick;
mod lockstep_rig;
mod lockstep_stall_is_reported;
mod lost_last_sample;
mod network_delay;
mod network_faults;
mod params_file_bounds;
mod rclpy_faults;
mod rclpy_train;
mod realtime_closed_share;
mod realtime_controller_restart;
mod realtime_disturbance_loss;
mod realtime_feedback_delayed;
mod realtime_network_delay;
mod realtime_plant_loss;
mod realtime_plant_stopped;
mod realtime_rig;
mod realtime_step_response;
mod rejection_flood;
mod second_writer;
mod sim_time;
mod stop_and_continue;
mod unit_container;
mod unit_container_mu_ramp;
mod unit_lockstep_over_dds;
mod unit_matches_in_process;
mod unit_realtime_step;
mod wall_stamped_demand;
mod wrong_type;
