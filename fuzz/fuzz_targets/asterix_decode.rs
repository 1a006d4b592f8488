//! Fuzz target: any bytes, read as raw data blocks, as one block and as a
//! pcap/pcapng capture, must decode to records or errors, never a panic;
//! and every CAT048/CAT034 record decoded must survive encode -> decode.
#![no_main]

use libfuzzer_sys::fuzz_target;

use radalign_asterix::{capture, codec};

fn check_round_trip(r: codec::Record) {
    match r {
        // A record of skipped items only has nothing to re-encode.
        codec::Record::Cat048(rec)
            if (codec::Cat048Record {
                skipped_items: 0,
                ..rec
            }) == Default::default() => {}
        codec::Record::Cat034(rec)
            if (codec::Cat034Record {
                skipped_items: 0,
                ..rec
            }) == Default::default() => {}
        codec::Record::Cat048(rec) => {
            let mut v = Vec::new();
            codec::cat048::encode_record(&rec, &mut v);
            let (back, n) =
                codec::cat048::decode_record(&v).expect("re-encoded CAT048 record decodes");
            assert_eq!(n, v.len());
            assert_eq!(
                back,
                codec::Cat048Record {
                    skipped_items: 0,
                    ..rec
                }
            );
        }
        codec::Record::Cat034(rec) => {
            let mut v = Vec::new();
            codec::cat034::encode_record(&rec, &mut v);
            let (back, n) =
                codec::cat034::decode_record(&v).expect("re-encoded CAT034 record decodes");
            assert_eq!(n, v.len());
            assert_eq!(
                back,
                codec::Cat034Record {
                    skipped_items: 0,
                    ..rec
                }
            );
        }
    }
}

fn stream(bytes: &[u8]) {
    let mut damaged = 0usize;
    let c = codec::decode_stream(
        bytes,
        |_, r| check_round_trip(r),
        |d| {
            assert!(d.offset + d.bytes <= bytes.len());
            damaged += 1;
        },
    );
    assert_eq!(c.damaged, damaged);
}

fuzz_target!(|data: &[u8]| {
    stream(data);
    if let Ok(b) = codec::decode_block(data) {
        assert!(b.len <= data.len());
    }
    if let Ok(reader) = capture::CaptureReader::new(data) {
        for frame in reader.flatten() {
            if let Ok(capture::Packet::Udp { payload, .. }) =
                capture::udp_payload(frame.linktype, frame.data)
            {
                stream(payload);
            }
        }
    }
});
