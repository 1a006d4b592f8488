//! Geodesics on WGS-84 (Vincenty 1975, direct and inverse), for the
//! simulator's aircraft motion and for distances in reports. Owns nothing
//! else. Vincenty is accurate to ~0.1 mm on the ellipsoid; its inverse fails
//! to converge only for nearly antipodal points, which is reported as an
//! error (`geodesic_inverse_checked`) rather than looping.

use super::ellipsoid::{Geodetic, WGS84_A, WGS84_B, WGS84_F};
use super::polar::wrap_two_pi;
use super::GeoError;

const MAX_ITER: usize = 200;

/// Reduced (parametric) latitude sin and cos, stable at the poles.
#[inline]
fn reduced(lat_rad: f64) -> (f64, f64) {
    let (s, c) = lat_rad.sin_cos();
    let u = ((1.0 - WGS84_F) * s).atan2(c);
    u.sin_cos()
}

/// Vincenty's A and B series coefficients for a given cos^2 alpha.
#[inline]
fn series_ab(cos2_alpha: f64) -> (f64, f64) {
    let u2 = cos2_alpha * (WGS84_A * WGS84_A - WGS84_B * WGS84_B) / (WGS84_B * WGS84_B);
    let a = 1.0 + u2 / 16384.0 * (4096.0 + u2 * (-768.0 + u2 * (320.0 - 175.0 * u2)));
    let b = u2 / 1024.0 * (256.0 + u2 * (-128.0 + u2 * (74.0 - 47.0 * u2)));
    (a, b)
}

#[inline]
fn delta_sigma(b: f64, sin_s: f64, cos_s: f64, cos_2sm: f64) -> f64 {
    let c2 = cos_2sm * cos_2sm;
    b * sin_s
        * (cos_2sm
            + b / 4.0
                * (cos_s * (-1.0 + 2.0 * c2)
                    - b / 6.0 * cos_2sm * (-3.0 + 4.0 * sin_s * sin_s) * (-3.0 + 4.0 * c2)))
}

