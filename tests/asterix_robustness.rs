//! Always-on robustness checks of the ASTERIX decoder (the cheap sibling of
//! the cargo-fuzz target in fuzz/): random and mutated bytes give records
//! or errors, never a panic; damage reports stay inside the input; decoded
//! records survive encode -> decode; the committed fuzz corpus decodes.

use proptest::prelude::*;

use radalign::ingest::asterix::capture::{self, CaptureReader};
use radalign::ingest::asterix::codec::cat034::{self, Cat034Record, SourcePosition};
use radalign::ingest::asterix::codec::cat048::{
    self, AircraftId, Cat048Record, Descriptor, FlightLevel, Mode3A, PlotCharacteristics,
    PolarVelocity,
};
use radalign::ingest::asterix::codec::{
    decode_block, decode_stream, encode_cat034, encode_cat048, Record,
};

/// Decodes `bytes` every way the fuzz target does, checking invariants.
fn exercise(bytes: &[u8]) -> usize {
    let mut records = 0;
    let mut damaged = 0;
    let c = decode_stream(
        bytes,
        |off, r| {
            assert!(off < bytes.len());
            records += 1;
            round_trip(&r);
        },
        |d| {
            assert!(d.offset + d.bytes <= bytes.len(), "{d:?}");
            assert!(!d.error.to_string().is_empty());
            damaged += 1;
        },
    );
    assert_eq!((c.records, c.damaged), (records, damaged));
    if let Ok(b) = decode_block(bytes) {
        assert!(b.len <= bytes.len());
    }
    if let Ok(r) = CaptureReader::new(bytes) {
        for f in r.flatten() {
            if let Ok(capture::Packet::Udp { payload, .. }) =
                capture::udp_payload(f.linktype, f.data)
            {
                decode_stream(payload, |_, r| round_trip(&r), |_| {});
            }
        }
    }
    records
}

fn round_trip(r: &Record) {
    match r {
        // A record of skipped items only has nothing to re-encode.
        Record::Cat048(rec)
            if (Cat048Record {
                skipped_items: 0,
                ..*rec
            }) == Cat048Record::default() => {}
        Record::Cat034(rec)
            if (Cat034Record {
                skipped_items: 0,
                ..*rec
            }) == Cat034Record::default() => {}
        Record::Cat048(rec) => {
            let mut v = Vec::new();
            cat048::encode_record(rec, &mut v);
            let (back, n) = cat048::decode_record(&v).unwrap();
            assert_eq!(
                (back, n),
                (
                    Cat048Record {
                        skipped_items: 0,
                        ..*rec
                    },
                    v.len()
                )
            );
        }
        Record::Cat034(rec) => {
            let mut v = Vec::new();
            cat034::encode_record(rec, &mut v);
            let (back, n) = cat034::decode_record(&v).unwrap();
            assert_eq!(
                (back, n),
                (
                    Cat034Record {
                        skipped_items: 0,
                        ..*rec
                    },
                    v.len()
                )
            );
        }
    }
}

fn arb_cat048() -> impl Strategy<Value = Cat048Record> {
    let desc = (0u8..8, any::<[bool; 9]>(), 0u8..4).prop_map(|(typ, b, foe_fri)| Descriptor {
        typ,
        sim: b[0],
        rdp: b[1],
        spi: b[2],
        rab: b[3],
        tst: b[4],
        err: b[5],
        xpp: b[6],
        me: b[7],
        mi: b[8],
        foe_fri,
    });
    let pc = any::<[Option<u8>; 7]>().prop_map(|v| PlotCharacteristics {
        srl: v[0],
        srr: v[1],
        sam: v[2].map(|x| x as i8),
        prl: v[3],
        pam: v[4].map(|x| x as i8),
        rpd: v[5].map(|x| x as i8),
        apd: v[6].map(|x| x as i8),
    });
    (
        (
            proptest::option::of(any::<(u8, u8)>()),
            proptest::option::of(0u32..86_400 * 128),
            proptest::option::of(desc),
            proptest::option::of(any::<(u16, u16)>()),
            proptest::option::of((0u16..4096, any::<[bool; 3]>())),
            proptest::option::of((-8192i16..8192, any::<[bool; 2]>())),
        ),
        (
            proptest::option::of(pc),
            proptest::option::of(0u32..1 << 24),
            proptest::option::of(any::<[u8; 8]>()),
            proptest::option::of(0u16..4096),
            proptest::option::of(any::<(u16, u16)>()),
        ),
    )
        .prop_map(
            |((source, tod, descriptor, pos, m3a, fl), (pc, aa, id, tn, vel))| Cat048Record {
                source,
                time_of_day: tod,
                descriptor,
                rho: pos.map(|p| p.0),
                theta: pos.map(|p| p.1),
                mode3a: m3a.map(|(code, b)| Mode3A {
                    code,
                    v: b[0],
                    g: b[1],
                    l: b[2],
                }),
                flight_level: fl.map(|(q, b)| FlightLevel {
                    quarter_fl: q,
                    v: b[0],
                    g: b[1],
                }),
                plot_characteristics: pc,
                aircraft_address: aa,
                aircraft_id: id.map(|c| AircraftId(c.map(|x| x & 0x3F))),
                track_number: tn,
                velocity: vel.map(|(g, h)| PolarVelocity {
                    ground_speed: g,
                    heading: h,
                }),
                skipped_items: 0,
            },
        )
        // An empty record has no encoding (its FSPEC would be empty).
        .prop_filter("non-empty", |r| *r != Cat048Record::default())
}

