//! `radalign ingest` then `radalign replay` on a synthetic recording: the
//! run folder's files, byte-identical across runs, the time window, and a
//! bad config file.

mod track_support;

use std::path::Path;
use std::process::Command;

use radalign::model::{format_mode3a, format_mode_s, PlotMsg};
use radalign_testkit::{Fixture, FixtureOptions};
use track_support::*;

const BIN: &str = env!("CARGO_BIN_EXE_radalign");

fn scenario() -> Scenario {
    let mut targets = Vec::new();
    for k in 0..5 {
        let mut t = Target::straight(
            (-50_000.0 + 20_000.0 * k as f64, 30_000.0),
            120.0 + 15.0 * k as f64,
            220.0,
            200.0,
        );
        t.mode_s = Some(0x4A0000 + k);
        t.mode3a = Some(0o3000 + k as u16);
        targets.push(t);
    }
    generate(
        three_sensors(),
        targets,
        &GenOptions {
            duration_s: 200.0,
            clutter_per_scan: 20,
            ..Default::default()
        },
    )
}

fn write_mcap(sc: &Scenario, path: &Path) {
    let mut f = Fixture::new(std::io::Cursor::new(Vec::new()), FixtureOptions::default());
    for s in &sc.sensors {
        f.sensor(s, T0_NS as u64);
    }
    for g in &sc.plots {
        let p = &g.plot;
        let msg = PlotMsg {
            sensor: Some(sc.sensors[p.sensor as usize].id.clone()),
            time_ns: p.time_ns,
            range_m: p.range_m,
            azimuth_deg: p.azimuth_deg,
            height_m: p.height_m,
            elevation_deg: None,
            mode3a: p.mode3a.map(format_mode3a),
            mode_s: p.mode_s.map(format_mode_s),
        };
        f.plot(&msg, p.time_ns as u64);
    }
    std::fs::write(path, f.finish().into_inner()).unwrap();
}

fn radalign(args: &[&str]) -> std::process::Output {
    Command::new(BIN).args(args).output().unwrap()
}

/// The scenario recorded into `dir/rec.mcap` and ingested into
/// `dir/store`; returns the store.
fn ingested(sc: &Scenario, dir: &Path) -> std::path::PathBuf {
    let rec = dir.join("rec.mcap");
    write_mcap(sc, &rec);
    let store = dir.join("store");
    let o = radalign(&[
        "ingest",
        "--store",
        store.to_str().unwrap(),
        rec.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    store
}

fn run_json(dir: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dir.join("run.json")).unwrap()).unwrap()
}

