//! A 2D mesh as a one-cell slab: what OpenFOAM (a 3D code) takes a 2D mesh as, with the
//! two caps in one `empty` patch. Used by the polyMesh writer and the checkMesh harness.

use glam::DVec3;

use super::{CellKind, Cells, Marker, Mesh};
use crate::error::{Error, Result};

/// Marker of the slab's two caps (set to `empty` in OpenFOAM).
pub const FRONT_AND_BACK: &str = "frontAndBack";

/// Extrudes a 2D mesh by `thickness` in +z into a one-cell slab: the points at z = 0 keep
/// their indices and their copies at z = `thickness` follow (index + n). Counter-clockwise
/// triangles and quads give positively oriented prisms and hexahedra (the cap at z = 0 is
/// (0,1,2[,3]), the one above (3,4,5) or (4..8), as gmsh numbers them); a clockwise cell gives
/// an inverted solid, which is what `checkMesh` should then report. Markers keep name and tag
/// and go up one dimension; cell fields are kept.
///
/// Fails for a mesh that is not 2D, for polygon cells (gmsh and `gmshToFoam` have no prism
/// over a polygon: split them first) and for a non-positive or non-finite thickness.
pub fn extrude_to_slab(mesh: &Mesh, thickness: f64) -> Result<Mesh> {
    if mesh.dim != 2 {
        return Err(Error::Unsupported(format!(
            "only a 2D mesh can be extruded to a slab (this one is {}D)",
            mesh.dim
        )));
    }
    if !(thickness.is_finite() && thickness > 0.0) {
        return Err(Error::Unsupported(format!(
            "slab thickness must be positive and finite, not {thickness}"
        )));
    }
    mesh.check_consistency().map_err(Error::InvalidMesh)?;
    let n = mesh.points.len() as u32;
    let mut out = Mesh::new(3);
    out.points.reserve(2 * n as usize);
    out.points
        .extend(mesh.points.iter().map(|p| DVec3::new(p.x, p.y, 0.0)));
    out.points
        .extend(mesh.points.iter().map(|p| DVec3::new(p.x, p.y, thickness)));
    out.markers = mesh
        .markers
        .iter()
        .map(|m| Marker {
            name: m.name.clone(),
            tag: m.tag,
            dim: m.dim + 1,
        })
        .collect();
    let caps = out.marker_index(FRONT_AND_BACK, 2);

    let ncells = mesh.cells.len();
    out.cells = Cells::with_capacity(ncells, 8 * ncells);
    let mut caps_list = Cells::with_capacity(2 * ncells, 8 * ncells);
    let mut buf = Vec::with_capacity(8);
    for (i, (kind, nodes)) in mesh.cells.iter().enumerate() {
        let solid = match kind {
            CellKind::Triangle if nodes.len() == 3 => CellKind::Prism,
            CellKind::Quad if nodes.len() == 4 => CellKind::Hexahedron,
            _ => {
                return Err(Error::Unsupported(format!(
                    "cell {i} is a {} with {} vertices; only triangles and quads can be \
                     extruded to a slab",
                    kind.name(),
                    nodes.len()
                )))
            }
        };
        buf.clear();
        buf.extend_from_slice(nodes);
        buf.extend(nodes.iter().map(|&v| v + n));
        out.push_cell(solid, &buf, mesh.cell_marker[i]);
        // The bottom cap faces -z (outward), so it runs clockwise seen from above.
        buf.clear();
        buf.extend(nodes.iter().rev());
        caps_list.push(kind, &buf);
        buf.clear();
        buf.extend(nodes.iter().map(|&v| v + n));
        caps_list.push(kind, &buf);
    }
    for (j, (kind, nodes)) in mesh.boundary.iter().enumerate() {
        if kind != CellKind::Line || nodes.len() != 2 {
            return Err(Error::Unsupported(format!(
                "boundary element {j} is a {} with {} vertices, not a line",
                kind.name(),
                nodes.len()
            )));
        }
        let (a, b) = (nodes[0], nodes[1]);
        out.push_boundary(
            CellKind::Quad,
            &[a, b, b + n, a + n],
            mesh.boundary_marker[j],
        );
    }
    for (kind, nodes) in caps_list.iter() {
        out.push_boundary(kind, nodes, caps);
    }
    out.cell_fields = mesh.cell_fields.clone();
    debug_assert!(out.check_consistency().is_ok());
    Ok(out)
}

/// A slab thickness of the order of a typical cell size (√(area / cells)), so that
/// `checkMesh`'s aspect-ratio and skewness measures see cells of sensible proportions.
pub fn typical_thickness(mesh: &Mesh) -> f64 {
    let n = mesh.cells.len();
    let area: f64 = (0..n).map(|i| mesh.cell_measure(i).abs()).sum();
    let t = (area / n.max(1) as f64).sqrt();
    if t.is_finite() && t > 0.0 {
        t
    } else {
        1.0
    }
}
