//! The whole-night registration's settings (`registration` in the replay's
//! `--config FILE`). Owns their defaults and validation only.

use serde::{Deserialize, Serialize};

/// Settings of the batch registration; every field optional in the config
/// file, unknown fields refused.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct RegistrationConfig {
    /// Run the whole-night registration beside the bias control.
    pub enabled: bool,
    /// Longest track segment (s) one quadratic trajectory describes.
    pub segment_max_s: f64,
    /// A gap in a track's plots longer than this (s) starts a new segment.
    pub segment_max_gap_s: f64,
    /// Plots seen above this elevation (deg; from the plot's height over the
    /// site and its slant range) are left out: near the sensor a plot's
    /// slant range is dominated by its height, whose errors (Mode C
    /// quantisation and pressure field, or a track height for a primary
    /// plot) then leak into range offset, gain and the height nuisance of
    /// every sensor alike.
    pub max_elevation_deg: f64,
    /// A sensor takes part in a segment with at least this many plots.
    pub min_plots_per_sensor: u32,
    /// Huber threshold of the robust trajectory fit (Mahalanobis distance).
    /// The weights are taken at the corrections in force, so a residual
    /// holds the online control's remaining error as well as noise: a low
    /// threshold down-weights the plots of the sensors it has wrong most
    /// and shrinks their estimate (a good 2-D plot lies beyond 2.5 in 4.4 %
    /// of cases, beyond 4 in 0.03 %).
    pub huber_k: f64,
    /// Plots farther than this (Mahalanobis) from the robust fit get no
    /// weight (misassociations).
    pub reject_sigmas: f64,
    /// A segment whose robust fit leaves a chi-square per degree of freedom
    /// above this is dropped (a manoeuvre the quadratic cannot follow).
    pub max_segment_chi2: f64,
    /// Width (s) of the time bins the reduced systems are kept in: the
    /// resolution of bias-step times, and the blocks of the robust
    /// (sandwich) standard errors.
    pub bin_s: f64,
    /// Noise of a Mode C height about the sensor's height nuisance (m):
    /// 25 ft quantisation and the local pressure field's variation.
    pub mode_c_sigma_m: f64,
    /// Variation (m) of a height-less plot's true height about the height
    /// the tracker used plus the segment's height offset.
    pub height_variation_sigma_m: f64,
    /// Prior sigma (m) of a segment's height offset when the tracker's
    /// height comes from Mode C (of other sensors' plots): the track's
    /// height filter about the Mode C, whose barometric error is carried by
    /// the Mode C sensors' height nuisance.
    pub height_track_sigma_m: f64,
    /// Prior sigma (m) of a segment's height offset when the tracker used
    /// its default cruise height.
    pub height_default_sigma_m: f64,
    /// Estimate a Mode C height error per sensor (nuisance, never applied).
    pub estimate_height: bool,
    /// A sensor's height nuisance is tied to the free sensors' mean (with
    /// the height field's sigma) where, left free, it multiplies the range
    /// offset's standard error by more than this.
    pub max_height_inflation: f64,
    /// Standard deviation (m) of the Mode C height error's regional field
    /// about each sensor's height nuisance, whose effect on the biases is
    /// added to their standard errors (a consider covariance: the field is
    /// not estimated, its uncertainty is carried), and the spread with
    /// which a loosely held height nuisance is tied to the others. `null`:
    /// estimated from the spread of the sensors' freely fitted height
    /// nuisances, the field as the sensors see it at their coverage's scale.
    pub height_field_sigma_m: Option<f64>,
    /// Correlation length (km) of that field (Gaussian covariance).
    pub height_field_length_km: f64,
    /// Side (km) of the plane cells the field's sensitivities are summed
    /// in; well below the correlation length.
    pub height_field_cell_km: f64,
    /// A bias step of a sensor is found when the joint change of its biases
    /// at one time exceeds this significance (square root of its
    /// chi-square); its parameters are those whose own change exceeds half
    /// of it in standard errors and the practical minimum.
    pub step_sigmas: f64,
    /// Data needed on each side of a step (s).
    pub step_min_side_s: f64,
    /// Practical minimum step sizes (m, ppm, deg, ms).
    pub step_min_range_m: f64,
    pub step_min_gain_ppm: f64,
    pub step_min_azimuth_deg: f64,
    pub step_min_time_ms: f64,
    /// Estimates with standard errors above these are reported as `null`
    /// (m, ppm, deg, ms).
    pub max_sigma_range_m: f64,
    pub max_sigma_gain_ppm: f64,
    pub max_sigma_azimuth_deg: f64,
    pub max_sigma_time_ms: f64,
}

