//! Typed, checked access to the Parquet columns of radalign's tables: each column
//! is looked up by name and its Arrow type is checked, so a file written
//! with a different layout gives an error naming file, column and row
//! rather than a panic. Knows nothing about what the columns mean.

use std::fs::File;
use std::path::Path;

use arrow_array::cast::AsArray;
use arrow_array::types::{
    Float64Type, Int32Type, Int64Type, TimestampNanosecondType, UInt16Type, UInt32Type, UInt64Type,
};
use arrow_array::{Array, ArrayRef, RecordBatch};
use arrow_schema::{DataType, TimeUnit};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;

use super::FileError;

/// Reads every record batch of a Parquet file and hands each to `each`.
/// `each` may fail with its own error type, into which a file error
/// converts.
pub fn for_each_batch<F, E>(path: &Path, mut each: F) -> Result<(), E>
where
    F: FnMut(&Batch<'_>) -> Result<(), E>,
    E: From<FileError>,
{
    let file_name = path.display().to_string();
    let f = File::open(path).map_err(|e| FileError::io(path, e))?;
    let reader = ParquetRecordBatchReaderBuilder::try_new(f)
        .and_then(|b| b.with_batch_size(8192).build())
        .map_err(|e| FileError::parquet(&file_name, e.to_string()))?;
    let mut first_row = 0usize;
    for batch in reader {
        let batch = batch.map_err(|e| FileError::parquet(&file_name, e.to_string()))?;
        let b = Batch {
            file: &file_name,
            batch: &batch,
            first_row,
        };
        each(&b)?;
        first_row += batch.num_rows();
    }
    Ok(())
}

/// One record batch with the file name and row offset for error messages.
pub struct Batch<'a> {
    pub file: &'a str,
    pub batch: &'a RecordBatch,
    pub first_row: usize,
}

