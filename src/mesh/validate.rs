//! The invariant checker (cf. spade's `sanity_check`, CGAL's `is_valid`, mmg's `chkmsh`):
//! every test calls it on what it produces.
//!
//! [`validate`] reports every defect it finds, not only the first, for 2D and 3D mixed
//! meshes. Checks, in order:
//!
//! 1. [`Mesh::check_consistency`]; on failure a single `Inconsistent` finding and nothing else.
//! 2. Points: non-finite coordinates, and z ≠ 0 in a 2D mesh (`BadPoint`, one finding per
//!    reason listing all such points). Cells on non-finite points skip the geometric checks.
//! 3. Cells: wrong dimension, wrong vertex count, polygon with < 3 vertices, repeated vertex
//!    (`BadCell`; such cells take no further part: no measure, no facets, no region).
//!    Then the sign of the measure: `Inverted` below −tol, `Degenerate` within ±tol. Quads
//!    are also `Inverted` when twisted (no diagonal splits them into two positive triangles),
//!    polygons when self-intersecting (checked up to [`POLYGON_SELF_INTERSECTION_MAX`]
//!    vertices). Hexahedra, prisms and pyramids are also `Inverted` when a corner tetrahedron
//!    (a vertex and its three neighbours, i.e. the corner Jacobian; for the pyramid the four
//!    base corners) is negative, and `Degenerate` when one is flat.
//!    tol = max([`MEASURE_RTOL`]·L^d, 64·ε·M·L^(d−1)), L the diagonal of the cell's bounding
//!    box, M its largest absolute coordinate (the round-off of the coordinates themselves).
//!    3D cells with no such finding then get DLR-TAU's sub-tetrahedron check ([`tau`]):
//!    `TauCheck` when a tetrahedron on the cell centre, a face centre and half a face edge
//!    is not above the same tolerance.
//! 4. `UnusedPoint` (one finding listing every point no cell uses: solvers choke on them) and
//!    `DuplicatePoint` (one finding per cluster of points closer than [`POINT_RTOL`] × the
//!    bounding-box diagonal, found with a grid hash).
//! 5. Conformity, by sorting every edge (2D) / face (3D) of every cell on its sorted vertex
//!    tuple: a facet of more than two cells is `NonManifold`; two cells must traverse their
//!    common facet in opposite directions (`OrientationMismatch` otherwise). Facets of one
//!    cell only are the cell-boundary facets. `HangingNode`: a vertex of a boundary facet
//!    lying on another boundary facet (within [`ON_FACET_RTOL`] × its size) without being
//!    one of its vertices, found with a grid hash over the boundary facets. 3D only,
//!    `NonConformal`: two cells meeting over the same four points with different faces (a
//!    quad against two triangles, or two triangle pairs split along different diagonals).
//! 6. Regions: connected components of the cells (not `BadCell`) through shared facets.
//! 7. Boundary elements (`mesh.boundary`) must each be a cell-boundary facet
//!    (`BoundaryMismatch` otherwise, also when the facet lies between two cells).
//! 8. 2D loops: the cell-boundary edges, directed as their cells traverse them, must enter
//!    and leave every vertex equally often (`OpenBoundary` otherwise). They are chained into
//!    loops with signed area, region, `outer` flag and marker names. A pinch vertex (k ≥ 2
//!    boundary edges in and out, e.g. two squares touching at a corner) is legal: there each
//!    incoming edge continues along the outgoing edge of the same fan of cells (the first
//!    one clockwise), so loops are the boundary components of the mesh with its pinch
//!    vertices split. Two squares touching at a corner have two loops; a hole touching the
//!    outer boundary at one vertex merges with it into one loop. Pinch vertices are listed
//!    in [`ValidationReport::pinch_points`]. A loop is outer when no larger outer loop of its
//!    region contains it; the others are inner (walls).
//!
//! 9. 2D: boundary edges of the loops that cross each other (`CrossingBoundary`, one finding
//!    per crossing pair, naming the cells on both edges), found with a sweep over x; a
//!    crossing within the point tolerance of an endpoint is a near-duplicate point instead.
//!
//! Findings are sorted by kind, then in cell / facet-key / point order: the output is
//! deterministic. Cost is a few sorts of the facet list, O(n log n).

use std::collections::BTreeSet;
use std::f64::consts::TAU;

use glam::{DVec2, DVec3};
use rayon::prelude::*;

use super::facesort::sort_by_lead;
use super::{solid_signed_volume, tet_signed_volume, CellKind, Mesh, NO_MARKER};

mod spatial;
pub mod tau;
pub mod units;
pub(crate) use spatial::Dsu;
use spatial::Grid;

/// A cell is degenerate when |measure| ≤ `MEASURE_RTOL` · L^dim (L: its bounding-box
/// diagonal), see the module doc for the round-off floor.
pub const MEASURE_RTOL: f64 = 1e-12;
/// Distinct points closer than `POINT_RTOL` × the mesh bounding-box diagonal are duplicates.
pub const POINT_RTOL: f64 = 1e-10;
/// A vertex closer than `ON_FACET_RTOL` × a facet's longest edge to the facet lies on it.
pub const ON_FACET_RTOL: f64 = 1e-6;
/// Polygons with more vertices skip the O(k²) self-intersection test.
pub const POLYGON_SELF_INTERSECTION_MAX: usize = 256;

/// What kind of defect a finding reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize)]
pub enum FindingKind {
    /// Array lengths or indices inconsistent (see [`Mesh::check_consistency`]).
    Inconsistent,
    /// A point has a non-finite coordinate, or z ≠ 0 in a 2D mesh.
    BadPoint,
    /// A cell's (or boundary element's) kind does not fit the mesh dimension, its vertex
    /// count does not fit its kind, or it repeats a vertex.
    BadCell,
    /// Negative signed area/volume, or a twisted cell (negative corner): the cell is inverted.
    Inverted,
    /// Zero (or below tolerance) area/volume, or a flat corner.
    Degenerate,
    /// An edge (2D) or face (3D) shared by more than two cells.
    NonManifold,
    /// Two cells share an edge/face with the same orientation (one of them is flipped, or the
    /// mesh folds over).
    OrientationMismatch,
    /// A vertex lies on the interior of another cell's edge/face without being one of its
    /// vertices (a hanging node).
    HangingNode,
    /// 3D: two cells touch over the same points through different faces (a quad face
    /// against two triangles, or two diagonal splits that differ).
    NonConformal,
    /// Two points closer than the tolerance.
    DuplicatePoint,
    /// A point used by no cell.
    UnusedPoint,
    /// A boundary element whose edge/face is not a boundary edge/face of the cells.
    BoundaryMismatch,
    /// The boundary edges do not form closed loops (2D).
    OpenBoundary,
    /// 2D: two boundary edges cross (a wall or the outer boundary crosses itself or another
    /// loop): the mesh folds over itself even where every cell is positively oriented.
    CrossingBoundary,
    /// 3D: a sub-tetrahedron of DLR-TAU's dual-mesh check (cell centre, face centre, edge) is
    /// not positive although the cell itself is (see [`tau`]).
    TauCheck,
}

#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Finding {
    pub kind: FindingKind,
    /// Cell ids involved (0-based, in file order).
    pub cells: Vec<usize>,
    /// Point ids involved (0-based).
    pub points: Vec<usize>,
    /// Boundary element ids involved (0-based indices into `mesh.boundary`).
    pub boundary: Vec<usize>,
    pub message: String,
}

impl Finding {
    fn new(kind: FindingKind, cells: Vec<usize>, points: Vec<usize>, message: String) -> Self {
        Finding {
            kind,
            cells,
            points,
            boundary: Vec::new(),
            message,
        }
    }
}

/// A closed loop of boundary edges of a 2D mesh.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BoundaryLoop {
    /// Point ids in loop order (first not repeated), starting at the smallest id.
    pub points: Vec<usize>,
    /// Signed area enclosed (positive: counter-clockwise).
    pub signed_area: f64,
    /// True for the outer boundary (far field or overset fringe), false for an inner wall.
    pub outer: bool,
    /// Marker names present on the loop's edges (boundary elements), if any, in marker order.
    pub markers: Vec<String>,
    /// The region (see [`ValidationReport::regions`]) whose cells the loop bounds.
    pub region: usize,
}

