//! End-to-end tracking accuracy of the bias control (issue 5 acceptance):
//! the real binary simulates the experiment scenario with its biases and
//! with every bias zeroed (same traffic, same seed), replays the biased
//! recording with and without bias control and the bias-free one without,
//! and `evaluate` scores each against the truth.

use std::path::{Path, PathBuf};
use std::process::Command;

use radalign::eval::{evaluate, load, EvalConfig};
use serde_json::Value;

/// Start-up excluded from the settled comparison, s: the first two minutes,
/// while the uncorrected biases still split the tracks and the statistics
/// build up (measured position RMSE there: 159 m against 65 m bias-free;
/// from 120 s on within 2-6 % in every 2 min window).
const STARTUP_S: i64 = 120;

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_radalign")
}

fn run(args: &[&str]) {
    let out = Command::new(bin())
        .args(args)
        .output()
        .expect("run radalign");
    assert!(
        out.status.success(),
        "radalign {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn p(x: &Path) -> &str {
    x.to_str().unwrap()
}

/// Simulates `scenario` into `dir` and ingests it; returns the store and the
/// truth tracks.
fn sim_and_ingest(scenario: &Path, dir: &Path) -> (PathBuf, PathBuf) {
    let sim = dir.join("sim");
    let store = dir.join("store");
    run(&["simulate", "--scenario", p(scenario), "--out", p(&sim)]);
    run(&[
        "ingest",
        "--store",
        p(&store),
        p(&sim.join("recording.mcap")),
    ]);
    (store, sim.join("truth_tracks.parquet"))
}

/// Position RMSE of a run from `STARTUP_S` after the truth's start on, by
/// the library's evaluation on the binary's output files.
fn settled_rmse(run_dir: &Path, truth: &Path) -> f64 {
    let tr = load::load_truth(truth).unwrap();
    let tk = load::load_tracks(&run_dir.join("tracks.parquet")).unwrap();
    let t0 = tr
        .values()
        .filter_map(|v| v.first())
        .map(|s| s.time_ns)
        .min()
        .unwrap();
    let from = t0 + STARTUP_S * 1_000_000_000;
    let late: std::collections::BTreeMap<_, Vec<_>> = tr
        .iter()
        .map(|(k, v)| {
            (
                *k,
                v.iter().filter(|s| s.time_ns >= from).cloned().collect(),
            )
        })
        .filter(|(_, v): &(_, Vec<_>)| v.len() > 1)
        .collect();
    evaluate(&late, &tk, &EvalConfig::default())
        .position_rmse_m
        .expect("settled RMSE")
}

fn rmse(store: &Path, truth: &Path, run_dir: &Path, extra: &[&str]) -> f64 {
    let mut args = vec!["replay", "--store", p(store), "--out", p(run_dir)];
    args.extend_from_slice(extra);
    run(&args);
    let out = run_dir.join("eval.json");
    run(&[
        "evaluate",
        "--run",
        p(run_dir),
        "--truth",
        p(truth),
        "--out",
        p(&out),
    ]);
    let v: Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    v["position_rmse_m"].as_f64().expect("position_rmse_m")
}

/// Position RMSE, m: whole runs (with bias control, without, bias-free
/// reference) and the settled part (with bias control, bias-free).
fn three_rmses() -> ((f64, f64, f64), (f64, f64)) {
    let dir = tempfile::tempdir().unwrap();
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let scen_path = root.join("samples/scenarios/experiment.json");
    let mut scen: Value = serde_json::from_slice(&std::fs::read(&scen_path).unwrap()).unwrap();
    for s in scen["sensors"].as_array_mut().unwrap() {
        for k in [
            "range_offset_m",
            "range_gain_ppm",
            "azimuth_bias_deg",
            "time_offset_ms",
        ] {
            s[k] = Value::from(0.0);
        }
        assert!(s.get("bias_steps").is_none(), "zero the steps too");
    }
    let free_path = dir.path().join("bias_free.json");
    std::fs::write(&free_path, serde_json::to_vec(&scen).unwrap()).unwrap();

    let (store_b, truth_b) = sim_and_ingest(&scen_path, &dir.path().join("biased"));
    let (store_f, truth_f) = sim_and_ingest(&free_path, &dir.path().join("free"));
    let with = rmse(&store_b, &truth_b, &dir.path().join("run_with"), &[]);
    let without = rmse(
        &store_b,
        &truth_b,
        &dir.path().join("run_without"),
        &["--no-bias-control"],
    );
    let reference = rmse(
        &store_f,
        &truth_f,
        &dir.path().join("run_free"),
        &["--no-bias"],
    );
    let settled = (
        settled_rmse(&dir.path().join("run_with"), &truth_b),
        settled_rmse(&dir.path().join("run_free"), &truth_f),
    );
    eprintln!(
        "position RMSE: with control {with:.1} m, without {without:.1} m, bias-free {reference:.1} m; \
         after {STARTUP_S} s: with control {:.1} m, bias-free {:.1} m",
        settled.0, settled.1
    );
    ((with, without, reference), settled)
}

/// Bias control must clearly beat the uncorrected replay (measured: 71 m
/// against 234 m; the raw biases are 60-250 m and 0.08-0.28 deg), and once
/// settled (after the first two minutes) come within the 10 % of
/// the bias-free replay (measured: 54.5 m against 52.8 m). Over the whole
/// 20 min run it does not (71 m against 54 m, +32 %): the excess squared
/// error is all in the start-up (about the same in a 60 min run, +14 %).
#[test]
fn bias_control_tracks_within_ten_percent_of_bias_free_once_settled() {
    let ((with, without, reference), (with_late, free_late)) = three_rmses();
    assert!(with < 0.5 * without, "with {with} m, without {without} m");
    assert!(
        with >= 0.9 * reference,
        "better than bias-free? {with} vs {reference}"
    );
    assert!(
        with_late <= 1.1 * free_late,
        "settled: with {with_late} m, bias-free {free_late} m"
    );
}
