//! A region octree over a cube root: the 3D auxiliary Cartesian mesh (thesis §2.2.1.2), the
//! sibling of [`super::quadtree`].
//!
//! Cells live in one arena; the eight children of a cell are contiguous, child `k` having
//! offset `(k & 1, (k >> 1) & 1, k >> 2)`. Every position the tree uses (leaf corners, edge
//! midpoints, face and leaf centres) is a point of one integer lattice of
//! [`LATTICE`]` + 1` points per axis, so node identity is exact: two leaves sharing a corner
//! name the same lattice point and get the same node id and bit-identical coordinates.
//! Leaves stop at [`MAX_LEVEL`], one level above the lattice's resolution, so that the face
//! and leaf centres of the deepest leaves are still lattice points (marching tetrahedra on
//! the conforming decomposition use them as vertices).
//!
//! Leaves are numbered in depth-first (Morton) order and nodes in order of first appearance
//! as a leaf corner, so numbering never depends on hash iteration order.

use std::collections::HashMap;

use glam::DVec3;

use crate::mesh::{CellKind, Field, Mesh};

/// Deepest level a leaf may have.
pub const MAX_LEVEL: u8 = 19;

/// Lattice cells per axis of the root: a leaf at `level` spans `LATTICE >> level` of them.
pub const LATTICE: u32 = 1 << (MAX_LEVEL + 1);

const NONE: u32 = u32::MAX;

/// Offsets of the corners of a hexahedron in VTK order.
pub const CORNER_OFFSETS: [[u32; 3]; 8] = [
    [0, 0, 0],
    [1, 0, 0],
    [1, 1, 0],
    [0, 1, 0],
    [0, 0, 1],
    [1, 0, 1],
    [1, 1, 1],
    [0, 1, 1],
];

/// The twelve edges of a hexahedron as local corner pairs (VTK order). Bit `e` of
/// [`Octree::leaf_hanging`]'s mask is the midpoint of edge `e`.
pub const HEX_EDGES: [[usize; 2]; 12] = [
    [0, 1],
    [1, 2],
    [2, 3],
    [3, 0],
    [4, 5],
    [5, 6],
    [6, 7],
    [7, 4],
    [0, 4],
    [1, 5],
    [2, 6],
    [3, 7],
];

/// The six faces of a hexahedron as local corners, counter-clockwise seen from outside
/// (as [`CellKind::faces`]). Bit `12 + f` of [`Octree::leaf_hanging`]'s mask is the centre of
/// face `f`.
pub const HEX_FACES: [[usize; 4]; 6] = [
    [0, 3, 2, 1],
    [4, 5, 6, 7],
    [0, 1, 5, 4],
    [1, 2, 6, 5],
    [2, 3, 7, 6],
    [3, 0, 4, 7],
];

/// Per face of [`HEX_FACES`]: the [`HEX_EDGES`] index of its edges (corner k to k + 1).
pub const FACE_EDGES: [[usize; 4]; 6] = [
    [3, 2, 1, 0],
    [4, 5, 6, 7],
    [0, 9, 4, 8],
    [1, 10, 5, 9],
    [2, 11, 6, 10],
    [3, 8, 7, 11],
];

/// Per face of [`HEX_FACES`]: its normal axis.
pub const FACE_AXIS: [usize; 6] = [2, 2, 1, 0, 1, 0];

/// Packs lattice coordinates (each ≤ [`LATTICE`]) into one key, 21 bits per axis.
pub fn pack(k: [u32; 3]) -> u64 {
    k[0] as u64 | (k[1] as u64) << 21 | (k[2] as u64) << 42
}

/// Inverse of [`pack`].
pub fn unpack(key: u64) -> [u32; 3] {
    let m = (1u64 << 21) - 1;
    [
        (key & m) as u32,
        ((key >> 21) & m) as u32,
        ((key >> 42) & m) as u32,
    ]
}

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
struct Cell {
    level: u8,
    /// Integer coordinates in the 2^level grid of the root.
    i: [u32; 3],
    /// Index of the first of eight children, or `NONE` for a leaf.
    child: u32,
    /// Index of the parent, `NONE` for the root.
    parent: u32,
}

/// One leaf: its lower corner, edge length, level and corner node ids (VTK hexahedron
/// order, see [`CORNER_OFFSETS`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Leaf {
    pub lo: DVec3,
    pub size: f64,
    pub level: u8,
    pub corners: [u32; 8],
}

