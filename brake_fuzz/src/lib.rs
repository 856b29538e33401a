//! Fuzzing on stable Rust without a coverage-guided engine: a seeded, reproducible mutation
//! engine ([`engine`]) over one target function per parser that takes input from the
//! network, a file or the command line ([`targets`]).
//!
//! A target takes the input bytes and returns `Ok` or the kind of error it was refused
//! with; it must never panic and must return in bounded time. Targets also check a few
//! invariants (a decoded message re-encodes to the same bytes, a recovered bag opens, a
//! rejected parameter set leaves the configuration unchanged): a broken invariant is a
//! panic, so it is found and kept like a crash.

pub mod engine;
pub mod seeds;
pub mod targets;

pub use engine::{Fuzzer, Rng};
pub use targets::{Ctx, Target, TARGETS};

/// A stable 64-bit hash (FNV-1a) of an input: the file name of a kept crashing input, so
/// the same input found twice is kept once.
pub fn input_hash(data: &[u8]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in data {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    format!("{h:016x}")
}

/// Runs `target` on `data`, turning a panic into `Err` with its message. The caller installs
/// a quiet panic hook if it does not want the default message on stderr.
pub fn run_catching(
    target: &Target,
    ctx: &mut Ctx,
    data: &[u8],
) -> Result<Result<(), String>, String> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| (target.run)(ctx, data))).map_err(
        |p| {
            p.downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| p.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "panic with a non-string payload".into())
        },
    )
}

/// The short kind of an error message, for counting distinct kinds: quoted parts and
/// words holding a digit (values, offsets, hex checksums) become `_` and `#`, cut to 100
/// characters.
pub fn error_kind(message: &str) -> String {
    let mut out = String::new();
    let mut word = String::new();
    let mut quoted = false;
    let flush = |word: &mut String, out: &mut String| {
        if word.chars().any(|c| c.is_ascii_digit()) {
            out.push('#');
        } else {
            out.push_str(word);
        }
        word.clear();
    };
    for c in message.chars() {
        if c == '`' || c == '"' {
            flush(&mut word, &mut out);
            quoted = !quoted;
            if quoted {
                out.push('_');
            }
        } else if quoted {
        } else if c.is_ascii_alphanumeric() || c == '_' || c == '.' {
            word.push(c);
        } else {
            flush(&mut word, &mut out);
            out.push(c);
        }
        if out.chars().count() >= 100 {
            return out;
        }
    }
    flush(&mut word, &mut out);
    out
}
