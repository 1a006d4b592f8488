//! Files that carry ASTERIX: raw concatenated data blocks, pcap and pcapng
//! captures of UDP datagrams, and MCAP channels of schema `radalign.Asterix`.
//! Turns each into payloads (source offset, capture time, bytes of one or
//! more data blocks), and writes each from datagrams. Decodes no ASTERIX.

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::path::Path;

use super::capture::{self, CaptureReader, Packet};

/// Schema name of MCAP channels whose messages are raw ASTERIX data blocks
/// (one or more, concatenated). Message encoding `asterix`; the schema's
/// encoding is `asterix` too and its data a one-line description.
pub const SCHEMA_NAME: &str = "radalign.Asterix";
pub const MESSAGE_ENCODING: &str = "asterix";
const SCHEMA_TEXT: &[u8] =
    b"EUROCONTROL ASTERIX data blocks (CAT048 ed. 1.21-1.32, CAT034 ed. 1.27-1.29), concatenated";

const MCAP_MAGIC: &[u8] = b"\x89MCAP0\r\n";

/// How a file carries its data blocks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Framing {
    /// Concatenated data blocks, nothing else (`.ast`, `.raw`); no
    /// capture times.
    Raw,
    Pcap,
    Pcapng,
    Mcap,
}

impl Framing {
    pub fn name(self) -> &'static str {
        match self {
            Framing::Raw => "raw",
            Framing::Pcap => "pcap",
            Framing::Pcapng => "pcapng",
            Framing::Mcap => "mcap",
        }
    }

    /// Whether payloads carry capture timestamps.
    pub fn has_capture_times(self) -> bool {
        !matches!(self, Framing::Raw)
    }
}

impl std::str::FromStr for Framing {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "raw" | "ast" => Ok(Framing::Raw),
            "pcap" => Ok(Framing::Pcap),
            "pcapng" => Ok(Framing::Pcapng),
            "mcap" => Ok(Framing::Mcap),
            _ => Err(format!(
                "unknown ASTERIX framing {s:?} (raw, pcap, pcapng, mcap)"
            )),
        }
    }
}

/// The framing a file's first bytes announce; anything that is not a
/// capture or MCAP magic is taken as raw data blocks.
pub fn detect_framing_bytes(head: &[u8]) -> Framing {
    if head.starts_with(MCAP_MAGIC) {
        return Framing::Mcap;
    }
    match capture::sniff(head) {
        Some(capture::CaptureFormat::Pcap) => Framing::Pcap,
        Some(capture::CaptureFormat::Pcapng) => Framing::Pcapng,
        None => Framing::Raw,
    }
}

/// Reads the first bytes of `path` and detects its framing.
pub fn detect_framing(path: &Path) -> std::io::Result<Framing> {
    use std::io::Read;
    let mut head = [0u8; 8];
    let mut f = std::fs::File::open(path)?;
    let mut n = 0;
    while n < head.len() {
        let k = f.read(&mut head[n..])?;
        if k == 0 {
            break;
        }
        n += k;
    }
    Ok(detect_framing_bytes(&head[..n]))
}

/// Bytes of one or more data blocks from one datagram, MCAP message or a
/// whole raw file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Payload<'a> {
    /// Where the payload's bytes start in the file (for MCAP, whose
    /// messages may be compressed: the message's ordinal).
    pub source_offset: u64,
    /// Capture (reception) time, ns since the Unix epoch, if the framing has one.
    pub capture_time_ns: Option<i64>,
    pub bytes: Cow<'a, [u8]>,
}

/// What reading a file's framing produced, in file order.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum FramingEvent<'a> {
    Payload(Payload<'a>),
    /// A frame or message that does not carry ASTERIX (not UDP, another
    /// MCAP schema): counted, not an error.
    Skipped {
        offset: u64,
        what: String,
    },
    /// A damaged frame or file; `fatal` ones end the file.
    Fault {
        offset: u64,
        reason: String,
        fatal: bool,
    },
}

/// A whole file in memory, with its framing.
#[derive(Debug, Clone)]
pub struct AsterixReader {
    data: Vec<u8>,
    framing: Framing,
}

impl AsterixReader {
    pub fn open(path: &Path) -> std::io::Result<Self> {
        Ok(Self::from_bytes(std::fs::read(path)?))
    }

    /// Framing detected from the bytes.
    pub fn from_bytes(data: Vec<u8>) -> Self {
        let framing = detect_framing_bytes(&data);
        AsterixReader { data, framing }
    }

    pub fn with_framing(data: Vec<u8>, framing: Framing) -> Self {
        AsterixReader { data, framing }
    }

    pub fn framing(&self) -> Framing {
        self.framing
    }

    pub fn bytes(&self) -> &[u8] {
        &self.data
    }

