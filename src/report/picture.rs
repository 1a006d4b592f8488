//! The data of the paper's Figure 3-1: for the busiest area at the end of
//! the night, the confirmed tracks and their correlated plots of the run
//! with bias control beside those of a comparison replay of the same
//! window without it. Plots are placed from the run's own residual rows
//! (the plot's range and azimuth as the tracker used them: corrected in
//! the run with bias control, raw in the comparison), so each panel shows
//! exactly what its tracker saw. Reads the two run folders; draws nothing.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use super::ReportError;
use crate::geo::{geodesic_step, ground_range_from_slant, local_earth_radius, lon_near, Geodetic};
use crate::model::Sensor;
use crate::run_folder::for_each_batch;
use crate::run_folder::read_run_json;
use crate::run_folder::tables::{residuals, tracks};

/// Length of the comparison replay without bias control that `audit`
/// runs at the end of the night: a cold start has confirmed its tracks
/// well before the picture's span begins. The default tables of a run
/// cover this window.
pub const COMPARISON_WINDOW_S: f64 = crate::run_folder::TAIL_TABLES_S;
/// Length of the picture's time span, ending at the comparison window's
/// end: long enough for tracks, short enough that they stay apart.
pub const SPAN_S: f64 = 240.0;
/// Side of the square area shown, m.
pub const AREA_M: f64 = 50_000.0;
/// Grid step of the search for the busiest area, m.
const SEARCH_CELL_M: f64 = AREA_M / 2.0;
/// Height used to place a plot whose track has none (the tracker's own
/// default is not written; a plot's ground position hardly depends on it
/// at the ranges where tracks from several sensors meet).
const UNKNOWN_HEIGHT_M: f64 = 6000.0;

/// One correlated plot: position in the area (east, north; m from its
/// centre), the track it went to and the sensor that saw it.
#[derive(Debug, Clone, PartialEq)]
pub struct PicturePlot {
    pub east_m: f64,
    pub north_m: f64,
    pub track: u64,
    pub sensor: String,
    /// Predicted track minus plot, m (the tracker's deviation).
    pub deviation_m: f64,
}

/// One run's side of the figure.
#[derive(Debug, Clone, PartialEq)]
pub struct PicturePanel {
    /// Confirmed track paths (east, north; m), by track id.
    pub tracks: BTreeMap<u64, Vec<(f64, f64)>>,
    pub plots: Vec<PicturePlot>,
}

impl PicturePanel {
    /// RMS of the plots' deviations from their tracks' predictions, m.
    pub fn rms_deviation_m(&self) -> Option<f64> {
        if self.plots.is_empty() {
            return None;
        }
        let s: f64 = self.plots.iter().map(|p| p.deviation_m.powi(2)).sum();
        Some((s / self.plots.len() as f64).sqrt())
    }
}

/// Both sides and where they are.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackPicture {
    pub centre_lat_deg: f64,
    pub centre_lon_deg: f64,
    pub side_m: f64,
    pub span_ns: [i64; 2],
    pub with_bias_control: PicturePanel,
    pub without_bias_control: PicturePanel,
}

/// A residual row of the span with its plot placed on the ellipsoid.
struct Placed {
    lat: f64,
    lon: f64,
    track: u64,
    sensor: String,
    deviation_m: f64,
}

/// A confirmed track update: track id, time (ns), latitude, longitude.
type TrackUpdate = (u64, i64, f64, f64);

struct RunSide {
    plots: Vec<Placed>,
    /// Confirmed updates, in file order.
    tracks: Vec<TrackUpdate>,
}

fn in_span(t: i64, span: [i64; 2]) -> bool {
    t >= span[0] && t <= span[1]
}

/// Confirmed track updates of the span, and the height of each update's
/// plot where the track has one.
fn read_tracks(
    run: &Path,
    span: [i64; 2],
) -> Result<(Vec<TrackUpdate>, BTreeMap<u64, f64>), ReportError> {
    let mut out = Vec::new();
    let mut heights = BTreeMap::new();
    for_each_batch(&run.join(crate::run_folder::TRACKS_FILE), |b| {
        let (id, time, plot) = (
            b.col(tracks::TRACK_ID)?,
            b.col(tracks::TIME_NS)?,
            b.col(tracks::PLOT_ID)?,
        );
        let (lat, lon, alt) = (
            b.col(tracks::LAT_DEG)?,
            b.col(tracks::LON_DEG)?,
            b.col(tracks::ALT_M)?,
        );
        let confirmed = b.bools(tracks::CONFIRMED)?;
        for r in 0..b.rows() {
            let t = time.time_ns(r)?;
            if !in_span(t, span) || !confirmed.value(r) {
                continue;
            }
            out.push((id.u64(r)?, t, lat.f64(r)?, lon.f64(r)?));
            if let Some(h) = alt.opt_f64(r)? {
                heights.insert(plot.u64(r)?, h);
            }
        }
        Ok::<(), ReportError>(())
    })?;
    Ok((out, heights))
}

