//! Keystores written here pass the checks a node makes, and the checks name the file and
//! the fault for each way an enclave can be broken; a keystore made by sros2 (`ros2
//! security`) passes them too and takes new enclaves from this tool.

use std::path::{Path, PathBuf};

use brake_security::check::{check_enclave, Problem};
use brake_security::env::enclave_path;
use brake_security::policy::grants_for;
use brake_security::{product, Keystore};

/// 2026-12-24T00:00:00Z: the tests' "now", so results do not depend on the clock.
const NOW: i64 = 1_798_070_400;
const DAY: i64 = 86_400;
const CONTROLLER: &str = "/brake/brake_controller";

fn keystore(dir: &Path) -> Keystore {
    let ks = Keystore::create(dir, 0, NOW).unwrap();
    let grants = grants_for(&product::policy_xml(&["/brake"]), CONTROLLER).unwrap();
    ks.create_enclave(CONTROLLER, &grants, 0, NOW).unwrap();
    ks
}

fn problem(dir: &Path, at: i64) -> (PathBuf, Problem) {
    let e = check_enclave(dir, at).unwrap_err();
    (e.path, e.problem)
}

#[test]
fn a_new_enclave_checks_and_its_permissions_are_the_policy() {
    let tmp = tempfile::tempdir().unwrap();
    keystore(tmp.path());
    let dir = enclave_path(tmp.path(), CONTROLLER);
    let ok = check_enclave(&dir, NOW + DAY).unwrap();
    assert_eq!(ok.subject, format!("CN={CONTROLLER}"));
    let xml = std::fs::read_to_string(dir.join("permissions.xml")).unwrap();
    assert!(xml.contains("<topic>rt/brake/valve_command</topic>"));
    assert!(xml.contains(&format!("<subject_name>CN={CONTROLLER}</subject_name>")));
    assert!(xml.contains("<not_before>2026-12-24T00:00:00+00:00</not_before>"));
    assert!(xml.contains("<default>DENY</default>"));
    // The layout of `ros2 security`: shared CA files as relative links.
    for (link, target) in [
        (
            "identity_ca.cert.pem",
            "../../../public/identity_ca.cert.pem",
        ),
        (
            "permissions_ca.cert.pem",
            "../../../public/permissions_ca.cert.pem",
        ),
        ("governance.p7s", "../../governance.p7s"),
    ] {
        assert_eq!(
            std::fs::read_link(dir.join(link)).unwrap(),
            Path::new(target)
        );
    }
    assert_eq!(
        std::fs::read_link(tmp.path().join("public/identity_ca.cert.pem")).unwrap(),
        Path::new("ca.cert.pem")
    );
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(dir.join("key.pem"))
            .unwrap()
            .permissions()
            .mode();
        assert_eq!(mode & 0o077, 0, "key.pem readable by others: {mode:o}");
    }
}

