//! Blanking by the hole-cutting region D (thesis §2.1.3, end) and the clean-up that makes
//! the two blanked meshes fit for gap filling.
//!
//! Blanking (thesis): a background cell with any vertex in D is removed; an overset cell
//! with any vertex outside D is removed (D is closed: a vertex on its boundary is in D).
//!
//! Clean-up, repeated until nothing changes (each removal is recorded with its reason):
//! 1. **Forbidden regions** (once): a background cell meeting an overset body (inside or
//!    touching one of the overset's wall loops), and an overset cell meeting a background
//!    body or reaching outside the background's far field, are removed ([`Reason::InsideBody`],
//!    [`Reason::OutsideDomain`]).
//! 2. **Overlap and narrow gap**: for every pair of kept cells (a background, b overset) whose
//!    gap g (0 when they overlap or touch) is below `gap_factor · max(h_a, h_b)` (h: mean
//!    edge length), one of the two is removed, closest pairs first. The rule: a cell on a wall
//!    or the far field of its own mesh is protected against an unprotected one; otherwise the
//!    COARSER cell (larger h) goes, background on a tie. Removing the coarser cell widens the
//!    gap by about the coarse size, so the fill can grade from the fine side to the coarse
//!    side; removing the fine side (e.g. boundary-layer cells) would widen the gap by a
//!    fine-cell size only and destroy the near-wall resolution. Closeness is judged with
//!    filtered orientation predicates; an undecidable sign counts as touching (conservative:
//!    it can only remove a cell more, never leave an overlap).
//! 3. **Topology** per mesh, on unprotected cells: a cell with no kept neighbour of its own
//!    mesh ([`Reason::Isolated`]); at a vertex where the kept cells form several fans (a cell
//!    hanging by a vertex), the cells of every fan but the largest (or the protected one)
//!    ([`Reason::Pinch`]); sliver channels and teeth: a cell with three or more front edges, a
//!    quad with two opposite front edges (one cell wide strip), a triangle with two front
//!    edges meeting at less than `tip_angle_deg` ([`Reason::Strip`]). A front edge is a
//!    boundary edge of the kept cells that is not on a wall or the far field.

pub mod blank3;

use std::collections::HashMap;

use glam::DVec2;

/// Hash maps on integer keys in the hot loops: foldhash with a fixed seed (SipHash was 21 %
/// of a merge's instructions). Nothing iterates these maps in an order that reaches the
/// output, and the fixed seed keeps even that order the same from run to run.
pub(crate) type FastMap<K, V> = HashMap<K, V, foldhash::fast::FixedState>;

use crate::interface::HoleRegion;
use crate::mesh::validate::BoundaryLoop;
use crate::mesh::{validate, Mesh};

/// Clean-up parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CleanupOptions {
    /// Two cells of different meshes closer than `gap_factor · max(h_a, h_b)` conflict.
    pub gap_factor: f64,
    /// Teeth sharper than this (degrees) are removed.
    pub tip_angle_deg: f64,
    /// Upper bound on clean-up passes (each pass removes at least one cell or stops).
    pub max_passes: usize,
}

impl Default for CleanupOptions {
    fn default() -> Self {
        CleanupOptions {
            gap_factor: 0.75,
            tip_angle_deg: 40.0,
            max_passes: 100,
        }
    }
}

/// Why the clean-up removed a cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize)]
pub enum Reason {
    /// Meets a body (wall loop interior) of the other mesh.
    InsideBody,
    /// Overset cell reaching outside the background's far field.
    OutsideDomain,
    /// Overlaps or touches a kept cell of the other mesh.
    Overlap,
    /// Closer to a kept cell of the other mesh than the gap factor allows.
    NarrowGap,
    /// No kept neighbour in its own mesh.
    Isolated,
    /// Attached to the rest of its mesh only through a vertex.
    Pinch,
    /// Part of a one-cell-wide channel or a sharp tooth of the front.
    Strip,
}

/// One clean-up removal.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct Removal {
    pub cell: usize,
    pub reason: Reason,
}

/// What blanking and clean-up did to one component.
#[derive(Debug, Clone, PartialEq)]
pub struct ComponentCut {
    /// Cells in the input.
    pub cells_in: usize,
    /// Cells removed by the D rule.
    pub blanked: usize,
    /// Cells removed by the clean-up, in order.
    pub removed: Vec<Removal>,
    /// Per input cell: kept in the output.
    pub keep: Vec<bool>,
}

impl ComponentCut {
    pub fn kept(&self) -> usize {
        self.keep.iter().filter(|&&k| k).count()
    }

    /// Clean-up removals by reason.
    pub fn removed_by(&self, reason: Reason) -> usize {
        self.removed.iter().filter(|r| r.reason == reason).count()
    }
}

/// Result of [`blank`]: component 0 is the background, 1 the overset.
#[derive(Debug, Clone, PartialEq)]
pub struct Blanked {
    pub background: ComponentCut,
    pub overset: ComponentCut,
    /// Clean-up passes run.
    pub passes: usize,
}

/// Role of an input boundary edge. Walls (inner loops of either mesh) and the background's
/// far field (its outer loops) stay boundary in the merged mesh; the overset's fringe (its
/// outer loops) does not.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum EdgeRole {
    FarField,
    Wall,
    Fringe,
}

impl EdgeRole {
    pub fn stays(self) -> bool {
        self != EdgeRole::Fringe
    }
}

pub(crate) type EdgeKey = (u32, u32);

pub(crate) fn key(a: u32, b: u32) -> EdgeKey {
    if a < b {
        (a, b)
    } else {
        (b, a)
    }
}

/// Connectivity and boundary roles of one component.
#[derive(Debug)]
pub(crate) struct Topo {
    pub pts: Vec<DVec2>,
    /// Role of every input boundary edge.
    pub roles: FastMap<EdgeKey, EdgeRole>,
    /// Per cell edge (edge k of cell i, from vertex k to k + 1, at index `off[i] + k`):
    /// the other cell on that edge, `u32::MAX` for none. The clean-up's sweeps read these
    /// instead of hashing every edge again.
    pub nbr: Vec<u32>,
    /// Per cell edge: the edge is on a wall or far field ([`EdgeRole::stays`]).
    pub stays: Vec<bool>,
    /// Start of each cell's entries in `nbr` and `stays` (the mesh's cell offsets).
    pub off: Vec<usize>,
    /// Boundary loops: (points in order, role).
    pub loops: Vec<(Vec<u32>, EdgeRole)>,
    /// Mean edge length per cell.
    pub h: Vec<f64>,
    /// Cell has an edge on a wall or far field of its own mesh.
    pub protected: Vec<bool>,
    /// Bounding box (lo, hi) per cell.
    pub bbox: Vec<(DVec2, DVec2)>,
    /// The cells around each vertex in cell order, as compressed rows: vertex v's are
    /// `star_cells[star_start[v]..star_start[v + 1]]` (a cell once per time it lists v).
    pub star_start: Vec<u32>,
    pub star_cells: Vec<u32>,
    /// Per vertex: all its cells form at most one fan (edge-connected around it), so the
    /// pinch pass has nothing to do there while they are all kept.
    pub one_fan: Vec<bool>,
}

