//! Calibration of the reported standard errors: over several seeds of the
//! acceptance scenario (shortened to 20 min to keep the test quick), the
//! normalised errors (estimate - truth) / sigma of every sensor's range
//! offset, gain and azimuth bias must have an RMS near 1. Known gap: the
//! clock sigmas are about 2.5 times optimistic (README "Accuracy"), so they
//! are not checked here.

use std::path::PathBuf;

use serde_json::Value;

mod common;
use common::{json, sensor, simulate_and_audit_file};

#[test]
fn spatial_standard_errors_are_calibrated() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let base = json(&root.join("samples/scenarios/acceptance.json"));
    let dir = tempfile::tempdir().unwrap();
    let mut z = Vec::new();
    for seed in [101u64, 102, 103, 104] {
        let mut sc = base.clone();
        sc["seed"] = Value::from(seed);
        sc["duration_s"] = Value::from(1200);
        let d = dir.path().join(seed.to_string());
        std::fs::create_dir_all(&d).unwrap();
        let scen = d.join("scenario.json");
        std::fs::write(&scen, serde_json::to_vec(&sc).unwrap()).unwrap();
        let (report, truth) = simulate_and_audit_file(&scen, &d);
        for s in report["sensors"].as_array().unwrap() {
            let t = sensor(&truth, s["id"].as_str().unwrap());
            for (k, sk) in [
                ("range_offset_m", "range_offset_sigma_m"),
                ("range_gain_ppm", "range_gain_sigma_ppm"),
                ("azimuth_bias_deg", "azimuth_bias_sigma_deg"),
            ] {
                if let (Some(e), Some(sig)) = (s[k].as_f64(), s[sk].as_f64()) {
                    z.push((e - t[k].as_f64().unwrap()) / sig);
                }
            }
        }
    }
    let n = z.len() as f64;
    assert!(n >= 40.0, "only {n} estimates");
    let rms = (z.iter().map(|x| x * x).sum::<f64>() / n).sqrt();
    // For n independent unit normals the mean square has sd sqrt(2 / n):
    // a 3-sigma band around 1.
    let band = 3.0 * (2.0 / n).sqrt();
    eprintln!("normalised spatial errors: n = {n}, RMS = {rms:.3}, band +-{band:.3} on RMS^2");
    assert!(
        (rms * rms - 1.0).abs() <= band,
        "RMS of normalised errors {rms} outside sqrt(1 +- {band}) over {n}"
    );
}
