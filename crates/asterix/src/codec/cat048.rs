//! CAT048 (monoradar target reports), editions 1.21 to 1.32: the UAP, the
//! decoding of the items radalign uses, the skipping of every other item by
//! its length rule, and an encoder for the simulator and the tests.
//! Values stay in their wire units (raw integers); accessors convert.

use super::wire::{
    be16, be24, invalid, item_len, need, read_fspec, sext, write_fspec, LenRule, RecordFault,
};

pub const CATEGORY: u8 = 48;
/// The UAP has 28 FRNs: four FSPEC octets.
pub const FSPEC_MAX_OCTETS: usize = 4;

/// FRNs of the items this decoder reads (the rest are skipped).
pub mod frn {
    pub const I010: u32 = 1;
    pub const I140: u32 = 2;
    pub const I020: u32 = 3;
    pub const I040: u32 = 4;
    pub const I070: u32 = 5;
    pub const I090: u32 = 6;
    pub const I130: u32 = 7;
    pub const I220: u32 = 8;
    pub const I240: u32 = 9;
    pub const I250: u32 = 10;
    pub const I161: u32 = 11;
    pub const I200: u32 = 13;
    pub const SP: u32 = 27;
    pub const RE: u32 = 28;
}

const I120_SUBS: &[Option<LenRule>] = &[Some(LenRule::Fixed(2)), Some(LenRule::Repetitive(6))];

/// Item names and length rules by FRN (index FRN - 1), editions 1.21-1.32.
pub const UAP: [(&str, LenRule); 28] = [
    ("I048/010", LenRule::Fixed(2)),
    ("I048/140", LenRule::Fixed(3)),
    ("I048/020", LenRule::Extended),
    ("I048/040", LenRule::Fixed(4)),
    ("I048/070", LenRule::Fixed(2)),
    ("I048/090", LenRule::Fixed(2)),
    ("I048/130", LenRule::Compound(I130_SUBS)),
    ("I048/220", LenRule::Fixed(3)),
    ("I048/240", LenRule::Fixed(6)),
    ("I048/250", LenRule::Repetitive(8)),
    ("I048/161", LenRule::Fixed(2)),
    ("I048/042", LenRule::Fixed(4)),
    ("I048/200", LenRule::Fixed(4)),
    ("I048/170", LenRule::Extended),
    ("I048/210", LenRule::Fixed(4)),
    ("I048/030", LenRule::Extended),
    ("I048/080", LenRule::Fixed(2)),
    ("I048/100", LenRule::Fixed(4)),
    ("I048/110", LenRule::Fixed(2)),
    ("I048/120", LenRule::Compound(I120_SUBS)),
    ("I048/230", LenRule::Fixed(2)),
    ("I048/260", LenRule::Fixed(7)),
    ("I048/055", LenRule::Fixed(1)),
    ("I048/050", LenRule::Fixed(2)),
    ("I048/065", LenRule::Fixed(1)),
    ("I048/060", LenRule::Fixed(2)),
    ("I048/SP", LenRule::Explicit),
    ("I048/RE", LenRule::Explicit),
];

const I130_SUBS: &[Option<LenRule>] = &[Some(LenRule::Fixed(1)); 7];

/// I048/020 Target Report Descriptor: the first octet and its first
/// extension (later extensions are read past, not kept).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Descriptor {
    /// 0 no detection, 1 PSR, 2 SSR, 3 SSR+PSR, 4 Mode S all-call,
    /// 5 Mode S roll-call, 6 all-call + PSR, 7 roll-call + PSR.
    pub typ: u8,
    pub sim: bool,
    pub rdp: bool,
    pub spi: bool,
    pub rab: bool,
    pub tst: bool,
    pub err: bool,
    pub xpp: bool,
    pub me: bool,
    pub mi: bool,
    pub foe_fri: u8,
}

/// I048/070 Mode-3/A code (12 bits) with its validity bits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Mode3A {
    pub code: u16,
    /// Code not validated.
    pub v: bool,
    /// Garbled code.
    pub g: bool,
    /// Code not extracted during the last scan (smoothed).
    pub l: bool,
}

/// I048/090 Flight level in 1/4 FL, with its validity bits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FlightLevel {
    /// 14-bit two's complement, 1/4 FL.
    pub quarter_fl: i16,
    pub v: bool,
    pub g: bool,
}

