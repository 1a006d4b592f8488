//! The simulator's output as files: the committed sample is exactly what
//! `simulate` makes of its scenario, the same seed gives the same bytes,
//! every message validates against the JSON Schemas in schemas/, and the
//! recording is in reception order.

mod sim_common;

use std::collections::BTreeMap;
use std::path::Path;

use serde_json::{json, Value};
use sim_common::*;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

const SMALL: &str = r#"{
  "format": "radalign.scenario/1", "seed": 5, "start_time": "2026-01-15T08:00:00Z", "duration_s": 150,
  "sensors": [
    {"id": "B1", "lat_deg": 50.0, "lon_deg": 8.5, "alt_m": 320, "kind": "mssr",
     "sigma_range_m": 40, "sigma_azimuth_deg": 0.06, "scan_period_s": 4.8, "max_range_m": 250000,
     "range_offset_m": 120, "time_offset_ms": 450, "latency_ms": 100},
    {"id": "P2", "lat_deg": 50.5, "lon_deg": 9.5, "alt_m": 100, "kind": "cmb", "clutter_per_scan": 20,
     "dimension": 3, "sigma_range_m": 60, "sigma_azimuth_deg": 0.08, "scan_period_s": 4.0,
     "max_range_m": 200000, "messages": "plot", "time_offset_ms": -450, "latency_ms": 900},
    {"id": "S3", "lat_deg": 49.8, "lon_deg": 9.0, "alt_m": 100, "kind": "psr", "clutter_per_scan": 10,
     "sigma_range_m": 60, "sigma_azimuth_deg": 0.08, "scan_period_s": 6.0,
     "max_range_m": 150000, "sectors": 16}
  ],
  "traffic": {"aircraft": 40, "area": {"center_lat_deg": 50.2, "center_lon_deg": 9.0, "width_km": 400, "height_km": 300}}
}"#;

fn read(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

const FILES: [&str; 3] = ["recording.mcap", "truth.json", "truth_tracks.parquet"];

#[test]
fn committed_sample_is_reproduced_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let scenario =
        std::fs::read_to_string(format!("{ROOT}/samples/scenarios/sample.json")).unwrap();
    let out = simulate(&scenario, dir.path(), &[]);
    for f in FILES {
        let committed = read(&Path::new(ROOT).join("samples/sample").join(f));
        let fresh = read(&out.join(f));
        assert!(
            committed == fresh,
            "samples/sample/{f} differs from what simulate produces now"
        );
    }
    let size = std::fs::metadata(out.join("recording.mcap")).unwrap().len();
    assert!(size <= 5 << 20, "sample recording is {size} bytes");
    // The sample's promises: 5-6 radars incl. psr and mssr/cmb, biases of
    // every kind non-zero, one radar overlapping weakly.
    let truth = read_json(&out.join("truth.json"));
    let sensors = truth["sensors"].as_array().unwrap();
    assert!((5..=6).contains(&sensors.len()));
    let kinds: Vec<&str> = sensors
        .iter()
        .map(|s| s["kind"].as_str().unwrap())
        .collect();
    assert!(kinds.contains(&"psr") && (kinds.contains(&"mssr") || kinds.contains(&"cmb")));
    for s in sensors {
        for k in [
            "range_offset_m",
            "range_gain_ppm",
            "azimuth_bias_deg",
            "time_offset_ms",
        ] {
            assert!(s[k].as_f64().unwrap() != 0.0, "{} has no {k}", s["id"]);
        }
    }
    // Overlap: the share of a sensor's Mode S plots whose aircraft another
    // sensor saw within 10 s. R6 must overlap, but only weakly.
    let plots = plots_of(&read_mcap(&out.join("recording.mcap")));
    let mut seen: BTreeMap<u32, Vec<(i64, String)>> = BTreeMap::new();
    for p in &plots {
        if let Some(a) = p.mode_s {
            seen.entry(a)
                .or_default()
                .push((p.time_ns, p.sensor.clone()));
        }
    }
    for v in seen.values_mut() {
        v.sort();
    }
    let mut share: BTreeMap<String, (usize, usize)> = BTreeMap::new();
    for v in seen.values() {
        for (t, s) in v {
            let lo = v.partition_point(|(x, _)| *x < t - 10_000_000_000);
            let hi = v.partition_point(|(x, _)| *x <= t + 10_000_000_000);
            let shared = v[lo..hi].iter().any(|(_, o)| o != s);
            let e = share.entry(s.clone()).or_default();
            e.0 += usize::from(shared);
            e.1 += 1;
        }
    }
    let frac = |id: &str| share[id].0 as f64 / share[id].1 as f64;
    eprintln!(
        "overlap shares: {:?}",
        share.keys().map(|k| (k, frac(k))).collect::<Vec<_>>()
    );
    assert!(
        frac("R6") > 0.01 && frac("R6") < 0.3,
        "R6 overlap share {}",
        frac("R6")
    );
    for id in ["R1", "R2", "R5"] {
        assert!(frac(id) > 2.0 * frac("R6"), "{id} overlaps less than R6");
    }
}

