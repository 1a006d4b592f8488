//! Helpers shared by the simulator's end-to-end tests: run the real binary,
//! read its MCAP and truth back, and an independent geodesy (plain WGS-84
//! formulas, no radalign::geo) to regenerate plots from the truth.
#![allow(dead_code)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use arrow_array::{Array, BooleanArray, Float64Array, Int64Array, UInt16Array, UInt32Array};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use serde_json::Value;

pub(crate) const A: f64 = 6_378_137.0;
pub(crate) const F: f64 = 1.0 / 298.257_223_563;

pub(crate) fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_radalign")
}

/// Runs `radalign simulate` on a scenario text; panics with its stderr on
/// failure.
pub(crate) fn simulate(scenario: &str, dir: &Path, extra: &[&str]) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let sc = dir.join("scenario.json");
    std::fs::write(&sc, scenario).unwrap();
    let out = dir.join("out");
    let r = Command::new(bin())
        .arg("simulate")
        .arg("--scenario")
        .arg(&sc)
        .arg("--out")
        .arg(&out)
        .args(extra)
        .output()
        .unwrap();
    assert!(
        r.status.success(),
        "simulate failed: {}",
        String::from_utf8_lossy(&r.stderr)
    );
    out
}

#[derive(Debug, Clone)]
pub(crate) struct Msg {
    pub topic: String,
    pub schema_name: String,
    pub schema_encoding: String,
    pub schema_data: Vec<u8>,
    pub message_encoding: String,
    pub log_time: u64,
    pub publish_time: u64,
    pub sequence: u32,
    pub json: Value,
}

pub(crate) fn read_mcap(path: &Path) -> Vec<Msg> {
    let bytes = std::fs::read(path).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            let schema = m
                .channel
                .schema
                .as_ref()
                .expect("every channel has a schema");
            Msg {
                topic: m.channel.topic.clone(),
                schema_name: schema.name.clone(),
                schema_encoding: schema.encoding.clone(),
                schema_data: schema.data.to_vec(),
                message_encoding: m.channel.message_encoding.clone(),
                log_time: m.log_time,
                publish_time: m.publish_time,
                sequence: m.sequence,
                json: serde_json::from_slice(&m.data).unwrap(),
            }
        })
        .collect()
}

/// A plot with its sensor, from either message kind.
#[derive(Debug, Clone)]
pub(crate) struct PlotRec {
    pub sensor: String,
    pub time_ns: i64,
    pub range_m: f64,
    pub azimuth_deg: f64,
    pub height_m: Option<f64>,
    pub elevation_deg: Option<f64>,
    pub mode3a: Option<u16>,
    pub mode_s: Option<u32>,
}

pub(crate) fn plots_of(msgs: &[Msg]) -> Vec<PlotRec> {
    let mut out = Vec::new();
    let conv = |sensor: &str, p: &Value| PlotRec {
        sensor: sensor.to_string(),
        time_ns: p["time_ns"].as_i64().unwrap(),
        range_m: p["range_m"].as_f64().unwrap(),
        azimuth_deg: p["azimuth_deg"].as_f64().unwrap(),
        height_m: p.get("height_m").and_then(Value::as_f64),
        elevation_deg: p.get("elevation_deg").and_then(Value::as_f64),
        mode3a: p
            .get("mode3a")
            .and_then(Value::as_str)
            .map(|s| u16::from_str_radix(s, 8).unwrap()),
        mode_s: p
            .get("mode_s")
            .and_then(Value::as_str)
            .map(|s| u32::from_str_radix(s, 16).unwrap()),
    };
    for m in msgs {
        match m.schema_name.as_str() {
            "radalign.Plot" => out.push(conv(m.json["sensor"].as_str().unwrap(), &m.json)),
            "radalign.PlotBatch" => {
                let s = m.json["sensor"].as_str().unwrap();
                for p in m.json["plots"].as_array().unwrap() {
                    out.push(conv(s, p));
                }
            }
            _ => {}
        }
    }
    out
}

