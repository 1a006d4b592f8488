//! Construction helpers for the tracker's unit tests: radars near
//! (50 N, 10 E), noise-free plots of a plane position made through the
//! tracker's own geometry, and a bench that runs maintenance once a second
//! of plot time as the replay does.

use super::*;
use crate::model::{plot_id_of, PlotCorrection, SensorKind};
use crate::track::sink::MemorySink;
pub(super) use crate::track::{GateConfig, LifecycleConfig};

/// A whole second, so that plot times at `k + 0.5` s never meet a tick.
pub(super) const T0_NS: i64 = 1_700_000_000_000_000_000;
const SECOND_NS: i64 = 1_000_000_000;

/// The Mode S address, Mode 3/A code and Mode C height `Bench::plot` gives.
pub(super) const MODE_S: u32 = 0x3C_0001;
pub(super) const MODE_3A: u16 = 0o1234;
pub(super) const ALT_M: f64 = 9000.0;

/// An MSSR with 50 m / 0.08 deg noise.
pub(super) fn sensor(id: &str, lat_deg: f64, lon_deg: f64, scan_period_s: f64) -> Sensor {
    Sensor {
        id: id.into(),
        name: None,
        lat_deg,
        lon_deg,
        alt_m: 100.0,
        kind: SensorKind::Mssr,
        sigma_range_m: 50.0,
        sigma_azimuth_deg: 0.08,
        scan_period_s,
        max_range_m: Some(250_000.0),
        dimension: 2,
        time_reference: false,
    }
}

/// One radar with a 4 s scan at the plane's origin.
pub(super) fn one_sensor() -> Vec<Sensor> {
    vec![sensor("R1", 50.0, 10.0, 4.0)]
}

/// Two radars about 90 km apart, 4 s and 6 s scans.
pub(super) fn two_sensors() -> Vec<Sensor> {
    vec![sensor("R1", 50.3, 9.6, 4.0), sensor("R2", 49.7, 10.4, 6.0)]
}

/// A straight, level flight in the system plane.
#[derive(Debug, Clone, Copy)]
pub(super) struct Flight {
    pub p0: Vector2<f64>,
    pub v: Vector2<f64>,
}

impl Flight {
    /// 220 m/s north-east from (30 km, 40 km): about 50 km from the origin.
    pub(super) fn cruise() -> Self {
        Flight {
            p0: Vector2::new(30_000.0, 40_000.0),
            v: Vector2::new(155.0, 155.0),
        }
    }

    pub(super) fn at(&self, t_s: f64) -> Vector2<f64> {
        self.p0 + self.v * t_s
    }
}

/// A bias feedback that records what the tracker tells it.
#[derive(Debug, Default)]
pub(super) struct Recorder {
    pub observations: Vec<Observation>,
    /// (track id, time of the maintenance that ended it).
    pub ended: Vec<(u64, i64)>,
    now_ns: i64,
    /// Track-specific correction returned for every track and sensor.
    pub track_correction: Option<[f64; 2]>,
}

impl BiasFeedback for Recorder {
    fn correction(&self, _sensor: SensorIdx) -> PlotCorrection {
        PlotCorrection::NONE
    }
    fn observe(&mut self, obs: &Observation) {
        self.observations.push(*obs);
    }
    fn track_ended(&mut self, track_id: u64) {
        self.ended.push((track_id, self.now_ns));
    }
    fn tick(&mut self, time_ns: i64) {
        self.now_ns = time_ns;
    }
    fn track_correction(&self, _track_id: u64, _sensor: SensorIdx) -> Option<[f64; 2]> {
        self.track_correction
    }
}

/// A tracker with its sink and feedback, driven batch by batch.
pub(super) struct Bench {
    pub tracker: Tracker,
    pub sink: MemorySink,
    pub fb: Recorder,
    sensors: Vec<Sensor>,
    next_tick_ns: Option<i64>,
}

impl Bench {
    pub(super) fn new(sensors: Vec<Sensor>, cfg: TrackerConfig) -> Self {
        cfg.validate().expect("test config is valid");
        Bench {
            tracker: Tracker::new(&sensors, &cfg),
            sink: MemorySink::default(),
            fb: Recorder::default(),
            sensors,
            next_tick_ns: None,
        }
    }

    /// A noise-free plot of `sensor` at `t_s` after `T0_NS` of a target at
    /// plane position `xy` and `ALT_M`, with `MODE_S`, `MODE_3A` and the
    /// height as Mode C.
    pub(super) fn plot(&self, sensor: SensorIdx, t_s: f64, xy: Vector2<f64>) -> CorrectedPlot {
        let info = &self.tracker.geo.sensors[sensor as usize];
        let (polar, _) = info.geom.polar_from_plane(&xy, ALT_M);
        let s = &self.sensors[sensor as usize];
        let mut cp = CorrectedPlot {
            plot: Plot {
                plot_id: 0,
                sensor,
                time_ns: T0_NS + (t_s * 1e9).round() as i64,
                range_m: 0.0,
                azimuth_deg: 0.0,
                height_m: Some(ALT_M),
                elevation_deg: None,
                mode3a: Some(MODE_3A),
                mode_s: Some(MODE_S),
            },
            time_ns: 0,
            range_m: 0.0,
            azimuth_rad: 0.0,
            sigma_range_m: s.sigma_range_m,
            sigma_azimuth_rad: s.sigma_azimuth_deg.to_radians(),
            correction_sigma: None,
        };
        cp.time_ns = cp.plot.time_ns;
        self.moved(cp, polar.range_m, polar.azimuth_rad)
    }