    /// Calls `f` with every payload, skip and fault, in file order.
    pub fn for_each(&self, mut f: impl FnMut(FramingEvent<'_>)) {
        match self.framing {
            Framing::Raw => {
                if !self.data.is_empty() {
                    f(FramingEvent::Payload(Payload {
                        source_offset: 0,
                        capture_time_ns: None,
                        bytes: Cow::Borrowed(&self.data),
                    }))
                }
            }
            Framing::Pcap | Framing::Pcapng => self.captures(&mut f),
            Framing::Mcap => self.mcap(&mut f),
        }
    }

    fn captures(&self, f: &mut impl FnMut(FramingEvent<'_>)) {
        let reader = match CaptureReader::new(&self.data) {
            Ok(r) => r,
            Err(e) => {
                return f(FramingEvent::Fault {
                    offset: 0,
                    reason: e.to_string(),
                    fatal: true,
                })
            }
        };
        for item in reader {
            let frame = match item {
                Ok(fr) => fr,
                Err(e) => {
                    f(FramingEvent::Fault {
                        offset: e.offset,
                        reason: e.error.to_string(),
                        fatal: e.fatal,
                    });
                    continue;
                }
            };
            if (frame.data.len() as u64) < frame.orig_len as u64 {
                f(FramingEvent::Fault {
                    offset: frame.offset,
                    reason: capture::CaptureError::SnapTruncated.to_string(),
                    fatal: false,
                });
                continue;
            }
            match capture::udp_payload(frame.linktype, frame.data) {
                Ok(Packet::Udp { payload, .. }) => {
                    // Offset of the payload: where its bytes sit in the file.
                    let start = payload.as_ptr() as usize - self.data.as_ptr() as usize;
                    f(FramingEvent::Payload(Payload {
                        source_offset: start as u64,
                        capture_time_ns: frame.time_ns,
                        bytes: Cow::Borrowed(payload),
                    }))
                }
                Ok(Packet::Other) => f(FramingEvent::Skipped {
                    offset: frame.offset,
                    what: "frame is not UDP over IP".into(),
                }),
                Err(e) => f(FramingEvent::Fault {
                    offset: frame.offset,
                    reason: e.to_string(),
                    fatal: false,
                }),
            }
        }
    }

    fn mcap(&self, f: &mut impl FnMut(FramingEvent<'_>)) {
        let stream = match mcap::MessageStream::new(&self.data) {
            Ok(s) => s,
            Err(e) => {
                return f(FramingEvent::Fault {
                    offset: 0,
                    reason: format!("MCAP: {e}"),
                    fatal: true,
                })
            }
        };
        for (ordinal, m) in stream.enumerate() {
            let m = match m {
                Ok(m) => m,
                Err(e) => {
                    // The stream reports a cut or damaged end after the last
                    // complete message; nothing after it can be read.
                    return f(FramingEvent::Fault {
                        offset: ordinal as u64,
                        reason: format!("MCAP: {e}"),
                        fatal: true,
                    });
                }
            };
            let schema = m
                .channel
                .schema
                .as_ref()
                .map(|s| s.name.as_str())
                .unwrap_or("");
            if schema != SCHEMA_NAME {
                f(FramingEvent::Skipped {
                    offset: ordinal as u64,
                    what: format!("MCAP message of schema {schema:?}"),
                });
                continue;
            }
            let Ok(t) = i64::try_from(m.log_time) else {
                f(FramingEvent::Fault {
                    offset: ordinal as u64,
                    reason: format!("MCAP log_time {} is past the year 2262", m.log_time),
                    fatal: false,
                });
                continue;
            };
            f(FramingEvent::Payload(Payload {
                source_offset: ordinal as u64,
                capture_time_ns: Some(t),
                bytes: Cow::Owned(m.data.into_owned()),
            }));
        }
    }
}

/// One datagram (or MCAP message) to write: reception time and bytes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Datagram {
    pub time_ns: i64,
    /// Topic for MCAP output (e.g. `/asterix/R1`); other framings ignore it.
    pub topic: String,
    pub bytes: Vec<u8>,
}

/// UDP port the capture writers put in their frames (a common ASTERIX
/// feed port; only a label in a file).
pub const DEFAULT_UDP_PORT: u16 = 8600;

/// Encodes datagrams in `framing` (raw: concatenated, times lost).
pub fn encode_recording(framing: Framing, datagrams: &[Datagram]) -> Result<Vec<u8>, String> {
    let it = || datagrams.iter().map(|d| (d.time_ns, d.bytes.as_slice()));
    match framing {
        Framing::Raw => Ok(datagrams
            .iter()
            .flat_map(|d| d.bytes.iter().copied())
            .collect()),
        Framing::Pcap => Ok(capture::write_pcap(it(), DEFAULT_UDP_PORT)),
        Framing::Pcapng => Ok(capture::write_pcapng(it(), DEFAULT_UDP_PORT)),
        Framing::Mcap => encode_mcap(datagrams).map_err(|e| format!("MCAP: {e}")),
    }
}

fn encode_mcap(datagrams: &[Datagram]) -> mcap::McapResult<Vec<u8>> {
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        // Small chunks: a cut file loses less.
        .chunk_size(Some(64 * 1024))
        .library(concat!("radalign ", env!("CARGO_PKG_VERSION")))
        .create(std::io::Cursor::new(Vec::new()))?;
    let schema = w.add_schema(SCHEMA_NAME, MESSAGE_ENCODING, SCHEMA_TEXT)?;
    let mut channels: BTreeMap<&str, u16> = BTreeMap::new();
    let mut seq: BTreeMap<u16, u32> = BTreeMap::new();
    for d in datagrams {
        let topic = if d.topic.is_empty() {
            "/asterix"
        } else {
            d.topic.as_str()
        };
        let id = match channels.get(topic) {
            Some(&id) => id,
            None => {
                let id = w.add_channel(schema, topic, MESSAGE_ENCODING, &BTreeMap::new())?;
                channels.insert(topic, id);
                id
            }
        };
        let s = seq.entry(id).or_insert(0);
        *s += 1;
        let t = d.time_ns.max(0) as u64;
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: id,
                sequence: *s,
                log_time: t,
                publish_time: t,
            },
            &d.bytes,
        )?;
    }
    w.finish()?;
    Ok(w.into_inner().into_inner())
}

