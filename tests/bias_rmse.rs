//! End-to-end tracking accuracy of the bias control (issue 5 acceptance):
//! the real binary simulates the experiment scenario with its biases and
//! with every bias zeroed (same traffic, same seed), replays the biased
//! recording with and without bias control and the bias-free one without,
//! and `evaluate` scores each against the truth.

use std::path::{Path, PathBuf};
use std::process::Command;

use radalign::eval::{evaluate, load, EvalConfig};
use serde_json::Value;

mod common;
use common::{bin, run};

/// Start-up excluded from the settled comparison, s: the first two minutes,
/// while the uncorrected biases still split the tracks and the statistics
/// build up (measured position RMSE there: 159 m against 65 m bias-free;
/// from 120 s on within 2-6 % in every 2 min window).
const STARTUP_S: i64 = 120;

fn p(x: &Path) -> &str {
    x.to_str().unwrap()
}

/// A replay with `--bias-prior`, its outcome left to the caller (the
/// prior may be meant to fail).
fn replay_with_prior(store: &Path, out: &Path, prior: &Path) -> std::process::Output {
    Command::new(bin())
        .args(["replay", "--store", p(store), "--out", p(out), "--tables"])
        .args(["--bias-prior", p(prior)])
        .output()
        .unwrap()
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
    let mut args = vec![
        "replay",
        "--store",
        p(store),
        "--out",
        p(run_dir),
        "--tables",
    ];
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
/// 20 min run it does not (measured now 68.8 m against 49.1 m, +40 %): the
/// excess squared error is all in the start-up; the warm start below
/// (`--bias-prior`) removes it.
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

/// Writes the experiment scenario with every bias zeroed into `dir`.
fn bias_free_scenario(scen_path: &Path, dir: &Path) -> PathBuf {
    let mut scen: Value = serde_json::from_slice(&std::fs::read(scen_path).unwrap()).unwrap();
    for s in scen["sensors"].as_array_mut().unwrap() {
        for k in [
            "range_offset_m",
            "range_gain_ppm",
            "azimuth_bias_deg",
            "time_offset_ms",
        ] {
            s[k] = Value::from(0.0);
        }
    }
    let free_path = dir.join("bias_free.json");
    std::fs::write(&free_path, serde_json::to_vec(&scen).unwrap()).unwrap();
    free_path
}

fn read_json(path: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

/// The bounds on the final estimates of every sensor of `bias`
/// against the scenario's truth (time offsets relative: zero sum). Returns
/// the largest clock error, ms (checked by the caller, see below).
fn check_bounds(bias: &Value, scen: &Value, what: &str) -> f64 {
    let truth = scen["sensors"].as_array().unwrap();
    let mean_t: f64 = truth
        .iter()
        .map(|s| s["time_offset_ms"].as_f64().unwrap())
        .sum::<f64>()
        / truth.len() as f64;
    let mut worst_t: f64 = 0.0;
    for t in truth {
        let id = t["id"].as_str().unwrap();
        let e = bias["sensors"]
            .as_array()
            .unwrap()
            .iter()
            .find(|s| s["id"] == id)
            .unwrap();
        assert_eq!(e["correctable"], true, "{what} {id}");
        let d = |k: &str| (e[k].as_f64().unwrap() - t[k].as_f64().unwrap()).abs();
        assert!(d("range_offset_m") <= 10.0, "{what} {id} range {e}");
        assert!(d("range_gain_ppm") <= 50.0, "{what} {id} gain {e}");
        assert!(d("azimuth_bias_deg") <= 0.01, "{what} {id} azimuth {e}");
        let dt = (e["time_offset_ms"].as_f64().unwrap()
            - (t["time_offset_ms"].as_f64().unwrap() - mean_t))
            .abs();
        worst_t = worst_t.max(dt);
    }
    worst_t
}

/// Per history time, (range offset m, azimuth deg) of `sensor`.
fn history_of(run_dir: &Path, sensor: &str) -> Vec<(i64, f64, f64)> {
    use arrow_array::{Array, Float64Array, StringArray, TimestampNanosecondArray};
    let f = std::fs::File::open(run_dir.join("bias_history.parquet")).unwrap();
    let reader = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(f)
        .unwrap()
        .build()
        .unwrap();
    let mut out = Vec::new();
    for b in reader {
        let b = b.unwrap();
        let col = |n: &str| b.column_by_name(n).unwrap().clone();
        let t = col("time_ns");
        let t = t
            .as_any()
            .downcast_ref::<TimestampNanosecondArray>()
            .unwrap();
        let s = col("sensor");
        let s = s.as_any().downcast_ref::<StringArray>().unwrap();
        let r = col("range_offset_m");
        let r = r.as_any().downcast_ref::<Float64Array>().unwrap();
        let a = col("azimuth_bias_deg");
        let a = a.as_any().downcast_ref::<Float64Array>().unwrap();
        for i in 0..b.num_rows() {
            if s.value(i) == sensor && r.is_valid(i) && a.is_valid(i) {
                out.push((t.value(i), r.value(i), a.value(i)));
            }
        }
    }
    out
}

/// Warm start (`--bias-prior`): pass 1 replays cold, pass 2 starts from
/// pass 1's bias.json. Over the whole run (no start-up window) pass 2 must
/// come within the 10 % of the bias-free replay (measured: 50.5 m
/// against 49.1 m; pass 1 68.8 m) with its estimates still in the issue's
/// bounds. A deliberately wrong prior (R3 +100 m, +0.1 deg) must be pulled
/// back within the settling time to where the cold run is, without
/// overshooting, and end within the bounds.
#[test]
fn warm_start_from_a_prior_removes_the_start_up_error() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let scen_path = root.join("samples/scenarios/experiment.json");
    let scen = read_json(&scen_path);
    let free_path = bias_free_scenario(&scen_path, d);
    let (store_b, truth_b) = sim_and_ingest(&scen_path, &d.join("biased"));
    let (store_f, truth_f) = sim_and_ingest(&free_path, &d.join("free"));
    let free = rmse(&store_f, &truth_f, &d.join("run_free"), &["--no-bias"]);
    let pass1 = rmse(&store_b, &truth_b, &d.join("pass1"), &[]);
    let prior = d.join("pass1/bias.json");
    let pass2 = rmse(
        &store_b,
        &truth_b,
        &d.join("pass2"),
        &["--bias-prior", p(&prior)],
    );

    // A wrong prior: pass 1's estimates with R3 moved by +100 m, +0.1 deg.
    let mut wrong = read_json(&prior);
    for s in wrong["sensors"].as_array_mut().unwrap() {
        if s["id"] == "R3" {
            s["range_offset_m"] = Value::from(s["range_offset_m"].as_f64().unwrap() + 100.0);
            s["azimuth_bias_deg"] = Value::from(s["azimuth_bias_deg"].as_f64().unwrap() + 0.1);
        }
    }
    let wrong_path = d.join("wrong_bias.json");
    std::fs::write(&wrong_path, serde_json::to_vec(&wrong).unwrap()).unwrap();
    let wrong_rmse = rmse(
        &store_b,
        &truth_b,
        &d.join("wrong"),
        &["--bias-prior", p(&wrong_path)],
    );
    eprintln!(
        "position RMSE: bias-free {free:.1} m, pass 1 {pass1:.1} m, pass 2 {pass2:.1} m, \
         wrong prior {wrong_rmse:.1} m"
    );
    assert!(pass2 <= 1.1 * free, "pass 2 {pass2} m, bias-free {free} m");
    assert!(pass2 < pass1, "pass 2 {pass2} m, pass 1 {pass1} m");

    // Through the binary: a bad file is an error naming it, before any run
    // folder is written; an unknown sensor id a warning.
    let bad = d.join("garbage_bias.json");
    std::fs::write(&bad, b"{\"format\": \"radalign.bias/1\", \"sensors\": [").unwrap();
    let out = replay_with_prior(&store_b, &d.join("bad_run"), &bad);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(
        err.contains("garbage_bias.json") && err.contains("malformed JSON"),
        "{err}"
    );
    assert!(!d.join("bad_run").exists());
    let mut extra = read_json(&prior);
    let mut ghost = extra["sensors"][0].clone();
    ghost["id"] = Value::from("ZZ9");
    extra["sensors"].as_array_mut().unwrap().push(ghost);
    let extra_path = d.join("extra_bias.json");
    std::fs::write(&extra_path, serde_json::to_vec(&extra).unwrap()).unwrap();
    let out = replay_with_prior(&store_b, &d.join("extra_run"), &extra_path);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("warning") && err.contains("ZZ9"), "{err}");

    // run.json records the prior.
    let run = read_json(&d.join("pass2/run.json"));
    let rec = &run["config"]["bias_prior"];
    assert_eq!(rec["file"], "bias.json");
    let digest: String = {
        use sha2::Digest;
        sha2::Sha256::digest(std::fs::read(&prior).unwrap())
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect()
    };
    assert_eq!(rec["sha256"].as_str().unwrap(), digest, "{rec}");
    assert!(read_json(&d.join("pass1/run.json"))["config"]
        .get("bias_prior")
        .is_none());

    // Final estimates. The clock of the 20 min scenario is known to about
    // 20 ms cold already (R3: 23 ms in pass 1): the warm start must not
    // make it worse by more than the clock's standard error (~5 ms).
    let t1 = check_bounds(&read_json(&prior), &scen, "pass 1");
    let t2 = check_bounds(&read_json(&d.join("pass2/bias.json")), &scen, "pass 2");
    let tw = check_bounds(&read_json(&d.join("wrong/bias.json")), &scen, "wrong");
    eprintln!("largest clock error: pass 1 {t1:.1} ms, pass 2 {t2:.1} ms, wrong prior {tw:.1} ms");
    assert!(
        t2 <= 20f64.max(t1 + 5.0),
        "pass 2 clock {t2} ms, pass 1 {t1} ms"
    );
    assert!(
        tw <= 20f64.max(t1 + 5.0),
        "wrong-prior clock {tw} ms, pass 1 {t1} ms"
    );

    // The wrong prior's excess over the cold run's estimates (same plots,
    // so the noise cancels) starts near the injected error, is below 10 %
    // of it after settling_time_s(0.1), and never overshoots by more.
    let cold = history_of(&d.join("pass1"), "R3");
    let warm = history_of(&d.join("wrong"), "R3");
    let cold: std::collections::BTreeMap<i64, (f64, f64)> =
        cold.into_iter().map(|(t, r, a)| (t, (r, a))).collect();
    let t0 = warm.first().expect("history of R3").0;
    eprintln!(
        "history rows: cold {}, warm {} ({} .. {} s)",
        cold.len(),
        warm.len(),
        t0,
        (warm.last().unwrap().0 - t0) as f64 * 1e-9
    );
    let settle_ns = (radalign::bias::BiasConfig::default().settling_time_s(0.1) * 1e9) as i64;
    let (_, r_first, a_first) = warm[0];
    let truth_r = 200.0;
    let truth_a = 0.2;
    assert!(r_first - truth_r > 50.0, "prior not applied: {r_first} m");
    assert!(a_first - truth_a > 0.05, "prior not applied: {a_first} deg");
    let mut compared = 0;
    for &(t, r, a) in &warm {
        // Update times are corrected plot times: they differ between the
        // runs by the clock corrections; take the cold row just before.
        let Some((&tc, &(rc, ac))) = cold.range(..=t).next_back() else {
            continue;
        };
        if t - tc > 5_000_000_000 {
            continue;
        }
        let (er, ea) = (r - rc, a - ac);
        assert!(
            er > -10.0 && ea > -0.01,
            "overshoot at {t}: {er} m, {ea} deg"
        );
        if ((t - t0) / 1_000_000_000) % 120 == 0 {
            eprintln!(
                "R3 at {} s: wrong prior minus cold {er:.1} m, {ea:.4} deg",
                (t - t0) / 1_000_000_000
            );
        }
        if t >= t0 + settle_ns {
            compared += 1;
            assert!(er.abs() <= 10.0, "not settled at {t}: {er} m");
            assert!(ea.abs() <= 0.01, "not settled at {t}: {ea} deg");
        }
    }
    assert!(compared > 10, "{compared} settled history rows compared");
}

/// `audit --two-pass`: the first pass's bias.json is the second pass's
/// prior, recorded in the final run.json; the report is of the second pass.
#[test]
fn audit_two_pass_warm_starts_the_second_replay() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("audit");
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let rec = root.join("samples/sample/recording.mcap");
    run(&["audit", p(&rec), "--out", p(&out), "--two-pass"]);
    let pass1 = std::fs::read(out.join("run_pass1/bias.json")).unwrap();
    let digest: String = {
        use sha2::Digest;
        sha2::Sha256::digest(&pass1)
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect()
    };
    let run_json = read_json(&out.join("run/run.json"));
    assert_eq!(run_json["config"]["bias_prior"]["sha256"], digest.as_str());
    assert!(out.join("report.json").exists());
}
