//! corrections.json / corrections.csv: per sensor the corrections that
//! maintenance should enter, in the units radar maintenance works in
//! (metres and 1/256 NM, ppm, degrees and 14-bit azimuth change pulses,
//! milliseconds), with standard errors, sample size and, per parameter,
//! the action the [`ApplyRule`] recommends and why. Derived from the
//! [`Report`] only; must not read files.

use serde::{Deserialize, Serialize};

use super::model::{Estimate, Report, SensorReport, Tool};
use super::ReportError;

pub const CORRECTIONS_FORMAT: &str = "radalign.corrections/1";
/// Metres per nautical mile.
pub const METRES_PER_NM: f64 = 1852.0;
/// Range unit of ASTERIX and most radar consoles: 1/256 NM.
pub const METRES_PER_NM256: f64 = METRES_PER_NM / 256.0;
/// One azimuth change pulse of a 14-bit encoder: 360/16384 degrees.
pub const DEG_PER_ACP: f64 = 360.0 / 16384.0;
/// The action of a parameter whose correction is to be entered.
pub const APPLY: &str = "apply";

/// Default `--min-weight`: no sensor is held for its weight alone.
pub const DEFAULT_MIN_WEIGHT: f64 = 0.0;

/// When a parameter's correction is worth entering: its estimate is
/// significant (`|x| > significance_sigmas * sigma`, so that a correction
/// is not noise) and at least the parameter's maintenance threshold (so
/// that it changes something maintenance can enter). The thresholds'
/// defaults are one input step of the correction: one 1/256 NM of range,
/// one ACP of azimuth; a gain of 20 ppm moves a plot at 250 km by 5 m;
/// 10 ms moves an aircraft at 250 m/s by 2.5 m.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ApplyRule {
    pub significance_sigmas: f64,
    pub min_range_offset_m: f64,
    pub min_range_gain_ppm: f64,
    pub min_azimuth_bias_deg: f64,
    pub min_time_offset_ms: f64,
    /// A sensor whose bias-control weight is below this is held.
    pub min_weight: f64,
}

impl Default for ApplyRule {
    fn default() -> Self {
        ApplyRule {
            significance_sigmas: 3.0,
            min_range_offset_m: METRES_PER_NM256,
            min_range_gain_ppm: 20.0,
            min_azimuth_bias_deg: DEG_PER_ACP,
            min_time_offset_ms: 10.0,
            min_weight: DEFAULT_MIN_WEIGHT,
        }
    }
}

