//! Gap filling (thesis §2.1.4): the hull between the two blanked meshes is triangulated by a
//! constrained Delaunay triangulation, refined with sizes graded from the cells around it,
//! and assembled with the kept cells into one conformal mesh.
//!
//! **Hull.** The fill region F is the domain minus the kept cells minus the bodies. Its
//! boundary, directed with F on the right, is: every edge of a kept cell that no other kept
//! cell of its mesh shares and that is not a wall or the background's far field (directed as
//! the cell runs it), plus every wall / far-field edge whose own cell was removed (reversed).
//!
//! **Selection.** The CDT of the hull points is taken whole (`inside_only = false`) and F is
//! selected by flood fill from the triangle on the right of every hull segment, never
//! crossing a segment. This needs no nesting parity and so holds for several components,
//! holes, and loops touching at a vertex; a triangle on the left of a segment reached by the
//! flood, or a segment missing from the triangulation, is an error.
//!
//! **Refinement** (no Steiner point on a hull segment, ever, so the fill stays conformal with
//! the kept cells): CGAL's mesher splits encroached constrained edges, so it is not used;
//! instead Delaunay refinement is run here with interior points only. The size target is
//! h(p) = min over hull segments e of (|e| + g · dist(p, e)) — equal to the local cell size on
//! the hull and growing with slope g (`grading`) away from it. With `blend` (thesis fig. 3.6,
//! a smooth transition from a fine patch to a coarse background) the same graded size is
//! taken per side and interpolated across the gap by the distances to either side, so the
//! points placed in the gap step from one mesh's size to the other's. A fill triangle is bad when its
//! smallest angle is below `min_angle_deg` or its longest edge exceeds `size_factor · h` at its
//! centroid; its circumcentre is inserted if it lies in F, does not encroach a hull segment
//! (lies in no segment's diametral circle) and is at least h/2 from the points inserted in the
//! same round; else, for a too-large triangle, its centroid under the same tests. Rounds of
//! re-triangulation repeat until no point is accepted or `max_rounds` is reached. The angle
//! bound therefore holds away from the hull; next to it a triangle's angles are limited by
//! the hull itself (the angles between hull segments and the gap width), which is why the
//! clean-up widens narrow gaps.

pub mod fill3;

use std::collections::VecDeque;

use glam::{DVec2, DVec3};

use crate::error::{Error, Result};
use crate::geometry::plane::{bbox, point_segment_distance};
use crate::geometry::{key, EdgeKey, FastMap, FastSet};
use crate::holecut::{Blanked, CleanupOptions, EdgeRole, Topo};
use crate::interface::HoleRegion;
use crate::kernels::{Backend, Cdt2Input, CrossingPolicy};
use crate::mesh::polysplit::min_angle;
use crate::mesh::{CellKind, Field, Marker, Mesh, NO_MARKER};
use crate::sharedwall::plane::Zipper;

/// The step that blanks and fills one pair of meshes is the driver's
/// ([`crate::merge::merge_pair`]); these paths stay for code written against them.
pub use crate::merge::{merge_pair, MergeOutcome};

/// Value of the `origin` cell field for fill triangles. Kept cells carry their component's
/// index: 0 background, 1 overset here; k for the k-th overset of an N-component merge.
pub const ORIGIN_FILL: f64 = -1.0;

/// Where one output cell of [`merge_pair`] / [`assemble`] came from. Indices are cells of the
/// polygon-split inputs (the numbering of [`Blanked`]) or fill triangles.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum CellSource {
    Background(u32),
    Overset(u32),
    Fill(u32),
}

/// Gap-fill parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FillOptions {
    pub cleanup: CleanupOptions,
    /// Target smallest angle of fill triangles (degrees).
    pub min_angle_deg: f64,
    /// Slope g of the size target away from the hull.
    pub grading: f64,
    /// A fill triangle is too large when its longest edge exceeds `size_factor · h`.
    pub size_factor: f64,
    /// Upper bound on refinement rounds (one constrained triangulation each).
    pub max_rounds: usize,
    /// Smooth transition (thesis fig. 3.6): the size target across the gap is interpolated
    /// between the two meshes' sizes instead of following the smaller one. With d_b, d_o the
    /// distances to the nearest background / overset hull segment and h_b, h_o each side's
    /// graded size (min over its segments of |e| + g · dist), h = (d_o·h_b + d_b·h_o) /
    /// (d_b + d_o): the background's size at the background, the overset's at the overset,
    /// linear in between. Off by default (the fill then follows the finer side).
    pub blend: bool,
}

impl Default for FillOptions {
    fn default() -> Self {
        FillOptions {
            cleanup: CleanupOptions::default(),
            min_angle_deg: 25.0,
            grading: 0.3,
            size_factor: 1.3,
            max_rounds: 40,
            blend: false,
        }
    }
}

/// The constraint set of the fill.
#[derive(Debug, Clone, PartialEq)]
pub struct Hull {
    pub points: Vec<DVec2>,
    /// Per hull point: its index in the combined numbering (background points, then overset
    /// points offset by the background's point count).
    pub global: Vec<u32>,
    /// Segments into `points`, F on the right of a → b.
    pub segments: Vec<[u32; 2]>,
    /// Segments that are walls or far field of a removed cell (the rest are kept-cell edges).
    pub boundary_segments: usize,
    /// Points with a combined index at or above this are the overset's.
    pub overset_offset: u32,
    /// Bare wall segments (a shared wall's zipper, and walls of removed cells next to it)
    /// split before the fill: per split segment, the combined key of its ends and its
    /// pieces' points into `points`, from the end with the smaller combined index. The
    /// points between have no combined index (`global` is [`NO_GLOBAL`] there).
    pub splits: Vec<(EdgeKey, Vec<u32>)>,
}

/// `Hull::global` of a point that is no input point (a split point of a bare wall).
pub const NO_GLOBAL: u32 = u32::MAX;

/// Growth of the pieces of a split bare wall segment away from the hull segments at its
/// ends (as the fill's size target grades away from the hull).
const SPLIT_GRADING: f64 = 0.3;

