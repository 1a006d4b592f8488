//! `radalign diff` on reports and run folders built from the hand-made
//! fixtures: exit 0 within tolerance, 1 beyond, 2 on every kind of bad
//! input, with the findings and the association comparison checked.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

fn radalign(args: &[&Path]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_radalign"))
        .args(args)
        .output()
        .unwrap()
}

fn diff(old: &Path, new: &Path, extra: &[&str]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_radalign"));
    c.arg("diff").arg(old).arg(new).args(extra);
    c.output().unwrap()
}

/// report.json of fixture `name`, written into `dir`.
fn make_report(dir: &Path, name: &str) -> PathBuf {
    let out = dir.join(name);
    let o = radalign(&[
        Path::new("report"),
        Path::new("--run"),
        &fixture(name),
        Path::new("--out"),
        &out,
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    out.join("report.json")
}

fn edited(src: &Path, dst: &Path, f: impl FnOnce(&mut Value)) -> PathBuf {
    let mut v: Value = serde_json::from_slice(&std::fs::read(src).unwrap()).unwrap();
    f(&mut v);
    std::fs::write(dst, serde_json::to_vec_pretty(&v).unwrap()).unwrap();
    dst.to_path_buf()
}

fn json(o: &Output) -> Value {
    serde_json::from_slice(&o.stdout)
        .unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&o.stdout)))
}