    /// `cp` at another range and azimuth (reported = corrected), with the
    /// plot id that content has.
    pub(super) fn moved(
        &self,
        mut cp: CorrectedPlot,
        range_m: f64,
        azimuth_rad: f64,
    ) -> CorrectedPlot {
        let az = azimuth_rad.rem_euclid(std::f64::consts::TAU);
        cp.range_m = range_m;
        cp.azimuth_rad = az;
        cp.plot.range_m = range_m;
        cp.plot.azimuth_deg = az.to_degrees();
        cp.plot.plot_id = plot_id_of(
            &self.sensors[cp.plot.sensor as usize].id,
            cp.time_ns,
            range_m,
            cp.plot.azimuth_deg,
        ) ^ u64::from(cp.plot.mode_s.unwrap_or(0));
        cp
    }

    /// The plot `probe` would be if it lay exactly at track `id`'s
    /// prediction, then `d_range_m` and `d_azimuth_rad` off it: its
    /// innovation is exactly (`d_range_m`, `d_azimuth_rad`).
    pub(super) fn off_prediction(
        &self,
        id: u64,
        probe: &CorrectedPlot,
        d_range_m: f64,
        d_azimuth_rad: f64,
    ) -> CorrectedPlot {
        let ev = self.tracker.evaluate(&self.tracker.tracks[&id], probe);
        self.moved(
            *probe,
            ev.predicted_range_m + d_range_m,
            ev.predicted_azimuth_rad + d_azimuth_rad,
        )
    }

    /// The gate distance of `cp` to track `id`.
    pub(super) fn d2(&self, id: u64, cp: &CorrectedPlot) -> f64 {
        self.tracker.evaluate(&self.tracker.tracks[&id], cp).d2
    }

    /// Maintenance (and the feedback's tick) at every whole second of plot
    /// time up to `t_ns`, the replay's schedule.
    pub(super) fn tick_until(&mut self, t_ns: i64) {
        let mut next = *self
            .next_tick_ns
            .get_or_insert(t_ns.div_euclid(SECOND_NS) * SECOND_NS + SECOND_NS);
        while next <= t_ns {
            self.fb.now_ns = next;
            let mut out = Outputs {
                sink: &mut self.sink,
                feedback: &mut self.fb,
            };
            self.tracker.maintain(next, &mut out).expect("memory sink");
            self.fb.tick(next);
            next += SECOND_NS;
        }
        self.next_tick_ns = Some(next);
    }

    /// `tick_until` `t_s` after `T0_NS`.
    pub(super) fn tick_until_s(&mut self, t_s: f64) {
        self.tick_until(T0_NS + (t_s * 1e9).round() as i64);
    }

    /// One batch, after the ticks due before its first plot.
    pub(super) fn feed(&mut self, batch: &[CorrectedPlot]) {
        self.tick_until(batch[0].time_ns);
        let mut out = Outputs {
            sink: &mut self.sink,
            feedback: &mut self.fb,
        };
        self.tracker
            .process_batch(batch, &mut out)
            .expect("memory sink");
    }

    /// Plots of `flight` by `sensor` at each of `times_s`, one batch each.
    pub(super) fn fly(&mut self, sensor: SensorIdx, flight: &Flight, times_s: &[f64]) {
        for &t in times_s {
            let cp = self.plot(sensor, t, flight.at(t));
            self.feed(&[cp]);
        }
    }

    /// The association row written for `plot_id`, if any.
    pub(super) fn row(&self, plot_id: u64) -> Option<&AssociationRow> {
        self.sink.associations.iter().find(|a| a.plot_id == plot_id)
    }

    pub(super) fn track(&self, id: u64) -> &Track {
        &self.tracker.tracks[&id]
    }

    pub(super) fn is_live(&self, id: u64) -> bool {
        self.tracker.tracks.contains_key(&id)
    }
}

/// `cp` without codes or Mode C: a primary plot.
pub(super) fn primary(mut cp: CorrectedPlot) -> CorrectedPlot {
    cp.plot.mode_s = None;
    cp.plot.mode3a = None;
    cp.plot.height_m = None;
    cp
}

/// Scan times `t0_s`, `t0_s + scan_s`, ... (`n` of them).
pub(super) fn scans(t0_s: f64, scan_s: f64, n: usize) -> Vec<f64> {
    (0..n).map(|k| t0_s + k as f64 * scan_s).collect()
}

/// One radar and track 1, confirmed on `Flight::cruise` plots at 0.5 s,
/// 4.5 s, ... 20.5 s; its next plot is due at 24.5 s.
pub(super) fn established(cfg: TrackerConfig) -> (Bench, Flight) {
    established_with(cfg, Maintenance::Scheduled)
}

/// `established` with the given maintenance schedule.
pub(super) fn established_with(cfg: TrackerConfig, maintenance: Maintenance) -> (Bench, Flight) {
    let mut b = Bench::new(one_sensor(), cfg);
    b.tracker = b.tracker.with_maintenance(maintenance);
    let f = Flight::cruise();
    b.fly(0, &f, &scans(0.5, 4.0, 6));
    assert!(b.track(1).confirmed, "track 1 confirmed on 6 plots");
    assert_eq!(b.tracker.live_tracks(), 1);
    (b, f)
}