/// Triangles of the fill over the hull points followed by the Steiner points.
#[derive(Debug, Clone, PartialEq)]
pub struct Fill {
    pub points: Vec<DVec2>,
    pub triangles: Vec<[u32; 3]>,
    pub stats: FillStats,
}

#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct FillStats {
    pub hull_points: usize,
    pub hull_segments: usize,
    pub steiner_points: usize,
    pub triangles: usize,
    pub rounds: usize,
    /// Candidate points refused because they encroached a hull segment.
    pub refused_encroaching: usize,
    /// Smallest angle over the fill triangles (degrees).
    pub min_angle_deg: f64,
    /// Smallest angle over fill triangles with no vertex on the hull (degrees; 90 if none).
    pub min_interior_angle_deg: f64,
}

/// The fill boundary of two blanked meshes.
pub fn hull(background: &Mesh, overset: &Mesh, blanked: &Blanked) -> Hull {
    let tb = Topo::new(background, true);
    let to = Topo::new(overset, false);
    hull_topo(background, overset, &tb, &to, blanked)
}

pub(crate) fn hull_topo(bg: &Mesh, ov: &Mesh, tb: &Topo, to: &Topo, blanked: &Blanked) -> Hull {
    hull_topo_with(bg, ov, tb, to, blanked, None)
}

/// [`hull_topo`] with a shared wall's zipper: the degenerated background wall edges and the
/// overset's shared edges are no hull segments, the zipper segments are.
pub(crate) fn hull_topo_with(
    bg: &Mesh,
    ov: &Mesh,
    tb: &Topo,
    to: &Topo,
    blanked: &Blanked,
    zip: Option<&Zipper>,
) -> Hull {
    let nb = bg.points.len() as u32;
    let mut segs: Vec<[u32; 2]> = Vec::new();
    let mut boundary_segs: Vec<[u32; 2]> = Vec::new();
    for (m, t, keep, off) in [
        (bg, tb, &blanked.background.keep, 0u32),
        (ov, to, &blanked.overset.keep, nb),
    ] {
        for (i, (_, nodes)) in m.cells.iter().enumerate() {
            let n = nodes.len();
            for k in 0..n {
                let (a, b) = (nodes[k], nodes[(k + 1) % n]);
                let stays = t.stays[t.off[i] + k];
                let nb_kept = t.across_edge(i, k).is_some_and(|o| keep[o]);
                if keep[i] {
                    if !nb_kept && !stays {
                        segs.push([a + off, b + off]);
                    }
                } else if stays {
                    let dropped = zip.is_some_and(|z| {
                        let e = key(a, b);
                        if off == 0 {
                            z.drop_background.contains(&e)
                        } else {
                            z.shared_overset.contains(&e)
                        }
                    });
                    if !dropped {
                        boundary_segs.push([b + off, a + off]);
                    }
                }
            }
        }
    }
    let mut splittable = vec![false; segs.len()];
    if let Some(z) = zip {
        // A bare wall next to the zipper has no kept cell to stay conformal with: its long
        // edges beside a boundary layer's short sides would block every Steiner point near
        // the corner (their diametral circles) and force slivers, so they are split.
        splittable.extend(boundary_segs.iter().map(|s| {
            let (a, b) = (s[0].min(s[1]), s[0].max(s[1]));
            let role = if b < nb {
                tb.roles.get(&key(a, b))
            } else if a >= nb {
                to.roles.get(&key(a - nb, b - nb))
            } else {
                None
            };
            role == Some(&EdgeRole::Wall)
        }));
        splittable.extend(std::iter::repeat(true).take(z.segments.len()));
        boundary_segs.extend(&z.segments);
    }
    let boundary_segments = boundary_segs.len();
    segs.extend(boundary_segs);
    splittable.resize(segs.len(), false);
    let mut local: FastMap<u32, u32> = FastMap::default();
    let mut global = Vec::new();
    let mut points = Vec::new();
    let pt = |g: u32| {
        if g < nb {
            tb.pts[g as usize]
        } else {
            to.pts[(g - nb) as usize]
        }
    };
    let mut segments: Vec<[u32; 2]> = segs
        .iter()
        .map(|s| {
            s.map(|g| {
                *local.entry(g).or_insert_with(|| {
                    global.push(g);
                    points.push(pt(g));
                    (global.len() - 1) as u32
                })
            })
        })
        .collect();
    let splits = split_bare_walls(&mut points, &mut global, &mut segments, &splittable);
    let segments_len = segments.len();
    Hull {
        points,
        global,
        segments,
        boundary_segments: boundary_segments + segments_len - segs.len(),
        overset_offset: nb,
        splits,
    }
}

