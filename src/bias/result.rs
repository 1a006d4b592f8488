//! The final bias estimates (`BiasResult`) and the three run-folder files
//! the bias control owns (docs/run-format.md): bias.json,
//! bias_history.parquet, residual_cells.parquet, each written atomically.
//! Signs follow CONTRACT section 2: every estimate is the sensor's
//! systematic error, what maintenance must subtract.

use super::collect::{Collector, HEIGHT, NPAR};
use super::config::{BiasConfig, BiasError};
use super::graph::Group;
use super::spatial::{self, ResidualCell, SpatialFit};
use crate::model::SensorIdx;
use arrow_array::{
    ArrayRef, Float64Array, RecordBatch, StringArray, TimestampNanosecondArray, UInt64Array,
};
use arrow_schema::{DataType, Field, Schema, TimeUnit};
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::sync::Arc;

/// One row of bias_history.parquet.
#[derive(Debug, Clone, PartialEq)]
pub struct HistoryRow {
    pub time_ns: i64,
    pub sensor: SensorIdx,
    pub range_offset_m: Option<f64>,
    pub range_gain_ppm: Option<f64>,
    pub azimuth_bias_deg: Option<f64>,
    pub time_offset_ms: Option<f64>,
    /// Standard errors of the short-memory fit behind each value, in the
    /// same units: the uncertainty of the online estimate at that time.
    pub range_offset_sigma_m: Option<f64>,
    pub range_gain_sigma_ppm: Option<f64>,
    pub azimuth_bias_sigma_deg: Option<f64>,
    pub time_offset_sigma_ms: Option<f64>,
}

/// What the control hands over at the end.
pub(crate) struct Parts {
    pub t_ns: i64,
    /// Whether the long-memory statistics were used.
    pub long: bool,
    pub ids: Vec<String>,
    pub cfg: BiasConfig,
    pub time_reference: Option<SensorIdx>,
    pub params: Vec<[f64; NPAR]>,
    pub fits: Vec<SpatialFit>,
    pub groups: Vec<Group>,
    pub edge_keys: Vec<(SensorIdx, SensorIdx)>,
    pub time_sol: Vec<Option<(f64, f64)>>,
    pub collector: Collector,
    pub history: Vec<HistoryRow>,
}

/// bias.json `sensors[]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SensorEstimate {
    pub id: String,
    pub range_offset_m: Option<f64>,
    pub range_offset_sigma_m: Option<f64>,
    pub range_gain_ppm: Option<f64>,
    pub range_gain_sigma_ppm: Option<f64>,
    pub azimuth_bias_deg: Option<f64>,
    pub azimuth_bias_sigma_deg: Option<f64>,
    pub time_offset_ms: Option<f64>,
    pub time_offset_sigma_ms: Option<f64>,
    /// Mode C height error of the targets this sensor sees (barometric
    /// minus true height, m; a nuisance of the range fit, never applied):
    /// mostly the regional pressure field near the site, common to every
    /// sensor there. Null where the data do not separate it.
    pub height_offset_m: Option<f64>,
    pub height_offset_sigma_m: Option<f64>,
    pub group: String,
    pub correctable: bool,
    pub samples: u64,
    pub weight: f64,
    pub reason: Option<String>,
}

/// bias.json `groups[]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroupOut {
    pub id: String,
    pub sensors: Vec<String>,
    pub algebraic_connectivity: f64,
    pub loosely_coupled: bool,
    pub weak_links: Vec<[String; 2]>,
}

/// bias.json `pairs[]`: `time_difference_ms` is the measured
/// `time_offset(a) - time_offset(b)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PairOut {
    pub a: String,
    pub b: String,
    pub weight: f64,
    pub common_tracks: u64,
    pub time_difference_ms: f64,
}

/// bias.json as a whole.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BiasJson {
    pub format: String,
    pub sensors: Vec<SensorEstimate>,
    pub groups: Vec<GroupOut>,
    pub pairs: Vec<PairOut>,
    pub time_reference: Option<String>,
}