#[test]
fn same_seed_gives_identical_bytes() {
    let d1 = tempfile::tempdir().unwrap();
    let d2 = tempfile::tempdir().unwrap();
    let d3 = tempfile::tempdir().unwrap();
    let o1 = simulate(SMALL, d1.path(), &[]);
    let o2 = simulate(SMALL, d2.path(), &[]);
    for f in FILES {
        assert!(
            read(&o1.join(f)) == read(&o2.join(f)),
            "{f} differs between two runs"
        );
    }
    let o3 = simulate(&SMALL.replace("\"seed\": 5", "\"seed\": 6"), d3.path(), &[]);
    for f in FILES {
        assert!(
            read(&o1.join(f)) != read(&o3.join(f)),
            "{f} does not depend on the seed"
        );
    }
}

fn validator(file: &str) -> jsonschema::Validator {
    let schema: Value =
        serde_json::from_slice(&read(&Path::new(ROOT).join("schemas").join(file))).unwrap();
    jsonschema::validator_for(&schema).unwrap()
}

fn assert_valid(v: &jsonschema::Validator, x: &Value, what: &str) {
    let errors: Vec<String> = v.iter_errors(x).map(|e| e.to_string()).collect();
    assert!(errors.is_empty(), "{what} {x}: {errors:?}");
}

#[test]
fn every_message_validates_against_the_schemas() {
    let dir = tempfile::tempdir().unwrap();
    let out = simulate(SMALL, dir.path(), &[]);
    let msgs = read_mcap(&out.join("recording.mcap"));
    let files: BTreeMap<&str, &str> = [
        ("radalign.Sensor", "sensor.schema.json"),
        ("radalign.Plot", "plot.schema.json"),
        ("radalign.PlotBatch", "plot_batch.schema.json"),
    ]
    .into_iter()
    .collect();
    let validators: BTreeMap<&str, jsonschema::Validator> =
        files.iter().map(|(n, f)| (*n, validator(f))).collect();
    let mut seen: BTreeMap<String, usize> = BTreeMap::new();
    for m in &msgs {
        assert_eq!(m.schema_encoding, "jsonschema");
        assert_eq!(m.message_encoding, "json");
        let file = files
            .get(m.schema_name.as_str())
            .expect("known schema name");
        assert_eq!(
            m.schema_data,
            read(&Path::new(ROOT).join("schemas").join(file))
        );
        assert_valid(&validators[m.schema_name.as_str()], &m.json, &m.schema_name);
        let embedded =
            jsonschema::validator_for(&serde_json::from_slice(&m.schema_data).unwrap()).unwrap();
        assert!(embedded.is_valid(&m.json));
        match m.schema_name.as_str() {
            "radalign.Sensor" => assert_eq!(m.topic, "/sensors"),
            _ => {
                let id = m.json["sensor"].as_str().unwrap();
                assert_eq!(m.topic, format!("/radar/{id}/plots"));
            }
        }
        *seen.entry(m.schema_name.clone()).or_default() += 1;
    }
    assert_eq!(seen["radalign.Sensor"], 3);
    assert!(
        seen["radalign.Plot"] > 100 && seen["radalign.PlotBatch"] > 50,
        "{seen:?}"
    );

    // The schemas say what the contract says, in both directions.
    let plot = validator("plot.schema.json");
    let good = json!({"sensor": "R1", "time_ns": 1, "range_m": 5.0, "azimuth_deg": 359.9,
                      "height_m": 3048.0, "elevation_deg": 1.5, "mode3a": "7777", "mode_s": "3c6A1F"});
    assert_valid(&plot, &good, "plot");
    for (k, v) in [
        ("azimuth_deg", json!(360.0)),
        ("range_m", json!(0.0)),
        ("mode3a", json!("7800")),
        ("mode_s", json!("3C6A1")),
        ("time_ns", json!(1.5)),
        ("sensor", json!("R/1")),
    ] {
        let mut bad = good.clone();
        bad[k] = v;
        assert!(!plot.is_valid(&bad), "plot with bad {k} accepted");
    }
    let mut no_sensor = good.clone();
    no_sensor.as_object_mut().unwrap().remove("sensor");
    assert!(!plot.is_valid(&no_sensor));
    let batch = validator("plot_batch.schema.json");
    assert_valid(
        &batch,
        &json!({"sensor": "R1", "plots": [no_sensor]}),
        "batch",
    );
    assert!(
        !batch.is_valid(&json!({"sensor": "R1", "plots": [good]})),
        "batch plot with a sensor field"
    );
    let sensor = validator("sensor.schema.json");
    let s = json!({"id": "R1", "lat_deg": 50.0, "lon_deg": 8.0, "alt_m": 100.0, "kind": "cmb",
                   "sigma_range_m": 50.0, "sigma_azimuth_deg": 0.08, "scan_period_s": 5.0});
    assert_valid(&sensor, &s, "sensor");
    // What radalign's own model writes validates too.
    let m: radalign::model::Sensor = serde_json::from_value(s.clone()).unwrap();
    assert_valid(&sensor, &serde_json::to_value(&m).unwrap(), "model sensor");
    for (k, v) in [
        ("kind", json!("radar")),
        ("dimension", json!(4)),
        ("sigma_range_m", json!(0.0)),
    ] {
        let mut bad = s.clone();
        bad[k] = v;
        assert!(!sensor.is_valid(&bad), "sensor with bad {k} accepted");
    }

    // Scenario presets validate against the scenario schema.
    let scen = validator("scenario.schema.json");
    for f in ["sample.json", "giads.json", "two_groups.json"] {
        let v: Value =
            serde_json::from_slice(&read(&Path::new(ROOT).join("samples/scenarios").join(f)))
                .unwrap();
        assert_valid(&scen, &v, f);
    }
    let v: Value = serde_json::from_str(SMALL).unwrap();
    assert_valid(&scen, &v, "small scenario");
    let mut bad = v.clone();
    bad["sensors"][0]["kind"] = json!("lidar");
    assert!(!scen.is_valid(&bad));
}

