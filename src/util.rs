//! Small shared helpers: atomic file output, a process lock file, a stable
//! hash, the integer-key hasher of the hot maps and UTC date arithmetic.
//! No stage logic lives here.

use std::fs;
use std::io::{self, Write};
use std::path::{Path, PathBuf};

/// 64-bit FNV-1a: stable across platforms and versions, unlike std's hasher.
#[derive(Debug, Clone)]
pub struct Fnv64(u64);

impl Default for Fnv64 {
    fn default() -> Self {
        Self::new()
    }
}

impl Fnv64 {
    pub fn new() -> Self {
        Fnv64(0xcbf2_9ce4_8422_2325)
    }
    pub fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 ^= b as u64;
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    pub fn finish(&self) -> u64 {
        self.0
    }
}

/// Why a lock file could not be taken.
#[derive(Debug)]
pub enum LockError {
    /// A live process holds it (its pid as the file says).
    Held {
        path: PathBuf,
        pid: String,
    },
    Io {
        path: PathBuf,
        source: io::Error,
    },
}

/// A lock file naming the process that holds it (pid and its start time),
/// created exclusively and removed when dropped. A lock whose process is
/// gone (a kill) is taken over, and so is one whose pid now belongs to
/// another process (another start time: a reboot, another pid namespace).
#[derive(Debug)]
pub struct PidLock {
    path: PathBuf,
}

impl PidLock {
    pub fn acquire(path: &Path) -> Result<PidLock, LockError> {
        let io_err = |source| LockError::Io {
            path: path.to_path_buf(),
            source,
        };
        for _ in 0..2 {
            match fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(path)
            {
                Ok(mut f) => {
                    let me = std::process::id();
                    match process_start(&me.to_string()) {
                        Some(t) => write!(f, "{me} {t}"),
                        None => write!(f, "{me}"),
                    }
                    .map_err(io_err)?;
                    return Ok(PidLock {
                        path: path.to_path_buf(),
                    });
                }
                Err(e) if e.kind() == io::ErrorKind::AlreadyExists => {
                    let text = fs::read_to_string(path).unwrap_or_default();
                    let mut words = text.split_whitespace();
                    let pid = words.next().unwrap_or("").to_string();
                    let started = words.next();
                    let alive = !pid.is_empty()
                        && pid.bytes().all(|c| c.is_ascii_digit())
                        && match (started, process_start(&pid)) {
                            (Some(a), Some(b)) => a == b,
                            (None, _) => Path::new("/proc").join(&pid).exists(),
                            (Some(_), None) => false,
                        };
                    if alive {
                        return Err(LockError::Held {
                            path: path.to_path_buf(),
                            pid,
                        });
                    }
                    let _ = fs::remove_file(path);
                }
                Err(e) => return Err(io_err(e)),
            }
        }
        Err(LockError::Held {
            path: path.to_path_buf(),
            pid: "unknown".into(),
        })
    }
}

/// A process's start time (clock ticks since boot, `/proc/PID/stat` field
/// 22): with the pid it names one process.
fn process_start(pid: &str) -> Option<String> {
    let stat = fs::read_to_string(Path::new("/proc").join(pid).join("stat")).ok()?;
    // The command name (field 2) may hold spaces; it ends at the last ')'.
    let rest = &stat[stat.rfind(')')? + 1..];
    rest.split_whitespace().nth(19).map(str::to_string)
}

impl Drop for PidLock {
    fn drop(&mut self) {
        let _ = fs::remove_file(&self.path);
    }
}

/// The temporary name a file is written under before its rename.
pub fn temp_path_for(path: &Path) -> PathBuf {
    let mut name = path
        .file_name()
        .map(|n| n.to_os_string())
        .unwrap_or_default();
    name.push(format!(".{}.tmp", std::process::id()));
    path.with_file_name(name)
}

/// The file name a temporary name of [`temp_path_for`] (`<name>.<pid>.tmp`)
/// stands for; `None` for any other name.
pub fn temp_target(name: &str) -> Option<&str> {
    match name.strip_suffix(".tmp").and_then(|t| t.rsplit_once('.')) {
        Some((b, pid)) if !pid.is_empty() && pid.bytes().all(|c| c.is_ascii_digit()) => Some(b),
        _ => None,
    }
}

/// The last component of `path` (lossy UTF-8), or the whole path when it
/// has none: names a file in a report without its folder.
pub fn file_name_of(path: &Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| path.display().to_string())
}

/// A folder's entries sorted by name: a scan that stops at the first
/// finding names the same one on every machine.
pub fn sorted_dir_entries(dir: &Path) -> io::Result<Vec<fs::DirEntry>> {
    let mut entries: Vec<fs::DirEntry> = fs::read_dir(dir)?.collect::<Result<_, _>>()?;
    entries.sort_by_key(|e| e.file_name());
    Ok(entries)
}

