//! The export's input: a run folder read through the report's readers
//! (`run` for the JSON files, `columns` for tracks.parquet), checked, into
//! a `Night`. The covariances are turned from the system plane into local
//! ENU here, so the writers never see the plane.

use std::collections::BTreeMap;
use std::path::Path;

use nalgebra::Matrix2;
use serde::Deserialize;

use super::{Fix, Night, Site};
use crate::geo::SystemPlane;
use crate::report::ReportError;
use crate::run_folder::for_each_batch;
use crate::run_folder::tables::tracks;
use crate::run_folder::TRACKS_FILE;
use crate::run_folder::{load_sensors, read_bias_json, read_run_json, sensors_path_from_run};

/// The column of the update times: Timestamp(ns, "UTC").
const TIME_COLUMN: &str = tracks::TIME_NS;

pub(super) fn load(run_dir: &Path) -> Result<Night, ReportError> {
    if !run_dir.is_dir() {
        return Err(ReportError::invalid(
            &run_dir.display().to_string(),
            "no such run folder".to_string(),
        ));
    }
    let run = read_run_json(run_dir)?;
    let plane = system_plane(run_dir)?;
    let sites = load_sites(run_dir)?;
    let fixes = read_confirmed(&run_dir.join(TRACKS_FILE), &plane)?;
    let start_ns = start_time(run.time_range_ns, &fixes);
    Ok(Night {
        run_id: run.run_id,
        start_ns,
        sites,
        fixes,
    })
}

/// The data start, or the first fix if that is earlier (or the run has no
/// time range); 0 for an empty run.
fn start_time(time_range_ns: Option<[i64; 2]>, fixes: &[Fix]) -> i64 {
    let first_fix = fixes.iter().map(|f| f.time_ns).min();
    match (time_range_ns.map(|r| r[0]), first_fix) {
        (Some(a), Some(b)) => a.min(b),
        (a, b) => a.or(b).unwrap_or(0),
    }
}

#[derive(Deserialize)]
struct PlaneCentre {
    lat_deg: f64,
    lon_deg: f64,
}

#[derive(Deserialize)]
struct RunPlane {
    system_plane: Option<PlaneCentre>,
}

/// The system plane the track covariances are on. `RunJson` leaves the
/// member out, so it is read here beside it (run.json is small).
fn system_plane(run_dir: &Path) -> Result<SystemPlane, ReportError> {
    let path = run_dir.join("run.json");
    let file = path.display().to_string();
    let bytes = std::fs::read(&path).map_err(|e| ReportError::io(&path, e))?;
    let run: RunPlane =
        serde_json::from_slice(&bytes).map_err(|e| ReportError::parse(&file, e.to_string()))?;
    let c = run.system_plane.ok_or_else(|| {
        ReportError::invalid(
            &file,
            "no system_plane: the track covariances cannot be placed".to_string(),
        )
    })?;
    let ok = c.lat_deg.is_finite()
        && c.lon_deg.is_finite()
        && c.lat_deg.abs() < 90.0
        && c.lon_deg.abs() <= 180.0;
    if !ok {
        return Err(ReportError::invalid(
            &file,
            format!(
                "system_plane ({}, {}) is not a latitude/longitude",
                c.lat_deg, c.lon_deg
            ),
        ));
    }
    Ok(SystemPlane::new(c.lat_deg, c.lon_deg))
}

