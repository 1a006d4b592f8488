//! The nightly job never loses data it does not own: ingest's debris
//! cleanup follows no symbolic link and removes only files radalign names;
//! `audit --out DIR` clears its work folders only when radalign wrote
//! everything in them, refuses inputs that lie inside them, reads a warm
//! start's prior before clearing, and holds a lock on DIR.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

mod common;
use common::{bin, json, root, run};

fn sample() -> PathBuf {
    root().join("samples/sample/recording.mcap")
}

fn radalign(args: &[&str]) -> Output {
    Command::new(bin())
        .args(args)
        .output()
        .expect("run radalign")
}

fn p(path: &Path) -> &str {
    path.to_str().unwrap()
}

fn refused(o: &Output, what: &str) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "should have failed: {err}");
    assert!(err.contains(what), "stderr does not say {what:?}: {err}");
}

/// A symlinked partition folder pointing out of the store keeps its
/// target's files, a symlink loop does not break later ingests, and a
/// file of a foreign name stays; real debris (an unlisted part) goes.
#[cfg(unix)]
#[test]
fn ingest_cleanup_follows_no_symlink_and_keeps_foreign_files() {
    let dir = tempfile::tempdir().unwrap();
    let store = dir.path().join("store");
    run(&["ingest", p(&sample()), "--store", p(&store)]);
    let outside = dir.path().join("outside");
    std::fs::create_dir_all(&outside).unwrap();
    std::fs::write(outside.join("part-00000.parquet"), b"precious").unwrap();
    let plots = store.join("plots");
    std::os::unix::fs::symlink(&outside, plots.join("date=2099-01-01")).unwrap();
    std::os::unix::fs::symlink(&plots, plots.join("date=2099-01-02")).unwrap();
    let day = std::fs::read_dir(&plots)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|d| !d.is_symlink())
        .unwrap();
    let sensor_dir = std::fs::read_dir(&day)
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    let debris = sensor_dir.join("part-09999.parquet");
    std::fs::write(&debris, b"left by a kill").unwrap();
    let notes = sensor_dir.join("notes.txt");
    std::fs::write(&notes, b"the operator's").unwrap();

    run(&["ingest", p(&sample()), "--store", p(&store)]);
    assert_eq!(
        std::fs::read(outside.join("part-00000.parquet")).unwrap(),
        b"precious"
    );
    assert!(!debris.exists(), "unlisted part left");
    assert!(notes.exists(), "a foreign file was removed");
    // And once more: the loop does not make an ingest fail.
    run(&["ingest", p(&sample()), "--store", p(&store)]);
}

/// A user's file in DIR/run (or DIR/store) makes the audit refuse before
/// it clears anything; so does an input that lies inside a work folder.
#[test]
fn audit_clears_only_work_folders_radalign_wrote() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o");
    let run_dir = out.join("run");
    std::fs::create_dir_all(&run_dir).unwrap();
    let mine = run_dir.join("my-notes.txt");
    std::fs::write(&mine, b"keep").unwrap();
    let o = radalign(&["audit", p(&sample()), "--out", p(&out)]);
    refused(&o, "which radalign did not write");
    assert_eq!(std::fs::read(&mine).unwrap(), b"keep");

    let input = run_dir.join("in.mcap");
    std::fs::copy(sample(), &input).unwrap();
    std::fs::remove_file(&mine).unwrap();
    let o = radalign(&["audit", p(&input), "--out", p(&out)]);
    refused(&o, "lies inside the work folder");
    assert!(input.exists(), "the input was deleted");

    let store = out.join("store");
    std::fs::remove_dir_all(&run_dir).unwrap();
    std::fs::create_dir_all(store.join("plots")).unwrap();
    std::fs::write(store.join("plots/README"), b"keep").unwrap();
    let o = radalign(&["audit", p(&sample()), "--out", p(&out)]);
    refused(&o, "which radalign did not write");
    assert!(store.join("plots/README").exists());
}

