//! Packet captures: pcap and pcapng files -> timestamped frames -> UDP
//! payloads, and writers of both formats (for the simulator and tests).
//! Self-contained (std and thiserror only) so the fuzz target can compile
//! it alone; knows nothing of ASTERIX.

pub mod net;

pub use net::{linktype, udp_payload, Packet};

/// What is wrong with a capture file or frame.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CaptureError {
    #[error("not a pcap or pcapng file (magic {0:02x?})")]
    BadMagic([u8; 4]),
    #[error("file header cut short")]
    ShortFileHeader,
    #[error("file ends inside a packet record")]
    TruncatedRecord,
    #[error("pcapng block length {0} is invalid (below 12, not a multiple of 4, past the end, or not repeated)")]
    BadBlockLength(u32),
    #[error("pcapng section header has an unknown byte-order magic")]
    BadByteOrder,
    #[error("pcapng packet names interface {0}, which no interface block described")]
    UnknownInterface(u32),
    #[error("pcapng block body inconsistent: {0}")]
    BadBlock(&'static str),
    #[error("link type {0} is not supported (Ethernet, raw IP, Linux cooked, loopback are)")]
    UnsupportedLinkType(u32),
    #[error("frame: {0}")]
    BadFrame(&'static str),
    #[error("frame cut short by the capture's snapshot length")]
    SnapTruncated,
    #[error("IP fragment: reassembly is not supported")]
    Fragmented,
    #[error("bad record length: {skipped} bytes skipped to the next valid record")]
    Resynchronised { skipped: usize },
}

/// The largest packet record a capture can hold (pcap's maximum snapshot
/// length): a longer one is a damaged length field, not a packet.
const MAX_SNAP: usize = 262_144;

/// pcapng block types a resynchronisation may land on.
const PCAPNG_BLOCKS: [u32; 7] = [0x0A0D_0D0A, 1, 2, 3, 4, 5, 6];

/// One captured frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Frame<'a> {
    /// Offset of the packet record in the file.
    pub offset: u64,
    /// Capture time, ns since the Unix epoch (absent for pcapng simple
    /// packet blocks).
    pub time_ns: Option<i64>,
    pub linktype: u32,
    pub data: &'a [u8],
    /// Length on the wire; more than `data.len()` if the snapshot cut it.
    pub orig_len: u32,
}

/// A problem at `offset`; `fatal` ones end the file (framing lost).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CaptureFault {
    pub offset: u64,
    pub error: CaptureError,
    pub fatal: bool,
}

/// Which capture format a file's first bytes announce.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CaptureFormat {
    Pcap,
    Pcapng,
}

pub fn sniff(head: &[u8]) -> Option<CaptureFormat> {
    match head.get(..4)? {
        [0xD4, 0xC3, 0xB2, 0xA1]
        | [0xA1, 0xB2, 0xC3, 0xD4]
        | [0x4D, 0x3C, 0xB2, 0xA1]
        | [0xA1, 0xB2, 0x3C, 0x4D] => Some(CaptureFormat::Pcap),
        [0x0A, 0x0D, 0x0D, 0x0A] => Some(CaptureFormat::Pcapng),
        _ => None,
    }
}

#[derive(Clone, Copy)]
struct Endian(bool); // true: big-endian

impl Endian {
    fn u16(self, d: &[u8]) -> u16 {
        let b = [d[0], d[1]];
        if self.0 {
            u16::from_be_bytes(b)
        } else {
            u16::from_le_bytes(b)
        }
    }
    fn u32(self, d: &[u8]) -> u32 {
        let b = [d[0], d[1], d[2], d[3]];
        if self.0 {
            u32::from_be_bytes(b)
        } else {
            u32::from_le_bytes(b)
        }
    }
}

/// Iterates the frames of a pcap or pcapng file held in memory.
pub struct CaptureReader<'a> {
    buf: &'a [u8],
    pos: usize,
    done: bool,
    kind: Kind,
    /// Seconds of the last good pcap record: a resynchronisation must land
    /// on a record within a day of it.
    last_sec: Option<i64>,
}

