//! Cuts the replay's associations into track segments and sums their
//! reduced normal equations per time bin (on a thread of its own). Memory holds only the open
//! segments of live tracks and one `P x P` system per bin (P = 5 per
//! sensor), independent of the number of plots. Must not know the
//! measurement model (`segment`) or how the sums are solved (`solve`).

use std::collections::{BTreeMap, HashMap};
use std::sync::mpsc::{self, SyncSender};
use std::thread::{self, JoinHandle};

use super::config::RegistrationConfig;
use super::segment::{reduce, Dropped, SegPlot, SensorModel};
use super::NPAR;
use crate::geo::{SensorGeometry, SystemPlane};
use crate::model::{Observation, PlotCorrection, Sensor, SensorIdx};

/// The sums of one time bin.
#[derive(Debug, Clone)]
pub struct Bin {
    /// Row-major `P x P`.
    pub n: Vec<f64>,
    pub g: Vec<f64>,
    pub c: f64,
    pub dof: f64,
    pub segments: u64,
    /// Plots used per sensor.
    pub plots: Vec<u64>,
}

impl Bin {
    fn new(p: usize, sensors: usize) -> Self {
        Bin {
            n: vec![0.0; p * p],
            g: vec![0.0; p],
            c: 0.0,
            dof: 0.0,
            segments: 0,
            plots: vec![0; sensors],
        }
    }
}

/// Counts of what happened to the segments.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SegmentCounts {
    pub used: u64,
    pub single_sensor: u64,
    pub misfit: u64,
    pub degenerate: u64,
    /// Plots given zero weight inside used segments.
    pub rejected_plots: u64,
    /// Plots the tracker flagged as manoeuvring (left out).
    pub maneuvering_plots: u64,
    /// Plots above `max_elevation_deg` (left out).
    pub high_elevation_plots: u64,
    /// Plots of tracks holding a group of aircraft (left out).
    pub group_plots: u64,
}

/// Everything collected, handed to the solver.
#[derive(Debug, Clone)]
pub struct Collected {
    pub sensors: usize,
    pub bin_ns: i64,
    /// Bin index (time / bin_ns) -> sums, ascending.
    pub bins: BTreeMap<i64, Bin>,
    /// Side of the square plane cells the height-error sensitivities are
    /// summed in (m).
    pub cell_m: f64,
    /// Cell (column, row) -> summed sensitivity of the score to a Mode C
    /// height error there (`P`), ascending.
    pub height_cells: BTreeMap<(i64, i64), Vec<f64>>,
    pub counts: SegmentCounts,
}

/// Reduces closed segments and sums them into the time bins.
struct Reducer {
    cfg: RegistrationConfig,
    models: Vec<SensorModel>,
    bins: BTreeMap<i64, Bin>,
    bin_ns: i64,
    cell_m: f64,
    height_cells: BTreeMap<(i64, i64), Vec<f64>>,
    counts: SegmentCounts,
}

impl Reducer {
    fn add(&mut self, seg: &[SegPlot]) {
        match reduce(seg, &self.models, &self.cfg) {
            Ok(red) => {
                self.counts.used += 1;
                self.counts.rejected_plots += red.rejected;
                let s = self.models.len();
                let p = NPAR * s;
                let bin = self
                    .bins
                    .entry(red.time_ns.div_euclid(self.bin_ns))
                    .or_insert_with(|| Bin::new(p, s));
                let m = red.sensors.len();
                let nb = NPAR * m;
                let gidx: Vec<usize> = red
                    .sensors
                    .iter()
                    .flat_map(|&si| (0..NPAR).map(move |k| NPAR * si as usize + k))
                    .collect();
                for i in 0..nb {
                    bin.g[gidx[i]] += red.g[i];
                    let row = gidx[i] * p;
                    for j in 0..nb {
                        bin.n[row + gidx[j]] += red.n[i * nb + j];
                    }
                }
                bin.c += red.c;
                bin.dof += red.dof;
                if red.q.iter().any(|&v| v != 0.0) {
                    let key = (
                        (red.xy[0] / self.cell_m).floor() as i64,
                        (red.xy[1] / self.cell_m).floor() as i64,
                    );
                    let cell = self.height_cells.entry(key).or_insert_with(|| vec![0.0; p]);
                    for i in 0..nb {
                        cell[gidx[i]] += red.q[i];
                    }
                }
                bin.segments += 1;
                for (k, &si) in red.sensors.iter().enumerate() {
                    bin.plots[si as usize] += red.used[k];
                }
            }
            Err(Dropped::SingleSensor) => self.counts.single_sensor += 1,
            Err(Dropped::Misfit) => self.counts.misfit += 1,
            Err(Dropped::Degenerate) => self.counts.degenerate += 1,
        }
    }
}