#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct ValidationReport {
    pub findings: Vec<Finding>,
    /// 2D only: boundary loops, the outer one(s) first, then by region and decreasing |area|.
    pub loops: Vec<BoundaryLoop>,
    /// Number of connected regions (cells connected through shared edges/faces). Regions are
    /// numbered in the order of their smallest cell id.
    pub regions: usize,
    /// 2D: vertices where two or more boundary loops (or two parts of one) touch.
    pub pinch_points: Vec<usize>,
    /// Number of cell-boundary edges (2D) / faces (3D).
    pub boundary_facets: usize,
    /// Cell-boundary facets that no boundary element covers (informative: solvers such as
    /// SU2 want every boundary facet in a marker).
    pub unmarked_boundary_facets: usize,
    /// Length tolerance used for duplicate points: [`POINT_RTOL`] × bounding-box diagonal.
    pub length_tolerance: f64,
}

impl ValidationReport {
    pub fn is_valid(&self) -> bool {
        self.findings.is_empty()
    }

    /// Findings of one kind.
    pub fn of_kind(&self, kind: FindingKind) -> impl Iterator<Item = &Finding> + '_ {
        self.findings.iter().filter(move |f| f.kind == kind)
    }
}

/// Checks every invariant and reports all findings (not only the first).
pub fn validate(mesh: &Mesh) -> ValidationReport {
    validate_with_faces(mesh, false).0
}

/// The faces [`validate_with_faces`] matched on a 3D mesh without findings, so later
/// stages need not match them again.
#[derive(Debug, Clone, Default)]
pub(crate) struct MatchedFaces {
    /// The boundary faces as (cell, local face) in face-key order: the faces of exactly
    /// one cell, which is what [`shells_of_faces`](super::shells::shells_of_faces) needs.
    pub boundary: Vec<(u32, u32)>,
    /// Per face slot (the cells' faces numbered in cell order, each cell's in
    /// [`CellKind::faces`] order) the cell across it, `u32::MAX` on the boundary: the
    /// hole cutting's face topology (`holecut::blank3::Topo3`). Empty unless asked for.
    pub across: Vec<u32>,
}

/// [`validate`], and for a 3D mesh without findings its matched faces (`across`: with the
/// cell across every face slot, which only a prepare keeps).
pub(crate) fn validate_with_faces(
    mesh: &Mesh,
    across: bool,
) -> (ValidationReport, Option<MatchedFaces>) {
    if let Some(report) = inconsistent(mesh) {
        return (report, None);
    }
    let mut report = ValidationReport::default();
    let mut findings = Vec::new();
    let mut faces = None;
    let point_ok = check_points(mesh, &mut findings);
    let tol = POINT_RTOL * bbox_diagonal(mesh, &point_ok);
    report.length_tolerance = tol;

    let n = mesh.cells.len();
    let cell_ok: Vec<bool> = (0..n)
        .into_par_iter()
        .map(|i| structure_problem(mesh, i).is_none())
        .collect();
    let cell_findings: Vec<Option<Finding>> = (0..n)
        .into_par_iter()
        .map(|i| check_cell(mesh, i, cell_ok[i], &point_ok))
        .collect();
    if mesh.dim == 3 {
        // Only cells with no finding of their own: an inverted or flat cell fails TAU too,
        // and saying so twice helps nobody.
        findings.par_extend((0..n).into_par_iter().filter_map(|i| {
            let usable = cell_ok[i]
                && cell_findings[i].is_none()
                && mesh.cells.nodes(i).iter().all(|&v| point_ok[v as usize]);
            usable.then(|| tau::check(mesh, i)).flatten()
        }));
    }
    findings.extend(cell_findings.into_iter().flatten());
    unused_points(mesh, &mut findings);
    duplicate_points(mesh, &point_ok, tol, &mut findings);

    if mesh.dim == 2 {
        let topo = topology(mesh, &cell_ok, key2, lead2, false, &mut findings);
        finish(mesh, &topo, &point_ok, tol, &mut findings, &mut report);
        loops_2d(mesh, &topo, &mut findings, &mut report);
        crossing_boundary(mesh, &report.loops, tol, &mut findings);
    } else {
        let topo = topology(mesh, &cell_ok, key3, lead3, across, &mut findings);
        finish(mesh, &topo, &point_ok, tol, &mut findings, &mut report);
        non_conformal_3d(mesh, &topo, &mut findings);
        // With every cell usable and no finding, every face key is in one or two cells,
        // so the boundary facets are exactly the faces of one cell.
        if findings.is_empty() && cell_ok.iter().all(|&ok| ok) {
            faces = Some(MatchedFaces {
                boundary: topo.bnd.iter().map(|f| (f.cell, f.local as u32)).collect(),
                across: topo.across,
            });
        }
    }
    findings.sort_by_key(|f| f.kind);
    report.findings = findings;
    (report, faces)
}

/// The boundary loops of a 2D mesh that the merge assembled itself (a step's output, the
/// next step's background), with the structural findings (inconsistent arrays, bad cells,
/// edges in three or more cells, orientation): [`validate`] without its geometric checks
/// (duplicate and hanging points, boundary crossings, cell shapes), which the assembly keeps
/// by construction and the merged output's own validation repeats at the end. The loops are
/// [`validate`]'s, in its order.
pub(crate) fn boundary_loops_2d(mesh: &Mesh) -> ValidationReport {
    if let Some(report) = inconsistent(mesh) {
        return report;
    }
    let mut report = ValidationReport::default();
    let mut findings = Vec::new();
    let cell_ok: Vec<bool> = (0..mesh.cells.len())
        .into_par_iter()
        .map(|i| structure_problem(mesh, i).is_none())
        .collect();
    let topo = topology(mesh, &cell_ok, key2, lead2, false, &mut findings);
    report.regions = topo.regions;
    report.boundary_facets = topo.bnd.len();
    loops_2d(mesh, &topo, &mut findings, &mut report);
    findings.sort_by_key(|f| f.kind);
    report.findings = findings;
    report
}

/// The report of a mesh whose arrays do not fit together (nothing else can be checked), or
/// None.
fn inconsistent(mesh: &Mesh) -> Option<ValidationReport> {
    let msg = mesh.check_consistency().err()?;
    let mut report = ValidationReport::default();
    report.findings.push(Finding::new(
        FindingKind::Inconsistent,
        vec![],
        vec![],
        format!("{msg}; no further checks were run"),
    ));
    Some(report)
}

// ---------------------------------------------------------------------------------------------
// Points

fn list_ids(ids: &[usize]) -> String {
    const SHOW: usize = 10;
    let mut s = ids
        .iter()
        .take(SHOW)
        .map(|i| i.to_string())
        .collect::<Vec<_>>()
        .join(", ");
    if ids.len() > SHOW {
        s.push_str(&format!(", … ({} in all)", ids.len()));
    }
    s
}

fn check_points(mesh: &Mesh, findings: &mut Vec<Finding>) -> Vec<bool> {
    let ok: Vec<bool> = mesh.points.iter().map(|p| p.is_finite()).collect();
    let bad: Vec<usize> = (0..ok.len()).filter(|&i| !ok[i]).collect();
    if !bad.is_empty() {
        findings.push(Finding::new(
            FindingKind::BadPoint,
            vec![],
            bad.clone(),
            format!(
                "{} point(s) have a NaN or infinite coordinate: {}",
                bad.len(),
                list_ids(&bad)
            ),
        ));
    }
    if mesh.dim == 2 {
        let off: Vec<usize> = (0..ok.len())
            .filter(|&i| ok[i] && mesh.points[i].z != 0.0)
            .collect();
        if !off.is_empty() {
            findings.push(Finding::new(
                FindingKind::BadPoint,
                vec![],
                off.clone(),
                format!(
                    "{} point(s) of this 2D mesh have z ≠ 0 (first: point {} at z = {}): {}",
                    off.len(),
                    off[0],
                    mesh.points[off[0]].z,
                    list_ids(&off)
                ),
            ));
        }
    }
    ok
}