/// SHA-256 (lower-case hex) and length of a file, streamed.
pub fn sha256_file(path: &Path) -> io::Result<(String, u64)> {
    use sha2::{Digest, Sha256};
    use std::io::Read;
    let mut f = fs::File::open(path)?;
    let mut h = Sha256::new();
    let mut buf = vec![0u8; 1 << 20];
    let mut total = 0u64;
    loop {
        let n = f.read(&mut buf)?;
        if n == 0 {
            break;
        }
        total += n as u64;
        h.update(&buf[..n]);
    }
    Ok((hex(&h.finalize()), total))
}

/// Lower-case hex of `bytes` (a digest).
pub fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// Removes `path`; a file already gone is no error.
pub fn remove_file_if_exists(path: &Path) -> io::Result<()> {
    match fs::remove_file(path) {
        Err(e) if e.kind() != io::ErrorKind::NotFound => Err(e),
        _ => Ok(()),
    }
}

/// Writes `bytes` to `path` atomically: a temp file beside it, fsync, rename.
/// A crash leaves either the old file or the complete new one.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> io::Result<()> {
    let tmp = temp_path_for(path);
    {
        let mut f = fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
    }
    fs::rename(&tmp, path).inspect_err(|_| {
        let _ = fs::remove_file(&tmp);
    })?;
    sync_parent(path);
    Ok(())
}

/// Flushes the folder holding `path`, so that a rename into it survives a
/// power cut. Best effort: not every file system can sync a folder.
pub fn sync_parent(path: &Path) {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    if let Ok(d) = fs::File::open(dir) {
        let _ = d.sync_all();
    }
}

/// Publishes several files in `dir` as one set: `manifest` (the file that
/// says the set is complete) is removed first, every file is written and
/// fsynced under its temp name, then all are renamed into place, and the
/// manifest, from `manifest_bytes` of the final files, is written last. A
/// crash at any point leaves no manifest beside a mixed set; readers that
/// check it never take one for the other.
pub fn publish_set<F>(
    dir: &Path,
    files: &[(&str, &[u8])],
    manifest: &str,
    manifest_bytes: F,
) -> io::Result<()>
where
    F: FnOnce() -> Vec<u8>,
{
    let m = dir.join(manifest);
    remove_file_if_exists(&m)?;
    let mut staged = Vec::with_capacity(files.len());
    let result = (|| {
        for (name, bytes) in files {
            let path = dir.join(name);
            let tmp = temp_path_for(&path);
            staged.push((tmp.clone(), path));
            let mut f = fs::File::create(&tmp)?;
            f.write_all(bytes)?;
            f.sync_all()?;
        }
        for (tmp, path) in &staged {
            fs::rename(tmp, path)?;
        }
        Ok(())
    })();
    if result.is_err() {
        for (tmp, _) in &staged {
            let _ = fs::remove_file(tmp);
        }
        return result;
    }
    write_atomic(&m, &manifest_bytes())?;
    // The renames are durable only once the folder is.
    sync_parent(&dir.join(manifest));
    Ok(())
}

/// The first member of the JSON object `given` that `template` (a
/// serialized default of the type, naming every field) lacks. For types
/// with flattened fields, where serde cannot `deny_unknown_fields`: a
/// misspelt member silently taking its default would be worse than an
/// error.
pub fn unknown_member<'a>(
    given: &'a serde_json::Value,
    template: &serde_json::Value,
) -> Option<&'a str> {
    given
        .as_object()?
        .keys()
        .map(String::as_str)
        .find(|k| template.get(k).is_none())
}

/// Writes `batch` as one Parquet file of one row group, zstd level 3:
/// the form of radalign's small tables (bias history, residual cells,
/// trend), which are read whole.
pub fn write_small_parquet<W: io::Write + Send>(
    out: W,
    batch: &arrow_array::RecordBatch,
) -> io::Result<()> {
    use parquet::basic::{Compression, ZstdLevel};
    let level = ZstdLevel::try_new(3).map_err(io::Error::other)?;
    let props = parquet::file::properties::WriterProperties::builder()
        .set_compression(Compression::ZSTD(level))
        .build();
    let mut writer = parquet::arrow::ArrowWriter::try_new(out, batch.schema(), Some(props))
        .map_err(io::Error::other)?;
    writer.write(batch).map_err(io::Error::other)?;
    writer.close().map_err(io::Error::other)?;
    Ok(())
}

