//! Export: turns a finished run folder into files a viewer or a GIS opens
//! (docs/export.md): an MCAP of Foxglove's well-known JSON schemas for
//! Foxglove's Map panel (`mcap`), and one RFC 7946 GeoJSON
//! FeatureCollection for QGIS (`geojson`).
//!
//! Owns the choice of what leaves the tool for a map: confirmed track
//! updates, sites, coverage circles and thinned track paths. Reads the run
//! folder through the report's readers (`run`, `columns`; `input` adds the
//! two column kinds and the run.json member they lack); must not run or
//! second-guess the tracker or the bias control, and never writes into the
//! run folder (an `--out` inside it is refused). Every output is written
//! atomically and is the same bytes for the same run.

mod geojson;
mod input;
mod mcap;

use std::collections::BTreeMap;
use std::path::Path;

use super::ReportError;
use crate::model::SensorKind;

pub use self::mcap::{
    COVERAGE_TOPIC, GEOJSON_SCHEMA_NAME, LOCATION_FIX_SCHEMA_NAME, PATHS_TOPIC, SITES_TOPIC,
    TRACKS_TOPIC,
};

/// The file formats `radalign export` writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExportFormat {
    /// Foxglove JSON-schema channels, every confirmed update.
    Mcap,
    /// One FeatureCollection: sites, coverage, thinned track paths.
    GeoJson,
}

/// What an export wrote, for the command's one-line summary.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ExportSummary {
    /// Confirmed track updates in the run (all of them are in an MCAP).
    pub confirmed_updates: usize,
    /// Confirmed tracks (one path each).
    pub tracks: usize,
    /// Points of all track paths after thinning.
    pub path_points: usize,
    pub sites: usize,
    /// Sites with a coverage circle (those with `max_range_m`).
    pub coverage: usize,
}

/// A track path keeps at most one update per this interval (plus each
/// track's last update): 10 s is 2.5 km at cruise speed, below what a
/// network-wide map resolves, while a track seen by several radars is
/// updated every 1-3 s.
pub const PATH_SPACING_NS: i64 = 10_000_000_000;

/// A sensor as the map shows it.
#[derive(Debug, Clone, PartialEq)]
pub struct Site {
    pub id: String,
    pub name: Option<String>,
    pub kind: SensorKind,
    /// The bias control's group (bias.json), when the run has one.
    pub group: Option<String>,
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub alt_m: f64,
    pub max_range_m: Option<f64>,
}

/// One confirmed track update.
#[derive(Debug, Clone, PartialEq)]
pub struct Fix {
    pub track_id: u64,
    /// ns since the Unix epoch, UTC.
    pub time_ns: i64,
    pub lat_deg: f64,
    pub lon_deg: f64,
    /// None when the track has no height.
    pub alt_m: Option<f64>,
    /// Horizontal position covariance in local ENU, m^2: (ee, en, nn).
    pub cov_enu: [f64; 3],
    pub mode3a: Option<u16>,
    pub mode_s: Option<u32>,
}

/// Everything an export is made from.
#[derive(Debug, Clone, PartialEq)]
pub struct Night {
    pub run_id: Option<String>,
    /// Log time of the messages that describe the whole night (sites,
    /// coverage, paths): the data start, or the first fix.
    pub start_ns: i64,
    /// Sorted by id.
    pub sites: Vec<Site>,
    /// Sorted by (time, track id); equal keys keep file order.
    pub fixes: Vec<Fix>,
}

/// One confirmed track's thinned path and what identifies it.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackPath {
    pub track_id: u64,
    pub first_ns: i64,
    pub last_ns: i64,
    /// Confirmed updates of the track (before thinning).
    pub updates: u64,
    /// The most frequent code over the track's updates (the smallest of
    /// equally frequent ones): a one-scan garble or a late squawk change
    /// does not rename the track.
    pub mode3a: Option<u16>,
    pub mode_s: Option<u32>,
    /// (lat_deg, lon_deg), in time order.
    pub points: Vec<(f64, f64)>,
}

