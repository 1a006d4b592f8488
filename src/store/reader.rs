//! Streams plots back out of the store in global `(time_ns, sensor index,
//! plot_id)` order: a k-way merge over the parts the manifest lists. Parts
//! are opened lazily in order of their first time and each keeps one
//! decoded batch, so memory is bounded by the parts that overlap in time,
//! not by the store's size.

use super::layout;
use super::manifest::{InputCounts, Manifest, PartEntry};
use super::StoreError;
use crate::model::{self, Plot, Sensor, SensorIdx};
use arrow_array::cast::AsArray;
use arrow_array::types::{Float64Type, Int64Type, UInt16Type, UInt32Type, UInt64Type};
use arrow_array::{Array, RecordBatch};
use parquet::arrow::arrow_reader::{ParquetRecordBatchReader, ParquetRecordBatchReaderBuilder};
use parquet::arrow::ProjectionMask;
use parquet::file::statistics::Statistics;
use sha2::{Digest, Sha256};
use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::path::{Path, PathBuf};

/// Rows decoded at a time per open part.
const READ_BATCH: usize = 8192;

/// An optional half-open time window `[from_ns, to_ns)`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TimeRange {
    pub from_ns: Option<i64>,
    pub to_ns: Option<i64>,
}

impl TimeRange {
    pub const ALL: TimeRange = TimeRange {
        from_ns: None,
        to_ns: None,
    };
    fn contains(&self, t: i64) -> bool {
        self.from_ns.is_none_or(|f| t >= f) && self.to_ns.is_none_or(|e| t < e)
    }
    /// Whether `[min, max]` (inclusive) can hold a time in the range.
    pub fn overlaps(&self, min: i64, max: i64) -> bool {
        self.from_ns.is_none_or(|f| max >= f) && self.to_ns.is_none_or(|e| min < e)
    }
}

/// Optional columns to decode; a column left out reads as `None`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PlotColumns {
    pub height: bool,
    pub elevation: bool,
    pub codes: bool,
}

impl PlotColumns {
    pub const ALL: PlotColumns = PlotColumns {
        height: true,
        elevation: true,
        codes: true,
    };
}

/// Read access to a store as of its manifest.
#[derive(Debug)]
pub struct StoreReader {
    dir: PathBuf,
    manifest: Manifest,
    manifest_sha256: String,
}

impl StoreReader {
    /// A reader over an in-memory manifest (used by ingest for dedup).
    pub(crate) fn from_manifest(dir: &Path, manifest: Manifest) -> Self {
        StoreReader {
            dir: dir.to_path_buf(),
            manifest,
            manifest_sha256: String::new(),
        }
    }

    pub fn open(dir: &Path) -> Result<Self, StoreError> {
        let (manifest, bytes) = Manifest::load(dir)?.ok_or_else(|| {
            StoreError::format(
                dir.join(layout::MANIFEST),
                "no manifest: not a radalign store",
            )
        })?;
        let manifest_sha256 = crate::util::hex(&Sha256::digest(&bytes));
        for p in &manifest.parts {
            if sensor_index(&manifest.sensors, &p.sensor).is_none() {
                return Err(StoreError::format(
                    dir.join(layout::MANIFEST),
                    format!("part {} has undescribed sensor {:?}", p.path, p.sensor),
                ));
            }
        }
        Ok(StoreReader {
            dir: dir.to_path_buf(),
            manifest,
            manifest_sha256,
        })
    }

    /// The sensor table, sorted by id: a sensor's position is its `SensorIdx`.
    pub fn sensors(&self) -> &[Sensor] {
        &self.manifest.sensors
    }

    pub fn manifest(&self) -> &Manifest {
        &self.manifest
    }

    /// The store folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Hex SHA-256 of the manifest.json bytes this reader opened.
    pub fn manifest_sha256(&self) -> String {
        self.manifest_sha256.clone()
    }

    pub fn input_counts(&self) -> InputCounts {
        self.manifest.totals
    }

    pub fn plots(&self, range: TimeRange) -> Result<PlotStream, StoreError> {
        self.plots_projected(range, PlotColumns::ALL)
    }

    pub fn plots_projected(
        &self,
        range: TimeRange,
        columns: PlotColumns,
    ) -> Result<PlotStream, StoreError> {
        let mut parts: Vec<(PartEntry, SensorIdx)> = self
            .manifest
            .parts
            .iter()
            .filter(|p| p.rows > 0 && range.overlaps(p.min_time_ns, p.max_time_ns))
            .map(|p| {
                let idx = sensor_index(&self.manifest.sensors, &p.sensor).expect("checked at open");
                (p.clone(), idx)
            })
            .collect();
        // Opened from the back: latest first time at the front.
        parts.sort_by(|a, b| {
            (b.0.min_time_ns, b.1, &b.0.path).cmp(&(a.0.min_time_ns, a.1, &a.0.path))
        });
        Ok(PlotStream {
            dir: self.dir.clone(),
            range,
            columns,
            unopened: parts,
            cursors: Vec::new(),
            heap: BinaryHeap::new(),
            failed: false,
        })
    }
}

