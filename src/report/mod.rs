//! Reports: report.json (CONTRACT.md section 4), report.html, report.md,
//! corrections.json / corrections.csv, and the comparison of two reports
//! or run folders (`diff`). Reads a finished run folder
//! (docs/run-format.md) and the store's sensor descriptions; must not run
//! the tracker or the bias control, and must not write into the run folder.

mod build;
mod charts;
pub mod corrections;
pub mod diff;
pub mod export;
mod html;
mod markdown;
mod model;
pub mod picture;
#[cfg(test)]
pub(crate) mod testdata;
pub mod trend;

use std::collections::BTreeMap;
use std::path::Path;

use crate::run_folder::{self, BIAS_FILE, BIAS_HISTORY_FILE, RESIDUAL_CELLS_FILE};

pub use crate::run_folder::{FileError, HistoryRow, ResidualCell};
pub use model::{Report, REPORT_FORMAT};

/// Why a report could not be built, read or written. Every variant names
/// the file (or the rendering) concerned.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error(transparent)]
    File(#[from] FileError),
    #[error("rendering {what}: {reason}")]
    Render { what: String, reason: String },
}

impl ReportError {
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        FileError::io(path, source).into()
    }
    pub fn parse(file: &str, reason: String) -> Self {
        FileError::parse(file, reason).into()
    }
    pub fn invalid(file: &str, reason: String) -> Self {
        FileError::invalid(file, reason).into()
    }
    pub fn parquet(file: &str, reason: String) -> Self {
        FileError::parquet(file, reason).into()
    }
    pub fn render(what: &str, reason: impl std::fmt::Display) -> Self {
        ReportError::Render {
            what: what.to_string(),
            reason: reason.to_string(),
        }
    }
}

/// Everything the outputs are made from: the report itself plus the
/// history and residual maps the HTML draws.
#[derive(Debug, Clone, PartialEq)]
pub struct RunData {
    pub report: Report,
    /// Sorted by (sensor, time_ns).
    pub history: Vec<HistoryRow>,
    /// Sorted by (sensor, range_min_m, azimuth_min_deg).
    pub cells: Vec<ResidualCell>,
    /// Instrumented range of each sensor whose description gives one
    /// (`max_range_m`), for the site map's coverage circles.
    pub coverage_m: BTreeMap<String, f64>,
    /// Figure 3-1 (`with_picture`), absent without a comparison run.
    pub picture: Option<picture::TrackPicture>,
}

impl RunData {
    /// Adds Figure 3-1 from `without`, a replay of the run's last window
    /// without bias control (`audit` makes one).
    pub fn with_picture(
        mut self,
        run_dir: &Path,
        without: &Path,
        sensors: &[crate::model::Sensor],
    ) -> Result<Self, ReportError> {
        self.picture = picture::load(run_dir, without, sensors)?;
        Ok(self)
    }
}

/// Output choices.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ReportOptions {
    /// Which parameters' corrections are recommended.
    pub rule: corrections::ApplyRule,
}

/// Loads a run folder. `sensors` are the store's sensor descriptions (for
/// names, kinds and sites); sensors missing there are reported without
/// site. When run.json says `"bias_control": false` the bias files may be
/// absent; otherwise each missing file is an error naming it.
pub fn build_report(
    run_dir: &Path,
    sensors: &[crate::model::Sensor],
) -> Result<RunData, ReportError> {
    let run = run_folder::read_run_json(run_dir)?;
    let bias_path = run_dir.join(BIAS_FILE);
    let optional = run.bias_control == Some(false);
    let absent = |p: &Path| optional && !p.exists();
    let bias = if absent(&bias_path) {
        None
    } else {
        Some(run_folder::read_bias_json(run_dir)?)
    };
    let registration = if bias.is_some() {
        crate::registration::RegistrationJson::read(run_dir).map_err(|e| {
            ReportError::invalid(crate::registration::REGISTRATION_FILE, e.to_string())
        })?
    } else {
        None
    };
    let report = build::assemble(
        &run,
        bias.as_ref(),
        registration.as_ref(),
        &bias_path.display().to_string(),
        sensors,
    )?;
    let known = |id: &str| report.sensor(id).is_some();
    let hist_path = run_dir.join(BIAS_HISTORY_FILE);
    let history = if absent(&hist_path) {
        Vec::new()
    } else {
        run_folder::read_history(&hist_path, &known)?
    };
    let cells_path = run_dir.join(RESIDUAL_CELLS_FILE);
    let cells = if absent(&cells_path) {
        Vec::new()
    } else {
        run_folder::read_cells(&cells_path, &known)?
    };
    let coverage_m = sensors
        .iter()
        .filter_map(|s| Some((s.id.clone(), s.max_range_m?)))
        .collect();
    Ok(RunData {
        report,
        history,
        cells,
        coverage_m,
        picture: None,
    })
}

