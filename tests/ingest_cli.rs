//! The `radalign ingest` command: exit status, summary line, --json, and
//! crash safety under SIGKILL at arbitrary points.

use radalign::store::{StoreReader, TimeRange};
use radalign_testkit::{plot, sensor, Fixture, FixtureOptions};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

const T0: i64 = 1_767_225_600_000_000_000;
const BIN: &str = env!("CARGO_BIN_EXE_radalign");

fn recording(dir: &Path, name: &str, n: usize, offset: f64) -> PathBuf {
    let mut f = Fixture::new(
        std::io::Cursor::new(Vec::new()),
        FixtureOptions {
            chunk_size: Some(256 * 1024),
            ..Default::default()
        },
    );
    for i in 0..8 {
        f.sensor(&sensor(&format!("S{i}"), 50.0, 8.0), T0 as u64);
    }
    for i in 0..n {
        let t = T0 + i as i64 * 3_000_000;
        let id = format!("S{}", i % 8);
        f.plot(
            &plot(
                Some(&id),
                t,
                2000.0 + offset + i as f64 * 0.5,
                (i % 3600) as f64 * 0.1,
            ),
            t as u64,
        );
    }
    let p = dir.join(name);
    std::fs::write(&p, f.finish().into_inner()).unwrap();
    p
}

fn count(store: &Path) -> usize {
    let r = StoreReader::open(store).unwrap();
    r.plots(TimeRange::ALL)
        .unwrap()
        .inspect(|p| assert!(p.is_ok(), "{p:?}"))
        .count()
}

#[test]
fn exit_status_summary_and_json() {
    let dir = tempfile::tempdir().unwrap();
    let a = recording(dir.path(), "a.mcap", 500, 0.0);
    let store = dir.path().join("store");
    let out = Command::new(BIN)
        .arg("ingest")
        .arg(&a)
        .arg("--store")
        .arg(&store)
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let line = String::from_utf8_lossy(&out.stdout);
    assert!(
        line.contains("messages 508 = sensor 8 + plot 500 + quarantined 0 + skipped 0"),
        "{line}"
    );
    assert!(
        line.contains("plots 500 = stored 500 + duplicates 0 + quarantined 0"),
        "{line}"
    );

    // Folder input, --json: the file is already ingested.
    let out = Command::new(BIN)
        .arg("ingest")
        .arg(dir.path())
        .arg("--store")
        .arg(&store)
        .arg("--json")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(0));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["files"][0]["status"], "already_ingested");
    assert_eq!(v["store_plots"], 500);

    // Unreadable path: exit 2, the message names it.
    let out = Command::new(BIN)
        .arg("ingest")
        .arg(dir.path().join("nope.mcap"))
        .arg("--store")
        .arg(&store)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("nope.mcap"));

    // A bad --sensors file: exit 2, naming it.
    let bad = dir.path().join("sensors.json");
    std::fs::write(&bad, b"[{\"id\": \"x\"}]").unwrap();
    let out = Command::new(BIN)
        .arg("ingest")
        .arg(&a)
        .arg("--store")
        .arg(&store)
        .arg("--sensors")
        .arg(&bad)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("sensors.json"));
}

/// Every file under the store that the manifest does not account for.
fn debris(store: &Path) -> Vec<PathBuf> {
    let r = StoreReader::open(store).unwrap();
    let m = r.manifest();
    let mut listed: Vec<PathBuf> = m.parts.iter().map(|p| store.join(&p.path)).collect();
    listed.extend(m.quarantine.iter().map(|q| store.join(&q.path)));
    listed.push(store.join("manifest.json"));
    listed.push(store.join("sensors.json"));
    let mut out = Vec::new();
    let mut stack = vec![store.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if !listed.contains(&p) {
                out.push(p);
            }
        }
    }
    out
}

#[test]
fn sigkill_leaves_the_store_before_or_after() {
    let dir = tempfile::tempdir().unwrap();
    let a = recording(dir.path(), "a.mcap", 2_000, 0.0);
    let b = recording(dir.path(), "b.mcap", 100_000, 0.25);
    // Reference: what the store holds after a complete second ingest.
    let reference = dir.path().join("reference");
    for f in [&a, &b] {
        let st = Command::new(BIN)
            .arg("ingest")
            .arg(f)
            .arg("--store")
            .arg(&reference)
            .output()
            .unwrap();
        assert!(st.status.success());
    }
    let after = count(&reference);
    let before = 2_000;
    let mut outcomes = [0usize; 2];
    for (k, delay_ms) in [5u64, 40, 120, 250, 500, 800].iter().enumerate() {
        let store = dir.path().join(format!("store{k}"));
        let st = Command::new(BIN)
            .arg("ingest")
            .arg(&a)
            .arg("--store")
            .arg(&store)
            .output()
            .unwrap();
        assert!(st.status.success());
        let mut child = Command::new(BIN)
            .arg("ingest")
            .arg(&b)
            .arg("--store")
            .arg(&store)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        std::thread::sleep(Duration::from_millis(*delay_ms));
        let _ = child.kill();
        let _ = child.wait();
        let n = count(&store);
        let files = StoreReader::open(&store).unwrap().manifest().files.len();
        match n {
            x if x == before => {
                assert_eq!(files, 1);
                outcomes[0] += 1;
            }
            x if x == after => {
                assert_eq!(files, 2);
                outcomes[1] += 1;
            }
            x => panic!("killed after {delay_ms} ms: {x} plots, neither {before} nor {after}"),
        }
        // The next ingest completes the work and clears the debris.
        let st = Command::new(BIN)
            .arg("ingest")
            .arg(&b)
            .arg("--store")
            .arg(&store)
            .output()
            .unwrap();
        assert!(
            st.status.success(),
            "{}",
            String::from_utf8_lossy(&st.stderr)
        );
        assert_eq!(count(&store), after);
        assert_eq!(debris(&store), Vec::<PathBuf>::new());
    }
    eprintln!("outcomes (before, after): {outcomes:?}");
    assert!(
        outcomes[0] > 0,
        "no kill landed inside the ingest: input too small"
    );
}
