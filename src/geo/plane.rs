//! Oblique stereographic system plane (EPSG method 9809, "Oblique
//! Stereographic": the ellipsoid is mapped conformally onto the Gauss
//! sphere of radius sqrt(M0 N0) at the centre, then projected
//! stereographically from the antipode of the centre, k0 = 1, no false
//! origin). Owns the projection and its local derivatives; knows nothing
//! about sensors.
//!
//! The formulas are written with isometric latitudes, which makes the
//! EPSG constants compact: with psi(phi) = atanh(sin phi) - e atanh(e sin phi)
//! the conformal latitude chi obeys atanh(sin chi) = n psi(phi) + c_half,
//! where EPSG's `c` is exp(2 c_half). EPSG's sin chi0 = sin phi0 / n makes
//! the point scale exactly 1 at the centre.

use super::ellipsoid::{Geodetic, WGS84_A, WGS84_F};
use nalgebra::{Matrix2, Vector2};

/// Oblique stereographic system plane (conformal sphere of the ellipsoid at
/// the centre, as ATC trackers use), x east, y north at the centre, metres.
#[derive(Debug, Clone)]
pub struct SystemPlane {
    pub centre: Geodetic,
    /// Ellipsoid semi-major axis, eccentricity and its square (WGS-84
    /// unless built with `on_ellipsoid`).
    a: f64,
    e: f64,
    e2: f64,
    /// Gauss sphere radius R = sqrt(M0 N0).
    r: f64,
    /// Longitude scaling of the conformal mapping.
    n: f64,
    /// Additive constant of the conformal isometric latitude (ln(c) / 2).
    c_half: f64,
    lon0: f64,
    sin_lon0: f64,
    cos_lon0: f64,
    sin_chi0: f64,
    cos_chi0: f64,
}

/// A geodetic point as the projection sees it: geodetic latitude (sin,
/// cos), longitude difference from the centre meridian (rad), conformal
/// latitude (sin) and conformal longitude difference (rad).
#[derive(Debug, Clone, Copy)]
pub(crate) struct PlanePoint {
    pub sin_phi: f64,
    pub cos_phi: f64,
    pub dlon: f64,
    pub sin_chi: f64,
    pub dl: f64,
}

/// Partial derivatives of the plane coordinates with respect to the
/// conformal latitude chi and the conformal longitude difference dL.
struct SpherePartials {
    xy: Vector2<f64>,
    /// d(x, y)/d(dL) and d(x, y)/d(chi).
    d_dl: Vector2<f64>,
    d_chi: Vector2<f64>,
    cos_chi: f64,
}

impl SystemPlane {
    pub fn new(centre_lat_deg: f64, centre_lon_deg: f64) -> Self {
        Self::on_ellipsoid(WGS84_A, WGS84_F, centre_lat_deg, centre_lon_deg)
    }

    /// The same projection on another ellipsoid (semi-major axis `a`,
    /// flattening `f`). radalign itself always uses WGS-84 (`new`); this
    /// exists so the formulas can be checked against EPSG's published
    /// example, which is on the Bessel ellipsoid. Multiply the plane
    /// coordinates by k0 and add the false origin to get EPSG's E, N.
    pub fn on_ellipsoid(a: f64, f: f64, centre_lat_deg: f64, centre_lon_deg: f64) -> Self {
        let e2 = f * (2.0 - f);
        let e = e2.sqrt();
        let phi0 = centre_lat_deg.to_radians();
        let (s0, c0) = phi0.sin_cos();
        let w2 = 1.0 - e2 * s0 * s0;
        // Gauss sphere radius sqrt(M0 N0) = a sqrt(1 - e^2) / (1 - e^2 sin^2).
        let r = a * (1.0 - e2).sqrt() / w2;
        let n = (1.0 + e2 * c0.powi(4) / (1.0 - e2)).sqrt();
        let sin_chi0 = s0 / n;
        let c_half = sin_chi0.atanh() - n * isometric(e, s0);
        SystemPlane {
            centre: Geodetic {
                lat_deg: centre_lat_deg,
                lon_deg: centre_lon_deg,
                alt_m: 0.0,
            },
            a,
            e,
            e2,
            r,
            n,
            c_half,
            lon0: centre_lon_deg.to_radians(),
            sin_lon0: centre_lon_deg.to_radians().sin(),
            cos_lon0: centre_lon_deg.to_radians().cos(),
            sin_chi0,
            cos_chi0: (1.0 - sin_chi0 * sin_chi0).sqrt(),
        }
    }

