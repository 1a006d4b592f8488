//! GeoJSON (RFC 7946) of a night: site Points, coverage Polygons and
//! thinned track LineStrings, as one FeatureCollection file for QGIS and as
//! the feature lists the MCAP's `foxglove.GeoJSON` topics carry. Each
//! feature's `layer` property says which of the three it is.

use std::io::{self, Write};
use std::path::Path;

use serde::Serialize;

use super::{Night, Site, TrackPath};
use crate::geo::geodesic_circle;
use crate::model::{format_mode3a, format_mode_s, SensorKind};
use crate::report::ReportError;
use crate::util::format_utc_ns;

/// Vertices of a coverage circle: every 2.5 degrees, so the chords of a
/// 250 km circle stay within 60 m of it.
pub(super) const CIRCLE_VERTICES: usize = 144;

/// 1e-7 degrees is 1.1 cm: finer digits only bloat the file (RFC 7946
/// section 11.2).
const DECIMALS_SCALE: f64 = 1e7;

#[derive(Debug, Serialize)]
pub(super) struct Feature<'a> {
    #[serde(rename = "type")]
    kind: &'static str,
    geometry: Geometry,
    properties: Properties<'a>,
}

/// Positions are [lon, lat].
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "type", content = "coordinates")]
pub(super) enum Geometry {
    Point([f64; 2]),
    LineString(Vec<[f64; 2]>),
    Polygon(Vec<Vec<[f64; 2]>>),
}

#[derive(Debug, Serialize)]
#[serde(tag = "layer", rename_all = "lowercase")]
enum Properties<'a> {
    Site {
        id: &'a str,
        name: Option<&'a str>,
        kind: SensorKind,
        group: Option<&'a str>,
        alt_m: f64,
        max_range_m: Option<f64>,
    },
    Coverage {
        id: &'a str,
        group: Option<&'a str>,
        max_range_m: f64,
    },
    Track {
        track_id: u64,
        first_time: String,
        last_time: String,
        /// Four octal digits.
        mode3a: Option<String>,
        /// Six hex digits.
        mode_s: Option<String>,
        updates: u64,
    },
}

fn feature(geometry: Geometry, properties: Properties<'_>) -> Feature<'_> {
    Feature {
        kind: "Feature",
        geometry,
        properties,
    }
}

/// Writes the FeatureCollection of the whole night to `out` atomically.
pub(super) fn write(night: &Night, paths: &[TrackPath], out: &Path) -> Result<(), ReportError> {
    let mut features = site_features(&night.sites);
    features.extend(coverage_features(&night.sites));
    features.extend(path_features(paths));
    crate::util::write_atomic_with(out, |w| write_collection(w, &features))
        .map_err(|e| ReportError::io(out, e))
}

/// A FeatureCollection, one feature per line so that a diff of two nights'
/// files reads feature by feature.
pub(super) fn write_collection<W: Write>(w: &mut W, features: &[Feature<'_>]) -> io::Result<()> {
    w.write_all(b"{\"type\":\"FeatureCollection\",\"features\":[")?;
    for (k, f) in features.iter().enumerate() {
        w.write_all(if k == 0 { b"\n" } else { b",\n" })?;
        serde_json::to_writer(&mut *w, f)?;
    }
    w.write_all(b"\n]}\n")
}

/// The text of a FeatureCollection (a `foxglove.GeoJSON` message's field).
pub(super) fn collection_text(features: &[Feature<'_>]) -> String {
    let mut buf = Vec::new();
    write_collection(&mut buf, features).expect("writing to memory cannot fail");
    String::from_utf8(buf).expect("serde_json writes UTF-8")
}

pub(super) fn site_features(sites: &[Site]) -> Vec<Feature<'_>> {
    sites
        .iter()
        .map(|s| {
            feature(
                Geometry::Point(position(s.lat_deg, s.lon_deg)),
                Properties::Site {
                    id: &s.id,
                    name: s.name.as_deref(),
                    kind: s.kind,
                    group: s.group.as_deref(),
                    alt_m: s.alt_m,
                    max_range_m: s.max_range_m,
                },
            )
        })
        .collect()
}

/// A circle per site that has `max_range_m`.
pub(super) fn coverage_features(sites: &[Site]) -> Vec<Feature<'_>> {
    sites
        .iter()
        .filter_map(|s| {
            let r = s.max_range_m?;
            Some(feature(
                Geometry::Polygon(vec![coverage_ring(s.lat_deg, s.lon_deg, r)]),
                Properties::Coverage {
                    id: &s.id,
                    group: s.group.as_deref(),
                    max_range_m: r,
                },
            ))
        })
        .collect()
}

pub(super) fn path_features(paths: &[TrackPath]) -> Vec<Feature<'static>> {
    paths
        .iter()
        .map(|p| {
            feature(
                path_geometry(p),
                Properties::Track {
                    track_id: p.track_id,
                    first_time: format_utc_ns(p.first_ns),
                    last_time: format_utc_ns(p.last_ns),
                    mode3a: p.mode3a.map(format_mode3a),
                    mode_s: p.mode_s.map(format_mode_s),
                    updates: p.updates,
                },
            )
        })
        .collect()
}

/// A LineString needs two positions (RFC 7946 3.1.4): a track confirmed
/// for a single update is a Point.
fn path_geometry(p: &TrackPath) -> Geometry {
    let line: Vec<[f64; 2]> = p
        .points
        .iter()
        .map(|&(lat, lon)| position(lat, lon))
        .collect();
    match line.as_slice() {
        [one] => Geometry::Point(*one),
        _ => Geometry::LineString(line),
    }
}

