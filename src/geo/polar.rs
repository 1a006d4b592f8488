//! Sensor polar coordinates: polar <-> local ENU at the sensor, and slant
//! range <-> elevation / ground range on a sphere of a given radius (the
//! caller passes the local radius, or 4/3 of it for standard refraction).
//! Owns no ellipsoid-exact conversions (those are in `sensor`).

use super::ellipsoid::WGS84_A;
use super::ellipsoid::WGS84_E2;
use nalgebra::Vector3;

/// Sensor polar measurement: slant range, azimuth (rad, clockwise from true
/// north at the sensor, in [0, 2 pi)), elevation (rad, geometric).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Polar {
    pub range_m: f64,
    pub azimuth_rad: f64,
    pub elevation_rad: f64,
}

/// Wrap an angle into [0, 2 pi).
#[inline]
pub(crate) fn wrap_two_pi(a: f64) -> f64 {
    let w = a.rem_euclid(std::f64::consts::TAU);
    // rem_euclid can round up to exactly TAU for tiny negative inputs.
    if w >= std::f64::consts::TAU {
        0.0
    } else {
        w
    }
}

/// ENU (at the sensor) -> polar; exact, no refraction.
pub fn polar_from_enu(e: &Vector3<f64>) -> Polar {
    let horiz = (e.x * e.x + e.y * e.y).sqrt();
    Polar {
        range_m: e.norm(),
        azimuth_rad: wrap_two_pi(e.x.atan2(e.y)),
        elevation_rad: e.z.atan2(horiz),
    }
}

/// Polar (with geometric elevation) -> ENU at the sensor.
pub fn enu_from_polar(p: &Polar) -> Vector3<f64> {
    let (sa, ca) = p.azimuth_rad.sin_cos();
    let (se, ce) = p.elevation_rad.sin_cos();
    let h = p.range_m * ce;
    Vector3::new(h * sa, h * ca, p.range_m * se)
}

/// Elevation (geometric, rad) of a target at slant range `slant_m` and height
/// `target_alt_m` above the ellipsoid, seen from a sensor at `sensor_alt_m`,
/// on a sphere of the local radius of curvature `earth_radius_m` (multiply by
/// 4/3 for the standard-refraction model).
///
/// Law of cosines in the triangle centre-sensor-target, written as
/// (rt^2 - rs^2 - s^2) / (2 s rs) with rt^2 - rs^2 factored to avoid
/// cancellation. A slant range shorter than the height difference is
/// geometrically impossible (noise close to the sensor); the sine is then
/// clamped to +-1 (target straight above or below).
pub fn elevation_from_slant_and_height(
    slant_m: f64,
    sensor_alt_m: f64,
    target_alt_m: f64,
    earth_radius_m: f64,
) -> f64 {
    let rs = earth_radius_m + sensor_alt_m;
    let dh = target_alt_m - sensor_alt_m;
    let num = dh * (2.0 * earth_radius_m + sensor_alt_m + target_alt_m) - slant_m * slant_m;
    (num / (2.0 * slant_m * rs)).clamp(-1.0, 1.0).asin()
}

/// Ground range (arc on the sphere of `earth_radius_m` at sea level) from
/// slant range and heights; with `earth_radius_m` scaled by 4/3 for
/// refraction.
///
/// Half-angle form s^2 = dh^2 + 4 rs rt sin^2(theta / 2), stable for short
/// ranges. A slant range shorter than the height difference gives 0.
pub fn ground_range_from_slant(
    slant_m: f64,
    sensor_alt_m: f64,
    target_alt_m: f64,
    earth_radius_m: f64,
) -> f64 {
    let rs = earth_radius_m + sensor_alt_m;
    let rt = earth_radius_m + target_alt_m;
    let dh = target_alt_m - sensor_alt_m;
    let q = ((slant_m - dh) * (slant_m + dh)).max(0.0) / (4.0 * rs * rt);
    2.0 * earth_radius_m * q.sqrt().min(1.0).asin()
}

/// Slant range from ground range and heights (inverse of the above).
pub fn slant_from_ground_range(
    ground_m: f64,
    sensor_alt_m: f64,
    target_alt_m: f64,
    earth_radius_m: f64,
) -> f64 {
    let rs = earth_radius_m + sensor_alt_m;
    let rt = earth_radius_m + target_alt_m;
    let dh = target_alt_m - sensor_alt_m;
    let sh = (0.5 * ground_m / earth_radius_m).sin();
    (dh * dh + 4.0 * rs * rt * sh * sh).sqrt()
}

/// Gaussian mean radius of curvature at a latitude: sqrt(M N) =
/// a sqrt(1 - e^2) / (1 - e^2 sin^2 lat).
pub fn local_earth_radius(lat_deg: f64) -> f64 {
    let s = lat_deg.to_radians().sin();
    WGS84_A * (1.0 - WGS84_E2).sqrt() / (1.0 - WGS84_E2 * s * s)
}