fn bbox_diagonal(mesh: &Mesh, point_ok: &[bool]) -> f64 {
    let mut lo = DVec3::splat(f64::INFINITY);
    let mut hi = DVec3::splat(f64::NEG_INFINITY);
    for (p, &ok) in mesh.points.iter().zip(point_ok) {
        if ok {
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
    }
    if lo.x > hi.x {
        return 0.0;
    }
    let d = (hi - lo).length();
    if d.is_finite() {
        d
    } else {
        f64::MAX
    }
}

fn unused_points(mesh: &Mesh, findings: &mut Vec<Finding>) {
    let mut used = vec![false; mesh.points.len()];
    for &v in mesh.cells.flat_nodes() {
        used[v as usize] = true;
    }
    let unused: Vec<usize> = (0..used.len()).filter(|&i| !used[i]).collect();
    if !unused.is_empty() {
        findings.push(Finding::new(
            FindingKind::UnusedPoint,
            vec![],
            unused.clone(),
            format!(
                "{} point(s) are used by no cell: {}",
                unused.len(),
                list_ids(&unused)
            ),
        ));
    }
}

fn duplicate_points(mesh: &Mesh, point_ok: &[bool], tol: f64, findings: &mut Vec<Finding>) {
    let ids: Vec<u32> = (0..mesh.points.len() as u32)
        .filter(|&i| point_ok[i as usize])
        .collect();
    if ids.len() < 2 {
        return;
    }
    let mut dsu = Dsu::new(mesh.points.len());
    if tol == 0.0 {
        // All finite points coincide (zero bounding box): one cluster, no grid needed.
        for w in ids.windows(2) {
            dsu.union(w[0], w[1]);
        }
    } else {
        // Cells much larger than tol: nearly every point needs only its own cell; a
        // neighbour cell is looked at only when the point is within tol of the shared face.
        let h = 1024.0 * tol;
        let origin = mesh.points[ids[0] as usize];
        let pairs: Vec<_> = ids
            .iter()
            .map(|&i| (Grid::key(origin, h, mesh.points[i as usize]), i))
            .collect();
        let grid = Grid::from_pairs(origin, h, pairs);
        let close: Vec<(u32, u32)> = ids
            .par_iter()
            .flat_map_iter(|&i| {
                let p = mesh.points[i as usize];
                let k = grid.cell_key(p);
                let frac = (p - origin) / h - DVec3::new(k[0] as f64, k[1] as f64, k[2] as f64);
                let f = [frac.x, frac.y, frac.z];
                let t = tol / h;
                let range = |a: usize| {
                    let lo = if f[a] < t { -1 } else { 0 };
                    let hi = if f[a] > 1.0 - t { 1 } else { 0 };
                    lo..=hi
                };
                let mut out = Vec::new();
                for dx in range(0) {
                    for dy in range(1) {
                        for dz in range(2) {
                            let key = [k[0] + dx, k[1] + dy, k[2] + dz];
                            for &j in grid.get(&key) {
                                if j > i && (mesh.points[j as usize] - p).length() <= tol {
                                    out.push((i, j));
                                }
                            }
                        }
                    }
                }
                out
            })
            .collect();
        for (i, j) in close {
            dsu.union(i, j);
        }
    }
    let mut clusters: Vec<(u32, u32)> = ids.iter().map(|&i| (dsu.find(i), i)).collect();
    clusters.sort_unstable();
    let mut i = 0;
    while i < clusters.len() {
        let r = clusters[i].0;
        let mut pts = Vec::new();
        while i < clusters.len() && clusters[i].0 == r {
            pts.push(clusters[i].1 as usize);
            i += 1;
        }
        if pts.len() < 2 {
            continue;
        }
        let p = mesh.points[pts[0]];
        findings.push(Finding::new(
            FindingKind::DuplicatePoint,
            vec![],
            pts.clone(),
            format!(
                "points {} coincide (within {:.1e}) at ({}, {}, {})",
                list_ids(&pts),
                tol,
                p.x,
                p.y,
                p.z
            ),
        ));
    }
}

// ---------------------------------------------------------------------------------------------
// Cells

fn describe(kind: CellKind, nodes: &[u32]) -> String {
    const SHOW: usize = 8;
    let mut s = nodes
        .iter()
        .take(SHOW)
        .map(|n| n.to_string())
        .collect::<Vec<_>>()
        .join(", ");
    if nodes.len() > SHOW {
        s.push_str(&format!(", … ({} vertices)", nodes.len()));
    }
    format!("{} on points ({s})", kind.name())
}

fn cell_desc(mesh: &Mesh, i: usize) -> String {
    format!(
        "cell {i} ({})",
        describe(mesh.cells.kind(i), mesh.cells.nodes(i))
    )
}

fn repeated_vertex(nodes: &[u32]) -> Option<u32> {
    if nodes.len() <= 16 {
        for a in 0..nodes.len() {
            if nodes[a + 1..].contains(&nodes[a]) {
                return Some(nodes[a]);
            }
        }
        None
    } else {
        let mut s = nodes.to_vec();
        s.sort_unstable();
        s.windows(2).find(|w| w[0] == w[1]).map(|w| w[0])
    }
}

/// What makes an element unusable for topology, if anything: dimension, vertex count,
/// repeated vertices.
fn element_problem(kind: CellKind, nodes: &[u32], dim: usize) -> Option<String> {
    if kind.dim() != dim {
        return Some(format!("is {}D, but {}D is expected here", kind.dim(), dim));
    }
    match kind.vertex_count() {
        Some(n) if n != nodes.len() => {
            return Some(format!(
                "has {} vertices, but a {} has {n}",
                nodes.len(),
                kind.name()
            ))
        }
        None if nodes.len() < 3 => {
            return Some(format!(
                "is a polygon with {} vertices (at least 3 needed)",
                nodes.len()
            ))
        }
        _ => {}
    }
    repeated_vertex(nodes).map(|v| format!("repeats point {v}"))
}

fn structure_problem(mesh: &Mesh, i: usize) -> Option<String> {
    element_problem(mesh.cells.kind(i), mesh.cells.nodes(i), mesh.dim)
}

/// Corner tetrahedra (vertex, then its three neighbours in right-handed order): all positive
/// for a valid cell. The pyramid apex has four neighbours and no corner tet of its own.
fn corner_tets(kind: CellKind) -> &'static [[usize; 4]] {
    match kind {
        CellKind::Hexahedron => &[
            [0, 1, 3, 4],
            [1, 2, 0, 5],
            [2, 3, 1, 6],
            [3, 0, 2, 7],
            [4, 7, 5, 0],
            [5, 4, 6, 1],
            [6, 5, 7, 2],
            [7, 6, 4, 3],
        ],
        CellKind::Prism => &[
            [0, 1, 2, 3],
            [1, 2, 0, 4],
            [2, 0, 1, 5],
            [3, 5, 4, 0],
            [4, 3, 5, 1],
            [5, 4, 3, 2],
        ],
        CellKind::Pyramid => &[[0, 1, 3, 4], [1, 2, 0, 4], [2, 3, 1, 4], [3, 0, 2, 4]],
        _ => &[],
    }
}

fn tri_area(a: DVec2, b: DVec2, c: DVec2) -> f64 {
    0.5 * (b - a).perp_dot(c - a)
}

fn segments_cross(a: DVec2, b: DVec2, c: DVec2, d: DVec2) -> bool {
    let o = |p: DVec2, q: DVec2, r: DVec2| (q - p).perp_dot(r - p);
    let (d1, d2) = (o(a, b, c), o(a, b, d));
    let (d3, d4) = (o(c, d, a), o(c, d, b));
    d1 * d2 < 0.0 && d3 * d4 < 0.0
}

