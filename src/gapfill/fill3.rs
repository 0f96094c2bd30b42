//! 3D gap filling (thesis §2.2.1.3): the hull between the two blanked volume meshes, the hull
//! adjustment that lets its quads meet tetrahedra conformally, the TetGen fill and the
//! assembly into one conformal mixed mesh.
//!
//! **Hull.** Every face of a kept cell that no other kept cell of its mesh shares and that is
//! not a wall (an inner boundary shell of either mesh) or the background's far field (its
//! outermost shell), oriented as the cell's outward face; plus every wall / far-field face
//! whose own cell was removed, reversed. Every hull face is thus oriented with its
//! right-hand normal pointing into the gap. The overset's outermost shell is its fringe:
//! its faces are hull faces where their cell is kept, and vanish where it is removed.
//!
//! **Hull adjustment.** A pyramid is erected on every hull quad, apex at the quad centre
//! moved into the gap along the quad's normal by `pyramid_height` × the quad's size
//! (√area). The height is reduced (× 0.85 a round, down to 1/20 of the request) for a pyramid
//! that fails the DLR-TAU check ([`tau_min_volume`]), whose apex comes closer to another hull
//! point or apex than its own height, or one of whose triangles makes with a neighbouring hull
//! triangle a gap angle below [`MIN_GAP_ANGLE_DEG`] (neighbouring pyramids on a concave edge
//! would otherwise cross). The pyramid's four triangles replace the quad on the hull, so the
//! surface TetGen meets is triangles only. For the record the thesis's alternative (each hull
//! hexahedron split into six pyramids around its centre) is measured too, see [`Fill3Stats`].
//!
//! **Fill.** The hull triangles are a PLC (each its own facet, distinct markers so TetGen
//! merges none), meshed with `p q<ratio>/<dihedral> Y m A`: `Y` puts no Steiner point on
//! the hull (the fill stays conformal with the kept cells), `m` grades the sizes from the
//! point sizes, which are the mean length of each point's hull edges, limited to grow by at
//! most `grading` × the distance along the hull. Kept cells are made holes (a kept cell's
//! centroid per connected hull component); a region seed next to each hull component on the
//! gap side marks the gap, and only tetrahedra of that region are kept, so a body whose wall
//! bounds the gap needs no hole point (which could be misplaced in a thin body).
//!
//! **Quality.** TetGen's Steiner points and the apexes are then moved to remove slivers
//! ([`smooth_free_points`]), and a sliver with nothing to move gets its flattest interior
//! edge split by a new point ([`split_sliver_edges`]); every tetrahedron still under
//! [`Fill3Options::sliver_target_deg`] is diagnosed ([`Sliver3`]: the hull configuration that
//! forces it and the kept cells shaping it), as is any concave pyramid, so the driver's
//! clean-up can give way there (`merge::solid`).
//!
//! **Refill.** After the clean-up gave way, [`refill_gap3`] keeps the previous fill away from
//! the change and meshes only a cavity around it (`local`), falling back to a full fill when
//! that fails.

use std::collections::HashMap;

use glam::DVec3;
use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::gapfill::{fill_marker, merge_markers, CellSource, ORIGIN_FILL};
use crate::holecut::blank3::Topo3;
use crate::kernels::{Backend, Facet, Plc, RegionSeed};
use crate::mesh::validate::tau::tau_worst_sub_tet;
use crate::mesh::{solid_signed_volume, CellKind, Field, Mesh, NO_MARKER};
use crate::quality::solid_dihedral_range;

mod local;

type FastMap<K, V> = HashMap<K, V, foldhash::fast::FixedState>;

/// Two hull triangles sharing an edge must leave at least this angle (degrees) of gap between
/// them; pyramids are lowered until they do.
pub const MIN_GAP_ANGLE_DEG: f64 = 15.0;

/// Parameters of the 3D gap fill.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fill3Options {
    /// TetGen's radius-edge ratio bound (first value of `q`).
    pub radius_edge: f64,
    /// TetGen's minimum dihedral angle bound in degrees (second value of `q`).
    pub min_dihedral_deg: f64,
    /// Largest growth of the size target per unit length along the hull (a Lipschitz bound
    /// on the point sizes TetGen interpolates into the gap).
    pub grading: f64,
    /// Requested pyramid apex height as a fraction of the quad's size (√area).
    pub pyramid_height: f64,
    /// Fill tetrahedra with a smaller dihedral angle (degrees) are diagnosed: each is
    /// reported as a [`Sliver3`] naming the hull configuration that forces it and the kept
    /// cells whose removal would open it (the driver's clean-up gives way there).
    pub sliver_target_deg: f64,
}

impl Default for Fill3Options {
    fn default() -> Self {
        Fill3Options {
            radius_edge: 1.4,
            min_dihedral_deg: 18.0,
            grading: 0.3,
            pyramid_height: 0.5,
            sliver_target_deg: 12.0,
        }
    }
}

/// What the 3D fill did and how good it is.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct Fill3Stats {
    /// Hull faces before adjustment (triangles and quads).
    pub hull_faces: usize,
    pub hull_quads: usize,
    /// Hull faces that are walls / far field of removed cells.
    pub hull_boundary_faces: usize,
    /// Pyramids erected (one per hull quad).
    pub pyramids: usize,
    /// Pyramids whose height had to be reduced below the requested one.
    pub pyramids_lowered: usize,
    /// Smallest apex height over the pyramids, as a fraction of the quad size.
    pub min_pyramid_height: f64,
    /// Largest dihedral angle of a pyramid (degrees, as `overmend check` measures it; above
    /// 180° the pyramid is concave at an edge, which a hull quad warped more than the
    /// pyramid's height can absorb makes) and how many pyramids are concave.
    pub max_pyramid_dihedral_deg: f64,
    pub pyramids_concave: usize,
    /// Lowering steps (one pyramid, one round) and their causes: the pyramid failed the TAU
    /// check, made a gap angle below [`MIN_GAP_ANGLE_DEG`] with a neighbouring hull triangle,
    /// or its apex came closer than its height to another hull point or apex.
    pub lowered_for_tau: usize,
    pub lowered_for_gap_angle: usize,
    pub lowered_for_proximity: usize,
    /// Fill tetrahedra.
    pub tetrahedra: usize,
    /// Points TetGen added (all strictly inside the gap).
    pub steiner_points: usize,
    /// Dihedral angle range over the fill tetrahedra (degrees).
    pub min_dihedral_deg: f64,
    pub max_dihedral_deg: f64,
    /// Largest volume ratio between face neighbours, over the hull (kept cell against fill
    /// cell) and within the fill (tetrahedra and pyramids); `max_volume_ratio` is the larger.
    pub max_volume_ratio: f64,
    pub max_volume_ratio_hull: f64,
    pub max_volume_ratio_fill: f64,
    /// Fill cells (tetrahedra and pyramids) failing the DLR-TAU check (should be 0; the kept
    /// cells are input cells, checked when their component was prepared).
    pub tau_failures: usize,
    /// Erected pyramids failing the TAU check at the requested height (before lowering).
    pub pyramid_tau_failures_requested: usize,
    /// Erected pyramids failing the TAU check as built (0 unless lowering gave up).
    pub pyramid_tau_failures: usize,
    /// Worst erected pyramid: its smallest TAU sub-tetrahedron volume / its volume.
    pub pyramid_worst_tau_ratio: f64,
    /// Fill tetrahedra under [`Fill3Options::sliver_target_deg`] (degrees), by cause.
    pub sliver_target_deg: f64,
    pub slivers: usize,
    pub slivers_sharp_hull_edge: usize,
    pub slivers_hull_point_near_facet: usize,
    pub slivers_hull_edges_close: usize,
    pub slivers_thin_hull_triangle: usize,
    pub slivers_interior: usize,
    /// Steiner points and apexes moved by the sliver smoothing ([`smooth_free_points`]), and
    /// interior edges of slivers split by a new point ([`split_sliver_edges`]); for a local
    /// refill, those of its cavity.
    pub smoothed_points: usize,
    pub split_edges: usize,
    /// Kept cells the driver's clean-up removed for fill quality (slivers and concave
    /// pyramids forced by the hull), and the fills it took (1: the first fill was good).
    pub removed_for_quality: usize,
    pub fill_rounds: usize,
    /// Of the refills, those made locally (only a cavity around the hull's change meshed
    /// anew, [`refill_gap3`]) and those that fell back to a full fill.
    pub local_refills: usize,
    pub local_refill_fallbacks: usize,
    /// Tetrahedra the local refill that made this fill meshed anew (its cavity's; 0 for a
    /// full fill).
    pub refilled_tetrahedra: usize,
    /// Thesis's alternative, measured on every kept hexahedron with a hull quad: the
    /// hexahedron split into six pyramids around its centre (mean of its vertices).
    pub thesis_hexahedra: usize,
    pub thesis_pyramids: usize,
    /// Pyramids of that split failing the TAU check, all of them and those on a hull quad.
    pub thesis_pyramid_tau_failures: usize,
    pub thesis_boundary_pyramid_tau_failures: usize,
    /// Hexahedra with at least one failing pyramid.
    pub thesis_hexahedra_failing: usize,
    /// Worst pyramid of the split: smallest TAU sub-tetrahedron volume / its volume.
    pub thesis_worst_tau_ratio: f64,
}

/// What forces a fill cell below the quality target. TetGen keeps the hull triangles
/// exactly, so a sliver next to the hull is almost always made by the hull itself.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, serde::Serialize)]
pub enum SliverCause {
    /// Two hull triangles of the tetrahedron meet at a sharp gap angle along their common
    /// edge (the hull folds into the gap there); the tetrahedron's dihedral angle at that
    /// edge is the gap angle.
    SharpHullEdge,
    /// One face of the tetrahedron is a hull triangle and its fourth vertex, a hull point or
    /// pyramid apex, lies close to that triangle's plane (a hull vertex poking into the gap,
    /// or an apex too close to another hull facet).
    HullPointNearFacet,
    /// The four vertices are hull points or apexes with no hull face among them: two hull
    /// edges pass close to each other across a gap thinner than the hull edges are long.
    HullEdgesClose,
    /// The tetrahedron shares an edge with a hull triangle whose smallest angle is under the
    /// target: TetGen may not split the triangle (`Y`), and every tetrahedron on a thin
    /// triangle is thin (typically a stretched prism layer's top laid bare by D).
    ThinHullTriangle,
    /// A Steiner point is involved: a quality failure of TetGen itself next to the hull.
    Interior,
    /// A pyramid on a hull quad warped more than its apex height absorbs (a dihedral angle
    /// above 180°).
    ConcavePyramid,
}

