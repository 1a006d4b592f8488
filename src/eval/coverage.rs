//! Which simulated sensors cover a truth sample, and how noisy one of their
//! plots is there: read from the simulator's `truth.json` (its normalised
//! scenario), with the simulator's own coverage model
//! (`sim::radar::in_coverage`), so "seen by two sensors" and "the best
//! sensor's plot noise" mean what the simulator did. Knows nothing of
//! tracks.

use std::path::Path;

use nalgebra::Vector3;

use super::load::TruthSample;
use super::EvalError;
use crate::geo::{ecef_from_geodetic, Geodetic};
use crate::sim::radar::{gaussian_radius, in_coverage};
use crate::sim::scenario::{Scenario, SensorSpec};

/// One sensor as the coverage test needs it.
#[derive(Debug, Clone, PartialEq)]
pub struct CoverageSensor {
    pub id: String,
    pub site: Geodetic,
    pub site_ecef: Vector3<f64>,
    pub r_earth_m: f64,
    pub min_range_m: f64,
    pub max_range_m: f64,
    pub min_elevation_deg: f64,
    pub sigma_range_m: f64,
    pub sigma_azimuth_rad: f64,
    /// Secondary-only sensors (ssr, mssr) do not see aircraft without a
    /// transponder.
    pub kind: crate::model::SensorKind,
}

impl CoverageSensor {
    pub fn from_spec(s: &SensorSpec) -> Self {
        let site = Geodetic {
            lat_deg: s.lat_deg,
            lon_deg: s.lon_deg,
            alt_m: s.alt_m,
        };
        CoverageSensor {
            id: s.id.clone(),
            site_ecef: ecef_from_geodetic(&site),
            site,
            r_earth_m: gaussian_radius(s.lat_deg),
            min_range_m: s.min_range_m,
            max_range_m: s.max_range_m,
            min_elevation_deg: s.min_elevation_deg,
            sigma_range_m: s.sigma_range_m,
            sigma_azimuth_rad: s.sigma_azimuth_deg.to_radians(),
            kind: s.kind,
        }
    }

    /// The 1-sigma horizontal position noise (m) of one plot of this sensor
    /// of the target at `s`, if the sensor covers it: the range noise and
    /// the cross-range noise (slant range times azimuth noise) combined,
    /// `sqrt(sigma_r^2 + (r sigma_az)^2)`, the RMS of the 2-D plot error.
    pub fn plot_noise_m(&self, s: &TruthSample) -> Option<f64> {
        if !s.transponder && !self.kind.has_primary() {
            return None;
        }
        let p = ecef_from_geodetic(&Geodetic {
            lat_deg: s.lat_deg,
            lon_deg: s.lon_deg,
            alt_m: s.alt_m,
        });
        let slant = (p - self.site_ecef).norm();
        in_coverage(
            slant,
            self.site.alt_m,
            s.alt_m,
            self.r_earth_m,
            self.min_range_m,
            self.max_range_m,
            self.min_elevation_deg,
        )
        .then(|| {
            let cross = slant * self.sigma_azimuth_rad;
            (self.sigma_range_m * self.sigma_range_m + cross * cross).sqrt()
        })
    }
}

/// The sensors of the scenario recorded in a simulator `truth.json`.
pub fn load_sensors(truth_json: &Path) -> Result<Vec<CoverageSensor>, EvalError> {
    let err = |reason: String| super::load::input_error(truth_json, reason);
    let doc = super::load::read_truth_json(truth_json)?;
    let sc = doc
        .get("scenario")
        .ok_or_else(|| err("no \"scenario\" object".into()))?;
    let sc: Scenario = serde_json::from_value(sc.clone()).map_err(|e| err(e.to_string()))?;
    Ok(sc.sensors.iter().map(CoverageSensor::from_spec).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sensor() -> CoverageSensor {
        let site = Geodetic {
            lat_deg: 50.0,
            lon_deg: 10.0,
            alt_m: 200.0,
        };
        CoverageSensor {
            id: "S".into(),
            site_ecef: ecef_from_geodetic(&site),
            site,
            r_earth_m: gaussian_radius(50.0),
            min_range_m: 500.0,
            max_range_m: 200_000.0,
            min_elevation_deg: -2.0,
            sigma_range_m: 40.0,
            sigma_azimuth_rad: 0.06f64.to_radians(),
            kind: crate::model::SensorKind::Ssr,
        }
    }

    fn at(lat: f64, alt: f64) -> TruthSample {
        TruthSample {
            time_ns: 0,
            lat_deg: lat,
            lon_deg: 10.0,
            alt_m: alt,
            vel_east_mps: 0.0,
            vel_north_mps: 0.0,
            turning: false,
            transponder: true,
        }
    }

    #[test]
    fn noise_grows_with_range_and_coverage_ends() {
        let s = sensor();
        // ~100 km north at 10 km: cross-range 100 km * 0.06 deg = 105 m.
        let n = s.plot_noise_m(&at(50.9, 10_000.0)).unwrap();
        let slant = 100_600.0;
        let expect = (40f64.powi(2) + (slant * 0.06f64.to_radians()).powi(2)).sqrt();
        assert!((n - expect).abs() < 3.0, "{n} vs {expect}");
        // Beyond the instrumented range, and low below the radio horizon.
        assert!(s.plot_noise_m(&at(52.0, 10_000.0)).is_none());
        assert!(s.plot_noise_m(&at(51.6, 300.0)).is_none());
        // An SSR does not see an aircraft without a transponder.
        let mut quiet = at(50.9, 10_000.0);
        quiet.transponder = false;
        assert!(s.plot_noise_m(&quiet).is_none());
    }
}
