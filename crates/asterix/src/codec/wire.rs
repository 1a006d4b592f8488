//! Wire-level building blocks every category shares: the FSPEC, the length
//! rules of ASTERIX data items (fixed, extended, repetitive, explicit,
//! compound) and the errors a record can fail with. Knows no category's
//! UAP; must not depend on anything outside `codec`.

/// How the length of a data item follows from its bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LenRule {
    /// Always this many octets.
    Fixed(usize),
    /// One or more octets, each with an FX bit (bit 1) saying another follows.
    Extended,
    /// A repetition factor octet, then that many parts of this many octets.
    Repetitive(usize),
    /// A length octet counting itself and the rest.
    Explicit,
    /// A primary subfield (itself FX-extended) whose bits 8..2 announce the
    /// subfields, in this order; `None` marks a spare bit that must be zero.
    Compound(&'static [Option<LenRule>]),
}

/// Why an item could not be read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ItemFault {
    /// The item needs more bytes than the record has left.
    Truncated { needed: usize, available: usize },
    /// The bytes are impossible for this item (the text says why).
    Invalid(&'static str),
}

/// A record-level decoding failure: which item, and what went wrong.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RecordFault {
    /// Item name as in the specification, e.g. `I048/040`, or `FSPEC`.
    pub item: &'static str,
    pub fault: ItemFault,
}

impl std::fmt::Display for RecordFault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.fault {
            ItemFault::Truncated { needed, available } => write!(
                f,
                "{} truncated: needs {} bytes, {} left in the record",
                self.item, needed, available
            ),
            ItemFault::Invalid(why) => write!(f, "{}: {}", self.item, why),
        }
    }
}

#[inline]
pub fn need(item: &'static str, data: &[u8], n: usize) -> Result<(), RecordFault> {
    if data.len() < n {
        Err(RecordFault {
            item,
            fault: ItemFault::Truncated {
                needed: n,
                available: data.len(),
            },
        })
    } else {
        Ok(())
    }
}

#[inline]
pub fn invalid(item: &'static str, why: &'static str) -> RecordFault {
    RecordFault {
        item,
        fault: ItemFault::Invalid(why),
    }
}

/// Reads an FSPEC of at most `max_octets` octets. Returns the bit set (bit
/// `frn - 1` for each field reference number present) and the FSPEC length.
#[inline]
pub fn read_fspec(data: &[u8], max_octets: usize) -> Result<(u64, usize), RecordFault> {
    let mut bits = 0u64;
    let mut i = 0usize;
    loop {
        let Some(&octet) = data.get(i) else {
            return Err(RecordFault {
                item: "FSPEC",
                fault: ItemFault::Truncated {
                    needed: i + 1,
                    available: data.len(),
                },
            });
        };
        if i >= max_octets {
            return Err(invalid(
                "FSPEC",
                "more FSPEC octets than the UAP of this category has",
            ));
        }
        // Bits 8..2 of octet i are FRNs 7i+1 .. 7i+7: reversed, bit 8
        // lands on bit 0 and FX on bit 7, which the mask drops.
        bits |= ((octet.reverse_bits() & 0x7F) as u64) << (7 * i);
        i += 1;
        if octet & 1 == 0 {
            break;
        }
    }
    if bits == 0 {
        return Err(invalid("FSPEC", "no data item announced (empty record)"));
    }
    Ok((bits, i))
}

/// Writes the FSPEC for the FRN bit set `bits` (bit `frn - 1`).
pub fn write_fspec(bits: u64, out: &mut Vec<u8>) {
    let highest = 64 - bits.leading_zeros() as usize; // highest FRN present
    let octets = highest.div_ceil(7).max(1);
    for i in 0..octets {
        let mut o = 0u8;
        for b in 0..7 {
            if bits & (1u64 << (7 * i + b)) != 0 {
                o |= 0x80 >> b;
            }
        }
        if i + 1 < octets {
            o |= 1;
        }
        out.push(o);
    }
}

