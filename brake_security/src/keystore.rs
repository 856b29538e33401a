//! Writes keystores in the layout `ros2 security` (sros2) uses, so that a keystore made
//! here works with rcl-based nodes and one made by `ros2 security` works here:
//!
//! ```text
//! <keystore>/
//!   public/   ca.cert.pem, identity_ca.cert.pem -> ca.cert.pem, permissions_ca.cert.pem -> ca.cert.pem
//!   private/  ca.key.pem,  identity_ca.key.pem  -> ca.key.pem,  permissions_ca.key.pem  -> ca.key.pem
//!   enclaves/ governance.xml, governance.p7s
//!     <enclave path>/  cert.pem, key.pem, permissions.xml, permissions.p7s,
//!                      identity_ca.cert.pem, permissions_ca.cert.pem, governance.p7s (links)
//! ```
//!
//! One self-signed CA (ECDSA P-256, SHA-256, ten years, `CN=sros2CA`) is both the identity
//! and the permissions CA, as sros2 makes it. Enclave certificates carry `CN=<enclave>`.
//! Documents are signed as S/MIME with a detached signature in text mode, as sros2 signs
//! them.

use std::path::{Path, PathBuf};

use openssl::asn1::Asn1Time;
use openssl::bn::{BigNum, MsbOption};
use openssl::ec::{EcGroup, EcKey};
use openssl::hash::MessageDigest;
use openssl::nid::Nid;
use openssl::pkcs7::{Pkcs7, Pkcs7Flags};
use openssl::pkey::{PKey, Private};
use openssl::stack::Stack;
use openssl::x509::extension::BasicConstraints;
use openssl::x509::{X509Name, X509};

use crate::check::{CERT, GOVERNANCE, IDENTITY_CA, KEY, PERMISSIONS, PERMISSIONS_CA};
use crate::env::{enclave_path, validate_enclave_name};

/// Validity of every certificate and permissions grant the tool writes [days].
pub const VALIDITY_DAYS: u32 = 3650;
/// The common name of the keystore's CA, as sros2 names it.
pub const CA_COMMON_NAME: &str = "sros2CA";

