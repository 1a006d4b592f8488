//! Typed, checked access to Parquet columns of a run folder: each column
//! is looked up by name and its Arrow type is checked, so a file written
//! with a different layout gives an error naming file, column and row
//! rather than a panic. Knows nothing about what the columns mean.

use std::fs::File;
use std::path::Path;

use arrow_array::cast::AsArray;
use arrow_array::types::{Float64Type, Int32Type, Int64Type, UInt32Type, UInt64Type};
use arrow_array::{Array, ArrayRef, RecordBatch};
use arrow_schema::DataType;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;

use super::ReportError;

/// Reads every record batch of a Parquet file and hands each to `each`.
pub fn for_each_batch<F>(path: &Path, mut each: F) -> Result<(), ReportError>
where
    F: FnMut(&Batch<'_>) -> Result<(), ReportError>,
{
    let file_name = path.display().to_string();
    let f = File::open(path).map_err(|e| ReportError::io(path, e))?;
    let reader = ParquetRecordBatchReaderBuilder::try_new(f)
        .and_then(|b| b.with_batch_size(8192).build())
        .map_err(|e| ReportError::parquet(&file_name, e.to_string()))?;
    let mut first_row = 0usize;
    for batch in reader {
        let batch = batch.map_err(|e| ReportError::parquet(&file_name, e.to_string()))?;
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
    Str(&'a arrow_array::StringArray),
    LargeStr(&'a arrow_array::LargeStringArray),
    StrView(&'a arrow_array::StringViewArray),
}

impl<'a> Batch<'a> {
    pub fn rows(&self) -> usize {
        self.batch.num_rows()
    }

    fn raw(&self, name: &str) -> Result<&'a ArrayRef, ReportError> {
        self.batch
            .column_by_name(name)
            .ok_or_else(|| ReportError::parquet(self.file, format!("no column {name:?}")))
    }

    /// The column `name`; its type must be one of the kinds radalign writes.
    pub fn col(&self, name: &str) -> Result<Column<'a>, ReportError> {
        let a = self.raw(name)?;
        let col = match a.data_type() {
            DataType::Float64 => Col::F64(a.as_primitive::<Float64Type>()),
            DataType::Int64 => Col::I64(a.as_primitive::<Int64Type>()),
            DataType::UInt64 => Col::U64(a.as_primitive::<UInt64Type>()),
            DataType::Int32 => Col::I32(a.as_primitive::<Int32Type>()),
            DataType::UInt32 => Col::U32(a.as_primitive::<UInt32Type>()),
            DataType::Utf8 => Col::Str(a.as_string::<i32>()),
            DataType::LargeUtf8 => Col::LargeStr(a.as_string::<i64>()),
            DataType::Utf8View => Col::StrView(a.as_string_view()),
            other => {
                return Err(ReportError::parquet(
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
    fn err(&self, row: usize, reason: &str) -> ReportError {
        ReportError::parquet(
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
            Col::Str(a) => a.is_null(row),
            Col::LargeStr(a) => a.is_null(row),
            Col::StrView(a) => a.is_null(row),
        }
    }

    /// A nullable float; NaN and infinities are errors, never values.
    pub fn opt_f64(&self, row: usize) -> Result<Option<f64>, ReportError> {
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

    pub fn f64(&self, row: usize) -> Result<f64, ReportError> {
        self.opt_f64(row)?
            .ok_or_else(|| self.err(row, "null where a number is required"))
    }

    /// A nullable integer of any width radalign writes, as i128 so that
    /// both u64 and i64 fit and range checks stay exact.
    fn opt_int(&self, row: usize) -> Result<Option<i128>, ReportError> {
        if self.is_null(row) {
            return Ok(None);
        }
        Ok(Some(match &self.col {
            Col::I64(a) => a.value(row) as i128,
            Col::U64(a) => a.value(row) as i128,
            Col::I32(a) => a.value(row) as i128,
            Col::U32(a) => a.value(row) as i128,
            _ => return Err(self.err(row, "expected an integer")),
        }))
    }

    pub fn opt_u64(&self, row: usize) -> Result<Option<u64>, ReportError> {
        match self.opt_int(row)? {
            None => Ok(None),
            Some(v) => u64::try_from(v)
                .map(Some)
                .map_err(|_| self.err(row, &format!("{v} is not a non-negative 64-bit integer"))),
        }
    }

    pub fn u64(&self, row: usize) -> Result<u64, ReportError> {
        self.opt_u64(row)?
            .ok_or_else(|| self.err(row, "null where an integer is required"))
    }

    pub fn i64(&self, row: usize) -> Result<i64, ReportError> {
        match self.opt_int(row)? {
            None => Err(self.err(row, "null where an integer is required")),
            Some(v) => i64::try_from(v)
                .map_err(|_| self.err(row, &format!("{v} does not fit a 64-bit integer"))),
        }
    }

    pub fn str(&self, row: usize) -> Result<&'a str, ReportError> {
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