/// Writes report.json, report.html, report.md, corrections.json and
/// corrections.csv into `out_dir` (created if missing), each atomically.
/// Everything is rendered before the first file is written, so a render
/// error leaves no partial set behind.
pub fn write_reports(
    data: &RunData,
    out_dir: &Path,
    opts: &ReportOptions,
) -> Result<(), ReportError> {
    opts.rule.validate()?;
    let json = data.report.to_json_bytes()?;
    let corr = corrections::corrections(&data.report, &opts.rule);
    let corr_json = corrections::to_json_bytes(&corr)?;
    let corr_csv = corrections::to_csv(&corr);
    let html = html::render(data, &corr)?;
    let md = markdown::render(&data.report, &corr);
    std::fs::create_dir_all(out_dir).map_err(|e| ReportError::io(out_dir, e))?;
    withdraw_outputs(out_dir)?;
    let files: [(&str, &[u8]); 5] = [
        ("report.json", &json),
        ("report.html", html.as_bytes()),
        ("report.md", md.as_bytes()),
        ("corrections.json", &corr_json),
        ("corrections.csv", corr_csv.as_bytes()),
    ];
    let manifest = || outputs_manifest(data.report.run_id.as_deref(), &files);
    crate::util::publish_set(out_dir, &files, OUTPUTS_FILE, manifest)
        .map_err(|e| ReportError::io(out_dir, e))
}

/// Written last beside the report files: the run they come from and each
/// file's SHA-256. Without it, or with a file that does not match, the
/// files are not one publication (a failed or interrupted report).
pub const OUTPUTS_FILE: &str = "outputs.json";
pub const OUTPUTS_FORMAT: &str = "radalign.outputs/1";
/// The report files one publication consists of.
pub const PUBLISHED_FILES: [&str; 5] = [
    "report.json",
    "report.html",
    "report.md",
    "corrections.json",
    "corrections.csv",
];

fn outputs_manifest(run_id: Option<&str>, files: &[(&str, &[u8])]) -> Vec<u8> {
    use sha2::{Digest, Sha256};
    let list: Vec<serde_json::Value> = files
        .iter()
        .map(|(name, bytes)| {
            let h = crate::util::hex(&Sha256::digest(bytes));
            serde_json::json!({"name": name, "bytes": bytes.len(), "sha256": h})
        })
        .collect();
    let v = serde_json::json!({
        "format": OUTPUTS_FORMAT,
        "tool": {"name": "radalign", "version": env!("CARGO_PKG_VERSION")},
        "run_id": run_id,
        "files": list,
    });
    let mut out = serde_json::to_vec_pretty(&v).unwrap_or_default();
    out.push(b'\n');
    out
}

