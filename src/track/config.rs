//! Tracker configuration (`TrackerConfig`): every tunable of the replay with
//! its documented default. Pure data; serde with defaults so a config file
//! need only name what it changes. Must not hold behaviour.

use serde::{Deserialize, Serialize};

/// The tracker and replay configuration in force, in sections by job.
/// The sections are flattened: a config file's `tracker` object names the
/// fields directly (`{"confirm_m": 2, "q_cv": 1.0}`), so the section names
/// are Rust's only. Unknown fields are refused by the config file's reader
/// (`pipeline::ReplayConfig`), since serde cannot combine flattening with
/// `deny_unknown_fields`. Each field's doc comment states its default.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default)]
#[schemars(deny_unknown_fields)]
pub struct TrackerConfig {
    /// Gating and association: the gates, code evidence, the identity hold-back and the spatial index.
    #[serde(flatten)]
    pub gate: GateConfig,
    /// Initiation, confirmation, deletion and merging of tracks.
    #[serde(flatten)]
    pub lifecycle: LifecycleConfig,
    /// The horizontal IMM filter (near-constant velocity and coordinated turn).
    #[serde(flatten)]
    pub filter: FilterConfig,
    /// The altitude filter and the height of tracks without Mode C.
    #[serde(flatten)]
    pub altitude: AltitudeConfig,
    /// Group tracking: aircraft per track from the detections per scan, and splits.
    #[serde(flatten)]
    pub group: GroupConfig,
    /// How the replay batches and reads its plots and writes its tables.
    #[serde(flatten)]
    pub stream: StreamConfig,
}

/// Gating and association: the gates, code evidence, the identity hold-back and the spatial index.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default)]
pub struct GateConfig {
    /// Chi-square gate on the 2-D (range, azimuth) innovation. Default 35:
    /// with the gates from the error model (the filter's covariance with
    /// the unknown height as a consider parameter, the plot's noise, and
    /// the systematic terms below) the normalised distances of the right
    /// plots have a far heavier tail than a chi-square at a manoeuvre's
    /// onset, and the 99.9 % point (13.82) broke tracks on the bias-free
    /// clutter preset (49 id swaps against 3; docs/experiment.md).
    pub gate_chi2: f64,
    /// The gate of a tentative track (at most `gate_chi2`). Default 13.82
    /// (2 degrees of freedom, 99.9 %): a track of a few plots has no
    /// manoeuvre to follow, and its velocity's uncertainty already makes
    /// its gate kilometres wide, so the wide bound would only feed it
    /// clutter and other aircraft's plots.
    pub gate_chi2_tentative: f64,
    /// Systematic errors the gate allows for on top of the noise for a
    /// sensor the bias control has not corrected (1-sigma range m, azimuth
    /// deg): its biases' prior spread, before the bias control has
    /// converged on it, or without bias control. Not used in the filter
    /// update. Defaults 150 m and 0.1 deg.
    pub gate_systematic_range_m: f64,
    pub gate_systematic_azimuth_deg: f64,
    /// For a corrected sensor the gate allows for this many standard errors
    /// of the correction in force instead (range offset, gain, azimuth and
    /// clock, from the bias control's estimates). Default 3.
    pub gate_correction_sigmas: f64,
    /// Acceleration spectral density (m^2/s^3) the conservative pre-gate
    /// and the spatial index allow for between updates, on top of the
    /// tracks' covariance: it bounds the coordinated-turn model's departure
    /// from a straight-line extrapolation (a 3 deg/s turn at 220 m/s is
    /// 11.5 m/s^2). Not used in the filter. Default 400.
    pub q_maneuver: f64,
    /// Association cost reduction for an equal Mode S address and for an
    /// equal Mode 3/A code (in units of the normalised distance squared).
    /// Defaults 20 and 6.
    pub mode_s_bonus: f64,
    pub mode3a_bonus: f64,
    /// A plot outside every gate that carries the identity of a confirmed
    /// track (same Mode S address; or same Mode 3/A code, neither having a
    /// conflicting Mode S) predicted within this distance (m) does not
    /// start a new track: it is that aircraft's, gated out at a
    /// manoeuvre's onset or in a near-overhead pass, and a new track would
    /// shadow the confirmed one and steal its plots. Default 2000 (a
    /// 3 deg/s turn at 250 m/s leaves the straight-line prediction by
    /// about 2 km after 17 s).
    pub identity_gate_m: f64,
    /// Spatial index cell size (m). Default 20000.
    pub grid_cell_m: f64,
}

