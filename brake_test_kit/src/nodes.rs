//! The node processes of a test and the directory their logs go to: started from the
//! workspace's binaries, stopped and reaped when the test ends, also when it panics, so a
//! failing test leaves no node running and no zombie.

use nix::sys::signal::{kill, Signal};
use nix::unistd::Pid;
use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// How long [`Procs`] gives its processes after SIGINT before it kills them: the nodes
/// stop their loops and write their summaries in well under a second.
pub const STOP_GRACE: Duration = Duration::from_secs(2);

/// Processes stopped and reaped on drop: SIGINT to every one still running (so nodes
/// write their summaries and finish their bags), up to [`STOP_GRACE`] for them to exit,
/// then SIGKILL to what is left.
#[derive(Debug, Default)]
pub struct Procs(pub Vec<Child>);

impl Procs {
    /// An empty group.
    pub fn new() -> Self {
        Procs(Vec::new())
    }

    /// Adds `child` to the group.
    pub fn push(&mut self, child: Child) {
        self.0.push(child);
    }
}

impl From<Vec<Child>> for Procs {
    fn from(children: Vec<Child>) -> Self {
        Procs(children)
    }
}

impl Drop for Procs {
    fn drop(&mut self) {
        // All at once, so the group takes one grace period, not one per process.
        for c in &mut self.0 {
            send_sigint(c);
        }
        let deadline = Instant::now() + STOP_GRACE;
        for c in &mut self.0 {
            if wait_until(c, deadline).is_none() {
                let _ = c.kill();
                let _ = c.wait();
            }
        }
    }
}

/// SIGINT to `child` unless it has exited (a reaped child's pid may belong to another
/// process by now; an unreaped one's cannot).
fn send_sigint(child: &mut Child) {
    if let (Ok(None), Ok(pid)) = (child.try_wait(), i32::try_from(child.id())) {
        let _ = kill(Pid::from_raw(pid), Signal::SIGINT);
    }
}

