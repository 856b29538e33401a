//! A test's own DDS participant (feature `dds`): the runtime and a ros2-client node with
//! rosout off, for tests that publish to or record from the nodes under test. Use it only
//! inside the private namespace of [`crate::netns::rerun_test_in_netns`].

use brake_node::env::{DiscoveryConfig, DiscoveryRange};
use ros2_client::{Context, Node, NodeName, NodeOptions};

/// The runtime the DDS tests run their node on: two workers (the machine's cores).
pub fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("building the tokio runtime")
}

/// A context on domain 0 with discovery `range` and a node `/brake/<name>` on it, rosout
/// off (the test's node is not a node under test). The context is returned so the caller
/// keeps it alive as long as the node.
pub fn test_node(name: &str, range: DiscoveryRange) -> (Context, Node) {
    node_on(
        name,
        DiscoveryConfig {
            range,
            ..DiscoveryConfig::localhost(0)
        },
    )
}

/// A node `/brake/<name>`, rosout off, on a new context with discovery `d`.
fn node_on(name: &str, d: DiscoveryConfig) -> (Context, Node) {
    let (ctx, _) = brake_node::ros::make_context(&d).expect("making the test's DDS context");
    let node = ctx
        .new_node(
            NodeName::new("/brake", name).expect("a valid test node name"),
            NodeOptions::new().enable_rosout(false),
        )
        .expect("making the test's node");
    (ctx, node)
}

/// [`test_node`] on a participant secured with the enclave files in `enclave_dir`
/// (DDS Security, as a node under `ROS_SECURITY_ENABLE=true` runs), localhost discovery:
/// a test's enrolled, or foreign, participant.
pub fn secured_test_node(name: &str, enclave_dir: &std::path::Path) -> (Context, Node) {
    node_on(
        name,
        DiscoveryConfig {
            security: Some(enclave_dir.to_path_buf()),
            ..DiscoveryConfig::localhost(0)
        },
    )
}

/// Spins `node` on the current runtime (graph events, its parameter services), for tests
/// that need more of it than plain readers and writers.
pub fn spin(node: &mut Node) {
    let spinner = node.spinner().expect("the node's spinner");
    tokio::spawn(async move {
        let _ = spinner.spin().await;
    });
}
