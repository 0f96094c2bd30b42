//! Shared walls in 2D: wall curves.
//!
//! [`find`] compares the overset's boundary edges (fringe and walls) with the background
//! mesh's wall edges through a closest-primitive index: an overset edge whose ends and
//! midpoint all lie within the tolerance of the background's walls, and which runs along
//! them, is on a shared wall; the background wall edges within the tolerance of those are
//! its other discretization. An edge running along a wall a little further than the
//! tolerance (up to three times it) means the two discretizations of one wall are further
//! apart than the tolerance allows: refused, with the largest distance and where.
//!
//! When the overset wins, the hole cutting takes [`SharedCut`]'s fields: the overset's
//! shared edges are its wall (its distance is to them, its fringe distance is to the rest of
//! its outer boundary), and the background's distance is to its walls minus the shared
//! part, so the overset claims the band along the shared wall; region D continues across
//! the wall into the body (the side where neither mesh has cells), so the overset's cells
//! standing on the wall are in D and the background's are blanked. [`zipper`] then joins
//! the winner's kept wall to the loser's remaining wall at each hem.
//!
//! When the background wins, nothing changes upstream: the overset's shared edges stay
//! fringe, region D keeps the fringe margin from them and the overset's cells on the wall
//! are blanked.

use glam::{DVec2, DVec3};

pub use super::SharedCut;
pub use super::Sides;
use super::{local_tolerance, SharedWallOptions, SharedWallReport, Tally, Winner};
use crate::gapfill::{Hull, NO_GLOBAL};
use crate::geometry::index2::SlabIndex;
use crate::geometry::{key, EdgeKey, FastMap, FastSet};
use crate::holecut::{Blanked, Topo};
use crate::kernels::{Backend, Closest, ClosestPrimitiveIndex};
use crate::mesh::polysplit::min_angle;
use crate::mesh::validate::BoundaryLoop;
use crate::mesh::{Mesh, NO_MARKER};
use crate::{Error, Result};

/// A shared wall between a step's background mesh and its overset (both as placed).
#[derive(Debug, Clone, PartialEq)]
pub struct SharedWall {
    pub winner: Winner,
    /// Overset boundary edges on the background's walls (overset point ids, as its cells run
    /// them).
    pub overset_edges: Vec<[u32; 2]>,
    /// Background wall edges on the overset's shared edges (background point ids).
    pub background_edges: Vec<[u32; 2]>,
    /// A background cell standing on the shared wall (whose origin names its component).
    pub background_cell: usize,
    pub report: SharedWallReport,
}

/// Closest-primitive queries on segments of one mesh.
struct Segments {
    index: Box<dyn ClosestPrimitiveIndex>,
    segs: Vec<[u32; 2]>,
}

impl Segments {
    fn new(pts: &[DVec2], segs: Vec<[u32; 2]>, backend: Backend) -> Result<Option<Segments>> {
        if segs.is_empty() {
            return Ok(None);
        }
        let index = backend.closest_primitive()?.segments_2d(pts, &segs)?;
        Ok(Some(Segments { index, segs }))
    }

    fn closest(&self, q: &[DVec2]) -> Result<Vec<Closest>> {
        let q3: Vec<DVec3> = q.iter().map(|p| p.extend(0.0)).collect();
        let mut out = vec![
            Closest {
                point: DVec3::ZERO,
                primitive: 0,
                distance: 0.0,
            };
            q.len()
        ];
        self.index.closest(&q3, &mut out)?;
        Ok(out)
    }
}