fn sensor_index(sensors: &[Sensor], id: &str) -> Option<SensorIdx> {
    sensors
        .binary_search_by(|s| s.id.as_str().cmp(id))
        .ok()
        .map(|i| i as SensorIdx)
}

/// Runs the Parquet decoder on a part, turning a panic inside it into an
/// error naming the part. The parquet crate still asserts on some damaged
/// pages (a delta-encoded page with an over-long varint, found by the
/// `store_part` fuzz target) instead of returning an error; a part whose
/// SHA-256 matches the manifest cannot be damaged, but stores without part
/// hashes and files damaged between the check and the read can.
fn decoder_guard<T>(path: &Path, f: impl FnOnce() -> T) -> Result<T, StoreError> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)).map_err(|panic| {
        let what = panic
            .downcast_ref::<String>()
            .map(String::as_str)
            .or_else(|| panic.downcast_ref::<&str>().copied())
            .unwrap_or("a panic");
        StoreError::format(
            path,
            format!(
                "the Parquet decoder failed on this part ({what}): the store is damaged; ingest into a new store"
            ),
        )
    })
}

/// One open part: its reader and the current batch.
struct Cursor {
    path: PathBuf,
    sensor: SensorIdx,
    reader: ParquetRecordBatchReader,
    batch: Option<Decoded>,
    row: usize,
    /// Column positions in the projected batch.
    cols: ColPos,
    /// The part's time span as the manifest committed it.
    span: (i64, i64),
}

#[derive(Clone, Copy)]
struct ColPos {
    time: usize,
    range: usize,
    azimuth: usize,
    plot_id: usize,
    height: Option<usize>,
    elevation: Option<usize>,
    mode3a: Option<usize>,
    mode_s: Option<usize>,
}

struct Decoded {
    batch: RecordBatch,
}

impl Cursor {
    fn open(
        dir: &Path,
        part: &PartEntry,
        sensor: SensorIdx,
        range: &TimeRange,
        columns: PlotColumns,
    ) -> Result<Cursor, StoreError> {
        let path = layout::resolve(dir, &part.path);
        if let Some(want) = &part.sha256 {
            let (got, _) = crate::util::sha256_file(&path).map_err(|e| StoreError::io(&path, e))?;
            if &got != want {
                return Err(StoreError::format(
                    &path,
                    "the part's SHA-256 differs from the one the manifest committed: the store is damaged; ingest into a new store".to_string(),
                ));
            }
        }
        let f = std::fs::File::open(&path).map_err(|e| StoreError::io(&path, e))?;
        let b = ParquetRecordBatchReaderBuilder::try_new(f)
            .map_err(|e| StoreError::parquet(&path, e))?;
        let schema = b.schema().clone();
        let want = |n: &str| schema.fields().iter().position(|f| f.name() == n);
        // Check names and types up front: decoding then cannot fail.
        use arrow_schema::DataType as T;
        let typed = |n: &str, t: T, required: bool| -> Result<Option<usize>, StoreError> {
            match want(n) {
                Some(i) if *schema.field(i).data_type() == t => Ok(Some(i)),
                Some(i) => Err(StoreError::format(
                    &path,
                    format!(
                        "column {n} has type {}, expected {t}",
                        schema.field(i).data_type()
                    ),
                )),
                None if required => Err(StoreError::format(&path, format!("column {n} missing"))),
                None => Ok(None),
            }
        };
        let base = [
            typed("time_ns", T::Int64, true)?,
            typed("range_m", T::Float64, true)?,
            typed("azimuth_deg", T::Float64, true)?,
            typed("plot_id", T::UInt64, true)?,
        ];
        let opt = |on: bool, n: &str, t: T| if on { typed(n, t, false) } else { Ok(None) };
        let extra = [
            opt(columns.height, "height_m", T::Float64)?,
            opt(columns.elevation, "elevation_deg", T::Float64)?,
            opt(columns.codes, "mode3a", T::UInt16)?,
            opt(columns.codes, "mode_s", T::UInt32)?,
        ];
        let mut chosen: Vec<usize> = base.iter().chain(extra.iter()).flatten().copied().collect();
        chosen.sort_unstable();
        let pos_of =
            |i: Option<usize>| i.map(|i| chosen.iter().position(|c| *c == i).expect("chosen"));
        let cols = ColPos {
            time: pos_of(base[0]).expect("required"),
            range: pos_of(base[1]).expect("required"),
            azimuth: pos_of(base[2]).expect("required"),
            plot_id: pos_of(base[3]).expect("required"),
            height: pos_of(extra[0]),
            elevation: pos_of(extra[1]),
            mode3a: pos_of(extra[2]),
            mode_s: pos_of(extra[3]),
        };
        let time_col = base[0].expect("required");
        // Row-group pruning on the time statistics.
        let meta = b.metadata().clone();
        // A part swapped for another, or cut, no longer matches what the
        // manifest committed.
        let rows = meta.file_metadata().num_rows();
        if u64::try_from(rows).ok() != Some(part.rows) {
            return Err(StoreError::format(
                &path,
                format!(
                    "part holds {rows} rows, the manifest committed {}: the store is damaged; ingest into a new store",
                    part.rows
                ),
            ));
        }
        let mut groups = Vec::new();
        for (i, rg) in meta.row_groups().iter().enumerate() {
            let keep = match rg.column(time_col).statistics() {
                Some(Statistics::Int64(s)) => match (s.min_opt(), s.max_opt()) {
                    (Some(&lo), Some(&hi)) => range.overlaps(lo, hi),
                    _ => true,
                },
                _ => true,
            };
            if keep {
                groups.push(i);
            }
        }
        let mask = ProjectionMask::roots(b.parquet_schema(), chosen.iter().copied());
        let reader = b
            .with_projection(mask)
            .with_row_groups(groups)
            .with_batch_size(READ_BATCH)
            .build()
            .map_err(|e| StoreError::parquet(&path, e))?;
        let mut c = Cursor {
            path,
            sensor,
            reader,
            batch: None,
            row: 0,
            cols,
            span: (part.min_time_ns, part.max_time_ns),
        };
        c.advance_to_valid(range)?;
        Ok(c)
    }