fn arb_cat034() -> impl Strategy<Value = Cat034Record> {
    (
        any::<(u8, u8)>(),
        proptest::option::of(any::<u8>()),
        proptest::option::of(0u32..86_400 * 128),
        proptest::option::of(any::<u8>()),
        proptest::option::of(any::<u16>()),
        proptest::option::of((
            any::<i16>(),
            -(1i32 << 23)..(1 << 23),
            -(1i32 << 23)..(1 << 23),
        )),
        proptest::option::of(any::<(i8, i8)>()),
    )
        .prop_map(|(src, mt, tod, sec, rot, pos, col)| Cat034Record {
            source: Some(src),
            message_type: mt,
            time_of_day: tod,
            sector_number: sec,
            antenna_rotation_period: rot,
            source_position: pos.map(|(h, lat, lon)| SourcePosition {
                height_m: h,
                lat,
                lon,
            }),
            collimation_error: col,
            skipped_items: 0,
        })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, ..ProptestConfig::default() })]

    #[test]
    fn records_round_trip(r48 in proptest::collection::vec(arb_cat048(), 1..40),
                          r34 in proptest::collection::vec(arb_cat034(), 0..5)) {
        let mut bytes = encode_cat048(&r48);
        if !r34.is_empty() {
            bytes.extend(encode_cat034(&r34));
        }
        let mut got = Vec::new();
        decode_stream(&bytes, |_, r| got.push(r), |d| panic!("{d:?}"));
        let want: Vec<Record> = r48.iter().map(|r| Record::Cat048(*r))
            .chain(r34.iter().map(|r| Record::Cat034(*r))).collect();
        prop_assert_eq!(got, want);
    }

    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..600)) {
        exercise(&bytes);
    }

    #[test]
    fn random_blocks_never_panic(cat in prop_oneof![Just(48u8), Just(34u8)],
                                 body in proptest::collection::vec(any::<u8>(), 0..300)) {
        let mut bytes = vec![cat, 0, 0];
        bytes.extend(&body);
        let n = bytes.len() as u16;
        bytes[1..3].copy_from_slice(&n.to_be_bytes());
        exercise(&bytes);
    }

    #[test]
    fn mutated_streams_never_panic(r48 in proptest::collection::vec(arb_cat048(), 1..20),
                                   flips in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..6),
                                   cut in any::<prop::sample::Index>()) {
        let mut bytes = encode_cat048(&r48);
        let pcap = capture::write_pcap([(1_000, bytes.as_slice())], 8600);
        let mut variants = vec![bytes.clone(), pcap.clone()];
        for (i, v) in &flips {
            let k = i.index(bytes.len());
            bytes[k] ^= v | 1;
        }
        variants.push(bytes.clone());
        let mut p2 = pcap.clone();
        for (i, v) in &flips {
            let k = i.index(p2.len());
            p2[k] ^= v | 1;
        }
        variants.push(p2);
        variants.push(pcap[..cut.index(pcap.len())].to_vec());
        for v in variants {
            exercise(&v);
        }
    }
}

#[test]
fn fuzz_corpus_decodes() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/fuzz/corpus/asterix_decode");
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .expect("fuzz corpus committed")
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    assert!(files.len() >= 8, "corpus has {} files", files.len());
    let mut records = 0;
    for f in files {
        records += exercise(&std::fs::read(&f).unwrap());
    }
    assert!(records > 0, "no corpus file holds a decodable record");
}