/// Measure checks of one cell: at most one finding (`Inverted` or `Degenerate`), or a
/// `BadCell` finding for a structurally broken one.
/// `structure_ok`: what `structure_problem` said of the cell (the caller has asked it).
fn check_cell(mesh: &Mesh, i: usize, structure_ok: bool, point_ok: &[bool]) -> Option<Finding> {
    let kind = mesh.cells.kind(i);
    let nodes = mesh.cells.nodes(i);
    let all = || nodes.iter().map(|&n| n as usize).collect::<Vec<_>>();
    if let Some(why) = (!structure_ok)
        .then(|| structure_problem(mesh, i))
        .flatten()
    {
        return Some(Finding::new(
            FindingKind::BadCell,
            vec![i],
            all(),
            format!("{} {why}", cell_desc(mesh, i)),
        ));
    }
    if nodes.iter().any(|&n| !point_ok[n as usize]) {
        return None;
    }
    let p = |k: usize| mesh.points[nodes[k] as usize];
    let mut lo = DVec3::splat(f64::INFINITY);
    let mut hi = DVec3::splat(f64::NEG_INFINITY);
    for k in 0..nodes.len() {
        lo = lo.min(p(k));
        hi = hi.max(p(k));
    }
    let l = (hi - lo).length();
    let m = lo.abs().max(hi.abs()).max_element();
    let d = mesh.dim as i32;
    let tol = (MEASURE_RTOL * l.powi(d)).max(64.0 * f64::EPSILON * m * l.powi(d - 1));
    let what = if d == 2 { "area" } else { "volume" };
    let inverted = |msg: String, pts: Vec<usize>| {
        Some(Finding::new(
            FindingKind::Inverted,
            vec![i],
            pts,
            format!("{} {msg}", cell_desc(mesh, i)),
        ))
    };
    let degenerate = |msg: String, pts: Vec<usize>| {
        Some(Finding::new(
            FindingKind::Degenerate,
            vec![i],
            pts,
            format!("{} {msg}", cell_desc(mesh, i)),
        ))
    };

    if d == 2 {
        let q = |k: usize| p(k).truncate();
        let o = q(0);
        let mut area = 0.0;
        for k in 1..nodes.len() - 1 {
            area += (q(k) - o).perp_dot(q(k + 1) - o);
        }
        area *= 0.5;
        if area < -tol {
            return inverted(
                format!("is inverted: signed area {area:.3e} < 0 (its vertices turn clockwise)"),
                all(),
            );
        }
        let twisted = match kind {
            CellKind::Quad => {
                let t = |a, b, c| tri_area(q(a), q(b), q(c));
                let ok1 = t(0, 1, 2) >= -tol && t(0, 2, 3) >= -tol;
                let ok2 = t(1, 2, 3) >= -tol && t(1, 3, 0) >= -tol;
                !(ok1 || ok2)
            }
            CellKind::Polygon
                if nodes.len() > 3 && nodes.len() <= POLYGON_SELF_INTERSECTION_MAX =>
            {
                let k = nodes.len();
                let mut crossing = false;
                'outer: for a in 0..k {
                    for b in a + 2..k {
                        if (b + 1) % k == a {
                            continue;
                        }
                        if segments_cross(q(a), q((a + 1) % k), q(b), q((b + 1) % k)) {
                            crossing = true;
                            break 'outer;
                        }
                    }
                }
                crossing
            }
            _ => false,
        };
        if twisted {
            return inverted(
                format!(
                    "is twisted: its edges cross each other (self-intersecting, bow-tie), \
                     signed area {area:.3e}"
                ),
                all(),
            );
        }
        if area.abs() <= tol {
            return degenerate(
                format!("is degenerate: {what} {area:.3e} is within the tolerance {tol:.1e}"),
                all(),
            );
        }
        return None;
    }

    let vol = if kind == CellKind::Tetra {
        tet_signed_volume(p(0), p(1), p(2), p(3))
    } else {
        solid_signed_volume(kind, nodes, &mesh.points)
    };
    if vol < -tol {
        return inverted(
            format!(
                "is inverted: signed volume {vol:.3e} < 0 (its vertices are in mirrored order)"
            ),
            all(),
        );
    }
    // On the stack: a list per prism or hexahedron is an allocation per cell.
    let mut corner_buf = [(0usize, 0.0f64); 8];
    let tets = corner_tets(kind);
    for (slot, c) in corner_buf.iter_mut().zip(tets) {
        *slot = (c[0], tet_signed_volume(p(c[0]), p(c[1]), p(c[2]), p(c[3])));
    }
    let corners = &corner_buf[..tets.len()];
    let neg: Vec<usize> = corners.iter().filter(|c| c.1 < -tol).map(|c| c.0).collect();
    let list = |ks: &[usize]| {
        ks.iter()
            .map(|&k| format!("{k} (point {})", nodes[k]))
            .collect::<Vec<_>>()
            .join(", ")
    };
    if !neg.is_empty() {
        return inverted(
            format!(
                "is twisted: negative corner volume (Jacobian) at local corner(s) {}, \
                 total volume {vol:.3e}",
                list(&neg)
            ),
            neg.iter().map(|&k| nodes[k] as usize).collect(),
        );
    }
    if vol.abs() <= tol {
        return degenerate(
            format!("is degenerate: {what} {vol:.3e} is within the tolerance {tol:.1e}"),
            all(),
        );
    }
    let flat: Vec<usize> = corners
        .iter()
        .filter(|c| c.1.abs() <= tol)
        .map(|c| c.0)
        .collect();
    if !flat.is_empty() {
        return degenerate(
            format!(
                "has a flat corner (zero corner volume: its three edges there are coplanar) \
                 at local corner(s) {}",
                list(&flat)
            ),
            flat.iter().map(|&k| nodes[k] as usize).collect(),
        );
    }
    None
}

// ---------------------------------------------------------------------------------------------
// Facets and conformity

/// Vertices of facet `local` of a cell: edge `local` (2D) or face `local` (3D), in the
/// cell's orientation (outward faces).
pub(crate) fn facet_nodes(mesh: &Mesh, cell: usize, local: usize) -> ([u32; 4], usize) {
    let faces = (mesh.dim == 3).then(|| mesh.cells.kind(cell).faces());
    facet_of(mesh.cells.nodes(cell), faces, local)
}

/// Every facet of `cell` in local order, as [`facet_nodes`] gives them, with the cell's
/// nodes and kind looked up once (every face of every cell passes here in `topology`).
fn cell_facets(mesh: &Mesh, cell: usize) -> impl Iterator<Item = ([u32; 4], usize)> + '_ {
    let nodes = mesh.cells.nodes(cell);
    let faces = (mesh.dim == 3).then(|| mesh.cells.kind(cell).faces());
    let count = faces.map_or(nodes.len(), |f| f.len());
    (0..count).map(move |local| facet_of(nodes, faces, local))
}

fn facet_count(mesh: &Mesh, cell: usize) -> usize {
    if mesh.dim == 2 {
        mesh.cells.nodes(cell).len()
    } else {
        mesh.cells.kind(cell).faces().len()
    }
}

/// Facet `local` of a cell with `nodes`: an edge in 2D (`faces` None), else its face.
fn facet_of(nodes: &[u32], faces: Option<&[&[usize]]>, local: usize) -> ([u32; 4], usize) {
    let mut v = [u32::MAX; 4];
    match faces {
        None => {
            v[0] = nodes[local];
            v[1] = nodes[(local + 1) % nodes.len()];
            (v, 2)
        }
        Some(faces) => {
            let f = faces[local];
            for (k, &l) in f.iter().enumerate() {
                v[k] = nodes[l];
            }
            (v, f.len())
        }
    }
}

/// Edge key: sorted pair; `fwd` when traversed from the smaller id.
fn key2(v: &[u32]) -> (u64, bool) {
    let (a, b) = (v[0], v[1]);
    ((a.min(b) as u64) << 32 | a.max(b) as u64, a < b)
}

/// The smallest vertex of an edge key (the order's leading part, see [`sort_by_lead`]).
fn lead2(k: &u64) -> u32 {
    (k >> 32) as u32
}

/// The smallest vertex of a face key.
fn lead3(k: &[u32; 4]) -> u32 {
    k[0]
}

/// Face key: sorted ids padded with `u32::MAX`. `fwd`: with the face rotated to start at its
/// smallest id, the next id is smaller than the previous one; opposite traversals of a
/// face always differ in `fwd`.
pub(crate) fn key3(v: &[u32]) -> ([u32; 4], bool) {
    let n = v.len();
    let mut k = [u32::MAX; 4];
    k[..n].copy_from_slice(v);
    if !(3..=4).contains(&n) {
        k[..n].sort_unstable();
        let m = (0..n).min_by_key(|&i| v[i]).unwrap_or(0);
        return (k, v[(m + 1) % n] < v[(m + n - 1) % n]);
    }
    // Every face of every cell comes here: a sorting network and the first smallest id's
    // neighbours without a division (the general path's results, a few times faster).
    let mut order = |a: usize, b: usize| {
        if k[a] > k[b] {
            k.swap(a, b);
        }
    };
    if n == 3 {
        order(0, 1);
        order(1, 2);
        order(0, 1);
    } else {
        order(0, 1);
        order(2, 3);
        order(0, 2);
        order(1, 3);
        order(1, 2);
    }
    let mut m = 0;
    for i in 1..n {
        if v[i] < v[m] {
            m = i;
        }
    }
    let next = if m + 1 == n { 0 } else { m + 1 };
    let prev = if m == 0 { n - 1 } else { m - 1 };
    (k, v[next] < v[prev])
}

