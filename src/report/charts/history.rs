//! The convergence figure: one small panel per sensor and estimate, the
//! online estimate over the run with its ±1 sigma band and the reported
//! value dashed. Each panel is scaled to the settled part of its series, so
//! a network's first-minute transients (kilometres, seconds) cannot flatten
//! the converged values into the axis.

use plotters::prelude::*;

use super::{axis_decimals, err, palette, thin};
use crate::report::model::{Estimate, Report};
use crate::report::ReportError;
use crate::run_folder::HistoryRow;

/// Panels per row: four fill a 1000 px page.
pub(super) const PANEL_COLUMNS: usize = 4;
const PANEL_W: u32 = 240;
const PANEL_H: u32 = 150;
/// Points per panel line: more add bytes, not information, at 240 px.
const PANEL_POINTS: usize = 240;
/// The part of the run before this fraction of its length is the start-up
/// transient: drawn, but not used to scale the panel.
const SETTLED_FROM: f64 = 0.25;

/// Time on the charts' x axis: minutes from the run's start for runs up
/// to three hours, hours beyond; labelled with the start's UTC time.
#[derive(Debug, Clone)]
pub(crate) struct TimeAxis {
    pub t0_ns: i64,
    pub t1_ns: i64,
    per_unit_ns: f64,
    unit: &'static str,
}

impl TimeAxis {
    pub(crate) fn new(t0_ns: i64, t1_ns: i64) -> Self {
        let span_h = (t1_ns - t0_ns) as f64 / 3.6e12;
        let (per_unit_ns, unit) = if span_h <= 3.0 {
            (6e10, "minutes")
        } else {
            (3.6e12, "hours")
        };
        TimeAxis {
            t0_ns,
            t1_ns: t1_ns.max(t0_ns + 1),
            per_unit_ns,
            unit,
        }
    }

    pub(crate) fn x(&self, t_ns: i64) -> f64 {
        (t_ns - self.t0_ns) as f64 / self.per_unit_ns
    }

    pub(crate) fn end(&self) -> f64 {
        self.x(self.t1_ns)
    }

    /// "minutes since 2026-01-15 00:00:00 UTC".
    pub(crate) fn description(&self) -> String {
        format!(
            "{} since {} UTC",
            self.unit,
            crate::report::html::utc(self.t0_ns)
        )
    }
}

/// One sensor's series: (x, value, sigma).
type Series = Vec<(f64, f64, Option<f64>)>;

fn value_of(r: &HistoryRow, e: Estimate) -> (Option<f64>, Option<f64>) {
    match e {
        Estimate::RangeOffset => (r.values.range_offset_m, r.values.range_offset_sigma_m),
        Estimate::RangeGain => (r.values.range_gain_ppm, r.values.range_gain_sigma_ppm),
        Estimate::AzimuthBias => (r.values.azimuth_bias_deg, r.values.azimuth_bias_sigma_deg),
        Estimate::TimeOffset => (r.values.time_offset_ms, r.values.time_offset_sigma_ms),
    }
}

/// The smallest y span of a panel: below it, noise in the last digit would
/// fill the panel.
fn min_span(e: Estimate) -> f64 {
    match e {
        Estimate::RangeOffset => 2.0,
        Estimate::RangeGain => 2.0,
        Estimate::AzimuthBias => 0.002,
        Estimate::TimeOffset => 2.0,
    }
}

/// The y range of a panel: the settled values with their bands and the
/// reported value with its sigma, padded.
fn settled_range(
    series: &Series,
    end: f64,
    reported: Option<(f64, Option<f64>)>,
    e: Estimate,
) -> (f64, f64) {
    let from = end * SETTLED_FROM;
    let mut lo = f64::MAX;
    let mut hi = f64::MIN;
    let mut take = |v: f64, s: Option<f64>| {
        let s = s.unwrap_or(0.0);
        lo = lo.min(v - s);
        hi = hi.max(v + s);
    };
    let settled: Vec<_> = series.iter().filter(|p| p.0 >= from).collect();
    let use_all = settled.len() < 2;
    for p in series.iter().filter(|p| use_all || p.0 >= from) {
        take(p.1, p.2);
    }
    if let Some((v, s)) = reported {
        take(v, s);
    }
    if lo > hi {
        return (-1.0, 1.0);
    }
    let span = (hi - lo).max(min_span(e));
    let mid = (lo + hi) / 2.0;
    (mid - span * 0.6, mid + span * 0.6)
}

/// Every sensor's estimate `e` over the run as small multiples; None when
/// no sensor has a value.
pub(crate) fn history_panels(
    report: &Report,
    history: &[HistoryRow],
    e: Estimate,
    axis: &TimeAxis,
) -> Result<Option<String>, ReportError> {
    let mut panels: Vec<(usize, &str, Series)> = Vec::new();
    for (i, s) in report.sensors.iter().enumerate() {
        let series: Series = history
            .iter()
            .filter(|r| r.sensor == s.id)
            .filter_map(|r| match value_of(r, e) {
                (Some(v), sg) => Some((axis.x(r.time_ns), v, sg)),
                _ => None,
            })
            .collect();
        if !series.is_empty() {
            panels.push((i, s.id.as_str(), series));
        }
    }
    if panels.is_empty() {
        return Ok(None);
    }
    let cols = panels.len().min(PANEL_COLUMNS);
    let rows = panels.len().div_ceil(cols);
    let mut buf = String::new();
    {
        let root =
            SVGBackend::with_string(&mut buf, (PANEL_W * cols as u32, PANEL_H * rows as u32))
                .into_drawing_area();
        root.fill(&WHITE).map_err(err("history chart"))?;
        let areas = root.split_evenly((rows, cols));
        for ((i, id, series), area) in panels.iter().zip(areas.iter()) {
            let reported = report.sensor(id).and_then(|s| {
                s.estimates()
                    .into_iter()
                    .find(|x| x.0 == e)
                    .and_then(|(_, v, sg)| v.map(|v| (v, sg)))
            });
            panel(area, id, series, reported, e, axis, palette(*i))?;
        }
        root.present().map_err(err("history chart"))?;
    }
    Ok(Some(buf))
}

