//! Ingest: MCAP recordings -> validated plots in the Parquet store, with
//! every message accounted for (see `store::InputCounts` for the counting
//! rule). This module owns the pipeline (read, decode in parallel, spill
//! sorted runs, merge, dedup, commit); the on-disk format belongs to
//! `store`, the MCAP record reading to `source`; ASTERIX files are
//! dispatched to `asterix::store_input`, which feeds the same run. It must
//! not touch any other stage.
//!
//! Rules:
//! - Plausible time window: a plot's `time_ns` must lie in
//!   [1970-01-01, 2200-01-01) and, when its message has a non-zero
//!   `log_time`, within one day of that log time.
//! - Sensors in force: the store's table, replaced per id by descriptions
//!   read from the recordings (later ones win), replaced by `--sensors`.
//!   A plot is quarantined when its sensor is not in that table at the end
//!   of the run (a description may come after the plots it describes).
//! - Duplicates: same sensor, time, range and azimuth (bit for bit). The
//!   first by (file order, message index, plot index) is stored; others
//!   are counted. Plots already in the store count as duplicates too; only
//!   existing parts of the same sensor and date whose time range overlaps
//!   are read for that.
//! - Crash safety: the store's write protocol is `store::StoreWriter`'s
//!   (lock, debris cleanup, scratch, staged parts renamed once all are
//!   complete, then sensors.json, then manifest.json as the commit point).

pub mod asterix;
pub(crate) mod decode;
pub(crate) mod source;
mod spill;

