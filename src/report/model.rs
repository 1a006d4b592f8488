//! The `report.json` document (CONTRACT.md section 4) as serde structs, and
//! its checks: format version, finite numbers, sort order, consistent ids.
//! Owns the byte form of report.json; must not read run folders (see
//! `run_folder`) or render anything.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::ReportError;
use crate::model::BiasValues;

/// The report format this build writes and the newest it reads.
pub const REPORT_FORMAT: &str = "radalign.report/1";
/// Prefix shared by every version of the report format.
pub(super) const REPORT_FORMAT_PREFIX: &str = "radalign.report/";
/// Version number of [`REPORT_FORMAT`].
pub(super) const REPORT_VERSION: u32 = 1;

/// Which program wrote the document.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Tool {
    pub name: String,
    pub version: String,
}

impl Tool {
    /// This build of radalign.
    pub fn this() -> Self {
        Tool {
            name: "radalign".to_string(),
            version: env!("CARGO_PKG_VERSION").to_string(),
        }
    }
}

/// Input accounting: what the ingest read and what it set aside.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InputSummary {
    pub messages: u64,
    pub plots: u64,
    pub quarantined: u64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duplicates: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub skipped: Option<u64>,
    /// Further counts the ingest reported (sensor_messages, ...), passed
    /// through by name.
    #[serde(flatten)]
    pub extra: BTreeMap<String, u64>,
}

/// One sensor's line: counts, the four estimates with their standard errors,
/// and whether maintenance can act on them. Extension fields (name, kind,
/// site, samples, weight, reason) are optional.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SensorReport {
    pub id: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kind: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lat_deg: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lon_deg: Option<f64>,
    pub plots: u64,
    pub associated_plots: u64,
    /// The four contract estimates with their standard errors.
    #[serde(flatten)]
    pub values: BiasValues,
    /// The group that solved this sensor's time offset; null when it has
    /// no overlap with any other sensor.
    pub group: Option<String>,
    pub correctable: bool,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub samples: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub weight: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// Which estimator the contract fields above carry: `registration`
    /// (the whole-night batch estimate) or `online` (the bias control's
    /// final values, where the run has no registration).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub estimator: Option<String>,
    /// Mode C height error of the targets the sensor sees (barometric minus
    /// true, m), a nuisance of the estimate: never a correction.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub height_offset_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub height_offset_sigma_m: Option<f64>,
    /// The online bias control's final values beside the registration's,
    /// when both exist.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub online: Option<OnlineEstimate>,
}

/// The online bias control's final estimates of a sensor (its bias.json
/// line), shown beside the whole-night registration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OnlineEstimate {
    #[serde(flatten)]
    pub values: BiasValues,
    pub correctable: bool,
}

/// The four estimates as (name, value, sigma), in contract order.
pub(super) fn estimates_of(v: &BiasValues) -> [(Estimate, Option<f64>, Option<f64>); 4] {
    [
        (
            Estimate::RangeOffset,
            v.range_offset_m,
            v.range_offset_sigma_m,
        ),
        (
            Estimate::RangeGain,
            v.range_gain_ppm,
            v.range_gain_sigma_ppm,
        ),
        (
            Estimate::AzimuthBias,
            v.azimuth_bias_deg,
            v.azimuth_bias_sigma_deg,
        ),
        (
            Estimate::TimeOffset,
            v.time_offset_ms,
            v.time_offset_sigma_ms,
        ),
    ]
}

/// The whole-night registration's summary in the report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RegistrationReport {
    pub method: String,
    pub time_gauge: String,
    pub chi2_per_dof: f64,
    pub degrees_of_freedom: f64,
    pub segments: crate::registration::SegmentsOut,
    /// Biases that changed within the recording (empty: none found).
    pub steps: Vec<crate::registration::BiasStepOut>,
}

impl SensorReport {
    /// The four estimates as (name, value, sigma), in contract order.
    pub fn estimates(&self) -> [(Estimate, Option<f64>, Option<f64>); 4] {
        estimates_of(&self.values)
    }
}

/// The four per-sensor bias estimates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Estimate {
    RangeOffset,
    RangeGain,
    AzimuthBias,
    TimeOffset,
}

