//! Private network namespaces for everything that opens DDS in tests and benchmarks: only
//! loopback, so discovery never reaches the machine's real interfaces.

use std::process::Command;

/// Environment variable that marks a process already inside its private namespace.
pub const IN_NETNS: &str = "BRAKE_IN_PRIVATE_NETNS";

/// True when this process runs in the private namespace made by [`rerun_test_in_netns`].
pub fn inside() -> bool {
    std::env::var_os(IN_NETNS).is_some()
}

/// Re-runs the current test binary's test `test_name` inside `unshare -n` with loopback up,
/// and panics with its output if it fails. Call at the top of a test; when it returns
/// `true` the caller is the inner run and does the work, when `false` the outer run is done.
///
/// `module` is the caller's `module_path!()`: in a test binary made of modules
/// (`tests/it/main.rs`), the test's full name is its module path below the crate root.
pub fn rerun_test_in_netns(module: &str, test_name: &str) -> bool {
    rerun_test_isolated(module, test_name, &Isolation::default())
}

/// The longest an inner run may take [s]: a hung DDS test then fails (timeout's exit code
/// 124) instead of holding CI until its own limit.
const INNER_LIMIT_S: u32 = 600;

/// Serialises the namespaced runs of one test binary.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// What else the inner run of [`rerun_test_isolated`] gets besides its own network.
#[derive(Debug, Clone, Copy, Default)]
pub struct Isolation<'a> {
    /// A private mount table too (`unshare -m`), e.g. for a small tmpfs.
    pub private_mounts: bool,
    /// Shell commands run inside the namespaces before the test (after `lo` is up).
    pub setup: &'a str,
}

/// [`rerun_test_in_netns`] with more isolation.
pub fn rerun_test_isolated(module: &str, test_name: &str, iso: &Isolation) -> bool {
    if inside() {
        return true;
    }
    // One namespaced run at a time per test binary: each runs whole DDS loops, and with a
    // package's tests in one binary libtest would otherwise run several side by side on
    // the machine's two cores (a two-unit launch then lost a unit's last steps).
    let _serial = SERIAL
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner());
    let test_name = &test_path(module, test_name);
    let exe = std::env::current_exe().expect("test executable path");
    let setup = if iso.setup.is_empty() {
        String::new()
    } else {
        format!("{}; ", iso.setup)
    };
    let script = format!(
        "set -e; ip link set lo up; {setup}exec timeout -k 10 {INNER_LIMIT_S} \"{}\" --exact {} --nocapture --test-threads 1",
        exe.display(),
        test_name
    );
    let mut flags = vec!["-n"];
    if iso.private_mounts {
        flags.push("-m");
    }
    let out = Command::new("unshare")
        .args(flags)
        .args(["sh", "-c", &script])
        .env(IN_NETNS, "1")
        .output()
        .expect("running unshare (needs root or user namespaces)");
    let raw = String::from_utf8_lossy(&out.stdout);
    let stdout = indented(&raw);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{test_name} inside the private namespace failed\n--- stdout\n{stdout}\n--- stderr (last 6000 bytes)\n{}", &stderr[stderr.len().saturating_sub(6000)..]);
    assert!(
        raw.contains("1 passed"),
        "{test_name}: the inner run did not run the test\n{stdout}"
    );
    // Measurements the inner run printed reach the outer test's output.
    print!("{stdout}");
    false
}

/// The inner run's output, each line indented: its own `test result:` line must not be
/// read as a second result by whatever sums the outer run's lines (.ci/run does).
fn indented(text: &str) -> String {
    text.lines().map(|l| format!("  | {l}\n")).collect()
}

/// [`rerun_test_in_netns`] for a test that also needs the Python ROS 2 environment: it is
/// installed first, outside the namespace, where PyPI is reachable.
pub fn rerun_test_in_netns_with_ros2_env(module: &str, test_name: &str) -> bool {
    if !inside() {
        crate::ros2_env::ensure().unwrap_or_else(|e| panic!("{e}"));
    }
    rerun_test_in_netns(module, test_name)
}

/// The name libtest gives test `name` defined in module `module` (a `module_path!()`):
/// the path below the crate root, then the name.
pub fn test_path(module: &str, name: &str) -> String {
    match module.split_once("::") {
        Some((_crate, below)) => format!("{below}::{name}"),
        None => name.to_string(),
    }
}

/// For a benchmark binary (`harness = false`): outside the private namespace, runs
/// `before` (builds, installs: whatever needs the machine's network), then re-runs this
/// executable inside `unshare -n` with loopback up and exits with its exit code. Inside,
/// returns at once and the bench goes on.
pub fn rerun_bench_in_netns(before: impl FnOnce()) {
    if inside() {
        return;
    }
    before();
    let exe = std::env::current_exe().expect("bench executable path");
    let st = Command::new("unshare")
        .args([
            "-n",
            "sh",
            "-c",
            &format!("ip link set lo up && exec \"{}\" --bench", exe.display()),
        ])
        .env(IN_NETNS, "1")
        .status()
        .expect("running unshare -n (needs root or user namespaces)");
    std::process::exit(st.code().unwrap_or(1));
}

