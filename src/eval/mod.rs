//! Truth metrics: compares the replay's track updates with the simulator's
//! ground truth (position and velocity RMSE, GOSPA, completeness, false
//! tracks, continuity, maneuver detection latency) and, given the
//! simulated sensors (`coverage`), which sensors covered each target and
//! the plot noise of the best of them, per target on request, and the
//! group sizes and formation splits (`groups`). Reads only the two Parquet
//! files through `load` and the truth's sensor list and splits; never
//! touches the tracker or the store.

pub mod assign;
pub mod coverage;
pub mod crlb;
pub mod groups;
pub mod load;

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use crate::geo::{ecef_from_geodetic, Geodetic, SystemPlane};
use load::{TrackSample, TruthSample};

#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error("{file}: {reason}")]
    Input { file: String, reason: String },
    #[error(transparent)]
    File(#[from] crate::run_folder::FileError),
}

/// Evaluation constants, all with documented defaults.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default)]
pub struct EvalConfig {
    /// Spacing of the evaluation epochs (s). Default 5.
    pub epoch_s: f64,
    /// GOSPA cut-off c and assignment gate (m). Default 2000.
    pub cutoff_m: f64,
    /// A confirmed track counts as alive at an epoch when its last update is
    /// at most this old (s). Default 30 (about two scans of a slow radar).
    pub max_age_s: f64,
    /// Mode probability above which a track is said to detect a maneuver.
    /// Default 0.5.
    pub maneuver_threshold: f64,
    /// A target is "held by one track" when one track covers at least this
    /// fraction of its epochs after the first assignment. Default 0.9.
    pub held_fraction: f64,
    /// System plane centre of the run (to compare velocities); without it
    /// the velocity RMSE is not computed.
    pub plane_centre_deg: Option<(f64, f64)>,
    /// The simulated sensors (from `truth.json`); without them the coverage
    /// figures (multi-sensor continuity, plot noise bound) are not computed.
    #[serde(skip)]
    pub sensors: Vec<coverage::CoverageSensor>,
    /// A sensor "sees" a target when it covers it on at least this many
    /// epochs. Default 3 (15 s at the default spacing: two scans or more).
    pub seen_epochs: usize,
    /// Report the per-target breakdown. Default false.
    pub per_target: bool,
    /// A target without a track of its own counts as held by the nearest
    /// track within this distance (m), for the group sizes: about the
    /// extent of a track's gate at 100 km (noise, bias margin, 3.7 sigma).
    /// Default 1000.
    pub group_radius_m: f64,
    /// The simulated formations' splits (from `truth.json`); without them
    /// no split latency is computed.
    #[serde(skip)]
    pub formation_splits: Vec<groups::FormationSplit>,
}

impl Default for EvalConfig {
    fn default() -> Self {
        EvalConfig {
            epoch_s: 5.0,
            cutoff_m: 2000.0,
            max_age_s: 30.0,
            maneuver_threshold: 0.5,
            held_fraction: 0.9,
            plane_centre_deg: None,
            sensors: Vec::new(),
            seen_epochs: 3,
            per_target: false,
            group_radius_m: 1000.0,
            formation_splits: Vec::new(),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Gospa {
    pub c_m: f64,
    pub p: f64,
    /// Mean over epochs of the per-epoch GOSPA distance (m).
    pub mean_m: f64,
    /// Mean localisation part, missed and false counts per epoch.
    pub mean_localisation_m: f64,
    pub mean_missed: f64,
    pub mean_false: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Continuity {
    pub targets: usize,
    pub targets_tracked: usize,
    pub held_by_one_track: usize,
    pub held_by_one_fraction: f64,
    pub breaks: usize,
    pub id_swaps: usize,
    /// Targets seen by two or more sensors (needs the sensors), and how many
    /// of them one track held.
    pub multi_sensor_targets: Option<usize>,
    pub multi_sensor_held_by_one_track: Option<usize>,
    pub multi_sensor_held_fraction: Option<f64>,
}

/// One target's figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TargetBreakdown {
    pub target_id: u32,
    pub epochs: usize,
    pub assigned_epochs: usize,
    /// Sensors that covered it on at least `seen_epochs` epochs, with the
    /// epoch counts.
    pub sensors: BTreeMap<String, usize>,
    /// Track id -> epochs it was assigned to the target.
    pub tracks: BTreeMap<u64, usize>,
    pub held_by_one_track: bool,
    pub position_rmse_m: Option<f64>,
    /// RMS over the same updates of the best covering sensor's plot noise.
    pub plot_noise_rms_m: Option<f64>,
}

/// Time from a target's first epoch in coverage to its first epoch held by
/// a confirmed track (epoch resolution), over the targets that had both.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Initiation {
    /// Targets that entered some sensor's coverage.
    pub covered_targets: usize,
    /// Of them, those a confirmed track held at some epoch.
    pub confirmed_targets: usize,
    pub median_time_to_confirm_s: Option<f64>,
    pub p90_time_to_confirm_s: Option<f64>,
}

/// The initiation figures from the first covered and first held epochs.
fn initiation(acc: &Accumulators) -> Initiation {
    let mut delays: Vec<f64> = acc
        .first_covered
        .iter()
        .filter_map(|(id, &t0)| {
            let t1 = acc.assigned_at.get(id)?.first()?.0;
            Some(((t1 - t0) as f64 * 1e-9).max(0.0))
        })
        .collect();
    delays.sort_by(f64::total_cmp);
    let quantile = |q: f64| groups::quantile(&delays, q);
    Initiation {
        covered_targets: acc.first_covered.len(),
        confirmed_targets: delays.len(),
        median_time_to_confirm_s: quantile(0.5),
        p90_time_to_confirm_s: quantile(0.9),
    }
}

/// Track heights of one source against the truth.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HeightErrors {
    pub updates: usize,
    /// RMS of track height minus true height (m).
    pub rmse_m: f64,
    /// Mean of track minus true height (m): a Mode C height carries the
    /// pressure field's offset.
    pub mean_error_m: f64,
    /// RMS of the error over the track's own height sigma: about 1 when
    /// the sigma is honest.
    pub normalised_rms: f64,
}

/// Normalised estimation error squared of the track positions: e' P^-1 e
/// of the 2-D position error against the track's own covariance. Its mean
/// is 2 for a filter whose covariance matches its errors; above 2 the
/// covariance is too small (the gates then need margins the error model
/// does not explain).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct NeesBin {
    pub updates: usize,
    pub mean: Option<f64>,
    /// Share of updates beyond the 99 % point of chi-square(2), 9.21 (0.01
    /// when consistent).
    pub beyond_99: Option<f64>,
}

