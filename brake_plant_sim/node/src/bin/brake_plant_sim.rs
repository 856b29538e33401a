//! `brake_plant_sim`: the brake plant as a ROS 2 node (see `plant_shell`).

fn main() -> std::process::ExitCode {
    brake_plant_sim_node::plant_shell::node_main(std::env::args().collect())
}
