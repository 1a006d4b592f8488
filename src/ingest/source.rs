//! Record-level MCAP reading with recovery, on the mcap crate's sans-io
//! `LinearReader`. The outer pass hands chunk records over whole (not
//! decompressed) so that chunks can be decoded in parallel and a corrupt
//! chunk costs only itself; `decode_chunk` then decompresses one chunk,
//! streamed into a buffer that grows with its output, and splits it. Every length read from the file is
//! checked against a limit before anything is allocated for it.

use mcap::records::op;
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use mcap::McapError;
use std::io::Read;

/// One unit of work, in file order.
pub(crate) enum Unit {
    /// The body of a chunk record (compressed), with its ordinal in the file.
    Chunk { index: u64, body: Vec<u8> },
    /// Consecutive top-level Schema / Channel / Message records.
    Loose(Records),
}

/// Records laid out in one buffer: `(opcode, start, len)` into `data`.
#[derive(Default)]
pub(crate) struct Records {
    pub data: Vec<u8>,
    pub spans: Vec<(u8, usize, usize)>,
}

impl Records {
    fn push(&mut self, opcode: u8, body: &[u8]) {
        let start = self.data.len();
        self.data.extend_from_slice(body);
        self.spans.push((opcode, start, body.len()));
    }
    pub(crate) fn get(&self, i: usize) -> (u8, &[u8]) {
        let (op, s, l) = self.spans[i];
        (op, &self.data[s..s + l])
    }
    pub(crate) fn len(&self) -> usize {
        self.spans.len()
    }
}

/// How reading a file ended.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum End {
    /// Footer and end magic read.
    Complete,
    /// The file stops inside a record or before its footer.
    Truncated,
    /// A record that cannot be read; nothing after it can be located.
    Broken { reason: String },
}

/// Why a file is not read at all.
#[derive(Debug)]
pub(crate) enum OpenError {
    Io(std::io::Error),
    NotMcap(String),
}

/// Streams a file's records in batches of units.
pub(crate) struct OuterReader<R: Read> {
    input: R,
    reader: LinearReader,
    /// Chunk records handed out so far.
    pub chunks: u64,
    pub end: Option<End>,
    /// Top-level records since the last chunk, not yet handed out.
    loose: Records,
    started: bool,
    pub bytes_read: u64,
}

const READ_BLOCK: usize = 1 << 20;

/// The uncompressed size a chunk record declares (after its two u64 times),
/// saturated to `usize`; 0 for a record too short to say.
fn declared_uncompressed(chunk: &[u8]) -> usize {
    chunk
        .get(16..24)
        .map(|b| u64::from_le_bytes(b.try_into().expect("8 bytes")))
        .map_or(0, |n| usize::try_from(n).unwrap_or(usize::MAX))
}

impl<R: Read> OuterReader<R> {
    pub(crate) fn new(input: R, record_limit: usize) -> Self {
        let opts = LinearReaderOptions::default()
            .with_emit_chunks(true)
            .with_record_length_limit(record_limit);
        OuterReader {
            input,
            reader: LinearReader::new_with_options(opts),
            chunks: 0,
            end: None,
            loose: Records::default(),
            started: false,
            bytes_read: 0,
        }
    }

