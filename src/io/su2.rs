//! SU2 native `.su2` (ASCII, single zone), with boundary markers.
//!
//! - `NDIME= 2|3` must come first. `NELEM=` lists the cells, one per line: VTK type id
//!   (5 triangle, 9 quad; 10 tetra, 12 hexahedron, 13 prism, 14 pyramid) then the node
//!   indices (0-based), optionally followed by the element index. `NPOIN= n` (a second number,
//!   the count of domain points in partitioned files, is ignored) lists `NDIME` coordinates per
//!   line, optionally followed by the point index. `NMARK=` markers follow, each as
//!   `MARKER_TAG= name`, `MARKER_ELEMS= m` and `m` boundary elements (3 line in 2D; 5, 9 in 3D).
//!   Lines starting with `%` and blank lines are skipped; anything after the last marker
//!   (e.g. SU2_DEF's FFD boxes) is ignored. `NZONE` > 1 is an error.
//! - Node order is VTK's, so the prism is permuted like the VTK wedge (gmsh writes SU2 prisms
//!   in VTK order, and SU2's reference prism has its (0,1,2) face pointing away from (3,4,5)).
//! - Markers become boundary elements with `Marker { name: MARKER_TAG, tag: position + 1,
//!   dim: NDIME - 1 }`.
//! - SU2 has no cell markers and no fields: writing drops them. Boundary elements without a
//!   marker are written under a marker named `unmarked` (made unique if that name is taken).
//!   Markers without elements are not written (meshio 5.3 cannot read `MARKER_ELEMS= 0`).
//!   Marker names are written verbatim, line breaks replaced by spaces; on reading, the tag is
//!   the rest of the line after `=`, trimmed.
//!
//! The reader works on the whole file in memory, line by line, without per-token allocation;
//! counts claimed in headers are checked against the bytes left before anything is reserved.

use std::io::{self, Write};
use std::path::Path;

use glam::DVec3;

use crate::error::{Error, Result};
use crate::mesh::{CellKind, Marker, Mesh, NO_MARKER};

/// SU2 prism ↔ overmend prism (the VTK wedge permutation; its own inverse).
const PRISM_PERM: [usize; 6] = [0, 2, 1, 3, 5, 4];

fn kind_of(t: u32) -> Option<CellKind> {
    Some(match t {
        3 => CellKind::Line,
        5 => CellKind::Triangle,
        9 => CellKind::Quad,
        10 => CellKind::Tetra,
        12 => CellKind::Hexahedron,
        13 => CellKind::Prism,
        14 => CellKind::Pyramid,
        _ => return None,
    })
}

fn su2_type(kind: CellKind) -> Option<u32> {
    Some(match kind {
        CellKind::Line => 3,
        CellKind::Triangle => 5,
        CellKind::Quad => 9,
        CellKind::Tetra => 10,
        CellKind::Hexahedron => 12,
        CellKind::Prism => 13,
        CellKind::Pyramid => 14,
        CellKind::Polygon => return None,
    })
}

/// Line-by-line reader over the file bytes.
struct Lines<'a> {
    b: &'a [u8],
    pos: usize,
    /// 1-based number of the line last returned.
    line: usize,
}

impl<'a> Lines<'a> {
    /// Next line that is neither blank nor a `%` comment, trimmed.
    fn next_data(&mut self) -> Option<&'a [u8]> {
        while self.pos < self.b.len() {
            let start = self.pos;
            let end = self.b[start..]
                .iter()
                .position(|&c| c == b'\n')
                .map_or(self.b.len(), |p| start + p);
            self.pos = end + 1;
            self.line += 1;
            let l = self.b[start..end].trim_ascii();
            if !l.is_empty() && l[0] != b'%' {
                return Some(l);
            }
        }
        None
    }

    fn left(&self) -> usize {
        self.b.len().saturating_sub(self.pos)
    }
}

fn tokens(l: &[u8]) -> impl Iterator<Item = &[u8]> {
    l.split(|c| c.is_ascii_whitespace())
        .filter(|t| !t.is_empty())
}

fn parse_u64(t: &[u8]) -> Option<u64> {
    if t.is_empty() || t.len() > 19 || !t.iter().all(u8::is_ascii_digit) {
        return None;
    }
    Some(t.iter().fold(0u64, |v, &d| v * 10 + (d - b'0') as u64))
}

fn parse_f64(t: &[u8]) -> Option<f64> {
    std::str::from_utf8(t).ok()?.parse().ok()
}

fn show(t: &[u8]) -> String {
    String::from_utf8_lossy(&t[..t.len().min(40)]).into_owned()
}

/// `KEY= value` split, or `None` for a line without `=`.
fn keyword(l: &[u8]) -> Option<(&[u8], &[u8])> {
    let eq = l.iter().position(|&c| c == b'=')?;
    Some((l[..eq].trim_ascii(), l[eq + 1..].trim_ascii()))
}

