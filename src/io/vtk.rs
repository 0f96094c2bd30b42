//! VTK unstructured grids: legacy `.vtk` (versions 2.0–5.1, ASCII or BINARY) and XML `.vtu`
//! (ascii, inline base64 or appended raw/base64 data, uncompressed or zlib-compressed).
//!
//! # Convention (other code and the fixtures rely on it)
//!
//! - **One grid** holds the cells of dimension `dim` *and* the boundary elements (an element
//!   of dimension `dim - 1`: `VTK_LINE` in 2D, `VTK_TRIANGLE`/`VTK_QUAD` in 3D). Written files
//!   list the cells first, then the boundary elements.
//! - On reading, `dim` is the highest cell dimension present. A 2D mesh must have
//!   |z| ≤ 1e-9 · max(1, max |x|, |y|) at every point (else an error); z is then set to 0.
//!   Vertex and poly-vertex cells are dropped, so are elements of dimension below `dim - 1`
//!   (e.g. the lines meshio keeps in a 3D gmsh mesh). `VTK_POLYGON` ↔ [`CellKind::Polygon`];
//!   `VTK_PIXEL`/`VTK_VOXEL` are read as quads/hexahedra. Any other type (quadratic, Lagrange,
//!   polyhedron, poly-line, strips, ...) is an error naming the cell index and the type.
//! - **Node order** is VTK's except for the wedge: VTK's (0,1,2) triangle faces away from
//!   (3,4,5) (vtkWedge docs; meshio's `_vtk_common.py` swaps for the same reason), overmend's
//!   (gmsh's) faces towards it. Both directions apply the involution [0,2,1,3,5,4], so a
//!   positively oriented prism stays positive.
//! - **Markers**: cell data `marker` (Int32, one component) holds each element's marker tag,
//!   0 meaning no marker. On reading, when `marker` is absent, meshio's `gmsh:physical` is
//!   used, else gmsh's `CellEntityIds` (gmsh's `.vtk` export puts the physical tags there); the
//!   first of these present is consumed, the others stay fields.
//! - **Marker names** live in the dataset's *field data* (`<FieldData>` inside
//!   `<UnstructuredGrid>` in `.vtu`; `FIELD FieldData k` between `CELL_TYPES` and `CELL_DATA` in
//!   `.vtk`): one Int32 array per marker, named after the marker, holding two values
//!   `[tag, dim]` (1 component, 2 tuples) — the layout of meshio's `field_data` for gmsh
//!   physical names, so meshio reads it back as `field_data[name] == [tag, dim]` and ParaView
//!   shows it as field data. Cell data arrays shorter than the cell count would break meshio
//!   (it checks every cell array's length), which is why the names are not cell data. On reading,
//!   an element with tag `t` and dimension `d` gets the marker whose field-data entry is
//!   `[t, d]`, else a marker named `marker_<t>`; field-data arrays that are not two integers with
//!   a dimension `dim` or `dim - 1` are ignored. In legacy files, array names have bytes outside
//!   `!`..`~`, `%` and `"` written as `%XX` (VTK's own encoding; VTK decodes it). Written tags are
//!   the markers' own if they are non-zero and distinct per dimension, else marker index + 1.
//! - **Fields**: every other cell-data array ↔ [`Mesh::cell_fields`] (rows of the
//!   `dim`-dimensional cells; boundary rows are dropped on reading and written as NaN), every
//!   point-data array ↔ [`Mesh::point_fields`]; any number of components; written as Float64
//!   (legacy: `double`). A cell field named `marker` is written as `marker_field`.
//! - **Writing**: legacy is version 4.2 BINARY (big-endian; meshio and VTK read it), `.vtu` is
//!   version 1.0, little-endian, `header_type="UInt64"`, inline base64 binary, Float64 points,
//!   Int64 connectivity/offsets, UInt8 types; field data is ascii.
//!
//! vtkio 0.6.3 is not used: it cannot read meshio's `.vtu` output (it ignores the default
//! UInt32 header, does not decompress inline zlib data, rejects Int64 `types`) nor legacy 5.1
//! files (meshio's and ParaView's default), and has no dataset field data. The readers here
//! check every count against the bytes actually present before allocating and never panic
//! on malformed input.