/// Two audits into one --out: the second is refused while the first
/// holds the lock (a live pid: this test's own).
#[test]
fn a_second_audit_into_the_same_folder_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o");
    std::fs::create_dir_all(out.join("store")).unwrap();
    std::fs::write(out.join("store/manifest.json"), b"{}").unwrap();
    std::fs::write(
        out.join(".radalign-audit.lock"),
        std::process::id().to_string(),
    )
    .unwrap();
    let o = radalign(&["audit", p(&sample()), "--out", p(&out)]);
    refused(&o, "another audit");
    assert!(out.join("store/manifest.json").exists());
    // A lock whose process is gone is taken over.
    std::fs::write(out.join(".radalign-audit.lock"), "999999999").unwrap();
    std::fs::remove_dir_all(out.join("store")).unwrap();
    let o = radalign(&["audit", p(&sample()), "--out", p(&out)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        !out.join(".radalign-audit.lock").exists(),
        "lock left behind"
    );

    // The documented warm start from last night's run folder, into the
    // same --out: the prior is read before the run folder is cleared.
    let prior = out.join("run/bias.json");
    let digest = {
        use sha2::{Digest, Sha256};
        Sha256::digest(std::fs::read(&prior).unwrap())
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect::<String>()
    };
    run(&[
        "audit",
        p(&sample()),
        "--out",
        p(&out),
        "--bias-prior",
        p(&prior),
    ]);
    let run_json = json(&out.join("run/run.json"));
    assert_eq!(
        run_json["config"]["bias_prior"]["sha256"],
        digest.as_str(),
        "{}",
        run_json["config"]
    );
}

/// One stray plot a day after the sample's end (a clock jump) is left out
/// of the replay as isolated and named in the report's warnings; the
/// night's estimates are those of the sample alone, byte for byte.
#[test]
fn a_lone_late_plot_neither_decays_nor_moves_the_estimates() {
    use radalign_testkit::{plot, Fixture, FixtureOptions};
    let dir = tempfile::tempdir().unwrap();
    let committed = json(&root().join("reports/sample/report.json"));
    let end = committed["time_range_ns"][1].as_i64().unwrap();
    let mut f = Fixture::in_memory(FixtureOptions::default());
    let late = end + (23 * 3600 + 59 * 60) * 1_000_000_000;
    f.plot(&plot(Some("R1"), late, 120_000.0, 45.0), late as u64);
    let stray = dir.path().join("stray.mcap");
    std::fs::write(&stray, f.into_bytes()).unwrap();
    let out = dir.path().join("o");
    run(&["audit", p(&sample()), p(&stray), "--out", p(&out)]);
    let report = json(&out.join("report.json"));
    assert_eq!(report["input"]["isolated_plots"], 1);
    let warnings = report["warnings"].as_array().unwrap();
    assert!(
        warnings
            .iter()
            .any(|w| w.as_str().unwrap().contains("sensor R1: 1 plot(s)")),
        "{warnings:?}"
    );
    assert_eq!(report["sensors"], committed["sensors"]);
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("part of the night is missing or was left out"));
}

/// A recording cut short is audited as far as it goes, and the report
/// says so at its top (not only on stderr).
#[test]
fn a_truncated_recording_is_named_in_the_report() {
    let dir = tempfile::tempdir().unwrap();
    let bytes = std::fs::read(sample()).unwrap();
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 3 / 5]).unwrap();
    let out = dir.path().join("o");
    run(&["audit", p(&cut), "--out", p(&out)]);
    let report = json(&out.join("report.json"));
    let warnings = report["warnings"].as_array().unwrap();
    assert!(
        warnings.iter().any(|w| {
            let w = w.as_str().unwrap();
            w.starts_with("cut.mcap: ") && w.contains("truncated")
        }),
        "{warnings:?}"
    );
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(html.contains("class=\"warn\""));
}

