//! `ROS_STATIC_PEERS` on a DDS layer without an initial-peers option.
//!
//! RustDDS reaches other participants by multicast: it announces itself (SPDP) only to
//! the discovery group, and it sends new samples and heartbeats to a remote reader's
//! multicast locator whenever the reader advertises one (every RustDDS reader does).
//! Across a link that multicast does not cross (another subnet, a routed or VPN link)
//! neither discovery nor data would arrive. This relay hears what its own participant
//! multicasts (the kernel loops the group back to local listeners), picks out the
//! participant's datagrams by GUID prefix, and sends them by unicast to the static peers:
//!
//! - discovery traffic to the metatraffic unicast ports (RTPS 9.6.2.3:
//!   `7400 + 250 * domain + 10 + 2 * participant id`) of participant ids
//!   `0..PARTICIPANTS_PER_PEER` on every peer. SPDP announcements lose their multicast
//!   locators on the way ([`strip_multicast_locators`]), so the peer's built-in writers
//!   answer by unicast;
//! - user traffic to the unicast locators of the readers discovered on the peers.
//!
//! Repairs and acknowledgements are unicast already. Each node relays only its own
//! participant, so several nodes on a host each run one. Both sides must list each
//! other: a peer without the relay multicasts its samples, which cannot reach us. On a
//! link multicast does cross, peers get samples twice (DDS discards the copy).

use std::collections::hash_map::DefaultHasher;
use std::hash::{Hash, Hasher};
use std::net::{Ipv4Addr, SocketAddrV4, UdpSocket};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// The SPDP discovery multicast group (RTPS 9.6.1.4.1).
pub const SPDP_GROUP: Ipv4Addr = Ipv4Addr::new(239, 255, 0, 1);
/// Participant ids tried on each peer host; the ROS 2 default middleware probes 0..4,
/// a host running one brake unit's four nodes plus tools needs a few more.
pub const PARTICIPANTS_PER_PEER: u16 = 12;
/// How often the latest announcement is sent to the peers again.
const REANNOUNCE: Duration = Duration::from_secs(1);
/// Copies of one announcement heard on several interfaces within this time are sent once.
const DUPLICATE_WINDOW: Duration = Duration::from_millis(100);

pub const fn spdp_multicast_port(domain_id: u16) -> u16 {
    7400 + 250 * domain_id
}

pub const fn spdp_unicast_port(domain_id: u16, participant_id: u16) -> u16 {
    7400 + 250 * domain_id + 10 + 2 * participant_id
}

#[derive(Debug, thiserror::Error)]
pub enum StaticPeerError {
    #[error("static peers: opening the SPDP listener on port {port}: {source}")]
    Listen { port: u16, source: std::io::Error },
    #[error(
        "static peers: this host has no up, multicast-capable IPv4 interface, so the \
         participant's own announcements cannot be heard and relayed to {peers:?}"
    )]
    NoMulticastInterface { peers: Vec<Ipv4Addr> },
    #[error("static peers: no local address routes to peer {peer}: {source}")]
    NoRoute {
        peer: Ipv4Addr,
        source: std::io::Error,
    },
}

/// Counts since start, for logs and tests.
#[derive(Debug, Default)]
pub struct RelayCounts {
    /// Own SPDP announcements heard (after removing copies from several interfaces).
    pub announcements: AtomicU64,
    /// Other own discovery datagrams (endpoint discovery data, heartbeats) relayed.
    pub discovery: AtomicU64,
    /// Own user-traffic datagrams (samples, heartbeats) relayed.
    pub user: AtomicU64,
    /// Unicast datagrams sent (announcements x peers x participant ids).
    pub sent: AtomicU64,
    /// Sends the kernel refused (peer unreachable and the like); relaying goes on.
    pub send_errors: AtomicU64,
}

/// The running relay; stops when dropped.
pub struct StaticPeerRelay {
    stop: Arc<AtomicBool>,
    pub counts: Arc<RelayCounts>,
    threads: Vec<std::thread::JoinHandle<()>>,
}