use std::collections::HashMap;
use std::io::{self, Write};
use std::path::Path;

use glam::DVec3;

use crate::error::{Error, Result};
use crate::mesh::{CellKind, Field, Marker, Mesh, NO_MARKER};

mod legacy;
mod xml;

/// Cell-data array holding marker tags.
pub const MARKER_ARRAY: &str = "marker";
/// meshio's name for gmsh physical tags, accepted as marker tags on reading.
pub const GMSH_PHYSICAL_ARRAY: &str = "gmsh:physical";
/// gmsh's own `.vtk` output: physical tags (elementary ones without physical groups).
pub const GMSH_ENTITY_ARRAY: &str = "CellEntityIds";

/// Reads a legacy `.vtk` unstructured grid.
pub fn read_legacy(path: &Path) -> Result<Mesh> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    read_legacy_bytes(&bytes, path)
}

/// Reads a legacy `.vtk` already in memory; `path` only names it in errors.
pub fn read_legacy_bytes(bytes: &[u8], path: &Path) -> Result<Mesh> {
    let grid = legacy::parse(bytes).map_err(|e| e.into_error(path))?;
    grid.into_mesh()
        .map_err(|msg| Error::parse(path, None, msg))
}

/// Reads an XML `.vtu` unstructured grid.
pub fn read_vtu(path: &Path) -> Result<Mesh> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    read_vtu_bytes(&bytes, path)
}

/// Reads an XML `.vtu` already in memory; `path` only names it in errors.
pub fn read_vtu_bytes(bytes: &[u8], path: &Path) -> Result<Mesh> {
    let grid = xml::parse(bytes).map_err(|e| e.into_error(path))?;
    grid.into_mesh()
        .map_err(|msg| Error::parse(path, None, msg))
}

/// Writes a legacy `.vtk` (version 4.2, BINARY).
pub fn write_legacy(mesh: &Mesh, w: &mut dyn Write) -> io::Result<()> {
    legacy::write(&Prepared::new(mesh)?, w)
}

/// Writes an XML `.vtu` (inline base64 binary).
pub fn write_vtu(mesh: &Mesh, w: &mut dyn Write) -> io::Result<()> {
    xml::write(&Prepared::new(mesh)?, w)
}

/// A parse failure before the file name is attached.
#[derive(Debug)]
struct ParseError {
    line: Option<usize>,
    msg: String,
}

impl ParseError {
    fn into_error(self, path: &Path) -> Error {
        Error::parse(path, self.line, self.msg)
    }
}

/// 1-based line number of byte `pos`.
fn line_of(bytes: &[u8], pos: usize) -> usize {
    bytes[..pos.min(bytes.len())]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
        + 1
}

/// A named data array as read: `data.len()` should be `count * comps`.
#[derive(Debug)]
struct RawArray {
    name: String,
    comps: usize,
    data: Vec<f64>,
}

/// An unstructured grid as stored in the file, before it is checked and split into cells and
/// boundary elements.
#[derive(Debug, Default)]
struct RawGrid {
    points: Vec<DVec3>,
    /// VTK cell type of each cell.
    types: Vec<i64>,
    /// `types.len() + 1` offsets into `conn`.
    offsets: Vec<usize>,
    conn: Vec<i64>,
    point_arrays: Vec<RawArray>,
    cell_arrays: Vec<RawArray>,
    /// Dataset-level field data.
    field_arrays: Vec<RawArray>,
    /// VTK_POLYHEDRON cells (type 42): (cell index, its faces as point loops), from the XML
    /// `faces` / `faceoffsets` arrays.
    polyhedra: Vec<(usize, Vec<Vec<i64>>)>,
}