impl Topo {
    pub fn new(mesh: &Mesh, background: bool) -> Self {
        Topo::with_loops(mesh, background, &validate(mesh).loops)
    }

    /// [`Topo::new`] with the boundary loops of `mesh` already known (from its
    /// [`validate`] report), so the mesh is not validated again.
    pub fn with_loops(mesh: &Mesh, background: bool, boundary_loops: &[BoundaryLoop]) -> Self {
        let pts = mesh.points_2d();
        let off = mesh.cells.offsets().to_vec();
        let total = off.last().copied().unwrap_or(0);
        // Edge → the first and last cell using it (`cells`, `u32::MAX` for none), the cell
        // edges (index `off[i] + k`) of those two uses, and the number of uses.
        let mut edge_cells: FastMap<EdgeKey, EdgeUse> = FastMap::default();
        edge_cells.reserve(total / 2 + 16);
        let mut h = Vec::with_capacity(mesh.cells.len());
        for (i, (_, nodes)) in mesh.cells.iter().enumerate() {
            let n = nodes.len();
            let mut len = 0.0;
            for k in 0..n {
                let (a, b) = (nodes[k], nodes[(k + 1) % n]);
                len += (pts[a as usize] - pts[b as usize]).length();
                let e = edge_cells.entry(key(a, b)).or_insert(EdgeUse {
                    cells: [u32::MAX; 2],
                    slots: [u32::MAX; 2],
                    uses: 0,
                });
                let u = usize::from(e.cells[0] != u32::MAX);
                e.cells[u] = i as u32;
                e.slots[u] = (off[i] + k) as u32;
                e.uses += 1;
            }
            h.push(len / n.max(1) as f64);
        }
        let mut roles = FastMap::default();
        let mut loops = Vec::new();
        for l in boundary_loops {
            let role = match (l.outer, background) {
                (false, _) => EdgeRole::Wall,
                (true, true) => EdgeRole::FarField,
                (true, false) => EdgeRole::Fringe,
            };
            let p: Vec<u32> = l.points.iter().map(|&p| p as u32).collect();
            for k in 0..p.len() {
                roles.insert(key(p[k], p[(k + 1) % p.len()]), role);
            }
            loops.push((p, role));
        }
        // Boundary edges the loops missed (an invalid input) stay boundary: the safe side.
        for (e, c) in &edge_cells {
            if c.cells[1] == u32::MAX {
                roles.entry(*e).or_insert(EdgeRole::Wall);
            }
        }
        // Per cell edge: the cell across it and whether it stays boundary. With at most two
        // uses per edge, both come from the edge's own entry (each cell edge is set once, so
        // the maps' order does not matter); an edge of three or more cells takes the general
        // rule ([`other_cell`] of the first and last user) for every cell edge.
        let mut nbr = vec![u32::MAX; total];
        let mut stays = vec![false; total];
        let manifold = edge_cells.values().all(|u| u.uses <= 2);
        if manifold {
            for u in edge_cells.values() {
                let [c0, c1] = u.cells;
                if u.uses == 2 && c0 != c1 {
                    nbr[u.slots[0] as usize] = c1;
                    nbr[u.slots[1] as usize] = c0;
                }
            }
            for (e, r) in &roles {
                if let Some(u) = edge_cells.get(e).filter(|_| r.stays()) {
                    for s in u.slots.into_iter().filter(|&s| s != u32::MAX) {
                        stays[s as usize] = true;
                    }
                }
            }
        } else {
            for (i, (_, nodes)) in mesh.cells.iter().enumerate() {
                let n = nodes.len();
                for k in 0..n {
                    let e = key(nodes[k], nodes[(k + 1) % n]);
                    stays[off[i] + k] = roles.get(&e).is_some_and(|r| r.stays());
                    nbr[off[i] + k] = edge_cells
                        .get(&e)
                        .map_or(u32::MAX, |c| other_cell(&c.cells, i));
                }
            }
        }
        let protected: Vec<bool> = (0..mesh.cells.len())
            .map(|i| stays[off[i]..off[i + 1]].iter().any(|&s| s))
            .collect();
        let nv = pts.len();
        let mut star_start = vec![0u32; nv + 1];
        for &v in mesh.cells.flat_nodes() {
            star_start[v as usize + 1] += 1;
        }
        for v in 0..nv {
            star_start[v + 1] += star_start[v];
        }
        let mut fill = star_start.clone();
        let mut star_cells = vec![0u32; star_start[nv] as usize];
        for (i, (_, nodes)) in mesh.cells.iter().enumerate() {
            for &v in nodes {
                star_cells[fill[v as usize] as usize] = i as u32;
                fill[v as usize] += 1;
            }
        }
        let mut corners = Vec::new();
        let bbox = (0..mesh.cells.len())
            .map(|i| {
                corners.clear();
                corners.extend(mesh.cells.nodes(i).iter().map(|&n| pts[n as usize]));
                bbox(&corners)
            })
            .collect();
        let mut t = Topo {
            pts,
            roles,
            nbr,
            stays,
            off,
            loops,
            h,
            protected,
            bbox,
            star_start,
            star_cells,
            one_fan: Vec::new(),
        };
        let mut fans = Fans::default();
        let mut cells = Vec::new();
        t.one_fan = (0..nv as u32)
            .map(|v| {
                cells.clear();
                cells.extend(t.star(v).iter().map(|&i| i as usize));
                cells.len() < 2
                    || fans.walk_covers(mesh, &t, v, &cells)
                    || fans.count(mesh, &t, v, &cells) < 2
            })
            .collect();
        t
    }

    /// The cells around vertex v (see [`Topo::star_cells`]).
    #[inline]
    pub fn star(&self, v: u32) -> &[u32] {
        let v = v as usize;
        &self.star_cells[self.star_start[v] as usize..self.star_start[v + 1] as usize]
    }

    /// The other cell across edge k of `cell` (see [`Topo::nbr`]).
    #[inline]
    pub fn across_edge(&self, cell: usize, k: usize) -> Option<usize> {
        let o = self.nbr[self.off[cell] + k];
        (o != u32::MAX).then_some(o as usize)
    }
}

