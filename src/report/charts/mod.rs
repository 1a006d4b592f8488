//! The report's figures as inline SVG strings (plotters' SVG backend):
//! estimate convergence, the pairwise time-difference matrix, the site map
//! with overlap edges, and per-sensor polar residual maps. Pure functions
//! of the data; no file access, no HTML around them.

use std::collections::BTreeMap;

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::model::Report;
use super::ReportError;
use crate::run_folder::ResidualCell;

mod history;
mod picture;
mod sites;
pub(super) use history::{history_panels, TimeAxis};
pub(super) use picture::{marker_name, picture_sensors, track_picture};
pub(super) use sites::site_map;

/// Tableau-10 then its light companions (Tableau-20 order): distinguishable
/// and fixed, so the same sensor has the same colour in every figure.
/// Beyond 20 sensors colours repeat; the legends still name each line.
const PALETTE: [RGBColor; 20] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
    RGBColor(174, 199, 232),
    RGBColor(255, 187, 120),
    RGBColor(152, 223, 138),
    RGBColor(255, 152, 150),
    RGBColor(197, 176, 213),
    RGBColor(196, 156, 148),
    RGBColor(247, 182, 210),
    RGBColor(199, 199, 199),
    RGBColor(219, 219, 141),
    RGBColor(158, 218, 229),
];

