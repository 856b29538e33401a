//! The peer DDS the benchmarks measure the loop against, in the same namespace and the
//! same run: Cyclone DDS's `ddsperf` (Debian `cyclonedds-tools`), `ping 2kHz` against `pong`,
//! reliable (ddsperf's default; its ping/pong readers keep the last sample), 32-byte
//! samples (a `SupportingForce` is 32 bytes of CDR). Its own domain, so the two stacks do
//! not discover each other.
//!
//! Both stacks' figures are cut the same way: per-second windows, each with its p50, p99
//! and max, summarised as the median of the windows' p50, the median of their p99 and
//! the largest max. ddsperf prints one line per window; ours are cut from the send times.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Round-trip times of per-second windows [ms], and how many round trips they hold.
#[derive(Debug, Default, Clone)]
pub struct Windows {
    pub p50: Vec<f64>,
    pub p99: Vec<f64>,
    pub max: Vec<f64>,
    /// Round trips per window.
    pub counts: Vec<u64>,
}

/// The `p` quantile of `v` by nearest rank (`p` = 1 is the max); NaN if empty. Sorts `v`.
pub fn quantile(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        return f64::NAN;
    }
    v[((v.len() - 1) as f64 * p).round() as usize]
}

fn median(v: &[f64]) -> f64 {
    quantile(&mut v.to_vec(), 0.5)
}

impl Windows {
    /// Windows of our samples, `(send time [ns, monotonic], round trip [ms])`: whole seconds
    /// from the first sample's send time; a last partial window is left out.
    pub fn of_samples(samples: &[(i64, f64)]) -> Windows {
        let mut w = Windows::default();
        let Some(t0) = samples.iter().map(|s| s.0).min() else {
            return w;
        };
        let last = samples.iter().map(|s| s.0).max().unwrap_or(t0);
        let whole = (last - t0) / 1_000_000_000;
        let mut by_second = vec![Vec::new(); whole as usize];
        for &(t, rtt) in samples {
            let k = ((t - t0) / 1_000_000_000) as usize;
            if let Some(b) = by_second.get_mut(k) {
                b.push(rtt);
            }
        }
        for mut b in by_second.into_iter().filter(|b| !b.is_empty()) {
            w.counts.push(b.len() as u64);
            w.p50.push(quantile(&mut b, 0.5));
            w.p99.push(quantile(&mut b, 0.99));
            w.max.push(quantile(&mut b, 1.0));
        }
        w
    }

    /// The windows `ddsperf ping` printed, e.g.
    /// `[8024] 2.000  vm:8014 size 32 mean 98.5us min 37.1us 50% 69.0us 90% 133.3us 99% 698.9us max 1988.0us cnt 1918`,
    /// keeping those that end after `skip_until` [s] of its run (the first one holds the
    /// matching). Lines of another shape (participants, CPU, timeouts) are skipped.
    ///
    /// ddsperf prints *half* the round trip: its pong listener records `(t_now -
    /// source_timestamp) / 2`, an estimate of the one-way latency (`process_pong` in
    /// Cyclone's `src/tools/ddsperf/ddsperf.c`). Each figure is doubled here, so that
    /// both stacks' windows hold whole round trips. (A scheduler trace agrees: one
    /// ddsperf round trip spans ping's write, pong's receive thread and ping's receive
    /// thread, about twice the printed figure; and halved, ddsperf's round trip came out
    /// shorter than a raw UDP ping-pong on the same loopback.)
    pub fn of_ddsperf(out: &str, skip_until: f64) -> Windows {
        let mut w = Windows::default();
        for line in out.lines() {
            let f: Vec<&str> = line.split_whitespace().collect();
            let Some(end_s) = f.get(1).and_then(|s| s.parse::<f64>().ok()) else {
                continue;
            };
            let after = |key: &str| {
                f.iter()
                    .position(|x| *x == key)
                    .and_then(|i| f.get(i + 1))
                    .copied()
            };
            let ms = |key: &str| {
                after(key)
                    .and_then(|v| v.strip_suffix("us"))
                    .and_then(|v| v.parse::<f64>().ok())
                    .map(|half_us| 2.0 * half_us * 1e-3)
            };
            let (Some(p50), Some(p99), Some(max), Some(cnt)) = (
                ms("50%"),
                ms("99%"),
                ms("max"),
                after("cnt").and_then(|c| c.parse::<u64>().ok()),
            ) else {
                continue;
            };
            if end_s <= skip_until {
                continue;
            }
            w.p50.push(p50);
            w.p99.push(p99);
            w.max.push(max);
            w.counts.push(cnt);
        }
        w
    }

