//! gmsh `.msh` 2.2 and 4.1: ASCII and binary read, ASCII write.
//!
//! Reading detects the version, ASCII/binary and endianness from `$MeshFormat`. Understood
//! sections: `$MeshFormat`, `$PhysicalNames`, `$Entities` (4.1), `$Nodes`, `$Elements`,
//! `$NodeData` and `$ElementData`; any other section is skipped. Sections must come in gmsh's
//! order where they depend on each other (`$Entities` and `$Nodes` before `$Elements`).
//!
//! Mapping onto [`Mesh`]:
//! - Nodes keep file order, renumbered densely from 0; none are dropped (unused ones too).
//!   Node tags may be sparse.
//! - The mesh dimension is the highest dimension among linear elements. Elements of that
//!   dimension become cells, those one below become boundary elements; lower-dimensional
//!   ones and point elements (type 15) are dropped. A 2D mesh must lie in z = 0 (to round-off
//!   relative to its extent); z is then set to exactly 0.
//! - Physical groups of the kept dimensions become [`Marker`]s (name from `$PhysicalNames`,
//!   else `physical_<tag>`), in `$PhysicalNames` order, unnamed ones after in order of first
//!   use. An element without physical group gets [`NO_MARKER`].
//! - An element in several physical groups gets the FIRST of them: in 4.1 the first
//!   physical tag of its entity; in 2.2, where gmsh repeats such an element once per group
//!   (same type, elementary tag and nodes, consecutive lines), the first copy, the repeats
//!   being dropped.
//! - `$NodeData`/`$ElementData` become point/cell fields (the last section of a name wins,
//!   i.e. the last time step); entities without a value get NaN, values on elements that
//!   are not cells are ignored.
//! - Higher-order, polygon and polyhedron element types are refused with an error.
//! - Partitioned 4.1 files are read, but elements on partition entities (which
//!   `$PartitionedEntities`, skipped, would map to physical groups) come out unmarked.
//!
//! Errors are [`Error::Parse`] naming the file and the 1-based line (ASCII), or the byte
//! offset in the message (binary files, where lines mean nothing). Counts claimed in headers
//! are checked against the bytes left in the file before anything is allocated.
//!
//! Node order is gmsh's first-order convention, which is [`Mesh`]'s own (prism (0,1,2)
//! counter-clockwise seen from (3,4,5); pyramid base (0,1,2,3) counter-clockwise seen from
//! the apex), so no permutation is applied.
//!
//! Writing (ASCII only) puts each (marker, dimension) and the unmarked elements of each
//! dimension on their own elementary entity carrying the marker's physical tag, numbers
//! nodes and elements from 1 (cells first, then boundary elements) and prints coordinates in
//! shortest round-trip form, so that [`read`] gives back an identical mesh. Point fields
//! become `$NodeData`, cell fields `$ElementData` with NaN for the boundary elements (meshio
//! maps element data by position, so it must cover every element).
//!
//! [`Marker`]: crate::mesh::Marker
//! [`NO_MARKER`]: crate::mesh::NO_MARKER

use std::fs::File;
use std::io::{BufReader, Write};
use std::path::Path;

use crate::error::{Error, Result};
use crate::mesh::{CellKind, Mesh};

mod read;
mod scan;
mod write;

/// Format version for writing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Version {
    V22,
    V41,
}

/// Reads a gmsh 2.2 or 4.1 file, ASCII or binary (see the module doc for the mapping).
pub fn read(path: &Path) -> Result<Mesh> {
    let file = File::open(path).map_err(|e| Error::io(path, e))?;
    let len = file.metadata().map_err(|e| Error::io(path, e))?.len();
    let reader = BufReader::with_capacity(1 << 16, file);
    read::Reader::new(scan::Scanner::new(reader, path, len)).run()
}

/// Reads a gmsh file already in memory; `path` only names it in errors (fuzzing, tests).
pub fn read_bytes(bytes: &[u8], path: &Path) -> Result<Mesh> {
    read::Reader::new(scan::Scanner::new(bytes, path, bytes.len() as u64)).run()
}

/// Writes `mesh` as ASCII gmsh `version`. Fails with `InvalidInput` for what gmsh cannot
/// hold: polygon cells, marker tags ≤ 0, two markers with the same (dimension, tag), names
/// with `"` or line breaks, a marker labelling elements of a dimension other than its own.
///
/// gmsh and meshio expect either every element or none to be in a physical group; when a mesh
/// has markers and also unmarked elements, those are written under a physical group
/// `unmarked` of their dimension (`unmarked_1`, ... if the name is taken).
pub fn write(mesh: &Mesh, w: &mut dyn Write, version: Version) -> std::io::Result<()> {
    write::write(&with_unmarked_named(mesh), w, version)
}

