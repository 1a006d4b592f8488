//! ASTERIX decoding throughput: ~1 M typical Mode S CAT048 records (13
//! items each, I048/170 and I048/230 skipped by their length rules) in
//! 1400-byte data blocks, decoded to records; and the same through the
//! whole input stage (pcap framing, time resolution, plot validation).
//! Run: `cargo bench -j 2 --bench asterix`. Reports records/s.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};

use radalign::ingest::asterix::codec::cat048::{
    self, AircraftId, Cat048Record, Descriptor, FlightLevel, Mode3A, PlotCharacteristics,
    PolarVelocity, RawItem,
};
use radalign::ingest::asterix::codec::{decode_stream, BlockWriter, Record};
use radalign::ingest::asterix::framing::{encode_recording, AsterixReader, Datagram, Framing};
use radalign::ingest::asterix::sensors::{SacSicEntry, SacSicMap};
use radalign::ingest::asterix::stage::{decode_asterix, AsterixOptions};

const RECORDS: usize = 1_000_000;
const DAY0_NS: i64 = 19_844 * 86_400_000_000_000;

fn record(i: usize) -> Cat048Record {
    let i32_ = i as u32;
    Cat048Record {
        source: Some((25, 1 + (i % 4) as u8)),
        time_of_day: Some((36_000 * 128 + i32_ / 8) % (86_400 * 128)),
        descriptor: Some(Descriptor {
            typ: 5,
            ..Default::default()
        }),
        rho: Some(1000 + (i32_.wrapping_mul(2654435761) % 60_000) as u16),
        theta: Some((i32_.wrapping_mul(40503) % 65_536) as u16),
        mode3a: Some(Mode3A {
            code: (i % 4096) as u16,
            ..Default::default()
        }),
        flight_level: Some(FlightLevel {
            quarter_fl: (i % 1400) as i16,
            v: false,
            g: false,
        }),
        plot_characteristics: Some(PlotCharacteristics {
            srl: Some(40),
            srr: Some(9),
            sam: Some(-70),
            ..Default::default()
        }),
        aircraft_address: Some(0x3C0000 | (i as u32 % 0xFFFF)),
        aircraft_id: AircraftId::from_text("DLH65A"),
        track_number: Some((i % 4096) as u16),
        velocity: Some(PolarVelocity {
            ground_speed: 1977,
            heading: 22573,
        }),
        skipped_items: 0,
    }
}

/// Datagram-sized blocks of `RECORDS` records.
fn datagrams() -> Vec<Vec<u8>> {
    let extra = [
        RawItem {
            frn: 14,
            bytes: vec![0x40],
        },
        RawItem {
            frn: 21,
            bytes: vec![0x20, 0xF5],
        },
    ];
    let mut out = Vec::new();
    let mut w = BlockWriter::new(cat048::CATEGORY, 1400);
    let mut scratch = Vec::new();
    let mut len = 3;
    for i in 0..RECORDS {
        scratch.clear();
        cat048::encode_record_with(&record(i), &extra, &mut scratch);
        if len + scratch.len() > 1400 {
            out.push(w.finish());
            len = 3;
        }
        w.push_with(|v| v.extend_from_slice(&scratch));
        len += scratch.len();
    }
    out.push(w.finish());
    out
}

fn bench(c: &mut Criterion) {
    let grams = datagrams();
    let raw: Vec<u8> = grams.concat();
    let mut g = c.benchmark_group("asterix");
    g.sample_size(10);
    g.throughput(Throughput::Elements(RECORDS as u64));
    g.bench_function("decode_cat048_1M_records", |b| {
        b.iter(|| {
            let mut n = 0usize;
            let mut sum = 0u64;
            decode_stream(
                black_box(&raw),
                |_, r| {
                    if let Record::Cat048(r) = r {
                        n += 1;
                        sum += r.rho.unwrap_or(0) as u64;
                    }
                },
                |d| panic!("{d:?}"),
            );
            assert_eq!(n, RECORDS);
            black_box(sum)
        })
    });
    let dg: Vec<Datagram> = grams
        .iter()
        .enumerate()
        .map(|(k, bytes)| Datagram {
            time_ns: DAY0_NS + 36_000_000_000_000 + k as i64 * 1_000_000,
            topic: String::new(),
            bytes: bytes.clone(),
        })
        .collect();
    let pcap = AsterixReader::from_bytes(encode_recording(Framing::Pcap, &dg).unwrap());
    let entries: Vec<SacSicEntry> = (1..=4)
        .map(|s| SacSicEntry {
            id: format!("R{s}"),
            sac: 25,
            sic: s,
        })
        .collect();
    let map = SacSicMap::new(&entries, "bench").unwrap();
    let ids: Vec<String> = (1..=4).map(|s| format!("R{s}")).collect();
    let opts = AsterixOptions {
        map: &map,
        sensor_ids: &ids,
        date: None,
        editions: &[],
    };
    g.bench_function("pcap_to_validated_plots_1M_records", |b| {
        b.iter(|| {
            let out = decode_asterix(&pcap, "bench.pcap", &opts).unwrap();
            assert_eq!(out.plots.len(), RECORDS);
            black_box(out.plots.len())
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
