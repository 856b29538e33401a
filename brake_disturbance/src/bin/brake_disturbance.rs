//! `brake_disturbance`: the scenario player as a ROS 2 node (see `brake_disturbance::shell`).

fn main() -> std::process::ExitCode {
    brake_disturbance::shell::node_main(std::env::args().collect())
}