/// The run's sensors with their bias-control group (none without
/// bias.json, as under `--no-bias`).
fn load_sites(run_dir: &Path) -> Result<Vec<Site>, ReportError> {
    let path = sensors_path_from_run(run_dir)?.ok_or_else(|| {
        ReportError::invalid(
            &run_dir.display().to_string(),
            "holds no sensors.json and its run.json records no store".to_string(),
        )
    })?;
    let sensors = load_sensors(&path)?;
    let groups: BTreeMap<String, String> = if run_dir.join("bias.json").is_file() {
        read_bias_json(run_dir)?
            .sensors
            .into_iter()
            .filter_map(|s| Some((s.id, s.group?)))
            .collect()
    } else {
        BTreeMap::new()
    };
    Ok(sensors
        .into_iter()
        .map(|s| Site {
            group: groups.get(&s.id).cloned(),
            id: s.id,
            name: s.name,
            kind: s.kind,
            lat_deg: s.lat_deg,
            lon_deg: s.lon_deg,
            alt_m: s.alt_m,
            max_range_m: s.max_range_m,
        })
        .collect())
}

/// Every confirmed update of tracks.parquet, sorted by (time, track id).
fn read_confirmed(path: &Path, plane: &SystemPlane) -> Result<Vec<Fix>, ReportError> {
    let mut fixes = Vec::new();
    for_each_batch(path, |b| {
        let confirmed = b.bools(tracks::CONFIRMED)?;
        let time = b.col(TIME_COLUMN)?;
        let (mode3a, mode_s) = (b.col(tracks::MODE3A)?, b.col(tracks::MODE_S)?);
        let track_id = b.col(tracks::TRACK_ID)?;
        let lat = b.col(tracks::LAT_DEG)?;
        let lon = b.col(tracks::LON_DEG)?;
        let alt = b.col(tracks::ALT_M)?;
        let (pxx, pxy, pyy) = (
            b.col(tracks::P_XX)?,
            b.col(tracks::P_XY)?,
            b.col(tracks::P_YY)?,
        );
        for r in 0..b.rows() {
            if !confirmed.value(r) {
                continue;
            }
            let row_err = |what: String| {
                ReportError::parquet(b.file, format!("row {}: {what}", b.first_row + r))
            };
            let (lat_deg, lon_deg) = (lat.f64(r)?, lon.f64(r)?);
            if lat_deg.abs() > 90.0 || lon_deg.abs() > 180.0 {
                return Err(row_err(format!(
                    "({lat_deg}, {lon_deg}) is not a latitude/longitude"
                )));
            }
            let p = [pxx.f64(r)?, pxy.f64(r)?, pyy.f64(r)?];
            let cov_enu = enu_covariance(plane, lat_deg, lon_deg, p)
                .ok_or_else(|| row_err(format!("position covariance {p:?} is not one")))?;
            fixes.push(Fix {
                track_id: track_id.u64(r)?,
                time_ns: time.time_ns(r)?,
                lat_deg,
                lon_deg,
                alt_m: alt.opt_f64(r)?,
                cov_enu,
                mode3a: mode3a.opt_mode3a(r)?,
                mode_s: mode_s.opt_mode_s(r)?,
            });
        }
        Ok(())
    })?;
    // Stable: updates of one track at one time keep file order.
    fixes.sort_by_key(|f| (f.time_ns, f.track_id));
    Ok(fixes)
}

