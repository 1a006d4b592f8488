//! Independent references for `radalign::geo`: published EPSG / PROJ worked
//! examples for ECEF and ENU, an independent (bisection) ECEF inverse,
//! geographiclib-rs (Karney) for geodesics and distances, and closed-form
//! radar-horizon geometry for the 4/3-Earth model.
//!
//! geographiclib-rs 0.2 has only the geodesic classes (no Geocentric or
//! LocalCartesian), so ECEF and ENU are checked against the published
//! numbers and an independent solver instead.

// Published reference values are quoted with all their digits.
#![allow(clippy::excessive_precision)]

use geographiclib_rs::{DirectGeodesic, Geodesic, InverseGeodesic};
use nalgebra::{Vector2, Vector3};
use proptest::prelude::*;
use radalign::geo::*;

fn dms(d: f64, m: f64, s: f64) -> f64 {
    d + m / 60.0 + s / 3600.0
}

/// EPSG guidance note 7-2, method 9602 (WGS 84): 53 48 33.820 N,
/// 2 07 46.380 E, 73 m <-> X 3771793.968, Y 140253.342, Z 5124304.349.
#[test]
fn epsg_geocentric_example() {
    let g = Geodetic {
        lat_deg: dms(53.0, 48.0, 33.820),
        lon_deg: dms(2.0, 7.0, 46.380),
        alt_m: 73.0,
    };
    let p = ecef_from_geodetic(&g);
    let published = Vector3::new(3_771_793.968, 140_253.342, 5_124_304.349);
    // Published to the millimetre: rounding leaves at most 0.5 mm per axis.
    assert!((p - published).abs().max() < 0.5e-3 + 1e-9, "{p:?}");
    let back = geodetic_from_ecef(&published);
    // The published angles are to 0.001" (~3 cm), the height to the mm.
    assert!(
        (back.lat_deg - g.lat_deg).abs() < 0.0005 / 3600.0,
        "{back:?}"
    );
    assert!(
        (back.lon_deg - g.lon_deg).abs() < 0.0005 / 3600.0,
        "{back:?}"
    );
    assert!((back.alt_m - 73.0).abs() < 1e-3, "{back:?}");
}

/// EPSG method 9836 example (IOGP 373-7-2; values as PROJ's
/// builtins.gie reproduces them to 1e-12 m): topocentric origin given as
/// X0 3652755.3058, Y0 319574.6799, Z0 5201547.3536 (55 N, 5 E, 200 m,
/// rounded to 0.1 mm); the geocentric point above is at
/// E -189013.869090659922, N -128642.040305069168, U -4220.170822963638.
/// With the origin spelled geographically (55 N, 5 E, h0 = 0) PROJ gives
/// E -189013.869082128454, N -128642.040306101044, U -4020.170835842789.
#[test]
fn epsg_topocentric_example() {
    let p = Vector3::new(3_771_793.968, 140_253.342, 5_124_304.349);
    // Geographic origin at h0 = 0 and at 200 m: raising the origin along its
    // normal only lowers U by 200 m.
    for h0 in [0.0, 200.0] {
        let f = EnuFrame::new(Geodetic {
            lat_deg: 55.0,
            lon_deg: 5.0,
            alt_m: h0,
        });
        let e = f.enu_from_ecef(&p);
        let published = Vector3::new(
            -189_013.869_082_128_454,
            -128_642.040_306_101_044,
            -4_020.170_835_842_789 - h0,
        );
        // Exact rotations of 6e6 m coordinates: agreement to ~1e-8 m.
        assert!((e - published).abs().max() < 1e-6, "{e:?}");
        let back = f.ecef_from_enu(&published);
        assert!((back - p).abs().max() < 1e-6);
    }
    // Geocentric origin: same rotation, the published rounded origin.
    let mut f = EnuFrame::new(Geodetic {
        lat_deg: 55.0,
        lon_deg: 5.0,
        alt_m: 200.0,
    });
    let published_origin = Vector3::new(3_652_755.305_8, 319_574.679_9, 5_201_547.353_6);
    // The published origin is our origin rounded to 0.1 mm.
    assert!((f.origin_ecef - published_origin).abs().max() < 0.5e-4 + 1e-9);
    f.origin_ecef = published_origin;
    let e = f.enu_from_ecef(&p);
    let published = Vector3::new(
        -189_013.869_090_659_922,
        -128_642.040_305_069_168,
        -4_220.170_822_963_638,
    );
    assert!((e - published).abs().max() < 1e-6, "{e:?}");
}