    /// The centre's longitude as (sin, cos), for longitude differences
    /// straight from ECEF.
    #[inline]
    pub(crate) fn lon0_sin_cos(&self) -> (f64, f64) {
        (self.sin_lon0, self.cos_lon0)
    }

    /// Longitude difference from the centre meridian, wrapped into
    /// (-pi, pi] so that the plane is continuous across the antimeridian.
    #[inline]
    fn dlon(&self, lon_rad: f64) -> f64 {
        let mut d = lon_rad - self.lon0;
        if d > std::f64::consts::PI {
            d -= std::f64::consts::TAU;
        } else if d <= -std::f64::consts::PI {
            d += std::f64::consts::TAU;
        }
        d
    }

    /// Longitude difference (rad, in (-pi, pi]) of an ECEF point from the
    /// centre meridian: one atan2 of the point's direction rotated by -lon0.
    #[inline]
    pub(crate) fn dlon_of_ecef(&self, x: f64, y: f64) -> f64 {
        (y * self.cos_lon0 - x * self.sin_lon0).atan2(x * self.cos_lon0 + y * self.sin_lon0)
    }

    /// A geodetic point (sin and cos of latitude, longitude difference from
    /// the centre) with its conformal coordinates.
    #[inline]
    pub(crate) fn point(&self, sin_phi: f64, cos_phi: f64, dlon: f64) -> PlanePoint {
        PlanePoint {
            sin_phi,
            cos_phi,
            dlon,
            sin_chi: (self.n * isometric(self.e, sin_phi) + self.c_half).tanh(),
            dl: self.n * dlon,
        }
    }

    /// Prime-vertical and meridian radii of curvature at a latitude.
    #[inline]
    fn radii(&self, sin_phi: f64) -> (f64, f64) {
        let w2 = 1.0 - self.e2 * sin_phi * sin_phi;
        let nn = self.a / w2.sqrt();
        (nn, nn * (1.0 - self.e2) / w2)
    }

    fn sphere(&self, sin_chi: f64, dl: f64, with_partials: bool) -> SpherePartials {
        let cos_chi = (1.0 - sin_chi * sin_chi).max(0.0).sqrt();
        let (sd, cd) = dl.sin_cos();
        let (s0, c0) = (self.sin_chi0, self.cos_chi0);
        let x = cos_chi * sd;
        let y = sin_chi * c0 - cos_chi * s0 * cd;
        let b = 1.0 + sin_chi * s0 + cos_chi * c0 * cd;
        let k = 2.0 * self.r / b;
        let xy = Vector2::new(k * x, k * y);
        if !with_partials {
            return SpherePartials {
                xy,
                d_dl: Vector2::zeros(),
                d_chi: Vector2::zeros(),
                cos_chi,
            };
        }
        let (x_c, x_d) = (-sin_chi * sd, cos_chi * cd);
        let (y_c, y_d) = (cos_chi * c0 + sin_chi * s0 * cd, cos_chi * s0 * sd);
        let (b_c, b_d) = (cos_chi * s0 - sin_chi * c0 * cd, -cos_chi * c0 * sd);
        let kb = k / b;
        SpherePartials {
            xy,
            d_dl: Vector2::new(kb * (x_d * b - x * b_d), kb * (y_d * b - y * b_d)),
            d_chi: Vector2::new(kb * (x_c * b - x * b_c), kb * (y_c * b - y * b_c)),
            cos_chi,
        }
    }