pub(super) fn palette(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

/// CSS form of a palette colour, for the HTML legend and table.
pub(super) fn css(c: RGBColor) -> String {
    format!("#{:02x}{:02x}{:02x}", c.0, c.1, c.2)
}

/// Diverging blue-white-red map of `v` on [-scale, scale].
pub(super) fn diverging(v: f64, scale: f64) -> RGBColor {
    let t = if scale > 0.0 {
        (v / scale).clamp(-1.0, 1.0)
    } else {
        0.0
    };
    let (end, w) = if t < 0.0 {
        ((33.0, 102.0, 172.0), -t)
    } else {
        ((178.0, 24.0, 43.0), t)
    };
    let mix = |e: f64| (255.0 + (e - 255.0) * w).round() as u8;
    RGBColor(mix(end.0), mix(end.1), mix(end.2))
}

fn err<E: std::fmt::Display>(what: &'static str) -> impl Fn(E) -> ReportError {
    move |e| ReportError::render(what, e)
}

/// A "nice" symmetric scale covering max |v|: 1, 2 or 5 times a power of ten.
pub(super) fn nice_scale(max_abs: f64) -> f64 {
    if !(max_abs.is_finite() && max_abs > 0.0) {
        return 1.0;
    }
    let p = 10f64.powf(max_abs.log10().floor());
    for m in [1.0, 2.0, 5.0, 10.0] {
        if m * p >= max_abs {
            return m * p;
        }
    }
    10.0 * p
}

/// At most `max` points of `pts`, evenly spaced by index, first and last kept.
pub(super) fn thin(pts: &[(f64, f64)], max: usize) -> Vec<(f64, f64)> {
    if pts.len() <= max || max < 2 {
        return pts.to_vec();
    }
    let n = pts.len() - 1;
    (0..max)
        .map(|k| pts[(k * n + (max - 1) / 2) / (max - 1)])
        .collect()
}

/// More cells than this per map are merged into coarser display cells.
pub(super) const MAX_MAP_CELLS: usize = 720;

/// The cells of one sensor, merged into a coarser grid (count-weighted
/// means) when there are more than `max`; unchanged otherwise. The grid
/// steps are whole multiples of the finest cell size, so merged cells stay
/// nested when the input grid is regular.
pub(super) fn coarsen(cells: &[&ResidualCell], max: usize) -> Vec<ResidualCell> {
    if cells.len() <= max || cells.is_empty() {
        return cells.iter().map(|c| (*c).clone()).collect();
    }
    let dr = cells
        .iter()
        .map(|c| c.range_max_m - c.range_min_m)
        .fold(f64::INFINITY, f64::min);
    let da = cells
        .iter()
        .map(|c| c.azimuth_max_deg - c.azimuth_min_deg)
        .fold(f64::INFINITY, f64::min);
    let rmax = cells.iter().fold(0.0f64, |m, c| m.max(c.range_max_m));
    let nr = (rmax / dr).ceil().max(1.0) as usize;
    let na = (360.0 / da).ceil().max(1.0) as usize;
    let (mut fr, mut fa) = (1usize, 1usize);
    while nr.div_ceil(fr) * na.div_ceil(fa) > max {
        if nr.div_ceil(fr) >= na.div_ceil(fa) {
            fr += 1;
        } else {
            fa += 1;
        }
    }
    let (sr, sa) = (dr * fr as f64, da * fa as f64);
    // (sum count, sum count * range residual, sum count * azimuth residual)
    let mut bins: BTreeMap<(usize, usize), (u64, f64, f64)> = BTreeMap::new();
    for c in cells {
        let mid_r = 0.5 * (c.range_min_m + c.range_max_m);
        let mid_a = 0.5 * (c.azimuth_min_deg + c.azimuth_max_deg);
        let key = ((mid_r / sr) as usize, (mid_a / sa) as usize);
        let b = bins.entry(key).or_insert((0, 0.0, 0.0));
        let w = c.count.max(1);
        b.0 += w;
        b.1 += w as f64 * c.mean_range_residual_m;
        b.2 += w as f64 * c.mean_azimuth_residual_deg;
    }
    let sensor = cells[0].sensor.clone();
    bins.into_iter()
        .map(|((i, j), (n, sr_sum, sa_sum))| ResidualCell {
            sensor: sensor.clone(),
            range_min_m: i as f64 * sr,
            range_max_m: (i + 1) as f64 * sr,
            azimuth_min_deg: j as f64 * sa,
            azimuth_max_deg: ((j + 1) as f64 * sa).min(360.0),
            count: n,
            mean_range_residual_m: sr_sum / n as f64,
            mean_azimuth_residual_deg: sa_sum / n as f64,
        })
        .collect()
}

/// Index of each sensor id in the report, for its colour.
pub(super) fn sensor_colours(report: &Report) -> BTreeMap<&str, RGBColor> {
    report
        .sensors
        .iter()
        .enumerate()
        .map(|(i, s)| (s.id.as_str(), palette(i)))
        .collect()
}

/// Decimals for tick labels of an axis spanning `span`: enough to tell
/// neighbouring ticks (about five per axis) apart, no more.
pub(super) fn axis_decimals(span: f64) -> usize {
    if !(span.is_finite() && span > 0.0) {
        return 0;
    }
    (-(span / 5.0).log10()).ceil().clamp(0.0, 6.0) as usize
}

/// The pairwise clock-difference matrix t_row - t_col (ms) as a heat map;
/// grey where two sensors have no overlap.
pub(super) fn time_matrix(report: &Report) -> Result<String, ReportError> {
    let ids: Vec<&str> = report.sensors.iter().map(|s| s.id.as_str()).collect();
    let n = ids.len().max(1);
    let mut dt: BTreeMap<(usize, usize), f64> = BTreeMap::new();
    let idx = |id: &str| ids.iter().position(|x| *x == id);
    for p in &report.pairs {
        if let (Some(a), Some(b), Some(d)) = (idx(&p.a), idx(&p.b), p.time_difference_ms) {
            dt.insert((a, b), d);
            dt.insert((b, a), -d);
        }
    }
    let scale = nice_scale(dt.values().fold(0.0f64, |m, v| m.max(v.abs())));
    // 20 sensors still fit 1000 px; the numbers shrink with the cells.
    let cell = (600 / n).clamp(30, 64) as i32;
    let value_px = (cell as f64 * 0.36).clamp(9.0, 13.0);
    let id_px = (cell as f64 * 0.4).clamp(10.0, 13.0);
    let left = 70;
    let top = 40;
    let w = left + cell * n as i32 + 20;
    let h = top + cell * n as i32 + 50;
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, (w as u32, h as u32)).into_drawing_area();
        root.fill(&WHITE).map_err(err("time matrix"))?;
        let font = ("sans-serif", id_px).into_font();
        let centre = TextStyle::from(font.clone()).pos(Pos::new(HPos::Center, VPos::Center));
        let right = TextStyle::from(font.clone()).pos(Pos::new(HPos::Right, VPos::Center));
        let value = TextStyle::from(("sans-serif", value_px).into_font())
            .pos(Pos::new(HPos::Center, VPos::Center));
        root.draw(&Text::new(
            "row minus column, ms",
            (left, 14),
            TextStyle::from(("sans-serif", 13).into_font()).pos(Pos::new(HPos::Left, VPos::Center)),
        ))
        .map_err(err("time matrix"))?;
        for (i, id) in ids.iter().enumerate() {
            let i = i as i32;
            root.draw(&Text::new(
                id.to_string(),
                (left - 6, top + cell * i + cell / 2),
                right.clone(),
            ))
            .map_err(err("time matrix"))?;
            root.draw(&Text::new(
                id.to_string(),
                (left + cell * i + cell / 2, top - 10),
                centre.clone(),
            ))
            .map_err(err("time matrix"))?;
        }
        for r in 0..ids.len() {
            for c in 0..ids.len() {
                let x = left + cell * c as i32;
                let y = top + cell * r as i32;
                let v = dt.get(&(r, c)).copied();
                let fill = match v {
                    Some(v) => diverging(v, scale),
                    None if r == c => RGBColor(255, 255, 255),
                    None => RGBColor(225, 225, 225),
                };
                root.draw(&Rectangle::new(
                    [(x, y), (x + cell, y + cell)],
                    fill.filled(),
                ))
                .map_err(err("time matrix"))?;
                root.draw(&Rectangle::new(
                    [(x, y), (x + cell, y + cell)],
                    RGBColor(200, 200, 200).stroke_width(1),
                ))
                .map_err(err("time matrix"))?;
                let label = match v {
                    // Whole milliseconds from 10 ms on: the digits fit the cell.
                    Some(v) if v.abs() >= 9.95 => format!("{v:+.0}"),
                    Some(v) => format!("{v:+.1}"),
                    None if r == c => String::new(),
                    None => "-".to_string(),
                };
                if !label.is_empty() {
                    root.draw(&Text::new(
                        label,
                        (x + cell / 2, y + cell / 2),
                        value.clone(),
                    ))
                    .map_err(err("time matrix"))?;
                }
            }
        }
        // Colour bar under the matrix.
        let bar_y = top + cell * n as i32 + 14;
        let bar_w = cell * n as i32;
        let steps = 40;
        for k in 0..steps {
            let v = -scale + 2.0 * scale * (k as f64 + 0.5) / steps as f64;
            let x = left + bar_w * k / steps;
            let x2 = left + bar_w * (k + 1) / steps;
            root.draw(&Rectangle::new(
                [(x, bar_y), (x2, bar_y + 10)],
                diverging(v, scale).filled(),
            ))
            .map_err(err("time matrix"))?;
        }
        let small = TextStyle::from(("sans-serif", 11).into_font());
        for (x, text) in [
            (left, format!("{:+}", -scale)),
            (left + bar_w / 2, "0".to_string()),
            (left + bar_w, format!("{:+}", scale)),
        ] {
            root.draw(&Text::new(
                text,
                (x, bar_y + 22),
                small.clone().pos(Pos::new(HPos::Center, VPos::Center)),
            ))
            .map_err(err("time matrix"))?;
        }
        root.present().map_err(err("time matrix"))?;
    }
    Ok(buf)
}

