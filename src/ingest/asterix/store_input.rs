//! ASTERIX files into the plot store: which inputs are ASTERIX, and the
//! ingest run's handling of one such file (the stage's plots into the same
//! spill, dedup and partitions as MCAP JSON plots; its quarantine into the
//! store's quarantine; its tallies into `InputCounts`). Owns no decoding
//! (`stage`) and no store format (`store`).
//!
//! Counting rule (docs/asterix.md): an ASTERIX "message" is one record,
//! one skipped frame, or one damaged span. A CAT048 record is a plot
//! message with one plot; a CAT034 record with a rotation period is a
//! sensor message; other CAT034 records (sector crossings, ...) and frames
//! or MCAP messages that carry no ASTERIX are skipped; damaged spans and
//! CAT034 records that cannot be used are quarantined messages.

use std::collections::BTreeMap;
use std::path::Path;

use super::framing::{detect_framing, Framing, SCHEMA_NAME};
use super::sensors::SacSicMap;
use super::stage::read_asterix_file_into;
use super::stage::{median_scan_periods, QuarantineKind};
use super::time::UtcDate;
use super::{AsterixInputError, AsterixOptions};
use crate::ingest::spill::SpillPlot;
use crate::ingest::{io_err, source, IngestError, Run, MAX_TIME_NS};
use crate::model::schema_name;
use crate::model::Plot;
use crate::store::parts::QuarantineRow;

/// How ingest decides whether an input is ASTERIX.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum InputFormat {
    /// pcap / pcapng captures (by their magic), `.ast` / `.asterix` files,
    /// and MCAP files with a `radalign.Asterix` channel are ASTERIX; other
    /// MCAP files are JSON plots.
    #[default]
    Auto,
    /// Every input is an MCAP file of JSON plots.
    Mcap,
    /// Every input is ASTERIX, its framing told by its first bytes (MCAP,
    /// pcap, pcapng; anything else is raw data blocks).
    Asterix,
}

impl std::str::FromStr for InputFormat {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "auto" => Ok(InputFormat::Auto),
            "mcap" => Ok(InputFormat::Mcap),
            "asterix" => Ok(InputFormat::Asterix),
            _ => Err(format!("unknown input format {s:?} (auto, mcap, asterix)")),
        }
    }
}

/// The ASTERIX part of `IngestOptions`.
#[derive(Debug, Clone, Default)]
pub struct AsterixIngestOptions {
    pub input_format: InputFormat,
    /// SAC/SIC -> sensor id (`--asterix-map`); required once an input is
    /// ASTERIX.
    pub map: Option<SacSicMap>,
    /// UTC date of the first record of raw files (`--date`).
    pub date: Option<UtcDate>,
    /// Editions the feed is stated to be in (`--asterix-edition`).
    pub editions: Vec<(u8, String)>,
}

/// File name extensions of ASTERIX inputs (folders are searched for these
/// besides `*.mcap`).
pub const ASTERIX_EXTENSIONS: &[&str] = &["ast", "asterix", "pcap", "pcapng"];

pub fn is_asterix_extension(ext: &std::ffi::OsStr) -> bool {
    let e = ext.to_string_lossy().to_ascii_lowercase();
    ASTERIX_EXTENSIONS.contains(&e.as_str())
}

/// Whether `path` is read by the ASTERIX stage. A file named `.pcap` or
/// `.pcapng` that is no capture is an error rather than a guess.
pub fn is_asterix_input(path: &Path, format: InputFormat) -> Result<bool, IngestError> {
    match format {
        InputFormat::Mcap => return Ok(false),
        InputFormat::Asterix => return Ok(true),
        InputFormat::Auto => {}
    }
    let framing = detect_framing(path).map_err(io_err(path))?;
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    match framing {
        Framing::Pcap | Framing::Pcapng => Ok(true),
        Framing::Mcap => mcap_carries_asterix(path),
        Framing::Raw if ext == "pcap" || ext == "pcapng" => Err(IngestError::BadInput {
            path: path.to_path_buf(),
            reason: format!("named .{ext} but not a pcap or pcapng capture (no capture magic)"),
        }),
        Framing::Raw => Ok(ext == "ast" || ext == "asterix"),
    }
}

