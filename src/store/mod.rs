//! The partitioned Parquet plot store: layout, manifest, part writers, the
//! write protocol (`StoreWriter`: lock, scratch, commit) and the
//! time-ordered reader. It owns the on-disk format (see
//! `schemas/store_*.json` and the README) and nothing about MCAP: decoding
//! input is `ingest`'s job, which hands this module validated plots.
//!
//! Layout under the store directory:
//! - `plots/date=YYYY-MM-DD/sensor=ID/part-NNNNN.parquet`, each sorted by
//!   `(time_ns, plot_id)`;
//! - `quarantine/part-NNNNN.parquet`, one per ingest run that quarantined;
//! - `sensors.json` (sorted by id), `manifest.json` (written last).
//!
//! The manifest is the commit point: only parts it lists belong to the
//! store. A part on disk that it does not list is the debris of an
//! interrupted ingest, ignored by the reader and removed by the next ingest.

pub(crate) mod isolated;
pub mod layout;
pub(crate) mod manifest;
pub(crate) mod parts;
pub(crate) mod prefetch;
pub(crate) mod quarantine;
mod reader;
mod writer;

pub use layout::{date_of_day, day_of_time_ns};
pub use manifest::{FileEntry, InputCounts, Manifest, PartEntry, QuarantineEntry};
pub use reader::{PlotColumns, PlotStream, StoreReader, TimeRange};
pub use writer::StoreWriter;

use std::path::PathBuf;

/// Why the store cannot be read or written.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: {source}")]
    Parquet {
        path: PathBuf,
        #[source]
        source: parquet::errors::ParquetError,
    },
    #[error("{path}: {source}")]
    Arrow {
        path: PathBuf,
        #[source]
        source: arrow_schema::ArrowError,
    },
    #[error("{path}: invalid JSON: {source}")]
    Json {
        path: PathBuf,
        #[source]
        source: serde_json::Error,
    },
    #[error("{path}: {reason}")]
    Format { path: PathBuf, reason: String },
    #[error("{path}: store is locked by a running ingest (pid {pid})")]
    Locked { path: PathBuf, pid: String },
}

impl StoreError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        StoreError::Io {
            path: path.into(),
            source,
        }
    }
    pub(crate) fn parquet(path: impl Into<PathBuf>, source: parquet::errors::ParquetError) -> Self {
        StoreError::Parquet {
            path: path.into(),
            source,
        }
    }
    pub(crate) fn format(path: impl Into<PathBuf>, reason: impl Into<String>) -> Self {
        StoreError::Format {
            path: path.into(),
            reason: reason.into(),
        }
    }
}