    /// Next units, up to about `max_bytes` of record data; empty at the end
    /// (then `end` says how the file ended). I/O errors are returned;
    /// format errors end the file.
    pub(crate) fn next_batch(&mut self, max_bytes: usize) -> Result<Vec<Unit>, OpenError> {
        let mut units = Vec::new();
        let mut bytes = 0usize;
        while self.end.is_none() && bytes < max_bytes {
            let Some(event) = self.reader.next_event() else {
                self.end = Some(End::Complete);
                break;
            };
            match event {
                Ok(LinearReadEvent::ReadRequest(_)) => {
                    // Read in blocks whatever the record claims: the buffer
                    // grows with the data that arrive, not with a length
                    // field (a truncated file claiming 250 MiB costs its
                    // own size).
                    let buf = self.reader.insert(READ_BLOCK);
                    let n = loop {
                        match self.input.read(buf) {
                            Ok(n) => break n,
                            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                            Err(e) => return Err(OpenError::Io(e)),
                        }
                    };
                    self.bytes_read += n as u64;
                    self.reader.notify_read(n);
                }
                Ok(LinearReadEvent::Record { opcode, data }) => {
                    self.started = true;
                    match opcode {
                        op::CHUNK => {
                            if self.loose.len() > 0 {
                                units.push(Unit::Loose(std::mem::take(&mut self.loose)));
                            }
                            // A batch is decompressed at once: its budget
                            // counts what the chunks will take decompressed
                            // (a bomb of tiny chunks would otherwise hold
                            // gigabytes in flight).
                            bytes = bytes.saturating_add(batch_cost(data));
                            units.push(Unit::Chunk {
                                index: self.chunks,
                                body: data.to_vec(),
                            });
                            self.chunks += 1;
                        }
                        op::SCHEMA | op::CHANNEL | op::MESSAGE => {
                            bytes += data.len();
                            self.loose.push(opcode, data);
                        }
                        // Indexes, statistics, attachments, metadata: not needed.
                        _ => {}
                    }
                }
                Err(McapError::BadMagic) if !self.started => {
                    return Err(OpenError::NotMcap("bad magic: not an MCAP file".into()));
                }
                Err(McapError::UnexpectedEof) => self.end = Some(End::Truncated),
                Err(e) => {
                    self.end = Some(End::Broken {
                        reason: e.to_string(),
                    })
                }
            }
        }
        if self.loose.len() > 0 {
            units.push(Unit::Loose(std::mem::take(&mut self.loose)));
        }
        Ok(units)
    }
}

/// What the summary section offers to read a file on past a record that
/// cannot be read: its schema and channel records (for channels defined
/// only in the part that is lost) and every indexed chunk's offset and
/// record length, in file order.
pub(crate) struct Resume {
    pub definitions: Records,
    pub chunks: Vec<(u64, u64)>,
}

const FOOTER_AND_MAGIC: u64 = 1 + 8 + 8 + 8 + 4 + 8;

/// Reads the footer and summary section of `f` (`Ok(None)`: the file has
/// no summary). Lengths are checked against the file and `limit`.
pub(crate) fn read_summary<F: Read + std::io::Seek>(
    f: &mut F,
    limit: usize,
) -> Result<Option<Resume>, String> {
    use std::io::SeekFrom;
    let io = |e: std::io::Error| e.to_string();
    let len = f.seek(SeekFrom::End(0)).map_err(io)?;
    if len < FOOTER_AND_MAGIC + 8 {
        return Ok(None);
    }
    let footer_at = len - FOOTER_AND_MAGIC;
    f.seek(SeekFrom::Start(footer_at)).map_err(io)?;
    let mut footer = [0u8; FOOTER_AND_MAGIC as usize];
    f.read_exact(&mut footer).map_err(io)?;
    if footer[0] != op::FOOTER || &footer[29..] != b"\x89MCAP0\r\n" {
        return Ok(None);
    }
    let summary_start = u64::from_le_bytes(footer[9..17].try_into().expect("8 bytes"));
    if summary_start == 0 {
        return Ok(None);
    }
    if summary_start > footer_at || footer_at - summary_start > limit as u64 {
        return Err(format!(
            "summary section at {summary_start} does not fit the file or the limit"
        ));
    }
    let mut data = vec![0u8; (footer_at - summary_start) as usize];
    f.seek(SeekFrom::Start(summary_start)).map_err(io)?;
    f.read_exact(&mut data).map_err(io)?;
    let mut definitions = Records::default();
    let mut chunks = Vec::new();
    for_each_record(
        &data,
        "summary section ends inside a record",
        |opcode, span| {
            let body = &data[span];
            match opcode {
                op::SCHEMA | op::CHANNEL => definitions.push(opcode, body),
                op::CHUNK_INDEX => {
                    let field = |i: usize| {
                        body.get(i * 8..i * 8 + 8)
                            .map(|b| u64::from_le_bytes(b.try_into().expect("8 bytes")))
                            .ok_or("chunk index record too short")
                    };
                    chunks.push((field(2)?, field(3)?));
                }
                _ => {}
            }
            Ok(())
        },
    )?;
    chunks.sort_unstable();
    Ok(Some(Resume {
        definitions,
        chunks,
    }))
}

