//! Helpers of the registration tests (`tests/registration_e2e.rs`,
//! `tests/registration_calibration.rs`): simulate a scenario and audit it
//! with the real binary, read the truth at the end of the night, and line
//! up every reported estimate with its truth, clocks centred per group the
//! way the report centres them.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use serde_json::Value;

/// One reported bias parameter: its report.json keys, the end-to-end
/// tolerance on its error and the smallest injected change that counts as
/// a step the report must find (about 5 sigma-equivalents).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Param {
    pub key: &'static str,
    pub sigma_key: &'static str,
    pub short: &'static str,
    pub unit: &'static str,
    pub tol: f64,
    pub step_min: f64,
}

pub(crate) const OFFSET: Param = Param {
    key: "range_offset_m",
    sigma_key: "range_offset_sigma_m",
    short: "offset",
    unit: "m",
    tol: 5.0,
    step_min: 30.0,
};
pub(crate) const GAIN: Param = Param {
    key: "range_gain_ppm",
    sigma_key: "range_gain_sigma_ppm",
    short: "gain",
    unit: "ppm",
    tol: 20.0,
    step_min: 60.0,
};
pub(crate) const AZIMUTH: Param = Param {
    key: "azimuth_bias_deg",
    sigma_key: "azimuth_bias_sigma_deg",
    short: "azimuth",
    unit: "deg",
    tol: 0.003,
    step_min: 0.02,
};
pub(crate) const CLOCK: Param = Param {
    key: "time_offset_ms",
    sigma_key: "time_offset_sigma_ms",
    short: "clock(rel)",
    unit: "ms",
    tol: 10.0,
    step_min: 40.0,
};
pub(crate) const PARAMS: [Param; 4] = [OFFSET, GAIN, AZIMUTH, CLOCK];

pub(crate) fn param_by_key(key: &str) -> Option<Param> {
    PARAMS.iter().copied().find(|p| p.key == key)
}

/// Wall-clock seconds of the two runs.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Timing {
    pub simulate_s: f64,
    pub audit_s: f64,
}

fn run(args: &[&str]) {
    let out = Command::new(env!("CARGO_BIN_EXE_radalign"))
        .args(args)
        .output()
        .expect("run radalign");
    assert!(
        out.status.success(),
        "radalign {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

pub(crate) fn json(path: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(path).expect("read")).expect("json")
}

pub(crate) fn preset(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("samples/scenarios")
        .join(name)
}

/// Writes `base` (a preset) changed by `edit` to `dir/scenario.json`.
pub(crate) fn variant(base: &str, dir: &Path, edit: impl FnOnce(&mut Value)) -> PathBuf {
    let mut sc = json(&preset(base));
    edit(&mut sc);
    std::fs::create_dir_all(dir).unwrap();
    let p = dir.join("scenario.json");
    std::fs::write(&p, serde_json::to_vec_pretty(&sc).unwrap()).unwrap();
    p
}

/// `simulate` then `audit` into `dir/sim` and `dir/audit`; returns the
/// report, the truth and the wall times.
pub(crate) fn simulate_and_audit(scenario: &Path, dir: &Path) -> (Value, Value, Timing) {
    let sim = dir.join("sim");
    let audit = dir.join("audit");
    let t0 = Instant::now();
    run(&[
        "simulate",
        "--scenario",
        scenario.to_str().unwrap(),
        "--out",
        sim.to_str().unwrap(),
    ]);
    let t1 = Instant::now();
    run(&[
        "audit",
        sim.join("recording.mcap").to_str().unwrap(),
        "--out",
        audit.to_str().unwrap(),
    ]);
    let t2 = Instant::now();
    (
        json(&audit.join("report.json")),
        json(&sim.join("truth.json")),
        Timing {
            simulate_s: (t1 - t0).as_secs_f64(),
            audit_s: (t2 - t1).as_secs_f64(),
        },
    )
}

pub(crate) fn sensors(report: &Value) -> &Vec<Value> {
    report["sensors"]
        .as_array()
        .expect("report.json has a sensors list")
}

pub(crate) fn truth_sensor<'a>(truth: &'a Value, id: &str) -> &'a Value {
    truth["sensors"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["id"] == id)
        .unwrap_or_else(|| panic!("no truth for {id}"))
}

/// A sensor's true bias `p` at the end of the night: the last entry of
/// truth.json's `bias_schedule` (`[at_s, state]` pairs), which is the
/// scenario value when the sensor has no steps.
pub(crate) fn truth_end(truth: &Value, id: &str, p: Param) -> f64 {
    let t = truth_sensor(truth, id);
    let last = t["bias_schedule"]
        .as_array()
        .and_then(|s| s.last())
        .map(|e| &e[1]);
    match last {
        Some(state) => state[p.key].as_f64().expect("bias_schedule value"),
        None => t[p.key].as_f64().expect("truth value"),
    }
}