/// Writes datagrams to `path` in `framing`, atomically.
pub fn write_recording(
    path: &Path,
    framing: Framing,
    datagrams: &[Datagram],
) -> std::io::Result<()> {
    let bytes = encode_recording(framing, datagrams).map_err(std::io::Error::other)?;
    crate::util::write_atomic(path, &bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grams() -> Vec<Datagram> {
        (0..4)
            .map(|i| Datagram {
                time_ns: 1_000_000_000 * i + 5,
                topic: format!("/asterix/R{}", i % 2),
                bytes: vec![48, 0, 3 + (i as u8 % 2), 9][..3 + (i as usize % 2)].to_vec(),
            })
            .collect()
    }

    fn payloads(r: &AsterixReader) -> Vec<(Option<i64>, Vec<u8>)> {
        let mut out = Vec::new();
        r.for_each(|e| match e {
            FramingEvent::Payload(p) => out.push((p.capture_time_ns, p.bytes.into_owned())),
            other => panic!("{other:?}"),
        });
        out
    }

    #[test]
    fn every_framing_round_trips() {
        let g = grams();
        for framing in [Framing::Pcap, Framing::Pcapng, Framing::Mcap] {
            let bytes = encode_recording(framing, &g).unwrap();
            let r = AsterixReader::from_bytes(bytes);
            assert_eq!(r.framing(), framing);
            let want: Vec<_> = g
                .iter()
                .map(|d| (Some(d.time_ns), d.bytes.clone()))
                .collect();
            assert_eq!(payloads(&r), want, "{framing:?}");
        }
        let raw = encode_recording(Framing::Raw, &g).unwrap();
        let r = AsterixReader::from_bytes(raw.clone());
        assert_eq!(r.framing(), Framing::Raw);
        assert_eq!(payloads(&r), vec![(None, raw)]);
    }

    #[test]
    fn mcap_other_schemas_skipped_and_cut_files_reported() {
        let mut w = mcap::WriteOptions::new()
            .compression(None)
            .create(std::io::Cursor::new(Vec::new()))
            .unwrap();
        let s = w
            .add_schema("radalign.Sensor", "jsonschema", b"{}")
            .unwrap();
        let c = w
            .add_channel(s, "/sensors", "json", &BTreeMap::new())
            .unwrap();
        let a = w
            .add_schema(SCHEMA_NAME, MESSAGE_ENCODING, SCHEMA_TEXT)
            .unwrap();
        let ca = w
            .add_channel(a, "/asterix", MESSAGE_ENCODING, &BTreeMap::new())
            .unwrap();
        for (i, ch) in [c, ca, ca].into_iter().enumerate() {
            let h = mcap::records::MessageHeader {
                channel_id: ch,
                sequence: i as u32,
                log_time: 7,
                publish_time: 7,
            };
            w.write_to_known_channel(&h, &[48, 0, 3]).unwrap();
        }
        w.finish().unwrap();
        let bytes = w.into_inner().into_inner();
        let mut kinds = Vec::new();
        AsterixReader::from_bytes(bytes.clone()).for_each(|e| {
            kinds.push(match e {
                FramingEvent::Payload(_) => 'p',
                FramingEvent::Skipped { .. } => 's',
                FramingEvent::Fault { .. } => 'f',
            })
        });
        assert_eq!(kinds, vec!['s', 'p', 'p']);
        // Cut in the summary: the messages still come, then one fault.
        let mut kinds = Vec::new();
        AsterixReader::from_bytes(bytes[..bytes.len() - 30].to_vec()).for_each(|e| {
            kinds.push(match e {
                FramingEvent::Payload(_) => 'p',
                FramingEvent::Skipped { .. } => 's',
                FramingEvent::Fault { fatal, .. } => {
                    assert!(fatal);
                    'f'
                }
            })
        });
        assert_eq!(kinds.last(), Some(&'f'));
        assert!(kinds.iter().filter(|&&k| k == 'p').count() <= 2);
    }
}
