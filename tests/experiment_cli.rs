//! End to end: `radalign experiment` on a tiny scenario (3 radars, a few
//! aircraft, 2 minutes) gives a table with every variant and metric, bias
//! comparisons for the bias-controlled runs, finite CRLB sigmas, run folders
//! that `evaluate` reads, and the same experiment.json on a second run.

use std::path::Path;
use std::process::Command;

const SCENARIO: &str = r#"{
  "format": "radalign.scenario/1",
  "name": "tiny experiment",
  "seed": 7,
  "start_time": "2026-03-02T09:00:00Z",
  "duration_s": 120,
  "sensors": [
    {"id": "A", "lat_deg": 50.0, "lon_deg": 9.0, "alt_m": 300, "kind": "mssr",
     "sigma_range_m": 40, "sigma_azimuth_deg": 0.06, "scan_period_s": 4.0, "max_range_m": 250000,
     "pd": 0.97, "range_offset_m": 150, "range_gain_ppm": 200, "azimuth_bias_deg": 0.1,
     "time_offset_ms": 200, "latency_ms": 200},
    {"id": "B", "lat_deg": 50.8, "lon_deg": 10.2, "alt_m": 200, "kind": "mssr",
     "sigma_range_m": 50, "sigma_azimuth_deg": 0.07, "scan_period_s": 5.0, "max_range_m": 250000,
     "pd": 0.96, "range_offset_m": -100, "range_gain_ppm": -100, "azimuth_bias_deg": -0.1,
     "time_offset_ms": -200, "latency_ms": 200},
    {"id": "C", "lat_deg": 49.6, "lon_deg": 10.6, "alt_m": 250, "kind": "ssr",
     "sigma_range_m": 60, "sigma_azimuth_deg": 0.08, "scan_period_s": 6.0, "max_range_m": 250000,
     "pd": 0.95, "range_offset_m": 50, "range_gain_ppm": 300, "azimuth_bias_deg": 0.15,
     "time_offset_ms": 0, "latency_ms": 200}
  ],
  "traffic": {
    "aircraft": 12,
    "area": {"center_lat_deg": 50.2, "center_lon_deg": 9.9, "width_km": 200, "height_km": 160}
  }
}"#;