/// Per edge of `loops` (in [`loop_edges`] order): the sagitta of the arc through it and its
/// neighbours, len · θ / 8 with θ the smaller turning angle at its two ends (h²/(8R) on a
/// circle of radius R, where θ = h/R). The smaller angle: a corner of the wall is no
/// curvature.
fn sagittas(pts: &[DVec2], mesh: &Mesh, loops: &[&BoundaryLoop]) -> Vec<f64> {
    let mut out = Vec::new();
    for e in loop_edges_each(mesh, loops) {
        let n = e.len();
        let dir = |k: usize| {
            let [a, b] = e[k % n];
            pts[b as usize] - pts[a as usize]
        };
        let turn = |u: DVec2, v: DVec2| u.perp_dot(v).abs().atan2(u.dot(v).abs());
        for k in 0..n {
            let (u, v, w) = (dir(k + n - 1), dir(k), dir(k + 1));
            out.push(v.length() * turn(u, v).min(turn(v, w)) / 8.0);
        }
    }
    out
}

/// Edges of `loops` (as the mesh's cells run them, found from `mesh`'s cells).
fn loop_edges(mesh: &Mesh, loops: &[&BoundaryLoop]) -> Vec<[u32; 2]> {
    loop_edges_each(mesh, loops).concat()
}

/// [`loop_edges`] per loop. Only the cell edges between loop points are looked up, so
/// the cost is one pass over the cells, not a hash of every edge of the mesh.
fn loop_edges_each(mesh: &Mesh, loops: &[&BoundaryLoop]) -> Vec<Vec<[u32; 2]>> {
    let mut on_loop = vec![false; mesh.points.len()];
    for l in loops {
        for &p in &l.points {
            on_loop[p] = true;
        }
    }
    let mut directed: FastSet<(u32, u32)> = FastSet::default();
    for (_, nodes) in mesh.cells.iter() {
        let n = nodes.len();
        for k in 0..n {
            let (a, b) = (nodes[k], nodes[(k + 1) % n]);
            if on_loop[a as usize] && on_loop[b as usize] {
                directed.insert((a, b));
            }
        }
    }
    loops
        .iter()
        .map(|l| {
            let n = l.points.len();
            (0..n)
                .map(|k| {
                    let (a, b) = (l.points[k] as u32, l.points[(k + 1) % n] as u32);
                    if directed.contains(&(a, b)) {
                        [a, b]
                    } else {
                        [b, a]
                    }
                })
                .collect()
        })
        .collect()
}

