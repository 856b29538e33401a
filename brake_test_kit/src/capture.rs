//! A packet capture of the loopback interface (an `AF_PACKET` raw socket, no tcpdump), for
//! tests that look at what crosses the wire. Use it only inside the private namespace of
//! [`crate::netns::rerun_test_in_netns`] (it needs `CAP_NET_RAW`, which the namespace's
//! root has).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// A running capture: every frame seen on the interface (loopback shows each datagram
/// twice, going out and coming in), up to a byte limit.
pub struct Capture {
    stop: Arc<AtomicBool>,
    thread: std::thread::JoinHandle<Vec<Vec<u8>>>,
}

/// The frames of a stopped capture.
pub struct Frames(pub Vec<Vec<u8>>);

impl Frames {
    /// How many frames hold `needle` anywhere in their bytes.
    pub fn count(&self, needle: &[u8]) -> usize {
        self.0
            .iter()
            .filter(|f| f.windows(needle.len()).any(|w| w == needle))
            .count()
    }

    /// How many frames hold `needle` and none of `except`.
    pub fn count_except(&self, needle: &[u8], except: &[&[u8]]) -> usize {
        let has = |f: &[u8], n: &[u8]| f.windows(n.len()).any(|w| w == n);
        self.0
            .iter()
            .filter(|f| has(f, needle) && !except.iter().any(|e| has(f, e)))
            .count()
    }

    /// All bytes captured.
    pub fn bytes(&self) -> usize {
        self.0.iter().map(Vec::len).sum()
    }
}

impl Capture {
    /// Starts capturing on interface `iface` (e.g. "lo"), keeping at most `limit` bytes.
    pub fn start(iface: &str, limit: usize) -> std::io::Result<Self> {
        let fd = open(iface)?;
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let thread = std::thread::spawn(move || {
            let mut frames = Vec::new();
            let mut kept = 0usize;
            let mut buf = vec![0u8; 65_536];
            while !flag.load(Ordering::Relaxed) {
                // SAFETY: `buf` is valid for its length; `fd` is our open socket.
                let n = unsafe { libc::recv(fd, buf.as_mut_ptr().cast(), buf.len(), 0) };
                if n > 0 && kept < limit {
                    kept += n as usize;
                    frames.push(buf[..n as usize].to_vec());
                }
            }
            // SAFETY: closing the socket this thread owns.
            unsafe { libc::close(fd) };
            frames
        });
        Ok(Self { stop, thread })
    }

    /// Stops the capture (within its 100 ms receive timeout) and returns the frames.
    pub fn stop(self) -> Frames {
        self.stop.store(true, Ordering::Relaxed);
        Frames(self.thread.join().expect("the capture thread"))
    }
}

fn open(iface: &str) -> std::io::Result<libc::c_int> {
    let err = std::io::Error::last_os_error;
    let proto = (libc::ETH_P_ALL as u16).to_be() as libc::c_int;
    // SAFETY: plain socket(2); the result is checked.
    let fd = unsafe { libc::socket(libc::AF_PACKET, libc::SOCK_RAW, proto) };
    if fd < 0 {
        return Err(err());
    }
    let name = std::ffi::CString::new(iface)
        .map_err(|_| std::io::Error::other("interface name with a NUL byte"))?;
    // SAFETY: `name` is a valid C string.
    let index = unsafe { libc::if_nametoindex(name.as_ptr()) };
    if index == 0 {
        let e = err();
        // SAFETY: closing the socket opened above.
        unsafe { libc::close(fd) };
        return Err(e);
    }
    // SAFETY: sockaddr_ll is plain data; zeroed is a valid start.
    let mut addr: libc::sockaddr_ll = unsafe { std::mem::zeroed() };
    addr.sll_family = libc::AF_PACKET as u16;
    addr.sll_protocol = proto as u16;
    addr.sll_ifindex = index as i32;
    let timeout = libc::timeval {
        tv_sec: 0,
        tv_usec: 100_000,
    };
    // SAFETY: the pointers and lengths describe the structs above.
    let ok = unsafe {
        libc::bind(
            fd,
            (&addr as *const libc::sockaddr_ll).cast(),
            std::mem::size_of::<libc::sockaddr_ll>() as u32,
        ) == 0
            && libc::setsockopt(
                fd,
                libc::SOL_SOCKET,
                libc::SO_RCVTIMEO,
                (&timeout as *const libc::timeval).cast(),
                std::mem::size_of::<libc::timeval>() as u32,
            ) == 0
    };
    if !ok {
        let e = err();
        // SAFETY: closing the socket opened above.
        unsafe { libc::close(fd) };
        return Err(e);
    }
    Ok(fd)
}