/// Removes the previous publication from `out_dir` (its manifest first,
/// then the files it names): an audit that then fails leaves nothing that
/// looks current.
pub fn withdraw_outputs(out_dir: &Path) -> Result<(), ReportError> {
    let ours = |name: &str| name == OUTPUTS_FILE || PUBLISHED_FILES.contains(&name);
    for name in std::iter::once(OUTPUTS_FILE).chain(PUBLISHED_FILES) {
        let p = out_dir.join(name);
        crate::util::remove_file_if_exists(&p).map_err(|e| ReportError::io(&p, e))?;
    }
    // A publication killed between its writes leaves temporary files of
    // these names: debris of this folder's own outputs, nothing else.
    let entries = match crate::util::sorted_dir_entries(out_dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(ReportError::io(out_dir, e)),
    };
    for e in entries {
        let name = e.file_name().to_string_lossy().into_owned();
        let is_file = e.file_type().is_ok_and(|t| t.is_file());
        if is_file && crate::util::temp_target(&name).is_some_and(ours) {
            crate::util::remove_file_if_exists(&e.path())
                .map_err(|err| ReportError::io(&e.path(), err))?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::testdata::{make_run, sensors, write_batch};
    use super::*;
    use std::sync::Arc;

    fn basic() -> (tempfile::TempDir, RunData) {
        let tmp = tempfile::tempdir().unwrap();
        make_run(tmp.path(), "run_basic");
        let data = build_report(tmp.path(), &sensors()).unwrap();
        (tmp, data)
    }

    fn edit_json(path: &Path, f: impl FnOnce(&mut serde_json::Value)) {
        let mut v: serde_json::Value =
            serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap();
        f(&mut v);
        std::fs::write(path, serde_json::to_vec(&v).unwrap()).unwrap();
    }

    #[test]
    fn fixture_is_normalised() {
        let (_t, d) = basic();
        let r = &d.report;
        let ids: Vec<&str> = r.sensors.iter().map(|s| s.id.as_str()).collect();
        assert_eq!(ids, ["R1", "R2", "R3", "R4", "R5"]);
        let groups: Vec<&str> = r.groups.iter().map(|g| g.id.as_str()).collect();
        assert_eq!(groups, ["G1", "G2"]);
        assert_eq!(r.groups[1].sensors, ["R4", "R5"]);
        assert_eq!(
            r.groups[1].weak_links,
            [["R3".to_string(), "R4".to_string()]]
        );
        // bias.json lists R2-R1 with -43.1: turned round, the sign flips.
        assert_eq!((r.pairs[0].a.as_str(), r.pairs[0].b.as_str()), ("R1", "R2"));
        assert_eq!(r.pairs[0].time_difference_ms, Some(43.1));
        let r5 = r.sensor("R5").unwrap();
        assert!(r5.values.range_offset_m.is_none() && !r5.correctable);
        assert_eq!(r5.reason.as_deref(), Some("too few samples"));
        assert_eq!(r.sensor("R3").unwrap().kind.as_deref(), Some("ssr"));
        // history sorted by sensor then time; 48 rows each
        assert_eq!(d.history.len(), 5 * 48);
        assert!(d
            .history
            .windows(2)
            .all(|w| (&w[0].sensor, w[0].time_ns) <= (&w[1].sensor, w[1].time_ns)));
        assert!(d.cells.iter().all(|c| c.range_min_m < c.range_max_m));
        // Further integer counts pass through by name; outcomes are kept.
        assert_eq!(r.input.extra.get("plot_messages"), Some(&214_995));
        assert_eq!(r.tracking.extra.get("merged_tracks"), Some(&12));
        assert_eq!(r.tracking.outcomes.as_ref().unwrap()["gated_out"], 20_000);
    }

    #[test]
    fn empty_run_renders() {
        let tmp = tempfile::tempdir().unwrap();
        make_run(tmp.path(), "run_basic");
        edit_json(&tmp.path().join("run.json"), |v| {
            v["sensors"] = serde_json::json!([]);
            v["tracking"]["associated_fraction"] = 0.0.into();
        });
        use super::testdata::PARQUET_FILES;
        for f in &PARQUET_FILES[..2] {
            std::fs::remove_file(tmp.path().join(f)).unwrap();
        }
        edit_json(&tmp.path().join("run.json"), |v| {
            v["bias_control"] = false.into()
        });
        std::fs::remove_file(tmp.path().join("bias.json")).unwrap();
        let d = build_report(tmp.path(), &[]).unwrap();
        assert!(d.report.sensors.is_empty());
        write_reports(&d, &tmp.path().join("out"), &ReportOptions::default()).unwrap();
        let md = std::fs::read_to_string(tmp.path().join("out/report.md")).unwrap();
        assert!(md.contains("**0 of 0 sensors**"), "{md}");
    }

    #[test]
    fn null_time_range_is_accepted() {
        let tmp = tempfile::tempdir().unwrap();
        make_run(tmp.path(), "run_basic");
        edit_json(&tmp.path().join("run.json"), |v| {
            v["time_range_ns"] = serde_json::Value::Null
        });
        let d = build_report(tmp.path(), &[]).unwrap();
        assert_eq!(d.report.time_range_ns, None);
        assert!(d.report.sensors.iter().all(|s| s.lat_deg.is_none()));
        let out = tmp.path().join("out");
        write_reports(&d, &out, &ReportOptions::default()).unwrap();
        let html = std::fs::read_to_string(out.join("report.html")).unwrap();
        assert!(html.contains("No site positions known"));
    }

    #[test]
    fn output_is_byte_identical_and_path_free() {
        let (t, d) = basic();
        let a = t.path().join("a");
        let b = t.path().join("b");
        write_reports(&d, &a, &ReportOptions::default()).unwrap();
        // A second build from scratch, in another folder, with sensors given
        // in another order.
        let t2 = tempfile::tempdir().unwrap();
        make_run(t2.path(), "run_basic");
        let mut s = sensors();
        s.reverse();
        let d2 = build_report(t2.path(), &s).unwrap();
        write_reports(&d2, &b, &ReportOptions::default()).unwrap();
        for f in [
            "report.json",
            "report.html",
            "report.md",
            "corrections.json",
            "corrections.csv",
        ] {
            let x = std::fs::read(a.join(f)).unwrap();
            assert_eq!(x, std::fs::read(b.join(f)).unwrap(), "{f}");
            let text = String::from_utf8(x).unwrap();
            assert!(
                !text.contains(&*t.path().to_string_lossy()),
                "{f} holds a path"
            );
            assert!(
                !text.contains(&*t2.path().to_string_lossy()),
                "{f} holds a path"
            );
        }
        let back =
            Report::from_json_bytes("x", &std::fs::read(a.join("report.json")).unwrap()).unwrap();
        assert_eq!(back, d.report);
    }

    #[test]
    fn sensors_without_site_are_named_under_the_map() {
        let tmp = tempfile::tempdir().unwrap();
        make_run(tmp.path(), "run_basic");
        let mut s = sensors();
        s.retain(|x| x.id != "R4");
        let d = build_report(tmp.path(), &s).unwrap();
        let corr = corrections::corrections(&d.report, &corrections::ApplyRule::default());
        let html = html::render(&d, &corr).unwrap();
        assert!(html.contains("Not drawn (no site known): R4."));
    }

    #[test]
    fn html_escapes_input_and_is_self_contained() {
        let (_t, d) = basic();
        let corr = corrections::corrections(&d.report, &corrections::ApplyRule::default());
        let html = html::render(&d, &corr).unwrap();
        assert!(html.contains("Lech &lt;Sued&gt; &amp; &quot;Co&quot;"));
        assert!(!html.contains("<Sued>"));
        assert!(!html.contains("<script"));
        assert!(!html.contains("src="), "no external resources");
        assert!(!html.contains("href="), "no links");
        // The only URL is the SVG namespace.
        assert_eq!(
            html.matches("http").count(),
            html.matches("http://www.w3.org/2000/svg").count()
        );
        // one SVG per figure: 4 histories, map, matrix, 2 x 5 residual maps
        assert_eq!(html.matches("<svg").count(), 4 + 2 + 10);
    }

    #[test]
    fn corrections_units_and_threshold() {
        let (_t, d) = basic();
        let rule = corrections::ApplyRule {
            min_weight: 200.0,
            ..Default::default()
        };
        let c = corrections::corrections(&d.report, &rule);
        let r1 = &c.sensors[0];
        assert!(r1.recommended && r1.reason.is_none());
        assert_eq!(r1.range_offset_nm256, Some(85.3 / 7.234375));
        assert_eq!(r1.range_offset_nm256_steps, Some(12));
        assert_eq!(r1.azimuth_bias_acp, Some(0.072 * 16384.0 / 360.0));
        assert_eq!(r1.azimuth_bias_acp_steps, Some(3));
        // R3 weight 190.2 < 200: correctable, but held with the reason.
        let r3 = &c.sensors[2];
        assert!(r3.correctable && !r3.recommended);
        assert!(r3
            .reason
            .as_deref()
            .unwrap()
            .contains("below min_weight 200"));
        assert_eq!(c.sensors[3].reason.as_deref(), Some("loosely coupled"));
        assert_eq!(c.sensors[4].reason.as_deref(), Some("too few samples"));
        let csv = corrections::to_csv(&c);
        let rows: Vec<&str> = csv.lines().filter(|l| !l.starts_with('#')).collect();
        assert_eq!(rows.len(), 6);
        let ncol = rows[0].split(',').count();
        assert!(rows.iter().all(|r| r.split(',').count() == ncol));
        assert!(write_reports(
            &d,
            Path::new("/nonexistent"),
            &ReportOptions {
                rule: corrections::ApplyRule {
                    min_weight: f64::NAN,
                    ..Default::default()
                }
            }
        )
        .is_err());
    }

    #[test]
    fn missing_and_corrupt_inputs_name_the_file() {
        for (file, what) in [
            ("run.json", "missing"),
            ("bias.json", "missing"),
            ("bias_history.parquet", "missing"),
            ("residual_cells.parquet", "missing"),
            ("run.json", "corrupt"),
            ("bias.json", "corrupt"),
            ("residual_cells.parquet", "corrupt"),
        ] {
            let tmp = tempfile::tempdir().unwrap();
            make_run(tmp.path(), "run_basic");
            let p = tmp.path().join(file);
            if what == "missing" {
                std::fs::remove_file(&p).unwrap();
            } else {
                std::fs::write(&p, b"{\"format\": \"radalign.").unwrap();
            }
            let e = build_report(tmp.path(), &[]).unwrap_err().to_string();
            assert!(e.contains(file), "{file} {what}: {e}");
        }
    }

    #[test]
    fn newer_formats_are_refused_with_version() {
        for (file, fmt) in [
            ("run.json", "radalign.run/2"),
            ("bias.json", "radalign.bias/7"),
        ] {
            let tmp = tempfile::tempdir().unwrap();
            make_run(tmp.path(), "run_basic");
            edit_json(&tmp.path().join(file), |v| v["format"] = fmt.into());
            let e = build_report(tmp.path(), &[]).unwrap_err();
            assert!(
                matches!(e, ReportError::File(FileError::NewerFormat { .. })),
                "{e}"
            );
            assert!(e.to_string().contains(fmt), "{e}");
        }
    }

    #[test]
    fn inconsistent_bias_json_is_an_error() {
        type Edit = fn(&mut serde_json::Value);
        let cases: [(&str, Edit); 6] = [
            ("is not among run.json", |v| {
                v["sensors"][0]["id"] = "R9".into()
            }),
            ("names unknown", |v| v["pairs"][0]["b"] = "R9".into()),
            ("listed twice", |v| {
                let p = v["pairs"][1].clone();
                v["pairs"].as_array_mut().unwrap().push(p)
            }),
            ("whose group is G2", |v| {
                v["sensors"][0]["group"] = "G2".into()
            }),
            ("correctable but has no estimate", |v| {
                v["sensors"][4]["correctable"] = true.into()
            }),
            ("not valid JSON", |v| {
                v["sensors"][0]["range_offset_m"] = "85".into()
            }),
        ];
        for (want, edit) in cases {
            let tmp = tempfile::tempdir().unwrap();
            make_run(tmp.path(), "run_basic");
            edit_json(&tmp.path().join("bias.json"), edit);
            let e = build_report(tmp.path(), &[]).unwrap_err().to_string();
            assert!(e.contains("bias.json") && e.contains(want), "{want}: {e}");
        }
    }

    fn sigma_columns(n: usize) -> Vec<(&'static str, arrow_array::ArrayRef)> {
        [
            "range_offset_sigma_m",
            "range_gain_sigma_ppm",
            "azimuth_bias_sigma_deg",
            "time_offset_sigma_ms",
        ]
        .into_iter()
        .map(|c| {
            (
                c,
                Arc::new(arrow_array::Float64Array::from(vec![1.0; n])) as arrow_array::ArrayRef,
            )
        })
        .collect()
    }

    #[test]
    fn non_finite_parquet_values_are_rejected() {
        use arrow_array::{ArrayRef, Float64Array, StringArray, TimestampNanosecondArray};
        let tmp = tempfile::tempdir().unwrap();
        make_run(tmp.path(), "run_basic");
        write_batch(
            &tmp.path().join("bias_history.parquet"),
            vec![
                (
                    "time_ns",
                    Arc::new(TimestampNanosecondArray::from(vec![1i64, 2]).with_timezone("UTC"))
                        as ArrayRef,
                ),
                ("sensor", Arc::new(StringArray::from(vec!["R1", "R1"]))),
                (
                    "range_offset_m",
                    Arc::new(Float64Array::from(vec![1.0, f64::NAN])),
                ),
                (
                    "range_gain_ppm",
                    Arc::new(Float64Array::from(vec![None, Some(1.0)])),
                ),
                (
                    "azimuth_bias_deg",
                    Arc::new(Float64Array::from(vec![0.0, 0.0])),
                ),
                (
                    "time_offset_ms",
                    Arc::new(Float64Array::from(vec![0.0, 0.0])),
                ),
            ]
            .into_iter()
            .chain(sigma_columns(2))
            .collect(),
        );
        let e = build_report(tmp.path(), &[]).unwrap_err().to_string();
        assert!(
            e.contains("bias_history.parquet")
                && e.contains("range_offset_m")
                && e.contains("row 1"),
            "{e}"
        );
        // A wrong column type is an error too, not a panic.
        write_batch(
            &tmp.path().join("bias_history.parquet"),
            vec![
                (
                    "time_ns",
                    Arc::new(StringArray::from(vec!["x"])) as ArrayRef,
                ),
                ("sensor", Arc::new(StringArray::from(vec!["R1"]))),
                ("range_offset_m", Arc::new(Float64Array::from(vec![1.0]))),
                ("range_gain_ppm", Arc::new(Float64Array::from(vec![1.0]))),
                ("azimuth_bias_deg", Arc::new(Float64Array::from(vec![0.0]))),
                ("time_offset_ms", Arc::new(Float64Array::from(vec![0.0]))),
            ]
            .into_iter()
            .chain(sigma_columns(1))
            .collect(),
        );
        let e = build_report(tmp.path(), &[]).unwrap_err().to_string();
        assert!(e.contains("time_ns") && e.contains("timestamp"), "{e}");
    }

    #[test]
    fn report_validation_rejects_non_finite_and_unsorted() {
        let (_t, d) = basic();
        let mut r = d.report.clone();
        r.sensors[0].values.range_gain_ppm = Some(f64::INFINITY);
        assert!(r
            .to_json_bytes()
            .unwrap_err()
            .to_string()
            .contains("range_gain_ppm"));
        let mut r = d.report.clone();
        r.sensors.swap(0, 1);
        assert!(r.validate("x").unwrap_err().to_string().contains("sorted"));
        let mut r = d.report.clone();
        r.pairs.swap(0, 1);
        assert!(r.validate("x").unwrap_err().to_string().contains("sorted"));
    }

    #[test]
    fn run_without_bias_control_reports_nulls() {
        let tmp = tempfile::tempdir().unwrap();
        make_run(tmp.path(), "run_basic");
        edit_json(&tmp.path().join("run.json"), |v| {
            v["bias_control"] = false.into()
        });
        for f in [
            "bias.json",
            "bias_history.parquet",
            "residual_cells.parquet",
        ] {
            std::fs::remove_file(tmp.path().join(f)).unwrap();
        }
        let d = build_report(tmp.path(), &sensors()).unwrap();
        assert!(d.report.groups.is_empty() && d.report.pairs.is_empty());
        assert!(d
            .report
            .sensors
            .iter()
            .all(|s| !s.correctable && s.estimates().iter().all(|e| e.1.is_none())));
        let out = tmp.path().join("out");
        write_reports(&d, &out, &ReportOptions::default()).unwrap();
        let html = std::fs::read_to_string(out.join("report.html")).unwrap();
        assert!(html.contains("No estimate history") && html.contains("No residual cells"));
    }
}
