//! `radalign report` on the hand-made run folders: the five outputs, byte
//! determinism, --sensors and --min-weight, and each bad input giving exit
//! status 2 with a message naming the file.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

fn copy_dir(src: &Path, dst: &Path) {
    std::fs::create_dir_all(dst).unwrap();
    for e in std::fs::read_dir(src).unwrap() {
        let e = e.unwrap();
        let to = dst.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &to);
        } else {
            std::fs::copy(e.path(), to).unwrap();
        }
    }
}

fn report(args: &[&std::ffi::OsStr]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_radalign"))
        .arg("report")
        .args(args)
        .output()
        .unwrap()
}

fn run_report(run: &Path, out: &Path, extra: &[&str]) -> Output {
    let mut a: Vec<&std::ffi::OsStr> = vec![
        "--run".as_ref(),
        run.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
    ];
    a.extend(extra.iter().map(|s| std::ffi::OsStr::new(*s)));
    report(&a)
}

const OUTPUTS: [&str; 5] = [
    "report.json",
    "report.html",
    "report.md",
    "corrections.json",
    "corrections.csv",
];

#[test]
fn writes_all_outputs_deterministically() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    let o = run_report(&fixture("run_basic"), &a, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // Same run copied elsewhere, sensors given explicitly: same bytes.
    let copy = tmp.path().join("copy");
    copy_dir(&fixture("run_basic"), &copy);
    let sensors = copy.join("store/sensors.json");
    let o = run_report(&copy, &b, &["--sensors", sensors.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // A store folder works as --sensors too.
    let c = tmp.path().join("c");
    let store = copy.join("store");
    let o = run_report(&copy, &c, &["--sensors", store.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        std::fs::read(a.join("report.json")).unwrap(),
        std::fs::read(c.join("report.json")).unwrap()
    );
    for f in OUTPUTS {
        let x = std::fs::read(a.join(f)).unwrap();
        assert!(!x.is_empty(), "{f}");
        assert_eq!(x, std::fs::read(b.join(f)).unwrap(), "{f} differs");
    }
    // no temp files left behind
    let names: Vec<String> = std::fs::read_dir(&a)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    // the five files and outputs.json, which lists them
    assert_eq!(names.len(), 6, "{names:?}");
    assert!(names.contains(&"outputs.json".to_string()));
    let r: serde_json::Value =
        serde_json::from_slice(&std::fs::read(a.join("report.json")).unwrap()).unwrap();
    assert_eq!(r["format"], "radalign.report/1");
    assert_eq!(r["sensors"][2]["name"], "Lech <Sued> & \"Co\"");
    assert_eq!(r["pairs"][0]["a"], "R1");
    assert_eq!(r["groups"][1]["loosely_coupled"], true);
}

#[test]
fn min_weight_decides_recommendation() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let o = run_report(&fixture("run_basic"), &out, &["--min-weight", "200"]);
    assert!(o.status.success());
    let c: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("corrections.json")).unwrap()).unwrap();
    let rec: Vec<bool> = c["sensors"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["recommended"].as_bool().unwrap())
        .collect();
    assert_eq!(rec, [true, true, false, false, false]);
    assert_eq!(c["min_weight"], 200.0);
    let csv = std::fs::read_to_string(out.join("corrections.csv")).unwrap();
    assert!(csv.contains("R3,G1,true,false,weight 190.2 below min_weight 200"));
    assert!(csv
        .lines()
        .next()
        .unwrap()
        .starts_with("# radalign.corrections/1"));
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("**2 of 5 sensors**"), "{md}");
}

fn fails_naming(o: &Output, what: &str) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "stderr: {err}");
    assert!(err.contains(what), "stderr does not name {what}: {err}");
}

#[test]
fn bad_inputs_exit_2_naming_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    // missing run folder
    fails_naming(
        &run_report(&tmp.path().join("nope"), &out, &[]),
        "nope/run.json",
    );
    // run.json without a store path and no --sensors
    let run = tmp.path().join("nostore");
    copy_dir(&fixture("run_basic"), &run);
    let p = run.join("run.json");
    let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(&p).unwrap()).unwrap();
    v.as_object_mut().unwrap().remove("store");
    std::fs::write(&p, serde_json::to_vec(&v).unwrap()).unwrap();
    fails_naming(&run_report(&run, &out, &[]), "--sensors");
    // corrupt sensors file
    let bad = tmp.path().join("sensors.json");
    std::fs::write(&bad, "[{\"id\": \"R1\"}]").unwrap();
    fails_naming(
        &run_report(&run, &out, &["--sensors", bad.to_str().unwrap()]),
        "sensors.json",
    );
    // corrupt bias.json
    let run2 = tmp.path().join("corrupt");
    copy_dir(&fixture("run_basic"), &run2);
    std::fs::write(run2.join("bias.json"), "{").unwrap();
    fails_naming(&run_report(&run2, &out, &[]), "bias.json");
    // truncated parquet
    let run3 = tmp.path().join("trunc");
    copy_dir(&fixture("run_basic"), &run3);
    let pq = run3.join("residual_cells.parquet");
    let bytes = std::fs::read(&pq).unwrap();
    std::fs::write(&pq, &bytes[..bytes.len() / 2]).unwrap();
    fails_naming(&run_report(&run3, &out, &[]), "residual_cells.parquet");
    assert!(
        !out.join("report.json").exists(),
        "no partial output on error"
    );
    // newer run format
    let run4 = tmp.path().join("newer");
    copy_dir(&fixture("run_basic"), &run4);
    let p = run4.join("run.json");
    let s = std::fs::read_to_string(&p)
        .unwrap()
        .replace("radalign.run/1", "radalign.run/3");
    std::fs::write(&p, s).unwrap();
    fails_naming(&run_report(&run4, &out, &[]), "radalign.run/3");
    // a negative weight threshold
    fails_naming(
        &run_report(&fixture("run_basic"), &out, &["--min-weight=-1"]),
        "min_weight",
    );
}

/// `--json`: the summary on stdout agrees with the files; `--quiet`: no
/// summary line on stderr.
#[test]
fn json_summary_and_quiet() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("j");
    let o = run_report(&fixture("run_basic"), &out, &["--json", "--quiet"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        o.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let corr: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("corrections.json")).unwrap()).unwrap();
    let sensors = corr["sensors"].as_array().unwrap();
    assert_eq!(s["sensors"], sensors.len());
    let applied: u64 = sensors
        .iter()
        .map(|c| c["apply_count"].as_u64().unwrap())
        .sum();
    assert_eq!(s["parameters_to_apply"], applied);
    assert_eq!(s["files"].as_array().unwrap().len(), 6);
}