/// One input that is not a recording among good ones costs that input
/// only: the audit reports the rest, names the bad file in the report's
/// warnings and in the quarantine, and exits 3 ("partial"); alone, the
/// same file is an error (exit 2) and no report is written.
#[test]
fn a_bad_file_among_good_ones_costs_only_that_file() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.mcap");
    std::fs::write(&bad, b"not a recording\n").unwrap();
    let out = dir.path().join("o");
    let o = radalign(&[
        "audit",
        p(&bad),
        p(&sample()),
        "--out",
        p(&out),
        "--no-comparison",
    ]);
    assert_eq!(
        o.status.code(),
        Some(3),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let report = json(&out.join("report.json"));
    let full = json(&root().join("reports/sample/report.json"));
    assert_eq!(report["tracking"], full["tracking"]);
    assert_eq!(report["input"]["plots"], full["input"]["plots"]);
    let warnings = report["warnings"].as_array().unwrap();
    assert!(
        warnings.iter().any(|w| {
            let w = w.as_str().unwrap();
            w.starts_with("bad.mcap: not read: ") && w.contains("not an MCAP file")
        }),
        "{warnings:?}"
    );
    assert!(out.join("outputs.json").exists());

    let alone = dir.path().join("alone");
    let o = radalign(&["audit", p(&bad), "--out", p(&alone)]);
    assert_eq!(o.status.code(), Some(2));
    refused(&o, "bad.mcap");
    assert!(!alone.join("report.json").exists());
}

/// A run folder makes its own report: `report --run RUN` needs neither
/// `--sensors` nor the store (the replay copies the descriptions in), and
/// gives the audit's report byte for byte.
#[test]
fn a_run_folder_reports_without_its_store() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o");
    run(&["audit", p(&sample()), "--out", p(&out)]);
    std::fs::rename(out.join("store"), dir.path().join("elsewhere")).unwrap();
    let again = dir.path().join("again");
    run(&["report", "--run", p(&out.join("run")), "--out", p(&again)]);
    assert_eq!(
        std::fs::read(again.join("report.json")).unwrap(),
        std::fs::read(out.join("report.json")).unwrap()
    );
}

