//! Estimates across nights (`radalign trend`): loads many nights' report.json
//! files, builds per sensor and parameter the series over the nights and
//! flags the changes between nights that are beyond tolerance and
//! significant, and renders them as trend.parquet, trend.html and trend.md.
//! Owns those three files; reads report.json only through `model`, and must
//! not read run folders or write anything but its output folder.

use std::collections::BTreeSet;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::{
    ArrayRef, BooleanArray, Float64Array, RecordBatch, StringArray, TimestampNanosecondArray,
};
use arrow_schema::{DataType, Field, Schema, TimeUnit};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::diff::Tolerances;
use super::html::{esc, utc};
use super::markdown::md_esc_inline;
use super::model::{Estimate, Report};
use super::ReportError;

pub const REPORT_FILE: &str = "report.json";
pub const TREND_PARQUET: &str = "trend.parquet";
pub const TREND_HTML: &str = "trend.html";
pub const TREND_MD: &str = "trend.md";

/// Where a night came from and when its data were recorded.
#[derive(Debug, Clone, PartialEq)]
pub struct NightInfo {
    /// The argument as given, or the subfolder's name for a folder of
    /// nightly outputs.
    pub source: String,
    /// The report.json path as given: named in errors, breaks ties.
    pub file: String,
    pub start_ns: i64,
    pub end_ns: i64,
    pub time_reference: Option<String>,
}

impl NightInfo {
    /// UTC date of the data start, "YYYY-MM-DD".
    pub fn date(&self) -> String {
        crate::util::format_utc_ns(self.start_ns)[..10].to_string()
    }

    /// The date with the source, since two runs may share a date.
    pub fn label(&self) -> String {
        format!("{} ({})", self.date(), self.source)
    }
}

/// One night's report.
#[derive(Debug, Clone, PartialEq)]
pub struct Night {
    pub info: NightInfo,
    pub report: Report,
}

/// The reports the arguments name, ordered by data start, ties by path.
pub fn load_nights(inputs: &[PathBuf]) -> Result<Vec<Night>, ReportError> {
    let mut nights = Vec::new();
    for arg in inputs {
        for (source, file) in report_files(arg)? {
            nights.push(read_night(source, &file)?);
        }
    }
    if nights.is_empty() {
        return Err(ReportError::invalid(
            "trend",
            "no report given: at least one report.json is needed".to_string(),
        ));
    }
    nights.sort_by(|a, b| (a.info.start_ns, &a.info.file).cmp(&(b.info.start_ns, &b.info.file)));
    Ok(nights)
}

/// (source, report.json path) of each report an argument names: a file, a
/// folder holding report.json, or a folder whose subfolders hold one.
fn report_files(arg: &Path) -> Result<Vec<(String, PathBuf)>, ReportError> {
    let given = arg.display().to_string();
    if !arg.is_dir() {
        return Ok(vec![(given, arg.to_path_buf())]);
    }
    let own = arg.join(REPORT_FILE);
    if own.exists() {
        return Ok(vec![(given, own)]);
    }
    let found = subfolder_reports(arg)?;
    if found.is_empty() {
        return Err(ReportError::invalid(
            &given,
            "folder holds no report.json, and none of its subfolders does".to_string(),
        ));
    }
    Ok(found)
}

/// Subfolders holding report.json, by name: a folder of nightly outputs may
/// hold other folders too, which are skipped.
fn subfolder_reports(dir: &Path) -> Result<Vec<(String, PathBuf)>, ReportError> {
    let mut found = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(|e| ReportError::io(dir, e))? {
        let path = entry.map_err(|e| ReportError::io(dir, e))?.path();
        let file = path.join(REPORT_FILE);
        if path.is_dir() && file.exists() {
            let name = path
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            found.push((name, file));
        }
    }
    found.sort();
    Ok(found)
}

fn read_night(source: String, path: &Path) -> Result<Night, ReportError> {
    let file = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| ReportError::io(path, e))?;
    let report = Report::from_json_bytes(&file, &bytes)?;
    let Some([start_ns, end_ns]) = report.time_range_ns else {
        return Err(ReportError::invalid(
            &file,
            "no time_range_ns: a night is placed by the start of its data".to_string(),
        ));
    };
    if end_ns < start_ns {
        return Err(ReportError::invalid(
            &file,
            format!("time_range_ns ends ({end_ns}) before it starts ({start_ns})"),
        ));
    }
    Ok(Night {
        info: NightInfo {
            source,
            file,
            start_ns,
            end_ns,
            time_reference: report.time_reference.clone(),
        },
        report,
    })
}

/// One sensor's estimate on one night, and its change from the latest
/// earlier night with a comparable value.
#[derive(Debug, Clone, PartialEq)]
pub struct Point {
    pub value: Option<f64>,
    pub sigma: Option<f64>,
    /// The night the change is measured from.
    pub from: Option<usize>,
    pub change: Option<f64>,
    /// The two standard errors combined, where both are known.
    pub change_sigma: Option<f64>,
    pub flagged: bool,
}

