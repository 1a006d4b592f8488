//! External sort of accepted plots: an in-memory buffer that, when full,
//! is sorted and written as a run file to the ingest's scratch folder; then
//! a k-way merge of the runs. Order: sensor id (as a string), time_ns,
//! plot_id, range and azimuth bits, then provenance (file, message, plot
//! index), so exact duplicates are adjacent and the first by provenance
//! comes first.

use rayon::prelude::*;
use std::cmp::Ordering;
use std::collections::{BTreeMap, BinaryHeap};
use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// A plot waiting for the store.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct SpillPlot {
    /// Interned sensor id (index into the run's sensor name table).
    pub sensor: u32,
    pub time_ns: i64,
    pub range_m: f64,
    pub azimuth_deg: f64,
    pub height_m: Option<f64>,
    pub elevation_deg: Option<f64>,
    pub mode3a: Option<u16>,
    pub mode_s: Option<u32>,
    pub plot_id: u64,
    pub file: u32,
    pub message_index: u64,
    pub plot_index: u32,
    /// Offset and length of the message's raw bytes in the scratch raw
    /// file, kept when its sensor was not yet described at decode time.
    pub raw: Option<(u64, u32)>,
}

const REC_LEN: usize = 4 + 1 + 8 * 5 + 2 + 4 + 8 + 4 + 8 + 4 + 8 + 4;

impl SpillPlot {
    /// A decoded plot with its interned sensor and provenance.
    pub(super) fn of(
        p: &crate::model::Plot,
        sensor: u32,
        file: u32,
        message_index: u64,
        plot_index: u32,
        raw: Option<(u64, u32)>,
    ) -> SpillPlot {
        SpillPlot {
            sensor,
            time_ns: p.time_ns,
            range_m: p.range_m,
            azimuth_deg: p.azimuth_deg,
            height_m: p.height_m,
            elevation_deg: p.elevation_deg,
            mode3a: p.mode3a,
            mode_s: p.mode_s,
            plot_id: p.plot_id,
            file,
            message_index,
            plot_index,
            raw,
        }
    }

    fn encode(&self, out: &mut [u8; REC_LEN]) {
        let mut flags = 0u8;
        let mut w = 0usize;
        let mut put = |b: &[u8]| {
            out[w..w + b.len()].copy_from_slice(b);
            w += b.len();
        };
        put(&self.sensor.to_le_bytes());
        if self.height_m.is_some() {
            flags |= 1;
        }
        if self.elevation_deg.is_some() {
            flags |= 2;
        }
        if self.mode3a.is_some() {
            flags |= 4;
        }
        if self.mode_s.is_some() {
            flags |= 8;
        }
        if self.raw.is_some() {
            flags |= 16;
        }
        put(&[flags]);
        put(&self.time_ns.to_le_bytes());
        put(&self.range_m.to_le_bytes());
        put(&self.azimuth_deg.to_le_bytes());
        put(&self.height_m.unwrap_or(0.0).to_le_bytes());
        put(&self.elevation_deg.unwrap_or(0.0).to_le_bytes());
        put(&self.mode3a.unwrap_or(0).to_le_bytes());
        put(&self.mode_s.unwrap_or(0).to_le_bytes());
        put(&self.plot_id.to_le_bytes());
        put(&self.file.to_le_bytes());
        put(&self.message_index.to_le_bytes());
        put(&self.plot_index.to_le_bytes());
        let (ro, rl) = self.raw.unwrap_or((0, 0));
        put(&ro.to_le_bytes());
        put(&rl.to_le_bytes());
    }

