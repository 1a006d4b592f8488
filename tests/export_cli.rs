//! `radalign export` on a real run: a short simulated night (3 radars,
//! 4 minutes) audited by the binary, exported as MCAP and GeoJSON, read
//! back with the `mcap` crate and serde_json and compared with
//! tracks.parquet read directly; the same files checked by independent
//! readers (PyPI `mcap`, `jsonschema`, `geojson`) through
//! tests/python/check_export.py unless RADALIGN_SKIP_PYTHON=1; bad input
//! gives exit status 2 with a message naming the path.

use std::collections::{BTreeMap, BTreeSet};
use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use arrow_array::cast::AsArray;
use arrow_array::types::UInt64Type;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use serde_json::Value;

mod common;
use common::{bin, python_check, root, run};

const SCENARIO: &str = "track_ssr.json";
const DURATION_S: &str = "240";
/// The scenario's start and the simulated span, for the time checks.
const START: &str = "2026-03-02T10:00:00Z";
const SITES: [&str; 3] = ["S1", "S2", "S3"];

/// Simulates and audits the short night into `dir`; returns the run folder.
fn night(dir: &Path) -> PathBuf {
    let scenario = root().join("samples/scenarios").join(SCENARIO);
    let sim = dir.join("sim");
    run(&[
        "simulate",
        "--scenario",
        scenario.to_str().unwrap(),
        "--out",
        sim.to_str().unwrap(),
        "--duration-s",
        DURATION_S,
    ]);
    let audit = dir.join("audit");
    run(&[
        "audit",
        sim.join("recording.mcap").to_str().unwrap(),
        "--out",
        audit.to_str().unwrap(),
    ]);
    audit.join("run")
}

fn export(run_dir: &Path, format: &str, out: &Path) -> Output {
    Command::new(bin())
        .arg("export")
        .arg("--run")
        .arg(run_dir)
        .arg("--format")
        .arg(format)
        .arg("--out")
        .arg(out)
        .output()
        .expect("run radalign")
}

fn export_ok(run_dir: &Path, format: &str, out: &Path) {
    let o = export(run_dir, format, out);
    assert!(
        o.status.success(),
        "export {format} failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// Confirmed updates per track id, read from tracks.parquet with the
/// parquet crate (not radalign's readers).
fn confirmed_updates(run_dir: &Path) -> BTreeMap<u64, u64> {
    let f = File::open(run_dir.join("tracks.parquet")).unwrap();
    let reader = ParquetRecordBatchReaderBuilder::try_new(f)
        .unwrap()
        .build()
        .unwrap();
    let mut counts = BTreeMap::new();
    for batch in reader {
        let batch = batch.unwrap();
        let confirmed = batch.column_by_name("confirmed").unwrap().as_boolean();
        let ids = batch
            .column_by_name("track_id")
            .unwrap()
            .as_primitive::<UInt64Type>();
        for r in 0..batch.num_rows() {
            if confirmed.value(r) {
                *counts.entry(ids.value(r)).or_insert(0) += 1;
            }
        }
    }
    counts
}

fn start_ns() -> i64 {
    radalign::util::parse_utc_ns(START).unwrap()
}

/// Twice the signed area of a ring (shoelace): positive counter-clockwise.
fn signed_area2(ring: &[Value]) -> f64 {
    let p: Vec<(f64, f64)> = ring
        .iter()
        .map(|q| (q[0].as_f64().unwrap(), q[1].as_f64().unwrap()))
        .collect();
    p.windows(2)
        .map(|w| w[0].0 * w[1].1 - w[1].0 * w[0].1)
        .sum()
}

fn features<'a>(collection: &'a Value, layer: &str) -> Vec<&'a Value> {
    assert_eq!(collection["type"], "FeatureCollection");
    collection["features"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|f| f["properties"]["layer"] == layer)
        .collect()
}

/// A position: [lon, lat] in the scenario's area, at most 7 decimals.
fn check_position(p: &Value) {
    let q = p.as_array().unwrap();
    assert_eq!(q.len(), 2, "{p}");
    let (lon, lat) = (q[0].as_f64().unwrap(), q[1].as_f64().unwrap());
    assert!(
        (5.0..15.0).contains(&lon) && (46.0..54.0).contains(&lat),
        "{p}"
    );
    for x in [lon, lat] {
        let scaled = x * 1e7;
        assert!(
            (scaled - scaled.round()).abs() < 1e-6,
            "{x} has over 7 decimals"
        );
    }
}

