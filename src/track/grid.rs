//! Spatial index of tracks on the system plane: square cells holding the
//! ids of the tracks whose gate may reach them, so a plot's candidate
//! tracks come from the few cells it touches (cost grows with local
//! density, not with the number of tracks). Lookups only; the map is never
//! iterated, so its order cannot reach any output. Must not know filters.

use std::collections::HashMap;
use std::hash::BuildHasherDefault;

use crate::util::IntHasher;

type CellMap = HashMap<(i32, i32), Vec<u64>, BuildHasherDefault<IntHasher>>;

/// Track ids binned by square cells of `cell_m` metres.
#[derive(Debug, Clone)]
pub(super) struct Grid {
    cell_m: f64,
    cells: CellMap,
}

fn cell_of(v: f64, cell: f64) -> i32 {
    // Clamp so a wild coordinate cannot overflow the key.
    (v / cell).floor().clamp(-1e9, 1e9) as i32
}

/// No disc or query spans more cells than this per axis: a bound on the
/// work and memory one wild covariance can cause (the tracker drops such
/// tracks; this is the last line).
const MAX_SPAN_CELLS: f64 = 16.0;

/// The clamped cell range of [v - r, v + r].
fn span(v: f64, r: f64, cell: f64) -> (i32, i32) {
    let r = if r.is_finite() {
        r.clamp(0.0, MAX_SPAN_CELLS * cell * 0.5)
    } else {
        0.0
    };
    (cell_of(v - r, cell), cell_of(v + r, cell))
}

impl Grid {
    pub(super) fn new(cell_m: f64) -> Self {
        Grid {
            cell_m,
            cells: CellMap::default(),
        }
    }

    /// Empties every cell, keeping the allocations of the cells used since
    /// the last clear; cells that stayed empty that long are dropped, so
    /// memory follows the traffic, not its history (dropping them all, as
    /// before, re-allocated every cell's list every second).
    pub(super) fn clear(&mut self) {
        self.cells.retain(|_, v| {
            let used = !v.is_empty();
            v.clear();
            used
        });
    }

    /// Registers `id` in every cell a disc (centre, radius) overlaps
    /// (its bounding square).
    pub(super) fn insert_disc(&mut self, id: u64, x: f64, y: f64, radius: f64) {
        if !(x.is_finite() && y.is_finite()) {
            return;
        }
        let c = self.cell_m;
        let (i0, i1) = span(x, radius, c);
        let (j0, j1) = span(y, radius, c);
        for i in i0..=i1 {
            for j in j0..=j1 {
                self.cells.entry((i, j)).or_default().push(id);
            }
        }
    }

    /// Appends to `out` the ids registered in cells the square (centre,
    /// half-size `radius`) overlaps; `out` is then sorted and deduplicated.
    pub(super) fn query(&self, x: f64, y: f64, radius: f64, out: &mut Vec<u64>) {
        out.clear();
        if !(x.is_finite() && y.is_finite()) {
            return;
        }
        let c = self.cell_m;
        let (i0, i1) = span(x, radius, c);
        let (j0, j1) = span(y, radius, c);
        for i in i0..=i1 {
            for j in j0..=j1 {
                if let Some(v) = self.cells.get(&(i, j)) {
                    out.extend_from_slice(v);
                }
            }
        }
        out.sort_unstable();
        out.dedup();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_overlapping_and_not_distant() {
        let mut g = Grid::new(10_000.0);
        g.insert_disc(1, 0.0, 0.0, 1000.0);
        g.insert_disc(2, 9_500.0, 0.0, 1000.0);
        g.insert_disc(3, 100_000.0, 0.0, 1000.0);
        let mut out = Vec::new();
        g.query(-5_000.0, 0.0, 500.0, &mut out);
        assert_eq!(out, vec![1]);
        g.query(10_600.0, 0.0, 500.0, &mut out);
        assert_eq!(out, vec![2]);
        g.query(5_000.0, 0.0, 6_000.0, &mut out);
        assert_eq!(out, vec![1, 2]);
        g.clear();
        g.query(0.0, 0.0, 100.0, &mut out);
        assert!(out.is_empty());
    }
}