/// Position NEES of the assigned updates, by the target's motion then.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Consistency {
    pub straight: NeesBin,
    pub turning: NeesBin,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Maneuvers {
    pub onsets: usize,
    pub detected: usize,
    pub mean_latency_s: Option<f64>,
    pub median_latency_s: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalReport {
    pub format: String,
    pub epochs: usize,
    pub truth_targets: usize,
    pub confirmed_tracks: usize,
    /// Over every distinct confirmed-track update assigned to a target.
    pub position_rmse_m: Option<f64>,
    /// Over the same updates: RMS of the single-plot horizontal noise of
    /// the best sensor covering the target then (needs the sensors).
    pub plot_noise_rms_m: Option<f64>,
    pub velocity_rmse_mps: Option<f64>,
    pub assigned_updates: usize,
    pub gospa: Gospa,
    /// Assigned target-epochs / target-epochs.
    pub completeness: f64,
    /// Unassigned confirmed track-epochs / confirmed track-epochs.
    pub false_track_fraction: f64,
    /// Confirmed tracks assigned in fewer than half of their epochs.
    pub false_tracks: usize,
    /// `false_tracks` over the confirmed tracks alive on any epoch.
    pub false_confirmed_fraction: f64,
    pub continuity: Continuity,
    pub maneuvers: Maneuvers,
    /// How fast targets get a confirmed track.
    #[serde(default)]
    pub initiation: Initiation,
    /// Track heights against the true height by the height's source
    /// (`mode_c`, `radar_3d`, `geometric`; a source no update had is
    /// absent), over the same updates as the position RMSE.
    #[serde(default)]
    pub height: BTreeMap<String, HeightErrors>,
    /// The geometric heights by the widest separation of the primary
    /// sensors covering the target (`0-100 km`, `100-200 km`, ...; needs
    /// the sensors).
    #[serde(default)]
    pub geometric_height_by_separation: BTreeMap<String, HeightErrors>,
    /// The geometric heights by the fit's own sigma at the update
    /// (`0-150 m`, `150-300 m`, `300-600 m`, `600-1200 m`, `1200 m and
    /// more`): where the geometry of the moment allows a given accuracy,
    /// whether the fit reaches it. Keys sort as text, not by size.
    #[serde(default)]
    pub geometric_height_by_sigma: BTreeMap<String, HeightErrors>,
    /// The geometric heights by the widest angle, at the true target,
    /// between two primary sensors covering it (`opposite` at least
    /// 120 deg, `across` 60-120 deg, `same side` under 60 deg; needs the
    /// sensors): only opposite sensors measure height and along-line
    /// position apart (docs/heights.md).
    #[serde(default)]
    pub geometric_height_by_opposition: BTreeMap<String, HeightErrors>,
    /// Position NEES (needs the sensors, for the system plane).
    #[serde(default)]
    pub consistency: Consistency,
    /// Group sizes against the aircraft each track holds, and split latency.
    #[serde(default)]
    pub groups: groups::GroupFigures,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub per_target: Option<Vec<TargetBreakdown>>,
    /// With the per-target breakdown: the false tracks.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub false_track_list: Option<Vec<FalseTrack>>,
}

/// A confirmed track assigned to a target on fewer than half of its epochs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FalseTrack {
    pub track_id: u64,
    pub epochs: usize,
    pub assigned_epochs: usize,
    pub updates: usize,
    pub first_time_ns: i64,
    pub last_time_ns: i64,
    pub first_lat_deg: f64,
    pub first_lon_deg: f64,
}

/// Assignment cost added per second since a track's last update (m/s).
const AGE_PENALTY_M_PER_S: f64 = 0.5;

fn surface_ecef(lat: f64, lon: f64) -> nalgebra::Vector3<f64> {
    ecef_from_geodetic(&Geodetic {
        lat_deg: lat,
        lon_deg: lon,
        alt_m: 0.0,
    })
}

/// Truth of one target interpolated at `t` (None outside its lifetime).
fn truth_at(samples: &[TruthSample], t: i64) -> Option<TruthSample> {
    let first = samples.first()?;
    let last = samples.last()?;
    if t < first.time_ns || t > last.time_ns {
        return None;
    }
    let k = samples.partition_point(|s| s.time_ns <= t);
    let a = samples[k - 1];
    if a.time_ns == t || k == samples.len() {
        return Some(a);
    }
    let b = samples[k];
    let w = (t - a.time_ns) as f64 / (b.time_ns - a.time_ns) as f64;
    let lerp = |x: f64, y: f64| x + w * (y - x);
    Some(TruthSample {
        time_ns: t,
        lat_deg: lerp(a.lat_deg, b.lat_deg),
        lon_deg: lerp(a.lon_deg, b.lon_deg),
        alt_m: lerp(a.alt_m, b.alt_m),
        vel_east_mps: lerp(a.vel_east_mps, b.vel_east_mps),
        vel_north_mps: lerp(a.vel_north_mps, b.vel_north_mps),
        turning: if w < 0.5 { a.turning } else { b.turning },
        transponder: a.transponder,
    })
}

/// Latest update of a track at or before `t`.
fn track_at(samples: &[TrackSample], t: i64) -> Option<(usize, &TrackSample)> {
    let k = samples.partition_point(|s| s.time_ns <= t);
    (k > 0).then(|| (k - 1, &samples[k - 1]))
}

/// Evaluates the files of a run against the truth.
pub fn evaluate_files(
    tracks: &Path,
    truth: &Path,
    config: &EvalConfig,
) -> Result<EvalReport, EvalError> {
    let truth = load::load_truth(truth)?;
    let tracks = load::load_tracks(tracks)?;
    Ok(evaluate(&truth, &tracks, config))
}

/// The metrics, from truth per target and track updates per track.
pub fn evaluate(
    truth: &BTreeMap<u32, Vec<TruthSample>>,
    tracks: &BTreeMap<u64, Vec<TrackSample>>,
    config: &EvalConfig,
) -> EvalReport {
    let epoch_ns = (config.epoch_s * 1e9).round().max(1.0) as i64;
    let inputs = EpochInputs {
        truth,
        tracks,
        config,
        max_age_ns: (config.max_age_s * 1e9).round() as i64,
        frame: CandidateFrame::about_first_truth(truth),
        plane: config
            .plane_centre_deg
            .map(|(lat, lon)| SystemPlane::new(lat, lon)),
    };
    let mut acc = Accumulators::default();
    if let Some((t0, t1)) = truth_span(truth) {
        let mut t = t0;
        while t <= t1 {
            run_epoch(&inputs, t, &mut acc);
            t += epoch_ns;
        }
    }
    let (continuity, breakdown) = continuity(&acc, config);
    let onsets = maneuver_onsets(truth);
    let maneuvers = maneuvers(&onsets, &acc.assigned_at, tracks, config.maneuver_threshold);

    let confirmed_tracks = tracks
        .values()
        .filter(|v| v.iter().any(|s| s.confirmed))
        .count();
    let false_tracks = acc
        .per_track_epochs
        .values()
        .filter(|(n, hit)| is_false_track(*n, *hit))
        .count();
    let n_upd = acc.errors.used.len();
    EvalReport {
        format: "radalign.eval/1".into(),
        epochs: acc.epochs,
        truth_targets: truth.len(),
        confirmed_tracks,
        position_rmse_m: (n_upd > 0).then(|| (acc.errors.pos_sq / n_upd as f64).sqrt()),
        plot_noise_rms_m: rms(acc.errors.noise_sq, acc.errors.noise_n),
        velocity_rmse_mps: rms(acc.errors.vel_sq, acc.errors.vel_n),
        assigned_updates: n_upd,
        gospa: acc.gospa.means(config.cutoff_m, acc.epochs),
        initiation: initiation(&acc),
        height: acc
            .errors
            .height
            .iter()
            .map(|(tag, sums)| (tag.label().to_string(), height_errors(sums)))
            .collect(),
        geometric_height_by_separation: acc
            .errors
            .geometric_by_separation
            .iter()
            .map(|(&bin, sums)| {
                let km = SEPARATION_BIN_M / 1000.0;
                let label = format!("{:.0}-{:.0} km", bin as f64 * km, (bin + 1) as f64 * km);
                (label, height_errors(sums))
            })
            .collect(),
        geometric_height_by_sigma: acc
            .errors
            .geometric_by_sigma
            .iter()
            .map(|(&bin, sums)| (sigma_bin_label(bin), height_errors(sums)))
            .collect(),
        geometric_height_by_opposition: acc
            .errors
            .geometric_by_opposition
            .iter()
            .map(|(&label, sums)| (label.to_string(), height_errors(sums)))
            .collect(),
        consistency: Consistency {
            straight: nees_bin(&acc.errors.nees[0]),
            turning: nees_bin(&acc.errors.nees[1]),
        },
        groups: groups::figures(
            &acc.groups,
            &config.formation_splits,
            &acc.assigned_at,
            epoch_ns,
        ),
        completeness: ratio_or_zero(acc.counts.truth_assigned, acc.counts.truth_epochs),
        false_track_fraction: ratio_or_zero(acc.counts.track_unassigned, acc.counts.track_epochs),
        false_tracks,
        false_confirmed_fraction: ratio_or_zero(false_tracks, acc.per_track_epochs.len()),
        continuity,
        maneuvers,
        per_target: config.per_target.then_some(breakdown),
        false_track_list: config
            .per_target
            .then(|| false_track_list(&acc.per_track_epochs, tracks)),
    }
}

