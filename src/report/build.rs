//! Assembling the [`Report`] from a run folder's run.json and bias.json and
//! the store's sensor descriptions: merging by sensor id, normalising the
//! order (sensors, groups, pairs by id; pairs with a < b), and checking
//! that groups, pairs and sensors agree. Must not render or write.

use std::collections::{BTreeMap, BTreeSet};

use super::model::{
    GroupReport, InputSummary, OnlineEstimate, PairReport, RegistrationReport, Report,
    SensorReport, Tool, TrackingReport, REPORT_FORMAT,
};
use super::ReportError;
use crate::model::{BiasValues, Sensor, SensorKind};
use crate::registration::RegistrationJson;
use crate::run_folder::{counts_of, BiasJson, GroupOut, RunJson};

fn kind_name(k: SensorKind) -> &'static str {
    match k {
        SensorKind::Psr => "psr",
        SensorKind::Ssr => "ssr",
        SensorKind::Mssr => "mssr",
        SensorKind::Cmb => "cmb",
    }
}

/// Merges the replay's and the bias control's view of the run into the
/// report. `bias` is `None` when the run had no bias control output; every
/// estimate is then null. `bias_file` names bias.json in errors.
pub(super) fn assemble(
    run: &RunJson,
    bias: Option<&BiasJson>,
    registration: Option<&RegistrationJson>,
    bias_file: &str,
    sites: &[Sensor],
) -> Result<Report, ReportError> {
    let err = |reason: String| ReportError::invalid(bias_file, reason);
    let mut sensors = sensors_from_run(run, bias.is_some(), sites);

    let mut groups = Vec::new();
    let mut pairs = Vec::new();
    let mut time_reference = None;
    if let Some(bias) = bias {
        apply_bias(&mut sensors, bias, &err)?;
        if let Some(reg) = registration {
            apply_registration(&mut sensors, reg, &err)?;
        }
        groups = group_reports(bias, &sensors, &err)?;
        check_group_membership(&sensors, &groups, &err)?;
        pairs = pair_reports(bias, &sensors, &err)?;
        time_reference = checked_time_reference(bias, &sensors, &err)?;
    }

    let report = Report {
        format: REPORT_FORMAT.to_string(),
        tool: Tool::this(),
        input: input_summary(run),
        sensors: sensors.into_values().collect(),
        groups,
        pairs,
        tracking: tracking_report(run),
        time_reference,
        bias_control: run.bias_control,
        time_range_ns: run.time_range_ns,
        store_manifest_sha256: run.store_manifest_sha256.clone(),
        run_tool: Some(Tool {
            name: run.tool.name.clone(),
            version: run.tool.version.clone(),
        }),
        registration: registration
            .filter(|_| bias.is_some())
            .map(registration_report),
        warnings: run.warnings.clone(),
        run_id: run.run_id.clone(),
    };
    report.validate(bias_file)?;
    Ok(report)
}

/// run.json decides which sensors the report has; the store only describes
/// them, so a sensor it lacks still appears (without name, kind or site).
/// Every estimate starts null with a reason, for the bias files to fill.
fn sensors_from_run(
    run: &RunJson,
    has_bias: bool,
    sites: &[Sensor],
) -> BTreeMap<String, SensorReport> {
    let sites: BTreeMap<&str, &Sensor> = sites.iter().map(|s| (s.id.as_str(), s)).collect();
    let mut sensors: BTreeMap<String, SensorReport> = BTreeMap::new();
    for s in &run.sensors {
        let site = sites.get(s.id.as_str());
        sensors.insert(
            s.id.clone(),
            SensorReport {
                id: s.id.clone(),
                name: site.and_then(|x| x.name.clone()),
                kind: site.map(|x| kind_name(x.kind).to_string()),
                lat_deg: site.map(|x| x.lat_deg),
                lon_deg: site.map(|x| x.lon_deg),
                plots: s.plots,
                associated_plots: s.associated_plots,
                values: BiasValues::default(),
                group: None,
                correctable: false,
                samples: None,
                weight: None,
                reason: Some(if has_bias {
                    "no estimate".to_string()
                } else {
                    "no bias control output".to_string()
                }),
                estimator: None,
                height_offset_m: None,
                height_offset_sigma_m: None,
                online: None,
            },
        );
    }
    sensors
}

