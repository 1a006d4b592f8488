//! `SensorGeometry`: one sensor seen in the system plane, the tracker's hot
//! path. Converts a plot (slant range, azimuth, target height) to the plane
//! exactly through the ellipsoid and back, each with the analytic 2x2
//! Jacobian. Owns no projection formulas (those are in `plane`) and no
//! refraction model (the conversion is geometric; callers correct range or
//! height first if they model refraction).
//!
//! Both Jacobians are taken on the surface of constant ellipsoidal height
//! `target_alt_m`: on it, (range, azimuth) and plane (x, y) are two charts
//! of the same 2-D surface, so d(x, y)/d(r, a) is exactly the inverse of
//! d(r, a)/d(x, y). Both are built from the same pieces: the target's
//! local east/north unit vectors seen from the sensor, and the plane's
//! conformal Jacobian at the target.

use super::ellipsoid::{
    lat_sc_alt_from_pz, meridian_radius, prime_vertical_radius, EnuFrame, Geodetic, WGS84_A,
    WGS84_E2,
};
use super::plane::SystemPlane;
use super::polar::{elevation_from_slant_and_height, wrap_two_pi, Polar};
use nalgebra::{Matrix2, Vector2, Vector3};

/// One sensor seen in the system plane: everything the tracker needs to turn
/// a plot into a plane position and back, with Jacobians.
#[derive(Debug, Clone)]
pub struct SensorGeometry {
    pub site: Geodetic,
    pub enu: EnuFrame,
    /// The site in the system plane.
    pub site_xy: Vector2<f64>,
    plane: SystemPlane,
    /// Reciprocal radii of curvature at the site (1 / M, 1 / N), for the
    /// sphere start of the elevation iteration (Euler's curvature in the
    /// plot's azimuth).
    inv_site_m: f64,
    inv_site_n: f64,
}

/// A target with its local horizontal frame.
struct TargetFrame {
    /// Target in ENU at the sensor.
    enu: Vector3<f64>,
    /// Target's local east, north and up unit vectors, in the sensor's ENU.
    east: Vector3<f64>,
    north: Vector3<f64>,
    up: Vector3<f64>,
}

impl SensorGeometry {
    /// `plane` must be a WGS-84 plane (`SystemPlane::new`): the sensor side
    /// of the conversion is WGS-84.
    pub fn new(site: Geodetic, plane: &SystemPlane) -> Self {
        let lat = site.lat_deg.to_radians();
        SensorGeometry {
            site,
            enu: EnuFrame::new(site),
            site_xy: plane.plane_from_geodetic(site.lat_deg, site.lon_deg),
            plane: plane.clone(),
            inv_site_m: meridian_radius(lat).recip(),
            inv_site_n: prime_vertical_radius(lat).recip(),
        }
    }

    /// The system plane this geometry projects into.
    /// The geometry of a described sensor (its antenna site).
    pub fn of_sensor(sensor: &crate::model::Sensor, plane: &SystemPlane) -> Self {
        Self::new(
            Geodetic {
                lat_deg: sensor.lat_deg,
                lon_deg: sensor.lon_deg,
                alt_m: sensor.alt_m,
            },
            plane,
        )
    }

    pub fn plane(&self) -> &SystemPlane {
        &self.plane
    }

    /// Local frame of a target at sensor ENU `enu`, from the sin and cos of
    /// its geodetic latitude and longitude.
    #[inline]
    fn target_frame(
        &self,
        enu: Vector3<f64>,
        lat_sc: (f64, f64),
        lon_sc: (f64, f64),
    ) -> TargetFrame {
        let (sp, cp) = lat_sc;
        let (sl, cl) = lon_sc;
        let east_ecef = Vector3::new(-sl, cl, 0.0);
        let north_ecef = Vector3::new(-sp * cl, -sp * sl, cp);
        let up_ecef = Vector3::new(cp * cl, cp * sl, sp);
        TargetFrame {
            enu,
            east: self.enu.rot * east_ecef,
            north: self.enu.rot * north_ecef,
            up: self.enu.rot * up_ecef,
        }
    }

