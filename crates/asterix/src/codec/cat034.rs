//! CAT034 (monoradar service messages), editions 1.27 to 1.29: the UAP,
//! the decoding of message type, source, sector, time of day, antenna
//! rotation period, data source position and collimation error, the
//! skipping of every other item, and an encoder.

use super::wire::{
    be16, be24, invalid, item_len, read_fspec, sext, write_fspec, LenRule, RecordFault,
};

pub const CATEGORY: u8 = 34;
pub const FSPEC_MAX_OCTETS: usize = 2;

pub mod frn {
    pub const I010: u32 = 1;
    pub const I000: u32 = 2;
    pub const I030: u32 = 3;
    pub const I020: u32 = 4;
    pub const I041: u32 = 5;
    pub const I050: u32 = 6;
    pub const I060: u32 = 7;
    pub const I070: u32 = 8;
    pub const I100: u32 = 9;
    pub const I110: u32 = 10;
    pub const I120: u32 = 11;
    pub const I090: u32 = 12;
    pub const RE: u32 = 13;
    pub const SP: u32 = 14;
}

/// I034/050: COM, two spare bits, PSR, SSR, MDS (2 octets), spare.
const I050_SUBS: &[Option<LenRule>] = &[
    Some(LenRule::Fixed(1)),
    None,
    None,
    Some(LenRule::Fixed(1)),
    Some(LenRule::Fixed(1)),
    Some(LenRule::Fixed(2)),
    None,
];
/// I034/060: as I034/050 but MDS is one octet.
const I060_SUBS: &[Option<LenRule>] = &[
    Some(LenRule::Fixed(1)),
    None,
    None,
    Some(LenRule::Fixed(1)),
    Some(LenRule::Fixed(1)),
    Some(LenRule::Fixed(1)),
    None,
];

pub const UAP: [(&str, LenRule); 14] = [
    ("I034/010", LenRule::Fixed(2)),
    ("I034/000", LenRule::Fixed(1)),
    ("I034/030", LenRule::Fixed(3)),
    ("I034/020", LenRule::Fixed(1)),
    ("I034/041", LenRule::Fixed(2)),
    ("I034/050", LenRule::Compound(I050_SUBS)),
    ("I034/060", LenRule::Compound(I060_SUBS)),
    ("I034/070", LenRule::Repetitive(2)),
    ("I034/100", LenRule::Fixed(8)),
    ("I034/110", LenRule::Fixed(1)),
    ("I034/120", LenRule::Fixed(8)),
    ("I034/090", LenRule::Fixed(2)),
    ("I034/RE", LenRule::Explicit),
    ("I034/SP", LenRule::Explicit),
];

/// I034/000 message types of editions 1.27-1.29.
pub mod message_type {
    pub const NORTH_MARKER: u8 = 1;
    pub const SECTOR_CROSSING: u8 = 2;
    pub const GEOGRAPHICAL_FILTERING: u8 = 3;
    pub const JAMMING_STROBE: u8 = 4;
    pub const SOLAR_STORM: u8 = 5;
    pub const SSR_JAMMING_STROBE: u8 = 6;
    pub const MODE_S_JAMMING_STROBE: u8 = 7;
}

/// I034/120 3-D position of the data source (raw).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SourcePosition {
    /// Metres (WGS-84 height).
    pub height_m: i16,
    /// 180/2^23 deg (24-bit two's complement).
    pub lat: i32,
    pub lon: i32,
}

impl SourcePosition {
    pub fn lat_deg(&self) -> f64 {
        self.lat as f64 * (180.0 / 8_388_608.0)
    }
    pub fn lon_deg(&self) -> f64 {
        self.lon as f64 * (180.0 / 8_388_608.0)
    }
}

/// One CAT034 record in wire units.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Cat034Record {
    /// I034/010 (SAC, SIC).
    pub source: Option<(u8, u8)>,
    /// I034/000.
    pub message_type: Option<u8>,
    /// I034/030 time of day, 1/128 s.
    pub time_of_day: Option<u32>,
    /// I034/020 sector number, 360/2^8 deg.
    pub sector_number: Option<u8>,
    /// I034/041 antenna rotation period, 1/128 s.
    pub antenna_rotation_period: Option<u16>,
    /// I034/120.
    pub source_position: Option<SourcePosition>,
    /// I034/090 collimation error: range (1/128 NM), azimuth (360/2^14 deg).
    pub collimation_error: Option<(i8, i8)>,
    /// FRN bit set of the items present but only skipped.
    pub skipped_items: u32,
}

impl Cat034Record {
    pub fn time_of_day_s(&self) -> Option<f64> {
        self.time_of_day.map(|t| t as f64 / 128.0)
    }
    pub fn sector_deg(&self) -> Option<f64> {
        self.sector_number.map(|s| s as f64 * (360.0 / 256.0))
    }
    /// The scan period this record states (I034/041), seconds.
    pub fn antenna_rotation_period_s(&self) -> Option<f64> {
        self.antenna_rotation_period.map(|p| p as f64 / 128.0)
    }
}