impl Default for GateConfig {
    fn default() -> Self {
        GateConfig {
            gate_chi2: 35.0,
            gate_chi2_tentative: 13.82,
            gate_systematic_range_m: 150.0,
            gate_systematic_azimuth_deg: 0.1,
            gate_correction_sigmas: 3.0,
            q_maneuver: 400.0,
            mode_s_bonus: 20.0,
            mode3a_bonus: 6.0,
            identity_gate_m: 2000.0,
            grid_cell_m: 20_000.0,
        }
    }
}

/// Initiation, confirmation, deletion and merging of tracks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default)]
pub struct LifecycleConfig {
    /// Confirmation: `confirm_m` hits among the first `confirm_n` expected
    /// detections. Defaults 3 of 5.
    pub confirm_m: u32,
    pub confirm_n: u32,
    /// Primary-only tentative tracks (no plot with a code or Mode C: where
    /// clutter comes from) need `confirm_m_primary` of `confirm_n_primary`.
    /// Defaults 5 of 7.
    pub confirm_m_primary: u32,
    pub confirm_n_primary: u32,
    /// Faster confirmation when at least two sensors have detected a
    /// tentative track with transponder data: this many hits suffice.
    /// Default 2.
    pub confirm_m_multi_sensor: u32,
    /// The same for a primary-only tentative track seen by two or more
    /// sensors. Default 5, the single-sensor rule's count, so off: on
    /// `psr_network.json` (four overlapping psr with clutter) 3 hits
    /// confirmed 181 false tracks instead of 7 and no target sooner
    /// (`docs/heights.md`): a new track's wide velocity gate takes clutter
    /// of two sensors as readily as of one.
    pub confirm_m_primary_multi_sensor: u32,
    /// A confirmed track is deleted after this many missed expected
    /// detections in a row (summed over the sensors that should see it).
    /// Default 3.
    pub delete_misses: u32,
    /// A track not updated for this long is deleted whatever the miss
    /// count (it also bounds the spatial index search radius). Default 40 s.
    pub max_coast_s: f64,
    /// A track (or a plot starting one) whose position standard deviation
    /// exceeds this (m) is dropped: it would gate everything. Default 15000.
    pub max_position_sigma_m: f64,
    /// Targets faster than this are not expected (m/s): a tentative track
    /// estimated faster is not confirmed. Default 400.
    pub max_speed_mps: f64,
    /// Duplicate test: two confirmed tracks whose position difference has a
    /// normalised distance squared below `merge_chi2` (and whose codes do not
    /// conflict) on `merge_checks` consecutive one-second checks are merged
    /// into the older. Defaults 9.21 and 3.
    pub merge_chi2: f64,
    pub merge_checks: u32,
    /// Redundant tracks: a confirmed track is deleted once, in this many
    /// batches in a row since its last update, a plot inside its gate
    /// went to another confirmed track and none came to it (a region with
    /// more tracks than plots per scan). An update by any sensor resets
    /// the count, so a member of a pair that one radar merges lives on
    /// while another resolves it. 0 turns it off. Default 0.
    pub delete_redundant_batches: u32,
}