/// Splits the `splittable` segments into pieces graded from the shortest other segment at
/// their ends ([`SPLIT_GRADING`]; across a run of splittable segments the size carries on),
/// appending the new points. Returns the splits for [`Hull::splits`].
fn split_bare_walls(
    points: &mut Vec<DVec2>,
    global: &mut Vec<u32>,
    segments: &mut Vec<[u32; 2]>,
    splittable: &[bool],
) -> Vec<(EdgeKey, Vec<u32>)> {
    if !splittable.iter().any(|&s| s) {
        return Vec::new();
    }
    let len = |s: &[u32; 2], p: &[DVec2]| (p[s[0] as usize] - p[s[1] as usize]).length();
    let mut h = vec![f64::INFINITY; points.len()];
    for (s, &free) in segments.iter().zip(splittable) {
        if !free {
            let l = len(s, points);
            for v in s {
                h[*v as usize] = h[*v as usize].min(l);
            }
        }
    }
    // The size carries along runs of splittable segments (a few passes: runs are short).
    for _ in 0..8 {
        let mut changed = false;
        for (s, &free) in segments.iter().zip(splittable) {
            if free {
                let l = len(s, points);
                for (u, v) in [(s[0], s[1]), (s[1], s[0])] {
                    let want = (h[v as usize] + SPLIT_GRADING * l).min(l);
                    if want < h[u as usize] * (1.0 - 1e-12) {
                        h[u as usize] = want;
                        changed = true;
                    }
                }
            }
        }
        if !changed {
            break;
        }
    }
    let mut out = Vec::new();
    let mut new_segs = Vec::with_capacity(segments.len());
    for (s, &free) in segments.iter().zip(splittable) {
        let (a, b) = (points[s[0] as usize], points[s[1] as usize]);
        let l = (b - a).length();
        let (ha, hb) = (h[s[0] as usize].min(l), h[s[1] as usize].min(l));
        // Arclength positions with piece sizes min(ha + g·t, hb + g·(l − t), l).
        let size = |t: f64| (ha + SPLIT_GRADING * t).min(hb + SPLIT_GRADING * (l - t));
        let mut ts = vec![0.0];
        if free {
            loop {
                let t = *ts.last().expect("starts at 0");
                let step = size(t).max(1e-3 * l);
                if t + 1.5 * step >= l {
                    break;
                }
                ts.push(t + step);
            }
        }
        if ts.len() == 1 {
            new_segs.push(*s);
            continue;
        }
        // Spread the shortfall of the last piece over all of them.
        let scale = l / (*ts.last().expect("points") + size(*ts.last().expect("points")));
        let mut chain = vec![s[0]];
        for &t in &ts[1..] {
            let f = (t * scale / l).clamp(0.0, 1.0);
            points.push(a + f * (b - a));
            global.push(NO_GLOBAL);
            chain.push((points.len() - 1) as u32);
        }
        chain.push(s[1]);
        for w in chain.windows(2) {
            new_segs.push([w[0], w[1]]);
        }
        let (ga, gb) = (global[s[0] as usize], global[s[1] as usize]);
        if ga > gb {
            chain.reverse();
        }
        out.push((key(ga, gb), chain));
    }
    *segments = new_segs;
    out
}

/// Triangulates and refines the fill region bounded by `hull`.
pub fn fill(hull: &Hull, opts: &FillOptions, backend: Backend) -> Result<Fill> {
    let mut stats = FillStats {
        hull_points: hull.points.len(),
        hull_segments: hull.segments.len(),
        min_angle_deg: 90.0,
        min_interior_angle_deg: 90.0,
        ..Default::default()
    };
    if hull.segments.is_empty() {
        return Ok(Fill {
            points: hull.points.clone(),
            triangles: Vec::new(),
            stats,
        });
    }
    check_distinct(&hull.points)?;
    let cdt = backend.constrained_triangulator()?;
    let constrained: FastSet<EdgeKey> = hull.segments.iter().map(|s| key(s[0], s[1])).collect();
    let triangulate = |points: &[DVec2]| -> Result<Vec<[u32; 3]>> {
        let out = cdt.triangulate(&Cdt2Input {
            points,
            segments: &hull.segments,
            crossing: CrossingPolicy::Reject,
            inside_only: false,
            refinement: None,
        })?;
        if out.points.len() != points.len() {
            return Err(Error::Unsupported(format!(
                "the gap-fill triangulation created {} Steiner points on its own",
                out.points.len() - points.len()
            )));
        }
        select(&out.triangles, &hull.segments, &constrained)
    };

    let mut points = hull.points.clone();
    let mut tris = triangulate(&points)?;
    let region =
        HoleRegion::from_triangles(tris.iter().map(|t| t.map(|v| points[v as usize])).collect());
    let sides: Option<Vec<bool>> = opts.blend.then(|| {
        hull.segments
            .iter()
            .map(|s| {
                let g = s
                    .map(|v| hull.global[v as usize])
                    .into_iter()
                    .min()
                    .unwrap_or(0);
                g >= hull.overset_offset && g != NO_GLOBAL
            })
            .collect()
    });
    let sizing = Sizing::new(&hull.points, &hull.segments, opts.grading.max(0.0), sides);
    let encroach = EdgeGrid::diametral(&hull.points, &hull.segments);
    let min_ang = opts.min_angle_deg.clamp(0.0, 60.0).to_radians();
    let mut near = PointGrid::new(&points, &hull.segments);
    for _ in 0..opts.max_rounds {
        stats.rounds += 1;
        let mut bad: Vec<(f64, usize, bool)> = Vec::new();
        for (k, t) in tris.iter().enumerate() {
            let [a, b, c] = t.map(|v| points[v as usize]);
            let ang = min_angle(a, b, c);
            let longest = (a - b).length().max((b - c).length()).max((c - a).length());
            let h = sizing.at((a + b + c) / 3.0);
            let too_big = longest > opts.size_factor * h;
            if ang < min_ang || too_big {
                let badness = (min_ang - ang).max(0.0) + (longest / h - opts.size_factor).max(0.0);
                bad.push((badness, k, too_big));
            }
        }
        bad.sort_by(|x, y| y.0.total_cmp(&x.0).then(x.1.cmp(&y.1)));
        let mut accepted = 0;
        for &(_, k, too_big) in &bad {
            let t = tris[k];
            let [a, b, c] = t.map(|v| points[v as usize]);
            let mut cands = insertion_candidates(t, &points, &constrained);
            if too_big {
                cands.push((a + b + c) / 3.0);
            }
            for p in cands {
                if !region.contains(p) {
                    continue;
                }
                if encroach.encroached(p) {
                    stats.refused_encroaching += 1;
                    continue;
                }
                let h = sizing.at(p);
                if near.any_within(&points, p, 0.4 * h) {
                    continue;
                }
                near.insert(p, points.len() as u32);
                points.push(p);
                accepted += 1;
                break;
            }
        }
        if accepted == 0 {
            break;
        }
        tris = triangulate(&points)?;
    }
    repair(
        &mut points,
        &mut tris,
        &mut near,
        &region,
        &encroach,
        &constrained,
        hull.points.len(),
        opts,
        &mut stats,
        triangulate,
    )?;
    // Steiner points the last triangulation did not use (none expected) stay in `points`;
    // assembly drops unused points.
    let nh = hull.points.len() as u32;
    for t in &tris {
        let [a, b, c] = t.map(|v| points[v as usize]);
        let ang = min_angle(a, b, c).to_degrees();
        stats.min_angle_deg = stats.min_angle_deg.min(ang);
        if t.iter().all(|&v| v >= nh) {
            stats.min_interior_angle_deg = stats.min_interior_angle_deg.min(ang);
        }
    }
    stats.steiner_points = points.len() - hull.points.len();
    stats.triangles = tris.len();
    Ok(Fill {
        points,
        triangles: tris,
        stats,
    })
}