/// Runs `write` into a temp file beside `path`, then renames it into place.
pub fn write_atomic_with<F>(path: &Path, write: F) -> io::Result<()>
where
    F: FnOnce(&mut io::BufWriter<fs::File>) -> io::Result<()>,
{
    let tmp = temp_path_for(path);
    let result = (|| {
        let f = fs::File::create(&tmp)?;
        let mut w = io::BufWriter::new(f);
        write(&mut w)?;
        let f = w.into_inner().map_err(|e| e.into_error())?;
        f.sync_all()?;
        fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    } else {
        sync_parent(path);
    }
    result
}

/// RFC 3339 UTC time of a Unix-epoch nanosecond count, whole seconds:
/// "YYYY-MM-DDThh:mm:ssZ".
pub fn format_utc_ns(ns: i64) -> String {
    let secs = ns.div_euclid(1_000_000_000);
    let days = secs.div_euclid(86_400);
    let sod = secs.rem_euclid(86_400);
    // Howard Hinnant's civil_from_days.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z",
        sod / 3600,
        sod % 3600 / 60,
        sod % 60
    )
}

/// Length of a month (1-12) of the proleptic Gregorian calendar.
pub fn days_in_month(y: i64, m: i64) -> i64 {
    const DAYS: [i64; 12] = [31, 28, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31];
    let leap = (y % 4 == 0 && y % 100 != 0) || y % 400 == 0;
    DAYS[(m.clamp(1, 12) - 1) as usize] + i64::from(m == 2 && leap)
}

