//! The replay driver: reads plots in stored (reported-time) order, applies
//! the bias control's corrections, re-sorts by corrected time within a
//! read-ahead window, cuts the stream into per-sensor batches, and drives
//! the tracker, the bias-control ticks and the sink. Must not know how the
//! store or the output files are laid out.

use super::config::TrackerConfig;
use super::readahead::ReadAhead;
use super::sink::ReplaySink;
use super::tracker::{CorrectedPlot, Counts, Maintenance, Outputs, Tracker};
use super::TrackError;
use crate::model::{BiasFeedback, Plot, Sensor};

/// What a replay did.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplaySummary {
    pub counts: Counts,
    /// First and last corrected plot time (ns), if any plot was replayed.
    pub time_range_ns: Option<(i64, i64)>,
    /// Plots whose corrected time fell before a plot already fed to the
    /// tracker (a time correction larger than the read-ahead): tracked at
    /// their own time without predicting backwards.
    pub out_of_order: u64,
    /// Number of sensor batches associated.
    pub batches: u64,
}

impl ReplaySummary {
    pub fn associated_fraction(&self) -> f64 {
        if self.counts.plots == 0 {
            0.0
        } else {
            self.counts.associated_plots as f64 / self.counts.plots as f64
        }
    }
}

struct Driver<'a, 'b> {
    tracker: Tracker,
    out: Outputs<'b>,
    batch: Vec<CorrectedPlot>,
    next_tick_ns: Option<i64>,
    last_fed_ns: Option<i64>,
    summary: ReplaySummary,
    _cfg: &'a TrackerConfig,
}

const SECOND_NS: i64 = 1_000_000_000;
/// Ticks run through a gap in the plots before the clock jumps.
const MAX_TICKS_IN_GAP: u32 = 600;

impl Driver<'_, '_> {
    /// Ticks (maintenance + bias control) at every whole second of plot
    /// time up to `t`; a gap of more than `MAX_TICKS_IN_GAP` seconds without
    /// plots is skipped after that many ticks.
    fn ticks_until(&mut self, t: i64) -> Result<(), TrackError> {
        let first = t.div_euclid(SECOND_NS) * SECOND_NS;
        let mut next = *self.next_tick_ns.get_or_insert(first + SECOND_NS);
        let mut n = 0;
        while next <= t {
            self.tracker.maintain(next, &mut self.out)?;
            self.out.feedback.tick(next);
            n += 1;
            next = if n >= MAX_TICKS_IN_GAP && t - next > SECOND_NS {
                t.div_euclid(SECOND_NS) * SECOND_NS
            } else {
                next + SECOND_NS
            };
        }
        self.next_tick_ns = Some(next);
        Ok(())
    }

    fn flush_batch(&mut self) -> Result<(), TrackError> {
        if self.batch.is_empty() {
            return Ok(());
        }
        let batch = std::mem::take(&mut self.batch);
        self.ticks_until(batch[0].time_ns)?;
        self.tracker.process_batch(&batch, &mut self.out)?;
        self.summary.batches += 1;
        self.batch = batch;
        self.batch.clear();
        Ok(())
    }

    fn feed(&mut self, mut cp: CorrectedPlot) -> Result<(), TrackError> {
        if let Some(last) = self.last_fed_ns {
            if cp.time_ns < last {
                self.summary.out_of_order += 1;
                // The tracker's clock does not run backwards.
                cp.time_ns = last;
            }
        }
        self.last_fed_ns = Some(cp.time_ns);
        let tr = &mut self.summary.time_range_ns;
        *tr = Some(match *tr {
            None => (cp.time_ns, cp.time_ns),
            Some((a, b)) => (a.min(cp.time_ns), b.max(cp.time_ns)),
        });
        if let Some(first) = self.batch.first() {
            let window = self.tracker.geo.sensors[first.plot.sensor as usize].batch_window_ns;
            if first.plot.sensor != cp.plot.sensor || cp.time_ns - first.time_ns > window {
                self.flush_batch()?;
            }
        }
        self.batch.push(cp);
        Ok(())
    }
}

/// Replays `plots` (stored order: reported time, sensor, plot id) through
/// the tracker. Each plot is corrected with the bias control's current
/// correction for its sensor when it is read; plots are fed in corrected
/// time order (ties: sensor, plot id) through a read-ahead window of the
/// largest |time correction| seen plus `read_ahead_s`. Rows go to `sink`
/// (finished at the end); deviations, track ends and ticks to `feedback`.
pub fn replay<E>(
    plots: impl Iterator<Item = Result<Plot, E>>,
    sensors: &[Sensor],
    config: &TrackerConfig,
    feedback: &mut dyn BiasFeedback,
    sink: &mut dyn ReplaySink,
) -> Result<ReplaySummary, TrackError>
where
    E: std::error::Error + Send + Sync + 'static,
{
    replay_maintained(
        plots,
        sensors,
        config,
        Maintenance::Scheduled,
        feedback,
        sink,
    )
}

