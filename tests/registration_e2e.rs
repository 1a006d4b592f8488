//! Whole-night registration, end to end: the real binary simulates the
//! `edge.json` and `step.json` presets, audits them, and every estimate of
//! every correctable sensor is held against the truth at the end of the
//! night: range offset within 5 m, gain 20 ppm, azimuth 0.003 deg,
//! relative clock 10 ms (zero sum per report group, the truth centred over
//! the same sensors), and every error within 4 of its own sigma.
//!
//! The bias steps the report lists under `registration.steps` are held
//! against the steps injected in the scenario: every injected change of at
//! least 30 m / 60 ppm / 0.02 deg / 40 ms must be found within 600 s of its
//! time, with `after - before` within the tolerance above of the injected
//! change (for a clock: the sensor's own jump against the sensors that kept
//! theirs, not its zero-sum share), and no step may be reported where none
//! was injected (`edge.json` has none: its list must be empty).
//!
//! Each test prints its table (sensor, parameter, estimate, truth, error,
//! sigma, err/sigma) and its wall times to stderr; run with
//! `cargo test --test registration_e2e -- --nocapture` to see them.

use serde_json::Value;

mod registration_support;
use registration_support::*;

/// Checks the estimates; returns the failures (empty when all hold).
fn check_estimates(name: &str, report: &Value, truth: &Value) -> Vec<String> {
    let mut fails = Vec::new();
    for s in sensors(report) {
        let id = s["id"].as_str().unwrap();
        // The presets are laid out so that every radar is estimable.
        if s["correctable"] != true {
            fails.push(format!("{id}: not correctable (group {})", s["group"]));
        }
    }
    let rows = rows(report, truth, true);
    print_rows(
        &format!("{name}: estimates against the truth at the end of the night"),
        &rows,
    );
    for r in &rows {
        let p = r.param;
        let (err, z) = (r.err(), r.z());
        if !within(err, p.tol) {
            fails.push(format!(
                "{} {}: error {err:.4} {} beyond {} {}",
                r.sensor, p.key, p.unit, p.tol, p.unit
            ));
        }
        if !within(z, 4.0) {
            fails.push(format!(
                "{} {}: error {err:.4} {} is {z:.2} sigma (sigma {:?})",
                r.sensor, p.key, p.unit, r.sigma
            ));
        }
    }
    for s in sensors(report) {
        if s["correctable"] != true {
            continue;
        }
        let id = s["id"].as_str().unwrap();
        for p in PARAMS {
            if s[p.key].is_null() {
                fails.push(format!("{id}: correctable but {} is null", p.key));
            }
        }
    }
    fails
}

/// A change of one parameter of one sensor that the scenario injects.
#[derive(Debug)]
struct Injected {
    sensor: String,
    param: Param,
    time_ns: i64,
    change: f64,
}

/// The injected steps of at least `step_min`, from truth.json's
/// `bias_schedule`.
fn injected_steps(truth: &Value) -> Vec<Injected> {
    let start = truth["start_time_ns"].as_i64().unwrap();
    let mut out = Vec::new();
    for t in truth["sensors"].as_array().unwrap() {
        let sched = t["bias_schedule"].as_array().unwrap();
        for w in sched.windows(2) {
            let at_s = w[1][0].as_f64().unwrap();
            for p in PARAMS {
                let change = w[1][1][p.key].as_f64().unwrap() - w[0][1][p.key].as_f64().unwrap();
                if change.abs() >= p.step_min {
                    out.push(Injected {
                        sensor: t["id"].as_str().unwrap().to_string(),
                        param: p,
                        time_ns: start + (at_s * 1e9).round() as i64,
                        change,
                    });
                }
            }
        }
    }
    out
}

