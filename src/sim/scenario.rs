//! The scenario file (`schemas/scenario.schema.json`): what the simulator
//! is asked to generate, its defaults and its validation. Owns parsing only;
//! must not simulate anything.

use serde::{Deserialize, Serialize};

use crate::model::{validate_sensor_id, SensorKind};

/// Why a scenario is not acceptable.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    #[error("scenario is not valid JSON for radalign.scenario/1: {0}")]
    Json(#[from] serde_json::Error),
    #[error("scenario field {field}: {reason}")]
    Invalid { field: String, reason: String },
}

fn invalid(field: impl Into<String>, reason: impl Into<String>) -> ScenarioError {
    ScenarioError::Invalid {
        field: field.into(),
        reason: reason.into(),
    }
}

/// How a sensor sends its plots.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MessageMode {
    /// One `radalign.Plot` per message.
    Plot,
    /// One `radalign.PlotBatch` per antenna sector, sent at the sector's end.
    Batch,
}

/// A change of a sensor's biases at a moment of the scenario. Fields left
/// out keep their previous value.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BiasStep {
    /// Seconds after the scenario start.
    pub at_s: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub range_offset_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub range_gain_ppm: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub azimuth_bias_deg: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_offset_ms: Option<f64>,
}

fn d_dimension() -> u8 {
    2
}
fn d_sigma_elevation() -> f64 {
    0.2
}
fn d_min_range() -> f64 {
    500.0
}
fn d_min_elevation() -> f64 {
    -2.0
}
fn d_pd() -> f64 {
    0.95
}
fn d_pd_primary() -> f64 {
    0.8
}
fn d_latency() -> f64 {
    200.0
}
fn d_jitter() -> f64 {
    20.0
}
fn d_messages() -> MessageMode {
    MessageMode::Batch
}
fn d_sectors() -> u32 {
    32
}
fn d_range_res() -> f64 {
    1.0
}
fn d_az_res() -> f64 {
    0.001
}

/// One simulated radar.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorSpec {
    pub id: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    pub lat_deg: f64,
    pub lon_deg: f64,
    /// Antenna height above the ellipsoid.
    pub alt_m: f64,
    pub kind: SensorKind,
    #[serde(default = "d_dimension")]
    pub dimension: u8,
    /// Described as the network's time reference (`radalign.Sensor`).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub time_reference: bool,
    pub sigma_range_m: f64,
    pub sigma_azimuth_deg: f64,
    /// Elevation noise of 3-D sensors.
    #[serde(default = "d_sigma_elevation")]
    pub sigma_elevation_deg: f64,
    pub scan_period_s: f64,
    /// Instrumented slant range.
    pub max_range_m: f64,
    #[serde(default = "d_min_range")]
    pub min_range_m: f64,
    /// Lowest elevation seen, on the 4/3 Earth.
    #[serde(default = "d_min_elevation")]
    pub min_elevation_deg: f64,
    /// Detection probability per scan (the secondary channel for `cmb`).
    #[serde(default = "d_pd")]
    pub pd: f64,
    /// Primary channel detection probability of a `cmb` sensor.
    #[serde(default = "d_pd_primary")]
    pub pd_primary: f64,
    /// Mean number of false primary plots per scan (psr and cmb only).
    #[serde(default)]
    pub clutter_per_scan: f64,
    #[serde(default)]
    pub range_offset_m: f64,
    #[serde(default)]
    pub range_gain_ppm: f64,
    #[serde(default)]
    pub azimuth_bias_deg: f64,
    #[serde(default)]
    pub time_offset_ms: f64,
    /// Reception latency: plot (or sector end) to reception, true time.
    #[serde(default = "d_latency")]
    pub latency_ms: f64,
    /// Uniform extra delay on top of the latency, per message.
    #[serde(default = "d_jitter")]
    pub latency_jitter_ms: f64,
    #[serde(default = "d_messages")]
    pub messages: MessageMode,
    /// Sectors per scan in batch mode.
    #[serde(default = "d_sectors")]
    pub sectors: u32,
    /// Reported range resolution (ASTERIX-like quantisation).
    #[serde(default = "d_range_res")]
    pub range_resolution_m: f64,
    #[serde(default = "d_az_res")]
    pub azimuth_resolution_deg: f64,
    /// Antenna azimuth at the scenario start; drawn from the seed if absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub antenna_start_azimuth_deg: Option<f64>,
    /// The primary channel's resolution cell: two primary-only detections
    /// of one sector closer than this in range and in azimuth (the beam
    /// width) return one plot at their centroid. Absent: every target is
    /// resolved.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub resolution_cell: Option<ResolutionCell>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub bias_steps: Vec<BiasStep>,
}