#[test]
fn recording_is_in_reception_order() {
    let dir = tempfile::tempdir().unwrap();
    let out = simulate(SMALL, dir.path(), &[]);
    let truth = read_json(&out.join("truth.json"));
    let msgs = read_mcap(&out.join("recording.mcap"));
    // Sensor descriptions first, then plots by reception time.
    let n_sensors = msgs
        .iter()
        .take_while(|m| m.schema_name == "radalign.Sensor")
        .count();
    assert_eq!(n_sensors, 3);
    assert!(msgs[n_sensors..]
        .iter()
        .all(|m| m.schema_name != "radalign.Sensor"));
    assert!(msgs
        .windows(2)
        .all(|w| w[0].publish_time <= w[1].publish_time));
    let plot_msgs = &msgs[n_sensors..];
    // log_time and time_ns are not sorted across sensors.
    assert!(plot_msgs.windows(2).any(|w| w[1].log_time < w[0].log_time));
    let plots = plots_of(plot_msgs);
    assert!(plots.windows(2).any(|w| w[1].time_ns < w[0].time_ns));
    // Each sensor's own messages: reception after the stamp by about the
    // latency (clock offset aside); sequence numbers count up per channel.
    let mut seq: BTreeMap<String, u32> = BTreeMap::new();
    for m in plot_msgs {
        let s = seq.entry(m.topic.clone()).or_insert(0);
        assert_eq!(m.sequence, *s);
        *s += 1;
    }
    let offsets: BTreeMap<&str, (f64, f64)> = truth["sensors"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| {
            (
                s["id"].as_str().unwrap(),
                (
                    s["time_offset_ms"].as_f64().unwrap(),
                    s["latency_ms"].as_f64().unwrap(),
                ),
            )
        })
        .collect();
    for m in plot_msgs {
        let id = m.json["sensor"].as_str().unwrap();
        let (off, lat) = offsets[id];
        let true_log = m.log_time as f64 * 1e-6 - off;
        let delay = m.publish_time as f64 * 1e-6 - true_log;
        assert!(
            delay >= lat - 0.01 && delay <= lat + 20.0 + 1.0,
            "{id}: delay {delay} ms"
        );
        assert_eq!(m.log_time as i64 % 1000, 0);
    }
    // A batch holds one sector's plots, in time order, spread over the sector:
    // the plots of a scan are not simultaneous.
    let mut spread_seen = false;
    for m in plot_msgs
        .iter()
        .filter(|m| m.schema_name == "radalign.PlotBatch")
    {
        let t: Vec<i64> = m.json["plots"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p["time_ns"].as_i64().unwrap())
            .collect();
        assert!(t.windows(2).all(|w| w[0] <= w[1]));
        let span = (t[t.len() - 1] - t[0]) as f64 * 1e-9;
        let sector = if m.json["sensor"] == "S3" {
            6.0 / 16.0
        } else {
            4.8 / 32.0
        };
        assert!(span <= sector + 1e-6, "batch spans {span} s");
        assert!(
            *t.last().unwrap() as u64 <= m.log_time,
            "plot after its sector's end"
        );
        spread_seen |= span > 0.1 * sector;
    }
    assert!(spread_seen);
    // 3-D sensor: elevations; 2-D: none.
    for p in &plots {
        assert_eq!(p.elevation_deg.is_some(), p.sensor == "P2");
    }
}

