//! ASTERIX bytes <-> records: data blocks (CAT, LEN, records), CAT048 and
//! CAT034 records, and the errors of damaged input. Pure functions on byte
//! slices; self-contained (std and thiserror only) so that the fuzz target
//! can compile it alone. Knows nothing of files, sensors or time.

pub mod cat034;
pub mod cat048;
pub mod wire;

pub use cat034::Cat034Record;
pub use cat048::Cat048Record;
pub use wire::{ItemFault, RecordFault};

/// Largest data block: LEN is 16 bits and counts the header.
pub const MAX_BLOCK_LEN: usize = 65_535;
pub const HEADER_LEN: usize = 3;

/// One decoded record of a category radalign reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Record {
    Cat048(Cat048Record),
    Cat034(Cat034Record),
}

/// Why bytes could not be decoded.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum AsterixError {
    #[error("{available} bytes left: too few for a data block header (3)")]
    ShortHeader { available: usize },
    #[error("data block LEN {declared} is below its own 3-byte header")]
    LenTooSmall { declared: usize },
    #[error("data block LEN {declared} runs past the end of the data ({available} bytes left)")]
    LenPastEnd { declared: usize, available: usize },
    #[error("category {category} is not decoded (radalign reads CAT034 and CAT048)")]
    UnknownCategory { category: u8 },
    #[error("CAT{category:03} record {index} at byte {offset} of its block: {fault}")]
    Record {
        category: u8,
        /// 0-based index of the record in its block.
        index: usize,
        offset: usize,
        fault: RecordFault,
    },
}

impl AsterixError {
    /// Whether the error loses the framing of everything after it (a bad
    /// block header), rather than the rest of one block.
    pub fn loses_framing(&self) -> bool {
        matches!(
            self,
            AsterixError::ShortHeader { .. }
                | AsterixError::LenTooSmall { .. }
                | AsterixError::LenPastEnd { .. }
        )
    }
}

/// The 3-byte data block header.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BlockHeader {
    pub category: u8,
    /// LEN: the whole block, header included.
    pub len: usize,
}

/// Reads and checks the header of the block at the start of `bytes`.
pub fn block_header(bytes: &[u8]) -> Result<BlockHeader, AsterixError> {
    if bytes.len() < HEADER_LEN {
        return Err(AsterixError::ShortHeader {
            available: bytes.len(),
        });
    }
    let len = u16::from_be_bytes([bytes[1], bytes[2]]) as usize;
    if len < HEADER_LEN {
        return Err(AsterixError::LenTooSmall { declared: len });
    }
    if len > bytes.len() {
        return Err(AsterixError::LenPastEnd {
            declared: len,
            available: bytes.len(),
        });
    }
    Ok(BlockHeader {
        category: bytes[0],
        len,
    })
}

/// One data block, decoded as far as its bytes allow.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DataBlock {
    pub category: u8,
    /// LEN, header included: the next block starts this many bytes on.
    pub len: usize,
    /// Records decoded, in order, up to the first damaged one.
    pub records: Vec<Record>,
    /// What stopped decoding before the end of the block: an unknown
    /// category or a damaged record (whose and all later records are lost,
    /// since nothing marks where the next record starts).
    pub damage: Option<AsterixError>,
}

/// Decodes the block at the start of `bytes` (bytes past its LEN are left
/// alone). `Err` only for a bad header, after which the framing is lost.
pub fn decode_block(bytes: &[u8]) -> Result<DataBlock, AsterixError> {
    let h = block_header(bytes)?;
    let mut records = Vec::new();
    let damage = for_each_record(h.category, &bytes[HEADER_LEN..h.len], |_, r| {
        records.push(r)
    })
    .err();
    Ok(DataBlock {
        category: h.category,
        len: h.len,
        records,
        damage,
    })
}

/// Decodes the records of a block body (the bytes after the header), calling
/// `f(offset in the block, record)` for each, without allocating. Stops at
/// the first damaged record. Returns the number of records.
pub fn for_each_record(
    category: u8,
    body: &[u8],
    mut f: impl FnMut(usize, Record),
) -> Result<usize, AsterixError> {
    let mut pos = 0usize;
    let mut index = 0usize;
    let wrap = |index, pos, fault| AsterixError::Record {
        category,
        index,
        offset: HEADER_LEN + pos,
        fault,
    };
    match category {
        cat048::CATEGORY => {
            while pos < body.len() {
                let (r, n) =
                    cat048::decode_record(&body[pos..]).map_err(|e| wrap(index, pos, e))?;
                f(HEADER_LEN + pos, Record::Cat048(r));
                pos += n;
                index += 1;
            }
        }
        cat034::CATEGORY => {
            while pos < body.len() {
                let (r, n) =
                    cat034::decode_record(&body[pos..]).map_err(|e| wrap(index, pos, e))?;
                f(HEADER_LEN + pos, Record::Cat034(r));
                pos += n;
                index += 1;
            }
        }
        other => return Err(AsterixError::UnknownCategory { category: other }),
    }
    Ok(index)
}