/// Range and azimuth extent of a primary radar's resolution cell.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ResolutionCell {
    /// Pulse-length resolution (m).
    pub range_m: f64,
    /// 3 dB beam width (deg).
    pub azimuth_deg: f64,
}

/// The rectangle traffic flies in: a box in the ENU plane tangent at its
/// centre.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Area {
    pub center_lat_deg: f64,
    pub center_lon_deg: f64,
    pub width_km: f64,
    pub height_km: f64,
}

fn d_speed() -> [f64; 2] {
    [100.0, 280.0]
}
fn d_alt() -> [f64; 2] {
    [1500.0, 12500.0]
}
fn d_turn() -> [f64; 2] {
    [1.5, 3.0]
}
fn d_bank() -> f64 {
    45.0
}
fn d_climb() -> [f64; 2] {
    [5.0, 15.0]
}
fn d_leg() -> [f64; 2] {
    [60.0, 600.0]
}
fn d_level() -> [f64; 2] {
    [120.0, 1200.0]
}
fn d_flight() -> [f64; 2] {
    [1800.0, 10800.0]
}
fn d_departures() -> f64 {
    0.2
}
fn d_mode_s() -> f64 {
    0.9
}
fn d_no_xpdr() -> f64 {
    0.03
}

/// The air traffic: a steady number of aircraft in the air, each leaving
/// (area exit, end of flight) replaced by a new one entering.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Traffic {
    /// Aircraft in the air at any time.
    pub aircraft: u32,
    pub area: Area,
    #[serde(default = "d_speed")]
    pub speed_mps: [f64; 2],
    /// Cruise altitudes above the ellipsoid.
    #[serde(default = "d_alt")]
    pub altitude_m: [f64; 2],
    #[serde(default = "d_turn")]
    pub turn_rate_deg_s: [f64; 2],
    /// Coordinated turns: rate <= g tan(bank) / v.
    #[serde(default = "d_bank")]
    pub max_bank_deg: f64,
    #[serde(default = "d_climb")]
    pub climb_rate_mps: [f64; 2],
    /// Straight leg durations.
    #[serde(default = "d_leg")]
    pub leg_s: [f64; 2],
    /// Level segment durations between climbs and descents.
    #[serde(default = "d_level")]
    pub level_s: [f64; 2],
    /// Planned time in the area of a new aircraft.
    #[serde(default = "d_flight")]
    pub flight_s: [f64; 2],
    /// Share of new aircraft that take off inside the area (climbing from
    /// low altitude) instead of entering across its edge.
    #[serde(default = "d_departures")]
    pub departures_fraction: f64,
    /// Share of transponder-equipped aircraft with a Mode S address.
    #[serde(default = "d_mode_s")]
    pub mode_s_fraction: f64,
    /// Share of aircraft without a transponder (primary radar only).
    #[serde(default = "d_no_xpdr")]
    pub no_transponder_fraction: f64,
    /// Formations flying on top of the independent aircraft.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub formations: Option<Formations>,
}

fn d_f_size() -> [u32; 2] {
    [2, 4]
}
fn d_f_spacing() -> [f64; 2] {
    [0.5, 2.0]
}
fn d_f_joining() -> f64 {
    0.3
}
fn d_f_join_distance() -> [f64; 2] {
    [4.0, 8.0]
}
fn d_f_closing() -> [f64; 2] {
    [15.0, 30.0]
}
fn d_f_split() -> [f64; 2] {
    [600.0, 2400.0]
}
fn d_f_no_xpdr() -> f64 {
    1.0
}
fn d_f_stack() -> f64 {
    60.0
}

