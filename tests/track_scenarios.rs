//! End-to-end tracker scenarios with known truth: continuity, accuracy,
//! consistency, clutter, manoeuvres, crossing targets with codes.

mod track_support;

use std::collections::BTreeMap;

use nalgebra::{Matrix2, Vector2};
use radalign::model::NoFeedback;
use radalign::track::{
    replay, replay_exhaustive, MemorySink, Outcome, ReplaySummary, TrackerConfig,
};
use track_support::*;

fn run(sc: &Scenario, cfg: &TrackerConfig) -> (MemorySink, ReplaySummary) {
    let mut sink = MemorySink::default();
    let mut fb = NoFeedback;
    let summary = replay(sc.plot_stream(), &sc.sensors, cfg, &mut fb, &mut sink).unwrap();
    assert!(sink.finished);
    (sink, summary)
}

/// target -> (track id -> plots), and track id -> (target or clutter -> plots).
struct Tally {
    by_target: BTreeMap<usize, BTreeMap<u64, usize>>,
    target_plots: BTreeMap<usize, usize>,
    by_track: BTreeMap<u64, BTreeMap<Option<usize>, usize>>,
}

fn tally(sc: &Scenario, sink: &MemorySink) -> Tally {
    let truth = sc.truth_of();
    let mut t = Tally {
        by_target: BTreeMap::new(),
        target_plots: BTreeMap::new(),
        by_track: BTreeMap::new(),
    };
    assert_eq!(
        sink.associations.len(),
        sc.plots.len(),
        "one association row per plot"
    );
    for a in &sink.associations {
        let who = truth[&a.plot_id];
        if let Some(ti) = who {
            *t.target_plots.entry(ti).or_default() += 1;
        }
        if let Some(id) = a.track_id {
            if let Some(ti) = who {
                *t.by_target.entry(ti).or_default().entry(id).or_default() += 1;
            }
            *t.by_track.entry(id).or_default().entry(who).or_default() += 1;
        }
    }
    t
}

/// Each target has one track carrying at least `min_frac` of its plots,
/// and every track's plots come from one target (no swaps, at most 1 %
/// foreign plots).
fn assert_continuity(sc: &Scenario, t: &Tally, min_frac: f64) {
    for ti in 0..sc.targets.len() {
        let n = t.target_plots.get(&ti).copied().unwrap_or(0);
        assert!(n > 20, "target {ti} has only {n} plots");
        let tracks = t.by_target.get(&ti).cloned().unwrap_or_default();
        let (best, count) = tracks
            .iter()
            .max_by_key(|(_, c)| **c)
            .map(|(a, b)| (*a, *b))
            .unwrap();
        let frac = count as f64 / n as f64;
        assert!(
            frac >= min_frac,
            "target {ti}: best track {best} has {frac:.3} of its plots; tracks {tracks:?}"
        );
        let big: Vec<_> = tracks
            .iter()
            .filter(|(_, c)| **c as f64 > 0.05 * n as f64)
            .collect();
        assert_eq!(big.len(), 1, "target {ti} split over tracks {tracks:?}");
    }
    for (id, who) in &t.by_track {
        let total: usize = who.values().sum();
        let top = who.values().max().copied().unwrap_or(0);
        if total >= 10 {
            assert!(
                (total - top) as f64 <= 0.01 * total as f64 + 1.0,
                "track {id} mixes sources {who:?}"
            );
        }
    }
}

fn dominant_target(t: &Tally) -> BTreeMap<u64, Option<usize>> {
    t.by_track
        .iter()
        .map(|(id, who)| {
            (
                *id,
                who.iter()
                    .max_by_key(|(_, c)| **c)
                    .map(|(w, _)| *w)
                    .unwrap(),
            )
        })
        .collect()
}

fn straight_targets() -> Vec<Target> {
    let mut v = Vec::new();
    for k in 0..8 {
        let ang = k as f64 * 45.0;
        let r0 = 60_000.0;
        let p0 = (r0 * ang.to_radians().sin(), r0 * ang.to_radians().cos());
        // Fly roughly across the centre, not through it.
        let mut t = Target::straight(p0, ang + 180.0 + 20.0, 180.0 + 10.0 * k as f64, 600.0);
        t.mode_s = Some(0x400000 + k);
        t.mode3a = Some(0o1000 + k as u16);
        t.alt_m = 7000.0 + 500.0 * k as f64;
        v.push(t);
    }
    v
}

