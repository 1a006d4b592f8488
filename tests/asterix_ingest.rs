//! End to end: plots -> CAT048/CAT034 recordings in every framing (raw,
//! pcap, pcapng, MCAP) -> the ASTERIX input stage -> the same plots within
//! the wire's resolution, scan periods back, and damaged input quarantined
//! with its reason while the rest decodes.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use radalign::ingest::asterix::codec::{cat048, encode_cat048, Cat048Record};
use radalign::ingest::asterix::encoder::encode_plots;
use radalign::ingest::asterix::framing::{
    encode_recording, write_recording, AsterixReader, Datagram, Framing,
};
use radalign::ingest::asterix::stage::{decode_asterix, median_scan_periods, QuarantineKind};
use radalign::ingest::asterix::{
    capture, read_asterix_file, AsterixInput, AsterixInputError, AsterixOptions, RecordingEncoder,
    SacSicMap, UtcDate,
};
use radalign::model::{plot_from_msg, Plot, PlotMsg};

const DAY_NS: i64 = 86_400_000_000_000;
/// 2024-05-01T23:50:00Z: the recording crosses midnight.
const START_NS: i64 = 19_844 * DAY_NS + 86_400_000_000_000 - 600_000_000_000;

fn ids() -> Vec<String> {
    vec!["R1".into(), "R2".into(), "R3".into()]
}

