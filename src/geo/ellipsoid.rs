//! WGS-84 ellipsoid: constants, radii of curvature, geodetic <-> ECEF and
//! the local East-North-Up frame. Owns nothing else (no projections, no
//! sensor logic).

use nalgebra::{Matrix3, Vector3};

pub const WGS84_A: f64 = 6_378_137.0;
pub const WGS84_F: f64 = 1.0 / 298.257_223_563;
/// Semi-minor axis b = a (1 - f).
pub const WGS84_B: f64 = WGS84_A * (1.0 - WGS84_F);
/// First eccentricity squared e^2 = f (2 - f).
pub const WGS84_E2: f64 = WGS84_F * (2.0 - WGS84_F);
/// Second eccentricity squared e'^2 = e^2 / (1 - e^2).
const WGS84_EP2: f64 = WGS84_E2 / (1.0 - WGS84_E2);

/// Geodetic position on WGS-84 (degrees, metres above the ellipsoid).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geodetic {
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub alt_m: f64,
}

/// Prime-vertical radius of curvature N(lat) (east-west), metres.
#[inline]
pub fn prime_vertical_radius(lat_rad: f64) -> f64 {
    let s = lat_rad.sin();
    WGS84_A / (1.0 - WGS84_E2 * s * s).sqrt()
}

/// Meridian radius of curvature M(lat) (north-south), metres.
#[inline]
pub fn meridian_radius(lat_rad: f64) -> f64 {
    let s = lat_rad.sin();
    let w2 = 1.0 - WGS84_E2 * s * s;
    WGS84_A * (1.0 - WGS84_E2) / (w2 * w2.sqrt())
}

pub fn ecef_from_geodetic(g: &Geodetic) -> Vector3<f64> {
    let (sp, cp) = g.lat_deg.to_radians().sin_cos();
    let (sl, cl) = g.lon_deg.to_radians().sin_cos();
    let n = WGS84_A / (1.0 - WGS84_E2 * sp * sp).sqrt();
    Vector3::new(
        (n + g.alt_m) * cp * cl,
        (n + g.alt_m) * cp * sl,
        (n * (1.0 - WGS84_E2) + g.alt_m) * sp,
    )
}

/// Geodetic latitude of an ECEF point as (sin, cos, ellipsoidal height),
/// given its distance from the polar axis `p` and `z`. Bowring's iteration
/// on the parametric latitude beta converges cubically: from the usual
/// start two steps are at rounding level for heights -10 km .. 100 km
/// (measured over all latitudes: 4e-16 rad, 3e-9 m; the unit tests hold it
/// to 1e-7 m and 1e-14 rad). Written on tangents and square roots only
/// (no trigonometric calls, and plain sqrt rather than the slower
/// overflow-safe `hypot`, pointless at Earth scale): this sits in the
/// tracker's inner loop. The
/// height formula `p cos + z sin - a w` has no pole singularity.
#[inline]
pub(crate) fn lat_sc_alt_from_pz(p: f64, z: f64) -> (f64, f64, f64) {
    // Direction (den, num) of the normal; start from the parametric
    // latitude of the point's own direction.
    let (mut cb, mut sb) = ((1.0 - WGS84_F) * p, z);
    let mut num = z;
    let mut den = p;
    for _ in 0..2 {
        let inv = (cb * cb + sb * sb).sqrt().recip();
        let (c, s) = (cb * inv, sb * inv);
        num = z + WGS84_EP2 * WGS84_B * s * s * s;
        den = p - WGS84_E2 * WGS84_A * c * c * c;
        // tan beta = (1 - f) tan phi.
        cb = den;
        sb = (1.0 - WGS84_F) * num;
    }
    let inv = (den * den + num * num).sqrt().recip();
    let (sp, cp) = (num * inv, den * inv);
    let alt = p * cp + z * sp - WGS84_A * (1.0 - WGS84_E2 * sp * sp).sqrt();
    (sp, cp, alt)
}

/// Exact to well under a millimetre for heights -10 km .. 100 km.
pub fn geodetic_from_ecef(p: &Vector3<f64>) -> Geodetic {
    let rho = (p.x * p.x + p.y * p.y).sqrt();
    let (sp, cp, alt) = lat_sc_alt_from_pz(rho, p.z);
    Geodetic {
        lat_deg: sp.atan2(cp).to_degrees(),
        lon_deg: p.y.atan2(p.x).to_degrees(),
        alt_m: alt,
    }
}

/// Rotation ECEF -> ENU at a geodetic latitude/longitude (radians): its rows
/// are the east, north and up unit vectors in ECEF.
#[inline]
pub(crate) fn rot_ecef_to_enu(lat_rad: f64, lon_rad: f64) -> Matrix3<f64> {
    let (sp, cp) = lat_rad.sin_cos();
    let (sl, cl) = lon_rad.sin_cos();
    Matrix3::new(-sl, cl, 0.0, -sp * cl, -sp * sl, cp, cp * cl, cp * sl, sp)
}

