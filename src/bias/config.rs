//! `BiasConfig`: every constant of the bias control with its documented
//! default and range checks, the rules each stage of the control derives
//! from it, and the control's error type. Pure data; no estimation here.

use serde::{Deserialize, Serialize};

use super::collect::CollectRules;
use super::graph::{self, SplitRules};
use super::spatial::FitRules;

/// Largest network whose clock standard errors get the spatial estimates'
/// uncertainty propagated (4 re-solves per sensor at the end of a replay).
pub(super) const MAX_PROPAGATED_SENSORS: usize = 64;

/// Every constant of the bias control. Defaults in `Default`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct BiasConfig {
    /// Memory of the per (track, sensor) deviation filters, s (default 30:
    /// a few scans of every sensor, short enough that the track has not
    /// turned much).
    pub tau_track_s: f64,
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
    /// Feedback gain beta per update, 0 < beta < 1 (default 0.5).
    pub beta: f64,
    /// Plot time between estimate updates, s (default 5).
    pub update_interval_s: f64,
    /// Plot time between rows of bias_history.parquet, s (default 5: a row
    /// per sensor at every estimate update).
    pub history_interval_s: f64,
    /// Range bin of the coverage cells, m (default 20000).
    pub range_bin_m: f64,
    /// Azimuth bin of the coverage cells, deg (default 15).
    pub azimuth_bin_deg: f64,
    /// Height band of the coverage cells, m above the site (default 3000).
    pub height_bin_m: f64,
    /// Another sensor's state on a track older than this is not used as a
    /// reference, s (default 30).
    pub max_state_age_s: f64,
    /// Minimum decayed sample count of a partner state (default 1.5).
    pub min_state_count: f64,
    /// Slower targets give no time statistics, m/s (default 30).
    pub min_speed_mps: f64,
    /// Minimum sin^2 of the angle between track velocity and line of sight
    /// for a time sample; the weight is multiplied by it (radial legs
    /// confuse a clock error with a range offset). Default 0.05.
    pub min_geometry: f64,
    /// Leave manoeuvring observations out of the spatial statistics too
    /// (default true; they are always out of the time statistics).
    pub spatial_skip_maneuvering: bool,
    /// Use tentative tracks' observations (default false).
    pub use_tentative: bool,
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
    /// Minimum number of coverage cells for a spatial fit (default 3).
    pub min_cells: usize,
    /// Cells with fewer decayed samples are left out of the fit (default 3).
    pub min_cell_count: f64,
    /// Minimum range span of the cells to estimate a gain, m (default
    /// 40000).
    pub min_range_span_m: f64,
    /// Measurement noise multiplier for sensors below `min_weight` (>= 1,
    /// default 2).
    pub noise_inflation: f64,
    /// Clamps of the applied estimates.
    pub max_range_offset_m: f64,
    pub max_range_gain_ppm: f64,
    pub max_azimuth_bias_deg: f64,
    pub max_time_offset_ms: f64,
    pub max_height_offset_m: f64,
    /// Estimate a Mode C height error per sensor as a nuisance parameter of
    /// the radial fit (default true). The error of a barometric height
    /// moves a plot radially by about `tan(elevation) dh`, which a range
    /// offset and gain alone would absorb as bias (DESIGN-NOTES); it is
    /// never applied to the plots.
    pub estimate_height: bool,
    /// The height nuisance is left out of a sensor's fit when it would
    /// multiply the range offset's standard error by more than this
    /// (default 2, a variance inflation of 4).
    pub max_height_inflation: f64,
    /// A pair enters the overlap graph with at least this many common
    /// tracks (default 3) ...
    pub min_common_tracks: u64,
    /// ... and this much decayed weight, s^-2 (default 1).
    pub min_pair_weight: f64,
    /// A sensor or cluster whose pair weights to the rest of its group sum
    /// to less than this fraction of the group's median sensor strength
    /// (sum of a sensor's pair weights) is loosely coupled and split off by
    /// weak links: its clock would be known more than 1/sqrt(0.1) = 3.2
    /// times worse than a typical sensor's (default 0.1).
    pub weak_link_ratio: f64,
    /// The Fiedler sweep cut is searched only in groups whose algebraic
    /// connectivity is below this fraction of the median sensor strength;
    /// 2 * weak_link_ratio misses no weak cut (default 0.2).
    pub min_relative_connectivity: f64,
    /// Groups larger than this are solved through a grounded Cholesky
    /// instead of a dense eigen-decomposition (default 160).
    pub dense_solver_max: usize,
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