fn read_side(
    run: &Path,
    span: [i64; 2],
    sites: &BTreeMap<&str, &Sensor>,
) -> Result<RunSide, ReportError> {
    let (tracks, heights) = read_tracks(run, span)?;
    let mut plots = Vec::new();
    for_each_batch(&run.join(crate::run_folder::RESIDUALS_FILE), |b| {
        let (plot, track, sensor) = (
            b.col(residuals::PLOT_ID)?,
            b.col(residuals::TRACK_ID)?,
            b.col(residuals::SENSOR)?,
        );
        let (time, range, az) = (
            b.col(residuals::TIME_NS)?,
            b.col(residuals::RANGE_M)?,
            b.col(residuals::AZIMUTH_DEG)?,
        );
        let (dx, dy) = (b.col(residuals::DX_M)?, b.col(residuals::DY_M)?);
        for r in 0..b.rows() {
            if !in_span(time.time_ns(r)?, span) {
                continue;
            }
            let id = sensor.str(r)?;
            let Some(site) = sites.get(id) else {
                continue;
            };
            let h = heights
                .get(&plot.u64(r)?)
                .copied()
                .unwrap_or(UNKNOWN_HEIGHT_M);
            let re = local_earth_radius(site.lat_deg) * 4.0 / 3.0;
            let ground = ground_range_from_slant(range.f64(r)?, site.alt_m, h, re);
            let start = Geodetic {
                lat_deg: site.lat_deg,
                lon_deg: site.lon_deg,
                alt_m: 0.0,
            };
            let (g, _) = geodesic_step(&start, az.f64(r)?.to_radians(), ground);
            plots.push(Placed {
                lat: g.lat_deg,
                lon: g.lon_deg,
                track: track.u64(r)?,
                sensor: id.to_string(),
                deviation_m: dx.f64(r)?.hypot(dy.f64(r)?),
            });
        }
        Ok::<(), ReportError>(())
    })?;
    Ok(RunSide { plots, tracks })
}

/// East and north of `(lat, lon)` from the centre, m (equirectangular:
/// the area is 50 km wide).
fn local(lat: f64, lon: f64, c_lat: f64, c_lon: f64) -> (f64, f64) {
    let r = local_earth_radius(c_lat);
    let dlon = lon_near(lon, c_lon) - c_lon;
    (
        dlon.to_radians() * r * c_lat.to_radians().cos(),
        (lat - c_lat).to_radians() * r,
    )
}

/// Centre of the busiest area: the search cell (and its neighbours) with
/// the most plots on tracks that several sensors contribute to. Ties go to
/// the lowest cell, so the choice is reproducible.
fn busiest_centre(side: &RunSide) -> Option<(f64, f64)> {
    let mut sensors_of: BTreeMap<u64, BTreeSet<&str>> = BTreeMap::new();
    for p in &side.plots {
        sensors_of.entry(p.track).or_default().insert(&p.sensor);
    }
    let shared: Vec<&Placed> = side
        .plots
        .iter()
        .filter(|p| sensors_of.get(&p.track).is_some_and(|s| s.len() >= 2))
        .collect();
    let first = shared.first()?;
    let (lat0, lon0) = (first.lat, first.lon);
    let mut counts: BTreeMap<(i64, i64), u64> = BTreeMap::new();
    for p in &shared {
        let (e, n) = local(p.lat, p.lon, lat0, lon0);
        let key = (
            (e / SEARCH_CELL_M).floor() as i64,
            (n / SEARCH_CELL_M).floor() as i64,
        );
        *counts.entry(key).or_default() += 1;
    }
    // A 2x2 block of cells is one area: score each block by its sum.
    let mut best: Option<((i64, i64), u64)> = None;
    for &(i, j) in counts.keys() {
        for (bi, bj) in [(i - 1, j - 1), (i - 1, j), (i, j - 1), (i, j)] {
            let s: u64 = [(bi, bj), (bi + 1, bj), (bi, bj + 1), (bi + 1, bj + 1)]
                .iter()
                .filter_map(|k| counts.get(k))
                .sum();
            if best.is_none_or(|(k, b)| s > b || (s == b && (bi, bj) < k)) {
                best = Some(((bi, bj), s));
            }
        }
    }
    let ((bi, bj), _) = best?;
    let (e, n) = (
        (bi + 1) as f64 * SEARCH_CELL_M,
        (bj + 1) as f64 * SEARCH_CELL_M,
    );
    let r = local_earth_radius(lat0);
    let lat = lat0 + (n / r).to_degrees();
    let lon = lon0 + (e / (r * lat0.to_radians().cos())).to_degrees();
    Some((lat, lon))
}