    /// d(range, azimuth)/d(east_t, north_t) for displacements in the
    /// target's own horizontal plane (metres at the target's height), and
    /// d(range, azimuth)/d(up_t).
    #[inline]
    fn polar_jacobian(t: &TargetFrame) -> (Matrix2<f64>, Vector2<f64>) {
        let e = &t.enu;
        let r = e.norm();
        let h2 = e.x * e.x + e.y * e.y;
        let dr = e / r;
        // azimuth = atan2(e, n): d az = (n de - e dn) / (e^2 + n^2).
        let da = Vector3::new(e.y / h2, -e.x / h2, 0.0);
        (
            Matrix2::new(
                dr.dot(&t.east),
                dr.dot(&t.north),
                da.dot(&t.east),
                da.dot(&t.north),
            ),
            Vector2::new(dr.dot(&t.up), da.dot(&t.up)),
        )
    }

    /// Plot (slant range, azimuth rad) of a target at height `target_alt_m`
    /// above the ellipsoid -> system plane position (geometric, exact through
    /// the ellipsoid), and the Jacobian d(x, y)/d(range, azimuth).
    ///
    /// Finds the elevation at which the point at slant range `range_m` and
    /// azimuth `azimuth_rad` (in the sensor's ENU) has ellipsoidal height
    /// `target_alt_m`: start on the sphere osculating the ellipsoid at the
    /// site in the plot's azimuth (already good to millimetres at hundreds
    /// of km), then Newton on the exact height. Height is monotonic in
    /// elevation on [-90, 90] deg, so the solution is unique. A range shorter
    /// than the height difference yields the point straight above/below
    /// (elevation clamped). The azimuth Jacobian is singular for a target
    /// exactly overhead (non-finite entries then).
    pub fn plane_from_polar(
        &self,
        range_m: f64,
        azimuth_rad: f64,
        target_alt_m: f64,
    ) -> (Vector2<f64>, Matrix2<f64>) {
        let (xy, j, _) = self.plane_from_polar_with_height(range_m, azimuth_rad, target_alt_m);
        (xy, j)
    }

    /// `plane_from_polar`, plus d(x, y)/d(target_alt_m) at fixed range and
    /// azimuth: how far the plane position moves per metre of height error
    /// (Mode C error, or the track height used for a 2-D plot), for the
    /// measurement covariance. Near the sensor it grows like
    /// height / ground range (see DESIGN-NOTES).
    pub fn plane_from_polar_with_height(
        &self,
        range_m: f64,
        azimuth_rad: f64,
        target_alt_m: f64,
    ) -> (Vector2<f64>, Matrix2<f64>, Vector2<f64>) {
        let (sa, ca) = azimuth_rad.sin_cos();
        let r_az = 1.0 / (ca * ca * self.inv_site_m + sa * sa * self.inv_site_n);
        let mut el = elevation_from_slant_and_height(range_m, self.site.alt_m, target_alt_m, r_az);
        let half_pi = std::f64::consts::FRAC_PI_2;
        let rot_t = self.enu.rot.transpose();
        let (mut ecef, mut enu, mut p, mut sp, mut cp);
        let mut iter = 0;
        loop {
            let (se, ce) = el.sin_cos();
            enu = Vector3::new(range_m * ce * sa, range_m * ce * ca, range_m * se);
            ecef = rot_t * enu + self.enu.origin_ecef;
            p = (ecef.x * ecef.x + ecef.y * ecef.y).sqrt();
            let alt;
            (sp, cp, alt) = lat_sc_alt_from_pz(p, ecef.z);
            let f = alt - target_alt_m;
            iter += 1;
            // Rounding of a height computed from 6e6 m coordinates is ~1e-9 m.
            if f.abs() < 1e-8 || iter >= 8 {
                break;
            }
            let (cl, sl) = if p > 0.0 {
                (ecef.x / p, ecef.y / p)
            } else {
                (1.0, 0.0)
            };
            let up = Vector3::new(cp * cl, cp * sl, sp);
            let d_enu = Vector3::new(-range_m * se * sa, -range_m * se * ca, range_m * ce);
            let dh = up.dot(&(rot_t * d_enu));
            if dh.abs() < 1e-12 * range_m {
                break;
            }
            el = (el - f / dh).clamp(-half_pi, half_pi);
        }
        let lon_sc = if p > 0.0 {
            (ecef.y / p, ecef.x / p)
        } else {
            (0.0, 1.0)
        };
        let pt = self
            .plane
            .point(sp, cp, self.plane.dlon_of_ecef(ecef.x, ecef.y));
        let (xy, j_plane) = self.plane.xy_and_jacobian(&pt, target_alt_m);
        let t = self.target_frame(enu, (sp, cp), lon_sc);
        let (g, g_up) = Self::polar_jacobian(&t);
        // d(x,y)/d(r,a) = d(x,y)/d(e_t,n_t) * (d(r,a)/d(e_t,n_t))^-1.
        let g_inv = inverse2(&g);
        // At fixed (r, a) a height change du must be balanced by a
        // horizontal move: G (de, dn) + g_up du = 0.
        let d_h = -(j_plane * (g_inv * g_up));
        (xy, j_plane * g_inv, d_h)
    }

