//! The DDS-facing half of the plumbing, on `ros2-client`: a node created from the standard
//! arguments and environment, topics with explicit QoS, parameters backed by a
//! [`ParamTree`], `/diagnostics`, and clean shutdown on SIGINT/SIGTERM.

use crate::env::{DiscoveryConfig, DiscoveryRange};
use crate::names;
use crate::param_tree::{ParamTree, ParamValue};
use crate::ros_args::{split_args, RosArgs};
use crate::static_peers;
use anyhow::{anyhow, Context as _};
use brake_msgs::standard::{DiagnosticArray, DiagnosticStatus, KeyValue};
use brake_msgs::Header;
use ros2_client::dds::rustdds::DomainParticipantBuilder;
use ros2_client::qos::{Durability, History, Reliability, WhenFull};
use ros2_client::{
    Context, MessageTypeName, Name, Node, NodeName, NodeOptions, ParameterValue, Publisher,
    QosProfile, Subscription,
};
use serde::de::DeserializeOwned;
use serde::Serialize;
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// Reliable, volatile, keep-last 10: what `ros2 topic pub` and rclpy's defaults use, and
/// what every publisher here offers (a reliable writer also serves best-effort readers).
pub fn reliable_qos() -> QosProfile {
    QosProfile::publisher_default()
        .reliability(Reliability::Reliable {
            when_full: WhenFull::Wait(Duration::from_millis(100)),
        })
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 10 })
}

/// Reliable, volatile, keep-last 10, and a write never waits for room: what every loop
/// writer offers in real-time mode. RustDDS 0.15.1 admits at most 8192 (its default
/// `max_samples`) samples that a matched *reliable* reader has not acknowledged, and drops
/// a reader that stopped acknowledging only when its participant's lease runs out (5 s
/// for our nodes, `BRAKE_PARTICIPANT_LEASE`; 20 s for rclpy on Fast DDS); a full window
/// then makes each write wait `max_blocking_time`. In real time a
/// sample that cannot go out now is worth nothing later, so it is dropped at once
/// (`WouldBlock`) instead of stalling the loop (docs/fail_safe.md, "Liveness").
pub fn realtime_writer_qos() -> QosProfile {
    reliable_qos().reliability(Reliability::Reliable {
        when_full: WhenFull::Wait(Duration::ZERO),
    })
}

/// Best-effort, volatile, keep-last 10: what every loop node reads with in real-time mode.
/// RustDDS's send window counts only reliable readers, so a best-effort reader that dies
/// can never hold a writer back; in real time only the newest sample matters anyway. It
/// matches reliable writers (rclpy, `ros2 topic pub`) as well as best-effort ones.
pub fn realtime_reader_qos() -> QosProfile {
    reliable_qos().reliability(Reliability::BestEffort)
}

/// The QoS a node of timing `mode` publishes its loop topics with: lockstep keeps
/// [`reliable_qos`] (its loop relies on every sample, and a full window is back-pressure);
/// real time [`realtime_writer_qos`].
pub fn writer_qos(mode: crate::timing::TimingMode) -> QosProfile {
    match mode {
        crate::timing::TimingMode::Lockstep => reliable_qos(),
        crate::timing::TimingMode::RealTime => realtime_writer_qos(),
    }
}

/// The QoS a node of timing `mode` subscribes its inputs with: lockstep [`reliable_qos`],
/// real time [`realtime_reader_qos`].
pub fn reader_qos(mode: crate::timing::TimingMode) -> QosProfile {
    match mode {
        crate::timing::TimingMode::Lockstep => reliable_qos(),
        crate::timing::TimingMode::RealTime => realtime_reader_qos(),
    }
}

/// Reliable, transient-local, keep-last 1: `controller_state_held`, the lockstep state the
/// plant keeps for a restarted controller. The plant (alive while the controller is not)
/// is the writer, so a controller whose reader matches after the plant's last send still
/// gets it; the plant also sends it again every lockstep resend. A killed controller's own
/// transient-local writer could not serve it: a writer's history dies with its process.
pub fn held_state_qos() -> QosProfile {
    reliable_qos()
        .durability(Durability::TransientLocal)
        .history(History::KeepLast { depth: 1 })
}

/// Samples a writer could not send (in real time: a full send window, i.e. a reliable
/// reader stopped acknowledging; see [`realtime_writer_qos`]): counted, and logged as a
/// WARN with the count at most once a second, so a dropped sample is never silent.
pub struct SendFailures {
    topic: &'static str,
    total: std::sync::atomic::AtomicU64,
    state: Mutex<(u64, Option<std::time::Instant>)>,
}

impl SendFailures {
    pub fn new(topic: &'static str) -> Self {
        Self {
            topic,
            total: std::sync::atomic::AtomicU64::new(0),
            state: Mutex::new((0, None)),
        }
    }

    /// Notes the result of one write.
    pub fn note<T, E: std::fmt::Debug>(&self, r: Result<T, E>) {
        let Err(e) = r else { return };
        let total = self
            .total
            .fetch_add(1, std::sync::atomic::Ordering::Relaxed)
            + 1;
        let Ok(mut st) = self.state.lock() else {
            return;
        };
        st.0 += 1;
        let now = std::time::Instant::now();
        if st
            .1
            .is_none_or(|t| now.duration_since(t) >= Duration::from_secs(1))
        {
            tracing::warn!(topic = self.topic, since_last = st.0, total, error = ?e, "samples not sent (a reader stopped acknowledging?)");
            *st = (0, Some(now));
        }
    }

    /// Samples not sent so far.
    pub fn total(&self) -> u64 {
        self.total.load(std::sync::atomic::Ordering::Relaxed)
    }
}

/// Best-effort, keep-last 1: for readers of fast loop signals in real-time mode, where only
/// the newest sample matters and a best-effort rig driver must still match.
pub fn latest_qos() -> QosProfile {
    QosProfile::subscription_default()
        .reliability_best_effort()
        .history(History::KeepLast { depth: 1 })
}

/// Reliability of a node's fast loop topics (`supporting_force`, `pressure`,
/// `valve_command`), chosen per node with `node.loop_qos`. `reliable` (the default) is what
/// `ros2 topic pub`, rclpy and the recorder use; `best_effort` drops the heartbeat and
/// acknack traffic of reliable DDS and never resends or blocks, but a best-effort writer
/// does not match reliable readers (a reliable writer does serve best-effort readers).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LoopQos {
    #[default]
    Reliable,
    BestEffort,
}

impl LoopQos {
    /// The QoS profile for a loop topic: keep-last 10, volatile, with this reliability.
    pub fn profile(self) -> QosProfile {
        match self {
            LoopQos::Reliable => reliable_qos(),
            LoopQos::BestEffort => reliable_qos().reliability(Reliability::BestEffort),
        }
    }

    /// The writer QoS of a loop topic in timing `mode`: [`writer_qos`], or best effort.
    pub fn writer(self, mode: crate::timing::TimingMode) -> QosProfile {
        match self {
            LoopQos::Reliable => writer_qos(mode),
            LoopQos::BestEffort => self.profile(),
        }
    }

    /// The reader QoS of a loop topic in timing `mode`: [`reader_qos`], or best effort.
    pub fn reader(self, mode: crate::timing::TimingMode) -> QosProfile {
        match self {
            LoopQos::Reliable => reader_qos(mode),
            LoopQos::BestEffort => self.profile(),
        }
    }
}