/// Closed segments per message to the reducing thread: the channel then
/// costs nothing per segment.
const SEGMENTS_PER_MESSAGE: usize = 64;

/// The segment collector; fed through [`super::WithRegistration`]. Closed
/// segments are reduced on a thread of its own, in the order they close
/// (one consumer: the sums are the same as reduced inline), so that the
/// bias control's thread, which the replay waits for at every tick, only
/// collects.
pub struct Collector {
    cfg: RegistrationConfig,
    open: HashMap<u64, Vec<SegPlot>>,
    maneuvering_plots: u64,
    high_elevation_plots: u64,
    group_plots: u64,
    /// Site heights (m), for the elevation limit.
    site_alt_m: Vec<f64>,
    /// Sine of `max_elevation_deg`.
    sin_max_elevation: f64,
    batch: Vec<Vec<SegPlot>>,
    tx: Option<SyncSender<Vec<Vec<SegPlot>>>>,
    handle: Option<JoinHandle<Reducer>>,
}

impl Collector {
    /// Any system plane serves the model; the tracker's (centred on the
    /// sites) keeps the projection's scale error smallest.
    pub fn new(sensors: &[Sensor], cfg: RegistrationConfig) -> Self {
        let sin_max_elevation = cfg.max_elevation_deg.to_radians().sin();
        let (lat, lon) = crate::track::tracker::plane_centre(sensors);
        let plane = SystemPlane::new(lat, lon);
        let models = sensors
            .iter()
            .map(|s| SensorModel {
                geom: SensorGeometry::of_sensor(s, &plane),
                sigma_range_m: s.sigma_range_m,
                sigma_azimuth_rad: s.sigma_azimuth_deg.to_radians(),
                site_alt_m: s.alt_m,
            })
            .collect();
        let bin_ns = (cfg.bin_s * 1e9).round().max(1.0) as i64;
        let mut reducer = Reducer {
            cfg: cfg.clone(),
            models,
            bins: BTreeMap::new(),
            bin_ns,
            cell_m: cfg.height_field_cell_km * 1e3,
            height_cells: BTreeMap::new(),
            counts: SegmentCounts::default(),
        };
        // Bounded: the collector can run a few messages ahead at most.
        let (tx, rx) = mpsc::sync_channel::<Vec<Vec<SegPlot>>>(16);
        let handle = thread::Builder::new()
            .name("registration".into())
            .spawn(move || {
                for batch in rx {
                    for seg in &batch {
                        reducer.add(seg);
                    }
                }
                reducer
            })
            .expect("spawning the registration thread");
        Collector {
            cfg,
            open: HashMap::new(),
            maneuvering_plots: 0,
            high_elevation_plots: 0,
            group_plots: 0,
            site_alt_m: sensors.iter().map(|s| s.alt_m).collect(),
            sin_max_elevation,
            batch: Vec::with_capacity(SEGMENTS_PER_MESSAGE),
            tx: Some(tx),
            handle: Some(handle),
        }
    }