/// Formations: a leader flying the traffic's plan and 1-3 wingmen keeping
/// station on it (0.5-2 NM), some joining from a few miles away, each
/// splitting off after a while to fly on alone. A formation whose leader
/// leaves is replaced by a new one, so `count` are in the air at any time;
/// the wingmen are not replaced.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Formations {
    /// Formations in the air at any time.
    pub count: u32,
    /// Aircraft per formation, leader included (2-8).
    #[serde(default = "d_f_size")]
    pub size: [u32; 2],
    /// Distance of a wingman's station from the leader (NM).
    #[serde(default = "d_f_spacing")]
    pub spacing_nm: [f64; 2],
    /// Height of a wingman's station above or below the leader, at most (m).
    #[serde(default = "d_f_stack")]
    pub stack_m: f64,
    /// Share of wingmen that join from afar instead of starting in station.
    #[serde(default = "d_f_joining")]
    pub joining_fraction: f64,
    /// Where a joining wingman starts: this far from its station (NM),
    /// behind the leader's beam.
    #[serde(default = "d_f_join_distance")]
    pub join_distance_nm: [f64; 2],
    /// A joining wingman's speed towards its station (m/s); the leader
    /// flies straight until every wingman is in station.
    #[serde(default = "d_f_closing")]
    pub closing_speed_mps: [f64; 2],
    /// Time in station before a wingman splits off (s).
    #[serde(default = "d_f_split")]
    pub split_after_s: [f64; 2],
    /// Share of formations without transponders (seen by primary radar
    /// only); the others squawk like the traffic.
    #[serde(default = "d_f_no_xpdr")]
    pub no_transponder_fraction: f64,
}

impl Formations {
    fn validate(&self) -> Result<(), ScenarioError> {
        if self.count > 10_000 {
            return Err(invalid("traffic.formations.count", "at most 10000"));
        }
        let [lo, hi] = self.size;
        if !(2..=8).contains(&lo) || !(2..=8).contains(&hi) || lo > hi {
            return Err(invalid(
                "traffic.formations.size",
                format!("[{lo}, {hi}] must be an ordered interval within [2, 8]"),
            ));
        }
        interval("traffic.formations.spacing_nm", self.spacing_nm, 0.05, 20.0)?;
        in_range("traffic.formations.stack_m", self.stack_m, 0.0, 1000.0)?;
        in_range(
            "traffic.formations.joining_fraction",
            self.joining_fraction,
            0.0,
            1.0,
        )?;
        interval(
            "traffic.formations.join_distance_nm",
            self.join_distance_nm,
            0.1,
            50.0,
        )?;
        interval(
            "traffic.formations.closing_speed_mps",
            self.closing_speed_mps,
            1.0,
            200.0,
        )?;
        interval(
            "traffic.formations.split_after_s",
            self.split_after_s,
            1.0,
            1.0e6,
        )?;
        in_range(
            "traffic.formations.no_transponder_fraction",
            self.no_transponder_fraction,
            0.0,
            1.0,
        )
    }
}

fn d_baro_mean() -> f64 {
    40.0
}
fn d_baro_amp() -> f64 {
    25.0
}
fn d_baro_wave() -> f64 {
    900.0
}

/// Geometric-minus-barometric altitude: a smooth regional field, so Mode C
/// differs from the true height by tens of metres.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Baro {
    #[serde(default = "d_baro_mean")]
    pub mean_m: f64,
    #[serde(default = "d_baro_amp")]
    pub amplitude_m: f64,
    #[serde(default = "d_baro_wave")]
    pub wavelength_km: f64,
}

impl Default for Baro {
    fn default() -> Self {
        Baro {
            mean_m: d_baro_mean(),
            amplitude_m: d_baro_amp(),
            wavelength_km: d_baro_wave(),
        }
    }
}

fn d_zstd() -> u32 {
    9
}
fn d_chunk() -> u64 {
    4 << 20
}
fn d_rows() -> usize {
    1 << 18
}

