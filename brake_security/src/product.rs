//! The brake suite's own policy: which node may publish and subscribe to which topic, per
//! unit namespace. Only the plant publishes plant outputs and `/clock`, only the controller
//! `valve_command`; demand sources are enclaves of their own; the recorder may subscribe
//! to everything. Every node may publish its log and parameter events and answer its own
//! parameter services. `docs/security.md` explains each grant.

/// The enclave a node of the suite uses in unit namespace `ns` (`/brake/brake_controller`).
pub fn enclave_of(ns: &str, node: &str) -> String {
    format!("{}/{node}", ns.trim_end_matches('/'))
}

/// The recorder's enclave: one recorder records every unit.
pub const RECORDER_ENCLAVE: &str = "/brake_recorder";
/// The node name a demand source (rig operator, bogie software) runs under.
pub const DEMAND_SOURCE_NODE: &str = "demand_source";

/// The parameter services every rcl and ros2-client node answers.
const PARAMETER_SERVICES: [&str; 7] = [
    "~/describe_parameters",
    "~/get_parameter_types",
    "~/get_parameters",
    "~/get_type_description",
    "~/list_parameters",
    "~/set_parameters",
    "~/set_parameters_atomically",
];

struct Profile<'a> {
    node: &'a str,
    publish: &'a [&'a str],
    subscribe: &'a [&'a str],
}

/// The nodes of one unit and their topics (names relative to the unit namespace).
const UNIT: [Profile<'static>; 4] = [
    Profile {
        node: "brake_plant_sim",
        // `clock`: with several units each plant's `/clock` is remapped into its namespace.
        publish: &[
            "/clock",
            "clock",
            "supporting_force",
            "pressure",
            "brake_state",
            "controller_state_held",
        ],
        subscribe: &[
            "/clock",
            "clock",
            "valve_command",
            "friction",
            "suspension",
            "force_demand",
            "controller_state",
        ],
    },
    Profile {
        node: "brake_controller",
        publish: &["valve_command", "controller_state"],
        subscribe: &[
            "/clock",
            "clock",
            "force_demand",
            "supporting_force",
            "pressure",
            "controller_state_held",
        ],
    },
    Profile {
        node: "brake_disturbance",
        publish: &["friction", "suspension", "force_demand"],
        subscribe: &["/clock", "clock", "brake_state"],
    },
    Profile {
        node: DEMAND_SOURCE_NODE,
        publish: &["force_demand"],
        subscribe: &["brake_state"],
    },
];

fn profile_xml(out: &mut String, ns: &str, p: &Profile) {
    let topics = |out: &mut String, verb: &str, names: &[&str]| {
        out.push_str(&format!("          <topics {verb}=\"ALLOW\">\n"));
        for n in names {
            out.push_str(&format!("            <topic>{n}</topic>\n"));
        }
        out.push_str("          </topics>\n");
    };
    out.push_str(&format!(
        "        <profile ns=\"{ns}\" node=\"{}\">\n",
        p.node
    ));
    let mut publish: Vec<&str> = p.publish.to_vec();
    publish.extend(["/diagnostics", "/rosout", "/parameter_events"]);
    topics(out, "publish", &publish);
    let mut subscribe: Vec<&str> = p.subscribe.to_vec();
    // Every node reads `/clock`: a ros2-client node's spinner subscribes it whatever
    // `use_sim_time` says, and cannot start without it.
    for t in ["/clock", "/parameter_events"] {
        if !subscribe.contains(&t) {
            subscribe.push(t);
        }
    }
    topics(out, "subscribe", &subscribe);
    out.push_str("          <services reply=\"ALLOW\">\n");
    for s in PARAMETER_SERVICES {
        out.push_str(&format!("            <service>{s}</service>\n"));
    }
    out.push_str("          </services>\n        </profile>\n");
}

/// The policy (SROS2 policy XML 0.2.0) for units in `namespaces` (`["/brake"]` for one).
pub fn policy_xml(namespaces: &[&str]) -> String {
    let mut out = String::from(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<!-- The brake suite's access policy (brake_keystore policy). -->\n<policy version=\"0.2.0\">\n  <enclaves>\n",
    );
    for ns in namespaces {
        for p in &UNIT {
            out.push_str(&format!(
                "    <enclave path=\"{}\">\n      <profiles>\n",
                enclave_of(ns, p.node)
            ));
            profile_xml(&mut out, ns, p);
            out.push_str("      </profiles>\n    </enclave>\n");
        }
    }
    out.push_str(&format!(
        "    <enclave path=\"{RECORDER_ENCLAVE}\">\n      <profiles>\n"
    ));
    profile_xml(
        &mut out,
        "/",
        &Profile {
            node: "brake_recorder",
            publish: &[],
            subscribe: &["/*"],
        },
    );
    out.push_str("      </profiles>\n    </enclave>\n  </enclaves>\n</policy>\n");
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_the_controller_may_publish_valve_command_and_only_the_plant_plant_outputs() {
        let policy = crate::policy::parse(&policy_xml(&["/brake", "/unit2"])).unwrap();
        assert_eq!(policy.len(), 2 * 4 + 1);
        let publishers = |topic: &str| -> Vec<String> {
            policy
                .iter()
                .filter(|e| e.grants.allow.publish.contains(topic))
                .map(|e| e.path.clone())
                .collect()
        };
        assert_eq!(
            publishers("rt/brake/valve_command"),
            ["/brake/brake_controller"]
        );
        assert_eq!(
            publishers("rt/unit2/valve_command"),
            ["/unit2/brake_controller"]
        );
        assert_eq!(
            publishers("rt/brake/supporting_force"),
            ["/brake/brake_plant_sim"]
        );
        assert_eq!(publishers("rt/brake/pressure"), ["/brake/brake_plant_sim"]);
        assert_eq!(
            publishers("rt/clock"),
            ["/brake/brake_plant_sim", "/unit2/brake_plant_sim"]
        );
        assert_eq!(
            publishers("rt/brake/force_demand"),
            ["/brake/brake_disturbance", "/brake/demand_source"]
        );
        let recorder = policy.iter().find(|e| e.path == RECORDER_ENCLAVE).unwrap();
        assert!(recorder.grants.allow.subscribe.contains("rt/*"));
        let recorder_topics: Vec<&String> = recorder
            .grants
            .allow
            .publish
            .iter()
            .filter(|t| t.starts_with("rt/"))
            .collect();
        assert_eq!(
            recorder_topics,
            ["rt/diagnostics", "rt/parameter_events", "rt/rosout"]
        );
        assert!(policy.iter().all(|e| e.grants.deny.is_empty()));
    }
}
