//! End-to-end on a primary-radar network (`psr_network.json`: four 2-D psr
//! 119-189 km apart, two mssr, 30 % of the aircraft without transponder):
//! heights nobody measures must not leak into the psr range offsets, and
//! the tracks' geometric heights are scored against the truth.

mod common;
use common::{json, num, root, run, sensor, simulate_and_audit_file};

#[test]
fn unknown_heights_stay_out_of_the_psr_range_offsets() {
    let dir = tempfile::tempdir().unwrap();
    let (sim, audit) = (dir.path().join("sim"), dir.path().join("audit"));
    let (report, truth) = simulate_and_audit_file(
        &root().join("samples/scenarios/psr_network.json"),
        dir.path(),
    );
    for id in ["P1", "P2", "P3", "P4"] {
        let s = sensor(&report, id);
        let want = num(sensor(&truth, id), "range_offset_m");
        // The online control: plots projected at the default cruise height
        // shifted these offsets by 13-25 m (2-3 sigma) before an unknown
        // height counted as systematic per track. 10 m is under the
        // report's smallest applied correction (1/256 NM, 7.2 m) plus its
        // sigma; 3 sigma is the statistical bound.
        for (what, est) in [("online", &s["online"]), ("registration", s)] {
            let got = num(est, "range_offset_m");
            let sigma = num(est, "range_offset_sigma_m");
            let err = got - want;
            assert!(
                err.abs() < 3.0 * sigma + 1.0 && err.abs() < 10.0,
                "{id} {what}: range offset {got:.1} +- {sigma:.1} m, truth {want}"
            );
        }
    }
    // Heights by source against the truth: psr-only targets seen by two
    // psr get a geometric height whose sigma is honest.
    let eval_file = dir.path().join("eval.json");
    run(&[
        "evaluate",
        "--run",
        audit.join("run").to_str().unwrap(),
        "--truth",
        sim.join("truth_tracks.parquet").to_str().unwrap(),
        "--out",
        eval_file.to_str().unwrap(),
    ]);
    let eval = json(&eval_file);
    let geo = &eval["height"]["geometric"];
    assert!(num(geo, "updates") > 1000.0, "{geo}");
    assert!(num(geo, "rmse_m") < 1000.0, "{geo}");
    let z = num(geo, "normalised_rms");
    assert!(z > 0.6 && z < 1.6, "{geo}");
    let mode_c = &eval["height"]["mode_c"];
    assert!(num(mode_c, "rmse_m") < num(geo, "rmse_m"), "{mode_c}");
    // Where the fit's geometry of the moment allows 300 m, its heights
    // reach it (measured: 251 m over 1 459 updates), and sensors on
    // opposite sides do better than the whole (547 m against 724 m).
    let by_sigma = &eval["geometric_height_by_sigma"];
    let (mut sq, mut n) = (0.0, 0.0);
    for bin in ["0-150 m", "150-300 m"] {
        let b = &by_sigma[bin];
        sq += num(b, "rmse_m").powi(2) * num(b, "updates");
        n += num(b, "updates");
    }
    assert!(n > 300.0 && (sq / n).sqrt() < 350.0, "{by_sigma}");
    let opposite = &eval["geometric_height_by_opposition"]["opposite"];
    assert!(num(opposite, "updates") > 300.0, "{opposite}");
    assert!(num(opposite, "rmse_m") < num(geo, "rmse_m"), "{opposite}");
}