/// Decodes a CDR sample and refuses one that carries trailing data: after the message,
/// at most 3 bytes may follow (the padding to 4-byte alignment that CDR writers may add).
/// A too-short payload already fails in the decoder ("unexpected end of input"); RustDDS
/// alone would accept a too-long one silently.
pub struct StrictCdr<M>(std::marker::PhantomData<fn() -> M>);

impl<M> StrictCdr<M> {
    pub fn new() -> Self {
        Self(std::marker::PhantomData)
    }
}

impl<M> Default for StrictCdr<M> {
    fn default() -> Self {
        Self::new()
    }
}

impl<M> Clone for StrictCdr<M> {
    fn clone(&self) -> Self {
        Self::new()
    }
}

impl<'de, M: serde::Deserialize<'de>> serde::de::DeserializeSeed<'de> for StrictCdr<M> {
    type Value = M;

    fn deserialize<D: serde::Deserializer<'de>>(self, d: D) -> Result<M, D::Error> {
        struct V<M>(std::marker::PhantomData<fn() -> M>);
        impl<'de, M: serde::Deserialize<'de>> serde::de::Visitor<'de> for V<M> {
            type Value = M;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a message followed by at most 3 bytes of padding")
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(self, mut seq: A) -> Result<M, A::Error> {
                let m: M = seq
                    .next_element()?
                    .ok_or_else(|| serde::de::Error::custom("empty payload"))?;
                // Four more bytes can only be data the message type does not have.
                if let Ok(Some(extra)) = seq.next_element::<[u8; 4]>() {
                    return Err(serde::de::Error::custom(format!(
                        "payload longer than the message type: trailing bytes {extra:02x?}..."
                    )));
                }
                Ok(m)
            }
        }
        d.deserialize_tuple(2, V(std::marker::PhantomData))
    }
}

/// One-time process set-up: logging and the standard arguments.
pub struct Startup {
    /// The node's own arguments (program name first).
    pub own_args: Vec<String>,
    pub ros_args: RosArgs,
    pub discovery: DiscoveryConfig,
}

/// Parses the process arguments and environment and starts logging (`RUST_LOG` wins over
/// `--log-level`).
pub fn startup() -> anyhow::Result<Startup> {
    startup_from(std::env::args().collect())
}

/// [`startup`] with the arguments given (program name first).
pub fn startup_from(args: Vec<String>) -> anyhow::Result<Startup> {
    let (own_args, ros_args) = split_args(args).context("parsing --ros-args")?;
    init_tracing(ros_args.log_level.as_deref());
    let mut discovery = DiscoveryConfig::from_env().context("reading the ROS 2 environment")?;
    discovery.security = security_from_env(ros_args.enclave.as_deref())?;
    Ok(Startup {
        own_args,
        ros_args,
        discovery,
    })
}

/// The enclave directory to run secured with, from `ROS_SECURITY_*` and `--enclave`, its
/// files checked first (`brake_security::decide`): an error under `Enforce` when they
/// cannot be used, a warning and `None` under `Permissive`.
pub fn security_from_env(enclave_arg: Option<&str>) -> anyhow::Result<Option<std::path::PathBuf>> {
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs() as i64)
        .unwrap_or(0);
    let env = brake_security::SecurityEnv::from_process();
    match brake_security::decide(&env, enclave_arg, now)? {
        brake_security::Decision::Off => Ok(None),
        brake_security::Decision::Unsecured { reason } => {
            tracing::warn!(
                "SECURITY WARNING: running unsecured (ROS_SECURITY_STRATEGY is not Enforce): {reason}"
            );
            Ok(None)
        }
        brake_security::Decision::Secured(c) => {
            tracing::info!(enclave = env.enclave(enclave_arg), subject = %c.subject, valid_until = %c.not_after, dir = %c.dir.display(), "secured");
            Ok(Some(c.dir))
        }
    }
}

/// A node's parameters: defaults, then every `--params-file` (its entry for this node's
/// name), then the `-p` overrides, validated once by `validate`.
pub fn load_params<T>(start: &Startup, default_name: &str) -> anyhow::Result<ParamTree<T>>
where
    T: Serialize + DeserializeOwned + Clone + Default + brake_params::Validate,
{
    let name = start
        .ros_args
        .node_name
        .clone()
        .unwrap_or_else(|| default_name.to_string());
    let mut cfg = T::default();
    for f in &start.ros_args.params_files {
        let text = brake_params::read_file(std::path::Path::new(f))?;
        let (text, _) = split_use_sim_time(&text, &name, f)?;
        cfg = brake_params::load_ros_parameters(&text, &name, f)?;
    }
    let mut tree = ParamTree::new(cfg, |c: &T| {
        brake_params::Validate::validate(c).map_err(|e| e.to_string())
    })
    .map_err(anyhow::Error::msg)?;
    let own: Vec<_> = start
        .ros_args
        .params
        .iter()
        .filter(|(n, _)| n != USE_SIM_TIME)
        .cloned()
        .collect();
    tree.apply_overrides(&own)
        .context("applying -p parameters")?;
    Ok(tree)
}

/// Whether parameter `name` (dotted, e.g. `integration.step`) is set for node
/// `default_name` (or its `-r __node:=` name) on the command line (`-p`) or in the last
/// parameter file (each file replaces the one before, see [`load_params`]): what tells a
/// user's choice apart from a default.
pub fn param_given(start: &Startup, default_name: &str, name: &str) -> anyhow::Result<bool> {
    if start.ros_args.params.iter().any(|(n, _)| n == name) {
        return Ok(true);
    }
    let Some(f) = start.ros_args.params_files.last() else {
        return Ok(false);
    };
    let node = start
        .ros_args
        .node_name
        .clone()
        .unwrap_or_else(|| default_name.to_string());
    let root = brake_params::parse_value(&brake_params::read_file(std::path::Path::new(f))?, f)?;
    let Some(map) = root.as_mapping() else {
        return Ok(false);
    };
    let given = map
        .iter()
        .filter(|(k, _)| {
            k.as_str()
                .is_some_and(|k| brake_params::node_entry_applies(k, &node))
        })
        .filter_map(|(_, v)| v.get("ros__parameters"))
        .any(|params| {
            // Nested maps (`integration: {step: ..}`) or a dotted key (`integration.step: ..`).
            params.get(name).is_some()
                || name
                    .split('.')
                    .try_fold(params, |v, part| v.get(part))
                    .is_some()
        });
    Ok(given)
}

/// The exchange period real time runs at unless `integration.step` is given [s]: 2 kHz,
/// which a node on a general-purpose kernel can hold (docs/benchmarks.md), while the model
/// step (50 us, 20 kHz) cannot. RK4 keeps its 50 us step inside, as
/// [`REALTIME_DEFAULT_SUBSTEPS`] substeps.
pub const REALTIME_DEFAULT_STEP: f64 = 0.5e-3;

/// RK4 substeps per [`REALTIME_DEFAULT_STEP`] unless `integration.substeps` is given.
pub const REALTIME_DEFAULT_SUBSTEPS: u32 = 10;

