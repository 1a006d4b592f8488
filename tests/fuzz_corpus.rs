//! The fuzz corpora under `fuzz/corpus/` (seeds and inputs the fuzzers
//! found interesting) and the findings fixed since, kept under
//! `fuzz/regressions/` with a name saying what they were, replayed through
//! the same entry points the cargo-fuzz targets call, on stable Rust: a
//! finding, once fixed, stays fixed.

mod common;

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