#[test]
fn duration_override_and_bad_scenarios() {
    let dir = tempfile::tempdir().unwrap();
    let out = simulate(SMALL, dir.path(), &["--duration-s", "30.5"]);
    let truth = read_json(&out.join("truth.json"));
    let span = truth["end_time_ns"].as_i64().unwrap() - truth["start_time_ns"].as_i64().unwrap();
    assert_eq!(span, 30_500_000_000);
    let tracks = read_truth_tracks(&out.join("truth_tracks.parquet"));
    let last = tracks
        .values()
        .flat_map(|t| t.iter().map(|r| r.time_ns))
        .max()
        .unwrap();
    assert_eq!(
        last - truth["start_time_ns"].as_i64().unwrap(),
        31_000_000_000
    );
    let plots = plots_of(&read_mcap(&out.join("recording.mcap")));
    assert!(!plots.is_empty());

    let bad = SMALL.replace(
        "\"kind\": \"psr\", \"clutter_per_scan\": 10",
        "\"kind\": \"ssr\", \"clutter_per_scan\": 10",
    );
    let sc = dir.path().join("bad.json");
    std::fs::write(&sc, bad).unwrap();
    let r = std::process::Command::new(bin())
        .args(["simulate", "--scenario"])
        .arg(&sc)
        .arg("--out")
        .arg(dir.path().join("bad_out"))
        .output()
        .unwrap();
    assert!(!r.status.success());
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        err.contains("clutter_per_scan") && err.contains("bad.json"),
        "{err}"
    );
    assert!(!dir.path().join("bad_out/recording.mcap").exists());
}

#[test]
fn two_groups_preset_is_two_disconnected_groups() {
    let dir = tempfile::tempdir().unwrap();
    let scenario =
        std::fs::read_to_string(format!("{ROOT}/samples/scenarios/two_groups.json")).unwrap();
    let out = simulate(&scenario, dir.path(), &["--duration-s", "300"]);
    let plots = plots_of(&read_mcap(&out.join("recording.mcap")));
    let mut by_addr: BTreeMap<u32, Vec<(i64, char, String)>> = BTreeMap::new();
    for p in &plots {
        if let Some(a) = p.mode_s {
            let group = p.sensor.chars().next().unwrap();
            by_addr
                .entry(a)
                .or_default()
                .push((p.time_ns, group, p.sensor.clone()));
        }
    }
    let mut within: BTreeMap<char, usize> = BTreeMap::new();
    for v in by_addr.values() {
        let groups: std::collections::BTreeSet<char> = v.iter().map(|x| x.1).collect();
        assert_eq!(groups.len(), 1, "an aircraft seen by both groups");
        let sensors: std::collections::BTreeSet<&String> = v.iter().map(|x| &x.2).collect();
        if sensors.len() > 1 {
            *within.entry(v[0].1).or_default() += 1;
        }
    }
    assert!(within.get(&'A').copied().unwrap_or(0) > 5, "{within:?}");
    assert!(within.get(&'B').copied().unwrap_or(0) > 5, "{within:?}");
}