/// In real time, sets `integration.step` (and `integration.substeps`) of `tree` to the
/// real-time defaults where the user gave neither; a given value is kept, and what it set
/// is logged. Returns the parameters it set. Lockstep keeps the model step as the exchange.
pub fn apply_realtime_step_default<T>(
    start: &Startup,
    default_name: &str,
    mode: crate::timing::TimingMode,
    tree: &mut ParamTree<T>,
) -> anyhow::Result<Vec<(String, serde_yaml_ng::Value)>>
where
    T: Serialize + DeserializeOwned + Clone,
{
    if mode != crate::timing::TimingMode::RealTime
        || param_given(start, default_name, "integration.step")?
    {
        return Ok(Vec::new());
    }
    let mut set = vec![(
        "integration.step".to_string(),
        serde_yaml_ng::Value::from(REALTIME_DEFAULT_STEP),
    )];
    if !param_given(start, default_name, "integration.substeps")? {
        set.push((
            "integration.substeps".to_string(),
            serde_yaml_ng::Value::from(REALTIME_DEFAULT_SUBSTEPS),
        ));
    }
    tree.apply_overrides(&set)
        .context("the real-time default exchange period")?;
    tracing::info!(
        ?set,
        "real time: exchanging at the real-time default period (integration.step not given)"
    );
    Ok(set)
}

/// The built-in ROS 2 parameter every node has.
pub const USE_SIM_TIME: &str = "use_sim_time";

/// Takes `use_sim_time` out of a parameter file's entries (it is not part of a node's own
/// config) and returns the remaining text with the value for node `name`, if it sets one.
fn split_use_sim_time(
    text: &str,
    name: &str,
    source: &str,
) -> anyhow::Result<(String, Option<bool>)> {
    let mut root = brake_params::parse_value(text, source)?;
    let mut found = None;
    let mut changed = false;
    if let Some(map) = root.as_mapping_mut() {
        for (k, v) in map.iter_mut() {
            let key = k.as_str().unwrap_or_default().to_string();
            let applies = brake_params::node_entry_applies(&key, name);
            let Some(params) = v
                .as_mapping_mut()
                .and_then(|m| m.get_mut("ros__parameters"))
                .and_then(|p| p.as_mapping_mut())
            else {
                continue;
            };
            if let Some(x) = params.remove(USE_SIM_TIME) {
                changed = true;
                let b = x.as_bool().ok_or_else(|| {
                    anyhow!("{source}: `{key}`: use_sim_time must be true or false, not {x:?}")
                })?;
                // The node's own entry wins over the wildcard.
                if applies && (found.is_none() || key != "/**") {
                    found = Some(b);
                }
            }
        }
    }
    let text = if changed {
        serde_yaml_ng::to_string(&root).with_context(|| format!("rewriting {source}"))?
    } else {
        text.to_string()
    };
    Ok((text, found))
}

/// `use_sim_time` for node `default_name` (or its `__node` rename): the last
/// `-p use_sim_time:=...` wins over `--params-file` entries; false if neither sets it.
/// With it, real-time nodes take their time from `/clock` (rosgraph_msgs/Clock).
pub fn use_sim_time(start: &Startup, default_name: &str) -> anyhow::Result<bool> {
    let name = start
        .ros_args
        .node_name
        .clone()
        .unwrap_or_else(|| default_name.to_string());
    let mut v = false;
    for f in &start.ros_args.params_files {
        let text = brake_params::read_file(std::path::Path::new(f))?;
        if let (_, Some(b)) = split_use_sim_time(&text, &name, f)? {
            v = b;
        }
    }
    for (n, x) in &start.ros_args.params {
        if n == USE_SIM_TIME {
            v = x
                .as_bool()
                .ok_or_else(|| anyhow!("-p use_sim_time must be true or false, not {x:?}"))?;
        }
    }
    Ok(v)
}

/// The one tracing set-up every binary uses: `RUST_LOG` (EnvFilter syntax) or a level.
pub fn init_tracing(level: Option<&str>) {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| EnvFilter::new(format!("{},rustdds=error", level.unwrap_or("info"))));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_target(false)
        .try_init();
}

/// A DDS context honouring `ROS_DOMAIN_ID`, `ROS_AUTOMATIC_DISCOVERY_RANGE` and
/// `ROS_STATIC_PEERS`, with the relay that announces it to the static peers (keep it as
/// long as the context; `None` without peers).
///
/// With static peers and range `LOCALHOST` or `OFF`, the participant also uses the local
/// addresses that route to the peers (a peer must be able to answer somewhere other than
/// 127.0.0.1). RustDDS cannot switch multicast off, so on those interfaces it still
/// multicasts its announcements: `OFF` then means "loopback and the peers' links".
pub fn make_context(
    d: &DiscoveryConfig,
) -> anyhow::Result<(Context, Option<static_peers::StaticPeerRelay>)> {
    let restricted = match d.range {
        DiscoveryRange::Localhost | DiscoveryRange::Off => {
            let mut nets = vec![std::net::Ipv4Addr::LOCALHOST];
            for p in &d.static_peers {
                let src = static_peers::source_address_towards(*p)?;
                if !nets.contains(&src) {
                    nets.push(src);
                }
            }
            if d.range == DiscoveryRange::Off && d.static_peers.is_empty() {
                tracing::warn!("ROS_AUTOMATIC_DISCOVERY_RANGE=OFF without ROS_STATIC_PEERS is treated as LOCALHOST");
            }
            Some(nets)
        }
        DiscoveryRange::Subnet | DiscoveryRange::SystemDefault => None,
    };
    let mut builder =
        DomainParticipantBuilder::new(d.domain_id).participant_lease_duration(d.participant_lease);
    if let Some(nets) = restricted {
        builder = builder.with_only_networks(nets);
    }
    if let Some(dir) = &d.security {
        // The enclave's files under the names rmw_dds_common uses; keys are unencrypted.
        builder = builder.builtin_security(
            ros2_client::dds::rustdds::DomainParticipantSecurityConfigFiles::with_ros_default_names(
                dir,
                String::new(),
            ),
        );
    }
    let dp = builder.build().map_err(|e| {
        anyhow!(
            "creating the DDS participant on domain {}: {e:?}",
            d.domain_id
        )
    })?;
    let ctx = Context::from_domain_participant(dp)
        .map_err(|e| anyhow!("creating the ROS context on domain {}: {e:?}", d.domain_id))?;
    let relay = if d.static_peers.is_empty() {
        None
    } else {
        let guid =
            ros2_client::dds::rustdds::RTPSEntity::guid(&ctx.domain_participant()).to_bytes();
        let mut prefix = [0u8; 12];
        prefix.copy_from_slice(&guid[..12]);
        let dp = ctx.domain_participant();
        let peers = d.static_peers.clone();
        // Where the peers' readers listen: every UDPv4 unicast locator on a peer host.
        let peer_readers = move || {
            dp.discovered_readers()
                .iter()
                .flat_map(|r| r.reader_proxy.unicast_locator_list.clone())
                .filter_map(|l| match std::net::SocketAddr::from(l) {
                    std::net::SocketAddr::V4(a) if peers.contains(a.ip()) => Some(a),
                    _ => None,
                })
                .collect()
        };
        Some(static_peers::start(
            d.domain_id,
            prefix,
            &d.static_peers,
            peer_readers,
        )?)
    };
    Ok((ctx, relay))
}

