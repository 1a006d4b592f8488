//! A whole audit from ASTERIX: the real binary simulates one scenario as
//! JSON MCAP and as CAT048/CAT034 (pcap, raw, MCAP `radalign.Asterix`),
//! audits each, and the ASTERIX audits must give the MCAP audit's plot
//! counts exactly and its bias estimates within what the wire's
//! quantisation can move them. Also: the ASTERIX recordings are
//! byte-identical across runs, and every framing gives the same report.
//!
//! Tolerances. ASTERIX rounds each plot to the nearest LSB: range 1/256 NM,
//! azimuth 360/2^16 deg, time 1/128 s, height 1/4 FL (25 ft). Rounding to
//! nearest moves a value by at most half an LSB, so each plot's error is
//! bounded by
//!   e_r = 1852/512 m = 3.62 m (range), e_a = 360/2^17 deg = 0.00275 deg,
//!   e_t = 1/256 s = 3.91 ms, e_h = 12.5 ft = 3.81 m.
//! A time error also displaces the plot along the track by v * e_t (v at
//! most 300 m/s in these scenarios: 1.17 m), and a height error changes the
//! slant-to-ground projection by at most e_h (sin of the elevation <= 1).
//! For a fixed association, each bias estimate is to first order a linear
//! combination of per-plot residuals whose weights sum to one; were it a
//! weighted mean (all weights positive), rounding would move it by at most
//! the per-plot bound in its own unit. That is the bound used (the joint
//! least-squares weights are not all positive, and the tracker may
//! associate a few plots differently, so it is the bound of the mean, not
//! a strict one):
//!   range offset: e_r + v e_t + e_h = 8.60 m;
//!   range gain: that position bound over the mean range of the sensor's
//!     plots, taken as half its max_range_m (125 km): 69 ppm;
//!   azimuth: e_a + (v e_t) / r_min in degrees, r_min = 20 km (nearer
//!     plots are few and weigh little): 0.0061 deg;
//!   time offset: e_t + (position bound) / v_min, v_min = 100 m/s (the
//!     slowest traffic; the offset is read from along-track
//!     displacements): 89.9 ms; also no more than half the sensor's
//!     scan period, which is far above that.
//! They do not depend on the noise; the observed differences are at least
//! 24 times smaller (the rounding errors average out; printed by the
//! test). A mistake in a unit constant of the codec fails it: 1853 m per
//! NM instead of 1852 is 540 ppm of range gain, a wrong time LSB moves
//! plots by minutes, a wrong azimuth origin or sense shifts the azimuth
//! bias by degrees.

use std::path::Path;

use serde_json::Value;

mod common;
use common::{json, root, run};

const SCENARIO: &str = "experiment.json";
const DURATION_S: &str = "600";
const DATE: &str = "2026-03-02";

const NM: f64 = 1852.0;
const E_RANGE_M: f64 = NM / 512.0;
const E_AZIMUTH_DEG: f64 = 360.0 / 131_072.0;
const E_TIME_S: f64 = 1.0 / 256.0;
const E_HEIGHT_M: f64 = 12.5 * 0.3048;
const V_MAX: f64 = 300.0;
const V_MIN: f64 = 100.0;
const R_MIN_M: f64 = 20_000.0;

fn simulate(dir: &Path, format: &str) -> String {
    let scen = root().join("samples/scenarios").join(SCENARIO);
    run(&[
        "simulate",
        "--scenario",
        scen.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
        "--duration-s",
        DURATION_S,
        "--format",
        format,
    ])
}