const VTK_VERTEX: i64 = 1;
const VTK_POLY_VERTEX: i64 = 2;
const VTK_LINE: u8 = 3;
const VTK_TRIANGLE: u8 = 5;
const VTK_POLYGON: u8 = 7;
const VTK_PIXEL: i64 = 8;
const VTK_QUAD: u8 = 9;
const VTK_TETRA: u8 = 10;
const VTK_VOXEL: i64 = 11;
const VTK_HEXAHEDRON: u8 = 12;
const VTK_WEDGE: u8 = 13;
const VTK_PYRAMID: u8 = 14;
const VTK_POLYHEDRON: i64 = 42;

/// VTK wedge ↔ overmend prism; its own inverse.
const WEDGE_PERM: [usize; 6] = [0, 2, 1, 3, 5, 4];
const PIXEL_PERM: [usize; 4] = [0, 1, 3, 2];
const VOXEL_PERM: [usize; 8] = [0, 1, 3, 2, 4, 5, 7, 6];

fn vtk_type(kind: CellKind) -> u8 {
    match kind {
        CellKind::Line => VTK_LINE,
        CellKind::Triangle => VTK_TRIANGLE,
        CellKind::Quad => VTK_QUAD,
        CellKind::Polygon => VTK_POLYGON,
        CellKind::Tetra => VTK_TETRA,
        CellKind::Pyramid => VTK_PYRAMID,
        CellKind::Prism => VTK_WEDGE,
        CellKind::Hexahedron => VTK_HEXAHEDRON,
    }
}

/// Kind of a supported VTK type; `Ok(None)` for the vertex types that are dropped.
fn kind_of(t: i64) -> std::result::Result<Option<CellKind>, ()> {
    Ok(Some(match t {
        VTK_VERTEX | VTK_POLY_VERTEX => return Ok(None),
        3 => CellKind::Line,
        5 => CellKind::Triangle,
        7 => CellKind::Polygon,
        8 | 9 => CellKind::Quad,
        10 => CellKind::Tetra,
        11 | 12 => CellKind::Hexahedron,
        13 => CellKind::Prism,
        14 => CellKind::Pyramid,
        _ => return Err(()),
    }))
}

fn vtk_type_name(t: i64) -> &'static str {
    match t {
        0 => "empty cell",
        4 => "poly-line",
        6 => "triangle strip",
        21 => "quadratic edge",
        22 => "quadratic triangle",
        23 => "quadratic quad",
        24 => "quadratic tetra",
        25 => "quadratic hexahedron",
        26 => "quadratic wedge",
        27 => "quadratic pyramid",
        28 => "biquadratic quad",
        29 => "triquadratic hexahedron",
        30..=35 => "higher-order cell",
        41 => "convex point set",
        42 => "polyhedron",
        51..=56 => "parametric cell",
        60..=67 => "higher-order cell",
        68..=74 => "Lagrange cell",
        75..=81 => "Bézier cell",
        _ => "unknown cell type",
    }
}

/// A stored number type.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    I64,
    U64,
    F32,
    F64,
}

impl Scalar {
    fn from_legacy(name: &[u8]) -> Option<Scalar> {
        Some(match name.to_ascii_lowercase().as_slice() {
            b"char" | b"signed_char" | b"vtktypeint8" => Scalar::I8,
            b"unsigned_char" | b"vtktypeuint8" => Scalar::U8,
            b"short" | b"vtktypeint16" => Scalar::I16,
            b"unsigned_short" | b"vtktypeuint16" => Scalar::U16,
            b"int" | b"vtktypeint32" => Scalar::I32,
            b"unsigned_int" | b"vtktypeuint32" => Scalar::U32,
            b"long" | b"long_long" | b"vtkidtype" | b"vtktypeint64" => Scalar::I64,
            b"unsigned_long" | b"unsigned_long_long" | b"vtktypeuint64" => Scalar::U64,
            b"float" | b"vtktypefloat32" => Scalar::F32,
            b"double" | b"vtktypefloat64" => Scalar::F64,
            _ => return None,
        })
    }