use crate::model::Sensor;
use crate::store::layout;
use crate::store::manifest::{FileEntry, InputCounts, Manifest, PartEntry, QuarantineEntry};
use crate::store::parts::{
    PartWriter, PendingFile, PlotRow, QuarantineRow, QuarantineWriter, RAW_LIMIT,
};
use crate::store::{StoreError, StoreReader, StoreWriter, TimeRange};
use rayon::prelude::*;
use serde::Serialize;
use source::{End, OpenError, OuterReader, Records, Unit};
use spill::{SpillPlot, Spiller};
use std::collections::{BTreeMap, BTreeSet};
use std::fs::File;
use std::io::{BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

pub use decode::{MAX_TIME_NS, WINDOW_NS};

/// Tuning and inputs of an ingest run.
#[derive(Debug, Clone)]
pub struct IngestOptions {
    /// A JSON list of sensor descriptions that wins over the recordings.
    pub sensors_file: Option<PathBuf>,
    /// Largest record (and decompressed chunk) accepted, bytes.
    pub record_length_limit: usize,
    /// Plots buffered before a sorted run is spilled to disk.
    pub spill_plots: usize,
    /// Rows per plot part before a new part is started.
    pub part_rows: usize,
    /// Record bytes read per parallel decoding batch.
    pub batch_bytes: usize,
    /// Draw a progress bar on stderr.
    pub progress: bool,
    /// Which inputs are ASTERIX, and what reading them needs.
    pub asterix: asterix::store_input::AsterixIngestOptions,
}

impl Default for IngestOptions {
    fn default() -> Self {
        IngestOptions {
            sensors_file: None,
            record_length_limit: 256 << 20,
            spill_plots: 2_000_000,
            part_rows: 1 << 20,
            batch_bytes: 16 << 20,
            progress: false,
            asterix: Default::default(),
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum IngestError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: {reason}")]
    BadInput { path: PathBuf, reason: String },
    #[error(transparent)]
    Store(#[from] StoreError),
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> IngestError + '_ {
    move |source| IngestError::Io {
        path: path.to_path_buf(),
        source,
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FileStatus {
    Ingested,
    /// Its content hash is already in the manifest (or earlier in this run).
    AlreadyIngested,
    /// Not read at all (not a recording radalign reads, unreadable from
    /// its first byte) while other inputs were: quarantined with its
    /// reason and named in the store's warnings; the rest is ingested.
    Rejected,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FileSummary {
    pub file: String,
    pub sha256: String,
    pub status: FileStatus,
    pub counts: InputCounts,
    pub warnings: Vec<String>,
}

/// What a run did. Deterministic: no wall-clock, no paths (files are
/// named by their base names).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct IngestSummary {
    pub files: Vec<FileSummary>,
    /// Sum over the files ingested by this run.
    pub counts: InputCounts,
    pub parts_written: u64,
    pub quarantine_rows: u64,
    /// Sensors in force after the run.
    pub sensors: usize,
    /// Plot rows in the whole store after the run.
    pub store_plots: u64,
}

impl IngestSummary {
    /// Input files not read at all (`FileStatus::Rejected`).
    pub fn rejected_files(&self) -> usize {
        self.files
            .iter()
            .filter(|f| f.status == FileStatus::Rejected)
            .count()
    }

    /// The one-line summary the CLI prints.
    pub fn line(&self) -> String {
        let c = &self.counts;
        let skipped_files = self
            .files
            .iter()
            .filter(|f| f.status == FileStatus::AlreadyIngested)
            .count();
        let warnings: usize = self.files.iter().map(|f| f.warnings.len()).sum();
        format!(
            "ingested {} file(s) ({} already in store, {} rejected): messages {} = sensor {} + plot {} + quarantined {} + skipped {}; \
             plots {} = stored {} + duplicates {} + quarantined {}; corrupt chunks {}; warnings {}; store holds {} plots of {} sensors",
            self.files.len() - skipped_files - self.rejected_files(),
            skipped_files,
            self.rejected_files(),
            c.messages,
            c.sensor_messages,
            c.plot_messages,
            c.quarantined_messages,
            c.skipped,
            c.plots,
            c.stored,
            c.duplicates,
            c.quarantined_plots,
            c.quarantined_chunks,
            warnings,
            self.store_plots,
            self.sensors
        )
    }
}

/// Files named by `inputs` (folders: every `*.mcap` and ASTERIX file
/// (`*.ast`, `*.pcap`, ...) below, sorted), with the names the manifest
/// records.
fn expand_inputs(inputs: &[PathBuf]) -> Result<Vec<PathBuf>, IngestError> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) -> Result<(), IngestError> {
        let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
            .map_err(io_err(dir))?
            .map(|e| e.map(|e| e.path()))
            .collect::<Result<_, _>>()
            .map_err(io_err(dir))?;
        entries.sort();
        for p in entries {
            if p.is_dir() {
                walk(&p, out)?;
            } else if p
                .extension()
                .is_some_and(|e| e == "mcap" || asterix::store_input::is_asterix_extension(e))
            {
                out.push(p);
            }
        }
        Ok(())
    }
    let mut out = Vec::new();
    for i in inputs {
        let meta = std::fs::metadata(i).map_err(io_err(i))?;
        if meta.is_dir() {
            let before = out.len();
            walk(i, &mut out)?;
            if out.len() == before {
                return Err(IngestError::BadInput {
                    path: i.clone(),
                    reason: "folder holds no *.mcap or ASTERIX file".into(),
                });
            }
        } else {
            out.push(i.clone());
        }
    }
    // A FIFO or a device would block or never end; an empty file holds
    // nothing to audit. Refused before any work starts.
    for p in &out {
        let meta = std::fs::metadata(p).map_err(io_err(p))?;
        let reason = if !meta.is_file() {
            Some("not a regular file (a pipe, socket or device)")
        } else if meta.len() == 0 {
            Some("empty file")
        } else {
            None
        };
        if let Some(reason) = reason {
            return Err(IngestError::BadInput {
                path: p.clone(),
                reason: reason.into(),
            });
        }
    }
    Ok(out)
}

fn sha256_file(path: &Path) -> Result<(String, u64), IngestError> {
    crate::util::sha256_file(path).map_err(io_err(path))
}

fn load_sensors_file(path: &Path) -> Result<Vec<Sensor>, IngestError> {
    let bytes = std::fs::read(path).map_err(io_err(path))?;
    let list: Vec<Sensor> = serde_json::from_slice(&bytes).map_err(|e| IngestError::BadInput {
        path: path.to_path_buf(),
        reason: format!("not a JSON list of sensors: {e}"),
    })?;
    let mut seen = BTreeSet::new();
    for s in &list {
        s.validate().map_err(|e| IngestError::BadInput {
            path: path.to_path_buf(),
            reason: format!("sensor {:?}: {e}", s.id),
        })?;
        if !seen.insert(s.id.clone()) {
            return Err(IngestError::BadInput {
                path: path.to_path_buf(),
                reason: format!("sensor {:?} described twice", s.id),
            });
        }
    }
    Ok(list)
}

/// The store-relative path of this ingest's quarantine part: one past the
/// highest listed.
fn next_quarantine_part(manifest: &Manifest) -> String {
    let q_number = manifest
        .quarantine
        .iter()
        .filter_map(|q| layout::part_number(&q.path))
        .max()
        .map_or(0, |n| n + 1);
    layout::quarantine_rel_path(q_number)
}

impl<'a> Run<'a> {
    /// The decode phase's state for the inputs `file_names`, starting from
    /// the store's sensors and `--sensors`.
    fn new(
        opts: &'a IngestOptions,
        manifest: &Manifest,
        overrides: &[Sensor],
        scratch: &Path,
        raw: BufWriter<File>,
        quarantine: QuarantineWriter,
        file_names: Vec<String>,
    ) -> Self {
        let base: BTreeMap<String, Sensor> = manifest
            .sensors
            .iter()
            .map(|s| (s.id.clone(), s.clone()))
            .collect();
        let mut known: BTreeSet<String> = base.keys().cloned().collect();
        known.extend(overrides.iter().map(|s| s.id.clone()));
        let n = file_names.len();
        Run {
            opts,
            names: Vec::new(),
            name_ids: BTreeMap::new(),
            known_id: Vec::new(),
            known,
            recorded: BTreeMap::new(),
            override_ids: overrides.iter().map(|s| s.id.clone()).collect(),
            base,
            spiller: Spiller::new(scratch, opts.spill_plots),
            raw,
            raw_len: 0,
            quarantine,
            partitions: BTreeMap::new(),
            file_days: BTreeMap::new(),
            counts: vec![InputCounts::default(); n],
            warnings: vec![Vec::new(); n],
            file_names,
            scratch: scratch.to_path_buf(),
            rejected: Vec::new(),
        }
    }
}

/// A file to ingest: its index among the summaries, its path and size.
type NewInput = (usize, PathBuf, u64);

/// Every input's summary, and the inputs whose content (by hash) the store
/// does not hold yet.
fn new_inputs(
    files: &[PathBuf],
    manifest: &Manifest,
) -> Result<(Vec<FileSummary>, Vec<NewInput>), IngestError> {
    let mut seen: BTreeSet<String> = manifest.files.iter().map(|f| f.sha256.clone()).collect();
    let mut summaries = Vec::new();
    let mut todo = Vec::new();
    for f in files {
        let (sha, bytes) = sha256_file(f)?;
        // The base name, not the path: the store (and every report that
        // cites its manifest hash) must not depend on where the recording
        // lay; the content hash identifies the file.
        let name = f
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| f.to_string_lossy().into_owned());
        let status = if seen.insert(sha.clone()) {
            todo.push((summaries.len(), f.clone(), bytes));
            FileStatus::Ingested
        } else {
            FileStatus::AlreadyIngested
        };
        summaries.push(FileSummary {
            file: name,
            sha256: sha,
            status,
            counts: InputCounts::default(),
            warnings: Vec::new(),
        });
    }
    Ok((summaries, todo))
}

impl Run<'_> {
    /// Reads every new input into the spill and the quarantine.
    fn read_inputs(
        &mut self,
        todo: &[NewInput],
        n_inputs: usize,
        bar: Option<&indicatif::ProgressBar>,
    ) -> Result<(), IngestError> {
        // One bad file among several costs that file, not the night: it is
        // quarantined with its reason and the others are ingested. A lone
        // input that cannot be read stays an error.
        let mut rejected = Vec::new();
        for (fi, (_, path, _)) in todo.iter().enumerate() {
            match self.ingest_file(fi, path, bar) {
                Err(IngestError::BadInput { reason, .. })
                    if n_inputs > 1 && self.counts[fi].messages == 0 =>
                {
                    let w = format!("not read: {reason}");
                    let name = self.file_names[fi].clone();
                    self.q(QuarantineRow {
                        file: &name,
                        message_index: None,
                        chunk_index: None,
                        channel: None,
                        kind: "file",
                        reason: &w,
                        plots: 0,
                        raw: &[],
                    })?;
                    self.warnings[fi].push(w);
                    rejected.push(fi);
                }
                r => r?,
            }
        }
        if rejected.len() == n_inputs {
            let (_, path, _) = &todo[0];
            return Err(IngestError::BadInput {
                path: path.clone(),
                reason: self.warnings[0].join("; "),
            });
        }
        self.rejected = rejected;
        Ok(())
    }
}

/// A unit after phase A: chunk ordinal, records or why not, and the raw
/// head of a corrupt chunk.
type DecodedUnit = (Option<u64>, Result<Records, String>, Vec<u8>);

/// Phase A (parallel): chunks decompressed; a corrupt one keeps the head
/// of its body for its quarantine row.
fn decompress(units: Vec<Unit>, limit: usize) -> Vec<DecodedUnit> {
    units
        .into_par_iter()
        .map(|u| match u {
            Unit::Loose(r) => (None, Ok(r), Vec::new()),
            Unit::Chunk { index, body } => match source::decode_chunk(&body, limit) {
                Ok(r) => (Some(index), Ok(r), Vec::new()),
                Err(e) => {
                    let head = body[..body.len().min(RAW_LIMIT)].to_vec();
                    (Some(index), Err(e), head)
                }
            },
        })
        .collect()
}

/// Phase C (parallel): JSON decoding and field validation of every
/// message, in unit and message order.
fn decode_messages(
    decoded: &[DecodedUnit],
    work: &[Vec<decode::MsgRef>],
) -> Vec<Vec<decode::Decoded>> {
    decoded
        .par_iter()
        .zip(work.par_iter())
        .map(|((_, recs, _), msgs)| match recs {
            Err(_) => Vec::new(),
            Ok(recs) => msgs
                .iter()
                .map(|m| decode::decode(&m.kind, recs.get(m.span).1, m.log_time))
                .collect(),
        })
        .collect()
}

/// Where a message's plots come from, for their quarantine rows and spill
/// records.
struct MessageAt<'a> {
    fi: usize,
    file: &'a str,
    index: u64,
    chunk: Option<u64>,
    topic: Option<&'a str>,
    payload: &'a [u8],
    sensor: u32,
}

/// Run-wide state of the decode phase.
struct Run<'a> {
    opts: &'a IngestOptions,
    names: Vec<String>,
    name_ids: BTreeMap<String, u32>,
    /// Sensors described so far (store, --sensors, recordings).
    known: BTreeSet<String>,
    /// `known`, by interned id.
    known_id: Vec<bool>,
    recorded: BTreeMap<String, Sensor>,
    override_ids: BTreeSet<String>,
    base: BTreeMap<String, Sensor>,
    spiller: Spiller,
    raw: BufWriter<File>,
    raw_len: u64,
    quarantine: QuarantineWriter,
    /// Per (sensor, day): min and max time of accepted plots.
    partitions: BTreeMap<(u32, i64), (i64, i64)>,
    /// Per (input file, day): accepted plots, for `stray_days`.
    file_days: BTreeMap<(u32, i64), u64>,
    counts: Vec<InputCounts>,
    warnings: Vec<Vec<String>>,
    file_names: Vec<String>,
    scratch: PathBuf,
    /// Inputs quarantined whole (not a recording at all), by index.
    rejected: Vec<usize>,
}