/// Polls `child` until it exits (its status) or `deadline` passes (`None`).
fn wait_until(child: &mut Child, deadline: Instant) -> Option<ExitStatus> {
    loop {
        if let Ok(Some(status)) = child.try_wait() {
            return Some(status);
        }
        if Instant::now() >= deadline {
            return None;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Stops `child` as a user would (SIGINT) and waits up to `grace` for it to exit. Returns
/// its exit status, or `None` when it did not stop in time: then it has been killed
/// (SIGKILL) and reaped, so a test that expects a clean stop fails instead of hanging.
pub fn interrupt(child: &mut Child, grace: Duration) -> Option<ExitStatus> {
    send_sigint(child);
    let status = wait_until(child, Instant::now() + grace);
    if status.is_none() {
        let _ = child.kill();
        let _ = child.wait();
    }
    status
}

/// Starts workspace binary `bin` (see [`crate::netns::sibling_binary`]) with `args`,
/// stdout discarded and stderr (where the nodes log) written to `log`.
pub fn spawn_node(bin: &str, args: &[&str], log: &Path) -> Child {
    node_command(bin, args, log)
        .spawn()
        .unwrap_or_else(|e| panic!("starting {bin}: {e}"))
}

/// The command [`spawn_node`] runs, for a test that adds environment variables first.
pub fn node_command(bin: &str, args: &[&str], log: &Path) -> Command {
    let f = std::fs::File::create(log)
        .unwrap_or_else(|e| panic!("creating log {}: {e}", log.display()));
    let mut c = Command::new(crate::netns::sibling_binary(bin));
    c.args(args).stdout(Stdio::null()).stderr(f);
    c
}

/// Runs `exe` with `args` until it ends, for a node that should refuse to start: returns
/// its exit code and stderr. Fails the test when it was killed by a signal or panicked:
/// either way its error path did not run to the end. `RUST_BACKTRACE=1` puts a panic's
/// backtrace into the failure message.
pub fn exit_code_and_stderr<I, S>(exe: impl AsRef<OsStr>, args: I) -> (i32, String)
where
    I: IntoIterator<Item = S>,
    S: AsRef<OsStr>,
{
    let exe = exe.as_ref();
    let out = Command::new(exe)
        .args(args)
        .env("RUST_BACKTRACE", "1")
        .output()
        .unwrap_or_else(|e| panic!("running {}: {e}", exe.to_string_lossy()));
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    let code = out
        .status
        .code()
        .unwrap_or_else(|| panic!("killed by a signal: {:?}\n{stderr}", out.status));
    assert!(!stderr.contains("panicked"), "{stderr}");
    (code, stderr)
}

/// A test's own scratch directory (a [`tempfile::TempDir`] named `brake_<tag>_…`): removed
/// when dropped after a passing test, kept (and its path printed to stderr) when dropped
/// while the thread panics, so a failed run's logs can be read afterwards. A test run
/// through [`crate::netns::rerun_test_in_netns`] gets that line in its failure message.
#[derive(Debug)]
pub struct Scratch {
    dir: Option<tempfile::TempDir>,
}

/// A fresh, empty [`Scratch`] directory for tag `tag`.
pub fn scratch(tag: &str) -> Scratch {
    let dir = tempfile::Builder::new()
        .prefix(&format!("brake_{tag}_"))
        .tempdir()
        .unwrap_or_else(|e| panic!("creating a scratch directory for {tag}: {e}"));
    Scratch { dir: Some(dir) }
}

impl Scratch {
    /// The directory.
    pub fn path(&self) -> &Path {
        self.dir.as_ref().expect("present until drop").path()
    }

    /// `self.path().join(p)`.
    pub fn join(&self, p: impl AsRef<Path>) -> PathBuf {
        self.path().join(p)
    }
}

impl std::ops::Deref for Scratch {
    type Target = Path;
    fn deref(&self) -> &Path {
        self.path()
    }
}

impl AsRef<Path> for Scratch {
    fn as_ref(&self) -> &Path {
        self.path()
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        if let Some(d) = self.dir.take() {
            if std::thread::panicking() {
                eprintln!("test failed: its files are kept in {}", d.keep().display());
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_scratch_dir_is_removed_after_a_passing_test() {
        let s = scratch("kit_pass");
        let p = s.to_path_buf();
        std::fs::write(s.join("x.log"), "x").unwrap();
        assert!(p.join("x.log").exists());
        drop(s);
        assert!(!p.exists(), "{} still there", p.display());
    }

    #[test]
    fn a_scratch_dir_is_kept_when_the_test_panics() {
        let (tx, rx) = std::sync::mpsc::channel();
        let r = std::thread::spawn(move || {
            let s = scratch("kit_fail");
            tx.send(s.to_path_buf()).unwrap();
            panic!("the test failed");
        })
        .join();
        assert!(r.is_err());
        let p = rx.recv().unwrap();
        assert!(p.is_dir(), "{} was removed", p.display());
        std::fs::remove_dir_all(&p).unwrap();
    }

    #[test]
    fn exit_code_and_stderr_of_a_process_that_ends() {
        let (code, err) = exit_code_and_stderr("sh", ["-c", "echo refused >&2; exit 3"]);
        assert_eq!((code, err.trim()), (3, "refused"));
    }

    #[test]
    fn a_group_kills_and_reaps_its_processes_on_drop() {
        let child = Command::new("sleep").arg("60").spawn().unwrap();
        let pid = child.id();
        drop(Procs::from(vec![child]));
        // Reaped: no /proc entry left (not even a zombie's).
        assert!(!Path::new(&format!("/proc/{pid}")).exists(), "pid {pid}");
    }

    /// `sh -c script`, once sh runs the loop that `script` ends in (its first child is
    /// up), so the traps it set before are in place when the test signals it.
    fn looping_sh(script: &str) -> Child {
        let child = Command::new("sh").args(["-c", script]).spawn().unwrap();
        let pid = child.id();
        let deadline = Instant::now() + Duration::from_secs(10);
        while !std::fs::read_to_string(format!("/proc/{pid}/task/{pid}/children"))
            .is_ok_and(|c| !c.trim().is_empty())
        {
            assert!(Instant::now() < deadline, "sh -c never started its loop");
            std::thread::sleep(Duration::from_millis(5));
        }
        child
    }

    /// A shell that, like a node, does its closing work on SIGINT and then exits 0.
    fn stops_on_sigint(marker: &Path) -> Child {
        looping_sh(&format!(
            "trap 'echo stopped > \"{}\"; exit 0' INT; while :; do sleep 0.02; done",
            marker.display()
        ))
    }

    /// A shell that ignores SIGINT.
    fn ignores_sigint() -> Child {
        looping_sh("trap '' INT; while :; do sleep 0.02; done")
    }

    #[test]
    fn a_group_interrupts_before_it_kills_so_nodes_can_finish() {
        let s = scratch("kit_sigint");
        let marker = s.join("stopped");
        drop(Procs::from(vec![stops_on_sigint(&marker)]));
        // SIGKILL alone would have left no file.
        assert_eq!(std::fs::read_to_string(&marker).unwrap().trim(), "stopped");
    }

    #[test]
    fn a_process_that_ignores_sigint_is_killed_and_reaped_after_the_grace() {
        let child = ignores_sigint();
        let pid = child.id();
        drop(Procs::from(vec![child]));
        assert!(!Path::new(&format!("/proc/{pid}")).exists(), "pid {pid}");
    }

    #[test]
    fn interrupt_returns_the_exit_status_of_a_clean_stop_and_none_for_a_hang() {
        let s = scratch("kit_interrupt");
        let mut clean = stops_on_sigint(&s.join("stopped"));
        let status = interrupt(&mut clean, Duration::from_secs(10));
        assert!(status.is_some_and(|st| st.success()), "{status:?}");
        let mut stuck = ignores_sigint();
        let pid = stuck.id();
        assert_eq!(interrupt(&mut stuck, Duration::from_millis(200)), None);
        assert!(!Path::new(&format!("/proc/{pid}")).exists(), "pid {pid}");
    }
}