/// The share of the target smallest angle ([`FillOptions::min_angle_deg`]) every fill
/// triangle reaches unless the hull forbids it: the refinement's repair rounds aim at it and
/// the clean-up gives way for the triangles still under it (25 -> 20 degrees by default).
pub const GUARANTEED_FRACTION: f64 = 0.8;

impl FillOptions {
    /// The smallest angle every fill triangle is to reach (degrees; see
    /// [`GUARANTEED_FRACTION`]).
    pub fn guaranteed_angle_deg(&self) -> f64 {
        GUARANTEED_FRACTION * self.min_angle_deg.clamp(0.0, 60.0)
    }
}

/// Repair rounds after the refinement, for the triangles still under the guaranteed angle.
/// The refinement spaces its points by the size target (0.4 h) and keeps them out of every
/// hull segment's diametral circle, which leaves slivers near the hull where the triangles
/// are smaller than the target or a segment's circle covers the only good point. Here a bad
/// triangle's circumcentre, or the apex of the equilateral triangle on its hull edge, is
/// taken when it is no closer to a point than half the triangle's shortest edge and every
/// hull segment whose circle holds it sees it at the guaranteed angle or more (the triangle
/// it makes with that segment is good: Shewchuk's diametral lens instead of the circle).
/// When no point is taken, the Steiner points of the bad triangles are moved to where the
/// smallest angle around them is largest ([`smooth`]). The best triangulation met (the
/// largest smallest angle, then the fewest triangles under the guaranteed angle) is kept; one
/// with none under it is left as it is.
#[allow(clippy::too_many_arguments)]
fn repair(
    points: &mut Vec<DVec2>,
    tris: &mut Vec<[u32; 3]>,
    near: &mut PointGrid,
    region: &HoleRegion,
    encroach: &EdgeGrid,
    constrained: &FastSet<EdgeKey>,
    nh: usize,
    opts: &FillOptions,
    stats: &mut FillStats,
    triangulate: impl Fn(&[DVec2]) -> Result<Vec<[u32; 3]>>,
) -> Result<()> {
    let limit = opts.guaranteed_angle_deg().to_radians();
    let bad_of = |points: &[DVec2], tris: &[[u32; 3]]| -> Vec<(f64, usize)> {
        let mut bad: Vec<(f64, usize)> = tris
            .iter()
            .enumerate()
            .map(|(k, t)| (tri_angle(points, t), k))
            .filter(|&(ang, _)| ang < limit)
            .collect();
        bad.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
        bad
    };
    // Smaller is better: the larger smallest angle, then fewer triangles under the limit
    // (as the clean-up's give-way ranks its fills).
    let score = |bad: &[(f64, usize)]| (-bad.first().map_or(limit, |b| b.0), bad.len());
    let mut bad = bad_of(points, tris);
    if bad.is_empty() {
        return Ok(());
    }
    let mut best = (score(&bad), points.clone(), tris.clone());
    for _ in 0..opts.max_rounds {
        stats.rounds += 1;
        let mut accepted = 0;
        for &(_, k) in &bad {
            let t = tris[k];
            let [a, b, c] = t.map(|v| points[v as usize]);
            let shortest = (a - b).length().min((b - c).length()).min((c - a).length());
            for p in insertion_candidates(t, points, constrained) {
                if !region.contains(p)
                    || encroach.in_lens(p, limit)
                    || near.any_within(points, p, 0.5 * shortest)
                {
                    continue;
                }
                near.insert(p, points.len() as u32);
                points.push(p);
                accepted += 1;
                break;
            }
        }
        if accepted == 0 && smooth(points, tris, &bad, nh, region) == 0 {
            break;
        }
        if accepted == 0 {
            // Moved points: the grid of points is rebuilt.
            *near = PointGrid::new_with_cell(points, near.cell);
        }
        *tris = triangulate(points)?;
        bad = bad_of(points, tris);
        if score(&bad) < best.0 {
            best = (score(&bad), points.clone(), tris.clone());
        }
        if bad.is_empty() {
            break;
        }
    }
    (_, *points, *tris) = best;
    Ok(())
}

/// The smallest angle of triangle `t` (radians).
fn tri_angle(points: &[DVec2], t: &[u32; 3]) -> f64 {
    let [a, b, c] = t.map(|v| points[v as usize]);
    min_angle(a, b, c)
}

/// Moves each Steiner point (index `nh` or more) of the `bad` triangles by a compass search
/// to where the smallest angle of the triangles around it is largest, every one of them
/// keeping its orientation and the point staying in `region`. Returns the points moved.
fn smooth(
    points: &mut [DVec2],
    tris: &[[u32; 3]],
    bad: &[(f64, usize)],
    nh: usize,
    region: &HoleRegion,
) -> usize {
    let mut star: FastMap<u32, Vec<usize>> = FastMap::default();
    for (k, t) in tris.iter().enumerate() {
        for &v in t {
            if v as usize >= nh {
                star.entry(v).or_default().push(k);
            }
        }
    }
    let area = |p: &[DVec2], t: &[u32; 3]| {
        let [a, b, c] = t.map(|v| p[v as usize]);
        (b - a).perp_dot(c - a)
    };
    let mut moved = 0;
    let mut done: FastSet<u32> = FastSet::default();
    for &(_, k) in bad {
        for v in tris[k] {
            if (v as usize) < nh || !done.insert(v) {
                continue;
            }
            let around = &star[&v];
            let sign: Vec<f64> = around
                .iter()
                .map(|&j| area(points, &tris[j]).signum())
                .collect();
            let quality = |p: &[DVec2]| -> f64 {
                let mut q = f64::INFINITY;
                for (&j, &s) in around.iter().zip(&sign) {
                    if area(p, &tris[j]) * s <= 0.0 {
                        return -1.0;
                    }
                    q = q.min(tri_angle(p, &tris[j]));
                }
                q
            };
            let shortest = around
                .iter()
                .flat_map(|&j| {
                    let t = tris[j];
                    (0..3).map(move |i| (t[i], t[(i + 1) % 3]))
                })
                .map(|(a, b)| (points[a as usize] - points[b as usize]).length())
                .fold(f64::INFINITY, f64::min);
            let start = points[v as usize];
            let before = quality(points);
            let mut step = 0.25 * shortest;
            let mut best = before;
            while step >= shortest / 256.0 {
                let here = points[v as usize];
                let mut found = None;
                for d in [DVec2::X, -DVec2::X, DVec2::Y, -DVec2::Y] {
                    points[v as usize] = here + d * step;
                    let q = quality(points);
                    if q > best + 1e-9 && region.contains(points[v as usize]) {
                        best = q;
                        found = Some(points[v as usize]);
                    }
                }
                points[v as usize] = found.unwrap_or(here);
                if found.is_none() {
                    step *= 0.5;
                }
            }
            if best > before {
                moved += 1;
            } else {
                points[v as usize] = start;
            }
        }
    }
    moved
}

