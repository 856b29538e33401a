//! `ros2msg` schema texts: a type's .msg definition followed by each type it depends on,
//! once, depth first, each after 80 `=` and `MSG: pkg/Type`.

const TIME: &str = "int32 sec\nuint32 nanosec\n";
const HEADER: &str = "builtin_interfaces/Time stamp\nstring frame_id\n";
const FLUID_PRESSURE: &str = "std_msgs/Header header\nfloat64 fluid_pressure\nfloat64 variance\n";
const CLOCK: &str = "builtin_interfaces/Time clock\n";
const KEY_VALUE: &str = "string key\nstring value\n";
const DIAGNOSTIC_STATUS: &str = "byte OK=0\nbyte WARN=1\nbyte ERROR=2\nbyte STALE=3\nbyte level\nstring name\nstring message\nstring hardware_id\nKeyValue[] values\n";
const DIAGNOSTIC_ARRAY: &str = "std_msgs/Header header\nDiagnosticStatus[] status\n";

/// (ROS type name `pkg/msg/Type`, .msg text, direct dependencies).
fn definition(ty: &str) -> Option<(&'static str, Vec<&'static str>)> {
    let brake = |name: &str| {
        brake_msgs::MSG_DEFINITIONS
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, t)| *t)
    };
    Some(match ty {
        "builtin_interfaces/msg/Time" => (TIME, vec![]),
        "std_msgs/msg/Header" => (HEADER, vec!["builtin_interfaces/msg/Time"]),
        "sensor_msgs/msg/FluidPressure" => (FLUID_PRESSURE, vec!["std_msgs/msg/Header"]),
        "rosgraph_msgs/msg/Clock" => (CLOCK, vec!["builtin_interfaces/msg/Time"]),
        "diagnostic_msgs/msg/KeyValue" => (KEY_VALUE, vec![]),
        "diagnostic_msgs/msg/DiagnosticStatus" => {
            (DIAGNOSTIC_STATUS, vec!["diagnostic_msgs/msg/KeyValue"])
        }
        "diagnostic_msgs/msg/DiagnosticArray" => (
            DIAGNOSTIC_ARRAY,
            vec![
                "std_msgs/msg/Header",
                "diagnostic_msgs/msg/DiagnosticStatus",
            ],
        ),
        other if other.starts_with("brake_msgs/msg/") => {
            (brake(other)?, vec!["std_msgs/msg/Header"])
        }
        _ => return None,
    })
}

/// The full schema text for `ty`, or `None` for a type this suite does not know.
pub fn ros2msg(ty: &str) -> Option<String> {
    let (text, _) = definition(ty)?;
    let mut out = text.to_string();
    let mut seen = vec![ty.to_string()];
    fn walk(ty: &str, out: &mut String, seen: &mut Vec<String>) -> Option<()> {
        let (_, deps) = definition(ty)?;
        for d in deps {
            if seen.iter().any(|s| s == d) {
                continue;
            }
            seen.push(d.to_string());
            let (text, _) = definition(d)?;
            out.push_str(&"=".repeat(80));
            out.push('\n');
            out.push_str(&format!("MSG: {}\n", d.replace("/msg/", "/")));
            out.push_str(text);
            walk(d, out, seen)?;
        }
        Some(())
    }
    walk(ty, &mut out, &mut seen)?;
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dependencies_follow_once_each() {
        let s = ros2msg("brake_msgs/msg/BrakeState").unwrap();
        assert!(s.contains("float64 supporting_force"));
        assert_eq!(s.matches("MSG: std_msgs/Header").count(), 1);
        assert_eq!(s.matches("MSG: builtin_interfaces/Time").count(), 1);
        let d = ros2msg("diagnostic_msgs/msg/DiagnosticArray").unwrap();
        assert_eq!(d.matches(&"=".repeat(80)).count(), 4, "{d}");
        assert!(ros2msg("nope/msg/X").is_none());
    }
}
