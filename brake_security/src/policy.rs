//! Policies in the SROS2 policy XML format (version 0.2.0):
//!
//! ```xml
//! <policy version="0.2.0">
//!   <enclaves>
//!     <enclave path="/brake/brake_controller">
//!       <profiles>
//!         <profile ns="/brake" node="brake_controller">
//!           <topics publish="ALLOW"><topic>valve_command</topic></topics>
//!           <topics subscribe="ALLOW"><topic>supporting_force</topic></topics>
//!           <services reply="ALLOW"><service>~/get_parameters</service></services>
//!         </profile>
//!       </profiles>
//!     </enclave>
//!   </enclaves>
//! </policy>
//! ```
//!
//! translated to DDS topic names as sros2's `permissions.xsl` does: a name starting with
//! `/` is absolute, `~` is under the node (`<ns>/<node>`), anything else under `ns`;
//! topics get `rt`, service requests `rq...Request` and replies `rr...Reply`, actions their
//! five topics.

use std::collections::BTreeSet;

/// DDS topic names one rule allows (or denies) to publish and to subscribe.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Rules {
    pub publish: BTreeSet<String>,
    pub subscribe: BTreeSet<String>,
}

impl Rules {
    pub fn is_empty(&self) -> bool {
        self.publish.is_empty() && self.subscribe.is_empty()
    }
}

