//! Track lifecycle on small hand-cut scenarios: M-of-N confirmation (and
//! the faster multi-sensor path), deletion after missed detections,
//! duplicate merge, code conflicts, byte-identical Parquet output, errors.

mod track_support;

use radalign::model::{NoFeedback, Plot, Sensor};
use radalign::track::{
    replay, write_run_json, GateConfig, LifecycleConfig, MemorySink, Outcome, ParquetSink,
    ReplaySummary, RunInfo, StreamConfig, TrackError, TrackerConfig,
};
use track_support::*;

fn run_plots(
    plots: &[Plot],
    sensors: &[Sensor],
    cfg: &TrackerConfig,
) -> (MemorySink, ReplaySummary, Recorder) {
    let mut sink = MemorySink::default();
    let mut fb = Recorder::default();
    let it = plots.iter().map(|p| Ok::<_, std::convert::Infallible>(*p));
    let s = replay(it, sensors, cfg, &mut fb, &mut sink).unwrap();
    (sink, s, fb)
}

fn one_target(sensors: Vec<Sensor>, seed: u64) -> Scenario {
    let mut t = Target::straight((20_000.0, 10_000.0), 45.0, 200.0, 300.0);
    t.mode_s = Some(0x3C0001);
    generate(
        sensors,
        vec![t],
        &GenOptions {
            duration_s: 300.0,
            pd: 1.0,
            seed,
            ..Default::default()
        },
    )
}

fn first_n_of_sensor(sc: &Scenario, sensor: u16, n: usize) -> Vec<Plot> {
    sc.plots
        .iter()
        .filter(|g| g.plot.sensor == sensor)
        .take(n)
        .map(|g| g.plot)
        .collect()
}

/// Target 0 (the one under test) and target 1 far away, whose plots keep
/// the replay's clock running after target 0's last plot.
fn two_targets(sensors: Vec<Sensor>) -> Scenario {
    let mut a = Target::straight((20_000.0, 10_000.0), 45.0, 200.0, 300.0);
    a.mode_s = Some(0x3C0001);
    let mut b = Target::straight((-60_000.0, -40_000.0), 300.0, 200.0, 300.0);
    b.mode_s = Some(0x3C0002);
    generate(
        sensors,
        vec![a, b],
        &GenOptions {
            duration_s: 300.0,
            pd: 1.0,
            seed: 3,
            ..Default::default()
        },
    )
}

/// All of target 1's plots, and the first `n` of target 0.
fn cut(sc: &Scenario, n: usize) -> (Vec<Plot>, Vec<u64>) {
    let mut kept = 0;
    let mut ids = Vec::new();
    let plots = sc
        .plots
        .iter()
        .filter(|g| {
            if g.target != Some(0) {
                return true;
            }
            kept += 1;
            if kept <= n {
                ids.push(g.plot.plot_id);
            }
            kept <= n
        })
        .map(|g| g.plot)
        .collect();
    (plots, ids)
}

#[test]
fn m_of_n_confirmation() {
    let sensors = vec![three_sensors()[0].clone()];
    let sc = two_targets(sensors.clone());
    let cfg = TrackerConfig::default();
    assert_eq!(cfg.lifecycle.confirm_m, 3);
    let rows_of = |sink: &MemorySink, ids: &[u64]| -> Vec<(Outcome, Option<u64>)> {
        ids.iter()
            .map(|id| {
                let a = sink.associations.iter().find(|a| a.plot_id == *id).unwrap();
                (a.outcome, a.track_id)
            })
            .collect()
    };
    // Two hits of one sensor, then nothing: never confirmed, both plots
    // end as clutter when the tentative track is deleted.
    let (plots, ids) = cut(&sc, 2);
    let (sink, s, _) = run_plots(&plots, &sensors, &cfg);
    assert_eq!(s.counts.confirmed_tracks, 1, "only target 1");
    assert_eq!(rows_of(&sink, &ids), vec![(Outcome::Clutter, None); 2]);
    assert!(sink.residuals.iter().all(|r| !ids.contains(&r.plot_id)));
    // Three hits: confirmed, and the held-back rows come out with the track.
    let (plots, ids) = cut(&sc, 3);
    let (sink, s, _) = run_plots(&plots, &sensors, &cfg);
    assert_eq!(s.counts.confirmed_tracks, 2);
    let rows = rows_of(&sink, &ids);
    let id = rows[0].1.expect("track");
    assert_eq!(
        rows,
        vec![
            (Outcome::Initiated, Some(id)),
            (Outcome::Associated, Some(id)),
            (Outcome::Associated, Some(id))
        ]
    );
    assert_eq!(
        sink.residuals
            .iter()
            .filter(|r| ids.contains(&r.plot_id))
            .count(),
        2
    );
    let states: Vec<bool> = sink
        .tracks
        .iter()
        .filter(|r| r.track_id == id)
        .map(|r| r.confirmed)
        .collect();
    assert_eq!(states, vec![false, false, true]);
    // Configurable: 2 of 3.
    let cfg2 = TrackerConfig {
        lifecycle: LifecycleConfig {
            confirm_m: 2,
            confirm_n: 3,
            ..Default::default()
        },
        ..Default::default()
    };
    let (plots, _) = cut(&sc, 2);
    let (_, s, _) = run_plots(&plots, &sensors, &cfg2);
    assert_eq!(s.counts.confirmed_tracks, 2);
}

