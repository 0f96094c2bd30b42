//! A region quadtree over a square root box: the auxiliary Cartesian mesh of thesis §2.1.1.1.
//!
//! Cells live in one arena; the four children of a cell are contiguous, in the order
//! (x−, y−), (x+, y−), (x−, y+), (x+, y+). A cell at `level` has integer coordinates
//! `(ix, iy)` in a 2^level × 2^level grid of the root. Nodes (leaf corners, hanging nodes
//! included) are numbered once the tree is final ([`QuadTree::finalize`]), keyed by their
//! integer coordinates at [`MAX_LEVEL`], so the same corner of different leaves is one node
//! with bit-identical coordinates.

use std::collections::HashMap;

use glam::DVec2;

/// Deepest level a cell may have: corner keys are `u32` per axis at this level.
pub const MAX_LEVEL: u8 = 30;

const NONE: u32 = u32::MAX;

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
struct Cell {
    level: u8,
    ix: u32,
    iy: u32,
    /// Index of the first of four children, or `NONE` for a leaf.
    child: u32,
    /// Index of the parent, `NONE` for the root.
    parent: u32,
}

/// An axis-aligned square.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Square {
    pub lo: DVec2,
    pub size: f64,
}

impl Square {
    pub fn hi(&self) -> DVec2 {
        self.lo + DVec2::splat(self.size)
    }
    pub fn centre(&self) -> DVec2 {
        self.lo + DVec2::splat(0.5 * self.size)
    }
    /// Counter-clockwise corners from `lo`.
    pub fn corners(&self) -> [DVec2; 4] {
        let (a, b) = (self.lo, self.hi());
        [a, DVec2::new(b.x, a.y), b, DVec2::new(a.x, b.y)]
    }
}

/// The quadtree. Build with [`QuadTree::new`], refine ([`QuadTree::refine_point`],
/// [`QuadTree::refine_segment`]), [`QuadTree::balance`], then [`QuadTree::finalize`] to get
/// nodes and leaf corners (any refinement after that calls `finalize` again).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct QuadTree {
    root: Square,
    cells: Vec<Cell>,
    /// Filled by `finalize`.
    leaves: Vec<u32>,
    /// Per arena cell: its index in `leaves`, or `NONE`.
    leaf_of_cell: Vec<u32>,
    nodes: Vec<DVec2>,
    node_key: Vec<(u32, u32)>,
    node_of_key: HashMap<(u32, u32), u32, foldhash::fast::FixedState>,
    /// Per leaf: its boundary nodes counter-clockwise from its lower-left corner (the four
    /// corners, with the hanging nodes at edge midpoints in between).
    leaf_cycle_start: Vec<u32>,
    leaf_cycle: Vec<u32>,
    /// Per leaf: corner positions in `leaf_cycle` (lower-left, lower-right, upper-right,
    /// upper-left).
    leaf_corner_pos: Vec<[u8; 4]>,
}

impl QuadTree {
    /// A tree with the single root cell `root`.
    pub fn new(root: Square) -> Self {
        let mut t = QuadTree {
            root,
            cells: vec![Cell {
                level: 0,
                ix: 0,
                iy: 0,
                child: NONE,
                parent: NONE,
            }],
            leaves: Vec::new(),
            leaf_of_cell: Vec::new(),
            nodes: Vec::new(),
            node_key: Vec::new(),
            node_of_key: HashMap::default(),
            leaf_cycle_start: Vec::new(),
            leaf_cycle: Vec::new(),
            leaf_corner_pos: Vec::new(),
        };
        t.finalize();
        t
    }

    pub fn root(&self) -> Square {
        self.root
    }

    /// Side length of a cell at `level`.
    pub fn size_at(&self, level: u8) -> f64 {
        self.root.size / (1u64 << level) as f64
    }

    /// The smallest level whose cells are no larger than `h` (capped at [`MAX_LEVEL`]).
    pub fn level_for(&self, h: f64) -> u8 {
        let mut l = 0u8;
        while l < MAX_LEVEL && self.size_at(l) > h {
            l += 1;
        }
        l
    }

