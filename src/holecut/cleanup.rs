//! The clean-up that makes the two blanked meshes fit for gap filling.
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

use glam::DVec2;

use super::topo::Fans;
use super::{CleanupOptions, ComponentCut, EdgeRole, Reason, Removal, Topo};
use crate::geometry::index2::{PolygonEdgeGrid, SlabIndex};
use crate::geometry::plane::{bbox, boxes_overlap, point_in_closed_polygon, polygon_gap};
use crate::geometry::FastMap;
use crate::mesh::Mesh;

#[cfg(test)]
pub(super) fn cell_pts(m: &Mesh, t: &Topo, i: usize) -> Vec<DVec2> {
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
pub(super) fn forbidden(m: &Mesh, t: &Topo, c: &mut ComponentCut, other: &Topo, m_is_bg: bool) {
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
        let grid = PolygonEdgeGrid::new(poly);
        let inside = SlabIndex::new(poly);
        for i in 0..m.cells.len() {
            if !c.keep[i] {
                continue;
            }
            let (clo, chi) = t.bbox[i];
            if *reason != Reason::InsideBody {
                cell_pts_into(m, t, i, &mut p);
            }
            // The winner's cells on a shared wall cross the loser's wall by construction.
            if !m_is_bg
                && *reason == Reason::InsideBody
                && m.cells.nodes(i).iter().any(|&n| t.is_on_shared(n))
            {
                continue;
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

pub(super) fn conflicts(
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
    // With a shared wall the overset lies on a background body, and a cell across a thin
    // body (a flap's other side) is near but not in conflict: the body separates them.
    let bodies: Vec<Vec<DVec2>> = if to.on_shared.is_empty() {
        Vec::new()
    } else {
        tb.loops
            .iter()
            .filter(|(_, r)| *r == EdgeRole::Wall)
            .map(|(l, _)| l.iter().map(|&v| tb.pts[v as usize]).collect())
            .collect()
    };
    let body_grids: Vec<PolygonEdgeGrid> = bodies.iter().map(|b| PolygonEdgeGrid::new(b)).collect();
    let centroid = |c: &[DVec2]| c.iter().copied().sum::<DVec2>() / c.len() as f64;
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
                        let seg = [centroid(&p), centroid(&q)];
                        if g > 0.0 && body_grids.iter().any(|b| b.touches_polygon(&seg)) {
                            continue;
                        }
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

pub(super) fn topology(m: &Mesh, t: &Topo, c: &mut ComponentCut, opts: &CleanupOptions) -> bool {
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