impl Run<'_> {
    fn intern(&mut self, id: &str) -> u32 {
        if let Some(&i) = self.name_ids.get(id) {
            return i;
        }
        let i = self.names.len() as u32;
        self.known_id.push(self.known.contains(id));
        self.names.push(id.to_string());
        self.name_ids.insert(id.to_string(), i);
        i
    }

    fn q(&mut self, row: QuarantineRow) -> Result<(), IngestError> {
        self.quarantine.push(&row)?;
        Ok(())
    }

    /// Reads one file through all four phases, batch by batch.
    /// Reads one file: a reader thread parses the container while this
    /// thread decodes the previous batch.
    fn ingest_file(
        &mut self,
        fi: usize,
        path: &Path,
        bar: Option<&indicatif::ProgressBar>,
    ) -> Result<(), IngestError> {
        if asterix::store_input::is_asterix_input(path, self.opts.asterix.input_format)? {
            return self.ingest_asterix(fi, path, bar);
        }
        let f = File::open(path).map_err(io_err(path))?;
        let mut outer = OuterReader::new(f, self.opts.record_length_limit);
        let mut channels = decode::Channels::default();
        let mut next_index = 0u64;
        let name = self.file_names[fi].clone();
        let batch_bytes = self.opts.batch_bytes;
        let to_err = |e: OpenError| match e {
            OpenError::Io(source) => IngestError::Io {
                path: path.to_path_buf(),
                source,
            },
            OpenError::NotMcap(reason) => IngestError::BadInput {
                path: path.to_path_buf(),
                reason,
            },
        };
        // One batch in flight bounds the memory the overlap costs.
        let (tx, rx) = std::sync::mpsc::sync_channel::<(Result<Vec<Unit>, OpenError>, u64)>(1);
        let (end, chunks_read) =
            std::thread::scope(|scope| -> Result<(Option<End>, u64), IngestError> {
                let reader = scope.spawn(move || {
                    loop {
                        let r = outer.next_batch(batch_bytes);
                        let last = !matches!(&r, Ok(u) if !u.is_empty());
                        if tx.send((r, outer.bytes_read)).is_err() || last {
                            break;
                        }
                    }
                    (outer.end, outer.chunks)
                });
                let mut last_bytes = 0u64;
                let mut result = Ok(());
                for (units, bytes) in rx.iter() {
                    if let Some(b) = bar {
                        b.inc(bytes - last_bytes);
                    }
                    last_bytes = bytes;
                    let units = match units {
                        Ok(u) if u.is_empty() => break,
                        Ok(u) => u,
                        Err(e) => {
                            result = Err(to_err(e));
                            break;
                        }
                    };
                    if let Err(e) =
                        self.process_batch(fi, &name, &mut channels, &mut next_index, units)
                    {
                        result = Err(e);
                        break;
                    }
                }
                // Dropping the receiver stops the reader early on an error.
                drop(rx);
                let end = reader.join().expect("reader thread panicked");
                result.map(|()| end)
            })?;
        match end {
            Some(End::Complete) | None => {}
            Some(End::Truncated) => self.warnings[fi].push(
                "truncated: the file ends inside a record or before its footer; every complete record was read".into(),
            ),
            Some(End::Broken { reason }) => {
                let w = match self.resume_from_summary(fi, path, &mut channels, &mut next_index, chunks_read)? {
                    Ok(n) => format!(
                        "unreadable record after chunk {chunks_read} ({reason}); resumed from the summary's chunk index: {n} further chunk(s) read, records between chunks from there on not recoverable"
                    ),
                    Err(why) => format!(
                        "unreadable from a record on, rest of file ignored: {reason} (no resumption: {why})"
                    ),
                };
                self.q(QuarantineRow {
                    file: &name,
                    message_index: None,
                    chunk_index: None,
                    channel: None,
                    kind: "record",
                    reason: &w,
                    plots: 0,
                    raw: &[],
                })?;
                self.warnings[fi].push(w);
            }
        }
        let qc = self.counts[fi].quarantined_chunks;
        if qc > 0 {
            self.warnings[fi].push(format!("{qc} corrupt chunk(s) quarantined"));
        }
        Ok(())
    }

    /// After a record that cannot be read, reads the chunks the summary
    /// section indexes from the first one not yet read (`chunks_read`
    /// chunks came before the break), with the summary's schema and channel
    /// records first. `Ok(Err(why))`: no summary to resume from; the chunk
    /// count read otherwise. A chunk that is not where its index says, or
    /// is over the record limit (often the record that broke the pass), is
    /// quarantined as a corrupt chunk.
    fn resume_from_summary(
        &mut self,
        fi: usize,
        path: &Path,
        channels: &mut decode::Channels,
        next_index: &mut u64,
        chunks_read: u64,
    ) -> Result<Result<u64, String>, IngestError> {
        let limit = self.opts.record_length_limit;
        let mut f = File::open(path).map_err(io_err(path))?;
        let resume = match source::read_summary(&mut f, limit) {
            Ok(Some(r)) => r,
            Ok(None) => return Ok(Err("the file has no summary section".into())),
            Err(e) => return Ok(Err(e)),
        };
        if resume.chunks.len() as u64 <= chunks_read {
            return Ok(Err("the summary indexes no chunk after the break".into()));
        }
        let name = self.file_names[fi].clone();
        let mut units = vec![Unit::Loose(resume.definitions)];
        let (mut bytes, mut read) = (0usize, 0u64);
        for (k, &(offset, length)) in resume.chunks.iter().enumerate().skip(chunks_read as usize) {
            match source::read_chunk_at(&mut f, offset, length, limit) {
                Ok(body) => {
                    bytes = bytes.saturating_add(source::batch_cost(&body));
                    units.push(Unit::Chunk {
                        index: k as u64,
                        body,
                    });
                    read += 1;
                }
                Err(reason) => {
                    self.counts[fi].quarantined_chunks += 1;
                    self.q(QuarantineRow {
                        file: &name,
                        message_index: None,
                        chunk_index: Some(k as u64),
                        channel: None,
                        kind: "chunk",
                        reason: &format!("corrupt chunk: {reason}"),
                        plots: 0,
                        raw: &[],
                    })?;
                }
            }
            if bytes >= self.opts.batch_bytes {
                self.process_batch(fi, &name, channels, next_index, std::mem::take(&mut units))?;
                bytes = 0;
            }
        }
        if !units.is_empty() {
            self.process_batch(fi, &name, channels, next_index, units)?;
        }
        Ok(Ok(read))
    }

    /// Phases A-D of one batch of units.
    fn process_batch(
        &mut self,
        fi: usize,
        name: &str,
        channels: &mut decode::Channels,
        next_index: &mut u64,
        units: Vec<Unit>,
    ) -> Result<(), IngestError> {
        let decoded = decompress(units, self.opts.record_length_limit);
        let work = self.resolve_messages(fi, name, channels, next_index, &decoded)?;
        let results = decode_messages(&decoded, &work);
        // Phase D (sequential): accounting, quarantine, spill.
        for (((chunk, recs, _), msgs), res) in decoded.iter().zip(&work).zip(results) {
            let Ok(recs) = recs else { continue };
            for (m, d) in msgs.iter().zip(res) {
                self.take_message(fi, name, channels, *chunk, recs, m, d)?;
            }
        }
        Ok(())
    }

    /// Phase B (sequential): channels and message numbering; corrupt chunks
    /// and bad records quarantined. One message list per unit.
    fn resolve_messages(
        &mut self,
        fi: usize,
        name: &str,
        channels: &mut decode::Channels,
        next_index: &mut u64,
        decoded: &[DecodedUnit],
    ) -> Result<Vec<Vec<decode::MsgRef>>, IngestError> {
        let mut work = Vec::with_capacity(decoded.len());
        for (chunk, recs, head) in decoded {
            match recs {
                Err(reason) => {
                    self.counts[fi].quarantined_chunks += 1;
                    self.q(QuarantineRow {
                        file: name,
                        message_index: None,
                        chunk_index: *chunk,
                        channel: None,
                        kind: "chunk",
                        reason: &format!("corrupt chunk: {reason}"),
                        plots: 0,
                        raw: head,
                    })?;
                    work.push(Vec::new());
                }
                Ok(recs) => {
                    let mut bad = Vec::new();
                    let msgs = channels.resolve(recs, next_index, &mut bad);
                    for (i, reason) in bad {
                        self.q(QuarantineRow {
                            file: name,
                            message_index: None,
                            chunk_index: *chunk,
                            channel: None,
                            kind: "record",
                            reason: &reason,
                            plots: 0,
                            raw: recs.get(i).1,
                        })?;
                    }
                    work.push(msgs);
                }
            }
        }
        Ok(work)
    }

    /// One decoded message: counted, then skipped, quarantined with its
    /// reason, taken as a sensor description, or its plots taken.
    #[allow(clippy::too_many_arguments)]
    fn take_message(
        &mut self,
        fi: usize,
        name: &str,
        channels: &decode::Channels,
        chunk: Option<u64>,
        recs: &Records,
        m: &decode::MsgRef,
        d: decode::Decoded,
    ) -> Result<(), IngestError> {
        self.counts[fi].messages += 1;
        let body = recs.get(m.span).1;
        let payload = decode::payload(body);
        let topic = channels.topic(m.channel);
        let message_at = |sensor| MessageAt {
            fi,
            file: name,
            index: m.index,
            chunk,
            topic,
            payload,
            sensor,
        };
        match d {
            decode::Decoded::Skipped => self.counts[fi].skipped += 1,
            decode::Decoded::Bad(reason) => {
                self.counts[fi].quarantined_messages += 1;
                self.q(QuarantineRow {
                    file: name,
                    message_index: Some(m.index),
                    chunk_index: chunk,
                    channel: topic,
                    kind: "message",
                    reason: &reason,
                    plots: 0,
                    raw: payload,
                })?;
            }
            decode::Decoded::Sensor(s) => {
                self.counts[fi].sensor_messages += 1;
                self.describe(fi, s);
            }
            decode::Decoded::Plots { sensor, plots } => {
                self.counts[fi].plot_messages += 1;
                self.counts[fi].plots += plots.len() as u64;
                let at = message_at(self.intern(sensor.as_str()));
                let mut raw_ref = None;
                for (pi, p) in plots.into_iter().enumerate() {
                    self.take_plot(&at, pi, p, &mut raw_ref)?;
                }
            }
            decode::Decoded::Streamed { sensor, plots } => {
                self.counts[fi].plot_messages += 1;
                self.counts[fi].plots += plots as u64;
                let at = message_at(self.intern(sensor.as_str()));
                let (mut raw_ref, mut pi, mut failed) = (None, 0usize, None);
                // The parallel phase validated the whole message: this pass
                // cannot fail on the JSON, only on I/O.
                let again = decode::decode_batch(payload, m.log_time, &mut |p| {
                    if failed.is_none() {
                        failed = self.take_plot(&at, pi, p, &mut raw_ref).err();
                    }
                    pi += 1;
                });
                if let Some(e) = failed {
                    return Err(e);
                }
                debug_assert!(again.is_ok() && pi == plots);
            }
        }
        Ok(())
    }

    /// Plot `pi` of a message: quarantined with its reason, or spilled (the
    /// first accepted plot of an undescribed sensor keeps the raw message).
    fn take_plot(
        &mut self,
        at: &MessageAt,
        pi: usize,
        p: Result<crate::model::Plot, String>,
        raw_ref: &mut Option<(u64, u32)>,
    ) -> Result<(), IngestError> {
        match p {
            Err(reason) => {
                self.counts[at.fi].quarantined_plots += 1;
                self.q(QuarantineRow {
                    file: at.file,
                    message_index: Some(at.index),
                    chunk_index: at.chunk,
                    channel: at.topic,
                    kind: "plot",
                    reason: &format!("plot {pi}: {reason}"),
                    plots: 1,
                    raw: at.payload,
                })
            }
            Ok(p) => {
                if raw_ref.is_none() && !self.known_id[at.sensor as usize] {
                    *raw_ref = Some(self.keep_raw(at.payload)?);
                }
                let sp = SpillPlot::of(&p, at.sensor, at.fi as u32, at.index, pi as u32, *raw_ref);
                self.spill(sp)
            }
        }
    }

    /// An accepted plot: into its (sensor, day) partition's time range and
    /// the spill.
    fn spill(&mut self, sp: SpillPlot) -> Result<(), IngestError> {
        let day = layout::day_of_time_ns(sp.time_ns);
        let e = self
            .partitions
            .entry((sp.sensor, day))
            .or_insert((i64::MAX, i64::MIN));
        e.0 = e.0.min(sp.time_ns);
        e.1 = e.1.max(sp.time_ns);
        *self.file_days.entry((sp.file, day)).or_default() += 1;
        self.spiller
            .push(sp, &self.names)
            .map_err(io_err(&self.scratch))
    }

    fn describe(&mut self, fi: usize, s: Sensor) {
        if !self.override_ids.contains(&s.id) {
            let prev = self.recorded.get(&s.id).or_else(|| self.base.get(&s.id));
            if prev.is_some_and(|p| *p != s) {
                self.warnings[fi].push(format!(
                    "sensor {} is described differently than before; this description replaces it",
                    s.id
                ));
            }
        }
        if let Some(&i) = self.name_ids.get(&s.id) {
            self.known_id[i as usize] = true;
        }
        self.known.insert(s.id.clone());
        self.recorded.insert(s.id.clone(), s);
    }

    fn keep_raw(&mut self, payload: &[u8]) -> Result<(u64, u32), IngestError> {
        let b = &payload[..payload.len().min(RAW_LIMIT)];
        let off = self.raw_len;
        self.raw.write_all(b).map_err(io_err(&self.scratch))?;
        self.raw_len += b.len() as u64;
        Ok((off, b.len() as u32))
    }
}