    fn times(&self) -> &arrow_array::PrimitiveArray<Int64Type> {
        self.batch
            .as_ref()
            .expect("has batch")
            .batch
            .column(self.cols.time)
            .as_primitive::<Int64Type>()
    }

    /// Moves to the next row within the range; `batch` is None at the end.
    fn advance_to_valid(&mut self, range: &TimeRange) -> Result<(), StoreError> {
        loop {
            if self.batch.is_none()
                || self.row >= self.batch.as_ref().expect("batch").batch.num_rows()
            {
                match decoder_guard(&self.path, || self.reader.next())? {
                    None => {
                        self.batch = None;
                        return Ok(());
                    }
                    Some(Err(source)) => {
                        return Err(StoreError::Arrow {
                            path: self.path.clone(),
                            source,
                        })
                    }
                    Some(Ok(batch)) => {
                        self.batch = Some(Decoded { batch });
                        self.row = 0;
                        continue;
                    }
                }
            }
            let t = self.times().value(self.row);
            if let Some(end) = range.to_ns {
                if t >= end {
                    // Parts are sorted by time: nothing further qualifies.
                    self.batch = None;
                    return Ok(());
                }
            }
            if range.contains(t) {
                return Ok(());
            }
            self.row += 1;
        }
    }

    /// The contract's value ranges and the committed time span: a damaged
    /// part (flipped bytes decode as wild values) is an error naming the
    /// part, never plots that look real.
    fn check(&self, p: &Plot) -> Result<(), StoreError> {
        let bad = if !(p.time_ns >= self.span.0 && p.time_ns <= self.span.1) {
            Some(format!(
                "time {} outside the part's committed span",
                p.time_ns
            ))
        } else if !(p.range_m.is_finite() && p.range_m > 0.0) {
            Some(format!("range {} m", p.range_m))
        } else if !(p.azimuth_deg.is_finite() && (0.0..360.0).contains(&p.azimuth_deg)) {
            Some(format!("azimuth {} deg", p.azimuth_deg))
        } else if p
            .height_m
            .is_some_and(|h| !model::HEIGHT_RANGE_M.contains(&h))
        {
            Some(format!("height {:?} m", p.height_m))
        } else if p
            .elevation_deg
            .is_some_and(|e| !model::ELEVATION_RANGE_DEG.contains(&e))
        {
            Some(format!("elevation {:?} deg", p.elevation_deg))
        } else if p.mode3a.is_some_and(|c| c >= model::MODE3A_LIMIT) {
            Some(format!("Mode 3/A code {:?} over 12 bits", p.mode3a))
        } else if p.mode_s.is_some_and(|a| a >= model::MODE_S_LIMIT) {
            Some(format!("Mode S address {:?} over 24 bits", p.mode_s))
        } else {
            None
        };
        match bad {
            None => Ok(()),
            Some(what) => Err(StoreError::format(
                &self.path,
                format!(
                    "plot {}: {what}: the part is damaged; ingest into a new store",
                    p.plot_id
                ),
            )),
        }
    }

