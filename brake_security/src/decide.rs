//! What a node does with its security environment, as rcl and rmw decide it: no security
//! unless `ROS_SECURITY_ENABLE=true`; then the enclave's directory and files must be there
//! and valid. If they are not, `Enforce` refuses to start and `Permissive` runs unsecured
//! with a warning.

use crate::check::{check_enclave, CheckedEnclave};
use crate::env::{SecurityEnv, Strategy};

#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Decision {
    /// `ROS_SECURITY_ENABLE` is not `true`.
    Off,
    /// Enabled, but the enclave cannot be used and the strategy is Permissive.
    Unsecured { reason: String },
    /// Every file of the enclave checked.
    Secured(CheckedEnclave),
}

/// Refused under `ROS_SECURITY_STRATEGY=Enforce`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("SECURITY ERROR (ROS_SECURITY_STRATEGY=Enforce): {0}")]
pub struct Refused(pub String);

/// Decides for enclave argument `enclave_arg` (`--enclave`) at `unix_now` [s, UTC].
pub fn decide(
    env: &SecurityEnv,
    enclave_arg: Option<&str>,
    unix_now: i64,
) -> Result<Decision, Refused> {
    if !env.enabled() {
        return Ok(Decision::Off);
    }
    let problem = match env.enclave_dir(enclave_arg) {
        Err(e) => e.to_string(),
        Ok(dir) if !dir.is_dir() => format!(
            "enclave `{}`: directory {} does not exist",
            env.enclave(enclave_arg),
            dir.display()
        ),
        Ok(dir) => match check_enclave(&dir, unix_now) {
            Ok(c) => return Ok(Decision::Secured(c)),
            Err(e) => format!("enclave `{}`: {e}", env.enclave(enclave_arg)),
        },
    };
    match env.strategy() {
        Strategy::Enforce => Err(Refused(problem)),
        Strategy::Permissive => Ok(Decision::Unsecured { reason: problem }),
    }
}