impl FlightLevel {
    pub fn fl(&self) -> f64 {
        self.quarter_fl as f64 / 4.0
    }
}

/// I048/130 Radar Plot Characteristics (raw wire values).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PlotCharacteristics {
    /// SSR runlength, 360/2^13 deg.
    pub srl: Option<u8>,
    /// Number of (M)SSR replies.
    pub srr: Option<u8>,
    /// (M)SSR reply amplitude, dBm.
    pub sam: Option<i8>,
    /// Primary runlength, 360/2^13 deg.
    pub prl: Option<u8>,
    /// Primary amplitude, dBm.
    pub pam: Option<i8>,
    /// PSR - SSR range, 1/256 NM.
    pub rpd: Option<i8>,
    /// PSR - SSR azimuth, 360/2^14 deg.
    pub apd: Option<i8>,
}

impl PlotCharacteristics {
    fn fields(&self) -> [Option<u8>; 7] {
        [
            self.srl,
            self.srr,
            self.sam.map(|v| v as u8),
            self.prl,
            self.pam.map(|v| v as u8),
            self.rpd.map(|v| v as u8),
            self.apd.map(|v| v as u8),
        ]
    }
}

/// I048/200 calculated track velocity in polar co-ordinates (raw).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PolarVelocity {
    /// Ground speed, 2^-14 NM/s.
    pub ground_speed: u16,
    /// Heading, 360/2^16 deg.
    pub heading: u16,
}

impl PolarVelocity {
    pub fn ground_speed_nm_s(&self) -> f64 {
        self.ground_speed as f64 / 16384.0
    }
    pub fn heading_deg(&self) -> f64 {
        self.heading as f64 * (360.0 / 65536.0)
    }
}

/// I048/240 aircraft identification: eight 6-bit ICAO characters, kept as
/// their codes so that decoding and encoding lose nothing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct AircraftId(pub [u8; 8]);

impl AircraftId {
    /// ICAO Annex 10 6-bit alphabet: 1-26 A-Z, 32 space, 48-57 0-9; code
    /// 0 (an unset character: transponders pad with it) is shown as a
    /// space, as other decoders do; any other code as `?`.
    pub fn to_text(&self) -> String {
        self.0.iter().map(|&c| icao_char(c)).collect()
    }

    /// Up to 8 characters of A-Z, 0-9 and space (padded with spaces).
    pub fn from_text(s: &str) -> Option<AircraftId> {
        if s.len() > 8 {
            return None;
        }
        let mut codes = [32u8; 8];
        for (i, b) in s.bytes().enumerate() {
            codes[i] = match b {
                b'A'..=b'Z' => b - b'A' + 1,
                b' ' => 32,
                b'0'..=b'9' => b,
                _ => return None,
            };
        }
        Some(AircraftId(codes))
    }
}

fn icao_char(c: u8) -> char {
    match c {
        1..=26 => (b'A' + c - 1) as char,
        0 | 32 => ' ',
        48..=57 => c as char,
        _ => '?',
    }
}

/// One CAT048 record: the items radalign reads, in wire units.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Cat048Record {
    /// I048/010 (SAC, SIC).
    pub source: Option<(u8, u8)>,
    /// I048/140 time of day, 1/128 s since UTC midnight.
    pub time_of_day: Option<u32>,
    /// I048/020.
    pub descriptor: Option<Descriptor>,
    /// I048/040 RHO, 1/256 NM.
    pub rho: Option<u16>,
    /// I048/040 THETA, 360/2^16 deg (present with `rho`).
    pub theta: Option<u16>,
    /// I048/070.
    pub mode3a: Option<Mode3A>,
    /// I048/090.
    pub flight_level: Option<FlightLevel>,
    /// I048/130.
    pub plot_characteristics: Option<PlotCharacteristics>,
    /// I048/220 (24 bits).
    pub aircraft_address: Option<u32>,
    /// I048/240.
    pub aircraft_id: Option<AircraftId>,
    /// I048/161 (12 bits).
    pub track_number: Option<u16>,
    /// I048/200.
    pub velocity: Option<PolarVelocity>,
    /// FRN bit set (bit FRN - 1) of the items present but only skipped.
    pub skipped_items: u32,
}

