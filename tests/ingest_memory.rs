//! Hostile inputs must not make ingest allocate what their length fields
//! claim: memory follows the data that arrive. Each case runs the real
//! binary and reads its peak resident set from `wait4`.

mod common;

use radalign::model::PlotBatchMsg;
use radalign_testkit::{plot, sensor, Fixture, FixtureOptions};
use std::path::Path;
use std::process::{Command, Stdio};

const T0: i64 = 1_700_000_000_000_000_000;

/// Runs `radalign ingest INPUT --store STORE`; returns the exit code and
/// the child's peak RSS in MiB.
// The child is reaped by `wait4` below, which also gives its rusage.
#[allow(clippy::zombie_processes)]
fn ingest_peak(input: &Path, store: &Path) -> (i32, f64) {
    let child = Command::new(common::bin())
        .args(["ingest", "--store"])
        .arg(store)
        .arg(input)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn radalign");
    let pid = child.id() as libc::pid_t;
    let mut status = 0;
    // SAFETY: a zeroed rusage is a valid out-parameter; the pid is our child,
    // reaped here instead of by `Child::wait`.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    let r = unsafe { libc::wait4(pid, &mut status, 0, &mut usage) };
    assert_eq!(r, pid, "wait4");
    assert!(libc::WIFEXITED(status), "radalign killed: {status}");
    (libc::WEXITSTATUS(status), usage.ru_maxrss as f64 / 1024.0)
}

fn small_recording() -> Vec<u8> {
    let mut f = Fixture::in_memory(FixtureOptions {
        chunk_size: Some(16 * 1024),
        ..FixtureOptions::default()
    });
    f.sensor(&sensor("R1", 50.0, 8.0), T0 as u64);
    for i in 0..3000i64 {
        let t = T0 + i * 1_000_000_000;
        f.plot(
            &plot(Some("R1"), t, 5e4 + i as f64, (i % 360) as f64),
            t as u64,
        );
    }
    f.into_bytes()
}

/// A baseline: the same binary on a small, sound recording.
fn baseline(dir: &Path) -> f64 {
    let input = dir.join("sound.mcap");
    std::fs::write(&input, small_recording()).unwrap();
    let (code, peak) = ingest_peak(&input, &dir.join("store-sound"));
    assert_eq!(code, 0);
    peak
}

#[test]
fn length_fields_do_not_allocate_what_they_claim() {
    let dir = tempfile::tempdir().unwrap();
    let base = baseline(dir.path());
    let claim: u64 = 250 << 20;

    // A chunk whose header claims 250 MiB uncompressed over a few KiB.
    let mut lying = small_recording();
    let s = mcap::Summary::read(&lying).unwrap().unwrap();
    let ci = &s.chunk_indexes[1];
    let at = ci.chunk_start_offset as usize + 9 + 16;
    lying[at..at + 8].copy_from_slice(&claim.to_le_bytes());
    let input = dir.path().join("lying-chunk.mcap");
    std::fs::write(&input, &lying).unwrap();
    let (code, peak) = ingest_peak(&input, &dir.path().join("store-lying"));
    assert_eq!(code, 0, "the rest of the file is used");
    assert!(peak < base + 40.0, "peak {peak:.0} MiB, baseline {base:.0}");

    // A schema record whose name claims 2 GiB, right after the header (the
    // mcap crate's parser would reserve the claim; a fuzzer found it).
    let mut hostile = small_recording();
    let header_len = u64::from_le_bytes(hostile[9..17].try_into().unwrap()) as usize;
    let mut schema = vec![0x03];
    let body: Vec<u8> = [
        &7u16.to_le_bytes()[..],
        &0x8888_8888u32.to_le_bytes(),
        b"name",
    ]
    .concat();
    schema.extend_from_slice(&(body.len() as u64).to_le_bytes());
    schema.extend_from_slice(&body);
    let at = 8 + 9 + header_len;
    hostile.splice(at..at, schema);
    let input = dir.path().join("hostile-schema.mcap");
    std::fs::write(&input, &hostile).unwrap();
    let (code, peak) = ingest_peak(&input, &dir.path().join("store-schema"));
    assert_eq!(code, 0, "the rest of the file is used");
    assert!(peak < base + 40.0, "peak {peak:.0} MiB, baseline {base:.0}");

    // A file that ends 1 KiB into a chunk record claiming 250 MiB.
    let mut cut = small_recording();
    let s = mcap::Summary::read(&cut).unwrap().unwrap();
    let at = s.chunk_indexes[2].chunk_start_offset as usize;
    cut.truncate(at);
    cut.push(0x06);
    cut.extend_from_slice(&claim.to_le_bytes());
    cut.extend_from_slice(&[0u8; 1024]);
    let input = dir.path().join("truncated-claim.mcap");
    std::fs::write(&input, &cut).unwrap();
    let (code, peak) = ingest_peak(&input, &dir.path().join("store-cut"));
    assert_eq!(code, 0, "a truncated file keeps what it holds");
    assert!(peak < base + 40.0, "peak {peak:.0} MiB, baseline {base:.0}");
}