#[test]
fn missing_tampered_foreign_and_expired_files_are_named() {
    let tmp = tempfile::tempdir().unwrap();
    keystore(tmp.path());
    let dir = enclave_path(tmp.path(), CONTROLLER);

    // Expired: the certificate ends 3650 days after NOW (the permissions too; the
    // certificate is checked first).
    let (path, p) = problem(&dir, NOW + 3651 * DAY);
    assert_eq!(path, dir.join("identity_ca.cert.pem"));
    assert!(matches!(p, Problem::Expired { .. }), "{p}");
    let (_, p) = problem(&dir, NOW - DAY);
    assert!(matches!(p, Problem::NotYetValid { .. }), "{p}");

    // Tampered permissions: one granted topic changed in the signed text.
    let p7s = dir.join("permissions.p7s");
    let good = std::fs::read(&p7s).unwrap();
    let text = String::from_utf8(good.clone()).unwrap();
    assert!(text.contains("rt/brake/valve_command"));
    std::fs::write(
        &p7s,
        text.replacen("rt/brake/pressure", "rt/brake/pressurX", 1),
    )
    .unwrap();
    let (path, p) = problem(&dir, NOW + DAY);
    assert_eq!(path, p7s);
    assert!(
        matches!(
            p,
            Problem::BadSignature {
                ca: "permissions_ca.cert.pem",
                ..
            }
        ),
        "{p}"
    );
    std::fs::write(&p7s, &good).unwrap();

    // Not S/MIME at all.
    std::fs::write(&p7s, b"<dds/>").unwrap();
    let (_, p) = problem(&dir, NOW + DAY);
    assert!(matches!(p, Problem::Malformed { .. }), "{p}");
    std::fs::write(&p7s, &good).unwrap();

    // Missing.
    std::fs::remove_file(dir.join("key.pem")).unwrap();
    let (path, p) = problem(&dir, NOW + DAY);
    assert_eq!((path, p), (dir.join("key.pem"), Problem::Missing));

    // An identity from another keystore (another CA) in this enclave.
    let other = tempfile::tempdir().unwrap();
    keystore(other.path());
    let theirs = enclave_path(other.path(), CONTROLLER);
    std::fs::copy(theirs.join("cert.pem"), dir.join("cert.pem")).unwrap();
    std::fs::copy(theirs.join("key.pem"), dir.join("key.pem")).unwrap();
    let (path, p) = problem(&dir, NOW + DAY);
    assert_eq!(path, dir.join("cert.pem"));
    assert!(
        matches!(
            p,
            Problem::BadSignature {
                ca: "identity_ca.cert.pem",
                ..
            }
        ),
        "{p}"
    );

    // Our certificate with their key.
    let ks = Keystore::open(tmp.path()).unwrap();
    let grants = grants_for(&product::policy_xml(&["/brake"]), CONTROLLER).unwrap();
    ks.create_enclave(CONTROLLER, &grants, 0, NOW).unwrap();
    std::fs::copy(theirs.join("key.pem"), dir.join("key.pem")).unwrap();
    let (path, p) = problem(&dir, NOW + DAY);
    assert_eq!(path, dir.join("key.pem"));
    assert!(matches!(p, Problem::Mismatch(_)), "{p}");

    // Permissions for another subject: the plant's grant signed into the controller's enclave.
    ks.create_enclave(CONTROLLER, &grants, 0, NOW).unwrap();
    ks.create_enclave("/brake/brake_plant_sim", &grants, 0, NOW)
        .unwrap();
    std::fs::copy(
        enclave_path(tmp.path(), "/brake/brake_plant_sim").join("permissions.p7s"),
        &p7s,
    )
    .unwrap();
    let (path, p) = problem(&dir, NOW + DAY);
    assert_eq!(path, p7s);
    assert!(
        matches!(p, Problem::Mismatch(ref m) if m.contains(CONTROLLER)),
        "{p}"
    );
}

#[test]
fn the_openssl_tool_verifies_what_the_keystore_signed() {
    // sros2 and the DDS Security plugins read these with OpenSSL's S/MIME code.
    if std::process::Command::new("openssl")
        .arg("version")
        .output()
        .is_err()
    {
        eprintln!("skipped: no openssl command");
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    keystore(tmp.path());
    let dir = enclave_path(tmp.path(), CONTROLLER);
    for doc in ["governance", "permissions"] {
        let out = std::process::Command::new("openssl")
            .args(["smime", "-verify", "-CAfile"])
            .arg(tmp.path().join("public/permissions_ca.cert.pem"))
            .arg("-in")
            .arg(dir.join(format!("{doc}.p7s")))
            .args(["-text"])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{doc}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let xml = std::fs::read(dir.join(format!("{doc}.xml")))
            .or_else(|_| std::fs::read(tmp.path().join(format!("enclaves/{doc}.xml"))))
            .unwrap();
        let strip = |b: &[u8]| {
            b.iter()
                .copied()
                .filter(|c| *c != b'\r')
                .collect::<Vec<_>>()
        };
        assert_eq!(
            strip(&out.stdout),
            strip(&xml),
            "{doc}: signed text differs"
        );
    }
}

/// `tests/fixtures/sros2_keystore`: made by sros2 (`create_keystore`, then `create_enclave`
/// for /brake/brake_controller, with its default permissions); see
/// `tests/fixtures/make_sros2_keystore.py`.
fn sros2_fixture() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/sros2_keystore")
}

#[test]
fn a_keystore_made_by_sros2_checks_and_takes_our_enclaves() {
    let fixture = sros2_fixture();
    let theirs = enclave_path(&fixture, CONTROLLER);
    let ok = check_enclave(&theirs, NOW).unwrap();
    assert_eq!(ok.subject, format!("CN={CONTROLLER}"));
    // A copy, so the fixture stays as sros2 wrote it.
    let tmp = tempfile::tempdir().unwrap();
    let copy = tmp.path().join("ks");
    let status = std::process::Command::new("cp")
        .arg("-a")
        .arg(&fixture)
        .arg(&copy)
        .status()
        .unwrap();
    assert!(status.success());
    let ks = Keystore::open(&copy).unwrap();
    let plant = "/brake/brake_plant_sim";
    let grants = grants_for(&product::policy_xml(&["/brake"]), plant).unwrap();
    ks.create_enclave(plant, &grants, 0, NOW).unwrap();
    // Its identity and permissions verify against sros2's CA (through the enclave's links).
    check_enclave(&enclave_path(&copy, plant), NOW).unwrap();
    let e = Keystore::open(tmp.path()).err().unwrap();
    assert!(
        e.to_string().contains("public/permissions_ca.cert.pem"),
        "{e}"
    );
}
