//! Comparing two reports (two software versions or two nights): per sensor
//! the change of every estimate against tolerances, sensors appearing or
//! vanishing, group membership and weak-link changes, tracking summary
//! changes; and, given two run folders, the plots whose association
//! changed (associations.parquet, compared by plot_id with a sorted
//! merge). Owns the diff result and its text; must not write files.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::model::{Estimate, Report};
use super::ReportError;
use crate::run_folder::for_each_batch;
use crate::run_folder::tables::associations;

pub const DIFF_FORMAT: &str = "radalign.diff/1";

/// What counts as "within tolerance". Defaults: 5 m, 20 ppm, 0.005 deg,
/// 5 ms per estimate; 0.01 absolute in the associated fraction; 5 % in the
/// track and confirmed-track counts; 1 % of common plots changing their
/// association (run folders only). An estimate's change is beyond only when
/// it also exceeds `significance_sigmas` times the two standard errors
/// combined (`sqrt(s_old^2 + s_new^2)`, the two estimates taken as
/// independent: right for two nights; for two versions on the same data it
/// is lenient, and `0` judges by the tolerance alone).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Tolerances {
    pub range_offset_m: f64,
    pub range_gain_ppm: f64,
    pub azimuth_bias_deg: f64,
    pub time_offset_ms: f64,
    pub associated_fraction: f64,
    pub tracks_relative: f64,
    pub changed_associations_fraction: f64,
    pub significance_sigmas: f64,
}

impl Default for Tolerances {
    fn default() -> Self {
        Tolerances {
            range_offset_m: 5.0,
            range_gain_ppm: 20.0,
            azimuth_bias_deg: 0.005,
            time_offset_ms: 5.0,
            associated_fraction: 0.01,
            tracks_relative: 0.05,
            changed_associations_fraction: 0.01,
            significance_sigmas: 3.0,
        }
    }
}

impl Tolerances {
    pub fn of(&self, e: Estimate) -> f64 {
        match e {
            Estimate::RangeOffset => self.range_offset_m,
            Estimate::RangeGain => self.range_gain_ppm,
            Estimate::AzimuthBias => self.azimuth_bias_deg,
            Estimate::TimeOffset => self.time_offset_ms,
        }
    }

    /// The standard error of a change between two estimates taken as
    /// independent, where both have one.
    pub fn change_sigma(sigma_a: Option<f64>, sigma_b: Option<f64>) -> Option<f64> {
        sigma_a.zip(sigma_b).map(|(a, b)| a.hypot(b))
    }

    /// A change is significant beyond `significance_sigmas` of its
    /// standard error; without one, it is taken as significant (the
    /// tolerance alone judges).
    pub fn significant(&self, change: f64, change_sigma: Option<f64>) -> bool {
        change_sigma.is_none_or(|sd| change.abs() > self.significance_sigmas * sd)
    }

    /// Beyond `e`'s tolerance and significant.
    pub fn beyond(&self, e: Estimate, change: f64, change_sigma: Option<f64>) -> bool {
        change.abs() > self.of(e) && self.significant(change, change_sigma)
    }

    /// Reads a tolerances JSON file; fields left out keep their defaults.
    pub fn load(path: &Path) -> Result<Tolerances, ReportError> {
        let file = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|e| ReportError::io(path, e))?;
        let t: Tolerances =
            serde_json::from_slice(&bytes).map_err(|e| ReportError::parse(&file, e.to_string()))?;
        let all = [
            ("range_offset_m", t.range_offset_m),
            ("range_gain_ppm", t.range_gain_ppm),
            ("azimuth_bias_deg", t.azimuth_bias_deg),
            ("time_offset_ms", t.time_offset_ms),
            ("associated_fraction", t.associated_fraction),
            ("tracks_relative", t.tracks_relative),
            (
                "changed_associations_fraction",
                t.changed_associations_fraction,
            ),
            ("significance_sigmas", t.significance_sigmas),
        ];
        for (name, v) in all {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ReportError::invalid(
                    &file,
                    format!("tolerance {name} is {v}, must be a finite number >= 0"),
                ));
            }
        }
        Ok(t)
    }
}