#[test]
fn second_sensor_confirms_faster() {
    let all = three_sensors();
    let sensors = vec![all[0].clone(), all[2].clone()];
    let sc = one_target(sensors.clone(), 4);
    let mut plots = first_n_of_sensor(&sc, 0, 1);
    plots.extend(first_n_of_sensor(&sc, 1, 1));
    plots.sort_by_key(|p| (p.time_ns, p.sensor, p.plot_id));
    let (sink, s, _) = run_plots(&plots, &sensors, &TrackerConfig::default());
    assert_eq!(s.counts.confirmed_tracks, 1, "{:?}", sink.associations);
    // The same two hits from one sensor are not enough (previous test).
}

#[test]
fn deletion_after_missed_detections() {
    let sensors = vec![three_sensors()[0].clone()];
    // Target 0 vanishes at 150 s; target 1 keeps plots (and ticks) coming.
    let mut a = Target::straight((20_000.0, 10_000.0), 45.0, 200.0, 150.0);
    a.mode_s = Some(0x3C0001);
    let mut b = Target::straight((-30_000.0, -20_000.0), 300.0, 200.0, 300.0);
    b.mode_s = Some(0x3C0002);
    let sc = generate(
        sensors.clone(),
        vec![a, b],
        &GenOptions {
            duration_s: 300.0,
            pd: 1.0,
            ..Default::default()
        },
    );
    let cfg = TrackerConfig::default();
    let plots: Vec<Plot> = sc.plots.iter().map(|g| g.plot).collect();
    let (sink, s, fb) = run_plots(&plots, &sensors, &cfg);
    assert_eq!(s.counts.confirmed_tracks, 2);
    let truth = sc.truth_of();
    let last_a = sink
        .associations
        .iter()
        .filter(|r| truth[&r.plot_id] == Some(0))
        .map(|r| r.time_ns)
        .max()
        .unwrap();
    let track_a = sink
        .associations
        .iter()
        .find(|r| truth[&r.plot_id] == Some(0))
        .unwrap()
        .track_id
        .unwrap();
    let ended_at = fb.ended.iter().find(|e| e.0 == track_a).unwrap().1;
    let gap = (ended_at - last_a) as f64 * 1e-9;
    // 3 misses: the first after 1.5 scans, then one per scan -> 3.5 scans,
    // seen at the next one-second maintenance tick.
    let expect = (cfg.lifecycle.delete_misses as f64 + 0.5) * sensors[0].scan_period_s;
    assert!(
        gap >= expect && gap <= expect + 1.5,
        "deleted {gap} s after its last plot, expected {expect}"
    );
    // Configurable: 6 misses take longer.
    let cfg6 = TrackerConfig {
        lifecycle: LifecycleConfig {
            delete_misses: 6,
            ..Default::default()
        },
        ..Default::default()
    };
    let (_, _, fb6) = run_plots(&plots, &sensors, &cfg6);
    let ended6 = fb6.ended.iter().find(|e| e.0 == track_a).unwrap().1;
    assert!(((ended6 - last_a) as f64 * 1e-9) >= 6.5 * sensors[0].scan_period_s);
}

#[test]
fn track_survives_when_one_of_two_sensors_stops() {
    let all = three_sensors();
    let sensors = vec![all[0].clone(), all[2].clone()];
    let sc = one_target(sensors.clone(), 6);
    // Sensor 0 stops seeing the target after 100 s (a coverage edge).
    let plots: Vec<Plot> = sc
        .plots
        .iter()
        .filter(|g| !(g.plot.sensor == 0 && g.plot.time_ns > T0_NS + 100_000_000_000))
        .map(|g| g.plot)
        .collect();
    let (sink, s, _) = run_plots(&plots, &sensors, &TrackerConfig::default());
    assert_eq!(s.counts.tracks, 1, "{:?}", s.counts);
    assert!(sink.associations.iter().all(|a| a.track_id == Some(1)));
}