impl ApplyRule {
    /// The rule's numbers are finite and non-negative.
    pub fn validate(&self) -> Result<(), ReportError> {
        let fields = [
            ("significance_sigmas", self.significance_sigmas),
            ("min_range_offset_m", self.min_range_offset_m),
            ("min_range_gain_ppm", self.min_range_gain_ppm),
            ("min_azimuth_bias_deg", self.min_azimuth_bias_deg),
            ("min_time_offset_ms", self.min_time_offset_ms),
            ("min_weight", self.min_weight),
        ];
        for (name, v) in fields {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ReportError::invalid(
                    "options",
                    format!("{name} {v} is not a finite number >= 0"),
                ));
            }
        }
        Ok(())
    }

    fn threshold(&self, e: Estimate) -> f64 {
        match e {
            Estimate::RangeOffset => self.min_range_offset_m,
            Estimate::RangeGain => self.min_range_gain_ppm,
            Estimate::AzimuthBias => self.min_azimuth_bias_deg,
            Estimate::TimeOffset => self.min_time_offset_ms,
        }
    }

    /// The one-line statement of the rule the files and pages print.
    pub fn describe(&self) -> String {
        format!(
            "apply = estimated beyond {} sigma and at least the threshold \
             (range offset {} m, gain {} ppm, azimuth {} deg, clock {} ms; clocks only \
             against a time reference), sensor weight at least {}",
            self.significance_sigmas,
            self.min_range_offset_m,
            self.min_range_gain_ppm,
            self.min_azimuth_bias_deg,
            self.min_time_offset_ms,
            self.min_weight
        )
    }

    /// The action for one parameter of one sensor: `apply`, `within
    /// tolerance` (significant, below the threshold), `not significant`,
    /// `relative` (a clock in the zero-sum gauge), `reference` (the time
    /// reference's own clock) or `hold: <reason>`.
    fn action(
        &self,
        s: &SensorReport,
        e: Estimate,
        value: Option<f64>,
        sigma: Option<f64>,
        time_reference: Option<&str>,
    ) -> String {
        if e == Estimate::TimeOffset && time_reference == Some(s.id.as_str()) {
            return "reference".into();
        }
        let (Some(x), Some(sd)) = (value, sigma) else {
            let why = s.reason.as_deref().unwrap_or("not estimated");
            return format!("hold: {why}");
        };
        if let Some(w) = s.weight {
            if w < self.min_weight {
                return format!("hold: weight {w} below min_weight {}", self.min_weight);
            }
        } else if self.min_weight > 0.0 {
            return format!("hold: no weight reported, min_weight {}", self.min_weight);
        }
        if e == Estimate::TimeOffset && time_reference.is_none() {
            return "relative".into();
        }
        if x.abs() <= self.significance_sigmas * sd {
            "not significant".into()
        } else if x.abs() < self.threshold(e) {
            "within tolerance".into()
        } else {
            APPLY.into()
        }
    }
}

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
    /// At least one parameter's action is `apply`.
    pub recommended: bool,
    /// Why nothing is to be applied (null when something is).
    pub reason: Option<String>,
    /// Number of parameters whose action is `apply`.
    pub apply_count: u32,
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
    /// Per parameter the [`ApplyRule`]'s action.
    pub range_offset_action: String,
    pub range_gain_action: String,
    pub azimuth_bias_action: String,
    pub time_offset_action: String,
}

impl SensorCorrection {
    /// The four actions in [`Estimate::ALL`] order.
    pub fn actions(&self) -> [(Estimate, &str); 4] {
        [
            (Estimate::RangeOffset, self.range_offset_action.as_str()),
            (Estimate::RangeGain, self.range_gain_action.as_str()),
            (Estimate::AzimuthBias, self.azimuth_bias_action.as_str()),
            (Estimate::TimeOffset, self.time_offset_action.as_str()),
        ]
    }

    /// One line for a table: what to apply, or why nothing is.
    pub fn action_summary(&self) -> String {
        let apply: Vec<&str> = self
            .actions()
            .iter()
            .filter(|(_, a)| *a == APPLY)
            .map(|(e, _)| e.label())
            .collect();
        if !apply.is_empty() {
            format!("apply {}", apply.join(", "))
        } else {
            format!(
                "hold: {}",
                self.reason.as_deref().unwrap_or("no parameter to apply")
            )
        }
    }
}