/// The mesh as [`write`] stores it: unmarked elements named when others are marked.
pub fn with_unmarked_named(mesh: &Mesh) -> std::borrow::Cow<'_, Mesh> {
    use crate::mesh::NO_MARKER;
    let any_marked = mesh
        .cell_marker
        .iter()
        .chain(&mesh.boundary_marker)
        .any(|&m| m != NO_MARKER);
    let any_unmarked = mesh
        .cell_marker
        .iter()
        .chain(&mesh.boundary_marker)
        .any(|&m| m == NO_MARKER);
    if !(any_marked && any_unmarked) {
        return std::borrow::Cow::Borrowed(mesh);
    }
    let mut m = mesh.clone();
    let fresh = |m: &mut Mesh, dim: usize| {
        let mut name = "unmarked".to_string();
        let mut k = 0;
        while m.markers.iter().any(|x| x.name == name && x.dim == dim) {
            k += 1;
            name = format!("unmarked_{k}");
        }
        m.marker_index(&name, dim)
    };
    if m.cell_marker.contains(&NO_MARKER) {
        let dim = m.dim;
        let idx = fresh(&mut m, dim);
        m.cell_marker
            .iter_mut()
            .filter(|x| **x == NO_MARKER)
            .for_each(|x| *x = idx);
    }
    if m.boundary_marker.contains(&NO_MARKER) {
        let dim = m.dim - 1;
        let idx = fresh(&mut m, dim);
        m.boundary_marker
            .iter_mut()
            .filter(|x| **x == NO_MARKER)
            .for_each(|x| *x = idx);
    }
    std::borrow::Cow::Owned(m)
}

/// What overmend makes of a gmsh element type number.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum ElementType {
    Linear(CellKind),
    /// Type 15, a 1-node point: dropped.
    Point,
    /// A known type overmend does not support (higher order, polygon, polyhedron...).
    Unsupported(&'static str),
    Unknown,
}

pub(crate) fn element_type(t: i64) -> ElementType {
    use ElementType::*;
    match t {
        1 => Linear(CellKind::Line),
        2 => Linear(CellKind::Triangle),
        3 => Linear(CellKind::Quad),
        4 => Linear(CellKind::Tetra),
        5 => Linear(CellKind::Hexahedron),
        6 => Linear(CellKind::Prism),
        7 => Linear(CellKind::Pyramid),
        15 => Point,
        8 => Unsupported("3-node second-order line"),
        9 => Unsupported("6-node second-order triangle"),
        10 => Unsupported("9-node second-order quadrangle"),
        11 => Unsupported("10-node second-order tetrahedron"),
        12 => Unsupported("27-node second-order hexahedron"),
        13 => Unsupported("18-node second-order prism"),
        14 => Unsupported("14-node second-order pyramid"),
        16 => Unsupported("8-node second-order quadrangle"),
        17 => Unsupported("20-node second-order hexahedron"),
        18 => Unsupported("15-node second-order prism"),
        19 => Unsupported("13-node second-order pyramid"),
        20 => Unsupported("9-node third-order incomplete triangle"),
        21 => Unsupported("10-node third-order triangle"),
        22 => Unsupported("12-node fourth-order incomplete triangle"),
        23 => Unsupported("15-node fourth-order triangle"),
        24 => Unsupported("15-node fifth-order incomplete triangle"),
        25 => Unsupported("21-node fifth-order triangle"),
        26 => Unsupported("4-node third-order line"),
        27 => Unsupported("5-node fourth-order line"),
        28 => Unsupported("6-node fifth-order line"),
        29 => Unsupported("20-node third-order tetrahedron"),
        30 => Unsupported("35-node fourth-order tetrahedron"),
        31 => Unsupported("56-node fifth-order tetrahedron"),
        92 => Unsupported("64-node third-order hexahedron"),
        93 => Unsupported("125-node fourth-order hexahedron"),
        // The rest of gmsh's table (GmshDefines.h): more high-order, polygon, polyhedron,
        // trihedron and sub-elements.
        32..=140 => Unsupported("higher-order or special element"),
        _ => Unknown,
    }
}

/// gmsh type number of a linear kind; `None` for polygons, which gmsh cannot store.
pub(crate) fn gmsh_type(kind: CellKind) -> Option<u8> {
    Some(match kind {
        CellKind::Line => 1,
        CellKind::Triangle => 2,
        CellKind::Quad => 3,
        CellKind::Tetra => 4,
        CellKind::Hexahedron => 5,
        CellKind::Prism => 6,
        CellKind::Pyramid => 7,
        CellKind::Polygon => return None,
    })
}
