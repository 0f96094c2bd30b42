//! The step that mends one pair of meshes: blanking and clean-up (`holecut`), then the hull,
//! the constrained Delaunay fill and the assembly (`gapfill`), on the polygon-split inputs.

use std::borrow::Cow;

use glam::DVec2;

use crate::error::{Error, Result};
use crate::gapfill::{
    assemble_topo_with, fill, hull_topo_with, CellSource, Fill, FillOptions, FillStats, Hull,
    NO_GLOBAL,
};
use crate::geometry::{FastMap, FastSet};
use crate::holecut::{blank_topo, give_way_2d, Blanked, ComponentCut, Topo};
use crate::interface::HoleRegion;
use crate::kernels::Backend;
use crate::mesh::polysplit::{min_angle, split_polygons_with_stats};
use crate::mesh::validate::{BoundaryLoop, ValidationReport};
use crate::mesh::{validate, CellKind, Mesh};
use crate::sharedwall::plane::{zipper, zipper_min_angle, SharedWall};
use crate::sharedwall::{SharedWallReport, Winner};

/// Most fills of a step: the first and the refills after the clean-up gave way.
const MAX_FILL_ROUNDS: usize = 6;

/// A kept cell may give way for the fill's quality: a triangle (boundary-layer quads stay)
/// with no edge on a wall or the far field of its mesh (nor on a shared wall it wins).
fn may_give_way(m: &Mesh, t: &Topo, cut: &ComponentCut, c: usize) -> bool {
    cut.keep[c] && !t.protected[c] && m.cells.kind(c) == CellKind::Triangle
}

/// Kept cells that may never give way: quads and cells on a wall or the far field, per side.
fn fixed_kept(bg: &Mesh, ov: &Mesh, tb: &Topo, to: &Topo, b: &Blanked) -> [usize; 2] {
    [(bg, tb, &b.background), (ov, to, &b.overset)].map(|(m, t, cut)| {
        (0..m.cells.len())
            .filter(|&c| cut.keep[c] && (t.protected[c] || m.cells.kind(c) != CellKind::Triangle))
            .count()
    })
}

/// The kept cells that give way for the fill triangles under `limit` (degrees), worst first:
/// per triangle, the cells of one side around its hull vertices that [`may_give_way`] (the
/// background's when it has some there, else the overset's unless `background_only`). A
/// triangle whose cells meet those already picked is left for the next fill, so the cut
/// steps back one cell at a time at each place, not a whole front. Sorted per side.
#[allow(clippy::too_many_arguments)]
fn sliver_cells(
    bg: &Mesh,
    ov: &Mesh,
    tb: &Topo,
    to: &Topo,
    b: &Blanked,
    h: &Hull,
    f: &Fill,
    limit: f64,
    background_only: bool,
) -> [Vec<usize>; 2] {
    let nb = bg.points.len() as u32;
    let mut out: [Vec<usize>; 2] = [Vec::new(), Vec::new()];
    let mut taken: [FastSet<usize>; 2] = Default::default();
    for (_, k) in under_target(f, limit) {
        let mut mine: [Vec<usize>; 2] = [Vec::new(), Vec::new()];
        for &v in &f.triangles[k] {
            let Some(&g) = h.global.get(v as usize).filter(|&&g| g != NO_GLOBAL) else {
                continue;
            };
            let (side, m, t, cut, g) = if g < nb {
                (0, bg, tb, &b.background, g)
            } else {
                (1, ov, to, &b.overset, g - nb)
            };
            mine[side].extend(
                t.star(g)
                    .iter()
                    .map(|&c| c as usize)
                    .filter(|&c| may_give_way(m, t, cut, c)),
            );
        }
        let side = if !mine[0].is_empty() || background_only {
            0
        } else {
            1
        };
        let pick = &mine[side];
        if pick.is_empty() || pick.iter().any(|c| taken[side].contains(c)) {
            continue;
        }
        taken[side].extend(pick.iter().copied());
        out[side].extend(pick.iter().copied());
    }
    for o in &mut out {
        o.sort_unstable();
        o.dedup();
    }
    out
}

/// The fill triangles under `limit` (degrees): (angle, index), worst first.
fn under_target(f: &Fill, limit: f64) -> Vec<(f64, usize)> {
    let mut bad: Vec<(f64, usize)> = f
        .triangles
        .iter()
        .enumerate()
        .map(|(k, t)| {
            let [p, q, r] = t.map(|v| f.points[v as usize]);
            (min_angle(p, q, r).to_degrees(), k)
        })
        .filter(|&(a, _)| a < limit)
        .collect();
    bad.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
    bad
}

