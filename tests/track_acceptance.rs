//! The tracker's acceptance on simulated data with zero biases (issue 4,
//! "Evaluation"), end to end through the real binary: `simulate` ->
//! `ingest` -> `replay --no-bias` -> `evaluate --per-target`, on the
//! scenario files `samples/scenarios/track_ssr.json` (three overlapping
//! SSR/Mode S radars, no clutter) and `track_psr_clutter.json` (two SSRs and
//! a primary radar with clutter), both 15 minutes of 60 aircraft on short
//! legs, so many turns.
//!
//! The criteria:
//! - position RMSE below the single-plot noise of the best sensor covering
//!   the target. `evaluate` derives the bound from the simulated sensors
//!   (`truth.json`): for every track update it scores, the horizontal 1-sigma
//!   noise of one plot of each sensor covering the target then (simulator's
//!   coverage model) is `sqrt(sigma_r^2 + (r sigma_az)^2)` at the target's
//!   slant range `r` (the RMS of the 2-D plot error); the best (smallest) of
//!   them, RMS over the same updates, is `plot_noise_rms_m`. The overall
//!   RMSE must be below it, and so must each target's for at least 95 % of
//!   the targets seen by two or more sensors (single-sensor targets at a
//!   coverage edge live too briefly to settle, and a 2-D primary radar
//!   alone cannot know the height its slant range must be projected with).
//! - at least 98 % of the targets seen by two or more sensors (each covering
//!   it on at least 3 evaluation epochs, 15 s) held by one confirmed track
//!   (one track on >= 90 % of its epochs after the first assignment);
//! - false confirmed tracks (confirmed tracks matched to a target on fewer
//!   than half of their epochs) under 1 % of the confirmed tracks; with the
//!   primary radar's clutter, under 1 % plus the number of tracks clutter
//!   alone is expected to confirm (derived below from its density: a few
//!   1e-6 here, so the bound stays 1 %).
//! - and the manoeuvre flag: most turns detected, within a few scans.

use std::path::Path;
use std::process::Command;

use serde_json::Value;

const BIN: &str = env!("CARGO_BIN_EXE_radalign");