#[test]
fn straight_targets_continuity_accuracy_consistency() {
    let sc = generate(three_sensors(), straight_targets(), &GenOptions::default());
    let (sink, summary) = run(&sc, &TrackerConfig::default());
    let t = tally(&sc, &sink);
    assert_continuity(&sc, &t, 0.95);
    assert_eq!(
        summary.counts.confirmed_tracks as usize,
        sc.targets.len(),
        "{:?}",
        summary.counts
    );

    // Accuracy and consistency of confirmed track updates after a minute.
    let dom = dominant_target(&t);
    let mut se = 0.0;
    let mut nees = 0.0;
    let mut n = 0usize;
    for r in &sink.tracks {
        let ts = (r.time_ns - T0_NS) as f64 * 1e-9;
        let Some(Some(ti)) = dom.get(&r.track_id) else {
            continue;
        };
        if !r.confirmed || ts < 60.0 {
            continue;
        }
        let (p, _, _) = sc.targets[*ti].state(ts);
        let e = Vector2::new(r.x_m, r.y_m) - p;
        let pm = Matrix2::new(r.p_xx, r.p_xy, r.p_xy, r.p_yy);
        se += e.norm_squared();
        nees += (e.transpose() * pm.try_inverse().unwrap() * e)[(0, 0)];
        n += 1;
    }
    let rmse = (se / n as f64).sqrt();
    let mean_nees = nees / n as f64;
    // The best single sensor's plot position error, measured on the plots.
    let mut best_plot_rms = f64::INFINITY;
    for (si, _) in sc.sensors.iter().enumerate() {
        let (mut s2, mut m) = (0.0, 0usize);
        for g in sc.plots.iter().filter(|g| g.plot.sensor as usize == si) {
            let ti = g.target.unwrap();
            let ts = (g.plot.time_ns - T0_NS) as f64 * 1e-9;
            let (p, _, _) = sc.targets[ti].state(ts);
            let (xy, _) = sc.geoms[si].plane_from_polar(
                g.plot.range_m,
                g.plot.azimuth_deg.to_radians(),
                sc.targets[ti].alt_m,
            );
            s2 += (xy - p).norm_squared();
            m += 1;
        }
        best_plot_rms = best_plot_rms.min((s2 / m as f64).sqrt());
    }
    eprintln!("track RMSE {rmse:.1} m, best plot RMS {best_plot_rms:.1} m, mean position NEES {mean_nees:.2} over {n}");
    assert!(
        rmse < best_plot_rms,
        "track RMSE {rmse} not below plot noise {best_plot_rms}"
    );
    // 2-D position NEES: chi-square(2) has mean 2; the IMM's manoeuvre model
    // makes it conservative (about half, see filter tests) but an
    // overconfident filter (mean well above 2) fails.
    assert!(
        mean_nees > 0.5 && mean_nees < 2.0 * 1.25,
        "mean NEES {mean_nees}"
    );
}

#[test]
fn turning_target_keeps_its_track_and_flags_the_turn() {
    let mut tg = Target::straight((-40_000.0, -20_000.0), 60.0, 220.0, 500.0);
    tg.turn = Some((150.0, 210.0, 3f64.to_radians())); // 180 degrees at standard rate
    tg.mode_s = Some(0xABCDEF);
    let mut other = Target::straight((30_000.0, 40_000.0), 200.0, 200.0, 500.0);
    other.mode_s = Some(0x123456);
    let sc = generate(
        three_sensors(),
        vec![tg, other],
        &GenOptions {
            duration_s: 500.0,
            ..Default::default()
        },
    );
    let (sink, _) = run(&sc, &TrackerConfig::default());
    if std::env::var("DBG").is_ok() {
        let truth = sc.truth_of();
        for a in &sink.associations {
            let ts = (a.time_ns - T0_NS) as f64 * 1e-9;
            if truth[&a.plot_id] == Some(0) && (120.0..260.0).contains(&ts) {
                let r = sink.residuals.iter().find(|r| r.plot_id == a.plot_id);
                eprintln!(
                    "{ts:7.2} s{} {:?} {:?} d2 {:?} res {:?}",
                    a.sensor,
                    a.track_id,
                    a.outcome,
                    a.distance2,
                    r.map(|r| (r.d_range_m, r.d_azimuth_deg, r.maneuvering))
                );
            }
        }
    }
    let t = tally(&sc, &sink);
    assert_continuity(&sc, &t, 0.95);
    // The manoeuvre flag is set in the turn and mostly clear on the legs.
    let truth = sc.truth_of();
    let (mut turn_flag, mut turn_n, mut leg_flag, mut leg_n) = (0, 0, 0, 0);
    for r in &sink.residuals {
        if truth[&r.plot_id] != Some(0) {
            continue;
        }
        let ts = (r.time_ns - T0_NS) as f64 * 1e-9;
        if (170.0..210.0).contains(&ts) {
            turn_n += 1;
            turn_flag += r.maneuvering as usize;
        } else if (60.0..140.0).contains(&ts) || ts > 280.0 {
            leg_n += 1;
            leg_flag += r.maneuvering as usize;
        }
    }
    let (tf, lf) = (
        turn_flag as f64 / turn_n as f64,
        leg_flag as f64 / leg_n as f64,
    );
    eprintln!("manoeuvre flag: turn {tf:.2}, legs {lf:.2}");
    assert!(tf > 0.5, "turn flagged {tf}");
    assert!(lf < 0.2, "legs flagged {lf}");
}