pub const BIAS_FORMAT: &str = "radalign.bias/1";
/// `BIAS_FORMAT` as readers check it: the prefix, then a version they
/// accept up to.
pub const BIAS_FORMAT_PREFIX: &str = "radalign.bias/";
pub const BIAS_VERSION: u32 = 1;

/// Final estimates plus everything the run files need.
#[derive(Debug, Clone, PartialEq)]
pub struct BiasResult {
    pub json: BiasJson,
    pub ids: Vec<String>,
    pub history: Vec<HistoryRow>,
    pub cells: Vec<ResidualCell>,
}

fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

pub(crate) fn assemble(p: Parts) -> BiasResult {
    let n = p.ids.len();
    let t = p.t_ns;
    let cfg = &p.cfg;
    let col = &p.collector;
    let mem = if p.long { &col.long } else { &col.short };
    // Group of each sensor; which sensors touch a cut link.
    let mut group_of = vec![0usize; n];
    for (g, grp) in p.groups.iter().enumerate() {
        for &m in &grp.members {
            group_of[m] = g;
        }
    }
    let mut on_weak_link = vec![false; n];
    for grp in &p.groups {
        for &k in &grp.weak_links {
            let (a, b) = p.edge_keys[k];
            on_weak_link[a as usize] = true;
            on_weak_link[b as usize] = true;
        }
    }
    let mut has_pair = vec![false; n];
    for &(a, b) in mem.pairs.keys() {
        has_pair[a as usize] = true;
        has_pair[b as usize] = true;
    }
    let group_id = |g: usize| format!("G{}", g + 1);

    // Standard errors with the partners' uncertainty propagated (the
    // per-sensor fits treat the other sensors' estimates as exact).
    let joint = spatial::propagated_sigmas(&mem.cells, &p.fits, t, &cfg.fit_rules(mem.tau_s));
    let fits: Vec<SpatialFit> = p
        .fits
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let mut f = f.clone();
            if let Some(j) = joint.as_ref().map(|j| j[i]) {
                let set = |v: &mut Option<(f64, f64)>, s: Option<f64>| {
                    if let (Some(x), Some(s)) = (v.as_mut(), s) {
                        x.1 = x.1.max(s);
                    }
                };
                set(&mut f.range_offset_m, j[0]);
                set(&mut f.range_gain_ppm, j[1]);
                set(&mut f.azimuth_bias_rad, j[2]);
                set(&mut f.height_offset_m, j[3]);
            }
            f
        })
        .collect();
    let mut sensors = Vec::with_capacity(n);
    for i in 0..n {
        let fit = &fits[i];
        let weight = mem.spatial_weight(i, t);
        let samples = col.counts[i].spatial_samples;
        let enough = weight >= cfg.min_weight;
        let par = p.params[i];
        let est = |d: Option<(f64, f64)>, value: f64, scale: f64| -> (Option<f64>, Option<f64>) {
            match d {
                Some((delta, sigma)) if enough => {
                    match (finite((value + delta) * scale), finite(sigma * scale)) {
                        (Some(v), Some(s)) => (Some(v), Some(s)),
                        _ => (None, None),
                    }
                }
                _ => (None, None),
            }
        };
        let (ro, ros) = est(fit.range_offset_m, par[0], 1.0);
        let (rg, rgs) = est(fit.range_gain_ppm, par[1], 1.0);
        let (az, azs) = est(fit.azimuth_bias_rad, par[2], 180.0 / std::f64::consts::PI);
        let (ho, hos) = est(fit.height_offset_m, par[HEIGHT], 1.0);
        let (to, tos) = match p.time_sol[i] {
            Some((o, s)) => match (finite(o * 1e3), finite(s * 1e3)) {
                (Some(a), Some(b)) => (Some(a), Some(b)),
                _ => (None, None),
            },
            None => (None, None),
        };
        let spatial_ok = ro.is_some() && rg.is_some() && az.is_some();
        let reason = if samples == 0 && !has_pair[i] {
            Some("no overlap")
        } else if !spatial_ok {
            Some("too few samples")
        } else if to.is_none() {
            if on_weak_link[i] {
                Some("loosely coupled")
            } else if has_pair[i] {
                Some("too few samples")
            } else {
                Some("no overlap")
            }
        } else {
            None
        };
        sensors.push(SensorEstimate {
            id: p.ids[i].clone(),
            range_offset_m: ro,
            range_offset_sigma_m: ros,
            range_gain_ppm: rg,
            range_gain_sigma_ppm: rgs,
            azimuth_bias_deg: az,
            azimuth_bias_sigma_deg: azs,
            time_offset_ms: to,
            time_offset_sigma_ms: tos,
            height_offset_m: ho,
            height_offset_sigma_m: hos,
            group: group_id(group_of[i]),
            correctable: reason.is_none(),
            samples,
            weight: finite(weight).unwrap_or(0.0),
            reason: reason.map(str::to_string),
        });
    }

    let groups = p
        .groups
        .iter()
        .enumerate()
        .map(|(g, grp)| {
            let mut weak: Vec<[String; 2]> = grp
                .weak_links
                .iter()
                .map(|&k| {
                    let (a, b) = p.edge_keys[k];
                    [p.ids[a as usize].clone(), p.ids[b as usize].clone()]
                })
                .collect();
            weak.sort();
            GroupOut {
                id: group_id(g),
                sensors: grp.members.iter().map(|&m| p.ids[m].clone()).collect(),
                algebraic_connectivity: finite(grp.algebraic_connectivity).unwrap_or(0.0),
                loosely_coupled: grp.loosely_coupled(),
                weak_links: weak,
            }
        })
        .collect();

    let pairs = mem
        .pairs
        .iter()
        .filter(|(_, pa)| pa.samples > 0)
        .filter_map(|(&(a, b), pa)| {
            Some(PairOut {
                a: p.ids[a as usize].clone(),
                b: p.ids[b as usize].clone(),
                weight: finite(pa.weight_at(t, mem.tau_s))?,
                common_tracks: pa.common_tracks,
                time_difference_ms: finite(pa.current_difference(a, b, &p.params) * 1e3)?,
            })
        })
        .collect();

    let mut cells = Vec::new();
    for i in 0..n {
        for c in spatial::residual_cells(
            i as SensorIdx,
            &mem.cells[i],
            &p.params,
            cfg.range_bin_m,
            cfg.azimuth_bin_deg,
            t,
            mem.tau_s,
        ) {
            if c.mean_range_residual_m.is_finite() && c.mean_azimuth_residual_deg.is_finite() {
                cells.push(c);
            }
        }
    }

    BiasResult {
        json: BiasJson {
            format: BIAS_FORMAT.to_string(),
            sensors,
            groups,
            pairs,
            time_reference: p.time_reference.map(|r| p.ids[r as usize].clone()),
        },
        ids: p.ids,
        history: p.history,
        cells,
    }
}