/// Existing rows of a partition within `[lo, hi]`: (time, range bits, azimuth bits), sorted.
fn existing_keys(
    store: &Path,
    manifest: &Manifest,
    sensors: &[Sensor],
    date: &str,
    sensor: &str,
    lo: i64,
    hi: i64,
) -> Result<Vec<(i64, u64, u64)>, IngestError> {
    let parts: Vec<&PartEntry> = manifest
        .parts
        .iter()
        .filter(|p| {
            p.date == date && p.sensor == sensor && p.max_time_ns >= lo && p.min_time_ns <= hi
        })
        .collect();
    let mut keys = Vec::new();
    if parts.is_empty() {
        return Ok(keys);
    }
    // A one-partition view of the store reuses the reader's pruning.
    let view = Manifest {
        sensors: sensors.to_vec(),
        parts: parts.into_iter().cloned().collect(),
        ..Manifest::default()
    };
    let reader = StoreReader::from_manifest(store, view);
    let range = TimeRange {
        from_ns: Some(lo),
        to_ns: hi.checked_add(1),
    };
    let cols = crate::store::PlotColumns {
        height: false,
        elevation: false,
        codes: false,
    };
    for p in reader.plots_projected(range, cols)? {
        let p = p?;
        keys.push((p.time_ns, p.range_m.to_bits(), p.azimuth_deg.to_bits()));
    }
    keys.sort_unstable();
    Ok(keys)
}

