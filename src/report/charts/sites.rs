//! The site map: sensor sites on a latitude/longitude graticule, each
//! with its coverage circle, overlap edges by weight and weak links drawn
//! so they cannot be taken for overlap. Edges that would pass over another
//! site are bent around it; labels are placed where they collide least.

use std::collections::BTreeMap;

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::element::DashedPathElement;

use super::{err, group_colours};
use crate::geo::{geodesic_circle, lon_near};
use crate::report::model::Report;
use crate::report::ReportError;

const SIZE: u32 = 560;
const WEAK: RGBColor = RGBColor(214, 39, 40);
/// Pixels within which an edge is taken to pass over a site.
const CLEARANCE_PX: f64 = 12.0;
/// Above this many pairs the weights are not written on the edges (the
/// pair table has them); the widths still show them.
const MAX_EDGE_LABELS: usize = 15;

/// A sensor to draw: id, site and coverage radius.
struct Site<'a> {
    id: &'a str,
    lat: f64,
    lon: f64,
    range_m: Option<f64>,
}

/// The coverage circle as (lon, lat) points, every 4 degrees of bearing
/// (clockwise from north; the drawing does not care which way round).
fn coverage_ring(lat: f64, lon: f64, range_m: f64) -> Vec<(f64, f64)> {
    geodesic_circle(lat, lon, range_m, 90)
        .into_iter()
        .rev()
        .map(|(lat, lon)| (lon, lat))
        .collect()
}