fn to_ros(v: &ParamValue) -> ParameterValue {
    match v {
        ParamValue::Bool(b) => ParameterValue::Boolean(*b),
        ParamValue::Integer(i) => ParameterValue::Integer(*i),
        ParamValue::Double(d) => ParameterValue::Double(*d),
        ParamValue::String(s) => ParameterValue::String(s.clone()),
        ParamValue::DoubleArray(a) => ParameterValue::DoubleArray(a.clone()),
    }
}

fn from_ros(v: &ParameterValue) -> Option<ParamValue> {
    Some(match v {
        ParameterValue::Boolean(b) => ParamValue::Bool(*b),
        ParameterValue::Integer(i) => ParamValue::Integer(*i),
        ParameterValue::Double(d) => ParamValue::Double(*d),
        ParameterValue::String(s) => ParamValue::String(s.clone()),
        ParameterValue::DoubleArray(a) => ParamValue::DoubleArray(a.clone()),
        _ => return None,
    })
}

/// The writers on a topic (as a node names it), as printable GUIDs: see
/// [`RosNode::writer_lookup`].
pub type WriterLookup = Box<dyn Fn(&str) -> Vec<String> + Send>;

/// A running node: context, node, spinner, resolved names.
pub struct RosNode {
    pub name: String,
    pub namespace: String,
    remaps: Vec<(String, String)>,
    pub node: Node,
    _ctx: Context,
    /// Announces the participant to `ROS_STATIC_PEERS`; lives as long as the node.
    _static_peers: Option<Arc<static_peers::StaticPeerRelay>>,
    spinner: Option<tokio::task::JoinHandle<()>>,
    diagnostics: Arc<DiagnosticsOut>,
}

/// The node's `/diagnostics` writer behind its [`crate::diagnostics::ArrayBatch`]: one
/// array a second at most (an ERROR at once), sent by [`RosNode::diagnose`] when due and
/// by a timer task for what waits.
struct DiagnosticsOut {
    publisher: Publisher<DiagnosticArray>,
    /// The batch, and the stamp of the latest status offered.
    batch: Mutex<(
        crate::diagnostics::ArrayBatch<DiagnosticStatus>,
        brake_msgs::Time,
    )>,
    /// Whether a timer task is waiting to send what waits.
    flush_armed: std::sync::atomic::AtomicBool,
    /// Origin of the batch's monotonic time.
    epoch: std::time::Instant,
}

impl DiagnosticsOut {
    fn now_ns(&self) -> i64 {
        i64::try_from(self.epoch.elapsed().as_nanos()).unwrap_or(i64::MAX)
    }

    fn lock(
        &self,
    ) -> std::sync::MutexGuard<
        '_,
        (
            crate::diagnostics::ArrayBatch<DiagnosticStatus>,
            brake_msgs::Time,
        ),
    > {
        self.batch.lock().unwrap_or_else(|p| p.into_inner())
    }

    async fn send(&self, status: Vec<DiagnosticStatus>, stamp: brake_msgs::Time) {
        let msg = DiagnosticArray {
            header: Header {
                stamp,
                frame_id: String::new(),
            },
            status,
        };
        if let Err(e) = self.publisher.async_publish(msg).await {
            tracing::warn!(error = ?e, "publishing /diagnostics failed");
        }
    }

    /// Starts the timer task unless one waits already. It holds only a weak reference
    /// while it sleeps, so a node shutting down is not kept by it.
    fn arm(self: &Arc<Self>) {
        use std::sync::atomic::Ordering;
        if self.flush_armed.swap(true, Ordering::AcqRel) {
            return;
        }
        let weak = Arc::downgrade(self);
        tokio::spawn(async move {
            loop {
                let wake = {
                    let Some(out) = weak.upgrade() else { return };
                    let due = out.lock().0.next_due();
                    match due {
                        Some(t) => out.epoch + Duration::from_nanos(t.max(0) as u64),
                        None => {
                            out.flush_armed.store(false, Ordering::Release);
                            // A status offered between the look and the store re-arms.
                            if out.lock().0.next_due().is_none()
                                || out.flush_armed.swap(true, Ordering::AcqRel)
                            {
                                return;
                            }
                            continue;
                        }
                    }
                };
                tokio::time::sleep_until(wake.into()).await;
                let Some(out) = weak.upgrade() else { return };
                let due = {
                    let mut b = out.lock();
                    let now = out.now_ns();
                    b.0.take(now).map(|v| (v, b.1))
                };
                if let Some((v, stamp)) = due {
                    out.send(v, stamp).await;
                }
            }
        });
    }
}

/// One DDS participant (with its static-peer relay) that several nodes of a process share:
/// ROS 2 composition, as a container of brake units runs them.
#[derive(Clone)]
pub struct SharedContext {
    ctx: Context,
    static_peers: Option<Arc<static_peers::StaticPeerRelay>>,
}

impl SharedContext {
    /// The participant of `start`'s discovery settings ([`make_context`]).
    pub fn new(start: &Startup) -> anyhow::Result<Self> {
        let (ctx, relay) = make_context(&start.discovery)?;
        Ok(Self {
            ctx,
            static_peers: relay.map(Arc::new),
        })
    }

    pub fn context(&self) -> &Context {
        &self.ctx
    }
}

impl RosNode {
    /// The node's DDS participant (shared by the nodes of a container).
    pub fn participant(&self) -> ros2_client::dds::rustdds::DomainParticipant {
        self._ctx.domain_participant()
    }

    /// Creates the node `default_name` (renamed by `__node`, placed by `__ns`, default
    /// namespace `/brake`) with the parameters of `params`, served for `ros2 param`. Every
    /// accepted `ros2 param set` is sent on `updates` as the whole new config.
    pub fn new<T>(
        start: &Startup,
        default_name: &str,
        params: Arc<Mutex<ParamTree<T>>>,
        updates: tokio::sync::watch::Sender<T>,
    ) -> anyhow::Result<Self>
    where
        T: Serialize + DeserializeOwned + Clone + Send + Sync + 'static,
    {
        let shared = SharedContext::new(start)?;
        Self::on_context(&shared, start, default_name, None, params, updates)
    }