/// Reads `run_dir` and writes `out` in `format`.
pub fn export(
    run_dir: &Path,
    format: ExportFormat,
    out: &Path,
) -> Result<ExportSummary, ReportError> {
    refuse_run_folder(run_dir, out)?;
    let night = input::load(run_dir)?;
    let paths = track_paths(&night.fixes);
    match format {
        ExportFormat::Mcap => mcap::write(&night, &paths, out)?,
        ExportFormat::GeoJson => geojson::write(&night, &paths, out)?,
    }
    Ok(ExportSummary {
        confirmed_updates: night.fixes.len(),
        tracks: paths.len(),
        path_points: paths.iter().map(|p| p.points.len()).sum(),
        sites: night.sites.len(),
        coverage: night
            .sites
            .iter()
            .filter(|s| s.max_range_m.is_some())
            .count(),
    })
}

/// The run folder is the replay's record; an export must not add to it
/// (the audit clears only folders whose entries radalign wrote there).
fn refuse_run_folder(run_dir: &Path, out: &Path) -> Result<(), ReportError> {
    let out_file = out.display().to_string();
    let parent = match out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let parent = parent
        .canonicalize()
        .map_err(|e| ReportError::io(parent, e))?;
    // A run folder that does not exist cannot contain `out`; `load`
    // reports it.
    if let Ok(run) = run_dir.canonicalize() {
        if parent.starts_with(&run) {
            return Err(ReportError::invalid(
                &out_file,
                format!(
                    "is inside the run folder {}; an export never writes there",
                    run_dir.display()
                ),
            ));
        }
    }
    Ok(())
}

/// Each confirmed track's path, sorted by track id. `fixes` must be in
/// time order (as `Night::fixes` is). A track keeps its first update, then
/// each update at least `PATH_SPACING_NS` after the last one kept, and its
/// last update.
pub fn track_paths(fixes: &[Fix]) -> Vec<TrackPath> {
    let mut builders: BTreeMap<u64, PathBuilder> = BTreeMap::new();
    for f in fixes {
        builders
            .entry(f.track_id)
            .or_insert_with(|| PathBuilder::new(f))
            .push(f);
    }
    builders.into_iter().map(|(id, b)| b.finish(id)).collect()
}

struct PathBuilder {
    first_ns: i64,
    last_ns: i64,
    last_kept_ns: i64,
    updates: u64,
    points: Vec<(f64, f64)>,
    /// The latest update not kept: the path's end if no later one is.
    pending: Option<(f64, f64)>,
    mode3a: BTreeMap<u16, u64>,
    mode_s: BTreeMap<u32, u64>,
}

impl PathBuilder {
    fn new(first: &Fix) -> Self {
        PathBuilder {
            first_ns: first.time_ns,
            last_ns: first.time_ns,
            last_kept_ns: first.time_ns,
            updates: 0,
            points: Vec::new(),
            pending: None,
            mode3a: BTreeMap::new(),
            mode_s: BTreeMap::new(),
        }
    }

    fn push(&mut self, f: &Fix) {
        self.updates += 1;
        self.last_ns = f.time_ns;
        let point = (f.lat_deg, f.lon_deg);
        if self.points.is_empty() || f.time_ns - self.last_kept_ns >= PATH_SPACING_NS {
            self.points.push(point);
            self.last_kept_ns = f.time_ns;
            self.pending = None;
        } else {
            self.pending = Some(point);
        }
        if let Some(c) = f.mode3a {
            *self.mode3a.entry(c).or_insert(0) += 1;
        }
        if let Some(a) = f.mode_s {
            *self.mode_s.entry(a).or_insert(0) += 1;
        }
    }

    fn finish(mut self, track_id: u64) -> TrackPath {
        self.points.extend(self.pending);
        TrackPath {
            track_id,
            first_ns: self.first_ns,
            last_ns: self.last_ns,
            updates: self.updates,
            mode3a: most_frequent(&self.mode3a),
            mode_s: most_frequent(&self.mode_s),
            points: self.points,
        }
    }
}