/// One side of the comparison.
pub struct Side {
    pub report: Report,
    /// The run folder, when the side was given as one.
    pub run_dir: Option<PathBuf>,
}

/// Loads a report.json file, a folder holding report.json, or a run folder
/// (run.json present; its report is built on the fly).
pub fn load_side(path: &Path) -> Result<Side, ReportError> {
    if path.is_dir() {
        if path.join("run.json").exists() {
            let data = super::build_report(path, &[])?;
            return Ok(Side {
                report: data.report,
                run_dir: Some(path.to_path_buf()),
            });
        }
        let p = path.join("report.json");
        if !p.exists() {
            return Err(ReportError::invalid(
                &path.display().to_string(),
                "folder holds neither run.json (a run folder) nor report.json".to_string(),
            ));
        }
        return load_side(&p);
    }
    let bytes = std::fs::read(path).map_err(|e| ReportError::io(path, e))?;
    Ok(Side {
        report: Report::from_json_bytes(&path.display().to_string(), &bytes)?,
        run_dir: None,
    })
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EstimateDiff {
    pub estimate: &'static str,
    pub old: Option<f64>,
    pub new: Option<f64>,
    pub change: Option<f64>,
    pub tolerance: f64,
    /// The two standard errors combined, where both are known.
    pub change_sigma: Option<f64>,
    /// `|change| > significance_sigmas * change_sigma` (true where
    /// `change_sigma` is unknown: the tolerance alone judges).
    pub significant: bool,
    /// Beyond the tolerance and significant (or an estimate appeared or
    /// vanished).
    pub beyond: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SensorDiff {
    pub id: String,
    /// "compared", "appeared" or "vanished".
    pub status: &'static str,
    pub estimates: Vec<EstimateDiff>,
    pub correctable_old: Option<bool>,
    pub correctable_new: Option<bool>,
    pub group_old: Option<String>,
    pub group_new: Option<String>,
    pub beyond: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GroupChange {
    pub sensors: Vec<String>,
    pub id: String,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GroupsDiff {
    /// Member sets present only in the old / new report.
    pub vanished: Vec<GroupChange>,
    pub appeared: Vec<GroupChange>,
    /// Same members, loosely_coupled flag changed: (members, old, new).
    pub coupling_changed: Vec<(Vec<String>, bool, bool)>,
    pub weak_links_vanished: Vec<[String; 2]>,
    pub weak_links_appeared: Vec<[String; 2]>,
    pub beyond: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FieldDiff {
    pub field: &'static str,
    pub old: f64,
    pub new: f64,
    pub change: f64,
    /// Absolute, or relative to old for counts; null when informational.
    pub tolerance: Option<f64>,
    pub beyond: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AssociationDiff {
    pub old_plots: u64,
    pub new_plots: u64,
    pub common_plots: u64,
    pub only_old: u64,
    pub only_new: u64,
    /// Distinct track ids in each file.
    pub old_tracks: u64,
    pub new_tracks: u64,
    pub changed_outcome: u64,
    /// Same outcome, but the plot left its old track's counterpart (old and
    /// new tracks matched one to one by mutual majority of common plots).
    pub changed_track: u64,
    /// Plots whose track id differs only by renumbering.
    pub renumbered: u64,
    pub changed_fraction: f64,
    pub tolerance: f64,
    pub beyond: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Diff {
    pub format: &'static str,
    /// Version of the radalign that ran each replay (or wrote the report
    /// when the report does not say).
    pub old_tool_version: String,
    pub new_tool_version: String,
    pub tolerances: Tolerances,
    pub within_tolerance: bool,
    pub sensors: Vec<SensorDiff>,
    pub groups: GroupsDiff,
    pub tracking: Vec<FieldDiff>,
    pub associations: Option<AssociationDiff>,
    /// One line per finding beyond tolerance, in report order.
    pub findings: Vec<String>,
}

fn sensor_diffs(
    old: &Report,
    new: &Report,
    tol: &Tolerances,
    findings: &mut Vec<String>,
) -> Vec<SensorDiff> {
    let ids: BTreeSet<&str> = old
        .sensors
        .iter()
        .chain(&new.sensors)
        .map(|s| s.id.as_str())
        .collect();
    let mut out = Vec::new();
    for id in ids {
        let (o, n) = (old.sensor(id), new.sensor(id));
        let status = match (o, n) {
            (Some(_), Some(_)) => "compared",
            (None, Some(_)) => "appeared",
            _ => "vanished",
        };
        let mut estimates = Vec::new();
        let mut beyond = status != "compared";
        if status != "compared" {
            findings.push(format!("sensor {id} {status}"));
        }
        if let (Some(o), Some(n)) = (o, n) {
            for ((e, ov, os), (_, nv, ns)) in o.estimates().into_iter().zip(n.estimates()) {
                let t = tol.of(e);
                let change = match (ov, nv) {
                    (Some(a), Some(b)) => Some(b - a),
                    _ => None,
                };
                let change_sigma = change.and(Tolerances::change_sigma(os, ns));
                let significant = change.is_none_or(|c| tol.significant(c, change_sigma));
                let b = match change {
                    Some(c) => tol.beyond(e, c, change_sigma),
                    None => ov.is_some() != nv.is_some(),
                };
                if b {
                    findings.push(match change {
                        Some(c) => format!(
                            "sensor {id} {}: {} -> {} {} (change {c:+.prec$}{}, tolerance {t})",
                            e.field(),
                            fmt_opt(ov),
                            fmt_opt(nv),
                            e.unit(),
                            change_sigma
                                .map(|sd| format!(" = {:.1} sigma", c.abs() / sd))
                                .unwrap_or_default(),
                            prec = e.decimals() + 1
                        ),
                        None => format!(
                            "sensor {id} {}: {} -> {} (estimate {})",
                            e.field(),
                            fmt_opt(ov),
                            fmt_opt(nv),
                            if ov.is_none() { "appeared" } else { "vanished" }
                        ),
                    });
                }
                beyond |= b;
                estimates.push(EstimateDiff {
                    estimate: e.field(),
                    old: ov,
                    new: nv,
                    change,
                    tolerance: t,
                    change_sigma,
                    significant,
                    beyond: b,
                });
            }
            if o.correctable != n.correctable {
                beyond = true;
                findings.push(format!(
                    "sensor {id} correctable: {} -> {}",
                    o.correctable, n.correctable
                ));
            }
        }
        out.push(SensorDiff {
            id: id.to_string(),
            status,
            estimates,
            correctable_old: o.map(|s| s.correctable),
            correctable_new: n.map(|s| s.correctable),
            group_old: o.and_then(|s| s.group.clone()),
            group_new: n.and_then(|s| s.group.clone()),
            beyond,
        });
    }
    out
}

fn fmt_opt(v: Option<f64>) -> String {
    v.map(|x| x.to_string())
        .unwrap_or_else(|| "null".to_string())
}

/// Groups are compared by their member sets: ids may be renumbered between
/// runs without anything having changed.
fn groups_diff(old: &Report, new: &Report, findings: &mut Vec<String>) -> GroupsDiff {
    let sets = |r: &Report| -> BTreeMap<Vec<String>, (String, bool)> {
        r.groups
            .iter()
            .map(|g| (g.sensors.clone(), (g.id.clone(), g.loosely_coupled)))
            .collect()
    };
    let (o, n) = (sets(old), sets(new));
    let mut d = GroupsDiff {
        vanished: Vec::new(),
        appeared: Vec::new(),
        coupling_changed: Vec::new(),
        weak_links_vanished: Vec::new(),
        weak_links_appeared: Vec::new(),
        beyond: false,
    };
    for (members, (id, loose)) in &o {
        match n.get(members) {
            None => {
                findings.push(format!("group {id} {{{}}} vanished", members.join(", ")));
                d.vanished.push(GroupChange {
                    sensors: members.clone(),
                    id: id.clone(),
                });
            }
            Some((_, nl)) if nl != loose => {
                findings.push(format!(
                    "group {{{}}} loosely_coupled: {loose} -> {nl}",
                    members.join(", ")
                ));
                d.coupling_changed.push((members.clone(), *loose, *nl));
            }
            Some(_) => {}
        }
    }
    for (members, (id, _)) in &n {
        if !o.contains_key(members) {
            findings.push(format!("group {id} {{{}}} appeared", members.join(", ")));
            d.appeared.push(GroupChange {
                sensors: members.clone(),
                id: id.clone(),
            });
        }
    }
    let links = |r: &Report| -> BTreeSet<[String; 2]> {
        r.groups
            .iter()
            .flat_map(|g| g.weak_links.iter().cloned())
            .collect()
    };
    let (ol, nl) = (links(old), links(new));
    for l in ol.difference(&nl) {
        findings.push(format!("weak link {}-{} vanished", l[0], l[1]));
        d.weak_links_vanished.push(l.clone());
    }
    for l in nl.difference(&ol) {
        findings.push(format!("weak link {}-{} appeared", l[0], l[1]));
        d.weak_links_appeared.push(l.clone());
    }
    d.beyond = !(d.vanished.is_empty()
        && d.appeared.is_empty()
        && d.coupling_changed.is_empty()
        && d.weak_links_vanished.is_empty()
        && d.weak_links_appeared.is_empty());
    d
}

fn tracking_diff(
    old: &Report,
    new: &Report,
    tol: &Tolerances,
    findings: &mut Vec<String>,
) -> Vec<FieldDiff> {
    let (o, n) = (&old.tracking, &new.tracking);
    let relative = |field: &'static str, a: u64, b: u64| {
        let (a, b) = (a as f64, b as f64);
        let beyond = if a == 0.0 {
            b != 0.0
        } else {
            ((b - a) / a).abs() > tol.tracks_relative
        };
        FieldDiff {
            field,
            old: a,
            new: b,
            change: b - a,
            tolerance: Some(tol.tracks_relative),
            beyond,
        }
    };
    let frac_change = n.associated_fraction - o.associated_fraction;
    let v = vec![
        FieldDiff {
            field: "plots",
            old: o.plots as f64,
            new: n.plots as f64,
            change: n.plots as f64 - o.plots as f64,
            tolerance: None,
            beyond: false,
        },
        relative("tracks", o.tracks, n.tracks),
        relative("confirmed_tracks", o.confirmed_tracks, n.confirmed_tracks),
        FieldDiff {
            field: "associated_fraction",
            old: o.associated_fraction,
            new: n.associated_fraction,
            change: frac_change,
            tolerance: Some(tol.associated_fraction),
            beyond: frac_change.abs() > tol.associated_fraction,
        },
    ];
    for f in &v {
        if f.beyond {
            findings.push(format!(
                "tracking {}: {} -> {} (tolerance {}{})",
                f.field,
                f.old,
                f.new,
                f.tolerance.unwrap_or(0.0),
                if f.field == "associated_fraction" {
                    ""
                } else {
                    " relative"
                }
            ));
        }
    }
    v
}

const OUTCOMES: [&str; 5] = [
    "associated",
    "initiated",
    "gated_out",
    "clutter",
    "conflict",
];

/// One plot's fate: (plot_id, track_id, outcome index into OUTCOMES).
type Fate = (u64, Option<u64>, u8);

/// associations.parquet sorted by plot_id; a plot listed twice is an error.
pub fn read_associations(path: &Path) -> Result<Vec<Fate>, ReportError> {
    let mut rows: Vec<Fate> = Vec::new();
    for_each_batch(path, |b| {
        let pid = b.col(associations::PLOT_ID)?;
        let tid = b.col(associations::TRACK_ID)?;
        let outcome = b.col(associations::OUTCOME)?;
        for r in 0..b.rows() {
            let o = outcome.str(r)?;
            let k = OUTCOMES.iter().position(|x| *x == o).ok_or_else(|| {
                ReportError::parquet(
                    b.file,
                    format!("row {}: unknown outcome {o:?}", b.first_row + r),
                )
            })?;
            rows.push((pid.u64(r)?, tid.opt_u64(r)?, k as u8));
        }
        Ok::<(), ReportError>(())
    })?;
    rows.sort_unstable();
    for w in rows.windows(2) {
        if w[0].0 == w[1].0 {
            return Err(ReportError::parquet(
                &path.display().to_string(),
                format!("plot_id {} listed twice", w[0].0),
            ));
        }
    }
    Ok(rows)
}

/// Calls `each` for every plot_id present in both sorted lists.
fn for_common(old: &[Fate], new: &[Fate], mut each: impl FnMut(&Fate, &Fate)) -> u64 {
    let (mut i, mut j, mut n) = (0, 0, 0u64);
    while i < old.len() && j < new.len() {
        match old[i].0.cmp(&new[j].0) {
            std::cmp::Ordering::Less => i += 1,
            std::cmp::Ordering::Greater => j += 1,
            std::cmp::Ordering::Equal => {
                each(&old[i], &new[j]);
                n += 1;
                i += 1;
                j += 1;
            }
        }
    }
    n
}

/// Sorted merge of two plot fate lists (each sorted by plot_id, unique):
/// two passes, so that memory stays at the two lists plus one pair per
/// common tracked plot.
pub fn association_diff(old: &[Fate], new: &[Fate], tol: f64) -> AssociationDiff {
    let mut pairs: Vec<(u64, u64)> = Vec::new();
    let n_common = for_common(old, new, |o, n| {
        if let (Some(a), Some(b)) = (o.1, n.1) {
            pairs.push((a, b));
        }
    });
    pairs.sort_unstable();
    // Tracks are matched one to one: an old and a new track are
    // counterparts when each holds most of the other's common plots (ties
    // to the smaller id: sorted order, strict >). A plot that stays with
    // its track's counterpart is unchanged; one that went elsewhere, or into
    // a track that merged two old ones, changed.
    let mut best: BTreeMap<u64, (u64, u64)> = BTreeMap::new();
    let mut best_old: BTreeMap<u64, (u64, u64)> = BTreeMap::new();
    for run in pairs.chunk_by(|x, y| x == y) {
        let ((a, b), n) = (run[0], run.len() as u64);
        let e = best.entry(a).or_insert((b, n));
        if n > e.1 {
            *e = (b, n);
        }
        let e = best_old.entry(b).or_insert((a, n));
        if n > e.1 {
            *e = (a, n);
        }
    }
    drop(pairs);
    let (mut changed_outcome, mut changed_track, mut renumbered) = (0u64, 0u64, 0u64);
    for_common(old, new, |&(_, ot, oo), &(_, nt, no)| {
        if oo != no {
            changed_outcome += 1;
            return;
        }
        match (ot, nt) {
            (Some(a), Some(b)) => {
                let matched = best.get(&a).map(|x| x.0) == Some(b)
                    && best_old.get(&b).map(|x| x.0) == Some(a);
                if !matched {
                    changed_track += 1;
                } else if a != b {
                    renumbered += 1;
                }
            }
            (None, None) => {}
            _ => changed_track += 1,
        }
    });
    let only_old = old.len() as u64 - n_common;
    let only_new = new.len() as u64 - n_common;
    let distinct = |v: &[Fate]| {
        v.iter()
            .filter_map(|f| f.1)
            .collect::<BTreeSet<u64>>()
            .len() as u64
    };
    let changed_fraction = if n_common == 0 {
        0.0
    } else {
        (changed_outcome + changed_track) as f64 / n_common as f64
    };
    AssociationDiff {
        old_plots: old.len() as u64,
        new_plots: new.len() as u64,
        common_plots: n_common,
        only_old,
        only_new,
        old_tracks: distinct(old),
        new_tracks: distinct(new),
        changed_outcome,
        changed_track,
        renumbered,
        changed_fraction,
        tolerance: tol,
        beyond: changed_fraction > tol,
    }
}

fn replay_version(r: &Report) -> String {
    r.run_tool.as_ref().unwrap_or(&r.tool).version.clone()
}

/// Compares two sides.
pub fn diff(old: &Side, new: &Side, tol: &Tolerances) -> Result<Diff, ReportError> {
    let mut findings = Vec::new();
    let sensors = sensor_diffs(&old.report, &new.report, tol, &mut findings);
    let groups = groups_diff(&old.report, &new.report, &mut findings);
    let tracking = tracking_diff(&old.report, &new.report, tol, &mut findings);
    let associations = match (&old.run_dir, &new.run_dir) {
        (Some(a), Some(b)) => {
            let oa = read_associations(&a.join("associations.parquet"))?;
            let na = read_associations(&b.join("associations.parquet"))?;
            let d = association_diff(&oa, &na, tol.changed_associations_fraction);
            if d.beyond {
                findings.push(format!(
                    "associations: {} of {} common plots changed ({:.2} %, tolerance {:.2} %)",
                    d.changed_outcome + d.changed_track,
                    d.common_plots,
                    100.0 * d.changed_fraction,
                    100.0 * d.tolerance
                ));
            }
            Some(d)
        }
        _ => None,
    };
    Ok(Diff {
        format: DIFF_FORMAT,
        old_tool_version: replay_version(&old.report),
        new_tool_version: replay_version(&new.report),
        tolerances: tol.clone(),
        within_tolerance: findings.is_empty(),
        sensors,
        groups,
        tracking,
        associations,
        findings,
    })
}

fn cell(v: Option<f64>, e: Estimate) -> String {
    let d = e.decimals();
    v.map(|x| format!("{x:+.d$}"))
        .unwrap_or_else(|| "—".to_string())
}

/// The diff as Markdown for people.
pub fn to_markdown(d: &Diff) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "# radalign diff\n\nOld: radalign {}, new: radalign {}. **{}**\n",
        d.old_tool_version,
        d.new_tool_version,
        if d.within_tolerance {
            "All within tolerance.".to_string()
        } else {
            format!("{} finding(s) beyond tolerance.", d.findings.len())
        }
    );
    if !d.findings.is_empty() {
        for f in &d.findings {
            let _ = writeln!(out, "- {}", super::markdown::md_esc_inline(f));
        }
        out.push('\n');
    }
    out.push_str("| sensor | status |");
    for e in Estimate::ALL {
        let _ = write!(out, " {} ({}) old → new |", e.label(), e.unit());
    }
    out.push_str("\n|---|---|---:|---:|---:|---:|\n");
    for s in &d.sensors {
        let _ = write!(
            out,
            "| {} | {} |",
            s.id,
            if s.beyond { "**beyond**" } else { "ok" }
        );
        if s.estimates.is_empty() {
            let _ = writeln!(out, " {} | | | |", s.status);
            continue;
        }
        for (e, x) in Estimate::ALL.iter().zip(&s.estimates) {
            let mark = if x.beyond { " ⚠" } else { "" };
            let z = match (x.change, x.change_sigma) {
                (Some(c), Some(sd)) if sd > 0.0 => format!(" ({:.1} σ)", c.abs() / sd),
                _ => String::new(),
            };
            let _ = write!(out, " {} → {}{z}{mark} |", cell(x.old, *e), cell(x.new, *e));
        }
        out.push('\n');
    }
    out.push_str("\n| tracking | old | new | change |\n|---|---:|---:|---:|\n");
    for f in &d.tracking {
        let mark = if f.beyond { " ⚠" } else { "" };
        let _ = writeln!(
            out,
            "| {} | {} | {} | {:+}{mark} |",
            f.field, f.old, f.new, f.change
        );
    }
    if let Some(a) = &d.associations {
        let _ = writeln!(
            out,
            "\nAssociations: {} common plots ({} only old, {} only new); {} changed outcome, {} changed track, {} renumbered only; {} → {} tracks.",
            a.common_plots, a.only_old, a.only_new, a.changed_outcome, a.changed_track, a.renumbered, a.old_tracks, a.new_tracks
        );
    }
    if d.associations.is_none() {
        out.push_str("\nAssociations not compared: that needs two run folders.\n");
    }
    let _ = writeln!(
        out,
        "\nTolerances: {} m, {} ppm, {} deg, {} ms, and beyond {} sigma of the two standard errors combined; associated fraction {}; track counts {} relative; changed associations {}.",
        d.tolerances.range_offset_m,
        d.tolerances.range_gain_ppm,
        d.tolerances.azimuth_bias_deg,
        d.tolerances.time_offset_ms,
        d.tolerances.significance_sigmas,
        d.tolerances.associated_fraction,
        d.tolerances.tracks_relative,
        d.tolerances.changed_associations_fraction
    );
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn fates(v: Vec<(u16, Option<u8>, u8)>) -> Vec<Fate> {
        let mut f: Vec<Fate> = v
            .into_iter()
            .map(|(p, t, o)| (p as u64, t.map(u64::from), o % 5))
            .collect();
        f.sort_unstable();
        f.dedup_by_key(|x| x.0);
        f
    }

    proptest! {
        #[test]
        fn association_diff_accounts_for_every_plot(
            a in proptest::collection::vec((0u16..300, proptest::option::of(0u8..20), 0u8..5), 0..200),
            b in proptest::collection::vec((0u16..300, proptest::option::of(0u8..20), 0u8..5), 0..200),
        ) {
            let (a, b) = (fates(a), fates(b));
            let d = association_diff(&a, &b, 0.01);
            prop_assert_eq!(d.common_plots + d.only_old, a.len() as u64);
            prop_assert_eq!(d.common_plots + d.only_new, b.len() as u64);
            prop_assert!(d.changed_outcome + d.changed_track + d.renumbered <= d.common_plots);
            prop_assert!((0.0..=1.0).contains(&d.changed_fraction));
            let same = association_diff(&a, &a, 0.0);
            prop_assert_eq!(same.changed_outcome + same.changed_track + same.renumbered, 0);
            // Renumbering every track changes nothing but the numbers.
            let shifted: Vec<Fate> = a.iter().map(|&(p, t, o)| (p, t.map(|t| t + 100), o)).collect();
            let r = association_diff(&a, &shifted, 0.0);
            prop_assert_eq!(r.changed_outcome + r.changed_track, 0);
            prop_assert!(!r.beyond);
        }
    }

    #[test]
    fn association_merge_counts() {
        // Old: track 1 holds plots 10..14, track 2 holds 20, 21.
        let old: Vec<Fate> = vec![
            (10, Some(1), 0),
            (11, Some(1), 0),
            (12, Some(1), 0),
            (13, Some(1), 0),
            (20, Some(2), 0),
            (21, Some(2), 0),
            (30, None, 3),
            (40, Some(2), 0),
            (60, Some(3), 0),
            (61, Some(3), 0),
            (70, Some(4), 0),
        ];
        // New: track 1 renumbered 7, plot 13 moved to track 8; 30 now
        // initiates; 40 gone; 50 new.
        let new: Vec<Fate> = vec![
            (10, Some(7), 0),
            (11, Some(7), 0),
            (12, Some(7), 0),
            (13, Some(8), 0),
            (20, Some(2), 0),
            (21, Some(2), 0),
            (30, Some(9), 1),
            (50, None, 3),
            // tracks 3 and 4 merged into 20: plot 70 changed association
            (60, Some(20), 0),
            (61, Some(20), 0),
            (70, Some(20), 0),
        ];
        let d = association_diff(&old, &new, 0.01);
        assert_eq!(d.common_plots, 10);
        assert_eq!(d.only_old, 1);
        assert_eq!(d.only_new, 1);
        assert_eq!(d.changed_outcome, 1);
        assert_eq!(d.changed_track, 2);
        assert_eq!(d.renumbered, 5);
        assert_eq!(d.old_tracks, 4);
        assert_eq!(d.new_tracks, 5);
        assert!((d.changed_fraction - 3.0 / 10.0).abs() < 1e-15);
        assert!(d.beyond);
        let same = association_diff(&old, &old, 0.0);
        assert_eq!(
            same.changed_outcome + same.changed_track + same.renumbered,
            0
        );
        assert!(!same.beyond);
    }
}