/// Output tuning (affects bytes, never content).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputSpec {
    #[serde(default = "d_zstd")]
    pub zstd_level: u32,
    /// Target uncompressed MCAP chunk size, bytes.
    #[serde(default = "d_chunk")]
    pub chunk_size: u64,
    /// Rows per truth_tracks.parquet row group.
    #[serde(default = "d_rows")]
    pub truth_row_group: usize,
}

impl Default for OutputSpec {
    fn default() -> Self {
        OutputSpec {
            zstd_level: d_zstd(),
            chunk_size: d_chunk(),
            truth_row_group: d_rows(),
        }
    }
}

pub const SCENARIO_FORMAT: &str = "radalign.scenario/1";

/// A whole scenario file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    pub format: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    pub seed: u64,
    /// UTC, `YYYY-MM-DDTHH:MM:SS[.fff]Z`.
    pub start_time: String,
    pub duration_s: f64,
    pub sensors: Vec<SensorSpec>,
    pub traffic: Traffic,
    #[serde(default)]
    pub baro: Baro,
    #[serde(default)]
    pub output: OutputSpec,
}

impl Scenario {
    pub fn from_json(text: &str) -> Result<Scenario, ScenarioError> {
        let s: Scenario = serde_json::from_str(text)?;
        s.validate()?;
        Ok(s)
    }

    /// Start time, ns since the Unix epoch.
    pub fn start_time_ns(&self) -> Result<i64, ScenarioError> {
        crate::util::parse_utc_ns(&self.start_time).ok_or_else(|| {
            invalid(
                "start_time",
                format!("{:?} is not YYYY-MM-DDTHH:MM:SS[.f]Z", self.start_time),
            )
        })
    }

    pub fn validate(&self) -> Result<(), ScenarioError> {
        if self.format != SCENARIO_FORMAT {
            return Err(invalid(
                "format",
                format!("is {:?}, must be {SCENARIO_FORMAT:?}", self.format),
            ));
        }
        self.start_time_ns()?;
        pos("duration_s", self.duration_s)?;
        if self.duration_s > 40.0 * 86400.0 {
            return Err(invalid("duration_s", "must be at most 40 days"));
        }
        if self.sensors.is_empty() {
            return Err(invalid("sensors", "at least one sensor is needed"));
        }
        if self.sensors.len() > 1000 {
            return Err(invalid("sensors", "at most 1000 sensors"));
        }
        let mut ids: Vec<&str> = self.sensors.iter().map(|s| s.id.as_str()).collect();
        ids.sort_unstable();
        if let Some(w) = ids.windows(2).find(|w| w[0] == w[1]) {
            return Err(invalid(
                "sensors",
                format!("sensor id {:?} given twice", w[0]),
            ));
        }
        for s in &self.sensors {
            s.validate()?;
        }
        self.traffic.validate()?;
        let b = &self.baro;
        finite("baro.mean_m", b.mean_m)?;
        finite("baro.amplitude_m", b.amplitude_m)?;
        pos("baro.wavelength_km", b.wavelength_km)?;
        let o = &self.output;
        if o.zstd_level > 22 {
            return Err(invalid("output.zstd_level", "must be 0-22"));
        }
        if o.chunk_size < 1024 {
            return Err(invalid("output.chunk_size", "must be at least 1024"));
        }
        if o.truth_row_group == 0 {
            return Err(invalid("output.truth_row_group", "must be > 0"));
        }
        Ok(())
    }
}

fn finite(field: &str, v: f64) -> Result<(), ScenarioError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(invalid(field, format!("{v} is not a finite number")))
    }
}

fn pos(field: &str, v: f64) -> Result<(), ScenarioError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(invalid(field, format!("{v} must be > 0")))
    }
}

fn in_range(field: &str, v: f64, lo: f64, hi: f64) -> Result<(), ScenarioError> {
    if v.is_finite() && (lo..=hi).contains(&v) {
        Ok(())
    } else {
        Err(invalid(field, format!("{v} must be in [{lo}, {hi}]")))
    }
}

