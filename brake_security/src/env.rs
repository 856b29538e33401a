//! The ROS 2 security environment, as rcl reads it (`rcl/src/rcl/security.c`):
//!
//! - `ROS_SECURITY_ENABLE`: security is on only when it is exactly `true`;
//! - `ROS_SECURITY_STRATEGY`: `Enforce` refuses to start without valid security files,
//!   anything else (`Permissive`, unset) warns and runs unsecured;
//! - `ROS_SECURITY_KEYSTORE`: the keystore's root directory;
//! - `ROS_SECURITY_ENCLAVE_OVERRIDE`: the enclave to use, over `--enclave` (`-e`);
//!   without either, the enclave is `/`.
//!
//! The enclave's files are in `<keystore>/enclaves/<enclave>/`.

use std::path::{Path, PathBuf};

pub const ROS_SECURITY_ENABLE: &str = "ROS_SECURITY_ENABLE";
pub const ROS_SECURITY_STRATEGY: &str = "ROS_SECURITY_STRATEGY";
pub const ROS_SECURITY_KEYSTORE: &str = "ROS_SECURITY_KEYSTORE";
pub const ROS_SECURITY_ENCLAVE_OVERRIDE: &str = "ROS_SECURITY_ENCLAVE_OVERRIDE";

/// What a node does when its security files are missing or invalid.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Strategy {
    /// Refuse to start.
    Enforce,
    /// Warn and run unsecured.
    Permissive,
}

/// The security variables of one process.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct SecurityEnv {
    pub enable: Option<String>,
    pub strategy: Option<String>,
    pub keystore: Option<String>,
    pub enclave_override: Option<String>,
}

impl SecurityEnv {
    /// Reads the four variables through `get` (`std::env::var` in a node).
    pub fn from_lookup(get: impl Fn(&str) -> Option<String>) -> Self {
        Self {
            enable: get(ROS_SECURITY_ENABLE),
            strategy: get(ROS_SECURITY_STRATEGY),
            keystore: get(ROS_SECURITY_KEYSTORE),
            enclave_override: get(ROS_SECURITY_ENCLAVE_OVERRIDE),
        }
    }

    /// The variables of this process.
    pub fn from_process() -> Self {
        Self::from_lookup(|k| std::env::var(k).ok())
    }

    pub fn enabled(&self) -> bool {
        self.enable.as_deref() == Some("true")
    }

    pub fn strategy(&self) -> Strategy {
        match self.strategy.as_deref() {
            Some("Enforce") => Strategy::Enforce,
            _ => Strategy::Permissive,
        }
    }

    /// The enclave this process uses: the override, else `--enclave`, else `/`.
    pub fn enclave<'a>(&'a self, enclave_arg: Option<&'a str>) -> &'a str {
        match self.enclave_override.as_deref() {
            Some(e) if !e.is_empty() => e,
            _ => enclave_arg.unwrap_or("/"),
        }
    }

    /// Where the enclave's files are, or why that cannot be said.
    pub fn enclave_dir(&self, enclave_arg: Option<&str>) -> Result<PathBuf, EnvError> {
        let keystore = match self.keystore.as_deref() {
            Some(k) if !k.is_empty() => k,
            _ => return Err(EnvError::NoKeystore),
        };
        let enclave = self.enclave(enclave_arg);
        validate_enclave_name(enclave)?;
        Ok(enclave_path(Path::new(keystore), enclave))
    }
}

/// The domain governance and permissions are written for: `ROS_DOMAIN_ID` read through
/// `get`, as the nodes read it (unset or empty: 0; otherwise an integer from 0 to 232).
pub fn domain_id(get: impl Fn(&str) -> Option<String>) -> Result<u16, EnvError> {
    match get("ROS_DOMAIN_ID").map(|s| s.trim().to_string()) {
        None => Ok(0),
        Some(s) if s.is_empty() => Ok(0),
        Some(s) => s
            .parse::<u16>()
            .ok()
            .filter(|d| *d <= 232)
            .ok_or(EnvError::DomainId(s)),
    }
}

/// `<keystore>/enclaves/<enclave>`.
pub fn enclave_path(keystore: &Path, enclave: &str) -> PathBuf {
    let mut p = keystore.join("enclaves");
    for part in enclave.split('/').filter(|s| !s.is_empty()) {
        p.push(part);
    }
    p
}

