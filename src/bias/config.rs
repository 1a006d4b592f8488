//! `BiasConfig`: every constant of the bias control in documented sections
//! with their defaults and range checks, and the control's error type. The
//! sections a single stage reads (`CollectRules`, `FitRules`, `SplitRules`)
//! are declared beside that stage's code and gathered here. Pure data; no
//! estimation here.

use serde::{Deserialize, Serialize};

use super::collect::CollectRules;
use super::graph::{self, SplitRules};
use super::spatial::FitRules;

/// Largest network whose clock standard errors get the spatial estimates'
/// uncertainty propagated (4 re-solves per sensor at the end of a replay).
pub(super) const MAX_PROPAGATED_SENSORS: usize = 64;

/// Every constant of the bias control, in sections by the stage that reads
/// them. The sections are flattened: a config file's `bias` object names
/// the fields directly (`{"tau_s": 600, "beta": 0.3}`), so the section
/// names are Rust's only. Unknown fields are refused by the config file's
/// reader (`pipeline::ReplayConfig`), since serde cannot combine flattening
/// with `deny_unknown_fields`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default)]
#[schemars(deny_unknown_fields)]
pub struct BiasConfig {
    /// Memories of the statistics.
    #[serde(flatten)]
    pub memory: MemoryConfig,
    /// Which observations are collected, and the coverage cells.
    #[serde(flatten)]
    pub collect: CollectRules,
    /// The per-sensor spatial fit.
    #[serde(flatten)]
    pub fit: FitRules,
    /// The sensor overlap graph of the clock solver.
    #[serde(flatten)]
    pub graph: GraphConfig,
    /// When a sensor's plots are corrected.
    #[serde(flatten)]
    pub correction: CorrectionConfig,
    /// Clamps of the applied estimates.
    #[serde(flatten)]
    pub limits: LimitsConfig,
    /// The feedback loop's pace and gains.
    #[serde(flatten)]
    pub feedback: FeedbackConfig,
}

/// Memories of the per-sensor cell and per-pair statistics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default)]
pub struct MemoryConfig {
    /// Memory of the per-sensor cell and per-pair statistics, s (default
    /// 300). Sets both the noise of the estimates and the settling time.
    pub tau_s: f64,
    /// Memory of the statistics behind the final estimates in bias.json, s
    /// (default 3600): longer than `tau_s` so the report averages more of
    /// the recording than the loop does ...
    pub tau_final_s: f64,
    /// ... unless the long- and short-memory estimates of any sensor differ
    /// by more than this many combined standard errors (a bias changed
    /// during the recording): then the short memory's (default 4).
    pub step_detection_sigmas: f64,
}

impl Default for MemoryConfig {
    fn default() -> Self {
        MemoryConfig {
            tau_s: 300.0,
            tau_final_s: 3600.0,
            step_detection_sigmas: 4.0,
        }
    }
}

/// The overlap graph: which pairs enter it, how it is split into loosely
/// coupled groups, and how a group is solved.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default)]
pub struct GraphConfig {
    /// A pair enters the overlap graph with at least this many common
    /// tracks (default 3) ...
    pub min_common_tracks: u64,
    /// ... and this much decayed weight, s^-2 (default 1).
    pub min_pair_weight: f64,
    /// Weak-link detection (defaults 0.1 and 0.2).
    #[serde(flatten)]
    pub split: SplitRules,
    /// Groups larger than this are solved through a grounded Cholesky
    /// instead of a dense eigen-decomposition (default 160).
    pub dense_solver_max: usize,
}

impl Default for GraphConfig {
    fn default() -> Self {
        GraphConfig {
            min_common_tracks: 3,
            min_pair_weight: 1.0,
            split: SplitRules::default(),
            dense_solver_max: graph::DENSE_EIGEN_MAX,
        }
    }
}

