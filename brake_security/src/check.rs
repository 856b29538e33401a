//! Checks an enclave's security files before a node hands them to DDS, so that a node
//! under `Enforce` refuses to start with a message that names the file and what is wrong
//! with it: missing, unreadable, not what it should be, outside its validity, not signed
//! by its CA (tampered, or from another keystore), or not matching its partner file.

use std::path::{Path, PathBuf};

use openssl::pkcs7::{Pkcs7, Pkcs7Flags};
use openssl::stack::Stack;
use openssl::x509::store::X509StoreBuilder;
use openssl::x509::X509;

/// The files rmw_dds_common looks for in an enclave directory, in the order they are checked.
pub const IDENTITY_CA: &str = "identity_ca.cert.pem";
pub const CERT: &str = "cert.pem";
pub const KEY: &str = "key.pem";
pub const PERMISSIONS_CA: &str = "permissions_ca.cert.pem";
pub const GOVERNANCE: &str = "governance.p7s";
pub const PERMISSIONS: &str = "permissions.p7s";
pub const ENCLAVE_FILES: [&str; 6] = [
    IDENTITY_CA,
    CERT,
    KEY,
    PERMISSIONS_CA,
    GOVERNANCE,
    PERMISSIONS,
];

/// One thing wrong with one security file.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("security file {}: {problem}", path.display())]
pub struct FileError {
    pub path: PathBuf,
    pub problem: Problem,
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Problem {
    #[error("missing")]
    Missing,
    #[error("unreadable ({0})")]
    Unreadable(String),
    #[error("not a PEM {expected} ({detail})")]
    Malformed {
        expected: &'static str,
        detail: String,
    },
    #[error("expired: valid until {not_after}, now {now}")]
    Expired { not_after: String, now: String },
    #[error("not valid yet: valid from {not_before}, now {now}")]
    NotYetValid { not_before: String, now: String },
    #[error("not signed by {ca} (tampered, or from another keystore): {detail}")]
    BadSignature { ca: &'static str, detail: String },
    #[error("{0}")]
    Mismatch(String),
}

/// The checked enclave: what a node logs when it starts secured.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CheckedEnclave {
    pub dir: PathBuf,
    /// The participant certificate's subject, e.g. `CN=/brake/plant`.
    pub subject: String,
    /// Its end of validity (UTC, as OpenSSL prints it).
    pub not_after: String,
}

fn file(dir: &Path, name: &str) -> PathBuf {
    dir.join(name)
}

fn read(path: &Path) -> Result<Vec<u8>, FileError> {
    std::fs::read(path).map_err(|e| FileError {
        path: path.to_path_buf(),
        problem: if e.kind() == std::io::ErrorKind::NotFound {
            Problem::Missing
        } else {
            Problem::Unreadable(e.to_string())
        },
    })
}

fn err(path: &Path, problem: Problem) -> FileError {
    FileError {
        path: path.to_path_buf(),
        problem,
    }
}

/// `now` as an ASN.1 time, so the comparison is OpenSSL's.
fn asn1_now(unix_seconds: i64) -> openssl::asn1::Asn1Time {
    openssl::asn1::Asn1Time::from_unix(unix_seconds as _).expect("a time after 1970")
}

fn certificate(path: &Path, unix_now: i64) -> Result<X509, FileError> {
    let pem = read(path)?;
    let cert = X509::from_pem(&pem).map_err(|e| {
        err(
            path,
            Problem::Malformed {
                expected: "X.509 certificate",
                detail: first_reason(&e),
            },
        )
    })?;
    let now = asn1_now(unix_now);
    if cert.not_after() < now {
        return Err(err(
            path,
            Problem::Expired {
                not_after: cert.not_after().to_string(),
                now: now.to_string(),
            },
        ));
    }
    if cert.not_before() > now {
        return Err(err(
            path,
            Problem::NotYetValid {
                not_before: cert.not_before().to_string(),
                now: now.to_string(),
            },
        ));
    }
    Ok(cert)
}

fn first_reason(e: &openssl::error::ErrorStack) -> String {
    e.errors()
        .first()
        .and_then(|x| x.reason().map(str::to_string))
        .unwrap_or_else(|| e.to_string())
}

/// The subject as `CN=...,O=...`, in the certificate's order.
pub fn subject_string(cert: &X509) -> String {
    cert.subject_name()
        .entries()
        .map(|e| {
            let key = e.object().nid().short_name().unwrap_or("?").to_string();
            let value = e.data().to_string().unwrap_or_default();
            format!("{key}={value}")
        })
        .collect::<Vec<_>>()
        .join(",")
}

/// Verifies an S/MIME signed document against `ca` and returns its content.
pub fn verify_smime(path: &Path, ca: &X509, ca_name: &'static str) -> Result<Vec<u8>, FileError> {
    let bytes = read(path)?;
    let (p7, detached) = Pkcs7::from_smime(&bytes).map_err(|e| {
        err(
            path,
            Problem::Malformed {
                expected: "S/MIME signed document",
                detail: first_reason(&e),
            },
        )
    })?;
    let mut store =
        X509StoreBuilder::new().map_err(|e| err(path, Problem::Unreadable(e.to_string())))?;
    store
        .add_cert(ca.clone())
        .map_err(|e| err(path, Problem::Unreadable(e.to_string())))?;
    let store = store.build();
    let certs = Stack::new().map_err(|e| err(path, Problem::Unreadable(e.to_string())))?;
    let mut out = Vec::new();
    p7.verify(
        &certs,
        &store,
        detached.as_deref(),
        Some(&mut out),
        Pkcs7Flags::TEXT,
    )
    .map_err(|e| {
        err(
            path,
            Problem::BadSignature {
                ca: ca_name,
                detail: first_reason(&e),
            },
        )
    })?;
    Ok(out)
}

/// Checks every file of the enclave in `dir` at `unix_now` [s since 1970, UTC].
pub fn check_enclave(dir: &Path, unix_now: i64) -> Result<CheckedEnclave, FileError> {
    let identity_ca_path = file(dir, IDENTITY_CA);
    let identity_ca = certificate(&identity_ca_path, unix_now)?;
    let cert_path = file(dir, CERT);
    let cert = certificate(&cert_path, unix_now)?;
    let ca_key = identity_ca
        .public_key()
        .map_err(|e| err(&identity_ca_path, Problem::Unreadable(e.to_string())))?;
    if !cert.verify(&ca_key).unwrap_or(false) {
        return Err(err(
            &cert_path,
            Problem::BadSignature {
                ca: IDENTITY_CA,
                detail: "the certificate's signature does not verify".into(),
            },
        ));
    }
    let key_path = file(dir, KEY);
    let key_pem = read(&key_path)?;
    let key = openssl::pkey::PKey::private_key_from_pem(&key_pem).map_err(|e| {
        err(
            &key_path,
            Problem::Malformed {
                expected: "private key",
                detail: first_reason(&e),
            },
        )
    })?;
    let cert_key = cert
        .public_key()
        .map_err(|e| err(&cert_path, Problem::Unreadable(e.to_string())))?;
    if !key.public_eq(&cert_key) {
        return Err(err(
            &key_path,
            Problem::Mismatch(format!("is not the key of {CERT}")),
        ));
    }
    let permissions_ca_path = file(dir, PERMISSIONS_CA);
    let permissions_ca = certificate(&permissions_ca_path, unix_now)?;
    let governance = verify_smime(&file(dir, GOVERNANCE), &permissions_ca, PERMISSIONS_CA)?;
    crate::documents::check_governance(&file(dir, GOVERNANCE), &governance)?;
    let permissions_path = file(dir, PERMISSIONS);
    let permissions = verify_smime(&permissions_path, &permissions_ca, PERMISSIONS_CA)?;
    let subject = subject_string(&cert);
    crate::documents::check_permissions(&permissions_path, &permissions, &cert, unix_now)?;
    Ok(CheckedEnclave {
        dir: dir.to_path_buf(),
        subject,
        not_after: cert.not_after().to_string(),
    })
}