/// One sensor's parameter over all nights (one point per night).
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    pub sensor: String,
    pub estimate: Estimate,
    pub points: Vec<Point>,
}

/// A flagged change: `series` and night `to` index into the trend.
#[derive(Debug, Clone, PartialEq)]
pub struct Flag {
    pub series: usize,
    pub from: usize,
    pub to: usize,
}

/// Everything the three outputs are made from.
#[derive(Debug, Clone, PartialEq)]
pub struct Trend {
    pub nights: Vec<NightInfo>,
    /// Sorted by sensor, then parameter in contract order.
    pub series: Vec<Series>,
    /// In series order, then by night.
    pub flags: Vec<Flag>,
    /// Consecutive nights whose time references differ: (from, to).
    pub reference_changes: Vec<(usize, usize)>,
    pub sensors: usize,
    pub tolerances: Tolerances,
}

impl Trend {
    pub fn point(&self, f: &Flag) -> &Point {
        &self.series[f.series].points[f.to]
    }
}

/// Clocks of two nights are on the same scale only against the same
/// reference (or both relative).
fn clocks_comparable(nights: &[Night], a: usize, b: usize) -> bool {
    nights[a].info.time_reference == nights[b].info.time_reference
}

fn estimate_of(r: &Report, id: &str, e: Estimate) -> (Option<f64>, Option<f64>) {
    r.sensor(id)
        .and_then(|s| s.estimates().into_iter().find(|x| x.0 == e))
        .map_or((None, None), |(_, v, s)| (v, s))
}

/// The series of one sensor's parameter. A night without a value leaves a
/// gap that the next value bridges, so that a step is not hidden by a
/// night the sensor was missing.
fn series_of(nights: &[Night], id: &str, e: Estimate, tol: &Tolerances) -> Series {
    let mut points = Vec::with_capacity(nights.len());
    let mut last: Option<(usize, f64, Option<f64>)> = None;
    for (i, n) in nights.iter().enumerate() {
        let (value, sigma) = estimate_of(&n.report, id, e);
        let mut p = Point {
            value,
            sigma,
            from: None,
            change: None,
            change_sigma: None,
            flagged: false,
        };
        if let Some(v) = value {
            if let Some((j, pv, ps)) = last {
                if e != Estimate::TimeOffset || clocks_comparable(nights, j, i) {
                    let change = v - pv;
                    p.from = Some(j);
                    p.change = Some(change);
                    p.change_sigma = Tolerances::change_sigma(ps, sigma);
                    p.flagged = tol.beyond(e, change, p.change_sigma);
                }
            }
            last = Some((i, v, sigma));
        }
        points.push(p);
    }
    Series {
        sensor: id.to_string(),
        estimate: e,
        points,
    }
}

/// Every sensor of any night, every parameter, and the flagged changes.
pub fn build(nights: &[Night], tol: &Tolerances) -> Trend {
    let ids: BTreeSet<&str> = nights
        .iter()
        .flat_map(|n| n.report.sensors.iter().map(|s| s.id.as_str()))
        .collect();
    let series: Vec<Series> = ids
        .iter()
        .flat_map(|id| Estimate::ALL.map(|e| series_of(nights, id, e, tol)))
        .collect();
    let flags = series
        .iter()
        .enumerate()
        .flat_map(|(k, s)| {
            s.points
                .iter()
                .enumerate()
                .filter(|(_, p)| p.flagged)
                .map(move |(i, p)| Flag {
                    series: k,
                    from: p.from.unwrap_or(i),
                    to: i,
                })
        })
        .collect();
    let reference_changes = (1..nights.len())
        .filter(|&i| !clocks_comparable(nights, i - 1, i))
        .map(|i| (i - 1, i))
        .collect();
    Trend {
        nights: nights.iter().map(|n| n.info.clone()).collect(),
        series,
        flags,
        reference_changes,
        sensors: ids.len(),
        tolerances: tol.clone(),
    }
}

fn plural(n: usize, one: &str, many: &str) -> String {
    format!("{n} {}", if n == 1 { one } else { many })
}

/// "4 nights (2026-12-14 to 2026-12-17), 5 sensors, 1 flagged change."
pub fn summary(t: &Trend) -> String {
    let span = match (t.nights.first(), t.nights.last()) {
        (Some(a), Some(b)) => format!(" ({} to {})", a.date(), b.date()),
        _ => String::new(),
    };
    format!(
        "{}{span}, {}, {}.",
        plural(t.nights.len(), "night", "nights"),
        plural(t.sensors, "sensor", "sensors"),
        plural(t.flags.len(), "flagged change", "flagged changes")
    )
}

