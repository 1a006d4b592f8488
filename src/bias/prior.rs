//! Warm start of the bias control (`replay --bias-prior FILE`): loading and
//! validating a `bias.json` written by an earlier replay into per-sensor
//! prior estimates in the control's own parameter units. Owns only the file
//! reading and checking; how the prior is weighed against the data lives
//! in `control` (`BiasControl::with_prior`).
//!
//! Rules: the file must be a `radalign.bias/1` document of the bias.json
//! shape (docs/run-format.md); a sensor id the store does not know is a
//! warning and ignored; a sensor listed twice, a non-finite value or a
//! standard error that is not finite and > 0 is an error. A sensor whose
//! prior is not `correctable` (or lacks range offset or azimuth) gives no
//! prior and starts cold as without the option.

use super::collect::TIME;
use crate::run_folder::{BiasJson, BIAS_FORMAT};
use sha2::{Digest, Sha256};
use std::path::Path;

/// One sensor's prior: value and standard error per parameter, in the
/// control's units (range offset m, gain ppm, azimuth rad, -, minus clock
/// offset s); `None` where the prior has no estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorPrior {
    pub params: [Option<(f64, f64)>; super::collect::NPAR],
}

/// A loaded prior file.
#[derive(Debug, Clone, PartialEq)]
pub struct BiasPrior {
    /// The file's base name (what run.json records).
    pub file_name: String,
    /// SHA-256 of the file's bytes, lower-case hex.
    pub sha256: String,
    /// Per store sensor (`SensorIdx` order).
    pub sensors: Vec<Option<SensorPrior>>,
    /// Non-fatal findings (unknown sensor ids), for the user.
    pub warnings: Vec<String>,
}

#[derive(Debug, thiserror::Error)]
pub enum PriorError {
    #[error("bias prior {path}: cannot read: {reason}")]
    Read { path: String, reason: String },
    #[error("bias prior {path}: not a bias.json: {reason}")]
    Shape { path: String, reason: String },
    #[error("bias prior {path}: format is {found:?}, expected {BIAS_FORMAT:?}")]
    Format { path: String, found: String },
    #[error("bias prior {path}: sensor {id:?}: {reason}")]
    Sensor {
        path: String,
        id: String,
        reason: String,
    },
}

/// Reads `path` and maps its sensors onto `ids` (the store's sensor ids).
pub fn load(path: &Path, ids: &[String]) -> Result<BiasPrior, PriorError> {
    let shown = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| PriorError::Read {
        path: shown,
        reason: e.to_string(),
    })?;
    parse_file(path, &bytes, ids)
}

/// `load` on the bytes of `path` read earlier (a warm start whose prior
/// lies in a folder about to be cleared).
pub fn parse_file(path: &Path, bytes: &[u8], ids: &[String]) -> Result<BiasPrior, PriorError> {
    let mut prior = parse(bytes, &path.display().to_string(), ids)?;
    prior.file_name = crate::util::file_name_of(path);
    Ok(prior)
}