    fn decode(b: &[u8; REC_LEN]) -> SpillPlot {
        let mut r = 0usize;
        let mut take = |n: usize| {
            let s = &b[r..r + n];
            r += n;
            s
        };
        let u32_ = |s: &[u8]| u32::from_le_bytes(s.try_into().expect("4 bytes"));
        let u64_ = |s: &[u8]| u64::from_le_bytes(s.try_into().expect("8 bytes"));
        let sensor = u32_(take(4));
        let flags = take(1)[0];
        let time_ns = u64_(take(8)) as i64;
        let range_m = f64::from_bits(u64_(take(8)));
        let azimuth_deg = f64::from_bits(u64_(take(8)));
        let height = f64::from_bits(u64_(take(8)));
        let elev = f64::from_bits(u64_(take(8)));
        let m3a = u16::from_le_bytes(take(2).try_into().expect("2 bytes"));
        let ms = u32_(take(4));
        let plot_id = u64_(take(8));
        let file = u32_(take(4));
        let message_index = u64_(take(8));
        let plot_index = u32_(take(4));
        let ro = u64_(take(8));
        let rl = u32_(take(4));
        SpillPlot {
            sensor,
            time_ns,
            range_m,
            azimuth_deg,
            height_m: (flags & 1 != 0).then_some(height),
            elevation_deg: (flags & 2 != 0).then_some(elev),
            mode3a: (flags & 4 != 0).then_some(m3a),
            mode_s: (flags & 8 != 0).then_some(ms),
            plot_id,
            file,
            message_index,
            plot_index,
            raw: (flags & 16 != 0).then_some((ro, rl)),
        }
    }

    /// Same sensor, time, range and azimuth: an exact duplicate.
    pub(super) fn same_plot(&self, o: &SpillPlot) -> bool {
        self.sensor == o.sensor
            && self.time_ns == o.time_ns
            && self.range_m.to_bits() == o.range_m.to_bits()
            && self.azimuth_deg.to_bits() == o.azimuth_deg.to_bits()
    }
}

/// Compares by the store order; `rank[sensor]` is the sensor's position by id.
#[cfg(test)]
fn cmp(rank: &[u32], a: &SpillPlot, b: &SpillPlot) -> Ordering {
    rank[a.sensor as usize]
        .cmp(&rank[b.sensor as usize])
        .then(a.time_ns.cmp(&b.time_ns))
        .then(a.plot_id.cmp(&b.plot_id))
        .then(a.range_m.to_bits().cmp(&b.range_m.to_bits()))
        .then(a.azimuth_deg.to_bits().cmp(&b.azimuth_deg.to_bits()))
        .then(a.file.cmp(&b.file))
        .then(a.message_index.cmp(&b.message_index))
        .then(a.plot_index.cmp(&b.plot_index))
}

/// Ranks of interned names by string order.
pub(crate) fn ranks(names: &[String]) -> Vec<u32> {
    let mut order: Vec<usize> = (0..names.len()).collect();
    order.sort_by(|&a, &b| names[a].cmp(&names[b]));
    let mut rank = vec![0u32; names.len()];
    for (r, &i) in order.iter().enumerate() {
        rank[i] = r as u32;
    }
    rank
}

/// Buffers plots (one bucket per sensor) and spills sorted runs.
pub(crate) struct Spiller {
    dir: PathBuf,
    limit: usize,
    /// Indexed by interned sensor; kept (with capacity) across spills.
    buckets: Vec<Vec<SpillPlot>>,
    buffered: usize,
    runs: Vec<Run>,
}

/// A spilled run and, per sensor, its record range `[start, end)`.
struct Run {
    path: PathBuf,
    ranges: BTreeMap<u32, (u64, u64)>,
}

/// The order within one sensor (everything after the sensor in `cmp`).
fn cmp_within(a: &SpillPlot, b: &SpillPlot) -> Ordering {
    a.time_ns
        .cmp(&b.time_ns)
        .then(a.plot_id.cmp(&b.plot_id))
        .then(a.range_m.to_bits().cmp(&b.range_m.to_bits()))
        .then(a.azimuth_deg.to_bits().cmp(&b.azimuth_deg.to_bits()))
        .then(a.file.cmp(&b.file))
        .then(a.message_index.cmp(&b.message_index))
        .then(a.plot_index.cmp(&b.plot_index))
}

impl Spiller {
    pub(super) fn new(dir: &Path, limit: usize) -> Self {
        Spiller {
            dir: dir.to_path_buf(),
            limit: limit.max(1),
            buckets: Vec::new(),
            buffered: 0,
            runs: Vec::new(),
        }
    }

    pub(super) fn push(&mut self, p: SpillPlot, names: &[String]) -> std::io::Result<()> {
        // Spill before adding, so that an input of exactly `limit` plots
        // never touches the disk.
        if self.buffered >= self.limit {
            self.spill(names)?;
        }
        let s = p.sensor as usize;
        if self.buckets.len() <= s {
            self.buckets.resize_with(s + 1, Vec::new);
        }
        self.buckets[s].push(p);
        self.buffered += 1;
        Ok(())
    }

