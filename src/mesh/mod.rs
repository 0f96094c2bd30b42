//! The mesh model: f64 points, mixed cells in flat (CSR) storage, boundary elements grouped
//! by named markers, per-point and per-cell fields.
//!
//! Node order of every cell kind is gmsh's first-order one, which is VTK's too except for
//! the prism: here (0,1,2) turns counter-clockwise seen from (3,4,5), as in gmsh and SU2,
//! whereas VTK's wedge has (0,1,2) facing away from (3,4,5); the VTK reader and writer swap.
//! A positively oriented 2D cell turns counter-clockwise. 2D meshes keep z = 0, `dim == 2`.

use glam::{DVec2, DVec3};

pub(crate) mod facesort;
pub mod polysplit;
pub mod polysplit3;
pub mod shells;
pub mod slab;
pub mod slice;
pub mod validate;

pub use validate::{validate, Finding, FindingKind, ValidationReport};

/// Linear cell kinds. `Line` appears only as a boundary element of 2D meshes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize)]
pub enum CellKind {
    Line,
    Triangle,
    Quad,
    /// A planar polygon with any number (≥ 3) of vertices, in order.
    Polygon,
    Tetra,
    Pyramid,
    Prism,
    Hexahedron,
}

impl CellKind {
    /// Topological dimension.
    pub fn dim(self) -> usize {
        match self {
            CellKind::Line => 1,
            CellKind::Triangle | CellKind::Quad | CellKind::Polygon => 2,
            _ => 3,
        }
    }

    /// Fixed vertex count, `None` for polygons.
    pub fn vertex_count(self) -> Option<usize> {
        Some(match self {
            CellKind::Line => 2,
            CellKind::Triangle => 3,
            CellKind::Quad => 4,
            CellKind::Polygon => return None,
            CellKind::Tetra => 4,
            CellKind::Pyramid => 5,
            CellKind::Prism => 6,
            CellKind::Hexahedron => 8,
        })
    }

    pub fn name(self) -> &'static str {
        match self {
            CellKind::Line => "line",
            CellKind::Triangle => "triangle",
            CellKind::Quad => "quad",
            CellKind::Polygon => "polygon",
            CellKind::Tetra => "tetra",
            CellKind::Pyramid => "pyramid",
            CellKind::Prism => "prism",
            CellKind::Hexahedron => "hexahedron",
        }
    }

    /// Faces of a 3D cell as local vertex lists, oriented outward for a positively oriented
    /// cell (VTK order). Empty for lower-dimensional kinds.
    pub fn faces(self) -> &'static [&'static [usize]] {
        match self {
            CellKind::Tetra => &[&[0, 2, 1], &[0, 1, 3], &[1, 2, 3], &[0, 3, 2]],
            CellKind::Pyramid => &[
                &[0, 3, 2, 1],
                &[0, 1, 4],
                &[1, 2, 4],
                &[2, 3, 4],
                &[3, 0, 4],
            ],
            CellKind::Prism => &[
                &[0, 2, 1],
                &[3, 4, 5],
                &[0, 1, 4, 3],
                &[1, 2, 5, 4],
                &[2, 0, 3, 5],
            ],
            CellKind::Hexahedron => &[
                &[0, 3, 2, 1],
                &[4, 5, 6, 7],
                &[0, 1, 5, 4],
                &[1, 2, 6, 5],
                &[2, 3, 7, 6],
                &[3, 0, 4, 7],
            ],
            _ => &[],
        }
    }
}

/// The vertex ids of hexahedron (i, j, k) of a structured block of nx × ny × nz cells
/// (points numbered i fastest, then j, k), in [`CellKind::Hexahedron`] order: positively
/// oriented when the block's ijk is right-handed. (CGNS structured zones; test blocks.)
pub fn structured_hex(nx: usize, ny: usize, i: usize, j: usize, k: usize) -> [u32; 8] {
    let id = |i: usize, j: usize, k: usize| (i + (nx + 1) * (j + (ny + 1) * k)) as u32;
    [
        id(i, j, k),
        id(i + 1, j, k),
        id(i + 1, j + 1, k),
        id(i, j + 1, k),
        id(i, j, k + 1),
        id(i + 1, j, k + 1),
        id(i + 1, j + 1, k + 1),
        id(i, j + 1, k + 1),
    ]
}

/// Mixed cells in compressed-row storage: cell `i` has kind `kinds[i]` and vertices
/// `nodes[offsets[i]..offsets[i + 1]]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Cells {
    kinds: Vec<CellKind>,
    offsets: Vec<usize>,
    nodes: Vec<u32>,
}