    /// Round trips in all windows.
    pub fn count(&self) -> u64 {
        self.counts.iter().sum()
    }

    /// Keeps the first `n` windows.
    pub fn truncate(&mut self, n: usize) {
        self.counts.truncate(n);
        self.p50.truncate(n);
        self.p99.truncate(n);
        self.max.truncate(n);
    }

    pub fn median_p50(&self) -> f64 {
        median(&self.p50)
    }

    pub fn median_p99(&self) -> f64 {
        median(&self.p99)
    }

    pub fn worst_max(&self) -> f64 {
        self.max.iter().copied().fold(f64::NAN, f64::max)
    }
}

/// CPU time process `pid` has used so far [s] (user + system, from `/proc/<pid>/stat`).
pub fn cpu_seconds(pid: u32) -> Option<f64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // Fields after the command name, which is in parentheses and may hold spaces.
    let rest = &stat[stat.rfind(')')? + 1..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    // utime and stime are fields 14 and 15 of the whole line, 12 and 13 after the name.
    let ticks: u64 = f.get(11)?.parse::<u64>().ok()? + f.get(12)?.parse::<u64>().ok()?;
    // SAFETY: sysconf has no preconditions; it only reads a configuration value.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    (hz > 0).then(|| ticks as f64 / hz as f64)
}

/// Share of one core process `pid` uses while `f` runs [%]; NaN if it cannot be read.
pub fn cpu_share_during<T>(pid: u32, f: impl FnOnce() -> T) -> (T, f64) {
    let (c0, t0) = (cpu_seconds(pid), Instant::now());
    let out = f();
    let share = match (c0, cpu_seconds(pid)) {
        (Some(a), Some(b)) => 100.0 * (b - a) / t0.elapsed().as_secs_f64(),
        _ => f64::NAN,
    };
    (out, share)
}

/// One ddsperf run: its windows and each side's CPU over the measured windows.
pub struct PeerRun {
    pub windows: Windows,
    /// Share of one core [%].
    pub ping_cpu: f64,
    pub pong_cpu: f64,
}