    /// Sorts every bucket. A sensor's plots arrive nearly in time order, which
    /// the stable merge sort exploits; the order is total (provenance breaks
    /// every tie), so the result does not depend on the algorithm.
    fn sort(&mut self) {
        self.buckets
            .par_iter_mut()
            .for_each(|b| b.sort_by(cmp_within));
    }

    /// Interned sensors with buffered plots, in id order.
    fn order(&self, rank: &[u32]) -> Vec<u32> {
        let mut s: Vec<u32> = (0..self.buckets.len() as u32)
            .filter(|&i| !self.buckets[i as usize].is_empty())
            .collect();
        s.sort_unstable_by_key(|&i| rank[i as usize]);
        s
    }

    fn spill(&mut self, names: &[String]) -> std::io::Result<()> {
        let rank = ranks(names);
        self.sort();
        let path = self.dir.join(format!("run-{:05}.bin", self.runs.len()));
        let mut w = BufWriter::with_capacity(1 << 20, File::create(&path)?);
        let mut rec = [0u8; REC_LEN];
        let mut ranges = BTreeMap::new();
        let mut at = 0u64;
        for s in self.order(&rank) {
            let b = &mut self.buckets[s as usize];
            for p in b.iter() {
                p.encode(&mut rec);
                w.write_all(&rec)?;
            }
            ranges.insert(s, (at, at + b.len() as u64));
            at += b.len() as u64;
            b.clear();
        }
        w.into_inner().map_err(|e| e.into_error())?;
        self.buffered = 0;
        self.runs.push(Run { path, ranges });
        Ok(())
    }

    /// Sorts what is left in memory; the runs can then be merged per sensor.
    pub(super) fn finish(mut self, names: &[String]) -> Spilled {
        let rank = ranks(names);
        self.sort();
        let mut sensors: Vec<u32> = self.order(&rank);
        sensors.extend(self.runs.iter().flat_map(|r| r.ranges.keys().copied()));
        sensors.sort_unstable_by_key(|&i| rank[i as usize]);
        sensors.dedup();
        Spilled {
            rank,
            runs: self.runs,
            mem: self.buckets,
            sensors,
        }
    }
}

/// All accepted plots, sorted, in runs on disk and one in memory.
pub(crate) struct Spilled {
    rank: Vec<u32>,
    runs: Vec<Run>,
    mem: Vec<Vec<SpillPlot>>,
    sensors: Vec<u32>,
}

impl Spilled {
    /// Interned sensors that have plots, in id order.
    pub(super) fn sensors(&self) -> Vec<u32> {
        self.sensors.clone()
    }

    /// The sorted stream of one sensor's plots (reads only its ranges).
    pub(super) fn merge_sensor(&self, sensor: u32) -> std::io::Result<Merge<'_>> {
        let mut sources = Vec::new();
        for r in &self.runs {
            if let Some(&(a, b)) = r.ranges.get(&sensor) {
                let mut f = File::open(&r.path)?;
                f.seek(SeekFrom::Start(a * REC_LEN as u64))?;
                sources.push(Source::File(BufReader::with_capacity(1 << 16, f), b - a));
            }
        }
        if let Some(b) = self.mem.get(sensor as usize).filter(|b| !b.is_empty()) {
            sources.push(Source::Mem(b.iter()));
        }
        let mut m = Merge {
            rank: &self.rank,
            sources,
            heap: BinaryHeap::new(),
        };
        for i in 0..m.sources.len() {
            if let Some(p) = m.sources[i].next()? {
                m.heap.push(Entry {
                    key: key(m.rank, &p),
                    plot: p,
                    src: i,
                });
            }
        }
        Ok(m)
    }
}

enum Source<'a> {
    /// A run file positioned at a sensor's range, with records left.
    File(BufReader<File>, u64),
    Mem(std::slice::Iter<'a, SpillPlot>),
}

impl Source<'_> {
    fn next(&mut self) -> std::io::Result<Option<SpillPlot>> {
        match self {
            Source::Mem(it) => Ok(it.next().copied()),
            Source::File(_, 0) => Ok(None),
            Source::File(r, left) => {
                let mut rec = [0u8; REC_LEN];
                r.read_exact(&mut rec)?;
                *left -= 1;
                Ok(Some(SpillPlot::decode(&rec)))
            }
        }
    }
}