fn check_ring(ring: &[Value]) {
    assert!(ring.len() >= 4);
    assert_eq!(ring.first(), ring.last(), "ring not closed");
    assert!(signed_area2(ring) > 0.0, "ring not counter-clockwise");
    ring.iter().for_each(check_position);
}

fn check_sites_and_coverage(c: &Value) {
    let sites = features(c, "site");
    let ids: Vec<&str> = sites
        .iter()
        .map(|f| f["properties"]["id"].as_str().unwrap())
        .collect();
    assert_eq!(ids, SITES);
    for s in &sites {
        assert_eq!(s["geometry"]["type"], "Point");
        check_position(&s["geometry"]["coordinates"]);
        assert!(s["properties"]["max_range_m"].as_f64().unwrap() > 0.0);
        assert!(s["properties"]["group"].is_string(), "{s}");
    }
    let coverage = features(c, "coverage");
    assert_eq!(coverage.len(), SITES.len());
    for f in coverage {
        assert_eq!(f["geometry"]["type"], "Polygon");
        let rings = f["geometry"]["coordinates"].as_array().unwrap();
        assert_eq!(rings.len(), 1);
        check_ring(rings[0].as_array().unwrap());
    }
}

/// Track paths: one per confirmed track, the updates add up, thinned.
fn check_paths(c: &Value, confirmed: &BTreeMap<u64, u64>) {
    let tracks = features(c, "track");
    let mut seen = BTreeMap::new();
    let mut points = 0;
    for f in &tracks {
        let p = &f["properties"];
        seen.insert(
            p["track_id"].as_u64().unwrap(),
            p["updates"].as_u64().unwrap(),
        );
        let (t0, t1) = (
            radalign::util::parse_utc_ns(p["first_time"].as_str().unwrap()).unwrap(),
            radalign::util::parse_utc_ns(p["last_time"].as_str().unwrap()).unwrap(),
        );
        assert!(start_ns() <= t0 && t0 <= t1 && t1 <= start_ns() + 241_000_000_000);
        if let Some(code) = p["mode3a"].as_str() {
            assert!(code.len() == 4 && code.bytes().all(|b| (b'0'..=b'7').contains(&b)));
        }
        if let Some(a) = p["mode_s"].as_str() {
            assert!(
                a.len() == 6
                    && a.bytes()
                        .all(|b| b.is_ascii_digit() || (b'A'..=b'F').contains(&b))
            );
        }
        let g = &f["geometry"];
        let coords: Vec<Value> = match g["type"].as_str().unwrap() {
            "LineString" => g["coordinates"].as_array().unwrap().clone(),
            "Point" => vec![g["coordinates"].clone()],
            other => panic!("track geometry {other}"),
        };
        if g["type"] == "LineString" {
            assert!(coords.len() >= 2);
        }
        coords.iter().for_each(check_position);
        points += coords.len() as u64;
    }
    assert_eq!(&seen, confirmed);
    let updates: u64 = confirmed.values().sum();
    // Scans of 4.8-8 s thinned to 10 s: well under one point per update.
    assert!(
        points * 10 < updates * 8,
        "{points} points of {updates} updates"
    );
    // Every track has a code in this all-transponder scenario.
    assert!(tracks.iter().all(|f| f["properties"]["mode3a"].is_string()));
}

#[test]
fn geojson_holds_sites_coverage_and_every_confirmed_track() {
    let tmp = tempfile::tempdir().unwrap();
    let run_dir = night(tmp.path());
    let out = tmp.path().join("night.geojson");
    export_ok(&run_dir, "geojson", &out);
    let c: Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    check_sites_and_coverage(&c);
    let confirmed = confirmed_updates(&run_dir);
    assert!(
        confirmed.len() > 20,
        "too few tracks to test: {}",
        confirmed.len()
    );
    check_paths(&c, &confirmed);
    // Deterministic: a second export is the same bytes.
    let again = tmp.path().join("again.geojson");
    export_ok(&run_dir, "geojson", &again);
    assert_eq!(std::fs::read(&out).unwrap(), std::fs::read(&again).unwrap());
}