/// The flagging rule with the tolerances in force.
pub fn rule_text(tol: &Tolerances) -> String {
    let limits: Vec<String> = Estimate::ALL
        .iter()
        .map(|&e| format!("{} {}", tol.of(e), e.unit()))
        .collect();
    format!(
        "A change from the latest earlier night with a value is flagged when it exceeds its \
         tolerance ({}) and {} times the two standard errors combined (the tolerance alone \
         where a standard error is missing). Time offsets are compared only between nights \
         with the same time reference.",
        limits.join(", "),
        tol.significance_sigmas
    )
}

fn reference_name(r: &Option<String>) -> String {
    match r {
        Some(id) => id.clone(),
        None => "none (relative clocks)".to_string(),
    }
}

/// Why time offsets were not compared between two nights, one line each.
pub fn reference_notes(t: &Trend) -> Vec<String> {
    t.reference_changes
        .iter()
        .map(|&(a, b)| {
            let (na, nb) = (&t.nights[a], &t.nights[b]);
            format!(
                "time offsets not compared from {} to {}: time reference {} -> {}",
                na.label(),
                nb.label(),
                reference_name(&na.time_reference),
                reference_name(&nb.time_reference)
            )
        })
        .collect()
}

fn change_text(e: Estimate, c: f64) -> String {
    format!("{c:+.prec$} {}", e.unit(), prec = e.decimals() + 1)
}

fn change_sigma_text(e: Estimate, sd: Option<f64>) -> String {
    match sd {
        Some(sd) => format!("{sd:.prec$} {}", e.unit(), prec = e.decimals() + 1),
        None => "unknown".to_string(),
    }
}

/// The change in standard errors, where that is a finite number.
fn sigmas_text(p: &Point) -> Option<String> {
    match (p.change, p.change_sigma) {
        (Some(c), Some(sd)) if sd > 0.0 => Some(format!("{:.1} sigma", c.abs() / sd)),
        _ => None,
    }
}

/// One line per flagged change, as printed on stdout.
pub fn flag_line(t: &Trend, f: &Flag) -> String {
    let s = &t.series[f.series];
    let e = s.estimate;
    let p = t.point(f);
    format!(
        "{} {}: {} -> {}: change {}, sigma {}{}, tolerance {} {}",
        s.sensor,
        e.field(),
        t.nights[f.from].label(),
        t.nights[f.to].label(),
        change_text(e, p.change.unwrap_or(0.0)),
        change_sigma_text(e, p.change_sigma),
        sigmas_text(p)
            .map(|z| format!(" ({z})"))
            .unwrap_or_default(),
        t.tolerances.of(e),
        e.unit()
    )
}

fn render_err<E: std::fmt::Display>(what: &'static str) -> impl Fn(E) -> ReportError {
    move |e| ReportError::render(what, e)
}

fn timestamp_field(name: &str) -> Field {
    Field::new(
        name,
        DataType::Timestamp(TimeUnit::Nanosecond, Some("UTC".into())),
        false,
    )
}

fn parquet_schema() -> Schema {
    Schema::new(vec![
        Field::new("sensor", DataType::Utf8, false),
        Field::new("parameter", DataType::Utf8, false),
        timestamp_field("night_start"),
        timestamp_field("night_end"),
        Field::new("source", DataType::Utf8, false),
        Field::new("value", DataType::Float64, true),
        Field::new("sigma", DataType::Float64, true),
        Field::new("change", DataType::Float64, true),
        Field::new("change_sigma", DataType::Float64, true),
        Field::new("flagged", DataType::Boolean, false),
    ])
}

/// One row per (sensor, parameter, night), in series order.
fn parquet_batch(t: &Trend) -> Result<RecordBatch, ReportError> {
    let rows = || {
        t.series
            .iter()
            .flat_map(|s| t.nights.iter().zip(&s.points).map(move |(n, p)| (s, n, p)))
    };
    let strings = |f: &dyn Fn(&Series, &NightInfo) -> String| -> ArrayRef {
        Arc::new(StringArray::from_iter_values(
            rows().map(|(s, n, _)| f(s, n)),
        ))
    };
    let times = |f: &dyn Fn(&NightInfo) -> i64| -> ArrayRef {
        Arc::new(
            TimestampNanosecondArray::from_iter_values(rows().map(|(_, n, _)| f(n)))
                .with_timezone("UTC"),
        )
    };
    let floats = |f: &dyn Fn(&Point) -> Option<f64>| -> ArrayRef {
        Arc::new(rows().map(|(_, _, p)| f(p)).collect::<Float64Array>())
    };
    let columns: Vec<ArrayRef> = vec![
        strings(&|s, _| s.sensor.clone()),
        strings(&|s, _| s.estimate.field().to_string()),
        times(&|n| n.start_ns),
        times(&|n| n.end_ns),
        strings(&|_, n| n.source.clone()),
        floats(&|p| p.value),
        floats(&|p| p.sigma),
        floats(&|p| p.change),
        floats(&|p| p.change_sigma),
        Arc::new(BooleanArray::from(
            rows().map(|(_, _, p)| p.flagged).collect::<Vec<bool>>(),
        )),
    ];
    RecordBatch::try_new(Arc::new(parquet_schema()), columns).map_err(render_err(TREND_PARQUET))
}