impl Default for Cells {
    fn default() -> Self {
        Cells {
            kinds: Vec::new(),
            offsets: vec![0],
            nodes: Vec::new(),
        }
    }
}

impl Cells {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn with_capacity(cells: usize, nodes: usize) -> Self {
        let mut offsets = Vec::with_capacity(cells + 1);
        offsets.push(0);
        Cells {
            kinds: Vec::with_capacity(cells),
            offsets,
            nodes: Vec::with_capacity(nodes),
        }
    }

    /// Appends a cell. Vertex count is checked by [`validate`], not here, so that readers can
    /// load a broken mesh and the checker can report on it.
    pub fn push(&mut self, kind: CellKind, nodes: &[u32]) {
        self.kinds.push(kind);
        self.nodes.extend_from_slice(nodes);
        self.offsets.push(self.nodes.len());
    }

    pub fn len(&self) -> usize {
        self.kinds.len()
    }

    /// Vertex slots over all cells.
    pub fn nodes_len(&self) -> usize {
        self.nodes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.kinds.is_empty()
    }

    pub fn kind(&self, i: usize) -> CellKind {
        self.kinds[i]
    }

    pub fn nodes(&self, i: usize) -> &[u32] {
        &self.nodes[self.offsets[i]..self.offsets[i + 1]]
    }

    pub fn kinds(&self) -> &[CellKind] {
        &self.kinds
    }

    /// All vertex indices, cell after cell.
    pub fn flat_nodes(&self) -> &[u32] {
        &self.nodes
    }

    /// `len() + 1` offsets into [`Cells::flat_nodes`].
    pub fn offsets(&self) -> &[usize] {
        &self.offsets
    }

    pub fn iter(&self) -> impl ExactSizeIterator<Item = (CellKind, &[u32])> + '_ {
        (0..self.len()).map(move |i| (self.kinds[i], self.nodes(i)))
    }

    /// Keeps the cells for which `keep(i)` is true; returns the old index of each kept cell.
    pub fn retain_indices(&mut self, mut keep: impl FnMut(usize) -> bool) -> Vec<usize> {
        let mut out = Cells::with_capacity(self.len(), self.nodes.len());
        let mut old = Vec::new();
        for i in 0..self.len() {
            if keep(i) {
                out.push(self.kinds[i], self.nodes(i));
                old.push(i);
            }
        }
        *self = out;
        old
    }

    /// Rewrites every vertex index through `map`.
    pub fn remap_nodes(&mut self, map: impl Fn(u32) -> u32) {
        for n in &mut self.nodes {
            *n = map(*n);
        }
    }
}

/// A named group: a gmsh physical group, an SU2 marker, a VTK cell-data tag value.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Marker {
    pub name: String,
    /// Numeric tag (gmsh physical tag; SU2 marker position + 1; VTK tag value).
    pub tag: i32,
    /// Dimension of the entities it groups (1: boundary edges of a 2D mesh, 2: cells of a
    /// 2D mesh or boundary faces of a 3D mesh, 3: cells of a 3D mesh).
    pub dim: usize,
}

/// A per-point or per-cell field: `data.len() == entity_count * components`.
#[derive(Debug, Clone, PartialEq)]
pub struct Field {
    pub name: String,
    pub components: usize,
    pub data: Vec<f64>,
}

/// Marker index meaning "no marker".
pub const NO_MARKER: u32 = u32::MAX;

#[derive(Debug, Clone, PartialEq, Default)]
pub struct Mesh {
    /// 2 or 3. A 2D mesh has z = 0 everywhere.
    pub dim: usize,
    pub points: Vec<DVec3>,
    /// Cells of dimension `dim`.
    pub cells: Cells,
    /// Per cell: index into `markers`, or [`NO_MARKER`].
    pub cell_marker: Vec<u32>,
    /// Boundary elements of dimension `dim - 1` (lines in 2D, triangles/quads in 3D).
    pub boundary: Cells,
    /// Per boundary element: index into `markers`, or [`NO_MARKER`].
    pub boundary_marker: Vec<u32>,
    pub markers: Vec<Marker>,
    pub point_fields: Vec<Field>,
    pub cell_fields: Vec<Field>,
    /// What the reader's polyhedron split did (OpenFOAM polyMesh, VTU polyhedron cells),
    /// for the merge report; `None` when the file had no polyhedra.
    pub polyhedra_split: Option<polysplit3::SplitStats>,
}

impl Mesh {
    pub fn new(dim: usize) -> Self {
        Mesh {
            dim,
            ..Default::default()
        }
    }