/// The plane covariance `p` = (xx, xy, yy) at a point as local ENU
/// (ee, en, nn): P_enu = J^-1 P J^-T with J = d(plane)/d(ENU). The plane
/// is conformal, so J is a scale (up to 1.006 at 1000 km from the centre)
/// times the grid convergence, a rotation of up to ~10 degrees across a
/// 2000 km network that would otherwise turn every error ellipse. None when
/// `p` has a negative variance or J cannot be inverted.
pub(super) fn enu_covariance(
    plane: &SystemPlane,
    lat_deg: f64,
    lon_deg: f64,
    p: [f64; 3],
) -> Option<[f64; 3]> {
    if p[0] < 0.0 || p[2] < 0.0 {
        return None;
    }
    let j_inv = plane
        .plane_jacobian_from_enu(lat_deg, lon_deg)
        .try_inverse()?;
    let m = j_inv * Matrix2::new(p[0], p[1], p[1], p[2]) * j_inv.transpose();
    let out = [m[(0, 0)], 0.5 * (m[(0, 1)] + m[(1, 0)]), m[(1, 1)]];
    out.iter().all(|v| v.is_finite()).then_some(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use arrow_array::{
        ArrayRef, BooleanArray, Float64Array, Int64Array, StringArray, TimestampNanosecondArray,
        UInt16Array, UInt32Array, UInt64Array,
    };
    use std::sync::Arc;

    fn back_to_plane(plane: &SystemPlane, lat: f64, lon: f64, e: [f64; 3]) -> [f64; 3] {
        let j = plane.plane_jacobian_from_enu(lat, lon);
        let m = j * Matrix2::new(e[0], e[1], e[1], e[2]) * j.transpose();
        [m[(0, 0)], m[(0, 1)], m[(1, 1)]]
    }

    #[test]
    fn covariance_at_the_centre_is_unchanged() {
        let plane = SystemPlane::new(50.0, 10.0);
        let e = enu_covariance(&plane, 50.0, 10.0, [400.0, 30.0, 100.0]).unwrap();
        for (a, b) in e.iter().zip([400.0, 30.0, 100.0]) {
            assert!((a - b).abs() < 1e-6, "{e:?}");
        }
    }

    #[test]
    fn covariance_is_turned_by_the_grid_convergence() {
        // 8 degrees of longitude east of the centre at 50 N: the plane's
        // north is turned ~6 degrees against true north there.
        let plane = SystemPlane::new(50.0, 10.0);
        let p = [10_000.0, 0.0, 100.0];
        let e = enu_covariance(&plane, 50.0, 18.0, p).unwrap();
        // An ellipse along the plane's x axis is not along east in ENU.
        let angle = 0.5 * (2.0 * e[1]).atan2(e[0] - e[2]);
        assert!(angle.to_degrees().abs() > 4.0, "{e:?}");
        // Variance is only scaled (k^2 < 1.01 here), never lost.
        let tr = (e[0] + e[2]) / (p[0] + p[2]);
        assert!((0.98..=1.0).contains(&tr), "{tr}");
        // J P_enu J^T gives the plane covariance back.
        let back = back_to_plane(&plane, 50.0, 18.0, e);
        for (a, b) in back.iter().zip(p) {
            assert!((a - b).abs() < 1e-6 * p[0], "{back:?}");
        }
    }

    #[test]
    fn negative_variance_is_not_a_covariance() {
        let plane = SystemPlane::new(50.0, 10.0);
        assert!(enu_covariance(&plane, 50.0, 10.0, [-1.0, 0.0, 1.0]).is_none());
    }

    /// Three rows of tracks.parquet (the last unconfirmed) with the given
    /// time and code columns.
    fn write_tracks(path: &Path, time: ArrayRef, p_xx: f64, mode3a: ArrayRef, mode_s: ArrayRef) {
        let f = |v: Vec<f64>| Arc::new(Float64Array::from(v)) as ArrayRef;
        crate::report::testdata::write_batch(
            path,
            vec![
                ("track_id", Arc::new(UInt64Array::from(vec![5u64, 5, 4]))),
                ("time_ns", time),
                ("lat_deg", f(vec![50.0, 50.1, 50.2])),
                ("lon_deg", f(vec![10.0, 10.1, 10.2])),
                (
                    "alt_m",
                    Arc::new(Float64Array::from(vec![Some(9000.0), None, Some(1.0)])),
                ),
                ("p_xx", f(vec![p_xx, 100.0, 100.0])),
                ("p_xy", f(vec![0.0, 0.0, 0.0])),
                ("p_yy", f(vec![100.0, 100.0, 100.0])),
                (
                    "confirmed",
                    Arc::new(BooleanArray::from(vec![true, true, false])),
                ),
                ("mode3a", mode3a),
                ("mode_s", mode_s),
            ],
        );
    }

    /// The layout the replay writes now: Timestamp(ns, "UTC"), nullable
    /// alt_m, codes as strings.
    fn write_typed(path: &Path, p_xx: f64, mode3a: &str) {
        let t = TimestampNanosecondArray::from(vec![3_000, 1_000, 2_000]).with_timezone("UTC");
        write_tracks(
            path,
            Arc::new(t),
            p_xx,
            Arc::new(StringArray::from(vec![Some(mode3a), None, None])),
            Arc::new(StringArray::from(vec![Some("3C6A1F"), None, None])),
        );
    }

    fn read(path: &Path) -> Result<Vec<Fix>, ReportError> {
        read_confirmed(path, &SystemPlane::new(50.0, 10.0))
    }

    #[test]
    fn reads_timestamps_nullable_heights_and_only_confirmed_updates() {
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("tracks.parquet");
        write_typed(&path, 100.0, "7700");
        let typed = read(&path).unwrap();
        // Unconfirmed row 2 left out, the rest in time order.
        assert_eq!(
            typed.iter().map(|f| f.time_ns).collect::<Vec<_>>(),
            [1_000, 3_000]
        );
        assert_eq!(typed[0].alt_m, None);
        assert_eq!(typed[1].alt_m, Some(9000.0));
        assert_eq!(typed[1].mode3a, Some(0o7700));
        assert_eq!(typed[1].mode_s, Some(0x3C6A1F));
    }

    #[test]
    fn bad_values_name_file_column_and_row() {
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("tracks.parquet");
        write_typed(&path, f64::NAN, "1234");
        let e = read(&path).unwrap_err().to_string();
        assert!(
            e.contains("tracks.parquet") && e.contains("p_xx") && e.contains("row 0"),
            "{e}"
        );
        write_typed(&path, -4.0, "1234");
        let e = read(&path).unwrap_err().to_string();
        assert!(e.contains("row 0") && e.contains("covariance"), "{e}");
        write_typed(&path, 100.0, "7800");
        let e = read(&path).unwrap_err().to_string();
        assert!(e.contains("mode3a") && e.contains("7800"), "{e}");
        // Integer codes (the plot store's form) are range-checked too.
        write_tracks(
            &path,
            Arc::new(
                TimestampNanosecondArray::from(vec![3_000, 1_000, 2_000]).with_timezone("UTC"),
            ),
            100.0,
            Arc::new(UInt16Array::from(vec![Some(0o10000), None, None])),
            Arc::new(UInt32Array::from(vec![None, None, None])),
        );
        let e = read(&path).unwrap_err().to_string();
        assert!(e.contains("mode3a") && e.contains("4-digit octal"), "{e}");
        // Integer times are not the replay's layout.
        write_tracks(
            &path,
            Arc::new(Int64Array::from(vec![3_000, 1_000, 2_000])),
            100.0,
            Arc::new(StringArray::from(vec![Some("1234"), None, None])),
            Arc::new(UInt32Array::from(vec![None, None, None])),
        );
        let e = read(&path).unwrap_err().to_string();
        assert!(e.contains("time_ns") && e.contains("timestamp"), "{e}");
        std::fs::write(&path, b"PAR1 not really").unwrap();
        let e = read(&path).unwrap_err().to_string();
        assert!(e.contains("tracks.parquet"), "{e}");
    }

    #[test]
    fn start_is_the_earlier_of_data_start_and_first_fix() {
        let f = |t| Fix {
            track_id: 1,
            time_ns: t,
            lat_deg: 0.0,
            lon_deg: 0.0,
            alt_m: None,
            cov_enu: [1.0, 0.0, 1.0],
            mode3a: None,
            mode_s: None,
        };
        assert_eq!(start_time(Some([5, 9]), &[f(7)]), 5);
        assert_eq!(start_time(Some([8, 9]), &[f(7)]), 7);
        assert_eq!(start_time(None, &[f(7)]), 7);
        assert_eq!(start_time(Some([5, 9]), &[]), 5);
        assert_eq!(start_time(None, &[]), 0);
    }
}
