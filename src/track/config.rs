//! Tracker configuration (`TrackerConfig`): every tunable of the replay with
//! its documented default. Pure data; serde with defaults so a config file
//! need only name what it changes. Must not hold behaviour.

use serde::{Deserialize, Serialize};

/// The tracker and replay configuration in force. Each field's doc comment
/// states its default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct TrackerConfig {
    /// Chi-square gate on the 2-D (range, azimuth) innovation. Default 13.82
    /// (2 degrees of freedom, 99.9 %).
    pub gate_chi2: f64,
    /// Systematic errors the gate allows for on top of the noise (1-sigma
    /// range m, azimuth deg): uncorrected sensor biases, before the bias
    /// control has converged or without it. Not used in the filter update.
    /// Defaults 150 m and 0.1 deg.
    pub gate_systematic_range_m: f64,
    pub gate_systematic_azimuth_deg: f64,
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
    /// A confirmed track is deleted after this many missed expected
    /// detections in a row (summed over the sensors that should see it).
    /// Default 3.
    pub delete_misses: u32,
    /// A track not updated for this long is deleted whatever the miss
    /// count (it also bounds the spatial index search radius). Default 40 s.
    pub max_coast_s: f64,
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
    /// Acceleration spectral density (m^2/s^3) the conservative pre-gate
    /// and the spatial index allow for between updates, on top of the
    /// tracks' covariance: it bounds the coordinated-turn model's departure
    /// from a straight-line extrapolation (a 3 deg/s turn at 220 m/s is
    /// 11.5 m/s^2). Not used in the filter. Default 400.
    pub q_maneuver: f64,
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
    /// A track (or a plot starting one) whose position standard deviation
    /// exceeds this (m) is dropped: it would gate everything. Default 15000.
    pub max_position_sigma_m: f64,
    /// Targets faster than this are not expected (m/s): a tentative track
    /// estimated faster is not confirmed. Default 400.
    pub max_speed_mps: f64,
    /// Altitude assumed for a track with no Mode C yet, and its standard
    /// deviation (m). Defaults 6000 and 4000.
    pub default_altitude_m: f64,
    pub default_altitude_sigma_m: f64,
    /// Mode C noise (1-sigma, m; 100 ft quantisation plus barometric
    /// scatter). Default 30.
    pub mode_c_sigma_m: f64,
    /// Altitude filter process noise (m^2/s^3). Default 1.0.
    pub q_altitude: f64,
    /// Association cost reduction for an equal Mode S address and for an
    /// equal Mode 3/A code (in units of the normalised distance squared).
    /// Defaults 20 and 6.
    pub mode_s_bonus: f64,
    pub mode3a_bonus: f64,
    /// Consecutive plots of one sensor within `batch_window_scan_fraction`
    /// of its scan period (capped at `batch_window_max_s`) are associated
    /// together. Defaults 1/32 and 0.5 s.
    pub batch_window_scan_fraction: f64,
    pub batch_window_max_s: f64,
    /// Read-ahead beyond the largest time correction, for reception latency
    /// (s). Default 2.
    pub read_ahead_s: f64,
    /// Spatial index cell size (m). Default 20000.
    pub grid_cell_m: f64,
    /// A plot outside every gate that carries the identity of a confirmed
    /// track (same Mode S address; or same Mode 3/A code, neither having a
    /// conflicting Mode S) predicted within this distance (m) does not
    /// start a new track: it is that aircraft's, gated out at a
    /// manoeuvre's onset or in a near-overhead pass, and a new track would
    /// shadow the confirmed one and steal its plots. Default 2000 (a
    /// 3 deg/s turn at 250 m/s leaves the straight-line prediction by
    /// about 2 km after 17 s).
    pub identity_gate_m: f64,
    /// Duplicate test: two confirmed tracks whose position difference has a
    /// normalised distance squared below `merge_chi2` (and whose codes do not
    /// conflict) on `merge_checks` consecutive one-second checks are merged
    /// into the older. Defaults 9.21 and 3.
    pub merge_chi2: f64,
    pub merge_checks: u32,
    /// Rows per Parquet row group. Default 65536.
    pub row_group_rows: usize,
    /// The reference maintenance for tests: every live track checked for
    /// deletion at every tick and the spatial index rebuilt every second,
    /// instead of the scheduled checks and the 4 s index. The results must
    /// be the same (`tests/track_scenarios.rs` compares them); only the
    /// cost differs. Not a config-file field, never serialized. Default
    /// false.
    #[serde(skip)]
    pub reference_maintenance: bool,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        TrackerConfig {
            gate_chi2: 13.82,
            gate_systematic_range_m: 150.0,
            gate_systematic_azimuth_deg: 0.1,
            confirm_m: 3,
            confirm_n: 5,
            confirm_m_primary: 5,
            confirm_n_primary: 7,
            confirm_m_multi_sensor: 2,
            delete_misses: 3,
            max_coast_s: 40.0,
            q_cv: 0.5,
            q_turn: 1.0,
            turn_rate_noise_deg_s: 0.3,
            init_turn_rate_sigma_deg_s: 2.0,
            q_maneuver: 400.0,
            p_cv_to_maneuver_per_s: 0.005,
            p_maneuver_to_cv_per_s: 0.05,
            maneuver_threshold: 0.5,
            init_velocity_sigma_mps: 150.0,
            max_position_sigma_m: 15_000.0,
            max_speed_mps: 400.0,
            default_altitude_m: 6000.0,
            default_altitude_sigma_m: 4000.0,
            mode_c_sigma_m: 30.0,
            q_altitude: 1.0,
            mode_s_bonus: 20.0,
            mode3a_bonus: 6.0,
            batch_window_scan_fraction: 1.0 / 32.0,
            batch_window_max_s: 0.5,
            read_ahead_s: 2.0,
            grid_cell_m: 20_000.0,
            identity_gate_m: 2000.0,
            merge_chi2: 9.21,
            merge_checks: 3,
            row_group_rows: 65_536,
            reference_maintenance: false,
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
        pos("gate_chi2", self.gate_chi2)?;
        for (f, v) in [
            ("gate_systematic_range_m", self.gate_systematic_range_m),
            (
                "gate_systematic_azimuth_deg",
                self.gate_systematic_azimuth_deg,
            ),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ConfigError {
                    field: f,
                    value: v.to_string(),
                    rule: "finite and >= 0",
                });
            }
        }
        if self.confirm_m == 0 || self.confirm_m > self.confirm_n {
            return Err(ConfigError {
                field: "confirm_m",
                value: format!("{} of {}", self.confirm_m, self.confirm_n),
                rule: "1 <= confirm_m <= confirm_n",
            });
        }
        if self.confirm_m_primary == 0 || self.confirm_m_primary > self.confirm_n_primary {
            return Err(ConfigError {
                field: "confirm_m_primary",
                value: format!("{} of {}", self.confirm_m_primary, self.confirm_n_primary),
                rule: "1 <= confirm_m_primary <= confirm_n_primary",
            });
        }
        if self.confirm_m_multi_sensor == 0 {
            return Err(ConfigError {
                field: "confirm_m_multi_sensor",
                value: "0".into(),
                rule: ">= 1",
            });
        }
        if self.delete_misses == 0 {
            return Err(ConfigError {
                field: "delete_misses",
                value: "0".into(),
                rule: ">= 1",
            });
        }
        pos("max_coast_s", self.max_coast_s)?;
        pos("q_cv", self.q_cv)?;
        pos("q_turn", self.q_turn)?;
        pos("turn_rate_noise_deg_s", self.turn_rate_noise_deg_s)?;
        pos(
            "init_turn_rate_sigma_deg_s",
            self.init_turn_rate_sigma_deg_s,
        )?;
        pos("q_maneuver", self.q_maneuver)?;
        prob("p_cv_to_maneuver_per_s", self.p_cv_to_maneuver_per_s)?;
        prob("p_maneuver_to_cv_per_s", self.p_maneuver_to_cv_per_s)?;
        prob("maneuver_threshold", self.maneuver_threshold)?;
        pos("init_velocity_sigma_mps", self.init_velocity_sigma_mps)?;
        pos("max_speed_mps", self.max_speed_mps)?;
        pos("max_position_sigma_m", self.max_position_sigma_m)?;
        if !self.default_altitude_m.is_finite() {
            return Err(ConfigError {
                field: "default_altitude_m",
                value: self.default_altitude_m.to_string(),
                rule: "finite",
            });
        }
        pos("default_altitude_sigma_m", self.default_altitude_sigma_m)?;
        pos("mode_c_sigma_m", self.mode_c_sigma_m)?;
        pos("q_altitude", self.q_altitude)?;
        for (f, v) in [
            ("mode_s_bonus", self.mode_s_bonus),
            ("mode3a_bonus", self.mode3a_bonus),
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
            self.batch_window_scan_fraction,
        )?;
        pos("batch_window_max_s", self.batch_window_max_s)?;
        if !(self.read_ahead_s.is_finite() && self.read_ahead_s >= 0.0) {
            return Err(ConfigError {
                field: "read_ahead_s",
                value: self.read_ahead_s.to_string(),
                rule: "finite and >= 0",
            });
        }
        pos("grid_cell_m", self.grid_cell_m)?;
        pos("identity_gate_m", self.identity_gate_m)?;
        pos("merge_chi2", self.merge_chi2)?;
        if self.row_group_rows == 0 {
            return Err(ConfigError {
                field: "row_group_rows",
                value: "0".into(),
                rule: ">= 1",
            });
        }
        Ok(())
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
        let partial: TrackerConfig = serde_json::from_str(r#"{"confirm_m": 2}"#).unwrap();
        assert_eq!(partial.confirm_m, 2);
        assert_eq!(partial.confirm_n, c.confirm_n);
    }

    #[test]
    fn bad_values_rejected() {
        let c = TrackerConfig {
            confirm_m: 6,
            ..Default::default()
        };
        assert_eq!(c.validate().unwrap_err().field, "confirm_m");
        let c = TrackerConfig {
            gate_chi2: f64::NAN,
            ..Default::default()
        };
        assert!(c.validate().is_err());
        assert!(serde_json::from_str::<TrackerConfig>(r#"{"nope": 1}"#).is_err());
    }
}