/// The octree: built in one go by [`Octree::build`] (refinement to target sizes, 2:1
/// balance across faces, edges and corners, node numbering).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Octree {
    root_lo: DVec3,
    root_size: f64,
    cells: Vec<Cell>,
    /// Arena index of each leaf, in depth-first order.
    leaves: Vec<u32>,
    /// Per arena cell: its leaf index, or `NONE`.
    leaf_of_cell: Vec<u32>,
    nodes: Vec<DVec3>,
    /// Per node: its packed lattice key.
    node_key: Vec<u64>,
    leaf_corners: Vec<[u32; 8]>,
    /// Per leaf: which of its 12 edge midpoints (bits 0..12) and 6 face centres (bits
    /// 12..18) are nodes; their ids in bit order in `hang_ids[hang_start[l]..hang_start[l+1]]`.
    hang_mask: Vec<u32>,
    hang_start: Vec<u32>,
    hang_ids: Vec<u32>,
}

impl Octree {
    /// A cube root around `[lo, hi]` (padded by 1 %), leaves refined until every leaf
    /// containing a target point `p` ([`Octree::locate`]'s rule) has an edge no longer than
    /// its target size `s`, then 2:1 balanced across faces, edges and corners.
    ///
    /// Targets outside the root are ignored; a size below the edge of a [`MAX_LEVEL`] leaf
    /// is met as closely as that level allows; `s = ∞` asks for nothing. Refinement costs
    /// O(n · depth) for n targets: they are bucketed down the tree, never scanned per leaf.
    ///
    /// Errors: a non-finite or empty box, a non-finite target point or a target size that is
    /// not positive, or more than `max_leaves` leaves needed.
    pub fn build(
        lo: DVec3,
        hi: DVec3,
        targets: &[(DVec3, f64)],
        max_leaves: usize,
    ) -> Result<Octree, String> {
        if !(lo.is_finite() && hi.is_finite()) || hi.cmplt(lo).any() {
            return Err(format!(
                "octree box [{lo}, {hi}] is not a finite box (lo must not exceed hi)"
            ));
        }
        let ext = (hi - lo).max_element();
        if ext <= 0.0 {
            return Err(format!(
                "octree box [{lo}, {hi}] is a single point: nothing to cover"
            ));
        }
        for (k, &(p, s)) in targets.iter().enumerate() {
            if !p.is_finite() {
                return Err(format!("octree target {k}: point {p} is not finite"));
            }
            if s.is_nan() || s <= 0.0 {
                return Err(format!(
                    "octree target {k} at {p}: size {s} must be positive"
                ));
            }
        }
        let size = ext * 1.02;
        let mut t = Octree {
            root_lo: 0.5 * (lo + hi) - DVec3::splat(0.5 * size),
            root_size: size,
            cells: vec![Cell {
                level: 0,
                i: [0; 3],
                child: NONE,
                parent: NONE,
            }],
            leaves: Vec::new(),
            leaf_of_cell: Vec::new(),
            nodes: Vec::new(),
            node_key: Vec::new(),
            leaf_corners: Vec::new(),
            hang_mask: Vec::new(),
            hang_start: Vec::new(),
            hang_ids: Vec::new(),
        };
        t.refine_targets(targets, max_leaves)?;
        t.balance(max_leaves)?;
        t.finalize();
        Ok(t)
    }

    /// Lower corner of the root cube.
    pub fn root_lo(&self) -> DVec3 {
        self.root_lo
    }

    /// Edge length of the root cube.
    pub fn root_size(&self) -> f64 {
        self.root_size
    }

    /// Edge length of a leaf at `level`.
    pub fn size_at(&self, level: u8) -> f64 {
        self.root_size / (1u64 << level) as f64
    }

    /// The smallest level whose cells are no larger than `h` (capped at [`MAX_LEVEL`]).
    pub fn level_for(&self, h: f64) -> u8 {
        let mut l = 0u8;
        while l < MAX_LEVEL && self.size_at(l) > h {
            l += 1;
        }
        l
    }

    /// World coordinates of a lattice point (the one formula every node and vertex uses).
    pub fn lattice_point(&self, k: [u32; 3]) -> DVec3 {
        let step = self.root_size / LATTICE as f64;
        self.root_lo + DVec3::new(k[0] as f64, k[1] as f64, k[2] as f64) * step
    }