/// Everything one enclave's profiles allow and deny.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct EnclaveGrants {
    pub allow: Rules,
    pub deny: Rules,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EnclavePolicy {
    pub path: String,
    pub grants: EnclaveGrants,
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PolicyError {
    #[error("policy: not XML: {0}")]
    Xml(String),
    #[error("policy: {0}")]
    Invalid(String),
    #[error("policy has no enclave `{0}`")]
    NoSuchEnclave(String),
}

/// Parses a policy document into its enclaves, in document order.
pub fn parse(xml: &str) -> Result<Vec<EnclavePolicy>, PolicyError> {
    let doc = roxmltree::Document::parse(xml).map_err(|e| PolicyError::Xml(e.to_string()))?;
    let root = doc.root_element();
    if !root.has_tag_name("policy") {
        return Err(PolicyError::Invalid(format!(
            "the root element is <{}>, expected <policy>",
            root.tag_name().name()
        )));
    }
    let mut out = Vec::new();
    for enclave in root
        .children()
        .filter(|n| n.has_tag_name("enclaves"))
        .flat_map(|n| n.children().filter(|c| c.has_tag_name("enclave")))
    {
        let path = enclave
            .attribute("path")
            .ok_or_else(|| PolicyError::Invalid("an <enclave> without path".into()))?;
        crate::env::validate_enclave_name(path).map_err(|e| PolicyError::Invalid(e.to_string()))?;
        let mut grants = EnclaveGrants::default();
        for profile in enclave
            .children()
            .filter(|n| n.has_tag_name("profiles"))
            .flat_map(|n| n.children().filter(|c| c.has_tag_name("profile")))
        {
            let ns = profile.attribute("ns").unwrap_or("/");
            let node = profile.attribute("node").ok_or_else(|| {
                PolicyError::Invalid(format!("a <profile> of enclave {path} without node"))
            })?;
            for group in profile.children().filter(|n| n.is_element()) {
                translate(&mut grants, group, ns, node, path)?;
            }
        }
        out.push(EnclavePolicy {
            path: path.to_string(),
            grants,
        });
    }
    if out.is_empty() {
        return Err(PolicyError::Invalid("no <enclaves>/<enclave>".into()));
    }
    Ok(out)
}

/// The grants of `enclave` in a policy document.
pub fn grants_for(xml: &str, enclave: &str) -> Result<EnclaveGrants, PolicyError> {
    parse(xml)?
        .into_iter()
        .find(|e| e.path == enclave)
        .map(|e| e.grants)
        .ok_or_else(|| PolicyError::NoSuchEnclave(enclave.to_string()))
}

/// The fully qualified name of `name` in a profile (`permissions.xsl`'s rule).
fn qualify(name: &str, ns: &str, node: &str) -> String {
    let ns = if ns.ends_with('/') {
        ns.to_string()
    } else {
        format!("{ns}/")
    };
    if name.starts_with('/') {
        name.to_string()
    } else if let Some(rest) = name.strip_prefix('~') {
        format!("{ns}{node}{rest}")
    } else {
        format!("{ns}{name}")
    }
}

fn translate(
    grants: &mut EnclaveGrants,
    group: roxmltree::Node,
    ns: &str,
    node: &str,
    enclave: &str,
) -> Result<(), PolicyError> {
    let (item, verbs): (&str, &[&str]) = match group.tag_name().name() {
        "topics" => ("topic", &["publish", "subscribe"]),
        "services" => ("service", &["request", "reply"]),
        "actions" => ("action", &["call", "execute"]),
        other => {
            return Err(PolicyError::Invalid(format!(
                "enclave {enclave}: unknown element <{other}> in a profile"
            )))
        }
    };
    let names: Vec<String> = group
        .children()
        .filter(|c| c.has_tag_name(item))
        .map(|c| qualify(c.text().unwrap_or("").trim(), ns, node))
        .collect();
    for attr in group.attributes() {
        let verb = attr.name();
        if !verbs.contains(&verb) {
            return Err(PolicyError::Invalid(format!(
                "enclave {enclave}: <{}> has no attribute `{verb}`",
                group.tag_name().name()
            )));
        }
        let rules = match attr.value() {
            "ALLOW" => &mut grants.allow,
            "DENY" => &mut grants.deny,
            v => {
                return Err(PolicyError::Invalid(format!(
                    "enclave {enclave}: `{verb}=\"{v}\"`, expected ALLOW or DENY"
                )))
            }
        };
        for n in &names {
            let (publish, subscribe): (Vec<String>, Vec<String>) = match verb {
                "publish" => (vec![format!("rt{n}")], vec![]),
                "subscribe" => (vec![], vec![format!("rt{n}")]),
                "request" => (vec![format!("rq{n}Request")], vec![format!("rr{n}Reply")]),
                "reply" => (vec![format!("rr{n}Reply")], vec![format!("rq{n}Request")]),
                "call" | "execute" => {
                    let requests = ["cancel_goal", "get_result", "send_goal"]
                        .map(|s| format!("rq{n}/_action/{s}Request"));
                    let mut replies: Vec<String> = ["cancel_goal", "get_result", "send_goal"]
                        .map(|s| format!("rr{n}/_action/{s}Reply"))
                        .into();
                    replies.push(format!("rt{n}/_action/feedback"));
                    replies.push(format!("rt{n}/_action/status"));
                    if verb == "call" {
                        (requests.into(), replies)
                    } else {
                        (replies, requests.into())
                    }
                }
                _ => unreachable!("verbs are checked above"),
            };
            rules.publish.extend(publish);
            rules.subscribe.extend(subscribe);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const POLICY: &str = r#"<?xml version="1.0" encoding="UTF-8"?>
<policy version="0.2.0">
  <enclaves>
    <enclave path="/brake/brake_controller">
      <profiles>
        <profile ns="/brake" node="brake_controller">
          <topics publish="ALLOW"><topic>valve_command</topic><topic>/diagnostics</topic></topics>
          <topics subscribe="ALLOW" publish="DENY"><topic>supporting_force</topic></topics>
          <services reply="ALLOW"><service>~/get_parameters</service></services>
          <actions call="ALLOW"><action>/a</action></actions>
        </profile>
      </profiles>
    </enclave>
  </enclaves>
</policy>"#;

    #[test]
    fn names_translate_as_permissions_xsl_does() {
        let g = grants_for(POLICY, "/brake/brake_controller").unwrap();
        let set = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<BTreeSet<_>>();
        assert_eq!(
            g.allow.publish,
            set(&[
                "rq/a/_action/cancel_goalRequest",
                "rq/a/_action/get_resultRequest",
                "rq/a/_action/send_goalRequest",
                "rr/brake/brake_controller/get_parametersReply",
                "rt/brake/valve_command",
                "rt/diagnostics",
            ])
        );
        assert_eq!(
            g.allow.subscribe,
            set(&[
                "rq/brake/brake_controller/get_parametersRequest",
                "rr/a/_action/cancel_goalReply",
                "rr/a/_action/get_resultReply",
                "rr/a/_action/send_goalReply",
                "rt/a/_action/feedback",
                "rt/a/_action/status",
                "rt/brake/supporting_force",
            ])
        );
        assert_eq!(g.deny.publish, set(&["rt/brake/supporting_force"]));
    }

    #[test]
    fn errors_name_what_is_wrong() {
        let e = grants_for(POLICY, "/other").unwrap_err();
        assert_eq!(e.to_string(), "policy has no enclave `/other`");
        let bad = POLICY.replace("publish=\"ALLOW\"", "publish=\"YES\"");
        assert!(parse(&bad)
            .unwrap_err()
            .to_string()
            .contains("`publish=\"YES\"`"));
        let bad = POLICY.replace("reply=", "write=");
        assert!(parse(&bad)
            .unwrap_err()
            .to_string()
            .contains("no attribute `write`"));
        assert!(parse("<policy/>").is_err());
        assert!(parse("not xml").is_err());
    }
}
