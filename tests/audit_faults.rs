//! Fault injection: the audit killed (SIGKILL) at each of its renames and
//! at points in between never leaves a publication that is stale or mixed.
//! After every kill the out folder holds either no publication (no
//! `outputs.json`) or one whose `outputs.json` lists files that all exist,
//! match their SHA-256 and carry its run id; and the next audit into the
//! same folder succeeds and reproduces the clean run's files.
//!
//! The kills come from strace's fault injection (`-e inject=rename:
//! signal=SIGKILL:when=N`), which needs strace (`.ci/run` installs it).

use std::path::{Path, PathBuf};
use std::process::Command;

use sha2::{Digest, Sha256};

mod common;
use common::{bin, json, root};

fn sample() -> PathBuf {
    root().join("samples/sample/recording.mcap")
}

fn audit_args(out: &Path) -> Vec<String> {
    vec![
        "audit".into(),
        sample().display().to_string(),
        "--out".into(),
        out.display().to_string(),
        // The comparison replay adds renames but no new kind of output.
        "--no-comparison".into(),
    ]
}

fn has_strace() -> bool {
    Command::new("strace")
        .arg("-V")
        .output()
        .is_ok_and(|o| o.status.success())
}

/// Runs the audit under strace, killed at its `n`th rename; returns the
/// renames strace saw when `n` is None (a clean traced run).
fn traced_audit(out: &Path, kill_at: Option<usize>, log: &Path) -> std::process::ExitStatus {
    let mut cmd = Command::new("strace");
    cmd.args(["-f", "-qq", "-e", "trace=rename,renameat,renameat2", "-o"])
        .arg(log);
    if let Some(n) = kill_at {
        cmd.args([
            "-e",
            &format!("inject=rename,renameat,renameat2:signal=SIGKILL:when={n}"),
        ]);
    }
    cmd.arg(bin())
        .args(audit_args(out))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .status()
        .expect("run strace")
}

fn sha256_hex(path: &Path) -> String {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    Sha256::digest(&bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// The publication invariant; `what` names the kill for the message.
fn check_publication(out: &Path, what: &str) {
    let manifest = out.join("outputs.json");
    if !manifest.exists() {
        return;
    }
    let m = json(&manifest);
    let run_id = m["run_id"]
        .as_str()
        .unwrap_or_else(|| panic!("{what}: no run_id"));
    let files = m["files"]
        .as_array()
        .unwrap_or_else(|| panic!("{what}: no files"));
    assert_eq!(files.len(), 5, "{what}: {m}");
    for f in files {
        let name = f["name"].as_str().unwrap();
        let path = out.join(name);
        assert_eq!(
            sha256_hex(&path),
            f["sha256"].as_str().unwrap(),
            "{what}: {name} does not match outputs.json"
        );
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(
            text.contains(run_id),
            "{what}: {name} lacks run id {run_id}"
        );
    }
}

#[test]
fn a_killed_audit_never_leaves_a_stale_or_mixed_publication() {
    assert!(
        has_strace(),
        "strace is needed for the fault-injection test (.ci/run installs it)"
    );
    let dir = tempfile::tempdir().unwrap();
    let clean = dir.path().join("clean");
    let log = dir.path().join("strace.log");
    assert!(traced_audit(&clean, None, &log).success());
    let renames = std::fs::read_to_string(&log)
        .unwrap()
        .lines()
        .filter(|l| l.contains("rename") && l.contains("= 0"))
        .count();
    assert!(renames >= 20, "only {renames} renames seen");
    check_publication(&clean, "clean run");
    let want = std::fs::read(clean.join("report.json")).unwrap();

    // One folder for all kills: each starts from the debris of the last,
    // as a nightly job killed night after night would.
    let out = dir.path().join("killed");
    assert!(Command::new(bin())
        .args(audit_args(&out))
        .output()
        .unwrap()
        .status
        .success());
    for n in 1..=renames {
        let status = traced_audit(&out, Some(n), &log);
        assert!(
            !status.success(),
            "kill at rename {n} did not stop the audit"
        );
        check_publication(&out, &format!("killed at rename {n}"));
    }
    // Kills between renames, while data is written.
    for ms in [150u64, 400, 900, 1600] {
        let mut child = Command::new(bin())
            .args(audit_args(&out))
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        std::thread::sleep(std::time::Duration::from_millis(ms));
        let _ = child.kill();
        let _ = child.wait();
        check_publication(&out, &format!("killed after {ms} ms"));
    }
    let o = Command::new(bin()).args(audit_args(&out)).output().unwrap();
    assert!(
        o.status.success(),
        "audit after the kills: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    check_publication(&out, "final run");
    assert_eq!(std::fs::read(out.join("report.json")).unwrap(), want);
    let debris: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".tmp"))
        .collect();
    assert!(debris.is_empty(), "debris left: {debris:?}");
}