/// The five report files are one publication: `outputs.json`, written
/// last, names each with its SHA-256 and the run id that every file
/// carries. An audit that fails withdraws the previous publication first,
/// so nothing stale looks current; a replay without bias control into a
/// used run folder leaves no bias.json of the earlier run behind.
#[test]
fn outputs_are_one_publication_and_never_stale() {
    use sha2::{Digest, Sha256};
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o");
    run(&["audit", p(&sample()), "--out", p(&out)]);
    let run_id = json(&out.join("run/run.json"))["run_id"]
        .as_str()
        .unwrap()
        .to_string();
    assert_eq!(run_id.len(), 16);
    let m = json(&out.join("outputs.json"));
    assert_eq!(m["format"], "radalign.outputs/1");
    assert_eq!(m["run_id"], run_id.as_str());
    let files = m["files"].as_array().unwrap();
    assert_eq!(files.len(), 5);
    for f in files {
        let bytes = std::fs::read(out.join(f["name"].as_str().unwrap())).unwrap();
        let h: String = Sha256::digest(&bytes)
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect();
        assert_eq!(f["sha256"], h.as_str(), "{f}");
        let text = String::from_utf8_lossy(&bytes);
        assert!(text.contains(&run_id), "{} lacks the run id", f["name"]);
    }
    // A bad configuration is refused before any work: last night's set
    // stays whole.
    let bad = dir.path().join("bad.json");
    std::fs::write(&bad, r#"{"input": {"isolation_gap_s": -1}}"#).unwrap();
    let o = radalign(&["audit", p(&sample()), "--out", p(&out), "--config", p(&bad)]);
    refused(&o, "isolation_gap_s");
    assert!(out.join("outputs.json").exists() && out.join("store/manifest.json").exists());
    // So is a time reference that cannot be a sensor id.
    let o = radalign(&[
        "audit",
        p(&sample()),
        "--out",
        p(&out),
        "--time-reference",
        "R 1",
    ]);
    refused(&o, "--time-reference");
    assert!(out.join("outputs.json").exists() && out.join("store/manifest.json").exists());
    // An audit that fails after the ingest (an unknown time reference)
    // leaves nothing that looks current.
    let o = radalign(&[
        "audit",
        p(&sample()),
        "--out",
        p(&out),
        "--time-reference",
        "R9",
    ]);
    assert!(!o.status.success());
    for name in ["outputs.json", "report.json", "corrections.csv"] {
        assert!(!out.join(name).exists(), "stale {name} left");
    }
    // replay --no-bias into the run folder of a replay with bias control.
    run(&["audit", p(&sample()), "--out", p(&out)]);
    assert!(out.join("run/bias.json").exists());
    let killed = out.join("run/tracks.parquet.4242.tmp");
    std::fs::write(&killed, b"a killed replay's").unwrap();
    run(&[
        "replay",
        "--store",
        p(&out.join("store")),
        "--out",
        p(&out.join("run")),
        "--no-bias",
    ]);
    assert!(!out.join("run/bias.json").exists());
    assert!(!out.join("run/registration.json").exists());
    assert!(!killed.exists(), "a killed replay's temp file left");
}

/// A FIFO (which would block the ingest for ever), an empty file and a
/// folder without recordings are refused before any work starts, naming
/// the input; no report is written.
#[cfg(unix)]
#[test]
fn inputs_that_hold_nothing_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("feed.mcap");
    let made = Command::new("mkfifo").arg(&fifo).status();
    let empty = dir.path().join("empty.mcap");
    std::fs::write(&empty, b"").unwrap();
    let folder = dir.path().join("nothing");
    std::fs::create_dir_all(&folder).unwrap();
    std::fs::write(folder.join("readme.txt"), b"no recording").unwrap();
    let mut cases = vec![(empty, "empty file"), (folder, "holds no *.mcap")];
    if made.is_ok_and(|s| s.success()) {
        cases.push((fifo, "not a regular file"));
    }
    for (input, why) in cases {
        let out = dir.path().join("o");
        let o = radalign(&["audit", p(&input), "--out", p(&out)]);
        refused(&o, why);
        assert!(!out.join("report.json").exists());
    }
}

