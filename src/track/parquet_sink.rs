//! The Parquet sink: streams tracks.parquet, associations.parquet and
//! residuals.parquet (docs/run-format.md) in row groups, each table encoded
//! and written by its own thread so encoding overlaps tracking; memory is
//! bounded by a few row groups per table. Files are written under temporary
//! names and renamed into place by `finish` (atomic). Must not know the
//! tracker; it only turns rows into columns.

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender};
use std::sync::Arc;
use std::thread::JoinHandle;

use arrow_array::builder::StringBuilder;
use arrow_array::{
    ArrayRef, BooleanArray, Float64Array, RecordBatch, StringArray, TimestampNanosecondArray,
    UInt16Array, UInt64Array,
};
use arrow_schema::{DataType, Field, Schema, SchemaRef, TimeUnit};
use parquet::arrow::ArrowWriter;
use parquet::basic::{Compression, Encoding, ZstdLevel};
use parquet::file::properties::{WriterProperties, WriterPropertiesBuilder};
use parquet::schema::types::ColumnPath;

use super::sink::{AssociationRow, ReplaySink, ResidualRow, SinkError, TrackRow};
use crate::util::temp_path_for;

use crate::run_folder::tables::{associations, residuals, tracks};
pub(super) use crate::run_folder::{ASSOCIATIONS_FILE, RESIDUALS_FILE, TRACKS_FILE};

type Encode<R> = fn(&[R], &[String]) -> Result<RecordBatch, arrow_schema::ArrowError>;