/// Radius (m) of the sphere behind the equirectangular candidate frame. A
/// sphere is fine there: that frame only bins truths and tracks into the
/// assignment's search grid, whose radius has a margin of kilometres
/// (`max_age_s` at 400 m/s), while every distance that is scored comes from
/// the WGS-84 ellipsoid (`surface_distance`). The value (the IUGG mean
/// radius) must stay 6 371 000 exactly: the grid cells, hence which pairs
/// are candidates, depend on it.
const MEAN_EARTH_RADIUS_M: f64 = 6_371_000.0;

/// Equirectangular metric frame about the mean of the targets' first
/// positions; places candidates for `assign::assign` (scores never use it).
struct CandidateFrame {
    lat0: f64,
    lon0: f64,
    coslat: f64,
}

impl CandidateFrame {
    /// Centred on the mean first truth position, so distortion is small over the scenario.
    fn about_first_truth(truth: &BTreeMap<u32, Vec<TruthSample>>) -> Self {
        let (lat0, lon0) = {
            let mut n = 0.0;
            let (mut a, mut b) = (0.0, 0.0);
            for s in truth.values().filter_map(|v| v.first()) {
                a += s.lat_deg;
                b += s.lon_deg;
                n += 1.0;
            }
            if n > 0.0 {
                (a / n, b / n)
            } else {
                (0.0, 0.0)
            }
        };
        CandidateFrame {
            lat0,
            lon0,
            coslat: lat0.to_radians().cos(),
        }
    }

    /// Planar position of a point, for the assignment's candidate grid.
    fn candidate(&self, lat: f64, lon: f64) -> assign::Candidate {
        assign::Candidate {
            x: (lon - self.lon0).to_radians() * MEAN_EARTH_RADIUS_M * self.coslat,
            y: (lat - self.lat0).to_radians() * MEAN_EARTH_RADIUS_M,
        }
    }
}

/// What every epoch reads and nothing changes.
struct EpochInputs<'a> {
    truth: &'a BTreeMap<u32, Vec<TruthSample>>,
    tracks: &'a BTreeMap<u64, Vec<TrackSample>>,
    config: &'a EvalConfig,
    max_age_ns: i64,
    frame: CandidateFrame,
    plane: Option<SystemPlane>,
}

/// Everything the epoch loop accumulates, one field per metric family.
#[derive(Default)]
struct Accumulators {
    epochs: usize,
    /// GOSPA, over epochs.
    gospa: GospaSums,
    /// Completeness and the false-track fraction, over epochs.
    counts: EpochCounts,
    /// Position, plot-noise and velocity errors, over distinct updates.
    errors: UpdateErrors,
    /// Track -> (epochs alive, epochs assigned): the false tracks.
    per_track_epochs: BTreeMap<u64, (usize, usize)>,
    /// Target -> the track assigned at each of its epochs: continuity.
    per_target: BTreeMap<u32, Vec<Option<u64>>>,
    /// Target -> (epoch time, track) assignments: the maneuver latency.
    assigned_at: BTreeMap<u32, Vec<(i64, u64)>>,
    /// Target -> epochs covered per sensor: who sees the target.
    covered: BTreeMap<u32, Vec<usize>>,
    /// Target -> its first epoch in some sensor's coverage (its first
    /// epoch alive without the sensors): where initiation's clock starts.
    first_covered: BTreeMap<u32, i64>,
    /// Right group sizes, over track epochs.
    groups: groups::GroupSums,
}

/// Per-epoch GOSPA terms, summed; the report gives their means over epochs.
#[derive(Default)]
struct GospaSums {
    distance: f64,
    localisation: f64,
    missed: usize,
    falses: usize,
}

impl GospaSums {
    /// GOSPA (p = 2, alpha = 2) of one epoch from its squared localisation sum.
    fn add_epoch(&mut self, loc: f64, missed: usize, falses: usize, c: f64) {
        self.distance += (loc + c * c / 2.0 * (missed + falses) as f64).sqrt();
        self.localisation += loc.sqrt();
        self.missed += missed;
        self.falses += falses;
    }

    /// Means over the epochs (none counts as one, so an empty run gives zeros).
    fn means(&self, c: f64, epochs: usize) -> Gospa {
        let ep = epochs.max(1) as f64;
        Gospa {
            c_m: c,
            p: 2.0,
            mean_m: self.distance / ep,
            mean_localisation_m: self.localisation / ep,
            mean_missed: self.missed as f64 / ep,
            mean_false: self.falses as f64 / ep,
        }
    }
}

/// Target-epochs and confirmed track-epochs: completeness and false-track fraction.
#[derive(Default)]
struct EpochCounts {
    truth_epochs: usize,
    truth_assigned: usize,
    track_epochs: usize,
    track_unassigned: usize,
}

/// Squared errors over distinct assigned updates, so a coasting track's
/// update re-assigned over several epochs counts once.
#[derive(Default)]
struct UpdateErrors {
    /// (track, update index) already scored.
    used: BTreeSet<(u64, usize)>,
    pos_sq: f64,
    noise_sq: f64,
    noise_n: usize,
    vel_sq: f64,
    vel_n: usize,
    /// Height source -> (error sum, error sq, normalised sq, updates).
    height: BTreeMap<load::HeightSourceTag, (f64, f64, f64, usize)>,
    /// Target -> (position sq, noise sq, updates).
    per_target: BTreeMap<u32, (f64, f64, usize)>,
    /// Position NEES (sum, updates beyond 9.21, updates): straight, turning.
    nees: [(f64, usize, usize); 2],
    /// Geometric heights by the widest separation (100 km bins) of the
    /// primary sensors covering the target: as `height`.
    geometric_by_separation: BTreeMap<u32, (f64, f64, f64, usize)>,
    /// Geometric heights by their own sigma (`SIGMA_BINS_M`): as `height`.
    geometric_by_sigma: BTreeMap<usize, (f64, f64, f64, usize)>,
    /// Geometric heights by the primary sensors' opposition: as `height`.
    geometric_by_opposition: BTreeMap<&'static str, (f64, f64, f64, usize)>,
}