impl Default for BiasConfig {
    fn default() -> Self {
        BiasConfig {
            tau_track_s: 30.0,
            tau_s: 300.0,
            tau_final_s: 3600.0,
            step_detection_sigmas: 4.0,
            beta: 0.5,
            update_interval_s: 5.0,
            history_interval_s: 5.0,
            range_bin_m: 20_000.0,
            azimuth_bin_deg: 15.0,
            height_bin_m: 3000.0,
            max_state_age_s: 30.0,
            min_state_count: 1.5,
            min_speed_mps: 30.0,
            min_geometry: 0.05,
            spatial_skip_maneuvering: true,
            use_tentative: false,
            min_weight: 100.0,
            max_correction_sigma_range_m: 100.0,
            max_correction_sigma_gain_ppm: 1000.0,
            max_correction_sigma_azimuth_deg: 0.1,
            min_cells: 3,
            min_cell_count: 3.0,
            min_range_span_m: 40_000.0,
            noise_inflation: 2.0,
            max_range_offset_m: 3000.0,
            max_range_gain_ppm: 5000.0,
            max_azimuth_bias_deg: 3.0,
            max_time_offset_ms: 10_000.0,
            max_height_offset_m: 1000.0,
            estimate_height: true,
            max_height_inflation: 2.0,
            min_common_tracks: 3,
            min_pair_weight: 1.0,
            weak_link_ratio: 0.1,
            min_relative_connectivity: 0.2,
            dense_solver_max: graph::DENSE_EIGEN_MAX,
            finish_iterations: 300,
            track_correction_gain: 0.0,
            track_correction_min_count: 3.0,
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
        self.tau_s * (1.0 / q).ln() + 3.0 * self.update_interval_s / self.beta
    }

    pub fn validate(&self) -> Result<(), BiasError> {
        let pos = [
            ("tau_track_s", self.tau_track_s),
            ("tau_s", self.tau_s),
            ("tau_final_s", self.tau_final_s),
            ("step_detection_sigmas", self.step_detection_sigmas),
            ("update_interval_s", self.update_interval_s),
            ("history_interval_s", self.history_interval_s),
            ("range_bin_m", self.range_bin_m),
            ("azimuth_bin_deg", self.azimuth_bin_deg),
            ("height_bin_m", self.height_bin_m),
            ("max_state_age_s", self.max_state_age_s),
            ("max_range_offset_m", self.max_range_offset_m),
            ("max_range_gain_ppm", self.max_range_gain_ppm),
            ("max_azimuth_bias_deg", self.max_azimuth_bias_deg),
            ("max_time_offset_ms", self.max_time_offset_ms),
            ("max_height_offset_m", self.max_height_offset_m),
            ("max_height_inflation", self.max_height_inflation),
            (
                "max_correction_sigma_range_m",
                self.max_correction_sigma_range_m,
            ),
            (
                "max_correction_sigma_gain_ppm",
                self.max_correction_sigma_gain_ppm,
            ),
            (
                "max_correction_sigma_azimuth_deg",
                self.max_correction_sigma_azimuth_deg,
            ),
            ("weak_link_ratio", self.weak_link_ratio),
            ("min_relative_connectivity", self.min_relative_connectivity),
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
            ("min_state_count", self.min_state_count),
            ("min_speed_mps", self.min_speed_mps),
            ("min_geometry", self.min_geometry),
            ("min_weight", self.min_weight),
            ("min_cell_count", self.min_cell_count),
            ("min_range_span_m", self.min_range_span_m),
            ("min_pair_weight", self.min_pair_weight),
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
        if !(self.beta > 0.0 && self.beta < 1.0) {
            return Err(BiasError::BadConfig {
                field: "beta",
                value: self.beta.to_string(),
                rule: "in (0, 1)",
            });
        }
        if !(0.0..=1.0).contains(&self.track_correction_gain) {
            return Err(BiasError::BadConfig {
                field: "track_correction_gain",
                value: self.track_correction_gain.to_string(),
                rule: "in [0, 1]",
            });
        }
        if !(self.track_correction_min_count >= 0.0 && self.track_correction_min_count.is_finite())
        {
            return Err(BiasError::BadConfig {
                field: "track_correction_min_count",
                value: self.track_correction_min_count.to_string(),
                rule: "finite and >= 0",
            });
        }
        if !(self.noise_inflation >= 1.0 && self.noise_inflation.is_finite()) {
            return Err(BiasError::BadConfig {
                field: "noise_inflation",
                value: self.noise_inflation.to_string(),
                rule: ">= 1",
            });
        }
        if self.azimuth_bin_deg > 360.0 {
            return Err(BiasError::BadConfig {
                field: "azimuth_bin_deg",
                value: self.azimuth_bin_deg.to_string(),
                rule: "<= 360",
            });
        }
        Ok(())
    }

    pub(super) fn collect_rules(&self) -> CollectRules {
        CollectRules {
            tau_track_s: self.tau_track_s,
            tau_s: self.tau_s,
            tau_long_s: self.tau_final_s,
            range_bin_m: self.range_bin_m,
            azimuth_bin_deg: self.azimuth_bin_deg,
            height_bin_m: self.height_bin_m,
            max_state_age_s: self.max_state_age_s,
            min_state_count: self.min_state_count,
            min_speed_mps: self.min_speed_mps,
            min_geometry: self.min_geometry,
            spatial_skip_maneuvering: self.spatial_skip_maneuvering,
            use_tentative: self.use_tentative,
        }
    }

    pub(crate) fn fit_rules(&self, tau_s: f64) -> FitRules {
        FitRules {
            tau_s,
            min_cells: self.min_cells,
            min_cell_count: self.min_cell_count,
            min_range_span_m: self.min_range_span_m,
            estimate_height: self.estimate_height,
            max_height_inflation: self.max_height_inflation,
        }
    }

    pub(super) fn split_rules(&self) -> SplitRules {
        SplitRules {
            weak_link_ratio: self.weak_link_ratio,
            min_relative_connectivity: self.min_relative_connectivity,
        }
    }
}