/// Whether an MCAP file carries ASTERIX: its summary lists a
/// `radalign.Asterix` schema; without a summary listing schemas (a cut
/// file, say), the schema of its first message of `radalign.Asterix`, `radalign.Plot` or
/// `radalign.PlotBatch` decides.
fn mcap_carries_asterix(path: &Path) -> Result<bool, IngestError> {
    // A summary may leave the schemas out; then it says nothing.
    if let Some(names) = summary_schema_names(path).map_err(io_err(path))? {
        if !names.is_empty() {
            return Ok(names.iter().any(|n| n == SCHEMA_NAME));
        }
    }
    let f = std::fs::File::open(path).map_err(io_err(path))?;
    let limit = 256 << 20;
    let mut outer = source::OuterReader::new(f, limit);
    let mut schemas: BTreeMap<u16, String> = BTreeMap::new();
    let mut channels: BTreeMap<u16, u16> = BTreeMap::new();
    loop {
        let units = match outer.next_batch(1 << 20) {
            Ok(u) if u.is_empty() => return Ok(false),
            Ok(u) => u,
            Err(source::OpenError::Io(e)) => return Err(io_err(path)(e)),
            // Not readable as MCAP: the JSON path says why.
            Err(source::OpenError::NotMcap(_)) => return Ok(false),
        };
        for u in units {
            let recs = match u {
                source::Unit::Loose(r) => r,
                source::Unit::Chunk { body, .. } => match source::decode_chunk(&body, limit) {
                    Ok(r) => r,
                    Err(_) => continue,
                },
            };
            for i in 0..recs.len() {
                let (opcode, body) = recs.get(i);
                match crate::ingest::decode::parse_record(opcode, body) {
                    Ok(mcap::records::Record::Schema { header, .. }) => {
                        schemas.insert(header.id, header.name);
                    }
                    Ok(mcap::records::Record::Channel(c)) => {
                        channels.insert(c.id, c.schema_id);
                    }
                    Ok(mcap::records::Record::Message { header, .. }) => {
                        let name = channels
                            .get(&header.channel_id)
                            .and_then(|s| schemas.get(s))
                            .map(String::as_str);
                        match name {
                            Some(SCHEMA_NAME) => return Ok(true),
                            Some(schema_name::PLOT | schema_name::PLOT_BATCH) => return Ok(false),
                            _ => {}
                        }
                    }
                    _ => {}
                }
            }
        }
    }
}

/// The schema names of an MCAP file's summary section, or `None` if the
/// file has no footer or no summary.
fn summary_schema_names(path: &Path) -> std::io::Result<Option<Vec<String>>> {
    let mut f = std::fs::File::open(path)?;
    let Ok(Some(summary)) = source::read_summary(&mut f, 1 << 30) else {
        return Ok(None);
    };
    let d = &summary.definitions;
    Ok(Some(
        (0..d.len())
            .filter_map(
                |i| match crate::ingest::decode::parse_record(d.get(i).0, d.get(i).1) {
                    Ok(mcap::records::Record::Schema { header, .. }) => Some(header.name),
                    _ => None,
                },
            )
            .collect(),
    ))
}

