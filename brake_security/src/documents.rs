//! The two signed XML documents of DDS Security, as SROS2 writes them: the domain
//! governance (SROS2's defaults) and a participant's permissions (one grant per enclave,
//! from a policy), and the checks a node makes on them before it starts.

use std::path::Path;

use openssl::x509::X509;

use crate::check::{subject_string, FileError, Problem};
use crate::policy::{EnclaveGrants, Rules};

/// SROS2's default governance for `domain_id` (sros2 writes `ROS_DOMAIN_ID` into it): no
/// unauthenticated participants, join access control, discovery, liveliness and data
/// encrypted, RTPS messages signed.
pub fn default_governance(domain_id: u16) -> String {
    r#"<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_governance.xsd">
  <domain_access_rules>
    <domain_rule>
      <domains>
        <id>DOMAIN_ID</id>
      </domains>
      <allow_unauthenticated_participants>false</allow_unauthenticated_participants>
      <enable_join_access_control>true</enable_join_access_control>
      <discovery_protection_kind>ENCRYPT</discovery_protection_kind>
      <liveliness_protection_kind>ENCRYPT</liveliness_protection_kind>
      <rtps_protection_kind>SIGN</rtps_protection_kind>
      <topic_access_rules>
        <topic_rule>
          <topic_expression>*</topic_expression>
          <enable_discovery_protection>true</enable_discovery_protection>
          <enable_liveliness_protection>true</enable_liveliness_protection>
          <enable_read_access_control>true</enable_read_access_control>
          <enable_write_access_control>true</enable_write_access_control>
          <metadata_protection_kind>ENCRYPT</metadata_protection_kind>
          <data_protection_kind>ENCRYPT</data_protection_kind>
        </topic_rule>
      </topic_access_rules>
    </domain_rule>
  </domain_access_rules>
</dds>
"#
    .replace("DOMAIN_ID", &domain_id.to_string())
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

fn rule(out: &mut String, tag: &str, rules: &Rules, domain_id: u16) {
    if rules.is_empty() {
        return;
    }
    out.push_str(&format!(
        "      <{tag}>\n        <domains>\n          <id>{domain_id}</id>\n        </domains>\n"
    ));
    for (kind, topics) in [("publish", &rules.publish), ("subscribe", &rules.subscribe)] {
        if topics.is_empty() {
            continue;
        }
        out.push_str(&format!("        <{kind}>\n          <topics>\n"));
        for t in topics {
            out.push_str(&format!("            <topic>{}</topic>\n", escape(t)));
        }
        out.push_str(&format!("          </topics>\n        </{kind}>\n"));
    }
    out.push_str(&format!("      </{tag}>\n"));
}

/// ISO 8601 in UTC, as sros2 writes validity (`2026-12-24T06:00:00+00:00`).
pub fn iso_utc(unix: i64) -> String {
    let days = unix.div_euclid(86_400);
    let secs = unix.rem_euclid(86_400);
    let (y, m, d) = civil_from_days(days);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}+00:00",
        secs / 3600,
        secs / 60 % 60,
        secs % 60
    )
}

/// Days since 1970-01-01 to (year, month, day), proleptic Gregorian (H. Hinnant's algorithm).
fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    (yoe + era * 400 + i64::from(m <= 2), m, d)
}

fn days_from_civil(y: i64, m: u32, d: u32) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y.rem_euclid(400);
    let mp = i64::from(if m > 2 { m - 3 } else { m + 9 });
    let doy = (153 * mp + 2) / 5 + i64::from(d) - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// Parses an XSD dateTime as DDS Security documents use it: `YYYY-MM-DDTHH:MM:SS`, with
/// optional fractional seconds and `Z` or `+HH:MM` / `-HH:MM` (none means UTC).
pub fn parse_xsd_datetime(s: &str) -> Option<i64> {
    let s = s.trim();
    let (date, time) = s.split_once('T')?;
    let mut dp = date.splitn(3, '-');
    let y: i64 = dp.next()?.parse().ok()?;
    let m: u32 = dp.next()?.parse().ok()?;
    let d: u32 = dp.next()?.parse().ok()?;
    if !(1..=12).contains(&m) || !(1..=31).contains(&d) {
        return None;
    }
    let (clock, offset) = if let Some(c) = time.strip_suffix('Z') {
        (c, 0)
    } else if let Some(i) = time.rfind(['+', '-']) {
        let (c, off) = time.split_at(i);
        let sign = if off.starts_with('-') { -1 } else { 1 };
        let (oh, om) = off[1..].split_once(':')?;
        (
            c,
            sign * (oh.parse::<i64>().ok()? * 3600 + om.parse::<i64>().ok()? * 60),
        )
    } else {
        (time, 0)
    };
    let mut tp = clock.splitn(3, ':');
    let h: i64 = tp.next()?.parse().ok()?;
    let mi: i64 = tp.next()?.parse().ok()?;
    let sec: f64 = tp.next()?.parse().ok()?;
    if h > 23 || mi > 59 || !(0.0..61.0).contains(&sec) {
        return None;
    }
    Some(days_from_civil(y, m, d) * 86_400 + h * 3600 + mi * 60 + sec as i64 - offset)
}