impl UpdateErrors {
    /// Scores an assigned update against the truth at the update's own time, once per update.
    fn record(&mut self, inp: &EpochInputs, target: u32, update: (u64, usize), ts: &TrackSample) {
        if !self.used.insert(update) {
            return;
        }
        let target_truth = &inp.truth[&target];
        let d = surface_distance(target_truth, ts);
        self.pos_sq += d * d;
        let e = self.per_target.entry(target).or_default();
        e.0 += d * d;
        e.2 += 1;
        if let Some(n) = truth_at(target_truth, ts.time_ns)
            .and_then(|s| best_plot_noise(&inp.config.sensors, &s))
        {
            self.noise_sq += n * n;
            self.noise_n += 1;
            e.1 += n * n;
        }
        if let (Some(h), Some(tr)) = (ts.alt_m, truth_at(target_truth, ts.time_ns)) {
            let e = h - tr.alt_m;
            let z = ts.alt_sigma_m.filter(|s| *s > 0.0).map_or(0.0, |s| e / s);
            let mut accs = vec![self.height.entry(ts.alt_source).or_default()];
            if ts.alt_source == load::HeightSourceTag::Geometric {
                if let Some(sep) = primary_separation_m(&inp.config.sensors, &tr) {
                    let bin = (sep / SEPARATION_BIN_M) as u32;
                    accs.push(self.geometric_by_separation.entry(bin).or_default());
                }
                if let Some(angle) = primary_opposition_deg(&inp.config.sensors, &tr) {
                    let label = match angle {
                        a if a >= 120.0 => "opposite",
                        a if a >= 60.0 => "across",
                        _ => "same side",
                    };
                    accs.push(self.geometric_by_opposition.entry(label).or_default());
                }
                if let Some(sigma) = ts.alt_sigma_m {
                    let bin = SIGMA_BINS_M.partition_point(|&edge| edge <= sigma);
                    accs.push(self.geometric_by_sigma.entry(bin).or_default());
                }
            }
            for acc in accs {
                acc.0 += e;
                acc.1 += e * e;
                acc.2 += z * z;
                acc.3 += 1;
            }
        }
        if let Some(plane) = &inp.plane {
            if let Some(tr) = truth_at(target_truth, ts.time_ns) {
                let dv = velocity_error(plane, &tr, ts);
                self.vel_sq += dv * dv;
                self.vel_n += 1;
                if let Some(q) = position_nees(plane, &tr, ts) {
                    let bin = &mut self.nees[usize::from(tr.turning)];
                    bin.0 += q;
                    bin.1 += usize::from(q > CHI2_2_99);
                    bin.2 += 1;
                }
            }
        }
    }
}

/// Width of the sensor-separation bins of the geometric height errors.
const SEPARATION_BIN_M: f64 = 100_000.0;
/// Upper edges of the geometric-height sigma bins (m); the last bin is
/// open.
const SIGMA_BINS_M: [f64; 4] = [150.0, 300.0, 600.0, 1200.0];

fn sigma_bin_label(bin: usize) -> String {
    match (
        bin.checked_sub(1).map(|i| SIGMA_BINS_M[i]),
        SIGMA_BINS_M.get(bin),
    ) {
        (lo, Some(hi)) => format!("{:.0}-{hi:.0} m", lo.unwrap_or(0.0)),
        (Some(lo), None) => format!("{lo:.0} m and more"),
        (None, None) => unreachable!("four edges"),
    }
}

/// The primary (psr, cmb) sites covering the target at `s`.
fn primary_sites(
    sensors: &[coverage::CoverageSensor],
    s: &TruthSample,
) -> Vec<nalgebra::Vector3<f64>> {
    sensors
        .iter()
        .filter(|c| {
            matches!(
                c.kind,
                crate::model::SensorKind::Psr | crate::model::SensorKind::Cmb
            )
        })
        .filter(|c| c.plot_noise_m(s).is_some())
        .map(|c| c.site_ecef)
        .collect()
}

/// The largest `measure` over the pairs of `sites`; `None` with fewer than
/// two.
fn widest_pair(
    sites: &[nalgebra::Vector3<f64>],
    measure: impl Fn(&nalgebra::Vector3<f64>, &nalgebra::Vector3<f64>) -> f64,
) -> Option<f64> {
    let mut widest: Option<f64> = None;
    for (i, a) in sites.iter().enumerate() {
        for b in &sites[i + 1..] {
            let m = measure(a, b);
            widest = Some(widest.map_or(m, |w| w.max(m)));
        }
    }
    widest
}

/// The widest distance between two sensors with a primary channel (psr,
/// cmb) that cover the truth sample: the best baseline a geometric height
/// can have had. `None` unless two do.
fn primary_separation_m(sensors: &[coverage::CoverageSensor], s: &TruthSample) -> Option<f64> {
    widest_pair(&primary_sites(sensors, s), |a, b| (a - b).norm())
}

/// The widest angle (deg) at the true target between the lines of sight
/// of two primary sensors covering it; `None` with fewer than two.
fn primary_opposition_deg(sensors: &[coverage::CoverageSensor], s: &TruthSample) -> Option<f64> {
    let t = ecef_from_geodetic(&Geodetic {
        lat_deg: s.lat_deg,
        lon_deg: s.lon_deg,
        alt_m: s.alt_m,
    });
    widest_pair(&primary_sites(sensors, s), |a, b| {
        (a - t).angle(&(b - t)).to_degrees()
    })
}

/// Summed height errors as the report gives them.
fn height_errors(&(sum, sq, zsq, n): &(f64, f64, f64, usize)) -> HeightErrors {
    let nf = n as f64;
    HeightErrors {
        updates: n,
        rmse_m: (sq / nf).sqrt(),
        mean_error_m: sum / nf,
        normalised_rms: (zsq / nf).sqrt(),
    }
}

/// First and last truth time over all targets: the epochs span them.
fn truth_span(truth: &BTreeMap<u32, Vec<TruthSample>>) -> Option<(i64, i64)> {
    let t0 = truth
        .values()
        .filter_map(|v| v.first())
        .map(|s| s.time_ns)
        .min()?;
    let t1 = truth
        .values()
        .filter_map(|v| v.last())
        .map(|s| s.time_ns)
        .max()?;
    Some((t0, t1))
}

