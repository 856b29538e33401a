//! Bounded file reading: the one way the product reads a whole file into memory.
//!
//! A path from the command line or a launch file can name anything: `/dev/zero`, a FIFO
//! that never ends, a directory, a sparse 1 GB file. Each of those is refused before a byte
//! is read, with an error naming the file, so a typo cannot make a node allocate without
//! bound or block forever.
//!
//! * Only regular files (after following symlinks) are read; FIFOs, sockets, devices and
//!   directories are refused by kind.
//! * The size on disk is checked against a cap before reading, and the read itself stops
//!   one byte past the cap, so a file that grows while it is read is refused too.

use std::io::Read;
use std::path::{Path, PathBuf};

/// Cap for text inputs: parameter files, scenario files, launch parameters [bytes]
/// (16 MiB). The shipped files are a few kB; 16 MiB holds a scenario of hundreds of
/// thousands of profile points while a wrong path fails at once.
pub const TEXT_FILE_CAP: u64 = 16 << 20;

/// Why a file was not read. Every variant names the file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReadError {
    #[error("{path}: cannot read: {message}")]
    Io { path: PathBuf, message: String },
    #[error("{path}: is a {kind}, not a regular file; refusing to read it")]
    NotRegularFile { path: PathBuf, kind: &'static str },
    #[error("{path}: {size} bytes is larger than the {} MiB ({cap} bytes) limit for this input", cap >> 20)]
    TooLarge { path: PathBuf, size: u64, cap: u64 },
    #[error("{path}: not UTF-8 text (invalid byte at offset {offset})")]
    NotUtf8 { path: PathBuf, offset: usize },
}

fn kind_of(ft: std::fs::FileType) -> &'static str {
    use std::os::unix::fs::FileTypeExt;
    if ft.is_dir() {
        "directory"
    } else if ft.is_fifo() {
        "FIFO (named pipe)"
    } else if ft.is_socket() {
        "socket"
    } else if ft.is_char_device() {
        "character device"
    } else if ft.is_block_device() {
        "block device"
    } else {
        "special file"
    }
}

/// Reads a regular file of at most `cap` bytes.
pub fn read_bytes_capped(path: &Path, cap: u64) -> Result<Vec<u8>, ReadError> {
    let io = |e: std::io::Error| ReadError::Io {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    // Checked on the path first: opening a FIFO blocks until a writer appears.
    let meta = std::fs::metadata(path).map_err(io)?;
    if !meta.is_file() {
        return Err(ReadError::NotRegularFile {
            path: path.to_path_buf(),
            kind: kind_of(meta.file_type()),
        });
    }
    let too_large = |size: u64| ReadError::TooLarge {
        path: path.to_path_buf(),
        size,
        cap,
    };
    if meta.len() > cap {
        return Err(too_large(meta.len()));
    }
    let file = std::fs::File::open(path).map_err(io)?;
    // The path may have been swapped between the check and the open.
    let meta = file.metadata().map_err(io)?;
    if !meta.is_file() {
        return Err(ReadError::NotRegularFile {
            path: path.to_path_buf(),
            kind: kind_of(meta.file_type()),
        });
    }
    let mut buf = Vec::with_capacity(meta.len().min(cap) as usize);
    file.take(cap.saturating_add(1))
        .read_to_end(&mut buf)
        .map_err(io)?;
    if buf.len() as u64 > cap {
        // It grew while being read; report what was seen.
        return Err(too_large(buf.len() as u64));
    }
    Ok(buf)
}

/// Reads a regular UTF-8 text file of at most `cap` bytes.
pub fn read_text_capped(path: &Path, cap: u64) -> Result<String, ReadError> {
    let bytes = read_bytes_capped(path, cap)?;
    String::from_utf8(bytes).map_err(|e| ReadError::NotUtf8 {
        path: path.to_path_buf(),
        offset: e.utf8_error().valid_up_to(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A directory of the test's own, removed on drop (also when the test panics).
    fn temp_dir(tag: &str) -> tempfile::TempDir {
        tempfile::Builder::new()
            .prefix(&format!("brake_params_{tag}_"))
            .tempdir()
            .unwrap()
    }

    #[test]
    fn dev_zero_is_refused_as_a_device() {
        let e = read_text_capped(Path::new("/dev/zero"), TEXT_FILE_CAP).unwrap_err();
        assert!(matches!(
            e,
            ReadError::NotRegularFile {
                kind: "character device",
                ..
            }
        ));
        assert!(e.to_string().starts_with("/dev/zero: "), "{e}");
    }

    #[test]
    fn directory_and_fifo_are_refused_without_blocking() {
        let tmp = temp_dir("fifo");
        let d = tmp.path();
        let e = read_text_capped(d, TEXT_FILE_CAP).unwrap_err();
        assert!(e.to_string().contains("directory"), "{e}");
        let fifo = d.join("pipe");
        let st = std::process::Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap();
        assert!(st.success());
        // Opening it would block forever with no writer: the check must come first.
        let e = read_text_capped(&fifo, TEXT_FILE_CAP).unwrap_err();
        assert!(e.to_string().contains("FIFO"), "{e}");
    }

    #[test]
    fn a_file_over_the_cap_is_refused_with_its_size_and_the_cap() {
        let tmp = temp_dir("cap");
        let d = tmp.path();
        let f = d.join("big.yaml");
        std::fs::write(&f, vec![b'a'; 101]).unwrap();
        let e = read_text_capped(&f, 100).unwrap_err();
        assert_eq!(
            e,
            ReadError::TooLarge {
                path: f.clone(),
                size: 101,
                cap: 100
            }
        );
        assert_eq!(read_text_capped(&f, 101).unwrap().len(), 101);
        std::fs::write(&f, [0xffu8, 0xfe]).unwrap();
        assert!(matches!(
            read_text_capped(&f, 100),
            Err(ReadError::NotUtf8 { offset: 0, .. })
        ));
    }
}
