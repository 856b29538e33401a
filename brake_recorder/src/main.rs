//! `brake_recorder`: records brake units' topics into a rosbag2-compatible MCAP bag (see
//! the library docs and `brake_recorder::config::RecorderConfig` for the parameters).
//! SIGINT/SIGTERM finalise the bag and print a per-topic summary (received, written,
//! dropped, paused) as a JSON line on stdout; a storage error stops it with exit code 1.

fn main() -> std::process::ExitCode {
    brake_recorder::shell::node_main(std::env::args().collect())
}