#[test]
fn clutter_gives_few_false_tracks() {
    let mut targets = straight_targets();
    for t in &mut targets {
        t.t_end_s = 400.0;
    }
    let opt = GenOptions {
        duration_s: 400.0,
        clutter_per_scan: 100,
        seed: 5,
        ..Default::default()
    };
    let sc = generate(three_sensors(), targets, &opt);
    let (sink, summary) = run(&sc, &TrackerConfig::default());
    let t = tally(&sc, &sink);
    assert_continuity(&sc, &t, 0.9);
    // A confirmed track is false when most of its plots are clutter.
    let dom = dominant_target(&t);
    let confirmed: std::collections::BTreeSet<u64> = sink
        .tracks
        .iter()
        .filter(|r| r.confirmed)
        .map(|r| r.track_id)
        .collect();
    let false_tracks = confirmed
        .iter()
        .filter(|id| dom.get(id) == Some(&None))
        .count();
    let clutter_plots = sc.plots.iter().filter(|g| g.target.is_none()).count();
    if std::env::var("DBG").is_ok() {
        for id in confirmed.iter().filter(|id| dom.get(id) == Some(&None)) {
            let rows: Vec<_> = sink.tracks.iter().filter(|r| r.track_id == *id).collect();
            for r in &rows {
                let p = sc
                    .plots
                    .iter()
                    .find(|g| g.plot.plot_id == r.plot_id)
                    .unwrap();
                eprintln!(
                    "false {id}: t {:.1} s{} range {:.0} v ({:.0},{:.0}) conf {} pvv {:.0}",
                    (r.time_ns - T0_NS) as f64 * 1e-9,
                    r.sensor,
                    p.plot.range_m,
                    r.vx_mps,
                    r.vy_mps,
                    r.confirmed,
                    r.p_vxvx.sqrt()
                );
            }
        }
    }
    eprintln!(
        "{} clutter plots, {} confirmed tracks, {} false; outcomes {:?}",
        clutter_plots,
        confirmed.len(),
        false_tracks,
        summary.counts.outcomes
    );
    assert!(
        (false_tracks as f64) < 0.01 * confirmed.len().max(100) as f64,
        "{false_tracks} false confirmed tracks of {}",
        confirmed.len()
    );
    let clutter_rows = sink
        .associations
        .iter()
        .filter(|a| a.outcome == Outcome::Clutter)
        .count();
    assert!(clutter_rows as f64 > 0.9 * clutter_plots as f64);
}

#[test]
fn crossing_targets_with_codes_do_not_swap() {
    // Two aircraft crossing at the same height and speed with a small angle:
    // kinematics alone cannot tell them apart near the crossing, their
    // Mode S addresses can.
    let mut a = Target::straight((-50_000.0, -1_000.0), 88.0, 230.0, 450.0);
    let mut b = Target::straight((-50_000.0, 1_000.0), 92.0, 230.0, 450.0);
    a.mode_s = Some(0xAAAAAA);
    b.mode_s = Some(0xBBBBBB);
    a.mode3a = Some(0o2001);
    b.mode3a = Some(0o2002);
    let sc = generate(
        three_sensors(),
        vec![a, b],
        &GenOptions {
            duration_s: 450.0,
            ..Default::default()
        },
    );
    let (sink, _) = run(&sc, &TrackerConfig::default());
    let t = tally(&sc, &sink);
    assert_continuity(&sc, &t, 0.95);
    // Not one plot went to the other aircraft's track.
    let dom = dominant_target(&t);
    let truth = sc.truth_of();
    for r in &sink.associations {
        if let (Some(id), Some(ti)) = (r.track_id, truth[&r.plot_id]) {
            assert_eq!(dom[&id], Some(ti), "plot of target {ti} went to track {id}");
        }
    }
}