/// One estimate next to its truth. For clocks both are centred over the
/// members of the sensor's report group that have a clock estimate
/// (`group_n` of them): the report's zero-sum convention.
#[derive(Debug, Clone)]
pub(crate) struct Row {
    pub sensor: String,
    pub param: Param,
    pub estimate: f64,
    pub truth: f64,
    pub sigma: Option<f64>,
    pub group_n: usize,
}

impl Row {
    pub(crate) fn err(&self) -> f64 {
        self.estimate - self.truth
    }
    /// err / sigma; NaN without a usable sigma.
    pub(crate) fn z(&self) -> f64 {
        match self.sigma {
            Some(s) if s > 0.0 && s.is_finite() => self.err() / s,
            _ => f64::NAN,
        }
    }
}

/// Every non-null estimate of every sensor of `report` next to the truth
/// at the end of the night. With `only_correctable`, sensors whose
/// `correctable` is not true are left out. Clocks of a group with fewer
/// than two estimates are left out (a lone relative clock says nothing).
pub(crate) fn rows(report: &Value, truth: &Value, only_correctable: bool) -> Vec<Row> {
    let all = sensors(report);
    let mut out = Vec::new();
    for s in all {
        let id = s["id"].as_str().unwrap();
        if only_correctable && s["correctable"] != true {
            continue;
        }
        for p in PARAMS {
            let Some(est) = s[p.key].as_f64() else {
                continue;
            };
            let sigma = s[p.sigma_key].as_f64();
            if p.key != CLOCK.key {
                out.push(Row {
                    sensor: id.to_string(),
                    param: p,
                    estimate: est,
                    truth: truth_end(truth, id, p),
                    sigma,
                    group_n: 1,
                });
                continue;
            }
            if s["group"].is_null() {
                continue;
            }
            let members: Vec<&Value> = all
                .iter()
                .filter(|m| m["group"] == s["group"] && m[p.key].as_f64().is_some())
                .collect();
            let n = members.len();
            if n < 2 {
                continue;
            }
            let mean_est = members
                .iter()
                .map(|m| m[p.key].as_f64().unwrap())
                .sum::<f64>()
                / n as f64;
            let mean_truth = members
                .iter()
                .map(|m| truth_end(truth, m["id"].as_str().unwrap(), p))
                .sum::<f64>()
                / n as f64;
            out.push(Row {
                sensor: id.to_string(),
                param: p,
                estimate: est - mean_est,
                truth: truth_end(truth, id, p) - mean_truth,
                sigma,
                group_n: n,
            });
        }
    }
    out
}

/// |x| <= tol; false for NaN (a missing sigma or value never passes).
pub(crate) fn within(x: f64, tol: f64) -> bool {
    x.abs() <= tol
}

fn fmt(v: f64, unit: &str) -> String {
    if v.is_nan() {
        return "-".to_string();
    }
    match unit {
        "deg" => format!("{v:.4}"),
        _ => format!("{v:.1}"),
    }
}

/// Prints the rows as a table to stderr, with the tolerance verdicts.
pub(crate) fn print_rows(title: &str, rows: &[Row]) {
    eprintln!("\n== {title}");
    eprintln!(
        "{:<8} {:<11} {:>10} {:>10} {:>9} {:>8} {:>7} {:>8}  verdict",
        "sensor", "parameter", "estimate", "truth", "error", "sigma", "err/sd", "tol"
    );
    for r in rows {
        let p = r.param;
        let z = r.z();
        let ok_err = within(r.err(), p.tol);
        let ok_z = within(z, 4.0);
        let verdict = match (ok_err, ok_z) {
            (true, true) => "ok".to_string(),
            (false, true) => "ERROR > tol".to_string(),
            (true, false) => "|z| > 4".to_string(),
            (false, false) => "ERROR > tol, |z| > 4".to_string(),
        };
        eprintln!(
            "{:<8} {:<11} {:>10} {:>10} {:>9} {:>8} {:>7} {:>8}  {verdict}",
            r.sensor,
            format!("{} {}", p.short, p.unit),
            fmt(r.estimate, p.unit),
            fmt(r.truth, p.unit),
            fmt(r.err(), p.unit),
            r.sigma.map_or("-".to_string(), |s| fmt(s, p.unit)),
            if z.is_nan() {
                "-".to_string()
            } else {
                format!("{z:.2}")
            },
            fmt(p.tol, p.unit),
        );
    }
}