    fn leaf_count_of_splits(&self) -> usize {
        // Each split turns one leaf into eight.
        1 + 7 * (self.cells.len() - 1) / 8
    }

    fn split(&mut self, ci: usize, max_leaves: usize) -> Result<(), String> {
        let c = self.cells[ci];
        debug_assert_eq!(c.child, NONE);
        debug_assert!(c.level < MAX_LEVEL);
        let leaves = self.leaf_count_of_splits() + 7;
        if leaves > max_leaves {
            return Err(format!(
                "the auxiliary octree needs more than {max_leaves} leaves (limit reached while \
                 refining to level {} of a root of edge {:.6e}): raise the leaf limit or \
                 coarsen the target sizes (wall spacing)",
                c.level + 1,
                self.root_size
            ));
        }
        let first = self.cells.len() as u32;
        for k in 0..8u32 {
            self.cells.push(Cell {
                level: c.level + 1,
                i: [
                    2 * c.i[0] + (k & 1),
                    2 * c.i[1] + ((k >> 1) & 1),
                    2 * c.i[2] + (k >> 2),
                ],
                child: NONE,
                parent: ci as u32,
            });
        }
        self.cells[ci].child = first;
        Ok(())
    }

    /// Coordinate along `axis` of the plane between the children of cell `c`.
    fn mid_plane(&self, c: &Cell, axis: usize) -> f64 {
        let sh = MAX_LEVEL + 1 - c.level;
        let k = (2 * c.i[axis] + 1) << (sh - 1);
        let step = self.root_size / LATTICE as f64;
        self.root_lo[axis] + k as f64 * step
    }

    fn child_index(&self, c: &Cell, p: DVec3) -> u32 {
        (p.x >= self.mid_plane(c, 0)) as u32
            + 2 * (p.y >= self.mid_plane(c, 1)) as u32
            + 4 * (p.z >= self.mid_plane(c, 2)) as u32
    }

    fn inside_root(&self, p: DVec3) -> bool {
        let hi = self.lattice_point([LATTICE; 3]);
        let lo = self.root_lo;
        p.x >= lo.x && p.y >= lo.y && p.z >= lo.z && p.x <= hi.x && p.y <= hi.y && p.z <= hi.z
    }

    /// Splits cells until every target's cell meets its size: each cell gets the targets
    /// inside it that still need refinement, partitioned among its children on split.
    fn refine_targets(
        &mut self,
        targets: &[(DVec3, f64)],
        max_leaves: usize,
    ) -> Result<(), String> {
        // (point, level needed)
        let mut items: Vec<(DVec3, u8)> = targets
            .iter()
            .filter(|(p, _)| self.inside_root(*p))
            .map(|&(p, s)| (p, self.level_for(s)))
            .filter(|&(_, l)| l > 0)
            .collect();
        // Work: (cell, range of `items`), ranges disjoint.
        let mut stack: Vec<(usize, usize, usize)> = vec![(0, 0, items.len())];
        let mut counts = [0usize; 9];
        let mut scratch: Vec<(DVec3, u8)> = Vec::new();
        while let Some((ci, a, b)) = stack.pop() {
            let c = self.cells[ci];
            // Keep only targets that need a deeper cell.
            let mut m = a;
            for k in a..b {
                if items[k].1 > c.level {
                    items.swap(m, k);
                    m += 1;
                }
            }
            if m == a {
                continue;
            }
            if c.child == NONE {
                self.split(ci, max_leaves)?;
            }
            // Counting sort of items[a..m] by child.
            counts.fill(0);
            for it in &items[a..m] {
                counts[self.child_index(&c, it.0) as usize + 1] += 1;
            }
            for k in 1..9 {
                counts[k] += counts[k - 1];
            }
            scratch.clear();
            scratch.resize(m - a, (DVec3::ZERO, 0));
            let mut fill = counts;
            for it in &items[a..m] {
                let k = self.child_index(&c, it.0) as usize;
                scratch[fill[k]] = *it;
                fill[k] += 1;
            }
            items[a..m].copy_from_slice(&scratch);
            let first = self.cells[ci].child as usize;
            // Reverse push so child 0 is refined first (arena order follows Morton order).
            for k in (0..8).rev() {
                if counts[k + 1] > counts[k] {
                    stack.push((first + k, a + counts[k], a + counts[k + 1]));
                }
            }
        }
        Ok(())
    }