    pub fn plane_from_geodetic(&self, lat_deg: f64, lon_deg: f64) -> Vector2<f64> {
        let (sin_phi, cos_phi) = lat_deg.to_radians().sin_cos();
        let pt = self.point(sin_phi, cos_phi, self.dlon(lon_deg.to_radians()));
        self.sphere(pt.sin_chi, pt.dl, false).xy
    }

    /// Plane position and d(x, y)/d(east, north) for a horizontal
    /// displacement at height `alt_m` above the point (at height h a metre
    /// east spans N/(N+h) metres of ellipsoid surface, similarly M/(M+h)
    /// north). Undefined exactly at a pole (cos(lat) = 0).
    pub(crate) fn xy_and_jacobian(
        &self,
        pt: &PlanePoint,
        alt_m: f64,
    ) -> (Vector2<f64>, Matrix2<f64>) {
        let sp = self.sphere(pt.sin_chi, pt.dl, true);
        // d chi / d phi = n cos chi / (N cos phi) * M, so per metre north at
        // height h: n cos chi M / (N cos phi (M + h)); per metre east:
        // n / ((N + h) cos phi). Both share n / cos phi.
        let (nn, mm) = self.radii(pt.sin_phi);
        let common = self.n / pt.cos_phi;
        let f_e = common / (nn + alt_m);
        let f_n = common * sp.cos_chi * mm / (nn * (mm + alt_m));
        let j = Matrix2::new(
            sp.d_dl.x * f_e,
            sp.d_chi.x * f_n,
            sp.d_dl.y * f_e,
            sp.d_chi.y * f_n,
        );
        (sp.xy, j)
    }

    /// Inverse stereographic on the Gauss sphere, then the geodetic latitude
    /// from the conformal one. With t = tan(c / 2) = rho / 2R the angular
    /// distance c needs no trigonometry (sin c = 2t / (1 + t^2), cos c =
    /// (1 - t^2) / (1 + t^2)); the factor rho cancels, so the centre is not
    /// a special case.
    pub(crate) fn point_from_plane(&self, xy: &Vector2<f64>) -> PlanePoint {
        let t2 = xy.norm_squared() / (4.0 * self.r * self.r);
        let cc = (1.0 - t2) / (1.0 + t2);
        // sin(c) / rho
        let q = 1.0 / (self.r * (1.0 + t2));
        let sin_chi = (cc * self.sin_chi0 + xy.y * q * self.cos_chi0).clamp(-1.0, 1.0);
        let dl = (xy.x * q).atan2(self.cos_chi0 * cc - xy.y * self.sin_chi0 * q);
        let (sin_phi, cos_phi) = self.lat_from_sin_chi(sin_chi);
        PlanePoint {
            sin_phi,
            cos_phi,
            dlon: dl / self.n,
            sin_chi,
            dl,
        }
    }

    /// Geodetic latitude as (sin, cos) from the conformal latitude: Newton
    /// on s = sin(phi) for the isometric latitude,
    /// psi(s) = atanh(s) - e atanh(e s), psi'(s) = (1 - e^2) / ((1 - s^2)
    /// (1 - e^2 s^2)), from one fixed-point step off the sphere (error
    /// ~e^4, 3e-5); quadratic convergence needs two or three steps.
    fn lat_from_sin_chi(&self, sin_chi: f64) -> (f64, f64) {
        let target = (sin_chi.atanh() - self.c_half) / self.n;
        if !target.is_finite() {
            return (sin_chi.signum(), 0.0);
        }
        let s0 = target.tanh();
        let mut s = (target + self.e * atanh_small(self.e * s0)).tanh();
        for _ in 0..6 {
            let g = isometric(self.e, s) - target;
            let d = (1.0 - s * s) * (1.0 - self.e2 * s * s) / (1.0 - self.e2);
            let step = g * d;
            s = (s - step).clamp(-1.0, 1.0);
            // Quadratic convergence: the error left after a step of size d
            // is ~ K d^2 with K = |psi'' / 2 psi'| ~ |s| / (1 - s^2) < 35 up
            // to 80 deg latitude, so a step below 1e-10 leaves < 4e-19.
            if step.abs() < 1e-10 {
                break;
            }
        }
        (s, ((1.0 - s) * (1.0 + s)).sqrt())
    }

