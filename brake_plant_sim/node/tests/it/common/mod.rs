//! Helpers for the plant tests that drive `run(config, io)` through its channels.

use brake_plant_sim_node::plant::PlantOutput;
use tokio::sync::mpsc;

/// A wall clock stopped at 0 (lockstep time comes from the steps, not the wall).
pub fn clock() -> i64 {
    0
}

/// The plant's next output; panics if none comes within 5 s.
pub async fn next(rx: &mut mpsc::Receiver<PlantOutput>) -> PlantOutput {
    tokio::time::timeout(std::time::Duration::from_secs(5), rx.recv())
        .await
        .expect("plant answered")
        .expect("open")
}