impl Cat048Record {
    pub fn time_of_day_s(&self) -> Option<f64> {
        self.time_of_day.map(|t| t as f64 / 128.0)
    }
    pub fn rho_nm(&self) -> Option<f64> {
        self.rho.map(|r| r as f64 / 256.0)
    }
    pub fn theta_deg(&self) -> Option<f64> {
        self.theta.map(|t| t as f64 * (360.0 / 65536.0))
    }
}

/// Decodes one record at the start of `data`; returns it and its length.
pub fn decode_record(data: &[u8]) -> Result<(Cat048Record, usize), RecordFault> {
    let (bits, mut pos) = read_fspec(data, FSPEC_MAX_OCTETS)?;
    let mut rec = Cat048Record::default();
    let mut rest = bits;
    while rest != 0 {
        let f = rest.trailing_zeros() + 1;
        rest &= rest - 1;
        let d = &data[pos..];
        let (name, rule) = UAP[(f - 1) as usize];
        let n = match f {
            frn::I010 => {
                need(name, d, 2)?;
                rec.source = Some((d[0], d[1]));
                2
            }
            frn::I140 => {
                need(name, d, 3)?;
                let t = be24(d);
                if t >= 86_400 * 128 {
                    return Err(invalid(name, "time of day not below 24 h"));
                }
                rec.time_of_day = Some(t);
                3
            }
            frn::I020 => {
                let n = item_len(name, rule, d)?;
                let o = d[0];
                let mut desc = Descriptor {
                    typ: o >> 5,
                    sim: o & 0x10 != 0,
                    rdp: o & 0x08 != 0,
                    spi: o & 0x04 != 0,
                    rab: o & 0x02 != 0,
                    ..Descriptor::default()
                };
                if n > 1 {
                    let e = d[1];
                    desc.tst = e & 0x80 != 0;
                    desc.err = e & 0x40 != 0;
                    desc.xpp = e & 0x20 != 0;
                    desc.me = e & 0x10 != 0;
                    desc.mi = e & 0x08 != 0;
                    desc.foe_fri = (e >> 1) & 3;
                }
                rec.descriptor = Some(desc);
                n
            }
            frn::I040 => {
                need(name, d, 4)?;
                rec.rho = Some(be16(d));
                rec.theta = Some(be16(&d[2..]));
                4
            }
            frn::I070 => {
                need(name, d, 2)?;
                let w = be16(d);
                rec.mode3a = Some(Mode3A {
                    code: w & 0x0FFF,
                    v: w & 0x8000 != 0,
                    g: w & 0x4000 != 0,
                    l: w & 0x2000 != 0,
                });
                2
            }
            frn::I090 => {
                need(name, d, 2)?;
                let w = be16(d);
                rec.flight_level = Some(FlightLevel {
                    quarter_fl: sext((w & 0x3FFF) as u32, 14) as i16,
                    v: w & 0x8000 != 0,
                    g: w & 0x4000 != 0,
                });
                2
            }
            frn::I130 => {
                let (pc, n) = decode_i130(name, d)?;
                rec.plot_characteristics = Some(pc);
                n
            }
            frn::I220 => {
                need(name, d, 3)?;
                rec.aircraft_address = Some(be24(d));
                3
            }
            frn::I240 => {
                need(name, d, 6)?;
                let v = (be24(d) as u64) << 24 | be24(&d[3..]) as u64;
                let mut codes = [0u8; 8];
                for (i, c) in codes.iter_mut().enumerate() {
                    *c = ((v >> (42 - 6 * i)) & 0x3F) as u8;
                }
                rec.aircraft_id = Some(AircraftId(codes));
                6
            }
            frn::I161 => {
                need(name, d, 2)?;
                rec.track_number = Some(be16(d) & 0x0FFF);
                2
            }
            frn::I200 => {
                need(name, d, 4)?;
                rec.velocity = Some(PolarVelocity {
                    ground_speed: be16(d),
                    heading: be16(&d[2..]),
                });
                4
            }
            _ => {
                rec.skipped_items |= 1 << (f - 1);
                item_len(name, rule, d)?
            }
        };
        pos += n;
    }
    Ok((rec, pos))
}