impl Default for LifecycleConfig {
    fn default() -> Self {
        LifecycleConfig {
            confirm_m: 3,
            confirm_n: 5,
            confirm_m_primary: 5,
            confirm_n_primary: 7,
            confirm_m_multi_sensor: 2,
            confirm_m_primary_multi_sensor: 5,
            delete_misses: 3,
            max_coast_s: 40.0,
            max_position_sigma_m: 15_000.0,
            max_speed_mps: 400.0,
            merge_chi2: 9.21,
            merge_checks: 3,
            delete_redundant_batches: 0,
        }
    }
}

/// The horizontal IMM filter (near-constant velocity and coordinated turn).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default)]
pub struct FilterConfig {
    /// Process noise (white acceleration spectral density, m^2/s^3) of the
    /// near-constant-velocity model (IMM model 0). Default 0.5: airliners in
    /// cruise hold speed and heading to a few tenths of a m/s^2.
    pub q_cv: f64,
    /// White acceleration spectral density of the coordinated-turn model
    /// (IMM model 1, state x, y, vx, vy and turn rate), m^2/s^3: speed
    /// changes and roll-in/roll-out that the turn-rate state does not
    /// absorb. Default 1 (twice the CV model's).
    pub q_turn: f64,
    /// Turn-rate random walk of the coordinated-turn model: standard
    /// deviation of the turn-rate change per square root of a second
    /// (deg/s/sqrt(s)). Default 0.3: over a 4 s scan the turn rate may move
    /// by 0.6 deg/s (1 sigma); with 50 m plots every 4 s a 1.5-3 deg/s
    /// roll-in raises the turn mode within three scans (unit tests in
    /// `filter`) while the straight-leg estimate stays nearly as tight as
    /// the CV model's.
    pub turn_rate_noise_deg_s: f64,
    /// Turn-rate standard deviation of a new track (deg/s). Default 2
    /// (civil traffic turns at up to the 3 deg/s standard rate).
    pub init_turn_rate_sigma_deg_s: f64,
    /// IMM Markov switching probabilities per second: CV -> turn and
    /// turn -> CV. Defaults 0.005 and 0.05 per second (straight legs last
    /// minutes, turns tens of seconds; on a straight leg the turn model's
    /// share settles near 0.005 / (0.005 + 0.05) = 0.09).
    pub p_cv_to_maneuver_per_s: f64,
    pub p_maneuver_to_cv_per_s: f64,
    /// Manoeuvre flag: probability of the coordinated-turn model above
    /// this. Default 0.5.
    pub maneuver_threshold: f64,
    /// Initial velocity standard deviation per axis for a new track (m/s).
    /// Default 150.
    pub init_velocity_sigma_mps: f64,
}

impl Default for FilterConfig {
    fn default() -> Self {
        FilterConfig {
            q_cv: 0.5,
            q_turn: 1.0,
            turn_rate_noise_deg_s: 0.3,
            init_turn_rate_sigma_deg_s: 2.0,
            p_cv_to_maneuver_per_s: 0.005,
            p_maneuver_to_cv_per_s: 0.05,
            maneuver_threshold: 0.5,
            init_velocity_sigma_mps: 150.0,
        }
    }
}

/// The altitude filter and the height of tracks without Mode C.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default)]
pub struct AltitudeConfig {
    /// Altitude assumed for a track with no Mode C yet, and its standard
    /// deviation (m). Defaults 6000 and 4000.
    pub default_altitude_m: f64,
    pub default_altitude_sigma_m: f64,
    /// Mode C noise (1-sigma, m; 100 ft quantisation plus barometric
    /// scatter). Default 30.
    pub mode_c_sigma_m: f64,
    /// Altitude filter process noise (m^2/s^3). Default 1.0.
    pub q_altitude: f64,
    /// A 3-D radar's elevation noise (1-sigma, deg): the sensor description
    /// carries no elevation accuracy. A plot's height from its elevation has
    /// the sigma this gives at its range. Default 0.2.
    pub elevation_sigma_deg: f64,
    /// Height from the slant ranges of two or more 2-D sensors for tracks
    /// with neither Mode C nor a 3-D radar: on by default.
    pub geometric: bool,
    /// The fit's window of recent plots (s, default 90), how often it is
    /// refitted (s, default 8), the largest height sigma accepted (m,
    /// default 1000: beyond it the default height's treatment is as good),
    /// and the climb rate's prior sigma (m/s, default 15).
    pub geometric_window_s: f64,
    pub geometric_refit_s: f64,
    pub geometric_max_sigma_m: f64,
    pub geometric_climb_sigma_mps: f64,
}

