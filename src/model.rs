//! The data types every stage shares: sensors, plots and their wire form
//! (CONTRACT.md section 1). This module owns no behaviour beyond validation
//! and conversion of these types; it must not depend on any other stage.

use serde::{Deserialize, Serialize};

/// Schema names of the MCAP channels radalign understands.
pub mod schema_name {
    pub const SENSOR: &str = "radalign.Sensor";
    pub const PLOT: &str = "radalign.Plot";
    pub const PLOT_BATCH: &str = "radalign.PlotBatch";
}

/// Radar kind, as the contract spells it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SensorKind {
    /// Primary surveillance radar: no codes, no height, clutter.
    Psr,
    /// Secondary radar: Mode 3/A and Mode C.
    Ssr,
    /// Monopulse SSR with Mode S.
    Mssr,
    /// Combined PSR + (M)SSR head.
    Cmb,
}

impl SensorKind {
    /// Whether plots of this kind carry transponder replies (codes, Mode C).
    pub fn has_secondary(self) -> bool {
        !matches!(self, SensorKind::Psr)
    }
    /// Whether this kind produces primary plots (with clutter).
    pub fn has_primary(self) -> bool {
        matches!(self, SensorKind::Psr | SensorKind::Cmb)
    }
}

fn default_dimension() -> u8 {
    2
}

/// One sensor's description (`radalign.Sensor`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sensor {
    pub id: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    pub lat_deg: f64,
    pub lon_deg: f64,
    /// Antenna height above the WGS-84 ellipsoid.
    pub alt_m: f64,
    pub kind: SensorKind,
    pub sigma_range_m: f64,
    pub sigma_azimuth_deg: f64,
    pub scan_period_s: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_range_m: Option<f64>,
    #[serde(default = "default_dimension")]
    pub dimension: u8,
    /// This sensor's clock is the network's time reference: the audit
    /// states every clock offset against it (`--time-reference` wins).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub time_reference: bool,
}

/// Why a sensor description or a plot is not acceptable.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelError {
    #[error("sensor id {0:?} is not 1-32 characters of A-Z a-z 0-9 _ -")]
    BadSensorId(String),
    #[error("field {field} is {value}, must be {rule}")]
    OutOfRange {
        field: &'static str,
        value: String,
        rule: &'static str,
    },
    #[error("field {field} value {value:?} is not {rule}")]
    BadCode {
        field: &'static str,
        value: String,
        rule: &'static str,
    },
}

/// Sensor ids end up in store paths, so they are checked before anything else.
pub fn validate_sensor_id(id: &str) -> Result<(), ModelError> {
    let ok = !id.is_empty()
        && id.len() <= 32
        && id
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-');
    if ok {
        Ok(())
    } else {
        Err(ModelError::BadSensorId(id.to_string()))
    }
}

fn check(field: &'static str, v: f64, ok: bool, rule: &'static str) -> Result<(), ModelError> {
    if v.is_finite() && ok {
        Ok(())
    } else {
        Err(ModelError::OutOfRange {
            field,
            value: format!("{v}"),
            rule,
        })
    }
}

impl Sensor {
    /// Checks every field against the contract's ranges.
    pub fn validate(&self) -> Result<(), ModelError> {
        validate_sensor_id(&self.id)?;
        check(
            "lat_deg",
            self.lat_deg,
            (-90.0..=90.0).contains(&self.lat_deg),
            "in [-90, 90]",
        )?;
        check(
            "lon_deg",
            self.lon_deg,
            (-180.0..=180.0).contains(&self.lon_deg),
            "in [-180, 180]",
        )?;
        check(
            "alt_m",
            self.alt_m,
            (-500.0..=10_000.0).contains(&self.alt_m),
            "in [-500, 10000]",
        )?;
        check(
            "sigma_range_m",
            self.sigma_range_m,
            self.sigma_range_m > 0.0,
            "> 0",
        )?;
        check(
            "sigma_azimuth_deg",
            self.sigma_azimuth_deg,
            self.sigma_azimuth_deg > 0.0,
            "> 0",
        )?;
        check(
            "scan_period_s",
            self.scan_period_s,
            self.scan_period_s > 0.0,
            "> 0",
        )?;
        if let Some(m) = self.max_range_m {
            check("max_range_m", m, m > 0.0, "> 0")?;
        }
        if self.dimension != 2 && self.dimension != 3 {
            return Err(ModelError::OutOfRange {
                field: "dimension",
                value: self.dimension.to_string(),
                rule: "2 or 3",
            });
        }
        Ok(())
    }
}