impl SliverCause {
    /// What the cause means, for the summary.
    pub fn describe(self) -> &'static str {
        match self {
            SliverCause::SharpHullEdge => "two hull faces meet at a sharp gap angle",
            SliverCause::HullPointNearFacet => "a hull vertex or apex close to a hull facet",
            SliverCause::HullEdgesClose => "two hull edges close across a thin gap",
            SliverCause::ThinHullTriangle => {
                "on a thin hull triangle (a kept cell's face TetGen may not split)"
            }
            SliverCause::Interior => {
                "a Steiner point next to the hull the smoothing could not move"
            }
            SliverCause::ConcavePyramid => "a concave pyramid on a warped hull quad",
        }
    }
}

/// One fill cell under the quality target, with the kept cells that force it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Sliver3 {
    /// Centroid of the cell.
    pub location: [f64; 3],
    /// Its smallest dihedral angle (a tetrahedron), or its largest (a concave pyramid).
    pub dihedral_deg: f64,
    pub cause: SliverCause,
    /// Kept cells (0 background / 1 overset, input cell) whose hull faces shape the cell
    /// (those it stands on, or that share an edge with it), sorted; removing one moves the
    /// hull there.
    pub cells: Vec<(usize, u32)>,
    /// Every kept cell with a hull face at one of the cell's vertices, sorted: where the
    /// other side may give way instead.
    #[serde(skip)]
    pub around: Vec<(usize, u32)>,
}

/// The merged mesh of [`merge_pair3`].
#[derive(Debug, Clone)]
pub struct Merged3 {
    pub mesh: Mesh,
    /// Per output cell: kept background / overset cell (input numbering), or fill cell
    /// (`Fill(k)`: pyramids first, k < `stats.pyramids`, then the tetrahedra).
    pub sources: Vec<CellSource>,
    pub stats: Fill3Stats,
    /// Fill cells under [`Fill3Options::sliver_target_deg`] and concave pyramids, worst
    /// first.
    pub slivers: Vec<Sliver3>,
}

/// The DLR-TAU check's smallest sub-tetrahedron volume of one cell (positive: it passes),
/// from [`tau_worst_sub_tet`], the check `validate` runs.
fn tau_min_volume(kind: CellKind, nodes: &[u32], points: &[DVec3]) -> f64 {
    tau_worst_sub_tet(kind, nodes, points).map_or(f64::INFINITY, |t| t.volume)
}

/// Sorted vertex key of a triangle or quad face (triangles padded with `u32::MAX`).
type FaceKey = [u32; 4];

fn face_key(nodes: &[u32]) -> FaceKey {
    let mut k = [u32::MAX; 4];
    k[..nodes.len()].copy_from_slice(nodes);
    k.sort_unstable();
    k
}

fn edge_key(a: u32, b: u32) -> (u32, u32) {
    (a.min(b), a.max(b))
}

/// The triangles at each edge (sorted vertex pair) of `tris`, in triangle order.
fn edge_triangles(tris: &[[u32; 3]]) -> FastMap<(u32, u32), Vec<u32>> {
    let mut out: FastMap<(u32, u32), Vec<u32>> = FastMap::default();
    for (t, tri) in tris.iter().enumerate() {
        for i in 0..3 {
            out.entry(edge_key(tri[i], tri[(i + 1) % 3]))
                .or_default()
                .push(t as u32);
        }
    }
    out
}

/// PLC facets of hull triangles, each its own facet, marked by its index + 1 (TetGen's
/// markers start at 1).
fn triangle_facets(tris: &[[u32; 3]]) -> Vec<Facet> {
    tris.iter()
        .enumerate()
        .map(|(t, tri)| Facet {
            polygons: vec![tri.to_vec()],
            holes: vec![],
            marker: t as i32 + 1,
        })
        .collect()
}

/// One face of the hull, nodes in the combined numbering (background points, then overset
/// points offset by the background's count), normal into the gap.
#[derive(Debug, Clone, PartialEq)]
struct HullFace {
    nodes: Vec<u32>,
    /// The kept cell it bounds: (0 background / 1 overset, cell), or `None` for a wall /
    /// far-field face of a removed cell.
    kept: Option<(usize, u32)>,
}

/// Merges the kept cells of two 3D meshes (positively oriented, world coordinates) and fills
/// the gap between them: hull, pyramids on the hull's quads, TetGen fill, assembly. The kept
/// sets must be separated by a gap about one cell wide with closed manifold hulls.
pub fn merge_pair3(
    background: &Mesh,
    bg_keep: &[bool],
    overset: &Mesh,
    ov_keep: &[bool],
    opts: &Fill3Options,
    backend: Backend,
) -> Result<Merged3> {
    let tb = Topo3::new(background, true, "background").map_err(Error::InvalidMesh)?;
    let to = Topo3::new(overset, false, "overset").map_err(Error::InvalidMesh)?;
    merge_pair3_with(&tb, bg_keep, &to, ov_keep, opts, backend)
}

/// [`merge_pair3`] on the topologies the blanking built
/// ([`crate::holecut::blank3::blank3_with`]): [`fill_gap3`], then [`assemble3`].
pub fn merge_pair3_with(
    tb: &Topo3,
    bg_keep: &[bool],
    to: &Topo3,
    ov_keep: &[bool],
    opts: &Fill3Options,
    backend: Backend,
) -> Result<Merged3> {
    merge_pair3_shared(tb, bg_keep, to, ov_keep, opts, backend, None)
}

/// What a shared wall changes in the 3D fill ([`crate::sharedwall::space`]).
#[derive(Debug, Clone, Default)]
pub struct SharedFill3 {
    /// Per mesh (background, overset): boundary face slots that vanish where their cell is
    /// removed (neither hull face nor output boundary): the loser's degenerated wall, the
    /// winner's shared faces outside its kept wall.
    pub drop: [crate::geometry::FastSet<usize>; 2],
    /// Zipper triangles in the combined numbering (background points, then overset points
    /// offset by the background's count), normal into the fluid: hull faces of no kept
    /// cell, and output wall.
    pub zipper: Vec<[u32; 3]>,
    /// The background wall's marker, given to the zipper triangles.
    pub marker: u32,
}

/// [`merge_pair3_with`] with a shared wall's degenerated faces and zipper.
#[allow(clippy::too_many_arguments)]
pub fn merge_pair3_shared(
    tb: &Topo3,
    bg_keep: &[bool],
    to: &Topo3,
    ov_keep: &[bool],
    opts: &Fill3Options,
    backend: Backend,
    shared: Option<&SharedFill3>,
) -> Result<Merged3> {
    let gap = fill_gap3(tb, bg_keep, to, ov_keep, opts, backend, shared)?;
    Ok(assemble3(tb, bg_keep, to, ov_keep, gap, shared))
}

/// The fill of a gap before it is assembled with the kept cells ([`fill_gap3`]): enough to
/// judge it (statistics, slivers) without building the merged mesh, so the clean-up can
/// try several and assemble only the one it keeps.
#[derive(Debug, Clone)]
pub struct GapFill3 {
    /// Fill points: the hull's points (`global`, combined numbering) first, then the
    /// pyramid apexes and TetGen's Steiner points.
    points: Vec<DVec3>,
    global: Vec<u32>,
    pyramids: Vec<[u32; 5]>,
    tets: Vec<[u32; 4]>,
    /// What a local refill ([`refill_gap3`]) reuses: the hull the fill was made on, the hull
    /// face under each pyramid, each pyramid's apex height and how it was lowered.
    hull: Vec<HullFace>,
    quads: Vec<usize>,
    heights: Vec<f64>,
    records: Vec<PyramidRecord>,
    /// The tetrahedra under the sliver target, which a refill meshes anew too.
    sliver_tets: Vec<u32>,
    /// Statistics so far: everything but the neighbour volume ratios and the TAU failures,
    /// which [`assemble3`] adds from the merged mesh.
    pub stats: Fill3Stats,
    /// As [`Merged3::slivers`].
    pub slivers: Vec<Sliver3>,
}

/// How one pyramid's height was found, kept with the pyramid so that a refill that keeps it
/// still counts it in the statistics.
#[derive(Debug, Clone, Copy, Default)]
struct PyramidRecord {
    /// It failed the TAU check at the requested height.
    tau_failed_requested: bool,
    /// Lowering steps for the TAU check, a gap angle, an apex's proximity.
    lowered: [u32; 3],
}