    pub fn geodetic_from_plane(&self, xy: &Vector2<f64>) -> (f64, f64) {
        let pt = self.point_from_plane(xy);
        let mut lon = self.lon0 + pt.dlon;
        if lon > std::f64::consts::PI {
            lon -= std::f64::consts::TAU;
        } else if lon <= -std::f64::consts::PI {
            lon += std::f64::consts::TAU;
        }
        (pt.sin_phi.atan2(pt.cos_phi).to_degrees(), lon.to_degrees())
    }

    /// Point scale factor k at a plane point (distance on the plane /
    /// distance on the ellipsoid).
    pub fn scale_at(&self, xy: &Vector2<f64>) -> f64 {
        let pt = self.point_from_plane(xy);
        let cos_chi = (1.0 - pt.sin_chi * pt.sin_chi).max(0.0).sqrt();
        // Stereographic scale on the sphere times the scale of the conformal
        // mapping ellipsoid -> sphere along a parallel.
        let rho2 = xy.norm_squared();
        let k_sphere = 1.0 + rho2 / (4.0 * self.r * self.r);
        let k_conf = self.r * self.n * cos_chi / (self.radii(pt.sin_phi).0 * pt.cos_phi);
        k_sphere * k_conf
    }

    /// Jacobian d(x, y)/d(east, north) at a geodetic point: maps a small
    /// local ENU horizontal displacement to plane metres (scale and grid
    /// convergence).
    pub fn plane_jacobian_from_enu(&self, lat_deg: f64, lon_deg: f64) -> Matrix2<f64> {
        let (sin_phi, cos_phi) = lat_deg.to_radians().sin_cos();
        let pt = self.point(sin_phi, cos_phi, self.dlon(lon_deg.to_radians()));
        self.xy_and_jacobian(&pt, 0.0).1
    }
}

/// Isometric latitude of an ellipsoid of eccentricity `e`.
#[inline]
fn isometric(e: f64, sin_phi: f64) -> f64 {
    sin_phi.atanh() - e * atanh_small(e * sin_phi)
}

/// atanh(u) for the small |u| <= e of the ellipsoid term (e = 0.082 for
/// WGS-84): the Maclaurin series through u^19 / 19 (truncation below
/// u^20 / 21 < 5e-23 relative at |u| = 0.1), a few multiplications instead
/// of a logarithm; atanh itself beyond 0.1.
#[inline]
fn atanh_small(u: f64) -> f64 {
    if u.abs() > 0.1 {
        return u.atanh();
    }
    let u2 = u * u;
    let mut acc = 1.0 / 19.0;
    for k in [17.0, 15.0, 13.0, 11.0, 9.0, 7.0, 5.0, 3.0, 1.0] {
        acc = 1.0 / k + u2 * acc;
    }
    u * acc
}

#[cfg(test)]
mod tests {
    use super::super::ellipsoid::EnuFrame;
    use super::*;
    use nalgebra::Vector3;
    use proptest::prelude::*;

    use super::super::ellipsoid::{meridian_radius, prime_vertical_radius};