fn panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    id: &str,
    series: &Series,
    reported: Option<(f64, Option<f64>)>,
    e: Estimate,
    axis: &TimeAxis,
    colour: RGBColor,
) -> Result<(), ReportError> {
    let end = axis.end().max(1e-9);
    let (y0, y1) = settled_range(series, end, reported, e);
    let clamp = |v: f64| v.clamp(y0, y1);
    let clipped = series.iter().any(|p| p.1 < y0 || p.1 > y1);
    let title = match reported {
        Some((v, Some(s))) => format!("{id}  {v:+.d$} ± {s:.d$}", d = e.decimals()),
        Some((v, None)) => format!("{id}  {v:+.d$}", d = e.decimals()),
        None => id.to_string(),
    };
    let mut chart = ChartBuilder::on(area)
        .caption(
            title,
            ("sans-serif", 13).into_font().color(&colour.mix(1.0)),
        )
        .margin(4)
        .margin_right(10)
        .x_label_area_size(20)
        .y_label_area_size(52)
        .build_cartesian_2d(0.0..end, y0..y1)
        .map_err(err("history chart"))?;
    let dec = axis_decimals(y1 - y0);
    let xdec = axis_decimals(end);
    chart
        .configure_mesh()
        .x_labels(5)
        .y_labels(5)
        .x_label_formatter(&|v| format!("{v:.xdec$}"))
        .y_label_formatter(&|v| format!("{v:.dec$}"))
        .label_style(("sans-serif", 10))
        .light_line_style(RGBColor(238, 238, 238))
        .draw()
        .map_err(err("history chart"))?;
    let band: Vec<(f64, f64, f64)> = series
        .iter()
        .filter_map(|p| p.2.map(|s| (p.0, clamp(p.1 - s), clamp(p.1 + s))))
        .collect();
    if band.len() >= 2 {
        let idx: Vec<(f64, f64)> = (0..band.len()).map(|k| (k as f64, 0.0)).collect();
        let keep: Vec<usize> = thin(&idx, PANEL_POINTS)
            .into_iter()
            .map(|p| p.0 as usize)
            .collect();
        let mut poly: Vec<(f64, f64)> = keep.iter().map(|&k| (band[k].0, band[k].2)).collect();
        poly.extend(keep.iter().rev().map(|&k| (band[k].0, band[k].1)));
        chart
            .draw_series(std::iter::once(Polygon::new(
                poly,
                colour.mix(0.18).filled(),
            )))
            .map_err(err("history chart"))?;
    }
    let line: Vec<(f64, f64)> = series.iter().map(|p| (p.0, clamp(p.1))).collect();
    chart
        .draw_series(LineSeries::new(
            thin(&line, PANEL_POINTS),
            colour.stroke_width(2),
        ))
        .map_err(err("history chart"))?;
    if let Some((v, _)) = reported {
        chart
            .draw_series(DashedLineSeries::new(
                [(0.0, clamp(v)), (end, clamp(v))],
                4,
                4,
                BLACK.mix(0.7).stroke_width(1),
            ))
            .map_err(err("history chart"))?;
    }
    if clipped {
        chart
            .draw_series(std::iter::once(Text::new(
                "transient clipped",
                (end * 0.02, y1 - (y1 - y0) * 0.04),
                ("sans-serif", 9)
                    .into_font()
                    .color(&RGBColor(120, 120, 120)),
            )))
            .map_err(err("history chart"))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_axis_unit_follows_the_run_length() {
        let a = TimeAxis::new(0, 25 * 60_000_000_000);
        assert_eq!(a.end(), 25.0);
        assert!(a
            .description()
            .starts_with("minutes since 1970-01-01 00:00:00"));
        let b = TimeAxis::new(0, 24 * 3_600_000_000_000);
        assert_eq!(b.end(), 24.0);
        assert!(b.description().starts_with("hours"));
    }

    #[test]
    fn panels_scale_to_the_settled_values() {
        // A 2 km start-up transient, then a value settled at 30 +- 1 m.
        let mut s: Series = vec![(0.0, -2000.0, Some(900.0)), (5.0, 400.0, Some(100.0))];
        s.extend((20..=60).map(|k| (k as f64, 30.0 + (k % 3) as f64 * 0.5, Some(1.0))));
        let (lo, hi) = settled_range(&s, 60.0, Some((30.4, Some(0.8))), Estimate::RangeOffset);
        assert!(
            lo > 25.0 && lo < 29.0 && hi > 32.0 && hi < 35.0,
            "{lo} {hi}"
        );
        // A flat series still gets a readable span.
        let flat: Series = (0..10).map(|k| (k as f64, 5.0, None)).collect();
        let (lo, hi) = settled_range(&flat, 10.0, None, Estimate::TimeOffset);
        assert!((hi - lo - 2.4).abs() < 1e-9);
    }

    #[test]
    fn tick_decimals() {
        assert_eq!(axis_decimals(100.0), 0);
        assert_eq!(axis_decimals(4.0), 1);
        assert_eq!(axis_decimals(0.004), 4);
        assert_eq!(axis_decimals(f64::NAN), 0);
    }
}