/// The gap between the kept cells of two 3D meshes filled: hull, pyramids on the hull's
/// quads, TetGen fill, smoothing; [`assemble3`] with the same keep flags and shared wall
/// builds the mesh.
#[allow(clippy::too_many_arguments)]
pub fn fill_gap3(
    tb: &Topo3,
    bg_keep: &[bool],
    to: &Topo3,
    ov_keep: &[bool],
    opts: &Fill3Options,
    backend: Backend,
    shared: Option<&SharedFill3>,
) -> Result<GapFill3> {
    let topo = [tb, to];
    let keeps = [bg_keep, ov_keep];
    let (hull, boundary_faces) = build_hull(topo, keeps, opts, shared)?;
    let meshes = [tb.mesh(), to.mesh()];
    let h = HullPlc::new(&hull, combined_coord(meshes));
    let mut stats = initial_stats(&hull, boundary_faces, opts);
    let (nh, nq) = (h.nh(), h.quads.len());

    // Hull adjustment: pyramids on quads, all erected at the requested height and lowered.
    let mut heights: Vec<f64> = h
        .quad_geom
        .iter()
        .map(|g| opts.pyramid_height * g.2)
        .collect();
    let mut records = vec![PyramidRecord::default(); nq];
    let mut all_pts = h.pts.clone();
    all_pts.resize(nh + nq, DVec3::ZERO);
    lower_pyramids(
        &h,
        &mut heights,
        &vec![true; nq],
        &mut all_pts,
        &[],
        opts,
        &mut records,
    )?;
    thesis_split_measure(&hull, &meshes, &mut stats);

    // PLC.
    let sizes = plc_sizes(&all_pts, &h.tri_edges, opts.grading);
    // Connected components of the hull triangles: one hole and one gap seed each.
    let comp = components(&h.tris, &h.tri_edges);
    let ncomp = comp.iter().copied().max().map_or(0, |c| c + 1);
    let mut holes = Vec::new();
    let mut regions = Vec::new();
    let mut hole_done = vec![false; ncomp];
    let mut seed_done = vec![false; ncomp];
    for (t, tri) in h.tris.iter().enumerate() {
        let c = comp[t];
        if !seed_done[c] {
            seed_done[c] = true;
            regions.push(gap_seed(&all_pts, tri));
        }
        if !hole_done[c] {
            if let Some((k, cell)) = hull[h.tri_face[t] as usize].kept {
                hole_done[c] = true;
                let m = meshes[k];
                let nodes = m.cells.nodes(cell as usize);
                holes.push(
                    nodes.iter().map(|&v| m.points[v as usize]).sum::<DVec3>() / nodes.len() as f64,
                );
            }
        }
    }
    let plc = Plc {
        points: all_pts.clone(),
        facets: triangle_facets(&h.tris),
        holes,
        regions,
        point_sizes: sizes,
    };
    let (out_points, mut fill_tets) = tetrahedralize_gap(&plc, opts, backend)?;
    check_fill_boundary(&fill_tets, &h.tris, &out_points)?;
    let pyramids: Vec<[u32; 5]> = (0..nq).map(|k| h.pyramid_nodes(k)).collect();
    let mut fill_pts = out_points;
    let free: Vec<bool> = (0..fill_pts.len()).map(|v| v >= nh).collect();
    stats.smoothed_points = smooth_free_points(
        &mut fill_pts,
        &fill_tets,
        &pyramids,
        nh,
        &free,
        opts.sliver_target_deg + SMOOTH_MARGIN_DEG,
    );
    stats.split_edges = split_sliver_edges(
        &mut fill_pts,
        &mut fill_tets,
        &|e| h.tri_edges.contains_key(&e),
        opts.sliver_target_deg,
    );
    Ok(finish_fill(
        h, hull, fill_pts, fill_tets, heights, records, opts, stats,
    ))
}

/// A refill of the gap after the clean-up gave way (cells removed since `prev` was made
/// with the same meshes, options and backend): local where it can be (module `local`: only a
/// cavity around the hull's change is meshed anew, the rest of `prev` is kept), else, when
/// the local refill fails, a full [`fill_gap3`]. `stats.local_refills` is 1 for a local
/// refill, `stats.local_refill_fallbacks` 1 for a full one.
#[allow(clippy::too_many_arguments)]
pub fn refill_gap3(
    prev: &GapFill3,
    tb: &Topo3,
    bg_keep: &[bool],
    to: &Topo3,
    ov_keep: &[bool],
    opts: &Fill3Options,
    backend: Backend,
    shared: Option<&SharedFill3>,
) -> Result<GapFill3> {
    match local::refill(prev, [tb, to], [bg_keep, ov_keep], opts, backend, shared) {
        Ok(gap) => Ok(gap),
        Err(_) => {
            let mut gap = fill_gap3(tb, bg_keep, to, ov_keep, opts, backend, shared)?;
            gap.stats.local_refill_fallbacks = 1;
            Ok(gap)
        }
    }
}

/// Coordinates in the combined numbering (background points, then overset points).
fn combined_coord<'a>(meshes: [&'a Mesh; 2]) -> impl Fn(u32) -> DVec3 + 'a {
    let nb = meshes[0].points.len() as u32;
    move |g: u32| {
        if g < nb {
            meshes[0].points[g as usize]
        } else {
            meshes[1].points[(g - nb) as usize]
        }
    }
}

/// Checks the fill's input and collects the hull (module doc); returns it with the number
/// of its faces that are walls / far field of removed cells.
fn build_hull(
    topo: [&Topo3; 2],
    keeps: [&[bool]; 2],
    opts: &Fill3Options,
    shared: Option<&SharedFill3>,
) -> Result<(Vec<HullFace>, usize)> {
    let dropped = |k: usize, j: usize| shared.is_some_and(|s| s.drop[k].contains(&j));
    let meshes = [topo[0].mesh(), topo[1].mesh()];
    let names = ["background", "overset"];
    for k in 0..2 {
        if meshes[k].dim != 3 {
            return Err(Error::InvalidMesh(format!(
                "{}: a {}D mesh; the 3D fill needs 3D meshes",
                names[k], meshes[k].dim
            )));
        }
        if keeps[k].len() != meshes[k].cells.len() {
            return Err(Error::InvalidMesh(format!(
                "{}: {} keep flags for {} cells",
                names[k],
                keeps[k].len(),
                meshes[k].cells.len()
            )));
        }
    }
    if !(opts.pyramid_height > 0.0 && opts.pyramid_height.is_finite()) {
        return Err(Error::BadOption(format!(
            "pyramid height {} must be a positive fraction of the quad size",
            opts.pyramid_height
        )));
    }
    let offs = [0u32, meshes[0].points.len() as u32];
    let mut hull: Vec<HullFace> = Vec::new();
    let mut boundary_faces = 0;
    // The cells' faces looked at in parallel, in chunks joined in cell order.
    const CHUNK: usize = 8192;
    let chunk = |k: usize, c: usize| -> (Vec<HullFace>, usize) {
        let (m, t, keep) = (meshes[k], &topo[k], keeps[k]);
        let mut hull = Vec::new();
        let mut boundary_faces = 0;
        for i in c * CHUNK..m.cells.len().min((c + 1) * CHUNK) {
            let (kind, nodes) = (m.cells.kind(i), m.cells.nodes(i));
            for (lf, face) in kind.faces().iter().enumerate() {
                let j = t.face_slot(i, lf);
                let other = t.across_cell(j);
                let f = || face.iter().map(|&v| nodes[v] + offs[k]);
                if keep[i] {
                    let open = match other {
                        None => !t.boundary_stays(j),
                        Some(o) => !keep[o as usize],
                    };
                    if open {
                        hull.push(HullFace {
                            nodes: f().collect(),
                            kept: Some((k, i as u32)),
                        });
                    }
                } else if other.is_none() && t.boundary_stays(j) && !dropped(k, j) {
                    let mut v: Vec<u32> = f().collect();
                    v.reverse();
                    hull.push(HullFace {
                        nodes: v,
                        kept: None,
                    });
                    boundary_faces += 1;
                }
            }
        }
        (hull, boundary_faces)
    };
    for k in 0..2 {
        let chunks: Vec<(Vec<HullFace>, usize)> = (0..meshes[k].cells.len().div_ceil(CHUNK))
            .into_par_iter()
            .map(|c| chunk(k, c))
            .collect();
        for (h, b) in chunks {
            hull.extend(h);
            boundary_faces += b;
        }
    }
    if let Some(s) = shared {
        for z in &s.zipper {
            hull.push(HullFace {
                nodes: z.to_vec(),
                kept: None,
            });
            boundary_faces += 1;
        }
    }
    if hull.is_empty() {
        return Err(Error::InvalidMesh(
            "3D fill: the kept cells leave no gap (the hull is empty)".into(),
        ));
    }
    Ok((hull, boundary_faces))
}

fn initial_stats(hull: &[HullFace], boundary_faces: usize, opts: &Fill3Options) -> Fill3Stats {
    Fill3Stats {
        hull_faces: hull.len(),
        hull_quads: hull.iter().filter(|f| f.nodes.len() == 4).count(),
        hull_boundary_faces: boundary_faces,
        min_dihedral_deg: 180.0,
        min_pyramid_height: opts.pyramid_height,
        sliver_target_deg: opts.sliver_target_deg,
        thesis_worst_tau_ratio: f64::INFINITY,
        pyramid_worst_tau_ratio: f64::INFINITY,
        ..Default::default()
    }
}

/// The hull in PLC numbering: hull points first (`global` maps them to the combined
/// numbering), then apex `nh + k` of the pyramid on hull face `quads[k]`; the hull
/// triangles after the adjustment, each with its pyramid (or `u32::MAX`) and hull face, and
/// the triangles at each edge.
struct HullPlc {
    global: Vec<u32>,
    local: FastMap<u32, u32>,
    pts: Vec<DVec3>,
    hull_local: Vec<Vec<u32>>,
    quads: Vec<usize>,
    /// Per quad: centre, unit normal into the gap, size (√area).
    quad_geom: Vec<(DVec3, DVec3, f64)>,
    tris: Vec<[u32; 3]>,
    tri_pyramid: Vec<u32>,
    tri_face: Vec<u32>,
    tri_edges: FastMap<(u32, u32), Vec<u32>>,
    /// Median quad size: the proximity grid's cell.
    cell_size: f64,
}