#[derive(Debug, thiserror::Error)]
pub enum KeystoreError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{what}: {source}")]
    Crypto {
        what: String,
        source: openssl::error::ErrorStack,
    },
    #[error("{}: not a keystore (no {})", path.display(), missing)]
    NotAKeystore { path: PathBuf, missing: String },
    #[error(transparent)]
    Enclave(#[from] crate::env::EnvError),
    #[error(transparent)]
    Check(#[from] crate::check::FileError),
    #[error(transparent)]
    Policy(#[from] crate::policy::PolicyError),
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> KeystoreError + '_ {
    move |source| KeystoreError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn crypto(what: &str) -> impl FnOnce(openssl::error::ErrorStack) -> KeystoreError + '_ {
    move |source| KeystoreError::Crypto {
        what: what.to_string(),
        source,
    }
}

fn write(path: &Path, bytes: &[u8]) -> Result<(), KeystoreError> {
    std::fs::write(path, bytes).map_err(io(path))
}

#[cfg(unix)]
fn write_private(path: &Path, bytes: &[u8]) -> Result<(), KeystoreError> {
    use std::io::Write;
    use std::os::unix::fs::OpenOptionsExt;
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .mode(0o600)
        .open(path)
        .map_err(io(path))?;
    f.write_all(bytes).map_err(io(path))
}

#[cfg(not(unix))]
fn write_private(path: &Path, bytes: &[u8]) -> Result<(), KeystoreError> {
    write(path, bytes)
}

/// A relative symbolic link `link` -> `target` (replacing one that is there).
fn symlink(target: &str, link: &Path) -> Result<(), KeystoreError> {
    let _ = std::fs::remove_file(link);
    #[cfg(unix)]
    {
        std::os::unix::fs::symlink(target, link).map_err(io(link))
    }
    #[cfg(not(unix))]
    {
        let from = link.parent().unwrap_or(Path::new(".")).join(target);
        std::fs::copy(&from, link).map(|_| ()).map_err(io(link))
    }
}

fn new_key() -> Result<PKey<Private>, KeystoreError> {
    let group = EcGroup::from_curve_name(Nid::X9_62_PRIME256V1).map_err(crypto("P-256 group"))?;
    let ec = EcKey::generate(&group).map_err(crypto("generating an EC key"))?;
    PKey::from_ec_key(ec).map_err(crypto("wrapping an EC key"))
}

fn name(common_name: &str) -> Result<X509Name, KeystoreError> {
    let mut b = X509Name::builder().map_err(crypto("X.509 name"))?;
    b.append_entry_by_nid(Nid::COMMONNAME, common_name)
        .map_err(crypto("X.509 common name"))?;
    Ok(b.build())
}

/// A certificate for `key` named `subject`, signed by `issuer` (self-signed without one).
fn certificate(
    subject: &str,
    key: &PKey<Private>,
    issuer: Option<(&X509, &PKey<Private>)>,
    unix_now: i64,
    ca: bool,
) -> Result<X509, KeystoreError> {
    let mut b = X509::builder().map_err(crypto("certificate builder"))?;
    b.set_version(2).map_err(crypto("certificate version"))?;
    let mut serial = BigNum::new().map_err(crypto("serial number"))?;
    serial
        .rand(159, MsbOption::MAYBE_ZERO, false)
        .map_err(crypto("serial number"))?;
    let serial = serial.to_asn1_integer().map_err(crypto("serial number"))?;
    b.set_serial_number(&serial)
        .map_err(crypto("serial number"))?;
    let subject_name = name(subject)?;
    b.set_subject_name(&subject_name)
        .map_err(crypto("subject name"))?;
    let not_before = Asn1Time::from_unix(unix_now as _).map_err(crypto("validity"))?;
    let not_after = Asn1Time::from_unix((unix_now + i64::from(VALIDITY_DAYS) * 86_400) as _)
        .map_err(crypto("validity"))?;
    b.set_not_before(&not_before).map_err(crypto("validity"))?;
    b.set_not_after(&not_after).map_err(crypto("validity"))?;
    b.set_pubkey(key).map_err(crypto("public key"))?;
    if ca {
        let bc = BasicConstraints::new()
            .critical()
            .ca()
            .pathlen(1)
            .build()
            .map_err(crypto("basic constraints"))?;
        b.append_extension(bc)
            .map_err(crypto("basic constraints"))?;
    }
    match issuer {
        Some((ca_cert, ca_key)) => {
            b.set_issuer_name(ca_cert.subject_name())
                .map_err(crypto("issuer name"))?;
            b.sign(ca_key, MessageDigest::sha256())
                .map_err(crypto("signing a certificate"))?;
        }
        None => {
            b.set_issuer_name(&subject_name)
                .map_err(crypto("issuer name"))?;
            b.sign(key, MessageDigest::sha256())
                .map_err(crypto("signing a certificate"))?;
        }
    }
    Ok(b.build())
}

/// `content` signed by `cert`/`key` as S/MIME: detached signature, text mode (sros2's).
pub fn sign_smime(
    content: &[u8],
    cert: &X509,
    key: &PKey<Private>,
) -> Result<Vec<u8>, KeystoreError> {
    let flags = Pkcs7Flags::TEXT | Pkcs7Flags::DETACHED;
    let certs = Stack::new().map_err(crypto("certificate stack"))?;
    let p7 = Pkcs7::sign(cert, key, &certs, content, flags).map_err(crypto("S/MIME signing"))?;
    p7.to_smime(content, flags)
        .map_err(crypto("S/MIME encoding"))
}

/// A keystore on disk: its root and CA.
pub struct Keystore {
    pub root: PathBuf,
    ca_cert: X509,
    ca_key: PKey<Private>,
}

impl Keystore {
    pub fn public_dir(&self) -> PathBuf {
        self.root.join("public")
    }
    pub fn private_dir(&self) -> PathBuf {
        self.root.join("private")
    }
    pub fn enclaves_dir(&self) -> PathBuf {
        self.root.join("enclaves")
    }

    /// Creates a keystore at `root`: the CA, the governance document with SROS2's defaults
    /// for `domain_id`, signed. A keystore already at `root` is opened instead, as
    /// `ros2 security create_keystore` leaves an existing one alone.
    pub fn create(root: &Path, domain_id: u16, unix_now: i64) -> Result<Self, KeystoreError> {
        let ca_path = root.join("public").join("ca.cert.pem");
        if ca_path.exists() {
            return Self::open(root);
        }
        for d in ["public", "private", "enclaves"] {
            let p = root.join(d);
            std::fs::create_dir_all(&p).map_err(io(&p))?;
        }
        let ca_key = new_key()?;
        let ca_cert = certificate(CA_COMMON_NAME, &ca_key, None, unix_now, true)?;
        let ks = Self {
            root: root.to_path_buf(),
            ca_cert,
            ca_key,
        };
        write(
            &ca_path,
            &ks.ca_cert.to_pem().map_err(crypto("CA certificate PEM"))?,
        )?;
        let key_path = ks.private_dir().join("ca.key.pem");
        write_private(
            &key_path,
            &ks.ca_key
                .private_key_to_pem_pkcs8()
                .map_err(crypto("CA key PEM"))?,
        )?;
        for role in ["identity_ca", "permissions_ca"] {
            symlink(
                "ca.cert.pem",
                &ks.public_dir().join(format!("{role}.cert.pem")),
            )?;
            symlink(
                "ca.key.pem",
                &ks.private_dir().join(format!("{role}.key.pem")),
            )?;
        }
        let governance = crate::documents::default_governance(domain_id);
        let gov_xml = ks.enclaves_dir().join("governance.xml");
        write(&gov_xml, governance.as_bytes())?;
        let signed = sign_smime(governance.as_bytes(), &ks.ca_cert, &ks.ca_key)?;
        write(&ks.enclaves_dir().join(GOVERNANCE), &signed)?;
        Ok(ks)
    }

    /// Opens an existing keystore (made here or by `ros2 security create_keystore`).
    pub fn open(root: &Path) -> Result<Self, KeystoreError> {
        let cert_path = root.join("public").join("permissions_ca.cert.pem");
        let key_path = root.join("private").join("permissions_ca.key.pem");
        for p in [&cert_path, &key_path] {
            if !p.exists() {
                return Err(KeystoreError::NotAKeystore {
                    path: root.to_path_buf(),
                    missing: p.strip_prefix(root).unwrap_or(p).display().to_string(),
                });
            }
        }
        let pem = std::fs::read(&cert_path).map_err(io(&cert_path))?;
        let ca_cert = X509::from_pem(&pem).map_err(crypto("reading the CA certificate"))?;
        let pem = std::fs::read(&key_path).map_err(io(&key_path))?;
        let ca_key =
            PKey::private_key_from_pem(&pem).map_err(crypto("reading the CA private key"))?;
        Ok(Self {
            root: root.to_path_buf(),
            ca_cert,
            ca_key,
        })
    }

    /// Creates (or renews) the identity of `enclave`: key, certificate `CN=<enclave>`, the
    /// links to the CA certificates and governance, and permissions from `grants`.
    pub fn create_enclave(
        &self,
        enclave: &str,
        grants: &crate::policy::EnclaveGrants,
        domain_id: u16,
        unix_now: i64,
    ) -> Result<PathBuf, KeystoreError> {
        validate_enclave_name(enclave)?;
        let dir = enclave_path(&self.root, enclave);
        std::fs::create_dir_all(&dir).map_err(io(&dir))?;
        let key = new_key()?;
        let cert = certificate(
            enclave,
            &key,
            Some((&self.ca_cert, &self.ca_key)),
            unix_now,
            false,
        )?;
        write_private(
            &dir.join(KEY),
            &key.private_key_to_pem_pkcs8()
                .map_err(crypto("enclave key PEM"))?,
        )?;
        write(
            &dir.join(CERT),
            &cert.to_pem().map_err(crypto("enclave certificate PEM"))?,
        )?;
        // Links relative to the enclave directory, as sros2 makes them.
        let depth = dir
            .strip_prefix(self.enclaves_dir())
            .map(|p| p.components().count())
            .unwrap_or(0);
        let up = "../".repeat(depth);
        symlink(
            &format!("{up}../public/{IDENTITY_CA}"),
            &dir.join(IDENTITY_CA),
        )?;
        symlink(
            &format!("{up}../public/{PERMISSIONS_CA}"),
            &dir.join(PERMISSIONS_CA),
        )?;
        if depth > 0 {
            // Enclave `/` lives in enclaves/ itself, next to the governance.
            symlink(&format!("{up}{GOVERNANCE}"), &dir.join(GOVERNANCE))?;
        }
        self.write_permissions(enclave, grants, domain_id, unix_now)?;
        Ok(dir)
    }

    /// Writes and signs `permissions.xml` of an existing enclave.
    pub fn write_permissions(
        &self,
        enclave: &str,
        grants: &crate::policy::EnclaveGrants,
        domain_id: u16,
        unix_now: i64,
    ) -> Result<(), KeystoreError> {
        let dir = enclave_path(&self.root, enclave);
        let xml = crate::documents::permissions_xml(
            enclave,
            &format!("CN={enclave}"),
            grants,
            domain_id,
            unix_now,
            unix_now + i64::from(VALIDITY_DAYS) * 86_400,
        );
        write(&dir.join("permissions.xml"), xml.as_bytes())?;
        let signed = sign_smime(xml.as_bytes(), &self.ca_cert, &self.ca_key)?;
        write(&dir.join(PERMISSIONS), &signed)
    }
}