/// A fill's rank for the give-way (smaller is better): the larger smallest angle, then fewer
/// triangles under `limit` (one bad sliver is worse than a few near misses).
fn fill_score(f: &Fill, limit: f64) -> (f64, usize) {
    (-f.stats.min_angle_deg, under_target(f, limit).len())
}

/// Why a fill triangle is still under the guaranteed angle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum SliverCause {
    /// Its smallest angle is at a hull corner sharper than the guaranteed angle (the angle
    /// between two hull segments inside the gap): no point in the gap makes it better.
    HullCorner,
    /// The cells at its hull vertices may not give way (boundary-layer quads, cells on a
    /// wall or the far field, the winner's cells on a shared wall).
    FixedCells,
    /// Cells at its hull vertices may give way, but the refills after giving way were no
    /// better (or would have cost a quad or a wall cell), or the fills ran out.
    NoBetterFill,
}

/// A fill triangle under the guaranteed angle in the kept fill, with its cause.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct FillSliver {
    pub angle_deg: f64,
    /// Its centroid.
    pub at: [f64; 2],
    pub cause: SliverCause,
    /// The smallest hull corner at its vertices (degrees, inside the gap; 360 if none).
    pub hull_corner_deg: f64,
}

/// The fill triangles of `f` under `limit` (degrees) with their causes.
#[allow(clippy::too_many_arguments)]
fn slivers_left(
    bg: &Mesh,
    ov: &Mesh,
    tb: &Topo,
    to: &Topo,
    b: &Blanked,
    h: &Hull,
    f: &Fill,
    limit: f64,
) -> Vec<FillSliver> {
    let nb = bg.points.len() as u32;
    let movable = |v: u32| -> bool {
        let Some(&g) = h.global.get(v as usize).filter(|&&g| g != NO_GLOBAL) else {
            return false;
        };
        let (m, t, cut, g) = if g < nb {
            (bg, tb, &b.background, g)
        } else {
            (ov, to, &b.overset, g - nb)
        };
        t.star(g)
            .iter()
            .any(|&c| may_give_way(m, t, cut, c as usize))
    };
    // The angle inside the gap at each hull point between its segments (F on their right).
    let mut incoming: FastMap<u32, u32> = FastMap::default();
    for s in &h.segments {
        incoming.insert(s[1], s[0]);
    }
    let mut corner = vec![360.0f64; h.points.len()];
    for s in &h.segments {
        let (v, w) = (s[0], s[1]);
        if let Some(&u) = incoming.get(&v) {
            let p = h.points[v as usize];
            let (x, y) = (h.points[u as usize] - p, h.points[w as usize] - p);
            let a = x.perp_dot(y).atan2(x.dot(y)).to_degrees();
            let a = if a < 0.0 { a + 360.0 } else { a };
            corner[v as usize] = corner[v as usize].min(a);
        }
    }
    under_target(f, limit)
        .into_iter()
        .map(|(angle_deg, k)| {
            let t = f.triangles[k];
            let c = t
                .iter()
                .map(|&v| corner.get(v as usize).copied().unwrap_or(360.0))
                .fold(360.0, f64::min);
            let at = t.iter().map(|&v| f.points[v as usize]).sum::<DVec2>() / 3.0;
            FillSliver {
                angle_deg,
                at: at.to_array(),
                cause: if c < limit {
                    SliverCause::HullCorner
                } else if t.iter().any(|&v| movable(v)) {
                    SliverCause::NoBetterFill
                } else {
                    SliverCause::FixedCells
                },
                hull_corner_deg: c,
            }
        })
        .collect()
}