/// A plot on the wire (`radalign.Plot`; inside a `radalign.PlotBatch` the
/// `sensor` field is absent).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlotMsg {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sensor: Option<String>,
    pub time_ns: i64,
    pub range_m: f64,
    pub azimuth_deg: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub height_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub elevation_deg: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mode3a: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mode_s: Option<String>,
}

/// `radalign.PlotBatch`: the plots of one sensor, a scan sector say.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlotBatchMsg {
    pub sensor: String,
    pub plots: Vec<PlotMsg>,
}

/// Index of a sensor in the sorted sensor table of a store or run.
pub type SensorIdx = u16;

/// A validated plot as the store holds it and the tracker consumes it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plot {
    /// Stable id (see `plot_id_of`): same content, same id.
    pub plot_id: u64,
    pub sensor: SensorIdx,
    pub time_ns: i64,
    pub range_m: f64,
    pub azimuth_deg: f64,
    pub height_m: Option<f64>,
    pub elevation_deg: Option<f64>,
    pub mode3a: Option<u16>,
    pub mode_s: Option<u32>,
}

/// Four octal digits -> the 12-bit code.
pub fn parse_mode3a(s: &str) -> Result<u16, ModelError> {
    let bad = || ModelError::BadCode {
        field: "mode3a",
        value: s.to_string(),
        rule: "four octal digits",
    };
    if s.len() != 4 || !s.bytes().all(|b| (b'0'..=b'7').contains(&b)) {
        return Err(bad());
    }
    u16::from_str_radix(s, 8).map_err(|_| bad())
}

/// Six hex digits -> the ICAO 24-bit address.
pub fn parse_mode_s(s: &str) -> Result<u32, ModelError> {
    let bad = || ModelError::BadCode {
        field: "mode_s",
        value: s.to_string(),
        rule: "six hex digits",
    };
    if s.len() != 6 || !s.bytes().all(|b| b.is_ascii_hexdigit()) {
        return Err(bad());
    }
    u32::from_str_radix(s, 16).map_err(|_| bad())
}

pub fn format_mode3a(code: u16) -> String {
    format!("{:04o}", code & 0o7777)
}

pub fn format_mode_s(addr: u32) -> String {
    format!("{:06X}", addr & 0xFF_FFFF)
}

/// Stable plot id: a hash of the plot's identity (sensor, time, range,
/// azimuth), so the same plot read from two overlapping recordings gets the
/// same id, and the id survives re-ingesting.
pub fn plot_id_of(sensor_id: &str, time_ns: i64, range_m: f64, azimuth_deg: f64) -> u64 {
    let mut h = crate::util::Fnv64::new();
    h.write(sensor_id.as_bytes());
    h.write(&[0]);
    h.write(&time_ns.to_le_bytes());
    h.write(&range_m.to_bits().to_le_bytes());
    h.write(&azimuth_deg.to_bits().to_le_bytes());
    h.finish()
}

/// The contract's value ranges of a plot's optional fields: what ingest
/// accepts (`plot_from_msg`) and what the store reader insists on.
pub const HEIGHT_RANGE_M: std::ops::RangeInclusive<f64> = -1000.0..=30_000.0;
pub const ELEVATION_RANGE_DEG: std::ops::RangeInclusive<f64> = -90.0..=90.0;
/// Codes are below these: 12-bit Mode 3/A, 24-bit Mode S address.
pub const MODE3A_LIMIT: u16 = 0o10000;
pub const MODE_S_LIMIT: u32 = 1 << 24;

/// Validates a wire plot's fields (not its sensor) and converts it.
pub fn plot_from_msg(
    msg: &PlotMsg,
    sensor_id: &str,
    sensor: SensorIdx,
) -> Result<Plot, ModelError> {
    check("range_m", msg.range_m, msg.range_m > 0.0, "> 0")?;
    check(
        "azimuth_deg",
        msg.azimuth_deg,
        (0.0..360.0).contains(&msg.azimuth_deg),
        "in [0, 360)",
    )?;
    if let Some(h) = msg.height_m {
        check(
            "height_m",
            h,
            HEIGHT_RANGE_M.contains(&h),
            "in [-1000, 30000]",
        )?;
    }
    if let Some(e) = msg.elevation_deg {
        check(
            "elevation_deg",
            e,
            ELEVATION_RANGE_DEG.contains(&e),
            "in [-90, 90]",
        )?;
    }
    let mode3a = msg.mode3a.as_deref().map(parse_mode3a).transpose()?;
    let mode_s = msg.mode_s.as_deref().map(parse_mode_s).transpose()?;
    Ok(Plot {
        plot_id: plot_id_of(sensor_id, msg.time_ns, msg.range_m, msg.azimuth_deg),
        sensor,
        time_ns: msg.time_ns,
        range_m: msg.range_m,
        azimuth_deg: msg.azimuth_deg,
        height_m: msg.height_m,
        elevation_deg: msg.elevation_deg,
        mode3a,
        mode_s,
    })
}

