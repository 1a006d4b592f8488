//! Geodesy: WGS-84 geodetic <-> ECEF <-> local ENU, the oblique
//! stereographic system plane, sensor polar <-> ENU <-> plane with the
//! Jacobians a Kalman filter needs, slant/ground range with and without
//! 4/3-Earth refraction, and ellipsoid motion for the simulator.
//! Pure functions of coordinates; must not know about plots, tracks or files.
//!
//! Conventions: angles in the public API are radians unless a name says
//! `_deg`; azimuth is clockwise from true north; ENU is (east, north, up).

use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};

pub const WGS84_A: f64 = 6_378_137.0;
pub const WGS84_F: f64 = 1.0 / 298.257_223_563;

/// Geodetic position on WGS-84 (degrees, metres above the ellipsoid).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geodetic {
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub alt_m: f64,
}

pub fn ecef_from_geodetic(g: &Geodetic) -> Vector3<f64> {
    todo!()
}

/// Exact to well under a millimetre for heights -10 km .. 100 km.
pub fn geodetic_from_ecef(p: &Vector3<f64>) -> Geodetic {
    todo!()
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
        todo!()
    }
    pub fn enu_from_ecef(&self, p: &Vector3<f64>) -> Vector3<f64> {
        todo!()
    }
    pub fn ecef_from_enu(&self, e: &Vector3<f64>) -> Vector3<f64> {
        todo!()
    }
    pub fn enu_from_geodetic(&self, g: &Geodetic) -> Vector3<f64> {
        todo!()
    }
    pub fn geodetic_from_enu(&self, e: &Vector3<f64>) -> Geodetic {
        todo!()
    }
}

/// Oblique stereographic system plane (conformal sphere of the ellipsoid at
/// the centre, as ATC trackers use), x east, y north at the centre, metres.
#[derive(Debug, Clone)]
pub struct SystemPlane {
    pub centre: Geodetic,
    // private projection constants
}

impl SystemPlane {
    pub fn new(centre_lat_deg: f64, centre_lon_deg: f64) -> Self {
        todo!()
    }
    pub fn plane_from_geodetic(&self, lat_deg: f64, lon_deg: f64) -> Vector2<f64> {
        todo!()
    }
    pub fn geodetic_from_plane(&self, xy: &Vector2<f64>) -> (f64, f64) {
        todo!()
    }
    /// Point scale factor k at a plane point (distance on the plane /
    /// distance on the ellipsoid).
    pub fn scale_at(&self, xy: &Vector2<f64>) -> f64 {
        todo!()
    }
    /// Jacobian d(x, y)/d(east, north) at a geodetic point: maps a small
    /// local ENU horizontal displacement to plane metres (scale and grid
    /// convergence).
    pub fn plane_jacobian_from_enu(&self, lat_deg: f64, lon_deg: f64) -> Matrix2<f64> {
        todo!()
    }
}

/// Sensor polar measurement: slant range, azimuth (rad, clockwise from true
/// north at the sensor, in [0, 2 pi)), elevation (rad, geometric).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Polar {
    pub range_m: f64,
    pub azimuth_rad: f64,
    pub elevation_rad: f64,
}

/// ENU (at the sensor) -> polar; exact, no refraction.
pub fn polar_from_enu(e: &Vector3<f64>) -> Polar {
    todo!()
}

/// Polar (with geometric elevation) -> ENU at the sensor.
pub fn enu_from_polar(p: &Polar) -> Vector3<f64> {
    todo!()
}

/// Elevation (geometric, rad) of a target at slant range `slant_m` and height
/// `target_alt_m` above the ellipsoid, seen from a sensor at `sensor_alt_m`,
/// on a sphere of the local radius of curvature `earth_radius_m` (multiply by
/// 4/3 for the standard-refraction model).
pub fn elevation_from_slant_and_height(
    slant_m: f64,
    sensor_alt_m: f64,
    target_alt_m: f64,
    earth_radius_m: f64,
) -> f64 {
    todo!()
}

/// Ground range (arc on the sphere of `earth_radius_m` at sea level) from
/// slant range and heights; with `earth_radius_m` scaled by 4/3 for
/// refraction.
pub fn ground_range_from_slant(
    slant_m: f64,
    sensor_alt_m: f64,
    target_alt_m: f64,
    earth_radius_m: f64,
) -> f64 {
    todo!()
}

/// Slant range from ground range and heights (inverse of the above).
pub fn slant_from_ground_range(
    ground_m: f64,
    sensor_alt_m: f64,
    target_alt_m: f64,
    earth_radius_m: f64,
) -> f64 {
    todo!()
}

/// Gaussian mean radius of curvature at a latitude.
pub fn local_earth_radius(lat_deg: f64) -> f64 {
    todo!()
}

/// One sensor seen in the system plane: everything the tracker needs to turn
/// a plot into a plane position and back, with Jacobians.
#[derive(Debug, Clone)]
pub struct SensorGeometry {
    pub site: Geodetic,
    pub enu: EnuFrame,
    /// The site in the system plane.
    pub site_xy: Vector2<f64>,
    // private
}

impl SensorGeometry {
    pub fn new(site: Geodetic, plane: &SystemPlane) -> Self {
        todo!()
    }

    /// Plot (slant range, azimuth rad) of a target at height `target_alt_m`
    /// above the ellipsoid -> system plane position (geometric, exact through
    /// the ellipsoid), and the Jacobian d(x, y)/d(range, azimuth).
    pub fn plane_from_polar(
        &self,
        range_m: f64,
        azimuth_rad: f64,
        target_alt_m: f64,
    ) -> (Vector2<f64>, Matrix2<f64>) {
        todo!()
    }

    /// Plane position at height `target_alt_m` -> (slant range, azimuth rad),
    /// and the Jacobian d(range, azimuth)/d(x, y) (the EKF's H).
    pub fn polar_from_plane(&self, xy: &Vector2<f64>, target_alt_m: f64) -> (Polar, Matrix2<f64>) {
        todo!()
    }
}

/// Direct geodesic on the ellipsoid for the simulator's aircraft motion:
/// start point, initial azimuth (rad, clockwise from north), distance (m)
/// -> end point (same altitude) and final azimuth. Accurate to < 1 mm for
/// distances up to 10 km (the simulator's step size).
pub fn geodesic_step(start: &Geodetic, azimuth_rad: f64, distance_m: f64) -> (Geodetic, f64) {
    todo!()
}

/// Inverse geodesic distance (m) and initial azimuth (rad) between two
/// points, accurate to 1 mm within 2000 km.
pub fn geodesic_inverse(a: &Geodetic, b: &Geodetic) -> (f64, f64) {
    todo!()
}