    /// [`Self::new`] on a participant shared with other nodes of the process, in
    /// `namespace` when given (else `__ns`, else `/brake`).
    pub fn on_context<T>(
        shared: &SharedContext,
        start: &Startup,
        default_name: &str,
        namespace: Option<&str>,
        params: Arc<Mutex<ParamTree<T>>>,
        updates: tokio::sync::watch::Sender<T>,
    ) -> anyhow::Result<Self>
    where
        T: Serialize + DeserializeOwned + Clone + Send + Sync + 'static,
    {
        let name = start
            .ros_args
            .node_name
            .clone()
            .unwrap_or_else(|| default_name.to_string());
        let namespace = match namespace {
            Some(n) => n.to_string(),
            None => start
                .ros_args
                .namespace
                .clone()
                .unwrap_or_else(|| names::DEFAULT_NAMESPACE.to_string()),
        };
        let (ctx, static_peers) = (shared.ctx.clone(), shared.static_peers.clone());
        let sim_time = use_sim_time(start, default_name)?;
        let mut opts = NodeOptions::new()
            .enable_rosout(true)
            .declare_parameter(USE_SIM_TIME, ParameterValue::Boolean(sim_time));
        let list = params
            .lock()
            .map_err(|_| anyhow!("parameter lock poisoned"))?
            .list();
        for (n, v) in &list {
            opts = opts.declare_parameter(n, to_ros(v));
        }
        let check = params.clone();
        opts = opts.parameter_validator(Box::new(move |name, value| {
            if name == USE_SIM_TIME {
                // The node's time source is chosen at start.
                return match value {
                    ParameterValue::Boolean(b) if *b == sim_time => Ok(()),
                    _ => Err(format!(
                        "use_sim_time is {sim_time} for this run; restart the node to change it"
                    )),
                };
            }
            let v =
                from_ros(value).ok_or_else(|| format!("parameter `{name}`: unsupported type"))?;
            let mut trial = check
                .lock()
                .map_err(|_| "parameter lock poisoned".to_string())?
                .clone();
            trial.set(name, &v).map_err(|e| e.to_string())
        }));
        let apply = params.clone();
        opts = opts.parameter_set_action(Box::new(move |name, value| {
            if name == USE_SIM_TIME {
                return Ok(());
            }
            let v =
                from_ros(value).ok_or_else(|| format!("parameter `{name}`: unsupported type"))?;
            let mut tree = apply
                .lock()
                .map_err(|_| "parameter lock poisoned".to_string())?;
            tree.set(name, &v).map_err(|e| e.to_string())?;
            let _ = updates.send(tree.config().clone());
            tracing::debug!(parameter = name, value = ?v, "parameter set");
            Ok(())
        }));
        let node_name = NodeName::new(&namespace, &name)
            .map_err(|e| anyhow!("node name {namespace}/{name}: {e:?}"))?;
        let mut node = ctx
            .new_node(node_name, opts)
            .map_err(|e| anyhow!("creating node {namespace}/{name}: {e:?}"))?;
        let spinner = node
            .spinner()
            .map_err(|e| anyhow!("starting the spinner: {e:?}"))?;
        let spinner = tokio::spawn(async move {
            if let Err(e) = spinner.spin().await {
                tracing::error!(error = ?e, "spinner stopped");
            }
        });
        let diag_topic = node
            .create_topic(
                &Name::new("/", "diagnostics").map_err(|e| anyhow!("{e:?}"))?,
                MessageTypeName::new("diagnostic_msgs", "DiagnosticArray"),
                &reliable_qos(),
            )
            .map_err(|e| anyhow!("creating /diagnostics: {e:?}"))?;
        let diagnostics = node
            .create_publisher(&diag_topic, None)
            .map_err(|e| anyhow!("creating /diagnostics publisher: {e:?}"))?;
        tracing::info!(node = %format!("{}/{}", namespace.trim_end_matches('/'), name), domain = start.discovery.domain_id, range = ?start.discovery.range, "node up");
        Ok(Self {
            name,
            namespace,
            remaps: start.ros_args.remaps.clone(),
            node,
            _ctx: ctx,
            _static_peers: static_peers,
            spinner: Some(spinner),
            diagnostics: Arc::new(DiagnosticsOut {
                publisher: diagnostics,
                batch: Mutex::new((
                    crate::diagnostics::ArrayBatch::new(DIAGNOSTICS_ARRAY_INTERVAL_NS),
                    brake_msgs::Time::default(),
                )),
                flush_armed: std::sync::atomic::AtomicBool::new(false),
                epoch: std::time::Instant::now(),
            }),
        })
    }

    /// The absolute name a relative or absolute topic name resolves to (with remaps).
    pub fn resolve(&self, topic: &str) -> String {
        names::resolve_with_remaps(&self.namespace, &self.name, topic, &self.remaps)
    }

    fn topic(
        &mut self,
        topic: &str,
        pkg: &str,
        ty: &str,
        qos: &QosProfile,
    ) -> anyhow::Result<ros2_client::dds::rustdds::Topic> {
        let abs = self.resolve(topic);
        let (ns, base) = names::split(&abs);
        let name = Name::new(&ns, &base).map_err(|e| anyhow!("topic name {abs}: {e:?}"))?;
        self.node
            .create_topic(&name, MessageTypeName::new(pkg, ty), qos)
            .map_err(|e| anyhow!("creating topic {abs}: {e:?}"))
    }

    /// A publisher of `M` on `topic` (relative names resolve under the node's namespace).
    pub fn publisher<M: brake_msgs::RosMessage>(
        &mut self,
        topic: &str,
        qos: &QosProfile,
    ) -> anyhow::Result<Publisher<M>> {
        self.publisher_of_type(topic, M::PACKAGE, M::NAME, qos)
    }

    /// A subscription to `M` on `topic`.
    pub fn subscription<M: brake_msgs::RosMessage>(
        &mut self,
        topic: &str,
        qos: &QosProfile,
    ) -> anyhow::Result<Subscription<M>> {
        self.subscription_of_type(topic, M::PACKAGE, M::NAME, qos)
    }

    /// A publisher announcing ROS type `pkg/msg/ty` for a payload type `M` that is not
    /// that message (the bag player's raw CDR).
    pub fn publisher_of_type<M: Serialize>(
        &mut self,
        topic: &str,
        pkg: &str,
        ty: &str,
        qos: &QosProfile,
    ) -> anyhow::Result<Publisher<M>> {
        let t = self.topic(topic, pkg, ty, qos)?;
        self.node
            .create_publisher(&t, None)
            .map_err(|e| anyhow!("publisher on {}: {e:?}", self.resolve(topic)))
    }