    fn from_xml(name: &str) -> Option<Scalar> {
        Some(match name {
            "Int8" | "Char" => Scalar::I8,
            "UInt8" | "UChar" => Scalar::U8,
            "Int16" => Scalar::I16,
            "UInt16" => Scalar::U16,
            "Int32" => Scalar::I32,
            "UInt32" => Scalar::U32,
            "Int64" | "IdType" => Scalar::I64,
            "UInt64" => Scalar::U64,
            "Float32" => Scalar::F32,
            "Float64" => Scalar::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::I64 | Scalar::U64 | Scalar::F64 => 8,
        }
    }

    /// The value stored in the first `size()` bytes of `b`.
    fn f64_at(self, b: &[u8], little: bool) -> f64 {
        let mut a = [0u8; 8];
        let s = self.size();
        a[..s].copy_from_slice(&b[..s]);
        if !little {
            a[..s].reverse();
        }
        let [a0, a1, a2, a3, ..] = a;
        match self {
            Scalar::I8 => a0 as i8 as f64,
            Scalar::U8 => a0 as f64,
            Scalar::I16 => i16::from_le_bytes([a0, a1]) as f64,
            Scalar::U16 => u16::from_le_bytes([a0, a1]) as f64,
            Scalar::I32 => i32::from_le_bytes([a0, a1, a2, a3]) as f64,
            Scalar::U32 => u32::from_le_bytes([a0, a1, a2, a3]) as f64,
            Scalar::F32 => f32::from_le_bytes([a0, a1, a2, a3]) as f64,
            Scalar::I64 => i64::from_le_bytes(a) as f64,
            Scalar::U64 => u64::from_le_bytes(a) as f64,
            Scalar::F64 => f64::from_le_bytes(a),
        }
    }

    /// The integer stored in the first `size()` bytes of `b`; `None` if it is a non-integral
    /// float or beyond the i64 range.
    fn i64_at(self, b: &[u8], little: bool) -> Option<i64> {
        let mut a = [0u8; 8];
        let s = self.size();
        a[..s].copy_from_slice(&b[..s]);
        if !little {
            a[..s].reverse();
        }
        match self {
            Scalar::I64 => Some(i64::from_le_bytes(a)),
            Scalar::U64 => i64::try_from(u64::from_le_bytes(a)).ok(),
            Scalar::F32 | Scalar::F64 => {
                let v = self.f64_at(b, little);
                (v.fract() == 0.0 && v.abs() <= 9.0e15).then_some(v as i64)
            }
            _ => Some(self.f64_at(b, little) as i64),
        }
    }
}

/// `v` as an i32 if it is integral and in range.
fn as_i32(v: f64) -> Option<i32> {
    (v.fract() == 0.0 && v >= i32::MIN as f64 && v <= i32::MAX as f64).then_some(v as i32)
}

impl RawGrid {
    fn into_mesh(self) -> std::result::Result<Mesh, String> {
        let RawGrid {
            mut points,
            types,
            offsets,
            conn,
            point_arrays,
            mut cell_arrays,
            field_arrays,
            polyhedra,
        } = self;
        let np = points.len();
        let nc = types.len();
        if np >= u32::MAX as usize {
            return Err(format!("{np} points are more than overmend can index"));
        }
        if offsets.len() != nc + 1 || offsets.last() != Some(&conn.len()) {
            return Err("cell connectivity and cell types disagree".into());
        }
        if let Some((i, p)) = points.iter().enumerate().find(|(_, p)| !p.is_finite()) {
            return Err(format!(
                "point {i} has a non-finite coordinate ({}, {}, {})",
                p.x, p.y, p.z
            ));
        }

        let mut kinds = Vec::with_capacity(nc);
        let mut dim = 0;
        let mut poly_at = polyhedra.iter().map(|(i, _)| *i).peekable();
        for i in 0..nc {
            let t = types[i];
            let nodes = &conn[offsets[i]..offsets[i + 1]];
            if t == VTK_POLYHEDRON {
                if poly_at.next_if_eq(&i).is_none() {
                    return Err(format!(
                        "cell {i} is a polyhedron (VTK type 42) without a faces stream \
                         (polyhedra are read from .vtu files with faces/faceoffsets)"
                    ));
                }
                dim = 3;
                kinds.push(None);
                continue;
            }
            let kind = kind_of(t).map_err(|()| {
                format!(
                    "cell {i} has VTK type {t} ({}), which overmend does not support \
                     (only linear lines, triangles, quads, polygons, tetrahedra, pyramids, \
                     wedges and hexahedra)",
                    vtk_type_name(t)
                )
            })?;
            if let Some(kind) = kind {
                match kind.vertex_count() {
                    Some(n) if nodes.len() != n => {
                        return Err(format!(
                            "cell {i} ({}, VTK type {t}) has {} nodes, expected {n}",
                            kind.name(),
                            nodes.len()
                        ))
                    }
                    None if nodes.len() < 3 => {
                        return Err(format!(
                            "cell {i} is a polygon with {} nodes (at least 3 needed)",
                            nodes.len()
                        ))
                    }
                    _ => {}
                }
                if let Some(&bad) = nodes.iter().find(|&&v| v < 0 || v as usize >= np) {
                    return Err(format!(
                        "cell {i} references point {bad}, but there are {np} points"
                    ));
                }
                dim = dim.max(kind.dim());
            }
            kinds.push(kind);
        }
        if dim < 2 {
            return Err("the grid has no 2D or 3D cells".into());
        }

        for (a, n, what) in cell_arrays
            .iter()
            .map(|a| (a, nc, "cells"))
            .chain(point_arrays.iter().map(|a| (a, np, "points")))
        {
            if a.comps == 0 || Some(a.data.len()) != n.checked_mul(a.comps) {
                return Err(format!(
                    "data array '{}' has {} values, expected {n} {what} × {} components",
                    a.name,
                    a.data.len(),
                    a.comps
                ));
            }
        }

        if dim == 2 {
            let scale = points
                .iter()
                .fold(1.0f64, |m, p| m.max(p.x.abs()).max(p.y.abs()));
            if let Some((i, p)) = points
                .iter()
                .enumerate()
                .find(|(_, p)| p.z.abs() > 1e-9 * scale)
            {
                return Err(format!(
                    "the grid has no 3D cells, so it is a 2D mesh, but point {i} has z = {} \
                     (2D meshes must lie in the plane z = 0)",
                    p.z
                ));
            }
            for p in &mut points {
                p.z = 0.0;
            }
        }

        let tag_array = [MARKER_ARRAY, GMSH_PHYSICAL_ARRAY, GMSH_ENTITY_ARRAY]
            .iter()
            .find_map(|n| cell_arrays.iter().position(|a| a.name == *n))
            .map(|k| cell_arrays.remove(k));
        if let Some(a) = &tag_array {
            if a.comps != 1 {
                return Err(format!(
                    "marker array '{}' has {} components, expected 1",
                    a.name, a.comps
                ));
            }
        }

        let poly = split_polyhedra_of(&points, &polyhedra)?;

        let mut mesh = Mesh::new(dim);
        mesh.points = points;
        let mut by_tag: HashMap<(i32, usize), u32> = HashMap::new();
        for a in &field_arrays {
            let [t, d] = a.data[..] else { continue };
            let (Some(tag), Some(d)) = (as_i32(t), as_i32(d)) else {
                continue;
            };
            let d = d as usize;
            if tag == 0 || (d != dim && d + 1 != dim) || by_tag.contains_key(&(tag, d)) {
                continue;
            }
            by_tag.insert((tag, d), mesh.markers.len() as u32);
            mesh.markers.push(Marker {
                name: a.name.clone(),
                tag,
                dim: d,
            });
        }

        let mut rows = Vec::new();
        let mut nodes: Vec<u32> = Vec::with_capacity(8);
        let mut piece = 0usize;
        for i in 0..nc {
            let is_poly = types[i] == VTK_POLYHEDRON;
            let kind = match kinds[i] {
                Some(k) => k,
                None if is_poly => CellKind::Tetra,
                None => continue,
            };
            let kd = kind.dim();
            if kd + 1 < dim {
                continue;
            }
            let marker = match &tag_array {
                None => NO_MARKER,
                Some(a) if a.data[i] == 0.0 => NO_MARKER,
                Some(a) => {
                    let v = a.data[i];
                    let tag = as_i32(v).ok_or_else(|| {
                        format!(
                            "cell {i} has {} tag {v}, which is not a 32-bit integer",
                            a.name
                        )
                    })?;
                    *by_tag.entry((tag, kd)).or_insert_with(|| {
                        mesh.markers.push(Marker {
                            name: format!("marker_{tag}"),
                            tag,
                            dim: kd,
                        });
                        (mesh.markers.len() - 1) as u32
                    })
                }
            };
            if let Some(p) = poly.as_ref().filter(|_| is_poly) {
                let pieces = &p.split.pieces;
                while piece < pieces.len() && p.split.piece_cell[piece] == i {
                    mesh.push_cell(pieces.kind(piece), pieces.nodes(piece), marker);
                    rows.push(i);
                    piece += 1;
                }
                continue;
            }
            let raw = &conn[offsets[i]..offsets[i + 1]];
            if kind == CellKind::Polygon && kd + 1 == dim && raw.len() > 4 {
                // A boundary polygon on a polyhedron face: the triangles of that face's split.
                if let Some(p) = &poly {
                    let mut key: Vec<u32> = raw.iter().map(|&v| v as u32).collect();
                    key.sort_unstable();
                    if let Some(&f) = p.face_of.get(&key) {
                        let loop_: Vec<u32> = raw.iter().map(|&v| v as u32).collect();
                        for (k, n) in p.split.face_pieces(f, &loop_) {
                            mesh.push_boundary(k, &n, marker);
                        }
                        continue;
                    }
                }
            }
            nodes.clear();
            let perm: &[usize] = match types[i] {
                13 => &WEDGE_PERM,
                VTK_PIXEL => &PIXEL_PERM,
                VTK_VOXEL => &VOXEL_PERM,
                _ => &[],
            };
            if perm.is_empty() {
                nodes.extend(raw.iter().map(|&v| v as u32));
            } else {
                nodes.extend(perm.iter().map(|&k| raw[k] as u32));
            }
            if kd == dim {
                mesh.push_cell(kind, &nodes, marker);
                rows.push(i);
            } else {
                mesh.push_boundary(kind, &nodes, marker);
            }
        }

        for a in cell_arrays {
            let c = a.comps;
            let mut data = Vec::with_capacity(rows.len() * c);
            for &r in &rows {
                data.extend_from_slice(&a.data[r * c..(r + 1) * c]);
            }
            mesh.cell_fields.push(Field {
                name: a.name,
                components: c,
                data,
            });
        }
        for a in point_arrays {
            let mut data = a.data;
            // Added points (cell and face centres) get the values their weights over the
            // vertices give (exact for a linear field).
            if let Some(p) = &poly {
                let c = a.comps;
                for w in &p.split.weights {
                    for j in 0..c {
                        data.push(w.iter().map(|&(v, x)| x * data[v as usize * c + j]).sum());
                    }
                }
            }
            mesh.point_fields.push(Field {
                name: a.name,
                components: a.comps,
                data,
            });
        }
        if let Some(p) = poly {
            mesh.points.extend_from_slice(&p.split.new_points);
            mesh.polyhedra_split = Some(p.split.stats());
        }
        mesh.check_consistency()?;
        Ok(mesh)
    }
}

/// The split of a grid's VTK_POLYHEDRON cells.
struct PolyCells {
    split: crate::mesh::polysplit3::PolySplit,
    /// Sorted vertices of each face of the polyhedra → its face id.
    face_of: HashMap<Vec<u32>, u32>,
}

/// Splits the polyhedron cells into tetrahedra and pyramids ([`crate::mesh::polysplit3`]);
/// `None` when there are none.
fn split_polyhedra_of(
    points: &[DVec3],
    polyhedra: &[(usize, Vec<Vec<i64>>)],
) -> std::result::Result<Option<PolyCells>, String> {
    use crate::mesh::polysplit3::{polyhedra_from_loops, split_polyhedra};
    if polyhedra.is_empty() {
        return Ok(None);
    }
    let np = points.len();
    let mut cells = Vec::with_capacity(polyhedra.len());
    for (i, loops) in polyhedra {
        let mut ls = Vec::with_capacity(loops.len());
        for l in loops {
            if let Some(&bad) = l.iter().find(|&&v| v < 0 || v as usize >= np) {
                return Err(format!(
                    "polyhedron cell {i} references point {bad}, but there are {np} points"
                ));
            }
            ls.push(l.iter().map(|&v| v as u32).collect::<Vec<u32>>());
        }
        cells.push((*i, ls));
    }
    let (table, polys) = polyhedra_from_loops(points, &cells)?;
    let faces = table.faces();
    let split = split_polyhedra(points, faces, &polys)?;
    let mut face_of = HashMap::new();
    for f in 0..faces.len() {
        let mut key = faces.face(f).to_vec();
        key.sort_unstable();
        face_of.insert(key, f as u32);
    }
    Ok(Some(PolyCells { split, face_of }))
}

/// A mesh laid out for writing: cells first, then boundary elements, in VTK node order.
struct Prepared<'a> {
    mesh: &'a Mesh,
    types: Vec<u8>,
    /// End of each element in `conn`.
    ends: Vec<u64>,
    conn: Vec<u32>,
    /// Marker tag of each element (0: none).
    tags: Vec<i32>,
    /// Field-data entries `(name, tag, dim)`.
    names: Vec<(String, i32, i32)>,
    /// Cell fields over all elements (boundary rows NaN): `(name, components, data)`.
    cell_fields: Vec<(String, usize, Vec<f64>)>,
}