/// The key with the largest count; the smallest such key on a tie.
fn most_frequent<T: Ord + Copy>(counts: &BTreeMap<T, u64>) -> Option<T> {
    // max_by_key returns the last maximum; iterating in reverse makes that
    // the smallest key.
    counts
        .iter()
        .rev()
        .max_by_key(|(_, n)| **n)
        .map(|(k, _)| *k)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    pub(crate) fn fix(track_id: u64, t_s: f64) -> Fix {
        Fix {
            track_id,
            time_ns: (t_s * 1e9) as i64,
            lat_deg: 50.0 + t_s * 1e-4,
            lon_deg: 9.0,
            alt_m: None,
            cov_enu: [100.0, 0.0, 100.0],
            mode3a: None,
            mode_s: None,
        }
    }

    #[test]
    fn thinning_keeps_first_spaced_and_last() {
        // 4 s updates over 30 s: kept at 0, 12 (first >= 10 s after 0),
        // 24, and the last (28) although it is only 4 s after 24.
        let fixes: Vec<Fix> = (0..8).map(|k| fix(7, 4.0 * k as f64)).collect();
        let p = &track_paths(&fixes)[0];
        assert_eq!(p.updates, 8);
        let times: Vec<f64> = p
            .points
            .iter()
            .map(|(lat, _)| ((lat - 50.0) / 1e-4).round())
            .collect();
        assert_eq!(times, [0.0, 12.0, 24.0, 28.0]);
        assert_eq!((p.first_ns, p.last_ns), (0, 28_000_000_000));
    }

    #[test]
    fn thinning_is_per_track_and_sorted_by_id() {
        // Interleaved tracks: each keeps its own spacing.
        let mut fixes = Vec::new();
        for k in 0..6 {
            fixes.push(fix(9, 5.0 * k as f64));
            fixes.push(fix(2, 5.0 * k as f64 + 1.0));
        }
        let paths = track_paths(&fixes);
        assert_eq!(paths.iter().map(|p| p.track_id).collect::<Vec<_>>(), [2, 9]);
        // 0, 10, 20 kept and 25 as the end.
        assert!(paths.iter().all(|p| p.points.len() == 4 && p.updates == 6));
        // A single update is a one-point path.
        let one = track_paths(&[fix(1, 3.0)]);
        assert_eq!(one[0].points.len(), 1);
    }

    #[test]
    fn codes_are_the_most_frequent_smallest_on_tie() {
        let mut fixes: Vec<Fix> = (0..5).map(|k| fix(1, k as f64)).collect();
        for (f, c) in fixes
            .iter_mut()
            .zip([0o7000, 0o1234, 0o1234, 0o7000, 0o2000])
        {
            f.mode3a = Some(c);
        }
        fixes[4].mode_s = Some(0x3C6A1F);
        let p = &track_paths(&fixes)[0];
        assert_eq!(p.mode3a, Some(0o1234));
        assert_eq!(p.mode_s, Some(0x3C6A1F));
        assert_eq!(most_frequent::<u16>(&BTreeMap::new()), None);
    }

    #[test]
    fn out_inside_the_run_folder_is_refused() {
        let tmp = tempfile::tempdir().unwrap();
        let e = refuse_run_folder(tmp.path(), &tmp.path().join("x.geojson")).unwrap_err();
        assert!(e.to_string().contains("inside the run folder"), "{e}");
        let sub = tmp.path().join("sub");
        std::fs::create_dir(&sub).unwrap();
        assert!(refuse_run_folder(tmp.path(), &sub.join("x.mcap")).is_err());
        assert!(refuse_run_folder(&sub, &tmp.path().join("x.mcap")).is_ok());
        // A missing folder for the output names it.
        let e = refuse_run_folder(&sub, &tmp.path().join("no/x.mcap")).unwrap_err();
        assert!(e.to_string().contains("/no: "), "{e}");
    }
}