fn decode_i130(name: &'static str, d: &[u8]) -> Result<(PlotCharacteristics, usize), RecordFault> {
    need(name, d, 1)?;
    let p = d[0];
    if p & 1 != 0 {
        // An extended primary subfield is only legal if it announces
        // nothing: the editions define seven subfields.
        let n = super::wire::extended_len(name, d)?;
        if d[1..n].iter().any(|&o| o & 0xFE != 0) {
            return Err(invalid(
                name,
                "compound subfield not defined in the edition",
            ));
        }
        return decode_i130_body(name, p, &d[n..]).map(|(pc, m)| (pc, n + m));
    }
    decode_i130_body(name, p, &d[1..]).map(|(pc, m)| (pc, 1 + m))
}

fn decode_i130_body(
    name: &'static str,
    p: u8,
    d: &[u8],
) -> Result<(PlotCharacteristics, usize), RecordFault> {
    let count = (p >> 1).count_ones() as usize;
    need(name, d, count)?;
    let mut vals = [None; 7];
    let mut k = 0;
    for (b, v) in vals.iter_mut().enumerate() {
        if p & (0x80 >> b) != 0 {
            *v = Some(d[k]);
            k += 1;
        }
    }
    Ok((
        PlotCharacteristics {
            srl: vals[0],
            srr: vals[1],
            sam: vals[2].map(|v| v as i8),
            prl: vals[3],
            pam: vals[4].map(|v| v as i8),
            rpd: vals[5].map(|v| v as i8),
            apd: vals[6].map(|v| v as i8),
        },
        count,
    ))
}

/// A raw item for the encoder to insert at its FRN: bytes exactly as on
/// the wire (used to test the skipping of items radalign does not read).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RawItem {
    pub frn: u32,
    pub bytes: Vec<u8>,
}

/// Appends the record's encoding to `out`.
pub fn encode_record(rec: &Cat048Record, out: &mut Vec<u8>) {
    encode_record_with(rec, &[], out)
}

