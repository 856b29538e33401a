//! The mutation engine: a corpus started from valid inputs, stacked byte-level mutations
//! (bit flips, interesting values, length-field edits, insertion, deletion, truncation,
//! splicing, dictionary tokens), optional grammar-aware generation, and a feedback signal
//! that stands in for coverage: an input whose outcome (`Ok` or its error kind) has not
//! been seen before joins the corpus, so mutation goes on from inputs that reach new code.
//! Everything is drawn from one seeded generator, so a run is reproducible.

use std::collections::HashSet;

/// SplitMix64: small, fast, and the same sequence on every platform for a seed.
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in `0..n` (`0` for `n == 0`).
    pub fn below(&mut self, n: usize) -> usize {
        if n == 0 {
            0
        } else {
            (self.next_u64() % n as u64) as usize
        }
    }

    pub fn chance(&mut self, one_in: usize) -> bool {
        self.below(one_in) == 0
    }

    pub fn pick<'a, T>(&mut self, items: &'a [T]) -> &'a T {
        &items[self.below(items.len())]
    }
}

/// Integers that sit on boundaries parsers get wrong: zero, one, sign bits, all ones.
const INTERESTING: [u64; 12] = [
    0,
    1,
    2,
    0x7f,
    0x80,
    0xff,
    0x7fff,
    0x8000,
    0xffff,
    0x7fff_ffff,
    0x8000_0000,
    0xffff_ffff,
];

/// Grammar-aware generation of a whole input.
pub type Generator = fn(&mut Rng, &[&'static str]) -> Vec<u8>;

/// The per-target state of a run.
pub struct Fuzzer {
    corpus: Vec<Vec<u8>>,
    dictionary: Vec<&'static str>,
    generator: Option<Generator>,
    seen: HashSet<String>,
    max_len: usize,
}

/// Most inputs kept in the corpus; past it a new input replaces a random one (not a seed).
const MAX_CORPUS: usize = 1024;

impl Fuzzer {
    pub fn new(
        seeds: Vec<Vec<u8>>,
        dictionary: Vec<&'static str>,
        generator: Option<Generator>,
        max_len: usize,
    ) -> Self {
        let mut corpus: Vec<Vec<u8>> = seeds
            .into_iter()
            .map(|mut s| {
                s.truncate(max_len);
                s
            })
            .collect();
        if corpus.is_empty() {
            corpus.push(Vec::new());
        }
        Self {
            corpus,
            dictionary,
            generator,
            seen: HashSet::new(),
            max_len,
        }
    }

    pub fn corpus_len(&self) -> usize {
        self.corpus.len()
    }

    /// The corpus: the seeds, then the inputs that reached a new outcome.
    pub fn corpus(&self) -> &[Vec<u8>] {
        &self.corpus
    }

    /// The next input to try.
    pub fn next_input(&mut self, rng: &mut Rng) -> Vec<u8> {
        if let Some(g) = self.generator {
            if rng.chance(4) {
                let mut d = g(rng, &self.dictionary);
                if rng.chance(2) {
                    self.mutate(rng, &mut d);
                }
                d.truncate(self.max_len);
                return d;
            }
        }
        let mut d = rng.pick(&self.corpus).clone();
        // Unmutated seeds are tried too (rarely): they must pass.
        if !rng.chance(64) {
            let stack = 1 << rng.below(4);
            for _ in 0..stack {
                self.mutate(rng, &mut d);
            }
        }
        d.truncate(self.max_len);
        d
    }

    /// Tells the engine what `input` did; a new outcome keeps it in the corpus.
    pub fn feedback(&mut self, rng: &mut Rng, input: &[u8], outcome: &str) {
        if self.seen.contains(outcome) {
            return;
        }
        self.seen.insert(outcome.to_string());
        if self.corpus.len() < MAX_CORPUS {
            self.corpus.push(input.to_vec());
        } else {
            let i = rng.below(self.corpus.len());
            self.corpus[i] = input.to_vec();
        }
    }

    /// Distinct outcomes seen (error kinds, plus `ok`).
    pub fn outcomes(&self) -> usize {
        self.seen.len()
    }

    /// The distinct outcomes seen.
    pub fn outcome_kinds(&self) -> Vec<String> {
        self.seen.iter().cloned().collect()
    }

    fn mutate(&self, rng: &mut Rng, d: &mut Vec<u8>) {
        let len = d.len();
        match rng.below(13) {
            0 if len > 0 => {
                let i = rng.below(len);
                d[i] ^= 1 << rng.below(8);
            }
            1 if len > 0 => {
                let i = rng.below(len);
                d[i] = rng.next_u64() as u8;
            }
            2 if len > 0 => {
                let i = rng.below(len);
                d[i] = *rng.pick(&INTERESTING) as u8;
            }
            // A 2-, 4- or 8-byte field (CDR lengths, RTPS lengths, MCAP record lengths)
            // set to a boundary value or to about the input length, either byte order.
            3 | 4 if len > 1 => {
                let width = *rng.pick(&[2usize, 4, 8]);
                let v = if rng.chance(3) {
                    (len as u64)
                        .wrapping_add(rng.below(9) as u64)
                        .wrapping_sub(4)
                } else {
                    *rng.pick(&INTERESTING)
                };
                let bytes: Vec<u8> = if rng.chance(2) {
                    v.to_le_bytes()[..width].to_vec()
                } else {
                    v.to_be_bytes()[8 - width..].to_vec()
                };
                let at = rng.below(len);
                for (k, b) in bytes.iter().enumerate() {
                    if let Some(x) = d.get_mut(at + k) {
                        *x = *b;
                    }
                }
            }
            5 => {
                let at = rng.below(len + 1);
                let n = 1 + rng.below(8);
                let bytes: Vec<u8> = (0..n).map(|_| rng.next_u64() as u8).collect();
                d.splice(at..at, bytes);
            }
            6 if len > 0 => {
                let at = rng.below(len);
                let n = 1 + rng.below((len - at).min(64));
                d.drain(at..at + n);
            }
            7 if len > 0 => {
                d.truncate(rng.below(len));
            }
            // A copy of a block of the input somewhere else in it.
            8 if len > 0 => {
                let from = rng.below(len);
                let n = 1 + rng.below((len - from).min(256));
                let block = d[from..from + n].to_vec();
                let at = rng.below(len + 1);
                d.splice(at..at, block);
            }
            // Splicing: the head of this input with the tail of another.
            9 => {
                let other = rng.pick(&self.corpus);
                let a = rng.below(len + 1);
                let b = rng.below(other.len() + 1);
                d.truncate(a);
                d.extend_from_slice(&other[b..]);
            }
            10 | 11 if !self.dictionary.is_empty() => {
                let tok = rng.pick(&self.dictionary).as_bytes();
                let at = rng.below(len + 1);
                if rng.chance(2) {
                    d.splice(at..at, tok.iter().copied());
                } else {
                    let end = (at + tok.len()).min(len);
                    d.splice(at..end, tok.iter().copied());
                }
            }
            _ => {
                let at = rng.below(len + 1);
                let n = 1 + rng.below(32);
                let b = rng.next_u64() as u8;
                d.splice(at..at, std::iter::repeat_n(b, n));
            }
        }
    }
}