    /// Points projected to the xy-plane.
    pub fn points_2d(&self) -> Vec<DVec2> {
        self.points.iter().map(|p| p.truncate()).collect()
    }

    pub fn push_cell(&mut self, kind: CellKind, nodes: &[u32], marker: u32) {
        self.cells.push(kind, nodes);
        self.cell_marker.push(marker);
    }

    pub fn push_boundary(&mut self, kind: CellKind, nodes: &[u32], marker: u32) {
        self.boundary.push(kind, nodes);
        self.boundary_marker.push(marker);
    }

    /// Removes the markers that no cell or boundary element carries (a merged overset's
    /// fringe, whose faces all became interior), keeping the others' order and tags.
    pub fn drop_unused_markers(&mut self) {
        let mut used = vec![false; self.markers.len()];
        for &m in self.cell_marker.iter().chain(&self.boundary_marker) {
            if let Some(u) = used.get_mut(m as usize) {
                *u = true;
            }
        }
        if used.iter().all(|&u| u) {
            return;
        }
        let mut remap = vec![NO_MARKER; used.len()];
        let mut next = 0u32;
        for (r, &u) in remap.iter_mut().zip(&used) {
            if u {
                *r = next;
                next += 1;
            }
        }
        let mut k = 0;
        self.markers.retain(|_| {
            k += 1;
            used[k - 1]
        });
        for m in self.cell_marker.iter_mut().chain(&mut self.boundary_marker) {
            if let Some(&r) = remap.get(*m as usize) {
                *m = r;
            }
        }
    }

    /// Index of the marker with this name and dimension, adding it (with the next free tag)
    /// if absent.
    pub fn marker_index(&mut self, name: &str, dim: usize) -> u32 {
        if let Some(i) = self
            .markers
            .iter()
            .position(|m| m.name == name && m.dim == dim)
        {
            return i as u32;
        }
        let tag = self.markers.iter().map(|m| m.tag).max().unwrap_or(0) + 1;
        self.markers.push(Marker {
            name: name.to_string(),
            tag,
            dim,
        });
        (self.markers.len() - 1) as u32
    }

    pub fn marker_name(&self, index: u32) -> Option<&str> {
        self.markers.get(index as usize).map(|m| m.name.as_str())
    }

    pub fn cell_field(&self, name: &str) -> Option<&Field> {
        self.cell_fields.iter().find(|f| f.name == name)
    }

    pub fn point_field(&self, name: &str) -> Option<&Field> {
        self.point_fields.iter().find(|f| f.name == name)
    }

    /// Signed area (2D) or volume (3D) of cell `i`; positive for a correctly oriented cell.
    pub fn cell_measure(&self, i: usize) -> f64 {
        let nodes = self.cells.nodes(i);
        match self.cells.kind(i) {
            CellKind::Line => {
                (self.points[nodes[1] as usize] - self.points[nodes[0] as usize]).length()
            }
            CellKind::Triangle | CellKind::Quad | CellKind::Polygon => {
                polygon_signed_area(nodes.iter().map(|&n| self.points[n as usize].truncate()))
            }
            kind => solid_signed_volume(kind, nodes, &self.points),
        }
    }

    /// Sum of signed cell measures: the mesh's area (2D) or volume (3D).
    pub fn total_measure(&self) -> f64 {
        (0..self.cells.len()).map(|i| self.cell_measure(i)).sum()
    }

    /// Reverses every 2D cell with negative signed area so that all turn counter-clockwise
    /// (gmsh writes clockwise cells for surfaces whose normal points to -z). Returns how many
    /// cells were reversed. 3D cells are left alone: an inverted solid is an error, not a
    /// convention.
    pub fn orient_2d_cells_ccw(&mut self) -> usize {
        if self.dim != 2 {
            return 0;
        }
        let flip: Vec<bool> = (0..self.cells.len())
            .map(|i| self.cell_measure(i) < 0.0)
            .collect();
        let reversed = flip.iter().filter(|&&f| f).count();
        if reversed > 0 {
            let mut cells = Cells::with_capacity(self.cells.len(), self.cells.flat_nodes().len());
            let mut buf = Vec::new();
            for (i, (kind, nodes)) in self.cells.iter().enumerate() {
                buf.clear();
                buf.extend_from_slice(nodes);
                if flip[i] {
                    buf.reverse();
                }
                cells.push(kind, &buf);
            }
            self.cells = cells;
        }
        reversed
    }