type Key = (u32, i64, u64, u64, u64, u32, u64, u32);

fn key(rank: &[u32], p: &SpillPlot) -> Key {
    (
        rank[p.sensor as usize],
        p.time_ns,
        p.plot_id,
        p.range_m.to_bits(),
        p.azimuth_deg.to_bits(),
        p.file,
        p.message_index,
        p.plot_index,
    )
}

struct Entry {
    key: Key,
    plot: SpillPlot,
    src: usize,
}

impl PartialEq for Entry {
    fn eq(&self, o: &Self) -> bool {
        self.key == o.key && self.src == o.src
    }
}
impl Eq for Entry {}
impl PartialOrd for Entry {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Entry {
    // Reversed: BinaryHeap is a max-heap.
    fn cmp(&self, o: &Self) -> Ordering {
        o.key.cmp(&self.key).then(o.src.cmp(&self.src))
    }
}

/// The merged, sorted stream.
pub(crate) struct Merge<'a> {
    rank: &'a [u32],
    sources: Vec<Source<'a>>,
    heap: BinaryHeap<Entry>,
}

impl Merge<'_> {
    pub(super) fn next(&mut self) -> std::io::Result<Option<SpillPlot>> {
        let Some(e) = self.heap.pop() else {
            return Ok(None);
        };
        if let Some(p) = self.sources[e.src].next()? {
            self.heap.push(Entry {
                key: key(self.rank, &p),
                plot: p,
                src: e.src,
            });
        }
        Ok(Some(e.plot))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plot(sensor: u32, t: i64, r: f64, file: u32) -> SpillPlot {
        SpillPlot {
            sensor,
            time_ns: t,
            range_m: r,
            azimuth_deg: 1.5,
            height_m: (t % 2 == 0).then_some(100.0),
            elevation_deg: None,
            mode3a: (t % 3 == 0).then_some(0o1234),
            mode_s: Some(0xABCDEF),
            plot_id: crate::model::plot_id_of("x", t, r, 1.5),
            file,
            message_index: t as u64,
            plot_index: 0,
            raw: (t % 5 == 0).then(|| ((t as u64).wrapping_mul(10), 7)),
        }
    }

    #[test]
    fn record_round_trip() {
        let p = plot(3, -17, 1234.5, 2);
        let mut rec = [0u8; REC_LEN];
        p.encode(&mut rec);
        assert_eq!(SpillPlot::decode(&rec), p);
        let p = plot(0, 30, 5.0, 0);
        p.encode(&mut rec);
        assert_eq!(SpillPlot::decode(&rec), p);
    }

    #[test]
    fn spilled_merge_equals_in_memory_sort() {
        let dir = tempfile::tempdir().unwrap();
        // Names interned out of string order: the rank table must fix it.
        let names: Vec<String> = vec!["b".into(), "a".into(), "c".into()];
        let mut all = Vec::new();
        let mut s = Spiller::new(dir.path(), 7);
        let mut x = 12345u64;
        for i in 0..100 {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let p = plot(
                (x >> 33) as u32 % 3,
                ((x >> 20) % 50) as i64,
                (i % 4) as f64,
                i,
            );
            all.push(p);
            s.push(p, &names).unwrap();
        }
        let spilled = s.finish(&names);
        let mut got = Vec::new();
        // Sensors come in id order: a, b, c = interned 1, 0, 2.
        assert_eq!(spilled.sensors(), vec![1, 0, 2]);
        for sensor in spilled.sensors() {
            let mut m = spilled.merge_sensor(sensor).unwrap();
            while let Some(p) = m.next().unwrap() {
                assert_eq!(p.sensor, sensor);
                got.push(p);
            }
        }
        let rank = ranks(&names);
        all.sort_by(|a, b| cmp(&rank, a, b));
        assert_eq!(got, all);
        assert!(got
            .windows(2)
            .all(|w| names[w[0].sensor as usize] <= names[w[1].sensor as usize]));
    }
}

#[cfg(test)]
mod size {
    #[test]
    fn spill_plot_stays_small() {
        // The spill buffer's memory is this times `spill_plots`.
        assert!(std::mem::size_of::<super::SpillPlot>() <= 128);
        eprintln!(
            "SpillPlot: {} bytes",
            std::mem::size_of::<super::SpillPlot>()
        );
    }
}