impl HullPlc {
    fn new(hull: &[HullFace], coord: impl Fn(u32) -> DVec3) -> Self {
        let mut local: FastMap<u32, u32> = FastMap::default();
        let mut global: Vec<u32> = Vec::new();
        let mut pts: Vec<DVec3> = Vec::new();
        let hull_local: Vec<Vec<u32>> = hull
            .iter()
            .map(|f| {
                f.nodes
                    .iter()
                    .map(|&g| {
                        *local.entry(g).or_insert_with(|| {
                            global.push(g);
                            pts.push(coord(g));
                            (global.len() - 1) as u32
                        })
                    })
                    .collect()
            })
            .collect();
        let nh = pts.len();
        let quads: Vec<usize> = (0..hull.len())
            .filter(|&f| hull[f].nodes.len() == 4)
            .collect();
        let quad_geom: Vec<(DVec3, DVec3, f64)> = quads
            .iter()
            .map(|&f| {
                let q = &hull_local[f];
                let p = |k: usize| pts[q[k] as usize];
                let n = (p(2) - p(0)).cross(p(3) - p(1));
                let centre = (p(0) + p(1) + p(2) + p(3)) / 4.0;
                (centre, n.normalize_or_zero(), (0.5 * n.length()).sqrt())
            })
            .collect();
        let mut tris: Vec<[u32; 3]> = Vec::new();
        let mut tri_pyramid: Vec<u32> = Vec::new();
        let mut tri_face: Vec<u32> = Vec::new();
        let mut qk = 0;
        for (f, q) in hull_local.iter().enumerate() {
            if q.len() == 3 {
                tris.push([q[0], q[1], q[2]]);
                tri_pyramid.push(u32::MAX);
                tri_face.push(f as u32);
            } else {
                let a = (nh + qk) as u32;
                for i in 0..4 {
                    tris.push([q[i], q[(i + 1) % 4], a]);
                    tri_pyramid.push(qk as u32);
                    tri_face.push(f as u32);
                }
                qk += 1;
            }
        }
        let tri_edges = edge_triangles(&tris);
        let cell_size = {
            let mut s: Vec<f64> = quad_geom.iter().map(|g| g.2).collect();
            s.sort_by(f64::total_cmp);
            s.get(s.len() / 2).copied().unwrap_or(1.0).max(1e-300)
        };
        HullPlc {
            global,
            local,
            pts,
            hull_local,
            quads,
            quad_geom,
            tris,
            tri_pyramid,
            tri_face,
            tri_edges,
            cell_size,
        }
    }

    fn nh(&self) -> usize {
        self.pts.len()
    }

    fn apex(&self, k: usize, h: f64) -> DVec3 {
        self.quad_geom[k].0 + self.quad_geom[k].1 * h
    }

    fn pyramid_nodes(&self, k: usize) -> [u32; 5] {
        let q = &self.hull_local[self.quads[k]];
        [q[0], q[1], q[2], q[3], (self.nh() + k) as u32]
    }
}

/// Finds the pyramid heights (module doc): each `free` pyramid, from the height `heights`
/// holds (the requested one), is lowered (× 0.85 a round, down to 1/20 of the request) while
/// it fails the TAU check, makes a gap angle below [`MIN_GAP_ANGLE_DEG`] with a neighbouring
/// hull triangle, or its apex comes closer than its height to another hull point, apex or
/// `obstacles` point (a kept fill's points, for a local refill); the other pyramids keep
/// their apexes. `all_pts` holds the hull points and the apexes (the kept ones set) and gets
/// the free apexes.
fn lower_pyramids(
    h: &HullPlc,
    heights: &mut [f64],
    free: &[bool],
    all_pts: &mut Vec<DVec3>,
    obstacles: &[DVec3],
    opts: &Fill3Options,
    records: &mut [PyramidRecord],
) -> Result<()> {
    let (nh, nq) = (h.nh(), h.quads.len());
    let is_free = |p: u32| p != u32::MAX && free[p as usize];
    let min_gap = MIN_GAP_ANGLE_DEG.to_radians();
    let set_apexes = |all_pts: &mut Vec<DVec3>, heights: &[f64]| {
        for k in (0..nq).filter(|&k| free[k]) {
            all_pts[nh + k] = h.apex(k, heights[k]);
        }
    };
    set_apexes(all_pts, heights);
    for k in (0..nq).filter(|&k| free[k]) {
        let py = h.pyramid_nodes(k);
        records[k].tau_failed_requested = tau_min_volume(CellKind::Pyramid, &py, all_pts) <= 0.0;
    }
    let mut grid_pts: Vec<DVec3> = Vec::with_capacity(nh + nq + obstacles.len());
    for round in 0.. {
        set_apexes(all_pts, heights);
        let mut bad = vec![false; nq];
        for k in (0..nq).filter(|&k| free[k]) {
            let py = h.pyramid_nodes(k);
            if tau_min_volume(CellKind::Pyramid, &py, all_pts) <= 0.0 {
                bad[k] = true;
                records[k].lowered[0] += 1;
            }
        }
        // Gap angle at each hull edge between two triangles, one at least of a pyramid.
        for (&(a, b), ts) in &h.tri_edges {
            if ts.len() != 2 {
                continue;
            }
            let (t1, t2) = (ts[0] as usize, ts[1] as usize);
            let (p1, p2) = (h.tri_pyramid[t1], h.tri_pyramid[t2]);
            if p1 == u32::MAX && p2 == u32::MAX || p1 == p2 || !(is_free(p1) || is_free(p2)) {
                continue;
            }
            if gap_angle(all_pts, h.tris[t1], h.tris[t2], a, b) < min_gap {
                for p in [p1, p2] {
                    if is_free(p) {
                        bad[p as usize] = true;
                        records[p as usize].lowered[1] += 1;
                    }
                }
            }
        }
        // Apex against every other hull point, apex and obstacle.
        grid_pts.clear();
        grid_pts.extend_from_slice(all_pts);
        grid_pts.extend_from_slice(obstacles);
        let grid = PointGrid::new(&grid_pts, h.cell_size);
        for k in (0..nq).filter(|&k| free[k]) {
            let apex = all_pts[nh + k];
            let own = h.pyramid_nodes(k);
            if grid.any_within(&grid_pts, apex, heights[k] * 0.999, &own) {
                bad[k] = true;
                records[k].lowered[2] += 1;
            }
        }
        if !bad.iter().any(|&b| b) {
            break;
        }
        for (k, &b) in bad.iter().enumerate() {
            if !b {
                continue;
            }
            let floor = 0.05 * opts.pyramid_height * h.quad_geom[k].2;
            if heights[k] <= floor * 1.000001 || round > 60 {
                let c = h.quad_geom[k].0;
                return Err(Error::Unsupported(format!(
                    "3D fill: no valid pyramid fits on the hull quad centred at ({}, {}, {}) \
                     (hull face {}): the gap is too narrow or folds there",
                    c.x, c.y, c.z, h.quads[k]
                )));
            }
            heights[k] = (heights[k] * 0.85).max(floor);
        }
    }
    Ok(())
}

/// TetGen's point sizes (`m`) on the hull points and apexes: the mean length of each point's
/// hull edges, limited to grow by at most `grading` × the distance along the edges.
fn plc_sizes(pts: &[DVec3], edge_map: &FastMap<(u32, u32), Vec<u32>>, grading: f64) -> Vec<f64> {
    let mut edges: Vec<(u32, u32)> = edge_map.keys().copied().collect();
    edges.sort_unstable();
    let mut sizes = vec![0.0f64; pts.len()];
    let mut counts = vec![0usize; pts.len()];
    for &(a, b) in &edges {
        let l = (pts[a as usize] - pts[b as usize]).length();
        for v in [a, b] {
            sizes[v as usize] += l;
            counts[v as usize] += 1;
        }
    }
    for (s, &c) in sizes.iter_mut().zip(&counts) {
        *s /= c.max(1) as f64;
    }
    grade_sizes(&mut sizes, pts, &edges, grading);
    sizes
}

/// Limits `sizes` to grow by at most `grading` × the distance along `edges`.
fn grade_sizes(sizes: &mut [f64], pts: &[DVec3], edges: &[(u32, u32)], grading: f64) {
    let g = grading.max(0.0);
    for _ in 0..100 {
        let mut changed = false;
        for &(a, b) in edges {
            let l = (pts[a as usize] - pts[b as usize]).length();
            let (a, b) = (a as usize, b as usize);
            if sizes[a] > sizes[b] + g * l {
                sizes[a] = sizes[b] + g * l;
                changed = true;
            } else if sizes[b] > sizes[a] + g * l {
                sizes[b] = sizes[a] + g * l;
                changed = true;
            }
        }
        if !changed {
            break;
        }
    }
}

/// A region seed just off triangle `tri` on its normal's side (the gap's).
fn gap_seed(pts: &[DVec3], tri: &[u32; 3]) -> RegionSeed {
    let [a, b, d] = tri.map(|v| pts[v as usize]);
    let n = (b - a).cross(d - a);
    let size = (0.5 * n.length()).sqrt();
    RegionSeed {
        point: (a + b + d) / 3.0 + n.normalize_or_zero() * (1e-3 * size),
        attribute: 1.0,
        max_volume: 0.0,
    }
}

/// TetGen on the gap's PLC with the fill's switches: its points and the tetrahedra of the
/// gap region (attribute 1).
fn tetrahedralize_gap(
    plc: &Plc,
    opts: &Fill3Options,
    backend: Backend,
) -> Result<(Vec<DVec3>, Vec<[u32; 4]>)> {
    let switches = format!("pq{}/{}Ym", opts.radius_edge, opts.min_dihedral_deg);
    let tg = backend.plc_tetrahedralizer()?;
    let out = tg
        .tetrahedralize(plc, &switches)
        .map_err(|e| Error::from(e).in_stage("gap", "3D fill tetrahedralization (TetGen)"))?;
    let tets: Vec<[u32; 4]> = out
        .tetrahedra
        .iter()
        .zip(&out.attributes)
        .filter(|(_, &a)| a == 1.0)
        .map(|(t, _)| *t)
        .collect();
    Ok((out.points, tets))
}

