//! Finding the parameter and scenario files at run time.
//!
//! The launcher is a binary that may be installed or copied anywhere, so nothing here is
//! fixed at build time: the files are looked for in a `launch_scripts/` directory next to
//! the checkout the launcher runs from (searching upwards from the executable and from the
//! current directory), unless `--params-dir` and a scenario path name them directly.

use anyhow::{bail, Context};
use std::path::{Path, PathBuf};

/// Directory of the shipped files, relative to a checkout's root.
pub const SHARE: &str = "launch_scripts";
/// The parameter files a launch needs: the split nodes' and the composed unit's (a train).
pub const PARAM_FILES: [&str; 3] = [
    "brake_plant_sim.yaml",
    "brake_controller.yaml",
    "brake_unit.yaml",
];

/// The first `launch_scripts/` directory with `params/` and `scenarios/` found in `start`
/// or one of its ancestors, for each start in order.
pub fn find_share_dir(starts: &[PathBuf]) -> Option<PathBuf> {
    starts.iter().find_map(|s| {
        s.ancestors()
            .map(|a| a.join(SHARE))
            .find(|d| d.join("params").is_dir() && d.join("scenarios").is_dir())
    })
}

/// Where to search: the executable's directory (an installed binary next to its checkout,
/// or `target/<profile>/` inside one), then the current directory.
pub fn search_starts() -> Vec<PathBuf> {
    let mut starts = Vec::new();
    if let Some(dir) = std::env::current_exe()
        .ok()
        .and_then(|e| e.canonicalize().ok())
        .and_then(|e| e.parent().map(Path::to_path_buf))
    {
        starts.push(dir);
    }
    if let Ok(cwd) = std::env::current_dir() {
        starts.push(cwd);
    }
    starts
}

/// The scenario file for `--scenario`: an existing path, or a name (`paper` = `paper_steps`)
/// of a file in `<share>/scenarios/`.
pub fn scenario_path(arg: &str, share: Option<&Path>) -> anyhow::Result<PathBuf> {
    let p = Path::new(arg);
    if p.is_file() {
        return Ok(p.to_path_buf());
    }
    let looks_like_path = arg.contains('/') || arg.ends_with(".yaml") || arg.ends_with(".yml");
    let Some(share) = share else {
        bail!(
            "no scenario `{arg}`: it is not a file, and no {SHARE}/scenarios/ directory was \
             found above the executable or the current directory to look the name up in; \
             pass --scenario PATH/TO/SCENARIO.yaml"
        );
    };
    if looks_like_path {
        bail!("scenario file {arg} does not exist");
    }
    let stem = if arg == "paper" { "paper_steps" } else { arg };
    let dir = share.join("scenarios");
    let p = dir.join(format!("{stem}.yaml"));
    if p.is_file() {
        return Ok(p);
    }
    let mut known: Vec<String> = std::fs::read_dir(&dir)
        .with_context(|| format!("listing {}", dir.display()))?
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "yaml"))
        .filter_map(|p| p.file_stem().map(|s| s.to_string_lossy().to_string()))
        .collect();
    known.sort();
    bail!(
        "no scenario `{arg}`: not a file, and not one of {} in {} (or pass a path)",
        known.join(", "),
        dir.display()
    )
}

/// The parameter directory: `--params-dir`, else `<share>/params`; every file of
/// [`PARAM_FILES`] must exist.
pub fn params_dir(arg: Option<&Path>, share: Option<&Path>) -> anyhow::Result<PathBuf> {
    let dir = match (arg, share) {
        (Some(d), _) => d.to_path_buf(),
        (None, Some(s)) => s.join("params"),
        (None, None) => bail!(
            "no parameter directory: no {SHARE}/params/ was found above the executable or \
             the current directory; pass --params-dir DIR (with {})",
            PARAM_FILES.join(" and ")
        ),
    };
    for f in PARAM_FILES {
        let p = dir.join(f);
        anyhow::ensure!(
            p.is_file(),
            "parameter file {} is missing (choose the directory with --params-dir)",
            p.display()
        );
    }
    Ok(dir)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A fresh directory tree for one test (removed on drop) and its path.
    fn tree(tag: &str) -> (tempfile::TempDir, PathBuf) {
        let d = tempfile::Builder::new()
            .prefix(&format!("brake_locate_{tag}_"))
            .tempdir()
            .unwrap();
        let p = d.path().to_path_buf();
        (d, p)
    }

    fn checkout(root: &Path) -> PathBuf {
        let share = root.join(SHARE);
        std::fs::create_dir_all(share.join("params")).unwrap();
        std::fs::create_dir_all(share.join("scenarios")).unwrap();
        for f in PARAM_FILES {
            std::fs::write(share.join("params").join(f), "x: 1\n").unwrap();
        }
        std::fs::write(share.join("scenarios/paper_steps.yaml"), "").unwrap();
        std::fs::write(share.join("scenarios/ramp.yaml"), "").unwrap();
        share
    }

    #[test]
    fn share_dir_is_found_above_an_installed_binary() {
        let (_root_dir, root) = tree("above");
        let share = checkout(&root);
        let bin = root.join("target/release");
        std::fs::create_dir_all(&bin).unwrap();
        assert_eq!(find_share_dir(&[bin]), Some(share.clone()));
        // A start outside any checkout falls through to the next one.
        let (_elsewhere_dir, elsewhere) = tree("elsewhere");
        assert_eq!(
            find_share_dir(&[elsewhere.clone(), root.clone()]),
            Some(share)
        );
        assert_eq!(find_share_dir(std::slice::from_ref(&elsewhere)), None);
    }

    #[test]
    fn scenario_names_resolve_in_the_share_dir_and_errors_say_what_to_pass() {
        let (_root_dir, root) = tree("scen");
        let share = checkout(&root);
        assert_eq!(
            scenario_path("paper", Some(&share)).unwrap(),
            share.join("scenarios/paper_steps.yaml")
        );
        assert_eq!(
            scenario_path("ramp", Some(&share)).unwrap(),
            share.join("scenarios/ramp.yaml")
        );
        let e = format!("{:#}", scenario_path("nope", Some(&share)).unwrap_err());
        assert!(e.contains("paper_steps, ramp"), "{e}");
        let e = format!("{:#}", scenario_path("paper", None).unwrap_err());
        assert!(e.contains("--scenario"), "{e}");
        let e = format!(
            "{:#}",
            scenario_path("x/missing.yaml", Some(&share)).unwrap_err()
        );
        assert!(e.contains("x/missing.yaml does not exist"), "{e}");
    }

    #[test]
    fn params_dir_needs_both_files_and_names_the_option() {
        let (_root_dir, root) = tree("params");
        let share = checkout(&root);
        assert_eq!(
            params_dir(None, Some(&share)).unwrap(),
            share.join("params")
        );
        let e = format!("{:#}", params_dir(None, None).unwrap_err());
        assert!(e.contains("--params-dir"), "{e}");
        std::fs::remove_file(share.join("params/brake_controller.yaml")).unwrap();
        let e = format!(
            "{:#}",
            params_dir(Some(&share.join("params")), None).unwrap_err()
        );
        assert!(
            e.contains("brake_controller.yaml is missing") && e.contains("--params-dir"),
            "{e}"
        );
    }
}