/// The whole corrections.json.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Corrections {
    pub format: String,
    pub tool: Tool,
    /// The run the corrections come from (as in report.json).
    pub run_id: Option<String>,
    pub sign_convention: String,
    pub time_offsets: String,
    pub time_reference: Option<String>,
    pub units: Units,
    pub min_weight: f64,
    pub apply_rule: ApplyRule,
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
pub fn corrections(report: &Report, rule: &ApplyRule) -> Corrections {
    let reference = report.time_reference.as_deref();
    let sensors = report
        .sensors
        .iter()
        .map(|s| {
            let [a_r, a_g, a_a, a_t] = s
                .estimates()
                .map(|(e, v, sd)| rule.action(s, e, v, sd, reference));
            let apply_count = [&a_r, &a_g, &a_a, &a_t]
                .iter()
                .filter(|a| a.as_str() == APPLY)
                .count() as u32;
            let recommended = apply_count > 0;
            let reason = if recommended {
                None
            } else if !s.correctable {
                Some(
                    s.reason
                        .clone()
                        .unwrap_or_else(|| "not correctable".to_string()),
                )
            } else {
                let held = [&a_r, &a_g, &a_a, &a_t]
                    .into_iter()
                    .find_map(|a| a.strip_prefix("hold: "));
                Some(held.unwrap_or("no parameter to apply").to_string())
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
                range_offset_m: s.values.range_offset_m,
                range_offset_sigma_m: s.values.range_offset_sigma_m,
                range_offset_nm256: nm256(s.values.range_offset_m),
                range_offset_sigma_nm256: nm256(s.values.range_offset_sigma_m),
                range_offset_nm256_steps: steps(nm256(s.values.range_offset_m)),
                range_gain_ppm: s.values.range_gain_ppm,
                range_gain_sigma_ppm: s.values.range_gain_sigma_ppm,
                azimuth_bias_deg: s.values.azimuth_bias_deg,
                azimuth_bias_sigma_deg: s.values.azimuth_bias_sigma_deg,
                azimuth_bias_acp: acp(s.values.azimuth_bias_deg),
                azimuth_bias_sigma_acp: acp(s.values.azimuth_bias_sigma_deg),
                azimuth_bias_acp_steps: steps(acp(s.values.azimuth_bias_deg)),
                time_offset_ms: s.values.time_offset_ms,
                time_offset_sigma_ms: s.values.time_offset_sigma_ms,
                apply_count,
                range_offset_action: a_r,
                range_gain_action: a_g,
                azimuth_bias_action: a_a,
                time_offset_action: a_t,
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
        run_id: report.run_id.clone(),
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
        min_weight: rule.min_weight,
        apply_rule: rule.clone(),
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
time_offset_ms,time_offset_sigma_ms,\
apply_count,range_offset_action,range_gain_action,azimuth_bias_action,time_offset_action";

/// corrections.csv: `#` comment lines with the sign convention and units,
/// then a header and one row per sensor; empty cells where null.
pub fn to_csv(c: &Corrections) -> String {
    let mut out = String::new();
    out.push_str(&format!("# {}\n", c.format));
    if let Some(id) = &c.run_id {
        out.push_str(&format!("# run_id {id}\n"));
    }
    out.push_str(&format!("# sign convention: {}\n", c.sign_convention));
    out.push_str(&format!("# {}\n", c.time_offsets));
    out.push_str(&format!(
        "# units: nm256 = {}; acp = {}\n",
        c.units.range_offset_nm256, c.units.azimuth_bias_acp
    ));
    out.push_str(&format!(
        "# {}; recommended = at least one parameter to apply\n",
        c.apply_rule.describe()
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
            s.apply_count.to_string(),
            csv_field(&s.range_offset_action),
            csv_field(&s.range_gain_action),
            csv_field(&s.azimuth_bias_action),
            csv_field(&s.time_offset_action),
        ];
        out.push_str(&row.join(","));
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sensor(v: serde_json::Value) -> SensorReport {
        let mut base = serde_json::json!({
            "id": "R1", "plots": 1000, "associated_plots": 900,
            "range_offset_m": null, "range_offset_sigma_m": null,
            "range_gain_ppm": null, "range_gain_sigma_ppm": null,
            "azimuth_bias_deg": null, "azimuth_bias_sigma_deg": null,
            "time_offset_ms": null, "time_offset_sigma_ms": null,
            "group": "G1", "correctable": true, "weight": 500.0
        });
        for (k, x) in v.as_object().unwrap() {
            base[k] = x.clone();
        }
        serde_json::from_value(base).unwrap()
    }

    fn actions(s: &SensorReport, reference: Option<&str>, rule: &ApplyRule) -> [String; 4] {
        s.estimates()
            .map(|(e, v, sd)| rule.action(s, e, v, sd, reference))
    }

    /// Estimates of a sensor with nothing wrong (within their noise) are
    /// never to be applied, however correctable the sensor.
    #[test]
    fn noise_is_not_applied() {
        let s = sensor(serde_json::json!({
            "range_offset_m": -4.8, "range_offset_sigma_m": 4.1,
            "range_gain_ppm": 12.0, "range_gain_sigma_ppm": 9.0,
            "azimuth_bias_deg": 0.004, "azimuth_bias_sigma_deg": 0.002,
            "time_offset_ms": 25.2, "time_offset_sigma_ms": 6.2
        }));
        let a = actions(&s, None, &ApplyRule::default());
        assert_eq!(
            a,
            [
                "not significant",
                "not significant",
                "not significant",
                "relative"
            ]
        );
    }

    /// Significant but below the maintenance threshold: within tolerance;
    /// significant and beyond it: apply; a clock only against a reference.
    #[test]
    fn significance_and_threshold_both_decide() {
        let s = sensor(serde_json::json!({
            "id": "R2",
            "range_offset_m": 5.0, "range_offset_sigma_m": 0.5,
            "range_gain_ppm": -60.0, "range_gain_sigma_ppm": 5.0,
            "azimuth_bias_deg": -0.1057, "azimuth_bias_sigma_deg": 0.0026,
            "time_offset_ms": 78.9, "time_offset_sigma_ms": 3.0
        }));
        let rule = ApplyRule::default();
        assert_eq!(
            actions(&s, None, &rule),
            ["within tolerance", "apply", "apply", "relative"]
        );
        assert_eq!(actions(&s, Some("R1"), &rule)[3], "apply");
        assert_eq!(actions(&s, Some("R2"), &rule)[3], "reference");
        let strict = ApplyRule {
            significance_sigmas: 50.0,
            ..ApplyRule::default()
        };
        assert_eq!(actions(&s, Some("R1"), &strict)[2], "not significant");
    }

    /// A sensor held as a whole (its clock loosely coupled) still has its
    /// well-determined azimuth applied; the missing clock is held with the
    /// sensor's reason, and the sensor's summary names what to apply.
    #[test]
    fn a_held_parameter_does_not_hold_the_others() {
        let s = sensor(serde_json::json!({
            "correctable": false, "reason": "loosely coupled",
            "range_offset_m": 1.0, "range_offset_sigma_m": 2.0,
            "range_gain_ppm": 3.0, "range_gain_sigma_ppm": 5.0,
            "azimuth_bias_deg": -0.1057, "azimuth_bias_sigma_deg": 0.0026
        }));
        let rule = ApplyRule::default();
        let a = actions(&s, Some("R9"), &rule);
        assert_eq!(a[2], "apply");
        assert_eq!(a[3], "hold: loosely coupled");
        let report: Report = serde_json::from_value(serde_json::json!({
            "format": "radalign.report/1",
            "tool": {"name": "radalign", "version": "0"},
            "input": {"messages": 1, "plots": 1, "quarantined": 0},
            "sensors": [serde_json::to_value(&s).unwrap()],
            "groups": [], "pairs": [],
            "tracking": {"plots": 1, "tracks": 1, "confirmed_tracks": 1,
                         "associated_fraction": 1.0}
        }))
        .unwrap();
        let c = corrections(&report, &rule);
        assert!(c.sensors[0].recommended);
        assert_eq!(c.sensors[0].apply_count, 1);
        assert_eq!(c.sensors[0].action_summary(), "apply azimuth bias");
        let low = ApplyRule {
            min_weight: 1000.0,
            ..ApplyRule::default()
        };
        let c = corrections(&report, &low);
        assert!(!c.sensors[0].recommended);
        assert_eq!(c.sensors[0].reason.as_deref(), Some("loosely coupled"));
        assert!(c.sensors[0]
            .azimuth_bias_action
            .contains("below min_weight"));
    }

    #[test]
    fn rule_rejects_bad_numbers() {
        for bad in [f64::NAN, -1.0, f64::INFINITY] {
            let r = ApplyRule {
                significance_sigmas: bad,
                ..ApplyRule::default()
            };
            assert!(r.validate().is_err());
        }
        assert!(ApplyRule::default().validate().is_ok());
    }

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