/// Runs `ddsperf pong` and `ddsperf ping 2kHz size 32` for 1 s of matching plus `seconds`
/// measured windows, under `SCHED_FIFO` `fifo` (0: the normal scheduler) like the nodes.
/// Their output goes to `logs`. The error says why there is no peer figure.
pub fn run(seconds: f64, fifo: i64, logs: &Path) -> Result<PeerRun, String> {
    let windows = seconds.ceil().max(1.0) as u64;
    let cmd = |args: &[String]| {
        let mut c = if fifo > 0 {
            let mut c = Command::new("chrt");
            c.args(["-f", &fifo.to_string(), "ddsperf"]);
            c
        } else {
            Command::new("ddsperf")
        };
        // Domain 1: ours run on 0.
        c.args(["-i", "1"]).args(args);
        c
    };
    let file =
        |name: &str| std::fs::File::create(logs.join(name)).map_err(|e| format!("{}: {e}", name));
    let mut pong = cmd(&["-D".into(), (windows + 3).to_string(), "pong".into()])
        .stdout(file("ddsperf_pong.log")?)
        .stderr(Stdio::null())
        .spawn()
        .map_err(|e| format!("starting ddsperf pong (cyclonedds-tools): {e}"))?;
    std::thread::sleep(Duration::from_millis(300));
    let ping_args: Vec<String> = [
        "-D",
        &(windows + 2).to_string(),
        "ping",
        "2kHz",
        "size",
        "32",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let ping = cmd(&ping_args)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn();
    let ping = match ping {
        Ok(p) => p,
        Err(e) => {
            let _ = pong.kill();
            let _ = pong.wait();
            return Err(format!("starting ddsperf ping: {e}"));
        }
    };
    // CPU over the windows that count: from the end of the first (matching) one.
    std::thread::sleep(Duration::from_secs(1));
    let ids = (ping.id(), pong.id());
    let ((_, pong_cpu), ping_cpu) = cpu_share_during(ids.0, || {
        cpu_share_during(ids.1, || {
            std::thread::sleep(Duration::from_secs_f64(windows as f64))
        })
    });
    let out = ping
        .wait_with_output()
        .map_err(|e| format!("ddsperf ping: {e}"))?;
    let _ = pong.wait();
    let text = String::from_utf8_lossy(&out.stdout);
    let _ = std::fs::write(logs.join("ddsperf_ping.log"), text.as_bytes());
    let mut w = Windows::of_ddsperf(&text, 1.0);
    // As many windows as ours: ddsperf may print one more before it exits.
    w.truncate(windows as usize);
    if w.p50.is_empty() {
        return Err(format!(
            "ddsperf ping printed no latency windows ({}); its output is in {}",
            out.status,
            logs.join("ddsperf_ping.log").display()
        ));
    }
    Ok(PeerRun {
        windows: w,
        ping_cpu,
        pong_cpu,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ddsperf_windows_are_read_and_the_matching_window_skipped() {
        let out = "\
1797560864.020318 [0]    ddsperf: selected interface \"lo\" is not multicast-capable
[8024] participant vm:8014: new
[8024] 1.000  vm:8014 size 32 mean 98.381us min 40.150us 50% 69.074us 90% 135.563us 99% 782.045us max 1633.692us cnt 1885
[8024] 1.000  rss:7.3MB vcsw:3782 ivcsw:629 ddsperf:4%+13% recvUC:4%+4%
[8024] 2.000  vm:8014 size 32 mean 98.522us min 37.054us 50% 69.049us 90% 133.304us 99% 698.895us max 1987.972us cnt 1918
[8024] ping timed out (total 276 times) ... sending new ping
[8024] 3.000  vm:8014 size 32 mean 104.718us min 33.843us 50% 59.881us 90% 133.335us 99% 1085.455us max 2373.064us cnt 1838
";
        let w = Windows::of_ddsperf(out, 1.0);
        assert_eq!(w.count(), 1918 + 1838);
        assert_eq!(w.p50.len(), 2);
        // The printed 698.895 us is half the round trip.
        assert!((w.p99[0] - 2.0 * 0.698895).abs() < 1e-12);
        // Median of two windows by nearest rank: the upper one (rank 0.5 rounds to 1).
        assert!((w.median_p50() - 2.0 * 0.069049).abs() < 1e-12);
        assert!((w.worst_max() - 2.0 * 2.373064).abs() < 1e-12);
    }

    #[test]
    fn our_samples_are_cut_into_whole_seconds() {
        // 2.5 s of samples every 1 ms: 1 000 ms of 1.0, 1 000 of 2.0, then 500 of 9.0 left
        // out (a partial window), except that one 5.0 in the second window is its max.
        let mut s: Vec<(i64, f64)> = (0..2500)
            .map(|k| {
                let rtt = match k {
                    0..1000 => 1.0,
                    1000..2000 => 2.0,
                    _ => 9.0,
                };
                (7 + k * 1_000_000, rtt)
            })
            .collect();
        s[1500].1 = 5.0;
        let w = Windows::of_samples(&s);
        assert_eq!(w.p50, vec![1.0, 2.0]);
        assert_eq!(w.max, vec![1.0, 5.0]);
        assert_eq!(w.count(), 2000);
        let mut one = w.clone();
        one.truncate(1);
        assert_eq!((one.count(), one.max.clone()), (1000, vec![1.0]));
    }

    #[test]
    fn cpu_time_of_this_process_grows_while_it_works() {
        let pid = std::process::id();
        let (_, share) = cpu_share_during(pid, || {
            let t = Instant::now();
            let mut x = 0u64;
            while t.elapsed() < Duration::from_millis(300) {
                x = x.wrapping_mul(31).wrapping_add(1);
            }
            std::hint::black_box(x)
        });
        // A busy loop on one thread: about 100 % of one core; a loaded host gives less,
        // the 10 ms tick granularity adds +-3 points on 300 ms.
        assert!(share > 20.0 && share < 110.0, "{share} %");
    }
}
