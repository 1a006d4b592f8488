//! End-to-end: the sub-configurations of the time-offset solver on real
//! pipeline output (the binary audits the committed sample and simulated
//! scenarios): a radar hanging on by a small overlap zone is flagged
//! loosely coupled, disconnected radar groups are separate groups, and a
//! well-overlapped network flags nothing.

use std::path::Path;

use serde_json::Value;

mod common;
use common::{root, run, sensor};

fn audit(mcap: &Path, out: &Path) -> Value {
    run(&[
        "audit",
        mcap.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap()
}

fn simulate_and_audit(scenario: &str, dir: &Path) -> Value {
    let sim = dir.join("sim");
    run(&[
        "simulate",
        "--scenario",
        root()
            .join("samples/scenarios")
            .join(scenario)
            .to_str()
            .unwrap(),
        "--out",
        sim.to_str().unwrap(),
    ]);
    audit(&sim.join("recording.mcap"), &dir.join("audit"))
}

fn groups(report: &Value) -> &Vec<Value> {
    report["groups"].as_array().unwrap()
}

fn sensors_of(g: &Value) -> Vec<&str> {
    g["sensors"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s.as_str().unwrap())
        .collect()
}

/// The sample's R6 (scenario `sample.json`: "mssr east, weakly
/// overlapping", 160 km range 300-500 km from the others) shares 8-21
/// tracks with three radars, while the other pairs share 39-100.
#[test]
fn sample_small_overlap_radar_is_loosely_coupled() {
    let dir = tempfile::tempdir().unwrap();
    let report = audit(
        &root().join("samples/sample/recording.mcap"),
        &dir.path().join("audit"),
    );
    let gs = groups(&report);
    let g6 = gs
        .iter()
        .find(|g| sensors_of(g).contains(&"R6"))
        .expect("R6 in a group");
    assert_eq!(sensors_of(g6), vec!["R6"], "groups: {gs:?}");
    assert_eq!(g6["loosely_coupled"], true);
    let links = g6["weak_links"].as_array().unwrap();
    assert!(!links.is_empty());
    // The core it was split from names the same links and stays well
    // connected (CONTRACT section 4).
    let core = gs
        .iter()
        .find(|g| sensors_of(g).contains(&"R1"))
        .expect("R1 in a group");
    assert_eq!(core["loosely_coupled"], false, "{core}");
    assert_eq!(&core["weak_links"], &g6["weak_links"]);
    for l in links {
        assert!(l.as_array().unwrap().iter().any(|s| s == "R6"), "{l}");
    }
    // The well-overlapped five stay together, their only weak links R6's.
    let main = gs.iter().find(|g| sensors_of(g).contains(&"R1")).unwrap();
    assert_eq!(sensors_of(main), vec!["R1", "R2", "R3", "R4", "R5"]);
    assert_eq!(gs.len(), 2);
    let r6 = sensor(&report, "R6");
    assert_eq!(r6["time_offset_ms"], Value::Null);
    assert_eq!(r6["reason"], "loosely coupled");
    for id in ["R1", "R2", "R3", "R4", "R5"] {
        assert!(sensor(&report, id)["time_offset_ms"].is_f64(), "{id}");
    }
}

#[test]
fn two_disconnected_groups_and_no_weak_link() {
    let dir = tempfile::tempdir().unwrap();
    let report = simulate_and_audit("two_groups.json", dir.path());
    let gs = groups(&report);
    assert_eq!(gs.len(), 2, "groups: {gs:?}");
    let mut sets: Vec<Vec<&str>> = gs.iter().map(sensors_of).collect();
    sets.sort();
    assert_eq!(sets, vec![vec!["A1", "A2", "A3"], vec!["B1", "B2", "B3"]]);
    for g in gs {
        assert_eq!(g["loosely_coupled"], false, "{g}");
    }
}

#[test]
fn acceptance_network_flags_no_weak_link() {
    let dir = tempfile::tempdir().unwrap();
    let report = simulate_and_audit("acceptance.json", dir.path());
    let gs = groups(&report);
    assert_eq!(gs.len(), 1, "groups: {gs:?}");
    assert_eq!(gs[0]["loosely_coupled"], false);
    assert!(gs[0]["weak_links"].as_array().unwrap().is_empty());
    assert_eq!(sensors_of(&gs[0]).len(), 5);
}
