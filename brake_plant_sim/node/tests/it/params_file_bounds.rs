//! `--params-file` naming something that is not a small regular file (`/dev/zero`, a 1 GB
//! sparse file, a FIFO) ends the node at once with an exit code and an error naming the
//! file and why, before anything large is read: the node's peak memory stays small.

use brake_test_kit::nodes::exit_code_and_stderr;
use std::ffi::OsStr;
use std::path::Path;
use std::process::Command;

/// Peak resident set of the largest child waited for so far [bytes].
fn children_max_rss() -> u64 {
    // SAFETY: getrusage only writes into the struct it is given.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    assert_eq!(
        unsafe { libc::getrusage(libc::RUSAGE_CHILDREN, &mut ru) },
        0
    );
    ru.ru_maxrss as u64 * 1024
}

/// Runs the plant node with `--params-file path`; returns (exit code, stderr).
fn run_with_params_file(path: &Path) -> (i32, String) {
    exit_code_and_stderr(
        env!("CARGO_BIN_EXE_brake_plant_sim"),
        [
            OsStr::new("--ros-args"),
            OsStr::new("--params-file"),
            path.as_os_str(),
        ],
    )
}

#[test]
fn device_sparse_gigabyte_and_fifo_params_files_are_refused_by_name() {
    if !brake_test_kit::netns::rerun_test_in_netns(
        module_path!(),
        "device_sparse_gigabyte_and_fifo_params_files_are_refused_by_name",
    ) {
        return;
    }
    let (code, err) = run_with_params_file(Path::new("/dev/zero"));
    assert_ne!(code, 0, "{err}");
    assert!(
        err.contains("/dev/zero: is a character device, not a regular file"),
        "{err}"
    );

    let dir = tempfile::tempdir().unwrap();
    let big = dir.path().join("huge_params.yaml");
    let st = Command::new("truncate")
        .args(["-s", "1G"])
        .arg(&big)
        .status()
        .unwrap();
    assert!(st.success());
    let (code, err) = run_with_params_file(&big);
    assert_ne!(code, 0, "{err}");
    assert!(
        err.contains(&format!(
            "{}: 1073741824 bytes is larger than the 16 MiB ({} bytes) limit",
            big.display(),
            brake_params::TEXT_FILE_CAP
        )),
        "{err}"
    );
    std::fs::remove_file(&big).unwrap();

    let fifo = dir.path().join("params_pipe");
    assert!(Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap()
        .success());
    // With no writer, opening the FIFO would block forever: it must be refused unopened.
    let (code, err) = run_with_params_file(&fifo);
    assert_ne!(code, 0, "{err}");
    assert!(
        err.contains("is a FIFO (named pipe), not a regular file"),
        "{err}"
    );

    // Reading /dev/zero or the sparse file would have taken GBs; the node binary itself
    // needs a few tens of MB.
    let rss = children_max_rss();
    assert!(rss < 200 << 20, "a child peaked at {rss} bytes");
}