pub fn decode_record(data: &[u8]) -> Result<(Cat034Record, usize), RecordFault> {
    let (bits, mut pos) = read_fspec(data, FSPEC_MAX_OCTETS)?;
    let mut rec = Cat034Record::default();
    let mut rest = bits;
    while rest != 0 {
        let f = rest.trailing_zeros() + 1;
        rest &= rest - 1;
        let d = &data[pos..];
        let (name, rule) = UAP[(f - 1) as usize];
        let n = item_len(name, rule, d)?;
        match f {
            frn::I010 => rec.source = Some((d[0], d[1])),
            frn::I000 => rec.message_type = Some(d[0]),
            frn::I030 => {
                let t = be24(d);
                if t >= 86_400 * 128 {
                    return Err(invalid(name, "time of day not below 24 h"));
                }
                rec.time_of_day = Some(t);
            }
            frn::I020 => rec.sector_number = Some(d[0]),
            frn::I041 => rec.antenna_rotation_period = Some(be16(d)),
            frn::I120 => {
                rec.source_position = Some(SourcePosition {
                    height_m: be16(d) as i16,
                    lat: sext(be24(&d[2..]), 24),
                    lon: sext(be24(&d[5..]), 24),
                })
            }
            frn::I090 => rec.collimation_error = Some((d[0] as i8, d[1] as i8)),
            _ => rec.skipped_items |= 1 << (f - 1),
        }
        pos += n;
    }
    Ok((rec, pos))
}

/// Appends the record's encoding to `out` (items it holds only).
pub fn encode_record(rec: &Cat034Record, out: &mut Vec<u8>) {
    let mut bits = 0u64;
    let mut set = |f: u32, on: bool| {
        if on {
            bits |= 1 << (f - 1);
        }
    };
    set(frn::I010, rec.source.is_some());
    set(frn::I000, rec.message_type.is_some());
    set(frn::I030, rec.time_of_day.is_some());
    set(frn::I020, rec.sector_number.is_some());
    set(frn::I041, rec.antenna_rotation_period.is_some());
    set(frn::I120, rec.source_position.is_some());
    set(frn::I090, rec.collimation_error.is_some());
    write_fspec(bits, out);
    if let Some((sac, sic)) = rec.source {
        out.extend_from_slice(&[sac, sic]);
    }
    if let Some(t) = rec.message_type {
        out.push(t);
    }
    if let Some(t) = rec.time_of_day {
        out.extend_from_slice(&(t & 0xFF_FFFF).to_be_bytes()[1..]);
    }
    if let Some(s) = rec.sector_number {
        out.push(s);
    }
    if let Some(p) = rec.antenna_rotation_period {
        out.extend_from_slice(&p.to_be_bytes());
    }
    if let Some(p) = rec.source_position {
        out.extend_from_slice(&p.height_m.to_be_bytes());
        out.extend_from_slice(&((p.lat as u32) & 0xFF_FFFF).to_be_bytes()[1..]);
        out.extend_from_slice(&((p.lon as u32) & 0xFF_FFFF).to_be_bytes()[1..]);
    }
    if let Some((r, a)) = rec.collimation_error {
        out.extend_from_slice(&[r as u8, a as u8]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip() {
        let rec = Cat034Record {
            source: Some((25, 14)),
            message_type: Some(message_type::NORTH_MARKER),
            time_of_day: Some(29906 * 128 + 43),
            sector_number: Some(64),
            antenna_rotation_period: Some(4 * 128 + 96),
            source_position: Some(SourcePosition {
                height_m: -12,
                lat: -3_000_000,
                lon: 4_000_000,
            }),
            collimation_error: Some((-3, 7)),
            skipped_items: 0,
        };
        let mut v = Vec::new();
        encode_record(&rec, &mut v);
        let (back, n) = decode_record(&v).unwrap();
        assert_eq!((back, n), (rec, v.len()));
        assert_eq!(back.antenna_rotation_period_s(), Some(4.75));
        assert_eq!(back.sector_deg(), Some(90.0));
    }

    /// The CroatiaControl decoder's sample CAT034 record (sector crossing
    /// with I034/050 and I034/060), decoded by hand.
    #[test]
    fn known_bytes() {
        let body = [
            0xF6, 0x19, 0x0E, 0x02, 0x3A, 0x69, 0x2B, 0x40, 0x88, 0x40, 0x40, 0x80, 0x00,
        ];
        let (r, n) = decode_record(&body).unwrap();
        assert_eq!(n, body.len());
        assert_eq!(r.source, Some((25, 14)));
        assert_eq!(r.message_type, Some(message_type::SECTOR_CROSSING));
        assert_eq!(r.time_of_day_s(), Some(29906.3359375));
        assert_eq!(r.sector_deg(), Some(90.0));
        assert_eq!(r.skipped_items, 1 << 5 | 1 << 6);
    }

    #[test]
    fn spare_subfield_refused() {
        let mut v = Vec::new();
        write_fspec(1 << 5, &mut v);
        v.extend_from_slice(&[0x40, 0]);
        assert!(decode_record(&v).is_err());
        for cut in 0..13 {
            let body = [
                0xF6, 0x19, 0x0E, 0x02, 0x3A, 0x69, 0x2B, 0x40, 0x88, 0x40, 0x40, 0x80, 0x00,
            ];
            assert!(decode_record(&body[..cut]).is_err(), "cut {cut}");
        }
    }
}
