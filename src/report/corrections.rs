//! corrections.json / corrections.csv: per sensor the corrections that
//! maintenance should enter, in the units radar maintenance works in
//! (metres and 1/256 NM, ppm, degrees and 14-bit azimuth change pulses,
//! milliseconds), with standard errors, sample size and whether they are
//! recommended. Derived from the [`Report`] only; must not read files.

use serde::{Deserialize, Serialize};

use super::model::{Report, Tool};
use super::ReportError;

pub const CORRECTIONS_FORMAT: &str = "radalign.corrections/1";
/// Metres per nautical mile.
pub const METRES_PER_NM: f64 = 1852.0;
/// Range unit of ASTERIX and most radar consoles: 1/256 NM.
pub const METRES_PER_NM256: f64 = METRES_PER_NM / 256.0;
/// One azimuth change pulse of a 14-bit encoder: 360/16384 degrees.
pub const DEG_PER_ACP: f64 = 360.0 / 16384.0;
/// Default `--min-weight`: every correctable sensor is recommended.
pub const DEFAULT_MIN_WEIGHT: f64 = 0.0;

pub const SIGN_CONVENTION: &str = "Each value is the sensor's systematic error \
(CONTRACT section 2): reported range = (1 + range_gain_ppm*1e-6) * true range + \
range_offset_m; reported azimuth = true azimuth + azimuth_bias_deg; reported time = \
true time + time_offset_ms/1000. Maintenance SUBTRACTS it: corrected range = \
(reported - range_offset_m) / (1 + range_gain_ppm*1e-6), corrected azimuth = reported - \
azimuth_bias_deg, corrected time = reported - time_offset_ms/1000.";

pub const TIME_NOTE_ZERO_SUM: &str = "Time offsets are relative: within each group \
they sum to zero. Only differences between sensors of one group are meaningful.";

/// One sensor's corrections. Values are null where the estimate is.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SensorCorrection {
    pub id: String,
    pub group: Option<String>,
    pub correctable: bool,
    /// Correctable and weight >= min_weight: maintenance should apply it.
    pub recommended: bool,
    /// Why not recommended (null when recommended).
    pub reason: Option<String>,
    pub samples: Option<u64>,
    pub weight: Option<f64>,
    pub range_offset_m: Option<f64>,
    pub range_offset_sigma_m: Option<f64>,
    pub range_offset_nm256: Option<f64>,
    pub range_offset_sigma_nm256: Option<f64>,
    /// Nearest whole 1/256 NM step.
    pub range_offset_nm256_steps: Option<i64>,
    pub range_gain_ppm: Option<f64>,
    pub range_gain_sigma_ppm: Option<f64>,
    pub azimuth_bias_deg: Option<f64>,
    pub azimuth_bias_sigma_deg: Option<f64>,
    pub azimuth_bias_acp: Option<f64>,
    pub azimuth_bias_sigma_acp: Option<f64>,
    /// Nearest whole ACP.
    pub azimuth_bias_acp_steps: Option<i64>,
    pub time_offset_ms: Option<f64>,
    pub time_offset_sigma_ms: Option<f64>,
}

/// The whole corrections.json.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Corrections {
    pub format: String,
    pub tool: Tool,
    pub sign_convention: String,
    pub time_offsets: String,
    pub time_reference: Option<String>,
    pub units: Units,
    pub min_weight: f64,
    pub sensors: Vec<SensorCorrection>,
}

/// Unit definitions, spelled out in the file so that nobody guesses.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Units {
    pub range_offset_nm256: String,
    pub azimuth_bias_acp: String,
    pub range_gain_ppm: String,
    pub time_offset_ms: String,
}

fn steps(v: Option<f64>) -> Option<i64> {
    // Estimates are bounded far below i64 range; round half away from zero.
    v.map(|x| x.round() as i64)
}

/// Builds the corrections from a validated report.
pub fn corrections(report: &Report, min_weight: f64) -> Corrections {
    let sensors = report
        .sensors
        .iter()
        .map(|s| {
            let weight_ok = match s.weight {
                Some(w) => w >= min_weight,
                None => min_weight <= 0.0,
            };
            let recommended = s.correctable && weight_ok;
            let reason = if recommended {
                None
            } else if !s.correctable {
                Some(
                    s.reason
                        .clone()
                        .unwrap_or_else(|| "not correctable".to_string()),
                )
            } else {
                Some(match s.weight {
                    Some(w) => format!("weight {w} below --min-weight {min_weight}"),
                    None => format!("no weight reported; --min-weight is {min_weight}"),
                })
            };
            let nm256 = |v: Option<f64>| v.map(|m| m / METRES_PER_NM256);
            let acp = |v: Option<f64>| v.map(|d| d / DEG_PER_ACP);
            SensorCorrection {
                id: s.id.clone(),
                group: s.group.clone(),
                correctable: s.correctable,
                recommended,
                reason,
                samples: s.samples,
                weight: s.weight,
                range_offset_m: s.range_offset_m,
                range_offset_sigma_m: s.range_offset_sigma_m,
                range_offset_nm256: nm256(s.range_offset_m),
                range_offset_sigma_nm256: nm256(s.range_offset_sigma_m),
                range_offset_nm256_steps: steps(nm256(s.range_offset_m)),
                range_gain_ppm: s.range_gain_ppm,
                range_gain_sigma_ppm: s.range_gain_sigma_ppm,
                azimuth_bias_deg: s.azimuth_bias_deg,
                azimuth_bias_sigma_deg: s.azimuth_bias_sigma_deg,
                azimuth_bias_acp: acp(s.azimuth_bias_deg),
                azimuth_bias_sigma_acp: acp(s.azimuth_bias_sigma_deg),
                azimuth_bias_acp_steps: steps(acp(s.azimuth_bias_deg)),
                time_offset_ms: s.time_offset_ms,
                time_offset_sigma_ms: s.time_offset_sigma_ms,
            }
        })
        .collect();
    let time_offsets = match &report.time_reference {
        Some(r) => {
            format!("Time offsets are relative to sensor {r}, whose offset is zero by definition.")
        }
        None => TIME_NOTE_ZERO_SUM.to_string(),
    };
    Corrections {
        format: CORRECTIONS_FORMAT.to_string(),
        tool: Tool::this(),
        sign_convention: SIGN_CONVENTION.to_string(),
        time_offsets,
        time_reference: report.time_reference.clone(),
        units: Units {
            range_offset_nm256: "1/256 NM, 1 NM = 1852 m (7.234375 m)".to_string(),
            azimuth_bias_acp:
                "azimuth change pulses of a 14-bit encoder, 360/16384 deg (0.02197265625 deg)"
                    .to_string(),
            range_gain_ppm: "parts per million of slant range".to_string(),
            time_offset_ms: "milliseconds".to_string(),
        },
        min_weight,
        sensors,
    }
}