/// One evaluation epoch: assigns the alive confirmed tracks to the alive
/// targets and feeds every metric family's accumulator.
fn run_epoch(inp: &EpochInputs, t: i64, acc: &mut Accumulators) {
    acc.epochs += 1;
    let alive_truth: Vec<(u32, TruthSample)> = inp
        .truth
        .iter()
        .filter_map(|(id, v)| truth_at(v, t).map(|s| (*id, s)))
        .collect();
    if !inp.config.sensors.is_empty() {
        count_coverage(&mut acc.covered, &alive_truth, &inp.config.sensors);
    }
    for (id, s) in &alive_truth {
        let seen = inp.config.sensors.is_empty()
            || inp
                .config
                .sensors
                .iter()
                .any(|c| c.plot_noise_m(s).is_some());
        if seen {
            acc.first_covered.entry(*id).or_insert(t);
        }
    }
    let alive_tracks: Vec<(u64, usize, TrackSample)> = inp
        .tracks
        .iter()
        .filter_map(|(id, v)| {
            let (k, s) = track_at(v, t)?;
            (s.confirmed && t - s.time_ns <= inp.max_age_ns).then_some((*id, k, *s))
        })
        .collect();
    let pairs = assign_epoch(inp, t, &alive_truth, &alive_tracks);
    let mut truth_hit = vec![None; alive_truth.len()];
    let mut track_hit = vec![false; alive_tracks.len()];
    let mut loc = 0.0;
    for &(i, j, d) in &pairs {
        truth_hit[i] = Some(alive_tracks[j].0);
        track_hit[j] = true;
        loc += d * d;
        let (trk, k, ts) = alive_tracks[j];
        let target = alive_truth[i].0;
        acc.assigned_at.entry(target).or_default().push((t, trk));
        acc.errors.record(inp, target, (trk, k), &ts);
    }
    let missed = alive_truth.len() - pairs.len();
    let falses = alive_tracks.len() - pairs.len();
    acc.gospa
        .add_epoch(loc, missed, falses, inp.config.cutoff_m);
    acc.counts.truth_epochs += alive_truth.len();
    acc.counts.truth_assigned += pairs.len();
    acc.counts.track_epochs += alive_tracks.len();
    acc.counts.track_unassigned += falses;
    for (j, (id, _, _)) in alive_tracks.iter().enumerate() {
        let e = acc.per_track_epochs.entry(*id).or_insert((0, 0));
        e.0 += 1;
        if track_hit[j] {
            e.1 += 1;
        }
    }
    for (i, (id, _)) in alive_truth.iter().enumerate() {
        acc.per_target.entry(*id).or_default().push(truth_hit[i]);
    }
    let mut assigned = vec![None; alive_truth.len()];
    for &(i, j, _) in &pairs {
        assigned[i] = Some(j);
    }
    let nearest = nearest_tracks(inp, &alive_truth, &alive_tracks, &assigned);
    let sizes: Vec<u16> = alive_tracks.iter().map(|(_, _, s)| s.group_size).collect();
    acc.groups
        .add_epoch(&sizes, &assigned, &nearest, inp.config.group_radius_m);
}

/// For each target without a track of its own this epoch, the nearest
/// alive track within the group radius and its distance on the ellipsoid (the
/// candidate frame only preselects): the group that may hold it.
fn nearest_tracks(
    inp: &EpochInputs,
    alive_truth: &[(u32, TruthSample)],
    alive_tracks: &[(u64, usize, TrackSample)],
    assigned: &[Option<usize>],
) -> Vec<Option<(usize, f64)>> {
    let c = inp.config.group_radius_m;
    let kc: Vec<assign::Candidate> = alive_tracks
        .iter()
        .map(|(_, _, s)| inp.frame.candidate(s.lat_deg, s.lon_deg))
        .collect();
    alive_truth
        .iter()
        .zip(assigned)
        .map(|((id, s), a)| {
            if a.is_some() {
                return None;
            }
            let p = inp.frame.candidate(s.lat_deg, s.lon_deg);
            let mut best: Option<(usize, f64)> = None;
            for (j, k) in kc.iter().enumerate() {
                // The frame's distortion is far below a factor of 2 here.
                if (k.x - p.x).hypot(k.y - p.y) > 2.0 * c {
                    continue;
                }
                let d = surface_distance(&inp.truth[id], &alive_tracks[j].2);
                if d < c && best.is_none_or(|(_, bd)| d < bd) {
                    best = Some((j, d));
                }
            }
            best
        })
        .collect()
}

/// Counts, per alive target, the sensors covering it this epoch: who "sees" it.
fn count_coverage(
    covered: &mut BTreeMap<u32, Vec<usize>>,
    alive_truth: &[(u32, TruthSample)],
    sensors: &[coverage::CoverageSensor],
) {
    for (id, s) in alive_truth {
        let e = covered.entry(*id).or_insert_with(|| vec![0; sensors.len()]);
        for (k, c) in sensors.iter().enumerate() {
            if c.plot_noise_m(s).is_some() {
                e[k] += 1;
            }
        }
    }
}

/// Gated optimal assignment of one epoch (truth index, track index, cost).
fn assign_epoch(
    inp: &EpochInputs,
    t: i64,
    alive_truth: &[(u32, TruthSample)],
    alive_tracks: &[(u64, usize, TrackSample)],
) -> Vec<(usize, usize, f64)> {
    let c = inp.config.cutoff_m;
    let tc: Vec<assign::Candidate> = alive_truth
        .iter()
        .map(|(_, s)| inp.frame.candidate(s.lat_deg, s.lon_deg))
        .collect();
    let kc: Vec<assign::Candidate> = alive_tracks
        .iter()
        .map(|(_, _, s)| inp.frame.candidate(s.lat_deg, s.lon_deg))
        .collect();
    // A coasting track and the fresh track that took over are both
    // close to the truth; the age penalty makes the fresh one win
    // instead of a tie flipping between them epoch by epoch.
    let dist = |i: usize, j: usize| {
        let ts = &alive_tracks[j].2;
        let age_s = (t - ts.time_ns) as f64 * 1e-9;
        surface_distance(&inp.truth[&alive_truth[i].0], ts) + AGE_PENALTY_M_PER_S * age_s
    };
    let radius = c + inp.config.max_age_s * 400.0;
    assign::assign(&tc, &kc, radius, c, dist)
}

/// Ellipsoid-surface distance from a track update to its target's truth at
/// the update's time (infinite outside the target's life): the scored error.
fn surface_distance(target_truth: &[TruthSample], ts: &TrackSample) -> f64 {
    match truth_at(target_truth, ts.time_ns) {
        Some(tr) => {
            (surface_ecef(tr.lat_deg, tr.lon_deg) - surface_ecef(ts.lat_deg, ts.lon_deg)).norm()
        }
        None => f64::INFINITY,
    }
}

/// Smallest plot noise of the sensors covering the truth sample: the bound
/// the position RMSE is read against.
fn best_plot_noise(sensors: &[coverage::CoverageSensor], s: &TruthSample) -> Option<f64> {
    sensors
        .iter()
        .filter_map(|c| c.plot_noise_m(s))
        .fold(None, |m: Option<f64>, n| Some(m.map_or(n, |m| m.min(n))))
}

/// Velocity error of a track update (plane components) against the truth's
/// ENU velocity mapped into the plane, divided by the plane scale to give
/// ground m/s.
fn velocity_error(plane: &SystemPlane, tr: &TruthSample, ts: &TrackSample) -> f64 {
    let jac = plane.plane_jacobian_from_enu(tr.lat_deg, tr.lon_deg);
    let vt = jac * Vector2::new(tr.vel_east_mps, tr.vel_north_mps);
    let xy = plane.plane_from_geodetic(tr.lat_deg, tr.lon_deg);
    let k_scale = plane.scale_at(&xy);
    (Vector2::new(ts.vx_mps, ts.vy_mps) - vt).norm() / k_scale
}

/// The 99 % point of chi-square with 2 degrees of freedom.
const CHI2_2_99: f64 = 9.21;

/// e' P^-1 e of the track's plane position against the truth's (None for
/// a covariance that is not positive definite).
fn position_nees(plane: &SystemPlane, tr: &TruthSample, ts: &TrackSample) -> Option<f64> {
    let e = plane.plane_from_geodetic(ts.lat_deg, ts.lon_deg)
        - plane.plane_from_geodetic(tr.lat_deg, tr.lon_deg);
    let [xx, xy, yy] = ts.p_pos;
    let det = xx * yy - xy * xy;
    (xx > 0.0 && det > 0.0)
        .then(|| (yy * e[0] * e[0] - 2.0 * xy * e[0] * e[1] + xx * e[1] * e[1]) / det)
}

