//! Geodesy: WGS-84 geodetic <-> ECEF <-> local ENU, the oblique
//! stereographic system plane, sensor polar <-> ENU <-> plane with the
//! Jacobians a Kalman filter needs, slant/ground range with and without
//! 4/3-Earth refraction, and ellipsoid motion for the simulator.
//! Pure functions of coordinates; must not know about plots, tracks or files.
//!
//! Conventions: angles in the public API are radians unless a name says
//! `_deg`; azimuth is clockwise from true north; ENU is (east, north, up).
//!
//! Layout: `ellipsoid` (WGS-84 constants, ECEF, ENU frame), `plane` (oblique
//! stereographic system plane), `polar` (sensor polar, slant/ground range on
//! a sphere), `sensor` (`SensorGeometry`, the tracker's hot path),
//! `geodesic` (Vincenty direct and inverse). Everything public is re-exported
//! here, so callers only ever write `radalign::geo::<name>`.

mod ellipsoid;
mod geodesic;
mod plane;
mod polar;
mod sensor;

pub use ellipsoid::{
    ecef_from_geodetic, geodetic_from_ecef, meridian_radius, prime_vertical_radius, EnuFrame,
    Geodetic, WGS84_A, WGS84_B, WGS84_E2, WGS84_F,
};
pub use geodesic::{
    geodesic_circle, geodesic_inverse, geodesic_inverse_checked, geodesic_step, lon_near,
};
pub use plane::SystemPlane;
pub use polar::{
    elevation_from_slant_and_height, enu_from_polar, ground_range_from_slant, local_earth_radius,
    polar_from_enu, slant_from_ground_range, Polar,
};
pub use sensor::SensorGeometry;

/// Failures of the geodesy routines that cannot be ruled out by the caller's
/// input ranges (nothing here panics on finite input).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GeoError {
    #[error(
        "inverse geodesic did not converge (points nearly antipodal?): \
         ({lat1_deg}, {lon1_deg}) -> ({lat2_deg}, {lon2_deg})"
    )]
    GeodesicNoConvergence {
        lat1_deg: f64,
        lon1_deg: f64,
        lat2_deg: f64,
        lon2_deg: f64,
    },
    #[error("non-finite coordinate given to the inverse geodesic")]
    NonFinite,
}