#[test]
fn duplicate_tracks_are_merged() {
    let sensors = vec![three_sensors()[0].clone()];
    let sc = one_target(sensors.clone(), 8);
    let mut plots: Vec<Plot> = sc.plots.iter().map(|g| g.plot).collect();
    // A split first plot: a second report 80 m further out in the same batch,
    // without the codes (a split carrying the first plot's identity is
    // turned away as a gated-out plot of that track instead: see
    // `identity_gate_m`).
    let mut split = plots[0];
    split.range_m += 80.0;
    split.plot_id ^= 0x5555;
    split.mode_s = None;
    split.mode3a = None;
    plots.insert(1, split);
    // Every plot confirms at once, so both halves become confirmed tracks.
    let cfg = TrackerConfig {
        lifecycle: LifecycleConfig {
            confirm_m: 1,
            confirm_n: 1,
            ..Default::default()
        },
        ..Default::default()
    };
    let (sink, s, fb) = run_plots(&plots, &sensors, &cfg);
    assert_eq!(s.counts.tracks, 2, "{:?}", s.counts);
    assert_eq!(s.counts.merged_tracks, 1, "{:?}", s.counts);
    // The younger track went within a few seconds; the older carries the rest.
    let (id, t_end) = fb.ended.iter().find(|e| e.0 == 2).copied().unwrap();
    assert_eq!(id, 2);
    assert!(((t_end - plots[0].time_ns) as f64) * 1e-9 < 10.0);
    let later: Vec<_> = sink.associations.iter().skip(2).collect();
    assert!(later.iter().all(|a| a.track_id == Some(1)));
}

#[test]
fn conflicting_codes_forbid_pairing() {
    let sensors = vec![three_sensors()[0].clone()];
    let sc = one_target(sensors.clone(), 9);
    let mut plots: Vec<Plot> = sc.plots.iter().map(|g| g.plot).collect();
    // At scan 20 the genuine plot is replaced by one at the same place with
    // another aircraft's Mode S address.
    let k = 20;
    let mut impostor = plots[k];
    impostor.mode_s = Some(0xBADBAD);
    impostor.plot_id ^= 0x77;
    plots[k] = impostor;
    let (sink, _, _) = run_plots(&plots, &sensors, &TrackerConfig::default());
    let row = sink
        .associations
        .iter()
        .find(|a| a.plot_id == impostor.plot_id)
        .unwrap();
    assert_eq!(row.outcome, Outcome::Conflict);
    assert_ne!(row.track_id, Some(1));
    // The genuine track kept going on the next plots.
    let next = sink
        .associations
        .iter()
        .find(|a| a.plot_id == plots[k + 1].plot_id)
        .unwrap();
    assert_eq!(next.track_id, Some(1));
    // The same plot with the right address is associated.
    let mut fine = plots.clone();
    fine[k].mode_s = Some(0x3C0001);
    let (sink, _, _) = run_plots(&fine, &sensors, &TrackerConfig::default());
    let row = sink
        .associations
        .iter()
        .find(|a| a.plot_id == impostor.plot_id)
        .unwrap();
    assert_eq!((row.outcome, row.track_id), (Outcome::Associated, Some(1)));
}

fn parquet_run(sc: &Scenario, dir: &std::path::Path) {
    let cfg = TrackerConfig {
        stream: StreamConfig {
            row_group_rows: 500,
            ..Default::default()
        },
        ..Default::default()
    };
    let ids = sc.sensors.iter().map(|s| s.id.clone()).collect();
    let mut sink = ParquetSink::create(dir, ids, cfg.stream.row_group_rows, None).unwrap();
    let mut fb = NoFeedback;
    let summary = replay(sc.plot_stream(), &sc.sensors, &cfg, &mut fb, &mut sink).unwrap();
    let info = RunInfo {
        store_manifest_sha256: "00".repeat(32),
        config: serde_json::json!({ "tracker": cfg }),
        bias_control: false,
        input: radalign::run_folder::RunInput {
            messages: sc.plots.len() as u64,
            plots: sc.plots.len() as u64,
            duplicates: None,
            quarantined: 0,
            skipped: None,
            extra: Default::default(),
        },
        warnings: Vec::new(),
        tables_from_ns: None,
    };
    write_run_json(dir, &info, &sc.sensors, &summary).unwrap();
}

