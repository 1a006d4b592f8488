//! End-to-end on formations (`formations.json`: the psr_network radars,
//! 12 formations of 2-4 aircraft without transponders 0.5-2 NM apart among
//! independent traffic, psr that cannot resolve echoes within 250 m and a
//! 1.4 deg beam width): the simulator logs every formation change and
//! every merged echo, and the bias estimates survive targets that are one
//! plot on one scan and two on the next.

use serde_json::Value;

mod common;
use common::{num, root, sensor, simulate_and_audit_file};

fn events<'a>(truth: &'a Value, change: &str) -> Vec<&'a Value> {
    truth["formation_events"]
        .as_array()
        .expect("formation_events")
        .iter()
        .filter(|e| e["change"] == change)
        .collect()
}

#[test]
fn formations_are_simulated_and_the_biases_survive_them() {
    let dir = tempfile::tempdir().unwrap();
    let (report, truth) = simulate_and_audit_file(
        &root().join("samples/scenarios/formations.json"),
        dir.path(),
    );
    // The scenario as run, its defaults filled in.
    let f = &truth["scenario"]["traffic"]["formations"];
    let count = f["count"].as_u64().unwrap() as usize;

    // Every formation in the air at the start leads; wingmen appear in
    // station or joining, and a joining one reaches its station within the
    // time its distance at its closing speed allows (or its leader left).
    let leads = events(&truth, "leads");
    assert!(leads.len() >= count, "{} formations", leads.len());
    let born = events(&truth, "in_station").len() + events(&truth, "joining").len();
    assert!(born >= count, "{born} wingmen");
    let slowest_join_s = f["join_distance_nm"][1].as_f64().unwrap() * 1852.0
        / f["closing_speed_mps"][0].as_f64().unwrap();
    let joined = events(&truth, "joined");
    assert!(!joined.is_empty());
    let end_s = num(&truth, "duration_s");
    for j in events(&truth, "joining") {
        let id = &j["aircraft"];
        let t0 = num(j, "time_s");
        let next = truth["formation_events"]
            .as_array()
            .unwrap()
            .iter()
            .find(|e| e["aircraft"] == *id && e["change"] != "joining");
        let Some(done) = next else {
            assert!(end_s - t0 < slowest_join_s, "wingman {id} never joined");
            continue;
        };
        let dt = num(done, "time_s") - t0;
        assert!(
            done["change"] != "joined" || dt <= slowest_join_s + 2.0,
            "wingman {id}: {done} after {dt} s"
        );
    }
    assert!(!events(&truth, "split").is_empty());
    let times: Vec<f64> = truth["formation_events"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| num(e, "time_s"))
        .collect();
    assert!(times.windows(2).all(|w| w[0] <= w[1]));

    // The psr merge echoes they cannot resolve; the mssr have no cell.
    for (id, c) in truth["counts"]["per_sensor"].as_object().unwrap() {
        let merged = c["unresolved"].as_u64().unwrap_or(0);
        if id.starts_with('P') {
            assert!(merged > 20, "{id} merged {merged}");
        } else {
            assert_eq!(merged, 0, "{id}");
        }
    }

    // Formation members' plots swap between one and two per scan and a
    // track may hold either member: its deviations are correlated over
    // scans, which the estimates' sigmas (built for independent noise) do
    // not know. Measured: at most 3.2 sigma, 13 m. 4 sigma bounds it.
    for s in report["sensors"].as_array().unwrap() {
        let id = s["id"].as_str().unwrap();
        let t = sensor(&truth, id);
        for (what, est) in [("online", &s["online"]), ("registration", s)] {
            // The slack is the reported resolution's order of size.
            for (k, sk, slack) in [
                ("range_offset_m", "range_offset_sigma_m", 1.0),
                ("azimuth_bias_deg", "azimuth_bias_sigma_deg", 1e-3),
            ] {
                let err = num(est, k) - num(t, k);
                let sigma = num(est, sk);
                assert!(
                    err.abs() < 4.0 * sigma + slack,
                    "{id} {what}: {k} off by {err} with sigma {sigma}"
                );
            }
        }
    }
}
