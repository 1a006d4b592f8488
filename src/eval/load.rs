//! Loading of the two inputs of the evaluation: the simulator's
//! `truth_tracks.parquet` and the replay's `tracks.parquet`, projected to the
//! columns the metrics need, through the run folder's checked column
//! reader. Reads files only; computes nothing.

use std::collections::BTreeMap;
use std::path::Path;

use super::groups::FormationSplit;
use super::EvalError;
use crate::run_folder::tables::tracks;
use crate::run_folder::{for_each_batch, FileError};

/// One truth sample of one target (1 Hz in the simulator's output).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthSample {
    pub time_ns: i64,
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub alt_m: f64,
    pub vel_east_mps: f64,
    pub vel_north_mps: f64,
    pub turning: bool,
    /// Whether the target replies to secondary radars (has a Mode 3/A code
    /// or a Mode S address).
    pub transponder: bool,
}

/// One track update as the replay wrote it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackSample {
    pub time_ns: i64,
    pub lat_deg: f64,
    pub lon_deg: f64,
    /// Velocity in the system plane (grid east, grid north).
    pub vx_mps: f64,
    pub vy_mps: f64,
    pub mode_turn: f64,
    pub confirmed: bool,
    /// The track's height, its sigma and its source (`alt_source`).
    pub alt_m: Option<f64>,
    pub alt_sigma_m: Option<f64>,
    pub alt_source: HeightSourceTag,
    /// Position covariance in the system plane (m², `p_xx`, `p_xy`, `p_yy`).
    pub p_pos: [f64; 3],
    /// Aircraft the tracker says the track holds.
    pub group_size: u16,
}

/// A track height's source as the tracks table names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum HeightSourceTag {
    None,
    Geometric,
    Radar3d,
    ModeC,
}

impl HeightSourceTag {
    fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "none" => HeightSourceTag::None,
            "geometric" => HeightSourceTag::Geometric,
            "radar_3d" => HeightSourceTag::Radar3d,
            "mode_c" => HeightSourceTag::ModeC,
            _ => return None,
        })
    }

    pub fn label(self) -> &'static str {
        match self {
            HeightSourceTag::None => "none",
            HeightSourceTag::Geometric => "geometric",
            HeightSourceTag::Radar3d => "radar_3d",
            HeightSourceTag::ModeC => "mode_c",
        }
    }
}

/// Truth samples grouped by target id, each sorted by time.
pub fn load_truth(path: &Path) -> Result<BTreeMap<u32, Vec<TruthSample>>, EvalError> {
    let mut out: BTreeMap<u32, Vec<TruthSample>> = BTreeMap::new();
    for_each_batch(path, |b| {
        let id = b.col("target_id")?;
        // The simulator's truth is in integer ns, not a typed instant.
        let t = b.col("time_ns")?;
        let turning = b.bools("turning")?;
        let (lat, lon, alt) = (b.col("lat_deg")?, b.col("lon_deg")?, b.col("alt_m")?);
        let (ve, vn) = (b.col("vel_east_mps")?, b.col("vel_north_mps")?);
        let (m3a, ms) = (b.col("mode3a")?, b.col("mode_s")?);
        for i in 0..b.rows() {
            let target = u32::try_from(id.u64(i)?).map_err(|_| {
                FileError::parquet(
                    b.file,
                    format!("row {}: target_id beyond 32 bits", b.first_row + i),
                )
            })?;
            out.entry(target).or_default().push(TruthSample {
                time_ns: t.i64(i)?,
                lat_deg: lat.f64(i)?,
                lon_deg: lon.f64(i)?,
                alt_m: alt.f64(i)?,
                vel_east_mps: ve.f64(i)?,
                vel_north_mps: vn.f64(i)?,
                turning: turning.value(i),
                transponder: m3a.opt_mode3a(i)?.is_some() || ms.opt_mode_s(i)?.is_some(),
            });
        }
        Ok::<(), EvalError>(())
    })?;
    for v in out.values_mut() {
        v.sort_by_key(|s| s.time_ns);
    }
    Ok(out)
}