/// Cyclic sequence of a face, rotated to its smallest id and read in the direction of the
/// smaller neighbour: equal for two faces exactly when they are the same polygon.
fn canonical_cycle(v: &[u32]) -> Vec<u32> {
    let n = v.len();
    let m = (0..n).min_by_key(|&i| v[i]).unwrap_or(0);
    let step = if v[(m + 1) % n] < v[(m + n - 1) % n] {
        1
    } else {
        n - 1
    };
    (0..n).map(|k| v[(m + k * step) % n]).collect()
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
struct Rec<K> {
    key: K,
    cell: u32,
    /// local facet index << 1 | fwd
    lf: u32,
}

impl<K> Rec<K> {
    fn local(&self) -> usize {
        (self.lf >> 1) as usize
    }
    fn fwd(&self) -> bool {
        self.lf & 1 == 1
    }
}

/// Boundary facet: a facet of exactly one cell.
#[derive(Debug, Clone, Copy)]
struct BFacet {
    cell: u32,
    verts: [u32; 4],
    len: u8,
    /// Local facet index in the cell.
    local: u8,
}

impl BFacet {
    fn verts(&self) -> &[u32] {
        &self.verts[..self.len as usize]
    }
}

struct Topo<K> {
    /// Boundary facets in key order, and their keys.
    bnd: Vec<BFacet>,
    bkeys: Vec<K>,
    /// Region of each cell (`u32::MAX` for a `BadCell`).
    region: Vec<u32>,
    regions: usize,
    /// Per boundary element: index into `bnd` when it matches a boundary facet.
    elem_facet: Vec<Option<usize>>,
    /// Per face slot the cell across it (`u32::MAX`: none) when asked; else empty.
    across: Vec<u32>,
}

fn facet_name(dim: usize) -> &'static str {
    if dim == 2 {
        "edge"
    } else {
        "face"
    }
}

