//! `registration.json` in the run folder: the whole-night registration's
//! result. Owns the format for both its writer (the replay) and its readers
//! (report, experiment); see docs/run-format.md.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::model::BiasValues;

pub const REGISTRATION_FORMAT: &str = "radalign.registration/1";
pub use crate::run_folder::REGISTRATION_FILE;

/// One sensor's whole-night estimate (CONTRACT section 2 signs; the state
/// at the end of the recording where a step was found).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SensorRegistration {
    pub id: String,
    #[serde(flatten)]
    pub values: BiasValues,
    /// Mode C height error of the targets the sensor sees (barometric minus
    /// true, m): a nuisance, never applied; null where not estimated.
    pub height_offset_m: Option<f64>,
    pub height_offset_sigma_m: Option<f64>,
    /// The group of the time-offset gauge (the bias control's groups).
    pub group: Option<String>,
    /// Range offset, gain and azimuth bias all determined.
    pub correctable: bool,
    /// Plots in segments that entered the estimate.
    pub plots: u64,
    /// Why an estimate is null, if one is.
    pub reason: Option<String>,
}

/// A bias that changed within the recording.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BiasStepOut {
    pub sensor: String,
    /// `range_offset_m`, `range_gain_ppm`, `azimuth_bias_deg` or
    /// `time_offset_ms`.
    pub parameter: String,
    /// Start of the time bin from which the new value holds.
    pub time_ns: i64,
    pub time: String,
    pub before: f64,
    pub before_sigma: f64,
    pub after: f64,
    pub after_sigma: f64,
    /// The sensor's own change, relative to the other sensors (for a
    /// clock: its jump; `after - before` is that jump's share in the
    /// zero-sum gauge).
    pub change: f64,
    pub change_sigma: f64,
    /// Size over its standard error.
    pub significance: f64,
}

/// Segment bookkeeping, for the report's diagnostics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SegmentsOut {
    pub used: u64,
    pub single_sensor: u64,
    pub misfit: u64,
    pub degenerate: u64,
    pub rejected_plots: u64,
    pub maneuvering_plots: u64,
    /// Plots above the elevation limit (left out).
    #[serde(default)]
    pub high_elevation_plots: u64,
    /// Plots of tracks holding a group of aircraft (left out).
    #[serde(default)]
    pub group_plots: u64,
}

/// registration.json as a whole.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RegistrationJson {
    pub format: String,
    pub method: String,
    /// How the relative clock offsets are fixed.
    pub time_gauge: String,
    pub time_reference: Option<String>,
    pub sensors: Vec<SensorRegistration>,
    pub steps: Vec<BiasStepOut>,
    /// Residual chi-square per degree of freedom at the solution (the
    /// model-based standard errors are inflated by its square root where
    /// above 1).
    pub chi2_per_dof: f64,
    pub degrees_of_freedom: f64,
    /// Time bins (the blocks of the robust standard errors).
    pub bins: u64,
    pub bin_s: f64,
    /// Standard deviation (m) of the regional Mode C height field about
    /// the sensors' height nuisances whose effect is in the standard errors
    /// (estimated, or the configured value), and its correlation length.
    pub height_field_sigma_m: f64,
    pub height_field_length_km: f64,
    pub segments: SegmentsOut,
}

#[derive(Debug, thiserror::Error)]
pub enum RegistrationFileError {
    #[error("{path}: {reason}")]
    Io { path: String, reason: String },
}

impl RegistrationJson {
    /// Written atomically into the run folder.
    pub fn write(&self, run_dir: &Path) -> Result<(), RegistrationFileError> {
        let path = run_dir.join(REGISTRATION_FILE);
        let err = |e: &dyn std::fmt::Display| RegistrationFileError::Io {
            path: path.display().to_string(),
            reason: e.to_string(),
        };
        let mut bytes = serde_json::to_vec_pretty(self).map_err(|e| err(&e))?;
        bytes.push(b'\n');
        crate::util::write_atomic(&path, &bytes).map_err(|e| err(&e))
    }

    /// The run folder's registration.json, `None` where the run has none
    /// (bias control off, or registration disabled).
    pub fn read(run_dir: &Path) -> Result<Option<Self>, RegistrationFileError> {
        let path = run_dir.join(REGISTRATION_FILE);
        let err = |e: &dyn std::fmt::Display| RegistrationFileError::Io {
            path: path.display().to_string(),
            reason: e.to_string(),
        };
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(err(&e)),
        };
        let j: RegistrationJson = serde_json::from_str(&text).map_err(|e| err(&e))?;
        if j.format != REGISTRATION_FORMAT {
            return Err(err(&format!(
                "format is {:?}, expected {REGISTRATION_FORMAT:?}",
                j.format
            )));
        }
        Ok(Some(j))
    }
}
