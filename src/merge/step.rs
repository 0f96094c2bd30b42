//! The step that mends one pair of meshes: blanking and clean-up (`holecut`), then the hull,
//! the constrained Delaunay fill and the assembly (`gapfill`), on the polygon-split inputs.

use std::borrow::Cow;

use glam::DVec2;

use crate::error::{Error, Result};
use crate::gapfill::{
    assemble_topo_with, fill, hull_topo_with, CellSource, FillOptions, FillStats,
};
use crate::holecut::{blank_topo, give_way_2d, Blanked, Topo};
use crate::interface::HoleRegion;
use crate::kernels::Backend;
use crate::mesh::polysplit::split_polygons_with_stats;
use crate::mesh::validate::BoundaryLoop;
use crate::mesh::{validate, CellKind, Mesh};
use crate::sharedwall::plane::{zipper, zipper_min_angle, SharedWall};
use crate::sharedwall::{SharedWallReport, Winner};

/// Fill triangles below this fraction of the target smallest angle make the background give
/// way beside a shared wall.
const SLIVER_FRACTION: f64 = 0.75;

/// Most fills of a step with a shared wall: the first and the refills after giving way.
const MAX_FILL_ROUNDS: usize = 6;

/// The kept background cells, not on a wall or the far field, around the background hull
/// vertices of the worst fill triangle under `limit` (degrees) that has some. Sorted. One
/// sliver at a time: the cut boundary layer steps back one cell, not a whole front.
fn sliver_cells(
    tb: &Topo,
    b: &Blanked,
    h: &crate::gapfill::Hull,
    f: &crate::gapfill::Fill,
    limit: f64,
    nb: u32,
) -> Vec<usize> {
    let mut bad: Vec<(f64, usize)> = f
        .triangles
        .iter()
        .enumerate()
        .map(|(k, t)| {
            let [p, q, r] = t.map(|v| f.points[v as usize]);
            (crate::mesh::polysplit::min_angle(p, q, r).to_degrees(), k)
        })
        .filter(|&(a, _)| a < limit)
        .collect();
    bad.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
    // The worst sliver whose background vertices have cells that may go.
    for (_, k) in bad {
        let mut out = Vec::new();
        for &v in &f.triangles[k] {
            let Some(&g) = h.global.get(v as usize) else {
                continue;
            };
            if g < nb {
                out.extend(
                    tb.star(g)
                        .iter()
                        .map(|&c| c as usize)
                        .filter(|&c| b.background.keep[c] && !tb.protected[c]),
                );
            }
        }
        if !out.is_empty() {
            out.sort_unstable();
            out.dedup();
            return out;
        }
    }
    Vec::new()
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
    let mut split = [0usize; 2];
    let mut added = [0usize; 2];
    let mut meshes = Vec::with_capacity(2);
    for (k, (m, name)) in [(background, "background"), (overset, "overset")]
        .into_iter()
        .enumerate()
    {
        if m.dim != 2 {
            return Err(Error::InvalidMesh(format!(
                "{name}: a {}D mesh; the 2D merge needs 2D meshes",
                m.dim
            )));
        }
        let report = validate(m);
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
    let mut blanked = blank_topo(bg, ov, &tb, &to, d, &opts.cleanup);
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
    if let Some(s) = shared {
        // Beside a shared wall the background's cut boundary layer meets the fill in steps
        // its kept cells force slivers at; it gives way (never the winner's cells), and the
        // best fill is kept.
        let mut trial = blanked.clone();
        let limit = SLIVER_FRACTION * opts.min_angle_deg;
        let (mut ht, mut ft) = (h.clone(), f.clone());
        for _ in 1..MAX_FILL_ROUNDS {
            if f.stats.min_angle_deg >= limit {
                break;
            }
            let pick = sliver_cells(&tb, &trial, &ht, &ft, limit, bg.points.len() as u32);
            if pick.is_empty()
                || give_way_2d(bg, ov, &tb, &to, &mut trial, &pick, &opts.cleanup) == 0
                || trial.overset != blanked.overset
            {
                break;
            }
            let Ok(z) = zipper(bg, ov, &tb, &to, &trial, s) else {
                break;
            };
            ht = hull_topo_with(bg, ov, &tb, &to, &trial, Some(&z));
            let Ok(f2) = fill(&ht, opts, backend) else {
                break;
            };
            ft = f2;
            if ft.stats.min_angle_deg > f.stats.min_angle_deg {
                (blanked, zip, h, f) = (trial.clone(), Some(z), ht.clone(), ft.clone());
            }
        }
    }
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
    })
}
