//! The auxiliary Cartesian mesh of one component (thesis §2.1.1.1–2.1.2): a quadtree built
//! from the component's boundaries only, independent of its CFD mesh, refined to the pierce
//! spacing at the walls and along the filtered medial axis, 2:1 balanced. Its nodes carry the
//! wall distance that decides priorities between components.

pub mod medial;
pub mod medial3;
pub mod octree;
pub mod piercing;
pub mod piercing3;
pub mod quadtree;

use glam::DVec2;

use crate::kernels::Delaunay2;
use crate::{Error, Result};
use piercing::{loop_spacing, pierce_loop, PierceGrid, PiercePoint, Spacing};
use quadtree::{QuadTree, Square};

/// Options of the auxiliary grid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridOptions {
    /// Pierce spacing at each wall, from that wall's edge lengths (rounded down to the
    /// quadtree's power-of-two cell sizes).
    pub wall_spacing: Spacing,
    /// Cell size at the outer boundary (far field or fringe), from its edge lengths: resolves
    /// the domain test and the fringe of region D, and is the only refinement of a component
    /// without walls.
    pub outer_spacing: Spacing,
    /// Refine along the medial axis (thesis §2.1.2).
    pub medial: bool,
    /// α filter of the Voronoi edges: kept when both angles lie in
    /// [threshold·π, (1 − threshold)·π]. The thesis uses 0.05.
    pub alpha_threshold: f64,
    /// Refuse to build a tree expected to exceed this many leaves (a spacing far too small
    /// for the domain would otherwise exhaust memory).
    pub max_leaves: usize,
}

impl Default for GridOptions {
    fn default() -> Self {
        GridOptions {
            wall_spacing: Spacing::Median,
            outer_spacing: Spacing::Median,
            medial: true,
            alpha_threshold: 0.05,
            max_leaves: 4_000_000,
        }
    }
}

/// A component's auxiliary grid: the quadtree and, per node, whether it lies inside the
/// component's outer boundary. Nodes outside are inactive (the thesis drops them); their
/// distance is still computed, which costs little and keeps the bilinear interpolation of
/// leaves straddling the outer boundary defined.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct AuxGrid {
    pub tree: QuadTree,
    /// Per node: inside the outer boundary (walls' interiors included).
    pub inside: Vec<bool>,
    /// Per wall: its pierce spacing (a quadtree cell size).
    pub wall_spacing: Vec<f64>,
    /// Cell size used at the outer boundary.
    pub outer_spacing: f64,
    /// The kept medial-axis (Voronoi) segments, clipped to the root.
    pub medial: Vec<[DVec2; 2]>,
}

/// The pierce points of `walls` and the auxiliary grid of a component whose outer boundary
/// loops are `outer`. `delaunay` is only used when `opts.medial` is set.
pub fn build(
    outer: &[Vec<DVec2>],
    walls: &[Vec<DVec2>],
    opts: &GridOptions,
    delaunay: Option<&dyn Delaunay2>,
) -> Result<(AuxGrid, Vec<PiercePoint>)> {
    let mut lo = DVec2::splat(f64::INFINITY);
    let mut hi = DVec2::splat(f64::NEG_INFINITY);
    for p in outer.iter().chain(walls).flatten() {
        lo = lo.min(*p);
        hi = hi.max(*p);
    }
    let ext = (hi - lo).max_element();
    if !(ext.is_finite() && ext > 0.0) {
        return Err(Error::InvalidMesh("empty or degenerate boundary".into()));
    }
    // A small margin keeps the outer boundary off the root's edges.
    let size = ext * 1.02;
    let root = Square {
        lo: 0.5 * (lo + hi) - DVec2::splat(0.5 * size),
        size,
    };
    let mut tree = QuadTree::new(root);
    let spacing_of = |l: &Vec<DVec2>, rule: Spacing| -> Result<(u8, f64)> {
        let h = loop_spacing(l, rule).ok_or_else(|| {
            Error::InvalidMesh("a boundary loop has no edge of positive length".into())
        })?;
        let level = tree.level_for(h);
        Ok((level, tree.size_at(level)))
    };
    let mut estimate = 0.0;
    let mut plan = Vec::new();
    for (l, rule, is_wall) in outer
        .iter()
        .map(|l| (l, opts.outer_spacing, false))
        .chain(walls.iter().map(|l| (l, opts.wall_spacing, true)))
    {
        let (level, h) = spacing_of(l, rule)?;
        let n = l.len();
        let perimeter: f64 = (0..n).map(|k| (l[(k + 1) % n] - l[k]).length()).sum();
        // Each pierced cell and its balanced neighbourhood: a few dozen leaves per h of wall
        // (the medial axis adds about as much again).
        estimate += 24.0 * perimeter / h;
        plan.push((l, level, h, is_wall));
    }
    if estimate > opts.max_leaves as f64 {
        return Err(Error::Unsupported(format!(
            "the auxiliary quadtree would have about {estimate:.0} leaves (limit {}): the \
             spacing is too small for the size of the domain",
            opts.max_leaves
        )));
    }
    let mut pierce = Vec::new();
    let mut wall_spacing = Vec::new();
    let mut outer_spacing = f64::INFINITY;
    let mut scratch = Vec::new();
    let mut wall_levels = Vec::new();
    for (l, level, h, is_wall) in plan {
        let grid = PierceGrid { origin: root.lo, h };
        scratch.clear();
        let id = if is_wall { wall_spacing.len() } else { 0 };
        pierce_loop(l, id, &grid, &mut scratch);
        for p in &scratch {
            tree.refine_point(p.point, level);
        }
        // A loop smaller than the spacing may miss every line: refine at its vertices too.
        for p in l {
            tree.refine_point(*p, level);
        }
        if is_wall {
            wall_spacing.push(h);
            wall_levels.push(level);
            pierce.extend_from_slice(&scratch);
        } else {
            outer_spacing = outer_spacing.min(h);
        }
    }
    tree.balance();
    let mut medial_segs = Vec::new();
    if opts.medial && pierce.len() >= 3 {
        if let Some(dt) = delaunay {
            medial_segs = medial::medial_segments(&pierce, dt, opts.alpha_threshold, &root)?;
            let level = wall_levels.iter().copied().max().unwrap_or(0);
            for s in &medial_segs {
                tree.refine_segment(s[0], s[1], level);
            }
            tree.balance();
        }
    }
    tree.finalize();
    let outer_set = LoopSet::new(outer);
    let inside = tree
        .nodes()
        .iter()
        .map(|&p| outer_set.contains(p))
        .collect();
    Ok((
        AuxGrid {
            tree,
            inside,
            wall_spacing,
            outer_spacing,
            medial: medial_segs,
        },
        pierce,
    ))
}