    /// Enforces the 2:1 rule across faces, edges and corners: every leaf of level L has
    /// all 26 neighbours at level ≥ L − 1. Leaves are processed from the finest level
    /// down; a split only creates leaves coarser than the level being processed, so each
    /// leaf is visited once.
    fn balance(&mut self, max_leaves: usize) -> Result<(), String> {
        let mut buckets: Vec<Vec<u32>> = vec![Vec::new(); MAX_LEVEL as usize + 1];
        for (ci, c) in self.cells.iter().enumerate() {
            if c.child == NONE {
                buckets[c.level as usize].push(ci as u32);
            }
        }
        for level in (2..=MAX_LEVEL).rev() {
            let work = std::mem::take(&mut buckets[level as usize]);
            let n = 1u32 << level;
            for &ci in &work {
                let c = self.cells[ci as usize];
                if c.child != NONE {
                    continue;
                }
                // The neighbours outside the parent lie in at most 7 cells of the parent's
                // level, and what a neighbour needs (its cell at level − 1) depends only on
                // which: the first neighbour in each splits what is needed, the others
                // would find it done. So each is looked at once, in the same order.
                let mut seen = [[0u32; 3]; 7];
                let mut nseen = 0;
                for d in 0..27u32 {
                    if d == 13 {
                        continue;
                    }
                    let off = [d % 3, (d / 3) % 3, d / 9];
                    let mut nb = [0u32; 3];
                    let mut ok = true;
                    for a in 0..3 {
                        let v = (c.i[a] + off[a]).wrapping_sub(1);
                        ok &= v < n;
                        nb[a] = v;
                    }
                    // A sibling (same parent) is at this level already: nothing to split.
                    let up = nb.map(|v| v >> 1);
                    if !ok || (0..3).all(|a| up[a] == c.i[a] >> 1) || seen[..nseen].contains(&up) {
                        continue;
                    }
                    seen[nseen] = up;
                    nseen += 1;
                    let mut from = ci as usize;
                    loop {
                        let ni = self.descend(from, nb, level, level - 1);
                        let nc = self.cells[ni];
                        if nc.level + 1 >= level {
                            break;
                        }
                        self.split(ni, max_leaves)?;
                        let first = self.cells[ni].child;
                        for k in first..first + 8 {
                            buckets[nc.level as usize + 1].push(k);
                        }
                        from = ni;
                    }
                }
            }
        }
        Ok(())
    }

    /// The cell on the path from the root to cell `i` of `level` that is a leaf or at
    /// `stop` (≤ level), whichever comes first; climbs from `from` to the first ancestor
    /// over `i`, then descends by the integer coordinates.
    fn descend(&self, from: usize, i: [u32; 3], level: u8, stop: u8) -> usize {
        let mut ci = from;
        loop {
            let c = &self.cells[ci];
            if c.level <= level {
                let sh = level - c.level;
                if i[0] >> sh == c.i[0] && i[1] >> sh == c.i[1] && i[2] >> sh == c.i[2] {
                    break;
                }
            }
            if c.parent == NONE {
                break;
            }
            ci = c.parent as usize;
        }
        loop {
            let c = &self.cells[ci];
            if c.child == NONE || c.level >= stop {
                return ci;
            }
            let sh = level - c.level - 1;
            let k = ((i[0] >> sh) & 1) + 2 * ((i[1] >> sh) & 1) + 4 * ((i[2] >> sh) & 1);
            ci = (c.child + k) as usize;
        }
    }

    /// Lattice coordinates of the lower corner of arena cell `c`, and its width.
    fn cell_lattice(c: &Cell) -> ([u32; 3], u32) {
        let sh = (MAX_LEVEL + 1 - c.level) as u32;
        (c.i.map(|v| v << sh), 1u32 << sh)
    }