/// What the tracker tells the bias control about one plot it associated:
/// the deviation of the predicted track from the (already corrected) plot,
/// in the system plane and in the sensor's own polar coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    pub track_id: u64,
    pub sensor: SensorIdx,
    /// Plot time after clock correction, ns since the epoch.
    pub time_ns: i64,
    /// Plot slant range and azimuth after correction (m, rad).
    pub plot_range_m: f64,
    pub plot_azimuth_rad: f64,
    /// Predicted track position at the plot time, in the sensor's polar
    /// coordinates (m, rad).
    pub predicted_range_m: f64,
    pub predicted_azimuth_rad: f64,
    /// Predicted track position minus plot position, system plane (m).
    pub dx: [f64; 2],
    /// Covariance of `dx`: predicted track covariance plus plot covariance
    /// (row-major 2x2, m^2).
    pub cov: [f64; 4],
    /// Track position and velocity in the system plane (m, m/s).
    pub track_xy: [f64; 2],
    pub velocity: [f64; 2],
    /// How the plot's plane position moves per metre of the height its
    /// projection used (m/m, system plane), when that height is barometric
    /// (the plot's Mode C or the track's); zero when it is a default guess.
    /// Lets the bias control keep a Mode C height error out of the range
    /// estimates.
    pub dxy_dheight: [f64; 2],
    /// How the plot's plane position moves for one standard deviation of a
    /// height the track does not know from a measurement (m, system plane):
    /// the default cruise height's sigma times the projection's derivative;
    /// zero when the height is barometric. Such an error is common to the
    /// track's plots and moves every sensor's plot of the same target, so
    /// the bias control counts it as systematic per track, not as noise
    /// that averages out over the track's plots.
    pub dxy_height_sigma: [f64; 2],
    /// The IMM says the target is turning or accelerating: keep it out of
    /// the time statistics.
    pub maneuvering: bool,
    /// The track holds more than one aircraft (group tracking): its plots
    /// come from alternating members, so its deviations are correlated
    /// from scan to scan and say nothing about the sensor. Kept out of
    /// every statistic.
    pub group: bool,
    /// Tentative tracks' deviations are mostly noise and clutter: the bias
    /// control may ignore them.
    pub confirmed: bool,
    /// The plot as the sensor reported it, before any correction, and the
    /// height its projection used: the whole-night registration models the
    /// raw measurement itself, so that its estimate does not depend on the
    /// corrections the online control had in force.
    pub reported: ReportedPlot,
}

/// A sensor's four contract biases (CONTRACT section 2 signs and units)
/// with their standard errors; `None` where the data do not support one.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct BiasValues {
    pub range_offset_m: Option<f64>,
    pub range_offset_sigma_m: Option<f64>,
    pub range_gain_ppm: Option<f64>,
    pub range_gain_sigma_ppm: Option<f64>,
    pub azimuth_bias_deg: Option<f64>,
    pub azimuth_bias_sigma_deg: Option<f64>,
    pub time_offset_ms: Option<f64>,
    pub time_offset_sigma_ms: Option<f64>,
}

/// A plot's reported measurement and the height the tracker projected it
/// at (see [`Observation::reported`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ReportedPlot {
    /// Reported (uncorrected) time, ns since the epoch.
    pub time_ns: i64,
    /// Reported slant range (m) and azimuth (rad).
    pub range_m: f64,
    pub azimuth_rad: f64,
    /// The plot's own Mode C height (m), if it has one.
    pub mode_c_m: Option<f64>,
    /// The height the projection used (m): the Mode C height, else the
    /// track's height estimate, else the default cruise height.
    pub alt_m: f64,
    /// Whether `alt_m` comes from a barometric measurement (the plot's or
    /// the track's Mode C) rather than the default guess.
    pub alt_measured: bool,
}

/// The corrections the bias control asks the replay to apply to a sensor's
/// plots before the tracker sees them (CONTRACT section 2 signs: these are
/// the current bias estimates, so corrected = (reported - offset) / (1 +
/// gain), azimuth - bias, time - time offset).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlotCorrection {
    pub range_offset_m: f64,
    pub range_gain_ppm: f64,
    pub azimuth_bias_rad: f64,
    pub time_offset_ns: i64,
    /// Multiplier (>= 1) on the sensor's range and azimuth sigma: a sensor
    /// the bias control cannot yet correct is trusted less.
    pub noise_inflation: f64,
    /// What is still unknown of the sensor's systematic errors once this
    /// correction is applied (the estimates' standard errors), for the
    /// correlation gates; `None` while the sensor is not corrected, so its
    /// plots carry its whole systematic error.
    pub sigma: Option<CorrectionSigma>,
}

