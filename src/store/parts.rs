//! Parquet writers for plot parts and quarantine parts. A writer writes to
//! a temporary name beside its final path; `commit` renames it. Encoding
//! choices: zstd, delta encoding on the time-like integer columns, page
//! statistics, 128 Ki-row row groups, no wall-clock or host data in the
//! file, so the same rows give byte-identical files.

use super::StoreError;
use arrow_array::builder::{
    BinaryBuilder, Float64Builder, Int64Builder, StringBuilder, UInt16Builder, UInt32Builder,
    UInt64Builder,
};
use arrow_array::{ArrayRef, RecordBatch};
use arrow_schema::{DataType, Field, Schema, SchemaRef};
use parquet::arrow::ArrowWriter;
use parquet::basic::{Compression, Encoding, ZstdLevel};
use parquet::file::metadata::SortingColumn;
use parquet::file::properties::{EnabledStatistics, WriterProperties};
use parquet::schema::types::ColumnPath;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Rows per row group of a plot part.
pub(crate) const ROW_GROUP_ROWS: usize = 128 * 1024;
const BATCH_ROWS: usize = 16 * 1024;
const CREATED_BY: &str = "radalign store writer (parquet-rs)";

pub(crate) fn plot_schema() -> SchemaRef {
    Arc::new(Schema::new(vec![
        Field::new("time_ns", DataType::Int64, false),
        Field::new("range_m", DataType::Float64, false),
        Field::new("azimuth_deg", DataType::Float64, false),
        Field::new("height_m", DataType::Float64, true),
        Field::new("elevation_deg", DataType::Float64, true),
        Field::new("mode3a", DataType::UInt16, true),
        Field::new("mode_s", DataType::UInt32, true),
        Field::new("plot_id", DataType::UInt64, false),
        Field::new("source_file", DataType::Utf8, false),
        Field::new("message_index", DataType::UInt64, false),
        Field::new("plot_index", DataType::UInt32, false),
    ]))
}

pub(crate) fn quarantine_schema() -> SchemaRef {
    Arc::new(Schema::new(vec![
        Field::new("file", DataType::Utf8, false),
        Field::new("message_index", DataType::UInt64, true),
        Field::new("chunk_index", DataType::UInt64, true),
        Field::new("channel", DataType::Utf8, true),
        Field::new("kind", DataType::Utf8, false),
        Field::new("reason", DataType::Utf8, false),
        Field::new("plots", DataType::UInt32, false),
        Field::new("raw", DataType::Binary, false),
    ]))
}

/// Level 1: most of a part (ids, floats) does not compress anyway, and the
/// time columns are delta-encoded first.
fn zstd() -> Compression {
    Compression::ZSTD(ZstdLevel::try_new(1).expect("zstd level 1 is valid"))
}

fn plot_props() -> WriterProperties {
    let col = |n: &str| ColumnPath::from(n);
    let mut b = WriterProperties::builder()
        .set_created_by(CREATED_BY.to_string())
        .set_compression(zstd())
        .set_statistics_enabled(EnabledStatistics::Page)
        .set_max_row_group_row_count(Some(ROW_GROUP_ROWS))
        .set_sorting_columns(Some(vec![
            SortingColumn {
                column_idx: 0,
                descending: false,
                nulls_first: false,
            },
            SortingColumn {
                column_idx: 7,
                descending: false,
                nulls_first: false,
            },
        ]))
        .set_dictionary_enabled(false)
        .set_column_dictionary_enabled(col("source_file"), true)
        .set_column_dictionary_enabled(col("mode3a"), true);
    for c in ["time_ns", "message_index", "plot_index"] {
        b = b.set_column_encoding(col(c), Encoding::DELTA_BINARY_PACKED);
    }
    b.build()
}

/// One row of a plot part.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct PlotRow<'a> {
    pub time_ns: i64,
    pub range_m: f64,
    pub azimuth_deg: f64,
    pub height_m: Option<f64>,
    pub elevation_deg: Option<f64>,
    pub mode3a: Option<u16>,
    pub mode_s: Option<u32>,
    pub plot_id: u64,
    pub source_file: &'a str,
    pub message_index: u64,
    pub plot_index: u32,
}

struct PlotBuilders {
    time: Int64Builder,
    range: Float64Builder,
    az: Float64Builder,
    height: Float64Builder,
    elev: Float64Builder,
    m3a: UInt16Builder,
    ms: UInt32Builder,
    id: UInt64Builder,
    file: StringBuilder,
    msg: UInt64Builder,
    idx: UInt32Builder,
    len: usize,
}