/// How the cells use one edge (see [`Topo::with_loops`]).
#[derive(Clone, Copy)]
struct EdgeUse {
    cells: [u32; 2],
    slots: [u32; 2],
    uses: u32,
}

/// The cell of an edge's pair that is not `cell`, or `u32::MAX`.
fn other_cell(c: &[u32; 2], cell: usize) -> u32 {
    let o = if c[0] as usize == cell { c[1] } else { c[0] };
    if o as usize == cell {
        u32::MAX
    } else {
        o
    }
}

/// Blanks and cleans with the default [`CleanupOptions`].
pub fn blank(background: &Mesh, overset: &Mesh, d: &HoleRegion) -> Blanked {
    blank_with(background, overset, d, &CleanupOptions::default())
}

/// Blanking by D, then the clean-up of the module doc.
pub fn blank_with(
    background: &Mesh,
    overset: &Mesh,
    d: &HoleRegion,
    opts: &CleanupOptions,
) -> Blanked {
    let tb = Topo::new(background, true);
    let to = Topo::new(overset, false);
    blank_topo(background, overset, &tb, &to, d, opts)
}

pub(crate) fn blank_topo(
    bg: &Mesh,
    ov: &Mesh,
    tb: &Topo,
    to: &Topo,
    d: &HoleRegion,
    opts: &CleanupOptions,
) -> Blanked {
    // D's point test, at most once per vertex (the cells sharing it ask again).
    fn in_d(d: &HoleRegion, pts: &[DVec2], known: &mut [u8], n: u32) -> bool {
        let k = &mut known[n as usize];
        if *k == 0 {
            *k = if d.contains(pts[n as usize]) { 1 } else { 2 };
        }
        *k == 1
    }
    let mut known = vec![0u8; tb.pts.len()];
    // D's point test at most once per vertex (the cells sharing it would ask again).
    let keep_b: Vec<bool> = (0..bg.cells.len())
        .map(|i| {
            !bg.cells
                .nodes(i)
                .iter()
                .any(|&n| in_d(d, &tb.pts, &mut known, n))
        })
        .collect();
    let mut known = vec![0u8; to.pts.len()];
    let keep_o: Vec<bool> = (0..ov.cells.len())
        .map(|i| {
            ov.cells
                .nodes(i)
                .iter()
                .all(|&n| in_d(d, &to.pts, &mut known, n))
        })
        .collect();
    let mut cb = ComponentCut {
        cells_in: bg.cells.len(),
        blanked: keep_b.iter().filter(|&&k| !k).count(),
        removed: Vec::new(),
        keep: keep_b,
    };
    let mut co = ComponentCut {
        cells_in: ov.cells.len(),
        blanked: keep_o.iter().filter(|&&k| !k).count(),
        removed: Vec::new(),
        keep: keep_o,
    };

    forbidden(bg, tb, &mut cb, to, true);
    forbidden(ov, to, &mut co, tb, false);

    let mut passes = 0;
    loop {
        passes += 1;
        let mut changed = conflicts(bg, ov, tb, to, &mut cb, &mut co, opts);
        changed |= topology(bg, tb, &mut cb, opts);
        changed |= topology(ov, to, &mut co, opts);
        if !changed || passes >= opts.max_passes {
            break;
        }
    }
    Blanked {
        background: cb,
        overset: co,
        passes,
    }
}

#[cfg(test)]
fn cell_pts(m: &Mesh, t: &Topo, i: usize) -> Vec<DVec2> {
    let mut p = Vec::new();
    cell_pts_into(m, t, i, &mut p);
    p
}

/// [`cell_pts`] into a reused buffer.
fn cell_pts_into(m: &Mesh, t: &Topo, i: usize, p: &mut Vec<DVec2>) {
    p.clear();
    p.extend(m.cells.nodes(i).iter().map(|&n| t.pts[n as usize]));
}

fn remove(c: &mut ComponentCut, cell: usize, reason: Reason) {
    if c.keep[cell] {
        c.keep[cell] = false;
        c.removed.push(Removal { cell, reason });
    }
}

// ---------------------------------------------------------------------------------------------
// Forbidden regions