#[test]
fn parquet_outputs_are_byte_identical_across_runs() {
    let mut targets = Vec::new();
    for k in 0..6 {
        let mut t = Target::straight(
            (-40_000.0 + 15_000.0 * k as f64, -30_000.0),
            10.0 * k as f64,
            210.0,
            240.0,
        );
        t.mode_s = Some(0x500000 + k);
        targets.push(t);
    }
    let opt = GenOptions {
        duration_s: 240.0,
        clutter_per_scan: 30,
        ..Default::default()
    };
    let sc = generate(three_sensors(), targets, &opt);
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    parquet_run(&sc, a.path());
    parquet_run(&sc, b.path());
    for f in [
        "tracks.parquet",
        "associations.parquet",
        "residuals.parquet",
        "run.json",
    ] {
        let x = std::fs::read(a.path().join(f)).unwrap();
        let y = std::fs::read(b.path().join(f)).unwrap();
        assert!(x.len() > 100, "{f} is {} bytes", x.len());
        assert!(x == y, "{f} differs between runs");
    }
    // No temporary files left behind.
    let names: Vec<String> = std::fs::read_dir(a.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names.len(), 4, "{names:?}");
    // The tables hold one association per plot.
    let f = std::fs::File::open(a.path().join("associations.parquet")).unwrap();
    let r = parquet::file::reader::SerializedFileReader::new(f).unwrap();
    use parquet::file::reader::FileReader;
    assert_eq!(
        r.metadata().file_metadata().num_rows() as usize,
        sc.plots.len()
    );
    let run: serde_json::Value =
        serde_json::from_slice(&std::fs::read(a.path().join("run.json")).unwrap()).unwrap();
    assert_eq!(run["format"], "radalign.run/1");
    assert_eq!(
        run["tracking"]["plots"].as_u64().unwrap() as usize,
        sc.plots.len()
    );
}

#[test]
fn bad_input_is_an_error() {
    let sensors = vec![three_sensors()[0].clone()];
    let sc = one_target(sensors.clone(), 2);
    let mut p = sc.plots[0].plot;
    p.sensor = 3;
    let mut sink = MemorySink::default();
    let e = replay(
        std::iter::once(Ok::<_, std::convert::Infallible>(p)),
        &sensors,
        &TrackerConfig::default(),
        &mut NoFeedback,
        &mut sink,
    )
    .unwrap_err();
    assert!(
        matches!(e, TrackError::UnknownSensor { sensor: 3, .. }),
        "{e}"
    );
    let it = vec![
        Ok(sc.plots[0].plot),
        Err(std::io::Error::other("disk on fire")),
    ]
    .into_iter();
    let e = replay(
        it,
        &sensors,
        &TrackerConfig::default(),
        &mut NoFeedback,
        &mut sink,
    )
    .unwrap_err();
    assert!(e.to_string().contains("disk on fire"), "{e}");
    let bad = TrackerConfig {
        gate: GateConfig {
            gate_chi2: -1.0,
            ..Default::default()
        },
        ..Default::default()
    };
    let e = replay(sc.plot_stream(), &sensors, &bad, &mut NoFeedback, &mut sink).unwrap_err();
    assert!(matches!(e, TrackError::Config(_)));
}

#[test]
fn gated_out_plot_with_a_confirmed_tracks_identity_starts_no_track() {
    let sensors = vec![three_sensors()[0].clone()];
    let sc = one_target(sensors.clone(), 9);
    let mut plots: Vec<Plot> = sc.plots.iter().map(|g| g.plot).collect();
    // One plot 1200 m long in range (the gate's range sigma is about 160 m
    // with the systematic allowance, so it is out), its Mode S kept.
    let k = 20;
    plots[k].range_m += 1200.0;
    let odd = plots[k].plot_id;
    let (sink, s, _) = run_plots(&plots, &sensors, &TrackerConfig::default());
    assert_eq!(s.counts.tracks, 1, "{:?}", s.counts);
    let row = sink.associations.iter().find(|a| a.plot_id == odd).unwrap();
    assert_eq!(row.outcome, Outcome::GatedOut);
    assert_eq!(row.track_id, None);
    // Without the identity rule (a gate too small to matter) the plot
    // starts a second, tentative track.
    let cfg = TrackerConfig {
        gate: GateConfig {
            identity_gate_m: 1.0,
            ..Default::default()
        },
        ..Default::default()
    };
    let (sink, s, _) = run_plots(&plots, &sensors, &cfg);
    assert_eq!(s.counts.tracks, 2, "{:?}", s.counts);
    let row = sink.associations.iter().find(|a| a.plot_id == odd).unwrap();
    assert_ne!(row.track_id, Some(1));
}