fn map() -> SacSicMap {
    SacSicMap::from_json(br#"[{"id":"R1","sac":25,"sic":1},{"id":"R2","sac":25,"sic":2},{"id":"R3","sac":7,"sic":9}]"#, "map").unwrap()
}

/// (sensor, plot, reception time).
type Received = (String, Plot, i64);
/// (sensor, north crossing time, scan period).
type Marker = (String, i64, f64);

/// Plots of R1 and R2 (4 s and 5 s scans) over 20 minutes, as a simulator
/// would give them, in reception order; with their scan periods.
fn traffic() -> (Vec<Received>, Vec<Marker>) {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut plots = Vec::new();
    let mut markers = Vec::new();
    for (si, (id, period)) in [("R1", 4.0), ("R2", 5.0)].into_iter().enumerate() {
        let n_scans = (1200.0 / period) as i64;
        for k in 0..n_scans {
            let t0 = START_NS + (k as f64 * period * 1e9) as i64;
            markers.push((id.to_string(), t0, period));
            for a in 0..12 {
                let az: f64 = rng.random_range(0.0..360.0);
                let t = t0 + (az / 360.0 * period * 1e9) as i64;
                let msg = PlotMsg {
                    sensor: None,
                    time_ns: t,
                    range_m: rng.random_range(5_000.0..400_000.0),
                    azimuth_deg: az,
                    height_m: if a % 4 == 0 {
                        None
                    } else {
                        Some(rng.random_range(0.0..12_000.0))
                    },
                    elevation_deg: None,
                    mode3a: if a % 3 == 0 {
                        None
                    } else {
                        Some(format!("{:04o}", rng.random_range(0..4096)))
                    },
                    mode_s: if a % 2 == 0 {
                        Some(format!("{:06X}", rng.random_range(0..1 << 24)))
                    } else {
                        None
                    },
                };
                let p = plot_from_msg(&msg, id, si as u16).unwrap();
                plots.push((id.to_string(), p, t + 30_000_000));
            }
        }
    }
    plots.sort_by_key(|p| p.2);
    markers.sort_by_key(|m| m.1);
    (plots, markers)
}

fn datagrams() -> (Vec<Datagram>, Vec<Received>) {
    let (plots, markers) = traffic();
    let mut enc = RecordingEncoder::new(map());
    let mut mi = 0;
    for (id, p, rx) in &plots {
        while mi < markers.len() && markers[mi].1 <= p.time_ns {
            let (mid, t, per) = &markers[mi];
            enc.north_marker(mid, *t, *per).unwrap();
            mi += 1;
        }
        enc.plot(id, p, *rx).unwrap();
    }
    (enc.finish(), plots)
}

fn opts<'a>(map: &'a SacSicMap, ids: &'a [String], date: Option<UtcDate>) -> AsterixOptions<'a> {
    AsterixOptions {
        map,
        sensor_ids: ids,
        date,
        editions: &[],
    }
}

fn check_plots(got: &AsterixInput, want: &[Received]) {
    assert_eq!(got.plots.len(), want.len(), "{:?}", got.quarantine.first());
    // Both in the same order? The encoder sends per-sensor datagrams, so
    // compare per sensor in time order.
    for s in 0..2u16 {
        let mut g: Vec<&Plot> = got.plots.iter().filter(|p| p.sensor == s).collect();
        let mut w: Vec<&Plot> = want
            .iter()
            .map(|x| &x.1)
            .filter(|p| p.sensor == s)
            .collect();
        g.sort_by_key(|p| p.time_ns);
        w.sort_by_key(|p| p.time_ns);
        for (g, w) in g.iter().zip(&w) {
            assert!(
                (g.time_ns - w.time_ns).abs() <= 3_906_250,
                "time {} vs {}",
                g.time_ns,
                w.time_ns
            );
            assert!((g.range_m - w.range_m).abs() <= 1852.0 / 512.0 + 1e-9);
            let da = (g.azimuth_deg - w.azimuth_deg + 540.0).rem_euclid(360.0) - 180.0;
            assert!(da.abs() <= 360.0 / 131_072.0 + 1e-12);
            match (g.height_m, w.height_m) {
                (Some(a), Some(b)) => assert!((a - b).abs() <= 25.0 * 0.3048 / 2.0 + 1e-9),
                (None, None) => {}
                other => panic!("heights {other:?}"),
            }
            assert_eq!((g.mode3a, g.mode_s), (w.mode3a, w.mode_s));
        }
    }
}

#[test]
fn every_framing_gives_the_plots_back() {
    let (grams, plots) = datagrams();
    let dir = tempfile::tempdir().unwrap();
    let (m, ids) = (map(), ids());
    let mut results = Vec::new();
    for framing in [Framing::Pcap, Framing::Pcapng, Framing::Mcap, Framing::Raw] {
        let path = dir.path().join(format!("rec.{}", framing.name()));
        write_recording(&path, framing, &grams).unwrap();
        let date = (framing == Framing::Raw).then(|| "2024-05-01".parse().unwrap());
        let got = read_asterix_file(&path, &opts(&m, &ids, date)).unwrap();
        assert_eq!(got.framing, framing);
        assert!(
            got.quarantine.is_empty(),
            "{framing:?}: {:?}",
            &got.quarantine[..1]
        );
        check_plots(&got, &plots);
        assert_eq!(got.counts.plots as usize, plots.len());
        let periods = median_scan_periods(&got.scan_periods);
        assert_eq!(
            periods,
            vec![("R1".to_string(), 4.0), ("R2".to_string(), 5.0)]
        );
        // Past midnight, times are on the next day.
        assert!(got.plots.iter().any(|p| p.time_ns >= 19_845 * DAY_NS));
        results.push(got);
    }
    // The framing changes nothing in what is decoded (raw resolves the day
    // from --date and the roll-over, the others from capture times).
    for r in &results[1..] {
        assert_eq!(r.plots, results[0].plots);
        assert_eq!(r.scan_periods, results[0].scan_periods);
    }
}

#[test]
fn stated_editions_are_checked() {
    let (grams, _) = datagrams();
    let reader = AsterixReader::from_bytes(encode_recording(Framing::Pcap, &grams).unwrap());
    let (m, ids) = (map(), ids());
    let good = [(48, "1.31".to_string()), (34, "1.29".to_string())];
    let o = AsterixOptions {
        editions: &good,
        ..opts(&m, &ids, None)
    };
    assert!(!decode_asterix(&reader, "x.pcap", &o)
        .unwrap()
        .plots
        .is_empty());
    let bad = [(48, "1.14".to_string())];
    let o = AsterixOptions {
        editions: &bad,
        ..opts(&m, &ids, None)
    };
    let e = decode_asterix(&reader, "x.pcap", &o).unwrap_err();
    assert_eq!(
        e.to_string(),
        "CAT048 edition 1.14 is not supported: radalign reads editions 1.21 to 1.32"
    );
}

#[test]
fn encode_plots_gives_markers_and_plots() {
    let (plots, _) = traffic();
    let periods = [("R1".to_string(), 4.0), ("R2".to_string(), 5.0)]
        .into_iter()
        .collect();
    let grams = encode_plots(map(), &periods, &plots).unwrap();
    let reader = AsterixReader::from_bytes(encode_recording(Framing::Pcapng, &grams).unwrap());
    let (m, ids) = (map(), ids());
    let got = decode_asterix(&reader, "x.pcapng", &opts(&m, &ids, None)).unwrap();
    check_plots(&got, &plots);
    assert_eq!(
        median_scan_periods(&got.scan_periods),
        vec![("R1".to_string(), 4.0), ("R2".to_string(), 5.0)]
    );
    // One marker per scan over the 20 minutes.
    let n = |id: &str| got.scan_periods.iter().filter(|f| f.sensor == id).count();
    assert!(
        (299..=300).contains(&n("R1")) && (239..=240).contains(&n("R2")),
        "{} {}",
        n("R1"),
        n("R2")
    );
    let unmapped = [("R9".to_string(), plots[0].1, 0)];
    assert!(encode_plots(map(), &periods, &unmapped).is_err());
}

#[test]
fn raw_needs_a_date() {
    let (grams, _) = datagrams();
    let bytes = encode_recording(Framing::Raw, &grams).unwrap();
    let (m, ids) = (map(), ids());
    let e = decode_asterix(
        &AsterixReader::from_bytes(bytes),
        "x.ast",
        &opts(&m, &ids, None),
    )
    .unwrap_err();
    assert!(matches!(e, AsterixInputError::NeedDate { .. }));
    assert!(e.to_string().contains("--date"), "{e}");
}

fn good_block(tod: u32, sic: u8) -> Vec<u8> {
    encode_cat048(&[Cat048Record {
        source: Some((25, sic)),
        time_of_day: Some(tod),
        rho: Some(10_000),
        theta: Some(1234),
        ..Default::default()
    }])
}

#[test]
fn damaged_input_is_quarantined_and_the_rest_decoded() {
    let tod = 43_200 * 128;
    let t = 19_844 * DAY_NS + 43_200_000_000_000;
    let mut payloads: Vec<Vec<u8>> = Vec::new();
    payloads.push(good_block(tod, 1));
    // Unknown category 62, valid LEN, then a good block in the same datagram.
    payloads.push([vec![62, 0, 6, 1, 2, 3], good_block(tod, 2)].concat());
    // LEN past the end of the datagram.
    let mut b = good_block(tod, 1);
    b[2] += 5;
    payloads.push(b);
    // LEN below 3.
    payloads.push(vec![48, 0, 1, 9, 9]);
    // A record cut short after one good record: FSPEC says I048/040 but the
    // block ends.
    let mut two = Vec::new();
    cat048::encode_record(
        &Cat048Record {
            source: Some((25, 1)),
            time_of_day: Some(tod),
            rho: Some(5),
            theta: Some(6),
            ..Default::default()
        },
        &mut two,
    );
    two.extend_from_slice(&[0xF0, 25, 1]);
    payloads.push([vec![48, 0, 3 + two.len() as u8], two].concat());
    // FSPEC running past the end of the block.
    payloads.push(vec![48, 0, 5, 0xFF, 0xFF]);
    // A SAC/SIC nobody maps, and one mapped to an undescribed sensor.
    payloads.push(good_block(tod, 77));
    payloads.push(encode_cat048(&[Cat048Record {
        source: Some((7, 9)),
        time_of_day: Some(tod),
        rho: Some(9),
        theta: Some(9),
        ..Default::default()
    }]));
    // A report without position and a test target.
    payloads.push(encode_cat048(&[Cat048Record {
        source: Some((25, 1)),
        time_of_day: Some(tod),
        ..Default::default()
    }]));
    let mut frames: Vec<(i64, &[u8])> = payloads.iter().map(|p| (t, p.as_slice())).collect();
    let mut pcap = capture::write_pcap(frames.drain(..), 8600);
    // A non-UDP frame (ARP) and a frame cut by the snapshot length.
    let arp = [
        vec![0xFF; 6],
        vec![2, 0, 0, 0, 0, 1],
        vec![0x08, 0x06],
        vec![0; 28],
    ]
    .concat();
    for (frame, orig) in [(&arp, arp.len() as u32), (&arp, arp.len() as u32 + 10)] {
        pcap.extend_from_slice(&((t / 1_000_000_000) as u32).to_le_bytes());
        pcap.extend_from_slice(&0u32.to_le_bytes());
        pcap.extend_from_slice(&(frame.len() as u32).to_le_bytes());
        pcap.extend_from_slice(&orig.to_le_bytes());
        pcap.extend_from_slice(frame);
    }
    // And a file cut inside the last record header.
    pcap.extend_from_slice(&[1, 2, 3]);
    let ids = vec!["R1".to_string(), "R2".to_string()];
    let m = map();
    let got = decode_asterix(
        &AsterixReader::from_bytes(pcap),
        "bad.pcap",
        &opts(&m, &ids, None),
    )
    .unwrap();
    // Good: block 1, the block after the CAT062 one, the first record of
    // the cut block.
    assert_eq!(got.plots.len(), 3, "{:#?}", got.quarantine);
    assert!(got.plots.iter().all(|p| p.time_ns == t));
    let reasons: Vec<&str> = got.quarantine.iter().map(|q| q.reason.as_str()).collect();
    let has = |s: &str| reasons.iter().any(|r| r.contains(s));
    for needle in [
        "category 62 is not decoded",
        "runs past the end of the data",
        "below its own 3-byte header",
        "CAT048 record 1 at byte",
        "FSPEC",
        "no sensor mapped to SAC/SIC 25/77",
        "sensor R3 (SAC/SIC 7/9) is not described",
        "no I048/040 measured position",
        "snapshot length",
        "file ends inside a packet record",
    ] {
        assert!(
            has(needle),
            "no quarantine reason {needle:?} in {reasons:#?}"
        );
    }
    assert_eq!(got.counts.skipped, 1);
    assert_eq!(got.counts.quarantined_records, 3);
    let bytes_q = got
        .quarantine
        .iter()
        .filter(|q| matches!(q.kind, QuarantineKind::Bytes { .. }))
        .count() as u64;
    assert_eq!(bytes_q, got.counts.damaged_spans);
    // Every record is accounted for.
    let c = got.counts;
    assert_eq!(c.cat048_records, c.plots + c.quarantined_records);
}

#[test]
fn truncated_mcap_keeps_complete_chunks() {
    let (grams, plots) = datagrams();
    let bytes = encode_recording(Framing::Mcap, &grams).unwrap();
    let (m, ids) = (map(), ids());
    let cut = bytes[..bytes.len() * 2 / 3].to_vec();
    let got = decode_asterix(
        &AsterixReader::from_bytes(cut),
        "cut.mcap",
        &opts(&m, &ids, None),
    )
    .unwrap();
    assert!(!got.plots.is_empty() && got.plots.len() < plots.len());
    let last = got.quarantine.last().expect("the cut is reported");
    assert!(
        last.reason.contains("MCAP") && last.reason.contains("rest of the file"),
        "{last:?}"
    );
}

/// One damaged length field in the middle of a pcap, pcapng or raw file
/// costs that record or block, not the rest of the file: the reader
/// resynchronises on the next valid one and quarantines the skipped bytes.
#[test]
fn one_bad_length_field_costs_one_datagram() {
    let (grams, plots) = datagrams();
    // At most this many plots ride in one datagram.
    let per_gram = grams
        .iter()
        .map(|g| {
            let mut n = 0;
            radalign::ingest::asterix::codec::decode_stream(&g.bytes, |_, _| n += 1, |_| {});
            n
        })
        .max()
        .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let (m, ids) = (map(), ids());
    for framing in [Framing::Pcap, Framing::Pcapng, Framing::Raw] {
        let path = dir.path().join(format!("rec.{}", framing.name()));
        write_recording(&path, framing, &grams).unwrap();
        let mut bytes = std::fs::read(&path).unwrap();
        // The length field of a record or block near the middle.
        let field = match framing {
            Framing::Raw => {
                let mut pos = 0;
                while pos < bytes.len() / 2 {
                    pos += u16::from_be_bytes([bytes[pos + 1], bytes[pos + 2]]) as usize;
                }
                bytes[pos + 1..pos + 3].copy_from_slice(&0xFFF0u16.to_be_bytes());
                pos
            }
            _ => {
                let offsets: Vec<u64> = capture::CaptureReader::new(&bytes)
                    .unwrap()
                    .map(|f| f.unwrap().offset)
                    .collect();
                let at = offsets[offsets.len() / 2] as usize;
                let len_at = if framing == Framing::Pcap {
                    at + 8
                } else {
                    at + 4
                };
                bytes[len_at..len_at + 4].copy_from_slice(&0x00FF_FFF0u32.to_le_bytes());
                at
            }
        };
        assert!(field > 0);
        std::fs::write(&path, &bytes).unwrap();
        let date = (framing == Framing::Raw).then(|| "2024-05-01".parse().unwrap());
        let got = read_asterix_file(&path, &opts(&m, &ids, date)).unwrap();
        let lost = plots.len() - got.plots.len();
        assert!(
            // (none when the damaged datagram held only a north marker)
            lost <= per_gram,
            "{framing:?}: {lost} of {} plots lost (one datagram holds at most {per_gram})",
            plots.len()
        );
        let reasons: Vec<&str> = got.quarantine.iter().map(|q| q.reason.as_str()).collect();
        assert!(
            !got.quarantine.is_empty(),
            "{framing:?}: the skipped bytes are quarantined"
        );
        if framing != Framing::Raw {
            assert!(
                reasons
                    .iter()
                    .any(|r| r.contains("bytes skipped to the next valid record")),
                "{framing:?}: {reasons:?}"
            );
        }
    }
}