    /// One associated plot with the correction that was in force for it.
    pub fn observe(&mut self, o: &Observation, corr: &PlotCorrection) {
        if !self.cfg.enabled || !o.confirmed {
            return;
        }
        if o.maneuvering {
            self.maneuvering_plots += 1;
            self.close(o.track_id);
            return;
        }
        if o.group {
            // Its plots alternate between members: no segment of one
            // aircraft's motion.
            self.group_plots += 1;
            self.close(o.track_id);
            return;
        }
        let r = &o.reported;
        if !(r.range_m.is_finite() && r.range_m > 0.0 && r.azimuth_rad.is_finite()) {
            return;
        }
        let height = r.mode_c_m.unwrap_or(r.alt_m) - self.site_alt_m[o.sensor as usize];
        if height > self.sin_max_elevation * r.range_m {
            self.high_elevation_plots += 1;
            return;
        }
        let plot = SegPlot {
            sensor: o.sensor,
            time_ns: r.time_ns,
            range_m: r.range_m,
            azimuth_rad: r.azimuth_rad,
            mode_c_m: r.mode_c_m,
            alt_m: r.alt_m,
            alt_measured: r.alt_measured,
            corr: [
                corr.range_offset_m,
                corr.range_gain_ppm,
                corr.azimuth_bias_rad,
                corr.time_offset_ns as f64 * 1e-9,
            ],
        };
        let max_span = (self.cfg.segment_max_s * 1e9) as i64;
        let max_gap = (self.cfg.segment_max_gap_s * 1e9) as i64;
        let cut = match self.open.get(&o.track_id) {
            Some(seg) if !seg.is_empty() => {
                let first = seg[0].time_ns;
                let last = seg[seg.len() - 1].time_ns;
                r.time_ns - first > max_span || r.time_ns - last > max_gap
            }
            _ => false,
        };
        if cut {
            self.close(o.track_id);
        }
        self.open.entry(o.track_id).or_default().push(plot);
    }

    /// The track is gone: its open segment is complete.
    pub fn track_ended(&mut self, track_id: u64) {
        self.close(track_id);
    }

    fn close(&mut self, track_id: u64) {
        let Some(seg) = self.open.remove(&track_id) else {
            return;
        };
        if seg.is_empty() {
            return;
        }
        self.batch.push(seg);
        if self.batch.len() >= SEGMENTS_PER_MESSAGE {
            self.send();
        }
    }

    fn send(&mut self) {
        let batch = std::mem::replace(&mut self.batch, Vec::with_capacity(SEGMENTS_PER_MESSAGE));
        if let Some(tx) = &self.tx {
            // A send fails only when the thread has died; `finish` then
            // reports its panic.
            let _ = tx.send(batch);
        }
    }

    /// Closes every open segment (in track-id order), waits for the
    /// reducing thread and hands the sums over. A panic on that thread is
    /// resumed here.
    pub fn finish(mut self) -> Collected {
        let mut ids: Vec<u64> = self.open.keys().copied().collect();
        ids.sort_unstable();
        for id in ids {
            self.close(id);
        }
        self.send();
        self.tx = None;
        let reducer = match self.handle.take().expect("finished once").join() {
            Ok(r) => r,
            Err(e) => std::panic::resume_unwind(e),
        };
        let mut counts = reducer.counts;
        counts.maneuvering_plots = self.maneuvering_plots;
        counts.high_elevation_plots = self.high_elevation_plots;
        counts.group_plots = self.group_plots;
        Collected {
            sensors: reducer.models.len(),
            bin_ns: reducer.bin_ns,
            bins: reducer.bins,
            cell_m: reducer.cell_m,
            height_cells: reducer.height_cells,
            counts,
        }
    }
}

/// Index of a sensor's parameter in the `P` vector.
pub(super) fn index(sensor: SensorIdx, param: usize) -> usize {
    NPAR * sensor as usize + param
}