impl<'a> Prepared<'a> {
    fn new(mesh: &'a Mesh) -> io::Result<Self> {
        mesh.check_consistency()
            .map_err(|m| io::Error::new(io::ErrorKind::InvalidInput, m))?;
        let ne = mesh.cells.len() + mesh.boundary.len();
        let mut pairs: Vec<(i32, usize)> = mesh.markers.iter().map(|m| (m.tag, m.dim)).collect();
        pairs.sort_unstable();
        let keep = !pairs.windows(2).any(|w| w[0] == w[1]) && pairs.iter().all(|p| p.0 != 0);
        let tag_of = |i: usize| {
            if keep {
                mesh.markers[i].tag
            } else {
                i as i32 + 1
            }
        };
        let names = mesh
            .markers
            .iter()
            .enumerate()
            .map(|(i, m)| (m.name.clone(), tag_of(i), m.dim as i32))
            .collect();

        let mut types = Vec::with_capacity(ne);
        let mut ends = Vec::with_capacity(ne);
        let mut conn =
            Vec::with_capacity(mesh.cells.flat_nodes().len() + mesh.boundary.flat_nodes().len());
        let mut tags = Vec::with_capacity(ne);
        for (set, markers) in [
            (&mesh.cells, &mesh.cell_marker),
            (&mesh.boundary, &mesh.boundary_marker),
        ] {
            for (i, (kind, nodes)) in set.iter().enumerate() {
                types.push(vtk_type(kind));
                if kind == CellKind::Prism && nodes.len() == 6 {
                    conn.extend(WEDGE_PERM.iter().map(|&k| nodes[k]));
                } else {
                    conn.extend_from_slice(nodes);
                }
                ends.push(conn.len() as u64);
                let m = markers[i];
                tags.push(if m == NO_MARKER {
                    0
                } else {
                    tag_of(m as usize)
                });
            }
        }

        let nc = mesh.cells.len();
        let cell_fields = mesh
            .cell_fields
            .iter()
            .map(|f| {
                let mut data = Vec::with_capacity(ne * f.components);
                data.extend_from_slice(&f.data);
                data.resize(ne * f.components, f64::NAN);
                debug_assert_eq!(f.data.len(), nc * f.components);
                let name = if f.name == MARKER_ARRAY {
                    format!("{MARKER_ARRAY}_field")
                } else {
                    f.name.clone()
                };
                (name, f.components, data)
            })
            .collect();
        Ok(Prepared {
            mesh,
            types,
            ends,
            conn,
            tags,
            names,
            cell_fields,
        })
    }

    fn num_elements(&self) -> usize {
        self.types.len()
    }
}
