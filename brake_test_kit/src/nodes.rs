//! The node processes of a test and the directory their logs go to: started from the
//! workspace's binaries, killed and reaped when the test ends, also when it panics, so a
//! failing test leaves no node running and no zombie.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

/// Processes killed (SIGKILL) and reaped on drop, in the order they were added.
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
        for c in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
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
    fn a_group_kills_and_reaps_its_processes_on_drop() {
        let child = Command::new("sleep").arg("60").spawn().unwrap();
        let pid = child.id();
        drop(Procs::from(vec![child]));
        // Reaped: no /proc entry left (not even a zombie's).
        assert!(!Path::new(&format!("/proc/{pid}")).exists(), "pid {pid}");
    }
}