pub fn to_json_bytes(c: &Corrections) -> Result<Vec<u8>, ReportError> {
    // The report was validated finite; conversions of finite values by
    // finite constants stay finite, but check rather than trust.
    for s in &c.sensors {
        let vals = [
            s.range_offset_nm256,
            s.range_offset_sigma_nm256,
            s.azimuth_bias_acp,
            s.azimuth_bias_sigma_acp,
        ];
        if vals.iter().flatten().any(|v| !v.is_finite()) {
            return Err(ReportError::invalid(
                "corrections.json",
                format!("sensor {}: a converted value is not finite", s.id),
            ));
        }
    }
    let mut out = serde_json::to_vec_pretty(c)
        .map_err(|e| ReportError::invalid("corrections.json", e.to_string()))?;
    out.push(b'\n');
    Ok(out)
}

/// RFC 4180 quoting for a free-text field.
fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

fn num(v: Option<f64>) -> String {
    v.map(|x| x.to_string()).unwrap_or_default()
}

fn int<T: ToString>(v: Option<T>) -> String {
    v.map(|x| x.to_string()).unwrap_or_default()
}

pub const CSV_HEADER: &str = "id,group,correctable,recommended,reason,samples,weight,\
range_offset_m,range_offset_sigma_m,range_offset_nm256,range_offset_sigma_nm256,range_offset_nm256_steps,\
range_gain_ppm,range_gain_sigma_ppm,\
azimuth_bias_deg,azimuth_bias_sigma_deg,azimuth_bias_acp,azimuth_bias_sigma_acp,azimuth_bias_acp_steps,\
time_offset_ms,time_offset_sigma_ms";

/// corrections.csv: `#` comment lines with the sign convention and units,
/// then a header and one row per sensor; empty cells where null.
pub fn to_csv(c: &Corrections) -> String {
    let mut out = String::new();
    out.push_str(&format!("# {}\n", c.format));
    out.push_str(&format!("# sign convention: {}\n", c.sign_convention));
    out.push_str(&format!("# {}\n", c.time_offsets));
    out.push_str(&format!(
        "# units: nm256 = {}; acp = {}\n",
        c.units.range_offset_nm256, c.units.azimuth_bias_acp
    ));
    out.push_str(&format!(
        "# recommended = correctable and weight >= min_weight ({})\n",
        c.min_weight
    ));
    out.push_str(CSV_HEADER);
    out.push('\n');
    for s in &c.sensors {
        let row = [
            csv_field(&s.id),
            csv_field(s.group.as_deref().unwrap_or("")),
            s.correctable.to_string(),
            s.recommended.to_string(),
            csv_field(s.reason.as_deref().unwrap_or("")),
            int(s.samples),
            num(s.weight),
            num(s.range_offset_m),
            num(s.range_offset_sigma_m),
            num(s.range_offset_nm256),
            num(s.range_offset_sigma_nm256),
            int(s.range_offset_nm256_steps),
            num(s.range_gain_ppm),
            num(s.range_gain_sigma_ppm),
            num(s.azimuth_bias_deg),
            num(s.azimuth_bias_sigma_deg),
            num(s.azimuth_bias_acp),
            num(s.azimuth_bias_sigma_acp),
            int(s.azimuth_bias_acp_steps),
            num(s.time_offset_ms),
            num(s.time_offset_sigma_ms),
        ];
        out.push_str(&row.join(","));
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_constants() {
        assert_eq!(METRES_PER_NM256, 7.234375);
        assert_eq!(DEG_PER_ACP, 0.02197265625);
    }

    #[test]
    fn csv_quotes_free_text() {
        assert_eq!(csv_field("a,b"), "\"a,b\"");
        assert_eq!(csv_field("say \"x\""), "\"say \"\"x\"\"\"");
        assert_eq!(csv_field("plain"), "plain");
    }
}
