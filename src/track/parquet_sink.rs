//! The Parquet sink: streams tracks.parquet, associations.parquet and
//! residuals.parquet (docs/run-format.md) in row groups, each table encoded
//! and written by its own thread so encoding overlaps tracking; memory is
//! bounded by a few row groups per table. Files are written under temporary
//! names and renamed into place by `finish` (atomic). Must not know the
//! tracker; it only turns rows into columns.

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{sync_channel, SyncSender};
use std::sync::Arc;
use std::thread::JoinHandle;

use arrow_array::{
    ArrayRef, BooleanArray, Float64Array, Int64Array, RecordBatch, StringArray, UInt16Array,
    UInt32Array, UInt64Array,
};
use arrow_schema::{DataType, Field, Schema, SchemaRef};
use parquet::arrow::ArrowWriter;
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::properties::WriterProperties;

use super::sink::{AssociationRow, ReplaySink, ResidualRow, SinkError, TrackRow};
use crate::util::temp_path_for;

pub const TRACKS_FILE: &str = "tracks.parquet";
pub const ASSOCIATIONS_FILE: &str = "associations.parquet";
pub const RESIDUALS_FILE: &str = "residuals.parquet";

type Encode<R> = fn(&[R], &[String]) -> Result<RecordBatch, arrow_schema::ArrowError>;

/// One table streamed to one file by a background thread.
struct TableWriter<R: Send + 'static> {
    name: &'static str,
    path: PathBuf,
    tmp: PathBuf,
    cap: usize,
    buf: Vec<R>,
    tx: Option<SyncSender<Vec<R>>>,
    handle: Option<JoinHandle<Result<(), String>>>,
}

fn err(file: &str, reason: impl std::fmt::Display) -> SinkError {
    SinkError::Write {
        file: file.to_string(),
        reason: reason.to_string(),
    }
}

impl<R: Send + 'static> TableWriter<R> {
    fn create(
        dir: &Path,
        name: &'static str,
        schema: SchemaRef,
        encode: Encode<R>,
        sensors: Arc<Vec<String>>,
        cap: usize,
    ) -> Result<Self, SinkError> {
        let path = dir.join(name);
        let tmp = temp_path_for(&path);
        let file = File::create(&tmp).map_err(|e| err(name, e))?;
        let props = WriterProperties::builder()
            .set_compression(Compression::ZSTD(
                ZstdLevel::try_new(1).expect("valid level"),
            ))
            .set_max_row_group_row_count(Some(cap))
            .build();
        let mut writer = ArrowWriter::try_new(BufWriter::new(file), schema, Some(props))
            .map_err(|e| err(name, e))?;
        // Two row groups in flight at most: bounded memory, and the tracker
        // blocks rather than outruns the encoder.
        let (tx, rx) = sync_channel::<Vec<R>>(2);
        let handle = std::thread::Builder::new()
            .name(format!("radalign-{name}"))
            .spawn(move || -> Result<(), String> {
                for rows in rx {
                    let batch = encode(&rows, &sensors).map_err(|e| e.to_string())?;
                    writer.write(&batch).map_err(|e| e.to_string())?;
                    writer.flush().map_err(|e| e.to_string())?;
                }
                let inner = writer.into_inner().map_err(|e| e.to_string())?;
                let f = inner.into_inner().map_err(|e| e.to_string())?;
                f.sync_all().map_err(|e| e.to_string())
            })
            .map_err(|e| err(name, e))?;
        Ok(TableWriter {
            name,
            path,
            tmp,
            cap,
            buf: Vec::with_capacity(cap),
            tx: Some(tx),
            handle: Some(handle),
        })
    }

    fn push(&mut self, row: R) -> Result<(), SinkError> {
        self.buf.push(row);
        if self.buf.len() >= self.cap {
            self.send()?;
        }
        Ok(())
    }

    fn send(&mut self) -> Result<(), SinkError> {
        let rows = std::mem::replace(&mut self.buf, Vec::with_capacity(self.cap));
        let tx = self
            .tx
            .as_ref()
            .ok_or_else(|| err(self.name, "already finished"))?;
        if tx.send(rows).is_err() {
            // The thread stopped: its error says why.
            return Err(self
                .join()
                .err()
                .unwrap_or_else(|| err(self.name, "writer stopped")));
        }
        Ok(())
    }

    fn join(&mut self) -> Result<(), SinkError> {
        self.tx = None;
        match self.handle.take() {
            Some(h) => match h.join() {
                Ok(Ok(())) => Ok(()),
                Ok(Err(e)) => Err(err(self.name, e)),
                Err(_) => Err(err(self.name, "writer thread panicked")),
            },
            None => Ok(()),
        }
    }

    fn finish(&mut self) -> Result<(), SinkError> {
        if !self.buf.is_empty() {
            self.send()?;
        }
        self.join()?;
        std::fs::rename(&self.tmp, &self.path).map_err(|e| err(self.name, e))
    }
}