/// Runs `scripts/install_debian_tool.sh COMMAND PACKAGE`: installs the Debian package that
/// provides `command` when it is missing (needs the network, so call it outside any private
/// namespace). The error names the command, the package and what the script said.
pub fn install_debian_tool(command: &str, package: &str) -> Result<(), String> {
    let script = crate::ros2_env::repo_root().join("scripts/install_debian_tool.sh");
    let out = Command::new("sh")
        .arg(&script)
        .args([command, package])
        .output()
        .map_err(|e| format!("cannot run {}: {e}", script.display()))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "{} {command} {package} failed ({}): {}",
            script.display(),
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        ))
    }
}

/// Path of a workspace binary next to the running test (target/<profile>/<name>).
pub fn sibling_binary(name: &str) -> std::path::PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    let dir = exe
        .parent()
        .and_then(|d| d.parent())
        .expect("target directory");
    let p = dir.join(name);
    assert!(
        p.exists(),
        "{} is missing: build the workspace binaries (cargo test --workspace builds them)",
        p.display()
    );
    p
}

/// Hosts of a test's own: named network namespaces (`ip netns`) joined by veth pairs, each
/// with loopback up and no other interface. Removed on drop. Needs root.
pub struct TestHosts {
    names: Vec<String>,
    tag: u32,
    links: u32,
}

fn ip(args: &[&str]) {
    let out = Command::new("ip")
        .args(args)
        .output()
        .expect("running ip (iproute2)");
    assert!(
        out.status.success(),
        "ip {}: {}",
        args.join(" "),
        String::from_utf8_lossy(&out.stderr)
    );
}

impl TestHosts {
    /// Namespaces `brake_<host>_<tag>` for each of `hosts`; `tag` comes from the process id
    /// and a per-process count, so parallel tests and test binaries do not collide.
    pub fn new(hosts: &[&str]) -> Self {
        static MADE: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
        let n = MADE.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let tag = (std::process::id() % 50) * 4 + n % 4 + 20;
        let names: Vec<String> = hosts.iter().map(|h| format!("brake_{h}_{tag}")).collect();
        for n in &names {
            let _ = Command::new("ip").args(["netns", "del", n]).output();
            ip(&["netns", "add", n]);
            ip(&["-n", n, "link", "set", "lo", "up"]);
        }
        TestHosts {
            names,
            tag,
            links: 0,
        }
    }

    /// The namespace name of host `i` (in the order given to [`TestHosts::new`]).
    pub fn ns(&self, i: usize) -> &str {
        &self.names[i]
    }

    /// A number from 20 to 219 unique to this test process, for address blocks.
    pub fn tag(&self) -> u32 {
        self.tag
    }

    /// A veth link between hosts `a` and `b`, addresses in CIDR form (`10.1.2.1/24`).
    pub fn link(&mut self, a: usize, a_addr: &str, b: usize, b_addr: &str) {
        self.links += 1;
        let (va, vb) = (
            format!("v{}a{}", self.links, self.tag),
            format!("v{}b{}", self.links, self.tag),
        );
        let (na, nb) = (self.names[a].clone(), self.names[b].clone());
        ip(&[
            "link", "add", &va, "netns", &na, "type", "veth", "peer", "name", &vb, "netns", &nb,
        ]);
        for (ns, dev, addr) in [(&na, &va, a_addr), (&nb, &vb, b_addr)] {
            ip(&["-n", ns, "addr", "add", addr, "dev", dev]);
            ip(&["-n", ns, "link", "set", dev, "up", "multicast", "on"]);
        }
    }

    /// Runs `ip -n <host i> <args>`, panicking with ip's message on failure.
    pub fn ip(&self, i: usize, args: &[&str]) {
        let mut a = vec!["-n", self.names[i].as_str()];
        a.extend_from_slice(args);
        ip(&a);
    }

    /// A command that runs `program` on host `i`.
    pub fn command(&self, i: usize, program: impl AsRef<std::ffi::OsStr>) -> Command {
        let mut c = Command::new("ip");
        c.args(["netns", "exec", &self.names[i]]).arg(program);
        c
    }
}

impl Drop for TestHosts {
    fn drop(&mut self) {
        for n in &self.names {
            let _ = Command::new("ip").args(["netns", "del", n]).output();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::test_path;

    #[test]
    fn test_paths_drop_the_crate_name() {
        assert_eq!(test_path("it", "a"), "a");
        assert_eq!(
            test_path("it::recorder::sigkill", "a"),
            "recorder::sigkill::a"
        );
    }

    #[test]
    fn inner_results_are_not_result_lines() {
        let out = super::indented("test result: ok. 1 passed; 0 failed\nx");
        assert!(!out.lines().any(|l| l.starts_with("test result:")), "{out}");
        assert_eq!(out.lines().count(), 2);
    }
}
