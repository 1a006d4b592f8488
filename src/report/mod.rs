//! Reports: report.json (CONTRACT.md section 4), report.html, report.md,
//! corrections.json / corrections.csv, and the comparison of two reports
//! or run folders (`diff`). Reads a finished run folder
//! (docs/run-format.md) and the store's sensor descriptions; must not run
//! the tracker or the bias control, and must not write into the run folder.

pub mod build;
pub mod charts;
pub mod columns;
pub mod corrections;
pub mod diff;
pub mod html;
pub mod markdown;
pub mod model;
pub mod run;
#[cfg(test)]
pub(crate) mod testdata;

use std::path::Path;

pub use model::{Report, REPORT_FORMAT};
pub use run::{HistoryRow, ResidualCell};

/// Why a report could not be built, read or written. Every variant names
/// the file concerned.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("{file}: {source}")]
    Io {
        file: String,
        #[source]
        source: std::io::Error,
    },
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
    #[error("rendering {what}: {reason}")]
    Render { what: String, reason: String },
}

impl ReportError {
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        ReportError::Io {
            file: path.display().to_string(),
            source,
        }
    }
    pub fn parse(file: &str, reason: String) -> Self {
        ReportError::Parse {
            file: file.to_string(),
            reason,
        }
    }
    pub fn invalid(file: &str, reason: String) -> Self {
        ReportError::Invalid {
            file: file.to_string(),
            reason,
        }
    }
    pub fn parquet(file: &str, reason: String) -> Self {
        ReportError::Parquet {
            file: file.to_string(),
            reason,
        }
    }
    pub fn render(what: &str, reason: impl std::fmt::Display) -> Self {
        ReportError::Render {
            what: what.to_string(),
            reason: reason.to_string(),
        }
    }
}

/// Everything the outputs are made from: the report itself plus the
/// history and residual maps the HTML draws.
#[derive(Debug, Clone, PartialEq)]
pub struct RunData {
    pub report: Report,
    /// Sorted by (sensor, time_ns).
    pub history: Vec<HistoryRow>,
    /// Sorted by (sensor, range_min_m, azimuth_min_deg).
    pub cells: Vec<ResidualCell>,
}

/// Output choices.
#[derive(Debug, Clone, PartialEq)]
pub struct ReportOptions {
    /// A correctable sensor's corrections are recommended only when its
    /// bias-control weight is at least this.
    pub min_weight: f64,
}

impl Default for ReportOptions {
    fn default() -> Self {
        ReportOptions {
            min_weight: corrections::DEFAULT_MIN_WEIGHT,
        }
    }
}

/// Loads a run folder. `sensors` are the store's sensor descriptions (for
/// names, kinds and sites); sensors missing there are reported without
/// site. When run.json says `"bias_control": false` the bias files may be
/// absent; otherwise each missing file is an error naming it.
pub fn build_report(run_dir: &Path, sensors: &[crate::model::Sensor]) -> Result<RunData, ReportError> {
    let run = run::read_run_json(run_dir)?;
    let bias_path = run_dir.join("bias.json");
    let optional = run.bias_control == Some(false);
    let absent = |p: &Path| optional && !p.exists();
    let bias = if absent(&bias_path) {
        None
    } else {
        Some(run::read_bias_json(run_dir)?)
    };
    let report = build::assemble(&run, bias.as_ref(), &bias_path.display().to_string(), sensors)?;
    let known = |id: &str| report.sensor(id).is_some();
    let hist_path = run_dir.join("bias_history.parquet");
    let history = if absent(&hist_path) {
        Vec::new()
    } else {
        run::read_history(&hist_path, &known)?
    };
    let cells_path = run_dir.join("residual_cells.parquet");
    let cells = if absent(&cells_path) {
        Vec::new()
    } else {
        run::read_cells(&cells_path, &known)?
    };
    Ok(RunData {
        report,
        history,
        cells,
    })
}

/// Writes report.json, report.html, report.md, corrections.json and
/// corrections.csv into `out_dir` (created if missing), each atomically.
/// Everything is rendered before the first file is written, so a render
/// error leaves no partial set behind.
pub fn write_reports(data: &RunData, out_dir: &Path, opts: &ReportOptions) -> Result<(), ReportError> {
    if !(opts.min_weight.is_finite() && opts.min_weight >= 0.0) {
        return Err(ReportError::invalid(
            "options",
            format!("min_weight {} is not a finite number >= 0", opts.min_weight),
        ));
    }
    let json = data.report.to_json_bytes()?;
    let corr = corrections::corrections(&data.report, opts.min_weight);
    let corr_json = corrections::to_json_bytes(&corr)?;
    let corr_csv = corrections::to_csv(&corr);
    let html = html::render(data, &corr)?;
    let md = markdown::render(&data.report, &corr);
    std::fs::create_dir_all(out_dir).map_err(|e| ReportError::io(out_dir, e))?;
    let files: [(&str, &[u8]); 5] = [
        ("report.json", &json),
        ("report.html", html.as_bytes()),
        ("report.md", md.as_bytes()),
        ("corrections.json", &corr_json),
        ("corrections.csv", corr_csv.as_bytes()),
    ];
    for (name, bytes) in files {
        let p = out_dir.join(name);
        crate::util::write_atomic(&p, bytes).map_err(|e| ReportError::io(&p, e))?;
    }
    Ok(())
}