/// A column of one batch, typed.
pub enum Col<'a> {
    F64(&'a arrow_array::Float64Array),
    I64(&'a arrow_array::Int64Array),
    U64(&'a arrow_array::UInt64Array),
    I32(&'a arrow_array::Int32Array),
    U32(&'a arrow_array::UInt32Array),
    U16(&'a arrow_array::UInt16Array),
    /// Timestamp(ns) with a time zone: the replay tables' `time_ns`
    /// (docs/run-format.md), an instant as ns since the Unix epoch.
    TsNs(&'a arrow_array::TimestampNanosecondArray),
    Str(&'a arrow_array::StringArray),
    LargeStr(&'a arrow_array::LargeStringArray),
    StrView(&'a arrow_array::StringViewArray),
}

impl<'a> Batch<'a> {
    pub fn rows(&self) -> usize {
        self.batch.num_rows()
    }

    fn raw(&self, name: &str) -> Result<&'a ArrayRef, FileError> {
        self.batch
            .column_by_name(name)
            .ok_or_else(|| FileError::parquet(self.file, format!("no column {name:?}")))
    }

    /// The Boolean column `name`, which must hold no nulls.
    pub fn bools(&self, name: &str) -> Result<&'a arrow_array::BooleanArray, FileError> {
        let a = self.raw(name)?;
        match a.data_type() {
            DataType::Boolean if a.null_count() == 0 => Ok(a.as_boolean()),
            DataType::Boolean => Err(FileError::parquet(
                self.file,
                format!("column {name:?} holds nulls where a flag is required"),
            )),
            other => Err(FileError::parquet(
                self.file,
                format!("column {name:?} has type {other}, expected boolean"),
            )),
        }
    }

    /// The column `name`; its type must be one of the kinds radalign writes.
    pub fn col(&self, name: &str) -> Result<Column<'a>, FileError> {
        let a = self.raw(name)?;
        let col = match a.data_type() {
            DataType::Float64 => Col::F64(a.as_primitive::<Float64Type>()),
            DataType::Int64 => Col::I64(a.as_primitive::<Int64Type>()),
            DataType::UInt64 => Col::U64(a.as_primitive::<UInt64Type>()),
            DataType::Int32 => Col::I32(a.as_primitive::<Int32Type>()),
            DataType::UInt32 => Col::U32(a.as_primitive::<UInt32Type>()),
            DataType::UInt16 => Col::U16(a.as_primitive::<UInt16Type>()),
            // An instant: a zone-less timestamp is a wall-clock time of
            // unknown zone, not what radalign writes.
            DataType::Timestamp(TimeUnit::Nanosecond, Some(_)) => {
                Col::TsNs(a.as_primitive::<TimestampNanosecondType>())
            }
            DataType::Utf8 => Col::Str(a.as_string::<i32>()),
            DataType::LargeUtf8 => Col::LargeStr(a.as_string::<i64>()),
            DataType::Utf8View => Col::StrView(a.as_string_view()),
            other => {
                return Err(FileError::parquet(
                    self.file,
                    format!("column {name:?} has unsupported type {other}"),
                ))
            }
        };
        Ok(Column {
            file: self.file,
            name: name.to_string(),
            first_row: self.first_row,
            col,
        })
    }
}

/// A named column with enough context for a useful error.
pub struct Column<'a> {
    file: &'a str,
    name: String,
    first_row: usize,
    col: Col<'a>,
}

impl<'a> Column<'a> {
    fn err(&self, row: usize, reason: &str) -> FileError {
        FileError::parquet(
            self.file,
            format!(
                "column {:?} row {}: {reason}",
                self.name,
                self.first_row + row
            ),
        )
    }

    fn is_null(&self, row: usize) -> bool {
        match &self.col {
            Col::F64(a) => a.is_null(row),
            Col::I64(a) => a.is_null(row),
            Col::U64(a) => a.is_null(row),
            Col::I32(a) => a.is_null(row),
            Col::U32(a) => a.is_null(row),
            Col::U16(a) => a.is_null(row),
            Col::TsNs(a) => a.is_null(row),
            Col::Str(a) => a.is_null(row),
            Col::LargeStr(a) => a.is_null(row),
            Col::StrView(a) => a.is_null(row),
        }
    }

    /// A nullable float; NaN and infinities are errors, never values.
    pub fn opt_f64(&self, row: usize) -> Result<Option<f64>, FileError> {
        if self.is_null(row) {
            return Ok(None);
        }
        let v = match &self.col {
            Col::F64(a) => a.value(row),
            _ => return Err(self.err(row, "expected float64")),
        };
        if v.is_finite() {
            Ok(Some(v))
        } else {
            Err(self.err(row, &format!("{v} is not a finite number")))
        }
    }

    pub fn f64(&self, row: usize) -> Result<f64, FileError> {
        self.opt_f64(row)?
            .ok_or_else(|| self.err(row, "null where a number is required"))
    }

    /// A nullable integer of any width radalign writes, as i128 so that
    /// both u64 and i64 fit and range checks stay exact.
    fn opt_int(&self, row: usize) -> Result<Option<i128>, FileError> {
        if self.is_null(row) {
            return Ok(None);
        }
        Ok(Some(match &self.col {
            Col::I64(a) => a.value(row) as i128,
            Col::U64(a) => a.value(row) as i128,
            Col::I32(a) => a.value(row) as i128,
            Col::U32(a) => a.value(row) as i128,
            Col::U16(a) => a.value(row) as i128,
            _ => return Err(self.err(row, "expected an integer")),
        }))
    }

    pub fn opt_u64(&self, row: usize) -> Result<Option<u64>, FileError> {
        match self.opt_int(row)? {
            None => Ok(None),
            Some(v) => u64::try_from(v)
                .map(Some)
                .map_err(|_| self.err(row, &format!("{v} is not a non-negative 64-bit integer"))),
        }
    }

    pub fn u64(&self, row: usize) -> Result<u64, FileError> {
        self.opt_u64(row)?
            .ok_or_else(|| self.err(row, "null where an integer is required"))
    }

    pub fn i64(&self, row: usize) -> Result<i64, FileError> {
        match self.opt_int(row)? {
            None => Err(self.err(row, "null where an integer is required")),
            Some(v) => i64::try_from(v)
                .map_err(|_| self.err(row, &format!("{v} does not fit a 64-bit integer"))),
        }
    }

    /// A nullable instant, ns since the Unix epoch, from a Timestamp(ns)
    /// column with a time zone (integers are not accepted: a `time_ns` of
    /// the replay tables is typed).
    pub fn opt_time_ns(&self, row: usize) -> Result<Option<i64>, FileError> {
        if self.is_null(row) {
            return Ok(None);
        }
        match &self.col {
            Col::TsNs(a) => Ok(Some(a.value(row))),
            _ => Err(self.err(row, "expected a timestamp (ns, UTC)")),
        }
    }

    pub fn time_ns(&self, row: usize) -> Result<i64, FileError> {
        self.opt_time_ns(row)?
            .ok_or_else(|| self.err(row, "null where a time is required"))
    }

    /// A nullable Mode 3/A code: four octal digits as text (the run
    /// tables, CONTRACT.md section 1), or an integer column of the 12-bit
    /// code (the plot store); anything else is an error.
    pub fn opt_mode3a(&self, row: usize) -> Result<Option<u16>, FileError> {
        self.opt_code(
            row,
            crate::model::parse_mode3a,
            0o7777,
            "4-digit octal code",
        )
        .map(|c| c.map(|c| c as u16))
    }

    /// A nullable Mode S address: six hex digits as text (the run tables),
    /// or an integer column of the 24-bit address (the plot store).
    pub fn opt_mode_s(&self, row: usize) -> Result<Option<u32>, FileError> {
        self.opt_code(row, crate::model::parse_mode_s, 0xFF_FFFF, "24-bit address")
    }

    fn opt_code<T: Into<u32>, E>(
        &self,
        row: usize,
        parse: fn(&str) -> Result<T, E>,
        max: u32,
        what: &str,
    ) -> Result<Option<u32>, FileError> {
        if self.is_null(row) {
            return Ok(None);
        }
        if matches!(self.col, Col::Str(_) | Col::LargeStr(_) | Col::StrView(_)) {
            let s = self.str(row)?;
            return parse(s)
                .map(|c| Some(c.into()))
                .map_err(|_| self.err(row, &format!("{s:?} is not a {what}")));
        }
        match self.opt_int(row)? {
            Some(v) if (0..=max as i128).contains(&v) => Ok(Some(v as u32)),
            Some(v) => Err(self.err(row, &format!("{v} is not a {what}"))),
            None => Ok(None),
        }
    }

    pub fn str(&self, row: usize) -> Result<&'a str, FileError> {
        if self.is_null(row) {
            return Err(self.err(row, "null where a string is required"));
        }
        match &self.col {
            Col::Str(a) => Ok(a.value(row)),
            Col::LargeStr(a) => Ok(a.value(row)),
            Col::StrView(a) => Ok(a.value(row)),
            _ => Err(self.err(row, "expected a string")),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use arrow_array::{Float64Array, Int64Array, TimestampNanosecondArray};
    use std::sync::Arc;

    fn write(path: &Path, cols: Vec<(&str, ArrayRef)>) {
        let batch = RecordBatch::try_from_iter(cols).unwrap();
        let f = File::create(path).unwrap();
        let mut w = parquet::arrow::ArrowWriter::try_new(f, batch.schema(), None).unwrap();
        w.write(&batch).unwrap();
        w.close().unwrap();
    }

    #[test]
    fn timestamps_and_nullable_floats() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.parquet");
        let t = TimestampNanosecondArray::from(vec![Some(1_767_225_600_000_000_001), None])
            .with_timezone("UTC");
        write(
            &path,
            vec![
                ("time_ns", Arc::new(t) as ArrayRef),
                ("n", Arc::new(Int64Array::from(vec![1i64, 2]))),
                (
                    "alt_m",
                    Arc::new(Float64Array::from(vec![None, Some(300.0)])),
                ),
                (
                    "naive",
                    Arc::new(TimestampNanosecondArray::from(vec![1i64, 2])),
                ),
            ],
        );
        let mut seen = 0;
        for_each_batch(&path, |b| {
            let t = b.col("time_ns")?;
            assert_eq!(t.time_ns(0)?, 1_767_225_600_000_000_001);
            assert_eq!(t.opt_time_ns(1)?, None);
            let e = t.time_ns(1).unwrap_err().to_string();
            assert!(e.contains("time_ns") && e.contains("row 1"), "{e}");
            // A timestamp is not an integer, nor an integer a timestamp.
            assert!(t.i64(0).is_err());
            let e = b.col("n")?.time_ns(0).unwrap_err().to_string();
            assert!(e.contains("timestamp"), "{e}");
            let alt = b.col("alt_m")?;
            assert_eq!(alt.opt_f64(0)?, None);
            assert_eq!(alt.opt_f64(1)?, Some(300.0));
            let e = b.col("naive").err().unwrap().to_string();
            assert!(e.contains("unsupported type"), "{e}");
            seen += b.rows();
            Ok::<(), FileError>(())
        })
        .unwrap();
        assert_eq!(seen, 2);
    }

    #[test]
    fn codes_as_text_or_integers() {
        use arrow_array::{StringArray, UInt16Array, UInt32Array};
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.parquet");
        write(
            &path,
            vec![
                (
                    "m3",
                    Arc::new(StringArray::from(vec![Some("7700"), None, Some("0008")])) as ArrayRef,
                ),
                (
                    "ms",
                    Arc::new(StringArray::from(vec![Some("3C4A5F"), None, Some("3c4a5")])),
                ),
                (
                    "m3i",
                    Arc::new(UInt16Array::from(vec![Some(0o7700), None, Some(0o10000)])),
                ),
                (
                    "msi",
                    Arc::new(UInt32Array::from(vec![
                        Some(0x3C4A5F),
                        None,
                        Some(0x100_0000),
                    ])),
                ),
            ],
        );
        for_each_batch(&path, |b| {
            for (text, int) in [("m3", "m3i"), ("ms", "msi")] {
                let (t, i) = (b.col(text)?, b.col(int)?);
                let get = |c: &Column<'_>, r| {
                    if text == "m3" {
                        c.opt_mode3a(r).map(|v| v.map(u32::from))
                    } else {
                        c.opt_mode_s(r)
                    }
                };
                let want = if text == "m3" { 0o7700 } else { 0x3C4A5F };
                assert_eq!(get(&t, 0)?, Some(want));
                assert_eq!(get(&i, 0)?, Some(want));
                assert_eq!(get(&t, 1)?, None);
                assert_eq!(get(&i, 1)?, None);
                let e = get(&t, 2).unwrap_err().to_string();
                assert!(e.contains(text) && e.contains("row 2"), "{e}");
                assert!(get(&i, 2).is_err());
            }
            Ok::<(), FileError>(())
        })
        .unwrap();
    }
}
