//! The replay's outputs do not depend on its thread count: `replay
//! --threads 1` (store decoding and bias control on the tracker's thread)
//! and the default two threads write the same bytes, on the committed
//! sample and on a slice of the GIADS preset (20 radars, 3000 aircraft).

use std::path::Path;
use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_radalign");

fn run(args: &[&str]) {
    let o = Command::new(BIN).args(args).output().unwrap();
    assert!(
        o.status.success(),
        "radalign {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

fn p(path: &Path) -> &str {
    path.to_str().unwrap()
}

/// Replays `store` with one and with two threads (full tables) and
/// compares every file of the two run folders.
fn same_bytes_with_one_and_two_threads(store: &Path, dir: &Path) {
    let (one, two) = (dir.join("threads1"), dir.join("threads2"));
    for (out, n) in [(&one, "1"), (&two, "2")] {
        run(&[
            "replay",
            "--quiet",
            "--tables",
            "--store",
            p(store),
            "--out",
            p(out),
            "--threads",
            n,
        ]);
    }
    let mut files: Vec<String> = std::fs::read_dir(&one)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    files.sort();
    for f in [
        "tracks.parquet",
        "associations.parquet",
        "residuals.parquet",
        "bias.json",
        "run.json",
    ] {
        assert!(files.iter().any(|x| x == f), "{f} missing: {files:?}");
    }
    for f in &files {
        let a = std::fs::read(one.join(f)).unwrap();
        let b = std::fs::read(two.join(f)).unwrap();
        assert!(a == b, "{f} differs between one and two threads");
    }
}

#[test]
fn the_sample_replays_to_the_same_bytes_on_one_and_two_threads() {
    let dir = tempfile::tempdir().unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let store = dir.path().join("store");
    let rec = root.join("samples/sample/recording.mcap");
    run(&["ingest", "--store", p(&store), p(&rec)]);
    same_bytes_with_one_and_two_threads(&store, dir.path());
}

#[test]
fn a_giads_slice_replays_to_the_same_bytes_on_one_and_two_threads() {
    let dir = tempfile::tempdir().unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let (sim, store) = (dir.path().join("sim"), dir.path().join("store"));
    let scenario = root.join("samples/scenarios/giads.json");
    run(&[
        "simulate",
        "--scenario",
        p(&scenario),
        "--out",
        p(&sim),
        "--duration-s",
        "90",
    ]);
    run(&[
        "ingest",
        "--store",
        p(&store),
        p(&sim.join("recording.mcap")),
    ]);
    same_bytes_with_one_and_two_threads(&store, dir.path());
}