/// The same published point through `SensorGeometry`: a sensor at the
/// topocentric origin sees it at some range/azimuth; converting that plot
/// at the published height must land on the plane position of the
/// published latitude/longitude.
#[test]
fn sensor_geometry_on_published_point() {
    let site = Geodetic {
        lat_deg: 55.0,
        lon_deg: 5.0,
        alt_m: 200.0,
    };
    let plane = SystemPlane::new(54.0, 4.0);
    let sg = SensorGeometry::new(site, &plane);
    let enu = Vector3::new(
        -189_013.869_082_128_454,
        -128_642.040_306_101_044,
        -4_220.170_835_842_789,
    );
    let p = polar_from_enu(&enu);
    let (lat, lon) = (dms(53.0, 48.0, 33.820), dms(2.0, 7.0, 46.380));
    let (xy, _) = sg.plane_from_polar(p.range_m, p.azimuth_rad, 73.0);
    let want = plane.plane_from_geodetic(lat, lon);
    // The published point carries the 0.5 mm rounding of its XYZ.
    assert!((xy - want).norm() < 2e-3, "{xy:?} vs {want:?}");
    let (q, _) = sg.polar_from_plane(&want, 73.0);
    assert!((q.range_m - p.range_m).abs() < 2e-3);
    assert!((q.azimuth_rad - p.azimuth_rad).abs() * p.range_m < 2e-3);
}