/// Standard errors of a correction in force (CONTRACT units but the
/// azimuth in rad and the time in s).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CorrectionSigma {
    pub range_offset_m: f64,
    pub range_gain_ppm: f64,
    pub azimuth_rad: f64,
    pub time_s: f64,
}

impl PlotCorrection {
    pub const NONE: PlotCorrection = PlotCorrection {
        range_offset_m: 0.0,
        range_gain_ppm: 0.0,
        azimuth_bias_rad: 0.0,
        time_offset_ns: 0,
        noise_inflation: 1.0,
        sigma: None,
    };

    /// Applies the correction to reported range (m).
    pub fn range(&self, reported_m: f64) -> f64 {
        (reported_m - self.range_offset_m) / (1.0 + self.range_gain_ppm * 1e-6)
    }
    /// Applies the correction to a reported azimuth (rad), result in [0, 2 pi).
    pub fn azimuth(&self, reported_rad: f64) -> f64 {
        (reported_rad - self.azimuth_bias_rad).rem_euclid(std::f64::consts::TAU)
    }
    pub fn time(&self, reported_ns: i64) -> i64 {
        reported_ns - self.time_offset_ns
    }
}

/// The bias control as the replay sees it. The tracker calls these hooks;
/// the `bias` module implements them. A no-op implementation
/// (`NoFeedback`) runs the tracker without bias control.
pub trait BiasFeedback {
    /// The correction to apply now to plots of `sensor`.
    fn correction(&self, sensor: SensorIdx) -> PlotCorrection;
    /// One associated plot's deviation.
    fn observe(&mut self, obs: &Observation);
    /// A track was deleted or merged away: its per-track state can go.
    fn track_ended(&mut self, track_id: u64);
    /// Called by the replay in time order at least once per second of
    /// plot time; the bias control updates its estimates here.
    fn tick(&mut self, time_ns: i64);
    /// The track-and-sensor specific residual correction for a plot of
    /// `sensor` that updates track `track_id` (the paper's "sensor and track
    /// specific bias values"): radial and cross-range metres to subtract
    /// from the plot, on top of `correction(sensor)`. The tracker applies it
    /// to the filter update only, never to the `Observation` it reports.
    fn track_correction(&self, _track_id: u64, _sensor: SensorIdx) -> Option<[f64; 2]> {
        None
    }
}

/// Replay without bias control.
#[derive(Debug, Default, Clone, Copy)]
pub struct NoFeedback;

impl BiasFeedback for NoFeedback {
    fn correction(&self, _sensor: SensorIdx) -> PlotCorrection {
        PlotCorrection::NONE
    }
    fn observe(&mut self, _obs: &Observation) {}
    fn track_ended(&mut self, _track_id: u64) {}
    fn tick(&mut self, _time_ns: i64) {}
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sensor_ids() {
        assert!(validate_sensor_id("R1_a-B").is_ok());
        assert!(validate_sensor_id("").is_err());
        assert!(validate_sensor_id("../etc").is_err());
        assert!(validate_sensor_id(&"x".repeat(33)).is_err());
    }

    #[test]
    fn codes_round_trip() {
        assert_eq!(parse_mode3a("7700").unwrap(), 0o7700);
        assert_eq!(format_mode3a(0o1234), "1234");
        assert!(parse_mode3a("7800").is_err());
        assert_eq!(parse_mode_s("3c6a1F").unwrap(), 0x3C6A1F);
        assert_eq!(format_mode_s(0x3C6A1F), "3C6A1F");
        assert!(parse_mode_s("3c6a1").is_err());
    }

    #[test]
    fn plot_validation() {
        let m = PlotMsg {
            sensor: None,
            time_ns: 1,
            range_m: -5.0,
            azimuth_deg: 10.0,
            height_m: None,
            elevation_deg: None,
            mode3a: None,
            mode_s: None,
        };
        assert!(plot_from_msg(&m, "R1", 0).is_err());
        let m = PlotMsg {
            range_m: 5.0,
            azimuth_deg: 360.0,
            ..m
        };
        assert!(plot_from_msg(&m, "R1", 0).is_err());
        let m = PlotMsg {
            azimuth_deg: f64::NAN,
            ..m
        };
        assert!(plot_from_msg(&m, "R1", 0).is_err());
        let m = PlotMsg {
            azimuth_deg: 359.9,
            ..m
        };
        let p = plot_from_msg(&m, "R1", 0).unwrap();
        assert_eq!(p.plot_id, plot_id_of("R1", 1, 5.0, 359.9));
    }
}
