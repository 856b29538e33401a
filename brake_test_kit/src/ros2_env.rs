//! The Python ROS 2 environment the interop and bag tests use (rclpy on Fast DDS, the
//! Cyclone DDS binding, bag readers), installed by `scripts/setup_ros2_env.sh` into
//! `.ros2_env/` at the repository root.

use std::path::PathBuf;
use std::process::{Command, Output};

/// The repository root.
pub fn repo_root() -> PathBuf {
    let here = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    here.canonicalize().unwrap_or(here)
}

/// Installs the environment if needed (a quick no-op once done); the error holds the
/// script's output.
pub fn ensure() -> Result<(), String> {
    let out = Command::new("bash")
        .arg(repo_root().join("scripts/setup_ros2_env.sh"))
        .output()
        .map_err(|e| format!("running scripts/setup_ros2_env.sh: {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "scripts/setup_ros2_env.sh failed\n{}\n{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        ))
    }
}

/// Runs `python <args>` from the repository root with the environment sourced, limited to
/// two minutes.
pub fn python(args: &str) -> std::io::Result<Output> {
    Command::new("sh")
        .arg("-c")
        .arg(format!(
            ". ./.ros2_env/env.sh && exec timeout 120 python {args}"
        ))
        .current_dir(repo_root())
        .output()
}
