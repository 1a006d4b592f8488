//! `radalign trend` on four nights made from the run_basic fixture's
//! report: a +60 m range offset step flagged, a change inside its sigmas
//! not, the outputs read back (Parquet rows and types, self-contained
//! HTML), byte determinism, a folder of nightly folders giving the same
//! bytes, and bad input giving exit status 2 with the file named.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use arrow_array::{Array, BooleanArray, Float64Array, RecordBatch, StringArray};
use arrow_schema::{DataType, TimeUnit};
use serde_json::Value;

const DAY_NS: i64 = 86_400_000_000_000;
const NIGHTS: usize = 4;
const SENSORS: usize = 5;
const OUTPUTS: [&str; 3] = ["trend.parquet", "trend.html", "trend.md"];

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

/// report.json of the run_basic fixture, written under `dir`.
fn make_report(dir: &Path) -> PathBuf {
    let out = dir.join("base");
    let o = Command::new(env!("CARGO_BIN_EXE_radalign"))
        .arg("report")
        .arg("--run")
        .arg(fixture("run_basic"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    out.join("report.json")
}

fn edited(src: &Path, dst: &Path, f: impl FnOnce(&mut Value)) {
    let mut v: Value = serde_json::from_slice(&std::fs::read(src).unwrap()).unwrap();
    f(&mut v);
    std::fs::create_dir_all(dst.parent().unwrap()).unwrap();
    std::fs::write(dst, serde_json::to_vec_pretty(&v).unwrap()).unwrap();
}

fn add(v: &mut Value, x: f64) {
    *v = (v.as_f64().unwrap() + x).into();
}

/// `tmp/nights/n1..n4/report.json` on successive days, and a `logs`
/// folder without a report. R1 (small sigmas) steps +60 m on night 3; R2
/// moves +30 m on night 3, beyond the 5 m tolerance but inside its 43 m
/// sigmas.
fn make_nights(tmp: &Path) -> PathBuf {
    let base = make_report(tmp);
    let dir = tmp.join("nights");
    for d in 0..NIGHTS {
        edited(
            &base,
            &dir.join(format!("n{}", d + 1)).join("report.json"),
            |v| {
                for t in v["time_range_ns"].as_array_mut().unwrap() {
                    *t = (t.as_i64().unwrap() + d as i64 * DAY_NS).into();
                }
                let step = if d >= 2 { 1.0 } else { 0.0 };
                let r1 = &mut v["sensors"][0];
                r1["range_offset_sigma_m"] = 0.5.into();
                add(&mut r1["range_offset_m"], 60.0 * step);
                let r2 = &mut v["sensors"][1];
                r2["range_offset_sigma_m"] = 43.0.into();
                add(&mut r2["range_offset_m"], 30.0 * step);
            },
        );
    }
    std::fs::create_dir_all(dir.join("logs")).unwrap();
    dir
}

fn trend(cwd: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_radalign"))
        .current_dir(cwd)
        .arg("trend")
        .args(args)
        .output()
        .unwrap()
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn read_parquet(path: &Path) -> RecordBatch {
    let file = std::fs::File::open(path).unwrap();
    let reader = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(file)
        .unwrap()
        .build()
        .unwrap();
    let mut batches: Vec<RecordBatch> = reader.map(|b| b.unwrap()).collect();
    assert_eq!(batches.len(), 1, "a file this small is one batch");
    batches.pop().unwrap()
}

fn strings<'a>(b: &'a RecordBatch, name: &str) -> &'a StringArray {
    b.column_by_name(name)
        .unwrap()
        .as_any()
        .downcast_ref::<StringArray>()
        .unwrap()
}

#[test]
fn flags_a_step_and_writes_the_outputs() {
    let tmp = tempfile::tempdir().unwrap();
    let nights = make_nights(tmp.path());
    // Given out of order: nights are placed by their data start.
    let o = trend(&nights, &["n3", "n1", "n4", "n2", "--out", "../out"]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let lines: Vec<String> = stdout(&o).lines().map(String::from).collect();
    assert_eq!(lines.len(), 1, "{lines:?}");
    assert!(
        lines[0]
            .starts_with("R1 range_offset_m: 2026-12-06 (n2) -> 2026-12-07 (n3): change +60.00 m"),
        "{}",
        lines[0]
    );
    let out = tmp.path().join("out");

    let b = read_parquet(&out.join("trend.parquet"));
    assert_eq!(b.num_rows(), SENSORS * 4 * NIGHTS);
    for name in ["night_start", "night_end"] {
        assert_eq!(
            b.schema().field_with_name(name).unwrap().data_type(),
            &DataType::Timestamp(TimeUnit::Nanosecond, Some("UTC".into()))
        );
    }
    let flagged = b.column_by_name("flagged").unwrap();
    let flagged = flagged.as_any().downcast_ref::<BooleanArray>().unwrap();
    assert_eq!(flagged.true_count(), 1);
    let row = (0..b.num_rows()).find(|&r| flagged.value(r)).unwrap();
    assert_eq!(strings(&b, "sensor").value(row), "R1");
    assert_eq!(strings(&b, "parameter").value(row), "range_offset_m");
    assert_eq!(strings(&b, "source").value(row), "n3");
    let change = b.column_by_name("change").unwrap();
    let change = change.as_any().downcast_ref::<Float64Array>().unwrap();
    assert!((change.value(row) - 60.0).abs() < 1e-9);
    // R2's 30 m is there, not flagged; R5 has no range offset at all.
    let r2 = (0..b.num_rows())
        .find(|&r| strings(&b, "sensor").value(r) == "R2" && strings(&b, "source").value(r) == "n3")
        .unwrap();
    assert!((change.value(r2) - 30.0).abs() < 1e-9 && !flagged.value(r2));
    let value = b.column_by_name("value").unwrap();
    let r5 = (0..b.num_rows())
        .find(|&r| strings(&b, "sensor").value(r) == "R5")
        .unwrap();
    assert!(value.is_null(r5));

    let html = std::fs::read_to_string(out.join("trend.html")).unwrap();
    for bad in ["<script", "href=", "src="] {
        assert!(!html.contains(bad), "html holds {bad}");
    }
    assert_eq!(html.matches("<svg").count(), SENSORS * 4);
    assert!(html.contains("4 nights (2026-12-05 to 2026-12-08), 5 sensors, 1 flagged change."));
    let md = std::fs::read_to_string(out.join("trend.md")).unwrap();
    assert!(
        md.contains("| R1 | range_offset_m | 2026-12-06 (n2) | 2026-12-07 (n3) | +60.00 m |"),
        "{md}"
    );
    assert!(!md.contains("| R2 |"), "{md}");
}

#[test]
fn output_is_deterministic_and_a_folder_of_nights_is_the_same() {
    let tmp = tempfile::tempdir().unwrap();
    let nights = make_nights(tmp.path());
    let o = trend(&nights, &["n1", "n2", "n3", "n4", "--out", "../a"]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let o2 = trend(&nights, &["n4", "n2", "n3", "n1", "--out", "../b"]);
    assert_eq!(stdout(&o2), stdout(&o));
    // The folder of nightly folders: sources are the subfolder names, the
    // report-less `logs` folder is skipped.
    let o3 = trend(tmp.path(), &["nights", "--out", "c"]);
    assert_eq!(o3.status.code(), Some(1), "{}", stderr(&o3));
    assert_eq!(stdout(&o3), stdout(&o));
    for f in OUTPUTS {
        let a = std::fs::read(tmp.path().join("a").join(f)).unwrap();
        assert_eq!(
            a,
            std::fs::read(tmp.path().join("b").join(f)).unwrap(),
            "{f}"
        );
        assert_eq!(
            a,
            std::fs::read(tmp.path().join("c").join(f)).unwrap(),
            "{f}"
        );
        let text = String::from_utf8_lossy(&a);
        assert!(
            !text.contains(&*tmp.path().to_string_lossy()),
            "{f} holds a path"
        );
    }
    let left: Vec<_> = std::fs::read_dir(tmp.path().join("a"))
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(left.len(), OUTPUTS.len(), "no temp files left: {left:?}");
}

#[test]
fn nothing_flagged_exits_zero() {
    let tmp = tempfile::tempdir().unwrap();
    let nights = make_nights(tmp.path());
    let o = trend(&nights, &["n1", "n2", "--out", "../out"]);
    assert_eq!(o.status.code(), Some(0), "{}", stdout(&o));
    assert_eq!(stdout(&o), "");
    // One night alone is a trend without changes.
    let o = trend(&nights, &["n3/report.json", "--out", "../one"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    // A wider tolerance keeps the step within.
    std::fs::write(nights.join("tol.json"), r#"{"range_offset_m": 100}"#).unwrap();
    let o = trend(
        &nights,
        &[
            "n1",
            "n2",
            "n3",
            "--tolerances",
            "tol.json",
            "--out",
            "../wide",
        ],
    );
    assert_eq!(o.status.code(), Some(0), "{}", stdout(&o));
}

#[test]
fn time_offsets_against_another_reference_are_not_compared() {
    let tmp = tempfile::tempdir().unwrap();
    let nights = make_nights(tmp.path());
    edited(
        &nights.join("n2/report.json"),
        &nights.join("n2/report.json"),
        |v| {
            v["time_reference"] = "R2".into();
            add(&mut v["sensors"][0]["time_offset_ms"], 500.0);
        },
    );
    let o = trend(&nights, &["n1", "n2", "n3", "--out", "../out"]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(!stdout(&o).contains("time_offset_ms"), "{}", stdout(&o));
    let md = std::fs::read_to_string(tmp.path().join("out/trend.md")).unwrap();
    assert!(
        md.contains("time offsets not compared from 2026-12-05 (n1) to 2026-12-06 (n2)"),
        "{md}"
    );
}

#[test]
fn bad_input_exits_two_naming_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let nights = make_nights(tmp.path());
    std::fs::write(nights.join("notes.txt"), "not a report").unwrap();
    edited(
        &nights.join("n1/report.json"),
        &nights.join("norange/report.json"),
        |v| {
            v.as_object_mut().unwrap().remove("time_range_ns");
        },
    );
    for (arg, why) in [
        ("notes.txt", "not valid JSON"),
        ("missing.json", ""),
        ("norange/report.json", "time_range_ns"),
        ("logs", "no report.json"),
    ] {
        let o = trend(&nights, &["n1", arg, "--out", "../out"]);
        assert_eq!(o.status.code(), Some(2), "{arg}: {}", stdout(&o));
        let e = stderr(&o);
        assert!(e.contains(arg) && e.contains(why), "{arg}: {e}");
        assert!(!e.contains("panicked"), "{e}");
    }
    assert!(!tmp.path().join("out").exists(), "nothing written on error");
    let o = trend(&nights, &["--out", "../out"]);
    assert_eq!(o.status.code(), Some(2), "no report given");
}
