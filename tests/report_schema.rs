//! report.json and corrections.json written by `radalign report` on the
//! hand-made fixture validate against schemas/, and the report schema
//! requires every field CONTRACT.md section 4 names.

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn load(p: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(p).unwrap()).unwrap()
}

/// Runs `radalign report` on run_basic; returns (tempdir, report, corrections).
fn outputs() -> (tempfile::TempDir, Value, Value) {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let st = Command::new(env!("CARGO_BIN_EXE_radalign"))
        .args(["report", "--run"])
        .arg(root().join("tests/fixtures/run_basic"))
        .arg("--out")
        .arg(&out)
        .status()
        .unwrap();
    assert!(st.success());
    let r = load(&out.join("report.json"));
    let c = load(&out.join("corrections.json"));
    (tmp, r, c)
}

fn validator(name: &str) -> jsonschema::Validator {
    jsonschema::validator_for(&load(&root().join("schemas").join(name))).unwrap()
}

fn errors(v: &jsonschema::Validator, x: &Value) -> Vec<String> {
    v.iter_errors(x).map(|e| e.to_string()).collect()
}

#[test]
fn real_outputs_validate() {
    let (_t, r, c) = outputs();
    let rv = validator("report.schema.json");
    assert!(errors(&rv, &r).is_empty(), "{:?}", errors(&rv, &r));
    let cv = validator("corrections.schema.json");
    assert!(errors(&cv, &c).is_empty(), "{:?}", errors(&cv, &c));
    // The fixture exercises nulls: R5 has no estimate at all.
    assert!(r["sensors"][4]["range_offset_m"].is_null());
    assert_eq!(r["sensors"][4]["correctable"], false);
}

/// The fields CONTRACT.md section 4 lists, by object path.
const CONTRACT: [(&str, &[&str]); 7] = [
    (
        "",
        &[
            "format", "tool", "input", "sensors", "groups", "pairs", "tracking",
        ],
    ),
    ("/tool", &["name", "version"]),
    ("/input", &["messages", "plots", "quarantined"]),
    (
        "/sensors/0",
        &[
            "id",
            "plots",
            "associated_plots",
            "range_offset_m",
            "range_offset_sigma_m",
            "range_gain_ppm",
            "range_gain_sigma_ppm",
            "azimuth_bias_deg",
            "azimuth_bias_sigma_deg",
            "time_offset_ms",
            "time_offset_sigma_ms",
            "group",
            "correctable",
        ],
    ),
    (
        "/groups/0",
        &[
            "id",
            "sensors",
            "algebraic_connectivity",
            "loosely_coupled",
            "weak_links",
        ],
    ),
    (
        "/pairs/0",
        &["a", "b", "weight", "common_tracks", "time_difference_ms"],
    ),
    (
        "/tracking",
        &["plots", "tracks", "confirmed_tracks", "associated_fraction"],
    ),
];

#[test]
fn schema_requires_every_contract_field() {
    let (_t, r, _) = outputs();
    let v = validator("report.schema.json");
    for (path, fields) in CONTRACT {
        for f in fields {
            let mut x = r.clone();
            let obj = x.pointer_mut(path).unwrap().as_object_mut().unwrap();
            assert!(obj.remove(*f).is_some(), "fixture lacks {path}/{f}");
            assert!(
                !v.is_valid(&x),
                "schema accepts a report without {path}/{f}"
            );
        }
    }
}

#[test]
fn schema_rejects_contract_violations() {
    let (_t, r, _) = outputs();
    let v = validator("report.schema.json");
    type Edit = fn(&mut Value);
    let cases: [(&str, Edit); 7] = [
        ("newer format", |x| x["format"] = "radalign.report/2".into()),
        ("string estimate", |x| {
            x["sensors"][0]["range_offset_m"] = "85.3".into()
        }),
        ("made-up correctable", |x| {
            x["sensors"][4]["correctable"] = true.into()
        }),
        ("negative sigma", |x| {
            x["sensors"][0]["range_offset_sigma_m"] = (-1.0).into()
        }),
        ("bad id", |x| x["sensors"][0]["id"] = "R 1".into()),
        ("fraction > 1", |x| {
            x["tracking"]["associated_fraction"] = 1.5.into()
        }),
        ("weak link of three", |x| {
            x["groups"][1]["weak_links"][0] = serde_json::json!(["R3", "R4", "R5"])
        }),
    ];
    assert!(v.is_valid(&r));
    for (what, edit) in cases {
        let mut x = r.clone();
        edit(&mut x);
        assert!(!v.is_valid(&x), "schema accepts {what}");
    }
}

#[test]
fn corrections_schema_requires_its_fields() {
    let (_t, _, c) = outputs();
    let v = validator("corrections.schema.json");
    let top = c.as_object().unwrap().keys().cloned().collect::<Vec<_>>();
    for f in &top {
        let mut x = c.clone();
        x.as_object_mut().unwrap().remove(f);
        assert!(!v.is_valid(&x), "accepts corrections without {f}");
    }
    let fields = c["sensors"][0]
        .as_object()
        .unwrap()
        .keys()
        .cloned()
        .collect::<Vec<_>>();
    assert_eq!(fields.len(), 26);
    for f in &fields {
        let mut x = c.clone();
        x["sensors"][0].as_object_mut().unwrap().remove(f);
        assert!(!v.is_valid(&x), "accepts a sensor without {f}");
    }
    // recommended with nothing to apply is a contradiction, and so is an
    // action outside the rule's vocabulary
    let mut x = c.clone();
    x["sensors"][4]["recommended"] = true.into();
    assert!(!v.is_valid(&x));
    let mut x = c.clone();
    x["sensors"][0]["range_offset_action"] = "maybe".into();
    assert!(!v.is_valid(&x));
}