fn interval(field: &str, v: [f64; 2], lo: f64, hi: f64) -> Result<(), ScenarioError> {
    in_range(field, v[0], lo, hi)?;
    in_range(field, v[1], lo, hi)?;
    if v[0] > v[1] {
        return Err(invalid(
            field,
            format!("[{}, {}] is not ordered", v[0], v[1]),
        ));
    }
    Ok(())
}

impl SensorSpec {
    pub fn validate(&self) -> Result<(), ScenarioError> {
        let f = |name: &str| format!("sensors[{}].{name}", self.id);
        validate_sensor_id(&self.id).map_err(|e| invalid("sensors[].id", e.to_string()))?;
        in_range(&f("lat_deg"), self.lat_deg, -89.0, 89.0)?;
        in_range(&f("lon_deg"), self.lon_deg, -180.0, 180.0)?;
        in_range(&f("alt_m"), self.alt_m, -500.0, 10_000.0)?;
        if self.dimension != 2 && self.dimension != 3 {
            return Err(invalid(f("dimension"), "must be 2 or 3"));
        }
        pos(&f("sigma_range_m"), self.sigma_range_m)?;
        pos(&f("sigma_azimuth_deg"), self.sigma_azimuth_deg)?;
        pos(&f("sigma_elevation_deg"), self.sigma_elevation_deg)?;
        in_range(&f("scan_period_s"), self.scan_period_s, 1.0, 60.0)?;
        in_range(&f("max_range_m"), self.max_range_m, 1000.0, 1_000_000.0)?;
        in_range(
            &f("min_range_m"),
            self.min_range_m,
            0.0,
            self.max_range_m * 0.5,
        )?;
        in_range(&f("min_elevation_deg"), self.min_elevation_deg, -10.0, 10.0)?;
        in_range(&f("pd"), self.pd, 0.0, 1.0)?;
        in_range(&f("pd_primary"), self.pd_primary, 0.0, 1.0)?;
        in_range(&f("clutter_per_scan"), self.clutter_per_scan, 0.0, 1.0e5)?;
        if self.clutter_per_scan > 0.0 && !self.kind.has_primary() {
            return Err(invalid(
                f("clutter_per_scan"),
                "only psr and cmb sensors have primary clutter",
            ));
        }
        in_range(&f("range_offset_m"), self.range_offset_m, -1.0e4, 1.0e4)?;
        in_range(&f("range_gain_ppm"), self.range_gain_ppm, -1.0e4, 1.0e4)?;
        in_range(&f("azimuth_bias_deg"), self.azimuth_bias_deg, -10.0, 10.0)?;
        in_range(&f("time_offset_ms"), self.time_offset_ms, -1.0e5, 1.0e5)?;
        in_range(&f("latency_ms"), self.latency_ms, 0.0, 60_000.0)?;
        in_range(
            &f("latency_jitter_ms"),
            self.latency_jitter_ms,
            0.0,
            10_000.0,
        )?;
        if !(1..=1024).contains(&self.sectors) {
            return Err(invalid(f("sectors"), "must be 1-1024"));
        }
        in_range(
            &f("range_resolution_m"),
            self.range_resolution_m,
            0.0,
            100.0,
        )?;
        in_range(
            &f("azimuth_resolution_deg"),
            self.azimuth_resolution_deg,
            0.0,
            1.0,
        )?;
        if let Some(a) = self.antenna_start_azimuth_deg {
            in_range(&f("antenna_start_azimuth_deg"), a, 0.0, 360.0)?;
        }
        if let Some(c) = self.resolution_cell {
            if !self.kind.has_primary() {
                return Err(invalid(
                    f("resolution_cell"),
                    "only psr and cmb sensors have a primary channel",
                ));
            }
            in_range(&f("resolution_cell.range_m"), c.range_m, 0.0, 10_000.0)?;
            in_range(&f("resolution_cell.azimuth_deg"), c.azimuth_deg, 0.0, 10.0)?;
        }
        let mut last = 0.0;
        for st in &self.bias_steps {
            in_range(&f("bias_steps[].at_s"), st.at_s, 0.0, 40.0 * 86400.0)?;
            if st.at_s < last {
                return Err(invalid(f("bias_steps"), "must be sorted by at_s"));
            }
            last = st.at_s;
            for (n, v) in [
                ("range_offset_m", st.range_offset_m),
                ("range_gain_ppm", st.range_gain_ppm),
                ("azimuth_bias_deg", st.azimuth_bias_deg),
                ("time_offset_ms", st.time_offset_ms),
            ] {
                if let Some(v) = v {
                    finite(&f(&format!("bias_steps[].{n}")), v)?;
                }
            }
        }
        Ok(())
    }
}

