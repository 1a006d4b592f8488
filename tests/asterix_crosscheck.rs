//! Cross-check of radalign's ASTERIX codec against an independent decoder:
//! random CAT048 / CAT034 records (with every skipped item of the UAP
//! sprinkled in) are encoded by radalign, decoded by the CroatiaControl
//! decoder (PyPI `asterix-decoder`) through tests/python/asterix_crosscheck.py,
//! and every field is compared with radalign's own decoding. The decoder's
//! shipped sample recordings are compared the same way.
//!
//! Fails when python3 or the module is missing, unless RADALIGN_SKIP_PYTHON=1.

use std::path::Path;
use std::process::Command;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{json, Map, Value};

use radalign::ingest::asterix::codec::cat034::{self, Cat034Record, SourcePosition};
use radalign::ingest::asterix::codec::cat048::{
    self, AircraftId, Cat048Record, Descriptor, FlightLevel, Mode3A, PlotCharacteristics,
    PolarVelocity, RawItem,
};
use radalign::ingest::asterix::codec::{decode_stream, BlockWriter, Record};
use radalign::ingest::asterix::framing::{AsterixReader, FramingEvent};

const SCRIPT: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/tests/python/asterix_crosscheck.py"
);

fn python(args: &[&str]) -> Option<Value> {
    let skip = std::env::var("RADALIGN_SKIP_PYTHON").is_ok_and(|v| v == "1");
    let out = match Command::new("python3").arg(SCRIPT).args(args).output() {
        Ok(o) => o,
        Err(e) if skip => {
            eprintln!("skipping: python3 not runnable ({e}) and RADALIGN_SKIP_PYTHON=1");
            return None;
        }
        Err(e) => panic!("python3 not runnable: {e} (set RADALIGN_SKIP_PYTHON=1 to skip)"),
    };
    if out.status.code() == Some(3) {
        if skip {
            eprintln!("skipping: asterix-decoder missing and RADALIGN_SKIP_PYTHON=1");
            return None;
        }
        panic!(
            "the cross-check needs the PyPI package asterix-decoder (pip install asterix-decoder): {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    assert!(
        out.status.success(),
        "script failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    Some(serde_json::from_slice(&out.stdout).expect("script prints JSON"))
}

fn maybe<T>(rng: &mut ChaCha8Rng, p: f64, f: impl FnOnce(&mut ChaCha8Rng) -> T) -> Option<T> {
    if rng.random_bool(p) {
        Some(f(rng))
    } else {
        None
    }
}

const ALPHABET: &[u8] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789 ";

fn random_cat048(rng: &mut ChaCha8Rng) -> (Cat048Record, Vec<RawItem>) {
    let rec = Cat048Record {
        source: maybe(rng, 0.95, |r| (r.random(), r.random())),
        time_of_day: maybe(rng, 0.95, |r| r.random_range(0..86_400 * 128)),
        descriptor: maybe(rng, 0.9, |r| Descriptor {
            typ: r.random_range(0..8),
            sim: r.random(),
            rdp: r.random(),
            spi: r.random(),
            rab: r.random(),
            tst: r.random_bool(0.3),
            err: r.random_bool(0.3),
            xpp: r.random_bool(0.3),
            me: r.random_bool(0.3),
            mi: r.random_bool(0.3),
            foe_fri: r.random_range(0..4),
        }),
        rho: None,
        theta: None,
        mode3a: maybe(rng, 0.8, |r| Mode3A {
            code: r.random_range(0..4096),
            v: r.random(),
            g: r.random(),
            l: r.random(),
        }),
        flight_level: maybe(rng, 0.8, |r| FlightLevel {
            quarter_fl: r.random_range(-8192..8192),
            v: r.random(),
            g: r.random(),
        }),
        plot_characteristics: maybe(rng, 0.6, |r| PlotCharacteristics {
            srl: maybe(r, 0.5, |r| r.random()),
            srr: maybe(r, 0.5, |r| r.random()),
            sam: maybe(r, 0.5, |r| r.random()),
            prl: maybe(r, 0.5, |r| r.random()),
            pam: maybe(r, 0.5, |r| r.random()),
            rpd: maybe(r, 0.5, |r| r.random()),
            apd: maybe(r, 0.5, |r| r.random()),
        }),
        aircraft_address: maybe(rng, 0.7, |r| r.random_range(0..1 << 24)),
        aircraft_id: maybe(rng, 0.6, |r| {
            let s: String = (0..8)
                .map(|_| ALPHABET[r.random_range(0..ALPHABET.len())] as char)
                .collect();
            AircraftId::from_text(&s).unwrap()
        }),
        track_number: maybe(rng, 0.7, |r| r.random_range(0..4096)),
        velocity: maybe(rng, 0.7, |r| PolarVelocity {
            ground_speed: r.random(),
            heading: r.random(),
        }),
        skipped_items: 0,
    };
    let rec = match maybe(rng, 0.95, |r| (r.random::<u16>(), r.random::<u16>())) {
        Some((rho, theta)) => Cat048Record {
            rho: Some(rho),
            theta: Some(theta),
            ..rec
        },
        None => rec,
    };
    let mut extra = Vec::new();
    let mut add = |rng: &mut ChaCha8Rng, frn: u32, bytes: Vec<u8>| {
        if rng.random_bool(0.25) {
            extra.push(RawItem { frn, bytes });
        }
    };
    let bytes =
        |rng: &mut ChaCha8Rng, n: usize| -> Vec<u8> { (0..n).map(|_| rng.random()).collect() };
    let b = bytes(rng, 8);
    add(rng, 10, [vec![1], b].concat()); // I048/250, one BDS register
    let b = bytes(rng, 4);
    add(rng, 12, b); // I048/042
    add(rng, 14, vec![0x41, 0x00]); // I048/170 with its first extension
    let b = bytes(rng, 4);
    add(rng, 15, b); // I048/210
    add(rng, 16, vec![0x03, 0x0C]); // I048/030: codes 1 and 6
    let b = bytes(rng, 2);
    add(rng, 17, vec![b[0] & 0x0F, b[1]]); // I048/080
    let b = bytes(rng, 4);
    add(rng, 18, vec![b[0] & 0xCF, b[1], b[2] & 0x0F, b[3]]); // I048/100
    let b = bytes(rng, 2);
    add(rng, 19, vec![b[0] & 0x3F, b[1]]); // I048/110
    add(rng, 20, vec![0x80, 0x00, 0x17]); // I048/120 CAL subfield
    let b = bytes(rng, 2);
    add(rng, 21, vec![b[0] & 0xFD, b[1]]); // I048/230
    let b = bytes(rng, 7);
    add(rng, 22, b); // I048/260
    let b = bytes(rng, 1);
    add(rng, 23, b); // I048/055
    let b = bytes(rng, 2);
    add(rng, 24, vec![b[0] & 0xEF, b[1]]); // I048/050
    let b = bytes(rng, 1);
    add(rng, 25, vec![b[0] & 0x1F]); // I048/065
    let b = bytes(rng, 2);
    add(rng, 26, vec![b[0] & 0x0F, b[1]]); // I048/060
    (rec, extra)
}

fn random_cat034(rng: &mut ChaCha8Rng) -> Cat034Record {
    Cat034Record {
        source: Some((rng.random(), rng.random())),
        message_type: Some(rng.random_range(1..5)),
        time_of_day: maybe(rng, 0.9, |r| r.random_range(0..86_400 * 128)),
        sector_number: maybe(rng, 0.5, |r| r.random()),
        antenna_rotation_period: maybe(rng, 0.7, |r| r.random()),
        // The decoder reads I034/120's height as unsigned: keep it positive.
        source_position: maybe(rng, 0.3, |r| SourcePosition {
            height_m: r.random_range(0..3000),
            lat: r.random_range(-(1 << 22)..(1 << 22)),
            lon: r.random_range(-(1 << 23)..(1 << 23)),
        }),
        collimation_error: None,
        skipped_items: 0,
    }
}

fn bit(b: bool) -> Value {
    json!(b as u8)
}

/// radalign's decoding in the script's normal form.
fn ours(r: &Record) -> Value {
    let mut m = Map::new();
    let mut items: Vec<String> = Vec::new();
    match r {
        Record::Cat048(r) => {
            m.insert("cat".into(), json!(48));
            let mut decoded = 0u32;
            let mut on = |frn: u32, present: bool| {
                if present {
                    decoded |= 1 << (frn - 1)
                }
            };
            on(1, r.source.is_some());
            on(2, r.time_of_day.is_some());
            on(3, r.descriptor.is_some());
            on(4, r.rho.is_some());
            on(5, r.mode3a.is_some());
            on(6, r.flight_level.is_some());
            on(7, r.plot_characteristics.is_some());
            on(8, r.aircraft_address.is_some());
            on(9, r.aircraft_id.is_some());
            on(11, r.track_number.is_some());
            on(13, r.velocity.is_some());
            let all = decoded | r.skipped_items;
            for f in 0..26 {
                if all & (1 << f) != 0 {
                    items.push(format!("I{}", &cat048::UAP[f].0[5..]));
                }
            }
            if let Some((sac, sic)) = r.source {
                m.insert("sac".into(), json!(sac));
                m.insert("sic".into(), json!(sic));
            }
            if let Some(t) = r.time_of_day_s() {
                m.insert("tod".into(), json!(t));
            }
            if let Some(d) = r.descriptor {
                for (k, v) in [
                    ("typ", json!(d.typ)),
                    ("sim", bit(d.sim)),
                    ("rdp", bit(d.rdp)),
                    ("spi", bit(d.spi)),
                    ("rab", bit(d.rab)),
                    ("tst", bit(d.tst)),
                    ("err", bit(d.err)),
                    ("xpp", bit(d.xpp)),
                    ("me", bit(d.me)),
                    ("mi", bit(d.mi)),
                    ("foefri", json!(d.foe_fri)),
                ] {
                    m.insert(k.into(), v);
                }
            }
            if let (Some(rho), Some(theta)) = (r.rho_nm(), r.theta_deg()) {
                m.insert("rho_nm".into(), json!(rho));
                m.insert("theta_deg".into(), json!(theta));
            }
            if let Some(c) = r.mode3a {
                m.insert("m3a_v".into(), bit(c.v));
                m.insert("m3a_g".into(), bit(c.g));
                m.insert("m3a_l".into(), bit(c.l));
                m.insert("mode3a".into(), json!(format!("{:04o}", c.code)));
            }
            if let Some(f) = r.flight_level {
                m.insert("fl_v".into(), bit(f.v));
                m.insert("fl_g".into(), bit(f.g));
                m.insert("fl".into(), json!(f.fl()));
            }
            if let Some(p) = r.plot_characteristics {
                let deg13 = 360.0 / 8192.0;
                let mut put = |k: &str, v: Option<f64>| {
                    if let Some(v) = v {
                        m.insert(k.into(), json!(v));
                    }
                };
                put("srl_deg", p.srl.map(|v| v as f64 * deg13));
                put("srr", p.srr.map(|v| v as f64));
                put("sam_dbm", p.sam.map(|v| v as f64));
                put("prl_deg", p.prl.map(|v| v as f64 * deg13));
                put("pam_dbm", p.pam.map(|v| v as f64));
                put("rpd_nm", p.rpd.map(|v| v as f64 / 256.0));
                put("apd_deg", p.apd.map(|v| v as f64 * 360.0 / 16384.0));
            }
            if let Some(a) = r.aircraft_address {
                m.insert("aa".into(), json!(format!("{a:06X}")));
            }
            if let Some(id) = r.aircraft_id {
                m.insert("tid".into(), json!(id.to_text()));
            }
            if let Some(t) = r.track_number {
                m.insert("tn".into(), json!(t));
            }
            if let Some(v) = r.velocity {
                m.insert("gs_kt".into(), json!(v.ground_speed_nm_s() * 3600.0));
                m.insert("hdg_deg".into(), json!(v.heading_deg()));
            }
        }
        Record::Cat034(r) => {
            m.insert("cat".into(), json!(34));
            let mut all = r.skipped_items;
            for (frn, on) in [
                (1, r.source.is_some()),
                (2, r.message_type.is_some()),
                (3, r.time_of_day.is_some()),
                (4, r.sector_number.is_some()),
                (5, r.antenna_rotation_period.is_some()),
                (11, r.source_position.is_some()),
                (12, r.collimation_error.is_some()),
            ] {
                if on {
                    all |= 1 << (frn - 1);
                }
            }
            for f in 0..12 {
                if all & (1 << f) != 0 {
                    items.push(format!("I{}", &cat034::UAP[f].0[5..]));
                }
            }
            if let Some((sac, sic)) = r.source {
                m.insert("sac".into(), json!(sac));
                m.insert("sic".into(), json!(sic));
            }
            if let Some(t) = r.message_type {
                m.insert("msg_type".into(), json!(t));
            }
            if let Some(t) = r.time_of_day_s() {
                m.insert("tod".into(), json!(t));
            }
            if let Some(s) = r.sector_deg() {
                m.insert("sector_deg".into(), json!(s));
            }
            if let Some(p) = r.antenna_rotation_period_s() {
                m.insert("rotation_s".into(), json!(p));
            }
            if let Some(p) = r.source_position {
                m.insert("lat_raw".into(), json!(p.lat));
                m.insert("lon_raw".into(), json!(p.lon));
            }
        }
    }
    items.sort();
    m.insert("items".into(), json!(items));
    Value::Object(m)
}

fn same(a: &Value, b: &Value) -> bool {
    match (a.as_f64(), b.as_f64()) {
        // The other decoder prints some values rounded to 11 decimals.
        (Some(x), Some(y)) => (x - y).abs() <= 1e-9 * x.abs().max(1.0),
        _ => a == b,
    }
}

/// Compares every field; `their` may name fields ours lacks only if listed.
fn compare(ours: &[Value], theirs: &[Value], what: &str) -> usize {
    assert_eq!(ours.len(), theirs.len(), "{what}: record counts differ");
    let mut fields = 0;
    for (i, (o, t)) in ours.iter().zip(theirs).enumerate() {
        let (o, t) = (o.as_object().unwrap(), t.as_object().unwrap());
        let ok: Vec<_> = o.keys().collect();
        let tk: Vec<_> = t.keys().collect();
        assert_eq!(
            ok, tk,
            "{what} record {i}: different fields\nours   {o:?}\ntheirs {t:?}"
        );
        for (k, v) in o {
            assert!(
                same(v, &t[k]),
                "{what} record {i} field {k}: ours {v} theirs {}\nours   {o:?}\ntheirs {t:?}",
                t[k]
            );
            fields += 1;
        }
    }
    fields
}

fn decode_ours(bytes: &[u8]) -> Vec<Value> {
    let mut out = Vec::new();
    let c = decode_stream(
        bytes,
        |_, r| out.push(ours(&r)),
        |d| panic!("damage: {d:?}"),
    );
    assert!(c.records > 0);
    out
}

#[test]
fn radalign_encoding_matches_independent_decoder() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("crosscheck.ast");
    let mut rng = ChaCha8Rng::seed_from_u64(48_034);
    let mut bytes = Vec::new();
    for block in 0..40 {
        if block % 8 == 7 {
            let mut w = BlockWriter::new(cat034::CATEGORY, 65_535);
            for _ in 0..20 {
                let r = random_cat034(&mut rng);
                w.push_with(|v| cat034::encode_record(&r, v));
            }
            bytes.extend(w.finish());
        } else {
            let mut w = BlockWriter::new(cat048::CATEGORY, 65_535);
            for _ in 0..60 {
                let (r, extra) = random_cat048(&mut rng);
                w.push_with(|v| cat048::encode_record_with(&r, &extra, v));
            }
            bytes.extend(w.finish());
        }
    }
    std::fs::write(&path, &bytes).unwrap();
    let Some(theirs) = python(&[path.to_str().unwrap()]) else {
        return;
    };
    let ours = decode_ours(&bytes);
    let n = compare(&ours, theirs.as_array().unwrap(), "generated");
    eprintln!("{} records, {n} fields compared", ours.len());
    assert!(n > 50_000, "only {n} fields compared");
}

/// The decoder's sample recordings: two raw files, and a real pcap capture
/// whose UDP payloads radalign's capture reader extracts (the Python side
/// decodes those payloads as a raw file).
#[test]
fn decoder_samples_match() {
    let Some(list) = python(&["--samples"]) else {
        return;
    };
    let files = list.as_array().unwrap();
    assert_eq!(files.len(), 3, "{files:?}");
    let dir = tempfile::tempdir().unwrap();
    for f in files {
        let p = f.as_str().unwrap();
        let reader = AsterixReader::open(Path::new(p)).unwrap();
        let mut bytes = Vec::new();
        reader.for_each(|e| match e {
            FramingEvent::Payload(pl) => bytes.extend_from_slice(&pl.bytes),
            other => panic!("{p}: {other:?}"),
        });
        let raw = dir.path().join("payloads.ast");
        std::fs::write(&raw, &bytes).unwrap();
        let theirs = python(&[raw.to_str().unwrap()]).unwrap();
        let ours = decode_ours(&bytes);
        let n = compare(&ours, theirs.as_array().unwrap(), p);
        eprintln!(
            "{p} ({:?}): {} records, {n} fields compared",
            reader.framing(),
            ours.len()
        );
    }
}