    /// Plane position at height `target_alt_m` -> (slant range, azimuth rad),
    /// and the Jacobian d(range, azimuth)/d(x, y) (the EKF's H).
    ///
    /// The returned elevation is geometric. The azimuth row of H is singular
    /// for a target exactly overhead (non-finite entries then).
    pub fn polar_from_plane(&self, xy: &Vector2<f64>, target_alt_m: f64) -> (Polar, Matrix2<f64>) {
        let (p, h, _) = self.polar_from_plane_with_height(xy, target_alt_m);
        (p, h)
    }

    /// A 3-D radar's plot (slant range, azimuth, geometric elevation, rad)
    /// -> the target's height above the ellipsoid, exact through the
    /// ellipsoid, and d(height)/d(elevation) (m/rad): the height's
    /// sensitivity to the elevation noise.
    pub fn height_from_polar(
        &self,
        range_m: f64,
        azimuth_rad: f64,
        elevation_rad: f64,
    ) -> (f64, f64) {
        let (sa, ca) = azimuth_rad.sin_cos();
        let (se, ce) = elevation_rad.sin_cos();
        let enu = Vector3::new(range_m * ce * sa, range_m * ce * ca, range_m * se);
        let d_enu = Vector3::new(-range_m * se * sa, -range_m * se * ca, range_m * ce);
        let ecef = self.enu.ecef_from_enu(&enu);
        let p = (ecef.x * ecef.x + ecef.y * ecef.y).sqrt();
        let (sp, cp, alt) = lat_sc_alt_from_pz(p, ecef.z);
        let (cl, sl) = if p > 0.0 {
            (ecef.x / p, ecef.y / p)
        } else {
            (1.0, 0.0)
        };
        let up = self.enu.rot * Vector3::new(cp * cl, cp * sl, sp);
        (alt, d_enu.dot(&up))
    }

