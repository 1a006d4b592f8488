//! Record-level MCAP reading with recovery, on the mcap crate's sans-io
//! `LinearReader`. The outer pass hands chunk records over whole (not
//! decompressed) so that chunks can be decoded in parallel and a corrupt
//! chunk costs only itself; `decode_chunk` then runs a second, bounded
//! `LinearReader` over one chunk. Every length read from the file is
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
    pub fn get(&self, i: usize) -> (u8, &[u8]) {
        let (op, s, l) = self.spans[i];
        (op, &self.data[s..s + l])
    }
    pub fn len(&self) -> usize {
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
    chunks: u64,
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
    pub fn new(input: R, record_limit: usize) -> Self {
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
    pub fn next_batch(&mut self, max_bytes: usize) -> Result<Vec<Unit>, OpenError> {
        let mut units = Vec::new();
        let mut bytes = 0usize;
        while self.end.is_none() && bytes < max_bytes {
            let Some(event) = self.reader.next_event() else {
                self.end = Some(End::Complete);
                break;
            };
            match event {
                Ok(LinearReadEvent::ReadRequest(need)) => {
                    let buf = self.reader.insert(need.max(READ_BLOCK));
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
                            bytes += data.len().max(declared_uncompressed(data));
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

/// Decompresses one chunk (checking its CRC before yielding anything) and
/// splits it into records. `limit` bounds the decompressed size and every
/// record length inside.
pub(crate) fn decode_chunk(body: &[u8], limit: usize) -> Result<Records, String> {
    let opts = LinearReaderOptions::default()
        .with_skip_start_magic(true)
        .with_skip_end_magic(true)
        .with_prevalidate_chunk_crcs(true)
        .with_record_length_limit(limit);
    let mut reader = LinearReader::new_with_options(opts);
    // The record as it was in the file: opcode, length, body.
    let mut head = [0u8; 9];
    head[0] = op::CHUNK;
    head[1..].copy_from_slice(&(body.len() as u64).to_le_bytes());
    let total = head.len() + body.len();
    let mut fed = 0usize;
    let mut out = Records::default();
    while let Some(event) = reader.next_event() {
        match event {
            Ok(LinearReadEvent::ReadRequest(need)) => {
                let n = need.min(total - fed);
                let dst = reader.insert(n);
                let mut w = 0;
                while w < n {
                    let at = fed + w;
                    let src = if at < head.len() {
                        &head[at..]
                    } else {
                        &body[at - head.len()..]
                    };
                    let k = src.len().min(n - w);
                    dst[w..w + k].copy_from_slice(&src[..k]);
                    w += k;
                }
                reader.notify_read(n);
                fed += n;
            }
            Ok(LinearReadEvent::Record { opcode, data }) => {
                if matches!(opcode, op::SCHEMA | op::CHANNEL | op::MESSAGE) {
                    out.push(opcode, data);
                }
            }
            Err(McapError::UnexpectedEof) => return Err("chunk ends inside a record".into()),
            Err(e) => return Err(e.to_string()),
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ingest::fixture::{plot, sensor, Fixture, FixtureOptions};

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

    #[test]
    fn declared_size_of_short_records_is_zero() {
        assert_eq!(declared_uncompressed(&[0u8; 10]), 0);
        let mut c = vec![0u8; 24];
        c[16..24].copy_from_slice(&(5u64 << 20).to_le_bytes());
        assert_eq!(declared_uncompressed(&c), 5 << 20);
    }
}