/// trend.parquet's bytes (zstd, as the run's other Parquet files).
pub fn to_parquet(t: &Trend) -> Result<Vec<u8>, ReportError> {
    let err = render_err(TREND_PARQUET);
    let batch = parquet_batch(t)?;
    let mut bytes = Vec::new();
    crate::util::write_small_parquet(&mut bytes, &batch).map_err(&err)?;
    Ok(bytes)
}

/// Pixel size of one small chart: four fit a row beside the sensor id.
pub const CHART_PX: (u32, u32) = (260, 160);
const POINT_COLOUR: RGBColor = RGBColor(31, 119, 180);
const FLAG_COLOUR: RGBColor = RGBColor(214, 39, 40);
const LINE_COLOUR: RGBColor = RGBColor(170, 170, 170);
const GRID_COLOUR: RGBColor = RGBColor(235, 235, 235);
const REFERENCE_COLOUR: RGBColor = RGBColor(120, 120, 120);
const CHART: &str = "trend chart";

/// y extent of the values with their error bars, padded; None without any
/// value.
fn y_extent(s: &Series) -> Option<(f64, f64)> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for p in &s.points {
        if let Some(v) = p.value {
            let sd = p.sigma.unwrap_or(0.0);
            lo = lo.min(v - sd);
            hi = hi.max(v + sd);
        }
    }
    if !lo.is_finite() {
        return None;
    }
    // At least one unit of the parameter's display resolution, so that a
    // flat series does not collapse the axis.
    let pad = ((hi - lo) * 0.08).max(0.5 * 10f64.powi(-(s.estimate.decimals() as i32)));
    Some((lo - pad, hi + pad))
}

/// "MM-DD" of night `x` where x is a night index, else nothing: plotters
/// may put ticks between nights.
fn night_tick(nights: &[NightInfo], x: f64) -> String {
    let i = x.round();
    if (x - i).abs() > 1e-6 || i < 0.0 || i as usize >= nights.len() {
        return String::new();
    }
    nights[i as usize].date()[5..].to_string()
}

type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;

fn caption(e: Estimate) -> String {
    format!("{} ({})", e.label(), e.unit())
}

fn draw_empty(root: &Area, e: Estimate) -> Result<(), ReportError> {
    let (w, h) = (CHART_PX.0 as i32, CHART_PX.1 as i32);
    let centre = |size: i32| {
        TextStyle::from(("sans-serif", size).into_font()).pos(Pos::new(HPos::Center, VPos::Center))
    };
    root.draw(&Text::new(caption(e), (w / 2, 12), centre(14)))
        .map_err(render_err(CHART))?;
    root.draw(&Text::new(
        "no estimate on any night",
        (w / 2, h / 2),
        centre(12).color(&REFERENCE_COLOUR),
    ))
    .map_err(render_err(CHART))
}

fn draw_series(
    root: &Area,
    t: &Trend,
    s: &Series,
    (y0, y1): (f64, f64),
) -> Result<(), ReportError> {
    let err = render_err(CHART);
    let e = s.estimate;
    let n = t.nights.len();
    let mut chart = ChartBuilder::on(root)
        .caption(caption(e), ("sans-serif", 14))
        .margin(4)
        .x_label_area_size(18)
        .y_label_area_size(50)
        .build_cartesian_2d(-0.5..(n as f64 - 0.5), y0..y1)
        .map_err(&err)?;
    let dec = e.decimals();
    chart
        .configure_mesh()
        .disable_x_mesh()
        .max_light_lines(0)
        .bold_line_style(GRID_COLOUR)
        .x_labels(n.min(6))
        .y_labels(4)
        .x_label_formatter(&|x| night_tick(&t.nights, *x))
        .y_label_formatter(&|v| format!("{v:.dec$}"))
        .label_style(("sans-serif", 12))
        .draw()
        .map_err(&err)?;
    if e == Estimate::TimeOffset {
        for &(_, b) in &t.reference_changes {
            let x = b as f64 - 0.5;
            chart
                .draw_series(DashedLineSeries::new(
                    [(x, y0), (x, y1)],
                    3,
                    3,
                    REFERENCE_COLOUR.stroke_width(1),
                ))
                .map_err(&err)?;
        }
    }
    let values: Vec<(f64, f64, &Point)> = s
        .points
        .iter()
        .enumerate()
        .filter_map(|(i, p)| Some((i as f64, p.value?, p)))
        .collect();
    chart
        .draw_series(LineSeries::new(
            values.iter().map(|&(x, v, _)| (x, v)),
            LINE_COLOUR.stroke_width(1),
        ))
        .map_err(&err)?;
    for &(x, v, p) in &values {
        let c = if p.flagged { FLAG_COLOUR } else { POINT_COLOUR };
        if let Some(sd) = p.sigma {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(x, v - sd), (x, v + sd)],
                    c.stroke_width(1),
                )))
                .map_err(&err)?;
        }
        let r = if p.flagged { 4 } else { 2 };
        chart
            .draw_series(std::iter::once(Circle::new((x, v), r, c.filled())))
            .map_err(&err)?;
    }
    Ok(())
}

