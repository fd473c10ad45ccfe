//! The fuzz targets as property tests: every body of `fuzz/src/targets.rs`
//! (the very code `cargo fuzz` runs) on each file of its committed corpus
//! `fuzz/corpus/<target>/` and seeds `fuzz/seeds/<target>/`, and on a few
//! hundred mutations of them, made by
//! a seeded generator, so a run is the same every time and takes seconds.
//! The properties are the targets' own: no panic whatever the bytes, and
//! the round trips they assert.
//!
//! `ACTEMU_FUZZ_CASES=N` runs N mutations per target instead of the
//! default, `ACTEMU_FUZZ_SEED=S` another sequence. A failing input is
//! written to `target/fuzz-props/<target>-<case>` for `cargo fuzz run
//! <target> <file>`.

#[path = "../fuzz/src/targets.rs"]
#[allow(dead_code)]
mod targets;

use actemu_core::Rng;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};

const DEFAULT_CASES: usize = 300;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// The committed inputs of `target`: its minimized corpus and the seeds it
/// grew from (a target whose fuzzing is pending has only seeds), and the
/// reproducers of crashes fixed since (`fuzz/artifacts-known/`).
fn corpus(target: &str) -> Vec<Vec<u8>> {
    let mut files: Vec<PathBuf> = ["fuzz/corpus", "fuzz/seeds", "fuzz/artifacts-known"]
        .iter()
        .filter_map(|d| std::fs::read_dir(root().join(d).join(target)).ok())
        .flatten()
        .map(|e| e.expect("a corpus entry").path())
        .collect();
    files.sort();
    let seeds: Vec<Vec<u8>> = files
        .iter()
        .map(|p| std::fs::read(p).expect("a corpus file"))
        .collect();
    assert!(
        !seeds.is_empty(),
        "no corpus or seeds for {target} under fuzz/"
    );
    seeds
}

fn env_or<T: std::str::FromStr>(key: &str, default: T) -> T {
    std::env::var(key)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// Tokens that reach the edges of number parsers and size checks.
const TOKENS: &[&str] = &[
    "0",
    "-0",
    "1e300",
    "-1e300",
    "1e-320",
    "5e-324",
    "1e308",
    "NaN",
    "inf",
    "-inf",
    "4294967295",
    "18446744073709551615",
    "65536",
    "-1",
    "\u{feff}",
    "\n",
    ",",
    "=",
    "\"",
    "[",
    "]",
    "{",
    "}",
    "#",
    ".",
];

/// Bytes that sit on the edges of integer fields.
const BYTES: &[u8] = &[0x00, 0x01, 0x7f, 0x80, 0xff, 0xfe, 0x10, 0x40];

/// One mutation of a seed: 1–6 random edits of the kinds libFuzzer's
/// mutators make (bit flips, edge bytes, inserted and deleted ranges,
/// splices from another seed, truncation, a number replaced by an edge
/// value).
fn mutate(rng: &mut Rng, seeds: &[Vec<u8>]) -> Vec<u8> {
    let pick = |rng: &mut Rng, n: usize| (rng.next_u64() % n.max(1) as u64) as usize;
    let mut d = seeds[pick(rng, seeds.len())].clone();
    for _ in 0..1 + pick(rng, 6) {
        let at = pick(rng, d.len() + 1);
        match pick(rng, 8) {
            0 if !d.is_empty() => {
                let i = at.min(d.len() - 1);
                d[i] ^= 1 << pick(rng, 8);
            }
            1 if !d.is_empty() => {
                let i = at.min(d.len() - 1);
                d[i] = BYTES[pick(rng, BYTES.len())];
            }
            2 => {
                let t = TOKENS[pick(rng, TOKENS.len())].as_bytes();
                d.splice(at..at, t.iter().copied());
            }
            3 => {
                let end = (at + 1 + pick(rng, 16)).min(d.len());
                d.drain(at.min(end)..end);
            }
            4 => {
                let other = &seeds[pick(rng, seeds.len())];
                let from = pick(rng, other.len());
                let end = (from + 1 + pick(rng, 64)).min(other.len());
                d.splice(at..at, other[from..end].iter().copied());
            }
            5 => d.truncate(at),
            6 => {
                // A number (a run of digits, `.`, `e`, `-`) becomes an edge value.
                let is_num = |b: u8| b.is_ascii_digit() || b == b'.' || b == b'e' || b == b'-';
                if let Some(s) = (at..d.len()).find(|&i| d[i].is_ascii_digit()) {
                    let e = (s..d.len()).find(|&i| !is_num(d[i])).unwrap_or(d.len());
                    let t = TOKENS[pick(rng, 14)].as_bytes();
                    d.splice(s..e, t.iter().copied());
                }
            }
            _ => {
                let end = (at + 1 + pick(rng, 8)).min(d.len());
                let copy = d[at.min(end)..end].to_vec();
                d.splice(at..at, copy);
            }
        }
    }
    d
}

/// Runs `body` on every seed of `target` and on its mutations; on a panic
/// the input goes to `target/fuzz-props/` and the test fails naming it.
fn check(target: &str, body: impl Fn(&[u8])) {
    let seeds = corpus(target);
    let cases = env_or("ACTEMU_FUZZ_CASES", DEFAULT_CASES);
    let seed = env_or("ACTEMU_FUZZ_SEED", 11u64);
    let mut rng = Rng::seed_from(seed ^ target.len() as u64);
    let inputs = seeds
        .iter()
        .cloned()
        .chain((0..cases).map(|_| mutate(&mut rng, &seeds)));
    let mut ran = 0;
    for (case, input) in inputs.enumerate() {
        if catch_unwind(AssertUnwindSafe(|| body(&input))).is_err() {
            let dir = root().join("target/fuzz-props");
            std::fs::create_dir_all(&dir).expect("creating target/fuzz-props");
            let file = dir.join(format!("{target}-{case}"));
            std::fs::write(&file, &input).expect("writing the failing input");
            panic!(
                "fuzz target {target} panicked on case {case} (seed {seed}, after {ran} passed); \
                 the input is {}",
                file.display()
            );
        }
        ran += 1;
    }
    eprintln!(
        "fuzz target {target}: {ran} inputs ({} seeds + {cases} mutations), no panic",
        seeds.len()
    );
}

#[test]
fn fuzz_target_inp_holds_on_corpus_and_mutations() {
    check("inp", targets::inp);
}

#[test]
fn fuzz_target_rig_holds_on_corpus_and_mutations() {
    let dir = targets::rig_dir(root());
    check("rig", |d| targets::rig(d, &dir));
}

#[test]
fn fuzz_target_profile_holds_on_corpus_and_mutations() {
    check("profile", targets::profile);
}

// The reproducer of the MCAP reader's old unbounded allocation is in
// fuzz/artifacts-known/mcap/ (part of the corpus this test replays).
#[test]
fn fuzz_target_mcap_holds_on_corpus_and_mutations() {
    check("mcap", targets::mcap);
}

#[test]
fn fuzz_target_can_wire_holds_on_corpus_and_mutations() {
    check("can_wire", targets::can_wire);
}

#[test]
fn fuzz_target_dronecan_rx_holds_on_corpus_and_mutations() {
    check("dronecan_rx", targets::dronecan_rx);
}

#[test]
fn fuzz_target_shm_payload_holds_on_corpus_and_mutations() {
    check("shm_payload", targets::shm_payload);
}

#[test]
fn fuzz_target_cdr_holds_on_corpus_and_mutations() {
    check("cdr", targets::cdr);
}