/// Colour of each group, by its index in the report's sorted group list.
pub(super) fn group_colours(report: &Report) -> BTreeMap<&str, RGBColor> {
    report
        .groups
        .iter()
        .enumerate()
        .map(|(i, g)| (g.id.as_str(), palette(i)))
        .collect()
}

/// Side of one polar residual map, pixels: three sensors fit a row.
pub(super) const POLAR_PX: u32 = 205;

/// Cells with fewer residuals than this are drawn faint.
pub(super) const FEW_RESIDUALS: u64 = 10;

/// Which mean residual a polar map shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum ResidualKind {
    Range,
    Azimuth,
}

impl ResidualKind {
    pub(super) fn value(self, c: &ResidualCell) -> f64 {
        match self {
            ResidualKind::Range => c.mean_range_residual_m,
            ResidualKind::Azimuth => c.mean_azimuth_residual_deg,
        }
    }
    pub(super) fn title(self) -> &'static str {
        match self {
            ResidualKind::Range => "mean range residual (m)",
            ResidualKind::Azimuth => "mean azimuth residual (deg)",
        }
    }
}

/// One sensor's coverage cells as polar wedges (north up, clockwise),
/// coloured on [-scale, scale], with range rings every `ring_km`.
pub(super) fn residual_polar(
    cells: &[&ResidualCell],
    kind: ResidualKind,
    scale: f64,
) -> Result<String, ReportError> {
    let rmax_km = cells
        .iter()
        .fold(0.0f64, |m, c| m.max(c.range_max_m))
        .max(1.0)
        / 1000.0;
    let ring_km = nice_scale(rmax_km / 4.0);
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, (POLAR_PX, POLAR_PX)).into_drawing_area();
        root.fill(&WHITE).map_err(err("residual map"))?;
        let lim = rmax_km * 1.08;
        let mut chart = ChartBuilder::on(&root)
            .margin(6)
            .build_cartesian_2d(-lim..lim, -lim..lim)
            .map_err(err("residual map"))?;
        let polar = |r_km: f64, az_deg: f64| {
            let a = az_deg.to_radians();
            (r_km * a.sin(), r_km * a.cos())
        };
        for c in cells {
            let (r0, r1) = (c.range_min_m / 1000.0, c.range_max_m / 1000.0);
            // Arc points every 2 degrees at most, so wide cells stay round.
            let n = ((c.azimuth_max_deg - c.azimuth_min_deg) / 2.0)
                .ceil()
                .max(1.0) as usize;
            let mut pts = Vec::with_capacity(2 * n + 2);
            for k in 0..=n {
                let a = c.azimuth_min_deg
                    + (c.azimuth_max_deg - c.azimuth_min_deg) * k as f64 / n as f64;
                pts.push(polar(r1, a));
            }
            for k in (0..=n).rev() {
                let a = c.azimuth_min_deg
                    + (c.azimuth_max_deg - c.azimuth_min_deg) * k as f64 / n as f64;
                pts.push(polar(r0, a));
            }
            // A mean of a handful of residuals is mostly noise: drawn faint.
            let alpha = if c.count < FEW_RESIDUALS { 0.35 } else { 1.0 };
            chart
                .draw_series(std::iter::once(Polygon::new(
                    pts,
                    diverging(kind.value(c), scale).mix(alpha).filled(),
                )))
                .map_err(err("residual map"))?;
        }
        let grey = RGBColor(150, 150, 150);
        let mut r = ring_km;
        while r <= rmax_km + 1e-9 {
            let ring: Vec<(f64, f64)> = (0..=180).map(|k| polar(r, k as f64 * 2.0)).collect();
            chart
                .draw_series(LineSeries::new(ring, grey.stroke_width(1)))
                .map_err(err("residual map"))?;
            chart
                .draw_series(std::iter::once(Text::new(
                    format!("{r:.0} km"),
                    polar(r, 45.0),
                    ("sans-serif", 10).into_font().color(&RGBColor(90, 90, 90)),
                )))
                .map_err(err("residual map"))?;
            r += ring_km;
        }
        for az in [0.0, 90.0, 180.0, 270.0] {
            chart
                .draw_series(LineSeries::new(
                    [(0.0, 0.0), polar(rmax_km, az)],
                    grey.stroke_width(1),
                ))
                .map_err(err("residual map"))?;
        }
        chart
            .draw_series(std::iter::once(Text::new(
                "N",
                polar(rmax_km * 1.04, 0.0),
                ("sans-serif", 12)
                    .into_font()
                    .into_text_style(&root)
                    .pos(Pos::new(HPos::Center, VPos::Center)),
            )))
            .map_err(err("residual map"))?;
        root.present().map_err(err("residual map"))?;
    }
    Ok(buf)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn diverging_ends_and_centre() {
        assert_eq!(diverging(0.0, 1.0), RGBColor(255, 255, 255));
        assert_eq!(diverging(5.0, 1.0), RGBColor(178, 24, 43));
        assert_eq!(diverging(-1.0, 1.0), RGBColor(33, 102, 172));
        assert_eq!(diverging(3.0, 0.0), RGBColor(255, 255, 255));
    }

    #[test]
    fn thinning_keeps_ends_and_count() {
        let pts: Vec<(f64, f64)> = (0..10_000).map(|i| (i as f64, (i * i) as f64)).collect();
        let t = thin(&pts, 600);
        assert_eq!(t.len(), 600);
        assert_eq!(t[0], pts[0]);
        assert_eq!(*t.last().unwrap(), *pts.last().unwrap());
        assert!(t.windows(2).all(|w| w[0].0 < w[1].0));
        assert_eq!(thin(&pts[..10], 600).len(), 10);
    }

    #[test]
    fn coarsening_keeps_counts_and_weighted_means() {
        // 1 km x 1 deg cells out to 100 km: 36000 cells.
        let mut cells = Vec::new();
        for i in 0..100 {
            for j in 0..360 {
                cells.push(ResidualCell {
                    sensor: "R1".into(),
                    range_min_m: i as f64 * 1000.0,
                    range_max_m: (i + 1) as f64 * 1000.0,
                    azimuth_min_deg: j as f64,
                    azimuth_max_deg: (j + 1) as f64,
                    count: 1 + (i * j % 7) as u64,
                    mean_range_residual_m: (j as f64).to_radians().sin() * 10.0,
                    mean_azimuth_residual_deg: i as f64 * 1e-4,
                });
            }
        }
        let refs: Vec<&ResidualCell> = cells.iter().collect();
        let c = coarsen(&refs, MAX_MAP_CELLS);
        assert!(
            c.len() <= MAX_MAP_CELLS && c.len() > MAX_MAP_CELLS / 4,
            "{}",
            c.len()
        );
        let total: u64 = cells.iter().map(|c| c.count).sum();
        assert_eq!(c.iter().map(|c| c.count).sum::<u64>(), total);
        let wmean = |v: &[ResidualCell]| {
            v.iter()
                .map(|c| c.count as f64 * c.mean_range_residual_m)
                .sum::<f64>()
                / total as f64
        };
        assert!((wmean(&c) - wmean(&cells)).abs() < 1e-9);
        assert!(c
            .iter()
            .all(|x| x.range_min_m < x.range_max_m && x.azimuth_max_deg <= 360.0));
        // Few cells: unchanged.
        assert_eq!(coarsen(&refs[..50], MAX_MAP_CELLS).len(), 50);
    }

    #[test]
    fn nice_scales() {
        assert_eq!(nice_scale(0.0), 1.0);
        assert_eq!(nice_scale(3.2), 5.0);
        assert_eq!(nice_scale(12.0), 20.0);
        assert_eq!(nice_scale(0.0031), 0.005);
        assert_eq!(nice_scale(100.0), 100.0);
    }
}