enum Kind {
    Pcap {
        e: Endian,
        nanos: bool,
        linktype: u32,
    },
    Pcapng {
        e: Endian,
        ifaces: Vec<Iface>,
    },
}

#[derive(Clone, Copy)]
struct Iface {
    linktype: u32,
    /// Timestamp unit: 10^-n s (`pow2` false) or 2^-n s.
    resol: u8,
    pow2: bool,
    offset_s: i64,
}

impl<'a> CaptureReader<'a> {
    pub fn new(buf: &'a [u8]) -> Result<Self, CaptureError> {
        let mut magic = [0u8; 4];
        let n = buf.len().min(4);
        magic[..n].copy_from_slice(&buf[..n]);
        match sniff(buf) {
            Some(CaptureFormat::Pcap) => {
                if buf.len() < 24 {
                    return Err(CaptureError::ShortFileHeader);
                }
                let (e, nanos) = match magic {
                    [0xD4, 0xC3, 0xB2, 0xA1] => (Endian(false), false),
                    [0xA1, 0xB2, 0xC3, 0xD4] => (Endian(true), false),
                    [0x4D, 0x3C, 0xB2, 0xA1] => (Endian(false), true),
                    _ => (Endian(true), true),
                };
                // The link type's low 16 bits (the upper ones carry FCS info).
                let linktype = e.u32(&buf[20..]) & 0xFFFF;
                Ok(CaptureReader {
                    buf,
                    pos: 24,
                    done: false,
                    kind: Kind::Pcap { e, nanos, linktype },
                    last_sec: None,
                })
            }
            Some(CaptureFormat::Pcapng) => Ok(CaptureReader {
                buf,
                pos: 0,
                done: false,
                kind: Kind::Pcapng {
                    e: Endian(false),
                    ifaces: Vec::new(),
                },
                last_sec: None,
            }),
            None => Err(CaptureError::BadMagic(magic)),
        }
    }