#[test]
fn identical_inputs_are_within_tolerance() {
    let tmp = tempfile::tempdir().unwrap();
    let r = make_report(tmp.path(), "run_basic");
    let o = diff(&r, &r, &[]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    assert!(String::from_utf8_lossy(&o.stdout).contains("All within tolerance"));
    // A report folder and a run folder are accepted as well.
    let o = diff(
        r.parent().unwrap(),
        &fixture("run_basic"),
        &["--format", "json"],
    );
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    let o = diff(
        &fixture("run_basic"),
        &fixture("run_basic"),
        &["--format", "json"],
    );
    assert_eq!(o.status.code(), Some(0));
    let d = json(&o);
    assert_eq!(d["within_tolerance"], true);
    assert_eq!(d["associations"]["common_plots"], 400);
    assert_eq!(d["associations"]["changed_outcome"], 0);
}

#[test]
fn estimate_changes_against_tolerances() {
    let tmp = tempfile::tempdir().unwrap();
    let r = make_report(tmp.path(), "run_basic");
    // 4 m and 19 ppm and 0.004 deg and 4.9 ms: all inside the defaults.
    let small = edited(&r, &tmp.path().join("small.json"), |v| {
        let s = &mut v["sensors"][0];
        s["range_offset_m"] = (85.3 + 4.0).into();
        s["range_gain_ppm"] = (112.0 - 19.0).into();
        s["azimuth_bias_deg"] = (0.072 + 0.004).into();
        s["time_offset_ms"] = (12.4 + 4.9).into();
    });
    let o = diff(&r, &small, &[]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    for (field, value) in [
        ("range_offset_m", 85.3 + 5.5),
        ("range_gain_ppm", 112.0 + 21.0),
        ("azimuth_bias_deg", 0.072 - 0.006),
        ("time_offset_ms", 12.4 + 5.2),
    ] {
        let big = edited(&r, &tmp.path().join("big.json"), |v| {
            v["sensors"][0][field] = value.into();
        });
        // The tolerance alone: the fixture's sigmas would make these small
        // changes insignificant (that rule is checked below).
        let tol0 = tmp.path().join("tol0.json");
        std::fs::write(&tol0, r#"{"significance_sigmas": 0}"#).unwrap();
        let o = diff(
            &r,
            &big,
            &["--format", "json", "--tolerances", tol0.to_str().unwrap()],
        );
        assert_eq!(o.status.code(), Some(1), "{field}");
        let d = json(&o);
        let f = d["findings"].as_array().unwrap();
        assert_eq!(f.len(), 1, "{f:?}");
        assert!(
            f[0].as_str()
                .unwrap()
                .starts_with(&format!("sensor R1 {field}")),
            "{f:?}"
        );
    }
    // An estimate turning null is beyond any tolerance.
    let gone = edited(&r, &tmp.path().join("gone.json"), |v| {
        v["sensors"][3]["range_gain_ppm"] = Value::Null;
    });
    let o = diff(&r, &gone, &[]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stdout).contains("estimate vanished"));
    // Beyond the tolerance but inside the two standard errors: a +30 m
    // change of an estimate known to 43 m is within, and the table says
    // how many sigmas it is; significance 0 judges by the tolerance alone.
    let loose_old = edited(&r, &tmp.path().join("loose_old.json"), |v| {
        v["sensors"][0]["range_offset_sigma_m"] = 43.0.into();
    });
    let loose_new = edited(&r, &tmp.path().join("loose_new.json"), |v| {
        v["sensors"][0]["range_offset_sigma_m"] = 43.0.into();
        v["sensors"][0]["range_offset_m"] = (85.3 + 30.0).into();
    });
    let o = diff(&loose_old, &loose_new, &["--format", "json"]);
    assert_eq!(o.status.code(), Some(0));
    let d = json(&o);
    let x = &d["sensors"][0]["estimates"][0];
    assert_eq!(x["significant"], false);
    assert!((x["change_sigma"].as_f64().unwrap() - 43.0 * 2f64.sqrt()).abs() < 1e-9);
    let o = diff(&loose_old, &loose_new, &[]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("(0.5 σ)"));
    let tol0 = tmp.path().join("tol0.json");
    std::fs::write(&tol0, r#"{"significance_sigmas": 0}"#).unwrap();
    let o = diff(
        &loose_old,
        &loose_new,
        &["--tolerances", tol0.to_str().unwrap()],
    );
    assert_eq!(o.status.code(), Some(1));
    // A tolerances file widens the limits; fields left out keep defaults.
    let big = edited(&r, &tmp.path().join("big.json"), |v| {
        v["sensors"][0]["range_offset_m"] = 95.0.into();
    });
    let tol = tmp.path().join("tol.json");
    std::fs::write(&tol, r#"{"range_offset_m": 10}"#).unwrap();
    let o = diff(&r, &big, &["--tolerances", tol.to_str().unwrap()]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
}

#[test]
fn sensors_appearing_and_tracking_changes() {
    let tmp = tempfile::tempdir().unwrap();
    let r = make_report(tmp.path(), "run_basic");
    // R5 vanishes: drop it from sensors and from its group.
    let fewer = edited(&r, &tmp.path().join("fewer.json"), |v| {
        v["sensors"].as_array_mut().unwrap().pop();
        v["groups"][1]["sensors"] = serde_json::json!(["R4"]);
        v["pairs"].as_array_mut().unwrap().pop();
    });
    let o = diff(&r, &fewer, &["--format", "json"]);
    assert_eq!(o.status.code(), Some(1));
    let d = json(&o);
    let f: Vec<&str> = d["findings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_str().unwrap())
        .collect();
    assert!(f.contains(&"sensor R5 vanished"), "{f:?}");
    assert!(
        f.iter().any(|x| x.contains("group G2 {R4, R5} vanished")),
        "{f:?}"
    );
    assert!(
        f.iter().any(|x| x.contains("group G2 {R4} appeared")),
        "{f:?}"
    );
    let o = diff(&fewer, &r, &["--format", "json"]);
    assert!(json(&o)["findings"]
        .as_array()
        .unwrap()
        .iter()
        .any(|x| x == "sensor R5 appeared"));
    // 6 % fewer tracks is beyond the 5 % default; 4 % is not.
    for (tracks, code) in [(1842 - 111, 1), (1842 - 73, 0)] {
        let t = edited(&r, &tmp.path().join("t.json"), |v| {
            v["tracking"]["tracks"] = tracks.into()
        });
        assert_eq!(
            diff(&r, &t, &[]).status.code(),
            Some(code),
            "tracks {tracks}"
        );
    }
    // Renumbered group ids alone are no change.
    let renamed = edited(&r, &tmp.path().join("renamed.json"), |v| {
        v["groups"][0]["id"] = "A".into();
        v["groups"][1]["id"] = "B".into();
        for (i, g) in [(0, "A"), (1, "A"), (2, "A"), (3, "B"), (4, "B")] {
            v["sensors"][i]["group"] = g.into();
        }
    });
    let o = diff(&r, &renamed, &[]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
}

#[test]
fn run_folders_compare_groups_links_and_associations() {
    let o = diff(
        &fixture("run_basic"),
        &fixture("run_changed"),
        &["--format", "json"],
    );
    assert_eq!(o.status.code(), Some(1));
    let d = json(&o);
    let f: Vec<&str> = d["findings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_str().unwrap())
        .collect();
    // R2 range offset moved 8.3 m, beyond its 5 m tolerance but not
    // significant against the two sigmas; R3 gain moved 1.5 ppm (within).
    assert!(
        !f.iter().any(|x| x.starts_with("sensor R2 range_offset_m")),
        "{f:?}"
    );
    let r2 = &d["sensors"][1]["estimates"][0];
    assert_eq!(
        (r2["beyond"].as_bool(), r2["significant"].as_bool()),
        (Some(false), Some(false))
    );
    let tmp = tempfile::tempdir().unwrap();
    let tol0 = tmp.path().join("tol0.json");
    std::fs::write(&tol0, r#"{"significance_sigmas": 0}"#).unwrap();
    let o0 = diff(
        &fixture("run_basic"),
        &fixture("run_changed"),
        &["--format", "json", "--tolerances", tol0.to_str().unwrap()],
    );
    assert!(
        json(&o0)["findings"]
            .as_array()
            .unwrap()
            .iter()
            .any(|x| x.as_str().unwrap().starts_with("sensor R2 range_offset_m")),
        "tolerance alone: R2 beyond"
    );
    assert!(
        !f.iter().any(|x| x.starts_with("sensor R3 range_gain_ppm")),
        "{f:?}"
    );
    assert!(f.contains(&"weak link R3-R4 vanished"), "{f:?}");
    assert!(f.contains(&"sensor R4 correctable: false -> true"), "{f:?}");
    assert!(
        f.contains(&"sensor R4 time_offset_ms: null -> 4.5 (estimate appeared)"),
        "{f:?}"
    );
    assert!(
        f.iter()
            .any(|x| x.contains("group G1 {R1, R2, R3, R4} appeared")),
        "{f:?}"
    );
    let a = &d["associations"];
    assert_eq!(a["common_plots"], 398);
    assert_eq!(a["only_old"], 2);
    assert_eq!(a["only_new"], 2);
    // Plots p with p % 80 == 5 (5 plots) change outcome; p % 40 == 3 (10
    // plots) move track; the rest only renumbered (+1000).
    assert_eq!(a["changed_outcome"], 5);
    assert_eq!(a["changed_track"], 10);
    assert_eq!(a["beyond"], true);
    assert!(
        f.iter().any(|x| x.starts_with("associations: 15 of 398")),
        "{f:?}"
    );
    // Markdown names the same findings.
    let o = diff(&fixture("run_basic"), &fixture("run_changed"), &[]);
    assert_eq!(o.status.code(), Some(1));
    let md = String::from_utf8_lossy(&o.stdout);
    assert!(
        md.contains("weak link R3-R4 vanished") && md.contains("Associations: 398 common plots"),
        "{md}"
    );
}

fn fails(o: &Output, what: &str) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{what}: stderr {err}");
    assert!(err.contains(what), "stderr does not mention {what}: {err}");
}

#[test]
fn bad_inputs_exit_2() {
    let tmp = tempfile::tempdir().unwrap();
    let r = make_report(tmp.path(), "run_basic");
    let missing = tmp.path().join("missing.json");
    fails(&diff(&r, &missing, &[]), "missing.json");
    let corrupt = tmp.path().join("corrupt.json");
    std::fs::write(&corrupt, "{\"format\": \"radalign.report/1\", \"tool\": ").unwrap();
    fails(&diff(&corrupt, &r, &[]), "corrupt.json");
    let newer = edited(&r, &tmp.path().join("newer.json"), |v| {
        v["format"] = "radalign.report/2".into()
    });
    fails(&diff(&r, &newer, &[]), "radalign.report/2");
    let other = edited(&r, &tmp.path().join("other.json"), |v| {
        v["format"] = "radalign.bias/1".into()
    });
    fails(&diff(&r, &other, &[]), "other.json");
    let nan_free = edited(&r, &tmp.path().join("unsorted.json"), |v| {
        v["sensors"].as_array_mut().unwrap().swap(0, 1);
    });
    fails(&diff(&r, &nan_free, &[]), "sorted");
    let bad_id = edited(&r, &tmp.path().join("bad_id.json"), |v| {
        v["sensors"][0]["id"] = "R1 <b>".into();
    });
    fails(&diff(&r, &bad_id, &[]), "sensor id");
    // A folder that is neither a run nor a report folder.
    let empty = tmp.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    fails(&diff(&r, &empty, &[]), "neither run.json");
    // Two run folders, one without associations.parquet.
    let run = tmp.path().join("run");
    std::fs::create_dir(&run).unwrap();
    for f in [
        "run.json",
        "bias.json",
        "bias_history.parquet",
        "residual_cells.parquet",
    ] {
        std::fs::copy(fixture("run_basic").join(f), run.join(f)).unwrap();
    }
    fails(
        &diff(&fixture("run_basic"), &run, &[]),
        "associations.parquet",
    );
    // A corrupt run folder.
    std::fs::write(run.join("bias.json"), "[]").unwrap();
    fails(&diff(&fixture("run_basic"), &run, &[]), "bias.json");
    // Bad tolerances: unknown field, negative value, unreadable.
    let tol = tmp.path().join("tol.json");
    std::fs::write(&tol, r#"{"range_offset": 5}"#).unwrap();
    fails(
        &diff(&r, &r, &["--tolerances", tol.to_str().unwrap()]),
        "range_offset",
    );
    std::fs::write(&tol, r#"{"time_offset_ms": -1}"#).unwrap();
    fails(
        &diff(&r, &r, &["--tolerances", tol.to_str().unwrap()]),
        "time_offset_ms",
    );
    fails(
        &diff(&r, &r, &["--tolerances", "/nonexistent/tol.json"]),
        "tol.json",
    );
}