impl Default for RegistrationConfig {
    fn default() -> Self {
        RegistrationConfig {
            enabled: true,
            segment_max_s: 120.0,
            segment_max_gap_s: 30.0,
            max_elevation_deg: 30.0,
            min_plots_per_sensor: 3,
            huber_k: 4.0,
            reject_sigmas: 6.0,
            max_segment_chi2: 6.0,
            bin_s: 60.0,
            mode_c_sigma_m: 15.0,
            height_variation_sigma_m: 60.0,
            height_track_sigma_m: 100.0,
            height_default_sigma_m: 3000.0,
            estimate_height: true,
            max_height_inflation: 2.0,
            height_field_sigma_m: None,
            height_field_length_km: 200.0,
            height_field_cell_km: 50.0,
            step_sigmas: 8.0,
            step_min_side_s: 600.0,
            step_min_range_m: 15.0,
            step_min_gain_ppm: 50.0,
            step_min_azimuth_deg: 0.01,
            step_min_time_ms: 25.0,
            max_sigma_range_m: 100.0,
            max_sigma_gain_ppm: 1000.0,
            max_sigma_azimuth_deg: 0.1,
            max_sigma_time_ms: 1000.0,
        }
    }
}

impl RegistrationConfig {
    /// Refuses values out of range, naming the field.
    pub fn validate(&self) -> Result<(), String> {
        let pos = [
            ("segment_max_s", self.segment_max_s),
            ("segment_max_gap_s", self.segment_max_gap_s),
            ("huber_k", self.huber_k),
            ("reject_sigmas", self.reject_sigmas),
            ("max_segment_chi2", self.max_segment_chi2),
            ("bin_s", self.bin_s),
            ("mode_c_sigma_m", self.mode_c_sigma_m),
            ("height_variation_sigma_m", self.height_variation_sigma_m),
            ("height_track_sigma_m", self.height_track_sigma_m),
            ("height_default_sigma_m", self.height_default_sigma_m),
            ("max_height_inflation", self.max_height_inflation),
            ("height_field_length_km", self.height_field_length_km),
            ("max_elevation_deg", self.max_elevation_deg),
            ("height_field_cell_km", self.height_field_cell_km),
            ("step_sigmas", self.step_sigmas),
            ("step_min_side_s", self.step_min_side_s),
            ("step_min_range_m", self.step_min_range_m),
            ("step_min_gain_ppm", self.step_min_gain_ppm),
            ("step_min_azimuth_deg", self.step_min_azimuth_deg),
            ("step_min_time_ms", self.step_min_time_ms),
            ("max_sigma_range_m", self.max_sigma_range_m),
            ("max_sigma_gain_ppm", self.max_sigma_gain_ppm),
            ("max_sigma_azimuth_deg", self.max_sigma_azimuth_deg),
            ("max_sigma_time_ms", self.max_sigma_time_ms),
        ];
        for (name, v) in pos {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!(
                    "registration config: {name} is {v}, must be finite and > 0"
                ));
            }
        }
        if let Some(v) = self.height_field_sigma_m {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!(
                    "registration config: height_field_sigma_m is {v}, must be finite and >= 0"
                ));
            }
        }
        if self.min_plots_per_sensor < 2 {
            return Err(format!(
                "registration config: min_plots_per_sensor is {}, must be >= 2",
                self.min_plots_per_sensor
            ));
        }
        if self.reject_sigmas < self.huber_k {
            return Err(format!(
                "registration config: reject_sigmas is {}, must be >= huber_k ({})",
                self.reject_sigmas, self.huber_k
            ));
        }
        Ok(())
    }
}