    fn fatal(&mut self, error: CaptureError) -> Option<Result<Frame<'a>, CaptureFault>> {
        self.done = true;
        Some(Err(CaptureFault {
            offset: self.pos as u64,
            error,
            fatal: true,
        }))
    }

    fn next_pcap(
        &mut self,
        e: Endian,
        nanos: bool,
        linktype: u32,
    ) -> Option<Result<Frame<'a>, CaptureFault>> {
        let rest = &self.buf[self.pos..];
        if rest.is_empty() {
            return None;
        }
        if rest.len() < 16 {
            return self.fatal(CaptureError::TruncatedRecord);
        }
        let sec = e.u32(rest) as i64;
        let frac = e.u32(&rest[4..]) as i64;
        let incl = e.u32(&rest[8..]) as usize;
        let orig = e.u32(&rest[12..]);
        if rest.len() - 16 < incl || incl > MAX_SNAP {
            return match self.resync(|r, p| r.pcap_record_end(p, e, nanos)) {
                Some(fault) => Some(Err(fault)),
                None => self.fatal(CaptureError::TruncatedRecord),
            };
        }
        let offset = self.pos as u64;
        self.pos += 16 + incl;
        self.last_sec = Some(sec);
        let time_ns = sec * 1_000_000_000 + if nanos { frac } else { frac * 1000 };
        Some(Ok(Frame {
            offset,
            time_ns: Some(time_ns),
            linktype,
            data: &rest[16..16 + incl],
            orig_len: orig,
        }))
    }

    fn next_pcapng(&mut self) -> Option<Result<Frame<'a>, CaptureFault>> {
        loop {
            let rest = &self.buf[self.pos..];
            if rest.is_empty() {
                return None;
            }
            if rest.len() < 12 {
                return self.fatal(CaptureError::TruncatedRecord);
            }
            let Kind::Pcapng { e, .. } = &mut self.kind else {
                unreachable!("pcapng state")
            };
            let btype_raw = [rest[0], rest[1], rest[2], rest[3]];
            if btype_raw == [0x0A, 0x0D, 0x0D, 0x0A] {
                *e = match [rest[8], rest[9], rest[10], rest[11]] {
                    [0x1A, 0x2B, 0x3C, 0x4D] => Endian(true),
                    [0x4D, 0x3C, 0x2B, 0x1A] => Endian(false),
                    _ => return self.fatal(CaptureError::BadByteOrder),
                };
            }
            let e = *e;
            let btype = e.u32(rest);
            let blen = e.u32(&rest[4..]);
            let bl = blen as usize;
            if bl < 12 || !bl.is_multiple_of(4) || bl > rest.len() || e.u32(&rest[bl - 4..]) != blen
            {
                if let Some(fault) = self.resync(|r, p| r.pcapng_block_end(p, e)) {
                    return Some(Err(fault));
                }
                if bl > rest.len() && bl.is_multiple_of(4) && bl >= 12 {
                    return self.fatal(CaptureError::TruncatedRecord);
                }
                return self.fatal(CaptureError::BadBlockLength(blen));
            }
            let offset = self.pos as u64;
            let body = &rest[8..bl - 4];
            self.pos += bl;
            let Kind::Pcapng { ifaces, .. } = &mut self.kind else {
                unreachable!("pcapng state")
            };
            let bad = |what| {
                Some(Err(CaptureFault {
                    offset,
                    error: CaptureError::BadBlock(what),
                    fatal: false,
                }))
            };
            match btype {
                0x0A0D_0D0A => ifaces.clear(),
                1 => {
                    if body.len() < 8 {
                        return bad("interface description shorter than 8 bytes");
                    }
                    let mut iface = Iface {
                        linktype: e.u16(body) as u32,
                        resol: 6,
                        pow2: false,
                        offset_s: 0,
                    };
                    for (code, val) in options(e, &body[8..]) {
                        match (code, val.len()) {
                            (9, 1..) => {
                                iface.pow2 = val[0] & 0x80 != 0;
                                iface.resol = val[0] & 0x7F;
                            }
                            (14, 8..) => {
                                let lo = e.u32(val) as u64;
                                let hi = e.u32(&val[4..]) as u64;
                                let v = if e.0 { lo << 32 | hi } else { hi << 32 | lo };
                                iface.offset_s = v as i64;
                            }
                            _ => {}
                        }
                    }
                    ifaces.push(iface);
                }
                6 | 2 => {
                    // Enhanced (6) or obsolete (2) packet block.
                    if body.len() < 20 {
                        return bad("packet block shorter than its fixed fields");
                    }
                    let (id, ts_hi, ts_lo) = if btype == 6 {
                        (e.u32(body), e.u32(&body[4..]), e.u32(&body[8..]))
                    } else {
                        (e.u16(body) as u32, e.u32(&body[4..]), e.u32(&body[8..]))
                    };
                    let cap = e.u32(&body[12..]) as usize;
                    let orig = e.u32(&body[16..]);
                    if body.len() - 20 < cap {
                        return bad("captured length past the block");
                    }
                    let Some(iface) = ifaces.get(id as usize).copied() else {
                        return Some(Err(CaptureFault {
                            offset,
                            error: CaptureError::UnknownInterface(id),
                            fatal: false,
                        }));
                    };
                    let ts = (ts_hi as u64) << 32 | ts_lo as u64;
                    return Some(Ok(Frame {
                        offset,
                        time_ns: Some(to_ns(ts, iface)),
                        linktype: iface.linktype,
                        data: &body[20..20 + cap],
                        orig_len: orig,
                    }));
                }
                3 => {
                    // Simple packet block: interface 0, no timestamp.
                    if body.len() < 4 {
                        return bad("simple packet block shorter than 4 bytes");
                    }
                    let orig = e.u32(body);
                    let cap = (orig as usize).min(body.len() - 4);
                    let Some(iface) = ifaces.first().copied() else {
                        return Some(Err(CaptureFault {
                            offset,
                            error: CaptureError::UnknownInterface(0),
                            fatal: false,
                        }));
                    };
                    return Some(Ok(Frame {
                        offset,
                        time_ns: None,
                        linktype: iface.linktype,
                        data: &body[4..4 + cap],
                        orig_len: orig,
                    }));
                }
                _ => {} // statistics, name resolution, custom: nothing for us
            }
        }
    }
}