impl Default for AltitudeConfig {
    fn default() -> Self {
        AltitudeConfig {
            default_altitude_m: 6000.0,
            default_altitude_sigma_m: 4000.0,
            mode_c_sigma_m: 30.0,
            q_altitude: 1.0,
            elevation_sigma_deg: 0.2,
            geometric: true,
            geometric_window_s: 90.0,
            geometric_refit_s: 8.0,
            geometric_max_sigma_m: 1000.0,
            geometric_climb_sigma_mps: 15.0,
        }
    }
}

/// Group tracking: aircraft per track from the detections per scan, and splits.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default)]
pub struct GroupConfig {
    /// Scans per sensor (the latest) whose detections in the track's gate
    /// are averaged, at most 32. Default 16.
    pub group_window_scans: u32,
    /// Detected scans, all sensors together, before a size is estimated.
    /// Default 8.
    pub group_min_scans: u32,
    /// A track holds a group once its mean detections per detected scan
    /// exceed `group_enter_mean`, and one aircraft again once the mean
    /// falls to `group_leave_mean`. Two aircraft at Pd 0.9 give 1.8, one
    /// with a residual second-detection probability of 0.2 gives 1.2; a
    /// 16-scan window of the latter passes 1.5 about once in a thousand
    /// scans. Defaults 1.5 and 1.3.
    pub group_enter_mean: f64,
    pub group_leave_mean: f64,
    /// One aircraft's detection probability, for the size of a group:
    /// round(mean / pd), at least 2. Default 0.9.
    pub group_pd: f64,
    /// A plot no gate took within this distance (m) of a group track's
    /// prediction starts a track split off the group. Default 4000
    /// (formations fly 0.5-2 NM apart).
    pub group_split_radius_m: f64,
    /// Hits that confirm a track split off a group: the group's count
    /// already says an aircraft is there. 0 confirms split-offs like any
    /// new track. Default 2.
    pub confirm_m_split: u32,
}

impl Default for GroupConfig {
    fn default() -> Self {
        GroupConfig {
            group_window_scans: 16,
            group_min_scans: 8,
            group_enter_mean: 1.5,
            group_leave_mean: 1.3,
            group_pd: 0.9,
            group_split_radius_m: 4000.0,
            confirm_m_split: 2,
        }
    }
}

/// How the replay batches and reads its plots and writes its tables.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default)]
pub struct StreamConfig {
    /// Consecutive plots of one sensor within `batch_window_scan_fraction`
    /// of its scan period (capped at `batch_window_max_s`) are associated
    /// together. Defaults 1/32 and 0.5 s.
    pub batch_window_scan_fraction: f64,
    pub batch_window_max_s: f64,
    /// Read-ahead beyond the largest time correction, for reception latency
    /// (s). Default 2.
    pub read_ahead_s: f64,
    /// Rows per Parquet row group. Default 65536.
    pub row_group_rows: usize,
}

impl Default for StreamConfig {
    fn default() -> Self {
        StreamConfig {
            batch_window_scan_fraction: 1.0 / 32.0,
            batch_window_max_s: 0.5,
            read_ahead_s: 2.0,
            row_group_rows: 65_536,
        }
    }
}

/// Why a configuration cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("tracker config field {field} is {value}, must be {rule}")]
pub struct ConfigError {
    pub field: &'static str,
    pub value: String,
    pub rule: &'static str,
}