#[test]
fn ingest_then_replay_twice_gives_identical_run_folders() {
    let sc = scenario();
    let dir = tempfile::tempdir().unwrap();
    let store = ingested(&sc, dir.path());
    let runs: Vec<_> = ["run1", "run2"]
        .iter()
        .map(|r| dir.path().join(r))
        .collect();
    for r in &runs {
        let o = radalign(&[
            "replay",
            "--store",
            store.to_str().unwrap(),
            "--out",
            r.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    for f in [
        "tracks.parquet",
        "associations.parquet",
        "residuals.parquet",
        "run.json",
        "bias.json",
        "bias_history.parquet",
        "residual_cells.parquet",
    ] {
        let a = std::fs::read(runs[0].join(f)).unwrap();
        let b = std::fs::read(runs[1].join(f)).unwrap();
        assert!(a == b, "{f} differs between runs");
    }
    let j = run_json(&runs[0]);
    assert_eq!(j["format"], "radalign.run/1");
    assert_eq!(j["tool"]["name"], "radalign");
    assert_eq!(j["bias_control"], true);
    assert_eq!(j["config"]["bias_feedback"], true);
    assert_eq!(j["store_manifest_sha256"].as_str().unwrap().len(), 64);
    assert_eq!(
        j["tracking"]["plots"].as_u64().unwrap() as usize,
        sc.plots.len()
    );
    assert_eq!(
        j["input"]["plots"].as_u64().unwrap() as usize,
        sc.plots.len()
    );
    assert_eq!(
        j["tracking"]["confirmed_tracks"].as_u64().unwrap(),
        5,
        "{j}"
    );
    assert_eq!(j["sensors"].as_array().unwrap().len(), 3);
    assert_eq!(j["config"]["tracker"]["gate_chi2"], 35.0);
    let tr = j["time_range_ns"].as_array().unwrap();
    assert!(tr[0].as_i64().unwrap() >= T0_NS && tr[1].as_i64().unwrap() <= T0_NS + 200_000_000_000);
    // Nothing but the outputs in the run folder.
    let names = |d: &Path| -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    };
    assert_eq!(
        names(&runs[0]),
        [
            "associations.parquet",
            "bias.json",
            "bias_history.parquet",
            "registration.json",
            "residual_cells.parquet",
            "residuals.parquet",
            "run.json",
            "sensors.json",
            "tracks.parquet"
        ]
    );
    // Without bias control: the tracker's files only.
    let nb = dir.path().join("nobias");
    let o = radalign(&[
        "replay",
        "--store",
        store.to_str().unwrap(),
        "--out",
        nb.to_str().unwrap(),
        "--no-bias",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        names(&nb),
        [
            "associations.parquet",
            "residuals.parquet",
            "run.json",
            "sensors.json",
            "tracks.parquet"
        ]
    );
    assert_eq!(run_json(&nb)["bias_control"], false);

    // A time window replays only its plots.
    let w = dir.path().join("window");
    let from = (T0_NS + 50_000_000_000).to_string();
    let o = radalign(&[
        "replay",
        "--store",
        store.to_str().unwrap(),
        "--out",
        w.to_str().unwrap(),
        "--from",
        &from,
        "--to",
        "2023-11-14T22:15:00Z",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let expect = sc
        .plots
        .iter()
        .filter(|g| {
            g.plot.time_ns >= T0_NS + 50_000_000_000 && g.plot.time_ns < T0_NS + 100_000_000_000
        })
        .count();
    assert_eq!(
        run_json(&w)["tracking"]["plots"].as_u64().unwrap() as usize,
        expect
    );

    // A config file changes the tracker; a bad one is refused with its name.
    let cfg = dir.path().join("cfg.json");
    std::fs::write(&cfg, r#"{"tracker": {"confirm_m": 4, "confirm_n": 6}}"#).unwrap();
    let c = dir.path().join("cfgrun");
    let o = radalign(&[
        "replay",
        "--store",
        store.to_str().unwrap(),
        "--out",
        c.to_str().unwrap(),
        "--config",
        cfg.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(run_json(&c)["config"]["tracker"]["confirm_m"], 4);
    std::fs::write(&cfg, r#"{"tracker": {"confirm_mm": 4}}"#).unwrap();
    let o = radalign(&[
        "replay",
        "--store",
        store.to_str().unwrap(),
        "--out",
        c.to_str().unwrap(),
        "--config",
        cfg.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("cfg.json") && err.contains("confirm_mm"),
        "{err}"
    );
}

/// An empty time range is refused before anything is opened or written.
#[test]
fn replay_refuses_a_from_after_its_to() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let o = radalign(&[
        "replay",
        "--store",
        dir.path().join("no-store").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--from",
        "2026-01-15T08:10:00Z",
        "--to",
        "2026-01-15T08:00:00Z",
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("--from must be before --to"), "{err}");
    assert!(!out.exists());
}

/// Every row of a replay table as text, in file order, with its time.
fn table_rows(path: &Path) -> Vec<(i64, String)> {
    use parquet::file::reader::{FileReader, SerializedFileReader};
    let mut times = Vec::new();
    radalign::run_folder::for_each_batch(path, |b| {
        let t = b.col("time_ns")?;
        for r in 0..b.rows() {
            times.push(t.time_ns(r)?);
        }
        Ok::<(), radalign::run_folder::FileError>(())
    })
    .unwrap();
    let reader = SerializedFileReader::new(std::fs::File::open(path).unwrap()).unwrap();
    let rows: Vec<String> = reader
        .get_row_iter(None)
        .unwrap()
        .map(|r| r.unwrap().to_string())
        .collect();
    assert_eq!(rows.len(), times.len());
    times.into_iter().zip(rows).collect()
}

/// The default tables hold the run's last 10 minutes, row for row those
/// of the full tables (`--tables`) from that time on; run.json says where
/// they start, every other file is the same, and `evaluate` refuses them.
#[test]
fn default_tables_are_the_tail_of_the_full_ones() {
    let mut targets = Vec::new();
    for k in 0..3 {
        let mut t = Target::straight(
            (-40_000.0 + 30_000.0 * k as f64, 20_000.0),
            90.0,
            200.0,
            100.0,
        );
        t.mode_s = Some(0x4B0000 + k);
        targets.push(t);
    }
    let sc = generate(
        three_sensors(),
        targets,
        &GenOptions {
            duration_s: 900.0,
            clutter_per_scan: 5,
            ..Default::default()
        },
    );
    let dir = tempfile::tempdir().unwrap();
    let store = ingested(&sc, dir.path());
    let (tail, full) = (dir.path().join("tail"), dir.path().join("full"));
    for (out, extra) in [(&tail, None), (&full, Some("--tables"))] {
        let mut args = vec!["replay", "--quiet", "--store", store.to_str().unwrap()];
        args.extend(["--out", out.to_str().unwrap()]);
        args.extend(extra);
        let o = radalign(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let (mut jt, jf) = (run_json(&tail), run_json(&full));
    assert!(jf.get("tables_from_ns").is_none(), "{jf}");
    let from = jt["tables_from_ns"].as_i64().expect("a tail");
    let last_plot = sc.plots.iter().map(|g| g.plot.time_ns).max().unwrap();
    let window = (radalign::run_folder::TAIL_TABLES_S * 1e9) as i64;
    assert_eq!(from, last_plot - window);
    jt.as_object_mut().unwrap().remove("tables_from_ns");
    assert_eq!(jt, jf);
    for file in [
        "bias.json",
        "bias_history.parquet",
        "residual_cells.parquet",
        "sensors.json",
    ] {
        assert_eq!(
            std::fs::read(tail.join(file)).unwrap(),
            std::fs::read(full.join(file)).unwrap(),
            "{file}"
        );
    }
    for file in [
        "tracks.parquet",
        "associations.parquet",
        "residuals.parquet",
    ] {
        let all = table_rows(&full.join(file));
        let kept: Vec<&(i64, String)> = all.iter().filter(|(t, _)| *t >= from).collect();
        let got = table_rows(&tail.join(file));
        assert!(
            !got.is_empty() && got.len() < all.len(),
            "{file}: {} of {}",
            got.len(),
            all.len()
        );
        assert_eq!(got.iter().collect::<Vec<_>>(), kept, "{file}");
    }
    let truth = dir.path().join("truth.parquet");
    let o = radalign(&[
        "evaluate",
        "--run",
        tail.to_str().unwrap(),
        "--truth",
        truth.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("--tables"), "{err}");
}