/// pcapng options: (code, value) until opt_endofopt or the end.
fn options(e: Endian, mut d: &[u8]) -> Vec<(u16, &[u8])> {
    let mut out = Vec::new();
    while d.len() >= 4 {
        let code = e.u16(d);
        let len = e.u16(&d[2..]) as usize;
        if code == 0 || d.len() - 4 < len {
            break;
        }
        out.push((code, &d[4..4 + len]));
        let padded = (len + 3) & !3;
        d = &d[(4 + padded).min(d.len())..];
    }
    out
}

fn to_ns(ts: u64, iface: Iface) -> i64 {
    let ns: i128 = if iface.pow2 {
        (ts as i128 * 1_000_000_000) >> iface.resol.min(127)
    } else if iface.resol <= 9 {
        ts as i128 * 10i128.pow(9 - iface.resol as u32)
    } else {
        ts as i128 / 10i128.pow((iface.resol as u32 - 9).min(38))
    };
    let ns = ns + iface.offset_s as i128 * 1_000_000_000;
    ns.clamp(i64::MIN as i128, i64::MAX as i128) as i64
}

impl CaptureReader<'_> {
    /// After a damaged length at `pos`: the first later offset at which
    /// `end_of` finds a record whose successor is valid too (or the end of
    /// the file), so that one bad field costs one record, not the rest of
    /// the file. Moves there and returns the fault that says so.
    fn resync(&mut self, end_of: impl Fn(&Self, usize) -> Option<usize>) -> Option<CaptureFault> {
        let chained = |p: usize| {
            end_of(self, p)
                .is_some_and(|next| next == self.buf.len() || end_of(self, next).is_some())
        };
        let at = (self.pos + 1..self.buf.len()).find(|&p| chained(p))?;
        let fault = CaptureFault {
            offset: self.pos as u64,
            error: CaptureError::Resynchronised {
                skipped: at - self.pos,
            },
            fatal: false,
        };
        self.pos = at;
        Some(fault)
    }

    /// The end of a plausible pcap record header at `p`: a sub-second part
    /// in range, lengths a capture can hold, within a day of the last good
    /// record.
    fn pcap_record_end(&self, p: usize, e: Endian, nanos: bool) -> Option<usize> {
        let h = self.buf.get(p..p + 16)?;
        let sec = e.u32(h) as i64;
        let frac = e.u32(&h[4..]) as i64;
        let incl = e.u32(&h[8..]) as usize;
        let orig = e.u32(&h[12..]) as usize;
        let frac_ok = frac < if nanos { 1_000_000_000 } else { 1_000_000 };
        let near = self.last_sec.is_none_or(|s| (sec - s).abs() <= 86_400);
        let end = p + 16 + incl;
        (frac_ok
            && near
            && incl <= MAX_SNAP
            && orig >= incl
            && orig <= MAX_SNAP
            && end <= self.buf.len())
        .then_some(end)
    }

    /// The end of a plausible pcapng block at `p` (4-byte aligned from the
    /// damaged one): a known type, a length repeated at its end.
    fn pcapng_block_end(&self, p: usize, e: Endian) -> Option<usize> {
        if !(p - self.pos).is_multiple_of(4) {
            return None;
        }
        let h = self.buf.get(p..p + 12)?;
        let bl = e.u32(&h[4..]) as usize;
        if !PCAPNG_BLOCKS.contains(&e.u32(h)) || bl < 12 || !bl.is_multiple_of(4) {
            return None;
        }
        let end = p.checked_add(bl)?;
        let tail = self.buf.get(end - 4..end)?;
        (e.u32(tail) as usize == bl).then_some(end)
    }
}

