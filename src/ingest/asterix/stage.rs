//! The ASTERIX input stage: a file (any framing) -> validated plots, scan
//! periods from CAT034, and a quarantine that accounts for every damaged
//! byte range and every record that gave no plot, with its reason. Writes
//! nothing; the ingest command stores what this returns.

use std::path::Path;

use crate::model::{Plot, SensorIdx};

use super::codec::{decode_stream, Damage, Record};
use super::convert::plot_from_cat048;
use super::framing::{AsterixReader, Framing, FramingEvent};
use super::sensors::SacSicMap;
use super::time::{TimeError, TimeResolver, UtcDate};

/// What the stage needs besides the file.
#[derive(Debug, Clone, Copy)]
pub struct AsterixOptions<'a> {
    /// SAC/SIC -> sensor id.
    pub map: &'a SacSicMap,
    /// The run's sensor table: ids in `SensorIdx` order.
    pub sensor_ids: &'a [String],
    /// UTC date of the first record, for framings without capture times.
    pub date: Option<UtcDate>,
    /// Editions the user states the feed is in, as (category, edition),
    /// e.g. from `--asterix-edition 048=1.31`; each is checked against the
    /// editions implemented before anything is read. Empty: not stated.
    pub editions: &'a [(u8, String)],
}

/// A scan period stated by a CAT034 record (I034/041).
#[derive(Debug, Clone, PartialEq)]
pub struct ScanPeriodFact {
    pub sensor: String,
    /// The record's time, if it had I034/030.
    pub time_ns: Option<i64>,
    pub period_s: f64,
}

/// What was quarantined.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum QuarantineKind {
    /// One record that decoded but gave no plot (or scan period).
    Record { category: u8 },
    /// Bytes that could not be decoded (a damaged block, a bad frame).
    Bytes { len: u64 },
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Quarantined {
    /// Ordinal of the payload (datagram, MCAP message, raw file) in the
    /// file, counting from 0; `None` for faults of the framing itself.
    pub payload: Option<u64>,
    /// Where: "byte N" in raw and capture files, "MCAP message N, byte M"
    /// in MCAP (whose messages may be compressed).
    pub location: String,
    pub kind: QuarantineKind,
    pub reason: String,
}

/// Tallies of one file; every record is a plot, a scan period, another
/// CAT034 message, or quarantined.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct AsterixCounts {
    /// Datagrams / MCAP messages / raw files carrying ASTERIX.
    pub payloads: u64,
    /// Frames or messages that carry no ASTERIX (not UDP, other schemas).
    pub skipped: u64,
    pub blocks: u64,
    pub cat048_records: u64,
    pub cat034_records: u64,
    pub plots: u64,
    pub scan_periods: u64,
    /// CAT034 records without a rotation period (sector crossings, ...).
    pub other_cat034: u64,
    pub quarantined_records: u64,
    pub damaged_bytes: u64,
    pub damaged_spans: u64,
}

/// Everything one file gave.
#[derive(Debug, Clone, PartialEq)]
pub struct AsterixInput {
    pub framing: Framing,
    /// In file order.
    pub plots: Vec<Plot>,
    /// Where each plot came from: (payload ordinal, record ordinal within
    /// the payload), parallel to `plots`.
    pub plot_origins: Vec<(u64, u32)>,
    pub scan_periods: Vec<ScanPeriodFact>,
    pub quarantine: Vec<Quarantined>,
    pub counts: AsterixCounts,
}

#[derive(Debug, thiserror::Error)]
pub enum AsterixInputError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error(transparent)]
    Edition(#[from] super::EditionError),
    #[error("{origin}: raw ASTERIX has no capture timestamps; give the UTC date of its first record (--date YYYY-MM-DD)")]
    NeedDate { origin: String },
}

/// Reads and decodes one file.
pub fn read_asterix_file(
    path: &Path,
    opts: &AsterixOptions<'_>,
) -> Result<AsterixInput, AsterixInputError> {
    let reader = AsterixReader::open(path).map_err(|source| AsterixInputError::Io {
        path: path.display().to_string(),
        source,
    })?;
    decode_asterix(&reader, &path.display().to_string(), opts)
}