/// The geodesic circle of `radius_m` around a site: the exterior ring of
/// a polygon, counter-clockwise (RFC 7946 3.1.6) and closed. Longitudes
/// stay continuous across the antimeridian (they may pass 180) rather than
/// splitting the polygon.
pub(super) fn coverage_ring(lat_deg: f64, lon_deg: f64, radius_m: f64) -> Vec<[f64; 2]> {
    geodesic_circle(lat_deg, lon_deg, radius_m, CIRCLE_VERTICES)
        .into_iter()
        .map(|(lat, lon)| position(lat, lon))
        .collect()
}

/// [lon, lat] at 7 decimals.
fn position(lat_deg: f64, lon_deg: f64) -> [f64; 2] {
    let r = |x: f64| (x * DECIMALS_SCALE).round() / DECIMALS_SCALE;
    [r(lon_deg), r(lat_deg)]
}

#[cfg(test)]
mod tests {
    use super::super::tests::fix;
    use super::super::track_paths;
    use super::*;
    use crate::geo::{geodesic_inverse, Geodetic};

    /// Twice the signed area (shoelace): positive counter-clockwise.
    fn signed_area2(ring: &[[f64; 2]]) -> f64 {
        ring.windows(2)
            .map(|w| w[0][0] * w[1][1] - w[1][0] * w[0][1])
            .sum()
    }

    fn site(id: &str, max_range_m: Option<f64>) -> Site {
        Site {
            id: id.to_string(),
            name: Some("west".into()),
            kind: SensorKind::Mssr,
            group: Some("G1".into()),
            lat_deg: 50.0,
            lon_deg: 9.0,
            alt_m: 300.0,
            max_range_m,
        }
    }

    #[test]
    fn coverage_ring_is_closed_counter_clockwise_and_on_the_circle() {
        let ring = coverage_ring(50.0, 9.0, 220_000.0);
        assert_eq!(ring.len(), CIRCLE_VERTICES + 1);
        assert_eq!(ring.first(), ring.last());
        assert!(signed_area2(&ring) > 0.0);
        let centre = Geodetic {
            lat_deg: 50.0,
            lon_deg: 9.0,
            alt_m: 0.0,
        };
        for p in &ring {
            let q = Geodetic {
                lat_deg: p[1],
                lon_deg: p[0],
                alt_m: 0.0,
            };
            let (d, _) = geodesic_inverse(&centre, &q);
            assert!((d - 220_000.0).abs() < 0.05, "{d}");
        }
        // The first vertex is due north.
        assert_eq!(ring[0][0], 9.0);
        assert!(ring[0][1] > 50.0);
    }

    #[test]
    fn coverage_ring_across_the_antimeridian_stays_continuous() {
        let ring = coverage_ring(-17.7, 179.5, 300_000.0);
        assert!(ring.windows(2).all(|w| (w[1][0] - w[0][0]).abs() < 1.0));
        assert!(ring.iter().any(|p| p[0] > 180.0));
        assert!(signed_area2(&ring) > 0.0);
    }

    #[test]
    fn positions_have_at_most_seven_decimals() {
        let p = position(50.123_456_789_1, 9.000_000_049);
        assert_eq!(p, [9.0, 50.123_456_8]);
        let text =
            serde_json::to_string(&Geometry::Point(position(1.0 / 3.0, -2.0 / 3.0))).unwrap();
        assert_eq!(
            text,
            r#"{"type":"Point","coordinates":[-0.6666667,0.3333333]}"#
        );
    }

    #[test]
    fn track_features_format_codes_and_times() {
        let mut fixes: Vec<_> = (0..3).map(|k| fix(42, 20.0 * k as f64)).collect();
        for f in &mut fixes {
            f.mode3a = Some(0o0012);
            f.mode_s = Some(0xAB12);
        }
        fixes.push(fix(43, 5.0));
        let paths = track_paths(&fixes);
        let text = collection_text(&path_features(&paths));
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(v["type"], "FeatureCollection");
        let f = &v["features"][0];
        assert_eq!(f["type"], "Feature");
        assert_eq!(f["geometry"]["type"], "LineString");
        assert_eq!(f["geometry"]["coordinates"].as_array().unwrap().len(), 3);
        let p = &f["properties"];
        assert_eq!(p["layer"], "track");
        assert_eq!(p["mode3a"], "0012");
        assert_eq!(p["mode_s"], "00AB12");
        assert_eq!(p["first_time"], "1970-01-01T00:00:00Z");
        assert_eq!(p["last_time"], "1970-01-01T00:00:40Z");
        assert_eq!(p["updates"], 3);
        // One update: a Point, codes unknown.
        let g = &v["features"][1];
        assert_eq!(g["geometry"]["type"], "Point");
        assert!(g["properties"]["mode3a"].is_null());
    }

    #[test]
    fn sites_and_coverage() {
        let sites = [site("S1", Some(100_000.0)), site("S2", None)];
        let text = collection_text(
            &site_features(&sites)
                .into_iter()
                .chain(coverage_features(&sites))
                .collect::<Vec<_>>(),
        );
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        let f = v["features"].as_array().unwrap();
        // Two sites, one circle: S2 has no max_range_m.
        assert_eq!(f.len(), 3);
        assert_eq!(
            f[0]["geometry"]["coordinates"],
            serde_json::json!([9.0, 50.0])
        );
        assert_eq!(f[0]["properties"]["kind"], "mssr");
        assert_eq!(f[0]["properties"]["group"], "G1");
        assert_eq!(f[2]["properties"]["layer"], "coverage");
        assert_eq!(f[2]["properties"]["id"], "S1");
        assert_eq!(f[2]["geometry"]["type"], "Polygon");
        // One feature per line between the collection's own two lines.
        assert_eq!(text.lines().count(), 3 + 2);
    }
}