    /// A subscription to ROS type `pkg/msg/ty`, decoded as `M`.
    pub fn subscription_of_type<M: DeserializeOwned + 'static>(
        &mut self,
        topic: &str,
        pkg: &str,
        ty: &str,
        qos: &QosProfile,
    ) -> anyhow::Result<Subscription<M>> {
        let t = self.topic(topic, pkg, ty, qos)?;
        self.node
            .create_subscription(&t, None)
            .map_err(|e| anyhow!("subscription on {}: {e:?}", self.resolve(topic)))
    }

    /// A lookup of the writers discovery knows on a topic (named as this node subscribes
    /// it, resolved with its namespace and remaps), as GUIDs in hex: who a node waiting for
    /// a sample is waiting on. Discovered, not necessarily matched (a writer of an
    /// incompatible QoS is listed too); ros2-client keeps its matched writers private.
    /// Each call copies the discovery database: meant for occasional reports.
    pub fn writer_lookup(&self) -> WriterLookup {
        let (ns, name, remaps) = (
            self.namespace.clone(),
            self.name.clone(),
            self.remaps.clone(),
        );
        let dp = self._ctx.domain_participant();
        Box::new(move |topic: &str| {
            let dds = format!(
                "rt{}",
                names::resolve_with_remaps(&ns, &name, topic, &remaps)
            );
            dp.discovered_writers()
                .into_iter()
                .filter(|d| d.publication_topic_data.topic_name == dds)
                .map(|d| {
                    crate::input_guard::WriterId(d.publication_topic_data.key.to_bytes())
                        .to_string()
                })
                .collect()
        })
    }

    /// What carries out a [`crate::ingress::Quarantined`] verdict: this node's DDS
    /// participant acknowledges and discards the writer's samples on arrival for the
    /// verdict's duration (RustDDS patched, `PATCHES.md`).
    pub fn quarantiner(&self) -> Quarantiner {
        Quarantiner {
            dp: self._ctx.domain_participant(),
            rt: tokio::runtime::Handle::try_current().ok(),
        }
    }

    /// The writer checks for a subscription to `M` on `topic`: its type name against what
    /// discovery says each writer announced, and one writer (`single`, the one named by
    /// `owner` or else the first seen) or many.
    pub fn writer_check<M: brake_msgs::RosMessage>(
        &self,
        topic: &str,
        single: bool,
        owner: Option<crate::input_guard::WriterId>,
    ) -> crate::ingress::WriterCheck {
        let abs = self.resolve(topic);
        let expected = MessageTypeName::new(M::PACKAGE, M::NAME).dds_msg_type();
        let dp = self._ctx.domain_participant();
        let lookup = Box::new(move |w: crate::input_guard::WriterId| {
            dp.discovered_writers()
                .into_iter()
                .find(|d| d.publication_topic_data.key.to_bytes() == w.0)
                .map(|d| d.publication_topic_data.type_name)
        });
        crate::ingress::WriterCheck::new(
            crate::ingress::TypeCheck::new(abs.clone(), expected, lookup),
            if single {
                crate::ingress::WriterGate::single(abs, owner)
            } else {
                crate::ingress::WriterGate::many(abs)
            },
        )
    }

    /// Publishes one status on `/diagnostics`: at once when an array is due, otherwise
    /// with the node's next array (at most one a second, an ERROR at once; see
    /// [`crate::diagnostics::ArrayBatch`]).
    pub async fn diagnose(&self, d: &crate::diagnostics::Diagnostic, stamp: brake_msgs::Time) {
        let status = DiagnosticStatus {
            level: d.level.as_byte(),
            name: format!("{}/{}", self.namespace.trim_end_matches('/'), self.name),
            message: d.message.clone(),
            hardware_id: self.namespace.clone(),
            values: d
                .values
                .iter()
                .map(|(k, v)| KeyValue {
                    key: k.clone(),
                    value: v.clone(),
                })
                .collect(),
        };
        let out = &self.diagnostics;
        let due = {
            let mut b = out.lock();
            b.0.offer(status, d.level);
            b.1 = stamp;
            let now = out.now_ns();
            b.0.take(now).map(|v| (v, b.1))
        };
        match due {
            Some((v, stamp)) => out.send(v, stamp).await,
            None => out.arm(),
        }
    }

    /// Stops the spinner and waits for it. The DDS participant is kept (see
    /// [`PARKED_PARTICIPANTS`]) until [`run_node`] has dropped the runtime and with it the
    /// tasks that still hold publishers and subscriptions: dropped before them, its event
    /// loop is gone and every later removal is logged as an ERROR.
    pub async fn shutdown(self) {
        let RosNode {
            node,
            _ctx,
            _static_peers,
            spinner,
            diagnostics,
            ..
        } = self;
        // What waits for the next array goes out now.
        let rest = {
            let mut b = diagnostics.lock();
            (b.0.take_all(), b.1)
        };
        if !rest.0.is_empty() {
            diagnostics.send(rest.0, rest.1).await;
        }
        drop(diagnostics);
        // Dropping the node tells its spinner to stop (once: a manual stop before would
        // make the drop's own request fail on the closed channel, logged as an ERROR).
        drop(node);
        if let Some(h) = spinner {
            let _ = tokio::time::timeout(Duration::from_secs(2), h).await;
        }
        drop(_static_peers);
        PARKED_PARTICIPANTS
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner())
            .push(_ctx);
    }
}

/// At most one `/diagnostics` array per node per this interval [ns] (an ERROR at once).
pub const DIAGNOSTICS_ARRAY_INTERVAL_NS: i64 = 1_000_000_000;

/// ROS contexts (DDS participants) of nodes that were shut down, dropped by [`run_node`]
/// after its runtime: the last owner of the participant must go after its entities.
static PARKED_PARTICIPANTS: Mutex<Vec<Context>> = Mutex::new(Vec::new());

/// How long a node that finished on its own keeps its DDS participant alive for the
/// delivery of its last samples. A reliable RustDDS writer whose readers had acknowledged
/// everything at its last heartbeat waits its slow period (1 s) for the next one, and only
/// then can a reader ask again for a last sample that was lost (more likely with several
/// units on one host): so two slow periods plus a repair round. ros2-client gives no
/// access to the writer's wait-for-acknowledgements, which would end this wait early.
pub const FINAL_DELIVERY: Duration = Duration::from_millis(2300);

/// What a node does once its core finished on its own (its scenario ended).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AtEnd {
    /// Wait [`FINAL_DELIVERY`] for the last samples, then exit: for a node run on its own.
    #[default]
    Exit,
    /// Stay up, writers alive, until SIGINT/SIGTERM: a reader that is behind (a recorder
    /// on a loaded host) can still take and repair every sample, and whoever supervises
    /// the run decides when it ends (the launcher stops the recorder first).
    StayUntilSignal,
}

/// Runs a node's core until it returns or SIGINT/SIGTERM arrives, lets the task that
/// publishes its outputs drain (at most 1 s), logs the outcome with `report`, then, if the
/// core finished on its own, does what `at_end` says, and stops the node. A core error is
/// returned; a signal is a clean stop.
pub async fn run_until_signal<S>(
    name: &str,
    node: Arc<RosNode>,
    publisher: tokio::task::JoinHandle<()>,
    core: impl std::future::Future<Output = anyhow::Result<S>>,
    at_end: AtEnd,
    report: impl FnOnce(&S),
) -> anyhow::Result<()> {
    run_nodes_until_signal(name, vec![node], vec![publisher], core, at_end, report).await
}

/// [`run_until_signal`] for the nodes of one process (a container of units on one
/// participant), each with its publishing task; every node is stopped at the end.
pub async fn run_nodes_until_signal<S>(
    name: &str,
    nodes: Vec<Arc<RosNode>>,
    publishers: Vec<tokio::task::JoinHandle<()>>,
    core: impl std::future::Future<Output = anyhow::Result<S>>,
    at_end: AtEnd,
    report: impl FnOnce(&S),
) -> anyhow::Result<()> {
    let result = tokio::select! {
        r = core => Some(r),
        _ = shutdown_signal() => None,
    };
    match result {
        Some(Ok(s)) => {
            // Registered before the report, which may tell a supervisor to stop us.
            let stop = shutdown_signal();
            report(&s);
            match at_end {
                // The last samples are written but perhaps not yet sent, or sent and not
                // yet acknowledged: RustDDS sends and repairs them from its own threads
                // while their writers live, which `s` keeps (a loop thread's writers
                // come back in its result, `driver::LoopEnded`).
                AtEnd::Exit => tokio::time::sleep(FINAL_DELIVERY).await,
                AtEnd::StayUntilSignal => {
                    tracing::info!("{name}: run ended; staying up until SIGINT or SIGTERM");
                    stop.await;
                }
            }
            // The loop's readers and writers leave the participant while it still runs.
            drop(s);
        }
        Some(Err(e)) => return Err(e),
        None => tracing::info!("{name} stopped by signal"),
    }
    // The publishing tasks end once the loop's I/O, which holds their senders, is gone (on
    // a signal the loop thread drops it within one wait).
    let _ = tokio::time::timeout(
        Duration::from_secs(1),
        futures::future::join_all(publishers),
    )
    .await;
    // The publisher tasks held the other references; once they have ended the nodes are
    // ours.
    for node in nodes {
        if let Ok(n) = Arc::try_unwrap(node) {
            n.shutdown().await;
        }
    }
    Ok(())
}