    fn square_of(&self, c: &Cell) -> Square {
        let s = self.size_at(c.level);
        Square {
            lo: self.root.lo + DVec2::new(c.ix as f64, c.iy as f64) * s,
            size: s,
        }
    }

    fn split(&mut self, ci: usize) {
        let c = self.cells[ci];
        debug_assert_eq!(c.child, NONE);
        let first = self.cells.len() as u32;
        for k in 0..4u32 {
            self.cells.push(Cell {
                level: c.level + 1,
                ix: 2 * c.ix + (k & 1),
                iy: 2 * c.iy + (k >> 1),
                child: NONE,
                parent: ci as u32,
            });
        }
        self.cells[ci].child = first;
    }

    /// Arena index of the leaf containing `p` (half-open cells; points on the root's upper
    /// edges go to the last cell), or None outside the root. O(depth).
    fn locate_cell(&self, p: DVec2) -> Option<usize> {
        let q = (p - self.root.lo) / self.root.size;
        if !(q.x >= 0.0 && q.y >= 0.0 && q.x <= 1.0 && q.y <= 1.0) {
            return None;
        }
        let mut ci = 0usize;
        loop {
            let c = self.cells[ci];
            if c.child == NONE {
                return Some(ci);
            }
            let s = self.square_of(&c).centre();
            let k = (p.x >= s.x) as u32 + 2 * (p.y >= s.y) as u32;
            ci = (c.child + k) as usize;
        }
    }

    /// Splits the leaves containing `p` until the leaf there is at `level` or deeper.
    pub fn refine_point(&mut self, p: DVec2, level: u8) {
        let level = level.min(MAX_LEVEL);
        while let Some(ci) = self.locate_cell(p) {
            if self.cells[ci].level >= level {
                break;
            }
            self.split(ci);
        }
    }

    /// Splits every cell that the closed segment `a`–`b` meets until those cells are at
    /// `level` or deeper. The segment is clipped to the root box.
    pub fn refine_segment(&mut self, a: DVec2, b: DVec2, level: u8) {
        let level = level.min(MAX_LEVEL);
        let mut stack = vec![0usize];
        while let Some(ci) = stack.pop() {
            let c = self.cells[ci];
            if !segment_meets_square(a, b, &self.square_of(&c)) {
                continue;
            }
            if c.level >= level {
                continue;
            }
            if c.child == NONE {
                self.split(ci);
            }
            let first = self.cells[ci].child as usize;
            stack.extend(first..first + 4);
        }
    }

    /// Enforces the 2:1 rule across edges: two leaves sharing part of an edge differ by at
    /// most one level. Needed so that every leaf edge carries at most one hanging node, which
    /// the marching squares and the triangulation of D rely on.
    pub fn balance(&mut self) {
        let mut work: Vec<usize> = (0..self.cells.len())
            .filter(|&i| self.cells[i].child == NONE)
            .collect();
        while let Some(ci) = work.pop() {
            let c = self.cells[ci];
            if c.child != NONE || c.level < 2 {
                continue;
            }
            let last = (1u32 << c.level) - 1;
            // The four edge neighbours at c's level, in the order +x, −x, +y, −y.
            for (ok, nx, ny) in [
                (c.ix < last, c.ix.wrapping_add(1), c.iy),
                (c.ix > 0, c.ix.wrapping_sub(1), c.iy),
                (c.iy < last, c.ix, c.iy.wrapping_add(1)),
                (c.iy > 0, c.ix, c.iy.wrapping_sub(1)),
            ] {
                if !ok {
                    continue;
                }
                let ni = self.descend(ci, nx, ny, c.level, c.level - 1);
                if self.cells[ni].level + 1 < c.level {
                    self.split(ni);
                    let first = self.cells[ni].child as usize;
                    work.extend(first..first + 4);
                    work.push(ci);
                }
            }
        }
    }