impl Drop for StaticPeerRelay {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

/// The up, multicast-capable IPv4 interface addresses of this host.
pub fn multicast_interfaces() -> Vec<Ipv4Addr> {
    use nix::net::if_::InterfaceFlags;
    let Ok(addrs) = nix::ifaddrs::getifaddrs() else {
        return Vec::new();
    };
    let mut out = Vec::new();
    for ifa in addrs {
        let wanted = InterfaceFlags::IFF_UP | InterfaceFlags::IFF_MULTICAST;
        if !ifa.flags.contains(wanted) {
            continue;
        }
        let Some(a) = ifa.address.as_ref().and_then(|a| a.as_sockaddr_in()) else {
            continue;
        };
        let a = a.ip();
        if !out.contains(&a) {
            out.push(a);
        }
    }
    out
}

/// The local address the kernel would send from to reach `peer` (no packet is sent).
pub fn source_address_towards(peer: Ipv4Addr) -> Result<Ipv4Addr, StaticPeerError> {
    let route = |e| StaticPeerError::NoRoute { peer, source: e };
    let s = UdpSocket::bind((Ipv4Addr::UNSPECIFIED, 0)).map_err(route)?;
    s.connect((peer, 7400)).map_err(route)?;
    match s.local_addr().map_err(route)? {
        std::net::SocketAddr::V4(a) => Ok(*a.ip()),
        std::net::SocketAddr::V6(_) => Err(route(std::io::Error::other("IPv6 source"))),
    }
}

/// Whether `datagram` is an RTPS message sent by the participant with `prefix`.
pub fn is_from_participant(datagram: &[u8], prefix: &[u8; 12]) -> bool {
    datagram.len() >= 20 && &datagram[0..4] == b"RTPS" && &datagram[8..20] == prefix
}

/// RTPS submessage id of DATA (RTPS 9.4.5.3).
const DATA: u8 = 0x15;
/// Entity id of the SPDP built-in participant writer (RTPS 9.3.1.3), as sent.
const SPDP_WRITER: [u8; 4] = [0x00, 0x01, 0x00, 0xc2];
/// Parameter ids (RTPS 9.6.2.2.2) of the locators removed from relayed announcements.
const PID_METATRAFFIC_MULTICAST_LOCATOR: u16 = 0x0033;
const PID_DEFAULT_MULTICAST_LOCATOR: u16 = 0x0048;
const PID_SENTINEL: u16 = 0x0001;

fn u16_at(d: &[u8], at: usize, little: bool) -> Option<u16> {
    let b: [u8; 2] = d.get(at..at + 2)?.try_into().ok()?;
    Some(if little {
        u16::from_le_bytes(b)
    } else {
        u16::from_be_bytes(b)
    })
}

/// Copies a parameter list (RTPS 9.4.2.11) without the multicast locator parameters.
/// `None` if it is malformed (no sentinel, a length past the end).
fn strip_parameters(list: &[u8], little: bool) -> Option<Vec<u8>> {
    let mut out = Vec::with_capacity(list.len());
    let mut at = 0;
    loop {
        let pid = u16_at(list, at, little)?;
        let len = u16_at(list, at + 2, little)? as usize;
        let end = at + 4 + len;
        if pid == PID_SENTINEL {
            out.extend_from_slice(list.get(at..at + 4)?);
            // Whatever follows the sentinel (padding) is kept as it was.
            out.extend_from_slice(list.get(at + 4..)?);
            return Some(out);
        }
        let param = list.get(at..end)?;
        if pid != PID_METATRAFFIC_MULTICAST_LOCATOR && pid != PID_DEFAULT_MULTICAST_LOCATOR {
            out.extend_from_slice(param);
        }
        at = end;
    }
}

/// A copy of the RTPS message `datagram` in which every SPDP participant DATA has lost its
/// metatraffic and default multicast locators. `None` if the message is not well formed
/// RTPS or holds no SPDP DATA (then it is not relayed).
pub fn strip_multicast_locators(datagram: &[u8]) -> Option<Vec<u8>> {
    if datagram.len() < 20 || &datagram[0..4] != b"RTPS" {
        return None;
    }
    let mut out = datagram[..20].to_vec();
    let mut at = 20;
    let mut found = false;
    while at < datagram.len() {
        let id = *datagram.get(at)?;
        let flags = *datagram.get(at + 1)?;
        let little = flags & 0x01 != 0;
        let declared = u16_at(datagram, at + 2, little)? as usize;
        let body_start = at + 4;
        // A length of 0 means "to the end of the message" (RTPS 9.4.5.1.3).
        let body_end = if declared == 0 {
            datagram.len()
        } else {
            body_start + declared
        };
        let body = datagram.get(body_start..body_end)?;
        let data_with_payload = id == DATA && flags & 0x04 != 0;
        if data_with_payload && body.get(8..12)? == SPDP_WRITER {
            let to_qos = u16_at(body, 2, little)? as usize;
            let mut payload_at = 4 + to_qos;
            if flags & 0x02 != 0 {
                // Inline QoS: a parameter list of its own, skipped unchanged.
                loop {
                    let pid = u16_at(body, payload_at, little)?;
                    let len = u16_at(body, payload_at + 2, little)? as usize;
                    payload_at += 4 + len;
                    if pid == PID_SENTINEL {
                        break;
                    }
                }
            }
            let encapsulation = body.get(payload_at..payload_at + 4)?;
            let pl_little = match encapsulation[..2] {
                [0x00, 0x03] => true,  // PL_CDR_LE
                [0x00, 0x02] => false, // PL_CDR_BE
                _ => return None,
            };
            let list = strip_parameters(body.get(payload_at + 4..)?, pl_little)?;
            let mut new_body = body[..payload_at + 4].to_vec();
            new_body.extend_from_slice(&list);
            let len = u16::try_from(new_body.len()).ok()?;
            out.extend_from_slice(&[id, flags]);
            out.extend_from_slice(&if little {
                len.to_le_bytes()
            } else {
                len.to_be_bytes()
            });
            out.extend_from_slice(&new_body);
            found = true;
        } else {
            out.extend_from_slice(datagram.get(at..body_end)?);
        }
        at = body_end;
    }
    found.then_some(out)
}

/// A socket on `port` that hears the discovery multicast group on every interface of
/// `interfaces`, beside the participant's own listener.
fn listen_group(
    port: u16,
    interfaces: &[Ipv4Addr],
    peers: &[Ipv4Addr],
) -> Result<UdpSocket, StaticPeerError> {
    let listen = |e| StaticPeerError::Listen { port, source: e };
    let sock = socket2::Socket::new(
        socket2::Domain::IPV4,
        socket2::Type::DGRAM,
        Some(socket2::Protocol::UDP),
    )
    .map_err(listen)?;
    // The participant's own multicast listener holds this port with both options set.
    sock.set_reuse_address(true).map_err(listen)?;
    sock.set_reuse_port(true).map_err(listen)?;
    sock.bind(&SocketAddrV4::new(Ipv4Addr::UNSPECIFIED, port).into())
        .map_err(listen)?;
    let sock: UdpSocket = sock.into();
    let mut joined = 0;
    for ifa in interfaces {
        match sock.join_multicast_v4(&SPDP_GROUP, ifa) {
            Ok(()) => joined += 1,
            Err(e) => tracing::debug!(interface = %ifa, error = %e, "static peers: join failed"),
        }
    }
    if joined == 0 {
        return Err(StaticPeerError::NoMulticastInterface {
            peers: peers.to_vec(),
        });
    }
    sock.set_read_timeout(Some(Duration::from_millis(100)))
        .map_err(listen)?;
    Ok(sock)
}

/// Copies of one datagram heard on several interfaces arrive back to back; the last few
/// hashes tell them apart from new datagrams.
struct RecentlySent {
    hashes: [(u64, Option<Instant>); 8],
    next: usize,
}

impl RecentlySent {
    fn new() -> Self {
        Self {
            hashes: [(0, None); 8],
            next: 0,
        }
    }