impl Run<'_> {
    /// Reads one ASTERIX file into the run: plots to the spill, damage
    /// and unusable records to the quarantine, tallies to the file's counts.
    pub(in crate::ingest) fn ingest_asterix(
        &mut self,
        fi: usize,
        path: &Path,
        bar: Option<&indicatif::ProgressBar>,
    ) -> Result<(), IngestError> {
        let opts = self.opts;
        let ax = &opts.asterix;
        let bad = |reason: String| IngestError::BadInput {
            path: path.to_path_buf(),
            reason,
        };
        let map = ax.map.as_ref().ok_or_else(|| {
            bad("ASTERIX input names radars only by SAC/SIC: give the map to sensor ids (--asterix-map FILE)".into())
        })?;
        // Every mapped id is accepted here; whether a sensor is described
        // is decided at the end of the run, as for MCAP plots.
        let ids: Vec<String> = map.entries().into_iter().map(|e| e.id).collect();
        let stage_opts = AsterixOptions {
            map,
            sensor_ids: &ids,
            date: ax.date,
            editions: &ax.editions,
        };
        let name = self.file_names[fi].clone();
        // Plots go to the spill as they are decoded; the first error stops
        // taking them and is returned once the stage is done.
        let mut failed: Option<IngestError> = None;
        let mut sink = |p: Plot, (payload, record): (u64, u32)| {
            if failed.is_none() {
                if let Err(e) = self.asterix_plot(fi, &name, &ids, p, payload, record) {
                    failed = Some(e);
                }
            }
        };
        let input = read_asterix_file_into(path, &stage_opts, &mut sink).map_err(|e| match e {
            AsterixInputError::Io { source, .. } => io_err(path)(source),
            AsterixInputError::Edition(e) => bad(e.to_string()),
            AsterixInputError::NeedDate { .. } => bad(
                "raw ASTERIX has no capture timestamps; give the UTC date of its first record (--date YYYY-MM-DD)".into(),
            ),
        })?;
        if let Some(e) = failed {
            return Err(e);
        }
        if let Some(b) = bar {
            b.inc(std::fs::metadata(path).map(|m| m.len()).unwrap_or(0));
        }
        let c = input.counts;
        let q_records = |cat: u8| {
            input
                .quarantine
                .iter()
                .filter(|q| q.kind == QuarantineKind::Record { category: cat })
                .count() as u64
        };
        let (q048, q034) = (q_records(48), q_records(34));
        {
            let n = &mut self.counts[fi];
            n.messages += c.cat048_records + c.cat034_records + c.skipped + c.damaged_spans;
            n.plot_messages += c.cat048_records;
            n.plots += c.cat048_records;
            n.quarantined_plots += q048;
            n.sensor_messages += c.scan_periods;
            n.skipped += c.skipped + c.other_cat034;
            n.quarantined_messages += q034 + c.damaged_spans;
        }
        for q in &input.quarantine {
            let (kind, plots, reason) = match q.kind {
                QuarantineKind::Record { category } => (
                    if category == 48 { "plot" } else { "message" },
                    (category == 48) as u32,
                    format!("{}: CAT{category:03} record: {}", q.location, q.reason),
                ),
                QuarantineKind::Bytes { len } if len > 0 => (
                    "message",
                    0,
                    format!("{}: {len} byte(s) not decoded: {}", q.location, q.reason),
                ),
                QuarantineKind::Bytes { .. } => {
                    ("message", 0, format!("{}: {}", q.location, q.reason))
                }
            };
            self.q(QuarantineRow {
                file: &name,
                message_index: q.payload,
                chunk_index: None,
                channel: None,
                kind,
                reason: &reason,
                plots,
                raw: &[],
            })?;
        }
        if input.framing == Framing::Mcap && c.skipped > 0 {
            let (described, plots_skipped) = self.mcap_sensors(fi, path, &name)?;
            let other = c.skipped - described;
            if plots_skipped > 0 {
                self.warnings[fi].push(format!(
                    "{plots_skipped} radalign.Plot / radalign.PlotBatch message(s) skipped: a file with {SCHEMA_NAME} channels is read as ASTERIX (and its radalign.Sensor descriptions); {other} message(s) skipped in all"
                ));
            }
        }
        self.check_scan_periods(fi, &input.scan_periods)?;
        Ok(())
    }

    /// One decoded plot: the plausible time window, then the spill.
    fn asterix_plot(
        &mut self,
        fi: usize,
        name: &str,
        ids: &[String],
        p: Plot,
        payload: u64,
        record: u32,
    ) -> Result<(), IngestError> {
        if !(0..MAX_TIME_NS).contains(&p.time_ns) {
            self.counts[fi].quarantined_plots += 1;
            return self.q(QuarantineRow {
                file: name,
                message_index: Some(payload),
                chunk_index: None,
                channel: None,
                kind: "plot",
                reason: &format!(
                    "payload {payload}, record {record}: time_ns {} outside the plausible window [1970-01-01, 2200-01-01)",
                    p.time_ns
                ),
                plots: 1,
                raw: &[],
            });
        }
        let sensor = self.intern(&ids[p.sensor as usize]);
        self.spill(SpillPlot::of(&p, sensor, fi as u32, payload, record, None))
    }

    /// The `radalign.Sensor` messages of an ASTERIX MCAP file (which the
    /// stage skipped): descriptions as in a JSON recording, bad ones
    /// quarantined; both move from `skipped` to their own count. Returns
    /// (sensor messages, plot messages skipped).
    fn mcap_sensors(
        &mut self,
        fi: usize,
        path: &Path,
        name: &str,
    ) -> Result<(u64, u64), IngestError> {
        let bytes = std::fs::read(path).map_err(io_err(path))?;
        let Ok(stream) = mcap::MessageStream::new(&bytes) else {
            return Ok((0, 0));
        };
        let (mut sensors, mut plots) = (0u64, 0u64);
        // A damaged end was reported by the stage already.
        for (index, m) in stream
            .enumerate()
            .map_while(|(i, m)| m.ok().map(|m| (i, m)))
        {
            let schema = m.channel.schema.as_ref().map(|s| s.name.as_str());
            match schema {
                Some(schema_name::PLOT | schema_name::PLOT_BATCH) => plots += 1,
                Some(schema_name::SENSOR) => {
                    sensors += 1;
                    self.counts[fi].skipped -= 1;
                    let parsed = serde_json::from_slice::<crate::model::Sensor>(&m.data)
                        .map_err(|e| format!("invalid radalign.Sensor JSON: {e}"))
                        .and_then(|s| {
                            s.validate()
                                .map(|()| s)
                                .map_err(|e| format!("invalid sensor: {e}"))
                        });
                    match parsed {
                        Ok(s) => {
                            self.counts[fi].sensor_messages += 1;
                            self.describe(fi, s);
                        }
                        Err(reason) => {
                            self.counts[fi].quarantined_messages += 1;
                            self.q(QuarantineRow {
                                file: name,
                                message_index: Some(index as u64),
                                chunk_index: None,
                                channel: Some(&m.channel.topic),
                                kind: "message",
                                reason: &format!("MCAP message {index}: {reason}"),
                                plots: 0,
                                raw: &m.data[..m.data.len().min(crate::store::parts::RAW_LIMIT)],
                            })?;
                        }
                    }
                }
                _ => {}
            }
        }
        Ok((sensors, plots))
    }

    /// Warns where CAT034's antenna rotation period disagrees with the
    /// sensor description in force (which is what the replay uses).
    fn check_scan_periods(
        &mut self,
        fi: usize,
        facts: &[super::ScanPeriodFact],
    ) -> Result<(), IngestError> {
        let mut described: BTreeMap<String, f64> = self
            .base
            .iter()
            .chain(self.recorded.iter())
            .map(|(id, s)| (id.clone(), s.scan_period_s))
            .collect();
        if let Some(p) = &self.opts.sensors_file {
            for s in crate::ingest::load_sensors_file(p)? {
                described.insert(s.id, s.scan_period_s);
            }
        }
        for (id, stated) in median_scan_periods(facts) {
            if let Some(&d) = described.get(&id) {
                // I034/041 has a 1/128 s LSB.
                if (stated - d).abs() > 1.0 / 128.0 + 0.01 * d {
                    self.warnings[fi].push(format!(
                        "sensor {id}: CAT034 I034/041 states a scan period of {stated:.3} s, its description {d:.3} s (the description is used)"
                    ));
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ingest::asterix::framing::{encode_recording, Datagram};

    fn grams() -> Vec<Datagram> {
        (0..3000)
            .map(|i| Datagram {
                time_ns: 1_000_000 * i,
                topic: "/asterix/R1".into(),
                bytes: vec![48, 0, 3],
            })
            .collect()
    }

    fn classify(dir: &Path, name: &str, bytes: &[u8], f: InputFormat) -> Result<bool, String> {
        let p = dir.join(name);
        std::fs::write(&p, bytes).unwrap();
        is_asterix_input(&p, f).map_err(|e| e.to_string())
    }

    #[test]
    fn which_inputs_are_asterix() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        let g = grams();
        let mcap = encode_recording(Framing::Mcap, &g).unwrap();
        let auto = InputFormat::Auto;
        assert_eq!(
            summary_schema_names(&{
                let p = d.join("s.mcap");
                std::fs::write(&p, &mcap).unwrap();
                p
            })
            .unwrap(),
            Some(vec![SCHEMA_NAME.to_string()])
        );
        assert_eq!(classify(d, "a.mcap", &mcap, auto), Ok(true));
        // Cut: no footer, so the first message decides.
        let cut = &mcap[..mcap.len() * 2 / 3];
        assert_eq!(classify(d, "cut.mcap", cut, auto), Ok(true));
        let pcap = encode_recording(Framing::Pcap, &g).unwrap();
        assert_eq!(classify(d, "x.bin", &pcap, auto), Ok(true));
        let raw = encode_recording(Framing::Raw, &g).unwrap();
        assert_eq!(classify(d, "x.AST", &raw, auto), Ok(true));
        assert_eq!(classify(d, "x.bin", &raw, auto), Ok(false));
        assert_eq!(classify(d, "x.bin", &raw, InputFormat::Asterix), Ok(true));
        assert_eq!(classify(d, "x.ast", &raw, InputFormat::Mcap), Ok(false));
        let e = classify(d, "x.pcapng", &raw, auto).unwrap_err();
        assert!(e.contains("x.pcapng") && e.contains("not a pcap"), "{e}");
        // A JSON recording (the simulator's schemas, no radalign.Asterix).
        let mut w = mcap::WriteOptions::new()
            .create(std::io::Cursor::new(Vec::new()))
            .unwrap();
        let s = w
            .add_schema(schema_name::PLOT, "jsonschema", b"{}")
            .unwrap();
        let c = w
            .add_channel(s, "/radar/R1/plots", "json", &BTreeMap::new())
            .unwrap();
        let h = mcap::records::MessageHeader {
            channel_id: c,
            sequence: 1,
            log_time: 5,
            publish_time: 5,
        };
        w.write_to_known_channel(&h, b"{}").unwrap();
        w.finish().unwrap();
        let json = w.into_inner().into_inner();
        assert_eq!(classify(d, "j.mcap", &json, auto), Ok(false));
        assert_eq!(
            classify(d, "j2.mcap", &json[..json.len() - 20], auto),
            Ok(false)
        );
        assert_eq!("asterix".parse(), Ok(InputFormat::Asterix));
        assert!("json".parse::<InputFormat>().is_err());
        assert!(is_asterix_extension(std::ffi::OsStr::new("PCAPNG")));
        assert!(!is_asterix_extension(std::ffi::OsStr::new("mcap")));
    }
}