/// Removes kept cells of `m` that meet the other mesh's bodies (its wall loops) or, for the
/// overset (`m_is_bg == false`), that leave the background's far-field loops.
fn forbidden(m: &Mesh, t: &Topo, c: &mut ComponentCut, other: &Topo, m_is_bg: bool) {
    let mut polys: Vec<(Vec<DVec2>, Reason)> = Vec::new();
    for (loop_pts, role) in &other.loops {
        let poly: Vec<DVec2> = loop_pts.iter().map(|&p| other.pts[p as usize]).collect();
        match role {
            EdgeRole::Wall => polys.push((poly, Reason::InsideBody)),
            EdgeRole::FarField if !m_is_bg => polys.push((poly, Reason::OutsideDomain)),
            _ => {}
        }
    }
    let far: Vec<SlabIndex> = polys
        .iter()
        .filter(|(_, r)| *r == Reason::OutsideDomain)
        .map(|(p, _)| SlabIndex::new(p))
        .collect();
    let mut p: Vec<DVec2> = Vec::new();
    for (poly, reason) in &polys {
        if poly.len() < 3 {
            continue;
        }
        let (lo, hi) = bbox(poly);
        let grid = EdgeGrid::new(poly);
        let inside = SlabIndex::new(poly);
        for i in 0..m.cells.len() {
            if !c.keep[i] {
                continue;
            }
            let (clo, chi) = t.bbox[i];
            if *reason != Reason::InsideBody {
                cell_pts_into(m, t, i, &mut p);
            }
            let hit = match reason {
                Reason::InsideBody => {
                    // The cell's points only for the cells near the body.
                    boxes_overlap(lo, hi, clo, chi) && {
                        cell_pts_into(m, t, i, &mut p);
                        grid.touches_polygon(&p)
                            || p.iter().any(|&q| inside.contains(q))
                            || point_in_closed_polygon(poly[0], &p)
                    }
                }
                _ => {
                    // Outside the far field: a vertex outside every far-field loop, or an
                    // edge touching one.
                    p.iter().any(|&q| !far.iter().any(|f| f.contains(q)))
                        || (boxes_overlap(lo, hi, clo, chi) && grid.touches_polygon(&p))
                }
            };
            if hit {
                remove(c, i, *reason);
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Overlap and narrow gap

fn conflicts(
    bg: &Mesh,
    ov: &Mesh,
    tb: &Topo,
    to: &Topo,
    cb: &mut ComponentCut,
    co: &mut ComponentCut,
    opts: &CleanupOptions,
) -> bool {
    let kappa = opts.gap_factor.max(0.0);
    // Bucket the kept overset cells by their boxes inflated by κ·h.
    let ov_cells: Vec<usize> = (0..ov.cells.len()).filter(|&i| co.keep[i]).collect();
    if ov_cells.is_empty() {
        return false;
    }
    let mut p: Vec<DVec2> = Vec::new();
    let mut q: Vec<DVec2> = Vec::new();
    let boxes: Vec<(DVec2, DVec2)> = ov_cells
        .iter()
        .map(|&i| {
            let (lo, hi) = to.bbox[i];
            let r = DVec2::splat(kappa * to.h[i]);
            (lo - r, hi + r)
        })
        .collect();
    let mut hs: Vec<f64> = ov_cells.iter().map(|&i| to.h[i]).collect();
    hs.sort_by(f64::total_cmp);
    let bucket = (2.0 * hs[hs.len() / 2]).max(f64::MIN_POSITIVE);
    let mut grid: FastMap<(i64, i64), Vec<u32>> = FastMap::default();
    let cell_of = |p: DVec2| ((p.x / bucket).floor() as i64, (p.y / bucket).floor() as i64);
    let (mut glo, mut ghi) = (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY));
    for (k, (lo, hi)) in boxes.iter().enumerate() {
        glo = glo.min(*lo);
        ghi = ghi.max(*hi);
        let (a, b) = (cell_of(*lo), cell_of(*hi));
        for x in a.0..=b.0 {
            for y in a.1..=b.1 {
                grid.entry((x, y)).or_default().push(k as u32);
            }
        }
    }
    let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
    let mut seen: Vec<u32> = vec![u32::MAX; ov_cells.len()];
    for i in 0..bg.cells.len() {
        if !cb.keep[i] {
            continue;
        }
        let (lo, hi) = tb.bbox[i];
        let r = DVec2::splat(kappa * tb.h[i]);
        let (lo, hi) = (lo - r, hi + r);
        if !boxes_overlap(lo, hi, glo, ghi) {
            continue;
        }
        cell_pts_into(bg, tb, i, &mut p);
        let (a, b) = (cell_of(lo.max(glo)), cell_of(hi.min(ghi)));
        for x in a.0..=b.0 {
            for y in a.1..=b.1 {
                let Some(items) = grid.get(&(x, y)) else {
                    continue;
                };
                for &k in items {
                    let k = k as usize;
                    if seen[k] == i as u32 {
                        continue;
                    }
                    seen[k] = i as u32;
                    let (olo, ohi) = boxes[k];
                    if !boxes_overlap(lo, hi, olo, ohi) {
                        continue;
                    }
                    let j = ov_cells[k];
                    let limit = kappa * tb.h[i].max(to.h[j]);
                    cell_pts_into(ov, to, j, &mut q);
                    let g = polygon_gap(&p, &q, limit);
                    if g < limit || g == 0.0 {
                        pairs.push((g, i, j));
                    }
                }
            }
        }
    }
    pairs.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)).then(x.2.cmp(&y.2)));
    let mut changed = false;
    for (g, i, j) in pairs {
        if !cb.keep[i] || !co.keep[j] {
            continue;
        }
        let reason = if g == 0.0 {
            Reason::Overlap
        } else {
            Reason::NarrowGap
        };
        let (pb, po) = (tb.protected[i], to.protected[j]);
        let remove_bg = if pb != po { po } else { tb.h[i] >= to.h[j] };
        if remove_bg {
            remove(cb, i, reason);
        } else {
            remove(co, j, reason);
        }
        changed = true;
    }
    changed
}

// ---------------------------------------------------------------------------------------------
// Topology

fn topology(m: &Mesh, t: &Topo, c: &mut ComponentCut, opts: &CleanupOptions) -> bool {
    let mut changed = false;
    let tip = opts.tip_angle_deg.to_radians();
    let mut front: Vec<bool> = Vec::new();
    loop {
        let mut round = false;
        // Isolated cells and channels/teeth.
        for i in 0..m.cells.len() {
            if !c.keep[i] || t.protected[i] {
                continue;
            }
            let nodes = m.cells.nodes(i);
            let n = nodes.len();
            let base = t.off[i];
            let mut nb = 0;
            front.clear();
            for k in 0..n {
                let o = t.nbr[base + k];
                let kept_nb = o != u32::MAX && c.keep[o as usize];
                nb += kept_nb as usize;
                front.push(!kept_nb && !t.stays[base + k]);
            }
            let nf = front.iter().filter(|&&f| f).count();
            let reason = if nb == 0 {
                Some(Reason::Isolated)
            } else if nf >= 3 || (n == 4 && ((front[0] && front[2]) || (front[1] && front[3]))) {
                Some(Reason::Strip)
            } else if n == 3 && nf == 2 {
                // The tip is the vertex shared by the two front edges.
                let k = (0..3)
                    .find(|&k| front[k] && front[(k + 2) % 3])
                    .unwrap_or(0);
                let p = |j: usize| t.pts[nodes[j % 3] as usize];
                let (a, b, cc) = (p(k + 2), p(k), p(k + 1));
                let (u, v) = (a - b, cc - b);
                let ang = u.perp_dot(v).abs().atan2(u.dot(v));
                (ang < tip).then_some(Reason::Strip)
            } else {
                None
            };
            if let Some(r) = reason {
                remove(c, i, r);
                round = true;
            }
        }
        round |= pinches(m, t, c);
        changed |= round;
        if !round {
            break;
        }
    }
    changed
}

/// Removes the cells of every fan but one at each vertex where the kept cells form several
/// fans (edge-connected groups around the vertex).
fn pinches(m: &Mesh, t: &Topo, c: &mut ComponentCut) -> bool {
    let mut changed = false;
    let mut cells: Vec<usize> = Vec::new();
    let mut fans = Fans::default();
    for v in 0..t.pts.len() as u32 {
        // The kept cells around v, in cell order.
        let row = t.star(v);
        if row.len() < 2 {
            continue;
        }
        cells.clear();
        cells.extend(row.iter().map(|&i| i as usize).filter(|&i| c.keep[i]));
        if cells.len() < 2 {
            continue;
        }
        // Every cell at v kept: the fans are the whole star's, counted in `Topo::new`.
        if cells.len() == row.len() && t.one_fan[v as usize] {
            continue;
        }
        if fans.count(m, t, v, &cells) < 2 {
            continue;
        }
        let (roots, fans) = (&fans.roots, &fans.fans);
        // Keep the fan with protected cells, else the largest (lowest root on a tie).
        let score = |r: usize| {
            let members = (0..cells.len()).filter(|&a| roots[a] == r);
            let prot = members.clone().any(|a| t.protected[cells[a]]);
            (prot, members.count())
        };
        let best = fans
            .iter()
            .copied()
            .max_by(|&x, &y| score(x).cmp(&score(y)).then(y.cmp(&x)))
            .unwrap_or(fans[0]);
        for a in 0..cells.len() {
            if roots[a] != best && !t.protected[cells[a]] {
                remove(c, cells[a], Reason::Pinch);
                changed = true;
            }
        }
    }
    changed
}