    /// True the first time `d` is seen within [`DUPLICATE_WINDOW`].
    fn first(&mut self, d: &[u8]) -> bool {
        let mut h = DefaultHasher::new();
        d.hash(&mut h);
        let h = h.finish();
        let now = Instant::now();
        if self
            .hashes
            .iter()
            .any(|(x, t)| *x == h && t.is_some_and(|t| now - t < DUPLICATE_WINDOW))
        {
            return false;
        }
        self.hashes[self.next] = (h, Some(now));
        self.next = (self.next + 1) % self.hashes.len();
        true
    }
}

/// Sends `d` to every target, counting.
fn send_all(send: &UdpSocket, d: &[u8], targets: &[SocketAddrV4], counts: &RelayCounts) {
    for t in targets {
        match send.send_to(d, t) {
            Ok(_) => counts.sent.fetch_add(1, Ordering::Relaxed),
            Err(_) => counts.send_errors.fetch_add(1, Ordering::Relaxed),
        };
    }
}

/// Starts relaying what the participant with GUID prefix `prefix` multicasts on
/// `domain_id` to `peers`:
/// - discovery traffic (group port `7400 + 250 d`), with SPDP announcements stripped of
///   their multicast locators, to the metatraffic unicast ports of participant ids
///   `0..PARTICIPANTS_PER_PEER` on each peer;
/// - user traffic (group port `7401 + 250 d`: new samples and heartbeats RustDDS sends
///   to readers that advertise a multicast locator), unchanged, to the unicast locators
///   of the readers discovered on the peers, which `peer_readers` lists (asked twice a
///   second).
pub fn start(
    domain_id: u16,
    prefix: [u8; 12],
    peers: &[Ipv4Addr],
    peer_readers: impl Fn() -> Vec<SocketAddrV4> + Send + 'static,
) -> Result<StaticPeerRelay, StaticPeerError> {
    // With no multicast interface, or none that takes the join, listen_group says so.
    let interfaces = multicast_interfaces();
    let meta_port = spdp_multicast_port(domain_id);
    let meta = listen_group(meta_port, &interfaces, peers)?;
    let user = listen_group(meta_port + 1, &interfaces, peers)?;
    let send = UdpSocket::bind((Ipv4Addr::UNSPECIFIED, 0))
        .map_err(|e| StaticPeerError::Listen { port: 0, source: e })?;
    let send2 = send
        .try_clone()
        .map_err(|e| StaticPeerError::Listen { port: 0, source: e })?;
    let meta_targets: Vec<SocketAddrV4> = peers
        .iter()
        .flat_map(|p| {
            (0..PARTICIPANTS_PER_PEER)
                .map(move |pid| SocketAddrV4::new(*p, spdp_unicast_port(domain_id, pid)))
        })
        .collect();
    let stop = Arc::new(AtomicBool::new(false));
    let counts = Arc::new(RelayCounts::default());
    tracing::info!(peers = ?peers, interfaces = ?interfaces, "static peers: relaying this participant's multicast to the peers by unicast");
    let spawn = |name: &str, f: Box<dyn FnOnce() + Send>| {
        std::thread::Builder::new()
            .name(name.into())
            .spawn(f)
            .map_err(|e| StaticPeerError::Listen { port: 0, source: e })
    };
    let (stop_m, counts_m) = (stop.clone(), counts.clone());
    let meta_thread = spawn(
        "static-peers-discovery",
        Box::new(move || {
            let mut buf = vec![0u8; 65536];
            let mut recent = RecentlySent::new();
            // The participant announces itself every 10 s (and at once to participants it
            // hears of); a peer that was not listening yet would wait for the next one.
            // The relay repeats the latest announcement every second instead.
            let mut latest: Option<(Vec<u8>, Instant)> = None;
            while !stop_m.load(Ordering::Relaxed) {
                if let Some((a, sent)) = latest.as_mut() {
                    if sent.elapsed() >= REANNOUNCE {
                        send_all(&send, a, &meta_targets, &counts_m);
                        *sent = Instant::now();
                    }
                }
                let Ok(n) = meta.recv(&mut buf) else {
                    continue; // read timeout: look at the stop flag
                };
                let d = &buf[..n];
                if !is_from_participant(d, &prefix) || !recent.first(d) {
                    continue;
                }
                match strip_multicast_locators(d) {
                    Some(stripped) => {
                        let heard = counts_m.announcements.fetch_add(1, Ordering::Relaxed) + 1;
                        tracing::debug!(bytes = n, heard, "static peers: relaying an announcement");
                        send_all(&send, &stripped, &meta_targets, &counts_m);
                        latest = Some((stripped, Instant::now()));
                    }
                    None => {
                        counts_m.discovery.fetch_add(1, Ordering::Relaxed);
                        send_all(&send, d, &meta_targets, &counts_m);
                    }
                }
            }
        }),
    )?;
    let (stop_u, counts_u) = (stop.clone(), counts.clone());
    let user_thread = spawn(
        "static-peers-user",
        Box::new(move || {
            let mut buf = vec![0u8; 65536];
            let mut recent = RecentlySent::new();
            let mut targets: Vec<SocketAddrV4> = vec![];
            let mut asked: Option<Instant> = None;
            while !stop_u.load(Ordering::Relaxed) {
                if asked.is_none_or(|t| t.elapsed() > Duration::from_millis(500)) {
                    targets = peer_readers();
                    targets.sort();
                    targets.dedup();
                    asked = Some(Instant::now());
                }
                let Ok(n) = user.recv(&mut buf) else {
                    continue;
                };
                let d = &buf[..n];
                if !is_from_participant(d, &prefix) || !recent.first(d) {
                    continue;
                }
                counts_u.user.fetch_add(1, Ordering::Relaxed);
                send_all(&send2, d, &targets, &counts_u);
            }
        }),
    )?;
    Ok(StaticPeerRelay {
        stop,
        counts,
        threads: vec![meta_thread, user_thread],
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ports_follow_rtps_defaults() {
        // RTPS 9.6.2.3 with PB 7400, DG 250, PG 2, d0 0, d1 10.
        assert_eq!(spdp_multicast_port(0), 7400);
        assert_eq!(spdp_unicast_port(0, 0), 7410);
        assert_eq!(spdp_unicast_port(0, 3), 7416);
        assert_eq!(spdp_multicast_port(42), 17900);
        assert_eq!(spdp_unicast_port(42, 1), 17912);
    }

    /// An SPDP announcement as RustDDS 0.15 sends it (captured on the test link of
    /// `brake_plant_sim/node/tests/it/across_hosts.rs`): one DATA submessage.
    const ANNOUNCEMENT: &[u8] = include_bytes!("../tests/data/spdp_announcement_rustdds.bin");

    /// The parameter ids of the first SPDP DATA's payload, by walking the message.
    fn payload_pids(m: &[u8]) -> Vec<u16> {
        let mut at = 20;
        loop {
            let (id, flags) = (m[at], m[at + 1]);
            let len = u16::from_le_bytes([m[at + 2], m[at + 3]]) as usize;
            assert_eq!(flags & 1, 1, "fixture is little-endian");
            if id == DATA {
                let body = &m[at + 4..at + 4 + len];
                let mut p = 4 + u16::from_le_bytes([body[2], body[3]]) as usize + 4;
                let mut pids = vec![];
                loop {
                    let pid = u16::from_le_bytes([body[p], body[p + 1]]);
                    let plen = u16::from_le_bytes([body[p + 2], body[p + 3]]) as usize;
                    pids.push(pid);
                    if pid == PID_SENTINEL {
                        assert_eq!(p + 4, body.len(), "list ends with the submessage");
                        return pids;
                    }
                    p += 4 + plen;
                }
            }
            at += 4 + len;
        }
    }

    #[test]
    fn relayed_announcements_lose_their_multicast_locators_only() {
        let before = payload_pids(ANNOUNCEMENT);
        assert!(before.contains(&PID_METATRAFFIC_MULTICAST_LOCATOR));
        assert!(before.contains(&PID_DEFAULT_MULTICAST_LOCATOR));
        let out = strip_multicast_locators(ANNOUNCEMENT).expect("an SPDP message");
        let after = payload_pids(&out);
        let kept: Vec<u16> = before
            .iter()
            .copied()
            .filter(|p| {
                ![
                    PID_METATRAFFIC_MULTICAST_LOCATOR,
                    PID_DEFAULT_MULTICAST_LOCATOR,
                ]
                .contains(p)
            })
            .collect();
        assert_eq!(after, kept, "every other parameter, in order");
        // Metatraffic and default unicast locators (0x0032, 0x0031) stay.
        assert!(after.contains(&0x0032) && after.contains(&0x0031));
        // Two multicast locators of 4 + 24 bytes each are gone; the RTPS header is
        // unchanged and the DATA submessage's length is 56 bytes shorter.
        assert_eq!(
            out.len(),
            ANNOUNCEMENT.len() - before.iter().filter(|p| !kept.contains(p)).count() * 28
        );
        assert_eq!(out[..22], ANNOUNCEMENT[..22]);
        let len = |m: &[u8]| u16::from_le_bytes([m[22], m[23]]);
        assert_eq!(len(&out) + 56, len(ANNOUNCEMENT));
        // Stripping again changes nothing.
        assert_eq!(strip_multicast_locators(&out).unwrap(), out);
    }

    #[test]
    fn damaged_announcements_are_dropped_not_panicked_on() {
        for cut in 0..ANNOUNCEMENT.len() {
            let _ = strip_multicast_locators(&ANNOUNCEMENT[..cut]);
        }
        for i in 0..ANNOUNCEMENT.len() {
            for bit in 0..8 {
                let mut m = ANNOUNCEMENT.to_vec();
                m[i] ^= 1 << bit;
                let _ = strip_multicast_locators(&m);
            }
        }
        // Not RTPS, or RTPS without an SPDP DATA: not relayed.
        assert!(strip_multicast_locators(b"RTPX0000000000000000").is_none());
        assert!(strip_multicast_locators(&ANNOUNCEMENT[..32]).is_none());
    }

    #[test]
    fn only_own_rtps_messages_are_relayed() {
        let prefix = [1, 15, 0xaa, 2, 3, 4, 5, 6, 7, 8, 9, 10];
        let mut m = b"RTPS\x02\x04\x01\x0f".to_vec();
        m.extend_from_slice(&prefix);
        m.extend_from_slice(&[0x15, 0x05, 0, 0]);
        assert!(is_from_participant(&m, &prefix));
        let mut other = prefix;
        other[11] ^= 1;
        assert!(!is_from_participant(&m, &other));
        assert!(!is_from_participant(&m[..19], &prefix), "too short");
        let mut not_rtps = m.clone();
        not_rtps[0] = b'X';
        assert!(!is_from_participant(&not_rtps, &prefix));
    }
}