/// One table streamed to one file by a background thread.
struct TableWriter<R: Send + 'static> {
    name: &'static str,
    path: PathBuf,
    tmp: PathBuf,
    cap: usize,
    buf: Vec<R>,
    tx: Option<SyncSender<Vec<R>>>,
    /// Encoded row buffers handed back by the thread, reused so the tracker
    /// does not fault in a fresh multi-megabyte buffer per row group.
    spare: Receiver<Vec<R>>,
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
        let props = column_props(WriterProperties::builder(), &schema)
            .set_max_row_group_row_count(Some(cap))
            .build();
        let mut writer = ArrowWriter::try_new(BufWriter::new(file), schema, Some(props))
            .map_err(|e| err(name, e))?;
        // Two row groups in flight at most: bounded memory, and the tracker
        // blocks rather than outruns the encoder.
        let (tx, rx) = sync_channel::<Vec<R>>(2);
        let (back, spare) = sync_channel::<Vec<R>>(SPARE_BUFFERS);
        let handle = std::thread::Builder::new()
            .name(format!("radalign-{name}"))
            .spawn(move || -> Result<(), String> {
                for mut rows in rx {
                    let batch = encode(&rows, &sensors).map_err(|e| e.to_string())?;
                    writer.write(&batch).map_err(|e| e.to_string())?;
                    writer.flush().map_err(|e| e.to_string())?;
                    rows.clear();
                    // A full return channel (or a finished sink) just drops
                    // the buffer: reuse is an optimisation, never a wait.
                    let _ = back.try_send(rows);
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
            spare,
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
        let next = self
            .spare
            .try_recv()
            .unwrap_or_else(|_| Vec::with_capacity(self.cap));
        let rows = std::mem::replace(&mut self.buf, next);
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
        std::fs::rename(&self.tmp, &self.path).map_err(|e| err(self.name, e))?;
        crate::util::sync_parent(&self.path);
        Ok(())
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

/// Row buffers that may wait for reuse: the two in flight plus the one
/// being encoded.
const SPARE_BUFFERS: usize = 3;

/// Level 1: after the per-column encodings below, higher levels buy little
/// size for much CPU.
fn zstd() -> Compression {
    Compression::ZSTD(ZstdLevel::try_new(1).expect("zstd level 1 is valid"))
}

/// How each column of a replay table is stored. Chosen by measuring every
/// encoding per column on a 15 min GIADS replay (docs/profile-replay.md):
/// dictionaries only where values repeat within a row group (sensor and
/// outcome strings, track ids, Mode 3/A and Mode S code strings); elsewhere a
/// dictionary grows to its size limit, falls back to plain and costs several
/// times the CPU of the encodings below. Readers see the same logical
/// schema; only the physical encoding differs.
fn column_props(mut b: WriterPropertiesBuilder, schema: &Schema) -> WriterPropertiesBuilder {
    b = b.set_compression(zstd()).set_dictionary_enabled(false);
    for f in schema.fields() {
        let name = f.name().as_str();
        let col = ColumnPath::from(name);
        // By name: the three tables share their key columns' names.
        b = match (name, f.data_type()) {
            (_, DataType::Utf8) | (tracks::TRACK_ID | tracks::MODE3A | tracks::MODE_S, _) => {
                b.set_column_dictionary_enabled(col, true)
            }
            // Near-monotone: deltas fit in a few bits, nothing left for zstd.
            // A timestamp's physical type is INT64, which this encoding takes.
            (tracks::TIME_NS, _) => b
                .set_column_encoding(col.clone(), Encoding::DELTA_BINARY_PACKED)
                .set_column_compression(col, Compression::UNCOMPRESSED),
            // A hash: incompressible, zstd would only spend CPU on it.
            (tracks::PLOT_ID, _) => b.set_column_compression(col, Compression::UNCOMPRESSED),
            // Altitudes repeat exact values (Mode C steps, level flight):
            // zstd finds the repeats in the plain layout, not in split bytes.
            (tracks::ALT_M | tracks::ALT_RATE_MPS, _) => b,
            // Sign/exponent bytes of the other floats cluster: split streams
            // compress better and faster than plain ones.
            (_, DataType::Float64) => b.set_column_encoding(col, Encoding::BYTE_STREAM_SPLIT),
            _ => b,
        };
    }
    b
}

fn f64_col<R>(rows: &[R], f: impl Fn(&R) -> f64) -> ArrayRef {
    Arc::new(Float64Array::from_iter_values(rows.iter().map(f)))
}
fn u64_col<R>(rows: &[R], f: impl Fn(&R) -> u64) -> ArrayRef {
    Arc::new(UInt64Array::from_iter_values(rows.iter().map(f)))
}
fn opt_f64_col<R>(rows: &[R], f: impl Fn(&R) -> Option<f64>) -> ArrayRef {
    Arc::new(Float64Array::from_iter(rows.iter().map(f)))
}
/// The time zone of every `time_ns` column: instants, ns since the epoch.
pub(super) const TIME_ZONE: &str = "UTC";
/// `time_ns`: Arrow Timestamp(ns, "UTC"), in Parquet TIMESTAMP(NANOS,
/// isAdjustedToUTC = true) on a physical INT64.
pub(super) fn time_type() -> DataType {
    DataType::Timestamp(TimeUnit::Nanosecond, Some(TIME_ZONE.into()))
}
fn time_col<R>(rows: &[R], f: impl Fn(&R) -> i64) -> ArrayRef {
    Arc::new(
        TimestampNanosecondArray::from_iter_values(rows.iter().map(f)).with_timezone(TIME_ZONE),
    )
}
/// Codes as CONTRACT.md section 1 writes them (`model::format_mode3a`,
/// `model::format_mode_s`): Mode 3/A as four octal digits, Mode S as six
/// upper-case hex digits; written into one buffer, no string per row.
fn code_col<R>(rows: &[R], f: impl Fn(&R) -> Option<u32>, hex: bool) -> ArrayRef {
    use std::fmt::Write;
    let width = if hex { 6 } else { 4 };
    let mut b = StringBuilder::with_capacity(rows.len(), rows.len() * width);
    for r in rows {
        match f(r) {
            Some(c) if hex => {
                let _ = write!(b, "{:06X}", c & 0xFF_FFFF);
                b.append_value("");
            }
            Some(c) => {
                let _ = write!(b, "{:04o}", c & 0o7777);
                b.append_value("");
            }
            None => b.append_null(),
        }
    }
    Arc::new(b.finish())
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

pub(super) fn tracks_schema() -> SchemaRef {
    use DataType::*;
    let mut f = vec![
        field(tracks::TRACK_ID, UInt64),
        field(tracks::TIME_NS, time_type()),
    ];
    for n in [tracks::X_M, tracks::Y_M, tracks::VX_MPS, tracks::VY_MPS] {
        f.push(field(n, Float64));
    }
    // Null while the track has no measured height (never the default guess).
    f.push(nullable(tracks::ALT_M, Float64));
    f.push(nullable(tracks::ALT_RATE_MPS, Float64));
    f.push(nullable(tracks::ALT_SIGMA_M, Float64));
    f.push(field(tracks::ALT_SOURCE, Utf8));
    for n in [
        tracks::P_XX,
        tracks::P_XY,
        tracks::P_YY,
        tracks::P_VXVX,
        tracks::P_VYVY,
        tracks::MODE_CV,
        tracks::MODE_TURN,
    ] {
        f.push(field(n, Float64));
    }
    f.push(field(tracks::SENSOR, Utf8));
    f.push(field(tracks::PLOT_ID, UInt64));
    f.push(field(tracks::CONFIRMED, Boolean));
    f.push(field(tracks::LAT_DEG, Float64));
    f.push(field(tracks::LON_DEG, Float64));
    f.push(nullable(tracks::MODE3A, Utf8));
    f.push(nullable(tracks::MODE_S, Utf8));
    f.push(field(tracks::GROUP_SIZE, UInt16));
    Arc::new(Schema::new(f))
}

fn encode_tracks(
    rows: &[TrackRow],
    sensors: &[String],
) -> Result<RecordBatch, arrow_schema::ArrowError> {
    let cols: Vec<ArrayRef> = vec![
        u64_col(rows, |r| r.track_id),
        time_col(rows, |r| r.time_ns),
        f64_col(rows, |r| r.x_m),
        f64_col(rows, |r| r.y_m),
        f64_col(rows, |r| r.vx_mps),
        f64_col(rows, |r| r.vy_mps),
        opt_f64_col(rows, |r| r.alt_m),
        opt_f64_col(rows, |r| r.alt_rate_mps),
        opt_f64_col(rows, |r| r.alt_sigma_m),
        Arc::new(StringArray::from_iter_values(
            rows.iter().map(|r| r.alt_source),
        )),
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
        code_col(rows, |r| r.mode3a.map(u32::from), false),
        code_col(rows, |r| r.mode_s, true),
        Arc::new(UInt16Array::from_iter_values(
            rows.iter().map(|r| u16::from(r.group_size)),
        )),
    ];
    RecordBatch::try_new(tracks_schema(), cols)
}

pub(super) fn associations_schema() -> SchemaRef {
    use DataType::*;
    Arc::new(Schema::new(vec![
        field(associations::PLOT_ID, UInt64),
        field(associations::SENSOR, Utf8),
        field(associations::TIME_NS, time_type()),
        nullable(associations::TRACK_ID, UInt64),
        field(associations::OUTCOME, Utf8),
        nullable(associations::DISTANCE2, Float64),
    ]))
}

fn encode_associations(
    rows: &[AssociationRow],
    sensors: &[String],
) -> Result<RecordBatch, arrow_schema::ArrowError> {
    let cols: Vec<ArrayRef> = vec![
        u64_col(rows, |r| r.plot_id),
        sensor_col(rows, sensors, |r| r.sensor),
        time_col(rows, |r| r.time_ns),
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

pub(super) fn residuals_schema() -> SchemaRef {
    use DataType::*;
    let mut f = vec![
        field(residuals::PLOT_ID, UInt64),
        field(residuals::TRACK_ID, UInt64),
        field(residuals::SENSOR, Utf8),
        field(residuals::TIME_NS, time_type()),
    ];
    for n in [
        residuals::DX_M,
        residuals::DY_M,
        residuals::D_RANGE_M,
        residuals::D_AZIMUTH_DEG,
        residuals::S_XX,
        residuals::S_XY,
        residuals::S_YY,
        residuals::RANGE_M,
        residuals::AZIMUTH_DEG,
    ] {
        f.push(field(n, Float64));
    }
    f.push(field(residuals::MANEUVERING, Boolean));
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
        time_col(rows, |r| r.time_ns),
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
    /// Rows before this time (ns) are dropped (`RunJson::tables_from_ns`).
    from_ns: i64,
}

impl ParquetSink {
    /// Opens the three tables in `dir` (which must exist). `sensor_ids` maps
    /// `SensorIdx` to the id written in the `sensor` columns. With
    /// `from_ns`, only the rows of that time and later are written.
    pub fn create(
        dir: &Path,
        sensor_ids: Vec<String>,
        row_group_rows: usize,
        from_ns: Option<i64>,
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
            from_ns: from_ns.unwrap_or(i64::MIN),
        })
    }
}

impl ReplaySink for ParquetSink {
    fn track(&mut self, row: &TrackRow) -> Result<(), SinkError> {
        if !self.keeps(row.time_ns) {
            return Ok(());
        }
        self.tracks.push(*row)
    }
    fn association(&mut self, row: &AssociationRow) -> Result<(), SinkError> {
        if !self.keeps(row.time_ns) {
            return Ok(());
        }
        self.associations.push(*row)
    }
    fn residual(&mut self, row: &ResidualRow) -> Result<(), SinkError> {
        if !self.keeps(row.time_ns) {
            return Ok(());
        }
        self.residuals.push(*row)
    }
    fn keeps(&self, time_ns: i64) -> bool {
        time_ns >= self.from_ns
    }
    fn finish(&mut self) -> Result<(), SinkError> {
        self.tracks.finish()?;
        self.associations.finish()?;
        self.residuals.finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::track::sink::Outcome;
    use arrow_array::Array;
    use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
    use parquet::file::reader::{FileReader, SerializedFileReader};
    use proptest::prelude::*;
    use proptest::strategy::ValueTree;

    const SENSORS: [&str; 3] = ["R01", "R02", "PSR-7"];

    /// A float column's name and how to read it from a row.
    type FloatCol<R> = (&'static str, fn(&R) -> f64);

    fn read(path: &Path) -> Vec<RecordBatch> {
        ParquetRecordBatchReaderBuilder::try_new(File::open(path).unwrap())
            .unwrap()
            .build()
            .unwrap()
            .map(|b| b.unwrap())
            .collect()
    }

    /// Floats compared by bits: the encodings must keep -0.0 and NaN payloads.
    fn f64s(b: &[RecordBatch], name: &str) -> Vec<u64> {
        b.iter()
            .flat_map(|b| {
                let c = b.column_by_name(name).unwrap();
                let a = c.as_any().downcast_ref::<Float64Array>().unwrap();
                (0..a.len())
                    .map(|i| {
                        if a.is_null(i) {
                            1
                        } else {
                            a.value(i).to_bits()
                        }
                    })
                    .collect::<Vec<_>>()
            })
            .collect()
    }
    fn u64s(b: &[RecordBatch], name: &str) -> Vec<Option<u64>> {
        b.iter()
            .flat_map(|b| {
                let a = b.column_by_name(name).unwrap();
                let a = a.as_any().downcast_ref::<UInt64Array>().unwrap();
                a.iter().collect::<Vec<_>>()
            })
            .collect()
    }
    fn times(b: &[RecordBatch], name: &str) -> Vec<i64> {
        b.iter()
            .flat_map(|b| {
                let a = b.column_by_name(name).unwrap();
                assert_eq!(a.data_type(), &time_type(), "{name}");
                let a = a
                    .as_any()
                    .downcast_ref::<TimestampNanosecondArray>()
                    .unwrap();
                a.values().to_vec()
            })
            .collect()
    }
    fn opt_strs(b: &[RecordBatch], name: &str) -> Vec<Option<String>> {
        b.iter()
            .flat_map(|b| {
                let a = b.column_by_name(name).unwrap();
                let a = a.as_any().downcast_ref::<StringArray>().unwrap();
                a.iter().map(|s| s.map(str::to_string)).collect::<Vec<_>>()
            })
            .collect()
    }
    fn strs(b: &[RecordBatch], name: &str) -> Vec<String> {
        b.iter()
            .flat_map(|b| {
                let a = b.column_by_name(name).unwrap();
                let a = a.as_any().downcast_ref::<StringArray>().unwrap();
                a.iter().map(|s| s.unwrap().to_string()).collect::<Vec<_>>()
            })
            .collect()
    }

    fn float() -> impl Strategy<Value = f64> {
        prop_oneof![
            4 => -1e7f64..1e7,
            1 => Just(-0.0),
            1 => Just(f64::NAN),
            1 => Just(f64::INFINITY),
            1 => (0u64..1000).prop_map(|i| i as f64 * 7.62),
        ]
    }

    fn residual() -> impl Strategy<Value = ResidualRow> {
        (
            any::<u64>(),
            0u64..50,
            0u16..3,
            any::<i64>(),
            proptest::collection::vec(float(), 9),
            any::<bool>(),
        )
            .prop_map(
                |(plot_id, track_id, sensor, time_ns, f, maneuvering)| ResidualRow {
                    plot_id,
                    track_id,
                    sensor,
                    time_ns,
                    dx_m: f[0],
                    dy_m: f[1],
                    d_range_m: f[2],
                    d_azimuth_deg: f[3],
                    s_xx: f[4],
                    s_xy: f[5],
                    s_yy: f[6],
                    range_m: f[7],
                    azimuth_deg: f[8],
                    maneuvering,
                },
            )
    }

    fn association() -> impl Strategy<Value = AssociationRow> {
        (
            any::<u64>(),
            0u16..3,
            any::<i64>(),
            proptest::option::of(0u64..50),
            0usize..5,
            proptest::option::of(float()),
        )
            .prop_map(|(plot_id, sensor, time_ns, track_id, o, distance2)| {
                AssociationRow {
                    plot_id,
                    sensor,
                    time_ns,
                    track_id,
                    outcome: [
                        Outcome::Associated,
                        Outcome::Initiated,
                        Outcome::GatedOut,
                        Outcome::Clutter,
                        Outcome::Conflict,
                    ][o],
                    distance2,
                }
            })
    }

    fn track() -> impl Strategy<Value = TrackRow> {
        (
            (
                any::<u64>(),
                any::<i64>(),
                0u16..3,
                any::<u64>(),
                any::<bool>(),
            ),
            proptest::collection::vec(float(), 15),
            any::<bool>(),
            proptest::option::of(0u16..0o10000),
            proptest::option::of(0u32..0x100_0000),
        )
            .prop_map(
                |((track_id, time_ns, sensor, plot_id, confirmed), f, height, mode3a, mode_s)| {
                    TrackRow {
                        track_id,
                        time_ns,
                        x_m: f[0],
                        y_m: f[1],
                        vx_mps: f[2],
                        vy_mps: f[3],
                        alt_m: height.then_some(f[4]),
                        alt_rate_mps: height.then_some(f[5]),
                        alt_sigma_m: height.then_some(f[13]),
                        alt_source: if height { "radar_3d" } else { "none" },
                        p_xx: f[6],
                        p_xy: f[7],
                        p_yy: f[8],
                        p_vxvx: f[9],
                        p_vyvy: f[10],
                        mode_cv: f[11],
                        mode_turn: f[12],
                        sensor,
                        plot_id,
                        confirmed,
                        lat_deg: f[13],
                        lon_deg: f[14],
                        mode3a,
                        mode_s,
                        group_size: 1 + (plot_id % 3) as u8,
                    }
                },
            )
    }

    fn write(
        dir: &Path,
        group: usize,
        t: &[TrackRow],
        a: &[AssociationRow],
        r: &[ResidualRow],
    ) -> Result<(), SinkError> {
        let ids = SENSORS.iter().map(|s| s.to_string()).collect();
        let mut sink = ParquetSink::create(dir, ids, group, None)?;
        // Interleaved as the tracker does, so the three threads overlap.
        for i in 0..t.len().max(a.len()).max(r.len()) {
            if let Some(x) = t.get(i) {
                sink.track(x)?;
            }
            if let Some(x) = a.get(i) {
                sink.association(x)?;
            }
            if let Some(x) = r.get(i) {
                sink.residual(x)?;
            }
        }
        sink.finish()
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]
        /// Every value comes back bit for bit whatever the row-group size
        /// (buffers are recycled across row groups) and the encodings.
        #[test]
        fn round_trip(
            t in proptest::collection::vec(track(), 0..40),
            a in proptest::collection::vec(association(), 0..40),
            r in proptest::collection::vec(residual(), 0..40),
            group in 1usize..9,
        ) {
            let dir = tempfile::tempdir().unwrap();
            write(dir.path(), group, &t, &a, &r).unwrap();
            let sensor = |s: u16| SENSORS[s as usize].to_string();
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();

            let b = read(&dir.path().join(TRACKS_FILE));
            prop_assert_eq!(u64s(&b, "track_id"), t.iter().map(|x| Some(x.track_id)).collect::<Vec<_>>());
            prop_assert_eq!(times(&b, "time_ns"), t.iter().map(|x| x.time_ns).collect::<Vec<_>>());
            prop_assert_eq!(u64s(&b, "plot_id"), t.iter().map(|x| Some(x.plot_id)).collect::<Vec<_>>());
            prop_assert_eq!(strs(&b, "sensor"), t.iter().map(|x| sensor(x.sensor)).collect::<Vec<_>>());
            prop_assert_eq!(f64s(&b, "alt_m"),
                t.iter().map(|x| x.alt_m.map_or(1, f64::to_bits)).collect::<Vec<_>>());
            prop_assert_eq!(f64s(&b, "alt_rate_mps"),
                t.iter().map(|x| x.alt_rate_mps.map_or(1, f64::to_bits)).collect::<Vec<_>>());
            prop_assert_eq!(f64s(&b, "alt_sigma_m"),
                t.iter().map(|x| x.alt_sigma_m.map_or(1, f64::to_bits)).collect::<Vec<_>>());
            prop_assert_eq!(strs(&b, "alt_source"), t.iter().map(|x| x.alt_source.to_string()).collect::<Vec<_>>());
            let cols: [FloatCol<TrackRow>; 13] = [
                ("x_m", |x| x.x_m), ("y_m", |x| x.y_m), ("vx_mps", |x| x.vx_mps),
                ("vy_mps", |x| x.vy_mps), ("p_xx", |x| x.p_xx),
                ("p_xy", |x| x.p_xy), ("p_yy", |x| x.p_yy), ("p_vxvx", |x| x.p_vxvx),
                ("p_vyvy", |x| x.p_vyvy), ("mode_cv", |x| x.mode_cv),
                ("mode_turn", |x| x.mode_turn), ("lat_deg", |x| x.lat_deg),
                ("lon_deg", |x| x.lon_deg),
            ];
            for (name, f) in cols {
                prop_assert_eq!(f64s(&b, name), bits(&t.iter().map(f).collect::<Vec<_>>()), "{}", name);
            }
            // The codes as the contract writes them, and back to the same code.
            prop_assert_eq!(opt_strs(&b, "mode3a"),
                t.iter().map(|x| x.mode3a.map(crate::model::format_mode3a)).collect::<Vec<_>>());
            prop_assert_eq!(opt_strs(&b, "mode_s"),
                t.iter().map(|x| x.mode_s.map(crate::model::format_mode_s)).collect::<Vec<_>>());
            for (s, x) in opt_strs(&b, "mode3a").iter().zip(&t) {
                prop_assert_eq!(s.as_deref().map(|s| crate::model::parse_mode3a(s).unwrap()), x.mode3a);
            }
            for (s, x) in opt_strs(&b, "mode_s").iter().zip(&t) {
                prop_assert_eq!(s.as_deref().map(|s| crate::model::parse_mode_s(s).unwrap()), x.mode_s);
            }
            let conf: Vec<Option<bool>> = b.iter().flat_map(|b| b.column_by_name("confirmed").unwrap()
                .as_any().downcast_ref::<BooleanArray>().unwrap().iter().collect::<Vec<_>>()).collect();
            prop_assert_eq!(conf, t.iter().map(|x| Some(x.confirmed)).collect::<Vec<_>>());

            let b = read(&dir.path().join(ASSOCIATIONS_FILE));
            prop_assert_eq!(u64s(&b, "plot_id"), a.iter().map(|x| Some(x.plot_id)).collect::<Vec<_>>());
            prop_assert_eq!(strs(&b, "sensor"), a.iter().map(|x| sensor(x.sensor)).collect::<Vec<_>>());
            prop_assert_eq!(times(&b, "time_ns"), a.iter().map(|x| x.time_ns).collect::<Vec<_>>());
            prop_assert_eq!(u64s(&b, "track_id"), a.iter().map(|x| x.track_id).collect::<Vec<_>>());
            prop_assert_eq!(strs(&b, "outcome"), a.iter().map(|x| x.outcome.as_str().to_string()).collect::<Vec<_>>());
            prop_assert_eq!(f64s(&b, "distance2"),
                a.iter().map(|x| x.distance2.map_or(1, f64::to_bits)).collect::<Vec<_>>());

            let b = read(&dir.path().join(RESIDUALS_FILE));
            prop_assert_eq!(u64s(&b, "plot_id"), r.iter().map(|x| Some(x.plot_id)).collect::<Vec<_>>());
            prop_assert_eq!(u64s(&b, "track_id"), r.iter().map(|x| Some(x.track_id)).collect::<Vec<_>>());
            prop_assert_eq!(strs(&b, "sensor"), r.iter().map(|x| sensor(x.sensor)).collect::<Vec<_>>());
            prop_assert_eq!(times(&b, "time_ns"), r.iter().map(|x| x.time_ns).collect::<Vec<_>>());
            let cols: [FloatCol<ResidualRow>; 9] = [
                ("dx_m", |x| x.dx_m), ("dy_m", |x| x.dy_m), ("d_range_m", |x| x.d_range_m),
                ("d_azimuth_deg", |x| x.d_azimuth_deg), ("s_xx", |x| x.s_xx),
                ("s_xy", |x| x.s_xy), ("s_yy", |x| x.s_yy), ("range_m", |x| x.range_m),
                ("azimuth_deg", |x| x.azimuth_deg),
            ];
            for (name, f) in cols {
                prop_assert_eq!(f64s(&b, name), bits(&r.iter().map(f).collect::<Vec<_>>()), "{}", name);
            }
            let man: Vec<Option<bool>> = b.iter().flat_map(|b| b.column_by_name("maneuvering").unwrap()
                .as_any().downcast_ref::<BooleanArray>().unwrap().iter().collect::<Vec<_>>()).collect();
            prop_assert_eq!(man, r.iter().map(|x| Some(x.maneuvering)).collect::<Vec<_>>());
        }
    }

    /// The per-column storage chosen in `column_props` is what lands in the
    /// file, and the Arrow schema readers see is the documented one.
    #[test]
    fn encodings_and_schema() {
        let dir = tempfile::tempdir().unwrap();
        let mut runner = proptest::test_runner::TestRunner::deterministic();
        let t: Vec<TrackRow> = (0..20)
            .map(|_| track().new_tree(&mut runner).unwrap().current())
            .collect();
        let a: Vec<AssociationRow> = (0..20)
            .map(|_| association().new_tree(&mut runner).unwrap().current())
            .collect();
        let r: Vec<ResidualRow> = (0..20)
            .map(|_| residual().new_tree(&mut runner).unwrap().current())
            .collect();
        write(dir.path(), 8, &t, &a, &r).unwrap();
        for (file, schema) in [
            (TRACKS_FILE, tracks_schema()),
            (ASSOCIATIONS_FILE, associations_schema()),
            (RESIDUALS_FILE, residuals_schema()),
        ] {
            let path = dir.path().join(file);
            let b = ParquetRecordBatchReaderBuilder::try_new(File::open(&path).unwrap()).unwrap();
            assert_eq!(b.schema().fields(), schema.fields(), "{file}");
            let meta = SerializedFileReader::new(File::open(&path).unwrap())
                .unwrap()
                .metadata()
                .clone();
            assert_eq!(meta.num_row_groups(), 3, "{file}: 20 rows in groups of 8");
            for c in meta.row_group(0).columns() {
                let name = c.column_path().string();
                let enc = c.encodings().collect::<Vec<_>>();
                let has = |e: Encoding| enc.contains(&e);
                let dict = has(Encoding::RLE_DICTIONARY);
                match name.as_str() {
                    "sensor" | "outcome" | "track_id" | "mode3a" | "mode_s" | "alt_source" => {
                        assert!(dict, "{file}.{name}: {enc:?}")
                    }
                    "time_ns" => {
                        assert!(has(Encoding::DELTA_BINARY_PACKED) && !dict, "{file}.{name}");
                        assert_eq!(c.compression(), Compression::UNCOMPRESSED, "{file}.{name}");
                    }
                    "plot_id" => {
                        assert!(!dict, "{file}.{name}: {enc:?}");
                        assert_eq!(c.compression(), Compression::UNCOMPRESSED, "{file}.{name}");
                    }
                    "alt_m" | "alt_rate_mps" | "confirmed" | "maneuvering" | "group_size" => {
                        assert!(!dict && has(Encoding::PLAIN), "{file}.{name}: {enc:?}")
                    }
                    _ => assert!(
                        has(Encoding::BYTE_STREAM_SPLIT) && !dict,
                        "{file}.{name}: {enc:?}"
                    ),
                }
                if !matches!(name.as_str(), "time_ns" | "plot_id") {
                    assert_eq!(c.compression(), zstd(), "{file}.{name}");
                }
            }
        }
    }

    /// What an analyst's tool sees: `time_ns` a UTC nanosecond timestamp in
    /// the Parquet schema itself (not only in the embedded Arrow schema),
    /// `alt_m` null for a track without a measured height, codes as text.
    #[test]
    fn analyst_types_and_null_height() {
        use parquet::basic::{LogicalType, TimeUnit as PqUnit};
        let dir = tempfile::tempdir().unwrap();
        let row = |id: u64, alt: Option<f64>, m3: Option<u16>, ms: Option<u32>| TrackRow {
            track_id: id,
            time_ns: 1_767_225_600_123_456_789 + id as i64,
            x_m: 1.0,
            y_m: 2.0,
            vx_mps: 3.0,
            vy_mps: 4.0,
            alt_m: alt,
            alt_rate_mps: alt.map(|_| -2.5),
            alt_sigma_m: alt.map(|_| 12.0),
            alt_source: if alt.is_some() { "mode_c" } else { "none" },
            p_xx: 1.0,
            p_xy: 0.0,
            p_yy: 1.0,
            p_vxvx: 1.0,
            p_vyvy: 1.0,
            mode_cv: 0.9,
            mode_turn: 0.1,
            sensor: 0,
            plot_id: id * 7,
            confirmed: true,
            lat_deg: 50.0,
            lon_deg: 8.0,
            mode3a: m3,
            mode_s: ms,
            group_size: 1,
        };
        let t = [
            row(1, Some(10_668.0), Some(0o1234), Some(0x3C4A5F)),
            row(2, None, None, None),
            row(3, Some(300.0), Some(0o0007), Some(0x00_0A0B)),
        ];
        let a = [AssociationRow {
            plot_id: 7,
            sensor: 2,
            time_ns: 5,
            track_id: None,
            outcome: Outcome::Clutter,
            distance2: None,
        }];
        write(dir.path(), 2, &t, &a, &[]).unwrap();
        for file in [TRACKS_FILE, ASSOCIATIONS_FILE, RESIDUALS_FILE] {
            let path = dir.path().join(file);
            let b = ParquetRecordBatchReaderBuilder::try_new(File::open(&path).unwrap()).unwrap();
            let f = b.schema().field_with_name("time_ns").unwrap().clone();
            assert_eq!(
                f.data_type(),
                &DataType::Timestamp(TimeUnit::Nanosecond, Some("UTC".into())),
                "{file}"
            );
            assert!(!f.is_nullable(), "{file}");
            let col = b
                .parquet_schema()
                .columns()
                .iter()
                .find(|c| c.name() == "time_ns")
                .unwrap()
                .clone();
            assert_eq!(col.physical_type(), parquet::basic::Type::INT64, "{file}");
            assert_eq!(
                col.logical_type_ref(),
                Some(&LogicalType::timestamp(true, PqUnit::NANOS)),
                "{file}"
            );
        }
        let b = read(&dir.path().join(TRACKS_FILE));
        assert_eq!(
            times(&b, "time_ns"),
            t.iter().map(|r| r.time_ns).collect::<Vec<_>>()
        );
        let alt: Vec<Option<f64>> = b
            .iter()
            .flat_map(|b| {
                let a = b.column_by_name("alt_m").unwrap();
                let a = a.as_any().downcast_ref::<Float64Array>().unwrap();
                a.iter().collect::<Vec<_>>()
            })
            .collect();
        assert_eq!(alt, [Some(10_668.0), None, Some(300.0)]);
        assert_eq!(
            f64s(&b, "alt_rate_mps")[1],
            1,
            "the rate is null with the height"
        );
        let s = |v: &[Option<&str>]| v.iter().map(|x| x.map(str::to_string)).collect::<Vec<_>>();
        assert_eq!(
            opt_strs(&b, "mode3a"),
            s(&[Some("1234"), None, Some("0007")])
        );
        assert_eq!(
            opt_strs(&b, "mode_s"),
            s(&[Some("3C4A5F"), None, Some("000A0B")])
        );
        let schema = tracks_schema();
        for n in ["alt_m", "alt_rate_mps", "alt_sigma_m", "mode3a", "mode_s"] {
            assert!(schema.field_with_name(n).unwrap().is_nullable(), "{n}");
        }
        assert_eq!(
            strs(&b, "alt_source"),
            ["mode_c", "none", "mode_c"].map(str::to_string)
        );
        assert_eq!(
            f64s(&b, "alt_sigma_m")[1],
            1,
            "the sigma is null with the height"
        );
        let b = read(&dir.path().join(ASSOCIATIONS_FILE));
        assert_eq!(times(&b, "time_ns"), [5]);
    }
}
