//! The run folder (docs/run-format.md): the names of its files, the typed
//! form of `run.json` and `bias.json`, the bias history and residual-cell
//! tables, and the checked Parquet column reader. The one owner of these
//! formats: the replay and the bias control write through it, the report,
//! `diff`, `export`, `trend`'s inputs and the evaluation read through it.
//! Knows nothing about tracking or estimation; must not depend on `track`,
//! `bias` or `report`.

mod bias_file;
pub mod columns;
mod run_file;
pub mod tables;

pub use bias_file::{
    check_bias_members, read_bias_json, read_cells, read_history, write_bias_json, write_cells,
    write_history, BiasJson, GroupOut, HistoryRow, PairOut, ResidualCell, SensorEstimate,
    BIAS_FORMAT, BIAS_FORMAT_PREFIX, BIAS_VERSION,
};
pub use columns::{for_each_batch, Batch, Column};
pub use run_file::{
    counts_of, load_sensors, read_run_json, run_id, sensors_path_from_run, write_run_json,
    write_run_sensors, RunInput, RunJson, RunSensor, RunTool, RunTracking, SystemPlaneCentre,
    RUN_FORMAT, RUN_FORMAT_PREFIX, RUN_VERSION,
};

use std::path::Path;

/// `run.json`: what the replay ran with and what it did.
pub const RUN_FILE: &str = "run.json";
/// The sensor descriptions a replay copies in, so that the folder alone
/// makes its report (the store's `sensors.json` format).
pub const SENSORS_FILE: &str = "sensors.json";
/// One row per track update.
pub const TRACKS_FILE: &str = "tracks.parquet";
/// One row per plot and the track it went to.
pub const ASSOCIATIONS_FILE: &str = "associations.parquet";
/// One row per plot-to-track deviation the bias control used.
pub const RESIDUALS_FILE: &str = "residuals.parquet";
/// The span (s, ending at the replay's last plot) that the three replay
/// tables cover by default (`RunJson::tables_from_ns`): the report's track
/// picture and the audit's comparison window. A night's full per-update
/// tables are ten times the store; `replay --tables` asks for them.
pub const TAIL_TABLES_S: f64 = 600.0;
/// The bias control's final estimates.
pub const BIAS_FILE: &str = "bias.json";
/// Every estimate update of the bias control.
pub const BIAS_HISTORY_FILE: &str = "bias_history.parquet";
/// Mean residual per sensor and coverage cell at the end.
pub const RESIDUAL_CELLS_FILE: &str = "residual_cells.parquet";
/// The whole-night registration's estimates (format: `registration::file`).
pub const REGISTRATION_FILE: &str = "registration.json";

/// Why a file of a run folder (or another radalign document read the same
/// way) could not be read or written. Every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum FileError {
    // The io::Error is part of the message, not a `source`, so that
    // anyhow's chain does not print it twice.
    #[error("{file}: {error}")]
    Io { file: String, error: std::io::Error },
    #[error("{file}: not valid JSON for this format: {reason}")]
    Parse { file: String, reason: String },
    #[error("{file}: {reason}")]
    Invalid { file: String, reason: String },
    #[error("{file}: unreadable Parquet: {reason}")]
    Parquet { file: String, reason: String },
    #[error("{file}: format {found:?} is not {expected:?}")]
    Format {
        file: String,
        found: String,
        expected: String,
    },
    #[error(
        "{file}: format {found:?} is newer than this radalign reads ({supported}); \
         use a newer radalign"
    )]
    NewerFormat {
        file: String,
        found: String,
        supported: String,
    },
}

impl FileError {
    pub fn io(path: &Path, error: std::io::Error) -> Self {
        FileError::Io {
            file: path.display().to_string(),
            error,
        }
    }
    pub fn parse(file: &str, reason: String) -> Self {
        FileError::Parse {
            file: file.to_string(),
            reason,
        }
    }
    pub fn invalid(file: &str, reason: String) -> Self {
        FileError::Invalid {
            file: file.to_string(),
            reason,
        }
    }
    /// A file that could not be encoded or written (`e`: why).
    pub fn write(path: &Path, e: impl std::fmt::Display) -> Self {
        FileError::io(path, std::io::Error::other(e.to_string()))
    }
    pub fn parquet(file: &str, reason: String) -> Self {
        FileError::Parquet {
            file: file.to_string(),
            reason,
        }
    }
}

/// Parses a `radalign.<kind>/N` format string: the version, or an error
/// that says whether the document is of another kind or a newer version.
pub fn check_format(
    file: &str,
    found: &str,
    prefix: &str,
    supported: u32,
) -> Result<u32, FileError> {
    let format_error = || FileError::Format {
        file: file.to_string(),
        found: found.to_string(),
        expected: format!("{prefix}{supported}"),
    };
    let version = found
        .strip_prefix(prefix)
        .and_then(|v| v.parse::<u32>().ok())
        .ok_or_else(format_error)?;
    if version > supported {
        return Err(FileError::NewerFormat {
            file: file.to_string(),
            found: found.to_string(),
            supported: format!("{prefix}{supported}"),
        });
    }
    if version == 0 {
        return Err(format_error());
    }
    Ok(version)
}

/// Reads a JSON document whose "format" is checked before its fields, so
/// a newer version is refused as such; `check` then sees the document for
/// what serde cannot refuse (unknown members of flattened types).
fn read_versioned<T: for<'de> serde::Deserialize<'de>>(
    path: &Path,
    prefix: &str,
    version: u32,
    check: impl Fn(&serde_json::Value) -> Result<(), String>,
) -> Result<T, FileError> {
    let file = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| FileError::io(path, e))?;
    let value: serde_json::Value =
        serde_json::from_slice(&bytes).map_err(|e| FileError::parse(&file, e.to_string()))?;
    let format = value
        .get("format")
        .and_then(|f| f.as_str())
        .ok_or_else(|| FileError::invalid(&file, "no \"format\" string".to_string()))?;
    check_format(&file, format, prefix, version)?;
    check(&value).map_err(|e| FileError::parse(&file, e))?;
    serde_json::from_value(value).map_err(|e| FileError::parse(&file, e.to_string()))
}

/// Pretty JSON with a final newline, written atomically.
fn write_json<T: serde::Serialize>(path: &Path, doc: &T) -> Result<(), FileError> {
    let mut bytes = serde_json::to_vec_pretty(doc).map_err(|e| FileError::write(path, e))?;
    bytes.push(b'\n');
    crate::util::write_atomic(path, &bytes).map_err(|e| FileError::io(path, e))
}