fn werr(path: &Path, e: impl std::fmt::Display) -> BiasError {
    BiasError::Write {
        path: path.display().to_string(),
        reason: e.to_string(),
    }
}

fn write_parquet(path: &Path, batch: RecordBatch) -> Result<(), BiasError> {
    let props = parquet::file::properties::WriterProperties::builder()
        .set_compression(parquet::basic::Compression::ZSTD(
            parquet::basic::ZstdLevel::try_new(3).map_err(|e| werr(path, e))?,
        ))
        .build();
    crate::util::write_atomic_with(path, |w| {
        let mut writer = parquet::arrow::ArrowWriter::try_new(w, batch.schema(), Some(props))
            .map_err(std::io::Error::other)?;
        writer.write(&batch).map_err(std::io::Error::other)?;
        writer.close().map_err(std::io::Error::other)?;
        Ok(())
    })
    .map_err(|e| werr(path, e))
}

impl BiasResult {
    pub fn sensor(&self, id: &str) -> Option<&SensorEstimate> {
        self.json.sensors.iter().find(|s| s.id == id)
    }

    /// Writes bias.json, bias_history.parquet and residual_cells.parquet
    /// into `run_dir` (which must exist).
    pub fn write_run_files(&self, run_dir: &Path) -> Result<(), BiasError> {
        let path = run_dir.join("bias.json");
        let mut bytes = serde_json::to_vec_pretty(&self.json).map_err(|e| werr(&path, e))?;
        bytes.push(b'\n');
        crate::util::write_atomic(&path, &bytes).map_err(|e| werr(&path, e))?;

        let path = run_dir.join("bias_history.parquet");
        let h = &self.history;
        let schema = Arc::new(Schema::new(vec![
            Field::new(
                "time_ns",
                DataType::Timestamp(TimeUnit::Nanosecond, Some("UTC".into())),
                false,
            ),
            Field::new("sensor", DataType::Utf8, false),
            Field::new("range_offset_m", DataType::Float64, true),
            Field::new("range_gain_ppm", DataType::Float64, true),
            Field::new("azimuth_bias_deg", DataType::Float64, true),
            Field::new("time_offset_ms", DataType::Float64, true),
            Field::new("range_offset_sigma_m", DataType::Float64, true),
            Field::new("range_gain_sigma_ppm", DataType::Float64, true),
            Field::new("azimuth_bias_sigma_deg", DataType::Float64, true),
            Field::new("time_offset_sigma_ms", DataType::Float64, true),
        ]));
        let cols: Vec<ArrayRef> = vec![
            Arc::new(
                TimestampNanosecondArray::from_iter_values(h.iter().map(|r| r.time_ns))
                    .with_timezone("UTC"),
            ),
            Arc::new(StringArray::from_iter_values(
                h.iter().map(|r| self.ids[r.sensor as usize].as_str()),
            )),
            Arc::new(Float64Array::from_iter(h.iter().map(|r| r.range_offset_m))),
            Arc::new(Float64Array::from_iter(h.iter().map(|r| r.range_gain_ppm))),
            Arc::new(Float64Array::from_iter(
                h.iter().map(|r| r.azimuth_bias_deg),
            )),
            Arc::new(Float64Array::from_iter(h.iter().map(|r| r.time_offset_ms))),
            Arc::new(Float64Array::from_iter(
                h.iter().map(|r| r.range_offset_sigma_m),
            )),
            Arc::new(Float64Array::from_iter(
                h.iter().map(|r| r.range_gain_sigma_ppm),
            )),
            Arc::new(Float64Array::from_iter(
                h.iter().map(|r| r.azimuth_bias_sigma_deg),
            )),
            Arc::new(Float64Array::from_iter(
                h.iter().map(|r| r.time_offset_sigma_ms),
            )),
        ];
        let batch = RecordBatch::try_new(schema, cols).map_err(|e| werr(&path, e))?;
        write_parquet(&path, batch)?;

        let path = run_dir.join("residual_cells.parquet");
        let c = &self.cells;
        let schema = Arc::new(Schema::new(vec![
            Field::new("sensor", DataType::Utf8, false),
            Field::new("range_min_m", DataType::Float64, false),
            Field::new("range_max_m", DataType::Float64, false),
            Field::new("azimuth_min_deg", DataType::Float64, false),
            Field::new("azimuth_max_deg", DataType::Float64, false),
            Field::new("count", DataType::UInt64, false),
            Field::new("mean_range_residual_m", DataType::Float64, false),
            Field::new("mean_azimuth_residual_deg", DataType::Float64, false),
        ]));
        let f = |g: fn(&ResidualCell) -> f64| -> ArrayRef {
            Arc::new(Float64Array::from_iter_values(c.iter().map(g)))
        };
        let cols: Vec<ArrayRef> = vec![
            Arc::new(StringArray::from_iter_values(
                c.iter().map(|r| self.ids[r.sensor as usize].as_str()),
            )),
            f(|r| r.range_min_m),
            f(|r| r.range_max_m),
            f(|r| r.azimuth_min_deg),
            f(|r| r.azimuth_max_deg),
            Arc::new(UInt64Array::from_iter_values(c.iter().map(|r| r.count))),
            f(|r| r.mean_range_residual_m),
            f(|r| r.mean_azimuth_residual_deg),
        ];
        let batch = RecordBatch::try_new(schema, cols).map_err(|e| werr(&path, e))?;
        write_parquet(&path, batch)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_format_is_its_prefix_and_version() {
        assert_eq!(BIAS_FORMAT, format!("{BIAS_FORMAT_PREFIX}{BIAS_VERSION}"));
    }
}