/// Everything a merge produced.
#[derive(Debug, Clone)]
pub struct MergeOutcome {
    pub mesh: Mesh,
    /// Per cell of `mesh`: the input cell or fill triangle it is.
    pub sources: Vec<CellSource>,
    pub blanked: Blanked,
    pub fill: FillStats,
    /// Polygons split into triangles and quads, per component (background, overset).
    pub polygons_split: [usize; 2],
    /// Interior points those splits added, per component (appended to its points).
    pub polygon_points_added: [usize; 2],
    /// The shared wall of the step, when the two share one.
    pub shared_wall: Option<SharedWallReport>,
    /// Its pieces for the debug dump, as placed: the winner's kept shared edges
    /// (`kept`), the loser's degenerated wall edges (`degenerated`) and the zipper edges.
    pub shared_wall_lines: Vec<(&'static str, [DVec2; 2])>,
    /// Fill triangles still under the guaranteed angle
    /// ([`FillOptions::guaranteed_angle_deg`]), worst first, with their causes.
    pub fill_slivers: Vec<FillSliver>,
    /// Seconds of the blanking by D and its clean-up sweeps (before any give-way round):
    /// what an overset connectivity library's blanking rate is compared with.
    pub blank_seconds: f64,
}

/// Blanking, clean-up, hull, fill and assembly for one background and one overset mesh.
/// Polygonal cells are split first ([`split_polygons_with_stats`]); cell indices in the returned
/// [`Blanked`] refer to the split meshes. Each input must pass [`validate`] (the error names
/// the component and its first finding).
pub fn merge_pair(
    background: &Mesh,
    overset: &Mesh,
    d: &HoleRegion,
    opts: &FillOptions,
    backend: Backend,
) -> Result<MergeOutcome> {
    merge_pair_shared(background, overset, d, opts, backend, None)
}

/// [`merge_pair`] with the shared wall of the two meshes (found by
/// [`crate::sharedwall::plane::find`] on the same meshes): the winner's shared edges are
/// wall, the loser's wall under the winner's is degenerated and the hems are zipped.
pub fn merge_pair_shared(
    background: &Mesh,
    overset: &Mesh,
    d: &HoleRegion,
    opts: &FillOptions,
    backend: Backend,
    shared: Option<&SharedWall>,
) -> Result<MergeOutcome> {
    for (m, name) in [(background, "background"), (overset, "overset")] {
        if m.dim != 2 {
            return Err(Error::InvalidMesh(format!(
                "{name}: a {}D mesh; the 2D merge needs 2D meshes",
                m.dim
            )));
        }
    }
    let reports = [validate(background), validate(overset)];
    merge_pair_validated(background, overset, reports, d, opts, backend, shared)
}

/// [`merge_pair_shared`] with the two meshes' validation reports already made (the step
/// driver validates each mesh once for the shared-wall search and the merge).
pub(crate) fn merge_pair_validated(
    background: &Mesh,
    overset: &Mesh,
    reports: [ValidationReport; 2],
    d: &HoleRegion,
    opts: &FillOptions,
    backend: Backend,
    shared: Option<&SharedWall>,
) -> Result<MergeOutcome> {
    let mut split = [0usize; 2];
    let mut added = [0usize; 2];
    let mut meshes = Vec::with_capacity(2);
    for (k, ((m, name), report)) in [(background, "background"), (overset, "overset")]
        .into_iter()
        .zip(reports)
        .enumerate()
    {
        if m.dim != 2 {
            return Err(Error::InvalidMesh(format!(
                "{name}: a {}D mesh; the 2D merge needs 2D meshes",
                m.dim
            )));
        }
        if let Some(f) = report.findings.first() {
            return Err(Error::InvalidMesh(format!(
                "{name}: {} problem(s), first: {:?}: {}",
                report.findings.len(),
                f.kind,
                f.message
            )));
        }
        if let Some(i) = m
            .cells
            .kinds()
            .iter()
            .position(|k| !matches!(k, CellKind::Triangle | CellKind::Quad | CellKind::Polygon))
        {
            return Err(Error::InvalidMesh(format!(
                "{name}: cell {i} is a {}, not a triangle, quad or polygon",
                m.cells.kind(i).name()
            )));
        }
        if m.cells.kinds().contains(&CellKind::Polygon) {
            let (s, n) = split_polygons_with_stats(m)
                .map_err(|e| Error::InvalidMesh(format!("{name}: {e}")))?;
            split[k] = n.polygons;
            added[k] = n.steiner_points;
            meshes.push((Cow::Owned(s), None));
        } else {
            // Nothing to split: the mesh is used as it is, and so is its report's loops.
            meshes.push((Cow::Borrowed(m), Some(report.loops)));
        }
    }
    let [(bg, lb), (ov, lo)] = <[_; 2]>::try_from(meshes).expect("two components");
    let topo = |m: &Mesh, loops: Option<Vec<BoundaryLoop>>, is_bg: bool| match loops {
        Some(l) => Topo::with_loops(m, is_bg, &l),
        None => Topo::new(m, is_bg),
    };
    let (bg, ov) = (bg.as_ref(), ov.as_ref());
    let mut tb = topo(bg, lb, true);
    let mut to = topo(ov, lo, false);
    let report = shared.map(|s| s.report.clone());
    let shared = shared.filter(|s| s.winner == Winner::Overset);
    if let Some(s) = shared {
        to.share_walls(ov, &s.overset_edges, true);
        tb.share_walls(bg, &s.background_edges, false);
    }
    let clock = std::time::Instant::now();
    let mut blanked = blank_topo(bg, ov, &tb, &to, d, &opts.cleanup);
    let blank_seconds = clock.elapsed().as_secs_f64();
    if blanked.overset.kept() == 0 {
        return Err(Error::InvalidMesh(
            "overset: no cell lies inside the hole-cutting region D (do the components \
             overlap?)"
                .into(),
        ));
    }
    let mut zip = shared
        .map(|s| zipper(bg, ov, &tb, &to, &blanked, s))
        .transpose()?;
    let mut h = hull_topo_with(bg, ov, &tb, &to, &blanked, zip.as_ref());
    let mut f = fill(&h, opts, backend)?;
    // Where the hull forces fill triangles under the guaranteed angle (a corner of kept
    // cells, a cut boundary layer's steps beside a shared wall), the clean-up gives way there
    // and the gap is refilled; the best fill is kept. Never a boundary-layer quad or a cell
    // on a wall: a trial whose sweep would cost one ends the search, and beside a shared
    // wall the winner keeps every cell.
    let limit = opts.guaranteed_angle_deg();
    let fixed = fixed_kept(bg, ov, &tb, &to, &blanked);
    let mut trial = blanked.clone();
    let mut ft = f.clone();
    let mut ht = h.clone();
    for _ in 1..MAX_FILL_ROUNDS {
        if ft.stats.min_angle_deg >= limit {
            break;
        }
        let pick = sliver_cells(bg, ov, &tb, &to, &trial, &ht, &ft, limit, shared.is_some());
        if (pick[0].is_empty() && pick[1].is_empty())
            || give_way_2d(bg, ov, &tb, &to, &mut trial, &pick, &opts.cleanup) == 0
            || fixed_kept(bg, ov, &tb, &to, &trial) != fixed
            || (shared.is_some() && trial.overset != blanked.overset)
        {
            break;
        }
        let z = match shared
            .map(|s| zipper(bg, ov, &tb, &to, &trial, s))
            .transpose()
        {
            Ok(z) => z,
            Err(_) => break,
        };
        ht = hull_topo_with(bg, ov, &tb, &to, &trial, z.as_ref());
        let Ok(f2) = fill(&ht, opts, backend) else {
            break;
        };
        ft = f2;
        if fill_score(&ft, limit) < fill_score(&f, limit) {
            (blanked, zip, h, f) = (trial.clone(), z, ht.clone(), ft.clone());
        }
    }
    let fill_slivers = slivers_left(bg, ov, &tb, &to, &blanked, &h, &f, limit);
    let (mesh, sources) = assemble_topo_with(bg, ov, &tb, &to, &blanked, &h, &f, zip.as_ref());
    let shared_wall = report.map(|mut r| {
        // The background wins: the overset's shared edges stayed fringe, its cells on them
        // are blanked and the background's wall is kept whole.
        r.kept_length = r.background_length;
        r.degenerated_length = r.overset_length;
        if let Some(z) = &zip {
            r.kept_length = z.kept_length;
            r.degenerated_length = z.degenerated_length;
            r.zipper_length = z.zipper_length;
            r.zipper_edges = z.segments.len();
            r.zipper_min_angle_deg = zipper_min_angle(z, &h, &f.points, &f.triangles);
        }
        r
    });
    let mut shared_wall_lines = Vec::new();
    if let Some(z) = &zip {
        let nb = bg.points.len() as u32;
        let at = |v: u32| {
            if v < nb {
                tb.pts[v as usize]
            } else {
                to.pts[(v - nb) as usize]
            }
        };
        let mut sorted = |set: &crate::geometry::FastSet<crate::geometry::EdgeKey>,
                          what: &'static str,
                          pts: &[DVec2]| {
            let mut v: Vec<_> = set.iter().copied().collect();
            v.sort_unstable();
            for (a, b) in v {
                shared_wall_lines.push((what, [pts[a as usize], pts[b as usize]]));
            }
        };
        sorted(&z.kept_overset, "kept", &to.pts);
        sorted(&z.drop_background, "degenerated", &tb.pts);
        for s in &z.segments {
            shared_wall_lines.push(("zipper", [at(s[0]), at(s[1])]));
        }
    }
    Ok(MergeOutcome {
        mesh,
        sources,
        blanked,
        fill: f.stats,
        polygons_split: split,
        polygon_points_added: added,
        shared_wall,
        shared_wall_lines,
        fill_slivers,
        blank_seconds,
    })
}