/// Refuses hull points at the same coordinates (CGAL would merge them and the segments of
/// the second could not be found).
fn check_distinct(points: &[DVec2]) -> Result<()> {
    let mut order: Vec<usize> = (0..points.len()).collect();
    order.sort_by(|&i, &j| {
        points[i]
            .x
            .total_cmp(&points[j].x)
            .then(points[i].y.total_cmp(&points[j].y))
    });
    for w in order.windows(2) {
        if points[w[0]] == points[w[1]] {
            return Err(Error::InvalidMesh(format!(
                "the gap between the two meshes closes at ({}, {}): a point of each mesh lies \
                 there (raise the clean-up gap factor)",
                points[w[0]].x, points[w[0]].y
            )));
        }
    }
    Ok(())
}

/// The triangles of F: flood fill from the right side of every segment.
fn select(
    tris: &[[u32; 3]],
    segments: &[[u32; 2]],
    constrained: &FastSet<EdgeKey>,
) -> Result<Vec<[u32; 3]>> {
    let mut dir: FastMap<(u32, u32), usize> = FastMap::default();
    dir.reserve(3 * tris.len());
    for (k, t) in tris.iter().enumerate() {
        for i in 0..3 {
            dir.insert((t[i], t[(i + 1) % 3]), k);
        }
    }
    let mut inside = vec![false; tris.len()];
    let mut queue = VecDeque::new();
    for s in segments {
        let Some(&k) = dir.get(&(s[1], s[0])) else {
            return Err(Error::Unsupported(format!(
                "gap fill: hull segment {}–{} is missing from the constrained triangulation \
                 (a hull point lies on another hull segment)",
                s[0], s[1]
            )));
        };
        if !inside[k] {
            inside[k] = true;
            queue.push_back(k);
        }
    }
    while let Some(k) = queue.pop_front() {
        let t = tris[k];
        for i in 0..3 {
            let (a, b) = (t[i], t[(i + 1) % 3]);
            if constrained.contains(&key(a, b)) {
                continue;
            }
            if let Some(&o) = dir.get(&(b, a)) {
                if !inside[o] {
                    inside[o] = true;
                    queue.push_back(o);
                }
            }
        }
    }
    for s in segments {
        if let Some(&k) = dir.get(&(s[0], s[1])) {
            if inside[k] {
                return Err(Error::Unsupported(format!(
                    "gap fill: the fill region leaks across hull segment {}–{} (the hull is \
                     not closed)",
                    s[0], s[1]
                )));
            }
        }
    }
    Ok(tris
        .iter()
        .zip(&inside)
        .filter(|(_, &i)| i)
        .map(|(t, _)| *t)
        .collect())
}

/// Where a point may go to fix triangle `t`: its circumcentre, and the apex of the
/// equilateral triangle on each of its hull (constrained) edges — where Ruppert would split
/// an encroached segment, that point fixes the triangle instead. Both the refinement and the
/// repair rounds try these, in this order.
fn insertion_candidates(
    t: [u32; 3],
    points: &[DVec2],
    constrained: &FastSet<EdgeKey>,
) -> Vec<DVec2> {
    let [a, b, c] = t.map(|v| points[v as usize]);
    let mut cands = Vec::with_capacity(5);
    if let Some(cc) = circumcentre(a, b, c) {
        cands.push(cc);
    }
    for i in 0..3 {
        let (u, v) = (t[i], t[(i + 1) % 3]);
        if constrained.contains(&key(u, v)) {
            let (pu, pv) = (points[u as usize], points[v as usize]);
            cands.push(0.5 * (pu + pv) + 0.5 * 3f64.sqrt() * (pv - pu).perp());
        }
    }
    cands
}

fn circumcentre(a: DVec2, b: DVec2, c: DVec2) -> Option<DVec2> {
    let (u, v) = (b - a, c - a);
    let d = 2.0 * u.perp_dot(v);
    if d == 0.0 {
        return None;
    }
    let (uu, vv) = (u.length_squared(), v.length_squared());
    let p = a + DVec2::new(v.y * uu - u.y * vv, u.x * vv - v.x * uu) / d;
    p.is_finite().then_some(p)
}

/// Points bucketed on a uniform grid (cell: the median hull segment length).
struct PointGrid {
    cell: f64,
    buckets: FastMap<(i64, i64), Vec<u32>>,
}

impl PointGrid {
    fn new(points: &[DVec2], segments: &[[u32; 2]]) -> Self {
        let mut lens: Vec<f64> = segments
            .iter()
            .map(|s| (points[s[0] as usize] - points[s[1] as usize]).length())
            .collect();
        lens.sort_by(f64::total_cmp);
        let cell = lens.get(lens.len() / 2).copied().unwrap_or(1.0).max(1e-300);
        PointGrid::new_with_cell(points, cell)
    }

    fn new_with_cell(points: &[DVec2], cell: f64) -> Self {
        let mut g = PointGrid {
            cell,
            buckets: FastMap::default(),
        };
        for (i, p) in points.iter().enumerate() {
            g.insert(*p, i as u32);
        }
        g
    }