#[derive(Debug, Clone, Copy)]
pub(crate) struct TruthRow {
    pub time_ns: i64,
    pub lat: f64,
    pub lon: f64,
    pub alt: f64,
    pub vel: [f64; 3],
    pub mode3a: Option<u16>,
    pub mode_s: Option<u32>,
    pub turning: bool,
}

/// Truth tracks per target, sorted by time.
pub(crate) fn read_truth_tracks(path: &Path) -> BTreeMap<u32, Vec<TruthRow>> {
    let f = std::fs::File::open(path).unwrap();
    let reader = ParquetRecordBatchReaderBuilder::try_new(f)
        .unwrap()
        .build()
        .unwrap();
    let mut out: BTreeMap<u32, Vec<TruthRow>> = BTreeMap::new();
    for b in reader {
        let b = b.unwrap();
        let c = |n: &str| b.column_by_name(n).unwrap().clone();
        let f64c = |n: &str| {
            c(n).as_any()
                .downcast_ref::<Float64Array>()
                .unwrap()
                .clone()
        };
        let id = c("target_id")
            .as_any()
            .downcast_ref::<UInt32Array>()
            .unwrap()
            .clone();
        let t = c("time_ns")
            .as_any()
            .downcast_ref::<Int64Array>()
            .unwrap()
            .clone();
        let (lat, lon, alt) = (f64c("lat_deg"), f64c("lon_deg"), f64c("alt_m"));
        let (ve, vn, vu) = (
            f64c("vel_east_mps"),
            f64c("vel_north_mps"),
            f64c("vel_up_mps"),
        );
        let m3 = c("mode3a")
            .as_any()
            .downcast_ref::<UInt16Array>()
            .unwrap()
            .clone();
        let ms = c("mode_s")
            .as_any()
            .downcast_ref::<UInt32Array>()
            .unwrap()
            .clone();
        let turning = c("turning")
            .as_any()
            .downcast_ref::<BooleanArray>()
            .unwrap()
            .clone();
        for i in 0..b.num_rows() {
            out.entry(id.value(i)).or_default().push(TruthRow {
                time_ns: t.value(i),
                lat: lat.value(i),
                lon: lon.value(i),
                alt: alt.value(i),
                vel: [ve.value(i), vn.value(i), vu.value(i)],
                mode3a: m3.is_valid(i).then(|| m3.value(i)),
                mode_s: ms.is_valid(i).then(|| ms.value(i)),
                turning: turning.value(i),
            });
        }
    }
    for v in out.values_mut() {
        v.sort_by_key(|r| r.time_ns);
    }
    out
}

