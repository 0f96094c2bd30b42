//! Constrained Delaunay triangulation with refinement on spade's
//! `ConstrainedDelaunayTriangulation`.

use std::collections::{HashSet, VecDeque};

use glam::DVec2;
use spade::handles::{FixedFaceHandle, FixedVertexHandle, InnerTag};
use spade::{
    AngleLimit, ConstrainedDelaunayTriangulation, Point2, RefinementParameters, Triangulation,
};

use super::exact::orient;
use super::{check_indices, check_triangulation_points, dedup, spade_error, to_spade};
use crate::error::KernelError;
use crate::kernels::input::refinement_bounds;
pub use crate::kernels::input::MAX_MIN_ANGLE_DEG;
use crate::kernels::{Cdt2Input, Cdt2Output, CrossingPolicy, KernelResult};

type Cdt = ConstrainedDelaunayTriangulation<Point2<f64>>;

/// Rounds of (spade refinement, split of the edges still longer than the bound).
const MAX_SIZE_ROUNDS: usize = 64;

pub(super) fn triangulate(input: &Cdt2Input<'_>) -> KernelResult<Cdt2Output> {
    let n = input.points.len();
    check_triangulation_points(input.points)?;
    check_indices(input.segments, n, "constraint segment")?;
    let bounds = match input.refinement {
        None => None,
        Some(r) => Some(refinement_bounds(
            r.min_angle_deg,
            r.max_edge,
            input.points,
        )?),
    };
    let d = dedup(input.points);
    // The CDT keeps the unique points' order: handle k is unique point k.
    let mut cdt = Cdt::bulk_load_cdt(d.unique.iter().map(|&p| to_spade(p)).collect(), Vec::new())
        .map_err(|e| spade_error("cdt2", e))?;
    if cdt.num_vertices() != d.unique.len() {
        return Err(KernelError::InvalidInput(format!(
            "cdt2: spade kept {} of {} distinct points",
            cdt.num_vertices(),
            d.unique.len()
        )));
    }
    let handle = |i: u32| FixedVertexHandle::from_index(d.rank[i as usize] as usize);
    for (k, s) in input.segments.iter().enumerate() {
        let (va, vb) = (handle(s[0]), handle(s[1]));
        if va == vb {
            continue;
        }
        match input.crossing {
            CrossingPolicy::Split => {
                cdt.add_constraint_and_split(va, vb, |p| p);
            }
            CrossingPolicy::Reject => {
                if cdt.try_add_constraint(va, vb).is_empty() {
                    let (a, b) = crossing_pair(input, k)?;
                    return Err(KernelError::CrossingConstraints { a, b });
                }
            }
        }
    }

    if let Some((angle, size)) = bounds {
        if !cdt.all_vertices_on_line() {
            refine(&mut cdt, angle, size, input.inside_only)?;
        }
    }

    let kept = kept_faces(&cdt, input.inside_only);
    // Steiner points are numbered in order of first use, so unused ones (e.g. crossings outside
    // the kept region) are dropped.
    let nu = d.unique.len();
    let mut id = vec![u32::MAX; cdt.num_vertices()];
    for (k, &f) in d.first.iter().enumerate() {
        id[k] = f;
    }
    let mut points = input.points.to_vec();
    let mut triangles = Vec::with_capacity(kept.len());
    for f in kept {
        let vs = cdt.face(f).vertices();
        let mut t = [0u32; 3];
        for (slot, v) in t.iter_mut().zip(vs) {
            let h = v.fix().index();
            if id[h] == u32::MAX {
                debug_assert!(h >= nu);
                if points.len() >= u32::MAX as usize {
                    return Err(KernelError::InvalidInput(
                        "cdt2: too many Steiner points for 32-bit indices".into(),
                    ));
                }
                id[h] = points.len() as u32;
                let p = v.position();
                points.push(DVec2::new(p.x, p.y));
            }
            *slot = id[h];
        }
        triangles.push(t);
    }
    Ok(Cdt2Output { points, triangles })
}

/// The segment pair behind a refused constraint `k`: the earliest segment `j < k` whose
/// interior `k` crosses at a point that is not an input point (exact predicates).
fn crossing_pair(input: &Cdt2Input<'_>, k: usize) -> KernelResult<(usize, usize)> {
    let pts = input.points;
    let seg = |i: usize| {
        let s = input.segments[i];
        (pts[s[0] as usize], pts[s[1] as usize])
    };
    let on = |p: DVec2, a: DVec2, b: DVec2| orient(a, b, p) == 0.0 && (p - a).dot(p - b) <= 0.0;
    let (p, q) = seg(k);
    let proper = |j: usize| {
        let (a, b) = seg(j);
        let (o1, o2) = (orient(a, b, p), orient(a, b, q));
        let (o3, o4) = (orient(p, q, a), orient(p, q, b));
        o1 * o2 < 0.0 && o3 * o4 < 0.0
    };
    let through_point = |j: usize| {
        let (a, b) = seg(j);
        pts.iter().any(|&x| on(x, a, b) && on(x, p, q))
    };
    (0..k)
        .find(|&j| proper(j) && !through_point(j))
        .or_else(|| (0..k).find(|&j| proper(j)))
        .map(|j| (j, k))
        .ok_or_else(|| KernelError::Native {
            op: "cdt2",
            msg: format!("spade refused constraint segment {k} but no earlier segment crosses it"),
        })
}

/// Faces kept in the output: every finite face, or those at odd nesting level (the number of
/// constraints crossed from the outer face, minimised by a 0-1 breadth-first search).
fn kept_faces(cdt: &Cdt, inside_only: bool) -> Vec<FixedFaceHandle<InnerTag>> {
    if !inside_only {
        return cdt.fixed_inner_faces().collect();
    }
    let level = nesting_levels(cdt);
    cdt.fixed_inner_faces()
        .filter(|f| level[f.index()] % 2 == 1)
        .collect()
}

