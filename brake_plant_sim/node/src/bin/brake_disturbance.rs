//! `brake_disturbance`: the scenario player as a ROS 2 node (see `disturbance_shell`).

fn main() -> std::process::ExitCode {
    brake_plant_sim_node::disturbance_shell::node_main(std::env::args().collect())
}