/// Scratch space for grouping the cells at a vertex into fans.
#[derive(Default)]
struct Fans {
    parent: Vec<usize>,
    /// Per cell of the last [`Fans::count`]: its fan's root.
    roots: Vec<usize>,
    /// The distinct roots, ascending.
    fans: Vec<usize>,
    /// Per mesh cell: `epoch` when it is in the current `cells`, and then `pos` is its first
    /// index there (what `cells.iter().position` would return, without the search).
    stamp: Vec<u32>,
    pos: Vec<u32>,
    /// Per mesh cell: `epoch` when [`Fans::walk_covers`] reached it.
    seen: Vec<u32>,
    epoch: u32,
}

impl Fans {
    /// Starts a new `cells` set: marks its cells (`stamp`, `pos`).
    fn mark(&mut self, ncells: usize, cells: &[usize]) -> u32 {
        if self.stamp.len() < ncells || self.epoch == u32::MAX {
            self.stamp.clear();
            self.stamp.resize(ncells, 0);
            self.seen.clear();
            self.seen.resize(ncells, 0);
            self.pos.resize(ncells, 0);
            self.epoch = 0;
        }
        self.epoch += 1;
        for (a, &ca) in cells.iter().enumerate().rev() {
            self.stamp[ca] = self.epoch;
            self.pos[ca] = a as u32;
        }
        self.epoch
    }

    /// A quick sufficient test for one fan: walking from the first cell across its edges at
    /// v, forward then backward, reaches every cell of `cells` (distinct cells, all at v).
    /// Each step is a link [`Fans::count`] would also join, so `true` means one fan; on
    /// `false` the caller counts.
    fn walk_covers(&mut self, m: &Mesh, t: &Topo, v: u32, cells: &[usize]) -> bool {
        let epoch = self.mark(m.cells.len(), cells);
        let start = cells[0];
        self.seen[start] = epoch;
        let mut reached = 1;
        for forward in [true, false] {
            let mut cur = start;
            loop {
                let nodes = m.cells.nodes(cur);
                let n = nodes.len();
                let Some(k) = nodes.iter().position(|&x| x == v) else {
                    break;
                };
                let e = if forward { k } else { (k + n - 1) % n };
                let Some(o) = t.across_edge(cur, e) else {
                    break;
                };
                if self.stamp[o] != epoch || self.seen[o] == epoch {
                    break;
                }
                self.seen[o] = epoch;
                reached += 1;
                cur = o;
            }
        }
        reached == cells.len()
    }

    /// Union-find over `cells` (all at vertex v) through their edges containing v; returns
    /// the number of fans, and when there are several, fills `roots` and `fans`.
    fn count(&mut self, m: &Mesh, t: &Topo, v: u32, cells: &[usize]) -> usize {
        fn find(p: &mut [usize], x: usize) -> usize {
            let mut r = x;
            while p[r] != r {
                r = p[r];
            }
            let mut y = x;
            while p[y] != r {
                let n = p[y];
                p[y] = r;
                y = n;
            }
            r
        }
        let epoch = self.mark(m.cells.len(), cells);
        let parent = &mut self.parent;
        parent.clear();
        parent.extend(0..cells.len());
        for (a, &ca) in cells.iter().enumerate() {
            let nodes = m.cells.nodes(ca);
            let n = nodes.len();
            let k = nodes.iter().position(|&x| x == v).unwrap_or(0);
            for e in [k, (k + n - 1) % n] {
                if let Some(o) = t.across_edge(ca, e) {
                    if self.stamp[o] == epoch {
                        let b = self.pos[o] as usize;
                        let (ra, rb) = (find(parent, a), find(parent, b));
                        parent[ra] = rb;
                    }
                }
            }
        }
        // The roots are the cells that are their own parent.
        let count = (0..cells.len()).filter(|&a| parent[a] == a).count();
        if count >= 2 {
            self.roots.clear();
            for a in 0..cells.len() {
                let r = find(parent, a);
                self.roots.push(r);
            }
            self.fans.clear();
            self.fans.extend_from_slice(&self.roots);
            self.fans.sort_unstable();
            self.fans.dedup();
        }
        count
    }
}

// ---------------------------------------------------------------------------------------------
// Geometry

/// Orientation of (a, b, c) with Shewchuk's static error bound: `Some(sign)` when the sign
/// is certain (0 only for an exact zero with exact differences), `None` when the f64
/// determinant cannot decide.
pub(crate) fn orient(a: DVec2, b: DVec2, c: DVec2) -> Option<f64> {
    let l = (a.x - c.x) * (b.y - c.y);
    let r = (a.y - c.y) * (b.x - c.x);
    let det = l - r;
    let bound = (3.0 + 16.0 * f64::EPSILON) * f64::EPSILON * (l.abs() + r.abs());
    if det > bound {
        Some(1.0)
    } else if det < -bound {
        Some(-1.0)
    } else if l == 0.0 && r == 0.0 {
        Some(0.0)
    } else {
        None
    }
}

/// True when closed segments ab and cd share a point, or the predicates cannot tell.
pub(crate) fn segments_touch(a: DVec2, b: DVec2, c: DVec2, d: DVec2) -> bool {
    let (o1, o2, o3, o4) = (
        orient(a, b, c),
        orient(a, b, d),
        orient(c, d, a),
        orient(c, d, b),
    );
    let (Some(o1), Some(o2), Some(o3), Some(o4)) = (o1, o2, o3, o4) else {
        // Nearly collinear: touching if the boxes meet.
        return boxes_overlap(a.min(b), a.max(b), c.min(d), c.max(d));
    };
    if o1 * o2 > 0.0 || o3 * o4 > 0.0 {
        return false;
    }
    if o1 == 0.0 && o2 == 0.0 {
        return boxes_overlap(a.min(b), a.max(b), c.min(d), c.max(d));
    }
    true
}

/// True when `p` lies on the closed segment ab, or the predicate cannot tell.
pub(crate) fn point_on_segment(p: DVec2, a: DVec2, b: DVec2) -> bool {
    match orient(a, b, p) {
        Some(o) if o != 0.0 => false,
        _ => boxes_overlap(a.min(b), a.max(b), p, p),
    }
}