fn audit(input: &Path, sim: &Path, out: &Path, extra: &[&str]) -> Value {
    let sensors = sim.join("sensors.json");
    let map = sim.join("asterix_map.json");
    let mut args = vec![
        "audit",
        input.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    if sensors.exists() {
        args.extend([
            "--sensors",
            sensors.to_str().unwrap(),
            "--asterix-map",
            map.to_str().unwrap(),
        ]);
    }
    args.extend(extra);
    run(&args);
    json(&out.join("report.json"))
}

fn f(v: &Value, k: &str) -> f64 {
    v[k].as_f64()
        .unwrap_or_else(|| panic!("{k} missing or null in {v}"))
}

#[test]
fn audit_from_asterix_matches_the_mcap_audit() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    simulate(&d.join("mcap"), "mcap");
    simulate(&d.join("pcap"), "asterix-pcap");
    simulate(&d.join("pcap2"), "asterix-pcap");
    let ast_log = simulate(&d.join("ast"), "asterix-ast");
    simulate(&d.join("amcap"), "asterix-mcap");
    assert!(ast_log.contains(&format!("--date {DATE}")), "{ast_log}");

    // Deterministic: byte-identical recordings and side files.
    for name in ["recording.pcap", "sensors.json", "asterix_map.json"] {
        assert_eq!(
            std::fs::read(d.join("pcap").join(name)).unwrap(),
            std::fs::read(d.join("pcap2").join(name)).unwrap(),
            "{name} differs between runs"
        );
    }
    // An ASTERIX folder holds the ASTERIX recording only.
    assert!(!d.join("pcap/recording.mcap").exists());
    assert!(d.join("ast/recording.ast").exists());

    let mcap = audit(
        &d.join("mcap/recording.mcap"),
        &d.join("mcap"),
        &d.join("a-mcap"),
        &[],
    );
    let pcap = audit(
        &d.join("pcap/recording.pcap"),
        &d.join("pcap"),
        &d.join("a-pcap"),
        &[],
    );
    let ast = audit(
        &d.join("ast/recording.ast"),
        &d.join("ast"),
        &d.join("a-ast"),
        &["--date", DATE],
    );
    let amcap = audit(
        &d.join("amcap/recording.mcap"),
        &d.join("amcap"),
        &d.join("a-amcap"),
        &[],
    );

    // Every framing gives the same plots, so the same estimates (only the
    // store's manifest hash, which names the file, may differ).
    for other in [&ast, &amcap] {
        assert_eq!(pcap["sensors"], other["sensors"]);
        assert_eq!(pcap["tracking"], other["tracking"]);
        assert_eq!(pcap["input"], other["input"]);
    }

    // Plot counts agree exactly.
    for k in ["plots", "stored", "quarantined", "duplicates"] {
        assert_eq!(pcap["input"][k], mcap["input"][k], "input.{k}");
    }
    assert_eq!(pcap["input"]["quarantined"], 0);
    assert_eq!(pcap["tracking"]["plots"], mcap["tracking"]["plots"]);
    // The counts identity of the ASTERIX ingest: messages are records.
    let i = &pcap["input"];
    let n = |k: &str| i[k].as_u64().unwrap();
    assert_eq!(
        n("messages"),
        n("sensor_messages") + n("plot_messages") + n("quarantined_messages") + n("skipped")
    );
    assert_eq!(n("plot_messages"), n("plots"));

    let sensors = json(&d.join("pcap/sensors.json"));
    let ms = mcap["sensors"].as_array().unwrap();
    let ps = pcap["sensors"].as_array().unwrap();
    assert_eq!(ms.len(), 5);
    assert_eq!(ms.len(), ps.len());
    let pos_bound = E_RANGE_M + V_MAX * E_TIME_S + E_HEIGHT_M;
    for (m, p) in ms.iter().zip(ps) {
        let id = m["id"].as_str().unwrap();
        assert_eq!(p["id"], m["id"]);
        assert_eq!(p["plots"], m["plots"], "{id} plots");
        assert!(m["plots"].as_u64().unwrap() > 1000, "{id}: too few plots");
        assert_eq!(p["correctable"], m["correctable"], "{id}");
        let desc = sensors
            .as_array()
            .unwrap()
            .iter()
            .find(|s| s["id"] == id)
            .unwrap();
        let mean_range = f(desc, "max_range_m") / 2.0;
        let tol = [
            ("range_offset_m", pos_bound),
            ("range_gain_ppm", pos_bound / mean_range * 1e6),
            (
                "azimuth_bias_deg",
                E_AZIMUTH_DEG + (V_MAX * E_TIME_S / R_MIN_M).to_degrees(),
            ),
            ("time_offset_ms", (E_TIME_S + pos_bound / V_MIN) * 1e3),
        ];
        for (k, t) in tol {
            let (a, b) = (f(m, k), f(p, k));
            eprintln!(
                "{id} {k}: |difference| {:.3e}, bound {t:.3e}",
                (a - b).abs()
            );
            assert!(
                (a - b).abs() <= t,
                "{id} {k}: MCAP {a}, ASTERIX {b}, difference {} > {t}",
                (a - b).abs()
            );
        }
        // Associated plots: the tracker may pair a handful differently.
        let (am, ap) = (f(m, "associated_plots"), f(p, "associated_plots"));
        assert!(
            (am - ap).abs() <= 0.01 * am,
            "{id}: associated {am} vs {ap}"
        );
    }
}