fn pos(field: &'static str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(ConfigError {
            field,
            value: v.to_string(),
            rule: "finite and > 0",
        })
    }
}

fn prob(field: &'static str, v: f64) -> Result<(), ConfigError> {
    if (0.0..=1.0).contains(&v) {
        Ok(())
    } else {
        Err(ConfigError {
            field,
            value: v.to_string(),
            rule: "in [0, 1]",
        })
    }
}

impl TrackerConfig {
    /// Checks that every value is usable, so the tracker need not.
    pub fn validate(&self) -> Result<(), ConfigError> {
        pos("gate_chi2", self.gate.gate_chi2)?;
        pos("gate_chi2_tentative", self.gate.gate_chi2_tentative)?;
        for (f, v) in [
            ("gate_systematic_range_m", self.gate.gate_systematic_range_m),
            (
                "gate_systematic_azimuth_deg",
                self.gate.gate_systematic_azimuth_deg,
            ),
            ("gate_correction_sigmas", self.gate.gate_correction_sigmas),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ConfigError {
                    field: f,
                    value: v.to_string(),
                    rule: "finite and >= 0",
                });
            }
        }
        if self.lifecycle.confirm_m == 0 || self.lifecycle.confirm_m > self.lifecycle.confirm_n {
            return Err(ConfigError {
                field: "confirm_m",
                value: format!(
                    "{} of {}",
                    self.lifecycle.confirm_m, self.lifecycle.confirm_n
                ),
                rule: "1 <= confirm_m <= confirm_n",
            });
        }
        if self.lifecycle.confirm_m_primary == 0
            || self.lifecycle.confirm_m_primary > self.lifecycle.confirm_n_primary
        {
            return Err(ConfigError {
                field: "confirm_m_primary",
                value: format!(
                    "{} of {}",
                    self.lifecycle.confirm_m_primary, self.lifecycle.confirm_n_primary
                ),
                rule: "1 <= confirm_m_primary <= confirm_n_primary",
            });
        }
        if self.lifecycle.confirm_m_multi_sensor == 0 {
            return Err(ConfigError {
                field: "confirm_m_multi_sensor",
                value: "0".into(),
                rule: ">= 1",
            });
        }
        if self.lifecycle.confirm_m_primary_multi_sensor == 0 {
            return Err(ConfigError {
                field: "confirm_m_primary_multi_sensor",
                value: "0".into(),
                rule: ">= 1",
            });
        }
        if self.lifecycle.delete_misses == 0 {
            return Err(ConfigError {
                field: "delete_misses",
                value: "0".into(),
                rule: ">= 1",
            });
        }
        pos("max_coast_s", self.lifecycle.max_coast_s)?;
        pos("q_cv", self.filter.q_cv)?;
        pos("q_turn", self.filter.q_turn)?;
        pos("turn_rate_noise_deg_s", self.filter.turn_rate_noise_deg_s)?;
        pos(
            "init_turn_rate_sigma_deg_s",
            self.filter.init_turn_rate_sigma_deg_s,
        )?;
        pos("q_maneuver", self.gate.q_maneuver)?;
        prob("p_cv_to_maneuver_per_s", self.filter.p_cv_to_maneuver_per_s)?;
        prob("p_maneuver_to_cv_per_s", self.filter.p_maneuver_to_cv_per_s)?;
        prob("maneuver_threshold", self.filter.maneuver_threshold)?;
        pos(
            "init_velocity_sigma_mps",
            self.filter.init_velocity_sigma_mps,
        )?;
        pos("max_speed_mps", self.lifecycle.max_speed_mps)?;
        pos("max_position_sigma_m", self.lifecycle.max_position_sigma_m)?;
        if !self.altitude.default_altitude_m.is_finite() {
            return Err(ConfigError {
                field: "default_altitude_m",
                value: self.altitude.default_altitude_m.to_string(),
                rule: "finite",
            });
        }
        pos(
            "default_altitude_sigma_m",
            self.altitude.default_altitude_sigma_m,
        )?;
        pos("mode_c_sigma_m", self.altitude.mode_c_sigma_m)?;
        pos("q_altitude", self.altitude.q_altitude)?;
        pos("elevation_sigma_deg", self.altitude.elevation_sigma_deg)?;
        pos("geometric_window_s", self.altitude.geometric_window_s)?;
        pos("geometric_refit_s", self.altitude.geometric_refit_s)?;
        pos("geometric_max_sigma_m", self.altitude.geometric_max_sigma_m)?;
        pos(
            "geometric_climb_sigma_mps",
            self.altitude.geometric_climb_sigma_mps,
        )?;
        for (f, v) in [
            ("mode_s_bonus", self.gate.mode_s_bonus),
            ("mode3a_bonus", self.gate.mode3a_bonus),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ConfigError {
                    field: f,
                    value: v.to_string(),
                    rule: "finite and >= 0",
                });
            }
        }
        pos(
            "batch_window_scan_fraction",
            self.stream.batch_window_scan_fraction,
        )?;
        pos("batch_window_max_s", self.stream.batch_window_max_s)?;
        if !(self.stream.read_ahead_s.is_finite() && self.stream.read_ahead_s >= 0.0) {
            return Err(ConfigError {
                field: "read_ahead_s",
                value: self.stream.read_ahead_s.to_string(),
                rule: "finite and >= 0",
            });
        }
        pos("grid_cell_m", self.gate.grid_cell_m)?;
        pos("identity_gate_m", self.gate.identity_gate_m)?;
        pos("merge_chi2", self.lifecycle.merge_chi2)?;
        self.group.validate()?;
        if self.stream.row_group_rows == 0 {
            return Err(ConfigError {
                field: "row_group_rows",
                value: "0".into(),
                rule: ">= 1",
            });
        }
        Ok(())
    }
}