/// Ingests `inputs` into the store at `store` (created if missing).
pub fn ingest(
    inputs: &[PathBuf],
    store: &Path,
    opts: &IngestOptions,
) -> Result<IngestSummary, IngestError> {
    let files = expand_inputs(inputs)?;
    let overrides = match &opts.sensors_file {
        Some(p) => load_sensors_file(p)?,
        None => Vec::new(),
    };
    // Locked, cleaned of an interrupted ingest's debris, checked whole.
    let mut writer = StoreWriter::open(store)?;
    let mut manifest = writer.manifest().clone();
    let existed = writer.existed();

    let (mut summaries, todo) = new_inputs(&files, &manifest)?;
    let store_plots = |m: &Manifest| m.parts.iter().map(|p| p.rows).sum::<u64>();
    if todo.is_empty() && existed {
        return Ok(IngestSummary {
            files: summaries,
            counts: InputCounts::default(),
            parts_written: 0,
            quarantine_rows: 0,
            sensors: manifest.sensors.len(),
            store_plots: store_plots(&manifest),
        });
    }

    let scratch = writer.scratch()?.to_path_buf();
    let raw_path = scratch.join("raw.bin");
    let raw = BufWriter::new(File::create(&raw_path).map_err(io_err(&raw_path))?);
    let q_rel = next_quarantine_part(&manifest);
    let quarantine = QuarantineWriter::create(&layout::resolve(store, &q_rel))?;
    let file_names = todo
        .iter()
        .map(|(i, _, _)| summaries[*i].file.clone())
        .collect();
    let mut run = Run::new(
        opts, &manifest, &overrides, &scratch, raw, quarantine, file_names,
    );
    let bar = (opts.progress && !todo.is_empty()).then(|| {
        indicatif::ProgressBar::with_draw_target(
            Some(todo.iter().map(|t| t.2).sum()),
            indicatif::ProgressDrawTarget::stderr(),
        )
    });
    run.read_inputs(&todo, files.len(), bar.as_ref())?;
    if let Some(b) = &bar {
        b.finish_and_clear();
    }

    let table = sensors_in_force(&run, &overrides);
    let sensors: Vec<Sensor> = table.values().cloned().collect();

    // Merge, dedup, write partitions.
    run.raw.flush().map_err(io_err(&raw_path))?;
    let mut raw_in = File::open(&raw_path).map_err(io_err(&raw_path))?;
    let Run {
        spiller,
        names,
        mut quarantine,
        partitions,
        file_days,
        mut counts,
        mut warnings,
        file_names,
        rejected,
        ..
    } = run;
    let stray = stray_days(&file_days);
    for (fi, w) in stray_warnings(&stray, &file_days) {
        warnings[fi].push(w);
    }
    let spilled = spiller.finish(&names);
    let (described, undescribed): (Vec<u32>, Vec<u32>) = spilled
        .sensors()
        .into_iter()
        .partition(|&s| table.contains_key(&names[s as usize]));
    // Sensors are independent: merge, dedup and write them in parallel.
    let ctx = WriteCtx {
        store,
        manifest: &manifest,
        sensors: &sensors,
        names: &names,
        partitions: &partitions,
        stray: &stray,
        file_names: &file_names,
        part_rows: opts.part_rows.max(1) as u64,
        scratch: &scratch,
    };
    let outputs: Vec<Result<SensorOut, IngestError>> = described
        .par_iter()
        .map(|&s| write_sensor(&ctx, &spilled, s))
        .collect();
    let (new_parts, strays) = gather_sensor_outputs(outputs, &mut writer, &mut counts)?;
    quarantine_strays(&mut quarantine, &strays, &stray, &file_names, &mut counts)?;
    let raw = RawPlots {
        file: &mut raw_in,
        path: &raw_path,
    };
    let names_of = SensorNames {
        sensors: &names,
        files: &file_names,
    };
    quarantine_undescribed(
        &mut quarantine,
        &spilled,
        &undescribed,
        names_of,
        raw,
        &scratch,
        &mut counts,
    )?;
    let (q_entry, q_rows) = stage_quarantine(quarantine, q_rel, &mut writer)?;

    // Counts and the new manifest.
    let total = record_inputs(
        &mut manifest,
        &todo,
        &mut summaries,
        &mut counts,
        &warnings,
        &rejected,
    );
    let parts_written = new_parts.len() as u64;
    manifest.parts.extend(new_parts);
    manifest.parts.sort_by(|a, b| a.path.cmp(&b.path));
    manifest.quarantine.extend(q_entry);
    manifest.totals.add(&total);
    manifest.sensors = sensors;

    // Commit: parts, then sensors.json, then the manifest.
    writer.commit(&manifest)?;
    Ok(IngestSummary {
        files: summaries,
        counts: total,
        parts_written,
        quarantine_rows: q_rows,
        sensors: manifest.sensors.len(),
        store_plots: store_plots(&manifest),
    })
}