/// Bytes that could not be decoded: where, how many, and why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Damage {
    /// Offset in the decoded byte slice of the first lost byte.
    pub offset: usize,
    /// Bytes given up (the rest of the block, or of the slice when the
    /// framing is lost).
    pub bytes: usize,
    pub error: AsterixError,
}

/// What a stream of concatenated data blocks held.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct StreamCounts {
    pub blocks: usize,
    pub records: usize,
    pub damaged: usize,
}

/// Decodes concatenated data blocks (a datagram, an MCAP message, a raw
/// file): `on_record(offset of the record in bytes, record)` for every
/// record, `on_damage` for every loss. Never panics on any input.
pub fn decode_stream(
    bytes: &[u8],
    mut on_record: impl FnMut(usize, Record),
    mut on_damage: impl FnMut(Damage),
) -> StreamCounts {
    let mut counts = StreamCounts::default();
    let mut pos = 0usize;
    while pos < bytes.len() {
        let h = match block_header(&bytes[pos..]) {
            Ok(h) => h,
            Err(error) => {
                // One bad LEN loses the framing, not the rest of the data:
                // decoding goes on at the next place where blocks chain.
                let next = resync_point(bytes, pos);
                counts.damaged += 1;
                on_damage(Damage {
                    offset: pos,
                    bytes: next.unwrap_or(bytes.len()) - pos,
                    error,
                });
                match next {
                    Some(q) => {
                        pos = q;
                        continue;
                    }
                    None => break,
                }
            }
        };
        counts.blocks += 1;
        let body = &bytes[pos + HEADER_LEN..pos + h.len];
        let res = for_each_record(h.category, body, |off, r| {
            counts.records += 1;
            on_record(pos + off, r);
        });
        if let Err(error) = res {
            counts.damaged += 1;
            let at = match &error {
                AsterixError::Record { offset, .. } => *offset,
                // An unknown category: the whole block, header included.
                _ => 0,
            };
            on_damage(Damage {
                offset: pos + at,
                bytes: h.len - at,
                error,
            });
        }
        pos += h.len;
    }
    counts
}

/// Categories a resynchronisation may land on: the ones radalign decodes.
const RESYNC_CATEGORIES: [u8; 2] = [34, 48];

/// The first offset after `pos` where a block of a decoded category starts
/// and is followed by another such block or by the end of `bytes`: two
/// chained headers make a false landing in record data unlikely.
fn resync_point(bytes: &[u8], pos: usize) -> Option<usize> {
    let block_end = |q: usize| {
        block_header(&bytes[q..])
            .ok()
            .filter(|h| RESYNC_CATEGORIES.contains(&h.category))
            .map(|h| q + h.len)
    };
    (pos + 1..bytes.len()).find(|&q| {
        block_end(q).is_some_and(|next| next == bytes.len() || block_end(next).is_some())
    })
}

/// Packs encoded records into data blocks of one category, starting a new
/// block before LEN would pass `max_len`.
#[derive(Debug, Clone)]
pub struct BlockWriter {
    category: u8,
    max_len: usize,
    out: Vec<u8>,
    start: Option<usize>,
    record: Vec<u8>,
}

impl BlockWriter {
    /// `max_len` is clamped to [3 + 1, 65535]; a single record longer than
    /// a block allows still gets a block of its own.
    pub fn new(category: u8, max_len: usize) -> Self {
        BlockWriter {
            category,
            max_len: max_len.clamp(HEADER_LEN + 1, MAX_BLOCK_LEN),
            out: Vec::new(),
            start: None,
            record: Vec::new(),
        }
    }

    /// Appends one record, encoded by `encode` into the scratch buffer.
    pub fn push_with(&mut self, encode: impl FnOnce(&mut Vec<u8>)) {
        self.record.clear();
        encode(&mut self.record);
        let n = self.record.len();
        if let Some(s) = self.start {
            if self.out.len() - s + n > self.max_len {
                self.close();
            }
        }
        if self.start.is_none() {
            self.start = Some(self.out.len());
            self.out.extend_from_slice(&[self.category, 0, 0]);
        }
        self.out.extend_from_slice(&self.record);
    }

    fn close(&mut self) {
        if let Some(s) = self.start.take() {
            let len = (self.out.len() - s).min(MAX_BLOCK_LEN) as u16;
            self.out[s + 1..s + 3].copy_from_slice(&len.to_be_bytes());
        }
    }

    /// Whether any record was pushed since the last `finish`.
    pub fn is_empty(&self) -> bool {
        self.out.is_empty()
    }

    /// The blocks written so far; the writer starts afresh.
    pub fn finish(&mut self) -> Vec<u8> {
        self.close();
        std::mem::take(&mut self.out)
    }
}