impl Estimate {
    pub const ALL: [Estimate; 4] = [
        Estimate::RangeOffset,
        Estimate::RangeGain,
        Estimate::AzimuthBias,
        Estimate::TimeOffset,
    ];
    /// The report.json field name.
    pub fn field(self) -> &'static str {
        match self {
            Estimate::RangeOffset => "range_offset_m",
            Estimate::RangeGain => "range_gain_ppm",
            Estimate::AzimuthBias => "azimuth_bias_deg",
            Estimate::TimeOffset => "time_offset_ms",
        }
    }
    pub fn label(self) -> &'static str {
        match self {
            Estimate::RangeOffset => "range offset",
            Estimate::RangeGain => "range gain",
            Estimate::AzimuthBias => "azimuth bias",
            Estimate::TimeOffset => "time offset",
        }
    }
    pub fn unit(self) -> &'static str {
        match self {
            Estimate::RangeOffset => "m",
            Estimate::RangeGain => "ppm",
            Estimate::AzimuthBias => "deg",
            Estimate::TimeOffset => "ms",
        }
    }
    /// Decimals that keep a value readable at the unit's useful resolution.
    pub fn decimals(self) -> usize {
        match self {
            Estimate::RangeOffset => 1,
            Estimate::RangeGain => 1,
            Estimate::AzimuthBias => 4,
            Estimate::TimeOffset => 1,
        }
    }
}

/// A sub-configuration the time-offset solver handled on its own.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroupReport {
    pub id: String,
    pub sensors: Vec<String>,
    /// Fiedler value of the group's weighted Laplacian; null for a group of
    /// one sensor, where it does not exist.
    pub algebraic_connectivity: Option<f64>,
    pub loosely_coupled: bool,
    pub weak_links: Vec<[String; 2]>,
}

/// Overlap between two sensors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PairReport {
    pub a: String,
    pub b: String,
    pub weight: f64,
    pub common_tracks: u64,
    /// Measured clock difference t_a - t_b; null when the geometry did not
    /// support it.
    pub time_difference_ms: Option<f64>,
}

/// The tracker's summary of the replay.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrackingReport {
    pub plots: u64,
    pub tracks: u64,
    pub confirmed_tracks: u64,
    pub associated_fraction: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub associated_plots: Option<u64>,
    /// Plots per association outcome (associated, initiated, ...).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub outcomes: Option<BTreeMap<String, u64>>,
    /// Further counts the replay reported (merged_tracks, ...).
    #[serde(flatten)]
    pub extra: BTreeMap<String, u64>,
}

/// The whole report.json.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Report {
    pub format: String,
    pub tool: Tool,
    pub input: InputSummary,
    pub sensors: Vec<SensorReport>,
    pub groups: Vec<GroupReport>,
    pub pairs: Vec<PairReport>,
    pub tracking: TrackingReport,
    /// The sensor whose clock defines zero, if any; otherwise time offsets
    /// are zero-sum per group.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_reference: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bias_control: Option<bool>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_range_ns: Option<[i64; 2]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub store_manifest_sha256: Option<String>,
    /// The program that ran the replay (run.json's tool), when it is known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub run_tool: Option<Tool>,
    /// The whole-night registration, when the run has one: the sensors'
    /// contract fields are then its estimates.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub registration: Option<RegistrationReport>,
    /// What went wrong with the input (truncated files, corrupt chunks,
    /// plots left out as isolated): shown first, so that nobody reads the
    /// estimates without knowing part of the night is missing.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<String>,
    /// The run the report was made from (run.json's `run_id`): every file
    /// published with it carries the same.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub run_id: Option<String>,
}

pub(super) use crate::run_folder::check_format;

fn finite(file: &str, what: String, v: f64) -> Result<(), ReportError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(ReportError::invalid(
            file,
            format!("{what} is {v}, not a finite number"),
        ))
    }
}

fn finite_opt(file: &str, what: String, v: Option<f64>) -> Result<(), ReportError> {
    v.map_or(Ok(()), |v| finite(file, what, v))
}