/// The sensors in force, by id: the store's, then the recordings'
/// descriptions, then the `--sensors` file's, each overriding the earlier.
fn sensors_in_force(run: &Run, overrides: &[Sensor]) -> BTreeMap<String, Sensor> {
    let mut table = run.base.clone();
    table.extend(run.recorded.clone());
    table.extend(overrides.iter().map(|s| (s.id.clone(), s.clone())));
    table
}

/// The sensors' written parts, staged for the commit, and their counts
/// added to the inputs'; the plots on stray days, for the quarantine. The
/// first sensor's error, in sensor order, fails the ingest.
fn gather_sensor_outputs(
    outputs: Vec<Result<SensorOut, IngestError>>,
    writer: &mut StoreWriter,
    counts: &mut [InputCounts],
) -> Result<(Vec<PartEntry>, Vec<SpillPlot>), IngestError> {
    let mut new_parts: Vec<PartEntry> = Vec::new();
    let mut strays: Vec<SpillPlot> = Vec::new();
    let mut first_err = None;
    for o in outputs {
        match o {
            Ok(o) => {
                o.pending.into_iter().for_each(|p| writer.stage(p));
                new_parts.extend(o.parts);
                for (fi, (st, du)) in o.stored.iter().zip(&o.duplicates).enumerate() {
                    counts[fi].stored += st;
                    counts[fi].duplicates += du;
                }
                strays.extend(o.strays);
            }
            Err(e) => {
                first_err.get_or_insert(e);
            }
        }
    }
    match first_err {
        Some(e) => Err(e),
        None => Ok((new_parts, strays)),
    }
}

/// The quarantine part staged for the commit, with its manifest entry,
/// when it holds rows; discarded otherwise.
fn stage_quarantine(
    quarantine: QuarantineWriter,
    q_rel: String,
    writer: &mut StoreWriter,
) -> Result<(Option<QuarantineEntry>, u64), IngestError> {
    let (q_pending, q_rows) = quarantine.finish()?;
    let q_entry = if q_rows > 0 {
        writer.stage(q_pending);
        Some(QuarantineEntry {
            path: q_rel,
            rows: q_rows,
        })
    } else {
        q_pending.discard();
        None
    };
    Ok((q_entry, q_rows))
}

/// Quarantines the plots dated on stray days (`stray_days`), one row each.
fn quarantine_strays(
    quarantine: &mut QuarantineWriter,
    strays: &[SpillPlot],
    stray: &BTreeMap<(u32, i64), (i64, i64)>,
    file_names: &[String],
    counts: &mut [InputCounts],
) -> Result<(), IngestError> {
    // In sensor order, as the writers returned them.
    for p in strays {
        let fi = p.file as usize;
        counts[fi].quarantined_plots += 1;
        let day = layout::day_of_time_ns(p.time_ns);
        let (first, last) = stray[&(p.file, day)];
        quarantine.push(&QuarantineRow {
            file: &file_names[fi],
            message_index: Some(p.message_index),
            chunk_index: None,
            channel: None,
            kind: "plot",
            reason: &format!(
                "plot {}: dated {}, outside its recording's span {} to {} (at most {STRAY_DAY_PLOTS} plots that day)",
                p.plot_index,
                layout::date_of_day(day),
                layout::date_of_day(first),
                layout::date_of_day(last),
            ),
            plots: 1,
            raw: &[],
        })?;
    }
    Ok(())
}

