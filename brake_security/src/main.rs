//! `brake_keystore`: keystores in the layout of `ros2 security`, with the verbs named as
//! sros2 names them, plus the brake suite's own policy.
//!
//! ```text
//! brake_keystore create_keystore KS
//! brake_keystore create_enclave KS /brake/brake_plant_sim          # grants everything, as sros2's default
//! brake_keystore create_permission KS /brake/brake_plant_sim POLICY.xml
//! brake_keystore generate_artifacts -k KS -p POLICY.xml [-e ENCLAVE ...]
//! brake_keystore policy [--namespace /brake ...] > brake.policy.xml
//! brake_keystore check KS /brake/brake_plant_sim                   # what a node checks at start
//! ```
//! Opens no DDS participant.

use std::path::PathBuf;
use std::time::{SystemTime, UNIX_EPOCH};

use anyhow::{Context, Result};
use brake_security::keystore::Keystore;
use brake_security::{env, policy, product};
use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "brake_keystore",
    about = "SROS2 keystores for the brake suite (the layout of `ros2 security`)",
    long_about = "Writes keystores in the layout `ros2 security` uses (public/, private/, \
enclaves/<enclave>/ with cert.pem, key.pem, identity_ca.cert.pem, permissions_ca.cert.pem, \
governance.p7s, permissions.xml, permissions.p7s), so rcl-based nodes can use them, and \
works on keystores made by `ros2 security`. Nodes use a keystore with ROS_SECURITY_ENABLE=true, \
ROS_SECURITY_STRATEGY=Enforce, ROS_SECURITY_KEYSTORE=<dir> and `--ros-args --enclave <enclave>`."
)]
struct Cli {
    #[command(subcommand)]
    verb: Verb,
}

#[derive(Subcommand)]
enum Verb {
    /// Create a keystore: one CA (identity and permissions), SROS2's default governance.
    #[command(name = "create_keystore")]
    CreateKeystore { keystore: PathBuf },
    /// Create an enclave's identity with permissions that grant everything (sros2's default
    /// policy); follow with create_permission to restrict it.
    #[command(name = "create_enclave")]
    CreateEnclave { keystore: PathBuf, enclave: String },
    /// Sign permissions for an existing enclave from a policy file (SROS2 policy XML).
    #[command(name = "create_permission")]
    CreatePermission {
        keystore: PathBuf,
        enclave: String,
        policy: PathBuf,
    },
    /// Create the keystore if needed, and an enclave with its permissions for every enclave
    /// of every policy (or only those given with -e).
    #[command(name = "generate_artifacts")]
    GenerateArtifacts {
        #[arg(short = 'k', long)]
        keystore: PathBuf,
        #[arg(short = 'p', long = "policy-files", num_args = 1..)]
        policies: Vec<PathBuf>,
        #[arg(short = 'e', long = "enclaves", num_args = 1..)]
        enclaves: Vec<String>,
    },
    /// Print the brake suite's policy for the given unit namespaces (default /brake).
    Policy {
        #[arg(long = "namespace", default_values_t = vec!["/brake".to_string()])]
        namespaces: Vec<String>,
    },
    /// Check an enclave's files as a node does before it starts.
    Check { keystore: PathBuf, enclave: String },
}

const DEFAULT_POLICY: &str = r#"<policy version="0.2.0"><enclaves><enclave path="ENCLAVE"><profiles><profile ns="/" node="default">
<topics publish="ALLOW" subscribe="ALLOW"><topic>/*</topic></topics>
<services reply="ALLOW" request="ALLOW"><service>/*</service></services>
<actions call="ALLOW" execute="ALLOW"><action>/*</action></actions>
</profile></profiles></enclave></enclaves></policy>"#;

fn domain_id() -> Result<u16> {
    Ok(env::domain_id(|k| std::env::var(k).ok())?)
}

fn now() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs() as i64)
        .unwrap_or(0)
}

fn read_policy(path: &PathBuf) -> Result<String> {
    std::fs::read_to_string(path).with_context(|| format!("reading policy {}", path.display()))
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    let t = now();
    match cli.verb {
        Verb::CreateKeystore { keystore } => {
            Keystore::create(&keystore, domain_id()?, t)?;
            println!("keystore {}", keystore.display());
        }
        Verb::CreateEnclave { keystore, enclave } => {
            let ks = Keystore::open(&keystore)?;
            env::validate_enclave_name(&enclave)?;
            let grants =
                policy::grants_for(&DEFAULT_POLICY.replace("ENCLAVE", &enclave), &enclave)?;
            let dir = ks.create_enclave(&enclave, &grants, domain_id()?, t)?;
            println!("enclave {enclave}: {}", dir.display());
        }
        Verb::CreatePermission {
            keystore,
            enclave,
            policy: file,
        } => {
            let ks = Keystore::open(&keystore)?;
            let grants = policy::grants_for(&read_policy(&file)?, &enclave)
                .with_context(|| format!("in {}", file.display()))?;
            ks.write_permissions(&enclave, &grants, domain_id()?, t)?;
            println!("permissions of {enclave} signed");
        }
        Verb::GenerateArtifacts {
            keystore,
            policies,
            enclaves,
        } => {
            let ks = Keystore::create(&keystore, domain_id()?, t)?;
            let mut made = 0;
            let mut found: Vec<String> = Vec::new();
            for file in &policies {
                let parsed = policy::parse(&read_policy(file)?)
                    .with_context(|| format!("in {}", file.display()))?;
                for e in parsed {
                    if enclaves.is_empty() || enclaves.contains(&e.path) {
                        ks.create_enclave(&e.path, &e.grants, domain_id()?, t)?;
                        println!("enclave {}", e.path);
                        found.push(e.path);
                        made += 1;
                    }
                }
            }
            if !policies.is_empty() {
                if let Some(e) = enclaves.iter().find(|e| !found.contains(e)) {
                    anyhow::bail!("enclave {e} is in none of the policy files");
                }
            }
            for e in &enclaves {
                if !policies.is_empty() {
                    continue;
                }
                let grants = policy::grants_for(&DEFAULT_POLICY.replace("ENCLAVE", e), e)?;
                ks.create_enclave(e, &grants, domain_id()?, t)?;
                println!("enclave {e}");
                made += 1;
            }
            println!("{made} enclaves in {}", keystore.display());
        }
        Verb::Policy { namespaces } => {
            for ns in &namespaces {
                env::validate_enclave_name(ns).with_context(|| format!("namespace {ns}"))?;
            }
            let ns: Vec<&str> = namespaces.iter().map(String::as_str).collect();
            print!("{}", product::policy_xml(&ns));
        }
        Verb::Check { keystore, enclave } => {
            env::validate_enclave_name(&enclave)?;
            let dir = env::enclave_path(&keystore, &enclave);
            let ok = brake_security::check_enclave(&dir, t)?;
            println!(
                "{}: {} valid until {}",
                ok.dir.display(),
                ok.subject,
                ok.not_after
            );
        }
    }
    Ok(())
}