    /// Checks array lengths and index ranges; readers call this before returning a mesh so
    /// that every later stage may index without bounds surprises.
    pub fn check_consistency(&self) -> Result<(), String> {
        if self.dim != 2 && self.dim != 3 {
            return Err(format!("dimension {} is neither 2 nor 3", self.dim));
        }
        if self.cell_marker.len() != self.cells.len() {
            return Err("cell marker count differs from cell count".into());
        }
        if self.boundary_marker.len() != self.boundary.len() {
            return Err("boundary marker count differs from boundary element count".into());
        }
        let np = self.points.len();
        for (set, what) in [(&self.cells, "cell"), (&self.boundary, "boundary element")] {
            // One pass over the flat array (vectorized) clears the common case; the search
            // for the first offender runs only when there is one.
            if (set.flat_nodes().iter().fold(0, |a, &n| a.max(n)) as usize) < np {
                continue;
            }
            for i in 0..set.len() {
                if let Some(&bad) = set.nodes(i).iter().find(|&&n| n as usize >= np) {
                    return Err(format!(
                        "{what} {i} references point {bad}, but there are {np} points"
                    ));
                }
            }
        }
        for &m in self.cell_marker.iter().chain(&self.boundary_marker) {
            if m != NO_MARKER && m as usize >= self.markers.len() {
                return Err(format!("marker index {m} out of range"));
            }
        }
        for (f, n, what) in self.point_fields.iter().map(|f| (f, np, "point")).chain(
            self.cell_fields
                .iter()
                .map(|f| (f, self.cells.len(), "cell")),
        ) {
            if f.data.len() != n * f.components {
                return Err(format!(
                    "{what} field '{}' has {} values, expected {} × {}",
                    f.name,
                    f.data.len(),
                    n,
                    f.components
                ));
            }
        }
        Ok(())
    }
}

/// Shoelace area of a closed polygon, positive when counter-clockwise.
pub fn polygon_signed_area(pts: impl IntoIterator<Item = DVec2>) -> f64 {
    let pts: Vec<DVec2> = pts.into_iter().collect();
    let n = pts.len();
    if n < 3 {
        return 0.0;
    }
    // Shift to the first vertex to keep round-off small far from the origin.
    let o = pts[0];
    let mut a = 0.0;
    for k in 1..n - 1 {
        a += (pts[k] - o).perp_dot(pts[k + 1] - o);
    }
    0.5 * a
}

/// Area centroid of a closed polygon (its vertex mean when the area vanishes).
pub fn polygon_centroid(pts: &[DVec2]) -> DVec2 {
    let n = pts.len();
    if n == 0 {
        return DVec2::ZERO;
    }
    let o = pts[0];
    let (mut a, mut c) = (0.0, DVec2::ZERO);
    for k in 1..n.saturating_sub(1) {
        let (p, q) = (pts[k] - o, pts[k + 1] - o);
        let w = p.perp_dot(q);
        a += w;
        c += w * (p + q) / 3.0;
    }
    if a == 0.0 {
        pts.iter().copied().sum::<DVec2>() / n as f64
    } else {
        o + c / a
    }
}

/// Signed volume of a linear solid as the sum of tetrahedra from its centroid to its
/// (fan-triangulated) faces; positive for VTK orientation.
pub fn solid_signed_volume(kind: CellKind, nodes: &[u32], points: &[DVec3]) -> f64 {
    let p = |k: usize| points[nodes[k] as usize];
    if kind == CellKind::Tetra {
        return tet_signed_volume(p(0), p(1), p(2), p(3));
    }
    let c = nodes.iter().map(|&n| points[n as usize]).sum::<DVec3>() / nodes.len() as f64;
    let mut v = 0.0;
    for face in kind.faces() {
        // Faces are listed outward (counter-clockwise seen from outside), so the tet
        // (c, a, b, d) from the inner centroid is positive. A quad is fanned from its centre,
        // not from a corner: both cells sharing a (non-planar) quad then split it the same
        // way, whatever their local numbering, and cell volumes add up exactly to the
        // volume the boundary encloses (the 3D merge's volume identity).
        if face.len() == 3 {
            v += tet_signed_volume(c, p(face[0]), p(face[1]), p(face[2]));
        } else {
            let m = face.iter().map(|&k| p(k)).sum::<DVec3>() / face.len() as f64;
            for k in 0..face.len() {
                v += tet_signed_volume(c, m, p(face[k]), p(face[(k + 1) % face.len()]));
            }
        }
    }
    v
}

/// Signed volume of tetrahedron (a, b, c, d), positive when (b-a, c-a, d-a) is right-handed.
pub fn tet_signed_volume(a: DVec3, b: DVec3, c: DVec3, d: DVec3) -> f64 {
    (b - a).cross(c - a).dot(d - a) / 6.0
}