/// The spill's raw-payload file, read back for quarantine rows.
struct RawPlots<'a> {
    file: &'a mut File,
    path: &'a Path,
}

/// Interned sensor ids and input file names.
#[derive(Clone, Copy)]
struct SensorNames<'a> {
    sensors: &'a [String],
    files: &'a [String],
}

/// Quarantines every plot of a sensor nobody described, with its raw
/// payload, in sensor order.
fn quarantine_undescribed(
    quarantine: &mut QuarantineWriter,
    spilled: &spill::Spilled,
    undescribed: &[u32],
    names: SensorNames<'_>,
    raw: RawPlots<'_>,
    scratch: &Path,
    counts: &mut [InputCounts],
) -> Result<(), IngestError> {
    for &s in undescribed {
        let mut merge = spilled.merge_sensor(s).map_err(io_err(scratch))?;
        while let Some(p) = merge.next().map_err(io_err(scratch))? {
            let fi = p.file as usize;
            counts[fi].quarantined_plots += 1;
            let mut buf = Vec::new();
            if let Some((off, len)) = p.raw {
                buf.resize(len as usize, 0);
                raw.file
                    .seek(SeekFrom::Start(off))
                    .map_err(io_err(raw.path))?;
                raw.file.read_exact(&mut buf).map_err(io_err(raw.path))?;
            }
            quarantine.push(&QuarantineRow {
                file: &names.files[fi],
                message_index: Some(p.message_index),
                chunk_index: None,
                channel: None,
                kind: "plot",
                reason: &format!(
                    "plot {}: sensor {:?} is not described by any radalign.Sensor message, the store or --sensors",
                    p.plot_index, names.sensors[s as usize]
                ),
                plots: 1,
                raw: &buf,
            })?;
        }
    }
    Ok(())
}

/// Each new input's counts and warnings into its summary and a manifest
/// entry; the run's total.
fn record_inputs(
    manifest: &mut Manifest,
    todo: &[NewInput],
    summaries: &mut [FileSummary],
    counts: &mut [InputCounts],
    warnings: &[Vec<String>],
    rejected: &[usize],
) -> InputCounts {
    let mut total = InputCounts::default();
    for (k, (si, _, _)) in todo.iter().enumerate() {
        let c = &mut counts[k];
        c.quarantined = c.quarantined_messages + c.quarantined_plots;
        debug_assert!(c.balanced(), "counts do not balance: {c:?}");
        total.add(c);
        summaries[*si].counts = *c;
        summaries[*si].warnings = warnings[k].clone();
        if rejected.contains(&k) {
            summaries[*si].status = FileStatus::Rejected;
        }
        manifest.files.push(FileEntry {
            file: summaries[*si].file.clone(),
            sha256: summaries[*si].sha256.clone(),
            bytes: todo[k].2,
            counts: *c,
            warnings: warnings[k].clone(),
        });
    }
    total
}

/// What the per-sensor writers share.
/// Days with at most this many plots of an input, outside the span of
/// consecutive days around its busiest day, are stray (see `stray_days`).
const STRAY_DAY_PLOTS: u64 = 100;

/// The (input file, day) pairs whose plots are quarantined rather than
/// stored, each with its file's span (first and last day). A recording
/// covers consecutive days; a day with a few plots far from them (a wrong
/// date, a clock jump) would add a partition and a part file of its own, and
/// a hostile input dating each plot on another day would make thousands.
/// The span is the run of consecutive days with plots that holds the
/// file's busiest day (the earliest of equals); outside it, a day of at
/// most `STRAY_DAY_PLOTS` plots is stray, a larger one (a second recording
/// period in the same file) is kept.
fn stray_days(file_days: &BTreeMap<(u32, i64), u64>) -> BTreeMap<(u32, i64), (i64, i64)> {
    let mut out = BTreeMap::new();
    let mut files: BTreeMap<u32, Vec<(i64, u64)>> = BTreeMap::new();
    for (&(fi, day), &n) in file_days {
        files.entry(fi).or_default().push((day, n));
    }
    for (fi, days) in files {
        // Days are in order (BTreeMap); first maximum = earliest busiest.
        let busiest = days
            .iter()
            .enumerate()
            .fold(0, |b, (i, d)| if d.1 > days[b].1 { i } else { b });
        let (mut lo, mut hi) = (busiest, busiest);
        while lo > 0 && days[lo - 1].0 == days[lo].0 - 1 {
            lo -= 1;
        }
        while hi + 1 < days.len() && days[hi + 1].0 == days[hi].0 + 1 {
            hi += 1;
        }
        let span = (days[lo].0, days[hi].0);
        for (i, &(day, n)) in days.iter().enumerate() {
            if (i < lo || i > hi) && n <= STRAY_DAY_PLOTS {
                out.insert((fi, day), span);
            }
        }
    }
    out
}

/// One warning per input with stray days.
fn stray_warnings(
    stray: &BTreeMap<(u32, i64), (i64, i64)>,
    file_days: &BTreeMap<(u32, i64), u64>,
) -> Vec<(usize, String)> {
    let mut per_file: BTreeMap<u32, (u64, u64, (i64, i64))> = BTreeMap::new();
    for (&(fi, day), &span) in stray {
        let e = per_file.entry(fi).or_insert((0, 0, span));
        e.0 += file_days[&(fi, day)];
        e.1 += 1;
    }
    per_file
        .into_iter()
        .map(|(fi, (plots, days, (first, last)))| {
            (
                fi as usize,
                format!(
                    "{plots} plot(s) on {days} day(s) outside the recording's span {} to {} quarantined",
                    layout::date_of_day(first),
                    layout::date_of_day(last)
                ),
            )
        })
        .collect()
}

struct WriteCtx<'a> {
    store: &'a Path,
    manifest: &'a Manifest,
    sensors: &'a [Sensor],
    names: &'a [String],
    partitions: &'a BTreeMap<(u32, i64), (i64, i64)>,
    stray: &'a BTreeMap<(u32, i64), (i64, i64)>,
    file_names: &'a [String],
    part_rows: u64,
    scratch: &'a Path,
}