/// The body of the chunk record an index entry points at, checked to be a
/// chunk of the indexed length within `limit`.
pub(crate) fn read_chunk_at<F: Read + std::io::Seek>(
    f: &mut F,
    offset: u64,
    length: u64,
    limit: usize,
) -> Result<Vec<u8>, String> {
    let io = |e: std::io::Error| format!("indexed chunk at {offset}: {e}");
    f.seek(std::io::SeekFrom::Start(offset)).map_err(io)?;
    let mut h = [0u8; 9];
    f.read_exact(&mut h).map_err(io)?;
    let body_len = u64::from_le_bytes(h[1..9].try_into().expect("8 bytes"));
    if h[0] != op::CHUNK || length != body_len.saturating_add(9) {
        return Err(format!(
            "no chunk record of the indexed length {length} at offset {offset}"
        ));
    }
    if body_len > limit as u64 {
        return Err(format!(
            "chunk record of {body_len} bytes at offset {offset}, over the limit of {limit}"
        ));
    }
    let mut body = Vec::new();
    f.take(body_len).read_to_end(&mut body).map_err(io)?;
    if body.len() as u64 != body_len {
        return Err(format!("chunk at offset {offset} ends early"));
    }
    Ok(body)
}

/// The size a chunk takes in a batch's budget (see `OuterReader::next_batch`).
pub(crate) fn batch_cost(body: &[u8]) -> usize {
    body.len().max(declared_uncompressed(body))
}

/// Decompresses one chunk (checking its length and CRC before yielding
/// anything) and splits it into records. `limit` bounds the decompressed
/// size, so every record inside is bounded too.
///
/// The decompression is streamed into a buffer that grows with the output:
/// a header that claims a large uncompressed size over a few bytes of data
/// costs those few bytes, not the claim (the mcap crate's reader reserves
/// the declared size up front).
pub(crate) fn decode_chunk(body: &[u8], limit: usize) -> Result<Records, String> {
    let head = ChunkHead::parse(body)?;
    if head.uncompressed > limit as u64 {
        return Err(format!(
            "chunk declares {} bytes uncompressed, over the limit of {limit}",
            head.uncompressed
        ));
    }
    let declared = head.uncompressed as usize;
    let data = match head.compression {
        "" => head.data.to_vec(),
        "zstd" => inflate(
            zstd::stream::read::Decoder::with_buffer(head.data).map_err(|e| e.to_string())?,
            declared,
            head.data.len(),
        )?,
        "lz4" => inflate(
            lz4::Decoder::new(head.data).map_err(|e| e.to_string())?,
            declared,
            head.data.len(),
        )?,
        other => return Err(format!("unsupported chunk compression {other:?}")),
    };
    if data.len() != declared {
        return Err(format!(
            "chunk holds {} bytes uncompressed, its header declares {declared}",
            data.len()
        ));
    }
    if head.crc != 0 {
        let calculated = crc32fast::hash(&data);
        if calculated != head.crc {
            return Err(format!(
                "chunk crc mismatch: saved {:#010x}, calculated {calculated:#010x}",
                head.crc
            ));
        }
    }
    split_records(data)
}

/// The fixed part of a chunk record's body, borrowed.
struct ChunkHead<'a> {
    uncompressed: u64,
    crc: u32,
    compression: &'a str,
    data: &'a [u8],
}