/// When a sensor's plots get its corrections.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default)]
pub struct CorrectionConfig {
    /// A sensor whose decayed spatial sample count is below this gets no
    /// correction and inflated noise, and null estimates (default 100).
    pub min_weight: f64,
    /// ... and, to be corrected, its range offset, gain (where estimated)
    /// and azimuth estimates must be known at least this well (1 sigma):
    /// a correction with a standard error of kilometres (a few hundred
    /// samples on a short stretch of track in the first seconds of a large
    /// network) would do more harm than the bias. Defaults 100 m, 1000 ppm,
    /// 0.1 deg: a third of the largest biases the tool is specified for,
    /// loose enough that the first minutes are corrected as soon as the
    /// estimates mean anything (tighter gates cost the 20 min experiment
    /// 76 m instead of 67 m RMSE while the biases stay uncorrected).
    pub max_correction_sigma_range_m: f64,
    pub max_correction_sigma_gain_ppm: f64,
    pub max_correction_sigma_azimuth_deg: f64,
    /// Measurement noise multiplier for sensors below `min_weight` (>= 1,
    /// default 2).
    pub noise_inflation: f64,
}

impl Default for CorrectionConfig {
    fn default() -> Self {
        CorrectionConfig {
            min_weight: 100.0,
            max_correction_sigma_range_m: 100.0,
            max_correction_sigma_gain_ppm: 1000.0,
            max_correction_sigma_azimuth_deg: 0.1,
            noise_inflation: 2.0,
        }
    }
}

/// Clamps of the applied estimates.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default)]
pub struct LimitsConfig {
    /// Largest range offset applied, m (default 3000).
    pub max_range_offset_m: f64,
    /// Largest range gain applied, ppm (default 5000).
    pub max_range_gain_ppm: f64,
    /// Largest azimuth bias applied, deg (default 3).
    pub max_azimuth_bias_deg: f64,
    /// Largest clock offset applied, ms (default 10000).
    pub max_time_offset_ms: f64,
    /// Largest Mode C height nuisance estimated, m (default 1000).
    pub max_height_offset_m: f64,
}

impl Default for LimitsConfig {
    fn default() -> Self {
        LimitsConfig {
            max_range_offset_m: 3000.0,
            max_range_gain_ppm: 5000.0,
            max_azimuth_bias_deg: 3.0,
            max_time_offset_ms: 10_000.0,
            max_height_offset_m: 1000.0,
        }
    }
}

/// The feedback loop: how often and how strongly the estimates move.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default)]
pub struct FeedbackConfig {
    /// Feedback gain beta per update, 0 < beta < 1 (default 0.5).
    pub beta: f64,
    /// Plot time between estimate updates, s (default 5).
    pub update_interval_s: f64,
    /// Plot time between rows of bias_history.parquet, s (default 5: a row
    /// per sensor at every estimate update).
    pub history_interval_s: f64,
    /// Gain (0..=1) of the track-and-sensor specific corrections fed to the
    /// tracker: that fraction of a plot's low-passed deviation from the
    /// mean of all sensors on its track is subtracted in the filter update
    /// (default 0: off). They never enter the statistics, so they cannot
    /// destabilise the loop; but on the experiment scenario they cost
    /// tracking accuracy (20 min: position RMSE 79.7 m with gain 1 against
    /// 71.3 m without; bias-free 55.9 against 54.8 m): the residual of a
    /// 30 s track filter is mostly plot noise, which they add back.
    pub track_correction_gain: f64,
    /// A track-specific correction needs this decayed sample count of the
    /// residual filter (default 3).
    pub track_correction_min_count: f64,
    /// Iterations of the estimate update on the final statistics at the
    /// end of the replay (default 300).
    pub finish_iterations: usize,
}