    fn ij(&self, p: DVec2) -> (i64, i64) {
        (
            (p.x / self.cell).floor() as i64,
            (p.y / self.cell).floor() as i64,
        )
    }

    fn insert(&mut self, p: DVec2, i: u32) {
        let k = self.ij(p);
        self.buckets.entry(k).or_default().push(i);
    }

    fn any_within(&self, points: &[DVec2], p: DVec2, r: f64) -> bool {
        let (i0, j0) = self.ij(p - DVec2::splat(r));
        let (i1, j1) = self.ij(p + DVec2::splat(r));
        if (i1 - i0 + 1).saturating_mul(j1 - j0 + 1) > 4096 {
            // A radius far above the grid cell: scan everything.
            return points.iter().any(|q| (*q - p).length() < r);
        }
        (i0..=i1).any(|i| {
            (j0..=j1).any(|j| {
                self.buckets
                    .get(&(i, j))
                    .is_some_and(|v| v.iter().any(|&k| (points[k as usize] - p).length() < r))
            })
        })
    }
}

/// h(p) = min over segments (|e| + g · dist(p, e)), with a bucket grid and ring search; or,
/// with `sides` (per segment: true = overset), the blend of both sides' values
/// ([`FillOptions::blend`]).
struct Sizing {
    segs: Vec<(DVec2, DVec2, f64)>,
    grid: EdgeGrid,
    g: f64,
    min_len: f64,
    /// Per segment, its side, when both sides have segments and blending is on.
    sides: Option<Vec<bool>>,
}

impl Sizing {
    fn new(points: &[DVec2], segments: &[[u32; 2]], g: f64, sides: Option<Vec<bool>>) -> Self {
        let sides = sides.filter(|s| s.iter().any(|&o| o) && s.iter().any(|&o| !o));
        let segs: Vec<(DVec2, DVec2, f64)> = segments
            .iter()
            .map(|s| {
                let (a, b) = (points[s[0] as usize], points[s[1] as usize]);
                (a, b, (a - b).length())
            })
            .collect();
        let min_len = segs.iter().map(|s| s.2).fold(f64::INFINITY, f64::min);
        let grid = EdgeGrid::new(segs.iter().map(|s| (s.0.min(s.1), s.0.max(s.1))));
        Sizing {
            segs,
            grid,
            g,
            min_len,
            sides,
        }
    }

    fn at(&self, p: DVec2) -> f64 {
        match &self.sides {
            None => self.at_min(p),
            Some(sides) => self.at_blend(p, sides),
        }
    }

    /// Per side (0 background, 1 overset): min (|e| + g · dist) and min dist, by ring search
    /// until neither can improve.
    fn at_blend(&self, p: DVec2, sides: &[bool]) -> f64 {
        let mut h = [f64::INFINITY; 2];
        let mut d = [f64::INFINITY; 2];
        let (ci, cj) = self.grid.ij(p);
        for r in 0i64.. {
            let far = ((r - 1).max(0) as f64) * self.grid.cell;
            let lower = self.min_len + self.g * far;
            let done = (0..2).all(|s| lower >= h[s] && far >= d[s]);
            if done || r > self.grid.span() {
                break;
            }
            self.grid.ring(ci, cj, r, |k| {
                let (a, b, l) = self.segs[k as usize];
                let s = usize::from(sides[k as usize]);
                let dist = point_segment_distance(p, a, b);
                h[s] = h[s].min(l + self.g * dist);
                d[s] = d[s].min(dist);
            });
        }
        let w = d[0] + d[1];
        if !(w.is_finite() && w > 0.0) {
            return h[0].min(h[1]);
        }
        (d[1] * h[0] + d[0] * h[1]) / w
    }

    fn at_min(&self, p: DVec2) -> f64 {
        let mut best = f64::INFINITY;
        let (ci, cj) = self.grid.ij(p);
        for r in 0i64.. {
            // Anything first met in ring r is at least (r - 1) buckets away.
            let lower = self.min_len + self.g * ((r - 1).max(0) as f64) * self.grid.cell;
            if lower >= best || r > self.grid.span() {
                break;
            }
            self.grid.ring(ci, cj, r, |k| {
                let (a, b, l) = self.segs[k as usize];
                best = best.min(l + self.g * point_segment_distance(p, a, b));
            });
        }
        best
    }
}

/// Buckets of axis-aligned boxes.
struct EdgeGrid {
    lo: DVec2,
    cell: f64,
    nx: i64,
    ny: i64,
    buckets: FastMap<(i64, i64), Vec<u32>>,
    /// For encroachment: (centre, radius²) of each segment's diametral circle.
    circles: Vec<(DVec2, f64)>,
    /// The segments' ends, for [`EdgeGrid::in_lens`].
    ends: Vec<(DVec2, DVec2)>,
}

impl EdgeGrid {
    fn new(boxes: impl Iterator<Item = (DVec2, DVec2)>) -> Self {
        let boxes: Vec<(DVec2, DVec2)> = boxes.collect();
        let corners: Vec<DVec2> = boxes.iter().flat_map(|b| [b.0, b.1]).collect();
        let (lo, hi) = bbox(&corners);
        let mean = boxes.iter().map(|b| (b.1 - b.0).max_element()).sum::<f64>()
            / boxes.len().max(1) as f64;
        let ext = (hi - lo).max_element();
        let cell = mean.max(ext / 2048.0).max(f64::MIN_POSITIVE);
        let mut g = EdgeGrid {
            lo,
            cell,
            nx: ((hi.x - lo.x) / cell).floor() as i64,
            ny: ((hi.y - lo.y) / cell).floor() as i64,
            buckets: FastMap::default(),
            circles: Vec::new(),
            ends: Vec::new(),
        };
        for (k, b) in boxes.iter().enumerate() {
            let (i0, j0) = g.ij(b.0);
            let (i1, j1) = g.ij(b.1);
            for i in i0..=i1 {
                for j in j0..=j1 {
                    g.buckets.entry((i, j)).or_default().push(k as u32);
                }
            }
        }
        g
    }