pub(crate) fn read_json(path: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

pub(crate) type V3 = [f64; 3];

pub(crate) fn ecef(lat: f64, lon: f64, h: f64) -> V3 {
    let e2 = F * (2.0 - F);
    let (sp, cp) = lat.to_radians().sin_cos();
    let (sl, cl) = lon.to_radians().sin_cos();
    let n = A / (1.0 - e2 * sp * sp).sqrt();
    [
        (n + h) * cp * cl,
        (n + h) * cp * sl,
        (n * (1.0 - e2) + h) * sp,
    ]
}

/// Rows of the ECEF -> ENU rotation at a point.
pub(crate) fn enu_basis(lat: f64, lon: f64) -> [V3; 3] {
    let (sp, cp) = lat.to_radians().sin_cos();
    let (sl, cl) = lon.to_radians().sin_cos();
    [
        [-sl, cl, 0.0],
        [-sp * cl, -sp * sl, cp],
        [cp * cl, cp * sl, sp],
    ]
}

pub(crate) fn dot(a: &V3, b: &V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// A sensor site for regenerating plots.
#[derive(Debug, Clone)]
pub(crate) struct Site {
    pub ecef: V3,
    pub basis: [V3; 3],
}

impl Site {
    pub(crate) fn new(lat: f64, lon: f64, alt: f64) -> Site {
        Site {
            ecef: ecef(lat, lon, alt),
            basis: enu_basis(lat, lon),
        }
    }
    /// (slant range m, azimuth deg [0, 360), elevation deg) of a point.
    pub(crate) fn polar(&self, p: &V3) -> (f64, f64, f64) {
        let d = [
            p[0] - self.ecef[0],
            p[1] - self.ecef[1],
            p[2] - self.ecef[2],
        ];
        let e = dot(&self.basis[0], &d);
        let n = dot(&self.basis[1], &d);
        let u = dot(&self.basis[2], &d);
        let r = (e * e + n * n + u * u).sqrt();
        (
            r,
            e.atan2(n).to_degrees().rem_euclid(360.0),
            u.atan2(e.hypot(n)).to_degrees(),
        )
    }
}

fn ecef_state(r: &TruthRow) -> (V3, V3) {
    let p = ecef(r.lat, r.lon, r.alt);
    let b = enu_basis(r.lat, r.lon);
    let mut v = [0.0; 3];
    for (i, vi) in v.iter_mut().enumerate() {
        *vi = b[0][i] * r.vel[0] + b[1][i] * r.vel[1] + b[2][i] * r.vel[2];
    }
    (p, v)
}

/// Cubic Hermite interpolation of a truth track in ECEF at `t_ns`, with the
/// interpolated altitude. None outside the track.
pub(crate) fn truth_at(track: &[TruthRow], t_ns: i64) -> Option<(V3, f64)> {
    let i = track.partition_point(|r| r.time_ns <= t_ns);
    if i == 0 {
        return None;
    }
    let r0 = &track[i - 1];
    if r0.time_ns == t_ns {
        return Some((ecef(r0.lat, r0.lon, r0.alt), r0.alt));
    }
    let r1 = track.get(i)?;
    let h = (r1.time_ns - r0.time_ns) as f64 * 1e-9;
    let s = (t_ns - r0.time_ns) as f64 * 1e-9 / h;
    let (p0, v0) = ecef_state(r0);
    let (p1, v1) = ecef_state(r1);
    let h00 = 2.0 * s * s * s - 3.0 * s * s + 1.0;
    let h10 = s * s * s - 2.0 * s * s + s;
    let h01 = -2.0 * s * s * s + 3.0 * s * s;
    let h11 = s * s * s - s * s;
    let mut p = [0.0; 3];
    for k in 0..3 {
        p[k] = h00 * p0[k] + h10 * h * v0[k] + h01 * p1[k] + h11 * h * v1[k];
    }
    Some((p, r0.alt + (r1.alt - r0.alt) * s))
}

/// Coverage as the scenario defines it, written out independently.
pub(crate) fn covered(
    slant: f64,
    hs: f64,
    ht: f64,
    re: f64,
    min_r: f64,
    max_r: f64,
    min_el: f64,
) -> (bool, bool, bool) {
    let in_range = slant >= min_r && slant <= max_r;
    let central = 2.0
        * ((slant * slant - (ht - hs).powi(2)) / (4.0 * (re + hs) * (re + ht)))
            .max(0.0)
            .sqrt()
            .asin();
    let kr = re * 4.0 / 3.0;
    let ground = central * re;
    let horizon_ground = kr * ((kr / (kr + hs.max(0.0))).acos() + (kr / (kr + ht.max(0.0))).acos());
    let above_horizon = ground <= horizon_ground;
    // Elevation on the 4/3 Earth from the law of cosines.
    let phi = ground / kr;
    let (a, b) = (kr + hs, kr + ht);
    let slant_k = (a * a + b * b - 2.0 * a * b * phi.cos()).sqrt();
    let sin_el = (b * b - a * a - slant_k * slant_k) / (2.0 * a * slant_k);
    let el_ok = sin_el.asin().to_degrees() >= min_el;
    (in_range, above_horizon, el_ok)
}

pub(crate) fn wrap180(x: f64) -> f64 {
    let y = (x + 180.0).rem_euclid(360.0) - 180.0;
    if y <= -180.0 {
        y + 360.0
    } else {
        y
    }
}

/// Mean and sample standard deviation.
pub(crate) fn mean_sd(x: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    let m = x.iter().sum::<f64>() / n;
    let v = x.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / (n - 1.0);
    (m, v.sqrt())
}