fn panel(side: &RunSide, c_lat: f64, c_lon: f64) -> PicturePanel {
    let half = AREA_M / 2.0;
    let inside = |(e, n): (f64, f64)| e.abs() <= half && n.abs() <= half;
    let mut tracks: BTreeMap<u64, Vec<(f64, f64)>> = BTreeMap::new();
    let mut updates = side.tracks.clone();
    updates.sort_by_key(|u| (u.0, u.1));
    for (id, _, lat, lon) in updates {
        let p = local(lat, lon, c_lat, c_lon);
        if inside(p) {
            tracks.entry(id).or_default().push(p);
        }
    }
    let plots = side
        .plots
        .iter()
        .filter_map(|p| {
            let (e, n) = local(p.lat, p.lon, c_lat, c_lon);
            inside((e, n)).then(|| PicturePlot {
                east_m: e,
                north_m: n,
                track: p.track,
                sensor: p.sensor.clone(),
                deviation_m: p.deviation_m,
            })
        })
        .collect();
    PicturePanel { tracks, plots }
}

/// The figure from the run `main` (with bias control) and the comparison
/// run `without` (the same store replayed over a window at the end without
/// it). None when the window holds no track seen by two sensors.
pub fn load(
    main: &Path,
    without: &Path,
    sensors: &[Sensor],
) -> Result<Option<TrackPicture>, ReportError> {
    let cmp = read_run_json(without)?;
    if cmp.bias_control != Some(false) {
        return Err(ReportError::invalid(
            &without.join("run.json").display().to_string(),
            "the comparison run must be a replay without bias control".to_string(),
        ));
    }
    let Some([_, w1]) = cmp.time_range_ns else {
        return Ok(None);
    };
    let span = [w1 - (SPAN_S * 1e9) as i64, w1];
    let main_run = read_run_json(main)?;
    if main_run.tables_from_ns.is_some_and(|from| from > span[0]) {
        main_run.require_full_tables(main, "the track picture of the comparison run's window")?;
    }
    let sites: BTreeMap<&str, &Sensor> = sensors.iter().map(|s| (s.id.as_str(), s)).collect();
    let with = read_side(main, span, &sites)?;
    let Some((c_lat, c_lon)) = busiest_centre(&with) else {
        return Ok(None);
    };
    let without_side = read_side(without, span, &sites)?;
    Ok(Some(TrackPicture {
        centre_lat_deg: c_lat,
        centre_lon_deg: c_lon,
        side_m: AREA_M,
        span_ns: span,
        with_bias_control: panel(&with, c_lat, c_lon),
        without_bias_control: panel(&without_side, c_lat, c_lon),
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn placed(lat: f64, lon: f64, track: u64, sensor: &str) -> Placed {
        Placed {
            lat,
            lon,
            track,
            sensor: sensor.to_string(),
            deviation_m: 100.0,
        }
    }

    #[test]
    fn the_busiest_area_is_where_shared_tracks_are() {
        // 30 plots of a two-sensor track near (50.0, 8.0); 100 plots of a
        // single-sensor track far away do not count.
        let mut plots: Vec<Placed> = (0..30)
            .map(|k| {
                placed(
                    50.0 + k as f64 * 1e-3,
                    8.0,
                    1,
                    if k % 2 == 0 { "A" } else { "B" },
                )
            })
            .collect();
        plots.extend((0..100).map(|k| placed(52.0 + k as f64 * 1e-3, 10.0, 2, "A")));
        let side = RunSide {
            plots,
            tracks: Vec::new(),
        };
        let (lat, lon) = busiest_centre(&side).unwrap();
        let (e, n) = local(50.015, 8.0, lat, lon);
        assert!(
            e.abs() < AREA_M / 2.0 && n.abs() < AREA_M / 2.0,
            "{lat} {lon}"
        );
        let p = panel(&side, lat, lon);
        assert_eq!(p.plots.len(), 30);
        assert!((p.rms_deviation_m().unwrap() - 100.0).abs() < 1e-9);
    }

    #[test]
    fn local_coordinates() {
        let (e, n) = local(50.0, 8.0, 50.0, 8.0);
        assert_eq!((e, n), (0.0, 0.0));
        let (e, n) = local(50.1, 8.0, 50.0, 8.0);
        assert!(e.abs() < 1e-9 && (n - 11_120.0).abs() < 50.0, "{n}");
    }
}
