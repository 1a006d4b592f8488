//! report.html: one self-contained page (inline CSS and SVG, no script, no
//! network) that a radar engineer reads in a minute. Every string that
//! comes from input is HTML-escaped here. Layout only: the figures come
//! from `charts`, the numbers from the report and corrections.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use super::charts::{self, ResidualKind};
use super::corrections::{Corrections, SensorCorrection};
use super::model::{Estimate, Report, SensorReport};
use super::{ReportError, RunData};
use crate::run_folder::ResidualCell;

/// Escapes text for HTML element content and quoted attribute values.
pub(super) fn esc(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for ch in s.chars() {
        match ch {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// UTC date and time of a Unix-epoch nanosecond count, "YYYY-MM-DD hh:mm:ss".
pub(super) fn utc(ns: i64) -> String {
    let mut t = crate::util::format_utc_ns(ns);
    t.pop();
    t.replace('T', " ")
}

/// "value ± sigma" at the estimate's resolution, or a dash for null.
pub(super) fn estimate_text(e: Estimate, v: Option<f64>, sigma: Option<f64>) -> String {
    let d = e.decimals();
    match (v, sigma) {
        (Some(v), Some(s)) => format!("{v:+.d$} ± {s:.d$}"),
        (Some(v), None) => format!("{v:+.d$}"),
        (None, _) => "—".to_string(),
    }
}

const STYLE: &str = "
body{font-family:sans-serif;margin:24px;color:#222;max-width:1340px}
h1{font-size:22px;margin:0 0 4px}
h2{font-size:17px;margin:28px 0 8px;border-bottom:1px solid #ccc;padding-bottom:3px}
p.meta{color:#555;font-size:13px;margin:2px 0}
table{border-collapse:collapse;font-size:13px}
th,td{border:1px solid #ccc;padding:3px 7px;text-align:right;white-space:nowrap}
th{background:#f0f0f0}
td.l,th.l{text-align:left}
td.w{white-space:normal;max-width:380px;text-align:left}
table.sensors{font-size:12px}
table.sensors td.w{max-width:150px}
.scroll{max-height:420px;overflow-y:auto;display:inline-block;margin-top:8px}
tr.bad td{background:#fff4f0}
.yes{color:#176b1e;font-weight:bold}
.no{color:#b02a1a;font-weight:bold}
.act{color:#666;font-size:11px}
.warn{border:2px solid #b02a1a;background:#fff4f0;padding:4px 10px;margin:8px 0;max-width:1100px}
.grid{display:flex;flex-wrap:wrap;gap:12px;align-items:flex-start}
.fig{border:1px solid #ddd;padding:4px;width:min-content}
.cap{font-size:12px;color:#444;margin:2px 4px;min-width:180px;max-width:560px;white-space:normal}
.bar{height:10px;width:180px;background:linear-gradient(to right,rgb(33,102,172),#fff,rgb(178,24,43));border:1px solid #aaa}
.barl{display:flex;justify-content:space-between;width:180px;font-size:11px}
.swatch{display:inline-block;width:10px;height:10px;margin-right:4px;border:1px solid #555}
.summary{font-size:15px;margin:10px 0}
";

/// The estimate in maintenance units (1/256 NM, ACP) where the console
/// takes them; None where the report's unit is already the console's.
fn maintenance_text(e: Estimate, v: Option<f64>, sigma: Option<f64>) -> Option<String> {
    use super::corrections::{DEG_PER_ACP, METRES_PER_NM256};
    // Two decimals of an ACP: azimuth sigmas are a few hundredths of one.
    let (per, unit, d) = match e {
        Estimate::RangeOffset => (METRES_PER_NM256, "NM/256", 1),
        Estimate::AzimuthBias => (DEG_PER_ACP, "ACP", 2),
        Estimate::RangeGain | Estimate::TimeOffset => return None,
    };
    let v = v?;
    Some(match sigma {
        Some(s) => format!("{:+.d$} ± {:.d$} {unit}", v / per, s / per),
        None => format!("{:+.d$} {unit}", v / per),
    })
}

fn sensor_row(out: &mut String, s: &SensorReport, c: &SensorCorrection, colour: &str) {
    let cls = if c.recommended { "" } else { " class=\"bad\"" };
    let about: Vec<&str> = [s.name.as_deref(), s.kind.as_deref()]
        .into_iter()
        .flatten()
        .filter(|t| !t.is_empty())
        .collect();
    let _ = write!(
        out,
        "<tr{cls}><td class=\"w\"><span class=\"swatch\" style=\"background:{colour}\"></span><b>{}</b><br><span class=\"act\">{}</span></td><td class=\"l\">{}</td><td>{}<br><span class=\"act\">{} assoc.</span></td><td>{}<br><span class=\"act\">{} samples</span></td>",
        esc(&s.id),
        esc(&about.join(" · ")),
        esc(s.group.as_deref().unwrap_or("—")),
        s.plots,
        s.associated_plots,
        s.weight.map(|v| format!("{v:.0}")).unwrap_or_else(|| "—".into()),
        s.samples.map(|v| v.to_string()).unwrap_or_else(|| "—".into()),
    );
    for ((e, v, sigma), (_, action)) in s.estimates().into_iter().zip(c.actions()) {
        let cls = if action == super::corrections::APPLY {
            "yes"
        } else {
            "act"
        };
        let console = maintenance_text(e, v, sigma)
            .map(|t| format!("<br><span class=\"act\">{}</span>", esc(&t)))
            .unwrap_or_default();
        let _ = write!(
            out,
            "<td>{}{console}<br><span class=\"{cls}\">{}</span></td>",
            esc(&estimate_text(e, v, sigma)),
            esc(action)
        );
    }
    let rec = match (s.correctable, c.recommended) {
        (_, true) => format!("<span class=\"yes\">apply {}</span>", c.apply_count),
        (true, false) => format!(
            "<span class=\"no\">hold</span><br><span class=\"act\">{}</span>",
            esc(c.reason.as_deref().unwrap_or(""))
        ),
        (false, false) => format!(
            "<span class=\"no\">not correctable</span><br><span class=\"act\">{}</span>",
            esc(c.reason.as_deref().unwrap_or(""))
        ),
    };
    let _ = writeln!(out, "<td class=\"w\">{rec}</td></tr>");
}

fn sensors_table(out: &mut String, r: &Report, corr: &Corrections) {
    let colours = charts::sensor_colours(r);
    out.push_str("<table class=\"sensors\"><tr><th class=\"l\">sensor</th><th class=\"l\">group</th><th>plots</th><th title=\"decayed sample count of the spatial fit (effective number of deviation samples)\">weight</th>");
    for e in Estimate::ALL {
        let _ = write!(out, "<th>{} ({})</th>", e.label(), e.unit());
    }
    out.push_str("<th class=\"l\">recommendation</th></tr>\n");
    for (s, c) in r.sensors.iter().zip(&corr.sensors) {
        let colour = colours
            .get(s.id.as_str())
            .map(|&c| charts::css(c))
            .unwrap_or_default();
        sensor_row(out, s, c, &colour);
    }
    out.push_str("</table>\n");
    let _ = writeln!(
        out,
        "<p class=\"cap\" style=\"max-width:1100px\">Estimates ± one standard error, in console units below (1/256 NM, azimuth change pulses of 360/16384 deg), each with its action: {}. Weight: the effective (decayed) number of deviation samples of the sensor's fit. {} {}</p>",
        esc(&corr.apply_rule.describe()),
        esc(&corr.sign_convention),
        esc(&corr.time_offsets),
    );
}

/// The whole-night registration beside the online control's final values,
/// and the bias steps it found.
fn registration(out: &mut String, r: &Report) {
    let Some(reg) = &r.registration else {
        return;
    };
    out.push_str("<h2>Whole-night registration and online control</h2>\n");
    let _ = writeln!(
        out,
        "<p class=\"cap\" style=\"max-width:1100px\">The sensor table gives the whole-night registration ({}): all sensors estimated jointly from every track segment of the recording, clocks {}; residual chi-square per degree of freedom {:.2} ({} segments used, {} with one sensor only, {} dropped as misfits, {} plots rejected as outliers). Below, the online bias control's final values beside it; difference = registration - online.</p>",
        esc(&reg.method),
        esc(&reg.time_gauge),
        reg.chi2_per_dof,
        reg.segments.used,
        reg.segments.single_sensor,
        reg.segments.misfit,
        reg.segments.rejected_plots,
    );
    out.push_str("<table class=\"sensors\"><tr><th class=\"l\">sensor</th>");
    for e in Estimate::ALL {
        let _ = write!(
            out,
            "<th>{}<br><span class=\"act\">registration / online / difference</span></th>",
            esc(&format!("{} ({})", e.label(), e.unit()))
        );
    }
    out.push_str("<th>Mode C height error (m)</th></tr>\n");
    for s in &r.sensors {
        let _ = write!(out, "<tr><td class=\"l\"><b>{}</b></td>", esc(&s.id));
        let online = s
            .online
            .as_ref()
            .map(|o| super::model::estimates_of(&o.values));
        for (k, (e, v, sg)) in s.estimates().into_iter().enumerate() {
            let (ov, os) = online.map_or((None, None), |o| (o[k].1, o[k].2));
            let diff = match (v, ov) {
                (Some(a), Some(b)) => format!("{:+.*}", e.decimals(), a - b),
                _ => "—".into(),
            };
            let _ = write!(
                out,
                "<td>{}<br><span class=\"act\">online {}</span><br><span class=\"act\">difference {}</span></td>",
                esc(&estimate_text(e, v, sg)),
                esc(&estimate_text(e, ov, os)),
                esc(&diff)
            );
        }
        let h = match (s.height_offset_m, s.height_offset_sigma_m) {
            (Some(h), Some(sg)) => format!("{h:.0} ± {sg:.0}"),
            _ => "—".into(),
        };
        let _ = writeln!(out, "<td>{}</td></tr>", esc(&h));
    }
    out.push_str("</table>\n");
    if reg.steps.is_empty() {
        out.push_str("<p>No bias changed within the recording (no step found).</p>\n");
    } else {
        out.push_str("<h3>Bias steps within the recording</h3>\n<table><tr><th class=\"l\">sensor</th><th class=\"l\">parameter</th><th class=\"l\">from (UTC)</th><th>before</th><th>after</th><th>significance (sigma)</th></tr>\n");
        for st in &reg.steps {
            let _ = writeln!(
                out,
                "<tr><td class=\"l\"><b>{}</b></td><td class=\"l\">{}</td><td class=\"l\">{}</td><td>{:.4} ± {:.4}</td><td>{:.4} ± {:.4}</td><td>{:.1}</td></tr>",
                esc(&st.sensor),
                esc(&st.parameter),
                esc(&utc(st.time_ns)),
                st.before,
                st.before_sigma,
                st.after,
                st.after_sigma,
                st.significance
            );
        }
        out.push_str("</table>\n<p class=\"cap\">A sensor's values in the sensor table are those after its last step (the state at the end of the recording).</p>\n");
    }
}

/// Figure 3-1 of Konle's paper, when the run has a comparison replay.
fn track_picture(out: &mut String, data: &RunData) -> Result<(), ReportError> {
    let Some(p) = &data.picture else {
        return Ok(());
    };
    out.push_str("<h2>Tracks and plots without and with bias control</h2>\n");
    let markers: Vec<String> = charts::picture_sensors(p)
        .iter()
        .enumerate()
        .map(|(k, id)| format!("{id} {}", charts::marker_name(k)))
        .collect();
    let caption = format!(
        "The busiest {:.0} x {:.0} km area with tracks of several sensors (centre {:.3}°, {:.3}°), {} to {} UTC: confirmed tracks (lines) and the plots correlated to them, coloured by track; marker by sensor ({}). Left: the same store replayed without bias control over the last minutes of the night (from a cold start, raw plots). Right: this run, plots as corrected by the bias control. RMS deviation: predicted track minus plot. After Konle, Figure 3-1.",
        p.side_m / 1e3,
        p.side_m / 1e3,
        p.centre_lat_deg,
        p.centre_lon_deg,
        utc(p.span_ns[0]),
        utc(p.span_ns[1]),
        markers.join(", ")
    );
    figure(out, &charts::track_picture(p)?, &caption);
    Ok(())
}

fn figure(out: &mut String, svg: &str, caption: &str) {
    let _ = writeln!(
        out,
        "<div class=\"fig\">{svg}<div class=\"cap\">{}</div></div>",
        esc(caption)
    );
}

fn colour_bar(out: &mut String, scale: f64, unit: &str) {
    let _ = writeln!(
        out,
        "<div class=\"bar\"></div><div class=\"barl\"><span>{}</span><span>0</span><span>{}</span></div>",
        esc(&format!("{:+} {unit}", -scale)),
        esc(&format!("{:+} {unit}", scale))
    );
}

/// The 95th percentile of |v|: a scale one stray cell cannot wash out.
fn robust_scale(cells: &[ResidualCell], kind: ResidualKind) -> f64 {
    let mut v: Vec<f64> = cells.iter().map(|c| kind.value(c).abs()).collect();
    if v.is_empty() {
        return 1.0;
    }
    v.sort_by(f64::total_cmp);
    let i = ((v.len() - 1) as f64 * 0.95).round() as usize;
    charts::nice_scale(v[i])
}

fn network(out: &mut String, data: &RunData) -> Result<(), ReportError> {
    let r = &data.report;
    out.push_str("<div class=\"grid\">");
    let unsited: Vec<&str> = r
        .sensors
        .iter()
        .filter(|s| s.lat_deg.is_none() || s.lon_deg.is_none())
        .map(|s| s.id.as_str())
        .collect();
    match charts::site_map(r, &data.coverage_m)? {
        Some(svg) => figure(
            out,
            &svg,
            &format!(
                "Sensor sites and coverage (max_range_m of the sensor description), coloured by group (grey: no group). Grey lines: overlap, width by pair weight (effective number of time-difference samples; written on the line when there are few pairs); red dashed: a weak link, split off from its group. Lines bend around sites they would cross.{}",
                if unsited.is_empty() {
                    String::new()
                } else {
                    format!(" Not drawn (no site known): {}.", unsited.join(", "))
                }
            ),
        ),
        None => out.push_str("<p>No site positions known (no sensors.json given).</p>"),
    }
    figure(
        out,
        &charts::time_matrix(r)?,
        "Measured pairwise clock differences t(row) − t(column), ms. Grey: no overlap or not measurable.",
    );
    out.push_str("<div>");
    let gcol = charts::group_colours(r);
    out.push_str("<table><tr><th class=\"l\">group</th><th class=\"l\">sensors</th><th title=\"algebraic connectivity (Fiedler value)\">connectivity</th><th class=\"l\">loose</th><th class=\"l\">weak links</th></tr>\n");
    for g in &r.groups {
        let colour = gcol
            .get(g.id.as_str())
            .map(|&c| charts::css(c))
            .unwrap_or_default();
        // A weak link joins a loosely coupled group to the rest: listed
        // under the group that was split off, not under the core too.
        let loose_of = |id: &str| {
            r.sensor(id)
                .and_then(|s| s.group.as_deref())
                .and_then(|gid| r.groups.iter().find(|x| x.id == gid))
                .is_some_and(|x| x.loosely_coupled)
        };
        let links: Vec<String> = g
            .weak_links
            .iter()
            .filter(|[a, b]| g.loosely_coupled || !(loose_of(a) || loose_of(b)))
            .map(|[a, b]| format!("{a}–{b}"))
            .collect();
        let _ = writeln!(
            out,
            "<tr><td class=\"l\"><span class=\"swatch\" style=\"background:{colour}\"></span>{}</td><td class=\"w\">{}</td><td>{}</td><td class=\"l\">{}</td><td class=\"w\">{}</td></tr>",
            esc(&g.id),
            esc(&g.sensors.join(", ")),
            g.algebraic_connectivity.map(|v| format!("{v:.3}")).unwrap_or_else(|| "—".into()),
            if g.loosely_coupled { "<span class=\"no\">yes</span>" } else { "no" },
            esc(&links.join(", ")),
        );
    }
    out.push_str("</table>\n");
    out.push_str("<div class=\"scroll\"><table><tr><th class=\"l\">pair</th><th title=\"effective (decayed) number of time-difference samples\">weight (samples)</th><th>tracks</th><th>Δt (ms)</th></tr>\n");
    for p in &r.pairs {
        let _ = writeln!(
            out,
            "<tr><td class=\"l\">{}–{}</td><td>{:.1}</td><td>{}</td><td>{}</td></tr>",
            esc(&p.a),
            esc(&p.b),
            p.weight,
            p.common_tracks,
            p.time_difference_ms
                .map(|v| format!("{v:+.1}"))
                .unwrap_or_else(|| "—".into()),
        );
    }
    out.push_str("</table></div></div></div>\n");
    Ok(())
}

fn residuals(out: &mut String, data: &RunData) -> Result<(), ReportError> {
    if data.cells.is_empty() {
        out.push_str("<p>No residual cells in this run.</p>\n");
        return Ok(());
    }
    let range_scale = robust_scale(&data.cells, ResidualKind::Range);
    let az_scale = robust_scale(&data.cells, ResidualKind::Azimuth);
    let mut by_sensor: BTreeMap<&str, Vec<&ResidualCell>> = BTreeMap::new();
    for c in &data.cells {
        by_sensor.entry(c.sensor.as_str()).or_default().push(c);
    }
    let _ = writeln!(
        out,
        "<p class=\"cap\">Mean residual after correction per coverage cell (north up, clockwise). One colour scale for all sensors (95th percentile of |mean|): a sensor with structure here has a bias the model does not capture. Faint: fewer than {} residuals in the cell.</p>",
        charts::FEW_RESIDUALS
    );
    out.push_str("<div class=\"grid\">");
    for (id, cells) in &by_sensor {
        let n: u64 = cells.iter().map(|c| c.count).sum();
        let shown = charts::coarsen(cells, charts::MAX_MAP_CELLS);
        let shown: Vec<&ResidualCell> = shown.iter().collect();
        let _ = write!(
            out,
            "<div class=\"fig\"><div><b>{}</b></div><div class=\"cap\">{} cells, {} residuals</div><div class=\"grid\">",
            esc(id),
            cells.len(),
            n
        );
        for (kind, scale, unit) in [
            (ResidualKind::Range, range_scale, "m"),
            (ResidualKind::Azimuth, az_scale, "deg"),
        ] {
            let _ = write!(
                out,
                "<div>{}<div class=\"cap\">{}</div>",
                charts::residual_polar(&shown, kind, scale)?,
                kind.title()
            );
            colour_bar(out, scale, unit);
            out.push_str("</div>");
        }
        out.push_str("</div></div>\n");
    }
    out.push_str("</div>\n");
    Ok(())
}

fn count_table(out: &mut String, title: &str, rows: &[(String, String)]) {
    let _ = writeln!(
        out,
        "<table><tr><th class=\"l\">{}</th><th>count</th></tr>",
        esc(title)
    );
    for (k, v) in rows {
        let _ = writeln!(
            out,
            "<tr><td class=\"l\">{}</td><td>{}</td></tr>",
            esc(k),
            esc(v)
        );
    }
    out.push_str("</table>\n");
}

fn tracking(out: &mut String, r: &Report) {
    let t = &r.tracking;
    let mut rows: Vec<(String, String)> =
        vec![("plots fed to the tracker".into(), t.plots.to_string())];
    if let Some(a) = t.associated_plots {
        rows.push(("associated plots".into(), a.to_string()));
    }
    rows.push((
        "associated fraction".into(),
        format!("{:.1} %", 100.0 * t.associated_fraction),
    ));
    rows.push(("tracks".into(), t.tracks.to_string()));
    rows.push(("confirmed tracks".into(), t.confirmed_tracks.to_string()));
    for (k, v) in &t.extra {
        rows.push((k.replace('_', " "), v.to_string()));
    }
    let outcomes: Vec<(String, String)> = t
        .outcomes
        .iter()
        .flatten()
        .map(|(k, v)| (k.replace('_', " "), v.to_string()))
        .collect();
    let i = &r.input;
    let mut input: Vec<(String, String)> = vec![
        ("messages".into(), i.messages.to_string()),
        ("plots".into(), i.plots.to_string()),
        ("quarantined".into(), i.quarantined.to_string()),
    ];
    if let Some(d) = i.duplicates {
        input.push(("duplicates".into(), d.to_string()));
    }
    if let Some(s) = i.skipped {
        input.push(("skipped messages".into(), s.to_string()));
    }
    for (k, v) in &i.extra {
        input.push((k.replace('_', " "), v.to_string()));
    }
    out.push_str("<div class=\"grid\">");
    count_table(out, "tracking", &rows);
    if !outcomes.is_empty() {
        count_table(out, "plot outcome", &outcomes);
    }
    count_table(out, "input", &input);
    out.push_str("</div>\n");
}

/// The whole page.
pub(super) fn render(data: &RunData, corr: &Corrections) -> Result<String, ReportError> {
    let r = &data.report;
    let mut out = String::with_capacity(256 * 1024);
    let _ = write!(
        out,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\
<meta name=\"viewport\" content=\"width=device-width\">\
<title>radalign bias report</title><style>{STYLE}</style></head><body>\n"
    );
    out.push_str("<h1>radalign bias report</h1>\n");
    let _ = writeln!(
        out,
        "<p class=\"meta\">report by {} {}{} · format {}{}{}</p>",
        esc(&r.tool.name),
        esc(&r.tool.version),
        match &r.run_tool {
            Some(t) => format!(" · replay by {} {}", esc(&t.name), esc(&t.version)),
            None => String::new(),
        },
        esc(&r.format),
        match r.time_range_ns {
            Some([a, b]) => format!(" · data {} to {} UTC", utc(a), utc(b)),
            None => String::new(),
        },
        match (&r.store_manifest_sha256, &r.run_id) {
            (Some(h), Some(id)) => format!(" · store {} · run {}", esc(h), esc(id)),
            (Some(h), None) => format!(" · store {}", esc(h)),
            (None, Some(id)) => format!(" · run {}", esc(id)),
            (None, None) => String::new(),
        }
    );
    if !r.warnings.is_empty() {
        out.push_str(
            "<div class=\"warn\"><b>Input: part of the night is missing or was left out.</b><ul>\n",
        );
        for w in &r.warnings {
            let _ = writeln!(out, "<li>{}</li>", esc(w));
        }
        out.push_str("</ul></div>\n");
    }
    let n = r.sensors.len();
    let rec = corr.sensors.iter().filter(|c| c.recommended).count();
    let params: u32 = corr.sensors.iter().map(|c| c.apply_count).sum();
    let held: Vec<String> = corr
        .sensors
        .iter()
        .filter(|c| !c.recommended)
        .map(|c| format!("{} ({})", c.id, c.reason.as_deref().unwrap_or("")))
        .collect();
    let _ = writeln!(
        out,
        "<p class=\"summary\"><b>{rec} of {n}</b> sensors have corrections to apply ({params} parameters). {}Tracking: {} tracks ({} confirmed), {:.1} % of {} plots associated.</p>",
        if held.is_empty() {
            String::new()
        } else {
            format!("Hold: {}. ", esc(&held.join(", ")))
        },
        r.tracking.tracks,
        r.tracking.confirmed_tracks,
        100.0 * r.tracking.associated_fraction,
        r.tracking.plots,
    );
    out.push_str("<h2>Sensors</h2>\n");
    sensors_table(&mut out, r, corr);

    registration(&mut out, r);
    track_picture(&mut out, data)?;

    out.push_str("<h2>Convergence of the estimates</h2>\n");
    let t0 = r
        .time_range_ns
        .map(|t| t[0])
        .or_else(|| data.history.iter().map(|h| h.time_ns).min())
        .unwrap_or(0);
    let t1 = r
        .time_range_ns
        .map(|t| t[1])
        .or_else(|| data.history.iter().map(|h| h.time_ns).max())
        .unwrap_or(t0);
    let axis = charts::TimeAxis::new(t0, t1);
    let _ = writeln!(
        out,
        "<p class=\"cap\" style=\"max-width:1100px\">The online bias control's estimate of each sensor over the run ({}), with its ±1 sigma band; dashed: the reported value (title). Each panel is scaled to the settled part of the run (after its first quarter): larger start-up values run along the panel's edge.</p>",
        esc(&axis.description())
    );
    let mut any = false;
    for e in Estimate::ALL {
        if let Some(svg) = charts::history_panels(r, &data.history, e, &axis)? {
            any = true;
            let _ = writeln!(out, "<h3>{} ({})</h3>", esc(e.label()), esc(e.unit()));
            let _ = writeln!(out, "<div class=\"fig\">{svg}</div>");
        }
    }
    if !any {
        out.push_str("<p>No estimate history in this run.</p>\n");
    }

    out.push_str("<h2>Network: overlap, groups, clock differences</h2>\n");
    network(&mut out, data)?;
    out.push_str("<h2>Residual maps</h2>\n");
    residuals(&mut out, data)?;
    out.push_str("<h2>Tracking and input</h2>\n");
    tracking(&mut out, r);
    out.push_str("</body></html>\n");
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn escapes_markup() {
        assert_eq!(
            esc("<script>a&b</script>\"'"),
            "&lt;script&gt;a&amp;b&lt;/script&gt;&quot;&#39;"
        );
    }

    #[test]
    fn utc_dates() {
        assert_eq!(utc(0), "1970-01-01 00:00:00");
        // 2026-12-13 08:54:34 UTC
        assert_eq!(utc(1_797_152_074_000_000_000), "2026-12-13 08:54:34");
        assert_eq!(utc(951_782_400_000_000_000), "2000-02-29 00:00:00");
        assert_eq!(utc(-1_000_000_000), "1969-12-31 23:59:59");
    }

    #[test]
    fn estimate_texts() {
        assert_eq!(
            estimate_text(Estimate::RangeOffset, Some(12.345), Some(1.26)),
            "+12.3 ± 1.3"
        );
        assert_eq!(estimate_text(Estimate::AzimuthBias, None, Some(1.0)), "—");
    }
}
