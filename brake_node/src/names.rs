//! ROS 2 name resolution for topics: relative names live under the node's namespace
//! (default `/brake`, so many units run side by side as `/car1/bogie1/disc1/...`),
//! `~/x` under the node itself, `/x` is absolute; remaps (`-r from:=to`) apply to the
//! resolved name.

/// Default namespace of a brake unit.
pub const DEFAULT_NAMESPACE: &str = "/brake";

/// Resolves `name` for a node `node` in namespace `ns` (absolute, no trailing slash).
pub fn resolve(ns: &str, node: &str, name: &str) -> String {
    let ns = ns.trim_end_matches('/');
    if let Some(rest) = name.strip_prefix("~/") {
        format!("{ns}/{node}/{rest}")
    } else if name.starts_with('/') {
        name.to_string()
    } else {
        format!("{ns}/{name}")
    }
}

/// Resolves `name` and applies the first matching remap (both sides resolved too).
pub fn resolve_with_remaps(
    ns: &str,
    node: &str,
    name: &str,
    remaps: &[(String, String)],
) -> String {
    let resolved = resolve(ns, node, name);
    for (from, to) in remaps {
        if resolve(ns, node, from) == resolved {
            return resolve(ns, node, to);
        }
    }
    resolved
}

/// Splits an absolute topic name into (namespace, base name) as DDS topic naming needs.
pub fn split(absolute: &str) -> (String, String) {
    match absolute.rsplit_once('/') {
        Some(("", base)) => ("/".to_string(), base.to_string()),
        Some((ns, base)) => (ns.to_string(), base.to_string()),
        None => ("/".to_string(), absolute.to_string()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relative_private_and_absolute_names() {
        assert_eq!(
            resolve("/brake", "ctrl", "force_demand"),
            "/brake/force_demand"
        );
        assert_eq!(
            resolve("/car1/bogie1/disc1", "ctrl", "pressure"),
            "/car1/bogie1/disc1/pressure"
        );
        assert_eq!(resolve("/brake", "ctrl", "~/status"), "/brake/ctrl/status");
        assert_eq!(resolve("/brake", "ctrl", "/clock"), "/clock");
        // A node in the root namespace: no double slash.
        assert_eq!(resolve("/", "ctrl", "force_demand"), "/force_demand");
    }

    #[test]
    fn remaps_match_on_resolved_names() {
        let remaps = vec![
            ("force_demand".to_string(), "/vehicle/demand".to_string()),
            ("/brake/pressure".to_string(), "p".to_string()),
        ];
        assert_eq!(
            resolve_with_remaps("/brake", "c", "force_demand", &remaps),
            "/vehicle/demand"
        );
        assert_eq!(
            resolve_with_remaps("/brake", "c", "pressure", &remaps),
            "/brake/p"
        );
        assert_eq!(
            resolve_with_remaps("/brake", "c", "friction", &remaps),
            "/brake/friction"
        );
        assert_eq!(
            split("/brake/force_demand"),
            ("/brake".into(), "force_demand".into())
        );
        assert_eq!(split("/clock"), ("/".into(), "clock".into()));
    }
}