impl Traffic {
    pub fn validate(&self) -> Result<(), ScenarioError> {
        if self.aircraft > 200_000 {
            return Err(invalid("traffic.aircraft", "at most 200000"));
        }
        let a = &self.area;
        in_range("traffic.area.center_lat_deg", a.center_lat_deg, -80.0, 80.0)?;
        in_range(
            "traffic.area.center_lon_deg",
            a.center_lon_deg,
            -180.0,
            180.0,
        )?;
        in_range("traffic.area.width_km", a.width_km, 1.0, 5000.0)?;
        in_range("traffic.area.height_km", a.height_km, 1.0, 5000.0)?;
        interval("traffic.speed_mps", self.speed_mps, 10.0, 700.0)?;
        interval("traffic.altitude_m", self.altitude_m, 0.0, 20_000.0)?;
        interval("traffic.turn_rate_deg_s", self.turn_rate_deg_s, 0.1, 10.0)?;
        in_range("traffic.max_bank_deg", self.max_bank_deg, 5.0, 75.0)?;
        interval("traffic.climb_rate_mps", self.climb_rate_mps, 0.5, 50.0)?;
        interval("traffic.leg_s", self.leg_s, 1.0, 1.0e5)?;
        interval("traffic.level_s", self.level_s, 1.0, 1.0e5)?;
        interval("traffic.flight_s", self.flight_s, 1.0, 1.0e6)?;
        in_range(
            "traffic.departures_fraction",
            self.departures_fraction,
            0.0,
            1.0,
        )?;
        in_range("traffic.mode_s_fraction", self.mode_s_fraction, 0.0, 1.0)?;
        in_range(
            "traffic.no_transponder_fraction",
            self.no_transponder_fraction,
            0.0,
            1.0,
        )?;
        if let Some(f) = &self.formations {
            f.validate()?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn minimal() -> String {
        r#"{"format": "radalign.scenario/1", "seed": 1,
            "start_time": "2026-01-15T08:00:00Z", "duration_s": 60,
            "sensors": [{"id": "R1", "lat_deg": 50, "lon_deg": 8, "alt_m": 100,
                         "kind": "psr", "sigma_range_m": 50,
                         "sigma_azimuth_deg": 0.08, "scan_period_s": 5,
                         "max_range_m": 200000, "clutter_per_scan": 10}],
            "traffic": {"aircraft": 10, "area": {"center_lat_deg": 50,
                        "center_lon_deg": 8, "width_km": 300, "height_km": 300}}}"#
            .to_string()
    }

    #[test]
    fn defaults_and_validation() {
        let s = Scenario::from_json(&minimal()).unwrap();
        assert_eq!(s.sensors[0].sectors, 32);
        assert_eq!(s.sensors[0].messages, MessageMode::Batch);
        assert_eq!(s.traffic.speed_mps, [100.0, 280.0]);
        let bad = minimal().replace("\"kind\": \"psr\"", "\"kind\": \"ssr\"");
        let e = Scenario::from_json(&bad).unwrap_err().to_string();
        assert!(e.contains("clutter_per_scan"), "{e}");
        let bad = minimal().replace("\"R1\"", "\"R/1\"");
        assert!(Scenario::from_json(&bad).is_err());
        let bad = minimal().replace("\"seed\": 1", "\"seed\": 1, \"extra\": 2");
        assert!(Scenario::from_json(&bad).is_err());
        let bad = minimal().replace("\"duration_s\": 60", "\"duration_s\": -1");
        assert!(Scenario::from_json(&bad).is_err());
    }
}