/// Finds the shared wall between `bg` (walls: its inner loops) and `ov` (any boundary edge),
/// both as placed, with their validation loops. None when they share no wall.
///
/// Errors: an overset edge running along a background wall further than the tolerance from
/// it (up to three times the tolerance): the discretizations of a shared wall are too far
/// apart (the largest distance found and where are named).
pub fn find(
    bg: &Mesh,
    bg_loops: &[BoundaryLoop],
    ov: &Mesh,
    ov_loops: &[BoundaryLoop],
    opts: &SharedWallOptions,
    sides: &Sides,
    backend: Backend,
) -> Result<Option<SharedWall>> {
    let walls: Vec<&BoundaryLoop> = bg_loops.iter().filter(|l| !l.outer).collect();
    if walls.is_empty() {
        return Ok(None);
    }
    let bp = bg.points_2d();
    let op = ov.points_2d();
    let Some(bg_walls) = Segments::new(&bp, loop_edges(bg, &walls), backend)? else {
        return Ok(None);
    };
    let bg_sag = sagittas(&bp, bg, &walls);
    let all_ov: Vec<&BoundaryLoop> = ov_loops.iter().collect();
    let ov_edges = loop_edges(ov, &all_ov);
    let ov_sag = sagittas(&op, ov, &all_ov);
    let len = |p: &[DVec2], e: [u32; 2]| (p[e[1] as usize] - p[e[0] as usize]).length();
    let probes = |p: &[DVec2], e: [u32; 2]| {
        let (a, b) = (p[e[0] as usize], p[e[1] as usize]);
        [a, 0.5 * (a + b), b]
    };
    let mut q = Vec::with_capacity(3 * ov_edges.len());
    for &e in &ov_edges {
        q.extend(probes(&op, e));
    }
    let near = bg_walls.closest(&q)?;
    let mut shared_ov = Vec::new();
    let mut tally = Tally::new(DVec2::ZERO);
    for (k, &e) in ov_edges.iter().enumerate() {
        let c = &near[3 * k..3 * k + 3];
        let (d, at) = c
            .iter()
            .zip(probes(&op, e))
            .map(|(c, p)| (c.distance, p))
            .fold((0.0, DVec2::ZERO), |m, x| if x.0 > m.0 { x } else { m });
        let j = c[1].primitive as usize;
        let s = bg_walls.segs[j];
        let (u, v) = (
            op[e[1] as usize] - op[e[0] as usize],
            bp[s[1] as usize] - bp[s[0] as usize],
        );
        let along = u.perp_dot(v).abs() <= 0.5 * u.length() * v.length();
        if !along {
            continue;
        }
        let tol = opts.tolerance.unwrap_or_else(|| {
            local_tolerance(len(&op, e).max(len(&bp, s)), ov_sag[k].max(bg_sag[j]))
        });
        if tally.add(d, at, tol) {
            shared_ov.push(e);
        }
    }
    tally.refuse_too_far(sides, |p: DVec2| p.to_array().to_vec(), "curve")?;
    if shared_ov.is_empty() {
        return Ok(None);
    }
    // The background's side: its wall edges within the tolerance of the overset's.
    let shared_sag: Vec<f64> = ov_edges
        .iter()
        .zip(&ov_sag)
        .filter(|(e, _)| shared_ov.contains(e))
        .map(|(_, &g)| g)
        .collect();
    let ov_shared =
        Segments::new(&op, shared_ov.clone(), backend)?.expect("shared edges are not empty");
    let mut q = Vec::new();
    for &e in &bg_walls.segs {
        q.extend(probes(&bp, e));
    }
    let near = ov_shared.closest(&q)?;
    // A background edge under the end of the overset's shared part (two of its three
    // probes within the tolerance) counts too: left in the background's walls it would
    // claim the overset's wall next to it.
    let mut shared_bg = Vec::new();
    for (k, &e) in bg_walls.segs.iter().enumerate() {
        let c = &near[3 * k..3 * k + 3];
        let mut ds: Vec<(f64, DVec2)> = c
            .iter()
            .zip(probes(&bp, e))
            .map(|(c, p)| (c.distance, p))
            .collect();
        ds.sort_by(|x, y| x.0.total_cmp(&y.0));
        let (d, at) = ds[1];
        let j = c[1].primitive as usize;
        let s = ov_shared.segs[j];
        let tol = opts.tolerance.unwrap_or_else(|| {
            local_tolerance(len(&bp, e).max(len(&op, s)), bg_sag[k].max(shared_sag[j]))
        });
        if d <= tol {
            shared_bg.push(e);
            // A partly covered edge's far end is off the overset's wall, not a distance
            // between the discretizations.
            let (d, at) = if ds[2].0 <= tol { ds[2] } else { (d, at) };
            tally.farther(d, at);
        }
    }
    if shared_bg.is_empty() {
        return Ok(None);
    }
    let first = key(shared_bg[0][0], shared_bg[0][1]);
    let background_cell = (0..bg.cells.len())
        .find(|&i| {
            let n = bg.cells.nodes(i);
            (0..n.len()).any(|k| key(n[k], n[(k + 1) % n.len()]) == first)
        })
        .unwrap_or(0);
    let (owner, background_priority) = (sides.owner)(background_cell);
    let winner = if sides.overset_priority >= background_priority {
        Winner::Overset
    } else {
        Winner::Background
    };
    // The overset's own wall (an inner loop) on the background's: the background's cells
    // would have to win against the overset's wall cells, which the blanking does not do.
    let inner: FastSet<EdgeKey> = {
        let w: Vec<&BoundaryLoop> = ov_loops.iter().filter(|l| !l.outer).collect();
        loop_edges(ov, &w).iter().map(|e| key(e[0], e[1])).collect()
    };
    if winner == Winner::Background && shared_ov.iter().any(|e| inner.contains(&key(e[0], e[1]))) {
        return Err(Error::Components {
            first: sides.background.to_string(),
            second: sides.overset.to_string(),
            msg: format!(
                "shared wall: '{owner}' has the priority on a wall that a wall of '{}' lies on; \
                 only the overset can win such a wall so far (give it the higher --priority)",
                sides.overset
            ),
        });
    }
    let total = |p: &[DVec2], es: &[[u32; 2]]| es.iter().map(|&e| len(p, e)).sum::<f64>();
    let report = SharedWallReport {
        winner: match winner {
            Winner::Overset => sides.overset.to_string(),
            Winner::Background => owner.clone(),
        },
        background: owner,
        overset: sides.overset.to_string(),
        background_priority,
        overset_priority: sides.overset_priority,
        background_length: total(&bp, &shared_bg),
        overset_length: total(&op, &shared_ov),
        tolerance_min: tally.tol_range[0],
        tolerance_max: tally.tol_range[1],
        tolerance_given: opts.tolerance.is_some(),
        max_distance: tally.max_d.0,
        max_distance_at: tally.max_d.1.to_array(),
        kept_length: 0.0,
        degenerated_length: 0.0,
        zipper_length: 0.0,
        zipper_edges: 0,
        zipper_min_angle_deg: 90.0,
    };
    Ok(Some(SharedWall {
        winner,
        overset_edges: shared_ov,
        background_edges: shared_bg,
        background_cell,
        report,
    }))
}

