//! The whole loop's behaviours: the paper's claims as physical assertions, one module per
//! behaviour, linked into one test binary.

mod alpha_linearity;
mod delay_margin_map;
mod golden_results;
mod invalid_inputs;
mod linear_model_agreement;
mod mu_ramp_compensation;
mod resonance_moves_with_set_pressure;
mod rk4_step_convergence;
mod routh_hurwitz_agrees_with_simulation;
mod run_determinism;
mod shipped_config_files;
mod spool_mass_and_mu_margins;
mod standstill_holding;
mod steady_state_tracking;
mod step_response_physics;
mod steps_start_released;
mod stopping_over_pad_mu;
mod test_rig_ratios;
mod travel_direction_symmetry;