/// The length of an item starting at `data[0]` under `rule`.
pub fn item_len(item: &'static str, rule: LenRule, data: &[u8]) -> Result<usize, RecordFault> {
    match rule {
        LenRule::Fixed(n) => {
            need(item, data, n)?;
            Ok(n)
        }
        LenRule::Extended => extended_len(item, data),
        LenRule::Repetitive(part) => {
            need(item, data, 1)?;
            let n = 1 + data[0] as usize * part;
            need(item, data, n)?;
            Ok(n)
        }
        LenRule::Explicit => {
            need(item, data, 1)?;
            let n = data[0] as usize;
            if n == 0 {
                return Err(invalid(item, "explicit length 0 (must count itself)"));
            }
            need(item, data, n)?;
            Ok(n)
        }
        LenRule::Compound(subs) => {
            let primary = extended_len(item, data)?;
            let mut pos = primary;
            for i in 0..primary {
                let octet = data[i];
                for b in 0..7 {
                    if octet & (0x80 >> b) == 0 {
                        continue;
                    }
                    let idx = 7 * i + b;
                    match subs.get(idx).copied().flatten() {
                        Some(sub) => pos += item_len(item, sub, &data[pos..])?,
                        None => {
                            return Err(invalid(
                                item,
                                "compound subfield not defined in the edition",
                            ))
                        }
                    }
                }
            }
            Ok(pos)
        }
    }
}

/// Length of an FX-extended item.
#[inline]
pub fn extended_len(item: &'static str, data: &[u8]) -> Result<usize, RecordFault> {
    let mut i = 0;
    loop {
        need(item, data, i + 1)?;
        if data[i] & 1 == 0 {
            return Ok(i + 1);
        }
        i += 1;
    }
}

#[inline]
pub fn be16(d: &[u8]) -> u16 {
    u16::from_be_bytes([d[0], d[1]])
}

#[inline]
pub fn be24(d: &[u8]) -> u32 {
    (d[0] as u32) << 16 | (d[1] as u32) << 8 | d[2] as u32
}

/// Sign-extends the low `bits` bits of `v`.
#[inline]
pub fn sext(v: u32, bits: u32) -> i32 {
    let shift = 32 - bits;
    ((v << shift) as i32) >> shift
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fspec_round_trip() {
        for bits in [1u64, 0b101, 1 << 7, 1 << 13, (1 << 28) - 1, 1 << 20 | 1] {
            let mut v = Vec::new();
            write_fspec(bits, &mut v);
            let (b, n) = read_fspec(&v, 4).unwrap();
            assert_eq!((b, n), (bits, v.len()));
        }
    }

    #[test]
    fn fspec_faults() {
        assert_eq!(
            read_fspec(&[0x01], 4).unwrap_err().fault,
            ItemFault::Truncated {
                needed: 2,
                available: 1
            }
        );
        assert!(matches!(
            read_fspec(&[0x01, 0x01, 0x80], 2).unwrap_err().fault,
            ItemFault::Invalid(_)
        ));
        assert!(read_fspec(&[0x00], 4).is_err());
        // The FX chain ends before the limit: fine.
        assert_eq!(read_fspec(&[0x81, 0x80], 2).unwrap(), (1 | 1 << 7, 2));
    }

    #[test]
    fn length_rules() {
        assert_eq!(item_len("x", LenRule::Fixed(2), &[1, 2, 3]).unwrap(), 2);
        assert!(item_len("x", LenRule::Fixed(4), &[1, 2, 3]).is_err());
        assert_eq!(item_len("x", LenRule::Extended, &[1, 3, 2, 9]).unwrap(), 3);
        assert!(item_len("x", LenRule::Extended, &[1, 3]).is_err());
        assert_eq!(item_len("x", LenRule::Repetitive(8), &[2; 17]).unwrap(), 17);
        assert!(item_len("x", LenRule::Repetitive(8), &[2; 16]).is_err());
        assert_eq!(item_len("x", LenRule::Explicit, &[3, 0, 0, 7]).unwrap(), 3);
        assert!(item_len("x", LenRule::Explicit, &[0, 0]).is_err());
        const SUBS: &[Option<LenRule>] =
            &[Some(LenRule::Fixed(2)), None, Some(LenRule::Repetitive(6))];
        // Primary 0xA0: subfields 1 and 3.
        let d = [0xA0, 9, 9, 1, 0, 0, 0, 0, 0, 0, 42];
        assert_eq!(item_len("x", LenRule::Compound(SUBS), &d).unwrap(), 10);
        // The spare bit set: refused.
        assert!(item_len("x", LenRule::Compound(SUBS), &[0x40, 0]).is_err());
        // A subfield past the table: refused.
        assert!(item_len("x", LenRule::Compound(SUBS), &[0x01, 0x80, 0]).is_err());
    }

    #[test]
    fn sign_extension() {
        assert_eq!(sext(0x3FFF, 14), -1);
        assert_eq!(sext(0x2000, 14), -8192);
        assert_eq!(sext(0x1FFF, 14), 8191);
        assert_eq!(sext(0xFF_FFFF, 24), -1);
    }
}
