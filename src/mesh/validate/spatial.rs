//! A uniform-grid spatial hash and union-find, for the checker's near-point and
//! point-on-facet queries.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

use glam::DVec3;

/// The rustc/Firefox multiplicative hash: grid keys are small integer tuples, for which
/// SipHash is needlessly slow and no adversary is in play.
#[derive(Debug, Default, Clone, Copy)]
pub struct FxHasher(u64);

impl FxHasher {
    #[inline]
    fn add(&mut self, word: u64) {
        self.0 = (self.0.rotate_left(5) ^ word).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }
}

impl Hasher for FxHasher {
    fn write(&mut self, bytes: &[u8]) {
        for chunk in bytes.chunks(8) {
            let mut w = [0u8; 8];
            w[..chunk.len()].copy_from_slice(chunk);
            self.add(u64::from_le_bytes(w));
        }
    }
    fn write_u64(&mut self, i: u64) {
        self.add(i);
    }
    fn write_i64(&mut self, i: i64) {
        self.add(i as u64);
    }
    fn write_usize(&mut self, i: usize) {
        self.add(i as u64);
    }
    fn finish(&self) -> u64 {
        self.0
    }
}

pub type FxMap<K, V> = HashMap<K, V, BuildHasherDefault<FxHasher>>;

pub type CellKey = [i64; 3];

/// Items (u32 ids) bucketed by the grid cells their boxes overlap. Buckets are ranges of one
/// flat array, so building costs one sort and no per-cell allocation.
#[derive(Debug)]
pub struct Grid {
    origin: DVec3,
    h: f64,
    ranges: FxMap<CellKey, (u32, u32)>,
    items: Vec<u32>,
}

impl Grid {
    pub fn key(origin: DVec3, h: f64, p: DVec3) -> CellKey {
        let q = (p - origin) / h;
        // `as` saturates, so far-away or huge coordinates cannot overflow.
        [q.x.floor() as i64, q.y.floor() as i64, q.z.floor() as i64]
    }

    pub fn cell_key(&self, p: DVec3) -> CellKey {
        Self::key(self.origin, self.h, p)
    }

    /// Buckets `(key, item)` pairs.
    pub fn from_pairs(origin: DVec3, h: f64, mut pairs: Vec<(CellKey, u32)>) -> Grid {
        pairs.sort_unstable();
        let mut ranges = FxMap::default();
        let mut items = Vec::with_capacity(pairs.len());
        let mut i = 0;
        while i < pairs.len() {
            let k = pairs[i].0;
            let start = items.len() as u32;
            while i < pairs.len() && pairs[i].0 == k {
                items.push(pairs[i].1);
                i += 1;
            }
            ranges.insert(k, (start, items.len() as u32));
        }
        Grid {
            origin,
            h,
            ranges,
            items,
        }
    }

    /// Buckets boxes `[lo, hi]`, each into every cell it overlaps. The cell size starts at
    /// `h0` and doubles until the boxes cover at most a few cells each on average, so that
    /// a few long facets cannot blow up the memory.
    pub fn from_boxes(origin: DVec3, h0: f64, boxes: &[(DVec3, DVec3)]) -> Grid {
        let budget = 8 * boxes.len() as u128 + 4096;
        let mut h = h0;
        // Saturating throughout: a box spanning 2^63 cells per axis (coordinates of 1e300
        // next to cells of 1e-3, found by fuzzing) overflowed the product, and the wrapped
        // count let the loop below bucket it into billions of cells.
        let count = |h: f64| -> u128 {
            boxes.iter().fold(0u128, |sum, &(lo, hi)| {
                let a = Self::key(origin, h, lo);
                let b = Self::key(origin, h, hi);
                let cells = (0..3).fold(1u128, |prod, k| {
                    let span = b[k].saturating_sub(a[k]).max(0) as u128 + 1;
                    prod.saturating_mul(span)
                });
                sum.saturating_add(cells)
            })
        };
        while count(h) > budget && h.is_finite() {
            h *= 2.0;
        }
        let mut pairs = Vec::new();
        for (id, &(lo, hi)) in boxes.iter().enumerate() {
            let a = Self::key(origin, h, lo);
            let b = Self::key(origin, h, hi);
            for x in a[0]..=b[0] {
                for y in a[1]..=b[1] {
                    for z in a[2]..=b[2] {
                        pairs.push(([x, y, z], id as u32));
                    }
                }
            }
        }
        Self::from_pairs(origin, h, pairs)
    }

    pub fn get(&self, key: &CellKey) -> &[u32] {
        match self.ranges.get(key) {
            Some(&(a, b)) => &self.items[a as usize..b as usize],
            None => &[],
        }
    }
}

/// Union-find with path halving; the smaller index becomes the root, which keeps component
/// numbering independent of the union order.
#[derive(Debug)]
pub struct Dsu {
    parent: Vec<u32>,
}

impl Dsu {
    pub fn new(n: usize) -> Self {
        Dsu {
            parent: (0..n as u32).collect(),
        }
    }

    pub fn find(&mut self, mut x: u32) -> u32 {
        while self.parent[x as usize] != x {
            let g = self.parent[self.parent[x as usize] as usize];
            self.parent[x as usize] = g;
            x = g;
        }
        x
    }

    pub fn union(&mut self, a: u32, b: u32) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            let (lo, hi) = if ra < rb { (ra, rb) } else { (rb, ra) };
            self.parent[hi as usize] = lo;
        }
    }
}
