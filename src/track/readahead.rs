//! The replay's read-ahead buffer: corrected plots waiting to be fed to the
//! tracker, released in ascending (corrected time, sensor, plot id,
//! arrival) order. One queue per sensor (a sensor's plots arrive almost in
//! corrected order: its time correction is one offset) and a small heap of
//! the queues' heads, instead of one heap over every waiting plot (the
//! profile showed that heap's sift of ~130-byte elements). Must give
//! exactly the order of a global priority queue on that key.

use std::cmp::Reverse;
use std::collections::{BinaryHeap, VecDeque};

use super::tracker::CorrectedPlot;

/// (corrected time, sensor, plot id, arrival): unique per plot.
type Key = (i64, u16, u64, u64);

fn key(cp: &CorrectedPlot, arrival: u64) -> Key {
    (cp.time_ns, cp.plot.sensor, cp.plot.plot_id, arrival)
}

/// Waiting plots, released smallest key first.
#[derive(Debug, Default)]
pub(super) struct ReadAhead {
    /// Per sensor, sorted by key.
    queues: Vec<VecDeque<(Key, CorrectedPlot)>>,
    /// Every queue's current head key is here; entries that stopped being
    /// a head (a smaller key was queued before it) are skipped when met.
    heads: BinaryHeap<Reverse<Key>>,
    len: usize,
}

impl ReadAhead {
    pub(super) fn new() -> Self {
        Self::default()
    }

    #[cfg(test)]
    pub(super) fn len(&self) -> usize {
        self.len
    }

    #[cfg(test)]
    pub(super) fn is_empty(&self) -> bool {
        self.len == 0
    }

    pub(super) fn push(&mut self, cp: CorrectedPlot, arrival: u64) {
        let k = key(&cp, arrival);
        let s = cp.plot.sensor as usize;
        if self.queues.len() <= s {
            self.queues.resize_with(s + 1, VecDeque::new);
        }
        let q = &mut self.queues[s];
        let new_head = match q.back() {
            None => {
                q.push_back((k, cp));
                true
            }
            Some((last, _)) if *last < k => {
                q.push_back((k, cp));
                false
            }
            Some(_) => {
                // A correction moved this plot before plots already queued.
                let at = q.partition_point(|(x, _)| *x < k);
                q.insert(at, (k, cp));
                at == 0
            }
        };
        if new_head {
            self.heads.push(Reverse(k));
        }
        self.len += 1;
    }

    /// The smallest waiting key's plot, if its time is before `before_ns`.
    pub(super) fn pop_before(&mut self, before_ns: i64) -> Option<CorrectedPlot> {
        self.pop_bounded(Some(before_ns))
    }

    /// The smallest waiting plot, whatever its time.
    pub(super) fn pop(&mut self) -> Option<CorrectedPlot> {
        self.pop_bounded(None)
    }

    fn pop_bounded(&mut self, before_ns: Option<i64>) -> Option<CorrectedPlot> {
        while let Some(&Reverse(k)) = self.heads.peek() {
            let s = k.1 as usize;
            let valid = self.queues[s].front().is_some_and(|(h, _)| *h == k);
            if !valid {
                self.heads.pop();
                continue;
            }
            if before_ns.is_some_and(|b| k.0 >= b) {
                return None;
            }
            self.heads.pop();
            let (_, cp) = self.queues[s].pop_front().expect("valid head");
            if let Some((h, _)) = self.queues[s].front() {
                self.heads.push(Reverse(*h));
            }
            self.len -= 1;
            return Some(cp);
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Plot;
    use proptest::prelude::*;

    fn cp(sensor: u16, plot_id: u64, time_ns: i64) -> CorrectedPlot {
        CorrectedPlot {
            plot: Plot {
                plot_id,
                sensor,
                time_ns,
                range_m: 1000.0,
                azimuth_deg: 0.0,
                height_m: None,
                elevation_deg: None,
                mode3a: None,
                mode_s: None,
            },
            time_ns,
            range_m: 1000.0,
            azimuth_rad: 0.0,
            sigma_range_m: 50.0,
            sigma_azimuth_rad: 0.001,
            correction_sigma: None,
        }
    }

    proptest! {
        /// Interleaved pushes and bounded pops release exactly what a
        /// global heap on the same key releases, in the same order.
        #[test]
        fn same_order_as_a_global_heap(
            items in proptest::collection::vec((0u16..5, 0i64..50, 0u64..4, any::<bool>()), 0..200)
        ) {
            let mut ra = ReadAhead::new();
            let mut heap: BinaryHeap<Reverse<(Key, u64)>> = BinaryHeap::new();
            let mut got = Vec::new();
            let mut want = Vec::new();
            for (arrival, (s, t, id, pop)) in items.into_iter().enumerate() {
                let c = cp(s, id, t);
                let k = key(&c, arrival as u64);
                ra.push(c, arrival as u64);
                heap.push(Reverse((k, arrival as u64)));
                if pop {
                    let safe = t - 10;
                    while let Some(c) = ra.pop_before(safe) {
                        got.push((c.time_ns, c.plot.sensor, c.plot.plot_id));
                    }
                    while heap.peek().is_some_and(|Reverse((k, _))| k.0 < safe) {
                        let Reverse((k, _)) = heap.pop().unwrap();
                        want.push((k.0, k.1, k.2));
                    }
                }
                prop_assert_eq!(ra.len(), heap.len());
            }
            while let Some(c) = ra.pop() {
                got.push((c.time_ns, c.plot.sensor, c.plot.plot_id));
            }
            while let Some(Reverse((k, _))) = heap.pop() {
                want.push((k.0, k.1, k.2));
            }
            prop_assert_eq!(got, want);
            prop_assert!(ra.is_empty());
        }
    }
}