fn nees_bin(&(sum, beyond, n): &(f64, usize, usize)) -> NeesBin {
    NeesBin {
        updates: n,
        mean: (n > 0).then(|| sum / n as f64),
        beyond_99: (n > 0).then(|| beyond as f64 / n as f64),
    }
}

/// Root mean square from a sum of squares over `n` (None without samples).
fn rms(sum_sq: f64, n: usize) -> Option<f64> {
    (n > 0).then(|| (sum_sq / n as f64).sqrt())
}

/// `num / den`, or 0 when nothing was counted.
fn ratio_or_zero(num: usize, den: usize) -> f64 {
    if den > 0 {
        num as f64 / den as f64
    } else {
        0.0
    }
}

/// A confirmed track assigned on fewer than half of the epochs it was alive
/// is a false track.
fn is_false_track(epochs: usize, assigned: usize) -> bool {
    2 * assigned < epochs
}

/// Continuity and the per-target breakdown, from each target's run of
/// assigned tracks over its epochs.
fn continuity(acc: &Accumulators, config: &EvalConfig) -> (Continuity, Vec<TargetBreakdown>) {
    let mut cont = Continuity {
        targets: acc.per_target.len(),
        targets_tracked: 0,
        held_by_one_track: 0,
        held_by_one_fraction: 0.0,
        breaks: 0,
        id_swaps: 0,
        multi_sensor_targets: None,
        multi_sensor_held_by_one_track: None,
        multi_sensor_held_fraction: None,
    };
    let (mut multi, mut multi_held) = (0usize, 0usize);
    let mut breakdown: Vec<TargetBreakdown> = Vec::new();
    for (&tid, seq) in &acc.per_target {
        let mut entry = target_entry(tid, seq, acc, config);
        let is_multi = entry.sensors.len() >= 2;
        multi += is_multi as usize;
        if let Some(run) = track_run(seq) {
            cont.targets_tracked += 1;
            cont.id_swaps += run.id_swaps;
            cont.breaks += run.breaks;
            if run.best as f64 >= config.held_fraction * run.epochs as f64 {
                cont.held_by_one_track += 1;
                entry.held_by_one_track = true;
                multi_held += is_multi as usize;
            }
        }
        if config.per_target {
            breakdown.push(entry);
        }
    }
    if cont.targets > 0 {
        cont.held_by_one_fraction = cont.held_by_one_track as f64 / cont.targets as f64;
    }
    if !config.sensors.is_empty() {
        cont.multi_sensor_targets = Some(multi);
        cont.multi_sensor_held_by_one_track = Some(multi_held);
        cont.multi_sensor_held_fraction = (multi > 0).then(|| multi_held as f64 / multi as f64);
    }
    (cont, breakdown)
}

/// One target's breakdown, before the held-by-one-track verdict.
fn target_entry(
    tid: u32,
    seq: &[Option<u64>],
    acc: &Accumulators,
    config: &EvalConfig,
) -> TargetBreakdown {
    let mut tracks_of: BTreeMap<u64, usize> = BTreeMap::new();
    for id in seq.iter().flatten() {
        *tracks_of.entry(*id).or_default() += 1;
    }
    let err = acc.errors.per_target.get(&tid);
    TargetBreakdown {
        target_id: tid,
        epochs: seq.len(),
        assigned_epochs: seq.iter().filter(|s| s.is_some()).count(),
        sensors: seen_by(&acc.covered, config, tid),
        tracks: tracks_of,
        held_by_one_track: false,
        position_rmse_m: err.filter(|e| e.2 > 0).map(|e| (e.0 / e.2 as f64).sqrt()),
        plot_noise_rms_m: err
            .filter(|e| e.2 > 0 && !config.sensors.is_empty())
            .map(|e| (e.1 / e.2 as f64).sqrt()),
    }
}

/// Sensors that covered the target on at least `seen_epochs` epochs, with
/// their counts: the multi-sensor continuity is over these.
fn seen_by(
    covered: &BTreeMap<u32, Vec<usize>>,
    config: &EvalConfig,
    id: u32,
) -> BTreeMap<String, usize> {
    covered
        .get(&id)
        .map(|v| {
            v.iter()
                .enumerate()
                .filter(|(_, &n)| n >= config.seen_epochs)
                .map(|(k, &n)| (config.sensors[k].id.clone(), n))
                .collect()
        })
        .unwrap_or_default()
}

/// A target's assignments from its first assigned epoch on.
struct TrackRun {
    /// Assigned track changed from one assignment to the next.
    id_swaps: usize,
    /// The same track came back after unassigned epochs.
    breaks: usize,
    /// Epochs of the track assigned most often.
    best: usize,
    /// Epochs from the first assignment on.
    epochs: usize,
}

/// Swaps, breaks and the best track's share of a target (None if never assigned).
fn track_run(seq: &[Option<u64>]) -> Option<TrackRun> {
    let first = seq.iter().position(|s| s.is_some())?;
    let tail = &seq[first..];
    let (mut id_swaps, mut breaks) = (0usize, 0usize);
    let mut last: Option<u64> = None;
    let mut gap = false;
    let mut counts: BTreeMap<u64, usize> = BTreeMap::new();
    for s in tail {
        match (s, last) {
            (Some(id), Some(prev)) => {
                if *id != prev {
                    id_swaps += 1;
                } else if gap {
                    breaks += 1;
                }
                gap = false;
            }
            (None, Some(_)) => gap = true,
            _ => {}
        }
        if let Some(id) = s {
            last = Some(*id);
            *counts.entry(*id).or_default() += 1;
        }
    }
    Some(TrackRun {
        id_swaps,
        breaks,
        best: counts.values().copied().max().unwrap_or(0),
        epochs: tail.len(),
    })
}

/// Maneuver onsets (target, start, end) from the truth's turning flag: the
/// latency is measured from each start.
fn maneuver_onsets(truth: &BTreeMap<u32, Vec<TruthSample>>) -> Vec<(u32, i64, i64)> {
    let mut onsets: Vec<(u32, i64, i64)> = Vec::new();
    for (&id, v) in truth {
        let mut start: Option<i64> = None;
        for (k, s) in v.iter().enumerate() {
            let prev = k > 0 && v[k - 1].turning;
            if s.turning && !prev {
                start = Some(s.time_ns);
            }
            if !s.turning && prev {
                if let Some(st) = start.take() {
                    onsets.push((id, st, s.time_ns));
                }
            }
        }
        if let (Some(st), Some(l)) = (start, v.last()) {
            onsets.push((id, st, l.time_ns));
        }
    }
    onsets
}

/// Detections and latency statistics over the onsets.
fn maneuvers(
    onsets: &[(u32, i64, i64)],
    assigned_at: &BTreeMap<u32, Vec<(i64, u64)>>,
    tracks: &BTreeMap<u64, Vec<TrackSample>>,
    threshold: f64,
) -> Maneuvers {
    let mut latencies: Vec<f64> = onsets
        .iter()
        .filter_map(|&onset| onset_latency(onset, assigned_at, tracks, threshold))
        .collect();
    latencies.sort_by(f64::total_cmp);
    Maneuvers {
        onsets: onsets.len(),
        detected: latencies.len(),
        mean_latency_s: (!latencies.is_empty())
            .then(|| latencies.iter().sum::<f64>() / latencies.len() as f64),
        median_latency_s: (!latencies.is_empty()).then(|| latencies[latencies.len() / 2]),
    }
}