/// Appends the record's encoding with extra raw items (each FRN at most
/// once, not one of the items the record holds) to `out`.
pub fn encode_record_with(rec: &Cat048Record, extra: &[RawItem], out: &mut Vec<u8>) {
    let mut bits = 0u64;
    let mut set = |f: u32, on: bool| {
        if on {
            bits |= 1 << (f - 1);
        }
    };
    set(frn::I010, rec.source.is_some());
    set(frn::I140, rec.time_of_day.is_some());
    set(frn::I020, rec.descriptor.is_some());
    set(frn::I040, rec.rho.is_some() || rec.theta.is_some());
    set(frn::I070, rec.mode3a.is_some());
    set(frn::I090, rec.flight_level.is_some());
    set(frn::I130, rec.plot_characteristics.is_some());
    set(frn::I220, rec.aircraft_address.is_some());
    set(frn::I240, rec.aircraft_id.is_some());
    set(frn::I161, rec.track_number.is_some());
    set(frn::I200, rec.velocity.is_some());
    for x in extra {
        set(x.frn, true);
    }
    write_fspec(bits, out);
    let mut rest = bits;
    while rest != 0 {
        let f = rest.trailing_zeros() + 1;
        rest &= rest - 1;
        match f {
            frn::I010 => {
                let (sac, sic) = rec.source.unwrap_or_default();
                out.extend_from_slice(&[sac, sic]);
            }
            frn::I140 => {
                let t = rec.time_of_day.unwrap_or(0) & 0xFF_FFFF;
                out.extend_from_slice(&t.to_be_bytes()[1..]);
            }
            frn::I020 => {
                let d = rec.descriptor.unwrap_or_default();
                let ext = d.tst || d.err || d.xpp || d.me || d.mi || d.foe_fri != 0;
                out.push(
                    (d.typ & 7) << 5
                        | (d.sim as u8) << 4
                        | (d.rdp as u8) << 3
                        | (d.spi as u8) << 2
                        | (d.rab as u8) << 1
                        | ext as u8,
                );
                if ext {
                    out.push(
                        (d.tst as u8) << 7
                            | (d.err as u8) << 6
                            | (d.xpp as u8) << 5
                            | (d.me as u8) << 4
                            | (d.mi as u8) << 3
                            | (d.foe_fri & 3) << 1,
                    );
                }
            }
            frn::I040 => {
                out.extend_from_slice(&rec.rho.unwrap_or(0).to_be_bytes());
                out.extend_from_slice(&rec.theta.unwrap_or(0).to_be_bytes());
            }
            frn::I070 => {
                let m = rec.mode3a.unwrap_or_default();
                let w =
                    (m.v as u16) << 15 | (m.g as u16) << 14 | (m.l as u16) << 13 | m.code & 0x0FFF;
                out.extend_from_slice(&w.to_be_bytes());
            }
            frn::I090 => {
                let l = rec.flight_level.unwrap_or_default();
                let w = (l.v as u16) << 15 | (l.g as u16) << 14 | (l.quarter_fl as u16 & 0x3FFF);
                out.extend_from_slice(&w.to_be_bytes());
            }
            frn::I130 => {
                let f = rec.plot_characteristics.unwrap_or_default().fields();
                let mut p = 0u8;
                for (b, v) in f.iter().enumerate() {
                    if v.is_some() {
                        p |= 0x80 >> b;
                    }
                }
                out.push(p);
                out.extend(f.iter().flatten());
            }
            frn::I220 => {
                let a = rec.aircraft_address.unwrap_or(0) & 0xFF_FFFF;
                out.extend_from_slice(&a.to_be_bytes()[1..]);
            }
            frn::I240 => {
                let codes = rec.aircraft_id.unwrap_or_default().0;
                let mut v = 0u64;
                for c in codes {
                    v = v << 6 | (c & 0x3F) as u64;
                }
                out.extend_from_slice(&v.to_be_bytes()[2..]);
            }
            frn::I161 => {
                out.extend_from_slice(&(rec.track_number.unwrap_or(0) & 0x0FFF).to_be_bytes());
            }
            frn::I200 => {
                let v = rec.velocity.unwrap_or_default();
                out.extend_from_slice(&v.ground_speed.to_be_bytes());
                out.extend_from_slice(&v.heading.to_be_bytes());
            }
            _ => {
                if let Some(x) = extra.iter().find(|x| x.frn == f) {
                    out.extend_from_slice(&x.bytes);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn full() -> Cat048Record {
        Cat048Record {
            source: Some((25, 201)),
            time_of_day: Some(27354 * 128 + 77),
            descriptor: Some(Descriptor {
                typ: 5,
                spi: true,
                tst: false,
                xpp: true,
                foe_fri: 2,
                ..Default::default()
            }),
            rho: Some(50_607),
            theta: Some(61_920),
            mode3a: Some(Mode3A {
                code: 0o1000,
                l: true,
                ..Default::default()
            }),
            flight_level: Some(FlightLevel {
                quarter_fl: -60,
                v: false,
                g: true,
            }),
            plot_characteristics: Some(PlotCharacteristics {
                srl: Some(3),
                sam: Some(-70),
                apd: Some(-2),
                ..Default::default()
            }),
            aircraft_address: Some(0x3C660C),
            aircraft_id: AircraftId::from_text("DLH65A"),
            track_number: Some(3563),
            velocity: Some(PolarVelocity {
                ground_speed: 1189,
                heading: 22573,
            }),
            skipped_items: 0,
        }
    }

    #[test]
    fn round_trip_all_items() {
        let rec = full();
        let mut v = Vec::new();
        encode_record(&rec, &mut v);
        let (back, n) = decode_record(&v).unwrap();
        assert_eq!(n, v.len());
        assert_eq!(back, rec);
        assert_eq!(back.aircraft_id.unwrap().to_text(), "DLH65A  ");
        assert_eq!(back.flight_level.unwrap().fl(), -15.0);
    }

    /// The sample record of the CroatiaControl decoder's documentation,
    /// decoded by hand from the specification.
    #[test]
    fn known_bytes() {
        let bytes = [
            0xfd, 0xf7, 0x02, 0x19, 0xc9, 0x35, 0x6d, 0x4d, 0xa0, 0xc5, 0xaf, 0xf1, 0xe0, 0x02,
            0x00, 0x05, 0x28, 0x3c, 0x66, 0x0c, 0x10, 0xc2, 0x36, 0xd4, 0x18, 0x20, 0x01, 0xc0,
            0x78, 0x00, 0x31, 0xbc, 0x00, 0x00, 0x40, 0x0d, 0xeb, 0x07, 0xb9, 0x58, 0x2e, 0x41,
            0x00, 0x20, 0xf5,
        ];
        let (r, n) = decode_record(&bytes).unwrap();
        assert_eq!(n, bytes.len());
        assert_eq!(r.source, Some((25, 201)));
        assert_eq!(r.time_of_day_s(), Some(27354.6015625));
        assert_eq!(r.descriptor.unwrap().typ, 5);
        assert_eq!(r.rho_nm(), Some(197.68359375));
        assert_eq!(r.theta_deg(), Some(340.13671875));
        assert_eq!(r.mode3a.unwrap().code, 0o1000);
        assert_eq!(r.flight_level.unwrap().fl(), 330.0);
        assert_eq!(r.aircraft_address, Some(0x3C660C));
        assert_eq!(r.aircraft_id.unwrap().to_text(), "DLH65A  ");
        assert_eq!(r.track_number, Some(3563));
        let v = r.velocity.unwrap();
        assert_eq!(v.ground_speed_nm_s() * 3600.0, 434.3994140625);
        assert_eq!(v.heading_deg(), 124.002685546875);
        // I048/250, I048/170 and I048/230 skipped.
        assert_eq!(r.skipped_items, 1 << 9 | 1 << 13 | 1 << 20);
    }

    #[test]
    fn skips_every_other_item() {
        let rec = full();
        let extra = vec![
            RawItem {
                frn: 10,
                bytes: vec![2, 1, 2, 3, 4, 5, 6, 7, 0x40, 8, 9, 10, 11, 12, 13, 14, 0x50],
            },
            RawItem {
                frn: 12,
                bytes: vec![1, 2, 3, 4],
            },
            RawItem {
                frn: 14,
                bytes: vec![0x41, 0x01, 0x00],
            },
            RawItem {
                frn: 15,
                bytes: vec![1, 2, 3, 4],
            },
            RawItem {
                frn: 16,
                bytes: vec![0x03, 0x05, 0x2A],
            },
            RawItem {
                frn: 17,
                bytes: vec![0, 1],
            },
            RawItem {
                frn: 18,
                bytes: vec![1, 2, 3, 4],
            },
            RawItem {
                frn: 19,
                bytes: vec![0, 9],
            },
            RawItem {
                frn: 20,
                bytes: vec![0xC0, 0x80, 0x10, 2, 0, 1, 0, 2, 0, 3, 0, 4, 0, 5, 0, 6],
            },
            RawItem {
                frn: 21,
                bytes: vec![0x20, 0xF5],
            },
            RawItem {
                frn: 22,
                bytes: vec![1, 2, 3, 4, 5, 6, 7],
            },
            RawItem {
                frn: 23,
                bytes: vec![1],
            },
            RawItem {
                frn: 24,
                bytes: vec![1, 2],
            },
            RawItem {
                frn: 25,
                bytes: vec![1],
            },
            RawItem {
                frn: 26,
                bytes: vec![1, 2],
            },
            RawItem {
                frn: 27,
                bytes: vec![3, 0xAA, 0xBB],
            },
            RawItem {
                frn: 28,
                bytes: vec![1],
            },
        ];
        let mut v = Vec::new();
        encode_record_with(&rec, &extra, &mut v);
        let (back, n) = decode_record(&v).unwrap();
        assert_eq!(n, v.len());
        let skipped: u32 = extra.iter().map(|x| 1 << (x.frn - 1)).sum();
        assert_eq!(
            back,
            Cat048Record {
                skipped_items: skipped,
                ..rec
            }
        );
        // Every prefix is a truncated record, never a panic or a success
        // that claims the whole length.
        for cut in 0..v.len() {
            assert!(decode_record(&v[..cut]).is_err(), "cut {cut}");
        }
    }

    #[test]
    fn bad_items() {
        // I048/130 announcing a subfield in an extension octet.
        let mut v = Vec::new();
        write_fspec(1 << 6, &mut v);
        v.extend_from_slice(&[0x81, 0x80, 1, 2]);
        assert!(decode_record(&v).is_err());
        // ...but an empty extension octet is legal.
        let mut v = Vec::new();
        write_fspec(1 << 6, &mut v);
        v.extend_from_slice(&[0x81, 0x00, 7]);
        let (r, n) = decode_record(&v).unwrap();
        assert_eq!((r.plot_characteristics.unwrap().srl, n), (Some(7), 4));
        // Time of day of 24 h or more.
        let mut v = Vec::new();
        write_fspec(1 << 1, &mut v);
        v.extend_from_slice(&(86_400u32 * 128).to_be_bytes()[1..]);
        assert!(decode_record(&v).is_err());
    }
}
