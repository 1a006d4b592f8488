//! Helpers the end-to-end tests share: the real binary, the repository
//! root, running the binary with a readable failure, reading JSON, and
//! running an independent Python checker.
//! Each test crate uses only some of them.
#![allow(dead_code)]

use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

pub(crate) fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_radalign")
}

pub(crate) fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Runs radalign, fails the test with its stderr if it fails, and returns
/// the stderr (progress and warnings) of a successful run.
pub(crate) fn run(args: &[&str]) -> String {
    let out = Command::new(bin())
        .args(args)
        .output()
        .expect("run radalign");
    assert!(
        out.status.success(),
        "radalign {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stderr).into_owned()
}

pub(crate) fn json(path: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(path).expect("read")).expect("json")
}

/// Simulates the scenario file into `dir/sim` and audits its recording
/// into `dir/audit`; returns the report and the simulator's truth.json.
pub(crate) fn simulate_and_audit_file(scen: &Path, dir: &Path) -> (Value, Value) {
    let sim = dir.join("sim");
    let audit = dir.join("audit");
    run(&[
        "simulate",
        "--scenario",
        scen.to_str().unwrap(),
        "--out",
        sim.to_str().unwrap(),
    ]);
    run(&[
        "audit",
        sim.join("recording.mcap").to_str().unwrap(),
        "--out",
        audit.to_str().unwrap(),
        // The tests evaluate the night's tracks.
        "--tables",
    ]);
    (
        json(&audit.join("report.json")),
        json(&sim.join("truth.json")),
    )
}

/// The entry of `doc["sensors"]` (a report or a truth.json) with this id.
pub(crate) fn sensor<'a>(doc: &'a Value, id: &str) -> &'a Value {
    doc["sensors"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["id"] == id)
        .unwrap_or_else(|| panic!("no sensor {id}"))
}

/// `v[k]` as a number, failing the test with `v` if it is not one.
pub(crate) fn num(v: &Value, k: &str) -> f64 {
    v[k].as_f64()
        .unwrap_or_else(|| panic!("{k} is not a number: {v}"))
}

/// Runs `tests/python/SCRIPT ARGS...`, an independent reader's check of
/// radalign's files, and fails the test with its output unless it passes.
/// The scripts exit 3 when their modules are missing: `install` says what
/// to install then.
pub(crate) fn python_check(script: &str, args: &[&OsStr], install: &str) {
    let path = root().join("tests/python").join(script);
    let out = Command::new("python3")
        .arg(&path)
        .args(args)
        .output()
        .expect("python3 must be installed (or set RADALIGN_SKIP_PYTHON=1)");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert_ne!(
        out.status.code(),
        Some(3),
        "{install}, or set RADALIGN_SKIP_PYTHON=1: {text}"
    );
    assert!(out.status.success(), "{script} failed: {text}");
    eprintln!("{text}");
}
