//! Every kept crashing input (`regressions/<target>/`), every committed corpus input
//! (`corpus/<target>/`) and every built-in seed goes through its target without a panic.
//! A seed is a valid input, so it must also be accepted.

use std::path::Path;

use brake_fuzz::{run_catching, targets, Ctx, TARGETS};

fn inputs(dir: &Path) -> Vec<(String, String, Vec<u8>)> {
    let mut out = Vec::new();
    let Ok(targets) = std::fs::read_dir(dir) else {
        return out;
    };
    for t in targets.flatten() {
        let name = t.file_name().to_string_lossy().into_owned();
        let Ok(files) = std::fs::read_dir(t.path()) else {
            continue;
        };
        for f in files.flatten() {
            let data = std::fs::read(f.path()).expect("reading a kept input");
            out.push((name.clone(), f.path().display().to_string(), data));
        }
    }
    out
}

#[test]
fn kept_inputs_and_seeds_do_not_panic() {
    let scratch = tempfile::tempdir().expect("scratch dir");
    let mut ctx = Ctx::new(scratch.path()).expect("fuzz context");
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut replayed = 0;
    for dir in ["regressions", "corpus"] {
        for (target, file, data) in inputs(&root.join(dir)) {
            let t = targets::find(&target)
                .unwrap_or_else(|| panic!("{dir}/{target}: no target of that name"));
            if let Err(p) = run_catching(t, &mut ctx, &data) {
                panic!("{file} panics in {target}: {p}");
            }
            replayed += 1;
        }
    }
    for t in TARGETS {
        let seeds = (t.seeds)(&ctx);
        assert!(!seeds.is_empty(), "{}: no seed inputs", t.name);
        for (i, s) in seeds.iter().enumerate() {
            match run_catching(t, &mut ctx, s) {
                Ok(Ok(())) => {}
                // The unfinished bag is a valid input the reader refuses and recover
                // repairs; every other seed must be accepted.
                Ok(Err(e)) if t.name == "mcap_reader" && e.contains("cut short") => {}
                Ok(Err(e)) if t.name == "recover" && e.contains("not finished") => {}
                Ok(Err(e)) => panic!("{} seed {i} refused: {e}", t.name),
                Err(p) => panic!("{} seed {i} panics: {p}", t.name),
            }
            replayed += 1;
        }
    }
    assert!(replayed > TARGETS.len(), "replayed only {replayed} inputs");
}