/// The fill's statistics over all its cells, its slivers and concave pyramids.
#[allow(clippy::too_many_arguments)]
fn finish_fill(
    h: HullPlc,
    hull: Vec<HullFace>,
    fill_pts: Vec<DVec3>,
    fill_tets: Vec<[u32; 4]>,
    heights: Vec<f64>,
    records: Vec<PyramidRecord>,
    opts: &Fill3Options,
    mut stats: Fill3Stats,
) -> GapFill3 {
    let (nh, nq) = (h.nh(), h.quads.len());
    let pyramids: Vec<[u32; 5]> = (0..nq).map(|k| h.pyramid_nodes(k)).collect();
    stats.pyramids = nq;
    for r in &records {
        stats.pyramid_tau_failures_requested += usize::from(r.tau_failed_requested);
        stats.lowered_for_tau += r.lowered[0] as usize;
        stats.lowered_for_gap_angle += r.lowered[1] as usize;
        stats.lowered_for_proximity += r.lowered[2] as usize;
    }
    let mut concave = Vec::new();
    for (k, py) in pyramids.iter().enumerate() {
        let frac = heights[k] / h.quad_geom[k].2;
        if frac < opts.pyramid_height * (1.0 - 1e-12) {
            stats.pyramids_lowered += 1;
        }
        stats.min_pyramid_height = stats.min_pyramid_height.min(frac);
        let tau = tau_min_volume(CellKind::Pyramid, py, &fill_pts);
        let vol = solid_signed_volume(CellKind::Pyramid, py, &fill_pts);
        let (_, max_dihedral) = solid_dihedral_range(CellKind::Pyramid, py, &fill_pts);
        stats.max_pyramid_dihedral_deg = stats.max_pyramid_dihedral_deg.max(max_dihedral);
        if max_dihedral > 180.0 {
            stats.pyramids_concave += 1;
            concave.push((fill_pts[nh + k], (max_dihedral, hull[h.quads[k]].kept)));
        }
        if tau <= 0.0 {
            stats.pyramid_tau_failures += 1;
        }
        stats.pyramid_worst_tau_ratio = stats.pyramid_worst_tau_ratio.min(tau / vol.abs());
    }
    if nq == 0 {
        stats.min_pyramid_height = 0.0;
        stats.pyramid_worst_tau_ratio = 0.0;
    }
    let ranges: Vec<(f64, f64)> = fill_tets
        .par_iter()
        .map(|t| tet_dihedral_range(t.map(|v| fill_pts[v as usize])))
        .collect();
    let mut slivers = diagnose_slivers(
        &SliverInput {
            tets: &fill_tets,
            ranges: &ranges,
            points: &fill_pts,
            tris: &h.tris,
            tri_face: &h.tri_face,
            hull: &hull,
            hull_local: &h.hull_local,
            quads: &h.quads,
            nh,
            np: nh + nq,
        },
        opts.sliver_target_deg,
        &mut stats,
    );
    for &(apex, (dihedral, cell)) in &concave {
        slivers.push(Sliver3 {
            location: apex.to_array(),
            dihedral_deg: dihedral,
            cause: SliverCause::ConcavePyramid,
            cells: cell.into_iter().collect(),
            around: cell.into_iter().collect(),
        });
    }
    for &(lo, hi) in &ranges {
        stats.min_dihedral_deg = stats.min_dihedral_deg.min(lo);
        stats.max_dihedral_deg = stats.max_dihedral_deg.max(hi);
    }
    stats.tetrahedra = fill_tets.len();
    stats.steiner_points = fill_pts.len() - (nh + nq);
    GapFill3 {
        points: fill_pts,
        global: h.global,
        pyramids,
        tets: fill_tets,
        hull,
        quads: h.quads,
        heights,
        records,
        sliver_tets: (0..ranges.len() as u32)
            .filter(|&t| ranges[t as usize].0 < opts.sliver_target_deg)
            .collect(),
        stats,
        slivers,
    }
}

/// The merged mesh of the kept cells (the keep flags and shared wall [`fill_gap3`] was
/// given) and the fill.
pub fn assemble3(
    tb: &Topo3,
    bg_keep: &[bool],
    to: &Topo3,
    ov_keep: &[bool],
    gap: GapFill3,
    shared: Option<&SharedFill3>,
) -> Merged3 {
    let dropped = |k: usize, j: usize| shared.is_some_and(|s| s.drop[k].contains(&j));
    let (background, overset) = (tb.mesh(), to.mesh());
    let meshes = [background, overset];
    let keeps = [bg_keep, ov_keep];
    let topo = [tb, to];
    let nb = background.points.len() as u32;
    let offs = [0u32, nb];
    let GapFill3 {
        points: fill_pts,
        global,
        pyramids,
        tets: fill_tets,
        mut stats,
        slivers,
        ..
    } = gap;
    let nh = global.len();
    // Combined numbering: background, overset, apexes, Steiner points.
    let no = overset.points.len() as u32;
    let plc_global = |v: u32| -> u32 {
        if (v as usize) < nh {
            global[v as usize]
        } else {
            nb + no + (v - nh as u32)
        }
    };
    let plc_coord = |v: u32| fill_pts[v as usize];
    let total = (nb + no) as usize + fill_pts.len() - nh;
    let mut new_index = vec![u32::MAX; total];
    let mut points: Vec<DVec3> = Vec::new();
    // The point is read only when first met: most of a kept cell's vertices were met before.
    fn first_met(
        new_index: &mut [u32],
        g: u32,
        p: impl FnOnce() -> DVec3,
        points: &mut Vec<DVec3>,
    ) -> u32 {
        let slot = &mut new_index[g as usize];
        if *slot == u32::MAX {
            *slot = points.len() as u32;
            points.push(p());
        }
        *slot
    }

    let mut mesh = Mesh::new(3);
    mesh.markers = background.markers.clone();
    let ov_marker = merge_markers(&mut mesh.markers, &overset.markers);
    let remap = |m: u32, k: usize| -> u32 {
        if m == NO_MARKER || k == 0 {
            m
        } else {
            ov_marker.get(m as usize).copied().unwrap_or(NO_MARKER)
        }
    };
    let fluid = fill_marker(&mut mesh, meshes);

    // Sized up front: the kept cells are most of the mesh, and growing a few million-entry
    // arrays by doubling costs as much as filling them.
    let ncells = keeps
        .iter()
        .map(|k| k.iter().filter(|&&x| x).count())
        .sum::<usize>()
        + pyramids.len()
        + fill_tets.len();
    let nnodes = meshes.iter().map(|m| m.cells.nodes_len()).sum::<usize>();
    mesh.cells = crate::mesh::Cells::with_capacity(ncells, nnodes);
    mesh.cell_marker.reserve(ncells);
    points.reserve(total);
    let mut origin = Vec::with_capacity(ncells);
    let mut sources = Vec::with_capacity(ncells);
    let mut buf = Vec::new();
    for k in 0..2 {
        let m = meshes[k];
        for (i, (kind, nodes)) in m.cells.iter().enumerate() {
            if !keeps[k][i] {
                continue;
            }
            buf.clear();
            buf.extend(nodes.iter().map(|&v| {
                first_met(
                    &mut new_index,
                    v + offs[k],
                    || m.points[v as usize],
                    &mut points,
                )
            }));
            mesh.push_cell(kind, &buf, remap(m.cell_marker[i], k));
            origin.push(k as f64);
            sources.push(if k == 0 {
                CellSource::Background(i as u32)
            } else {
                CellSource::Overset(i as u32)
            });
        }
    }
    let mut fill_id = 0u32;
    for p in &pyramids {
        let py = p.map(|v| first_met(&mut new_index, plc_global(v), || plc_coord(v), &mut points));
        mesh.push_cell(CellKind::Pyramid, &py, fluid);
        origin.push(ORIGIN_FILL);
        sources.push(CellSource::Fill(fill_id));
        fill_id += 1;
    }
    for t in &fill_tets {
        let tet = t.map(|v| first_met(&mut new_index, plc_global(v), || plc_coord(v), &mut points));
        mesh.push_cell(CellKind::Tetra, &tet, fluid);
        origin.push(ORIGIN_FILL);
        sources.push(CellSource::Fill(fill_id));
        fill_id += 1;
    }
    // Boundary: every wall / far-field face, kept or covered by the fill, with its marker.
    for k in 0..2 {
        let m = meshes[k];
        let mut marker_of: FastMap<FaceKey, u32> = FastMap::default();
        for (b, (_, nodes)) in m.boundary.iter().enumerate() {
            if nodes.len() == 3 || nodes.len() == 4 {
                marker_of.insert(face_key(nodes), m.boundary_marker[b]);
            }
        }
        let t = topo[k];
        for (i, (kind, nodes)) in m.cells.iter().enumerate() {
            for (lf, face) in kind.faces().iter().enumerate() {
                let j = t.face_slot(i, lf);
                if !t.boundary_stays(j) || (!keeps[k][i] && dropped(k, j)) {
                    continue;
                }
                let f: Vec<u32> = face.iter().map(|&v| nodes[v]).collect();
                let marker = marker_of
                    .get(&face_key(&f))
                    .map_or(NO_MARKER, |&mk| remap(mk, k));
                let out_nodes: Vec<u32> = f
                    .iter()
                    .map(|&v| {
                        first_met(
                            &mut new_index,
                            v + offs[k],
                            || m.points[v as usize],
                            &mut points,
                        )
                    })
                    .collect();
                let kind = if f.len() == 3 {
                    CellKind::Triangle
                } else {
                    CellKind::Quad
                };
                mesh.push_boundary(kind, &out_nodes, marker);
            }
        }
    }
    if let Some(s) = shared {
        let coord = |g: u32| -> DVec3 {
            if g < nb {
                background.points[g as usize]
            } else {
                overset.points[(g - nb) as usize]
            }
        };
        for z in &s.zipper {
            // Boundary faces run out of the domain, hull faces into the gap.
            let out_nodes: Vec<u32> = [z[0], z[2], z[1]]
                .iter()
                .map(|&g| first_met(&mut new_index, g, || coord(g), &mut points))
                .collect();
            mesh.push_boundary(CellKind::Triangle, &out_nodes, s.marker);
        }
    }
    mesh.points = points;
    mesh.cell_fields.push(Field {
        name: "origin".into(),
        components: 1,
        data: origin,
    });
    mesh.drop_unused_markers();
    quality_stats(&mesh, &sources, &mut stats);
    Merged3 {
        mesh,
        sources,
        stats,
        slivers,
    }
}

/// The smoothing aims this far above the sliver target, so that a point it leaves just at
/// the target is not the worst of its star.
const SMOOTH_MARGIN_DEG: f64 = 3.0;

/// The smoothing keeps a pyramid's largest dihedral angle under this (or under its own, if
/// TetGen's fill made it larger): an apex pushed down towards a warped quad would make the
/// pyramid nearly flat or concave.
const PYRAMID_MAX_DIHEDRAL_DEG: f64 = 150.0;