/// Crossing-number test (open: boundary points may go either way).
pub(crate) fn point_in_polygon(p: DVec2, poly: &[DVec2]) -> bool {
    let n = poly.len();
    let mut inside = false;
    for k in 0..n {
        inside ^= crosses(p, poly[k], poly[(k + 1) % n]);
    }
    inside
}

/// Edge ab of a polygon toggles [`point_in_polygon`] for `p`.
#[inline]
fn crosses(p: DVec2, a: DVec2, b: DVec2) -> bool {
    (a.y > p.y) != (b.y > p.y) && p.x < a.x + (p.y - a.y) / (b.y - a.y) * (b.x - a.x)
}

/// [`point_in_polygon`] for many points against one polygon: its edges bucketed by horizontal
/// slabs. An edge toggles the parity only for p.y in [min y, max y) of the edge, so only the
/// edges of p's slab are tested, by the same predicate, and the parity is the same.
struct SlabIndex<'a> {
    poly: &'a [DVec2],
    lo: f64,
    /// Slab height; 0 for one slab.
    h: f64,
    last: usize,
    /// Edges (index k: poly[k] → poly[k + 1]) of slab s: `edges[start[s]..start[s + 1]]`.
    start: Vec<u32>,
    edges: Vec<u32>,
}

impl<'a> SlabIndex<'a> {
    fn new(poly: &'a [DVec2]) -> Self {
        let n = poly.len();
        let (lo, hi) = bbox(poly);
        let finite = poly.iter().all(|q| q.is_finite());
        Self::with_slabs(poly, if finite && hi.y > lo.y { n.max(1) } else { 1 })
    }

    fn with_slabs(poly: &'a [DVec2], slabs: usize) -> Self {
        let n = poly.len();
        let (lo, hi) = bbox(poly);
        let h = if slabs > 1 {
            (hi.y - lo.y) / slabs as f64
        } else {
            0.0
        };
        let mut idx = SlabIndex {
            poly,
            lo: lo.y,
            h,
            last: slabs - 1,
            start: vec![0; slabs + 1],
            edges: Vec::new(),
        };
        let range = |idx: &Self, k: usize| {
            let (a, b) = (poly[k], poly[(k + 1) % n]);
            (idx.slab(a.y.min(b.y)), idx.slab(a.y.max(b.y)))
        };
        for k in 0..n {
            let (s0, s1) = range(&idx, k);
            for s in s0..=s1 {
                idx.start[s + 1] += 1;
            }
        }
        for s in 0..slabs {
            idx.start[s + 1] += idx.start[s];
        }
        // Edges spanning many slabs (a comb of tall teeth) would make the index quadratic:
        // one slab is the plain scan.
        if slabs > 1 && idx.start[slabs] as usize > 16 * n + 64 {
            return Self::with_slabs(poly, 1);
        }
        let mut fill = idx.start.clone();
        idx.edges = vec![0; idx.start[slabs] as usize];
        for k in 0..n {
            let (s0, s1) = range(&idx, k);
            for s in s0..=s1 {
                idx.edges[fill[s] as usize] = k as u32;
                fill[s] += 1;
            }
        }
        idx
    }

    /// Monotone in y, so an edge's slabs [slab(min y), slab(max y)] hold every p.y it can
    /// toggle for.
    fn slab(&self, y: f64) -> usize {
        if self.h > 0.0 {
            (((y - self.lo) / self.h).floor().max(0.0) as usize).min(self.last)
        } else {
            0
        }
    }

    /// Equal to `point_in_polygon(p, poly)`.
    fn contains(&self, p: DVec2) -> bool {
        let n = self.poly.len();
        let s = self.slab(p.y);
        let mut inside = false;
        for &k in &self.edges[self.start[s] as usize..self.start[s + 1] as usize] {
            let k = k as usize;
            inside ^= crosses(p, self.poly[k], self.poly[(k + 1) % n]);
        }
        inside
    }
}

/// Point in a counter-clockwise cell polygon or on its boundary (undecidable counts as in).
fn point_in_closed_polygon(p: DVec2, poly: &[DVec2]) -> bool {
    let n = poly.len();
    // Cells may be non-convex (split polygons are not, but raw inputs may be): use the
    // crossing test plus an on-edge check.
    for k in 0..n {
        if point_on_segment(p, poly[k], poly[(k + 1) % n]) {
            return true;
        }
    }
    point_in_polygon(p, poly)
}

/// Gap between two polygons: 0 when they overlap or touch, else the smallest vertex-edge
/// distance. Stops early (returns a value ≥ `limit`) when the boxes are farther apart.
pub(crate) fn polygon_gap(p: &[DVec2], q: &[DVec2], limit: f64) -> f64 {
    let (plo, phi) = bbox(p);
    let (qlo, qhi) = bbox(q);
    let sep = (qlo - phi).max(plo - qhi).max(DVec2::ZERO).length();
    if sep > limit {
        return sep;
    }
    let (np, nq) = (p.len(), q.len());
    for i in 0..np {
        for j in 0..nq {
            if segments_touch(p[i], p[(i + 1) % np], q[j], q[(j + 1) % nq]) {
                return 0.0;
            }
        }
    }
    if point_in_polygon(p[0], q) || point_in_polygon(q[0], p) {
        return 0.0;
    }
    let mut g = f64::INFINITY;
    for i in 0..np {
        for j in 0..nq {
            g = g
                .min(point_segment_distance(p[i], q[j], q[(j + 1) % nq]))
                .min(point_segment_distance(q[j], p[i], p[(i + 1) % np]));
        }
    }
    g
}

pub(crate) fn point_segment_distance(p: DVec2, a: DVec2, b: DVec2) -> f64 {
    let ab = b - a;
    let l2 = ab.length_squared();
    let t = if l2 > 0.0 {
        ((p - a).dot(ab) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p - (a + t * ab)).length()
}

pub(crate) fn bbox(p: &[DVec2]) -> (DVec2, DVec2) {
    p.iter().fold(
        (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY)),
        |(lo, hi), q| (lo.min(*q), hi.max(*q)),
    )
}

pub(crate) fn boxes_overlap(alo: DVec2, ahi: DVec2, blo: DVec2, bhi: DVec2) -> bool {
    alo.x <= bhi.x && blo.x <= ahi.x && alo.y <= bhi.y && blo.y <= ahi.y
}

/// Uniform grid over the edges of one closed polygon, for touch tests against small cells.
struct EdgeGrid<'a> {
    poly: &'a [DVec2],
    lo: DVec2,
    cell: f64,
    nx: i64,
    ny: i64,
    buckets: FastMap<(i64, i64), Vec<u32>>,
}