/// An element block (NELEM or a marker) for deferred index checks.
struct Block {
    /// Line of the block's header.
    header_line: usize,
    /// Index of its first element in its `Cells`.
    first: usize,
    len: usize,
}

pub fn read(path: &Path) -> Result<Mesh> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    parse(path, &bytes)
}

/// Reads an SU2 file already in memory; `path` only names it in errors.
pub fn read_bytes(bytes: &[u8], path: &Path) -> Result<Mesh> {
    parse(path, bytes)
}

fn parse(path: &Path, b: &[u8]) -> Result<Mesh> {
    let mut ls = Lines { b, pos: 0, line: 0 };
    let perr = |line: usize, msg: String| Error::parse(path, Some(line), msg);
    let mut dim = 0usize;
    let mut mesh = Mesh::default();
    let mut have_elems = false;
    let mut have_points = false;
    let mut blocks: Vec<(bool, Block)> = Vec::new(); // (is boundary, block)
    let mut nmark: Option<usize> = None;
    let mut nodes: Vec<u32> = Vec::with_capacity(8);
    let mut pending_tag: Option<(String, usize)> = None;

    // Reads `n` element lines into cells (boundary = false) or boundary elements.
    let read_elems = |ls: &mut Lines,
                      mesh: &mut Mesh,
                      nodes: &mut Vec<u32>,
                      n: usize,
                      dim: usize,
                      boundary: bool,
                      marker: u32|
     -> Result<()> {
        let want_dim = if boundary { dim - 1 } else { dim };
        for k in 0..n {
            let l = ls
                .next_data()
                .ok_or_else(|| perr(ls.line, format!("file ends after {k} of {n} elements")))?;
            if l.contains(&b'=') {
                return Err(perr(
                    ls.line,
                    format!("expected {n} elements, found {k} before '{}'", show(l)),
                ));
            }
            let mut it = tokens(l);
            let t = it.next().unwrap_or_default();
            let kind = parse_u64(t)
                .and_then(|t| u32::try_from(t).ok())
                .and_then(kind_of)
                .ok_or_else(|| perr(ls.line, format!("unknown element type '{}'", show(t))))?;
            if kind.dim() != want_dim {
                return Err(perr(
                    ls.line,
                    format!(
                        "a {} (dimension {}) cannot be a {} of a {dim}D mesh",
                        kind.name(),
                        kind.dim(),
                        if boundary { "marker element" } else { "cell" }
                    ),
                ));
            }
            let nv = kind.vertex_count().unwrap_or(0);
            nodes.clear();
            for tok in it.by_ref().take(nv) {
                let v = parse_u64(tok)
                    .and_then(|v| u32::try_from(v).ok())
                    .filter(|&v| v != u32::MAX)
                    .ok_or_else(|| perr(ls.line, format!("bad node index '{}'", show(tok))))?;
                nodes.push(v);
            }
            let extra = it.count();
            if nodes.len() != nv || extra > 1 {
                return Err(perr(
                    ls.line,
                    format!(
                        "a {} needs {nv} node indices (optionally followed by its index), \
                         found {} values",
                        kind.name(),
                        nodes.len() + extra
                    ),
                ));
            }
            if kind == CellKind::Prism {
                let raw = [nodes[0], nodes[1], nodes[2], nodes[3], nodes[4], nodes[5]];
                for (i, &p) in PRISM_PERM.iter().enumerate() {
                    nodes[i] = raw[p];
                }
            }
            if boundary {
                mesh.push_boundary(kind, nodes, marker);
            } else {
                mesh.push_cell(kind, nodes, NO_MARKER);
            }
        }
        Ok(())
    };

    // An element line has at least "t a b" (5 bytes and a newline).
    let cap = |ls: &Lines, n: usize, min: usize, what: &str| -> Result<()> {
        if n > ls.left() / min + 1 {
            Err(perr(
                ls.line,
                format!(
                    "{what}= {n} claims more lines than the {} bytes left",
                    ls.left()
                ),
            ))
        } else {
            Ok(())
        }
    };

    while let Some(l) = ls.next_data() {
        let line = ls.line;
        let Some((key, val)) = keyword(l) else {
            return Err(perr(line, format!("unexpected line '{}'", show(l))));
        };
        let count = |what: &str| -> Result<usize> {
            tokens(val)
                .next()
                .and_then(parse_u64)
                .and_then(|v| usize::try_from(v).ok())
                .ok_or_else(|| {
                    perr(
                        line,
                        format!("{what}= needs a count, found '{}'", show(val)),
                    )
                })
        };
        match key {
            b"NDIME" => {
                if dim != 0 {
                    return Err(perr(line, "NDIME given twice".into()));
                }
                dim = match count("NDIME")? {
                    d @ (2 | 3) => d,
                    d => return Err(perr(line, format!("NDIME= {d}: only 2 and 3 are valid"))),
                };
                mesh.dim = dim;
            }
            b"NZONE" | b"IZONE" => {
                if count(std::str::from_utf8(key).unwrap_or_default())? > 1 {
                    return Err(perr(line, "multi-zone SU2 files are not supported".into()));
                }
            }
            _ if dim == 0 => {
                return Err(perr(line, format!("'{}' before NDIME", show(key))));
            }
            b"NELEM" => {
                if have_elems {
                    return Err(perr(line, "NELEM given twice".into()));
                }
                let n = count("NELEM")?;
                cap(&ls, n, 6, "NELEM")?;
                mesh.cells = crate::mesh::Cells::with_capacity(n, n * 4);
                mesh.cell_marker.reserve(n);
                blocks.push((
                    false,
                    Block {
                        header_line: line,
                        first: 0,
                        len: n,
                    },
                ));
                read_elems(&mut ls, &mut mesh, &mut nodes, n, dim, false, NO_MARKER)?;
                have_elems = true;
            }
            b"NPOIN" => {
                if have_points {
                    return Err(perr(line, "NPOIN given twice".into()));
                }
                let n = count("NPOIN")?;
                cap(&ls, n, 2 * dim, "NPOIN")?;
                if n >= u32::MAX as usize {
                    return Err(perr(line, format!("NPOIN= {n} is too many points")));
                }
                mesh.points.reserve(n);
                for k in 0..n {
                    let l = ls.next_data().ok_or_else(|| {
                        perr(ls.line, format!("file ends after {k} of {n} points"))
                    })?;
                    if l.contains(&b'=') {
                        return Err(perr(
                            ls.line,
                            format!("expected {n} points, found {k} before '{}'", show(l)),
                        ));
                    }
                    let mut c = [0.0; 3];
                    let mut it = tokens(l);
                    for (d, slot) in c.iter_mut().enumerate().take(dim) {
                        let t = it.next().ok_or_else(|| {
                            perr(
                                ls.line,
                                format!("point {k} has {d} coordinates, expected {dim}"),
                            )
                        })?;
                        *slot = parse_f64(t).filter(|v| v.is_finite()).ok_or_else(|| {
                            perr(ls.line, format!("'{}' is not a finite coordinate", show(t)))
                        })?;
                    }
                    mesh.points.push(DVec3::from_array(c));
                }
                have_points = true;
            }
            b"NMARK" => {
                if nmark.is_some() {
                    return Err(perr(line, "NMARK given twice".into()));
                }
                nmark = Some(count("NMARK")?);
                if nmark == Some(0) && have_elems && have_points {
                    break;
                }
            }
            b"MARKER_TAG" => {
                let Some(total) = nmark else {
                    return Err(perr(line, "MARKER_TAG before NMARK".into()));
                };
                if mesh.markers.len() >= total {
                    return Err(perr(line, format!("more markers than NMARK= {total}")));
                }
                if pending_tag.is_some() {
                    return Err(perr(line, "MARKER_TAG without MARKER_ELEMS".into()));
                }
                let name = std::str::from_utf8(val)
                    .map_err(|_| perr(line, "marker name is not valid UTF-8".into()))?;
                pending_tag = Some((name.to_owned(), line));
            }
            b"MARKER_ELEMS" => {
                let Some((name, _)) = pending_tag.take() else {
                    return Err(perr(line, "MARKER_ELEMS without MARKER_TAG".into()));
                };
                let n = count("MARKER_ELEMS")?;
                cap(&ls, n, 4, "MARKER_ELEMS")?;
                let idx = mesh.markers.len() as u32;
                mesh.markers.push(Marker {
                    name,
                    tag: idx as i32 + 1,
                    dim: dim - 1,
                });
                blocks.push((
                    true,
                    Block {
                        header_line: line,
                        first: mesh.boundary.len(),
                        len: n,
                    },
                ));
                read_elems(&mut ls, &mut mesh, &mut nodes, n, dim, true, idx)?;
                if Some(mesh.markers.len()) == nmark && have_elems && have_points {
                    break;
                }
            }
            _ => return Err(perr(line, format!("unknown keyword '{}'", show(key)))),
        }
    }
    let end = ls.line.max(1);
    if let Some((name, l)) = pending_tag {
        return Err(perr(l, format!("marker '{name}' has no MARKER_ELEMS")));
    }
    if dim == 0 {
        return Err(perr(end, "no NDIME= line".into()));
    }
    if !have_elems {
        return Err(perr(end, "no NELEM= section".into()));
    }
    if !have_points {
        return Err(perr(end, "no NPOIN= section".into()));
    }
    if let Some(n) = nmark {
        if mesh.markers.len() != n {
            return Err(perr(
                end,
                format!("NMARK= {n} but the file has {} markers", mesh.markers.len()),
            ));
        }
    }
    // Index checks after all sections, since NPOIN usually follows NELEM.
    let np = mesh.points.len();
    for (boundary, blk) in &blocks {
        let set = if *boundary {
            &mesh.boundary
        } else {
            &mesh.cells
        };
        for j in 0..blk.len {
            if let Some(&bad) = set.nodes(blk.first + j).iter().find(|&&v| v as usize >= np) {
                return Err(perr(
                    nth_data_line(b, blk.header_line, j),
                    format!("node index {bad} is out of range: there are {np} points"),
                ));
            }
        }
    }
    mesh.check_consistency()
        .map_err(|m| Error::parse(path, None, m))?;
    Ok(mesh)
}