/// Checks `registration.steps` against the injected steps; returns the
/// failures.
fn check_steps(name: &str, report: &Value, truth: &Value) -> Vec<String> {
    let mut fails = Vec::new();
    let injected = injected_steps(truth);
    let start = truth["start_time_ns"].as_i64().unwrap();
    let reported: &[Value] = match report["registration"]["steps"].as_array() {
        Some(s) => s,
        None => {
            fails.push("report.json has no registration.steps list".to_string());
            &[]
        }
    };
    eprintln!("\n== {name}: bias steps, injected");
    eprintln!(
        "{:<8} {:<17} {:>9} {:>10}",
        "sensor", "parameter", "at (s)", "change"
    );
    for i in &injected {
        eprintln!(
            "{:<8} {:<17} {:>9.0} {:>10.3}",
            i.sensor,
            i.param.key,
            (i.time_ns - start) as f64 * 1e-9,
            i.change
        );
    }
    eprintln!("== {name}: bias steps, reported");
    eprintln!(
        "{:<8} {:<17} {:>9} {:>10} {:>10} {:>10} {:>9} {:>9}",
        "sensor", "parameter", "at (s)", "before", "after", "change", "sd(bef)", "sd(aft)"
    );
    let mut used = vec![false; reported.len()];
    struct Got<'a> {
        sensor: &'a str,
        key: &'a str,
        time_ns: Option<i64>,
        change: Option<f64>,
    }
    let mut got = Vec::new();
    for (k, st) in reported.iter().enumerate() {
        let g = Got {
            sensor: st["sensor"].as_str().unwrap_or("?"),
            key: st["parameter"].as_str().unwrap_or("?"),
            time_ns: st["time_ns"].as_i64(),
            // The sensor's own change against the others (for a clock its
            // jump; after - before is its zero-sum share).
            change: st["change"].as_f64(),
        };
        let num = |f: &str| {
            st[f]
                .as_f64()
                .map_or("-".to_string(), |v| format!("{v:.3}"))
        };
        eprintln!(
            "{:<8} {:<17} {:>9} {:>10} {:>10} {:>10} {:>9} {:>9}",
            g.sensor,
            g.key,
            g.time_ns.map_or("-".to_string(), |t| format!(
                "{:.0}",
                (t - start) as f64 * 1e-9
            )),
            num("before"),
            num("after"),
            g.change.map_or("-".to_string(), |c| format!("{c:.3}")),
            num("before_sigma"),
            num("after_sigma"),
        );
        if param_by_key(g.key).is_none() {
            fails.push(format!("step {k}: unknown parameter {:?}", g.key));
        }
        for f in [
            "before",
            "after",
            "before_sigma",
            "after_sigma",
            "change",
            "change_sigma",
        ] {
            if st[f].as_f64().is_none() {
                fails.push(format!("step {k}: {f} is not a number"));
            }
        }
        match (st["time"].as_str(), g.time_ns) {
            (Some(s), Some(t)) => match radalign::util::parse_utc_ns(s) {
                Some(ts) if (ts - t).abs() < 1_000_000_000 => {}
                _ => fails.push(format!(
                    "step {k}: time {s:?} is not YYYY-MM-DDTHH:MM:SS[.f]Z within 1 s of time_ns {t}"
                )),
            },
            _ => fails.push(format!("step {k}: time or time_ns missing")),
        }
        got.push(g);
    }
    for i in &injected {
        let p = i.param;
        let found = got.iter().enumerate().find(|(k, g)| {
            !used[*k]
                && g.sensor == i.sensor
                && g.key == p.key
                && g.time_ns
                    .is_some_and(|t| (t - i.time_ns).abs() <= 600_000_000_000)
        });
        match found {
            None => fails.push(format!(
                "{} {}: injected step of {:.3} {} not reported within 600 s",
                i.sensor, p.key, i.change, p.unit
            )),
            Some((k, g)) => {
                used[k] = true;
                let c = g.change.unwrap_or(f64::NAN);
                if !within(c - i.change, p.tol) {
                    fails.push(format!(
                        "{} {}: reported change {c:.3} {} against injected {:.3} (tolerance {})",
                        i.sensor, p.key, p.unit, i.change, p.tol
                    ));
                }
            }
        }
    }
    for (k, g) in got.iter().enumerate() {
        if !used[k] {
            fails.push(format!(
                "{} {}: step reported where none was injected (change {:?})",
                g.sensor, g.key, g.change
            ));
        }
    }
    fails
}

fn audit_and_check(preset_name: &str, expect_steps: bool) {
    let dir = tempfile::tempdir().unwrap();
    let (report, truth, tm) = simulate_and_audit(&preset(preset_name), dir.path());
    eprintln!(
        "\n{preset_name}: simulate {:.1} s, audit {:.1} s (wall)",
        tm.simulate_s, tm.audit_s
    );
    let mut fails = check_estimates(preset_name, &report, &truth);
    fails.extend(check_steps(preset_name, &report, &truth));
    if expect_steps {
        assert!(
            !injected_steps(&truth).is_empty(),
            "{preset_name} should inject a step"
        );
    }
    assert!(
        fails.is_empty(),
        "{preset_name}: {} failures:\n  {}",
        fails.len(),
        fails.join("\n  ")
    );
}

/// Chain network: end radars with one-sided overlap and true gain 0 beside
/// neighbours at +-300..500 ppm; no bias steps.
#[test]
fn edge_network_registration() {
    audit_and_check("edge.json", false);
}

/// One radar steps (range offset +80 m, clock +150 ms) at half time: the
/// estimates must give its state at the end of the night and the step must
/// be reported.
#[test]
fn step_is_found_and_end_state_estimated() {
    audit_and_check("step.json", true);
}