fn join(v: &[u32]) -> String {
    v.iter()
        .map(|x| x.to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

fn topology<K: Copy + Ord + Send + Sync>(
    mesh: &Mesh,
    cell_ok: &[bool],
    keyfn: fn(&[u32]) -> (K, bool),
    lead: fn(&K) -> u32,
    match_across: bool,
    findings: &mut Vec<Finding>,
) -> Topo<K> {
    let n = mesh.cells.len();
    let fname = facet_name(mesh.dim);
    // Built in fixed blocks of cells (an unindexed flat_map collects through a list of
    // pieces, slower than the sort that follows).
    let blocks: Vec<Vec<Rec<K>>> = crate::par::in_blocks(n, CELLS_PER_BLOCK, |cells| {
        let mut out = Vec::with_capacity(cells.len() * 4);
        for i in cells.filter(|&i| cell_ok[i]) {
            out.extend(cell_facets(mesh, i).enumerate().map(|(l, (v, len))| {
                let (key, fwd) = keyfn(&v[..len]);
                Rec {
                    key,
                    cell: i as u32,
                    lf: (l as u32) << 1 | fwd as u32,
                }
            }));
        }
        out
    });
    let recs = sort_by_lead(&blocks, mesh.points.len(), |r| lead(&r.key));
    drop(blocks);

    // When asked (3D): the cell across each face slot (see MatchedFaces).
    let (face_off, mut across) = if match_across {
        let mut off = Vec::with_capacity(n + 1);
        off.push(0u32);
        for i in 0..n {
            off.push(off[i] + facet_count(mesh, i) as u32);
        }
        let slots = off[n] as usize;
        (off, vec![u32::MAX; slots])
    } else {
        (Vec::new(), Vec::new())
    };
    let mut dsu = Dsu::new(n);
    let mut bnd = Vec::new();
    let mut bkeys = Vec::new();
    let mut i = 0;
    while i < recs.len() {
        let mut j = i + 1;
        while j < recs.len() && recs[j].key == recs[i].key {
            j += 1;
        }
        let g = &recs[i..j];
        // The facet's vertices only where needed: fetching them is a cache miss per face,
        // and a well-matched interior face needs only its length.
        let c0 = g[0].cell as usize;
        let len0 = if mesh.dim == 2 {
            2
        } else {
            mesh.cells.kind(c0).faces()[g[0].local()].len()
        };
        let nodes0 = || facet_nodes(mesh, c0, g[0].local()).0;
        match g.len() {
            1 => {
                let nodes0 = nodes0();
                bnd.push(BFacet {
                    cell: g[0].cell,
                    verts: nodes0,
                    len: len0 as u8,
                    local: g[0].local() as u8,
                });
                bkeys.push(g[0].key);
            }
            2 => {
                let (a, b) = (g[0].cell as usize, g[1].cell as usize);
                dsu.union(a as u32, b as u32);
                if !across.is_empty() {
                    across[face_off[a] as usize + g[0].local()] = b as u32;
                    across[face_off[b] as usize + g[1].local()] = a as u32;
                }
                // Built only for a finding: one allocation per interior face adds up.
                let pts = |v0: &[u32]| -> Vec<usize> { v0.iter().map(|&x| x as usize).collect() };
                if g[0].fwd() == g[1].fwd() {
                    let nodes0 = nodes0();
                    let v0 = &nodes0[..len0];
                    findings.push(Finding::new(
                        FindingKind::OrientationMismatch,
                        vec![a, b],
                        pts(v0),
                        format!(
                            "cells {a} and {b} traverse their common {fname} ({}) in the same \
                             direction: one of them is inverted, or the mesh folds over here",
                            join(v0)
                        ),
                    ));
                } else if len0 == 4 {
                    let nodes0 = nodes0();
                    let v0 = &nodes0[..len0];
                    let (v1, _) = facet_nodes(mesh, b, g[1].local());
                    if canonical_cycle(v0) != canonical_cycle(&v1) {
                        findings.push(Finding::new(
                            FindingKind::NonConformal,
                            vec![a, b],
                            pts(v0),
                            format!(
                                "cells {a} and {b} have faces on the same four points in a \
                                 different order: ({}) and ({})",
                                join(v0),
                                join(&v1)
                            ),
                        ));
                    }
                }
            }
            _ => {
                let nodes0 = nodes0();
                let v0 = &nodes0[..len0];
                for r in &g[1..] {
                    dsu.union(g[0].cell, r.cell);
                }
                let cells: Vec<usize> = g.iter().map(|r| r.cell as usize).collect();
                findings.push(Finding::new(
                    FindingKind::NonManifold,
                    cells.clone(),
                    v0.iter().map(|&x| x as usize).collect(),
                    format!(
                        "{fname} ({}) is shared by {} cells ({}); an interior {fname} must be \
                         shared by exactly two",
                        join(v0),
                        g.len(),
                        list_ids(&cells)
                    ),
                ));
            }
        }
        i = j;
    }

    let mut region = vec![u32::MAX; n];
    let mut root_region = vec![u32::MAX; n];
    let mut regions = 0usize;
    for c in 0..n {
        if cell_ok[c] {
            let r = dsu.find(c as u32) as usize;
            if root_region[r] == u32::MAX {
                root_region[r] = regions as u32;
                regions += 1;
            }
            region[c] = root_region[r];
        }
    }

    // Boundary elements.
    let bdim = mesh.dim - 1;
    let mut elem_facet = vec![None; mesh.boundary.len()];
    for e in 0..mesh.boundary.len() {
        let kind = mesh.boundary.kind(e);
        let nodes = mesh.boundary.nodes(e);
        // Only for a finding: a string per element adds up on large boundaries.
        let desc = || {
            let marker = match mesh.boundary_marker[e] {
                NO_MARKER => String::new(),
                m => format!(" (marker '{}')", mesh.markers[m as usize].name),
            };
            format!("boundary element {e}{marker}, a {}", describe(kind, nodes))
        };
        let problem = element_problem(kind, nodes, bdim).or_else(|| {
            (mesh.dim == 3 && kind == CellKind::Polygon)
                .then(|| "is a polygon, but the faces of 3D cells are triangles or quads".into())
        });
        let elem_finding = |kind: FindingKind, msg: String| {
            let mut f = Finding::new(
                kind,
                vec![],
                nodes.iter().map(|&x| x as usize).collect(),
                format!("{}, {msg}", desc()),
            );
            f.boundary = vec![e];
            f
        };
        if let Some(why) = problem {
            findings.push(elem_finding(FindingKind::BadCell, why));
            continue;
        }
        let (key, _) = keyfn(nodes);
        let lo = recs.partition_point(|r| r.key < key);
        let hi = recs.partition_point(|r| r.key <= key);
        match hi - lo {
            0 => findings.push(elem_finding(
                FindingKind::BoundaryMismatch,
                format!("is not a {fname} of any cell"),
            )),
            1 => elem_facet[e] = bkeys.binary_search(&key).ok(),
            _ => {
                let cells: Vec<usize> = recs[lo..hi].iter().map(|r| r.cell as usize).collect();
                let mut f = elem_finding(
                    FindingKind::BoundaryMismatch,
                    format!(
                        "lies inside the domain: its {fname} is shared by cells {}",
                        list_ids(&cells)
                    ),
                );
                f.cells = cells;
                findings.push(f);
            }
        }
    }

    Topo {
        bnd,
        bkeys,
        region,
        regions,
        elem_facet,
        across,
    }
}

/// Report fields common to 2D and 3D, and the hanging-node search.
fn finish<K>(
    mesh: &Mesh,
    topo: &Topo<K>,
    point_ok: &[bool],
    tol: f64,
    findings: &mut Vec<Finding>,
    report: &mut ValidationReport,
) {
    report.regions = topo.regions;
    report.boundary_facets = topo.bnd.len();
    let mut covered = vec![false; topo.bnd.len()];
    for f in topo.elem_facet.iter().flatten() {
        covered[*f] = true;
    }
    report.unmarked_boundary_facets = covered.iter().filter(|&&c| !c).count();
    hanging_nodes(mesh, &topo.bnd, point_ok, tol, findings);
}

// ---------------------------------------------------------------------------------------------
// Hanging nodes

/// True when `p` lies on segment `ab` strictly between its ends.
fn on_segment(p: DVec3, a: DVec3, b: DVec3, tol: f64) -> bool {
    let ab = b - a;
    let l2 = ab.length_squared();
    if l2 == 0.0 {
        return false;
    }
    let t = (p - a).dot(ab) / l2;
    if t <= 0.0 || t >= 1.0 {
        return false;
    }
    let dist = (a + ab * t - p).length();
    dist <= (ON_FACET_RTOL * l2.sqrt()).max(tol) && (p - a).length() > tol && (p - b).length() > tol
}

/// True when `p` lies on the closed triangle `abc` (edges included) away from its corners.
fn on_triangle(p: DVec3, a: DVec3, b: DVec3, c: DVec3, tol: f64) -> bool {
    let n = (b - a).cross(c - a);
    let nn = n.length_squared();
    if nn == 0.0 {
        return false;
    }
    let l = (b - a).length().max((c - b).length()).max((a - c).length());
    let dist = (p - a).dot(n).abs() / nn.sqrt();
    if dist > (ON_FACET_RTOL * l).max(tol) {
        return false;
    }
    let u = (b - p).cross(c - p).dot(n) / nn;
    let v = (c - p).cross(a - p).dot(n) / nn;
    let w = 1.0 - u - v;
    let m = -ON_FACET_RTOL;
    u >= m
        && v >= m
        && w >= m
        && (p - a).length() > tol
        && (p - b).length() > tol
        && (p - c).length() > tol
}

fn hanging_nodes(
    mesh: &Mesh,
    bnd: &[BFacet],
    point_ok: &[bool],
    tol: f64,
    findings: &mut Vec<Finding>,
) {
    let pt = |v: u32| mesh.points[v as usize];
    let usable: Vec<usize> = (0..bnd.len())
        .filter(|&f| bnd[f].verts().iter().all(|&v| point_ok[v as usize]))
        .collect();
    if usable.is_empty() {
        return;
    }
    let mut verts: Vec<u32> = usable
        .iter()
        .flat_map(|&f| bnd[f].verts().iter().copied())
        .collect();
    verts.sort_unstable();
    verts.dedup();

    let boxes: Vec<(DVec3, DVec3)> = usable
        .iter()
        .map(|&f| {
            let vs = bnd[f].verts();
            let mut lo = pt(vs[0]);
            let mut hi = lo;
            for &v in vs {
                lo = lo.min(pt(v));
                hi = hi.max(pt(v));
            }
            let l = (hi - lo).max_element();
            let pad = DVec3::splat((ON_FACET_RTOL * 2.0 * l).max(tol));
            (lo - pad, hi + pad)
        })
        .collect();
    let mean = boxes.iter().map(|b| (b.1 - b.0).max_element()).sum::<f64>() / boxes.len() as f64;
    let h0 = if mean.is_finite() && mean > 0.0 {
        mean
    } else {
        1.0
    };
    let grid = Grid::from_boxes(boxes[0].0, h0, &boxes);

    let hits: Vec<Finding> = verts
        .par_iter()
        .filter_map(|&v| {
            let p = pt(v);
            let mut on: Vec<usize> = Vec::new();
            for &b in grid.get(&grid.cell_key(p)) {
                let f = &bnd[usable[b as usize]];
                let vs = f.verts();
                if vs.contains(&v) {
                    continue;
                }
                let lies = match vs.len() {
                    2 => on_segment(p, pt(vs[0]), pt(vs[1]), tol),
                    3 => on_triangle(p, pt(vs[0]), pt(vs[1]), pt(vs[2]), tol),
                    _ => {
                        on_triangle(p, pt(vs[0]), pt(vs[1]), pt(vs[2]), tol)
                            || on_triangle(p, pt(vs[0]), pt(vs[2]), pt(vs[3]), tol)
                    }
                };
                if lies {
                    on.push(usable[b as usize]);
                }
            }
            if on.is_empty() {
                return None;
            }
            on.sort_unstable();
            let mut cells: Vec<usize> = on.iter().map(|&f| bnd[f].cell as usize).collect();
            cells.sort_unstable();
            cells.dedup();
            let what = on
                .iter()
                .map(|&f| {
                    format!(
                        "{} ({}) of cell {}",
                        facet_name(mesh.dim),
                        join(bnd[f].verts()),
                        bnd[f].cell
                    )
                })
                .collect::<Vec<_>>()
                .join(", ");
            Some(Finding::new(
                FindingKind::HangingNode,
                cells,
                vec![v as usize],
                format!(
                    "point {v} is a hanging node: it lies on {what} without being a vertex \
                     there, so the cells on either side are not conformal"
                ),
            ))
        })
        .collect();
    findings.extend(hits);
}

// ---------------------------------------------------------------------------------------------
// 3D: non-conformal faces over the same points

fn newell_normal(mesh: &Mesh, vs: &[u32]) -> DVec3 {
    let mut n = DVec3::ZERO;
    for k in 0..vs.len() {
        let a = mesh.points[vs[k] as usize];
        let b = mesh.points[vs[(k + 1) % vs.len()] as usize];
        n += (a - b).cross(a + b) * -0.5;
    }
    n
}

fn non_conformal_3d(mesh: &Mesh, topo: &Topo<[u32; 4]>, findings: &mut Vec<Finding>) {
    let bnd = &topo.bnd;
    let lookup = |vs: &[u32]| topo.bkeys.binary_search(&key3(vs).0).ok();
    // Edges of boundary triangles, to find pairs of boundary triangles sharing an edge.
    let mut edges: Vec<(u64, u32)> = Vec::new();
    for (f, b) in bnd.iter().enumerate() {
        if b.len == 3 {
            let vs = b.verts();
            for k in 0..3 {
                edges.push((key2(&[vs[k], vs[(k + 1) % 3]]).0, f as u32));
            }
        }
    }
    edges.par_sort_unstable();
    let mut seen: BTreeSet<[u32; 4]> = BTreeSet::new();
    let mut out = Vec::new();
    let mut i = 0;
    while i < edges.len() {
        let mut j = i + 1;
        while j < edges.len() && edges[j].0 == edges[i].0 {
            j += 1;
        }
        let (ea, ec) = ((edges[i].0 >> 32) as u32, edges[i].0 as u32);
        for x in i..j {
            for y in x + 1..j {
                let (f1, f2) = (edges[x].1 as usize, edges[y].1 as usize);
                let opp = |f: usize| {
                    *bnd[f]
                        .verts()
                        .iter()
                        .find(|&&v| v != ea && v != ec)
                        .unwrap_or(&ea)
                };
                let (b, d) = (opp(f1), opp(f2));
                if b == d {
                    continue;
                }
                let quad = key3(&[ea, b, ec, d]).0;
                if seen.contains(&quad) {
                    continue;
                }
                let n1 = newell_normal(mesh, bnd[f1].verts());
                let n2 = newell_normal(mesh, bnd[f2].verts());
                if n1.dot(n2) <= 0.0 {
                    continue; // folded, not a flat quad split in two
                }
                let mut others: Vec<usize> = Vec::new();
                let mut what = "";
                if let Some(q) = lookup(&quad).filter(|&q| bnd[q].len == 4) {
                    if newell_normal(mesh, bnd[q].verts()).dot(n1 + n2) < 0.0 {
                        others.push(q);
                        what = "a quad face against two triangles";
                    }
                } else if let (Some(f3), Some(f4)) = (lookup(&[ea, b, d]), lookup(&[b, ec, d])) {
                    let n3 = newell_normal(mesh, bnd[f3].verts());
                    let n4 = newell_normal(mesh, bnd[f4].verts());
                    if n3.dot(n4) > 0.0 && (n1 + n2).dot(n3 + n4) < 0.0 {
                        others.extend([f3, f4]);
                        what = "two triangle pairs split along different diagonals";
                    }
                }
                if others.is_empty() {
                    continue;
                }
                seen.insert(quad);
                let faces: Vec<usize> = [f1, f2].into_iter().chain(others).collect();
                let mut cells: Vec<usize> = faces.iter().map(|&f| bnd[f].cell as usize).collect();
                cells.sort_unstable();
                cells.dedup();
                let desc = faces
                    .iter()
                    .map(|&f| format!("({}) of cell {}", join(bnd[f].verts()), bnd[f].cell))
                    .collect::<Vec<_>>()
                    .join(", ");
                out.push(Finding::new(
                    FindingKind::NonConformal,
                    cells,
                    quad.iter().map(|&v| v as usize).collect(),
                    format!(
                        "the cells around points ({}) meet through {what}: faces {desc} \
                         overlap without being shared",
                        join(&quad)
                    ),
                ));
            }
        }
        i = j;
    }
    findings.extend(out);
}

// ---------------------------------------------------------------------------------------------
// 2D loops

fn point_in_polygon(p: DVec2, poly: &[DVec2]) -> bool {
    let mut inside = false;
    let n = poly.len();
    let mut j = n - 1;
    for i in 0..n {
        let (a, b) = (poly[i], poly[j]);
        if (a.y > p.y) != (b.y > p.y) && p.x < (b.x - a.x) * (p.y - a.y) / (b.y - a.y) + a.x {
            inside = !inside;
        }
        j = i;
    }
    inside
}

fn loops_2d(
    mesh: &Mesh,
    topo: &Topo<u64>,
    findings: &mut Vec<Finding>,
    report: &mut ValidationReport,
) {
    let bnd = &topo.bnd;
    let np = mesh.points.len();
    let ne = bnd.len();
    let edge = |e: usize| (bnd[e].verts[0], bnd[e].verts[1]);
    let mut outdeg = vec![0u32; np + 1];
    let mut indeg = vec![0u32; np];
    for e in 0..ne {
        let (u, v) = edge(e);
        outdeg[u as usize] += 1;
        indeg[v as usize] += 1;
    }
    // CSR of outgoing edges, in edge order within a vertex.
    let mut start = vec![0u32; np + 1];
    for v in 0..np {
        start[v + 1] = start[v] + outdeg[v];
    }
    let mut fill = start.clone();
    let mut out = vec![0u32; ne];
    for e in 0..ne {
        let u = edge(e).0 as usize;
        out[fill[u] as usize] = e as u32;
        fill[u] += 1;
    }
    let outs = |v: u32| &out[start[v as usize] as usize..start[v as usize + 1] as usize];

    let mut touched: Vec<u32> = (0..ne).flat_map(|e| [edge(e).0, edge(e).1]).collect();
    touched.sort_unstable();
    touched.dedup();
    let mut vertex_cells: Vec<(u32, u32)> = (0..ne)
        .flat_map(|e| [(edge(e).0, bnd[e].cell), (edge(e).1, bnd[e].cell)])
        .collect();
    vertex_cells.sort_unstable();
    vertex_cells.dedup();
    for &v in &touched {
        let (i, o) = (indeg[v as usize], outdeg[v as usize]);
        if i != o {
            let lo = vertex_cells.partition_point(|x| x.0 < v);
            let hi = vertex_cells.partition_point(|x| x.0 <= v);
            let cells: Vec<usize> = vertex_cells[lo..hi].iter().map(|x| x.1 as usize).collect();
            findings.push(Finding::new(
                FindingKind::OpenBoundary,
                cells,
                vec![v as usize],
                format!(
                    "point {v} has {i} incoming and {o} outgoing boundary edges: the \
                     boundary does not close into loops here (an inverted cell or a \
                     non-manifold edge nearby)"
                ),
            ));
        } else if i >= 2 {
            report.pinch_points.push(v as usize);
        }
    }

    let pt = |v: u32| mesh.points[v as usize].truncate();
    let mut used = vec![false; ne];
    let mut raw: Vec<Vec<usize>> = Vec::new();
    // Chains from vertices with surplus outgoing edges first, so that closed loops are not
    // broken by a walk that would start inside an open chain.
    let starts = (0..ne)
        .filter(|&e| {
            let u = edge(e).0 as usize;
            outdeg[u] > indeg[u]
        })
        .chain(0..ne);
    for s in starts {
        if used[s] {
            continue;
        }
        used[s] = true;
        let mut path = vec![s];
        let mut cur = s;
        let closed = loop {
            let (u, v) = edge(cur);
            let back = pt(u) - pt(v);
            let best = outs(v)
                .iter()
                .map(|&e| e as usize)
                .filter(|&e| !used[e] || e == s)
                .map(|e| {
                    let d = pt(edge(e).1) - pt(v);
                    let mut cw = -back.perp_dot(d).atan2(back.dot(d));
                    if cw <= 0.0 {
                        cw += TAU;
                    }
                    (cw, e)
                })
                .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            match best {
                None => break false,
                Some((_, e)) if e == s => break true,
                Some((_, e)) => {
                    used[e] = true;
                    path.push(e);
                    cur = e;
                }
            }
        };
        if closed {
            raw.push(path);
        }
    }

    let mut loops: Vec<BoundaryLoop> = Vec::with_capacity(raw.len());
    // Markers per boundary facet from the matched boundary elements.
    let mut facet_markers: Vec<(usize, u32)> = topo
        .elem_facet
        .iter()
        .enumerate()
        .filter_map(|(e, f)| f.map(|f| (f, mesh.boundary_marker[e])))
        .filter(|&(_, m)| m != NO_MARKER)
        .collect();
    facet_markers.sort_unstable();
    facet_markers.dedup();
    for path in raw {
        let mut points: Vec<usize> = path.iter().map(|&e| edge(e).0 as usize).collect();
        let m = (0..points.len()).min_by_key(|&k| points[k]).unwrap_or(0);
        points.rotate_left(m);
        let poly: Vec<DVec2> = points.iter().map(|&v| pt(v as u32)).collect();
        let o = poly[0];
        let mut area = 0.0;
        for k in 1..poly.len().saturating_sub(1) {
            area += (poly[k] - o).perp_dot(poly[k + 1] - o);
        }
        let mut marks: Vec<u32> = path
            .iter()
            .flat_map(|&e| {
                let lo = facet_markers.partition_point(|x| x.0 < e);
                facet_markers[lo..]
                    .iter()
                    .take_while(move |x| x.0 == e)
                    .map(|x| x.1)
            })
            .collect();
        marks.sort_unstable();
        marks.dedup();
        loops.push(BoundaryLoop {
            points,
            signed_area: 0.5 * area,
            outer: false,
            markers: marks
                .iter()
                .map(|&m| mesh.markers[m as usize].name.clone())
                .collect(),
            region: topo.region[bnd[path[0]].cell as usize] as usize,
        });
    }

    // Outer classification, per region from the largest loop down.
    let mut order: Vec<usize> = (0..loops.len()).collect();
    let rank = |l: &BoundaryLoop| (l.region, std::cmp::Reverse(OrdF64(l.signed_area.abs())));
    order.sort_by(|&a, &b| {
        rank(&loops[a])
            .cmp(&rank(&loops[b]))
            .then(loops[a].points[0].cmp(&loops[b].points[0]))
    });
    let polys: Vec<Vec<DVec2>> = loops
        .iter()
        .map(|l| l.points.iter().map(|&v| pt(v as u32)).collect())
        .collect();
    let bbox = |p: &[DVec2]| {
        p.iter().fold(
            (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY)),
            |(lo, hi), &q| (lo.min(q), hi.max(q)),
        )
    };
    let mut outers: Vec<(usize, Vec<usize>)> = Vec::new(); // loop, its sorted points
    for &l in &order {
        let (llo, lhi) = bbox(&polys[l]);
        let contained = outers
            .iter()
            .filter(|(o, _)| loops[*o].region == loops[l].region)
            .any(|(o, opts)| {
                let (olo, ohi) = bbox(&polys[*o]);
                if llo.cmplt(olo).any() || lhi.cmpgt(ohi).any() {
                    return false;
                }
                // The first vertex of l not on o decides.
                loops[l]
                    .points
                    .iter()
                    .zip(&polys[l])
                    .find(|(v, _)| opts.binary_search(v).is_err())
                    .is_some_and(|(_, &p)| point_in_polygon(p, &polys[*o]))
            });
        if !contained {
            loops[l].outer = true;
            let mut s = loops[l].points.clone();
            s.sort_unstable();
            outers.push((l, s));
        }
    }
    let mut keyed: Vec<(bool, usize, usize)> = order
        .iter()
        .enumerate()
        .map(|(rank, &l)| (!loops[l].outer, rank, l))
        .collect();
    keyed.sort_unstable();
    let mut slots: Vec<Option<BoundaryLoop>> = loops.into_iter().map(Some).collect();
    report.loops = keyed
        .into_iter()
        .filter_map(|(_, _, l)| slots[l].take())
        .collect();
}

/// Total order on f64 for sort keys.
#[derive(Debug, Clone, Copy, PartialEq)]
struct OrdF64(f64);

impl Eq for OrdF64 {}

impl PartialOrd for OrdF64 {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for OrdF64 {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.0.total_cmp(&other.0)
    }
}

// ---------------------------------------------------------------------------------------------
// Crossing boundary edges (2D)

/// How many crossing pairs are reported one by one (all are counted in the last message).
const MAX_CROSSINGS: usize = 20;

/// Cells per parallel task when the facet records are built (fixed: the record order does
/// not depend on the thread count).
const CELLS_PER_BLOCK: usize = 1 << 14;

/// Distance from `p` to the segment [a, b].
fn segment_distance(p: DVec2, a: DVec2, b: DVec2) -> f64 {
    let ab = b - a;
    let t = if ab.length_squared() > 0.0 {
        ((p - a).dot(ab) / ab.length_squared()).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (a + t * ab).distance(p)
}

/// Crossings closer than `tol` to an endpoint are left out: they are near-duplicate points
/// (reported as `DuplicatePoint`), not a fold.
fn crossing_boundary(mesh: &Mesh, loops: &[BoundaryLoop], tol: f64, findings: &mut Vec<Finding>) {
    let p2 = |i: usize| mesh.points[i].truncate();
    let mut edges: Vec<(usize, usize)> = loops
        .iter()
        .flat_map(|l| {
            let n = l.points.len();
            (0..n).map(move |k| (l.points[k], l.points[(k + 1) % n]))
        })
        .filter(|&(a, b)| p2(a).is_finite() && p2(b).is_finite())
        .collect();
    let xmin = |e: &(usize, usize)| p2(e.0).x.min(p2(e.1).x);
    let xmax = |e: &(usize, usize)| p2(e.0).x.max(p2(e.1).x);
    edges.sort_by(|a, b| xmin(a).total_cmp(&xmin(b)));
    // Sweep: `active` holds the edges whose x-range still reaches the current edge's start.
    let mut active: Vec<usize> = Vec::new();
    let mut pairs: Vec<(usize, usize)> = Vec::new();
    let mut count = 0usize;
    for j in 0..edges.len() {
        let (c, d) = edges[j];
        let x0 = xmin(&edges[j]);
        active.retain(|&i| xmax(&edges[i]) >= x0);
        for &i in &active {
            let (a, b) = edges[i];
            if a == c || a == d || b == c || b == d {
                continue;
            }
            let (pa, pb, pc, pd) = (p2(a), p2(b), p2(c), p2(d));
            let (ylo1, yhi1) = (pa.y.min(pb.y), pa.y.max(pb.y));
            if ylo1 > pc.y.max(pd.y) || yhi1 < pc.y.min(pd.y) {
                continue;
            }
            let near = segment_distance(pa, pc, pd)
                .min(segment_distance(pb, pc, pd))
                .min(segment_distance(pc, pa, pb))
                .min(segment_distance(pd, pa, pb))
                <= tol;
            if !near && segments_cross(pa, pb, pc, pd) {
                count += 1;
                if pairs.len() < MAX_CROSSINGS {
                    pairs.push((i, j));
                }
            }
        }
        active.push(j);
    }
    if pairs.is_empty() {
        return;
    }
    // The cell on a boundary edge: the one that has both its points.
    let cell_of = |a: usize, b: usize| {
        (0..mesh.cells.len()).find(|&c| {
            let n = mesh.cells.nodes(c);
            n.contains(&(a as u32)) && n.contains(&(b as u32))
        })
    };
    for (k, (i, j)) in pairs.into_iter().enumerate() {
        let ((a, b), (c, d)) = (edges[i], edges[j]);
        let cells: Vec<usize> = [cell_of(a, b), cell_of(c, d)]
            .into_iter()
            .flatten()
            .collect();
        let more = if k + 1 == MAX_CROSSINGS && count > MAX_CROSSINGS {
            format!(" ({} crossing pairs in all)", count)
        } else {
            String::new()
        };
        findings.push(Finding::new(
            FindingKind::CrossingBoundary,
            cells.clone(),
            vec![a, b, c, d],
            format!(
                "boundary edges ({a}, {b}) and ({c}, {d}) cross (cells {}): the mesh folds \
                 over itself{more}",
                list_ids(&cells)
            ),
        ));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The face key's sorting network and rotation agree with the general sort and
    /// min_by_key on every triangle and quad over ids 0..4 (repeats included).
    #[test]
    fn face_key_fast_path_equals_the_general_one() {
        let general = |v: &[u32]| {
            let n = v.len();
            let mut k = [u32::MAX; 4];
            k[..n].copy_from_slice(v);
            k[..n].sort_unstable();
            let m = (0..n).min_by_key(|&i| v[i]).unwrap_or(0);
            (k, v[(m + 1) % n] < v[(m + n - 1) % n])
        };
        let mut checked = 0;
        for code in 0..4u32.pow(4) {
            let v: Vec<u32> = (0..4).map(|d| code / 4u32.pow(d) % 4).collect();
            for n in 3..=4 {
                assert_eq!(key3(&v[..n]), general(&v[..n]), "{:?}", &v[..n]);
                checked += 1;
            }
        }
        assert_eq!(checked, 512);
    }

    /// The loops-only pass gives `validate`'s loops, regions and structural findings, on real
    /// meshes (gmsh fixtures, a merged 30P30N output) and on one with an edge in three cells.
    #[test]
    fn boundary_loops_2d_are_validates_loops() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures");
        let mut meshes: Vec<Mesh> = [
            "naca0012/naca0012_background.msh",
            "30p30n/elements/30p30n_main.msh",
        ]
        .iter()
        .filter_map(|f| crate::io::read_mesh(&dir.join(f)).ok())
        .collect();
        assert_eq!(meshes.len(), 2, "fixtures readable");
        let merged = crate::merge::merge_many(
            vec![
                ("bg".into(), meshes[0].clone()),
                (
                    "near".into(),
                    crate::io::read_mesh(&dir.join("naca0012/naca0012_nearbody.msh")).unwrap(),
                ),
            ],
            &crate::merge::MergeOptions::default(),
        )
        .unwrap();
        meshes.push(merged.mesh().clone());
        for m in &mut meshes {
            m.orient_2d_cells_ccw();
            let (full, fast) = (validate(m), boundary_loops_2d(m));
            assert_eq!(full.loops, fast.loops);
            assert_eq!(full.regions, fast.regions);
            assert_eq!(full.findings, fast.findings);
        }
        // An edge in three cells: both name it.
        let mut m = Mesh::new(2);
        m.points = vec![
            DVec3::ZERO,
            DVec3::X,
            DVec3::new(0.5, 1.0, 0.0),
            DVec3::new(0.5, -1.0, 0.0),
            DVec3::new(0.5, 2.0, 0.0),
        ];
        for c in [[0, 1, 2], [1, 0, 3], [0, 1, 4]] {
            m.push_cell(crate::mesh::CellKind::Triangle, &c, crate::mesh::NO_MARKER);
        }
        let (full, fast) = (validate(&m), boundary_loops_2d(&m));
        let kinds = |r: &ValidationReport| -> Vec<FindingKind> {
            r.findings.iter().map(|f| f.kind).collect()
        };
        assert!(
            kinds(&fast).contains(&FindingKind::NonManifold),
            "{:?}",
            kinds(&fast)
        );
        assert!(kinds(&full).contains(&FindingKind::NonManifold));
    }
}
