//! The fuzz corpora under `fuzz/corpus/` (seeds and inputs the fuzzers
//! found interesting) and the findings fixed since, kept under
//! `fuzz/regressions/` with a name saying what they were, replayed through
//! the same entry points the cargo-fuzz targets call, on stable Rust: a
//! finding, once fixed, stays fixed.

mod common;

use rand::{Rng, SeedableRng};
use std::path::Path;

fn replay(target: &str, run: fn(&[u8])) {
    let mut files = Vec::new();
    for sub in ["corpus", "regressions"] {
        let dir = common::root().join("fuzz").join(sub).join(target);
        if let Ok(rd) = std::fs::read_dir(&dir) {
            files.extend(rd.map(|e| e.unwrap().path()).filter(|p| p.is_file()));
        }
    }
    files.sort();
    assert!(
        files
            .iter()
            .any(|p| p.starts_with(common::root().join("fuzz/corpus"))),
        "no corpus for {target}"
    );
    for f in &files {
        let data = std::fs::read(f).unwrap();
        let r = std::panic::catch_unwind(|| run(&data));
        assert!(r.is_ok(), "{target}: {} panics", show(f));
    }
}

fn show(p: &Path) -> String {
    p.strip_prefix(common::root())
        .unwrap_or(p)
        .display()
        .to_string()
}

#[test]
fn mcap_file_corpus() {
    replay("mcap_file", radalign::fuzzing::mcap_file);
}

#[test]
fn plot_json_corpus() {
    replay("plot_json", radalign::fuzzing::plot_json);
}

#[test]
fn store_part_corpus() {
    replay("store_part", radalign::fuzzing::store_part);
}

#[test]
fn bias_prior_corpus() {
    replay("bias_prior", radalign::fuzzing::bias_prior);
}

/// A short mutation run on stable Rust, in the test profile, so that every
/// CI run fuzzes a little (the coverage-guided campaigns are
/// `scripts/fuzz.sh`): corpus files, mutated with a fixed
/// seed by the mutations that found this module's bugs (length and count
/// fields set to extremes, bytes flipped, cuts, repeated spans), `rounds`
/// mutants per target.
fn mutate_all(target: &str, run: fn(&[u8]), rounds: usize) {
    let dir = common::root().join("fuzz/corpus").join(target);
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0x5eed);
    // The seeds first, then what the fuzzers added: `rounds` mutants in all.
    files.sort_by_key(|f| !show(f).contains("/seed-"));
    let per_file = rounds.div_ceil(files.len().min(rounds)).max(1);
    for f in files.iter().take(rounds.div_ceil(per_file)) {
        let seed = std::fs::read(f).unwrap();
        if seed.is_empty() {
            continue;
        }
        for round in 0..per_file {
            let data = mutate(&seed, &mut rng);
            let r = std::panic::catch_unwind(|| run(&data));
            assert!(
                r.is_ok(),
                "{target}: mutant {round} of {} panics; its bytes: {:?}",
                show(f),
                &data[..data.len().min(256)]
            );
        }
    }
}

fn mutate(seed: &[u8], rng: &mut impl Rng) -> Vec<u8> {
    let mut d = seed.to_vec();
    for _ in 0..rng.random_range(1..4) {
        let at = rng.random_range(0..d.len().max(1));
        match rng.random_range(0..6) {
            0 => {
                let i = at.min(d.len().saturating_sub(1));
                if let Some(b) = d.get_mut(i) {
                    *b ^= 1 << rng.random_range(0..8);
                }
            }
            1 | 2 => {
                let v: u64 = match rng.random_range(0..5) {
                    0 => 0,
                    1 => u32::MAX as u64,
                    2 => u64::MAX,
                    3 => 0x8888_8888,
                    _ => rng.random_range(0..4096),
                };
                let width = if rng.random_bool(0.5) { 4 } else { 8 };
                for (k, b) in v.to_le_bytes()[..width].iter().enumerate() {
                    if let Some(x) = d.get_mut(at + k) {
                        *x = *b;
                    }
                }
            }
            3 => d.truncate(at),
            4 => {
                let end = (at + rng.random_range(1..64)).min(d.len());
                let span = d[at.min(end)..end].to_vec();
                d.splice(at..at, span);
            }
            _ => {
                let i = at.min(d.len().saturating_sub(1));
                if let Some(b) = d.get_mut(i) {
                    *b = rng.random();
                }
            }
        }
        if d.is_empty() {
            break;
        }
    }
    d
}

#[test]
fn mcap_file_mutants() {
    mutate_all("mcap_file", radalign::fuzzing::mcap_file, 4000);
}

#[test]
fn plot_json_mutants() {
    mutate_all("plot_json", radalign::fuzzing::plot_json, 20000);
}

#[test]
fn store_part_mutants() {
    mutate_all("store_part", radalign::fuzzing::store_part, 4000);
}

#[test]
fn bias_prior_mutants() {
    mutate_all("bias_prior", radalign::fuzzing::bias_prior, 10000);
}

/// The seeds exercise what the targets are for: the MCAP seeds hold plots
/// that decode, the part seed yields plots through the store reader.
#[test]
fn seeds_reach_the_readers() {
    let seed = std::fs::read(common::root().join("fuzz/corpus/mcap_file/seed-0.mcap")).unwrap();
    let s = mcap::Summary::read(&seed).unwrap().unwrap();
    assert!(!s.chunk_indexes.is_empty());
    radalign::fuzzing::mcap_file(&seed);
    let part = std::fs::read(common::root().join("fuzz/corpus/store_part/seed-0.parquet")).unwrap();
    assert_eq!(radalign::fuzzing::store_part_plots(&part), 30);
}
