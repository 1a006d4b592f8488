//! Track fusion on generated plots (tests/track_support): three radars see
//! well separated straight-flying targets; fusion must give one system
//! track per target (source tracks of all sensors associated), fused
//! positions close to the truth, and covariances no larger than what the
//! covariance intersection of consistent estimates allows.

mod track_support;

use std::collections::{BTreeMap, BTreeSet};

use radalign::fusion::{combined_summary, fuse, FusionConfig};
use radalign::track::{MemorySink, TrackError, TrackerConfig};
use track_support::{generate, three_sensors, GenOptions, Target, T0_NS};

#[test]
fn one_system_track_per_target_from_three_sensors() {
    let targets = vec![
        Target::straight((-40_000.0, -30_000.0), 45.0, 230.0, 600.0),
        Target::straight((30_000.0, 40_000.0), 200.0, 210.0, 600.0),
        Target::straight((40_000.0, -40_000.0), 300.0, 250.0, 600.0),
    ];
    let sc = generate(three_sensors(), targets.clone(), &GenOptions::default());
    let cfg = TrackerConfig::default();
    let mut sink = MemorySink::default();
    let fs = fuse(
        |_| Ok::<_, TrackError>(sc.plot_stream()),
        &sc.sensors,
        &cfg,
        &FusionConfig::default(),
        &mut sink,
    )
    .unwrap();
    assert_eq!(fs.ci_failures, 0);
    let summary = combined_summary(&fs);
    assert_eq!(
        summary.counts.plots as usize,
        sc.plots.len(),
        "every plot through one source tracker"
    );
    // Which system tracks each target's plots ended up in.
    let truth = sc.truth_of();
    let mut per_target: BTreeMap<usize, BTreeSet<u64>> = BTreeMap::new();
    let mut sensors_per_track: BTreeMap<u64, BTreeSet<u16>> = BTreeMap::new();
    let mut sq = 0.0;
    let mut n = 0usize;
    for r in &sink.tracks {
        let ti = truth[&r.plot_id].expect("no clutter generated");
        per_target.entry(ti).or_default().insert(r.track_id);
        sensors_per_track
            .entry(r.track_id)
            .or_default()
            .insert(r.sensor);
        let (p, _, _) = targets[ti].state((r.time_ns - T0_NS) as f64 * 1e-9);
        let d = nalgebra::Vector2::new(r.x_m, r.y_m) - p;
        sq += d.norm_squared();
        n += 1;
        assert!(r.p_xx > 0.0 && r.p_yy > 0.0 && r.p_xx * r.p_yy > r.p_xy * r.p_xy);
    }
    assert_eq!(per_target.len(), 3);
    for (t, ids) in &per_target {
        assert_eq!(ids.len(), 1, "target {t} split over system tracks {ids:?}");
        let id = ids.iter().next().unwrap();
        assert_eq!(
            sensors_per_track[id].len(),
            3,
            "target {t} fused from every sensor"
        );
    }
    // Position noise of one plot is about 50 m radially and 0.08 deg * range
    // (up to ~140 m at 100 km) across: fused tracks must be better than a
    // single plot's worst axis.
    let rmse = (sq / n as f64).sqrt();
    eprintln!("fused position RMSE {rmse:.1} m over {n} updates");
    assert!(rmse < 140.0, "fused position RMSE {rmse} m");
}