/// CAT048 records as one or more data blocks.
pub fn encode_cat048(records: &[Cat048Record]) -> Vec<u8> {
    let mut w = BlockWriter::new(cat048::CATEGORY, MAX_BLOCK_LEN);
    for r in records {
        w.push_with(|v| cat048::encode_record(r, v));
    }
    w.finish()
}

/// CAT034 records as one or more data blocks.
pub fn encode_cat034(records: &[Cat034Record]) -> Vec<u8> {
    let mut w = BlockWriter::new(cat034::CATEGORY, MAX_BLOCK_LEN);
    for r in records {
        w.push_with(|v| cat034::encode_record(r, v));
    }
    w.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(i: u16) -> Cat048Record {
        Cat048Record {
            source: Some((1, 2)),
            time_of_day: Some(1000 + i as u32),
            rho: Some(i),
            theta: Some(i.wrapping_mul(7)),
            ..Default::default()
        }
    }

    #[test]
    fn blocks_split_and_decode() {
        let recs: Vec<_> = (0..8000).map(rec).collect();
        let bytes = encode_cat048(&recs);
        let mut got = Vec::new();
        let mut damage = Vec::new();
        let c = decode_stream(&bytes, |_, r| got.push(r), |d| damage.push(d));
        assert!(damage.is_empty());
        assert!(c.blocks > 1, "{c:?}");
        assert_eq!(
            got,
            recs.iter().map(|r| Record::Cat048(*r)).collect::<Vec<_>>()
        );
    }

    #[test]
    fn damage_is_contained() {
        let good = encode_cat048(&[rec(1), rec(2)]);
        // A block of an unknown category, with a valid LEN.
        let mut bytes = vec![62, 0, 5, 0xAA, 0xBB];
        bytes.extend_from_slice(&good);
        // A block whose second record is cut: its first record survives.
        let mut cut = encode_cat048(&[rec(3), rec(4)]);
        cut.truncate(cut.len() - 2);
        let n = cut.len() as u16;
        cut[1..3].copy_from_slice(&n.to_be_bytes());
        bytes.extend_from_slice(&cut);
        bytes.extend_from_slice(&good);
        // A header whose LEN runs past the end loses the rest.
        bytes.extend_from_slice(&[48, 0, 200, 1]);
        let mut got = Vec::new();
        let mut damage = Vec::new();
        let c = decode_stream(&bytes, |_, r| got.push(r), |d| damage.push(d));
        assert_eq!(got.len(), 5);
        assert_eq!(c.damaged, 3);
        assert!(matches!(
            damage[0].error,
            AsterixError::UnknownCategory { category: 62 }
        ));
        assert_eq!((damage[0].offset, damage[0].bytes), (0, 5));
        assert!(matches!(
            damage[1].error,
            AsterixError::Record { index: 1, .. }
        ));
        assert!(matches!(
            damage[2].error,
            AsterixError::LenPastEnd { declared: 200, .. }
        ));
        assert_eq!(damage[2].bytes, 4);
        let msg = damage[1].error.to_string();
        assert!(
            msg.contains("CAT048 record 1") && msg.contains("truncated"),
            "{msg}"
        );
    }

    #[test]
    fn one_bad_len_costs_one_block() {
        let blocks: Vec<Vec<u8>> = (0..6)
            .map(|i| encode_cat048(&[rec(i), rec(i + 10)]))
            .collect();
        let mut bytes: Vec<u8> = blocks.concat();
        // LEN of the third block set past the end of the stream.
        let third = blocks[0].len() + blocks[1].len();
        bytes[third + 1..third + 3].copy_from_slice(&0xFFFFu16.to_be_bytes());
        let mut got = Vec::new();
        let mut damage = Vec::new();
        let c = decode_stream(&bytes, |_, r| got.push(r), |d| damage.push(d));
        // Five of six blocks' records survive; the damage is the one block.
        assert_eq!(got.len(), 10, "{damage:?}");
        assert_eq!(c.damaged, 1);
        assert_eq!(
            (damage[0].offset, damage[0].bytes),
            (third, blocks[2].len())
        );
        // LEN too small: the same.
        let mut bytes: Vec<u8> = blocks.concat();
        bytes[third + 1..third + 3].copy_from_slice(&1u16.to_be_bytes());
        let mut n = 0;
        decode_stream(&bytes, |_, _| n += 1, |_| {});
        assert_eq!(n, 10);
    }

    #[test]
    fn header_errors() {
        assert!(matches!(
            block_header(&[48, 0]),
            Err(AsterixError::ShortHeader { available: 2 })
        ));
        assert!(matches!(
            block_header(&[48, 0, 2]),
            Err(AsterixError::LenTooSmall { declared: 2 })
        ));
        let b = decode_block(&[34, 0, 3, 9]).unwrap();
        assert_eq!((b.len, b.records.len(), b.damage), (3, 0, None));
    }
}