    /// The cell on the path from the root to cell (ix, iy) of `level` that is a leaf or at
    /// `stop` (≤ level), whichever comes first: the cell the point search
    /// [`QuadTree::locate_cell`] finds from any point strictly inside (ix, iy), cut short at
    /// `stop`. Climbs from cell `from` to the first ancestor over (ix, iy), then descends by
    /// the integer coordinates (near neighbours share a close ancestor).
    fn descend(&self, from: usize, ix: u32, iy: u32, level: u8, stop: u8) -> usize {
        let mut ci = from;
        loop {
            let c = self.cells[ci];
            if c.level <= level {
                let sh = level - c.level;
                if ix >> sh == c.ix && iy >> sh == c.iy {
                    break;
                }
            }
            if c.parent == NONE {
                break;
            }
            ci = c.parent as usize;
        }
        loop {
            let c = self.cells[ci];
            if c.child == NONE || c.level >= stop {
                return ci;
            }
            let sh = level - c.level - 1;
            let k = ((ix >> sh) & 1) + 2 * ((iy >> sh) & 1);
            ci = (c.child + k) as usize;
        }
    }

    /// Numbers the nodes and records each leaf's boundary cycle. Call after refining.
    pub fn finalize(&mut self) {
        self.leaves = (0..self.cells.len() as u32)
            .filter(|&i| self.cells[i as usize].child == NONE)
            .collect();
        self.leaf_of_cell = vec![NONE; self.cells.len()];
        for (k, &ci) in self.leaves.iter().enumerate() {
            self.leaf_of_cell[ci as usize] = k as u32;
        }
        self.nodes.clear();
        self.node_key.clear();
        self.node_of_key.clear();
        let step = self.size_at(MAX_LEVEL);
        // Corners first, so that the hanging-node lookup below sees every node.
        let mut corner_keys = Vec::with_capacity(self.leaves.len());
        for &ci in &self.leaves {
            let c = self.cells[ci as usize];
            let sh = (MAX_LEVEL - c.level) as u32;
            let (x0, y0) = (c.ix << sh, c.iy << sh);
            let w = 1u32 << sh;
            let keys = [(x0, y0), (x0 + w, y0), (x0 + w, y0 + w), (x0, y0 + w)];
            for key in keys {
                if !self.node_of_key.contains_key(&key) {
                    let id = self.nodes.len() as u32;
                    self.node_of_key.insert(key, id);
                    self.node_key.push(key);
                    self.nodes
                        .push(self.root.lo + DVec2::new(key.0 as f64 * step, key.1 as f64 * step));
                }
            }
            corner_keys.push((keys, w));
        }
        self.leaf_cycle_start = Vec::with_capacity(self.leaves.len() + 1);
        self.leaf_cycle.clear();
        self.leaf_corner_pos.clear();
        self.leaf_cycle_start.push(0);
        for (keys, w) in corner_keys {
            let mut pos = [0u8; 4];
            for k in 0..4 {
                pos[k] =
                    (self.leaf_cycle.len() - *self.leaf_cycle_start.last().unwrap() as usize) as u8;
                self.leaf_cycle.push(self.node_of_key[&keys[k]]);
                if w >= 2 {
                    let (a, b) = (keys[k], keys[(k + 1) % 4]);
                    let mid = ((a.0 + b.0) / 2, (a.1 + b.1) / 2);
                    if let Some(&n) = self.node_of_key.get(&mid) {
                        self.leaf_cycle.push(n);
                    }
                }
            }
            self.leaf_corner_pos.push(pos);
            self.leaf_cycle_start.push(self.leaf_cycle.len() as u32);
        }
    }

    pub fn leaf_count(&self) -> usize {
        self.leaves.len()
    }

    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    pub fn nodes(&self) -> &[DVec2] {
        &self.nodes
    }

    /// Level of leaf `l`.
    pub fn leaf_level(&self, l: usize) -> u8 {
        self.cells[self.leaves[l] as usize].level
    }

    pub fn leaf_square(&self, l: usize) -> Square {
        self.square_of(&self.cells[self.leaves[l] as usize])
    }

    /// Corner node ids of leaf `l`, counter-clockwise from the lower-left one.
    pub fn leaf_corners(&self, l: usize) -> [u32; 4] {
        let cyc = self.leaf_cycle(l);
        self.leaf_corner_pos[l].map(|p| cyc[p as usize])
    }

    /// Boundary nodes of leaf `l`, counter-clockwise from the lower-left corner, hanging
    /// nodes (midpoints of its edges that are corners of finer neighbours) included.
    pub fn leaf_cycle(&self, l: usize) -> &[u32] {
        &self.leaf_cycle[self.leaf_cycle_start[l] as usize..self.leaf_cycle_start[l + 1] as usize]
    }