/// Sliver removal by moving the fill's free points (`free`: TetGen's Steiner points and the
/// pyramid apexes, apex of pyramid k at `nh + k`) without changing the connectivity, as mesh
/// optimizers do (Freitag & Ollivier-Gooch): TetGen's `q/<dihedral>` bounds the radius-edge
/// ratio only, and its own optimization cannot flip or move the hull triangles `Y` keeps, so
/// slivers with a Steiner vertex survive next to the hull. Each free vertex of a tetrahedron
/// under `target` degrees is moved by a compass search (the six axis directions, steps from
/// half its star's mean edge length down to 1/64 of it) to the position that maximizes the
/// smallest dihedral angle of its star, keeping every tetrahedron of the star positive, every
/// pyramid on it passing the TAU check and convex (largest dihedral under 180°). A hull
/// point never moves, so the fill stays conformal with the kept cells; the boundary is fixed
/// and every cell stays positive, so the fill still tiles the gap. `tets` must hold every
/// tetrahedron at a free point. Sequential in vertex order: deterministic (only the first
/// judging of the tetrahedra runs in parallel). Returns how many points moved.
fn smooth_free_points(
    pts: &mut [DVec3],
    tets: &[[u32; 4]],
    pyramids: &[[u32; 5]],
    nh: usize,
    free: &[bool],
    target: f64,
) -> usize {
    let is_free = |v: u32| free.get(v as usize).copied().unwrap_or(false);
    let mut star_t: Vec<Vec<u32>> = vec![Vec::new(); pts.len()];
    for (i, t) in tets.iter().enumerate() {
        for &v in t {
            if is_free(v) {
                star_t[v as usize].push(i as u32);
            }
        }
    }
    let tet_vol = |p: &[DVec3], t: &[u32; 4]| {
        let q = t.map(|v| p[v as usize]);
        (q[1] - q[0]).dot((q[2] - q[0]).cross(q[3] - q[0]))
    };
    // A cell may shrink to a third of its volume as TetGen made it, no further: the smoothing
    // must not buy angles with the neighbour volume ratio.
    let tet_floor: Vec<f64> = tets.par_iter().map(|t| tet_vol(pts, t) / 3.0).collect();
    // Only the pyramids on a free apex are judged.
    let apex_pyramid = |v: usize| -> Option<usize> {
        let k = v.checked_sub(nh)?;
        pyramids.get(k).filter(|py| py[4] as usize == v).map(|_| k)
    };
    let pyr_limits: Vec<(f64, f64)> = pyramids
        .iter()
        .map(|py| {
            if !is_free(py[4]) {
                return (0.0, 0.0);
            }
            let floor = solid_signed_volume(CellKind::Pyramid, py, pts) / 3.0;
            let dihedral = solid_dihedral_range(CellKind::Pyramid, py, pts)
                .1
                .max(PYRAMID_MAX_DIHEDRAL_DEG);
            (floor, dihedral)
        })
        .collect();
    let tet_q = |p: &[DVec3], i: usize| -> f64 {
        let t = &tets[i];
        if tet_vol(p, t) <= tet_floor[i].max(0.0) {
            return -1.0;
        }
        tet_dihedral_range(t.map(|v| p[v as usize])).0
    };
    // Quality of v's star with v at its current place: the smallest tetrahedron dihedral
    // angle, or -1 when a cell is inverted or a pyramid fails. Judging stops at the first
    // tetrahedron at or under `bar` (the search only takes a place whose star beats it),
    // its first tetrahedron being the worst at v's last place.
    let star_q = |p: &[DVec3], star: &[u32], v: usize, bar: f64| -> f64 {
        let mut q = 180.0f64;
        for &t in star {
            q = q.min(tet_q(p, t as usize));
            if q <= bar {
                return q;
            }
        }
        if let Some(k) = apex_pyramid(v) {
            let py = &pyramids[k];
            let (floor, dihedral) = pyr_limits[k];
            if tau_min_volume(CellKind::Pyramid, py, p) <= 0.0
                || solid_signed_volume(CellKind::Pyramid, py, p) < floor
                || solid_dihedral_range(CellKind::Pyramid, py, p).1 > dihedral
            {
                return -1.0;
            }
        }
        q
    };
    let mut moved = vec![false; pts.len()];
    // Each tetrahedron's quality, judged again only when a vertex of it moved.
    let mut quality: Vec<f64> = (0..tets.len())
        .into_par_iter()
        .map(|i| tet_q(pts, i))
        .collect();
    let mut stale: Vec<u32> = Vec::new();
    for _sweep in 0..4 {
        for &t in &stale {
            quality[t as usize] = tet_q(pts, t as usize);
        }
        stale.clear();
        let mut todo: Vec<u32> = tets
            .iter()
            .zip(&quality)
            .filter(|&(_, &q)| q < target)
            .flat_map(|(t, _)| t.iter().copied().filter(|&v| is_free(v)))
            .collect();
        todo.sort_unstable();
        todo.dedup();
        if todo.is_empty() {
            break;
        }
        let mut any = false;
        for &v in &todo {
            let v = v as usize;
            let star = &star_t[v];
            // The worst tetrahedron judged first: it is the one most moves fail on.
            let mut order = star.clone();
            if let Some(w) = (0..order.len()).min_by(|&a, &b| {
                tet_q(pts, order[a] as usize).total_cmp(&tet_q(pts, order[b] as usize))
            }) {
                order.swap(0, w);
            }
            let best = star_q(pts, &order, v, f64::NEG_INFINITY);
            if best >= target + 10.0 || best < 0.0 {
                continue;
            }
            let (mut len, mut n) = (0.0, 0usize);
            for &t in star {
                for &w in &tets[t as usize] {
                    if w as usize != v {
                        len += (pts[w as usize] - pts[v]).length();
                        n += 1;
                    }
                }
            }
            let step = 0.5 * len / n.max(1) as f64;
            let start = pts[v];
            compass_search(pts, v, step, step / 64.0, best, |p, bar| {
                star_q(p, &order, v, bar)
            });
            if pts[v] != start {
                moved[v] = true;
                any = true;
                stale.extend_from_slice(&order);
            }
        }
        if !any {
            break;
        }
    }
    moved.iter().filter(|&&m| m).count()
}

/// Compass search: moves `pts[v]` by ±`step` along x, y and z while a move raises
/// `quality` (by more than 1e-9 over `best`, its value now), halving the step when none does,
/// down to `floor`. `quality(points, bar)` may stop judging once it knows its value is at
/// or under `bar`. Returns the quality reached.
fn compass_search(
    pts: &mut [DVec3],
    v: usize,
    mut step: f64,
    floor: f64,
    mut best: f64,
    quality: impl Fn(&[DVec3], f64) -> f64,
) -> f64 {
    while step >= floor {
        let here = pts[v];
        let mut found = None;
        for d in [
            DVec3::X,
            -DVec3::X,
            DVec3::Y,
            -DVec3::Y,
            DVec3::Z,
            -DVec3::Z,
        ] {
            pts[v] = here + d * step;
            let q = quality(pts, best + 1e-9);
            if q > best + 1e-9 {
                best = q;
                found = Some(pts[v]);
            }
        }
        pts[v] = found.unwrap_or(here);
        if found.is_none() {
            step *= 0.5;
        }
    }
    best
}

/// Sliver removal where the smoothing has nothing to move (a tetrahedron on four hull
/// points, flat across a shallow fold of the hull): the sliver's interior edge with the
/// largest dihedral angle (the diagonal it is flat across; a `fixed_edge`, the hull's, and for
/// a local refill the kept fill's, is never split, so the hull triangles and the kept
/// tetrahedra stay whole) gets a new point at its midpoint, every tetrahedron around the
/// edge is split in two, and the point is moved by a compass search to the place that
/// maximizes the smallest dihedral angle of its star. Kept only when that beats the ring's
/// smallest angle before; otherwise undone. Sequential, in tetrahedron order. Returns the
/// edges split.
fn split_sliver_edges(
    pts: &mut Vec<DVec3>,
    tets: &mut Vec<[u32; 4]>,
    fixed_edge: &dyn Fn((u32, u32)) -> bool,
    target: f64,
) -> usize {
    let q = |p: &[DVec3], t: &[u32; 4]| -> f64 {
        let c = t.map(|v| p[v as usize]);
        if (c[1] - c[0]).dot((c[2] - c[0]).cross(c[3] - c[0])) <= 0.0 {
            return -1.0;
        }
        tet_dihedral_range(c).0
    };
    // The ring's smallest angle; judging stops at the first tetrahedron at or under `bar`.
    let ring_q = |p: &[DVec3], ring: &[[u32; 4]], bar: f64| {
        let mut lo = 180.0f64;
        for t in ring {
            lo = lo.min(q(p, t));
            if lo <= bar {
                break;
            }
        }
        lo
    };
    const EDGES: [(usize, usize, usize, usize); 6] = [
        (0, 1, 2, 3),
        (0, 2, 1, 3),
        (0, 3, 1, 2),
        (1, 2, 0, 3),
        (1, 3, 0, 2),
        (2, 3, 0, 1),
    ];
    let mut splits = 0;
    let bad: Vec<usize> = (0..tets.len())
        .filter(|&i| q(pts, &tets[i]) < target)
        .collect();
    if bad.is_empty() {
        return 0;
    }
    // The tetrahedra at each point, in the order they came: those at an edge are those at
    // one end holding the other.
    let mut star: Vec<Vec<u32>> = vec![Vec::new(); pts.len()];
    for (i, t) in tets.iter().enumerate() {
        for &v in t {
            star[v as usize].push(i as u32);
        }
    }
    for i in bad {
        let t = tets[i];
        let before = q(pts, &t);
        if before >= target {
            continue;
        }
        // The interior edge across which the tetrahedron is flattest.
        let Some((u, v)) = EDGES
            .iter()
            .map(|&(a, b, c, d)| {
                let p = |k: usize| pts[t[k] as usize];
                let e = (p(b) - p(a)).normalize_or_zero();
                let x = p(c) - p(a) - e * (p(c) - p(a)).dot(e);
                let y = p(d) - p(a) - e * (p(d) - p(a)).dot(e);
                (x.angle_between(y), edge_key(t[a], t[b]))
            })
            .filter(|&(_, e)| !fixed_edge(e))
            .max_by(|x, y| x.0.total_cmp(&y.0).then(y.1.cmp(&x.1)))
            .map(|(_, e)| e)
        else {
            continue;
        };
        let around: Vec<u32> = star[u as usize]
            .iter()
            .copied()
            .filter(|&k| tets[k as usize].contains(&v))
            .collect();
        let old: Vec<[u32; 4]> = around.iter().map(|&k| tets[k as usize]).collect();
        let old_q = ring_q(pts, &old, f64::NEG_INFINITY);
        let m = pts.len() as u32;
        pts.push((pts[u as usize] + pts[v as usize]) / 2.0);
        // Each tetrahedron (u, v, a, b) becomes (m, v, a, b) and (u, m, a, b): same
        // orientation, m being on the segment.
        let mut ring = Vec::with_capacity(2 * old.len());
        for t in &old {
            let (mut x, mut y) = (*t, *t);
            for k in 0..4 {
                if t[k] == u {
                    x[k] = m;
                }
                if t[k] == v {
                    y[k] = m;
                }
            }
            ring.push(x);
            ring.push(y);
        }
        let len = (pts[u as usize] - pts[v as usize]).length();
        let start_q = ring_q(pts, &ring, f64::NEG_INFINITY);
        let best = compass_search(
            pts,
            m as usize,
            0.25 * len,
            len / 256.0,
            start_q,
            |p, bar| ring_q(p, &ring, bar),
        );
        if best <= old_q + 1e-9 {
            pts.pop();
            continue;
        }
        // Commit: the first halves replace the old tetrahedra, the second halves are appended.
        star.push(Vec::new());
        for (j, &k) in around.iter().enumerate() {
            let (x, y) = (ring[2 * j], ring[2 * j + 1]);
            for &w in &tets[k as usize] {
                star[w as usize].retain(|&z| z != k);
            }
            tets[k as usize] = x;
            let n = tets.len() as u32;
            tets.push(y);
            for (id, tt) in [(k, x), (n, y)] {
                for &w in &tt {
                    star[w as usize].push(id);
                }
            }
        }
        splits += 1;
    }
    splits
}