/// The permissions document of one enclave: one grant named after it, for `subject`,
/// valid from `not_before` to `not_after` [s since 1970, UTC], default DENY.
pub fn permissions_xml(
    enclave: &str,
    subject: &str,
    grants: &EnclaveGrants,
    domain_id: u16,
    not_before: i64,
    not_after: i64,
) -> String {
    let mut out = String::from(
        "<dds xmlns:xsi=\"http://www.w3.org/2001/XMLSchema-instance\" xsi:noNamespaceSchemaLocation=\"http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_permissions.xsd\">\n  <permissions>\n",
    );
    out.push_str(&format!(
        "    <grant name=\"{}\">\n      <subject_name>{}</subject_name>\n      <validity>\n        <not_before>{}</not_before>\n        <not_after>{}</not_after>\n      </validity>\n",
        escape(enclave),
        escape(subject),
        iso_utc(not_before),
        iso_utc(not_after)
    ));
    rule(&mut out, "deny_rule", &grants.deny, domain_id);
    rule(&mut out, "allow_rule", &grants.allow, domain_id);
    // What rmw implementations with a ROS graph topic need (sros2 adds it for them).
    let discovery = Rules {
        publish: ["ros_discovery_info".to_string()].into(),
        subscribe: ["ros_discovery_info".to_string()].into(),
    };
    rule(&mut out, "allow_rule", &discovery, domain_id);
    out.push_str("      <default>DENY</default>\n    </grant>\n  </permissions>\n</dds>\n");
    out
}

fn malformed(path: &Path, expected: &'static str, detail: impl Into<String>) -> FileError {
    FileError {
        path: path.to_path_buf(),
        problem: Problem::Malformed {
            expected,
            detail: detail.into(),
        },
    }
}

/// The signed governance holds a DDS governance document.
pub fn check_governance(path: &Path, content: &[u8]) -> Result<(), FileError> {
    let text = std::str::from_utf8(content)
        .map_err(|e| malformed(path, "governance document", e.to_string()))?;
    let doc = roxmltree::Document::parse(text)
        .map_err(|e| malformed(path, "governance document", e.to_string()))?;
    if !doc
        .descendants()
        .any(|n| n.has_tag_name("domain_access_rules"))
    {
        return Err(malformed(
            path,
            "governance document",
            "no <domain_access_rules>",
        ));
    }
    Ok(())
}

/// The signed permissions hold a grant for the certificate's subject that is valid now.
pub fn check_permissions(
    path: &Path,
    content: &[u8],
    cert: &X509,
    unix_now: i64,
) -> Result<(), FileError> {
    let expected = "permissions document";
    let text =
        std::str::from_utf8(content).map_err(|e| malformed(path, expected, e.to_string()))?;
    let doc =
        roxmltree::Document::parse(text).map_err(|e| malformed(path, expected, e.to_string()))?;
    let subject = subject_string(cert);
    let norm = |s: &str| s.replace(' ', "");
    let grant = doc
        .descendants()
        .filter(|n| n.has_tag_name("grant"))
        .find(|g| {
            g.children()
                .find(|c| c.has_tag_name("subject_name"))
                .and_then(|c| c.text())
                .is_some_and(|t| norm(t.trim()) == norm(&subject))
        })
        .ok_or_else(|| FileError {
            path: path.to_path_buf(),
            problem: Problem::Mismatch(format!(
                "has no grant for the certificate's subject `{subject}`"
            )),
        })?;
    let time = |tag: &str| -> Result<i64, FileError> {
        let t = grant
            .descendants()
            .find(|n| n.has_tag_name(tag))
            .and_then(|n| n.text())
            .ok_or_else(|| malformed(path, expected, format!("grant without <{tag}>")))?;
        parse_xsd_datetime(t)
            .ok_or_else(|| malformed(path, expected, format!("<{tag}>{t}</{tag}> is not a date")))
    };
    let (not_before, not_after) = (time("not_before")?, time("not_after")?);
    if unix_now > not_after {
        return Err(FileError {
            path: path.to_path_buf(),
            problem: Problem::Expired {
                not_after: iso_utc(not_after),
                now: iso_utc(unix_now),
            },
        });
    }
    if unix_now < not_before {
        return Err(FileError {
            path: path.to_path_buf(),
            problem: Problem::NotYetValid {
                not_before: iso_utc(not_before),
                now: iso_utc(unix_now),
            },
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dates_round_trip_and_offsets_count() {
        for t in [0, 951_782_400, 1_798_096_000, 4_102_444_799] {
            assert_eq!(parse_xsd_datetime(&iso_utc(t)), Some(t), "{}", iso_utc(t));
        }
        assert_eq!(iso_utc(951_782_400), "2000-02-29T00:00:00+00:00");
        assert_eq!(
            parse_xsd_datetime("2000-02-29T01:00:00+01:00"),
            Some(951_782_400)
        );
        assert_eq!(
            parse_xsd_datetime("2000-02-29T00:00:00Z"),
            Some(951_782_400)
        );
        assert_eq!(parse_xsd_datetime("2000-02-29T00:00:00"), Some(951_782_400));
        assert_eq!(
            parse_xsd_datetime("2000-02-29T00:00:00.5Z"),
            Some(951_782_400)
        );
        for bad in [
            "",
            "2000-02-29",
            "2000-13-01T00:00:00",
            "2000-01-01T25:00:00",
            "x",
        ] {
            assert_eq!(parse_xsd_datetime(bad), None, "{bad}");
        }
    }
}