/// The online control's estimates; it may only speak of sensors the replay
/// saw, and of each once. Runs before the registration, which overrides it.
fn apply_bias(
    sensors: &mut BTreeMap<String, SensorReport>,
    bias: &BiasJson,
    err: &dyn Fn(String) -> ReportError,
) -> Result<(), ReportError> {
    let mut seen = BTreeSet::new();
    for b in &bias.sensors {
        if !seen.insert(b.id.as_str()) {
            return Err(err(format!("sensor {:?} listed twice", b.id)));
        }
        let s = sensors
            .get_mut(&b.id)
            .ok_or_else(|| err(format!("sensor {:?} is not among run.json's sensors", b.id)))?;
        s.values = b.values;
        s.group = b.group.clone();
        s.correctable = b.correctable;
        s.samples = b.samples;
        s.weight = b.weight;
        s.reason = b.reason.clone();
        s.estimator = Some("online".into());
        s.height_offset_m = b.height_offset_m;
        s.height_offset_sigma_m = b.height_offset_sigma_m;
    }
    Ok(())
}

/// The control's groups, sorted by id, each checked against its members'
/// own `group` so the two views cannot disagree in the report.
fn group_reports(
    bias: &BiasJson,
    sensors: &BTreeMap<String, SensorReport>,
    err: &dyn Fn(String) -> ReportError,
) -> Result<Vec<GroupReport>, ReportError> {
    let mut groups = Vec::new();
    let mut group_ids = BTreeSet::new();
    for g in &bias.groups {
        if !group_ids.insert(g.id.clone()) {
            return Err(err(format!("group {:?} listed twice", g.id)));
        }
        groups.push(group_report(g, sensors, err)?);
    }
    groups.sort_by(|a, b| a.id.cmp(&b.id));
    Ok(groups)
}

/// One group with members sorted and weak links written a < b, so the
/// report does not depend on the order the control happened to use.
fn group_report(
    g: &GroupOut,
    sensors: &BTreeMap<String, SensorReport>,
    err: &dyn Fn(String) -> ReportError,
) -> Result<GroupReport, ReportError> {
    let mut members = g.sensors.clone();
    members.sort();
    members.dedup();
    if members.len() != g.sensors.len() {
        return Err(err(format!("group {} lists a sensor twice", g.id)));
    }
    for m in &members {
        let s = sensors
            .get(m)
            .ok_or_else(|| err(format!("group {} names unknown sensor {m:?}", g.id)))?;
        if s.group.as_deref() != Some(g.id.as_str()) {
            return Err(err(format!(
                "group {} lists sensor {m} whose group is {}",
                g.id,
                s.group.as_deref().unwrap_or("null")
            )));
        }
    }
    let mut weak: Vec<[String; 2]> = g
        .weak_links
        .iter()
        .map(|[a, b]| {
            if a <= b {
                [a.clone(), b.clone()]
            } else {
                [b.clone(), a.clone()]
            }
        })
        .collect();
    for [a, b] in &weak {
        for id in [a, b] {
            if !sensors.contains_key(id) {
                return Err(err(format!(
                    "group {} weak link {a}-{b} names unknown sensor {id:?}",
                    g.id
                )));
            }
        }
    }
    weak.sort();
    weak.dedup();
    Ok(GroupReport {
        id: g.id.clone(),
        sensors: members,
        algebraic_connectivity: g.algebraic_connectivity,
        loosely_coupled: g.loosely_coupled,
        weak_links: weak,
    })
}

/// The converse of the groups' check: a sensor naming a group must be
/// listed by it, else the group tables would silently drop it.
fn check_group_membership(
    sensors: &BTreeMap<String, SensorReport>,
    groups: &[GroupReport],
    err: &dyn Fn(String) -> ReportError,
) -> Result<(), ReportError> {
    for s in sensors.values() {
        if let Some(g) = &s.group {
            let listed = groups
                .iter()
                .find(|x| &x.id == g)
                .is_some_and(|x| x.sensors.contains(&s.id));
            if !listed {
                return Err(err(format!(
                    "sensor {} names group {g:?}, which does not list it",
                    s.id
                )));
            }
        }
    }
    Ok(())
}