/// Resolves when SIGINT or SIGTERM arrives. The watchers are registered when this is
/// called, not when the future is first polled, so a signal in between is not missed.
pub fn shutdown_signal() -> impl std::future::Future<Output = ()> {
    use tokio::signal::unix::{signal, SignalKind};
    let int = signal(SignalKind::interrupt());
    let term = signal(SignalKind::terminate());
    async move {
        match (int, term) {
            (Ok(mut int), Ok(mut term)) => tokio::select! {
                _ = int.recv() => tracing::info!("SIGINT: shutting down"),
                _ = term.recv() => tracing::info!("SIGTERM: shutting down"),
            },
            (int, term) => {
                let e = int
                    .err()
                    .or(term.err())
                    .map(|e| e.to_string())
                    .unwrap_or_default();
                tracing::warn!(error = %e, "cannot watch SIGINT/SIGTERM; only Ctrl-C stops the node");
                let _ = tokio::signal::ctrl_c().await;
            }
        }
    }
}

/// Wall-clock time since the Unix epoch [ns].
pub fn wall_ns() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as i64)
        .unwrap_or(0)
}

/// The tokio runtime every binary runs on (two workers: the machines have two cores); on
/// failure the message is printed and the exit code returned.
pub fn runtime(name: &str) -> Result<tokio::runtime::Runtime, std::process::ExitCode> {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(|e| {
            eprintln!("{name}: error: cannot start the async runtime: {e}");
            std::process::ExitCode::FAILURE
        })
}