#[cfg(test)]
mod tests {
    use super::super::ellipsoid::{meridian_radius, prime_vertical_radius};
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn polar_axes() {
        let p = polar_from_enu(&Vector3::new(1000.0, 0.0, 0.0));
        assert!((p.azimuth_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-15);
        let p = polar_from_enu(&Vector3::new(-1000.0, 0.0, 1000.0));
        assert!((p.azimuth_rad - 1.5 * std::f64::consts::PI).abs() < 1e-15);
        assert!((p.elevation_rad - std::f64::consts::FRAC_PI_4).abs() < 1e-15);
        assert!((p.range_m - 2f64.sqrt() * 1000.0).abs() < 1e-9);
        let p = polar_from_enu(&Vector3::new(-1e-300, 1.0, 0.0));
        assert!((0.0..std::f64::consts::TAU).contains(&p.azimuth_rad));
    }

    #[test]
    fn local_radius_is_geometric_mean() {
        for lat in [-80.0, -30.0, 0.0, 45.0, 89.0f64] {
            let r = local_earth_radius(lat);
            let gm = (meridian_radius(lat.to_radians()) * prime_vertical_radius(lat.to_radians()))
                .sqrt();
            assert!((r - gm).abs() < 1e-6, "{r} {gm}");
        }
        // Equator: a sqrt(1 - e^2) = b; pole: a^2 / b (published 6 399 593.626 m).
        assert!((local_earth_radius(0.0) - 6_356_752.314_245).abs() < 1e-3);
        assert!((local_earth_radius(90.0) - 6_399_593.625_864).abs() < 1e-3);
    }

    /// Refraction: with a 4/3-Earth the beam bends down with the surface, so
    /// a target at given slant range and heights lies at a different ground
    /// range. Expected values from an independent construction: place sensor
    /// and target as 2-D vectors about the sphere centre (target at the
    /// slant range along the elevation ray) and measure the arc.
    #[test]
    fn refraction_changes_ground_range_as_expected() {
        let r = local_earth_radius(50.0);
        let r43 = r * 4.0 / 3.0;
        let hs = 120.0;
        for &(s, ht) in &[
            (50_000.0, 3_000.0),
            (200_000.0, 10_000.0),
            (400_000.0, 12_000.0),
        ] {
            let independent = |re: f64| {
                let el = elevation_from_slant_and_height(s, hs, ht, re);
                // Sensor at (0, re + hs); ray at elevation el towards +x.
                let px = s * el.cos();
                let py = re + hs + s * el.sin();
                // The target must sit at height ht on this sphere.
                assert!(((px * px + py * py).sqrt() - (re + ht)).abs() < 1e-6);
                re * px.atan2(py)
            };
            let g_geo = ground_range_from_slant(s, hs, ht, r);
            let g_ref = ground_range_from_slant(s, hs, ht, r43);
            assert!((g_geo - independent(r)).abs() < 1e-6);
            assert!((g_ref - independent(r43)).abs() < 1e-6);
            // Law of cosines in the other direction: theta from the three
            // sides, arc on each sphere's own radius.
            let loc = |re: f64| {
                let (a, b) = (re + hs, re + ht);
                re * ((a * a + b * b - s * s) / (2.0 * a * b)).acos()
            };
            // acos near 1 loses ~sqrt(eps) relative: 1e-8 * theta * re.
            assert!((g_geo - loc(r)).abs() < 1e-7 * s + 1e-3);
            assert!((g_ref - loc(r43)).abs() < 1e-7 * s + 1e-3);
            // Series: ground ~ s' (R / sqrt(rs rt)) (1 + s'^2 / (24 rs rt)),
            // s' = sqrt(s^2 - dh^2). The sea-level arc shrinks by about
            // (hs + ht) / (2 R) relative, less on the larger 4/3 sphere, so
            // refraction lengthens the ground range by about
            // s' (hs + ht) / 2 (1 / R - 1 / R43) - s'^3 / 24 (1 / R^2 - 1 / R43^2).
            let sp = (s * s - (ht - hs) * (ht - hs)).sqrt();
            let expected = sp * (hs + ht) / 2.0 * (1.0 / r - 1.0 / r43)
                - sp.powi(3) / 24.0 * (1.0 / (r * r) - 1.0 / (r43 * r43));
            // Next-order terms are O(s' (h / R)^2 + s'^3 h / R^3) ~ 1e-2 m at 400 km.
            let bound = sp * ((hs + ht) / r).powi(2) + sp.powi(3) * (hs + ht) / r.powi(3);
            assert!(
                ((g_ref - g_geo) - expected).abs() < bound,
                "{} vs {expected} (bound {bound})",
                g_ref - g_geo
            );
            assert!(g_ref > g_geo, "{g_ref} {g_geo}");
        }
    }

    proptest! {
        #[test]
        fn polar_round_trip(e in -500_000.0f64..500_000.0, n in -500_000.0f64..500_000.0, u in -30_000.0f64..15_000.0) {
            prop_assume!(e.hypot(n) > 1.0);
            let v = Vector3::new(e, n, u);
            let p = polar_from_enu(&v);
            prop_assert!(p.azimuth_rad >= 0.0 && p.azimuth_rad < std::f64::consts::TAU);
            prop_assert!((enu_from_polar(&p) - v).norm() < 1e-6);
        }

        #[test]
        fn slant_ground_round_trip(g in 100.0f64..500_000.0, hs in 0.0f64..2_000.0,
                                   ht in 0.0f64..15_000.0, refr in proptest::bool::ANY) {
            let mut re = local_earth_radius(45.0);
            if refr { re *= 4.0 / 3.0; }
            let s = slant_from_ground_range(g, hs, ht, re);
            let g2 = ground_range_from_slant(s, hs, ht, re);
            // d g / d s = s / (rs rt sin theta / re) >= 1, ~1 at range: an
            // absolute 1 mm is a fair bound except almost overhead, where
            // a rounding of s is amplified by s / (ground); allow that.
            let amp = (s / g).max(1.0);
            prop_assert!((g2 - g).abs() < 1e-3 + 1e-12 * s * amp * amp, "{g} {g2}");
            // Elevation is consistent with the heights.
            let el = elevation_from_slant_and_height(s, hs, ht, re);
            let px = s * el.cos();
            let py = re + hs + s * el.sin();
            prop_assert!(((px * px + py * py).sqrt() - (re + ht)).abs() < 1e-3);
        }
    }
}