    fn diametral(points: &[DVec2], segments: &[[u32; 2]]) -> Self {
        let circles: Vec<(DVec2, f64)> = segments
            .iter()
            .map(|s| {
                let (a, b) = (points[s[0] as usize], points[s[1] as usize]);
                (0.5 * (a + b), 0.25 * (a - b).length_squared())
            })
            .collect();
        let mut g = EdgeGrid::new(circles.iter().map(|&(c, r2)| {
            let r = DVec2::splat(r2.sqrt());
            (c - r, c + r)
        }));
        g.circles = circles;
        g.ends = segments
            .iter()
            .map(|s| (points[s[0] as usize], points[s[1] as usize]))
            .collect();
        g
    }

    fn ij(&self, p: DVec2) -> (i64, i64) {
        let q = (p - self.lo) / self.cell;
        (
            (q.x.floor() as i64).clamp(-1, self.nx + 1),
            (q.y.floor() as i64).clamp(-1, self.ny + 1),
        )
    }

    fn span(&self) -> i64 {
        self.nx.max(self.ny) + 2
    }

    /// Calls `f` for every item in the buckets on the square ring at Chebyshev distance `r`
    /// from bucket (ci, cj). An item in several buckets is met more than once; the callers
    /// only take minima, which repeats do not change.
    fn ring(&self, ci: i64, cj: i64, r: i64, mut f: impl FnMut(u32)) {
        // Buckets exist only for indices in [-1, n + 1] ([`EdgeGrid::ij`] clamps there).
        let (i0, i1) = ((ci - r).max(-1), (ci + r).min(self.nx + 1));
        let (j0, j1) = ((cj - r).max(-1), (cj + r).min(self.ny + 1));
        let mut visit = |i: i64, j: i64| {
            if let Some(items) = self.buckets.get(&(i, j)) {
                items.iter().for_each(|&k| f(k));
            }
        };
        if r == 0 {
            visit(ci, cj);
            return;
        }
        for j in [cj - r, cj + r] {
            if (j0..=j1).contains(&j) {
                (i0..=i1).for_each(|i| visit(i, j));
            }
        }
        for i in [ci - r, ci + r] {
            if (i0..=i1).contains(&i) {
                ((cj - r + 1).max(j0)..=(cj + r - 1).min(j1)).for_each(|j| visit(i, j));
            }
        }
    }

    /// True when `p` lies inside some segment's diametral circle and that segment sees it
    /// under less than `angle` (radians) at one of its ends: the triangle of the segment and
    /// `p` would have an angle under `angle`.
    fn in_lens(&self, p: DVec2, angle: f64) -> bool {
        self.buckets.get(&self.ij(p)).is_some_and(|items| {
            items.iter().any(|&k| {
                let (c, r2) = self.circles[k as usize];
                if (p - c).length_squared() >= r2 {
                    return false;
                }
                let (a, b) = self.ends[k as usize];
                let at = |o: DVec2, q: DVec2| {
                    let (u, v) = (q - o, p - o);
                    u.perp_dot(v).abs().atan2(u.dot(v))
                };
                at(a, b).min(at(b, a)) < angle
            })
        })
    }

    /// True when `p` lies strictly inside some segment's diametral circle.
    fn encroached(&self, p: DVec2) -> bool {
        self.buckets.get(&self.ij(p)).is_some_and(|items| {
            items.iter().any(|&k| {
                let (c, r2) = self.circles[k as usize];
                (p - c).length_squared() < r2
            })
        })
    }
}

/// Appends `other`'s markers to `markers` (merged by name and dimension, tags kept unless
/// taken) and returns, per marker of `other`, its index in `markers`.
pub(crate) fn merge_markers(markers: &mut Vec<Marker>, other: &[Marker]) -> Vec<u32> {
    other
        .iter()
        .map(|m| {
            if let Some(i) = markers
                .iter()
                .position(|o| o.name == m.name && o.dim == m.dim)
            {
                return i as u32;
            }
            let tag = if markers.iter().any(|o| o.tag == m.tag) {
                markers.iter().map(|o| o.tag).max().unwrap_or(0) + 1
            } else {
                m.tag
            };
            markers.push(Marker {
                name: m.name.clone(),
                tag,
                dim: m.dim,
            });
            (markers.len() - 1) as u32
        })
        .collect()
}

/// The marker of the fill cells in `out` (an assembled step of dimension `out.dim`): the
/// background's first cell group (its name added to `out` if absent) or `fluid`, when
/// either input groups its cells; none when neither does.
pub(crate) fn fill_marker(out: &mut Mesh, meshes: [&Mesh; 2]) -> u32 {
    let dim = out.dim;
    let has_cell_marker = meshes.iter().any(|m| {
        m.cell_marker
            .iter()
            .any(|&c| m.markers.get(c as usize).is_some_and(|mk| mk.dim == dim))
    });
    if !has_cell_marker {
        return NO_MARKER;
    }
    let name = meshes[0]
        .markers
        .iter()
        .find(|m| m.dim == dim)
        .map_or("fluid".to_string(), |m| m.name.clone());
    out.marker_index(&name, dim)
}

/// Kept cells of both meshes plus the fill, with merged markers and the `origin` field, and
/// per output cell its source.
pub fn assemble(
    background: &Mesh,
    overset: &Mesh,
    blanked: &Blanked,
    hull: &Hull,
    fill: &Fill,
) -> (Mesh, Vec<CellSource>) {
    let tb = Topo::new(background, true);
    let to = Topo::new(overset, false);
    assemble_topo(background, overset, &tb, &to, blanked, hull, fill)
}

pub(crate) fn assemble_topo(
    bg: &Mesh,
    ov: &Mesh,
    tb: &Topo,
    to: &Topo,
    blanked: &Blanked,
    hull: &Hull,
    fill: &Fill,
) -> (Mesh, Vec<CellSource>) {
    assemble_topo_with(bg, ov, tb, to, blanked, hull, fill, None)
}