fn radalign(args: &[&str]) {
    let o = Command::new(BIN).args(args).output().unwrap();
    assert!(
        o.status.success(),
        "radalign {args:?} failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

fn scenario_path(name: &str) -> String {
    format!("{}/samples/scenarios/{name}", env!("CARGO_MANIFEST_DIR"))
}

/// Runs the pipeline on a scenario file; returns the evaluation and the
/// scenario.
fn pipeline(name: &str, dir: &Path) -> (Value, Value) {
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let (sim, store, run) = (dir.join("sim"), dir.join("store"), dir.join("run"));
    let scenario = scenario_path(name);
    radalign(&["simulate", "--scenario", &scenario, "--out", &s(&sim)]);
    radalign(&[
        "ingest",
        "--store",
        &s(&store),
        &s(&sim.join("recording.mcap")),
    ]);
    radalign(&[
        "replay",
        "--store",
        &s(&store),
        "--out",
        &s(&run),
        "--no-bias",
        "--tables",
    ]);
    let eval = dir.join("eval.json");
    radalign(&[
        "evaluate",
        "--run",
        &s(&run),
        "--truth",
        &s(&sim.join("truth_tracks.parquet")),
        "--per-target",
        "--out",
        &s(&eval),
    ]);
    let e: Value = serde_json::from_slice(&std::fs::read(eval).unwrap()).unwrap();
    let sc: Value = serde_json::from_slice(&std::fs::read(scenario).unwrap()).unwrap();
    (e, sc)
}

fn f(v: &Value, ptr: &str) -> f64 {
    v.pointer(ptr)
        .and_then(Value::as_f64)
        .unwrap_or_else(|| panic!("{ptr} missing in {v}"))
}

/// The criteria shared by both scenarios; `false_allowance` is the number
/// of false confirmed tracks clutter alone may be expected to make.
fn assert_acceptance(e: &Value, false_allowance: f64) {
    let summary = {
        let mut s = e.clone();
        s.as_object_mut().unwrap().remove("per_target");
        s
    };
    // Accuracy, overall.
    let rmse = f(e, "/position_rmse_m");
    let bound = f(e, "/plot_noise_rms_m");
    assert!(
        rmse < bound,
        "position RMSE {rmse:.1} m not below the best sensor's plot noise {bound:.1} m: {summary}"
    );
    // Accuracy, per target seen by two or more sensors.
    let targets = e["per_target"].as_array().unwrap();
    let multi: Vec<&Value> = targets
        .iter()
        .filter(|t| t["sensors"].as_object().unwrap().len() >= 2)
        .collect();
    assert!(
        multi.len() >= 40,
        "only {} multi-sensor targets",
        multi.len()
    );
    let scored: Vec<&Value> = multi
        .iter()
        .copied()
        .filter(|t| t["position_rmse_m"].is_f64())
        .collect();
    let below = scored
        .iter()
        .filter(|t| f(t, "/position_rmse_m") < f(t, "/plot_noise_rms_m"))
        .count();
    assert!(
        below as f64 >= 0.95 * scored.len() as f64,
        "{below} of {} multi-sensor targets below their plot noise",
        scored.len()
    );
    // Continuity of the targets seen by two or more sensors.
    let n_multi = f(e, "/continuity/multi_sensor_targets");
    assert_eq!(n_multi as usize, multi.len());
    let held = f(e, "/continuity/multi_sensor_held_fraction");
    let not_held: Vec<&&Value> = multi
        .iter()
        .filter(|t| t["held_by_one_track"] != Value::Bool(true))
        .collect();
    assert!(
        held >= 0.98,
        "{held:.3} of the multi-sensor targets held by one track; not held: {not_held:?}"
    );
    // False confirmed tracks.
    let confirmed = f(e, "/confirmed_tracks");
    let false_tracks = f(e, "/false_tracks");
    assert!(
        false_tracks < 0.01 * confirmed + false_allowance,
        "{false_tracks} false of {confirmed} confirmed tracks: {}",
        e["false_track_list"]
    );
    // The manoeuvre flag (the tracker's turn-mode threshold): at least 80 %
    // of the turns flagged while they last, the median within three scans
    // of the slowest radar covering most traffic (3 x 8 s).
    let onsets = f(e, "/maneuvers/onsets");
    let detected = f(e, "/maneuvers/detected");
    assert!(onsets >= 50.0, "{onsets} turns only");
    assert!(
        detected >= 0.8 * onsets,
        "{detected} of {onsets} turns flagged"
    );
    let median = f(e, "/maneuvers/median_latency_s");
    assert!(median <= 24.0, "median manoeuvre latency {median} s");
    eprintln!("{summary}");
}

#[test]
fn ssr_only_network_meets_the_tracking_acceptance() {
    let dir = tempfile::tempdir().unwrap();
    let (e, _) = pipeline("track_ssr.json", dir.path());
    assert_acceptance(&e, 0.0);
}

/// Clutter's expected contribution to the false confirmed tracks: a
/// primary-only tentative track must collect `confirm_m_primary` (5) plots
/// within `confirm_n_primary` (7) scans. Clutter falls uniformly over the
/// radar's coverage disc: density `beta = clutter_per_scan / (pi R^2)` per
/// scan. A one-plot track's next gate spans the initial velocity
/// uncertainty (150 m/s, 1 sigma) over a scan at the gate's
/// sqrt(gate_chi2) sigma (5.9 at the default 35): radius `5.9 * 150 * T`;
/// once two plots fix the velocity to the plot noise over a scan
/// (generously 100 m/s), radius `5.9 * 100 * T`.
/// The chance a clutter plot grows into a confirmed track is at most
/// C(6, 4) (choices of the 4 further hits among 6 scans) times the chance
/// of a clutter plot in the first gate times that of the next three; times
/// the number of clutter plots, the expected number of such tracks.
fn expected_clutter_tracks(sc: &Value, duration_s: f64) -> f64 {
    let mut total = 0.0;
    for s in sc["sensors"].as_array().unwrap() {
        let clutter = s["clutter_per_scan"].as_f64().unwrap_or(0.0);
        if clutter == 0.0 {
            continue;
        }
        let r = s["max_range_m"].as_f64().unwrap();
        let scan = s["scan_period_s"].as_f64().unwrap();
        let beta = clutter / (std::f64::consts::PI * r * r);
        let gate = radalign::track::TrackerConfig::default()
            .gate
            .gate_chi2
            .sqrt();
        let p1 = beta * std::f64::consts::PI * (gate * 150.0 * scan).powi(2);
        let p2 = beta * std::f64::consts::PI * (gate * 100.0 * scan).powi(2);
        let plots = clutter * duration_s / scan;
        total += plots * 15.0 * p1 * p2.powi(3);
    }
    total
}

#[test]
fn primary_radar_with_clutter_meets_the_tracking_acceptance() {
    let dir = tempfile::tempdir().unwrap();
    let (e, sc) = pipeline("track_psr_clutter.json", dir.path());
    let expected = expected_clutter_tracks(&sc, sc["duration_s"].as_f64().unwrap());
    eprintln!("clutter alone is expected to confirm {expected:.2e} tracks");
    assert!(expected < 0.1, "scenario's clutter too dense for the bound");
    assert_acceptance(&e, expected);
}