/// Point-in-polygon for a set of closed loops by crossing parity (even–odd: a point inside
/// an outer loop and inside a hole of it is outside), with the edges bucketed in horizontal
/// bands so a query costs about one band's edges.
#[derive(Debug, Clone)]
pub struct LoopSet {
    edges: Vec<[DVec2; 2]>,
    y0: f64,
    dy: f64,
    band_start: Vec<u32>,
    band_items: Vec<u32>,
}

impl LoopSet {
    pub fn new(loops: &[Vec<DVec2>]) -> Self {
        let mut edges = Vec::new();
        for l in loops {
            let n = l.len();
            for k in 0..n {
                edges.push([l[k], l[(k + 1) % n]]);
            }
        }
        let (mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY);
        for e in &edges {
            y0 = y0.min(e[0].y);
            y1 = y1.max(e[0].y);
        }
        let nb = (edges.len() / 4).clamp(1, 1 << 16);
        let dy = if y1 > y0 { (y1 - y0) / nb as f64 } else { 1.0 };
        let band = |y: f64| (((y - y0) / dy) as usize).min(nb - 1);
        let mut count = vec![0u32; nb + 1];
        for e in &edges {
            let (a, b) = (band(e[0].y.min(e[1].y)), band(e[0].y.max(e[1].y)));
            for k in a..=b {
                count[k + 1] += 1;
            }
        }
        for k in 1..count.len() {
            count[k] += count[k - 1];
        }
        let mut fill = count.clone();
        let mut items = vec![0u32; count[nb] as usize];
        for (i, e) in edges.iter().enumerate() {
            let (a, b) = (band(e[0].y.min(e[1].y)), band(e[0].y.max(e[1].y)));
            for k in a..=b {
                items[fill[k] as usize] = i as u32;
                fill[k] += 1;
            }
        }
        LoopSet {
            edges,
            y0,
            dy,
            band_start: count,
            band_items: items,
        }
    }

    /// True when `p` is inside (even–odd rule; a point exactly on an edge may go either way).
    pub fn contains(&self, p: DVec2) -> bool {
        if self.edges.is_empty() || !p.is_finite() {
            return false;
        }
        let nb = self.band_start.len() - 1;
        let f = (p.y - self.y0) / self.dy;
        if f < 0.0 || f > nb as f64 {
            return false;
        }
        let k = (f as usize).min(nb - 1);
        let mut inside = false;
        for &i in &self.band_items[self.band_start[k] as usize..self.band_start[k + 1] as usize] {
            let [a, b] = self.edges[i as usize];
            if (a.y > p.y) != (b.y > p.y) {
                let x = a.x + (p.y - a.y) / (b.y - a.y) * (b.x - a.x);
                if p.x < x {
                    inside = !inside;
                }
            }
        }
        inside
    }
}