impl PlotBuilders {
    fn new() -> Self {
        PlotBuilders {
            time: Int64Builder::with_capacity(BATCH_ROWS),
            range: Float64Builder::with_capacity(BATCH_ROWS),
            az: Float64Builder::with_capacity(BATCH_ROWS),
            height: Float64Builder::with_capacity(BATCH_ROWS),
            elev: Float64Builder::with_capacity(BATCH_ROWS),
            m3a: UInt16Builder::with_capacity(BATCH_ROWS),
            ms: UInt32Builder::with_capacity(BATCH_ROWS),
            id: UInt64Builder::with_capacity(BATCH_ROWS),
            file: StringBuilder::new(),
            msg: UInt64Builder::with_capacity(BATCH_ROWS),
            idx: UInt32Builder::with_capacity(BATCH_ROWS),
            len: 0,
        }
    }
    fn push(&mut self, r: &PlotRow) {
        self.time.append_value(r.time_ns);
        self.range.append_value(r.range_m);
        self.az.append_value(r.azimuth_deg);
        self.height.append_option(r.height_m);
        self.elev.append_option(r.elevation_deg);
        self.m3a.append_option(r.mode3a);
        self.ms.append_option(r.mode_s);
        self.id.append_value(r.plot_id);
        self.file.append_value(r.source_file);
        self.msg.append_value(r.message_index);
        self.idx.append_value(r.plot_index);
        self.len += 1;
    }
    fn finish(&mut self, schema: &SchemaRef) -> Result<RecordBatch, arrow_schema::ArrowError> {
        self.len = 0;
        let cols: Vec<ArrayRef> = vec![
            Arc::new(self.time.finish()),
            Arc::new(self.range.finish()),
            Arc::new(self.az.finish()),
            Arc::new(self.height.finish()),
            Arc::new(self.elev.finish()),
            Arc::new(self.m3a.finish()),
            Arc::new(self.ms.finish()),
            Arc::new(self.id.finish()),
            Arc::new(self.file.finish()),
            Arc::new(self.msg.finish()),
            Arc::new(self.idx.finish()),
        ];
        RecordBatch::try_new(schema.clone(), cols)
    }
}

/// Where a finished part lies until it is committed.
#[derive(Debug)]
pub struct PendingFile {
    pub tmp: PathBuf,
    pub path: PathBuf,
}

impl PendingFile {
    /// Renames the temporary file into place.
    pub fn commit(&self) -> Result<(), StoreError> {
        std::fs::rename(&self.tmp, &self.path).map_err(|e| StoreError::io(&self.path, e))?;
        crate::util::sync_parent(&self.path);
        Ok(())
    }
    /// Removes the temporary file (an aborted ingest).
    pub fn discard(&self) {
        let _ = std::fs::remove_file(&self.tmp);
    }
}

fn create_tmp(path: &Path) -> Result<(File, PendingFile), StoreError> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| StoreError::io(dir, e))?;
    }
    let tmp = crate::util::temp_path_for(path);
    let f = File::create(&tmp).map_err(|e| StoreError::io(&tmp, e))?;
    Ok((
        f,
        PendingFile {
            tmp,
            path: path.to_path_buf(),
        },
    ))
}

fn finish_file(w: ArrowWriter<File>, pending: &PendingFile) -> Result<(), StoreError> {
    let f = w
        .into_inner()
        .map_err(|e| StoreError::parquet(&pending.tmp, e))?;
    f.sync_all().map_err(|e| StoreError::io(&pending.tmp, e))
}

/// Writes one plot part; rows must come sorted by `(time_ns, plot_id)`.
pub(crate) struct PartWriter {
    writer: ArrowWriter<File>,
    schema: SchemaRef,
    builders: PlotBuilders,
    pending: PendingFile,
    rows: u64,
    min_time: i64,
    max_time: i64,
}

impl PartWriter {
    pub(crate) fn create(path: &Path) -> Result<Self, StoreError> {
        let (f, pending) = create_tmp(path)?;
        let schema = plot_schema();
        let writer = ArrowWriter::try_new(f, schema.clone(), Some(plot_props()))
            .map_err(|e| StoreError::parquet(&pending.tmp, e))?;
        Ok(PartWriter {
            writer,
            schema,
            builders: PlotBuilders::new(),
            pending,
            rows: 0,
            min_time: i64::MAX,
            max_time: i64::MIN,
        })
    }

    pub(crate) fn rows(&self) -> u64 {
        self.rows
    }

    pub(crate) fn push(&mut self, r: &PlotRow) -> Result<(), StoreError> {
        self.builders.push(r);
        self.rows += 1;
        self.min_time = self.min_time.min(r.time_ns);
        self.max_time = self.max_time.max(r.time_ns);
        if self.builders.len >= BATCH_ROWS {
            self.flush_batch()?;
        }
        Ok(())
    }