impl<'a> Iterator for CaptureReader<'a> {
    type Item = Result<Frame<'a>, CaptureFault>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        match self.kind {
            Kind::Pcap { e, nanos, linktype } => self.next_pcap(e, nanos, linktype),
            Kind::Pcapng { .. } => self.next_pcapng(),
        }
    }
}

/// A pcap file (nanosecond timestamps, little-endian, Ethernet) holding one
/// UDP datagram per `(capture time ns, payload)`.
pub fn write_pcap<'p>(
    datagrams: impl IntoIterator<Item = (i64, &'p [u8])>,
    dst_port: u16,
) -> Vec<u8> {
    let mut out = Vec::new();
    out.extend_from_slice(&0xA1B2_3C4Du32.to_le_bytes());
    out.extend_from_slice(&2u16.to_le_bytes());
    out.extend_from_slice(&4u16.to_le_bytes());
    out.extend_from_slice(&0i32.to_le_bytes());
    out.extend_from_slice(&0u32.to_le_bytes());
    out.extend_from_slice(&65_535u32.to_le_bytes());
    out.extend_from_slice(&linktype::ETHERNET.to_le_bytes());
    for (t, payload) in datagrams {
        let f = net::ethernet_udp_frame(payload, 40_000, dst_port);
        let sec = t.div_euclid(1_000_000_000) as u32;
        let ns = t.rem_euclid(1_000_000_000) as u32;
        out.extend_from_slice(&sec.to_le_bytes());
        out.extend_from_slice(&ns.to_le_bytes());
        out.extend_from_slice(&(f.len() as u32).to_le_bytes());
        out.extend_from_slice(&(f.len() as u32).to_le_bytes());
        out.extend_from_slice(&f);
    }
    out
}

