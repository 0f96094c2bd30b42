//! The step that mends one pair of meshes: blanking and clean-up (`holecut`), then the hull,
//! the constrained Delaunay fill and the assembly (`gapfill`), on the polygon-split inputs.

use std::borrow::Cow;

use crate::error::{Error, Result};
use crate::gapfill::{assemble_topo, fill, hull_topo, CellSource, FillOptions, FillStats};
use crate::holecut::{blank_topo, Blanked, Topo};
use crate::interface::HoleRegion;
use crate::kernels::Backend;
use crate::mesh::polysplit::split_polygons_with_stats;
use crate::mesh::validate::BoundaryLoop;
use crate::mesh::{validate, CellKind, Mesh};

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
    let tb = topo(bg, lb, true);
    let to = topo(ov, lo, false);
    let blanked = blank_topo(bg, ov, &tb, &to, d, &opts.cleanup);
    if blanked.overset.kept() == 0 {
        return Err(Error::InvalidMesh(
            "overset: no cell lies inside the hole-cutting region D (do the components \
             overlap?)"
                .into(),
        ));
    }
    let h = hull_topo(bg, ov, &tb, &to, &blanked);
    let f = fill(&h, opts, backend)?;
    let (mesh, sources) = assemble_topo(bg, ov, &tb, &to, &blanked, &h, &f);
    Ok(MergeOutcome {
        mesh,
        sources,
        blanked,
        fill: f.stats,
        polygons_split: split,
        polygon_points_added: added,
    })
}