    /// Leaves in depth-first order, nodes in order of first appearance, hanging nodes.
    fn finalize(&mut self) {
        self.leaves.clear();
        let mut stack = vec![0u32];
        while let Some(ci) = stack.pop() {
            let c = self.cells[ci as usize];
            if c.child == NONE {
                self.leaves.push(ci);
            } else {
                stack.extend((0..8).rev().map(|k| c.child + k));
            }
        }
        self.leaf_of_cell = vec![NONE; self.cells.len()];
        for (k, &ci) in self.leaves.iter().enumerate() {
            self.leaf_of_cell[ci as usize] = k as u32;
        }
        let mut node_of_key: HashMap<u64, u32, foldhash::fast::FixedState> =
            HashMap::with_capacity_and_hasher(self.leaves.len() * 2, Default::default());
        self.nodes.clear();
        self.node_key.clear();
        self.leaf_corners = Vec::with_capacity(self.leaves.len());
        for &ci in &self.leaves {
            let (lo, w) = Self::cell_lattice(&self.cells[ci as usize]);
            let mut corners = [0u32; 8];
            for (k, off) in CORNER_OFFSETS.iter().enumerate() {
                let key = pack([lo[0] + off[0] * w, lo[1] + off[1] * w, lo[2] + off[2] * w]);
                let next = self.nodes.len() as u32;
                let id = *node_of_key.entry(key).or_insert(next);
                if id == next {
                    self.node_key.push(key);
                    self.nodes.push(self.lattice_point(unpack(key)));
                }
                corners[k] = id;
            }
            self.leaf_corners.push(corners);
        }
        // The hanging nodes only look the map up: in fixed blocks of leaves over the thread
        // pool (18 lookups a leaf, the larger part of the numbering), joined in leaf order.
        const LEAVES_PER_BLOCK: usize = 4096;
        let nl = self.leaves.len();
        let this = &*self;
        let blocks = crate::par::in_blocks(nl, LEAVES_PER_BLOCK, |leaves| {
            let (mut masks, mut ids) = (Vec::new(), Vec::new());
            for l in leaves {
                let c = this.cells[this.leaves[l] as usize];
                let mut mask = 0u32;
                // Midpoints of a MAX_LEVEL leaf are never corners (no leaf is finer).
                if c.level < MAX_LEVEL {
                    let keys = this.leaf_corner_keys(l);
                    for (e, [a, b]) in HEX_EDGES.iter().enumerate() {
                        let m = mid(keys[*a], keys[*b]);
                        if let Some(&id) = node_of_key.get(&pack(m)) {
                            mask |= 1 << e;
                            ids.push(id);
                        }
                    }
                    for (f, q) in HEX_FACES.iter().enumerate() {
                        let m = mid(keys[q[0]], keys[q[2]]);
                        if let Some(&id) = node_of_key.get(&pack(m)) {
                            mask |= 1 << (12 + f);
                            ids.push(id);
                        }
                    }
                }
                masks.push(mask);
            }
            (masks, ids)
        });
        self.hang_mask = Vec::with_capacity(nl);
        self.hang_start = Vec::with_capacity(nl + 1);
        self.hang_ids.clear();
        self.hang_start.push(0);
        for (masks, ids) in blocks {
            let mut at = self.hang_ids.len() as u32;
            for m in masks {
                at += m.count_ones();
                self.hang_mask.push(m);
                self.hang_start.push(at);
            }
            self.hang_ids.extend(ids);
        }
    }

    /// Every leaf corner, each position once (hanging positions included: they are corners
    /// of the finer leaves).
    pub fn nodes(&self) -> &[DVec3] {
        &self.nodes
    }

    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    pub fn leaf_count(&self) -> usize {
        self.leaves.len()
    }

    /// Lattice coordinates of node `n`.
    pub fn node_lattice(&self, n: usize) -> [u32; 3] {
        unpack(self.node_key[n])
    }

    /// Packed lattice key of node `n` ([`pack`]).
    pub fn node_key(&self, n: usize) -> u64 {
        self.node_key[n]
    }

    pub fn leaf(&self, l: usize) -> Leaf {
        let c = self.cells[self.leaves[l] as usize];
        let corners = self.leaf_corners[l];
        Leaf {
            lo: self.nodes[corners[0] as usize],
            size: self.size_at(c.level),
            level: c.level,
            corners,
        }
    }

    /// Leaf `l`'s corner node ids ([`Leaf::corners`] without the rest of [`Octree::leaf`]).
    pub fn leaf_corners(&self, l: usize) -> [u32; 8] {
        self.leaf_corners[l]
    }