/// Line number of the `j`-th data line after line `header` (only computed for errors).
fn nth_data_line(b: &[u8], header: usize, j: usize) -> usize {
    let mut ls = Lines { b, pos: 0, line: 0 };
    while ls.line < header && ls.next_data().is_some() {}
    // `next_data` may stop past `header` only if `header` was not a data line; it always is.
    for _ in 0..=j {
        if ls.next_data().is_none() {
            break;
        }
    }
    ls.line
}

/// Shortest round-trip decimal, switching to exponent form for very large or small values.
fn fmt_f64(v: f64) -> String {
    let a = v.abs();
    if v == 0.0 || (1e-5..1e16).contains(&a) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

pub fn write(mesh: &Mesh, w: &mut dyn Write) -> io::Result<()> {
    let bad = |m: String| io::Error::new(io::ErrorKind::InvalidInput, m);
    mesh.check_consistency().map_err(bad)?;
    if mesh.dim != 2 && mesh.dim != 3 {
        return Err(bad(format!("SU2 needs a 2D or 3D mesh, not {}D", mesh.dim)));
    }
    for set in [&mesh.cells, &mesh.boundary] {
        if let Some(i) = set.kinds().iter().position(|&k| su2_type(k).is_none()) {
            return Err(bad(format!(
                "SU2 cannot hold {} elements (element {i})",
                set.kind(i).name()
            )));
        }
    }
    let line = |w: &mut dyn Write, t: u32, kind: CellKind, nodes: &[u32]| -> io::Result<()> {
        write!(w, "{t}")?;
        if kind == CellKind::Prism && nodes.len() == 6 {
            for &k in &PRISM_PERM {
                write!(w, " {}", nodes[k])?;
            }
        } else {
            for n in nodes {
                write!(w, " {n}")?;
            }
        }
        Ok(())
    };
    writeln!(w, "% written by overmend")?;
    writeln!(w, "NDIME= {}", mesh.dim)?;
    writeln!(w, "NELEM= {}", mesh.cells.len())?;
    for (i, (kind, nodes)) in mesh.cells.iter().enumerate() {
        line(w, su2_type(kind).unwrap_or(0), kind, nodes)?;
        writeln!(w, " {i}")?;
    }
    writeln!(w, "NPOIN= {}", mesh.points.len())?;
    for (i, p) in mesh.points.iter().enumerate() {
        write!(w, "{} {}", fmt_f64(p.x), fmt_f64(p.y))?;
        if mesh.dim == 3 {
            write!(w, " {}", fmt_f64(p.z))?;
        }
        writeln!(w, " {i}")?;
    }

    // Groups: the markers boundary elements use, in marker order, then the unmarked ones.
    let nm = mesh.markers.len();
    let mut members: Vec<Vec<usize>> = vec![Vec::new(); nm + 1];
    for (i, &m) in mesh.boundary_marker.iter().enumerate() {
        members[if m == NO_MARKER { nm } else { m as usize }].push(i);
    }
    let mut groups: Vec<(String, &[usize])> = Vec::new();
    for (m, marker) in mesh.markers.iter().enumerate() {
        if !members[m].is_empty() {
            groups.push((marker.name.replace(['\n', '\r'], " "), &members[m]));
        }
    }
    if !members[nm].is_empty() {
        let mut name = "unmarked".to_string();
        let mut k = 1;
        while mesh.markers.iter().any(|m| m.name == name) {
            k += 1;
            name = format!("unmarked_{k}");
        }
        groups.push((name, &members[nm]));
    }
    writeln!(w, "NMARK= {}", groups.len())?;
    for (name, elems) in groups {
        writeln!(w, "MARKER_TAG= {name}")?;
        writeln!(w, "MARKER_ELEMS= {}", elems.len())?;
        for &i in elems {
            let kind = mesh.boundary.kind(i);
            line(w, su2_type(kind).unwrap_or(0), kind, mesh.boundary.nodes(i))?;
            writeln!(w)?;
        }
    }
    Ok(())
}