struct Mcap {
    /// topic -> (schema name, schema encoding, message encoding, schema)
    channels: BTreeMap<String, (String, String, String, Vec<u8>)>,
    /// (topic, log time, message)
    messages: Vec<(String, u64, Value)>,
}

fn read_mcap(path: &Path) -> Mcap {
    let bytes = std::fs::read(path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
    let channels = summary
        .channels
        .values()
        .map(|c| {
            let s = c.schema.as_ref().expect("a schema");
            (
                c.topic.clone(),
                (
                    s.name.clone(),
                    s.encoding.clone(),
                    c.message_encoding.clone(),
                    s.data.to_vec(),
                ),
            )
        })
        .collect();
    let messages = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            let v: Value = serde_json::from_slice(&m.data).expect("JSON message");
            (m.channel.topic.clone(), m.log_time, v)
        })
        .collect();
    Mcap { channels, messages }
}

fn check_channels(m: &Mcap) {
    let got: Vec<(&str, &str, &str, &str)> = m
        .channels
        .iter()
        .map(|(t, (n, se, me, _))| (t.as_str(), n.as_str(), se.as_str(), me.as_str()))
        .collect();
    assert_eq!(
        got,
        [
            ("/coverage", "foxglove.GeoJSON", "jsonschema", "json"),
            ("/sites", "foxglove.GeoJSON", "jsonschema", "json"),
            ("/track_paths", "foxglove.GeoJSON", "jsonschema", "json"),
            ("/tracks", "foxglove.LocationFix", "jsonschema", "json"),
        ]
    );
}

/// Every message against its channel's schema.
fn check_schemas(m: &Mcap) {
    let validators: BTreeMap<&str, jsonschema::Validator> = m
        .channels
        .iter()
        .map(|(t, c)| {
            let schema: Value = serde_json::from_slice(&c.3).unwrap();
            (t.as_str(), jsonschema::validator_for(&schema).unwrap())
        })
        .collect();
    for (topic, _, v) in &m.messages {
        let errors: Vec<String> = validators[topic.as_str()]
            .iter_errors(v)
            .map(|e| e.to_string())
            .collect();
        assert!(errors.is_empty(), "{topic}: {errors:?}");
    }
}

fn check_fix(log_time: u64, v: &Value, confirmed: &BTreeMap<u64, u64>) -> u64 {
    let t = &v["timestamp"];
    let ns = t["sec"].as_u64().unwrap() * 1_000_000_000 + t["nsec"].as_u64().unwrap();
    assert_eq!(ns, log_time);
    let id: u64 = v["frame_id"]
        .as_str()
        .unwrap()
        .strip_prefix("track ")
        .unwrap()
        .parse()
        .unwrap();
    assert!(confirmed.contains_key(&id));
    let (lat, lon) = (
        v["latitude"].as_f64().unwrap(),
        v["longitude"].as_f64().unwrap(),
    );
    assert!((46.0..54.0).contains(&lat) && (5.0..15.0).contains(&lon));
    assert!(v["altitude"].as_f64().unwrap().is_finite());
    let c: Vec<f64> = serde_json::from_value(v["position_covariance"].clone()).unwrap();
    assert_eq!(c.len(), 9);
    // Symmetric, horizontal block positive definite, no cross terms with up.
    assert_eq!((c[1], c[2], c[5]), (c[3], c[6], c[7]));
    assert_eq!((c[2], c[5]), (0.0, 0.0));
    assert!(c[0] > 0.0 && c[4] > 0.0 && c[0] * c[4] > c[1] * c[1]);
    // A track's position is known to well under 1 km; up is unknown.
    assert!(c[0] < 1e6 && c[4] < 1e6 && c[8] >= 1e8, "{c:?}");
    assert_eq!(v["position_covariance_type"], 3);
    id
}

