//! The CI run: every target with a fixed seed, fewer executions for the slow ones, so the
//! whole test stays well under 30 s in a debug build on 2 cores. A panic names the target
//! and the input (as hex) so it can be kept as a regression case.

use brake_fuzz::{error_kind, run_catching, Ctx, Fuzzer, Rng, TARGETS};

/// Executions per target: the cheap decoders get 20 000, the YAML parsers fewer, the
/// parameter sets (each one validates a whole node config) and the MCAP targets (a file
/// per input) fewer still.
fn execs(name: &str) -> u64 {
    match name {
        n if n.starts_with("cdr_") || n == "spdp_rewrite" => 20_000,
        "ros_args" => 5_000,
        "params_plant" | "params_controller" | "scenario" => 3_000,
        "param_set" => 1_000,
        _ => 200,
    }
}

#[test]
fn short_fixed_seed_run_finds_no_panic() {
    let scratch = tempfile::tempdir().expect("scratch dir");
    let mut ctx = Ctx::new(scratch.path()).expect("fuzz context");
    let mut failures = Vec::new();
    let mut total = 0;
    for (index, t) in TARGETS.iter().enumerate() {
        let mut rng = Rng::new(20_240_601 ^ (index as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15));
        let mut fuzzer = Fuzzer::new(
            (t.seeds)(&ctx),
            t.dictionary.to_vec(),
            t.generator,
            t.max_len,
        );
        let mut accepted = 0;
        for _ in 0..execs(t.name) {
            let input = fuzzer.next_input(&mut rng);
            let outcome = match run_catching(t, &mut ctx, &input) {
                Ok(Ok(())) => {
                    accepted += 1;
                    "ok".to_string()
                }
                Ok(Err(e)) => error_kind(&e),
                Err(p) => {
                    let hex: String = input.iter().map(|b| format!("{b:02x}")).collect();
                    failures.push(format!("{}: {p}; input {hex}", t.name));
                    "panic".to_string()
                }
            };
            fuzzer.feedback(&mut rng, &input, &outcome);
            total += 1;
        }
        // A target that refuses everything tests only its first check.
        assert!(accepted > 0, "{}: no input accepted", t.name);
        assert!(fuzzer.outcomes() >= 2, "{}: one outcome only", t.name);
    }
    assert!(
        failures.is_empty(),
        "{} panics:\n{}",
        failures.len(),
        failures.join("\n")
    );
    assert!(total > 100_000, "ran {total} inputs");
}