/// A local East-North-Up frame tangent to the ellipsoid at `origin`.
#[derive(Debug, Clone)]
pub struct EnuFrame {
    pub origin: Geodetic,
    pub origin_ecef: Vector3<f64>,
    /// Rotation ECEF -> ENU.
    pub rot: Matrix3<f64>,
}

impl EnuFrame {
    pub fn new(origin: Geodetic) -> Self {
        EnuFrame {
            origin,
            origin_ecef: ecef_from_geodetic(&origin),
            rot: rot_ecef_to_enu(origin.lat_deg.to_radians(), origin.lon_deg.to_radians()),
        }
    }
    pub fn enu_from_ecef(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rot * (p - self.origin_ecef)
    }
    pub fn ecef_from_enu(&self, e: &Vector3<f64>) -> Vector3<f64> {
        self.rot.tr_mul(e) + self.origin_ecef
    }
    pub fn enu_from_geodetic(&self, g: &Geodetic) -> Vector3<f64> {
        self.enu_from_ecef(&ecef_from_geodetic(g))
    }
    pub fn geodetic_from_enu(&self, e: &Vector3<f64>) -> Geodetic {
        geodetic_from_ecef(&self.ecef_from_enu(e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn known_points() {
        let p = ecef_from_geodetic(&Geodetic {
            lat_deg: 0.0,
            lon_deg: 0.0,
            alt_m: 0.0,
        });
        assert!((p - Vector3::new(WGS84_A, 0.0, 0.0)).norm() < 1e-9);
        let p = ecef_from_geodetic(&Geodetic {
            lat_deg: 90.0,
            lon_deg: 0.0,
            alt_m: 100.0,
        });
        assert!(p.x.abs() < 1e-9 && (p.z - (WGS84_B + 100.0)).abs() < 1e-8);
        let g = geodetic_from_ecef(&p);
        assert!((g.lat_deg - 90.0).abs() < 1e-12 && (g.alt_m - 100.0).abs() < 1e-6);
    }

    #[test]
    fn enu_axes() {
        let f = EnuFrame::new(Geodetic {
            lat_deg: 48.0,
            lon_deg: 11.0,
            alt_m: 500.0,
        });
        // A point straight above the origin is pure "up".
        let up = f.enu_from_geodetic(&Geodetic {
            lat_deg: 48.0,
            lon_deg: 11.0,
            alt_m: 1500.0,
        });
        assert!((up - Vector3::new(0.0, 0.0, 1000.0)).norm() < 1e-6);
        // A point slightly north has positive north and no east component.
        let n = f.enu_from_geodetic(&Geodetic {
            lat_deg: 48.001,
            lon_deg: 11.0,
            alt_m: 500.0,
        });
        assert!(n.y > 100.0 && n.x.abs() < 1e-6);
        // Arc at 500 m above the ellipsoid: (M + h) dphi.
        let expected = (meridian_radius(48.0005f64.to_radians()) + 500.0) * 0.001f64.to_radians();
        assert!((n.y - expected).abs() < 1e-3, "{} vs {}", n.y, expected);
    }

    proptest! {
        #[test]
        fn ecef_round_trip(lat in -89.99f64..89.99, lon in -180.0f64..180.0, alt in -10_000.0f64..100_000.0) {
            let g = Geodetic { lat_deg: lat, lon_deg: lon, alt_m: alt };
            let p = ecef_from_geodetic(&g);
            let back = geodetic_from_ecef(&p);
            let p2 = ecef_from_geodetic(&back);
            prop_assert!((p - p2).norm() < 1e-4, "{:?} -> {:?}", g, back);
            // Rounding of 6.4e6 m coordinates is ~1.4e-9 m per operation;
            // the conversion must be at that level, not merely sub-mm.
            prop_assert!((back.alt_m - alt).abs() < 1e-7, "{}", back.alt_m - alt);
            prop_assert!((back.lat_deg - lat).abs().to_radians() < 1e-14);
        }

        #[test]
        fn enu_round_trip(lat0 in -80.0f64..80.0, lon0 in -180.0f64..180.0,
                          e in -500_000.0f64..500_000.0, n in -500_000.0f64..500_000.0,
                          u in 0.0f64..15_000.0) {
            let f = EnuFrame::new(Geodetic { lat_deg: lat0, lon_deg: lon0, alt_m: 300.0 });
            let v = Vector3::new(e, n, u);
            let g = f.geodetic_from_enu(&v);
            let v2 = f.enu_from_geodetic(&g);
            prop_assert!((v - v2).norm() < 1e-3, "{:?} vs {:?}", v, v2);
        }
    }
}