fn run(scenario: &Path, out: &Path) -> String {
    let o = Command::new(env!("CARGO_BIN_EXE_radalign"))
        .arg("experiment")
        .arg("--scenario")
        .arg(scenario)
        .arg("--out")
        .arg(out)
        .output()
        .expect("runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::read_to_string(out.join("experiment.json")).expect("experiment.json")
}

#[test]
fn experiment_table_has_every_variant_and_metric() {
    let dir = tempfile::tempdir().unwrap();
    let sc = dir.path().join("tiny.json");
    std::fs::write(&sc, SCENARIO).unwrap();
    let out = dir.path().join("out");
    let json = run(&sc, &out);
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    let variants = v["variants"].as_array().unwrap();
    let names: Vec<&str> = variants
        .iter()
        .map(|x| x["variant"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        [
            "bias_free/centralized",
            "bias_free/centralized_bias_control",
            "bias_free/track_fusion",
            "biased/centralized",
            "biased/centralized_bias_control",
            "biased/track_fusion"
        ]
    );
    assert_eq!(
        variants.iter().filter(|x| x["reference"] == true).count(),
        1,
        "one reference"
    );
    for x in variants {
        let m = &x["metrics"];
        for key in ["position_rmse_m", "velocity_rmse_mps"] {
            assert!(
                m[key].as_f64().is_some_and(|f| f.is_finite() && f > 0.0),
                "{key}: {m}"
            );
        }
        assert!(m["gospa"]["mean_m"].as_f64().is_some());
        assert!(m["continuity"]["held_by_one_fraction"].as_f64().is_some());
        assert!(m["false_tracks"].as_u64().is_some());
        assert!(m["maneuvers"].get("median_latency_s").is_some());
        let has_bias = x["architecture"] == "centralized_bias_control";
        assert_eq!(!x["bias"].is_null(), has_bias, "{}", x["variant"]);
        // Each run folder is a complete run that evaluate can read.
        let run_dir = out.join(x["run_dir"].as_str().unwrap());
        for f in ["run.json", "tracks.parquet", "eval.json"] {
            assert!(run_dir.join(f).is_file(), "{}", run_dir.join(f).display());
        }
    }
    // Every sensor sees every other: the bound exists and is finite.
    let crlb = v["crlb"].as_array().unwrap();
    assert_eq!(crlb.len(), 3);
    for b in crlb {
        for key in [
            "range_offset_sigma_m",
            "range_gain_sigma_ppm",
            "azimuth_bias_sigma_deg",
            "time_offset_sigma_ms",
        ] {
            assert!(
                b[key].as_f64().is_some_and(|f| f.is_finite() && f > 0.0),
                "{key}: {b}"
            );
        }
    }
    // The truth the biased run is judged against is the scenario's (time
    // zero-summed: 200, -200, 0 already sum to zero).
    let biased = &variants[4]["bias"]["sensors"];
    assert_eq!(biased[0]["truth"][0].as_f64(), Some(150.0));
    assert_eq!(biased[1]["truth"][3].as_f64(), Some(-200.0));
    let md = std::fs::read_to_string(out.join("experiment.md")).unwrap();
    for col in [
        "pos RMSE",
        "vel RMSE",
        "maneuver latency",
        "held by one track",
        "false tracks",
        "GOSPA",
        "error / CRLB",
    ] {
        assert!(md.contains(col), "{col}");
    }
    // The CLI's track-fusion replay writes a run folder `evaluate` reads,
    // with the same tracks as the experiment's library call.
    let cli_run = dir.path().join("cli_fusion");
    let bin = env!("CARGO_BIN_EXE_radalign");
    let o = Command::new(bin)
        .args([
            "replay",
            "--tables",
            "--architecture",
            "track-fusion",
            "--store",
        ])
        .arg(out.join("biased/store"))
        .arg("--out")
        .arg(&cli_run)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        std::fs::read(cli_run.join("tracks.parquet")).unwrap(),
        std::fs::read(out.join("biased/track_fusion/tracks.parquet")).unwrap()
    );
    let rj = |p: &Path| -> serde_json::Value {
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(p.join("run.json")).unwrap()).unwrap();
        v
    };
    assert_eq!(
        rj(&cli_run),
        rj(&out.join("biased/track_fusion")),
        "same run.json from the CLI and the experiment"
    );
    let o = Command::new(bin)
        .args(["evaluate", "--run"])
        .arg(&cli_run)
        .arg("--truth")
        .arg(out.join("biased/sim/truth_tracks.parquet"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let ev: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(
        ev["confirmed_tracks"],
        variants[5]["metrics"]["confirmed_tracks"]
    );
    // Deterministic: a second run gives the same document.
    let out2 = dir.path().join("out2");
    assert_eq!(run(&sc, &out2), json);
}

/// The committed experiment scenario (and the tiny one) follow the
/// scenario schema.
#[test]
fn experiment_scenarios_validate() {
    let root = env!("CARGO_MANIFEST_DIR");
    let schema: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(format!("{root}/schemas/scenario.schema.json")).unwrap(),
    )
    .unwrap();
    let v = jsonschema::validator_for(&schema).unwrap();
    let committed: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(format!("{root}/samples/scenarios/experiment.json")).unwrap(),
    )
    .unwrap();
    for (name, doc) in [
        ("experiment.json", committed),
        ("tiny", serde_json::from_str(SCENARIO).unwrap()),
    ] {
        let errors: Vec<String> = v.iter_errors(&doc).map(|e| e.to_string()).collect();
        assert!(errors.is_empty(), "{name}: {errors:?}");
    }
}
