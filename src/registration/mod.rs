//! Whole-night registration: a batch estimate of every sensor's range
//! offset, range gain, azimuth bias and clock offset from all of a night's
//! associations at once, with the target trajectories as nuisance
//! parameters (a quadratic per track segment, eliminated segment by
//! segment so that only the sensors x parameters system is kept), robust
//! weights, a Mode C height nuisance per sensor, the clock gauge of the
//! bias control's groups, honest standard errors and bias steps within the
//! night.
//!
//! It runs beside the online bias control: [`WithRegistration`] wraps a
//! [`BiasFeedback`] and sees every observation the replay hands it, with
//! the plot as reported; the corrections the wrapped control had in force
//! serve only as the linearisation point. Consumes the replay's
//! associations and the bias control's groups; must not touch the tracker,
//! the store or the report. `segment` owns the measurement model,
//! `collector` the segments and time bins, `solve` the estimate, `file`
//! the `registration.json` format.

// Numeric kernels index several parallel arrays by one loop variable.
#![allow(clippy::needless_range_loop)]

mod collector;
mod config;
mod file;
mod segment;
mod solve;

pub use collector::{Collected, Collector, SegmentCounts};
pub use config::RegistrationConfig;
pub use file::{
    BiasStepOut, RegistrationFileError, RegistrationJson, SegmentsOut, SensorRegistration,
    REGISTRATION_FILE, REGISTRATION_FORMAT,
};
pub use solve::{solve, GaugeGroup};

use crate::model::{BiasFeedback, Observation, PlotCorrection, SensorIdx};

/// What `registration.json` says about the method.
pub const REGISTRATION_METHOD: &str =
    "joint least squares over track segments (quadratic trajectories eliminated), Huber weights";

/// Bias parameters per sensor in the reduced system.
pub const NPAR: usize = 5;

/// The parameters of one sensor, in the reduced system's order and units
/// (m, ppm, millidegrees, ms, m).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Param {
    RangeOffset = 0,
    RangeGain = 1,
    Azimuth = 2,
    Time = 3,
    Height = 4,
}

impl Param {
    pub const ALL: [Param; NPAR] = [
        Param::RangeOffset,
        Param::RangeGain,
        Param::Azimuth,
        Param::Time,
        Param::Height,
    ];
    /// The report field the parameter is reported in.
    pub fn name(self) -> &'static str {
        match self {
            Param::RangeOffset => "range_offset_m",
            Param::RangeGain => "range_gain_ppm",
            Param::Azimuth => "azimuth_bias_deg",
            Param::Time => "time_offset_ms",
            Param::Height => "height_offset_m",
        }
    }
}

/// A bias feedback with the registration's collector beside it: every call
/// goes to the wrapped feedback unchanged; observations also go to the
/// collector, with the correction the wrapped feedback has in force.
pub struct WithRegistration<F: BiasFeedback> {
    pub inner: F,
    pub collector: Collector,
}

impl<F: BiasFeedback> WithRegistration<F> {
    pub fn new(inner: F, collector: Collector) -> Self {
        WithRegistration { inner, collector }
    }
}

impl<F: BiasFeedback> BiasFeedback for WithRegistration<F> {
    fn correction(&self, sensor: SensorIdx) -> PlotCorrection {
        self.inner.correction(sensor)
    }
    fn observe(&mut self, obs: &Observation) {
        let corr = self.inner.correction(obs.sensor);
        self.collector.observe(obs, &corr);
        self.inner.observe(obs);
    }
    fn track_ended(&mut self, track_id: u64) {
        self.collector.track_ended(track_id);
        self.inner.track_ended(track_id);
    }
    fn tick(&mut self, time_ns: i64) {
        self.inner.tick(time_ns);
    }
    fn track_correction(&self, track_id: u64, sensor: SensorIdx) -> Option<[f64; 2]> {
        self.inner.track_correction(track_id, sensor)
    }
}

/// The gauge groups of a bias.json's groups (ids resolved against `ids`).
pub fn gauge_groups(groups: &[crate::bias::GroupOut], ids: &[String]) -> Vec<GaugeGroup> {
    groups
        .iter()
        .map(|g| GaugeGroup {
            id: g.id.clone(),
            sensors: g
                .sensors
                .iter()
                .filter_map(|s| ids.iter().position(|i| i == s).map(|p| p as SensorIdx))
                .collect(),
            loosely_coupled: g.loosely_coupled,
        })
        .collect()
}