/// One small SVG chart of a series: values with ±1 sigma bars, flagged
/// nights in red, time-reference changes dashed on the time offsets.
pub fn chart(t: &Trend, s: &Series) -> Result<String, ReportError> {
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, CHART_PX).into_drawing_area();
        root.fill(&WHITE).map_err(render_err(CHART))?;
        match y_extent(s) {
            Some(range) => draw_series(&root, t, s, range)?,
            None => draw_empty(&root, s.estimate)?,
        }
        root.present().map_err(render_err(CHART))?;
    }
    Ok(buf)
}

const STYLE: &str = "
body{font-family:sans-serif;margin:24px;color:#222;max-width:1340px}
h1{font-size:22px;margin:0 0 4px}
h2{font-size:17px;margin:28px 0 8px;border-bottom:1px solid #ccc;padding-bottom:3px}
table{border-collapse:collapse;font-size:13px}
th,td{border:1px solid #ccc;padding:3px 7px;text-align:right;white-space:nowrap}
th{background:#f0f0f0}
td.l,th.l{text-align:left}
.summary{font-size:15px;margin:10px 0}
.cap{font-size:12px;color:#444;margin:4px 0;max-width:1100px}
.row{display:flex;gap:6px;align-items:center;margin:2px 0}
.sid{width:90px;font-size:13px}
.flag{color:#b02a1a;font-weight:bold}
.fig{border:1px solid #ddd;line-height:0}
";

fn html_flags(out: &mut String, t: &Trend) {
    out.push_str("<h2>Flagged changes</h2>\n");
    if t.flags.is_empty() {
        out.push_str("<p>No change flagged.</p>\n");
        return;
    }
    out.push_str("<table><tr><th class=\"l\">sensor</th><th class=\"l\">parameter</th><th class=\"l\">from night</th><th class=\"l\">to night</th><th>change</th><th>sigma of the change</th><th>significance</th></tr>\n");
    for f in &t.flags {
        let s = &t.series[f.series];
        let p = t.point(f);
        let _ = writeln!(
            out,
            "<tr><td class=\"l\"><b>{}</b></td><td class=\"l\">{}</td><td class=\"l\">{}</td><td class=\"l\">{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            esc(&s.sensor),
            esc(s.estimate.field()),
            esc(&t.nights[f.from].label()),
            esc(&t.nights[f.to].label()),
            esc(&change_text(s.estimate, p.change.unwrap_or(0.0))),
            esc(&change_sigma_text(s.estimate, p.change_sigma)),
            esc(&sigmas_text(p).unwrap_or_else(|| "—".to_string())),
        );
    }
    out.push_str("</table>\n");
}

fn html_notes(out: &mut String, t: &Trend) {
    let notes = reference_notes(t);
    if notes.is_empty() {
        return;
    }
    out.push_str("<h2>Not compared</h2>\n<ul>\n");
    for n in notes {
        let _ = writeln!(out, "<li>{}</li>", esc(&n));
    }
    out.push_str("</ul>\n");
}

fn html_nights(out: &mut String, t: &Trend) {
    out.push_str("<h2>Nights</h2>\n<table><tr><th>#</th><th class=\"l\">data start (UTC)</th><th class=\"l\">data end (UTC)</th><th class=\"l\">source</th><th class=\"l\">time reference</th></tr>\n");
    for (i, n) in t.nights.iter().enumerate() {
        let _ = writeln!(
            out,
            "<tr><td>{}</td><td class=\"l\">{}</td><td class=\"l\">{}</td><td class=\"l\">{}</td><td class=\"l\">{}</td></tr>",
            i + 1,
            utc(n.start_ns),
            utc(n.end_ns),
            esc(&n.source),
            esc(&reference_name(&n.time_reference)),
        );
    }
    out.push_str("</table>\n");
}

fn html_charts(out: &mut String, t: &Trend) -> Result<(), ReportError> {
    out.push_str("<h2>Estimates per sensor</h2>\n");
    out.push_str("<p class=\"cap\">Per night (UTC date of the data start, MM-DD): estimate ± one standard error; red: a flagged change into that night; dashed on the time offsets: the time reference changed, clocks not compared across it.</p>\n");
    for row in t.series.chunks(Estimate::ALL.len()) {
        let flagged = t
            .flags
            .iter()
            .filter(|f| t.series[f.series].sensor == row[0].sensor)
            .count();
        let mark = if flagged > 0 {
            format!("<br><span class=\"flag\">{flagged} flagged</span>")
        } else {
            String::new()
        };
        let _ = write!(
            out,
            "<div class=\"row\"><div class=\"sid\"><b>{}</b>{mark}</div>",
            esc(&row[0].sensor)
        );
        for s in row {
            let _ = write!(out, "<div class=\"fig\">{}</div>", chart(t, s)?);
        }
        out.push_str("</div>\n");
    }
    Ok(())
}

/// trend.html: one self-contained page (inline CSS and SVG, no script, no
/// links); every input string escaped.
pub fn render_html(t: &Trend) -> Result<String, ReportError> {
    let mut out = String::with_capacity(64 * 1024);
    let _ = write!(
        out,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\
<meta name=\"viewport\" content=\"width=device-width\">\
<title>radalign trend</title><style>{STYLE}</style></head><body>\n"
    );
    out.push_str("<h1>radalign trend</h1>\n");
    let _ = writeln!(out, "<p class=\"summary\">{}</p>", esc(&summary(t)));
    let _ = writeln!(
        out,
        "<p class=\"cap\">{}</p>",
        esc(&rule_text(&t.tolerances))
    );
    html_flags(&mut out, t);
    html_notes(&mut out, t);
    html_nights(&mut out, t);
    html_charts(&mut out, t)?;
    out.push_str("</body></html>\n");
    Ok(out)
}

/// trend.md: the summary, the flagged changes and the nights.
pub fn render_markdown(t: &Trend) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "# radalign trend\n\n{}\n\n{}\n",
        md_esc_inline(&summary(t)),
        md_esc_inline(&rule_text(&t.tolerances))
    );
    out.push_str("## Flagged changes\n\n");
    if t.flags.is_empty() {
        out.push_str("No change flagged.\n\n");
    } else {
        out.push_str("| sensor | parameter | from night | to night | change | sigma of the change | significance |\n|---|---|---|---|---:|---:|---:|\n");
        for f in &t.flags {
            let s = &t.series[f.series];
            let p = t.point(f);
            let _ = writeln!(
                out,
                "| {} | {} | {} | {} | {} | {} | {} |",
                md_esc_inline(&s.sensor),
                s.estimate.field(),
                md_esc_inline(&t.nights[f.from].label()),
                md_esc_inline(&t.nights[f.to].label()),
                change_text(s.estimate, p.change.unwrap_or(0.0)),
                change_sigma_text(s.estimate, p.change_sigma),
                sigmas_text(p).unwrap_or_else(|| "-".to_string()),
            );
        }
        out.push('\n');
    }
    let notes = reference_notes(t);
    if !notes.is_empty() {
        out.push_str("## Not compared\n\n");
        for n in notes {
            let _ = writeln!(out, "- {}", md_esc_inline(&n));
        }
        out.push('\n');
    }
    out.push_str("## Nights\n\n| # | data start (UTC) | data end (UTC) | source | time reference |\n|---:|---|---|---|---|\n");
    for (i, n) in t.nights.iter().enumerate() {
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {} |",
            i + 1,
            utc(n.start_ns),
            utc(n.end_ns),
            md_esc_inline(&n.source),
            md_esc_inline(&reference_name(&n.time_reference)),
        );
    }
    out
}

/// Writes trend.parquet, trend.html and trend.md into `out_dir` (created if
/// missing), each atomically. Everything is rendered before the first file
/// is written, so a render error leaves no partial set behind.
pub fn write_outputs(t: &Trend, out_dir: &Path) -> Result<(), ReportError> {
    let parquet = to_parquet(t)?;
    let html = render_html(t)?;
    let md = render_markdown(t);
    std::fs::create_dir_all(out_dir).map_err(|e| ReportError::io(out_dir, e))?;
    let files: [(&str, &[u8]); 3] = [
        (TREND_PARQUET, &parquet),
        (TREND_HTML, html.as_bytes()),
        (TREND_MD, md.as_bytes()),
    ];
    for (name, bytes) in files {
        let p = out_dir.join(name);
        crate::util::write_atomic(&p, bytes).map_err(|e| ReportError::io(&p, e))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::{json, Value};

    const DAY_NS: i64 = 86_400_000_000_000;
    /// 2026-12-14 22:00 UTC.
    const T0: i64 = 1_797_285_600_000_000_000;

    /// (value, sigma) of the four estimates, contract order.
    type Values = [Option<(f64, f64)>; 4];

    fn sensor(id: &str, v: Values) -> Value {
        let mut s = json!({
            "id": id, "plots": 100, "associated_plots": 90,
            "group": null, "correctable": v.iter().any(|x| x.is_some()),
        });
        for (e, x) in Estimate::ALL.iter().zip(v) {
            s[e.field()] = x.map(|x| x.0).into();
            s[sigma_field(*e)] = x.map(|x| x.1).into();
        }
        s
    }

    fn sigma_field(e: Estimate) -> &'static str {
        match e {
            Estimate::RangeOffset => "range_offset_sigma_m",
            Estimate::RangeGain => "range_gain_sigma_ppm",
            Estimate::AzimuthBias => "azimuth_bias_sigma_deg",
            Estimate::TimeOffset => "time_offset_sigma_ms",
        }
    }

    fn report(day: i64, time_reference: Option<&str>, sensors: Vec<Value>) -> Value {
        let mut r = json!({
            "format": "radalign.report/1",
            "tool": {"name": "radalign", "version": "0"},
            "input": {"messages": 1, "plots": 1, "quarantined": 0},
            "sensors": sensors,
            "groups": [], "pairs": [],
            "tracking": {"plots": 1, "tracks": 1, "confirmed_tracks": 1, "associated_fraction": 1.0},
            "time_range_ns": [T0 + day * DAY_NS, T0 + day * DAY_NS + 8 * 3_600_000_000_000],
        });
        if let Some(id) = time_reference {
            r["time_reference"] = id.into();
        }
        r
    }

    fn night(source: &str, v: &Value) -> Night {
        let report = Report::from_json_bytes(source, &serde_json::to_vec(v).unwrap()).unwrap();
        let [start_ns, end_ns] = report.time_range_ns.unwrap();
        Night {
            info: NightInfo {
                source: source.to_string(),
                file: source.to_string(),
                start_ns,
                end_ns,
                time_reference: report.time_reference.clone(),
            },
            report,
        }
    }

    const QUIET: Values = [
        Some((10.0, 0.5)),
        Some((30.0, 2.0)),
        Some((0.01, 0.0002)),
        Some((3.0, 0.5)),
    ];

    /// QUIET with the range offset replaced.
    fn with_offset(v: Option<(f64, f64)>) -> Values {
        let mut x = QUIET;
        x[0] = v;
        x
    }

    /// Four nights: A steps +60 m on night 3, B moves 30 m inside sigmas of
    /// 43 m, C has no range offset on night 2 and no sigma on night 4.
    fn four_nights() -> Vec<Night> {
        let a = [10.0, 10.2, 70.2, 70.1];
        let b = [5.0, 5.0, 35.0, 35.0];
        let c = [Some(1.0), None, Some(1.5), Some(20.0)];
        (0..4)
            .map(|d| {
                let mut cs = sensor("C", with_offset(c[d].map(|v| (v, 0.5))));
                if d == 3 {
                    cs["range_offset_sigma_m"] = Value::Null;
                }
                let sensors = vec![
                    sensor("A", with_offset(Some((a[d], 0.5)))),
                    sensor("B", with_offset(Some((b[d], 43.0)))),
                    cs,
                ];
                night(&format!("n{}", d + 1), &report(d as i64, None, sensors))
            })
            .collect()
    }

    fn flagged(t: &Trend) -> Vec<(String, &'static str, usize, usize)> {
        t.flags
            .iter()
            .map(|f| {
                let s = &t.series[f.series];
                (s.sensor.clone(), s.estimate.field(), f.from, f.to)
            })
            .collect()
    }

    #[test]
    fn flags_need_tolerance_and_significance() {
        let t = build(&four_nights(), &Tolerances::default());
        assert_eq!(t.series.len(), 3 * 4);
        assert_eq!(t.sensors, 3);
        // A's step, and C's change with a missing sigma, judged by the
        // tolerance alone; B's 30 m inside 43 m sigmas is not flagged.
        assert_eq!(
            flagged(&t),
            [
                ("A".to_string(), "range_offset_m", 1, 2),
                ("C".to_string(), "range_offset_m", 2, 3)
            ]
        );
        let a = &t.series[0].points[2];
        assert!((a.change.unwrap() - 60.0).abs() < 1e-9);
        assert!((a.change_sigma.unwrap() - 0.5f64.hypot(0.5)).abs() < 1e-12);
        let b = &t.series[4].points[2];
        assert_eq!(b.change, Some(30.0));
        assert!(!b.flagged);
        // C's gap on night 2: night 3 is compared with night 1.
        let c = &t.series[8].points;
        assert_eq!((c[1].value, c[1].change), (None, None));
        assert_eq!(c[2].from, Some(0));
        assert_eq!(c[3].change_sigma, None);
        // Significance 0: the tolerance alone flags B as well.
        let tol = Tolerances {
            significance_sigmas: 0.0,
            ..Tolerances::default()
        };
        assert_eq!(build(&four_nights(), &tol).flags.len(), 3);
    }

    #[test]
    fn time_offsets_need_the_same_reference() {
        let jump = |v: f64| {
            let mut x = QUIET;
            x[3] = Some((v, 0.5));
            x
        };
        let nights: Vec<Night> = [(None, 3.0), (Some("A"), 50.0), (Some("A"), 100.0)]
            .iter()
            .enumerate()
            .map(|(d, &(r, v))| {
                night(
                    &format!("n{d}"),
                    &report(d as i64, r, vec![sensor("A", jump(v))]),
                )
            })
            .collect();
        let t = build(&nights, &Tolerances::default());
        assert_eq!(t.reference_changes, [(0, 1)]);
        let clocks = &t.series[3].points;
        assert_eq!(clocks[1].change, None, "not comparable across references");
        assert_eq!(clocks[2].change, Some(50.0));
        assert_eq!(flagged(&t), [("A".to_string(), "time_offset_ms", 1, 2)]);
        let notes = reference_notes(&t);
        assert_eq!(notes.len(), 1);
        assert!(
            notes[0].contains("none (relative clocks) -> A"),
            "{}",
            notes[0]
        );
        assert!(render_markdown(&t).contains("## Not compared"));
    }

    #[test]
    fn outputs_are_self_contained_and_stable() {
        let t = build(&four_nights(), &Tolerances::default());
        let html = render_html(&t).unwrap();
        assert_eq!(html.matches("<svg").count(), 3 * 4);
        for bad in ["<script", "href=", "src="] {
            assert!(!html.contains(bad), "{bad}");
        }
        assert_eq!(html, render_html(&t).unwrap());
        let md = render_markdown(&t);
        assert!(md.contains("| A | range_offset_m | 2026-12-15 (n2) | 2026-12-16 (n3) | +60.00 m | 0.71 m | 84.9 sigma |"), "{md}");
        assert!(summary(&t)
            .starts_with("4 nights (2026-12-14 to 2026-12-17), 3 sensors, 2 flagged changes"));
        let line = flag_line(&t, &t.flags[0]);
        assert!(
            line.starts_with(
                "A range_offset_m: 2026-12-15 (n2) -> 2026-12-16 (n3): change +60.00 m"
            ),
            "{line}"
        );
    }

    #[test]
    fn markup_in_ids_is_escaped() {
        let n = night("<n1>", &report(0, Some("A"), vec![sensor("A", QUIET)]));
        let t = build(&[n], &Tolerances::default());
        let html = render_html(&t).unwrap();
        assert!(html.contains("&lt;n1&gt;") && !html.contains("<n1>"));
    }

    #[test]
    fn parquet_has_one_row_per_sensor_parameter_night() {
        use arrow_array::Array;
        let t = build(&four_nights(), &Tolerances::default());
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join(TREND_PARQUET);
        std::fs::write(&path, to_parquet(&t).unwrap()).unwrap();
        let file = std::fs::File::open(&path).unwrap();
        let reader = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(file)
            .unwrap()
            .build()
            .unwrap();
        let batches: Vec<RecordBatch> = reader.map(|b| b.unwrap()).collect();
        let rows: usize = batches.iter().map(|b| b.num_rows()).sum();
        assert_eq!(rows, 3 * 4 * 4);
        let b = &batches[0];
        assert_eq!(
            b.schema()
                .field_with_name("night_start")
                .unwrap()
                .data_type(),
            &DataType::Timestamp(TimeUnit::Nanosecond, Some("UTC".into()))
        );
        let flagged = b.column_by_name("flagged").unwrap();
        let flagged = flagged.as_any().downcast_ref::<BooleanArray>().unwrap();
        assert_eq!(flagged.true_count(), 2);
        assert!(flagged.value(2), "A range_offset_m night 3");
        let change = b.column_by_name("change").unwrap();
        assert!(change.is_null(0), "no change into the first night");
    }

    #[test]
    fn loading_orders_nights_and_skips_other_folders() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("nights");
        for (name, day) in [("b", 0), ("a", 1), ("c", 0)] {
            let d = dir.join(name);
            std::fs::create_dir_all(&d).unwrap();
            let r = report(day, None, vec![sensor("A", QUIET)]);
            std::fs::write(d.join(REPORT_FILE), serde_json::to_vec(&r).unwrap()).unwrap();
        }
        std::fs::create_dir_all(dir.join("logs")).unwrap();
        let nights = load_nights(std::slice::from_ref(&dir)).unwrap();
        let sources: Vec<&str> = nights.iter().map(|n| n.info.source.as_str()).collect();
        assert_eq!(sources, ["b", "c", "a"], "by data start, ties by path");
        // A folder holding report.json names itself as the source.
        let one = load_nights(&[dir.join("a")]).unwrap();
        assert_eq!(one[0].info.source, dir.join("a").display().to_string());
    }

    #[test]
    fn bad_inputs_name_the_file() {
        let tmp = tempfile::tempdir().unwrap();
        let mut r = report(0, None, vec![sensor("A", QUIET)]);
        r.as_object_mut().unwrap().remove("time_range_ns");
        let p = tmp.path().join("no_range.json");
        std::fs::write(&p, serde_json::to_vec(&r).unwrap()).unwrap();
        let e = load_nights(std::slice::from_ref(&p))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("no_range.json") && e.contains("time_range_ns"),
            "{e}"
        );
        let missing = tmp.path().join("missing.json");
        let e = load_nights(&[missing]).unwrap_err().to_string();
        assert!(e.contains("missing.json"), "{e}");
        let empty = tmp.path().join("empty");
        std::fs::create_dir_all(&empty).unwrap();
        let e = load_nights(&[empty]).unwrap_err().to_string();
        assert!(e.contains("empty") && e.contains("no report.json"), "{e}");
        assert!(load_nights(&[]).is_err());
    }
}