impl<R: Send + 'static> Drop for TableWriter<R> {
    fn drop(&mut self) {
        // An unfinished table leaves no partial file behind.
        if self.handle.is_some() {
            let _ = self.join();
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

fn f64_col<R>(rows: &[R], f: impl Fn(&R) -> f64) -> ArrayRef {
    Arc::new(Float64Array::from_iter_values(rows.iter().map(f)))
}
fn u64_col<R>(rows: &[R], f: impl Fn(&R) -> u64) -> ArrayRef {
    Arc::new(UInt64Array::from_iter_values(rows.iter().map(f)))
}
fn i64_col<R>(rows: &[R], f: impl Fn(&R) -> i64) -> ArrayRef {
    Arc::new(Int64Array::from_iter_values(rows.iter().map(f)))
}
fn sensor_col<R>(rows: &[R], sensors: &[String], f: impl Fn(&R) -> u16) -> ArrayRef {
    Arc::new(StringArray::from_iter_values(
        rows.iter().map(|r| sensors[f(r) as usize].as_str()),
    ))
}
fn bool_col<R>(rows: &[R], f: impl Fn(&R) -> bool) -> ArrayRef {
    Arc::new(BooleanArray::from(rows.iter().map(f).collect::<Vec<_>>()))
}

fn field(name: &str, t: DataType) -> Field {
    Field::new(name, t, false)
}
fn nullable(name: &str, t: DataType) -> Field {
    Field::new(name, t, true)
}

pub fn tracks_schema() -> SchemaRef {
    use DataType::*;
    let mut f = vec![field("track_id", UInt64), field("time_ns", Int64)];
    for n in [
        "x_m",
        "y_m",
        "vx_mps",
        "vy_mps",
        "alt_m",
        "alt_rate_mps",
        "p_xx",
        "p_xy",
        "p_yy",
        "p_vxvx",
        "p_vyvy",
        "mode_cv",
        "mode_turn",
    ] {
        f.push(field(n, Float64));
    }
    f.push(field("sensor", Utf8));
    f.push(field("plot_id", UInt64));
    f.push(field("confirmed", Boolean));
    f.push(field("lat_deg", Float64));
    f.push(field("lon_deg", Float64));
    f.push(nullable("mode3a", UInt16));
    f.push(nullable("mode_s", UInt32));
    Arc::new(Schema::new(f))
}

fn encode_tracks(
    rows: &[TrackRow],
    sensors: &[String],
) -> Result<RecordBatch, arrow_schema::ArrowError> {
    let cols: Vec<ArrayRef> = vec![
        u64_col(rows, |r| r.track_id),
        i64_col(rows, |r| r.time_ns),
        f64_col(rows, |r| r.x_m),
        f64_col(rows, |r| r.y_m),
        f64_col(rows, |r| r.vx_mps),
        f64_col(rows, |r| r.vy_mps),
        f64_col(rows, |r| r.alt_m),
        f64_col(rows, |r| r.alt_rate_mps),
        f64_col(rows, |r| r.p_xx),
        f64_col(rows, |r| r.p_xy),
        f64_col(rows, |r| r.p_yy),
        f64_col(rows, |r| r.p_vxvx),
        f64_col(rows, |r| r.p_vyvy),
        f64_col(rows, |r| r.mode_cv),
        f64_col(rows, |r| r.mode_turn),
        sensor_col(rows, sensors, |r| r.sensor),
        u64_col(rows, |r| r.plot_id),
        bool_col(rows, |r| r.confirmed),
        f64_col(rows, |r| r.lat_deg),
        f64_col(rows, |r| r.lon_deg),
        Arc::new(UInt16Array::from(
            rows.iter().map(|r| r.mode3a).collect::<Vec<_>>(),
        )),
        Arc::new(UInt32Array::from(
            rows.iter().map(|r| r.mode_s).collect::<Vec<_>>(),
        )),
    ];
    RecordBatch::try_new(tracks_schema(), cols)
}

pub fn associations_schema() -> SchemaRef {
    use DataType::*;
    Arc::new(Schema::new(vec![
        field("plot_id", UInt64),
        field("sensor", Utf8),
        field("time_ns", Int64),
        nullable("track_id", UInt64),
        field("outcome", Utf8),
        nullable("distance2", Float64),
    ]))
}

fn encode_associations(
    rows: &[AssociationRow],
    sensors: &[String],
) -> Result<RecordBatch, arrow_schema::ArrowError> {
    let cols: Vec<ArrayRef> = vec![
        u64_col(rows, |r| r.plot_id),
        sensor_col(rows, sensors, |r| r.sensor),
        i64_col(rows, |r| r.time_ns),
        Arc::new(UInt64Array::from(
            rows.iter().map(|r| r.track_id).collect::<Vec<_>>(),
        )),
        Arc::new(StringArray::from_iter_values(
            rows.iter().map(|r| r.outcome.as_str()),
        )),
        Arc::new(Float64Array::from(
            rows.iter().map(|r| r.distance2).collect::<Vec<_>>(),
        )),
    ];
    RecordBatch::try_new(associations_schema(), cols)
}

pub fn residuals_schema() -> SchemaRef {
    use DataType::*;
    let mut f = vec![
        field("plot_id", UInt64),
        field("track_id", UInt64),
        field("sensor", Utf8),
        field("time_ns", Int64),
    ];
    for n in [
        "dx_m",
        "dy_m",
        "d_range_m",
        "d_azimuth_deg",
        "s_xx",
        "s_xy",
        "s_yy",
        "range_m",
        "azimuth_deg",
    ] {
        f.push(field(n, Float64));
    }
    f.push(field("maneuvering", Boolean));
    Arc::new(Schema::new(f))
}

fn encode_residuals(
    rows: &[ResidualRow],
    sensors: &[String],
) -> Result<RecordBatch, arrow_schema::ArrowError> {
    let cols: Vec<ArrayRef> = vec![
        u64_col(rows, |r| r.plot_id),
        u64_col(rows, |r| r.track_id),
        sensor_col(rows, sensors, |r| r.sensor),
        i64_col(rows, |r| r.time_ns),
        f64_col(rows, |r| r.dx_m),
        f64_col(rows, |r| r.dy_m),
        f64_col(rows, |r| r.d_range_m),
        f64_col(rows, |r| r.d_azimuth_deg),
        f64_col(rows, |r| r.s_xx),
        f64_col(rows, |r| r.s_xy),
        f64_col(rows, |r| r.s_yy),
        f64_col(rows, |r| r.range_m),
        f64_col(rows, |r| r.azimuth_deg),
        bool_col(rows, |r| r.maneuvering),
    ];
    RecordBatch::try_new(residuals_schema(), cols)
}

/// Writes the three replay tables into a run folder.
pub struct ParquetSink {
    tracks: TableWriter<TrackRow>,
    associations: TableWriter<AssociationRow>,
    residuals: TableWriter<ResidualRow>,
}

impl ParquetSink {
    /// Opens the three tables in `dir` (which must exist). `sensor_ids` maps
    /// `SensorIdx` to the id written in the `sensor` columns.
    pub fn create(
        dir: &Path,
        sensor_ids: Vec<String>,
        row_group_rows: usize,
    ) -> Result<Self, SinkError> {
        let ids = Arc::new(sensor_ids);
        let cap = row_group_rows.max(1);
        Ok(ParquetSink {
            tracks: TableWriter::create(
                dir,
                TRACKS_FILE,
                tracks_schema(),
                encode_tracks,
                ids.clone(),
                cap,
            )?,
            associations: TableWriter::create(
                dir,
                ASSOCIATIONS_FILE,
                associations_schema(),
                encode_associations,
                ids.clone(),
                cap,
            )?,
            residuals: TableWriter::create(
                dir,
                RESIDUALS_FILE,
                residuals_schema(),
                encode_residuals,
                ids,
                cap,
            )?,
        })
    }
}

impl ReplaySink for ParquetSink {
    fn track(&mut self, row: &TrackRow) -> Result<(), SinkError> {
        self.tracks.push(*row)
    }
    fn association(&mut self, row: &AssociationRow) -> Result<(), SinkError> {
        self.associations.push(*row)
    }
    fn residual(&mut self, row: &ResidualRow) -> Result<(), SinkError> {
        self.residuals.push(*row)
    }
    fn finish(&mut self) -> Result<(), SinkError> {
        self.tracks.finish()?;
        self.associations.finish()?;
        self.residuals.finish()
    }
}