    /// `polar_from_plane`, plus d(range, azimuth)/d(target_alt_m) at a fixed
    /// plane position (the H column of a height state).
    pub fn polar_from_plane_with_height(
        &self,
        xy: &Vector2<f64>,
        target_alt_m: f64,
    ) -> (Polar, Matrix2<f64>, Vector2<f64>) {
        let pt = self.plane.point_from_plane(xy);
        let (sd, cd) = pt.dlon.sin_cos();
        let (s0, c0) = self.plane.lon0_sin_cos();
        let (sl, cl) = (s0 * cd + c0 * sd, c0 * cd - s0 * sd);
        let (sp, cp) = (pt.sin_phi, pt.cos_phi);
        let nn = WGS84_A / (1.0 - WGS84_E2 * sp * sp).sqrt();
        let ecef = Vector3::new(
            (nn + target_alt_m) * cp * cl,
            (nn + target_alt_m) * cp * sl,
            (nn * (1.0 - WGS84_E2) + target_alt_m) * sp,
        );
        let enu = self.enu.enu_from_ecef(&ecef);
        let (_, j_plane) = self.plane.xy_and_jacobian(&pt, target_alt_m);
        let t = self.target_frame(enu, (sp, cp), (sl, cl));
        let (g, g_up) = Self::polar_jacobian(&t);
        let h = g * inverse2(&j_plane);
        let horiz = (enu.x * enu.x + enu.y * enu.y).sqrt();
        let polar = Polar {
            range_m: enu.norm(),
            azimuth_rad: wrap_two_pi(enu.x.atan2(enu.y)),
            elevation_rad: enu.z.atan2(horiz),
        };
        (polar, h, g_up)
    }
}

/// Closed-form 2x2 inverse (non-finite entries for a singular matrix; the
/// callers document when that happens).
#[inline]
fn inverse2(m: &Matrix2<f64>) -> Matrix2<f64> {
    let det = m[(0, 0)] * m[(1, 1)] - m[(0, 1)] * m[(1, 0)];
    Matrix2::new(m[(1, 1)], -m[(0, 1)], -m[(1, 0)], m[(0, 0)]) / det
}

#[cfg(test)]
mod tests {
    use super::super::polar::polar_from_enu;
    use super::*;
    use proptest::prelude::*;

    /// A sensor, a plane centre up to ~300 km away, and a target within
    /// 500 km of the sensor at 0-15 km height.
    fn setup(
        lat: f64,
        lon: f64,
        alt: f64,
        dc: (f64, f64),
        e: f64,
        n: f64,
        h: f64,
    ) -> (SensorGeometry, Geodetic) {
        let site = Geodetic {
            lat_deg: lat,
            lon_deg: lon,
            alt_m: alt,
        };
        let plane = SystemPlane::new(lat + dc.0, lon + dc.1);
        let sg = SensorGeometry::new(site, &plane);
        let mut g = sg.enu.geodetic_from_enu(&Vector3::new(e, n, 0.0));
        g.alt_m = h;
        (sg, g)
    }

    fn site_strategy() -> impl Strategy<Value = (f64, f64, f64, (f64, f64))> {
        (
            -70.0f64..70.0,
            -180.0f64..180.0,
            0.0f64..2_000.0,
            (-2.5f64..2.5, -2.5f64..2.5),
        )
    }