fn nesting_levels(cdt: &Cdt) -> Vec<u32> {
    let mut level = vec![u32::MAX; cdt.num_all_faces()];
    let mut queue: VecDeque<(FixedFaceHandle<InnerTag>, u32)> = VecDeque::new();
    let relax = |queue: &mut VecDeque<_>, level: &mut Vec<u32>, f, l: u32, step: u32| {
        let nl = l + step;
        let fi: FixedFaceHandle<InnerTag> = f;
        if nl < level[fi.index()] {
            level[fi.index()] = nl;
            if step == 0 {
                queue.push_front((fi, nl));
            } else {
                queue.push_back((fi, nl));
            }
        }
    };
    for e in cdt.convex_hull() {
        if let Some(f) = e.rev().face().as_inner() {
            let step = u32::from(cdt.is_constraint_edge(e.fix().as_undirected()));
            relax(&mut queue, &mut level, f.fix(), 0, step);
        }
    }
    while let Some((f, l)) = queue.pop_front() {
        if l > level[f.index()] {
            continue;
        }
        for e in cdt.face(f).adjacent_edges() {
            if let Some(g) = e.rev().face().as_inner() {
                let step = u32::from(cdt.is_constraint_edge(e.fix().as_undirected()));
                relax(&mut queue, &mut level, g.fix(), l, step);
            }
        }
    }
    level
}

/// spade's refinement bounds angles and areas, not edges: refine with the angle bound and
/// the area of the equilateral triangle on `max_edge`, then split the edges of kept faces
/// still longer than `max_edge` at their midpoints, and repeat until none is left.
fn refine(cdt: &mut Cdt, angle_deg: f64, size: Option<f64>, inside_only: bool) -> KernelResult<()> {
    if !inside_only {
        // As for CGAL: the whole hull is refined, its edges become constraints (so that a long
        // hull edge can be split like any other constraint).
        let hull: Vec<_> = cdt
            .convex_hull()
            .map(|e| (e.from().fix(), e.to().fix()))
            .collect();
        for (a, b) in hull {
            cdt.add_constraint(a, b);
        }
    }
    let budget = |cdt: &Cdt| {
        let estimate = size.map_or(0.0, |s| {
            let (lo, hi) = cdt.vertices().fold(
                (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY)),
                |(lo, hi), v| {
                    let p = DVec2::new(v.position().x, v.position().y);
                    (lo.min(p), hi.max(p))
                },
            );
            (hi - lo).x * (hi - lo).y / (0.25 * 3f64.sqrt() * s * s)
        });
        (10 * cdt.num_vertices()).max(8 * estimate as usize + 1000)
    };
    for _ in 0..MAX_SIZE_ROUNDS {
        let mut params = RefinementParameters::<f64>::new()
            .with_angle_limit(AngleLimit::from_deg(angle_deg))
            .exclude_outer_faces(inside_only)
            .with_max_additional_vertices(budget(cdt));
        if let Some(s) = size {
            params = params.with_max_allowed_area(0.25 * 3f64.sqrt() * s * s);
        }
        let added = cdt.num_vertices();
        if !cdt.refine(params).refinement_complete {
            return Err(KernelError::Native {
                op: "cdt2 refinement",
                msg: format!(
                    "refinement to {angle_deg}° did not finish within {} Steiner points \
                     (lower min_angle_deg)",
                    cdt.num_vertices() - added
                ),
            });
        }
        let Some(s) = size else { return Ok(()) };
        let mut seen = HashSet::new();
        let mut long = Vec::new();
        for f in kept_faces(cdt, inside_only) {
            for e in cdt.face(f).adjacent_edges() {
                if e.length_2() > s * s && seen.insert(e.fix().as_undirected()) {
                    long.push((e.from().fix(), e.to().fix()));
                }
            }
        }
        if long.is_empty() {
            return Ok(());
        }
        for (a, b) in long {
            split_if_long(cdt, a, b, s)?;
        }
    }
    Err(KernelError::Native {
        op: "cdt2 refinement",
        msg: format!(
            "edges longer than {} remain after {MAX_SIZE_ROUNDS} refinement rounds",
            size.unwrap_or(f64::INFINITY)
        ),
    })
}

/// Splits edge `a`–`b` at its midpoint if it still exists and is longer than `s`. A
/// constraint is replaced by its two halves (the midpoint may be off the line by rounding).
fn split_if_long(
    cdt: &mut Cdt,
    a: FixedVertexHandle,
    b: FixedVertexHandle,
    s: f64,
) -> KernelResult<()> {
    let Some(e) = cdt.get_edge_from_neighbors(a, b) else {
        return Ok(());
    };
    if e.length_2() <= s * s {
        return Ok(());
    }
    let [p, q] = e.positions();
    let m = Point2::new(0.5 * (p.x + q.x), 0.5 * (p.y + q.y));
    let edge = e.fix().as_undirected();
    let constrained = cdt.is_constraint_edge(edge);
    if constrained {
        cdt.remove_constraint_edge(edge);
    }
    let v = cdt
        .insert(m)
        .map_err(|e| spade_error("cdt2 refinement", e))?;
    if constrained
        && (cdt.try_add_constraint(a, v).is_empty() || cdt.try_add_constraint(v, b).is_empty())
    {
        return Err(KernelError::InvalidInput(format!(
            "cdt2 refinement: the halves of a constraint split at ({}, {}) cross another",
            m.x, m.y
        )));
    }
    Ok(())
}