    /// EPSG guidance note 7-2, method 9809 example (Amersfoort / RD New,
    /// Bessel 1841): 53 N 6 E -> E 196105.283, N 557057.739.
    #[test]
    fn epsg_rd_new_example() {
        let lat0 = 52.0 + 9.0 / 60.0 + 22.178 / 3600.0;
        let lon0 = 5.0 + 23.0 / 60.0 + 15.5 / 3600.0;
        let p = SystemPlane::on_ellipsoid(6_377_397.155, 1.0 / 299.152_812_8, lat0, lon0);
        let (k0, fe, fnn) = (0.999_907_9, 155_000.0, 463_000.0);
        let xy = p.plane_from_geodetic(53.0, 6.0);
        assert!((fe + k0 * xy.x - 196_105.283).abs() < 1e-3, "{xy:?}");
        assert!((fnn + k0 * xy.y - 557_057.739).abs() < 1e-3, "{xy:?}");
        let (lat, lon) = p.geodetic_from_plane(&xy);
        assert!((lat - 53.0).abs() < 1e-10 && (lon - 6.0).abs() < 1e-10);
    }

    #[test]
    fn centre_maps_to_origin_with_unit_scale() {
        for &(lat, lon) in &[(50.0, 8.0), (-33.0, 151.0), (0.0, 0.0), (70.0, -20.0)] {
            let p = SystemPlane::new(lat, lon);
            let xy = p.plane_from_geodetic(lat, lon);
            assert!(xy.norm() < 1e-9, "{xy:?}");
            assert!((p.scale_at(&xy) - 1.0).abs() < 1e-12);
            let j = p.plane_jacobian_from_enu(lat, lon);
            assert!((j - Matrix2::identity()).norm() < 1e-12, "{j:?}");
        }
    }

    #[test]
    fn north_is_up_on_the_central_meridian() {
        let p = SystemPlane::new(50.0, 8.0);
        let xy = p.plane_from_geodetic(52.0, 8.0);
        assert!(xy.x.abs() < 1e-9 && xy.y > 200_000.0);
        let xy = p.plane_from_geodetic(50.0, 10.0);
        assert!(xy.x > 100_000.0);
    }

    /// Plane point of a local ENU horizontal offset from a geodetic point.
    fn plane_of_offset(p: &SystemPlane, lat: f64, lon: f64, de: f64, dn: f64) -> Vector2<f64> {
        let f = EnuFrame::new(Geodetic {
            lat_deg: lat,
            lon_deg: lon,
            alt_m: 0.0,
        });
        let g = f.geodetic_from_enu(&Vector3::new(de, dn, 0.0));
        p.plane_from_geodetic(g.lat_deg, g.lon_deg)
    }