/// Smallest and largest dihedral angle (degrees) of a tetrahedron.
fn tet_dihedral_range(p: [DVec3; 4]) -> (f64, f64) {
    // The cosines as `angle_between` computes them, compared, and the arc cosine taken of the
    // two extremes only (it decreases): the hot loops of the smoothing judge a star this way.
    let (mut cmax, mut cmin) = (f64::NEG_INFINITY, f64::INFINITY);
    for (a, b, c, d) in [
        (0, 1, 2, 3),
        (0, 2, 1, 3),
        (0, 3, 1, 2),
        (1, 2, 0, 3),
        (1, 3, 0, 2),
        (2, 3, 0, 1),
    ] {
        let e = (p[b] - p[a]).normalize_or_zero();
        let u = p[c] - p[a] - e * (p[c] - p[a]).dot(e);
        let v = p[d] - p[a] - e * (p[d] - p[a]).dot(e);
        let cos = (u.dot(v) / (u.length_squared() * v.length_squared()).sqrt()).clamp(-1.0, 1.0);
        if !cos.is_nan() {
            cmax = cmax.max(cos);
            cmin = cmin.min(cos);
        }
    }
    if cmax == f64::NEG_INFINITY {
        return (180.0, 0.0);
    }
    (cmax.acos().to_degrees(), cmin.acos().to_degrees())
}

/// What [`diagnose_slivers`] looks at, in PLC numbering: hull points `< nh`, apexes
/// `nh..np` (apex `nh + k` on hull quad `quads[k]`), Steiner points from `np`.
struct SliverInput<'a> {
    tets: &'a [[u32; 4]],
    /// Per tetrahedron: its smallest and largest dihedral angle.
    ranges: &'a [(f64, f64)],
    points: &'a [DVec3],
    tris: &'a [[u32; 3]],
    tri_face: &'a [u32],
    hull: &'a [HullFace],
    hull_local: &'a [Vec<u32>],
    quads: &'a [usize],
    nh: usize,
    np: usize,
}

/// Every fill tetrahedron under `target` degrees, classified by the hull configuration that
/// forces it ([`SliverCause`]) with the kept cells owning the hull faces it stands on or
/// touches, worst first; counts into `stats`.
fn diagnose_slivers(inp: &SliverInput, target: f64, stats: &mut Fill3Stats) -> Vec<Sliver3> {
    let mut tri_of: FastMap<[u32; 3], u32> = FastMap::default();
    for (t, tri) in inp.tris.iter().enumerate() {
        let mut k = *tri;
        k.sort_unstable();
        tri_of.insert(k, t as u32);
    }
    let owner = |f: u32| inp.hull[f as usize].kept;
    // Hull faces (original, quads whole) at each hull point; an apex stands for its quad.
    let mut faces_at: Vec<Vec<u32>> = vec![Vec::new(); inp.nh];
    for (f, q) in inp.hull_local.iter().enumerate() {
        for &v in q {
            faces_at[v as usize].push(f as u32);
        }
    }
    let owners_at = |v: u32, out: &mut Vec<(usize, u32)>| {
        let v = v as usize;
        if v < inp.nh {
            out.extend(faces_at[v].iter().filter_map(|&f| owner(f)));
        } else if v < inp.np {
            out.extend(owner(inp.quads[v - inp.nh] as u32));
        }
    };
    // The hull faces that share an edge with a tetrahedron (two of its vertices, an apex
    // standing for its quad), else those at any of its hull vertices: the faces that
    // shape it, not every face around its corners.
    let owners_touching = |tet: &[u32; 4], out: &mut Vec<(usize, u32)>| {
        let mut faces: Vec<u32> = Vec::new();
        for &v in tet {
            let v = v as usize;
            if v < inp.nh {
                faces.extend(&faces_at[v]);
            } else if v < inp.np {
                faces.push(inp.quads[v - inp.nh] as u32);
            }
        }
        faces.sort_unstable();
        faces.dedup();
        let shared = |f: u32| {
            let q = &inp.hull_local[f as usize];
            tet.iter()
                .filter(|&&v| {
                    q.contains(&v)
                        || (v as usize >= inp.nh
                            && (v as usize) < inp.np
                            && inp.quads[v as usize - inp.nh] == f as usize)
                })
                .count()
        };
        let edge: Vec<u32> = faces.iter().copied().filter(|&f| shared(f) >= 2).collect();
        let pick = if edge.is_empty() { faces } else { edge };
        out.extend(pick.into_iter().filter_map(owner));
    };
    let min_angle = |f: &[u32]| -> f64 {
        let p = |k: usize| inp.points[f[k % 3] as usize];
        (0..3)
            .map(|k| {
                (p(k + 1) - p(k))
                    .angle_between(p(k + 2) - p(k))
                    .to_degrees()
            })
            .fold(180.0, f64::min)
    };
    let thin: Vec<bool> = inp
        .hull_local
        .iter()
        .map(|f| f.len() == 3 && min_angle(f) < target)
        .collect();
    // A thin hull triangle sharing an edge (two vertices) with the tetrahedron.
    let thin_face_at = |tet: &[u32; 4]| -> Option<u32> {
        tet.iter()
            .filter(|&&v| (v as usize) < inp.nh)
            .flat_map(|&v| faces_at[v as usize].iter().copied())
            .filter(|&f| thin[f as usize])
            .filter(|&f| {
                inp.hull_local[f as usize]
                    .iter()
                    .filter(|v| tet.contains(v))
                    .count()
                    >= 2
            })
            .min()
    };
    let mut found = Vec::new();
    for (tet, &(lo, _)) in inp.tets.iter().zip(inp.ranges) {
        if lo >= target {
            continue;
        }
        let p = tet.map(|v| inp.points[v as usize]);
        let [a, b, c, d] = *tet;
        let mut on_hull: Vec<(u32, u32)> = Vec::new();
        for (f, opp) in [
            ([a, b, c], d),
            ([a, b, d], c),
            ([a, c, d], b),
            ([b, c, d], a),
        ] {
            let mut k = f;
            k.sort_unstable();
            if let Some(&t) = tri_of.get(&k) {
                on_hull.push((inp.tri_face[t as usize], opp));
            }
        }
        let steiner = tet.iter().any(|&v| v as usize >= inp.np);
        let mut cells = Vec::new();
        let thin = thin_face_at(tet);
        let cause = if let Some(f) = thin {
            cells.extend(owner(f));
            SliverCause::ThinHullTriangle
        } else if steiner {
            owners_touching(tet, &mut cells);
            SliverCause::Interior
        } else if on_hull.len() >= 2 {
            cells.extend(on_hull.iter().filter_map(|&(f, _)| owner(f)));
            SliverCause::SharpHullEdge
        } else if let Some(&(f, opp)) = on_hull.first() {
            cells.extend(owner(f));
            owners_at(opp, &mut cells);
            SliverCause::HullPointNearFacet
        } else {
            owners_touching(tet, &mut cells);
            SliverCause::HullEdgesClose
        };
        cells.sort_unstable();
        cells.dedup();
        let mut around = Vec::new();
        for &v in tet {
            owners_at(v, &mut around);
        }
        around.sort_unstable();
        around.dedup();
        *match cause {
            SliverCause::SharpHullEdge => &mut stats.slivers_sharp_hull_edge,
            SliverCause::HullPointNearFacet => &mut stats.slivers_hull_point_near_facet,
            SliverCause::HullEdgesClose => &mut stats.slivers_hull_edges_close,
            SliverCause::ThinHullTriangle => &mut stats.slivers_thin_hull_triangle,
            _ => &mut stats.slivers_interior,
        } += 1;
        stats.slivers += 1;
        found.push(Sliver3 {
            location: ((p[0] + p[1] + p[2] + p[3]) / 4.0).to_array(),
            dihedral_deg: lo,
            cause,
            cells,
            around,
        });
    }
    found.sort_by(|x, y| {
        x.dihedral_deg.total_cmp(&y.dihedral_deg).then_with(|| {
            x.location
                .partial_cmp(&y.location)
                .unwrap_or(std::cmp::Ordering::Equal)
        })
    });
    found
}

