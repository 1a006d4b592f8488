//! The simulator's sample scenario through `simulate`, `ingest` and
//! `replay` (with bias control): the pipeline runs end to end on a
//! recording it did not write itself.

use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_radalign");

fn ok(args: &[&str]) {
    let o = Command::new(BIN).args(args).output().unwrap();
    assert!(
        o.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn simulate_ingest_replay() {
    let dir = tempfile::tempdir().unwrap();
    let p = |s: &str| dir.path().join(s).to_string_lossy().into_owned();
    let scenario = concat!(env!("CARGO_MANIFEST_DIR"), "/samples/scenarios/sample.json");
    ok(&[
        "simulate",
        "--scenario",
        scenario,
        "--out",
        &p("sim"),
        "--duration-s",
        "300",
    ]);
    ok(&["ingest", "--store", &p("store"), &p("sim/recording.mcap")]);
    ok(&["replay", "--store", &p("store"), "--out", &p("run")]);
    let j: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("run/run.json")).unwrap()).unwrap();
    let t = &j["tracking"];
    assert_eq!(t["plots"], j["input"]["plots"]);
    // Measured on this scenario: 0.81 (the rest is clutter and
    // primary-only plots of unconfirmed tracks).
    assert!(t["associated_fraction"].as_f64().unwrap() > 0.75, "{t}");
    // 163 aircraft fly in these 300 s (some too briefly or too far out to
    // confirm); measured 124 confirmed tracks.
    let confirmed = t["confirmed_tracks"].as_u64().unwrap();
    assert!((100..=200).contains(&confirmed), "{t}");
    assert!(dir.path().join("run/bias.json").exists());
}