#[test]
fn time_corrected_plots_are_fed_in_corrected_order() {
    // R2's clock runs 1.5 s fast; a feedback that knows it corrects the
    // time, and the replay must re-sort across sensors.
    let opt = GenOptions {
        duration_s: 300.0,
        time_offset_ms: vec![0.0, 1500.0, 0.0],
        ..Default::default()
    };
    let mut targets = straight_targets();
    targets.truncate(4);
    let sc = generate(three_sensors(), targets, &opt);
    let mut fb = Recorder {
        correction: vec![
            radalign::model::PlotCorrection::NONE,
            radalign::model::PlotCorrection {
                time_offset_ns: 1_500_000_000,
                ..radalign::model::PlotCorrection::NONE
            },
            radalign::model::PlotCorrection::NONE,
        ],
        ..Default::default()
    };
    let mut sink = MemorySink::default();
    let summary = replay(
        sc.plot_stream(),
        &sc.sensors,
        &TrackerConfig::default(),
        &mut fb,
        &mut sink,
    )
    .unwrap();
    assert_eq!(summary.out_of_order, 0);
    assert!(sink.tracks.windows(2).all(|w| w[0].time_ns <= w[1].time_ns));
    // Ticks at least once per second of plot time, in order.
    assert!(fb
        .ticks
        .windows(2)
        .all(|w| w[0] < w[1] && w[1] - w[0] <= 1_600_000_000));
    // Observations carry the corrected time and every field is finite.
    for o in &fb.observations {
        assert!(o
            .dx
            .iter()
            .chain(o.cov.iter())
            .chain(o.track_xy.iter())
            .all(|v| v.is_finite()));
        assert!(o.cov[0] > 0.0 && o.cov[3] > 0.0);
    }
    let t = tally(&sc, &sink);
    assert_continuity(&sc, &t, 0.95);
    // Every track the replay created ended exactly once.
    let mut ended: Vec<u64> = fb.ended.iter().map(|e| e.0).collect();
    ended.sort_unstable();
    let n = ended.len();
    ended.dedup();
    assert_eq!(ended.len(), n);
    assert_eq!(n as u64, summary.counts.tracks);
}

#[test]
fn scheduled_maintenance_gives_the_reference_results() {
    // The tracker skips deletion checks until a condition can change, keeps
    // index entries for 4 s and looks for duplicates through bounds; the
    // reference checks every track every second. Clutter (many short-lived
    // tentative tracks), targets leaving the 250 km coverage, a turn, a gap
    // in the plots (tracks coasting to deletion) and a duplicate-prone pair
    // exercise every condition; every row must come out the same.
    let mut targets = straight_targets();
    for t in &mut targets {
        t.t_end_s = 500.0;
    }
    let mut turning = Target::straight((-120_000.0, 0.0), 90.0, 220.0, 500.0);
    turning.turn = Some((100.0, 160.0, 0.05));
    targets.push(turning);
    let outbound = Target::straight((0.0, 150_000.0), 0.0, 250.0, 500.0);
    targets.push(outbound);
    let opt = GenOptions {
        duration_s: 500.0,
        clutter_per_scan: 60,
        seed: 11,
        ..Default::default()
    };
    let mut sc = generate(three_sensors(), targets, &opt);
    // A 60 s gap: everything coasts and dies.
    let (g0, g1) = (T0_NS + 300_000_000_000, T0_NS + 360_000_000_000);
    sc.plots
        .retain(|g| g.plot.time_ns < g0 || g.plot.time_ns >= g1);
    let (fast, s_fast) = run(&sc, &TrackerConfig::default());
    let (slow, s_slow) = {
        let mut sink = MemorySink::default();
        let summary = replay_exhaustive(
            sc.plot_stream(),
            &sc.sensors,
            &TrackerConfig::default(),
            &mut NoFeedback,
            &mut sink,
        )
        .unwrap();
        (sink, summary)
    };
    assert_eq!(s_fast, s_slow);
    assert!(s_fast.counts.deleted_tracks > 100, "{:?}", s_fast.counts);
    assert_eq!(fast.associations, slow.associations);
    assert_eq!(fast.residuals, slow.residuals);
    assert_eq!(fast.tracks.len(), slow.tracks.len());
    for (a, b) in fast.tracks.iter().zip(&slow.tracks) {
        assert_eq!(a, b);
    }
}
