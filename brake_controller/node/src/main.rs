//! `brake_controller`: the hydromechanical controller as a ROS 2 node (see `shell`).

fn main() -> std::process::ExitCode {
    brake_controller_node::shell::node_main(std::env::args().collect())
}