fn check_geojson_topics(m: &Mcap, confirmed: &BTreeMap<u64, u64>) {
    let first = m.messages[0].1;
    let mut by_topic: BTreeMap<&str, Vec<Value>> = BTreeMap::new();
    for (topic, t, v) in &m.messages {
        if topic != "/tracks" {
            assert_eq!(*t, first, "{topic} is published at the start");
            let inner: Value = serde_json::from_str(v["geojson"].as_str().unwrap()).unwrap();
            by_topic.entry(topic).or_default().push(inner);
        }
    }
    assert!(by_topic.values().all(|v| v.len() == 1), "one message each");
    assert_eq!(features(&by_topic["/sites"][0], "site").len(), SITES.len());
    assert_eq!(
        features(&by_topic["/coverage"][0], "coverage").len(),
        SITES.len()
    );
    check_paths(&by_topic["/track_paths"][0], confirmed);
}

#[test]
fn mcap_has_foxglove_channels_and_every_confirmed_update() {
    let tmp = tempfile::tempdir().unwrap();
    let run_dir = night(tmp.path());
    let out = tmp.path().join("night.mcap");
    export_ok(&run_dir, "mcap", &out);
    let m = read_mcap(&out);
    check_channels(&m);
    check_schemas(&m);
    let confirmed = confirmed_updates(&run_dir);
    let times: Vec<u64> = m.messages.iter().map(|x| x.1).collect();
    assert!(times.windows(2).all(|w| w[0] <= w[1]), "log times go back");
    assert!(times[0] as i64 >= start_ns());
    let mut per_track: BTreeMap<u64, u64> = BTreeMap::new();
    for (topic, t, v) in &m.messages {
        if topic == "/tracks" {
            *per_track.entry(check_fix(*t, v, &confirmed)).or_insert(0) += 1;
        }
    }
    assert_eq!(per_track, confirmed, "one LocationFix per confirmed update");
    check_geojson_topics(&m, &confirmed);
    // Deterministic bytes.
    let again = tmp.path().join("again.mcap");
    export_ok(&run_dir, "mcap", &again);
    assert_eq!(std::fs::read(&out).unwrap(), std::fs::read(&again).unwrap());
}

/// The entries of a folder, as names.
fn entries(dir: &Path) -> BTreeSet<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect()
}

fn assert_fails_naming(o: &Output, what: &str) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains(what), "{what} not in: {err}");
}

#[test]
fn bad_input_is_an_error_naming_the_path() {
    let tmp = tempfile::tempdir().unwrap();
    let missing = tmp.path().join("no_such_run");
    let out = tmp.path().join("x.mcap");
    let o = export(&missing, "mcap", &out);
    assert_fails_naming(&o, &missing.display().to_string());
    assert!(!out.exists());

    let run_dir = night(&tmp.path().join("n"));
    let before = entries(&run_dir);
    // Into the run folder: refused, nothing written there.
    let o = export(&run_dir, "geojson", &run_dir.join("x.geojson"));
    assert_fails_naming(&o, "inside the run folder");
    assert_eq!(entries(&run_dir), before);

    // A corrupt tracks.parquet: the file is named, no output or temp left.
    std::fs::write(run_dir.join("tracks.parquet"), b"PAR1 garbage").unwrap();
    let outs = tmp.path().join("outs");
    std::fs::create_dir(&outs).unwrap();
    for format in ["mcap", "geojson"] {
        let o = export(&run_dir, format, &outs.join("x"));
        assert_fails_naming(&o, "tracks.parquet");
    }
    assert!(entries(&outs).is_empty(), "{:?}", entries(&outs));

    // An unknown format is a usage error.
    let o = export(&run_dir, "kml", &out);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn independent_python_readers_accept_both_files() {
    if std::env::var("RADALIGN_SKIP_PYTHON").as_deref() == Ok("1") {
        eprintln!("RADALIGN_SKIP_PYTHON=1: skipped");
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let run_dir = night(tmp.path());
    let (mcap, geojson) = (tmp.path().join("n.mcap"), tmp.path().join("n.geojson"));
    export_ok(&run_dir, "mcap", &mcap);
    export_ok(&run_dir, "geojson", &geojson);
    let confirmed: u64 = confirmed_updates(&run_dir).values().sum();
    let confirmed = confirmed.to_string();
    python_check(
        "check_export.py",
        &[mcap.as_os_str(), geojson.as_os_str(), confirmed.as_ref()],
        "install the PyPI packages mcap, jsonschema and geojson (.ci/run pins them)",
    );
}