    fn flush_batch(&mut self) -> Result<(), StoreError> {
        let batch = self
            .builders
            .finish(&self.schema)
            .map_err(|source| StoreError::Arrow {
                path: self.pending.tmp.clone(),
                source,
            })?;
        self.writer
            .write(&batch)
            .map_err(|e| StoreError::parquet(&self.pending.tmp, e))
    }

    /// Closes the file (still under its temporary name): rows, min and max time.
    pub(crate) fn finish(mut self) -> Result<(PendingFile, u64, i64, i64), StoreError> {
        if self.builders.len > 0 {
            self.flush_batch()?;
        }
        finish_file(self.writer, &self.pending)?;
        Ok((self.pending, self.rows, self.min_time, self.max_time))
    }
}

/// One quarantined item.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct QuarantineRow<'a> {
    pub file: &'a str,
    pub message_index: Option<u64>,
    pub chunk_index: Option<u64>,
    pub channel: Option<&'a str>,
    /// `chunk`, `record`, `message` or `plot`.
    pub kind: &'a str,
    pub reason: &'a str,
    /// Plots this row stands for (0 for an item that decoded to none).
    pub plots: u32,
    /// The first bytes of the raw record or message (at most `RAW_LIMIT`).
    pub raw: &'a [u8],
}

/// Raw bytes kept per quarantined item.
pub(crate) const RAW_LIMIT: usize = 4096;
const QUARANTINE_BATCH: usize = 1024;

/// Writes a quarantine part, streaming (a run may quarantine a lot).
pub(crate) struct QuarantineWriter {
    writer: ArrowWriter<File>,
    schema: SchemaRef,
    pending: PendingFile,
    file: StringBuilder,
    msg: UInt64Builder,
    chunk: UInt64Builder,
    channel: StringBuilder,
    kind: StringBuilder,
    reason: StringBuilder,
    plots: UInt32Builder,
    raw: BinaryBuilder,
    buffered: usize,
    rows: u64,
}

impl QuarantineWriter {
    pub(crate) fn create(path: &Path) -> Result<Self, StoreError> {
        let (f, pending) = create_tmp(path)?;
        let schema = quarantine_schema();
        let props = WriterProperties::builder()
            .set_created_by(CREATED_BY.to_string())
            .set_compression(zstd())
            .set_max_row_group_row_count(Some(4 * QUARANTINE_BATCH))
            .build();
        let writer = ArrowWriter::try_new(f, schema.clone(), Some(props))
            .map_err(|e| StoreError::parquet(&pending.tmp, e))?;
        Ok(QuarantineWriter {
            writer,
            schema,
            pending,
            file: StringBuilder::new(),
            msg: UInt64Builder::new(),
            chunk: UInt64Builder::new(),
            channel: StringBuilder::new(),
            kind: StringBuilder::new(),
            reason: StringBuilder::new(),
            plots: UInt32Builder::new(),
            raw: BinaryBuilder::new(),
            buffered: 0,
            rows: 0,
        })
    }

    pub(crate) fn push(&mut self, r: &QuarantineRow) -> Result<(), StoreError> {
        self.file.append_value(r.file);
        self.msg.append_option(r.message_index);
        self.chunk.append_option(r.chunk_index);
        self.channel.append_option(r.channel);
        self.kind.append_value(r.kind);
        self.reason.append_value(r.reason);
        self.plots.append_value(r.plots);
        self.raw.append_value(&r.raw[..r.raw.len().min(RAW_LIMIT)]);
        self.buffered += 1;
        self.rows += 1;
        if self.buffered >= QUARANTINE_BATCH {
            self.flush_batch()?;
        }
        Ok(())
    }

    fn flush_batch(&mut self) -> Result<(), StoreError> {
        self.buffered = 0;
        let cols: Vec<ArrayRef> = vec![
            Arc::new(self.file.finish()),
            Arc::new(self.msg.finish()),
            Arc::new(self.chunk.finish()),
            Arc::new(self.channel.finish()),
            Arc::new(self.kind.finish()),
            Arc::new(self.reason.finish()),
            Arc::new(self.plots.finish()),
            Arc::new(self.raw.finish()),
        ];
        let batch = RecordBatch::try_new(self.schema.clone(), cols).map_err(|source| {
            StoreError::Arrow {
                path: self.pending.tmp.clone(),
                source,
            }
        })?;
        self.writer
            .write(&batch)
            .map_err(|e| StoreError::parquet(&self.pending.tmp, e))
    }

    pub(crate) fn finish(mut self) -> Result<(PendingFile, u64), StoreError> {
        if self.buffered > 0 {
            self.flush_batch()?;
        }
        finish_file(self.writer, &self.pending)?;
        Ok((self.pending, self.rows))
    }
}