const PLOTS: i64 = 2_000_000;

/// The inputs of the batch test. They are written by a child process
/// (this test binary, run for `write_input` alone): a child's peak RSS
/// includes its parent's peak at the spawn, so the process that measures
/// must never hold a large input itself.
#[test]
fn write_input() {
    let (Ok(case), Ok(out)) = (std::env::var("MEMTEST_CASE"), std::env::var("MEMTEST_OUT")) else {
        return;
    };
    let plot_at = |i: i64| plot(None, T0 + i * 1_000_000, 5e4 + (i % 1000) as f64, 10.0);
    let mut f = Fixture::new(
        std::io::BufWriter::new(std::fs::File::create(&out).unwrap()),
        FixtureOptions::default(),
    );
    f.sensor(&sensor("R1", 50.0, 8.0), T0 as u64);
    if case == "single" {
        for i in 0..PLOTS {
            let mut p = plot_at(i);
            p.sensor = Some("R1".into());
            f.plot(&p, p.time_ns as u64);
        }
    } else {
        let batch = PlotBatchMsg {
            sensor: "R1".into(),
            plots: (0..PLOTS).map(plot_at).collect(),
        };
        let json = serde_json::to_vec(&batch).unwrap().len();
        std::fs::write(format!("{out}.json-bytes"), json.to_string()).unwrap();
        f.batch(&batch, T0 as u64);
    }
    f.finish();
}

fn write_in_child(case: &str, out: &Path) {
    let ok = Command::new(std::env::current_exe().unwrap())
        .args(["--exact", "write_input", "--test-threads", "1"])
        .env("MEMTEST_CASE", case)
        .env("MEMTEST_OUT", out)
        .stdout(Stdio::null())
        .status()
        .unwrap()
        .success();
    assert!(ok, "writing the {case} input");
}

/// One batch message of two million plots costs what the same plots cost
/// as single messages plus its JSON once: no wire-form copy of the batch and
/// no decoded copy of all its plots beside the spill.
#[test]
fn a_huge_batch_is_decoded_in_one_pass() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("single.mcap");
    write_in_child("single", &input);
    let (code, single_peak) = ingest_peak(&input, &dir.path().join("store-single"));
    assert_eq!(code, 0);
    std::fs::remove_file(&input).unwrap();

    let input = dir.path().join("huge-batch.mcap");
    write_in_child("batch", &input);
    let json_bytes: f64 = std::fs::read_to_string(dir.path().join("huge-batch.mcap.json-bytes"))
        .unwrap()
        .parse()
        .unwrap();
    let json_mib = json_bytes / (1 << 20) as f64;
    let (code, peak) = ingest_peak(&input, &dir.path().join("store"));
    assert_eq!(code, 0);
    // The margin holds the compressed chunk (read, then handed over) and
    // the decoder's buffers.
    let bound = single_peak + json_mib + 48.0;
    assert!(
        peak < bound,
        "batch of {json_mib:.0} MiB JSON: peak {peak:.0} MiB; as single messages {single_peak:.0} MiB"
    );
}