/// [`assemble_topo`] with a shared wall's zipper: the degenerated background wall edges and
/// the overset's shared edges of removed cells leave the boundary, the zipper edges join it
/// with the background wall's marker.
#[allow(clippy::too_many_arguments)]
pub(crate) fn assemble_topo_with(
    bg: &Mesh,
    ov: &Mesh,
    tb: &Topo,
    to: &Topo,
    blanked: &Blanked,
    hull: &Hull,
    fill: &Fill,
    zip: Option<&Zipper>,
) -> (Mesh, Vec<CellSource>) {
    let nb = bg.points.len();
    let no = ov.points.len();
    // Combined numbering: background, overset, Steiner points.
    // Combined numbering: background, overset, then the fill's own points (bare wall split
    // points and Steiner points) by their fill index.
    let fill_global = |v: u32| -> usize {
        match hull.global.get(v as usize) {
            Some(&g) if g != NO_GLOBAL => g as usize,
            _ => nb + no + v as usize,
        }
    };
    let total = nb + no + fill.points.len();
    let mut new_index = vec![u32::MAX; total];
    let mut points: Vec<DVec3> = Vec::new();
    let coord = |g: usize| -> DVec3 {
        if g < nb {
            bg.points[g]
        } else if g < nb + no {
            ov.points[g - nb]
        } else {
            fill.points[g - nb - no].extend(0.0)
        }
    };
    let mut map = |g: usize, points: &mut Vec<DVec3>| -> u32 {
        if new_index[g] == u32::MAX {
            new_index[g] = points.len() as u32;
            points.push(coord(g));
        }
        new_index[g]
    };

    let mut out = Mesh::new(2);
    out.markers = bg.markers.clone();
    let ov_marker = merge_markers(&mut out.markers, &ov.markers);
    let remap_marker = |m: u32, is_ov: bool| -> u32 {
        if m == NO_MARKER || !is_ov {
            m
        } else {
            ov_marker.get(m as usize).copied().unwrap_or(NO_MARKER)
        }
    };

    let mut origin = Vec::new();
    let mut sources = Vec::new();
    let mut buf = Vec::new();
    for (m, keep, off, is_ov) in [
        (bg, &blanked.background.keep, 0usize, false),
        (ov, &blanked.overset.keep, nb, true),
    ] {
        for (i, (kind, nodes)) in m.cells.iter().enumerate() {
            if !keep[i] {
                continue;
            }
            buf.clear();
            buf.extend(nodes.iter().map(|&n| map(n as usize + off, &mut points)));
            out.push_cell(kind, &buf, remap_marker(m.cell_marker[i], is_ov));
            origin.push(if is_ov { 1.0 } else { 0.0 });
            sources.push(if is_ov {
                CellSource::Overset(i as u32)
            } else {
                CellSource::Background(i as u32)
            });
        }
    }
    let fluid = fill_marker(&mut out, [bg, ov]);
    let splits: FastMap<EdgeKey, &[u32]> = hull
        .splits
        .iter()
        .map(|(k, c)| (*k, c.as_slice()))
        .collect();
    for (k, t) in fill.triangles.iter().enumerate() {
        let tri = t.map(|v| map(fill_global(v), &mut points));
        out.push_cell(CellKind::Triangle, &tri, fluid);
        origin.push(ORIGIN_FILL);
        sources.push(CellSource::Fill(k as u32));
    }
    for (m, t, off, is_ov) in [(bg, tb, 0usize, false), (ov, to, nb, true)] {
        for (i, (kind, nodes)) in m.boundary.iter().enumerate() {
            if kind != CellKind::Line || nodes.len() != 2 {
                continue;
            }
            let e = key(nodes[0], nodes[1]);
            let stays = t.roles.get(&e).is_some_and(|r| r.stays());
            if !stays {
                continue;
            }
            if let Some(z) = zip {
                let gone = if is_ov {
                    z.shared_overset.contains(&e) && !z.kept_overset.contains(&e)
                } else {
                    z.drop_background.contains(&e)
                };
                if gone {
                    continue;
                }
            }
            let (a, b) = (nodes[0] as usize + off, nodes[1] as usize + off);
            let marker = remap_marker(m.boundary_marker[i], is_ov);
            if let Some(chain) = splits.get(&key(a as u32, b as u32)) {
                push_split(&mut out, &new_index, chain, &fill_global, a < b, marker);
                continue;
            }
            if new_index[a] == u32::MAX || new_index[b] == u32::MAX {
                continue; // not reached by any output cell (cannot happen for a closed fill)
            }
            out.push_boundary(
                CellKind::Line,
                &[new_index[a], new_index[b]],
                remap_marker(m.boundary_marker[i], is_ov),
            );
        }
    }
    if let Some(z) = zip {
        for s in &z.segments {
            let (a, b) = (s[0] as usize, s[1] as usize);
            if let Some(chain) = splits.get(&key(s[0], s[1])) {
                // Fill on the right of a → b: the boundary edge runs b → a.
                push_split(&mut out, &new_index, chain, &fill_global, b < a, z.marker);
                continue;
            }
            if new_index[a] != u32::MAX && new_index[b] != u32::MAX {
                out.push_boundary(CellKind::Line, &[new_index[b], new_index[a]], z.marker);
            }
        }
    }
    out.points = points;
    out.cell_fields.push(Field {
        name: "origin".into(),
        components: 1,
        data: origin,
    });
    out.drop_unused_markers();
    (out, sources)
}

/// The output boundary edges of a split bare wall segment: `chain` (hull points, from the
/// end with the smaller combined index) forward when `forward`, else backward.
fn push_split(
    out: &mut Mesh,
    new_index: &[u32],
    chain: &[u32],
    fill_global: &dyn Fn(u32) -> usize,
    forward: bool,
    marker: u32,
) {
    let ids: Vec<u32> = chain.iter().map(|&v| new_index[fill_global(v)]).collect();
    if ids.contains(&u32::MAX) {
        return; // not reached by any output cell (cannot happen for a closed fill)
    }
    for w in ids.windows(2) {
        let e = if forward { [w[0], w[1]] } else { [w[1], w[0]] };
        out.push_boundary(CellKind::Line, &e, marker);
    }
}
