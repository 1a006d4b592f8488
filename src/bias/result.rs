//! The final bias estimates (`BiasResult`), assembled from the control's
//! state into the run folder's bias files (their format is
//! `run_folder`'s: bias.json, bias_history.parquet, residual_cells.parquet).
//! Signs follow CONTRACT section 2: every estimate is the sensor's
//! systematic error, what maintenance must subtract.

use super::collect::{Collector, Memory, HEIGHT, NPAR};
use super::config::{BiasConfig, BiasError};
use super::graph::Group;
use super::spatial::{self, SpatialFit};
use crate::model::{BiasValues, SensorIdx};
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
    let col = &p.collector;
    let mem = if p.long { &col.long } else { &col.short };
    let links = Links::of(&p, mem);
    let fits = propagated_fits(&p, mem);
    let sensors = (0..n)
        .map(|i| sensor_estimate(&p, mem, &fits[i], &links, i))
        .collect();
    let groups = group_outs(&p);
    let pairs = pair_outs(&p, mem, t);
    let cells = finite_residual_cells(&p, mem);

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

/// The name a group has in the run files: numbered from 1 in the graph's
/// order, so the same run always names its groups the same.
fn group_id(g: usize) -> String {
    format!("G{}", g + 1)
}

/// Per sensor, where it sits in the overlap graph: what a missing estimate's
/// reason depends on.
struct Links {
    /// Index of the sensor's group.
    group_of: Vec<usize>,
    /// Whether the sensor touches a cut link.
    on_weak_link: Vec<bool>,
    /// Whether the sensor is in any pair.
    has_pair: Vec<bool>,
}

impl Links {
    fn of(p: &Parts, mem: &Memory) -> Links {
        let n = p.ids.len();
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
        Links {
            group_of,
            on_weak_link,
            has_pair,
        }
    }
}

/// Standard errors with the partners' uncertainty propagated (the
/// per-sensor fits treat the other sensors' estimates as exact). A joint
/// sigma only ever widens a fit's own.
fn propagated_fits(p: &Parts, mem: &Memory) -> Vec<SpatialFit> {
    let joint = spatial::propagated_sigmas(&mem.cells, &p.fits, p.t_ns, &p.cfg.fit, mem.tau_s);
    p.fits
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
        .collect()
}

/// A parameter's estimate and sigma in output units, or neither: a value
/// without its sigma (or from too little weight) must not look usable.
fn estimate(
    d: Option<(f64, f64)>,
    value: f64,
    scale: f64,
    enough: bool,
) -> (Option<f64>, Option<f64>) {
    match d {
        Some((delta, sigma)) if enough => {
            match (finite((value + delta) * scale), finite(sigma * scale)) {
                (Some(v), Some(s)) => (Some(v), Some(s)),
                _ => (None, None),
            }
        }
        _ => (None, None),
    }
}

/// The clock offset in ms, or neither value, for the same reason as
/// [`estimate`].
fn time_estimate(sol: Option<(f64, f64)>) -> (Option<f64>, Option<f64>) {
    match sol {
        Some((o, s)) => match (finite(o * 1e3), finite(s * 1e3)) {
            (Some(a), Some(b)) => (Some(a), Some(b)),
            _ => (None, None),
        },
        None => (None, None),
    }
}

/// Why a sensor is not correctable (None when it is): the first missing
/// piece, named so that maintenance knows whether more data would help.
fn reason(
    samples: u64,
    spatial_ok: bool,
    time_ok: bool,
    i: usize,
    links: &Links,
) -> Option<&'static str> {
    if samples == 0 && !links.has_pair[i] {
        Some("no overlap")
    } else if !spatial_ok {
        Some("too few samples")
    } else if !time_ok {
        if links.on_weak_link[i] {
            Some("loosely coupled")
        } else if links.has_pair[i] {
            Some("too few samples")
        } else {
            Some("no overlap")
        }
    } else {
        None
    }
}

/// Sensor `i`'s line of bias.json: the control's parameters plus the fit's
/// deltas, in CONTRACT units, with the reason when not correctable.
fn sensor_estimate(
    p: &Parts,
    mem: &Memory,
    fit: &SpatialFit,
    links: &Links,
    i: usize,
) -> SensorEstimate {
    let t = p.t_ns;
    let weight = mem.spatial_weight(i, t);
    let samples = p.collector.counts[i].spatial_samples;
    let enough = weight >= p.cfg.correction.min_weight;
    let par = p.params[i];
    let (ro, ros) = estimate(fit.range_offset_m, par[0], 1.0, enough);
    let (rg, rgs) = estimate(fit.range_gain_ppm, par[1], 1.0, enough);
    let (az, azs) = estimate(
        fit.azimuth_bias_rad,
        par[2],
        180.0 / std::f64::consts::PI,
        enough,
    );
    let (ho, hos) = estimate(fit.height_offset_m, par[HEIGHT], 1.0, enough);
    let (to, tos) = time_estimate(p.time_sol[i]);
    let spatial_ok = ro.is_some() && rg.is_some() && az.is_some();
    let reason = reason(samples, spatial_ok, to.is_some(), i, links);
    SensorEstimate {
        id: p.ids[i].clone(),
        values: BiasValues {
            range_offset_m: ro,
            range_offset_sigma_m: ros,
            range_gain_ppm: rg,
            range_gain_sigma_ppm: rgs,
            azimuth_bias_deg: az,
            azimuth_bias_sigma_deg: azs,
            time_offset_ms: to,
            time_offset_sigma_ms: tos,
        },
        height_offset_m: ho,
        height_offset_sigma_m: hos,
        group: Some(group_id(links.group_of[i])),
        correctable: reason.is_none(),
        samples: Some(samples),
        weight: Some(finite(weight).unwrap_or(0.0)),
        reason: reason.map(str::to_string),
    }
}

/// The groups by sensor id rather than index, weak links sorted, so the
/// file reads without the control's internal numbering.
fn group_outs(p: &Parts) -> Vec<GroupOut> {
    p.groups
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
        .collect()
}

/// Only pairs that had samples and whose figures are finite: JSON has no
/// NaN, and an empty pair says nothing about either clock.
fn pair_outs(p: &Parts, mem: &Memory, t: i64) -> Vec<PairOut> {
    mem.pairs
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
        .collect()
}

/// The residual cells, sensor by sensor, without those whose means are not
/// finite: such a cell has no residual to show.
fn finite_residual_cells(p: &Parts, mem: &Memory) -> Vec<ResidualCell> {
    let cfg = &p.cfg;
    let mut cells = Vec::new();
    for i in 0..p.ids.len() {
        for c in spatial::residual_cells(
            i as SensorIdx,
            &mem.cells[i],
            &p.params,
            cfg.collect.range_bin_m,
            cfg.collect.azimuth_bin_deg,
            p.t_ns,
            mem.tau_s,
        ) {
            if c.mean_range_residual_m.is_finite() && c.mean_azimuth_residual_deg.is_finite() {
                cells.push(c);
            }
        }
    }
    cells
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
