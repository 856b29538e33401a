//! `brake_unit`: a composed brake unit, plant and hydromechanical valve in one node (see
//! `unit` and `plant_shell`).

fn main() -> std::process::ExitCode {
    brake_plant_sim_node::plant_shell::unit_main(std::env::args().collect())
}