/// Runs a node's async main on its own two-thread runtime and maps errors to exit code 1
/// with the whole error chain on stderr.
pub fn run_node<F>(name: &str, fut: F) -> std::process::ExitCode
where
    F: std::future::Future<Output = anyhow::Result<()>>,
{
    let rt = match runtime(name) {
        Ok(rt) => rt,
        Err(code) => return code,
    };
    let result = rt.block_on(fut);
    // Tasks still holding publishers or subscriptions end here, while the participants
    // they belong to are alive; then the participants go.
    drop(rt);
    PARKED_PARTICIPANTS
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
        .clear();
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            tracing::error!("{e:#}");
            eprintln!("{name}: error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

/// Quarantines writers at the node's DDS participant ([`RosNode::quarantiner`]).
#[derive(Clone)]
pub struct Quarantiner {
    dp: ros2_client::dds::rustdds::DomainParticipant,
    /// Where the end of a quarantine is awaited (and logged with its discarded count).
    rt: Option<tokio::runtime::Handle>,
}

impl Quarantiner {
    pub fn apply(&self, q: &crate::ingress::Quarantined) {
        let guid = ros2_client::dds::rustdds::GUID::from_bytes(q.writer.0);
        self.dp.quarantine_writer(guid, q.duration);
        let Some(rt) = &self.rt else { return };
        let (dp, q) = (self.dp.clone(), q.clone());
        rt.spawn(async move {
            tokio::time::sleep(q.duration).await;
            let discarded = dp.writer_quarantine_status(guid).map_or(0, |(n, _)| n);
            tracing::info!(
                topic = %q.topic,
                writer = %q.writer,
                discarded,
                "writer {} on {} heard again after its {} s quarantine: {} samples discarded",
                q.writer,
                q.topic,
                q.duration.as_secs_f64(),
                discarded
            );
        });
    }
}

/// Wall-clock time as a ROS stamp.
pub fn wall_stamp() -> brake_msgs::Time {
    brake_msgs::Time::from_nanos(wall_ns())
}

/// A node core's input type that can carry a sample that did not decode, or one refused
/// for its writer, so it is rejected and counted like any other bad sample.
pub trait MalformedInput: Send + 'static {
    fn malformed(topic: &str, message: String) -> Self;
    /// A sample refused before decoding (foreign writer, wrong type).
    fn refused(e: crate::input_guard::Rejection) -> Self;
}

/// The writer of a sample, from its `MessageInfo`.
pub fn writer_of(info: &ros2_client::MessageInfo) -> crate::input_guard::WriterId {
    crate::input_guard::WriterId(info.publisher_gid().to_bytes16())
}

/// The one subscription pump of the channel-driven node cores: forwards every sample of
/// `sub` (decoded strictly, so a payload of the wrong size is an error) into `tx` as
/// `input(msg)`, or as a malformed input naming `topic`. Ends when the core hangs up.
///
/// Before decoding matters, `check` judges the sample's writer: one of another type or,
/// on a one-writer topic, a second writer is forwarded as refused.
pub fn forward<M, I>(
    sub: Subscription<M>,
    topic: &'static str,
    check: crate::ingress::WriterCheck,
    tx: tokio::sync::mpsc::Sender<I>,
    input: impl Fn(M) -> I + Send + 'static,
) -> tokio::task::JoinHandle<()>
where
    M: brake_msgs::RosMessage,
    I: MalformedInput,
{
    forward_from(sub, topic, check, tx, move |m, _| input(m))
}

/// [`forward`], with the sample's writer given to `input` too (topics of several writers,
/// whose stamp order is judged per writer).
pub fn forward_from<M, I>(
    sub: Subscription<M>,
    topic: &'static str,
    mut check: crate::ingress::WriterCheck,
    tx: tokio::sync::mpsc::Sender<I>,
    input: impl Fn(M, crate::input_guard::WriterId) -> I + Send + 'static,
) -> tokio::task::JoinHandle<()>
where
    M: brake_msgs::RosMessage,
    I: MalformedInput,
{
    use futures::StreamExt;
    tokio::spawn(async move {
        let mut s = Box::pin(sub.async_stream_seed(StrictCdr::new()));
        while let Some(r) = s.next().await {
            let i = match r {
                Ok((m, info)) => match check.check(writer_of(&info)) {
                    Ok(()) => input(m, writer_of(&info)),
                    Err(e) => I::refused(e),
                },
                // RustDDS gives no writer for a sample it could not decode.
                Err(e) => I::malformed(topic, format!("{e:?}")),
            };
            if tx.send(i).await.is_err() {
                break;
            }
        }
    })
}

/// One published topic a node waits for before its first sample: a name for the log,
/// the readers wanted, and the writer's GUID.
pub type Wanted = (String, usize, ros2_client::dds::rustdds::GUID);

/// The [`Wanted`] entry for `publisher` on `topic`: `readers` readers.
pub fn wanted<M: serde::Serialize>(
    topic: impl Into<String>,
    readers: usize,
    publisher: &ros2_client::Publisher<M>,
) -> Wanted {
    (topic.into(), readers, publisher.guid())
}

/// Whether a writer matched as `m` is ready for its first sample with `readers` readers
/// wanted: that many matched, and every reliable one has answered the writer (its first
/// ACKNACK). A reader only discovered, or matched by the writer but not yet matching
/// the writer itself, would lose the first samples for good (volatile topics).
pub fn readers_ready(m: &ros2_client::dds::rustdds::WriterMatches, readers: usize) -> bool {
    m.matched >= readers && m.reliable_heard == m.reliable
}

/// Waits until every writer of `wanted` (local writers of `participant`, one node's or
/// the many of a container that share it) is ready ([`readers_ready`]); false if a
/// signal came first. The counts are the writers' own, from the participant (patched
/// RustDDS, `local_writer_matches`): ros2-client's count comes from the participant's
/// one status channel, which in a container every node's spinner takes from, and its
/// wait can miss a match for good; the participant's discovery database knows a reader
/// before the writer has matched it.
pub async fn wait_for_readers(
    participant: &ros2_client::dds::rustdds::DomainParticipant,
    wanted: &[Wanted],
) -> bool {
    let wanted: Vec<&Wanted> = wanted.iter().filter(|(_, w, _)| *w > 0).collect();
    if wanted.is_empty() {
        return true;
    }
    tracing::info!(writers = wanted.len(), first = %wanted[0].0, "waiting for readers");
    let mut polls = 0u32;
    loop {
        let short: Vec<String> = wanted
            .iter()
            .filter_map(|(t, w, guid)| {
                let m = participant.local_writer_matches(*guid).unwrap_or_default();
                (!readers_ready(&m, *w)).then(|| {
                    format!(
                        "{t}: {}/{w} matched, {}/{} reliable answered",
                        m.matched, m.reliable_heard, m.reliable
                    )
                })
            })
            .collect();
        if short.is_empty() {
            tracing::info!(writers = wanted.len(), "readers matched");
            return true;
        }
        if polls % 40 == 0 {
            tracing::info!(short = short.len(), first = %short[0], "waiting for readers");
        }
        polls += 1;
        tokio::select! {
            _ = tokio::time::sleep(std::time::Duration::from_millis(50)) => {}
            _ = shutdown_signal() => return false,
        }
    }
}

#[cfg(test)]
mod qos_tests {
    use super::*;

    /// Ready: the readers wanted are matched and every reliable one has answered; a
    /// reliable reader matched by the writer but not yet matching it back holds it.
    #[test]
    fn a_writer_is_ready_once_its_reliable_readers_answered() {
        use ros2_client::dds::rustdds::WriterMatches;
        let m = |matched, reliable, reliable_heard| WriterMatches {
            matched,
            reliable,
            reliable_heard,
        };
        assert!(readers_ready(&m(0, 0, 0), 0));
        assert!(!readers_ready(&m(0, 0, 0), 1), "nobody matched yet");
        assert!(
            !readers_ready(&m(1, 1, 0), 1),
            "the recorder has not answered"
        );
        assert!(readers_ready(&m(1, 1, 1), 1));
        assert!(
            readers_ready(&m(2, 0, 0), 2),
            "best-effort readers never answer"
        );
        assert!(
            !readers_ready(&m(2, 1, 0), 1),
            "an extra reliable reader counts too"
        );
        assert!(readers_ready(&m(3, 1, 1), 2));
    }
    use crate::timing::TimingMode;

    /// Real time: writers reliable but never waiting, readers best effort (not counted in
    /// a writer's window); lockstep keeps the blocking reliable profile on both sides.
    #[test]
    fn real_time_loop_qos_never_waits_and_reads_best_effort() {
        assert_eq!(
            writer_qos(TimingMode::RealTime).reliability,
            Reliability::Reliable {
                when_full: WhenFull::Wait(Duration::ZERO)
            }
        );
        assert_eq!(
            reader_qos(TimingMode::RealTime).reliability,
            Reliability::BestEffort
        );
        assert_eq!(writer_qos(TimingMode::Lockstep), reliable_qos());
        assert_eq!(reader_qos(TimingMode::Lockstep), reliable_qos());
        for q in [
            writer_qos(TimingMode::RealTime),
            reader_qos(TimingMode::RealTime),
        ] {
            assert_eq!(q.history, History::KeepLast { depth: 10 });
            assert_eq!(q.durability, Durability::Volatile);
        }
        // node.loop_qos best_effort stays best effort on both sides in either mode.
        for m in [TimingMode::Lockstep, TimingMode::RealTime] {
            assert_eq!(
                LoopQos::BestEffort.writer(m).reliability,
                Reliability::BestEffort
            );
            assert_eq!(
                LoopQos::BestEffort.reader(m).reliability,
                Reliability::BestEffort
            );
        }
    }

    #[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
    struct Integration {
        step: f64,
        substeps: u32,
    }

    #[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
    struct Cfg {
        integration: Integration,
    }

    /// The start-up of node `node` with command line `args` (after the program name).
    fn start_of(args: &[&str]) -> Startup {
        let args: Vec<String> = std::iter::once("node")
            .chain(args.iter().copied())
            .map(String::from)
            .collect();
        let (own_args, ros_args) = split_args(args).unwrap();
        Startup {
            own_args,
            ros_args,
            discovery: DiscoveryConfig::localhost(0),
        }
    }

    /// The exchange period a node of `mode` ends up with, given its command line.
    fn realtime_integration(args: &[&str], mode: TimingMode) -> Integration {
        let cfg = Cfg {
            integration: Integration {
                step: 50e-6,
                substeps: 1,
            },
        };
        let mut tree = ParamTree::new(cfg, |_| Ok(())).unwrap();
        apply_realtime_step_default(&start_of(args), "node", mode, &mut tree).unwrap();
        tree.config().integration.clone()
    }

    #[test]
    fn real_time_exchanges_at_2_khz_unless_the_step_is_given() {
        let rt = TimingMode::RealTime;
        let it = |step, substeps| Integration { step, substeps };
        assert_eq!(realtime_integration(&[], rt), it(0.5e-3, 10));
        // Lockstep keeps the model step.
        assert_eq!(
            realtime_integration(&[], TimingMode::Lockstep),
            it(50e-6, 1)
        );
        // A given step is the user's choice, with the default substeps.
        assert_eq!(
            realtime_integration(&["--ros-args", "-p", "integration.step:=1e-4"], rt),
            it(50e-6, 1)
        );
        // Given substeps are kept with the default period.
        assert_eq!(
            realtime_integration(&["--ros-args", "-p", "integration.substeps:=5"], rt),
            it(0.5e-3, 1)
        );
        let dir = tempfile::tempdir().unwrap();
        let file = |name: &str, text: &str| {
            let p = dir.path().join(name);
            std::fs::write(&p, text).unwrap();
            p.to_string_lossy().into_owned()
        };
        let nested = file(
            "nested.yaml",
            "/**:\n  ros__parameters:\n    integration:\n      step: 1.0e-3\n",
        );
        let dotted = file(
            "dotted.yaml",
            "node:\n  ros__parameters:\n    integration.step: 1.0e-3\n",
        );
        let other = file(
            "other.yaml",
            "other_node:\n  ros__parameters:\n    integration:\n      step: 1.0e-3\n",
        );
        for f in [&nested, &dotted] {
            assert!(
                !param_given_is_false(f),
                "{f}: the step is given in the file"
            );
        }
        assert!(param_given_is_false(&other), "another node's entry");
    }

    /// True when a file's entry does not count as giving `integration.step` for `node`.
    fn param_given_is_false(file: &str) -> bool {
        let start = start_of(&["--ros-args", "--params-file", file]);
        !param_given(&start, "node", "integration.step").unwrap()
    }
}