/// Direct geodesic on the ellipsoid for the simulator's aircraft motion:
/// start point, initial azimuth (rad, clockwise from north), distance (m)
/// -> end point (same altitude) and final azimuth. Accurate to < 1 mm for
/// distances up to 10 km (the simulator's step size).
///
/// The final azimuth is wrapped into [0, 2 pi). Distances may be negative
/// (a step backwards along the same geodesic).
pub fn geodesic_step(start: &Geodetic, azimuth_rad: f64, distance_m: f64) -> (Geodetic, f64) {
    let (su1, cu1) = reduced(start.lat_deg.to_radians());
    let (sa1, ca1) = azimuth_rad.sin_cos();
    let sigma1 = su1.atan2(cu1 * ca1);
    let sin_alpha = cu1 * sa1;
    let cos2_alpha = 1.0 - sin_alpha * sin_alpha;
    let (a_coef, b_coef) = series_ab(cos2_alpha);
    let sigma0 = distance_m / (WGS84_B * a_coef);
    let mut sigma = sigma0;
    let (mut sin_s, mut cos_s, mut cos_2sm);
    // The fixed-point map is a contraction with factor ~f; it converges to
    // 1e-14 rad in a handful of steps for any distance.
    let mut iter = 0;
    loop {
        cos_2sm = (2.0 * sigma1 + sigma).cos();
        (sin_s, cos_s) = sigma.sin_cos();
        let next = sigma0 + delta_sigma(b_coef, sin_s, cos_s, cos_2sm);
        let done = (next - sigma).abs() < 1e-14;
        sigma = next;
        iter += 1;
        if done || iter >= MAX_ITER {
            break;
        }
    }
    cos_2sm = (2.0 * sigma1 + sigma).cos();
    (sin_s, cos_s) = sigma.sin_cos();
    let tmp = su1 * sin_s - cu1 * cos_s * ca1;
    let lat2 = (su1 * cos_s + cu1 * sin_s * ca1)
        .atan2((1.0 - WGS84_F) * (sin_alpha * sin_alpha + tmp * tmp).sqrt());
    let lam = (sin_s * sa1).atan2(cu1 * cos_s - su1 * sin_s * ca1);
    let c = WGS84_F / 16.0 * cos2_alpha * (4.0 + WGS84_F * (4.0 - 3.0 * cos2_alpha));
    let l = lam
        - (1.0 - c)
            * WGS84_F
            * sin_alpha
            * (sigma + c * sin_s * (cos_2sm + c * cos_s * (-1.0 + 2.0 * cos_2sm * cos_2sm)));
    let mut lon2 = start.lon_deg.to_radians() + l;
    lon2 = (lon2 + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
    let az2 = wrap_two_pi(sin_alpha.atan2(-tmp));
    (
        Geodetic {
            lat_deg: lat2.to_degrees(),
            lon_deg: lon2.to_degrees(),
            alt_m: start.alt_m,
        },
        az2,
    )
}

/// Inverse geodesic distance (m) and initial azimuth (rad, in [0, 2 pi))
/// between two points, or an error where Vincenty's iteration does not
/// converge (nearly antipodal points, thousands of km beyond any radar
/// network). Heights are ignored: the distance is on the ellipsoid.
pub fn geodesic_inverse_checked(a: &Geodetic, b: &Geodetic) -> Result<(f64, f64), GeoError> {
    if !(a.lat_deg.is_finite()
        && a.lon_deg.is_finite()
        && b.lat_deg.is_finite()
        && b.lon_deg.is_finite())
    {
        return Err(GeoError::NonFinite);
    }
    let fail = || GeoError::GeodesicNoConvergence {
        lat1_deg: a.lat_deg,
        lon1_deg: a.lon_deg,
        lat2_deg: b.lat_deg,
        lon2_deg: b.lon_deg,
    };
    let (su1, cu1) = reduced(a.lat_deg.to_radians());
    let (su2, cu2) = reduced(b.lat_deg.to_radians());
    let mut l = (b.lon_deg - a.lon_deg).to_radians();
    l = (l + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
    let mut lam = l;
    let mut iter = 0;
    loop {
        let (sl, cl) = lam.sin_cos();
        let t1 = cu2 * sl;
        let t2 = cu1 * su2 - su1 * cu2 * cl;
        let sin_s = t1.hypot(t2);
        if sin_s == 0.0 {
            // Coincident points (or exactly antipodal on the equator, which
            // the cos test below separates).
            let cos_s = su1 * su2 + cu1 * cu2 * cl;
            if cos_s > 0.0 {
                return Ok((0.0, 0.0));
            }
            return Err(fail());
        }
        let cos_s = su1 * su2 + cu1 * cu2 * cl;
        let sigma = sin_s.atan2(cos_s);
        let sin_alpha = cu1 * cu2 * sl / sin_s;
        let cos2_alpha = 1.0 - sin_alpha * sin_alpha;
        // Equatorial line: cos^2 alpha = 0 and the term is irrelevant.
        let cos_2sm = if cos2_alpha != 0.0 {
            cos_s - 2.0 * su1 * su2 / cos2_alpha
        } else {
            0.0
        };
        let c = WGS84_F / 16.0 * cos2_alpha * (4.0 + WGS84_F * (4.0 - 3.0 * cos2_alpha));
        let next = l
            + (1.0 - c)
                * WGS84_F
                * sin_alpha
                * (sigma + c * sin_s * (cos_2sm + c * cos_s * (-1.0 + 2.0 * cos_2sm * cos_2sm)));
        iter += 1;
        if !next.is_finite() || next.abs() > std::f64::consts::PI || iter > MAX_ITER {
            return Err(fail());
        }
        let converged = (next - lam).abs() < 1e-13;
        lam = next;
        if converged {
            let (sl, cl) = lam.sin_cos();
            let t1 = cu2 * sl;
            let t2 = cu1 * su2 - su1 * cu2 * cl;
            let sin_s = t1.hypot(t2);
            let cos_s = su1 * su2 + cu1 * cu2 * cl;
            let sigma = sin_s.atan2(cos_s);
            let sin_alpha = if sin_s != 0.0 {
                cu1 * cu2 * sl / sin_s
            } else {
                0.0
            };
            let cos2_alpha = 1.0 - sin_alpha * sin_alpha;
            let cos_2sm = if cos2_alpha != 0.0 {
                cos_s - 2.0 * su1 * su2 / cos2_alpha
            } else {
                0.0
            };
            let (a_coef, b_coef) = series_ab(cos2_alpha);
            let dist = WGS84_B * a_coef * (sigma - delta_sigma(b_coef, sin_s, cos_s, cos_2sm));
            let az1 = wrap_two_pi(t1.atan2(t2));
            return Ok((dist, az1));
        }
    }
}

/// Inverse geodesic distance (m) and initial azimuth (rad) between two
/// points, accurate to 1 mm within 2000 km.
///
/// Where the iteration cannot converge (nearly antipodal points, far
/// outside that range) this returns `(NaN, NaN)`; callers that may see such
/// input use `geodesic_inverse_checked` for an explicit error.
pub fn geodesic_inverse(a: &Geodetic, b: &Geodetic) -> (f64, f64) {
    geodesic_inverse_checked(a, b).unwrap_or((f64::NAN, f64::NAN))
}

/// `lon_deg` moved by whole turns to lie within 180 degrees of `near_deg`,
/// so that rings, extents and differences do not jump across the
/// antimeridian. Unchanged (bit for bit) when already within.
pub fn lon_near(lon_deg: f64, near_deg: f64) -> f64 {
    let mut l = lon_deg;
    while l - near_deg > 180.0 {
        l -= 360.0;
    }
    while l - near_deg < -180.0 {
        l += 360.0;
    }
    l
}

/// The geodesic circle of `radius_m` around a point as `vertices` points
/// `(lat_deg, lon_deg)` plus the first again (closed), counter-clockwise
/// on a map (azimuth 0, then decreasing), longitudes continuous around the
/// centre's (`lon_near`).
pub fn geodesic_circle(
    lat_deg: f64,
    lon_deg: f64,
    radius_m: f64,
    vertices: usize,
) -> Vec<(f64, f64)> {
    let centre = Geodetic {
        lat_deg,
        lon_deg,
        alt_m: 0.0,
    };
    let mut ring: Vec<(f64, f64)> = (0..vertices)
        .map(|k| {
            let az = -(k as f64) * std::f64::consts::TAU / vertices as f64;
            let (p, _) = geodesic_step(&centre, az, radius_m);
            (p.lat_deg, lon_near(p.lon_deg, lon_deg))
        })
        .collect();
    if let Some(&first) = ring.first() {
        ring.push(first);
    }
    ring
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn circles_are_closed_counter_clockwise_and_on_their_radius() {
        let ring = geodesic_circle(45.0, 179.0, 300_000.0, 36);
        assert_eq!(ring.len(), 37);
        assert_eq!(ring[0], ring[36]);
        let c = Geodetic {
            lat_deg: 45.0,
            lon_deg: 179.0,
            alt_m: 0.0,
        };
        for &(lat, lon) in &ring {
            assert!((lon - 179.0).abs() < 180.0, "{lon}");
            let p = Geodetic {
                lat_deg: lat,
                lon_deg: lon,
                alt_m: 0.0,
            };
            assert!((geodesic_inverse(&c, &p).0 - 300_000.0).abs() < 1.0);
        }
        // North first, then west: counter-clockwise.
        assert!(ring[0].0 > 45.0 && ring[9].1 < 179.0, "{:?}", ring[9]);
        assert_eq!(lon_near(-179.0, 179.0), 181.0);
        assert_eq!(lon_near(10.25, 8.0), 10.25);
    }
    use proptest::prelude::*;

    #[test]
    fn meridian_quarter() {
        // Equator to pole along a meridian: the published WGS-84 quarter
        // meridian is 10 001 965.729 m.
        let (d, az) = geodesic_inverse(
            &Geodetic {
                lat_deg: 0.0,
                lon_deg: 10.0,
                alt_m: 0.0,
            },
            &Geodetic {
                lat_deg: 90.0,
                lon_deg: 10.0,
                alt_m: 0.0,
            },
        );
        assert!((d - 10_001_965.729).abs() < 1e-3, "{d}");
        assert!(az.abs() < 1e-12);
    }

    #[test]
    fn antipodal_is_an_error_not_a_hang() {
        let a = Geodetic {
            lat_deg: 0.0,
            lon_deg: 0.0,
            alt_m: 0.0,
        };
        let b = Geodetic {
            lat_deg: 0.5,
            lon_deg: 179.7,
            alt_m: 0.0,
        };
        assert!(matches!(
            geodesic_inverse_checked(&a, &b),
            Err(GeoError::GeodesicNoConvergence { .. })
        ));
        assert!(geodesic_inverse(&a, &b).0.is_nan());
        let c = Geodetic {
            lat_deg: f64::NAN,
            lon_deg: 0.0,
            alt_m: 0.0,
        };
        assert_eq!(geodesic_inverse_checked(&a, &c), Err(GeoError::NonFinite));
    }

    #[test]
    fn coincident_points() {
        let a = Geodetic {
            lat_deg: 45.0,
            lon_deg: 7.0,
            alt_m: 0.0,
        };
        assert_eq!(geodesic_inverse_checked(&a, &a), Ok((0.0, 0.0)));
    }

    proptest! {
        #[test]
        fn direct_inverse_round_trip(lat in -85.0f64..85.0, lon in -180.0f64..180.0,
                                     az in 0.0f64..std::f64::consts::TAU, d in 1.0f64..2_000_000.0) {
            let a = Geodetic { lat_deg: lat, lon_deg: lon, alt_m: 1000.0 };
            let (b, az2) = geodesic_step(&a, az, d);
            prop_assert!(b.alt_m == 1000.0);
            prop_assert!((0.0..std::f64::consts::TAU).contains(&az2));
            let (d2, az1) = geodesic_inverse_checked(&a, &b).unwrap();
            prop_assert!((d2 - d).abs() < 1e-4, "{d} {d2}");
            let daz = (az1 - az + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
            prop_assert!(daz.abs() * d < 1e-4, "{az} {az1}");
            // Backwards from b along the reversed final azimuth returns to a.
            let (back, _) = geodesic_step(&b, az2 + std::f64::consts::PI, d);
            let (gap, _) = geodesic_inverse_checked(&a, &back).unwrap();
            prop_assert!(gap < 1e-4, "{gap}");
        }
    }
}