impl SharedCut {
    /// `world`: the overset's auxiliary nodes as placed; `own_distance`, `own_outer`: its
    /// prepared wall and outer-boundary distances there.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        shared: &SharedWall,
        bg: &Mesh,
        bg_loops: &[BoundaryLoop],
        ov: &Mesh,
        ov_loops: &[BoundaryLoop],
        world: &[DVec2],
        own_distance: &[f64],
        own_outer: &[f64],
        backend: Backend,
    ) -> Result<SharedCut> {
        let bp = bg.points_2d();
        let op = ov.points_2d();
        let ov_set: FastSet<EdgeKey> = shared
            .overset_edges
            .iter()
            .map(|e| key(e[0], e[1]))
            .collect();
        let bg_set: FastSet<EdgeKey> = shared
            .background_edges
            .iter()
            .map(|e| key(e[0], e[1]))
            .collect();
        let outer: Vec<&BoundaryLoop> = ov_loops.iter().filter(|l| l.outer).collect();
        let fringe: Vec<[u32; 2]> = loop_edges(ov, &outer)
            .into_iter()
            .filter(|e| !ov_set.contains(&key(e[0], e[1])))
            .collect();
        let walls: Vec<&BoundaryLoop> = bg_loops.iter().filter(|l| !l.outer).collect();
        let rest: Vec<[u32; 2]> = loop_edges(bg, &walls)
            .into_iter()
            .filter(|e| !bg_set.contains(&key(e[0], e[1])))
            .collect();
        let bodies: Vec<Vec<DVec2>> = walls
            .iter()
            .filter(|l| {
                let n = l.points.len();
                (0..n).any(|k| {
                    bg_set.contains(&key(l.points[k] as u32, l.points[(k + 1) % n] as u32))
                })
            })
            .map(|l| l.points.iter().map(|&i| bp[i]).collect())
            .collect();
        let slabs: Vec<SlabIndex> = bodies.iter().map(|b| SlabIndex::new(b)).collect();
        let in_body: Vec<bool> = world
            .iter()
            .map(|&p| slabs.iter().any(|s| s.contains(p)))
            .collect();
        let dist = |s: Option<Segments>| -> Result<Vec<f64>> {
            match s {
                Some(s) => Ok(s.closest(world)?.iter().map(|c| c.distance).collect()),
                None => Ok(vec![f64::INFINITY; world.len()]),
            }
        };
        let to_shared = dist(Segments::new(&op, shared.overset_edges.clone(), backend)?)?;
        let to_fringe = dist(Segments::new(&op, fringe, backend)?)?;
        let rest = dist(Segments::new(&bp, rest, backend)?)?;
        Ok(SharedCut::combine(
            own_distance,
            own_outer,
            in_body,
            &to_shared,
            &to_fringe,
            rest,
            2.0 * shared.report.tolerance_max,
        ))
    }
}