    /// Lattice coordinates of leaf `l`'s lower corner and its width in lattice units.
    pub fn leaf_lattice(&self, l: usize) -> ([u32; 3], u32) {
        Self::cell_lattice(&self.cells[self.leaves[l] as usize])
    }

    /// Lattice coordinates of leaf `l`'s corners, VTK order.
    pub fn leaf_corner_keys(&self, l: usize) -> [[u32; 3]; 8] {
        let (lo, w) = self.leaf_lattice(l);
        CORNER_OFFSETS.map(|o| [lo[0] + o[0] * w, lo[1] + o[1] * w, lo[2] + o[2] * w])
    }

    /// The nodes on leaf `l`'s boundary that are not its corners: a mask (bit `e` < 12: the
    /// midpoint of [`HEX_EDGES`]`[e]`; bit 12 + f: the centre of [`HEX_FACES`]`[f]`, which is
    /// a node exactly when the neighbour across face f is finer) and their ids in bit order.
    pub fn leaf_hanging(&self, l: usize) -> (u32, &[u32]) {
        (
            self.hang_mask[l],
            &self.hang_ids[self.hang_start[l] as usize..self.hang_start[l + 1] as usize],
        )
    }

    /// The leaf containing `p`: cells are half-open `[lo, hi)` except at the root's upper
    /// faces, which belong to the last leaf. None outside the root or for a non-finite `p`.
    pub fn locate(&self, p: DVec3) -> Option<usize> {
        if !self.inside_root(p) {
            return None;
        }
        let mut ci = 0usize;
        loop {
            let c = &self.cells[ci];
            if c.child == NONE {
                return Some(self.leaf_of_cell[ci] as usize);
            }
            ci = (c.child + self.child_index(c, p)) as usize;
        }
    }

    /// Trilinear interpolation of a node field at `p` from the 8 corners of the leaf
    /// containing it (hanging nodes on its faces are ignored, as in 2D: the field is not
    /// continuous across a coarse–fine face). None outside the root.
    pub fn trilinear(&self, values: &[f64], p: DVec3) -> Option<f64> {
        let l = self.locate(p)?;
        let leaf = self.leaf(l);
        let t = ((p - leaf.lo) / leaf.size).clamp(DVec3::ZERO, DVec3::ONE);
        let v = leaf.corners.map(|n| values[n as usize]);
        let lerp = |a: f64, b: f64, s: f64| a + (b - a) * s;
        let y0 = lerp(lerp(v[0], v[1], t.x), lerp(v[3], v[2], t.x), t.y);
        let y1 = lerp(lerp(v[4], v[5], t.x), lerp(v[7], v[6], t.x), t.y);
        Some(lerp(y0, y1, t.z))
    }

    /// The leaves as hexahedra (nodes as points, hanging ones included, so this is a
    /// picture for ParaView, not a conformal mesh), with a cell field `level`.
    pub fn to_mesh(&self) -> Mesh {
        let mut mesh = Mesh::new(3);
        mesh.points = self.nodes.clone();
        let m = mesh.marker_index("auxiliary", 3);
        for corners in &self.leaf_corners {
            mesh.push_cell(CellKind::Hexahedron, corners, m);
        }
        mesh.cell_fields.push(Field {
            name: "level".into(),
            components: 1,
            data: self
                .leaves
                .iter()
                .map(|&ci| self.cells[ci as usize].level as f64)
                .collect(),
        });
        mesh
    }
}