/// A damaged store is refused, naming the part, instead of replayed as if
/// it were whole: a part swapped for another sensor's, a part with flipped
/// bytes (even one bit: each part's SHA-256 is in the manifest), and, at
/// the next ingest, a part that was deleted.
#[test]
fn a_damaged_store_part_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let store = dir.path().join("store");
    run(&["ingest", p(&sample()), "--store", p(&store)]);
    let manifest = json(&store.join("manifest.json"));
    let parts: Vec<(String, u64)> = manifest["parts"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| {
            (
                x["path"].as_str().unwrap().to_string(),
                x["rows"].as_u64().unwrap(),
            )
        })
        .collect();
    let replay = |tag: &str| {
        radalign(&[
            "replay",
            "--store",
            p(&store),
            "--out",
            p(&dir.path().join(tag)),
        ])
    };
    let pristine: Vec<(PathBuf, Vec<u8>)> = parts
        .iter()
        .map(|(rel, _)| {
            let f = store.join(rel);
            let b = std::fs::read(&f).unwrap();
            (f, b)
        })
        .collect();
    // Swap: the first part's file replaced by one with another row count.
    let other = parts.iter().position(|x| x.1 != parts[0].1).unwrap();
    std::fs::write(&pristine[0].0, &pristine[other].1).unwrap();
    let o = replay("swapped");
    refused(&o, "the manifest committed");
    refused(&o, &parts[0].0);
    std::fs::write(&pristine[0].0, &pristine[0].1).unwrap();
    // Flipped bytes in the middle of the largest part.
    let big = (0..parts.len()).max_by_key(|&i| parts[i].1).unwrap();
    let mut b = pristine[big].1.clone();
    let mid = b.len() / 2;
    for x in &mut b[mid..mid + 64] {
        *x ^= 0xA5;
    }
    std::fs::write(&pristine[big].0, &b).unwrap();
    let o = replay("flipped");
    assert!(!o.status.success(), "a damaged part replayed with exit 0");
    assert!(
        String::from_utf8_lossy(&o.stderr).contains(&parts[big].0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    // One flipped bit, which would decode to a plausible value: the
    // checksum the manifest committed catches it.
    let mut b = pristine[big].1.clone();
    b[mid] ^= 0x01;
    std::fs::write(&pristine[big].0, &b).unwrap();
    let o = replay("one_bit");
    refused(&o, "SHA-256");
    refused(&o, &parts[big].0);
    std::fs::write(&pristine[big].0, &pristine[big].1).unwrap();
    assert!(replay("restored").status.success());
    // A deleted part: a re-ingest must not call the recording "already in
    // store" and leave the hole; it refuses, naming the part.
    std::fs::remove_file(&pristine[0].0).unwrap();
    let o = radalign(&["ingest", p(&sample()), "--store", p(&store)]);
    refused(&o, "missing");
    refused(&o, &parts[0].0);
}

/// What was quarantined is in the report, by file and reason, not only on
/// stderr.
#[test]
fn quarantine_reasons_are_in_the_report() {
    use radalign_testkit::{plot, Fixture, FixtureOptions};
    let dir = tempfile::tempdir().unwrap();
    let committed = json(&root().join("reports/sample/report.json"));
    let t = committed["time_range_ns"][0].as_i64().unwrap() + 60_000_000_000;
    let mut f = Fixture::in_memory(FixtureOptions::default());
    for k in 0..3 {
        let mut bad = plot(Some("R1"), t + k, 100_000.0, 10.0);
        bad.range_m = -5.0;
        f.plot(&bad, (t + k) as u64);
    }
    let bad = dir.path().join("bad.mcap");
    std::fs::write(&bad, f.into_bytes()).unwrap();
    let out = dir.path().join("o");
    run(&["audit", p(&sample()), p(&bad), "--out", p(&out)]);
    let report = json(&out.join("report.json"));
    let warnings: Vec<&str> = report["warnings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|w| w.as_str().unwrap())
        .collect();
    assert!(
        warnings
            .iter()
            .any(|w| w.starts_with("bad.mcap: 3 ") && w.contains("quarantined")),
        "{warnings:?}"
    );
    assert_eq!(report["input"]["quarantined"], 3);
}

/// What a cron job sees: by default stage lines with UTC times and the
/// replay's progress at every tenth also when stderr is not a terminal;
/// `--quiet` leaves stderr empty on a clean night; `--json` prints one
/// summary on stdout whose numbers are the report's.
#[test]
fn the_cron_log_quiet_and_json_modes() {
    let dir = tempfile::tempdir().unwrap();
    let o = radalign(&[
        "audit",
        p(&sample()),
        "--out",
        p(&dir.path().join("a")),
        "--no-comparison",
    ]);
    assert!(o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    for needle in [
        "audit: [1/3] ingest (20",
        "audit: [2/3] replay",
        "replay: ",
        " % (",
        "plots/s",
        "audit: [3/3] report",
    ] {
        assert!(err.contains(needle), "no {needle:?} in {err}");
    }
    let o = radalign(&[
        "audit",
        p(&sample()),
        "--out",
        p(&dir.path().join("q")),
        "--no-comparison",
        "--quiet",
    ]);
    assert!(o.status.success());
    assert!(
        o.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let out = dir.path().join("j");
    let o = radalign(&[
        "audit",
        p(&sample()),
        "--out",
        p(&out),
        "--no-comparison",
        "--json",
    ]);
    assert!(o.status.success());
    assert!(
        o.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).expect("one JSON document");
    let report = json(&out.join("report.json"));
    assert_eq!(s["status"], 0);
    assert_eq!(s["report"]["run_id"], report["run_id"]);
    assert_eq!(s["report"]["sensors"], 6);
    assert_eq!(s["tracking"]["plots"], report["tracking"]["plots"]);
    assert_eq!(s["ingest"]["counts"]["plots"], report["input"]["plots"]);
}