/// A pcapng file (one section, one Ethernet interface with nanosecond
/// resolution, enhanced packet blocks) of the same content.
pub fn write_pcapng<'p>(
    datagrams: impl IntoIterator<Item = (i64, &'p [u8])>,
    dst_port: u16,
) -> Vec<u8> {
    let mut out = Vec::new();
    let block = |out: &mut Vec<u8>, btype: u32, body: &[u8]| {
        let len = (12 + body.len().div_ceil(4) * 4) as u32;
        out.extend_from_slice(&btype.to_le_bytes());
        out.extend_from_slice(&len.to_le_bytes());
        out.extend_from_slice(body);
        out.resize(out.len() + (4 - body.len() % 4) % 4, 0);
        out.extend_from_slice(&len.to_le_bytes());
    };
    let mut shb = Vec::new();
    shb.extend_from_slice(&0x1A2B_3C4Du32.to_le_bytes());
    shb.extend_from_slice(&1u16.to_le_bytes());
    shb.extend_from_slice(&0u16.to_le_bytes());
    shb.extend_from_slice(&(-1i64).to_le_bytes());
    block(&mut out, 0x0A0D_0D0A, &shb);
    let mut idb = Vec::new();
    idb.extend_from_slice(&(linktype::ETHERNET as u16).to_le_bytes());
    idb.extend_from_slice(&0u16.to_le_bytes());
    idb.extend_from_slice(&0u32.to_le_bytes());
    idb.extend_from_slice(&9u16.to_le_bytes()); // if_tsresol
    idb.extend_from_slice(&1u16.to_le_bytes());
    idb.extend_from_slice(&[9, 0, 0, 0]); // 10^-9 s, padded
    idb.extend_from_slice(&[0, 0, 0, 0]); // opt_endofopt
    block(&mut out, 1, &idb);
    for (t, payload) in datagrams {
        let f = net::ethernet_udp_frame(payload, 40_000, dst_port);
        let ts = t as u64;
        let mut epb = Vec::with_capacity(20 + f.len() + 3);
        epb.extend_from_slice(&0u32.to_le_bytes());
        epb.extend_from_slice(&((ts >> 32) as u32).to_le_bytes());
        epb.extend_from_slice(&(ts as u32).to_le_bytes());
        epb.extend_from_slice(&(f.len() as u32).to_le_bytes());
        epb.extend_from_slice(&(f.len() as u32).to_le_bytes());
        epb.extend_from_slice(&f);
        block(&mut out, 6, &epb);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn payloads(reader: CaptureReader<'_>) -> Vec<(Option<i64>, Vec<u8>)> {
        reader
            .map(|f| {
                let f = f.unwrap();
                match udp_payload(f.linktype, f.data).unwrap() {
                    Packet::Udp { payload, .. } => (f.time_ns, payload.to_vec()),
                    Packet::Other => panic!("not udp"),
                }
            })
            .collect()
    }

    #[test]
    fn pcap_and_pcapng_round_trip() {
        let data: Vec<(i64, Vec<u8>)> = vec![
            (1_700_000_000_123_456_789, vec![48, 0, 3]),
            (1_700_000_001_000_000_001, vec![34, 0, 4, 7, 1]),
        ];
        let it = || data.iter().map(|(t, p)| (*t, p.as_slice()));
        let want: Vec<_> = data.iter().map(|(t, p)| (Some(*t), p.clone())).collect();
        let pcap = write_pcap(it(), 8600);
        assert_eq!(sniff(&pcap), Some(CaptureFormat::Pcap));
        assert_eq!(payloads(CaptureReader::new(&pcap).unwrap()), want);
        let ng = write_pcapng(it(), 8600);
        assert_eq!(sniff(&ng), Some(CaptureFormat::Pcapng));
        assert_eq!(payloads(CaptureReader::new(&ng).unwrap()), want);
    }

    /// Ten datagrams, four seconds apart.
    fn ten(pcapng: bool) -> Vec<u8> {
        let data: Vec<(i64, Vec<u8>)> = (0..10)
            .map(|i| {
                (
                    1_700_000_000_000_000_000 + i * 4_000_000_000,
                    vec![48, 0, 4, i as u8],
                )
            })
            .collect();
        let it = || data.iter().map(|(t, p)| (*t, p.as_slice()));
        if pcapng {
            write_pcapng(it(), 8600)
        } else {
            write_pcap(it(), 8600)
        }
    }

    /// `ten` with the length field of the fourth record damaged.
    fn damaged(pcapng: bool, bad_len: u32) -> (Vec<u8>, usize) {
        let mut f = ten(pcapng);
        let frames: Vec<u64> = CaptureReader::new(&f)
            .unwrap()
            .map(|x| x.unwrap().offset)
            .collect();
        let at = frames[3] as usize;
        // pcap: incl_len at +8; pcapng: block total length at +4.
        let field = if pcapng { at + 4 } else { at + 8 };
        f[field..field + 4].copy_from_slice(&bad_len.to_le_bytes());
        (f, at)
    }

    #[test]
    fn one_bad_length_costs_one_record() {
        for pcapng in [false, true] {
            for bad in [0xFFFF_FFF0u32, 9_000_000, 13] {
                let (f, at) = damaged(pcapng, bad);
                let items: Vec<_> = CaptureReader::new(&f).unwrap().collect();
                // A too-short length still frames a (broken) packet; the
                // damage then shows at the record after it.
                let good = items
                    .iter()
                    .filter_map(|x| x.as_ref().ok())
                    .filter(|fr| {
                        matches!(udp_payload(fr.linktype, fr.data), Ok(Packet::Udp { .. }))
                    })
                    .count();
                let faults: Vec<&CaptureFault> =
                    items.iter().filter_map(|x| x.as_ref().err()).collect();
                let what = format!("pcapng {pcapng}, length {bad}: {faults:?}");
                assert_eq!(good, 9, "{what}");
                assert_eq!(faults.len(), 1, "{what}");
                assert!(!faults[0].fatal, "{what}");
                assert!(faults[0].offset >= at as u64, "{what}");
                assert!(matches!(
                    faults[0].error,
                    CaptureError::Resynchronised { .. }
                ));
            }
        }
    }

    #[test]
    fn a_file_cut_inside_a_record_still_ends_there() {
        let f = ten(false);
        let cut = &f[..f.len() - 10];
        let items: Vec<_> = CaptureReader::new(cut).unwrap().collect();
        let last = items.last().unwrap().as_ref().unwrap_err();
        assert!(
            last.fatal && last.error == CaptureError::TruncatedRecord,
            "{last:?}"
        );
    }

    /// A hand-built big-endian pcapng with microsecond default resolution,
    /// a 2^-10 s interface, an unknown block and options.
    #[test]
    fn pcapng_variants() {
        let mut f = Vec::new();
        let block = |f: &mut Vec<u8>, t: u32, body: &[u8]| {
            let len = (12 + body.len()) as u32;
            f.extend_from_slice(&t.to_be_bytes());
            f.extend_from_slice(&len.to_be_bytes());
            f.extend_from_slice(body);
            f.extend_from_slice(&len.to_be_bytes());
        };
        let mut shb = vec![0x1A, 0x2B, 0x3C, 0x4D, 0, 1, 0, 0];
        shb.extend_from_slice(&[0xFF; 8]);
        block(&mut f, 0x0A0D_0D0A, &shb);
        block(&mut f, 1, &[0, 101, 0, 0, 0, 0, 0, 0]); // raw IP, default 10^-6
        let mut idb = vec![0, 101, 0, 0, 0, 0, 0, 0];
        idb.extend_from_slice(&[0, 9, 0, 1, 0x8A, 0, 0, 0, 0, 0, 0, 0]); // 2^-10 s
        block(&mut f, 1, &idb);
        block(&mut f, 0x0BAD, &[1, 2, 3, 4]);
        let frame = &net::ethernet_udp_frame(b"abc", 1, 2)[14..];
        let mut padded = frame.to_vec();
        padded.resize(frame.len().div_ceil(4) * 4, 0);
        for (iface, ts) in [(0u32, 1_500_000u64), (1, 3 << 10)] {
            let mut epb = Vec::new();
            epb.extend_from_slice(&iface.to_be_bytes());
            epb.extend_from_slice(&((ts >> 32) as u32).to_be_bytes());
            epb.extend_from_slice(&(ts as u32).to_be_bytes());
            epb.extend_from_slice(&(frame.len() as u32).to_be_bytes());
            epb.extend_from_slice(&(frame.len() as u32).to_be_bytes());
            epb.extend_from_slice(&padded);
            block(&mut f, 6, &epb);
        }
        let got = payloads(CaptureReader::new(&f).unwrap());
        assert_eq!(
            got,
            vec![
                (Some(1_500_000_000), b"abc".to_vec()),
                (Some(3_000_000_000), b"abc".to_vec())
            ]
        );
    }

    #[test]
    fn truncation_is_fatal_not_a_panic() {
        let pcap = write_pcap([(5, &[48u8, 0, 3][..]); 3], 1);
        let ng = write_pcapng([(5, &[48u8, 0, 3][..]); 3], 1);
        for file in [pcap, ng] {
            let full = CaptureReader::new(&file).unwrap().count();
            assert_eq!(full, 3);
            for cut in 0..file.len() {
                let Ok(r) = CaptureReader::new(&file[..cut]) else {
                    continue;
                };
                let items: Vec<_> = r.collect();
                let ok = items.iter().filter(|i| i.is_ok()).count();
                assert!(ok <= 3);
                if let Some(Err(e)) = items.last() {
                    assert!(e.fatal, "{e:?}");
                }
            }
        }
        assert!(matches!(
            CaptureReader::new(b"xyzw"),
            Err(CaptureError::BadMagic(_))
        ));
    }
}