    proptest! {
        #[test]
        fn plane_round_trip(lat0 in -75.0f64..75.0, lon0 in -180.0f64..180.0,
                            e in -500_000.0f64..500_000.0, n in -500_000.0f64..500_000.0) {
            let p = SystemPlane::new(lat0, lon0);
            let f = EnuFrame::new(Geodetic { lat_deg: lat0, lon_deg: lon0, alt_m: 0.0 });
            let g = f.geodetic_from_enu(&Vector3::new(e, n, 0.0));
            let xy = p.plane_from_geodetic(g.lat_deg, g.lon_deg);
            let (lat, lon) = p.geodetic_from_plane(&xy);
            let g2 = Geodetic { lat_deg: lat, lon_deg: lon, alt_m: g.alt_m };
            let d = (f.enu_from_geodetic(&g2) - f.enu_from_geodetic(&g)).norm();
            prop_assert!(d < 1e-3, "{d}");
            // And plane -> geodetic -> plane.
            let xy2 = p.plane_from_geodetic(lat, lon);
            prop_assert!((xy2 - xy).norm() < 1e-3);
        }

        /// Conformal: a small displacement in any direction is scaled by the
        /// same k, and that k is what `scale_at` reports.
        #[test]
        fn conformal_and_scale(lat0 in -75.0f64..75.0, lon0 in -180.0f64..180.0,
                               e in -500_000.0f64..500_000.0, n in -500_000.0f64..500_000.0) {
            let p = SystemPlane::new(lat0, lon0);
            let f = EnuFrame::new(Geodetic { lat_deg: lat0, lon_deg: lon0, alt_m: 0.0 });
            let g = f.geodetic_from_enu(&Vector3::new(e, n, 0.0));
            let xy = p.plane_from_geodetic(g.lat_deg, g.lon_deg);
            let k = p.scale_at(&xy);
            let j = p.plane_jacobian_from_enu(g.lat_deg, g.lon_deg);
            // J = k * rotation: columns orthogonal, both of length k.
            let c0 = j.column(0).into_owned();
            let c1 = j.column(1).into_owned();
            prop_assert!((c0.norm() - k).abs() < 1e-9 * k, "{} {}", c0.norm(), k);
            prop_assert!((c1.norm() - k).abs() < 1e-9 * k);
            prop_assert!(c0.dot(&c1).abs() < 1e-9);
            // det > 0: the plane is not mirrored.
            prop_assert!(j.determinant() > 0.0);
            // Scale from the geometry itself: 10 m steps in 8 directions.
            let h = 10.0;
            for i in 0..8 {
                let ang = i as f64 * std::f64::consts::FRAC_PI_4;
                let (s, c) = ang.sin_cos();
                let a = plane_of_offset(&p, g.lat_deg, g.lon_deg, h * s, h * c);
                let b = plane_of_offset(&p, g.lat_deg, g.lon_deg, -h * s, -h * c);
                let kk = (a - b).norm() / (2.0 * h);
                // Chord vs arc and the ENU plane vs ellipsoid differ by
                // O((h / R)^2) ~ 1e-12; the rounding of plane coordinates of
                // ~5e5 m is ~1e-10 m, over 20 m: 1e-11.
                prop_assert!((kk - k).abs() < 1e-8, "{} vs {}", kk, k);
            }
        }

        #[test]
        fn jacobian_vs_central_difference(lat0 in -75.0f64..75.0, lon0 in -180.0f64..180.0,
                                          e in -500_000.0f64..500_000.0, n in -500_000.0f64..500_000.0) {
            let p = SystemPlane::new(lat0, lon0);
            let f = EnuFrame::new(Geodetic { lat_deg: lat0, lon_deg: lon0, alt_m: 0.0 });
            let g = f.geodetic_from_enu(&Vector3::new(e, n, 0.0));
            let j = p.plane_jacobian_from_enu(g.lat_deg, g.lon_deg);
            let h = 1.0;
            let de = (plane_of_offset(&p, g.lat_deg, g.lon_deg, h, 0.0)
                - plane_of_offset(&p, g.lat_deg, g.lon_deg, -h, 0.0)) / (2.0 * h);
            let dn = (plane_of_offset(&p, g.lat_deg, g.lon_deg, 0.0, h)
                - plane_of_offset(&p, g.lat_deg, g.lon_deg, 0.0, -h)) / (2.0 * h);
            let fd = Matrix2::from_columns(&[de, dn]);
            prop_assert!((fd - j).norm() < 1e-6 * j.norm(), "{fd:?} vs {j:?}");
        }
    }

    proptest! {
        /// The series agrees with the logarithmic atanh to a few ulp over
        /// the whole range it is used on (and is atanh itself beyond).
        #[test]
        fn atanh_small_matches_atanh(u in -0.12f64..0.12) {
            let (a, b) = (atanh_small(u), u.atanh());
            prop_assert!((a - b).abs() <= 4.0 * f64::EPSILON * b.abs(), "{u}: {a:e} vs {b:e}");
        }
    }

    #[test]
    fn scale_grows_away_from_centre() {
        // Double stereographic: k ~ 1 + d^2 / (4 R^2); at 500 km about 1.0015.
        let p = SystemPlane::new(50.0, 8.0);
        let xy = p.plane_from_geodetic(54.5, 8.0);
        let k = p.scale_at(&xy);
        let r = (meridian_radius(50f64.to_radians()) * prime_vertical_radius(50f64.to_radians()))
            .sqrt();
        let d = xy.norm();
        assert!((k - (1.0 + d * d / (4.0 * r * r))).abs() < 2e-5, "{k}");
        assert!(k > 1.001);
    }
}