/// An enclave name is absolute, like a fully qualified namespace: `/`, or `/` followed by
/// `/`-separated tokens of letters, digits and `_`, not starting with a digit.
pub fn validate_enclave_name(name: &str) -> Result<(), EnvError> {
    let bad = |why: &str| EnvError::BadEnclave {
        name: name.to_string(),
        why: why.to_string(),
    };
    if !name.starts_with('/') {
        return Err(bad("must start with `/`"));
    }
    if name == "/" {
        return Ok(());
    }
    if name.ends_with('/') {
        return Err(bad("must not end with `/`"));
    }
    for token in name[1..].split('/') {
        if token.is_empty() {
            return Err(bad("has an empty part (`//`)"));
        }
        if token.starts_with(|c: char| c.is_ascii_digit()) {
            return Err(bad("a part starts with a digit"));
        }
        if !token.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return Err(bad("may hold only letters, digits, `_` and `/`"));
        }
    }
    Ok(())
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum EnvError {
    #[error("ROS_SECURITY_ENABLE=true but ROS_SECURITY_KEYSTORE is not set")]
    NoKeystore,
    #[error("enclave `{name}` {why}")]
    BadEnclave { name: String, why: String },
    #[error("ROS_DOMAIN_ID=`{0}`: expected an integer from 0 to 232")]
    DomainId(String),
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env(pairs: &[(&str, &str)]) -> SecurityEnv {
        let m: std::collections::HashMap<String, String> = pairs
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        SecurityEnv::from_lookup(|k| m.get(k).cloned())
    }

    #[test]
    fn only_exactly_true_enables_and_only_enforce_enforces() {
        assert!(!env(&[]).enabled());
        assert!(!env(&[(ROS_SECURITY_ENABLE, "True")]).enabled());
        assert!(!env(&[(ROS_SECURITY_ENABLE, "1")]).enabled());
        assert!(env(&[(ROS_SECURITY_ENABLE, "true")]).enabled());
        assert_eq!(env(&[]).strategy(), Strategy::Permissive);
        assert_eq!(
            env(&[(ROS_SECURITY_STRATEGY, "enforce")]).strategy(),
            Strategy::Permissive
        );
        assert_eq!(
            env(&[(ROS_SECURITY_STRATEGY, "Enforce")]).strategy(),
            Strategy::Enforce
        );
    }

    #[test]
    fn the_override_wins_over_the_argument_and_the_default_is_root() {
        let e = env(&[(ROS_SECURITY_KEYSTORE, "/ks")]);
        assert_eq!(e.enclave_dir(None).unwrap(), PathBuf::from("/ks/enclaves"));
        assert_eq!(
            e.enclave_dir(Some("/brake/plant")).unwrap(),
            PathBuf::from("/ks/enclaves/brake/plant")
        );
        let e = env(&[
            (ROS_SECURITY_KEYSTORE, "/ks"),
            (ROS_SECURITY_ENCLAVE_OVERRIDE, "/rig/driver"),
        ]);
        assert_eq!(
            e.enclave_dir(Some("/brake/plant")).unwrap(),
            PathBuf::from("/ks/enclaves/rig/driver")
        );
    }

    #[test]
    fn the_domain_id_is_read_as_the_nodes_read_it() {
        let id = |v: &str| domain_id(|_| Some(v.to_string()));
        assert_eq!(domain_id(|_| None), Ok(0));
        assert_eq!(id(" "), Ok(0));
        assert_eq!(id(" 42 "), Ok(42));
        assert_eq!(id("233"), Err(EnvError::DomainId("233".into())));
        assert!(id("x").unwrap_err().to_string().contains("`x`"));
    }

    #[test]
    fn a_missing_keystore_and_bad_enclave_names_are_named() {
        assert_eq!(
            env(&[]).enclave_dir(None).unwrap_err(),
            EnvError::NoKeystore
        );
        let e = env(&[(ROS_SECURITY_KEYSTORE, "/ks")]);
        for bad in ["brake", "/brake/", "/a//b", "/1a", "/a-b", "/../x"] {
            let err = e.enclave_dir(Some(bad)).unwrap_err();
            assert!(err.to_string().contains(bad), "{err}");
        }
    }
}