    /// The height of a 3-D plot against the independent route: the
    /// target's geodetic position seen through the sensor's ENU frame.
    #[test]
    fn height_from_polar_inverts_the_geometric_elevation() {
        for &(lat, lon, alt, e, n, h) in &[
            (50.0, 8.6, 300.0, 80_000.0, 120_000.0, 9_000.0),
            (-33.0, 151.0, 50.0, -250_000.0, 10_000.0, 12_000.0),
            (62.0, 25.0, 900.0, 3_000.0, -4_000.0, 1_500.0),
        ] {
            let (sg, g) = setup(lat, lon, alt, (0.5, -0.5), e, n, h);
            let pol = polar_from_enu(&sg.enu.enu_from_geodetic(&g));
            let (hh, dh) = sg.height_from_polar(pol.range_m, pol.azimuth_rad, pol.elevation_rad);
            assert!((hh - h).abs() < 1e-6, "{hh} vs {h}");
            let eps = 1e-7;
            let (hp, _) =
                sg.height_from_polar(pol.range_m, pol.azimuth_rad, pol.elevation_rad + eps);
            let (hm, _) =
                sg.height_from_polar(pol.range_m, pol.azimuth_rad, pol.elevation_rad - eps);
            let num = (hp - hm) / (2.0 * eps);
            assert!((num - dh).abs() < 1e-4 * dh.abs().max(1.0), "{num} vs {dh}");
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2048))]

        #[test]
        fn polar_plane_round_trip((lat, lon, alt, dc) in site_strategy(),
                                  d in 500.0f64..500_000.0, b in 0.0f64..std::f64::consts::TAU,
                                  h in 0.0f64..15_000.0) {
            let (e, n) = (d * b.sin(), d * b.cos());
            let (sg, g) = setup(lat, lon, alt, dc, e, n, h);
            let truth_xy = sg.plane().plane_from_geodetic(g.lat_deg, g.lon_deg);
            let p = polar_from_enu(&sg.enu.enu_from_geodetic(&g));
            let (xy, _) = sg.plane_from_polar(p.range_m, p.azimuth_rad, h);
            prop_assert!((xy - truth_xy).norm() < 1e-3, "{:?} vs {:?}", xy, truth_xy);
            let (p2, _) = sg.polar_from_plane(&xy, h);
            prop_assert!((p2.range_m - p.range_m).abs() < 1e-3);
            let da = (p2.azimuth_rad - p.azimuth_rad + std::f64::consts::PI)
                .rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
            prop_assert!(da.abs() * p.range_m < 1e-3);
            prop_assert!((p2.elevation_rad - p.elevation_rad).abs() * p.range_m < 1e-3);
        }

        #[test]
        fn jacobians_vs_central_difference((lat, lon, alt, dc) in site_strategy(),
                                           d in 2_000.0f64..500_000.0, b in 0.0f64..std::f64::consts::TAU,
                                           h in 0.0f64..15_000.0) {
            let (e, n) = (d * b.sin(), d * b.cos());
            let (sg, g) = setup(lat, lon, alt, dc, e, n, h);
            let p = polar_from_enu(&sg.enu.enu_from_geodetic(&g));
            let (xy, j) = sg.plane_from_polar(p.range_m, p.azimuth_rad, h);
            // Steps: 0.1 m in range and 0.1 m of arc in azimuth. Truncation
            // is step^2 / 6 * f''' / f'; worst for steep geometry (2 km
            // ground, 15 km up), where ground ~ sqrt(r^2 - dh^2) has
            // f''' / f' ~ 3 dh^2 / g^4 ~ 4e-5 m^-2: 7e-8 relative. Rounding
            // of 5e5 m plane coordinates (~1e-10 m) over 0.2 m: 5e-10.
            let dr = 0.1;
            let da = 0.1 / p.range_m;
            let fr = (sg.plane_from_polar(p.range_m + dr, p.azimuth_rad, h).0
                - sg.plane_from_polar(p.range_m - dr, p.azimuth_rad, h).0) / (2.0 * dr);
            let fa = (sg.plane_from_polar(p.range_m, p.azimuth_rad + da, h).0
                - sg.plane_from_polar(p.range_m, p.azimuth_rad - da, h).0) / (2.0 * da);
            // Compare column by column, each relative to its own size (the
            // azimuth column is ~range times the range column).
            prop_assert!((fr - j.column(0)).norm() < 1e-6 * fr.norm(), "{fr:?} vs {j:?}");
            prop_assert!((fa - j.column(1)).norm() < 1e-6 * fa.norm(), "{fa:?} vs {j:?}");

            let (_, hm) = sg.polar_from_plane(&xy, h);
            let d = 0.1;
            let polar_at = |x: f64, y: f64, h: f64| {
                let (q, _) = sg.polar_from_plane(&Vector2::new(x, y), h);
                Vector2::new(q.range_m, q.azimuth_rad)
            };
            let wrap = |v: Vector2<f64>| Vector2::new(v.x,
                (v.y + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI);
            let fx = wrap(polar_at(xy.x + d, xy.y, h) - polar_at(xy.x - d, xy.y, h)) / (2.0 * d);
            let fy = wrap(polar_at(xy.x, xy.y + d, h) - polar_at(xy.x, xy.y - d, h)) / (2.0 * d);
            let fd = Matrix2::from_columns(&[fx, fy]);
            // Row by row: range row ~1, azimuth row ~1 / range.
            for i in 0..2 {
                let want = fd.row(i).into_owned();
                let got = hm.row(i).into_owned();
                prop_assert!((want - got).norm() < 1e-6 * want.norm(), "row {i}: {fd:?} vs {hm:?}");
            }
            // Height sensitivities against central differences in h, step
            // 0.1 m (truncation as above). These derivatives can be tiny
            // (zero where the line of sight grazes the height surface), so
            // the bound adds the rounding floor: positions through 6.4e6 m
            // ECEF coordinates carry ~1e-8 m of noise, /(2 step) twice.
            let dh = 0.1;
            let floor = 1e-8 / dh;
            let (_, _, jh) = sg.plane_from_polar_with_height(p.range_m, p.azimuth_rad, h);
            let fh = (sg.plane_from_polar(p.range_m, p.azimuth_rad, h + dh).0
                - sg.plane_from_polar(p.range_m, p.azimuth_rad, h - dh).0)
                / (2.0 * dh);
            prop_assert!((fh - jh).norm() < 1e-6 * fh.norm() + floor, "{fh:?} vs {jh:?}");
            let (_, _, hh) = sg.polar_from_plane_with_height(&xy, h);
            let fhp = wrap(polar_at(xy.x, xy.y, h + dh) - polar_at(xy.x, xy.y, h - dh)) / (2.0 * dh);
            // Compare in arc metres (azimuth times range).
            let sc = Vector2::new(1.0, p.range_m);
            let (fa_m, ha_m) = (fhp.component_mul(&sc), hh.component_mul(&sc));
            prop_assert!((fa_m - ha_m).norm() < 1e-6 * fa_m.norm() + floor, "{fhp:?} vs {hh:?}");
            // The two charts are inverse to each other. Scale azimuth to arc
            // metres first so that every entry is O(1).
            let s = Matrix2::new(1.0, 0.0, 0.0, p.range_m);
            let prod = s * hm * j * s.try_inverse().unwrap();
            prop_assert!((prod - Matrix2::identity()).norm() < 1e-9, "{prod:?}");
        }
    }

    #[test]
    fn flat_earth_limit_near_the_sensor() {
        // 10 km north at the sensor's own height: the point is very nearly
        // at ground range 10 km along the plane's north (sensor at centre).
        let site = Geodetic {
            lat_deg: 52.0,
            lon_deg: 5.0,
            alt_m: 0.0,
        };
        let plane = SystemPlane::new(52.0, 5.0);
        let sg = SensorGeometry::new(site, &plane);
        assert!(sg.site_xy.norm() < 1e-9);
        let (xy, j) = sg.plane_from_polar(10_000.0, 0.0, 0.0);
        // Sagitta: the point lies d^2 / 2R ~ 7.8 m below the tangent plane,
        // the chord equals the slant range, ground arc a hair longer.
        assert!(
            xy.x.abs() < 1e-6 && (xy.y - 10_000.0).abs() < 0.01,
            "{xy:?}"
        );
        assert!(
            (j[(1, 0)] - 1.0).abs() < 1e-3 && (j[(0, 1)] - 10_000.0).abs() < 10.0,
            "{j:?}"
        );
    }

    #[test]
    fn short_range_does_not_panic() {
        let site = Geodetic {
            lat_deg: 52.0,
            lon_deg: 5.0,
            alt_m: 0.0,
        };
        let sg = SensorGeometry::new(site, &SystemPlane::new(52.0, 5.0));
        // Range shorter than the height difference: clamped to overhead.
        let (xy, _) = sg.plane_from_polar(500.0, 1.0, 10_000.0);
        assert!(xy.norm() < 1e3 && xy.x.is_finite());
    }
}