/// `replay` with the exhaustive maintenance (every track checked for
/// deletion at every tick, the spatial index rebuilt every second): the
/// same rows at a higher cost, the reference that verifies the scheduled
/// maintenance.
pub fn replay_exhaustive<E>(
    plots: impl Iterator<Item = Result<Plot, E>>,
    sensors: &[Sensor],
    config: &TrackerConfig,
    feedback: &mut dyn BiasFeedback,
    sink: &mut dyn ReplaySink,
) -> Result<ReplaySummary, TrackError>
where
    E: std::error::Error + Send + Sync + 'static,
{
    replay_maintained(
        plots,
        sensors,
        config,
        Maintenance::Exhaustive,
        feedback,
        sink,
    )
}

fn replay_maintained<E>(
    plots: impl Iterator<Item = Result<Plot, E>>,
    sensors: &[Sensor],
    config: &TrackerConfig,
    maintenance: Maintenance,
    feedback: &mut dyn BiasFeedback,
    sink: &mut dyn ReplaySink,
) -> Result<ReplaySummary, TrackError>
where
    E: std::error::Error + Send + Sync + 'static,
{
    config.validate()?;
    for s in sensors {
        s.validate().map_err(|e| TrackError::Sensor {
            id: s.id.clone(),
            reason: e.to_string(),
        })?;
    }
    let mut d = Driver {
        tracker: Tracker::new(sensors, config).with_maintenance(maintenance),
        out: Outputs { sink, feedback },
        batch: Vec::new(),
        next_tick_ns: None,
        last_fed_ns: None,
        summary: ReplaySummary {
            counts: Counts::default(),
            time_range_ns: None,
            out_of_order: 0,
            batches: 0,
        },
        _cfg: config,
    };
    let margin_ns = (config.stream.read_ahead_s * 1e9) as i64;
    let mut max_corr_ns: i64 = 0;
    let mut pending = ReadAhead::new();
    for (arrival, item) in plots.enumerate() {
        let p = item.map_err(|e| TrackError::Input(Box::new(e)))?;
        if p.sensor as usize >= sensors.len() {
            return Err(TrackError::UnknownSensor {
                plot_id: p.plot_id,
                sensor: p.sensor,
                sensors: sensors.len(),
            });
        }
        let s = &sensors[p.sensor as usize];
        let c = d.out.feedback.correction(p.sensor);
        let infl = if c.noise_inflation.is_finite() && c.noise_inflation >= 1.0 {
            c.noise_inflation
        } else {
            1.0
        };
        // A plot closer to the site than the range correction (an aircraft
        // overflying the radar, or an estimate still far off) would get a
        // negative range: it keeps its reported range, which is the better
        // position for it, instead of stopping the replay.
        let corrected = c.range(p.range_m);
        let range_m = if corrected.is_finite() && corrected > 0.0 {
            corrected
        } else {
            p.range_m
        };
        if !(range_m.is_finite() && range_m > 0.0) {
            return Err(TrackError::Correction {
                plot_id: p.plot_id,
                reason: format!(
                    "sensor {}: reported range {} m is not positive",
                    s.id, p.range_m
                ),
            });
        }
        max_corr_ns = max_corr_ns.max(c.time_offset_ns.saturating_abs());
        let cp = CorrectedPlot {
            plot: p,
            time_ns: c.time(p.time_ns),
            range_m,
            azimuth_rad: c.azimuth(p.azimuth_deg.to_radians()),
            sigma_range_m: s.sigma_range_m * infl,
            sigma_azimuth_rad: s.sigma_azimuth_deg.to_radians() * infl,
            correction_sigma: c.sigma,
        };
        pending.push(cp, arrival as u64);
        // Anything not yet read has a corrected time of at least this.
        let safe = p
            .time_ns
            .saturating_sub(max_corr_ns.saturating_add(margin_ns));
        while let Some(cp) = pending.pop_before(safe) {
            d.feed(cp)?;
        }
    }
    while let Some(cp) = pending.pop() {
        d.feed(cp)?;
    }
    d.flush_batch()?;
    d.tracker.finish(&mut d.out)?;
    d.out.sink.finish()?;
    d.summary.counts = d.tracker.counts.clone();
    Ok(d.summary)
}
