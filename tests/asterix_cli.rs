//! `radalign ingest` with ASTERIX inputs through the real binary: which
//! files are ASTERIX, the options they need (and the clear errors without
//! them), damaged captures quarantined with the counts identity holding,
//! and plots of unmapped or undescribed radars quarantined, not dropped.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_radalign")
}

fn radalign(args: &[&str]) -> Output {
    Command::new(bin())
        .args(args)
        .output()
        .expect("run radalign")
}

fn ok(args: &[&str]) -> Output {
    let out = radalign(args);
    assert!(
        out.status.success(),
        "radalign {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn fails(args: &[&str]) -> String {
    let out = radalign(args);
    assert!(!out.status.success(), "radalign {args:?} succeeded");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// A 2-minute simulated ASTERIX pcap with its side files.
fn sim(dir: &Path, format: &str) -> PathBuf {
    let scen = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("samples/scenarios/experiment.json");
    ok(&[
        "simulate",
        "--scenario",
        scen.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
        "--duration-s",
        "120",
        "--format",
        format,
    ]);
    dir.to_path_buf()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Ingest with --json; the summary.
fn ingest(inputs: &[&Path], store: &Path, extra: &[&str]) -> Value {
    let mut args = vec!["ingest"];
    args.extend(inputs.iter().map(|p| s(p)));
    args.extend(["--store", s(store), "--json"]);
    args.extend(extra);
    let out = ok(&args);
    serde_json::from_slice(&out.stdout).expect("summary json")
}

fn balanced(c: &Value) {
    let n = |k: &str| c[k].as_u64().unwrap();
    assert_eq!(
        n("messages"),
        n("sensor_messages") + n("plot_messages") + n("quarantined_messages") + n("skipped"),
        "{c}"
    );
    assert_eq!(
        n("plots"),
        n("stored") + n("duplicates") + n("quarantined_plots"),
        "{c}"
    );
}

#[test]
fn options_and_their_errors() {
    let dir = tempfile::tempdir().unwrap();
    let d = sim(&dir.path().join("sim"), "asterix-ast");
    let ast = d.join("recording.ast");
    let (sensors, map) = (d.join("sensors.json"), d.join("asterix_map.json"));
    let store = dir.path().join("store");
    let base = [
        "ingest",
        s(&ast),
        "--store",
        s(&store),
        "--sensors",
        s(&sensors),
    ];

    let e = fails(&base);
    assert!(
        e.contains("recording.ast") && e.contains("--asterix-map"),
        "{e}"
    );
    let mut a = base.to_vec();
    a.extend(["--asterix-map", s(&map)]);
    let e = fails(&a);
    assert!(
        e.contains("recording.ast") && e.contains("--date YYYY-MM-DD"),
        "{e}"
    );
    let mut b = a.clone();
    b.extend(["--date", "2026-02-30"]);
    let e = fails(&b);
    assert!(e.contains("--date") && e.contains("2026-02-30"), "{e}");
    let mut b = a.clone();
    b.extend(["--date", "2026-03-02", "--asterix-edition", "048=1.15"]);
    let e = fails(&b);
    assert!(
        e.contains("CAT048 edition 1.15 is not supported: radalign reads editions 1.21 to 1.32"),
        "{e}"
    );
    let scen = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("samples/scenarios/experiment.json");
    let e = fails(&[
        "simulate",
        "--scenario",
        s(&scen),
        "--out",
        s(&dir.path().join("x")),
        "--format",
        "asterix-xml",
    ]);
    assert!(e.contains("--format") && e.contains("asterix-pcap"), "{e}");
    let mut b = a.clone();
    b.extend(["--date", "2026-03-02", "--input-format", "json"]);
    let e = fails(&b);
    assert!(e.contains("--input-format"), "{e}");
    // A file named .pcap that is not a capture.
    let fake = dir.path().join("fake.pcap");
    std::fs::write(&fake, b"not a capture at all").unwrap();
    let e = fails(&[
        "ingest",
        s(&fake),
        "--store",
        s(&store),
        "--asterix-map",
        s(&map),
    ]);
    assert!(e.contains("fake.pcap") && e.contains("not a pcap"), "{e}");
    assert!(!store.join("manifest.json").exists());

    // With everything: stored, counts balance; the stated editions pass.
    let mut b = a.clone();
    b.extend([
        "--date",
        "2026-03-02",
        "--asterix-edition",
        "048=1.31",
        "--asterix-edition",
        "034=1.29",
        "--json",
    ]);
    let sum: Value = serde_json::from_slice(&ok(&b).stdout).unwrap();
    let c = &sum["counts"];
    balanced(c);
    assert!(c["stored"].as_u64().unwrap() > 1000);
    assert_eq!(c["quarantined"], 0);
    // Forced as MCAP JSON, the raw file is refused as not MCAP.
    let e = fails(&[
        "ingest",
        s(&ast),
        "--store",
        s(&dir.path().join("s2")),
        "--input-format",
        "mcap",
    ]);
    assert!(e.contains("recording.ast"), "{e}");
}

#[test]
fn damaged_capture_is_quarantined_and_counted() {
    let dir = tempfile::tempdir().unwrap();
    let d = sim(&dir.path().join("sim"), "asterix-pcap");
    let (sensors, map) = (d.join("sensors.json"), d.join("asterix_map.json"));
    let good = std::fs::read(d.join("recording.pcap")).unwrap();
    let clean = ingest(
        &[&d.join("recording.pcap")],
        &dir.path().join("clean"),
        &["--sensors", s(&sensors), "--asterix-map", s(&map)],
    );
    let all = clean["counts"]["stored"].as_u64().unwrap();

    // Damage: a data block's length byte set past its datagram in the
    // middle, then the file cut inside a packet record.
    let mut bad = good.clone();
    // pcap: 24-byte header, then per packet 16-byte record header and
    // 42 bytes of Ethernet/IPv4/UDP; the first ASTERIX block starts there.
    let mut at = 24usize;
    let mut k = 0;
    while at + 16 < bad.len() {
        let incl = u32::from_le_bytes(bad[at + 8..at + 12].try_into().unwrap()) as usize;
        if k == 20 {
            let block = at + 16 + 42;
            bad[block + 1] = 0xFF; // LEN high byte
        }
        at += 16 + incl;
        k += 1;
    }
    let cut = bad.len() - 700;
    bad.truncate(cut);
    let folder = dir.path().join("in");
    std::fs::create_dir_all(&folder).unwrap();
    std::fs::write(folder.join("damaged.pcap"), &bad).unwrap();
    std::fs::write(folder.join("notes.txt"), b"not an input").unwrap();

    // A folder: its *.pcap is found, other files ignored.
    let store = dir.path().join("store");
    let sum = ingest(
        &[&folder],
        &store,
        &["--sensors", s(&sensors), "--asterix-map", s(&map)],
    );
    assert_eq!(sum["files"].as_array().unwrap().len(), 1);
    assert_eq!(sum["files"][0]["file"], "damaged.pcap");
    let c = &sum["counts"];
    balanced(c);
    let stored = c["stored"].as_u64().unwrap();
    assert!(stored < all && stored > all / 2, "{stored} of {all}");
    assert!(c["quarantined_messages"].as_u64().unwrap() >= 2, "{c}");
    assert!(sum["quarantine_rows"].as_u64().unwrap() >= 2);
    // The manifest holds the same balanced counts.
    let m: Value =
        serde_json::from_slice(&std::fs::read(store.join("manifest.json")).unwrap()).unwrap();
    balanced(&m["files"][0]["counts"]);
    assert_eq!(m["files"][0]["counts"], *c);

    // Ingesting the same file again: already in the store.
    let again = ingest(
        &[&folder.join("damaged.pcap")],
        &store,
        &["--sensors", s(&sensors), "--asterix-map", s(&map)],
    );
    assert_eq!(again["files"][0]["status"], "already_ingested");
}

#[test]
fn unmapped_and_undescribed_radars_are_quarantined() {
    let dir = tempfile::tempdir().unwrap();
    let d = sim(&dir.path().join("sim"), "asterix-mcap");
    let rec = d.join("recording.mcap");
    let all_sensors: Value =
        serde_json::from_slice(&std::fs::read(d.join("sensors.json")).unwrap()).unwrap();
    let all_map: Value =
        serde_json::from_slice(&std::fs::read(d.join("asterix_map.json")).unwrap()).unwrap();
    let drop = |v: &Value, id: &str| -> Vec<u8> {
        let keep: Vec<&Value> = v
            .as_array()
            .unwrap()
            .iter()
            .filter(|e| e["id"] != id)
            .collect();
        serde_json::to_vec(&keep).unwrap()
    };
    let map_no_r5 = dir.path().join("map.json");
    std::fs::write(&map_no_r5, drop(&all_map, "R5")).unwrap();
    let sensors_no_r4 = dir.path().join("sensors.json");
    std::fs::write(&sensors_no_r4, drop(&all_sensors, "R4")).unwrap();

    let full = ingest(
        &[&rec],
        &dir.path().join("full"),
        &[
            "--sensors",
            s(&d.join("sensors.json")),
            "--asterix-map",
            s(&d.join("asterix_map.json")),
        ],
    );
    let store = dir.path().join("store");
    let sum = ingest(
        &[&rec],
        &store,
        &[
            "--sensors",
            s(&sensors_no_r4),
            "--asterix-map",
            s(&map_no_r5),
        ],
    );
    let c = &sum["counts"];
    balanced(c);
    assert_eq!(c["plots"], full["counts"]["plots"]);
    let q = c["quarantined_plots"].as_u64().unwrap();
    assert!(q > 100, "{c}");
    assert_eq!(
        c["stored"].as_u64().unwrap() + q,
        full["counts"]["stored"].as_u64().unwrap()
    );
    // The store holds R1-R3 only.
    let m: Value =
        serde_json::from_slice(&std::fs::read(store.join("manifest.json")).unwrap()).unwrap();
    let mut sensors: Vec<&str> = m["parts"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["sensor"].as_str().unwrap())
        .collect();
    sensors.dedup();
    assert_eq!(sensors, ["R1", "R2", "R3"]);
}

/// An MCAP file with `radalign.Sensor` descriptions next to its
/// `radalign.Asterix` channel: the descriptions are used (no --sensors
/// needed), a bad one quarantined, a JSON plot message skipped with a
/// warning.
#[test]
fn asterix_mcap_with_sensor_descriptions() {
    use radalign::ingest::asterix::framing::{AsterixReader, FramingEvent, SCHEMA_NAME};
    use std::collections::BTreeMap;

    let dir = tempfile::tempdir().unwrap();
    let d = sim(&dir.path().join("sim"), "asterix-mcap");
    let map = d.join("asterix_map.json");
    let full = ingest(
        &[&d.join("recording.mcap")],
        &dir.path().join("full"),
        &[
            "--sensors",
            s(&d.join("sensors.json")),
            "--asterix-map",
            s(&map),
        ],
    );
    let mut payloads = Vec::new();
    AsterixReader::open(&d.join("recording.mcap"))
        .unwrap()
        .for_each(|e| {
            if let FramingEvent::Payload(p) = e {
                payloads.push((p.capture_time_ns.unwrap(), p.bytes.into_owned()));
            }
        });
    let sensors: Vec<Value> =
        serde_json::from_slice(&std::fs::read(d.join("sensors.json")).unwrap()).unwrap();

    let mut w = mcap::WriteOptions::new()
        .create(std::io::Cursor::new(Vec::new()))
        .unwrap();
    let meta = BTreeMap::new();
    let ss = w
        .add_schema("radalign.Sensor", "jsonschema", b"{}")
        .unwrap();
    let sc = w.add_channel(ss, "/sensors", "json", &meta).unwrap();
    let ps = w.add_schema("radalign.Plot", "jsonschema", b"{}").unwrap();
    let pc = w.add_channel(ps, "/radar/R1/plots", "json", &meta).unwrap();
    let a = w.add_schema(SCHEMA_NAME, "asterix", b"ASTERIX").unwrap();
    let ac = w.add_channel(a, "/asterix", "asterix", &meta).unwrap();
    let t0 = payloads[0].0 as u64;
    let mut seq = 0;
    let mut put = |w: &mut mcap::Writer<_>, ch: u16, t: u64, data: &[u8]| {
        seq += 1;
        let h = mcap::records::MessageHeader {
            channel_id: ch,
            sequence: seq,
            log_time: t,
            publish_time: t,
        };
        w.write_to_known_channel(&h, data).unwrap();
    };
    for s in &sensors {
        put(&mut w, sc, t0, &serde_json::to_vec(s).unwrap());
    }
    put(&mut w, sc, t0, br#"{"id": "R9", "lat_deg": 500}"#);
    put(
        &mut w,
        pc,
        t0,
        br#"{"sensor": "R1", "time_ns": 1, "range_m": 5, "azimuth_deg": 1}"#,
    );
    for (t, b) in &payloads {
        put(&mut w, ac, *t as u64, b);
    }
    w.finish().unwrap();
    let rec = dir.path().join("mixed.mcap");
    std::fs::write(&rec, w.into_inner().into_inner()).unwrap();

    let store = dir.path().join("store");
    let sum = ingest(&[&rec], &store, &["--asterix-map", s(&map)]);
    let c = &sum["counts"];
    balanced(c);
    assert_eq!(c["stored"], full["counts"]["stored"]);
    assert_eq!(c["quarantined_plots"], 0);
    assert_eq!(c["quarantined_messages"], 1, "{c}");
    assert_eq!(c["skipped"], 1, "{c}");
    assert_eq!(
        c["sensor_messages"].as_u64().unwrap(),
        full["counts"]["sensor_messages"].as_u64().unwrap() + 5
    );
    assert_eq!(sum["sensors"], 5);
    let w = sum["files"][0]["warnings"].as_array().unwrap();
    assert!(
        w.iter().any(|w| w
            .as_str()
            .unwrap()
            .contains("radalign.Plot / radalign.PlotBatch")),
        "{w:?}"
    );
}