/// How the gap fill and the assembly treat the shared wall once the meshes are blanked.
#[derive(Debug, Clone, Default)]
pub struct Zipper {
    /// Background wall edges under the overset's kept wall: neither hull nor output.
    pub drop_background: FastSet<EdgeKey>,
    /// The overset's shared edges: hull segments never; output wall where their cell is kept
    /// (`kept_overset`).
    pub shared_overset: FastSet<EdgeKey>,
    pub kept_overset: FastSet<EdgeKey>,
    /// Zipper segments in the combined numbering (background points, then overset points
    /// offset by the background's count), the fill on their right.
    pub segments: Vec<[u32; 2]>,
    /// The background wall's marker, given to the zipper edges.
    pub marker: u32,
    pub kept_length: f64,
    pub degenerated_length: f64,
    pub zipper_length: f64,
}

/// The zipper after blanking, when the overset wins: the overset's kept shared edges form
/// chains along the wall; under each chain the background's wall edges are degenerated, and
/// each chain end (hem) is joined to the background's last remaining wall point before it by
/// one zipper edge. The background's wall edges of removed cells outside the chains stay in
/// the hull, so the fill reaches the wall there and the output wall is one curve.
///
/// Errors: a background cell still kept on a degenerated wall edge (the clean-up left it).
pub(crate) fn zipper(
    bg: &Mesh,
    ov: &Mesh,
    tb: &Topo,
    to: &Topo,
    blanked: &Blanked,
    shared: &SharedWall,
) -> Result<Zipper> {
    let nb = bg.points.len() as u32;
    let mut z = Zipper {
        marker: NO_MARKER,
        ..Default::default()
    };
    z.shared_overset = shared
        .overset_edges
        .iter()
        .map(|e| key(e[0], e[1]))
        .collect();
    // Kept shared edges as their cells run them (fluid on the left).
    let mut next: FastMap<u32, u32> = FastMap::default();
    let mut has_prev: FastSet<u32> = FastSet::default();
    for (i, (_, nodes)) in ov.cells.iter().enumerate() {
        if !blanked.overset.keep[i] {
            continue;
        }
        let n = nodes.len();
        for k in 0..n {
            let (a, b) = (nodes[k], nodes[(k + 1) % n]);
            if z.shared_overset.contains(&key(a, b)) {
                z.kept_overset.insert(key(a, b));
                z.kept_length += (to.pts[b as usize] - to.pts[a as usize]).length();
                next.insert(a, b);
                has_prev.insert(b);
            }
        }
    }
    let mut starts: Vec<u32> = next
        .keys()
        .copied()
        .filter(|a| !has_prev.contains(a))
        .collect();
    starts.sort_unstable();
    let chains: Vec<Vec<u32>> = starts
        .iter()
        .map(|&s| {
            let mut c = vec![s];
            let mut v = s;
            while let Some(&w) = next.get(&v) {
                c.push(w);
                v = w;
                if c.len() > next.len() + 1 {
                    break;
                }
            }
            c
        })
        .collect();
    // Closed chains (the winner keeps a whole wall loop on the loser's wall): one vertex each.
    let mut visited: FastSet<u32> = chains.iter().flatten().copied().collect();
    let mut cycle_starts: Vec<u32> = next.keys().copied().collect();
    cycle_starts.sort_unstable();
    let mut cycles = Vec::new();
    for v in cycle_starts {
        if visited.insert(v) {
            cycles.push(v);
            let mut w = next[&v];
            while visited.insert(w) {
                w = next.get(&w).copied().unwrap_or(v);
            }
        }
    }
    // The background's wall loops, as its cells run them.
    let bg_marker: FastMap<EdgeKey, u32> = bg
        .boundary
        .iter()
        .zip(&bg.boundary_marker)
        .filter(|((_, n), _)| n.len() == 2)
        .map(|((_, n), &m)| (key(n[0], n[1]), m))
        .collect();
    let mut directed: FastSet<(u32, u32)> = FastSet::default();
    let mut edge_cell: FastMap<EdgeKey, usize> = FastMap::default();
    for (i, (_, nodes)) in bg.cells.iter().enumerate() {
        let n = nodes.len();
        for k in 0..n {
            directed.insert((nodes[k], nodes[(k + 1) % n]));
            edge_cell.insert(key(nodes[k], nodes[(k + 1) % n]), i);
        }
    }
    let kept_vertex = |v: u32| {
        tb.star(v)
            .iter()
            .any(|&c| blanked.background.keep[c as usize])
    };
    for (pts, role) in &tb.loops {
        if *role != crate::holecut::EdgeRole::Wall || pts.len() < 3 {
            continue;
        }
        let mut l = pts.clone();
        if !directed.contains(&(l[0], l[1])) {
            l.reverse();
        }
        let m = l.len();
        let p = |k: usize| tb.pts[l[k % m] as usize];
        let mut s = vec![0.0; m + 1];
        for k in 0..m {
            s[k + 1] = s[k] + (p(k + 1) - p(k)).length();
        }
        let total = s[m];
        // Arclength of the projection of q on the loop, and the distance to it.
        let project = |q: DVec2| -> (f64, f64) {
            let mut best = (f64::INFINITY, 0.0);
            for k in 0..m {
                let (a, b) = (p(k), p(k + 1));
                let e = b - a;
                let t =
                    ((q - a).dot(e) / e.length_squared().max(f64::MIN_POSITIVE)).clamp(0.0, 1.0);
                let d = (a + t * e - q).length();
                if d < best.0 {
                    best = (d, s[k] + t * e.length());
                }
            }
            (best.1, best.0)
        };
        let mean = total / m as f64;
        // Background wall edge k of this loop leaves the wall (its cell must be gone).
        let degenerate = |z: &mut Zipper, k: usize| -> Result<()> {
            let e = key(l[k], l[(k + 1) % m]);
            if let Some(&c) = edge_cell.get(&e) {
                if blanked.background.keep[c] {
                    return Err(Error::Unsupported(format!(
                        "shared wall: background cell {c} still stands on the higher-priority \
                         wall at ({:.6}, {:.6}) after the clean-up",
                        p(k).x,
                        p(k).y
                    )));
                }
            }
            if z.marker == NO_MARKER {
                z.marker = bg_marker.get(&e).copied().unwrap_or(NO_MARKER);
            }
            if z.drop_background.insert(e) {
                z.degenerated_length += s[k + 1] - s[k];
            }
            Ok(())
        };
        // A closed chain on this loop covers it all: no hem, no zipper.
        let whole = cycles
            .iter()
            .any(|&v| project(to.pts[v as usize]).1 <= mean);
        if whole {
            for k in 0..m {
                degenerate(&mut z, k)?;
            }
            continue;
        }
        // Per chain on this loop: the run of background edges it covers (first edge, edge
        // count) and its hem points.
        let mut runs: Vec<(usize, usize, u32, u32)> = Vec::new();
        let mut order: Vec<(usize, f64)> = Vec::new();
        for chain in &chains {
            let (hs, he) = (chain[0], *chain.last().expect("a chain has points"));
            let (ps, qs) = (to.pts[hs as usize], to.pts[he as usize]);
            let (sa, da) = project(ps);
            let (sb, db) = project(qs);
            if da > mean || db > mean {
                continue; // the chain is on another wall
            }
            let len_c = (sb - sa).rem_euclid(total);
            let eps = 1e-9 * total;
            let covered = |k: usize| -> bool {
                let t = (s[k] - sa).rem_euclid(total);
                let le = s[k + 1] - s[k];
                let overlap = if t < len_c {
                    (t + le).min(len_c) - t
                } else {
                    (t + le - total).min(len_c)
                };
                overlap > eps
            };
            let cov: Vec<bool> = (0..m).map(covered).collect();
            let Some(mut k0) = (0..m).find(|&k| cov[k] && !cov[(k + m - 1) % m]) else {
                continue;
            };
            let Some(mut k1) = (0..m).find(|&k| cov[k] && !cov[(k + 1) % m]) else {
                continue;
            };
            // A zipper edge much shorter than its neighbours would make a sliver: skip the
            // background point next to the hem unless kept cells hold it.
            let short = |a: DVec2, b: DVec2, h: f64| (a - b).length() < 0.3 * h;
            let first_ov = (to.pts[chain[1.min(chain.len() - 1)] as usize] - ps).length();
            let last_ov = (qs - to.pts[chain[chain.len().saturating_sub(2)] as usize]).length();
            let prev = (k0 + m - 1) % m;
            if short(p(k0), ps, first_ov.min(s[prev + 1] - s[prev])) && !kept_vertex(l[k0]) {
                k0 = prev;
            }
            let after = (k1 + 1) % m;
            if short(p(k1 + 1), qs, last_ov.min(s[after + 1] - s[after]))
                && !kept_vertex(l[(k1 + 1) % m])
            {
                k1 = after;
            }
            runs.push((k0, (k1 + m - k0) % m + 1, hs, he));
            order.push((k0, (sa - s[k0]).rem_euclid(total)));
        }
        // Along the loop: by first covered edge, then by where the chain starts on it.
        let mut idx: Vec<usize> = (0..runs.len()).collect();
        idx.sort_by(|&a, &b| {
            order[a]
                .0
                .cmp(&order[b].0)
                .then(order[a].1.total_cmp(&order[b].1))
        });
        let runs: Vec<(usize, usize, u32, u32)> = idx.iter().map(|&i| runs[i]).collect();
        // Two chains whose runs overlap (the winner's wall broken by a few removed cells)
        // are joined hem to hem along the winner's wall instead of zipped to the loser's.
        let n = runs.len();
        let joined: Vec<bool> = (0..n)
            .map(|i| {
                if i + 1 < n {
                    runs[i + 1].0 < runs[i].0 + runs[i].1
                } else {
                    n > 1 && runs[i].0 + runs[i].1 > runs[0].0 + m
                }
            })
            .collect();
        for (i, &(k0, count, hs, he)) in runs.iter().enumerate() {
            for k in (k0..k0 + count).map(|k| k % m) {
                degenerate(&mut z, k)?;
            }
            let (ps, qs) = (to.pts[hs as usize], to.pts[he as usize]);
            if !joined[(i + n - 1) % n] {
                let pl = l[k0];
                z.segments.push([hs + nb, pl]);
                z.zipper_length += (ps - tb.pts[pl as usize]).length();
            }
            if joined[i] {
                let next = runs[(i + 1) % n].2;
                z.segments.push([next + nb, he + nb]);
                z.zipper_length += (to.pts[next as usize] - qs).length();
            } else {
                let ql = l[(k0 + count) % m];
                z.segments.push([ql, he + nb]);
                z.zipper_length += (qs - tb.pts[ql as usize]).length();
            }
        }
    }
    Ok(z)
}