/// One described sensor's result: its new parts (not yet committed) and,
/// per input file, plots stored and duplicates.
struct SensorOut {
    pending: Vec<PendingFile>,
    parts: Vec<PartEntry>,
    stored: Vec<u64>,
    duplicates: Vec<u64>,
    /// Plots on a stray day of their file (quarantined by the caller).
    strays: Vec<SpillPlot>,
}

/// Merges, deduplicates and writes one sensor's plots, date by date.
fn write_sensor(
    ctx: &WriteCtx,
    spilled: &spill::Spilled,
    sensor: u32,
) -> Result<SensorOut, IngestError> {
    let mut out = SensorOut {
        pending: Vec::new(),
        parts: Vec::new(),
        stored: vec![0; ctx.file_names.len()],
        duplicates: vec![0; ctx.file_names.len()],
        strays: Vec::new(),
    };
    let r = write_sensor_into(ctx, spilled, sensor, &mut out);
    match r {
        Ok(()) => Ok(out),
        Err(e) => {
            for p in &out.pending {
                p.discard();
            }
            Err(e)
        }
    }
}

fn write_sensor_into(
    ctx: &WriteCtx,
    spilled: &spill::Spilled,
    sensor: u32,
    out: &mut SensorOut,
) -> Result<(), IngestError> {
    let sensor_id = &ctx.names[sensor as usize];
    let mut merge = spilled.merge_sensor(sensor).map_err(io_err(ctx.scratch))?;
    let mut cur: Option<Partition> = None;
    while let Some(p) = merge.next().map_err(io_err(ctx.scratch))? {
        let day = layout::day_of_time_ns(p.time_ns);
        if ctx.stray.contains_key(&(p.file, day)) {
            out.strays.push(p);
            continue;
        }
        if cur.as_ref().map(|c| c.day) != Some(day) {
            if let Some(mut c) = cur.take() {
                c.close(out)?;
            }
            let date = layout::date_of_day(day);
            let (lo, hi) = ctx.partitions[&(sensor, day)];
            let existing = existing_keys(
                ctx.store,
                ctx.manifest,
                ctx.sensors,
                &date,
                sensor_id,
                lo,
                hi,
            )?;
            let next_number = ctx
                .manifest
                .parts
                .iter()
                .filter(|e| e.date == date && e.sensor == *sensor_id)
                .filter_map(|e| layout::part_number(&e.path))
                .max()
                .map_or(0, |n| n + 1);
            cur = Some(Partition {
                day,
                date,
                sensor_id: sensor_id.clone(),
                existing,
                writer: None,
                next_number,
                last: None,
                store: ctx.store.to_path_buf(),
                part_rows: ctx.part_rows,
            });
        }
        let c = cur.as_mut().expect("partition set");
        let fi = p.file as usize;
        let dup = c.last.is_some_and(|l| l.same_plot(&p))
            || c.existing
                .binary_search(&(p.time_ns, p.range_m.to_bits(), p.azimuth_deg.to_bits()))
                .is_ok();
        c.last = Some(p);
        if dup {
            out.duplicates[fi] += 1;
            continue;
        }
        out.stored[fi] += 1;
        c.push(&p, &ctx.file_names[fi], out)?;
    }
    if let Some(mut c) = cur.take() {
        c.close(out)?;
    }
    Ok(())
}

/// One (sensor, date) partition being written.
struct Partition {
    day: i64,
    date: String,
    sensor_id: String,
    existing: Vec<(i64, u64, u64)>,
    writer: Option<PartWriter>,
    next_number: u32,
    last: Option<SpillPlot>,
    store: PathBuf,
    part_rows: u64,
}

impl Partition {
    fn push(&mut self, p: &SpillPlot, file: &str, out: &mut SensorOut) -> Result<(), IngestError> {
        if self
            .writer
            .as_ref()
            .is_some_and(|w| w.rows() >= self.part_rows)
        {
            self.close(out)?;
        }
        if self.writer.is_none() {
            let rel = layout::part_rel_path(&self.date, &self.sensor_id, self.next_number);
            self.writer = Some(PartWriter::create(&layout::resolve(&self.store, &rel))?);
        }
        self.writer.as_mut().expect("writer").push(&PlotRow {
            time_ns: p.time_ns,
            range_m: p.range_m,
            azimuth_deg: p.azimuth_deg,
            height_m: p.height_m,
            elevation_deg: p.elevation_deg,
            mode3a: p.mode3a,
            mode_s: p.mode_s,
            plot_id: p.plot_id,
            source_file: file,
            message_index: p.message_index,
            plot_index: p.plot_index,
        })?;
        Ok(())
    }

    fn close(&mut self, out: &mut SensorOut) -> Result<(), IngestError> {
        if let Some(w) = self.writer.take() {
            let (pf, rows, min, max) = w.finish()?;
            let (sha256, _) = sha256_file(&pf.tmp)?;
            out.pending.push(pf);
            out.parts.push(PartEntry {
                path: layout::part_rel_path(&self.date, &self.sensor_id, self.next_number),
                date: self.date.clone(),
                sensor: self.sensor_id.clone(),
                rows,
                min_time_ns: min,
                max_time_ns: max,
                sha256: Some(sha256),
            });
            self.next_number += 1;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stray_days_lie_outside_the_busiest_run_of_days() {
        let days: BTreeMap<(u32, i64), u64> = [
            // File 0: busiest day 11 inside 10..=12; 20 (5 plots) stray,
            // 30 (101 plots: a second period) kept, 5 stray.
            ((0, 5), 1),
            ((0, 10), 50),
            ((0, 11), 900),
            ((0, 12), 3),
            ((0, 20), 5),
            ((0, 30), STRAY_DAY_PLOTS + 1),
            // File 1: all equal, the earliest wins.
            ((1, 7), 1),
            ((1, 9), 1),
            ((1, 10), 1),
        ]
        .into_iter()
        .collect();
        let s = stray_days(&days);
        let got: Vec<_> = s.iter().map(|(&k, &v)| (k, v)).collect();
        assert_eq!(
            got,
            [
                ((0, 5), (10, 12)),
                ((0, 20), (10, 12)),
                ((1, 9), (7, 7)),
                ((1, 10), (7, 7)),
            ]
        );
        let w = stray_warnings(&s, &days);
        assert_eq!(w.len(), 2);
        assert!(w[0].1.starts_with("6 plot(s) on 2 day(s)"), "{w:?}");
    }
}