/// Independent ECEF -> geodetic: bisection on the geodetic latitude of the
/// foot point, f(phi) = p sin(phi) - z cos(phi) - e^2 N(phi) sin cos = 0,
/// bracketed within 0.25 deg of the geocentric latitude (the two differ by
/// at most 0.19 deg near the surface).
fn reference_geodetic(p: &Vector3<f64>) -> (f64, f64) {
    let rho = p.x.hypot(p.y);
    let f = |phi: f64| {
        let (s, c) = phi.sin_cos();
        let n = WGS84_A / (1.0 - WGS84_E2 * s * s).sqrt();
        rho * s - p.z * c - WGS84_E2 * n * s * c
    };
    let psi = p.z.atan2(rho);
    let (mut lo, mut hi) = (psi - 0.25f64.to_radians(), psi + 0.25f64.to_radians());
    assert!(f(lo) * f(hi) < 0.0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if f(lo) * f(mid) <= 0.0 {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    let phi = 0.5 * (lo + hi);
    let (s, c) = phi.sin_cos();
    (
        phi,
        rho * c + p.z * s - WGS84_A * (1.0 - WGS84_E2 * s * s).sqrt(),
    )
}

/// A point within 500 km (along a geodesic) of a site, 0-15 km up.
fn around_site() -> impl Strategy<Value = (Geodetic, Geodetic)> {
    (
        -75.0f64..75.0,
        -180.0f64..180.0,
        0.0f64..2_000.0,
        0.0f64..360.0,
        0.0f64..500_000.0,
        0.0f64..15_000.0,
    )
        .prop_map(|(lat, lon, alt, az, d, h)| {
            let g = Geodesic::wgs84();
            let (lat2, lon2): (f64, f64) = g.direct(lat, lon, az, d);
            (
                Geodetic {
                    lat_deg: lat,
                    lon_deg: lon,
                    alt_m: alt,
                },
                Geodetic {
                    lat_deg: lat2,
                    lon_deg: lon2,
                    alt_m: h,
                },
            )
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn ecef_inverse_matches_independent_solver((_, t) in around_site()) {
        let p = ecef_from_geodetic(&t);
        let g = geodetic_from_ecef(&p);
        let (phi, h) = reference_geodetic(&p);
        // 1e-11 rad is 0.06 mm on the ground.
        prop_assert!((g.lat_deg.to_radians() - phi).abs() < 1e-11);
        prop_assert!((g.alt_m - h).abs() < 1e-4);
        prop_assert!((g.alt_m - t.alt_m).abs() < 1e-4);
    }

    /// ENU coordinates of a target against geographiclib: the ENU vector to
    /// a point a geodesic distance d away on the ellipsoid is the chord of
    /// an arc of radius R_az (Euler: 1 / R_az = cos^2 a / M + sin^2 a / N),
    /// d - d^3 / (24 R_az^2) long (the next term, d^5 / (1920 R^4), and the
    /// change of R_az along 10 km are below 1e-6 m), in the geodesic's
    /// azimuth (normal section vs geodesic: ~ e^2 (d / R)^2 / 8 < 1e-9 rad).
    #[test]
    fn enu_vs_geodesic_at_short_range(lat in -75.0f64..75.0, lon in -180.0f64..180.0,
                                      az in 0.0f64..360.0, d in 1_000.0f64..10_000.0) {
        let g = Geodesic::wgs84();
        let (lat2, lon2): (f64, f64) = g.direct(lat, lon, az, d);
        let f = EnuFrame::new(Geodetic { lat_deg: lat, lon_deg: lon, alt_m: 0.0 });
        let e = f.enu_from_geodetic(&Geodetic { lat_deg: lat2, lon_deg: lon2, alt_m: 0.0 });
        let p = polar_from_enu(&e);
        // The target is on the ellipsoid, below the tangent plane by the
        // sagitta ~ d^2 / 2R: the slant range is the chord.
        let (sa, ca) = az.to_radians().sin_cos();
        let phi = lat.to_radians();
        let r_az = 1.0 / (ca * ca / meridian_radius(phi) + sa * sa / prime_vertical_radius(phi));
        let chord = d - d.powi(3) / (24.0 * r_az * r_az);
        prop_assert!((p.range_m - chord).abs() < 1e-5, "{} vs {}", p.range_m, chord);
        let daz = (p.azimuth_rad - az.to_radians() + std::f64::consts::PI)
            .rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
        prop_assert!(daz.abs() < 1e-7, "{daz}");
        // Sagitta d^2 / (2 R_az) with R_az between M and N.
        let sag = -e.z;
        prop_assert!(sag > d * d / (2.0 * 6_400_000.0) * 0.99 && sag < d * d / (2.0 * 6_335_000.0) * 1.01, "{sag}");
    }

    #[test]
    fn geodesic_step_matches_geographiclib(lat in -89.99f64..89.99, lon in -180.0f64..180.0,
                                           az in 0.0f64..360.0, d in 0.0f64..10_000.0) {
        let g = Geodesic::wgs84();
        let (lat2, lon2, az2): (f64, f64, f64) = g.direct(lat, lon, az, d);
        let start = Geodetic { lat_deg: lat, lon_deg: lon, alt_m: 500.0 };
        let (end, az_end) = geodesic_step(&start, az.to_radians(), d);
        // A negative distance walks the same geodesic backwards.
        let (back, _) = geodesic_step(&start, az.to_radians() + std::f64::consts::PI, -d);
        let gap_back: f64 = g.inverse(lat2, lon2, back.lat_deg, back.lon_deg);
        prop_assert!(gap_back < 1e-3, "{gap_back}");
        prop_assert_eq!(end.alt_m, 500.0);
        let gap: f64 = g.inverse(lat2, lon2, end.lat_deg, end.lon_deg);
        prop_assert!(gap < 1e-3, "{gap}");
        let daz = (az_end - az2.to_radians() + std::f64::consts::PI)
            .rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
        // Final azimuth good to 1 mm of lateral offset over the step.
        prop_assert!(daz.abs() * d.max(1.0) < 1e-3, "{daz}");
    }

    #[test]
    fn geodesic_inverse_matches_geographiclib(lat in -80.0f64..80.0, lon in -180.0f64..180.0,
                                              az in 0.0f64..360.0, d in 1.0f64..2_000_000.0) {
        let g = Geodesic::wgs84();
        let (lat2, lon2): (f64, f64) = g.direct(lat, lon, az, d);
        let (s12, azi1, _azi2, _a12): (f64, f64, f64, f64) = g.inverse(lat, lon, lat2, lon2);
        let a = Geodetic { lat_deg: lat, lon_deg: lon, alt_m: 0.0 };
        let b = Geodetic { lat_deg: lat2, lon_deg: lon2, alt_m: 0.0 };
        let (dist, az1) = geodesic_inverse(&a, &b);
        prop_assert!((dist - s12).abs() < 1e-3, "{dist} vs {s12}");
        let daz = (az1 - azi1.to_radians() + std::f64::consts::PI)
            .rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
        prop_assert!(daz.abs() * dist < 1e-3, "{daz}");
    }

    /// Conformality of the system plane, measured with geographiclib
    /// distances: 20 m geodesic chords in 12 directions all scale by the same
    /// k, equal to `scale_at`, and the plane Jacobian maps the geodesic's
    /// unit east/north steps onto the plane.
    #[test]
    fn plane_is_conformal_with_geographiclib_distances((site, t) in around_site(),
                                                       dlat in -2.0f64..2.0, dlon in -2.0f64..2.0) {
        let g = Geodesic::wgs84();
        let plane = SystemPlane::new(site.lat_deg + dlat, site.lon_deg + dlon);
        let xy = plane.plane_from_geodetic(t.lat_deg, t.lon_deg);
        let k = plane.scale_at(&xy);
        let h = 10.0;
        for i in 0..12 {
            let az = i as f64 * 30.0;
            let (la, loa): (f64, f64) = g.direct(t.lat_deg, t.lon_deg, az, h);
            let (lb, lob): (f64, f64) = g.direct(t.lat_deg, t.lon_deg, az + 180.0, h);
            let pa = plane.plane_from_geodetic(la, loa);
            let pb = plane.plane_from_geodetic(lb, lob);
            let kk = (pa - pb).norm() / (2.0 * h);
            // Scale varies by ~d k / R over 10 m (1e-9); rounding of 5e5 m
            // coordinates over 20 m is 1e-11.
            prop_assert!((kk - k).abs() < 1e-8, "{} vs {} at az {}", kk, k, az);
        }
        let j = plane.plane_jacobian_from_enu(t.lat_deg, t.lon_deg);
        let step = |az: f64| {
            let (la, loa): (f64, f64) = g.direct(t.lat_deg, t.lon_deg, az, h);
            let (lb, lob): (f64, f64) = g.direct(t.lat_deg, t.lon_deg, az + 180.0, h);
            (plane.plane_from_geodetic(la, loa) - plane.plane_from_geodetic(lb, lob)) / (2.0 * h)
        };
        let (east, north) = (step(90.0), step(0.0));
        prop_assert!((east - j.column(0)).norm() < 1e-6 * k, "{east:?} vs {j:?}");
        prop_assert!((north - j.column(1)).norm() < 1e-6 * k, "{north:?} vs {j:?}");
    }

    /// SensorGeometry round trip driven by geographiclib-placed targets.
    #[test]
    fn sensor_geometry_round_trip((site, t) in around_site(), dlat in -2.0f64..2.0, dlon in -2.0f64..2.0) {
        let plane = SystemPlane::new(site.lat_deg + dlat, site.lon_deg + dlon);
        let sg = SensorGeometry::new(site, &plane);
        let p = polar_from_enu(&sg.enu.enu_from_geodetic(&t));
        prop_assume!(p.range_m > 100.0);
        let (xy, _) = sg.plane_from_polar(p.range_m, p.azimuth_rad, t.alt_m);
        let want = plane.plane_from_geodetic(t.lat_deg, t.lon_deg);
        prop_assert!((xy - want).norm() < 1e-3, "{xy:?} vs {want:?}");
    }
}

/// The system plane's scale is 1 at the centre, checked with geographiclib:
/// a 1 km geodesic from the centre is 1 km on the plane up to the O(d^2/4R^2)
/// growth of k (~6e-9 relative).
#[test]
fn plane_scale_one_at_centre() {
    let g = Geodesic::wgs84();
    for &(lat, lon) in &[(50.0, 8.0), (-35.0, 149.0), (5.0, -60.0), (68.0, 20.0)] {
        let plane = SystemPlane::new(lat, lon);
        assert!((plane.scale_at(&Vector2::zeros()) - 1.0).abs() < 1e-12);
        for i in 0..8 {
            let (la, lo): (f64, f64) = g.direct(lat, lon, i as f64 * 45.0, 1_000.0);
            let d = plane.plane_from_geodetic(la, lo).norm();
            assert!((d - 1_000.0).abs() < 1e-5, "{d}");
        }
    }
}

/// Radar horizon on the 4/3 Earth: the grazing ray from a sensor at hs to a
/// target at ht touches the sphere; its slant range is the sum of the two
/// tangent lengths, its ground range the sum of the two tangent angles times
/// R, and the elevation at the sensor is minus the sensor's dip angle. That
/// geometry is independent of the law-of-cosines code under test. The
/// classic rule of thumb d = 4.12 km sqrt(h/m) follows for R = 8.5e6 m.
#[test]
fn radar_horizon_on_four_thirds_earth() {
    let r = local_earth_radius(45.0);
    for re in [r, r * 4.0 / 3.0] {
        for &(hs, ht) in &[(30.0, 3_000.0), (500.0, 10_000.0), (100.0, 15_000.0)] {
            let (a, b) = (re + hs, re + ht);
            let slant = (a * a - re * re).sqrt() + (b * b - re * re).sqrt();
            let ground = re * ((re / a).acos() + (re / b).acos());
            let g = ground_range_from_slant(slant, hs, ht, re);
            assert!((g - ground).abs() < 1e-3, "{g} vs {ground}");
            let s = slant_from_ground_range(ground, hs, ht, re);
            assert!((s - slant).abs() < 1e-3, "{s} vs {slant}");
            let el = elevation_from_slant_and_height(slant, hs, ht, re);
            let dip = (re / a).acos();
            // acos near 1 is ill-conditioned: dip carries ~1e-8 / dip error.
            assert!((el + dip).abs() < 1e-7, "{el} vs {}", -dip);
        }
    }
    // Rule of thumb: sqrt(2 R43 h) = 4.12 km sqrt(h) for R43 = 8.49e6 m; the
    // exact tangent length differs by h / (2 R) relative (<1e-3 here).
    let r43 = local_earth_radius(45.0) * 4.0 / 3.0;
    let h = 10_000.0;
    let tangent = r43 * (r43 / (r43 + h)).acos();
    let rule = 4_120.0 * h.sqrt();
    assert!(
        ((tangent - rule) / rule).abs() < 3e-3,
        "{tangent} vs {rule}"
    );
}

/// The public API keeps the signatures other modules were written against
/// (the skeleton's `src/geo/mod.rs`); this fails to compile if one changes.
#[test]
#[allow(clippy::type_complexity)] // the signatures are spelled out on purpose
fn api_signatures_are_the_published_ones() {
    use nalgebra::{Matrix2, Matrix3};
    let _: f64 = WGS84_A + WGS84_F;
    let _: fn(&Geodetic) -> Vector3<f64> = ecef_from_geodetic;
    let _: fn(&Vector3<f64>) -> Geodetic = geodetic_from_ecef;
    let _: fn(Geodetic) -> EnuFrame = EnuFrame::new;
    let _: fn(&EnuFrame, &Vector3<f64>) -> Vector3<f64> = EnuFrame::enu_from_ecef;
    let _: fn(&EnuFrame, &Vector3<f64>) -> Vector3<f64> = EnuFrame::ecef_from_enu;
    let _: fn(&EnuFrame, &Geodetic) -> Vector3<f64> = EnuFrame::enu_from_geodetic;
    let _: fn(&EnuFrame, &Vector3<f64>) -> Geodetic = EnuFrame::geodetic_from_enu;
    let f = EnuFrame::new(Geodetic {
        lat_deg: 1.0,
        lon_deg: 2.0,
        alt_m: 3.0,
    });
    let (_, _, _): (Geodetic, Vector3<f64>, Matrix3<f64>) = (f.origin, f.origin_ecef, f.rot);
    let _: fn(f64, f64) -> SystemPlane = SystemPlane::new;
    let _: fn(&SystemPlane, f64, f64) -> Vector2<f64> = SystemPlane::plane_from_geodetic;
    let _: fn(&SystemPlane, &Vector2<f64>) -> (f64, f64) = SystemPlane::geodetic_from_plane;
    let _: fn(&SystemPlane, &Vector2<f64>) -> f64 = SystemPlane::scale_at;
    let _: fn(&SystemPlane, f64, f64) -> Matrix2<f64> = SystemPlane::plane_jacobian_from_enu;
    let _: Geodetic = SystemPlane::new(0.0, 0.0).centre;
    let _: fn(&Vector3<f64>) -> Polar = polar_from_enu;
    let _: fn(&Polar) -> Vector3<f64> = enu_from_polar;
    let _: fn(f64, f64, f64, f64) -> f64 = elevation_from_slant_and_height;
    let _: fn(f64, f64, f64, f64) -> f64 = ground_range_from_slant;
    let _: fn(f64, f64, f64, f64) -> f64 = slant_from_ground_range;
    let _: fn(f64) -> f64 = local_earth_radius;
    let _: fn(Geodetic, &SystemPlane) -> SensorGeometry = SensorGeometry::new;
    let _: fn(&SensorGeometry, f64, f64, f64) -> (Vector2<f64>, Matrix2<f64>) =
        SensorGeometry::plane_from_polar;
    let _: fn(&SensorGeometry, &Vector2<f64>, f64) -> (Polar, Matrix2<f64>) =
        SensorGeometry::polar_from_plane;
    let sg = SensorGeometry::new(f.origin, &SystemPlane::new(0.0, 0.0));
    let (_, _, _): (Geodetic, EnuFrame, Vector2<f64>) = (sg.site, sg.enu, sg.site_xy);
    let _: fn(&Geodetic, f64, f64) -> (Geodetic, f64) = geodesic_step;
    let _: fn(&Geodetic, &Geodetic) -> (f64, f64) = geodesic_inverse;
    let p = Polar {
        range_m: 1.0,
        azimuth_rad: 0.0,
        elevation_rad: 0.0,
    };
    assert_eq!(p.range_m, 1.0);
}