    /// The leaf containing `p`, or None outside the root box. O(depth).
    pub fn locate(&self, p: DVec2) -> Option<usize> {
        self.locate_cell(p)
            .map(|ci| self.leaf_of_cell[ci] as usize)
            .filter(|&l| l != NONE as usize)
    }

    /// Bilinear interpolation of a node field in leaf `l` at `p`, from the leaf's own four
    /// corners (hanging nodes on its edges are ignored, as in the thesis: the field is then
    /// not continuous across a coarse–fine edge, which the distance transfer tolerates).
    pub fn interpolate(&self, l: usize, values: &[f64], p: DVec2) -> f64 {
        let sq = self.leaf_square(l);
        let [a, b, c, d] = self.leaf_corners(l).map(|n| values[n as usize]);
        let t = ((p - sq.lo) / sq.size).clamp(DVec2::ZERO, DVec2::ONE);
        let bottom = a + (b - a) * t.x;
        let top = d + (c - d) * t.x;
        bottom + (top - bottom) * t.y
    }

    /// The leaves adjacent to leaf `l` across its edges (coarser, equal or finer).
    pub fn edge_neighbours(&self, l: usize) -> Vec<usize> {
        let sq = self.leaf_square(l);
        let lvl = self.leaf_level(l);
        let fine = self.size_at(lvl.saturating_add(1).min(MAX_LEVEL));
        let e = 0.25 * fine;
        let mut out = Vec::new();
        // Probe at quarter points just outside each edge: covers up to two finer neighbours.
        for &f in &[0.25, 0.75] {
            let s = sq.size;
            for p in [
                sq.lo + DVec2::new(f * s, -e),
                sq.lo + DVec2::new(s + e, f * s),
                sq.lo + DVec2::new(f * s, s + e),
                sq.lo + DVec2::new(-e, f * s),
            ] {
                if let Some(n) = self.locate(p) {
                    if n != l && !out.contains(&n) {
                        out.push(n);
                    }
                }
            }
        }
        out
    }
}

/// True when the closed segment `a`–`b` meets the closed square (Liang–Barsky clip).
pub fn segment_meets_square(a: DVec2, b: DVec2, sq: &Square) -> bool {
    clip_segment(a, b, sq.lo, sq.hi()).is_some()
}

/// Clips segment `a`–`b` to the box [lo, hi]; the parameters (t0, t1) of the part inside.
pub fn clip_segment(a: DVec2, b: DVec2, lo: DVec2, hi: DVec2) -> Option<(f64, f64)> {
    let d = b - a;
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (p, q) in [
        (-d.x, a.x - lo.x),
        (d.x, hi.x - a.x),
        (-d.y, a.y - lo.y),
        (d.y, hi.y - a.y),
    ] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let r = q / p;
            if p < 0.0 {
                t0 = t0.max(r);
            } else {
                t1 = t1.min(r);
            }
            if t0 > t1 {
                return None;
            }
        }
    }
    Some((t0, t1))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refine_balance_and_tile() {
        let mut t = QuadTree::new(Square {
            lo: DVec2::new(-1.0, -1.0),
            size: 2.0,
        });
        t.refine_point(DVec2::new(0.1, 0.2), 7);
        t.refine_segment(DVec2::new(-0.9, 0.8), DVec2::new(0.7, -0.3), 5);
        t.balance();
        t.finalize();
        let area: f64 = (0..t.leaf_count())
            .map(|l| t.leaf_square(l).size.powi(2))
            .sum();
        assert_eq!(area, 4.0);
        for l in 0..t.leaf_count() {
            for n in t.edge_neighbours(l) {
                assert!(t.leaf_level(l).abs_diff(t.leaf_level(n)) <= 1);
            }
            let c = t.leaf_square(l).centre();
            assert_eq!(t.locate(c), Some(l));
            assert!(t.leaf_cycle(l).len() <= 8);
        }
        assert_eq!(t.leaf_level(t.locate(DVec2::new(0.1, 0.2)).unwrap()), 7);
    }
}