/// Track updates grouped by track id, each sorted by time.
pub fn load_tracks(path: &Path) -> Result<BTreeMap<u64, Vec<TrackSample>>, EvalError> {
    let mut out: BTreeMap<u64, Vec<TrackSample>> = BTreeMap::new();
    for_each_batch(path, |b| {
        let id = b.col(tracks::TRACK_ID)?;
        let t = b.col(tracks::TIME_NS)?;
        let confirmed = b.bools(tracks::CONFIRMED)?;
        let (lat, lon) = (b.col(tracks::LAT_DEG)?, b.col(tracks::LON_DEG)?);
        let (vx, vy) = (b.col(tracks::VX_MPS)?, b.col(tracks::VY_MPS)?);
        let turn = b.col(tracks::MODE_TURN)?;
        let (alt, alt_sigma) = (b.col(tracks::ALT_M)?, b.col(tracks::ALT_SIGMA_M)?);
        let source = b.col(tracks::ALT_SOURCE)?;
        let group = b.col(tracks::GROUP_SIZE)?;
        let (pxx, pxy, pyy) = (
            b.col(tracks::P_XX)?,
            b.col(tracks::P_XY)?,
            b.col(tracks::P_YY)?,
        );
        for i in 0..b.rows() {
            let tag = source.str(i)?;
            let alt_source = HeightSourceTag::parse(tag).ok_or_else(|| {
                FileError::parquet(
                    b.file,
                    format!("row {}: unknown alt_source {tag:?}", b.first_row + i),
                )
            })?;
            out.entry(id.u64(i)?).or_default().push(TrackSample {
                time_ns: t.time_ns(i)?,
                lat_deg: lat.f64(i)?,
                lon_deg: lon.f64(i)?,
                vx_mps: vx.f64(i)?,
                vy_mps: vy.f64(i)?,
                mode_turn: turn.f64(i)?,
                confirmed: confirmed.value(i),
                alt_m: alt.opt_f64(i)?,
                alt_sigma_m: alt_sigma.opt_f64(i)?,
                alt_source,
                p_pos: [pxx.f64(i)?, pxy.f64(i)?, pyy.f64(i)?],
                group_size: u16::try_from(group.u64(i)?).map_err(|_| {
                    FileError::parquet(
                        b.file,
                        format!("row {}: group_size beyond 16 bits", b.first_row + i),
                    )
                })?,
            });
        }
        Ok::<(), EvalError>(())
    })?;
    for v in out.values_mut() {
        v.sort_by_key(|s| s.time_ns);
    }
    Ok(out)
}

/// An input error naming the file.
pub(super) fn input_error(file: &Path, reason: String) -> EvalError {
    EvalError::Input {
        file: file.display().to_string(),
        reason,
    }
}

/// A simulator `truth.json`, parsed.
pub(super) fn read_truth_json(truth_json: &Path) -> Result<serde_json::Value, EvalError> {
    let err = |reason: String| input_error(truth_json, reason);
    let text = std::fs::read_to_string(truth_json).map_err(|e| err(e.to_string()))?;
    serde_json::from_str(&text).map_err(|e| err(e.to_string()))
}

/// The formation splits of a simulator `truth.json` (its
/// `formation_events` with change `split`; none when it has no events).
pub fn load_formation_splits(truth_json: &Path) -> Result<Vec<FormationSplit>, EvalError> {
    let err = |reason: String| input_error(truth_json, reason);
    let doc = read_truth_json(truth_json)?;
    let Some(events) = doc.get("formation_events").and_then(|v| v.as_array()) else {
        return Ok(Vec::new());
    };
    let start = doc
        .get("start_time_ns")
        .and_then(|v| v.as_i64())
        .ok_or_else(|| err("formation_events without a start_time_ns".into()))?;
    let mut out = Vec::new();
    for (k, e) in events.iter().enumerate() {
        if e.get("change").and_then(|v| v.as_str()) != Some("split") {
            continue;
        }
        let field = |name: &str| {
            e.get(name)
                .and_then(|v| v.as_f64())
                .ok_or_else(|| err(format!("formation_events[{k}]: no number {name:?}")))
        };
        out.push(FormationSplit {
            wingman: field("aircraft")? as u32,
            leader: field("formation")? as u32,
            time_ns: start + (field("time_s")? * 1e9).round() as i64,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn formation_splits_are_read_at_their_absolute_time() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("truth.json");
        std::fs::write(
            &p,
            r#"{"start_time_ns": 1000000000000, "formation_events": [
                {"time_s": 0, "aircraft": 7, "formation": 7, "change": "leads"},
                {"time_s": 12.5, "aircraft": 8, "formation": 7, "change": "split"}]}"#,
        )
        .unwrap();
        let s = load_formation_splits(&p).unwrap();
        assert_eq!(
            s,
            vec![FormationSplit {
                wingman: 8,
                leader: 7,
                time_ns: 1_012_500_000_000
            }]
        );
        std::fs::write(&p, r#"{"start_time_ns": 5}"#).unwrap();
        assert!(load_formation_splits(&p).unwrap().is_empty());
        std::fs::write(&p, r#"{"formation_events": []}"#).unwrap();
        let e = load_formation_splits(&p).unwrap_err().to_string();
        assert!(
            e.contains("truth.json") && e.contains("start_time_ns"),
            "{e}"
        );
    }
}