/// Where plots go as they are decoded: (plot, (payload ordinal, record
/// ordinal in the payload)).
pub type PlotSink<'s> = &'s mut dyn FnMut(Plot, (u64, u32));

/// Like `read_asterix_file`, but each plot goes to `sink` as it is
/// decoded instead of into `plots` / `plot_origins` (which stay empty), so
/// that a long file's plots need not be held at once.
pub fn read_asterix_file_into(
    path: &Path,
    opts: &AsterixOptions<'_>,
    sink: PlotSink<'_>,
) -> Result<AsterixInput, AsterixInputError> {
    let reader = AsterixReader::open(path).map_err(|source| AsterixInputError::Io {
        path: path.display().to_string(),
        source,
    })?;
    decode_impl(&reader, &path.display().to_string(), opts, Some(sink))
}

/// Decodes a file already in memory; `origin` names it in errors.
pub fn decode_asterix(
    reader: &AsterixReader,
    origin: &str,
    opts: &AsterixOptions<'_>,
) -> Result<AsterixInput, AsterixInputError> {
    decode_impl(reader, origin, opts, None)
}

fn decode_impl(
    reader: &AsterixReader,
    origin: &str,
    opts: &AsterixOptions<'_>,
    sink: Option<PlotSink<'_>>,
) -> Result<AsterixInput, AsterixInputError> {
    for (category, edition) in opts.editions {
        super::check_edition(*category, edition)?;
    }
    if !reader.framing().has_capture_times() && opts.date.is_none() {
        return Err(AsterixInputError::NeedDate {
            origin: origin.to_string(),
        });
    }
    let mut st = State {
        opts,
        sink,
        resolver: TimeResolver::new(opts.date),
        out: AsterixInput {
            framing: reader.framing(),
            plots: Vec::new(),
            plot_origins: Vec::new(),
            scan_periods: Vec::new(),
            quarantine: Vec::new(),
            counts: AsterixCounts::default(),
        },
    };
    let mcap = reader.framing() == Framing::Mcap;
    let file_len = reader.bytes().len() as u64;
    reader.for_each(|ev| match ev {
        FramingEvent::Payload(p) => {
            let ordinal = st.out.counts.payloads;
            st.out.counts.payloads += 1;
            let loc = |off: usize| {
                if mcap {
                    format!("MCAP message {}, byte {off}", p.source_offset)
                } else {
                    format!("byte {}", p.source_offset + off as u64)
                }
            };
            let mut records = Vec::new();
            let mut damage: Vec<Damage> = Vec::new();
            let c = decode_stream(
                &p.bytes,
                |off, r| records.push((off, r)),
                |d| damage.push(d),
            );
            st.out.counts.blocks += c.blocks as u64;
            for (ri, (off, r)) in records.into_iter().enumerate() {
                st.record(&r, p.capture_time_ns, &loc(off), (ordinal, ri as u32));
            }
            for d in damage {
                st.out.counts.damaged_spans += 1;
                st.out.counts.damaged_bytes += d.bytes as u64;
                st.out.quarantine.push(Quarantined {
                    payload: Some(ordinal),
                    location: loc(d.offset),
                    kind: QuarantineKind::Bytes {
                        len: d.bytes as u64,
                    },
                    reason: d.error.to_string(),
                });
            }
        }
        FramingEvent::Skipped { .. } => st.out.counts.skipped += 1,
        FramingEvent::Fault {
            offset,
            reason,
            fatal,
        } => {
            // A fatal fault gives up the rest of the file; other faults
            // one frame, whose length the framing could not tell.
            let len = if fatal && !mcap {
                file_len.saturating_sub(offset)
            } else {
                0
            };
            st.out.counts.damaged_spans += 1;
            st.out.counts.damaged_bytes += len;
            st.out.quarantine.push(Quarantined {
                payload: None,
                location: if mcap {
                    format!("MCAP message {offset}")
                } else {
                    format!("byte {offset}")
                },
                kind: QuarantineKind::Bytes { len },
                reason: if fatal {
                    format!("{reason}; the rest of the file is lost")
                } else {
                    reason
                },
            });
        }
    });
    Ok(st.out)
}