impl Default for FeedbackConfig {
    fn default() -> Self {
        FeedbackConfig {
            beta: 0.5,
            update_interval_s: 5.0,
            history_interval_s: 5.0,
            track_correction_gain: 0.0,
            track_correction_min_count: 3.0,
            finish_iterations: 300,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum BiasError {
    #[error("bias config: {field} is {value}, must be {rule}")]
    BadConfig {
        field: &'static str,
        value: String,
        rule: &'static str,
    },
    #[error("time reference {0:?} is not a known sensor id")]
    UnknownReference(String),
    #[error("more than 65536 sensors ({0})")]
    TooManySensors(usize),
    #[error(transparent)]
    File(#[from] crate::run_folder::FileError),
    #[error("bias prior has {found} sensors, the store {expected}")]
    PriorSize { found: usize, expected: usize },
}

impl BiasConfig {
    /// Time for the estimates to follow a step to within a fraction `q` of
    /// it (statistics forgetting the old value; the iteration itself is
    /// fast against `tau_s`).
    pub fn settling_time_s(&self, q: f64) -> f64 {
        self.memory.tau_s * (1.0 / q).ln()
            + 3.0 * self.feedback.update_interval_s / self.feedback.beta
    }

    pub fn validate(&self) -> Result<(), BiasError> {
        let pos = [
            ("tau_track_s", self.collect.tau_track_s),
            ("tau_s", self.memory.tau_s),
            ("tau_final_s", self.memory.tau_final_s),
            ("step_detection_sigmas", self.memory.step_detection_sigmas),
            ("update_interval_s", self.feedback.update_interval_s),
            ("history_interval_s", self.feedback.history_interval_s),
            ("range_bin_m", self.collect.range_bin_m),
            ("azimuth_bin_deg", self.collect.azimuth_bin_deg),
            ("height_bin_m", self.collect.height_bin_m),
            ("max_state_age_s", self.collect.max_state_age_s),
            ("max_range_offset_m", self.limits.max_range_offset_m),
            ("max_range_gain_ppm", self.limits.max_range_gain_ppm),
            ("max_azimuth_bias_deg", self.limits.max_azimuth_bias_deg),
            ("max_time_offset_ms", self.limits.max_time_offset_ms),
            ("max_height_offset_m", self.limits.max_height_offset_m),
            ("max_height_inflation", self.fit.max_height_inflation),
            (
                "max_correction_sigma_range_m",
                self.correction.max_correction_sigma_range_m,
            ),
            (
                "max_correction_sigma_gain_ppm",
                self.correction.max_correction_sigma_gain_ppm,
            ),
            (
                "max_correction_sigma_azimuth_deg",
                self.correction.max_correction_sigma_azimuth_deg,
            ),
            ("weak_link_ratio", self.graph.split.weak_link_ratio),
            (
                "min_relative_connectivity",
                self.graph.split.min_relative_connectivity,
            ),
        ];
        for (field, v) in pos {
            if !(v > 0.0 && v.is_finite()) {
                return Err(BiasError::BadConfig {
                    field,
                    value: v.to_string(),
                    rule: "finite and > 0",
                });
            }
        }
        let nonneg = [
            ("min_state_count", self.collect.min_state_count),
            ("min_speed_mps", self.collect.min_speed_mps),
            ("min_geometry", self.collect.min_geometry),
            ("min_weight", self.correction.min_weight),
            ("min_cell_count", self.fit.min_cell_count),
            ("min_range_span_m", self.fit.min_range_span_m),
            ("min_pair_weight", self.graph.min_pair_weight),
        ];
        for (field, v) in nonneg {
            if !(v >= 0.0 && v.is_finite()) {
                return Err(BiasError::BadConfig {
                    field,
                    value: v.to_string(),
                    rule: "finite and >= 0",
                });
            }
        }
        if !(self.feedback.beta > 0.0 && self.feedback.beta < 1.0) {
            return Err(BiasError::BadConfig {
                field: "beta",
                value: self.feedback.beta.to_string(),
                rule: "in (0, 1)",
            });
        }
        if !(0.0..=1.0).contains(&self.feedback.track_correction_gain) {
            return Err(BiasError::BadConfig {
                field: "track_correction_gain",
                value: self.feedback.track_correction_gain.to_string(),
                rule: "in [0, 1]",
            });
        }
        if !(self.feedback.track_correction_min_count >= 0.0
            && self.feedback.track_correction_min_count.is_finite())
        {
            return Err(BiasError::BadConfig {
                field: "track_correction_min_count",
                value: self.feedback.track_correction_min_count.to_string(),
                rule: "finite and >= 0",
            });
        }
        if !(self.correction.noise_inflation >= 1.0 && self.correction.noise_inflation.is_finite())
        {
            return Err(BiasError::BadConfig {
                field: "noise_inflation",
                value: self.correction.noise_inflation.to_string(),
                rule: ">= 1",
            });
        }
        if self.collect.azimuth_bin_deg > 360.0 {
            return Err(BiasError::BadConfig {
                field: "azimuth_bin_deg",
                value: self.collect.azimuth_bin_deg.to_string(),
                rule: "<= 360",
            });
        }
        Ok(())
    }
}