/// Distance from `p` to the segment `a`-`b`, pixels.
fn segment_distance(p: (f64, f64), a: (f64, f64), b: (f64, f64)) -> f64 {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 {
        (((p.0 - a.0) * dx + (p.1 - a.1) * dy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    ((p.0 - a.0 - t * dx).powi(2) + (p.1 - a.1 - t * dy).powi(2)).sqrt()
}

/// The edge from `a` to `b` in pixels: straight when it clears every other
/// site, else a quadratic curve bent to the side that clears them best.
pub(super) fn edge_path(a: (f64, f64), b: (f64, f64), others: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let clearance = |path: &[(f64, f64)]| {
        others
            .iter()
            .map(|&p| {
                path.windows(2)
                    .map(|w| segment_distance(p, w[0], w[1]))
                    .fold(f64::MAX, f64::min)
            })
            .fold(f64::MAX, f64::min)
    };
    let straight = vec![a, b];
    if clearance(&straight) >= CLEARANCE_PX {
        return straight;
    }
    let (mx, my) = ((a.0 + b.0) / 2.0, (a.1 + b.1) / 2.0);
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let mut best = straight;
    let mut best_c = clearance(&best);
    for bend in [0.25, -0.25, 0.45, -0.45] {
        let c = (mx - dy * bend, my + dx * bend);
        let path: Vec<(f64, f64)> = (0..=24)
            .map(|k| {
                let t = k as f64 / 24.0;
                let u = 1.0 - t;
                (
                    u * u * a.0 + 2.0 * u * t * c.0 + t * t * b.0,
                    u * u * a.1 + 2.0 * u * t * c.1 + t * t * b.1,
                )
            })
            .collect();
        let cl = clearance(&path);
        if cl > best_c + 1e-9 {
            best_c = cl;
            best = path;
        }
        if best_c >= CLEARANCE_PX {
            break;
        }
    }
    best
}

/// A label's box: left, top, right, bottom (pixels).
type Rect = (f64, f64, f64, f64);

fn overlap(a: Rect, b: Rect) -> f64 {
    let w = (a.2.min(b.2) - a.0.max(b.0)).max(0.0);
    let h = (a.3.min(b.3) - a.1.max(b.1)).max(0.0);
    w * h
}

/// Label boxes for sites at `pts` (pixels) with texts of `chars`
/// characters: each tries four corners around its site and takes the one
/// that overlaps the labels placed so far and the sites least.
pub(super) fn place_labels(pts: &[(f64, f64)], chars: &[usize]) -> Vec<Rect> {
    const CHAR_W: f64 = 8.5;
    const H: f64 = 14.0;
    let sites: Vec<Rect> = pts
        .iter()
        .map(|p| (p.0 - 7.0, p.1 - 7.0, p.0 + 7.0, p.1 + 7.0))
        .collect();
    let mut placed: Vec<Rect> = Vec::new();
    for (p, &n) in pts.iter().zip(chars) {
        let w = CHAR_W * n as f64;
        let candidates = [
            (p.0 + 8.0, p.1 - 6.0 - H),
            (p.0 + 8.0, p.1 + 6.0),
            (p.0 - 8.0 - w, p.1 - 6.0 - H),
            (p.0 - 8.0 - w, p.1 + 6.0),
        ];
        let score = |r: Rect| {
            let edge = if r.0 < 0.0 || r.1 < 0.0 || r.2 > SIZE as f64 || r.3 > SIZE as f64 {
                1e6
            } else {
                0.0
            };
            placed
                .iter()
                .chain(&sites)
                .map(|&o| overlap(r, o))
                .sum::<f64>()
                + edge
        };
        let mut best = (
            candidates[0].0,
            candidates[0].1,
            candidates[0].0 + w,
            candidates[0].1 + H,
        );
        let mut best_s = score(best);
        for &(x, y) in &candidates[1..] {
            let r = (x, y, x + w, y + H);
            let s = score(r);
            if s < best_s - 1e-9 {
                best = r;
                best_s = s;
            }
        }
        placed.push(best);
    }
    placed
}

fn degrees(v: f64, pos: char, neg: char) -> String {
    let h = if v >= 0.0 { pos } else { neg };
    let v = v.abs();
    if (v - v.round()).abs() < 1e-9 {
        format!("{v:.0}°{h}")
    } else {
        format!("{v:.1}°{h}")
    }
}

/// The site map, or None without any site.
pub(crate) fn site_map(
    report: &Report,
    coverage_m: &BTreeMap<String, f64>,
) -> Result<Option<String>, ReportError> {
    let sites = sites_of(report, coverage_m);
    if sites.is_empty() {
        return Ok(None);
    }
    let rings: Vec<Option<Vec<(f64, f64)>>> = sites
        .iter()
        .map(|s| s.range_m.map(|r| coverage_ring(s.lat, s.lon, r)))
        .collect();
    let view = View::around(&sites, &rings);
    let gcol = group_colours(report);
    let colour_of = |id: &str| {
        report
            .sensor(id)
            .and_then(|s| s.group.as_deref())
            .and_then(|g| gcol.get(g).copied())
            .unwrap_or(RGBColor(160, 160, 160))
    };
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, (SIZE, SIZE)).into_drawing_area();
        root.fill(&WHITE).map_err(err("site map"))?;
        let mut chart = graticule(&root, &view)?;
        draw_coverage(&mut chart, &sites, &rings, &colour_of)?;
        let px: BTreeMap<&str, (f64, f64)> = sites
            .iter()
            .map(|s| {
                let (x, y) = chart.backend_coord(&(s.lon, s.lat));
                (s.id, (x as f64, y as f64))
            })
            .collect();
        draw_links(&root, report, &px)?;
        draw_sites(&root, &sites, &px, &colour_of)?;
        root.present().map_err(err("site map"))?;
    }
    Ok(Some(buf))
}

type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;
type Chart<'a, 'b> = ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// The sensors with a known site. Longitudes are taken near the first
/// one's, so a network across the antimeridian is drawn in one piece.
fn sites_of<'a>(report: &'a Report, coverage_m: &BTreeMap<String, f64>) -> Vec<Site<'a>> {
    let mut sites: Vec<Site> = report
        .sensors
        .iter()
        .filter_map(|s| {
            Some(Site {
                id: s.id.as_str(),
                lat: s.lat_deg?,
                lon: s.lon_deg?,
                range_m: coverage_m.get(&s.id).copied(),
            })
        })
        .collect();
    if let Some(lon0) = sites.first().map(|s| s.lon) {
        for s in &mut sites {
            s.lon = lon_near(s.lon, lon0);
        }
    }
    sites
}

/// The map's window, degrees: centre and half widths east and north.
struct View {
    cx: f64,
    cy: f64,
    half_e: f64,
    half_n: f64,
}