impl GroupConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        if self.group_window_scans == 0 || self.group_window_scans > 32 {
            return Err(ConfigError {
                field: "group_window_scans",
                value: self.group_window_scans.to_string(),
                rule: "in 1..=32",
            });
        }
        pos("group_enter_mean", self.group_enter_mean)?;
        pos("group_leave_mean", self.group_leave_mean)?;
        if self.group_leave_mean > self.group_enter_mean {
            return Err(ConfigError {
                field: "group_leave_mean",
                value: self.group_leave_mean.to_string(),
                rule: "<= group_enter_mean",
            });
        }
        if !(self.group_pd > 0.0 && self.group_pd <= 1.0) {
            return Err(ConfigError {
                field: "group_pd",
                value: self.group_pd.to_string(),
                rule: "in (0, 1]",
            });
        }
        pos("group_split_radius_m", self.group_split_radius_m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate_and_round_trip() {
        let c = TrackerConfig::default();
        c.validate().unwrap();
        let s = serde_json::to_string(&c).unwrap();
        let back: TrackerConfig = serde_json::from_str(&s).unwrap();
        assert_eq!(back, c);
        // Flat fields fill their sections; the rest keep their defaults.
        let partial: TrackerConfig =
            serde_json::from_str(r#"{"confirm_m": 2, "q_cv": 1.5}"#).unwrap();
        assert_eq!(partial.lifecycle.confirm_m, 2);
        assert_eq!(partial.filter.q_cv, 1.5);
        assert_eq!(partial.lifecycle.confirm_n, c.lifecycle.confirm_n);
        assert_eq!(partial.gate, c.gate);
    }

    #[test]
    fn bad_values_rejected() {
        let mut c = TrackerConfig::default();
        c.lifecycle.confirm_m = 6;
        assert_eq!(c.validate().unwrap_err().field, "confirm_m");
        let mut c = TrackerConfig::default();
        c.gate.gate_chi2 = f64::NAN;
        assert!(c.validate().is_err());
    }
}
