//! End-to-end group tracking on close formations (`formations_close.json`:
//! wingmen 0.1-0.4 NM apart, often one merged echo to a psr): the real
//! binary simulates and audits, `evaluate` scores the tracks' `group_size`
//! against the aircraft each track holds, with group tracking on and off.

use serde_json::Value;

mod common;
use common::{json, root, run, simulate_and_audit_file};

fn evaluate(dir: &std::path::Path, run_dir: &std::path::Path, name: &str) -> Value {
    let out = dir.join(name);
    run(&[
        "evaluate",
        "--run",
        run_dir.to_str().unwrap(),
        "--truth",
        dir.join("sim/truth_tracks.parquet").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    json(&out)
}

fn fraction(e: &Value, k: &str) -> f64 {
    e["groups"][k]
        .as_f64()
        .unwrap_or_else(|| panic!("{k}: {}", e["groups"]))
}

#[test]
fn close_formations_are_counted_and_isolated_aircraft_stay_single() {
    let dir = tempfile::tempdir().unwrap();
    let (report, _) = simulate_and_audit_file(
        &root().join("samples/scenarios/formations_close.json"),
        dir.path(),
    );
    let on = evaluate(dir.path(), &dir.path().join("audit/run"), "eval_on.json");

    let off_cfg = dir.path().join("off.json");
    std::fs::write(
        &off_cfg,
        r#"{"tracker": {"group_enter_mean": 1000.0, "group_leave_mean": 1000.0, "confirm_m_split": 0}}"#,
    )
    .unwrap();
    let off_run = dir.path().join("off");
    run(&[
        "replay",
        "--store",
        dir.path().join("audit/store").to_str().unwrap(),
        "--out",
        off_run.to_str().unwrap(),
        "--config",
        off_cfg.to_str().unwrap(),
        "--quiet",
        "--tables",
    ]);
    let off = evaluate(dir.path(), &off_run, "eval_off.json");

    // Measured 0.228 of about 3 300 group epochs (docs/groups.md); most of
    // the rest are pairs merged into one echo by every psr seeing them.
    let g_on = fraction(&on, "group_right_fraction");
    assert!(
        g_on > 0.15,
        "group size right on {g_on} of the group epochs"
    );
    assert_eq!(fraction(&off, "group_right_fraction"), 0.0);
    // Isolated aircraft are not groups: measured 0.997 of about 58 000.
    let s_on = fraction(&on, "single_right_fraction");
    assert!(s_on > 0.99, "single right {s_on}");
    // Every split the truth has is scored.
    assert_eq!(on["groups"]["splits"], off["groups"]["splits"]);
    assert!(on["groups"]["splits"].as_u64().unwrap() > 0);
    // Group tracks' plots are counted out of the registration.
    let group_plots = report["registration"]["segments"]["group_plots"]
        .as_u64()
        .expect("group_plots");
    assert!(group_plots > 0);
}