/// The pairs written a < b and sorted, so each pair has one spelling and
/// one place; duplicates and self-pairs would be counted twice downstream.
fn pair_reports(
    bias: &BiasJson,
    sensors: &BTreeMap<String, SensorReport>,
    err: &dyn Fn(String) -> ReportError,
) -> Result<Vec<PairReport>, ReportError> {
    let mut pairs = Vec::new();
    let mut pair_keys = BTreeSet::new();
    for p in &bias.pairs {
        // t_a - t_b changes sign when the pair is written the other way round.
        let (a, b, dt) = if p.a <= p.b {
            (p.a.clone(), p.b.clone(), p.time_difference_ms)
        } else {
            (p.b.clone(), p.a.clone(), p.time_difference_ms.map(|d| -d))
        };
        if a == b {
            return Err(err(format!("pair {a}-{b} pairs a sensor with itself")));
        }
        for id in [&a, &b] {
            if !sensors.contains_key(id) {
                return Err(err(format!("pair {a}-{b} names unknown sensor {id:?}")));
            }
        }
        if !pair_keys.insert((a.clone(), b.clone())) {
            return Err(err(format!("pair {a}-{b} listed twice")));
        }
        pairs.push(PairReport {
            a,
            b,
            weight: p.weight,
            common_tracks: p.common_tracks,
            time_difference_ms: dt,
        });
    }
    pairs.sort_by(|x, y| (&x.a, &x.b).cmp(&(&y.a, &y.b)));
    Ok(pairs)
}

/// Clock offsets are relative to the time reference, so it must be a
/// sensor of the run for them to mean anything.
fn checked_time_reference(
    bias: &BiasJson,
    sensors: &BTreeMap<String, SensorReport>,
    err: &dyn Fn(String) -> ReportError,
) -> Result<Option<String>, ReportError> {
    let Some(r) = &bias.time_reference else {
        return Ok(None);
    };
    if !sensors.contains_key(r) {
        return Err(err(format!("time_reference names unknown sensor {r:?}")));
    }
    Ok(Some(r.clone()))
}

/// The replay's input counts pass through; of the free-form extras only
/// the counts are kept, since the report's tables show nothing else.
fn input_summary(run: &RunJson) -> InputSummary {
    InputSummary {
        messages: run.input.messages,
        plots: run.input.plots,
        quarantined: run.input.quarantined,
        duplicates: run.input.duplicates,
        skipped: run.input.skipped,
        extra: counts_of(&run.input.extra),
    }
}

/// As for the input: the tracker's counts pass through, extras reduced to
/// counts.
fn tracking_report(run: &RunJson) -> TrackingReport {
    TrackingReport {
        plots: run.tracking.plots,
        tracks: run.tracking.tracks,
        confirmed_tracks: run.tracking.confirmed_tracks,
        associated_fraction: run.tracking.associated_fraction,
        associated_plots: run.tracking.associated_plots,
        outcomes: run.tracking.outcomes.clone(),
        extra: counts_of(&run.tracking.extra),
    }
}

/// The registration's fit quality, kept beside the estimates it replaced
/// so a reader can judge whether to trust them.
fn registration_report(r: &RegistrationJson) -> RegistrationReport {
    RegistrationReport {
        method: r.method.clone(),
        time_gauge: r.time_gauge.clone(),
        chi2_per_dof: r.chi2_per_dof,
        degrees_of_freedom: r.degrees_of_freedom,
        segments: r.segments.clone(),
        steps: r.steps.clone(),
    }
}

/// The registration's estimates become the sensors' contract fields; the
/// online control's move to `online`. The groups stay the control's (the
/// registration solves its clocks in them).
fn apply_registration(
    sensors: &mut BTreeMap<String, SensorReport>,
    reg: &RegistrationJson,
    err: &dyn Fn(String) -> ReportError,
) -> Result<(), ReportError> {
    let mut seen = BTreeSet::new();
    for r in &reg.sensors {
        if !seen.insert(r.id.as_str()) {
            return Err(err(format!("registration lists sensor {:?} twice", r.id)));
        }
        let s = sensors.get_mut(&r.id).ok_or_else(|| {
            err(format!(
                "registration sensor {:?} is not among run.json's sensors",
                r.id
            ))
        })?;
        s.online = Some(OnlineEstimate {
            values: s.values,
            correctable: s.correctable,
        });
        s.values = r.values;
        s.height_offset_m = r.height_offset_m;
        s.height_offset_sigma_m = r.height_offset_sigma_m;
        s.correctable = r.correctable;
        s.reason = r.reason.clone();
        s.estimator = Some("registration".into());
    }
    Ok(())
}
