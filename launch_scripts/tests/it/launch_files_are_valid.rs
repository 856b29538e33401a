//! The ROS 2 XML launch files (which CI cannot `ros2 launch`) are well-formed XML, use only
//! the `<launch>`, `<arg>` and `<executable>` tags, refer only to declared arguments, start
//! only binaries this workspace builds, and point at parameter and scenario files that exist.

use std::collections::BTreeSet;
use std::path::Path;

const BINARIES: [&str; 4] = [
    "brake_plant_sim",
    "brake_controller",
    "brake_disturbance",
    "brake_recorder",
];

/// `$(var name)` references in `s`.
fn vars(s: &str) -> Vec<String> {
    s.split("$(var ")
        .skip(1)
        .filter_map(|r| r.split(')').next())
        .map(str::to_string)
        .collect()
}

#[test]
fn launch_files_are_valid() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("launch");
    let mut checked = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if !path.to_string_lossy().ends_with(".launch.xml") {
            continue;
        }
        let name = path.display().to_string();
        let text = std::fs::read_to_string(&path).unwrap();
        let doc = roxmltree::Document::parse(&text).unwrap_or_else(|e| panic!("{name}: {e}"));
        let root = doc.root_element();
        assert_eq!(root.tag_name().name(), "launch", "{name}");
        let mut args: BTreeSet<String> = BTreeSet::new();
        let mut started = 0;
        for node in root.children().filter(|n| n.is_element()) {
            for a in node.attributes() {
                for v in vars(a.value()) {
                    assert!(
                        args.contains(&v),
                        "{name}: $(var {v}) before <arg name=\"{v}\">"
                    );
                }
            }
            match node.tag_name().name() {
                "arg" => {
                    let arg = node.attribute("name").expect("arg name");
                    args.insert(arg.to_string());
                    if let Some(d) = node.attribute("default") {
                        // File defaults relative to the launch file must exist.
                        if let Some(rel) = d.strip_prefix("$(dirname)/") {
                            assert!(dir.join(rel).exists(), "{name}: default of `{arg}`: {d}");
                        }
                    }
                }
                "executable" => {
                    let cmd = node.attribute("cmd").expect("executable cmd");
                    let bin = cmd
                        .strip_prefix("$(env BRAKE_BIN)/")
                        .and_then(|c| c.split_whitespace().next())
                        .unwrap_or_else(|| {
                            panic!("{name}: `{cmd}` is not $(env BRAKE_BIN)/<binary>")
                        });
                    assert!(BINARIES.contains(&bin), "{name}: unknown binary {bin}");
                    // `$(var x)` holds a space: make each one word before splitting.
                    let mut flat = cmd
                        .strip_prefix("$(env BRAKE_BIN)/")
                        .unwrap_or(cmd)
                        .to_string();
                    for v in vars(cmd) {
                        flat = flat.replace(&format!("$(var {v})"), &format!("$(var:{v})"));
                    }
                    let words: Vec<&str> = flat.split_whitespace().collect();
                    assert_eq!(words.get(1), Some(&"--ros-args"), "{name}: {cmd}");
                    for w in words.windows(2) {
                        if w[0] == "--params-file" {
                            let f = w[1].replace("$(var:params)", "../params");
                            assert!(dir.join(&f).exists(), "{name}: params file {}", w[1]);
                        }
                        if w[0] == "-p" {
                            assert!(w[1].contains(":="), "{name}: -p {}", w[1]);
                        }
                    }
                    started += 1;
                }
                other => panic!("{name}: unexpected <{other}>"),
            }
        }
        assert!(started > 0, "{name} starts nothing");
        checked += 1;
    }
    assert!(checked >= 2, "launch files found: {checked}");
}
