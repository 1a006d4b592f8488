//! The final bias estimates (`BiasResult`), assembled from the control's
//! state into the run folder's bias files (their format is
//! `run_folder`'s: bias.json, bias_history.parquet, residual_cells.parquet).
//! Signs follow CONTRACT section 2: every estimate is the sensor's
//! systematic error, what maintenance must subtract.

use super::collect::{Collector, HEIGHT, NPAR};
use super::config::{BiasConfig, BiasError};
use super::graph::Group;
use super::spatial::{self, SpatialFit};
use crate::model::SensorIdx;
use crate::run_folder::{self, BiasJson, GroupOut, PairOut, SensorEstimate, BIAS_FORMAT};
use std::path::Path;

/// One row of bias_history.parquet while the control runs.
pub type HistoryRow = run_folder::HistoryRow<SensorIdx>;
/// One row of residual_cells.parquet as the control computes it.
pub type ResidualCell = run_folder::ResidualCell<SensorIdx>;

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
            group: Some(group_id(group_of[i])),
            correctable: reason.is_none(),
            samples: Some(samples),
            weight: Some(finite(weight).unwrap_or(0.0)),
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
                algebraic_connectivity: Some(finite(grp.algebraic_connectivity).unwrap_or(0.0)),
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
                time_difference_ms: Some(finite(pa.current_difference(a, b, &p.params) * 1e3)?),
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

impl BiasResult {
    pub fn sensor(&self, id: &str) -> Option<&SensorEstimate> {
        self.json.sensor(id)
    }

    /// Writes bias.json, bias_history.parquet and residual_cells.parquet
    /// into `run_dir` (which must exist).
    pub fn write_run_files(&self, run_dir: &Path) -> Result<(), BiasError> {
        let id = |&s: &SensorIdx| self.ids[s as usize].as_str();
        run_folder::write_bias_json(run_dir, &self.json)?;
        run_folder::write_history(run_dir, &self.history, id)?;
        run_folder::write_cells(run_dir, &self.cells, id)?;
        Ok(())
    }
}