/// The smallest angle of the fill triangles with an edge on a zipper segment (or on a piece
/// of it, when the hull split it; degrees; 90 when there are none).
pub fn zipper_min_angle(z: &Zipper, hull: &Hull, points: &[DVec2], triangles: &[[u32; 3]]) -> f64 {
    let local: FastMap<u32, u32> = hull
        .global
        .iter()
        .enumerate()
        .filter(|(_, &g)| g != NO_GLOBAL)
        .map(|(v, &g)| (g, v as u32))
        .collect();
    let splits: FastMap<EdgeKey, &[u32]> = hull
        .splits
        .iter()
        .map(|(k, c)| (*k, c.as_slice()))
        .collect();
    let mut zs: FastSet<EdgeKey> = FastSet::default();
    for s in &z.segments {
        if let Some(chain) = splits.get(&key(s[0], s[1])) {
            zs.extend(chain.windows(2).map(|w| key(w[0], w[1])));
        } else if let (Some(&a), Some(&b)) = (local.get(&s[0]), local.get(&s[1])) {
            zs.insert(key(a, b));
        }
    }
    let mut best: f64 = 90.0;
    for t in triangles {
        if (0..3).any(|k| zs.contains(&key(t[k], t[(k + 1) % 3]))) {
            let [a, b, c] = t.map(|v| points[v as usize]);
            best = best.min(min_angle(a, b, c).to_degrees());
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::{validate, CellKind};

    /// A ring of quads between radii r0 and r1 around the origin, nt around.
    fn ring(r0: f64, r1: f64, nt: usize, rot: f64) -> Mesh {
        let mut m = Mesh::new(2);
        for r in [r0, r1] {
            for i in 0..nt {
                let a = rot + std::f64::consts::TAU * i as f64 / nt as f64;
                m.points
                    .push((r * DVec2::new(a.cos(), a.sin())).extend(0.0));
            }
        }
        for i in 0..nt {
            let q = [i, (i + 1) % nt, nt + (i + 1) % nt, nt + i].map(|v| v as u32);
            m.push_cell(CellKind::Quad, &q, NO_MARKER);
        }
        m
    }

    #[test]
    fn sagitta_of_a_polygonal_circle_is_its_chords_sagitta() {
        let m = ring(1.0, 1.5, 64, 0.0);
        let loops = validate(&m).loops;
        let walls: Vec<&BoundaryLoop> = loops.iter().filter(|l| !l.outer).collect();
        let sag = sagittas(&m.points_2d(), &m, &walls);
        let want = 1.0 - (std::f64::consts::PI / 64.0).cos();
        for g in sag {
            assert!((g - want).abs() <= 0.01 * want, "{g} vs {want}");
        }
    }

    #[test]
    fn two_discretizations_of_one_circle_share_their_wall_and_an_offset_one_is_refused() {
        let backend = Backend::default_available();
        let a = ring(1.0, 1.5, 64, 0.0);
        let owner = |_: usize| ("a".to_string(), 0);
        let s = Sides {
            background: "a",
            overset: "b",
            overset_priority: 1,
            owner: &owner,
        };
        let opts = SharedWallOptions::default();
        let la = validate(&a).loops;
        // Other points on the same circle: shared all round, the overset wins.
        let b = ring(1.0, 1.3, 90, 0.01);
        let found = find(&a, &la, &b, &validate(&b).loops, &opts, &s, backend)
            .unwrap()
            .expect("a shared wall");
        assert_eq!(found.winner, Winner::Overset);
        assert_eq!(found.overset_edges.len(), 90);
        assert_eq!(found.background_edges.len(), 64);
        let r = &found.report;
        assert!(r.max_distance <= r.tolerance_min, "{r:?}");
        // The circle's sagitta bounds the distance between the two polygons.
        assert!(r.max_distance <= 1.0 - (std::f64::consts::PI / 64.0).cos() + 1e-12);
        // The same ring 0.5 % larger: along the wall, but further than the tolerance.
        let c = ring(1.005, 1.3, 90, 0.01);
        let e = find(&a, &la, &c, &validate(&c).loops, &opts, &s, backend).unwrap_err();
        assert!(e.to_string().contains("shared wall too far apart"), "{e}");
        // 5 % larger: a separate boundary, no shared wall.
        let d = ring(1.05, 1.3, 90, 0.01);
        let none = find(&a, &la, &d, &validate(&d).loops, &opts, &s, backend).unwrap();
        assert!(none.is_none());
    }
}
