//! The tracker's live-track table: values keyed by increasing u64 ids, with
//! the part of `BTreeMap`'s interface the tracker uses (get, get_mut,
//! index, insert, remove, contains_key, keys, values, len) and the same
//! ascending-id iteration order. Stored as one sorted id array and one
//! parallel slot array with tombstones, compacted when half dead: lookups
//! are a binary search over contiguous u64s and iteration walks memory in
//! order (the profile showed the map's node searches as the tracker's
//! largest self cost). Lookups go through a hash index id -> position (a
//! binary search over ~20 k ids was next in the profile); the index is
//! never iterated. Knows nothing of tracks; must not reorder them.

use std::collections::HashMap;
use std::hash::BuildHasherDefault;
use std::ops::Index;

use crate::util::IntHasher;

type PosIndex = HashMap<u64, usize, BuildHasherDefault<IntHasher>>;

/// Values keyed by u64 ids, iterated in ascending id order.
#[derive(Debug, Clone)]
pub(super) struct IdTable<V> {
    /// Sorted ascending; may hold ids whose slot is a tombstone.
    ids: Vec<u64>,
    slots: Vec<Option<V>>,
    /// Position in `ids` / `slots` of every live id.
    index: PosIndex,
    live: usize,
}

impl<V> Default for IdTable<V> {
    fn default() -> Self {
        Self::new()
    }
}

impl<V> IdTable<V> {
    pub(super) fn new() -> Self {
        IdTable {
            ids: Vec::new(),
            slots: Vec::new(),
            index: PosIndex::default(),
            live: 0,
        }
    }

    /// Number of live entries.
    pub(super) fn len(&self) -> usize {
        self.live
    }

    fn pos(&self, id: u64) -> Option<usize> {
        self.index.get(&id).copied()
    }

    fn reindex(&mut self) {
        self.index.clear();
        for (k, (id, s)) in self.ids.iter().zip(&self.slots).enumerate() {
            if s.is_some() {
                self.index.insert(*id, k);
            }
        }
    }

    pub(super) fn get(&self, id: &u64) -> Option<&V> {
        self.pos(*id).and_then(|k| self.slots[k].as_ref())
    }

    pub(super) fn get_mut(&mut self, id: &u64) -> Option<&mut V> {
        match self.pos(*id) {
            Some(k) => self.slots[k].as_mut(),
            None => None,
        }
    }

    #[cfg(test)]
    pub(super) fn contains_key(&self, id: &u64) -> bool {
        self.get(id).is_some()
    }

    /// Inserts or replaces; returns the previous value. Appending a new
    /// largest id is O(1); any other new id is inserted in place.
    pub(super) fn insert(&mut self, id: u64, value: V) -> Option<V> {
        if let Some(k) = self.pos(id) {
            return self.slots[k].replace(value);
        }
        self.live += 1;
        if self.ids.last().is_none_or(|&last| last < id) {
            self.index.insert(id, self.ids.len());
            self.ids.push(id);
            self.slots.push(Some(value));
            return None;
        }
        match self.ids.binary_search(&id) {
            Ok(k) => {
                // A tombstone of the same id comes back to life.
                self.slots[k] = Some(value);
                self.index.insert(id, k);
            }
            Err(k) => {
                // Out of order (the tracker never does this): positions
                // after `k` shift.
                self.ids.insert(k, id);
                self.slots.insert(k, Some(value));
                self.reindex();
            }
        }
        None
    }

    pub(super) fn remove(&mut self, id: &u64) -> Option<V> {
        let k = self.index.remove(id)?;
        let old = self.slots[k].take();
        self.live -= 1;
        self.maybe_compact();
        old
    }

    /// Drops tombstones once they outnumber the live entries (amortised
    /// O(1) per removal; order kept).
    fn maybe_compact(&mut self) {
        let dead = self.ids.len() - self.live;
        if dead <= 64 || dead <= self.live {
            return;
        }
        let mut w = 0;
        for r in 0..self.ids.len() {
            if self.slots[r].is_some() {
                self.ids.swap(w, r);
                self.slots.swap(w, r);
                w += 1;
            }
        }
        self.ids.truncate(w);
        self.slots.truncate(w);
        self.reindex();
    }

    /// Live ids, ascending.
    pub(super) fn keys(&self) -> impl Iterator<Item = &u64> + '_ {
        self.ids
            .iter()
            .zip(&self.slots)
            .filter_map(|(id, s)| s.as_ref().map(|_| id))
    }

    /// Live values in ascending id order.
    #[cfg(test)]
    pub(super) fn values(&self) -> impl Iterator<Item = &V> + '_ {
        self.slots.iter().filter_map(|s| s.as_ref())
    }

    /// Live (id, value) pairs in ascending id order.
    #[cfg(test)]
    pub(super) fn iter(&self) -> impl Iterator<Item = (&u64, &V)> + '_ {
        self.ids
            .iter()
            .zip(&self.slots)
            .filter_map(|(id, s)| s.as_ref().map(|v| (id, v)))
    }
}

impl<V> Index<&u64> for IdTable<V> {
    type Output = V;
    fn index(&self, id: &u64) -> &V {
        self.get(id).expect("id present in the table")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::collections::BTreeMap;

    #[derive(Debug, Clone)]
    enum Op {
        Insert(u64, i32),
        Remove(u64),
    }

    fn op() -> impl Strategy<Value = Op> {
        prop_oneof![
            (0u64..300, any::<i32>()).prop_map(|(k, v)| Op::Insert(k, v)),
            (0u64..300).prop_map(Op::Remove),
        ]
    }

    proptest! {
        /// Any sequence of operations leaves the table equal to a BTreeMap
        /// given the same operations: same answers, same iteration order.
        #[test]
        fn behaves_like_btreemap(ops in proptest::collection::vec(op(), 0..600)) {
            let mut t = IdTable::new();
            let mut m = BTreeMap::new();
            for o in ops {
                match o {
                    Op::Insert(k, v) => prop_assert_eq!(t.insert(k, v), m.insert(k, v)),
                    Op::Remove(k) => prop_assert_eq!(t.remove(&k), m.remove(&k)),
                }
                prop_assert_eq!(t.len(), m.len());
            }
            for k in 0..300u64 {
                prop_assert_eq!(t.get(&k), m.get(&k));
                prop_assert_eq!(t.contains_key(&k), m.contains_key(&k));
            }
            prop_assert_eq!(t.keys().collect::<Vec<_>>(), m.keys().collect::<Vec<_>>());
            prop_assert_eq!(t.values().collect::<Vec<_>>(), m.values().collect::<Vec<_>>());
            prop_assert_eq!(t.iter().collect::<Vec<_>>(), m.iter().collect::<Vec<_>>());
        }
    }

    #[test]
    fn increasing_ids_compact_and_stay_ordered() {
        let mut t = IdTable::new();
        for id in 1..=10_000u64 {
            t.insert(id, id * 2);
            if id > 5 {
                // Keep every 7th id alive, delete the rest a bit later.
                let old = id - 5;
                if old % 7 != 0 {
                    t.remove(&old);
                }
            }
        }
        assert!(t.ids.len() <= 2 * t.len() + 65);
        let keys: Vec<u64> = t.keys().copied().collect();
        assert!(keys.windows(2).all(|w| w[0] < w[1]));
        assert_eq!(t[&7], 14);
        assert_eq!(t.get(&8), None);
        *t.get_mut(&14).unwrap() = 1;
        assert_eq!(t[&14], 1);
    }
}