impl View {
    /// Around every site and coverage circle with a small margin, so no
    /// circle is cut off at the frame.
    fn around(sites: &[Site], rings: &[Option<Vec<(f64, f64)>>]) -> View {
        let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        let all = sites
            .iter()
            .map(|s| (s.lon, s.lat))
            .chain(rings.iter().flatten().flatten().copied());
        for (x, y) in all {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
        let lat0 = (y0 + y1) / 2.0;
        let coslat = lat0.to_radians().cos().max(0.05);
        // Equal scales east and north at the centre latitude (plate carree
        // stretched by 1/cos): distances look like distances.
        let half_n = ((y1 - y0) / 2.0).max((x1 - x0) / 2.0 * coslat).max(0.05) * 1.06;
        let half_e = half_n / coslat;
        let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
        View {
            cx,
            cy,
            half_e,
            half_n,
        }
    }
}

/// The chart in degrees with a faint graticule, labelled E/W and N/S so
/// the reader can place the network without a base map.
fn graticule<'a, 'b>(root: &'a Area<'b>, v: &View) -> Result<Chart<'a, 'b>, ReportError> {
    let mut chart = ChartBuilder::on(root)
        .margin(10)
        .x_label_area_size(24)
        .y_label_area_size(50)
        .build_cartesian_2d(
            (v.cx - v.half_e)..(v.cx + v.half_e),
            (v.cy - v.half_n)..(v.cy + v.half_n),
        )
        .map_err(err("site map"))?;
    chart
        .configure_mesh()
        .x_labels(6)
        .y_labels(6)
        .x_label_formatter(&|v| degrees(lon_near(*v, 0.0), 'E', 'W'))
        .y_label_formatter(&|v| degrees(*v, 'N', 'S'))
        .label_style(("sans-serif", 11))
        .light_line_style(RGBColor(242, 242, 242))
        .bold_line_style(RGBColor(215, 215, 215))
        .draw()
        .map_err(err("site map"))?;
    Ok(chart)
}

/// Coverage circles first, faintly filled in the group's colour, so that
/// everything else is drawn over them and overlaps show as darker areas.
fn draw_coverage(
    chart: &mut Chart,
    sites: &[Site],
    rings: &[Option<Vec<(f64, f64)>>],
    colour_of: &dyn Fn(&str) -> RGBColor,
) -> Result<(), ReportError> {
    for (s, ring) in sites.iter().zip(rings) {
        if let Some(ring) = ring {
            let c = colour_of(s.id);
            chart
                .draw_series(std::iter::once(Polygon::new(
                    ring.clone(),
                    c.mix(0.05).filled(),
                )))
                .map_err(err("site map"))?;
            chart
                .draw_series(LineSeries::new(
                    ring.iter().copied(),
                    c.mix(0.5).stroke_width(1),
                ))
                .map_err(err("site map"))?;
        }
    }
    Ok(())
}

/// The pairs as edges between the sites' pixels `px`, widths by weight
/// relative to the heaviest; weak links dashed red so they cannot be taken
/// for overlap.
fn draw_links(
    root: &Area,
    report: &Report,
    px: &BTreeMap<&str, (f64, f64)>,
) -> Result<(), ReportError> {
    let weak: Vec<(&str, &str)> = report
        .groups
        .iter()
        .flat_map(|g| g.weak_links.iter().map(|[a, b]| (a.as_str(), b.as_str())))
        .collect();
    let wmax = report.pairs.iter().fold(0.0f64, |m, p| m.max(p.weight));
    let label_edges = report.pairs.len() <= MAX_EDGE_LABELS;
    // Weak links last, so no overlap edge is drawn over them.
    let mut pairs: Vec<_> = report.pairs.iter().collect();
    pairs.sort_by_key(|p| weak.contains(&(p.a.as_str(), p.b.as_str())));
    for p in pairs {
        let (Some(&a), Some(&b)) = (px.get(p.a.as_str()), px.get(p.b.as_str())) else {
            continue;
        };
        let others: Vec<(f64, f64)> = px
            .iter()
            .filter(|(id, _)| **id != p.a && **id != p.b)
            .map(|(_, &q)| q)
            .collect();
        let path = edge_path(a, b, &others);
        let ipath: Vec<(i32, i32)> = path
            .iter()
            .map(|&(x, y)| (x.round() as i32, y.round() as i32))
            .collect();
        let is_weak = weak.contains(&(p.a.as_str(), p.b.as_str()));
        let width = if wmax > 0.0 {
            1 + (6.0 * p.weight / wmax).round() as u32
        } else {
            1
        };
        if is_weak {
            root.draw(&DashedPathElement::new(
                ipath.clone(),
                9,
                5,
                WEAK.stroke_width(width.max(3)),
            ))
            .map_err(err("site map"))?;
        } else {
            root.draw(&PathElement::new(
                ipath.clone(),
                RGBColor(90, 90, 90).mix(0.8).stroke_width(width),
            ))
            .map_err(err("site map"))?;
        }
        if label_edges || is_weak {
            draw_edge_label(root, &ipath, p.weight, is_weak)?;
        }
    }
    Ok(())
}

/// The weight at the edge's middle; a weak link's says "weak" too, since
/// it is written even when the other edges' weights are left to the table.
fn draw_edge_label(
    root: &Area,
    ipath: &[(i32, i32)],
    weight: f64,
    is_weak: bool,
) -> Result<(), ReportError> {
    let mid = ipath[ipath.len() / 2];
    let mid = if ipath.len() == 2 {
        ((ipath[0].0 + ipath[1].0) / 2, (ipath[0].1 + ipath[1].1) / 2)
    } else {
        mid
    };
    let w = if weight < 10.0 {
        format!("{:.1}", weight)
    } else {
        format!("{:.0}", weight)
    };
    let (text, colour) = if is_weak {
        (format!("weak {w}"), WEAK)
    } else {
        (w, RGBColor(60, 60, 60))
    };
    root.draw(&Text::new(
        text,
        mid,
        ("sans-serif", 11)
            .into_font()
            .color(&colour)
            .pos(Pos::new(HPos::Center, VPos::Center)),
    ))
    .map_err(err("site map"))
}

/// The sites last, over the edges, with their ids where the labels
/// collide least.
fn draw_sites(
    root: &Area,
    sites: &[Site],
    px: &BTreeMap<&str, (f64, f64)>,
    colour_of: &dyn Fn(&str) -> RGBColor,
) -> Result<(), ReportError> {
    let pts: Vec<(f64, f64)> = sites.iter().map(|s| px[s.id]).collect();
    let chars: Vec<usize> = sites.iter().map(|s| s.id.chars().count()).collect();
    let labels = place_labels(&pts, &chars);
    for ((s, &(x, y)), rect) in sites.iter().zip(&pts).zip(&labels) {
        let (x, y) = (x.round() as i32, y.round() as i32);
        root.draw(&Circle::new((x, y), 7, colour_of(s.id).filled()))
            .map_err(err("site map"))?;
        root.draw(&Circle::new((x, y), 7, BLACK.stroke_width(1)))
            .map_err(err("site map"))?;
        root.draw(&Text::new(
            s.id.to_string(),
            (rect.0.round() as i32, rect.3.round() as i32),
            ("sans-serif", 14)
                .into_font()
                .style(FontStyle::Bold)
                .into_text_style(root)
                .pos(Pos::new(HPos::Left, VPos::Bottom)),
        ))
        .map_err(err("site map"))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geo::Geodetic;

    #[test]
    fn edges_bend_around_a_site_in_the_way() {
        let straight = edge_path((0.0, 0.0), (100.0, 0.0), &[(50.0, 40.0)]);
        assert_eq!(straight.len(), 2);
        let bent = edge_path((0.0, 0.0), (100.0, 0.0), &[(50.0, 2.0)]);
        assert!(bent.len() > 2);
        let clear = bent
            .windows(2)
            .map(|w| segment_distance((50.0, 2.0), w[0], w[1]))
            .fold(f64::MAX, f64::min);
        assert!(clear >= CLEARANCE_PX, "{clear}");
        assert_eq!(bent[0], (0.0, 0.0));
        assert_eq!(*bent.last().unwrap(), (100.0, 0.0));
    }

    #[test]
    fn labels_avoid_each_other() {
        // Two sites 10 px apart: their labels must not overlap.
        let l = place_labels(&[(200.0, 200.0), (210.0, 200.0)], &[3, 3]);
        assert_eq!(overlap(l[0], l[1]), 0.0, "{l:?}");
    }

    #[test]
    fn coverage_ring_has_the_radius() {
        let ring = coverage_ring(45.0, 5.0, 200_000.0);
        assert_eq!(ring.len(), 91);
        let c = Geodetic {
            lat_deg: 45.0,
            lon_deg: 5.0,
            alt_m: 0.0,
        };
        for &(lon, lat) in &ring {
            let p = Geodetic {
                lat_deg: lat,
                lon_deg: lon,
                alt_m: 0.0,
            };
            let (d, _) = crate::geo::geodesic_inverse(&c, &p);
            assert!((d - 200_000.0).abs() < 1.0, "{d}");
        }
    }

    #[test]
    fn degree_labels() {
        assert_eq!(degrees(12.0, 'N', 'S'), "12°N");
        assert_eq!(degrees(-1.5, 'E', 'W'), "1.5°W");
    }
}
