//! Store paths and the UTC calendar date of a plot time. Sensor ids are
//! validated before they reach any path built here.

use std::path::{Path, PathBuf};

pub const MANIFEST: &str = "manifest.json";
pub const SENSORS: &str = "sensors.json";
pub const PLOTS_DIR: &str = "plots";
pub const QUARANTINE_DIR: &str = "quarantine";
pub const LOCK: &str = ".ingest.lock";
/// Prefix of the scratch folder an ingest spills sorted runs into.
pub const SCRATCH_PREFIX: &str = ".ingest-scratch-";

const NS_PER_DAY: i64 = 86_400_000_000_000;

/// Days since 1970-01-01 (UTC) of a time in ns since the epoch.
pub fn day_of_time_ns(t: i64) -> i64 {
    t.div_euclid(NS_PER_DAY)
}

/// `YYYY-MM-DD` of a day number (proleptic Gregorian, H. Hinnant's
/// civil_from_days).
pub fn date_of_day(day: i64) -> String {
    let z = day + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let y = yoe + era * 400;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = if m <= 2 { y + 1 } else { y };
    format!("{y:04}-{m:02}-{d:02}")
}

/// Relative path (with `/` separators, as the manifest records it) of a plot part.
pub fn part_rel_path(date: &str, sensor: &str, number: u32) -> String {
    format!("{PLOTS_DIR}/date={date}/sensor={sensor}/part-{number:05}.parquet")
}

/// Relative path of a quarantine part.
pub fn quarantine_rel_path(number: u32) -> String {
    format!("{QUARANTINE_DIR}/part-{number:05}.parquet")
}

/// Joins a manifest-relative path onto the store directory.
pub fn resolve(store: &Path, rel: &str) -> PathBuf {
    let mut p = store.to_path_buf();
    for c in rel.split('/') {
        p.push(c);
    }
    p
}

/// The part number in a `part-NNNNN.parquet` name.
pub fn part_number(rel: &str) -> Option<u32> {
    let name = rel.rsplit('/').next()?;
    name.strip_prefix("part-")?
        .strip_suffix(".parquet")?
        .parse()
        .ok()
}

/// A file name radalign writes into a part folder: `part-NNNNN.parquet`,
/// or its temporary name (`<name>.<pid>.tmp`) while it is written.
pub fn is_part_file_name(name: &str) -> bool {
    let base = if name.ends_with(".tmp") {
        match crate::util::temp_target(name) {
            Some(b) => b,
            None => return false,
        }
    } else {
        name
    };
    !base.contains('/') && part_number(base).is_some()
}

/// A partition folder name under `plots/`: `date=...` at depth 0,
/// `sensor=...` at depth 1.
pub fn is_partition_dir_name(name: &str, depth: usize) -> bool {
    let key = match depth {
        0 => "date=",
        1 => "sensor=",
        _ => return false,
    };
    name.len() > key.len() && name.starts_with(key) && !name.contains('/')
}

/// A top-level entry of the store that radalign names.
pub fn is_store_top_entry(name: &str) -> bool {
    [MANIFEST, SENSORS, PLOTS_DIR, QUARANTINE_DIR, LOCK].contains(&name)
        || name.starts_with(SCRATCH_PREFIX)
        || crate::util::temp_target(name).is_some_and(|t| t == MANIFEST || t == SENSORS)
}

/// The first entry under the store folder that radalign did not write
/// (a foreign file or folder, or any symbolic link), if any: a store that
/// holds one is not radalign's to clear.
pub fn foreign_entry(store: &Path) -> std::io::Result<Option<PathBuf>> {
    fn scan(dir: &Path, depth: usize, quarantine: bool) -> std::io::Result<Option<PathBuf>> {
        let entries = crate::util::sorted_dir_entries(dir)?;
        for e in entries {
            let p = e.path();
            let name = e.file_name().to_string_lossy().into_owned();
            let ft = e.file_type()?;
            let leaf = quarantine || depth == 2;
            let own = if ft.is_symlink() {
                false
            } else if ft.is_dir() && !leaf {
                is_partition_dir_name(&name, depth)
            } else if ft.is_file() && leaf {
                is_part_file_name(&name)
            } else {
                false
            };
            if !own {
                return Ok(Some(p));
            }
            if ft.is_dir() {
                if let Some(f) = scan(&p, depth + 1, quarantine)? {
                    return Ok(Some(f));
                }
            }
        }
        Ok(None)
    }
    let entries = crate::util::sorted_dir_entries(store)?;
    for e in entries {
        let p = e.path();
        let name = e.file_name().to_string_lossy().into_owned();
        let ft = e.file_type()?;
        if ft.is_symlink() || !is_store_top_entry(&name) {
            return Ok(Some(p));
        }
        let found = match name.as_str() {
            PLOTS_DIR if ft.is_dir() => scan(&p, 0, false)?,
            QUARANTINE_DIR if ft.is_dir() => scan(&p, 0, true)?,
            PLOTS_DIR | QUARANTINE_DIR => Some(p),
            _ => None,
        };
        if found.is_some() {
            return Ok(found);
        }
    }
    Ok(None)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dates() {
        assert_eq!(date_of_day(0), "1970-01-01");
        assert_eq!(date_of_day(-1), "1969-12-31");
        assert_eq!(date_of_day(11_016), "2000-02-29");
        assert_eq!(date_of_day(20_800), "2026-12-13");
        assert_eq!(day_of_time_ns(-1), -1);
        assert_eq!(day_of_time_ns(NS_PER_DAY), 1);
    }

    #[test]
    fn dates_match_a_day_by_day_walk() {
        // Walk the calendar forward from 1970 and compare: catches any
        // off-by-one in the closed form at month and leap-year edges.
        let mut y = 1970;
        let mut m = 1;
        let mut d = 1;
        for day in 0..40_000 {
            assert_eq!(date_of_day(day), format!("{y:04}-{m:02}-{d:02}"));
            let len = crate::util::days_in_month(y as i64, m as i64) as usize;
            d += 1;
            if d > len {
                d = 1;
                m += 1;
                if m > 12 {
                    m = 1;
                    y += 1;
                }
            }
        }
    }

    #[test]
    fn paths() {
        let p = part_rel_path("2026-01-02", "R1", 7);
        assert_eq!(p, "plots/date=2026-01-02/sensor=R1/part-00007.parquet");
        assert_eq!(part_number(&p), Some(7));
        assert_eq!(part_number("plots/x.parquet"), None);
    }
}