impl<'a> EdgeGrid<'a> {
    fn new(poly: &'a [DVec2]) -> Self {
        let (lo, hi) = bbox(poly);
        let n = poly.len().max(1);
        let mean = (0..n)
            .map(|k| (poly[(k + 1) % n] - poly[k]).length())
            .sum::<f64>()
            / n as f64;
        let ext = (hi - lo).max_element();
        let cell = mean.max(ext / 1024.0).max(f64::MIN_POSITIVE);
        let nx = ((hi.x - lo.x) / cell).floor() as i64;
        let ny = ((hi.y - lo.y) / cell).floor() as i64;
        let mut g = EdgeGrid {
            poly,
            lo,
            cell,
            nx,
            ny,
            buckets: FastMap::default(),
        };
        for k in 0..n {
            let (a, b) = (poly[k], poly[(k + 1) % n]);
            let (i0, j0) = g.ij(a.min(b));
            let (i1, j1) = g.ij(a.max(b));
            for i in i0..=i1 {
                for j in j0..=j1 {
                    g.buckets.entry((i, j)).or_default().push(k as u32);
                }
            }
        }
        g
    }

    fn ij(&self, p: DVec2) -> (i64, i64) {
        let q = (p - self.lo) / self.cell;
        (
            (q.x.floor() as i64).clamp(0, self.nx),
            (q.y.floor() as i64).clamp(0, self.ny),
        )
    }

    /// True when an edge of the closed polygon `p` touches an edge of the grid's polygon.
    fn touches_polygon(&self, p: &[DVec2]) -> bool {
        let (lo, hi) = bbox(p);
        let (i0, j0) = self.ij(lo);
        let (i1, j1) = self.ij(hi);
        let n = self.poly.len();
        let m = p.len();
        for i in i0..=i1 {
            for j in j0..=j1 {
                let Some(items) = self.buckets.get(&(i, j)) else {
                    continue;
                };
                for &k in items {
                    let (a, b) = (self.poly[k as usize], self.poly[(k as usize + 1) % n]);
                    for s in 0..m {
                        if segments_touch(a, b, p[s], p[(s + 1) % m]) {
                            return true;
                        }
                    }
                }
            }
        }
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::CellKind;
    use glam::DVec3;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn grid(lo: f64, hi: f64, n: usize) -> Mesh {
        let mut m = Mesh::new(2);
        let s = (hi - lo) / n as f64;
        for j in 0..=n {
            for i in 0..=n {
                m.points
                    .push(DVec3::new(lo + i as f64 * s, lo + j as f64 * s, 0.0));
            }
        }
        let id = |i: usize, j: usize| (j * (n + 1) + i) as u32;
        for j in 0..n {
            for i in 0..n {
                let q = [id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1)];
                m.push_cell(CellKind::Quad, &q, crate::mesh::NO_MARKER);
            }
        }
        m
    }