    fn key(&self) -> (i64, u64) {
        let b = &self.batch.as_ref().expect("batch").batch;
        (
            b.column(self.cols.time)
                .as_primitive::<Int64Type>()
                .value(self.row),
            b.column(self.cols.plot_id)
                .as_primitive::<UInt64Type>()
                .value(self.row),
        )
    }

    fn plot(&self) -> Plot {
        let b = &self.batch.as_ref().expect("batch").batch;
        let r = self.row;
        let f64_opt = |c: Option<usize>| {
            c.and_then(|c| {
                let a = b.column(c).as_primitive::<Float64Type>();
                a.is_valid(r).then(|| a.value(r))
            })
        };
        Plot {
            plot_id: b
                .column(self.cols.plot_id)
                .as_primitive::<UInt64Type>()
                .value(r),
            sensor: self.sensor,
            time_ns: b
                .column(self.cols.time)
                .as_primitive::<Int64Type>()
                .value(r),
            range_m: b
                .column(self.cols.range)
                .as_primitive::<Float64Type>()
                .value(r),
            azimuth_deg: b
                .column(self.cols.azimuth)
                .as_primitive::<Float64Type>()
                .value(r),
            height_m: f64_opt(self.cols.height),
            elevation_deg: f64_opt(self.cols.elevation),
            mode3a: self.cols.mode3a.and_then(|c| {
                let a = b.column(c).as_primitive::<UInt16Type>();
                a.is_valid(r).then(|| a.value(r))
            }),
            mode_s: self.cols.mode_s.and_then(|c| {
                let a = b.column(c).as_primitive::<UInt32Type>();
                a.is_valid(r).then(|| a.value(r))
            }),
        }
    }
}

/// Plots in `(time_ns, sensor index, plot_id)` order.
pub struct PlotStream {
    dir: PathBuf,
    range: TimeRange,
    columns: PlotColumns,
    /// Sorted by first time, latest first (popped from the back).
    unopened: Vec<(PartEntry, SensorIdx)>,
    cursors: Vec<Option<Cursor>>,
    heap: BinaryHeap<Reverse<(i64, SensorIdx, u64, usize)>>,
    failed: bool,
}

impl PlotStream {
    fn push_cursor(&mut self, c: Cursor) {
        if c.batch.is_some() {
            let (t, id) = c.key();
            let slot = self.cursors.len();
            self.heap.push(Reverse((t, c.sensor, id, slot)));
            self.cursors.push(Some(c));
        }
    }

    /// Opens every part that could hold a plot at or before the heap's head.
    fn open_due(&mut self) -> Result<(), StoreError> {
        while let Some((part, _)) = self.unopened.last() {
            let head = self.heap.peek().map(|Reverse(k)| k.0);
            let due = match head {
                None => true,
                Some(t) => part.min_time_ns <= t,
            };
            if !due {
                break;
            }
            let (part, sensor) = self.unopened.pop().expect("last exists");
            let path = layout::resolve(&self.dir, &part.path);
            let c = decoder_guard(&path, || {
                Cursor::open(&self.dir, &part, sensor, &self.range, self.columns)
            })??;
            self.push_cursor(c);
        }
        Ok(())
    }

    fn next_plot(&mut self) -> Result<Option<Plot>, StoreError> {
        self.open_due()?;
        let Some(Reverse((_, _, _, slot))) = self.heap.pop() else {
            return Ok(None);
        };
        let c = self.cursors[slot].as_mut().expect("cursor in heap is open");
        let plot = c.plot();
        c.check(&plot)?;
        c.row += 1;
        c.advance_to_valid(&self.range)?;
        if c.batch.is_some() {
            let (t, id) = c.key();
            self.heap.push(Reverse((t, c.sensor, id, slot)));
        } else {
            // Exhausted: close the file and free its buffers.
            self.cursors[slot] = None;
        }
        Ok(Some(plot))
    }
}

impl Iterator for PlotStream {
    type Item = Result<Plot, StoreError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.failed {
            return None;
        }
        match self.next_plot() {
            Ok(p) => p.map(Ok),
            Err(e) => {
                self.failed = true;
                Some(Err(e))
            }
        }
    }
}