impl Report {
    /// Checks everything CONTRACT section 4 promises about the document:
    /// finite numbers, sensors and pairs sorted by id without duplicates,
    /// groups and pairs naming known sensors. `file` names the source in
    /// errors.
    pub fn validate(&self, file: &str) -> Result<(), ReportError> {
        check_format(file, &self.format, REPORT_FORMAT_PREFIX, REPORT_VERSION)?;
        check_sorted_ids(file, "sensors", &self.sensors, |s| &s.id)?;
        for s in &self.sensors {
            self.check_sensor(file, s)?;
        }
        for g in &self.groups {
            self.check_group(file, g)?;
        }
        check_sorted_ids(file, "groups", &self.groups, |g| &g.id)?;
        for p in &self.pairs {
            self.check_pair(file, p)?;
        }
        check_pairs_sorted(file, &self.pairs)?;
        check_tracking(file, &self.tracking)
    }

    /// Whether a sensor of that id is in the (sorted) sensor list.
    fn knows_sensor(&self, id: &str) -> bool {
        self.sensors
            .binary_search_by(|s| s.id.as_str().cmp(id))
            .is_ok()
    }

    /// One sensor: a valid id, sane numbers, counts that fit, and a group
    /// that exists.
    fn check_sensor(&self, file: &str, s: &SensorReport) -> Result<(), ReportError> {
        crate::model::validate_sensor_id(&s.id)
            .map_err(|e| ReportError::invalid(file, e.to_string()))?;
        check_estimates(file, s)?;
        finite_opt(file, format!("sensor {} lat_deg", s.id), s.lat_deg)?;
        finite_opt(file, format!("sensor {} lon_deg", s.id), s.lon_deg)?;
        finite_opt(file, format!("sensor {} weight", s.id), s.weight)?;
        if s.weight.is_some_and(|w| w < 0.0) {
            return Err(ReportError::invalid(
                file,
                format!("sensor {} weight is negative", s.id),
            ));
        }
        if s.associated_plots > s.plots {
            return Err(ReportError::invalid(
                file,
                format!(
                    "sensor {}: associated_plots {} exceeds plots {}",
                    s.id, s.associated_plots, s.plots
                ),
            ));
        }
        if s.correctable && s.estimates().iter().all(|(_, v, _)| v.is_none()) {
            return Err(ReportError::invalid(
                file,
                format!("sensor {} is correctable but has no estimate", s.id),
            ));
        }
        if let Some(g) = &s.group {
            if !self.groups.iter().any(|x| &x.id == g) {
                return Err(ReportError::invalid(
                    file,
                    format!("sensor {} names unknown group {g:?}", s.id),
                ));
            }
        }
        Ok(())
    }

    /// One group: a finite connectivity, and only known sensors in it and
    /// its weak links.
    fn check_group(&self, file: &str, g: &GroupReport) -> Result<(), ReportError> {
        finite_opt(
            file,
            format!("group {} algebraic_connectivity", g.id),
            g.algebraic_connectivity,
        )?;
        for id in g.sensors.iter().chain(g.weak_links.iter().flatten()) {
            if !self.knows_sensor(id) {
                return Err(ReportError::invalid(
                    file,
                    format!("group {} names unknown sensor {id:?}", g.id),
                ));
            }
        }
        Ok(())
    }

    /// One pair: ordered known ends, a finite non-negative weight and a
    /// finite time difference.
    fn check_pair(&self, file: &str, p: &PairReport) -> Result<(), ReportError> {
        let what = format!("pair {}-{}", p.a, p.b);
        if p.a >= p.b {
            return Err(ReportError::invalid(
                file,
                format!("{what}: a must sort before b"),
            ));
        }
        for id in [&p.a, &p.b] {
            if !self.knows_sensor(id) {
                return Err(ReportError::invalid(
                    file,
                    format!("{what} names unknown sensor {id:?}"),
                ));
            }
        }
        finite(file, format!("{what} weight"), p.weight)?;
        if p.weight < 0.0 {
            return Err(ReportError::invalid(
                file,
                format!("{what} weight is negative"),
            ));
        }
        finite_opt(
            file,
            format!("{what} time_difference_ms"),
            p.time_difference_ms,
        )
    }

    /// The canonical bytes of report.json: pretty-printed serde_json with a
    /// final newline. Fails on anything [`Report::validate`] rejects, since
    /// serde_json would silently turn NaN into null.
    pub fn to_json_bytes(&self) -> Result<Vec<u8>, ReportError> {
        self.validate("report.json")?;
        let mut out = serde_json::to_vec_pretty(self)
            .map_err(|e| ReportError::invalid("report.json", e.to_string()))?;
        out.push(b'\n');
        Ok(out)
    }