    /// O-grid annulus r0 → r1 around c, nr × nt quads, rotated by `rot`.
    fn ogrid(c: DVec2, r0: f64, r1: f64, nr: usize, nt: usize, rot: f64) -> Mesh {
        let mut m = Mesh::new(2);
        for j in 0..=nr {
            let r = r0 * (r1 / r0).powf(j as f64 / nr as f64);
            for i in 0..nt {
                let a = rot + std::f64::consts::TAU * i as f64 / nt as f64;
                m.points
                    .push((c + r * DVec2::new(a.cos(), a.sin())).extend(0.0));
            }
        }
        let id = |i: usize, j: usize| (j * nt + i % nt) as u32;
        for j in 0..nr {
            for i in 0..nt {
                let q = [id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1)];
                m.push_cell(CellKind::Quad, &q, crate::mesh::NO_MARKER);
            }
        }
        m
    }

    /// Separating-axis test for two convex polygons (closed: touching counts).
    fn convex_overlap(p: &[DVec2], q: &[DVec2]) -> bool {
        for poly in [p, q] {
            let n = poly.len();
            for k in 0..n {
                let axis = (poly[(k + 1) % n] - poly[k]).perp();
                let proj = |s: &[DVec2]| {
                    s.iter()
                        .map(|v| v.dot(axis))
                        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                            (a.min(x), b.max(x))
                        })
                };
                let (a0, a1) = proj(p);
                let (b0, b1) = proj(q);
                if a1 < b0 || b1 < a0 {
                    return false;
                }
            }
        }
        true
    }

    fn fans_at_vertices(m: &Mesh, keep: &[bool]) -> usize {
        // Number of vertices where the kept cells form more than one edge-connected fan.
        let mut around: HashMap<u32, Vec<usize>> = HashMap::new();
        for i in 0..m.cells.len() {
            if keep[i] {
                for &v in m.cells.nodes(i) {
                    around.entry(v).or_default().push(i);
                }
            }
        }
        let mut pinched = 0;
        for (v, cells) in around {
            let edges = |c: usize| -> Vec<EdgeKey> {
                let n = m.cells.nodes(c);
                let k = n.iter().position(|&x| x == v).unwrap();
                vec![key(v, n[(k + 1) % 4]), key(v, n[(k + 3) % 4])]
            };
            // Flood over cells sharing an edge at v.
            let mut seen = vec![false; cells.len()];
            let mut stack = vec![0];
            seen[0] = true;
            while let Some(a) = stack.pop() {
                for b in 0..cells.len() {
                    if !seen[b] && edges(cells[a]).iter().any(|e| edges(cells[b]).contains(e)) {
                        seen[b] = true;
                        stack.push(b);
                    }
                }
            }
            pinched += seen.iter().any(|s| !s) as usize;
        }
        pinched
    }

    /// Topo's per-edge arrays against the rule written out: the users of each edge in cell
    /// order, the other cell being the last user for the first and the first for the rest.
    #[test]
    fn topo_edge_arrays_follow_the_first_and_last_user_rule() {
        let mut meshes = vec![grid(0.0, 1.0, 5), ogrid(DVec2::ZERO, 0.3, 1.0, 3, 12, 0.2)];
        // Three triangles on edge 0-1 (non-manifold: the general rule), and a fourth cell.
        let mut m = Mesh::new(2);
        for p in [(0.0, 0.0), (1.0, 0.0), (0.5, 1.0), (0.5, -1.0), (1.5, 0.5)] {
            m.points.push(DVec3::new(p.0, p.1, 0.0));
        }
        for t in [[0u32, 1, 2], [1, 0, 3], [0, 1, 4], [1, 4, 2]] {
            m.push_cell(CellKind::Triangle, &t, crate::mesh::NO_MARKER);
        }
        meshes.push(m);
        for m in &meshes {
            for background in [true, false] {
                let t = Topo::new(m, background);
                let mut users: HashMap<EdgeKey, Vec<usize>> = HashMap::new();
                for (i, (_, nodes)) in m.cells.iter().enumerate() {
                    for k in 0..nodes.len() {
                        let e = key(nodes[k], nodes[(k + 1) % nodes.len()]);
                        users.entry(e).or_default().push(i);
                    }
                }
                for (i, (_, nodes)) in m.cells.iter().enumerate() {
                    let n = nodes.len();
                    for k in 0..n {
                        let e = key(nodes[k], nodes[(k + 1) % n]);
                        let u = &users[&e];
                        let (first, last) = (u[0], *u.last().unwrap());
                        let last = if u.len() > 1 { last } else { usize::MAX };
                        let o = if first == i { last } else { first };
                        let want = (o != i && o != usize::MAX).then_some(o);
                        assert_eq!(t.across_edge(i, k), want, "cell {i} edge {k}");
                        let stays = t.roles.get(&e).is_some_and(|r| r.stays());
                        assert_eq!(t.stays[t.off[i] + k], stays);
                        // Edges of one cell are boundary edges and have a role.
                        assert!(u.len() > 1 || t.roles.contains_key(&e));
                    }
                    let prot = (0..n).any(|k| t.stays[t.off[i] + k]);
                    assert_eq!(t.protected[i], prot);
                }
            }
        }
    }

    #[test]
    fn slab_index_agrees_with_the_plain_crossing_test() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut polys: Vec<Vec<DVec2>> = Vec::new();
        for n in [3usize, 5, 17, 200] {
            // Star-shaped with random radii, some vertices sharing a y (grid-snapped).
            polys.push(
                (0..n)
                    .map(|k| {
                        let a = std::f64::consts::TAU * k as f64 / n as f64;
                        let r = rng.gen_range(0.3..1.0);
                        let p = r * DVec2::new(a.cos(), a.sin());
                        (p * 16.0).round() / 16.0
                    })
                    .collect(),
            );
        }
        // A comb of tall teeth (edges spanning every slab: the one-slab fallback).
        let mut comb = Vec::new();
        for k in 0..60 {
            comb.push(DVec2::new(k as f64, 0.0));
            comb.push(DVec2::new(k as f64 + 0.5, 10.0));
        }
        comb.push(DVec2::new(60.0, -1.0));
        comb.push(DVec2::new(0.0, -1.0));
        polys.push(comb);
        // Degenerate: all on one horizontal line.
        polys.push(vec![DVec2::ZERO, DVec2::X, DVec2::new(2.0, 0.0)]);
        let mut tested = 0;
        let mut inside = 0;
        for poly in &polys {
            let idx = SlabIndex::new(poly);
            let (lo, hi) = bbox(poly);
            let pad = DVec2::splat(0.5);
            for k in 0..4000 {
                let p = if k % 4 == 0 {
                    // Exactly at a vertex's y (the half-open slab bounds).
                    let v = poly[rng.gen_range(0..poly.len())];
                    DVec2::new(rng.gen_range(lo.x - 0.5..hi.x + 0.5), v.y)
                } else {
                    DVec2::new(
                        rng.gen_range(lo.x - pad.x..hi.x + pad.x),
                        rng.gen_range(lo.y - pad.y..hi.y + pad.y),
                    )
                };
                let want = point_in_polygon(p, poly);
                assert_eq!(idx.contains(p), want, "{p:?}");
                tested += 1;
                inside += want as usize;
            }
        }
        // Both answers occur (the test is not all-outside).
        assert!(
            inside > tested / 10 && inside < tested,
            "{inside} of {tested}"
        );
    }

    #[test]
    fn clean_up_leaves_no_overlap_no_narrow_gap_and_no_pinch() {
        let mut rng = ChaCha8Rng::seed_from_u64(20240613);
        let opts = CleanupOptions::default();
        for _ in 0..6 {
            let bg = grid(-2.0, 2.0, rng.gen_range(28..44));
            let c = DVec2::new(rng.gen_range(-0.2..0.2), rng.gen_range(-0.2..0.2));
            let ov = ogrid(
                c,
                0.3,
                1.3,
                12,
                rng.gen_range(48..80),
                rng.gen_range(0.0..1.0),
            );
            let r = rng.gen_range(0.8..1.1);
            let n = 64;
            let tris = (0..n)
                .map(|k| {
                    let a = |k: usize| std::f64::consts::TAU * k as f64 / n as f64;
                    let p = |k: usize| c + r * DVec2::new(a(k).cos(), a(k).sin());
                    [c, p(k), p(k + 1)]
                })
                .collect();
            let d = HoleRegion::from_triangles(tris);
            let b = blank_with(&bg, &ov, &d, &opts);
            let tb = Topo::new(&bg, true);
            let to = Topo::new(&ov, false);
            assert!(b.overset.kept() > 0 && b.background.kept() > 0);
            // Wall cells of the overset survive.
            for i in 0..ov.cells.len() {
                if to.protected[i] {
                    assert!(b.overset.keep[i]);
                }
            }
            // Brute force over all kept pairs.
            for i in (0..bg.cells.len()).filter(|&i| b.background.keep[i]) {
                let p = cell_pts(&bg, &tb, i);
                for j in (0..ov.cells.len()).filter(|&j| b.overset.keep[j]) {
                    let q = cell_pts(&ov, &to, j);
                    assert!(!convex_overlap(&p, &q), "cells {i} and {j} overlap");
                    let mut g = f64::INFINITY;
                    for &x in &p {
                        for k in 0..4 {
                            g = g.min(point_segment_distance(x, q[k], q[(k + 1) % 4]));
                        }
                    }
                    for &x in &q {
                        for k in 0..4 {
                            g = g.min(point_segment_distance(x, p[k], p[(k + 1) % 4]));
                        }
                    }
                    let limit = opts.gap_factor * tb.h[i].max(to.h[j]);
                    assert!(g >= limit, "gap {g} < {limit} between {i} and {j}");
                }
                // No kept background cell meets the body (disc r = 0.3, inscribed polygon).
                assert!(p.iter().all(|x| (*x - c).length() > 0.29));
            }
            assert_eq!(fans_at_vertices(&bg, &b.background.keep), 0);
            assert_eq!(fans_at_vertices(&ov, &b.overset.keep), 0);
            // Every removal is of a cell the D rule had kept.
            assert_eq!(
                b.background.kept() + b.background.removed.len() + b.background.blanked,
                bg.cells.len()
            );
        }
    }
}