fn mid(a: [u32; 3], b: [u32; 3]) -> [u32; 3] {
    [(a[0] + b[0]) / 2, (a[1] + b[1]) / 2, (a[2] + b[2]) / 2]
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random_targets(seed: u64, n: usize) -> Vec<(DVec3, f64)> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|_| {
                let p = DVec3::new(rng.gen(), rng.gen(), rng.gen()) * 2.0 - DVec3::ONE;
                let s = 10f64.powf(rng.gen_range(-2.3..-0.3));
                (p, s)
            })
            .collect()
    }

    /// Leaf by lattice position, for the independent adjacency check below.
    fn lattice_boxes(t: &Octree) -> Vec<([u32; 3], u32, u8)> {
        (0..t.leaf_count())
            .map(|l| {
                let (lo, w) = t.leaf_lattice(l);
                (lo, w, t.leaf(l).level)
            })
            .collect()
    }

    #[test]
    fn balance_sizes_tiling_and_nodes_on_random_targets() {
        for seed in 0..4u64 {
            let targets = random_targets(seed, 300);
            let t = Octree::build(DVec3::splat(-1.0), DVec3::ONE, &targets, 1_000_000).unwrap();
            // Tiling: volumes sum to the root's (exact in lattice units).
            let vol: u128 = lattice_boxes(&t).iter().map(|b| (b.1 as u128).pow(3)).sum();
            assert_eq!(vol, (LATTICE as u128).pow(3));
            // Targets meet their sizes.
            for &(p, s) in &targets {
                let l = t.locate(p).unwrap();
                let leaf = t.leaf(l);
                assert!(
                    leaf.size <= s,
                    "target {p} size {s}: leaf edge {}",
                    leaf.size
                );
                assert!((p - leaf.lo).cmpge(DVec3::ZERO).all());
                assert!((p - leaf.lo - DVec3::splat(leaf.size))
                    .cmplt(DVec3::ZERO)
                    .all());
            }
            // Balance, by brute force over pairs of leaves whose closed boxes touch
            // (face, edge or corner), bucketed by a coarse lattice grid.
            let boxes = lattice_boxes(&t);
            let g = 16u32;
            let cw = LATTICE / g;
            let mut grid: HashMap<[u32; 3], Vec<usize>> = HashMap::new();
            for (i, b) in boxes.iter().enumerate() {
                let lo = b.0.map(|v| v.saturating_sub(1) / cw);
                let hi = [0, 1, 2].map(|a| ((b.0[a] + b.1) / cw).min(g - 1));
                for x in lo[0]..=hi[0] {
                    for y in lo[1]..=hi[1] {
                        for z in lo[2]..=hi[2] {
                            grid.entry([x, y, z]).or_default().push(i);
                        }
                    }
                }
            }
            let mut touching = 0usize;
            for cell in grid.values() {
                for &i in cell {
                    for &j in cell {
                        if i >= j {
                            continue;
                        }
                        let (a, b) = (boxes[i], boxes[j]);
                        let touch =
                            (0..3).all(|k| a.0[k] <= b.0[k] + b.1 && b.0[k] <= a.0[k] + a.1);
                        if touch {
                            touching += 1;
                            assert!(
                                a.2.abs_diff(b.2) <= 1,
                                "leaves {i} (level {}) and {j} (level {}) touch",
                                a.2,
                                b.2
                            );
                        }
                    }
                }
            }
            assert!(touching > t.leaf_count());
            // Node uniqueness and corner consistency.
            let mut seen = std::collections::HashSet::new();
            for (n, p) in t.nodes().iter().enumerate() {
                assert!(seen.insert((p.x.to_bits(), p.y.to_bits(), p.z.to_bits())));
                assert_eq!(t.lattice_point(t.node_lattice(n)), *p);
            }
            for l in 0..t.leaf_count() {
                let leaf = t.leaf(l);
                for (k, o) in CORNER_OFFSETS.iter().enumerate() {
                    let want =
                        leaf.lo + DVec3::new(o[0] as f64, o[1] as f64, o[2] as f64) * leaf.size;
                    let got = t.nodes()[leaf.corners[k] as usize];
                    assert!((want - got).length() <= 1e-12, "leaf {l} corner {k}");
                }
                // Centres locate to their own leaf.
                assert_eq!(t.locate(leaf.lo + DVec3::splat(0.5 * leaf.size)), Some(l));
            }
            // Every node is a corner of some leaf, and hanging nodes are really on faces.
            let mut used = vec![false; t.node_count()];
            for l in 0..t.leaf_count() {
                for &c in &t.leaf(l).corners {
                    used[c as usize] = true;
                }
            }
            assert!(used.iter().all(|&u| u));
        }
    }

    #[test]
    fn face_tables_agree_with_corners() {
        for (f, q) in HEX_FACES.iter().enumerate() {
            for k in 0..4 {
                let (a, b) = (q[k], q[(k + 1) % 4]);
                let e = HEX_EDGES[FACE_EDGES[f][k]];
                assert!(e == [a, b] || e == [b, a], "face {f} edge {k}");
            }
            let ax = FACE_AXIS[f];
            assert!(q
                .iter()
                .all(|&c| CORNER_OFFSETS[c][ax] == CORNER_OFFSETS[q[0]][ax]));
        }
    }

    #[test]
    fn hanging_nodes_match_brute_force() {
        let targets = random_targets(7, 100);
        let t = Octree::build(DVec3::splat(-1.0), DVec3::ONE, &targets, 1_000_000).unwrap();
        let key_set: std::collections::HashSet<u64> =
            (0..t.node_count()).map(|n| t.node_key(n)).collect();
        for l in 0..t.leaf_count() {
            let keys = t.leaf_corner_keys(l);
            let (mask, ids) = t.leaf_hanging(l);
            let mut k = 0;
            for (e, [a, b]) in HEX_EDGES.iter().enumerate() {
                let m = pack(mid(keys[*a], keys[*b]));
                assert_eq!(mask >> e & 1 == 1, key_set.contains(&m));
                if mask >> e & 1 == 1 {
                    assert_eq!(t.node_key(ids[k] as usize), m);
                    k += 1;
                }
            }
            for (f, q) in HEX_FACES.iter().enumerate() {
                let m = pack(mid(keys[q[0]], keys[q[2]]));
                assert_eq!(mask >> (12 + f) & 1 == 1, key_set.contains(&m));
                if mask >> (12 + f) & 1 == 1 {
                    k += 1;
                }
            }
            assert_eq!(k, ids.len());
        }
    }

    #[test]
    fn trilinear_is_exact_for_linear_functions_and_none_outside() {
        let targets = random_targets(3, 200);
        let t = Octree::build(
            DVec3::new(-1.0, -1.0, -1.0),
            DVec3::ONE,
            &targets,
            1_000_000,
        )
        .unwrap();
        let f = |p: DVec3| 0.3 + 1.7 * p.x - 2.1 * p.y + 0.9 * p.z;
        let vals: Vec<f64> = t.nodes().iter().map(|&p| f(p)).collect();
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for _ in 0..2000 {
            let p = DVec3::new(rng.gen(), rng.gen(), rng.gen()) * 2.0 - DVec3::ONE;
            let v = t.trilinear(&vals, p).unwrap();
            assert!((v - f(p)).abs() < 1e-12, "{p}: {v} vs {}", f(p));
        }
        let hi = t.root_lo() + DVec3::splat(t.root_size());
        assert!(
            t.locate(hi).is_some(),
            "upper corner belongs to the last leaf"
        );
        assert!(t.trilinear(&vals, hi + DVec3::X * 1e-9).is_none());
        assert!(t.trilinear(&vals, DVec3::splat(f64::NAN)).is_none());
    }

    #[test]
    fn limits_errors_and_determinism() {
        let targets = random_targets(5, 500);
        let t = Octree::build(DVec3::splat(-1.0), DVec3::ONE, &targets, 1_000_000).unwrap();
        let n = t.leaf_count();
        let err = Octree::build(DVec3::splat(-1.0), DVec3::ONE, &targets, n / 2).unwrap_err();
        assert!(err.contains(&format!("more than {}", n / 2)), "{err}");
        let again = Octree::build(DVec3::splat(-1.0), DVec3::ONE, &targets, n).unwrap();
        assert_eq!(again, t);
        let mut rev = targets.clone();
        rev.reverse();
        let r = Octree::build(DVec3::splat(-1.0), DVec3::ONE, &rev, n).unwrap();
        assert_eq!(
            r.nodes(),
            t.nodes(),
            "numbering independent of target order"
        );
        let bad = [(DVec3::ZERO, 0.0)];
        assert!(Octree::build(DVec3::splat(-1.0), DVec3::ONE, &bad, 10).is_err());
        assert!(Octree::build(DVec3::ONE, DVec3::ONE, &[], 10).is_err());
        // Serde round trip through postcard (the prepare cache).
        let bytes = postcard::to_stdvec(&t).unwrap();
        let back: Octree = postcard::from_bytes(&bytes).unwrap();
        assert_eq!(back, t);
        let mesh = t.to_mesh();
        assert_eq!(mesh.cells.len(), t.leaf_count());
        let vol: f64 = (0..mesh.cells.len()).map(|i| mesh.cell_measure(i)).sum();
        assert!((vol - t.root_size().powi(3)).abs() < 1e-9 * vol);
    }
}