    /// Parses and validates a report.json. The format is checked first so
    /// that a newer version is refused as such, not as a field mismatch.
    pub fn from_json_bytes(file: &str, bytes: &[u8]) -> Result<Report, ReportError> {
        let value: serde_json::Value =
            serde_json::from_slice(bytes).map_err(|e| ReportError::parse(file, e.to_string()))?;
        let format = value
            .get("format")
            .and_then(|f| f.as_str())
            .ok_or_else(|| ReportError::invalid(file, "no \"format\" string".to_string()))?;
        check_format(file, format, REPORT_FORMAT_PREFIX, REPORT_VERSION)?;
        let report: Report =
            serde_json::from_value(value).map_err(|e| ReportError::parse(file, e.to_string()))?;
        report.validate(file)?;
        Ok(report)
    }

    pub fn sensor(&self, id: &str) -> Option<&SensorReport> {
        self.sensors
            .binary_search_by(|s| s.id.as_str().cmp(id))
            .ok()
            .map(|i| &self.sensors[i])
    }
}

/// A sensor's estimates and their sigmas: finite, sigmas not negative.
fn check_estimates(file: &str, s: &SensorReport) -> Result<(), ReportError> {
    for (e, v, sigma) in s.estimates() {
        finite_opt(file, format!("sensor {} {}", s.id, e.field()), v)?;
        finite_opt(file, format!("sensor {} {} sigma", s.id, e.field()), sigma)?;
        if let Some(sig) = sigma {
            if sig < 0.0 {
                return Err(ReportError::invalid(
                    file,
                    format!("sensor {} {} sigma is negative ({sig})", s.id, e.field()),
                ));
            }
        }
    }
    Ok(())
}

/// The order CONTRACT section 4 promises for sensors and groups: by id,
/// without duplicates (`kind` names the list in the error).
fn check_sorted_ids<T>(
    file: &str,
    kind: &str,
    items: &[T],
    id: impl Fn(&T) -> &String,
) -> Result<(), ReportError> {
    for w in items.windows(2) {
        if id(&w[0]) >= id(&w[1]) {
            return Err(ReportError::invalid(
                file,
                format!(
                    "{kind} not sorted by id without duplicates: {:?} before {:?}",
                    id(&w[0]),
                    id(&w[1])
                ),
            ));
        }
    }
    Ok(())
}

/// Pairs are sorted by (a, b) without duplicates.
fn check_pairs_sorted(file: &str, pairs: &[PairReport]) -> Result<(), ReportError> {
    for w in pairs.windows(2) {
        if (&w[0].a, &w[0].b) >= (&w[1].a, &w[1].b) {
            return Err(ReportError::invalid(
                file,
                format!(
                    "pairs not sorted by id without duplicates: {}-{} before {}-{}",
                    w[0].a, w[0].b, w[1].a, w[1].b
                ),
            ));
        }
    }
    Ok(())
}

/// The tracking summary's associated fraction is a finite fraction.
fn check_tracking(file: &str, tracking: &TrackingReport) -> Result<(), ReportError> {
    let f = tracking.associated_fraction;
    finite(file, "tracking associated_fraction".to_string(), f)?;
    if !(0.0..=1.0).contains(&f) {
        return Err(ReportError::invalid(
            file,
            format!("tracking associated_fraction {f} is not in [0, 1]"),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run_folder::FileError;

    #[test]
    fn format_versions() {
        assert_eq!(
            check_format("f", "radalign.report/1", REPORT_FORMAT_PREFIX, 1).unwrap(),
            1
        );
        let e = check_format("f", "radalign.report/2", REPORT_FORMAT_PREFIX, 1).unwrap_err();
        assert!(matches!(e, FileError::NewerFormat { .. }));
        assert!(e.to_string().contains("radalign.report/2"), "{e}");
        for bad in [
            "radalign.run/1",
            "radalign.report/x",
            "radalign.report/0",
            "",
        ] {
            let e = check_format("f", bad, REPORT_FORMAT_PREFIX, 1).unwrap_err();
            assert!(matches!(e, FileError::Format { .. }), "{bad}: {e}");
        }
    }
}