struct State<'o, 'a, 's> {
    opts: &'o AsterixOptions<'a>,
    sink: Option<PlotSink<'s>>,
    resolver: TimeResolver,
    out: AsterixInput,
}

impl State<'_, '_, '_> {
    fn quarantine(&mut self, category: u8, location: &str, payload: u64, reason: String) {
        self.out.counts.quarantined_records += 1;
        self.out.quarantine.push(Quarantined {
            payload: Some(payload),
            location: location.to_string(),
            kind: QuarantineKind::Record { category },
            reason,
        });
    }

    /// The sensor of a SAC/SIC, or the reason there is none.
    fn sensor(&self, source: Option<(u8, u8)>, item: &str) -> Result<(SensorIdx, String), String> {
        let Some((sac, sic)) = source else {
            return Err(format!("no {item} data source identifier"));
        };
        let Some(id) = self.opts.map.sensor(sac, sic) else {
            return Err(format!(
                "no sensor mapped to SAC/SIC {sac}/{sic} (--asterix-map)"
            ));
        };
        match self.opts.sensor_ids.iter().position(|s| s == id) {
            Some(i) if i <= SensorIdx::MAX as usize => Ok((i as SensorIdx, id.to_string())),
            _ => Err(format!(
                "sensor {id} (SAC/SIC {sac}/{sic}) is not described (--sensors)"
            )),
        }
    }

    fn time(&mut self, tod: u32, capture: Option<i64>) -> Result<i64, String> {
        self.resolver
            .resolve(tod, capture)
            .map_err(|e: TimeError| e.to_string())
    }

    fn record(&mut self, r: &Record, capture: Option<i64>, location: &str, origin: (u64, u32)) {
        match r {
            Record::Cat048(rec) => {
                self.out.counts.cat048_records += 1;
                let result = (|| {
                    let (idx, id) = self.sensor(rec.source, "I048/010")?;
                    let tod = rec.time_of_day.ok_or("no I048/140 time of day")?;
                    let t = self.time(tod, capture)?;
                    plot_from_cat048(rec, idx, &id, t).map_err(|e| e.to_string())
                })();
                match result {
                    Ok(p) => {
                        self.out.counts.plots += 1;
                        match &mut self.sink {
                            Some(sink) => sink(p, origin),
                            None => {
                                self.out.plots.push(p);
                                self.out.plot_origins.push(origin);
                            }
                        }
                    }
                    Err(reason) => self.quarantine(48, location, origin.0, reason),
                }
            }
            Record::Cat034(rec) => {
                self.out.counts.cat034_records += 1;
                let Some(period_s) = rec.antenna_rotation_period_s() else {
                    self.out.counts.other_cat034 += 1;
                    return;
                };
                let result = (|| {
                    let (_, id) = self.sensor(rec.source, "I034/010")?;
                    if period_s <= 0.0 {
                        return Err("I034/041 antenna rotation period is 0".to_string());
                    }
                    let time_ns = match rec.time_of_day {
                        Some(tod) => Some(self.time(tod, capture)?),
                        None => None,
                    };
                    Ok(ScanPeriodFact {
                        sensor: id,
                        time_ns,
                        period_s,
                    })
                })();
                match result {
                    Ok(f) => {
                        self.out.counts.scan_periods += 1;
                        self.out.scan_periods.push(f);
                    }
                    Err(reason) => self.quarantine(34, location, origin.0, reason),
                }
            }
        }
    }
}

/// Per sensor, the median of the scan periods stated (sorted by id).
pub fn median_scan_periods(facts: &[ScanPeriodFact]) -> Vec<(String, f64)> {
    let mut by: std::collections::BTreeMap<&str, Vec<f64>> = Default::default();
    for f in facts {
        by.entry(&f.sensor).or_default().push(f.period_s);
    }
    by.into_iter()
        .map(|(id, mut v)| {
            v.sort_by(f64::total_cmp);
            let n = v.len();
            let m = if n % 2 == 1 {
                v[n / 2]
            } else {
                (v[n / 2 - 1] + v[n / 2]) / 2.0
            };
            (id.to_string(), m)
        })
        .collect()
}
