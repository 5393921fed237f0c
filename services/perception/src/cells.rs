//! A map from integer 3-D cell keys to u32 for one frame: a dense array over the frame's
//! bounding box (one load per lookup) when that box is small enough, a hash map otherwise.
//! Reset per frame by clearing only the cells written, so it allocates nothing once grown.

use rustc_hash::FxHashMap;

pub type Key = (i32, i32, i32);

const EMPTY: u32 = u32::MAX;
/// Largest dense box (cells): 8 MiB of u32; a 10 x 10 x 2 m box of 5 cm voxels is 1.6 M.
const MAX_DENSE: i64 = 1 << 21;

#[derive(Default)]
pub struct CellMap {
    lo: [i64; 3],
    dims: [i64; 3],
    dense: Vec<u32>,
    touched: Vec<usize>,
    hash: FxHashMap<Key, u32>,
    use_dense: bool,
}

impl CellMap {
    /// Empties the map for keys within `pad` cells of the box of `keys`.
    pub fn reset(&mut self, keys: &[Key], pad: i32) {
        for &i in &self.touched {
            self.dense[i] = EMPTY;
        }
        self.touched.clear();
        self.hash.clear();
        let (mut lo, mut hi) = ([i64::MAX; 3], [i64::MIN; 3]);
        for k in keys {
            for (d, v) in [k.0, k.1, k.2].into_iter().enumerate() {
                lo[d] = lo[d].min(v as i64 - pad as i64);
                hi[d] = hi[d].max(v as i64 + pad as i64);
            }
        }
        let dims = [0, 1, 2].map(|d| (hi[d] - lo[d] + 1).max(0));
        let volume = dims.iter().try_fold(1i64, |a, &d| a.checked_mul(d));
        self.use_dense = matches!(volume, Some(v) if v <= MAX_DENSE);
        if self.use_dense {
            let v = volume.unwrap_or(0) as usize;
            if self.dense.len() < v {
                self.dense.resize(v, EMPTY);
            }
            (self.lo, self.dims) = (lo, dims);
        }
    }

    fn index(&self, k: Key) -> Option<usize> {
        let [x, y, z] = [k.0 as i64 - self.lo[0], k.1 as i64 - self.lo[1], k.2 as i64 - self.lo[2]];
        let inside = (0..self.dims[0]).contains(&x)
            && (0..self.dims[1]).contains(&y)
            && (0..self.dims[2]).contains(&z);
        inside.then(|| ((z * self.dims[1] + y) * self.dims[0] + x) as usize)
    }

    pub fn get(&self, k: Key) -> Option<u32> {
        if self.use_dense {
            self.index(k).map(|i| self.dense[i]).filter(|&v| v != EMPTY)
        } else {
            self.hash.get(&k).copied()
        }
    }

    /// The value at `k`, or `make()` stored there first. A key outside the reset's box (a
    /// caller's bug) goes to the hash map, so it is never lost.
    pub fn get_or_insert_with(&mut self, k: Key, make: impl FnOnce() -> u32) -> u32 {
        match self.use_dense.then(|| self.index(k)).flatten() {
            Some(i) => {
                if self.dense[i] == EMPTY {
                    self.dense[i] = make();
                    self.touched.push(i);
                }
                self.dense[i]
            }
            None => *self.hash.entry(k).or_insert_with(make),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dense_and_hashed_maps_agree() {
        let keys: Vec<Key> = (0..50).map(|i| (i * 7 % 13 - 6, i % 5, -(i % 3))).collect();
        for far in [false, true] {
            let mut m = CellMap::default();
            let mut all = keys.clone();
            if far {
                all.push((1 << 20, -(1 << 20), 0)); // too big a box: hashed
            }
            for round in 0..2 {
                m.reset(&all, 2);
                assert_eq!(m.use_dense, !far);
                for (n, &k) in all.iter().enumerate() {
                    let v = m.get_or_insert_with(k, || n as u32 + round);
                    assert_eq!(m.get(k), Some(v));
                }
                // First insert wins; a key never inserted is absent, also just outside the box.
                assert_eq!(m.get(keys[0]), Some(round));
                assert_eq!(m.get((100, 100, 100)), None);
                assert_eq!(m.get((-9, 0, 0)), None);
            }
        }
    }
}