/// Angle (radians, in (0, 2π)) of gap swept from triangle `t1` to triangle `t2` around their
/// common edge (a, b), on the side `t1`'s normal points to.
fn gap_angle(pts: &[DVec3], t1: [u32; 3], t2: [u32; 3], a: u32, b: u32) -> f64 {
    let (pa, pb) = (pts[a as usize], pts[b as usize]);
    let e = (pb - pa).normalize_or_zero();
    let third = |t: [u32; 3]| {
        let v = t.iter().copied().find(|&v| v != a && v != b).unwrap_or(a);
        let d = pts[v as usize] - pa;
        d - e * d.dot(e)
    };
    let [x, y, z] = t1.map(|v| pts[v as usize]);
    let n1 = (y - x).cross(z - x);
    let (u1, u2) = (third(t1), third(t2));
    crate::geometry::space::swept_angle(u1, u2, n1 - e * n1.dot(e))
}

/// Labels the triangles by connected component through shared edges.
fn components(tris: &[[u32; 3]], edges: &FastMap<(u32, u32), Vec<u32>>) -> Vec<usize> {
    let mut comp = vec![usize::MAX; tris.len()];
    let mut next = 0;
    let mut stack = Vec::new();
    for s in 0..tris.len() {
        if comp[s] != usize::MAX {
            continue;
        }
        comp[s] = next;
        stack.push(s);
        while let Some(t) = stack.pop() {
            let tri = tris[t];
            for i in 0..3 {
                if let Some(ns) = edges.get(&edge_key(tri[i], tri[(i + 1) % 3])) {
                    for &o in ns {
                        if comp[o as usize] == usize::MAX {
                            comp[o as usize] = next;
                            stack.push(o as usize);
                        }
                    }
                }
            }
        }
        next += 1;
    }
    comp
}

/// The fill's own boundary must be the hull triangles, each once (TetGen's `Y` kept them).
fn check_fill_boundary(tets: &[[u32; 4]], tris: &[[u32; 3]], pts: &[DVec3]) -> Result<()> {
    let mut faces: FastMap<[u32; 3], u32> = FastMap::default();
    for &[a, b, c, d] in tets {
        for f in [[a, c, b], [a, b, d], [b, c, d], [a, d, c]] {
            let mut k = f;
            k.sort_unstable();
            *faces.entry(k).or_default() += 1;
        }
    }
    let mut hull: FastMap<[u32; 3], ()> = FastMap::default();
    for t in tris {
        let mut k = *t;
        k.sort_unstable();
        hull.insert(k, ());
        if faces.get(&k) != Some(&1) {
            let p = pts[t[0] as usize];
            return Err(Error::Unsupported(format!(
                "3D fill: hull triangle {t:?} (at ({}, {}, {})) is covered by {} fill \
                 tetrahedra instead of one",
                p.x,
                p.y,
                p.z,
                faces.get(&k).copied().unwrap_or(0)
            )));
        }
    }
    if let Some((k, _)) = faces
        .iter()
        .find(|(k, &c)| c == 1 && !hull.contains_key(*k))
    {
        let p = pts[k[0] as usize];
        return Err(Error::Unsupported(format!(
            "3D fill: the fill has a boundary triangle {k:?} at ({}, {}, {}) that is not on the \
             hull (the gap region leaks)",
            p.x, p.y, p.z
        )));
    }
    Ok(())
}

/// The thesis's hull adjustment, measured only: every kept hexahedron with a hull quad split
/// into six pyramids around its centre, each checked with [`tau_min_volume`].
fn thesis_split_measure(hull: &[HullFace], meshes: &[&Mesh; 2], stats: &mut Fill3Stats) {
    let mut hexes: Vec<(usize, u32, FaceKey)> = hull
        .iter()
        .filter(|f| f.nodes.len() == 4)
        .filter_map(|f| f.kept.map(|(k, c)| (k, c, f.nodes.clone())))
        .filter(|&(k, c, _)| meshes[k].cells.kind(c as usize) == CellKind::Hexahedron)
        .map(|(k, c, n)| {
            let off = if k == 0 {
                0
            } else {
                meshes[0].points.len() as u32
            };
            let local: Vec<u32> = n.iter().map(|&v| v - off).collect();
            (k, c, face_key(&local))
        })
        .collect();
    hexes.sort_unstable();
    let mut last: Option<(usize, u32)> = None;
    let mut hull_quads_of: FastMap<(usize, u32), Vec<FaceKey>> = FastMap::default();
    for &(k, c, key) in &hexes {
        hull_quads_of.entry((k, c)).or_default().push(key);
    }
    for &(k, c, _) in &hexes {
        if last == Some((k, c)) {
            continue;
        }
        last = Some((k, c));
        let m = meshes[k];
        let nodes = m.cells.nodes(c as usize);
        let mut local: Vec<DVec3> = nodes.iter().map(|&v| m.points[v as usize]).collect();
        local.push(local.iter().sum::<DVec3>() / 8.0);
        stats.thesis_hexahedra += 1;
        let mut failing = false;
        for face in CellKind::Hexahedron.faces() {
            // The face taken inward, so the centre is on the base's normal side.
            let py = [
                face[0] as u32,
                face[3] as u32,
                face[2] as u32,
                face[1] as u32,
                8,
            ];
            let tau = tau_min_volume(CellKind::Pyramid, &py, &local);
            let vol = solid_signed_volume(CellKind::Pyramid, &py, &local);
            stats.thesis_pyramids += 1;
            stats.thesis_worst_tau_ratio = stats.thesis_worst_tau_ratio.min(tau / vol.abs());
            if tau <= 0.0 {
                failing = true;
                stats.thesis_pyramid_tau_failures += 1;
                let gkey = face_key(&face.iter().map(|&v| nodes[v]).collect::<Vec<_>>());
                if hull_quads_of[&(k, c)].contains(&gkey) {
                    stats.thesis_boundary_pyramid_tau_failures += 1;
                }
            }
        }
        if failing {
            stats.thesis_hexahedra_failing += 1;
        }
    }
    if stats.thesis_hexahedra == 0 {
        stats.thesis_worst_tau_ratio = 0.0;
    }
}

/// Dihedral angles of the fill tetrahedra, neighbour volume ratios, TAU failures.
fn quality_stats(mesh: &Mesh, sources: &[CellSource], stats: &mut Fill3Stats) {
    let pts = &mesh.points;
    let is_fill = |i: usize| matches!(sources[i], CellSource::Fill(_));
    // Only faces of fill cells matter (fill–fill and fill–kept neighbours): a face all of
    // whose vertices are fill vertices, looked up in fill cells and in the kept cells that
    // touch the fill, so the kept mesh is scanned by vertex flags, not hashed face by face.
    let mut on_fill = vec![false; pts.len()];
    for (i, (_, nodes)) in mesh.cells.iter().enumerate() {
        if is_fill(i) {
            for &v in nodes {
                on_fill[v as usize] = true;
            }
        }
    }
    // The cells at the fill, found (and the fill cells TAU-checked) in parallel, then
    // taken in cell order.
    let near: Vec<u32> = (0..mesh.cells.len())
        .into_par_iter()
        .with_min_len(4096)
        .filter(|&i| is_fill(i) || mesh.cells.nodes(i).iter().any(|&v| on_fill[v as usize]))
        .map(|i| i as u32)
        .collect();
    stats.tau_failures += near
        .par_iter()
        .filter(|&&i| {
            let i = i as usize;
            is_fill(i) && tau_min_volume(mesh.cells.kind(i), mesh.cells.nodes(i), pts) <= 0.0
        })
        .count();
    let mut faces: FastMap<FaceKey, (u32, u32)> = FastMap::default();
    let mut vol: FastMap<u32, f64> = FastMap::default();
    for &i in &near {
        let i = i as usize;
        let (kind, nodes) = (mesh.cells.kind(i), mesh.cells.nodes(i));
        let mut touched = false;
        for face in kind.faces() {
            if !face.iter().all(|&k| on_fill[nodes[k] as usize]) {
                continue;
            }
            touched = true;
            let f: Vec<u32> = face.iter().map(|&k| nodes[k]).collect();
            let e = faces.entry(face_key(&f)).or_insert((u32::MAX, u32::MAX));
            if e.0 == u32::MAX {
                e.0 = i as u32;
            } else {
                e.1 = i as u32;
            }
        }
        if touched {
            vol.insert(i as u32, mesh.cell_measure(i));
        }
    }
    for &(a, b) in faces.values() {
        if b == u32::MAX {
            continue;
        }
        let (va, vb) = (vol[&a].abs(), vol[&b].abs());
        let (a, b) = (a as usize, b as usize);
        let (fa, fb) = (is_fill(a), is_fill(b));
        if !fa && !fb {
            continue;
        }
        let r = va.max(vb) / va.min(vb);
        if fa && fb {
            stats.max_volume_ratio_fill = stats.max_volume_ratio_fill.max(r);
        } else {
            stats.max_volume_ratio_hull = stats.max_volume_ratio_hull.max(r);
        }
    }
    stats.max_volume_ratio = stats.max_volume_ratio_fill.max(stats.max_volume_ratio_hull);
}

/// Points bucketed on a uniform grid.
struct PointGrid {
    cell: f64,
    buckets: FastMap<(i64, i64, i64), Vec<u32>>,
}

impl PointGrid {
    fn new(points: &[DVec3], cell: f64) -> Self {
        let mut g = PointGrid {
            cell,
            buckets: FastMap::default(),
        };
        for (i, p) in points.iter().enumerate() {
            let k = g.ijk(*p);
            g.buckets.entry(k).or_default().push(i as u32);
        }
        g
    }

    fn ijk(&self, p: DVec3) -> (i64, i64, i64) {
        let q = (p / self.cell).floor();
        (q.x as i64, q.y as i64, q.z as i64)
    }

    /// True when a point other than `skip` lies closer than `r` to `p`.
    fn any_within(&self, points: &[DVec3], p: DVec3, r: f64, skip: &[u32]) -> bool {
        let (i0, j0, k0) = self.ijk(p - DVec3::splat(r));
        let (i1, j1, k1) = self.ijk(p + DVec3::splat(r));
        for i in i0..=i1 {
            for j in j0..=j1 {
                for k in k0..=k1 {
                    if let Some(v) = self.buckets.get(&(i, j, k)) {
                        if v.iter()
                            .any(|&q| !skip.contains(&q) && (points[q as usize] - p).length() < r)
                        {
                            return true;
                        }
                    }
                }
            }
        }
        false
    }
}