/// Days since 1970-01-01 of a proleptic Gregorian date (Howard Hinnant's
/// algorithm).
pub fn days_from_civil(y: i64, m: i64, d: i64) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let mp = (m + 9) % 12;
    let doy = (153 * mp + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// `YYYY-MM-DDTHH:MM:SS[.fffffffff]Z` -> ns since the epoch.
pub fn parse_utc_ns(s: &str) -> Option<i64> {
    let b = s.as_bytes();
    if b.len() < 20 || *b.last()? != b'Z' {
        return None;
    }
    let num = |r: std::ops::Range<usize>| -> Option<i64> {
        let t = s.get(r)?;
        if !t.bytes().all(|c| c.is_ascii_digit()) {
            return None;
        }
        t.parse().ok()
    };
    if b[4] != b'-' || b[7] != b'-' || b[10] != b'T' || b[13] != b':' || b[16] != b':' {
        return None;
    }
    let (y, mo, d) = (num(0..4)?, num(5..7)?, num(8..10)?);
    let (h, mi, se) = (num(11..13)?, num(14..16)?, num(17..19)?);
    if !(1970..=2200).contains(&y) || !(1..=12).contains(&mo) {
        return None;
    }
    if d < 1 || d > days_in_month(y, mo) || h > 23 || mi > 59 || se > 59 {
        return None;
    }
    let mut frac_ns = 0i64;
    let rest = &s[19..s.len() - 1];
    if !rest.is_empty() {
        let digits = rest.strip_prefix('.')?;
        if digits.is_empty() || digits.len() > 9 || !digits.bytes().all(|c| c.is_ascii_digit()) {
            return None;
        }
        frac_ns = digits.parse::<i64>().ok()? * 10i64.pow(9 - digits.len() as u32);
    }
    let secs = days_from_civil(y, mo, d) * 86_400 + h * 3600 + mi * 60 + se;
    Some(secs * 1_000_000_000 + frac_ns)
}

/// A multiply-rotate hash of small integer keys (the FxHash step), for the
/// tracker's grid cells and track table and the bias control's track
/// states: the default SipHash showed in
/// the profile, and the keys come from our own arithmetic, not from
/// adversarial input. Maps hashed with it are never iterated.
#[derive(Debug, Clone, Copy, Default)]
pub struct IntHasher(u64);

const SEED: u64 = 0x51_7c_c1_b7_27_22_0a_95;

impl IntHasher {
    fn add(&mut self, v: u64) {
        self.0 = (self.0.rotate_left(5) ^ v).wrapping_mul(SEED);
    }
}

impl std::hash::Hasher for IntHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.add(u64::from(b));
        }
    }
    fn write_i32(&mut self, v: i32) {
        self.add(u64::from(v as u32));
    }
    fn write_u64(&mut self, v: u64) {
        self.add(v);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pid_lock_is_held_by_a_live_process_only() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("x.lock");
        let held = PidLock::acquire(&path).unwrap();
        assert!(matches!(
            PidLock::acquire(&path),
            Err(LockError::Held { .. })
        ));
        drop(held);
        assert!(!path.exists());
        // pid 1 lives, but not the process that wrote this lock; a pid
        // that does not exist; rubbish.
        for stale in ["1 123456789012", "999999999", "not a pid"] {
            fs::write(&path, stale).unwrap();
            let l = PidLock::acquire(&path).unwrap_or_else(|e| panic!("{stale}: {e:?}"));
            let text = fs::read_to_string(&path).unwrap();
            assert!(text.starts_with(&std::process::id().to_string()), "{text}");
            drop(l);
        }
    }

    #[test]
    fn fnv_is_stable() {
        let mut h = Fnv64::new();
        h.write(b"a");
        assert_eq!(h.finish(), 0xaf63_dc4c_8601_ec8c);
    }

    #[test]
    fn atomic_write_replaces() {
        let dir = std::env::temp_dir().join(format!("radalign-util-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let p = dir.join("x.json");
        write_atomic(&p, b"one").unwrap();
        write_atomic(&p, b"two").unwrap();
        assert_eq!(fs::read(&p).unwrap(), b"two");
        assert!(!temp_path_for(&p).exists());
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn utc_parsing() {
        assert_eq!(parse_utc_ns("1970-01-01T00:00:00Z"), Some(0));
        assert_eq!(
            parse_utc_ns("2026-01-15T08:00:00Z"),
            Some(1_768_464_000 * 1_000_000_000)
        );
        assert_eq!(
            parse_utc_ns("2000-03-01T00:00:01.5Z"),
            Some(951_868_801_500_000_000)
        );
        assert_eq!(
            parse_utc_ns("2024-02-29T12:00:00Z"),
            Some(1_709_208_000_000_000_000)
        );
        assert_eq!(parse_utc_ns("2023-02-29T12:00:00Z"), None);
        assert_eq!(parse_utc_ns("2026-01-15 08:00:00Z"), None);
        assert_eq!(parse_utc_ns("2026-01-15T08:00:00"), None);
        assert_eq!(parse_utc_ns("2026-01-15T08:00:00.Z"), None);
    }
}

/// How a long stage reports its progress on stderr.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ProgressMode {
    /// Nothing (tests, `--quiet`, `--json`).
    #[default]
    Off,
    /// A live bar when stderr is a terminal; otherwise one line at every
    /// tenth of the work, so that a cron log shows how far a stage got.
    Auto,
}

/// Counts items of a stage of known size and reports rate and time left.
pub struct ProgressReporter {
    what: &'static str,
    unit: &'static str,
    total: u64,
    done: u64,
    next_line: u64,
    start: std::time::Instant,
    bar: Option<indicatif::ProgressBar>,
    lines: bool,
}

impl ProgressReporter {
    /// Items between two updates: a counter, not a clock read, per item.
    const STEP: u64 = 4096;

    pub fn new(what: &'static str, unit: &'static str, total: u64, mode: ProgressMode) -> Self {
        use std::io::IsTerminal;
        let on = mode == ProgressMode::Auto && total > 0;
        let terminal = std::io::stderr().is_terminal();
        let bar = (on && terminal).then(|| {
            let b = indicatif::ProgressBar::with_draw_target(
                Some(total),
                indicatif::ProgressDrawTarget::stderr(),
            );
            b.set_message(what);
            b
        });
        ProgressReporter {
            what,
            unit,
            total,
            done: 0,
            next_line: total / 10,
            start: std::time::Instant::now(),
            bar,
            lines: on && !terminal,
        }
    }

    /// One more item done.
    pub fn tick(&mut self) {
        self.done += 1;
        if self.done.is_multiple_of(Self::STEP) {
            self.update();
        }
    }

    fn update(&mut self) {
        if let Some(b) = &self.bar {
            b.set_position(self.done.min(self.total));
        }
        if self.lines && self.done >= self.next_line && self.done < self.total {
            eprintln!("{}", self.line());
            self.next_line += (self.total / 10).max(1);
        }
    }

    /// "replay: 40 % (1.19 M of 2.98 M plots, 95 k plots/s, 19 s to go)".
    pub fn line(&self) -> String {
        let secs = self.start.elapsed().as_secs_f64().max(1e-3);
        let rate = self.done as f64 / secs;
        let left = self.total.saturating_sub(self.done) as f64 / rate.max(1e-9);
        let m = |n: f64| {
            if n >= 1e6 {
                format!("{:.2} M", n / 1e6)
            } else if n >= 1e3 {
                format!("{:.0} k", n / 1e3)
            } else {
                format!("{n:.0}")
            }
        };
        format!(
            "{}: {:.0} % ({} of {} {u}, {} {u}/s, {:.0} s to go)",
            self.what,
            100.0 * self.done as f64 / self.total.max(1) as f64,
            m(self.done as f64),
            m(self.total as f64),
            m(rate),
            left,
            u = self.unit,
        )
    }
}

impl Drop for ProgressReporter {
    fn drop(&mut self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}