/// Latency of one onset: first update at or after the onset, of a track
/// assigned to the target then or later, whose turn mode passes the
/// threshold before the turn ends (the earliest over those tracks).
fn onset_latency(
    (id, start, end): (u32, i64, i64),
    assigned_at: &BTreeMap<u32, Vec<(i64, u64)>>,
    tracks: &BTreeMap<u64, Vec<TrackSample>>,
    threshold: f64,
) -> Option<f64> {
    let assigned = assigned_at.get(&id)?;
    let mut found = None;
    let k0 = assigned.partition_point(|a| a.0 < start);
    let mut seen: BTreeSet<u64> = BTreeSet::new();
    for &(_, trk) in &assigned[k0..] {
        if !seen.insert(trk) {
            continue;
        }
        let v = &tracks[&trk];
        let k = v.partition_point(|s| s.time_ns < start);
        if let Some(s) = v[k..]
            .iter()
            .take_while(|s| s.time_ns <= end)
            .find(|s| s.mode_turn > threshold)
        {
            let l = (s.time_ns - start) as f64 * 1e-9;
            found = Some(found.map_or(l, |f: f64| f.min(l)));
        }
    }
    found
}

/// The false tracks, for the per-target breakdown.
fn false_track_list(
    per_track_epochs: &BTreeMap<u64, (usize, usize)>,
    tracks: &BTreeMap<u64, Vec<TrackSample>>,
) -> Vec<FalseTrack> {
    per_track_epochs
        .iter()
        .filter(|(_, (n, hit))| is_false_track(*n, *hit))
        .map(|(id, (n, hit))| {
            let v = &tracks[id];
            FalseTrack {
                track_id: *id,
                epochs: *n,
                assigned_epochs: *hit,
                updates: v.len(),
                first_time_ns: v[0].time_ns,
                last_time_ns: v[v.len() - 1].time_ns,
                first_lat_deg: v[0].lat_deg,
                first_lon_deg: v[0].lon_deg,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A target flying east at 200 m/s from (50 N, 10 E + offset).
    fn truth_line(lon_off: f64, n: i64, turning: impl Fn(i64) -> bool) -> Vec<TruthSample> {
        (0..n)
            .map(|k| TruthSample {
                time_ns: k * 1_000_000_000,
                lat_deg: 50.0,
                lon_deg: 10.0
                    + lon_off
                    + (200.0 * k as f64 / (MEAN_EARTH_RADIUS_M * 50f64.to_radians().cos()))
                        .to_degrees(),
                alt_m: 10_000.0,
                vel_east_mps: 200.0,
                vel_north_mps: 0.0,
                turning: turning(k),
                transponder: true,
            })
            .collect()
    }

    /// Track updates every 4 s, `north_m` north of the truth.
    fn follow(
        truth: &[TruthSample],
        north_m: f64,
        range: std::ops::Range<usize>,
    ) -> Vec<TrackSample> {
        truth[range]
            .iter()
            .step_by(4)
            .map(|s| TrackSample {
                time_ns: s.time_ns,
                lat_deg: s.lat_deg + (north_m / MEAN_EARTH_RADIUS_M).to_degrees(),
                lon_deg: s.lon_deg,
                vx_mps: 200.0,
                vy_mps: 0.0,
                mode_turn: if s.turning { 0.9 } else { 0.1 },
                confirmed: true,
                alt_m: Some(s.alt_m + 80.0),
                alt_sigma_m: Some(40.0),
                alt_source: load::HeightSourceTag::Geometric,
                p_pos: [40_000.0, 0.0, 40_000.0],
                group_size: 1,
            })
            .collect()
    }

    /// A track 100 m off its target with a 200 m sigma each way: NEES
    /// (100/200)² = 0.25 on every update; 300 m off with a 50 m sigma:
    /// 36, beyond the 99 % point. Turning truth goes to its own bin.
    #[test]
    fn position_nees_is_the_error_over_the_track_covariance() {
        let a = truth_line(0.0, 300, |k| k >= 200);
        let truth = BTreeMap::from([(1u32, a.clone())]);
        let mut near = follow(&a, 100.0, 0..200);
        let mut far = follow(&a, 300.0, 200..300);
        for s in &mut far {
            s.p_pos = [2500.0, 0.0, 2500.0];
        }
        near.append(&mut far);
        let tracks = BTreeMap::from([(7u64, near)]);
        let config = EvalConfig {
            plane_centre_deg: Some((50.0, 10.3)),
            cutoff_m: 2000.0,
            ..EvalConfig::default()
        };
        let r = evaluate(&truth, &tracks, &config);
        let (st, tu) = (&r.consistency.straight, &r.consistency.turning);
        assert_eq!(st.updates + tu.updates, r.assigned_updates);
        // The plane's scale is within 1e-4 of 1 this close to its centre.
        assert!((st.mean.unwrap() - 0.25).abs() < 1e-3, "{st:?}");
        assert_eq!(st.beyond_99, Some(0.0));
        assert!((tu.mean.unwrap() - 36.0).abs() < 0.05, "{tu:?}");
        assert_eq!(tu.beyond_99, Some(1.0));
        // Without the plane there is nothing to score.
        let r = evaluate(&truth, &tracks, &EvalConfig::default());
        assert_eq!(r.consistency, Consistency::default());
    }

    #[test]
    fn offset_track_gives_its_offset_as_rmse() {
        let a = truth_line(0.0, 300, |_| false);
        let truth = BTreeMap::from([(1u32, a.clone())]);
        let tracks = BTreeMap::from([(7u64, follow(&a, 100.0, 0..300))]);
        let r = evaluate(&truth, &tracks, &EvalConfig::default());
        let rmse = r.position_rmse_m.unwrap();
        // The ellipsoid's meridian radius at 50 N is ~0.1 % off the sphere.
        assert!((rmse - 100.0).abs() < 0.5, "rmse {rmse}");
        assert_eq!(r.false_tracks, 0);
        assert_eq!(r.continuity.held_by_one_track, 1);
        assert_eq!(r.continuity.id_swaps, 0);
        assert!(r.completeness > 0.98, "{}", r.completeness);
        assert!(r.gospa.mean_m > 90.0 && r.gospa.mean_m < 200.0);
        // Heights 80 m high with a 40 m sigma, all geometric.
        let h = &r.height["geometric"];
        assert_eq!((r.height.len(), h.updates), (1, r.assigned_updates));
        assert!((h.rmse_m - 80.0).abs() < 1e-9 && (h.mean_error_m - 80.0).abs() < 1e-9);
        assert!((h.normalised_rms - 2.0).abs() < 1e-9);
        let i = &r.initiation;
        assert_eq!((i.covered_targets, i.confirmed_targets), (1, 1));
        assert_eq!(i.median_time_to_confirm_s, Some(0.0));
    }

    /// A target whose track starts 60 s after it appears confirms in 60 s.
    #[test]
    fn late_track_gives_its_delay_as_time_to_confirm() {
        let a = truth_line(0.0, 300, |_| false);
        let truth = BTreeMap::from([(1u32, a.clone())]);
        let tracks = BTreeMap::from([(7u64, follow(&a, 10.0, 60..300))]);
        let r = evaluate(&truth, &tracks, &EvalConfig::default());
        let d = r.initiation.median_time_to_confirm_s.unwrap();
        assert!((d - 60.0).abs() <= 5.0, "{d}");
    }

    #[test]
    fn swap_and_false_track_are_counted() {
        let a = truth_line(0.0, 400, |_| false);
        let truth = BTreeMap::from([(1u32, a.clone())]);
        let far = truth_line(3.0, 400, |_| false);
        let tracks = BTreeMap::from([
            (1u64, follow(&a, 10.0, 0..200)),
            (2u64, follow(&a, 10.0, 200..400)),
            (3u64, follow(&far, 0.0, 0..400)),
        ]);
        let r = evaluate(&truth, &tracks, &EvalConfig::default());
        assert_eq!(r.continuity.id_swaps, 1);
        assert_eq!(r.continuity.held_by_one_track, 0);
        assert_eq!(r.false_tracks, 1);
        assert!(r.false_track_fraction > 0.4);
    }

    fn coverage_sensor(
        id: &str,
        lat: f64,
        lon: f64,
        max_range_km: f64,
    ) -> coverage::CoverageSensor {
        let spec: crate::sim::scenario::SensorSpec = serde_json::from_value(serde_json::json!({
            "id": id, "lat_deg": lat, "lon_deg": lon, "alt_m": 100.0, "kind": "ssr",
            "sigma_range_m": 40.0, "sigma_azimuth_deg": 0.06, "scan_period_s": 5.0,
            "max_range_m": max_range_km * 1000.0
        }))
        .unwrap();
        coverage::CoverageSensor::from_spec(&spec)
    }

    /// The baseline of a geometric height is the widest pair of covering
    /// sensors with a primary channel; secondary-only sensors and sensors
    /// out of range do not count.
    #[test]
    fn primary_separation_is_the_widest_covering_primary_pair() {
        let kind = |mut c: coverage::CoverageSensor, k| {
            c.kind = k;
            c
        };
        use crate::model::SensorKind::{Cmb, Psr, Ssr};
        // About 0.9 deg of latitude apart: 100 km; the target between.
        let sensors = vec![
            kind(coverage_sensor("A", 49.55, 10.0, 250.0), Psr),
            kind(coverage_sensor("B", 50.45, 10.0, 250.0), Cmb),
            kind(coverage_sensor("C", 50.0, 12.5, 250.0), Ssr),
            kind(coverage_sensor("D", 52.5, 10.0, 50.0), Psr),
        ];
        let mut t = truth_line(0.0, 1, |_| false)[0];
        t.lat_deg = 50.0;
        t.lon_deg = 10.0;
        t.alt_m = 8000.0;
        t.transponder = false;
        let d = primary_separation_m(&sensors, &t).expect("two primaries");
        assert!((d - 100_000.0).abs() < 1_000.0, "{d}");
        assert_eq!(primary_separation_m(&sensors[..1], &t), None);
    }

    /// The opposition of the primaries covering a target: 180 deg less
    /// twice the elevation (about 9 deg at 8 km height and 50 km) with the
    /// target between two of them, a few degrees beside both.
    #[test]
    fn primary_opposition_is_the_widest_angle_at_the_target() {
        use crate::model::SensorKind::Psr;
        let psr = |id, lat| {
            let mut c = coverage_sensor(id, lat, 10.0, 400.0);
            c.kind = Psr;
            c
        };
        let sensors = vec![psr("A", 49.55), psr("B", 50.45)];
        let mut t = truth_line(0.0, 1, |_| false)[0];
        (t.lat_deg, t.lon_deg, t.alt_m, t.transponder) = (50.0, 10.0, 8000.0, false);
        let between = primary_opposition_deg(&sensors, &t).expect("two primaries");
        assert!((between - 162.0).abs() < 1.5, "{between}");
        t.lat_deg = 51.5;
        let beside = primary_opposition_deg(&sensors, &t).expect("two primaries");
        assert!(beside < 15.0, "{beside}");
        assert_eq!(primary_opposition_deg(&sensors[..1], &t), None);
    }

    #[test]
    fn sigma_bins_are_labelled_by_their_edges() {
        let labels: Vec<String> = (0..=SIGMA_BINS_M.len()).map(sigma_bin_label).collect();
        assert_eq!(
            labels,
            [
                "0-150 m",
                "150-300 m",
                "300-600 m",
                "600-1200 m",
                "1200 m and more"
            ]
        );
        assert_eq!(SIGMA_BINS_M.partition_point(|&e| e <= 150.0), 1);
        assert_eq!(SIGMA_BINS_M.partition_point(|&e| e <= 149.9), 0);
    }

    /// Two targets, one inside both sensors' coverage and one inside only
    /// the first's; the multi-sensor continuity counts only the first, and
    /// the plot noise bound is the nearer sensor's.
    #[test]
    fn coverage_figures_count_multi_sensor_targets() {
        let a = truth_line(0.0, 300, |_| false);
        let b = truth_line(2.0, 300, |_| false);
        let truth = BTreeMap::from([(1u32, a.clone()), (2u32, b.clone())]);
        // Target 2 is held by nobody, target 1 by one track.
        let tracks = BTreeMap::from([(7u64, follow(&a, 30.0, 0..300))]);
        let config = EvalConfig {
            sensors: vec![
                coverage_sensor("N", 50.5, 10.5, 400.0),
                coverage_sensor("S", 49.8, 10.4, 60.0),
            ],
            per_target: true,
            ..Default::default()
        };
        let r = evaluate(&truth, &tracks, &config);
        assert_eq!(r.continuity.multi_sensor_targets, Some(1));
        assert_eq!(r.continuity.multi_sensor_held_by_one_track, Some(1));
        assert_eq!(r.continuity.multi_sensor_held_fraction, Some(1.0));
        let per = r.per_target.unwrap();
        assert_eq!(per[0].sensors.len(), 2);
        assert_eq!(per[1].sensors.len(), 1);
        assert!(!per[1].held_by_one_track);
        // The bound: the best sensor's sqrt(sigma_r^2 + (r sigma_az)^2),
        // between the two sensors' values at the track's ranges (S is
        // 22-45 km away, N 55-70 km).
        let noise = r.plot_noise_rms_m.unwrap();
        let at = |km: f64| (40f64.powi(2) + (km * 1000.0 * 0.06f64.to_radians()).powi(2)).sqrt();
        assert!(noise > at(20.0) && noise < at(60.0), "{noise}");
        assert!((r.position_rmse_m.unwrap() - 30.0).abs() < 0.5);
    }

    #[test]
    fn maneuver_latency_is_first_flagged_update() {
        let a = truth_line(0.0, 400, |k| (100..200).contains(&k));
        let truth = BTreeMap::from([(1u32, a.clone())]);
        let mut trk = follow(&a, 0.0, 0..400);
        // The filter notices the turn 12 s late.
        for s in &mut trk {
            let t = s.time_ns / 1_000_000_000;
            s.mode_turn = if (112..200).contains(&t) { 0.8 } else { 0.1 };
        }
        let tracks = BTreeMap::from([(1u64, trk)]);
        let r = evaluate(&truth, &tracks, &EvalConfig::default());
        assert_eq!(r.maneuvers.onsets, 1);
        assert_eq!(r.maneuvers.detected, 1);
        assert!((r.maneuvers.mean_latency_s.unwrap() - 12.0).abs() < 1e-9);
    }
}