/// `load` on bytes already read; `shown` names the file in errors.
pub fn parse(bytes: &[u8], shown: &str, ids: &[String]) -> Result<BiasPrior, PriorError> {
    let sha256 = crate::util::hex(&Sha256::digest(bytes));
    let value: serde_json::Value =
        serde_json::from_slice(bytes).map_err(|e| PriorError::Shape {
            path: shown.to_string(),
            reason: format!("malformed JSON: {e}"),
        })?;
    match value.get("format") {
        Some(serde_json::Value::String(f)) if f == BIAS_FORMAT => {}
        Some(serde_json::Value::String(f)) => {
            return Err(PriorError::Format {
                path: shown.to_string(),
                found: f.clone(),
            })
        }
        _ => {
            return Err(PriorError::Shape {
                path: shown.to_string(),
                reason: "no \"format\" string".into(),
            })
        }
    }
    crate::run_folder::check_bias_members(&value).map_err(|reason| PriorError::Shape {
        path: shown.to_string(),
        reason,
    })?;
    let json: BiasJson = serde_json::from_value(value).map_err(|e| PriorError::Shape {
        path: shown.to_string(),
        reason: e.to_string(),
    })?;
    let mut sensors = vec![None; ids.len()];
    let mut seen = std::collections::BTreeSet::new();
    let mut warnings = Vec::new();
    for s in &json.sensors {
        let err = |reason: String| PriorError::Sensor {
            path: shown.to_string(),
            id: s.id.clone(),
            reason,
        };
        if !seen.insert(s.id.clone()) {
            return Err(err("listed twice".into()));
        }
        let pair = |name: &str,
                    v: Option<f64>,
                    sig: Option<f64>,
                    scale: f64|
         -> Result<Option<(f64, f64)>, PriorError> {
            match (v, sig) {
                (None, _) => Ok(None),
                (Some(v), Some(sg)) if v.is_finite() && sg.is_finite() && sg > 0.0 => {
                    Ok(Some((v * scale, sg * scale.abs())))
                }
                (Some(_), None) => Err(err(format!("{name} has no standard error"))),
                (Some(v), Some(sg)) => Err(err(format!(
                    "{name} = {v} with standard error {sg}: must be finite, error > 0"
                ))),
            }
        };
        let mut params = [None; super::collect::NPAR];
        params[0] = pair(
            "range_offset_m",
            s.values.range_offset_m,
            s.values.range_offset_sigma_m,
            1.0,
        )?;
        params[1] = pair(
            "range_gain_ppm",
            s.values.range_gain_ppm,
            s.values.range_gain_sigma_ppm,
            1.0,
        )?;
        params[2] = pair(
            "azimuth_bias_deg",
            s.values.azimuth_bias_deg,
            s.values.azimuth_bias_sigma_deg,
            std::f64::consts::PI / 180.0,
        )?;
        // The height error is a nuisance re-estimated from the data; the
        // clock parameter is minus the offset, in s.
        params[TIME] = pair(
            "time_offset_ms",
            s.values.time_offset_ms,
            s.values.time_offset_sigma_ms,
            -1e-3,
        )?;
        let Some(i) = ids.iter().position(|x| *x == s.id) else {
            warnings.push(format!(
                "bias prior {shown}: sensor {:?} is not in the store, ignored",
                s.id
            ));
            continue;
        };
        if s.correctable && params[0].is_some() && params[2].is_some() {
            sensors[i] = Some(SensorPrior { params });
        }
    }
    Ok(BiasPrior {
        file_name: shown.to_string(),
        sha256,
        sensors,
        warnings,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ids() -> Vec<String> {
        vec!["R1".into(), "R2".into()]
    }

    fn sensor(id: &str) -> serde_json::Value {
        serde_json::json!({
            "id": id, "range_offset_m": 120.0, "range_offset_sigma_m": 2.0,
            "range_gain_ppm": 250.0, "range_gain_sigma_ppm": 10.0,
            "azimuth_bias_deg": 0.12, "azimuth_bias_sigma_deg": 0.002,
            "time_offset_ms": 150.0, "time_offset_sigma_ms": 5.0,
            "height_offset_m": null, "height_offset_sigma_m": null,
            "group": "G1", "correctable": true, "samples": 1000, "weight": 500.0,
            "reason": null
        })
    }

    fn doc(sensors: Vec<serde_json::Value>) -> Vec<u8> {
        serde_json::to_vec(&serde_json::json!({
            "format": BIAS_FORMAT, "sensors": sensors, "groups": [], "pairs": [],
            "time_reference": null
        }))
        .unwrap()
    }

    #[test]
    fn valid_prior_maps_onto_the_store_and_converts_units() {
        let p = parse(&doc(vec![sensor("R2"), sensor("X9")]), "f.json", &ids()).unwrap();
        assert!(p.sensors[0].is_none());
        let s = p.sensors[1].unwrap();
        assert_eq!(s.params[0], Some((120.0, 2.0)));
        let (az, azs) = s.params[2].unwrap();
        assert!((az - 0.12f64.to_radians()).abs() < 1e-15);
        assert!((azs - 0.002f64.to_radians()).abs() < 1e-15);
        assert_eq!(s.params[TIME], Some((-0.15, 0.005)));
        assert_eq!(p.warnings.len(), 1);
        assert!(p.warnings[0].contains("X9"), "{:?}", p.warnings);
        assert_eq!(p.sha256.len(), 64);
    }

    #[test]
    fn uncorrectable_sensor_gives_no_prior() {
        let mut s = sensor("R1");
        s["correctable"] = false.into();
        let p = parse(&doc(vec![s]), "f.json", &ids()).unwrap();
        assert!(p.sensors.iter().all(Option::is_none));
    }

    fn err_of(bytes: &[u8]) -> String {
        parse(bytes, "night/bias.json", &ids())
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn bad_files_are_errors_naming_file_and_reason() {
        let e = err_of(b"{not json");
        assert!(
            e.contains("night/bias.json") && e.contains("malformed JSON"),
            "{e}"
        );
        let e = err_of(b"[1, 2]");
        assert!(e.contains("night/bias.json") && e.contains("format"), "{e}");
        let e = err_of(br#"{"format": "radalign.run/1"}"#);
        assert!(e.contains("radalign.run/1"), "{e}");
        // Right format, wrong shape.
        let e = err_of(br#"{"format": "radalign.bias/1", "sensors": 3}"#);
        assert!(e.contains("not a bias.json"), "{e}");
        let e = err_of(&doc(vec![sensor("R1"), sensor("R1")]));
        assert!(e.contains("\"R1\"") && e.contains("twice"), "{e}");
        let mut s = sensor("R1");
        s["range_offset_sigma_m"] = 0.0.into();
        let e = err_of(&doc(vec![s]));
        assert!(
            e.contains("range_offset_m") && e.contains("error > 0"),
            "{e}"
        );
        // Members are strict although the estimates are a flattened type.
        let mut s = sensor("R1");
        s["range_ofset_m"] = 1.0.into();
        let e = err_of(&doc(vec![s]));
        assert!(
            e.contains("sensors[0]") && e.contains("range_ofset_m"),
            "{e}"
        );
        let mut s = sensor("R1");
        s["time_offset_sigma_ms"] = serde_json::Value::Null;
        let e = err_of(&doc(vec![s]));
        assert!(e.contains("time_offset_ms has no standard error"), "{e}");
        let e = load(Path::new("/nonexistent/bias.json"), &ids())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("/nonexistent/bias.json") && e.contains("cannot read"),
            "{e}"
        );
    }
}