impl<'a> ChunkHead<'a> {
    fn parse(body: &'a [u8]) -> Result<ChunkHead<'a>, String> {
        let short = || "chunk record too short for its header".to_string();
        let u64_at = |at: usize| -> Result<u64, String> {
            body.get(at..at + 8)
                .map(|b| u64::from_le_bytes(b.try_into().expect("8 bytes")))
                .ok_or_else(short)
        };
        let uncompressed = u64_at(16)?;
        let crc = body
            .get(24..28)
            .map(|b| u32::from_le_bytes(b.try_into().expect("4 bytes")))
            .ok_or_else(short)?;
        let name_len = body
            .get(28..32)
            .map(|b| u32::from_le_bytes(b.try_into().expect("4 bytes")) as usize)
            .ok_or_else(short)?;
        let name_end = 32usize.checked_add(name_len).ok_or_else(short)?;
        let compression = std::str::from_utf8(body.get(32..name_end).ok_or_else(short)?)
            .map_err(|_| "chunk compression name is not UTF-8".to_string())?;
        let compressed = u64_at(name_end)?;
        let data = &body[name_end + 8..];
        if compressed != data.len() as u64 {
            return Err(format!(
                "chunk declares {compressed} compressed bytes, its record holds {}",
                data.len()
            ));
        }
        Ok(ChunkHead {
            uncompressed,
            crc,
            compression,
            data,
        })
    }
}

/// Reads a decompressor to its end, at most `declared + 1` bytes (one more
/// than declared shows a lying header without inflating a bomb further).
fn inflate(r: impl Read, declared: usize, compressed: usize) -> Result<Vec<u8>, String> {
    // A first guess that real chunks rarely outgrow and a bomb cannot abuse.
    let mut out = Vec::with_capacity(declared.min(compressed.saturating_mul(8)).min(1 << 24));
    r.take(declared as u64 + 1)
        .read_to_end(&mut out)
        .map_err(|e| format!("chunk does not decompress: {e}"))?;
    Ok(out)
}

/// Splits a chunk's uncompressed records (opcode, u64 length, body),
/// keeping the schema, channel and message records. The records stay in
/// the decompressed buffer (a large chunk is not held twice).
fn split_records(data: Vec<u8>) -> Result<Records, String> {
    let mut spans = Vec::new();
    for_each_record(&data, "chunk ends inside a record", |opcode, span| {
        if matches!(opcode, op::SCHEMA | op::CHANNEL | op::MESSAGE) {
            spans.push((opcode, span.start, span.len()));
        }
        Ok(())
    })?;
    Ok(Records { data, spans })
}

/// Calls `f` with each record's opcode and the span of its body in `data`,
/// a run of records laid out as MCAP writes them (opcode, u64 length,
/// body); `truncated` is the error when a length runs past the end.
fn for_each_record(
    data: &[u8],
    truncated: &str,
    mut f: impl FnMut(u8, std::ops::Range<usize>) -> Result<(), &'static str>,
) -> Result<(), String> {
    let mut at = 0usize;
    while at < data.len() {
        let h = data.get(at..at + 9).ok_or(truncated)?;
        let len = u64::from_le_bytes(h[1..9].try_into().expect("8 bytes"));
        let start = at + 9;
        let end = usize::try_from(len)
            .ok()
            .and_then(|l| start.checked_add(l))
            .filter(|&e| e <= data.len())
            .ok_or(truncated)?;
        f(h[0], start..end)?;
        at = end;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use radalign_testkit::{plot, sensor, Fixture, FixtureOptions};

    /// A batch's budget counts the chunks' decompressed sizes: with
    /// well-compressing chunks a batch holds few of them, never much more
    /// decompressed data than the budget plus one chunk.
    #[test]
    fn batches_are_bounded_by_decompressed_size() {
        let mut f = Fixture::in_memory(FixtureOptions {
            chunk_size: Some(64 * 1024),
            ..FixtureOptions::default()
        });
        f.sensor(&sensor("R1", 50.0, 8.0), 0);
        for i in 0..20_000i64 {
            f.plot(
                &plot(Some("R1"), 1_700_000_000_000_000_000 + i, 1e5, 10.0),
                i as u64,
            );
        }
        let bytes = f.into_bytes();
        let budget = 200 * 1024;
        let mut r = OuterReader::new(std::io::Cursor::new(bytes), 256 << 20);
        let mut batches = 0;
        loop {
            let units = r.next_batch(budget).unwrap();
            if units.is_empty() {
                break;
            }
            batches += 1;
            let (mut decompressed, mut largest) = (0usize, 0usize);
            for u in &units {
                if let Unit::Chunk { body, .. } = u {
                    let d = declared_uncompressed(body);
                    assert!(d > 2 * body.len(), "the fixture's chunks compress");
                    decompressed += d;
                    largest = largest.max(d);
                }
            }
            assert!(
                decompressed <= budget + largest,
                "{decompressed} in one batch"
            );
        }
        assert!(batches > 3, "{batches} batches");
    }

    /// The records of every chunk, as this module splits them, equal the
    /// mcap crate's own reading, for each compression; a header whose sizes
    /// do not match its data is refused before anything is inflated past it.
    #[test]
    fn chunks_decode_as_the_mcap_crate_reads_them() {
        use mcap::Compression;
        for compression in [None, Some(Compression::Zstd), Some(Compression::Lz4)] {
            let mut f = Fixture::in_memory(FixtureOptions {
                chunk_size: Some(8 * 1024),
                compression,
                ..FixtureOptions::default()
            });
            f.sensor(&sensor("R1", 50.0, 8.0), 0);
            for i in 0..2000i64 {
                f.plot(
                    &plot(Some("R1"), 1_700_000_000_000_000_000 + i, 1e5, 10.0),
                    i as u64,
                );
            }
            let bytes = f.into_bytes();
            let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
            let mut r = OuterReader::new(std::io::Cursor::new(&bytes), 1 << 20);
            let mut chunk = 0usize;
            loop {
                let units = r.next_batch(1 << 20).unwrap();
                if units.is_empty() {
                    break;
                }
                for u in units {
                    let Unit::Chunk { body, .. } = u else {
                        continue;
                    };
                    let recs = decode_chunk(&body, 1 << 20).unwrap();
                    let theirs: Vec<Vec<u8>> = summary
                        .stream_chunk(&bytes, &summary.chunk_indexes[chunk])
                        .unwrap()
                        .map(|m| m.unwrap().data.into_owned())
                        .collect();
                    let ours: Vec<Vec<u8>> = (0..recs.len())
                        .filter(|&i| recs.get(i).0 == op::MESSAGE)
                        .map(|i| recs.get(i).1[22..].to_vec())
                        .collect();
                    assert_eq!(ours, theirs, "{compression:?} chunk {chunk}");
                    if chunk == 0 {
                        let mut lying = body.clone();
                        let claim = declared_uncompressed(&body) as u64 + 1;
                        lying[16..24].copy_from_slice(&claim.to_le_bytes());
                        let e = decode_chunk(&lying, 1 << 20).err().unwrap();
                        assert!(e.contains("header declares"), "{e}");
                        lying[16..24].copy_from_slice(&(2u64 << 20).to_le_bytes());
                        let e = decode_chunk(&lying, 1 << 20).err().unwrap();
                        assert!(e.contains("over the limit"), "{e}");
                        let e = decode_chunk(&body[..body.len() - 1], 1 << 20)
                            .err()
                            .unwrap();
                        assert!(e.contains("compressed bytes"), "{e}");
                    }
                    chunk += 1;
                }
            }
            assert_eq!(chunk, summary.chunk_indexes.len());
        }
    }

    #[test]
    fn declared_size_of_short_records_is_zero() {
        assert_eq!(declared_uncompressed(&[0u8; 10]), 0);
        let mut c = vec![0u8; 24];
        c[16..24].copy_from_slice(&(5u64 << 20).to_le_bytes());
        assert_eq!(declared_uncompressed(&c), 5 << 20);
    }
}
