//! ASCII `.msh` 2.2 and 4.1 writer.

use std::io::{self, BufWriter, Write};

use glam::DVec3;

use super::{gmsh_type, Version};
use crate::mesh::{CellKind, Field, Mesh, NO_MARKER};

fn invalid(msg: impl Into<String>) -> io::Error {
    io::Error::new(io::ErrorKind::InvalidInput, msg.into())
}

/// Shortest decimal form that parses back to the same f64; plain notation where it is
/// short, exponent notation for very large or small magnitudes.
fn num(w: &mut impl Write, x: f64) -> io::Result<()> {
    let a = x.abs();
    if a == 0.0 || (1e-5..1e15).contains(&a) || !a.is_finite() {
        write!(w, "{x}")
    } else {
        write!(w, "{x:e}")
    }
}

fn check_name(what: &str, name: &str) -> io::Result<()> {
    if name.contains(['"', '\n', '\r']) {
        return Err(invalid(format!(
            "{what} name {name:?} contains a double quote or a line break, which gmsh cannot store"
        )));
    }
    Ok(())
}

/// Every element (cells, then boundary elements) with its marker.
fn elements(mesh: &Mesh) -> impl Iterator<Item = (CellKind, &[u32], u32)> + '_ {
    mesh.cells
        .iter()
        .zip(mesh.cell_marker.iter().copied())
        .chain(
            mesh.boundary
                .iter()
                .zip(mesh.boundary_marker.iter().copied()),
        )
        .map(|((k, n), m)| (k, n, m))
}

/// Elementary entities: one per (dimension, marker) in use, plus one per dimension for
/// unmarked elements. Entity tags run from 1 per dimension, in marker order.
struct Entities {
    /// `tag[d][slot]`, slot = marker index or `markers.len()` for unmarked; 0 when unused.
    tag: [Vec<i32>; 4],
    /// Per dimension, in tag order: (slot, bounding box).
    list: [Vec<(usize, DVec3, DVec3)>; 4],
    /// The entity that the single node block is put on.
    nodes_on: (usize, i32),
}

impl Entities {
    fn new(mesh: &Mesh) -> io::Result<Self> {
        let nm = mesh.markers.len();
        let slot_of = |m: u32| if m == NO_MARKER { nm } else { m as usize };
        let mut used: [Vec<bool>; 4] = std::array::from_fn(|_| vec![false; nm + 1]);
        for (kind, _, m) in elements(mesh) {
            let d = kind.dim();
            if m != NO_MARKER && mesh.markers[m as usize].dim != d {
                let mk = &mesh.markers[m as usize];
                return Err(invalid(format!(
                    "marker '{}' has dimension {} but labels a {}: a gmsh physical group has \
                     one dimension",
                    mk.name,
                    mk.dim,
                    kind.name()
                )));
            }
            used[d][slot_of(m)] = true;
        }
        // The node block needs an entity of the mesh dimension even without cells.
        let d = mesh.dim;
        if !used[d].iter().any(|&u| u) {
            used[d][nm] = true;
        }
        let mut tag: [Vec<i32>; 4] = std::array::from_fn(|_| vec![0; nm + 1]);
        let mut list: [Vec<(usize, DVec3, DVec3)>; 4] = Default::default();
        for d in 0..4 {
            for slot in 0..=nm {
                if used[d][slot] {
                    list[d].push((slot, DVec3::INFINITY, DVec3::NEG_INFINITY));
                    tag[d][slot] = list[d].len() as i32;
                }
            }
        }
        for (kind, nodes, m) in elements(mesh) {
            let d = kind.dim();
            let e = &mut list[d][tag[d][slot_of(m)] as usize - 1];
            for &n in nodes {
                let p = mesh.points[n as usize];
                e.1 = e.1.min(p);
                e.2 = e.2.max(p);
            }
        }
        for e in list.iter_mut().flatten() {
            if e.1.x > e.2.x {
                // No elements: an empty box at the origin.
                e.1 = DVec3::ZERO;
                e.2 = DVec3::ZERO;
            }
        }
        Ok(Entities {
            nodes_on: (d, 1),
            tag,
            list,
        })
    }

    fn of(&self, mesh: &Mesh, kind: CellKind, m: u32) -> i32 {
        let slot = if m == NO_MARKER {
            mesh.markers.len()
        } else {
            m as usize
        };
        self.tag[kind.dim()][slot]
    }
}

fn check(mesh: &Mesh) -> io::Result<()> {
    mesh.check_consistency().map_err(invalid)?;
    for (i, m) in mesh.markers.iter().enumerate() {
        check_name("marker", &m.name)?;
        if m.tag <= 0 {
            return Err(invalid(format!(
                "marker '{}' has tag {}; gmsh physical tags are positive",
                m.name, m.tag
            )));
        }
        if m.dim > 3 {
            return Err(invalid(format!(
                "marker '{}' has dimension {}",
                m.name, m.dim
            )));
        }
        if let Some(o) = mesh.markers[..i]
            .iter()
            .find(|o| o.dim == m.dim && o.tag == m.tag)
        {
            return Err(invalid(format!(
                "markers '{}' and '{}' share dimension {} and tag {}",
                o.name, m.name, m.dim, m.tag
            )));
        }
    }
    for f in mesh.point_fields.iter().chain(&mesh.cell_fields) {
        check_name("field", &f.name)?;
        if f.components == 0 {
            return Err(invalid(format!("field '{}' has no components", f.name)));
        }
    }
    if let Some(k) = elements(mesh).find(|(k, _, _)| gmsh_type(*k).is_none()) {
        return Err(invalid(format!(
            "gmsh has no linear {} element; triangulate the mesh first",
            k.0.name()
        )));
    }
    Ok(())
}

pub(super) fn write(mesh: &Mesh, w: &mut dyn Write, version: Version) -> io::Result<()> {
    check(mesh)?;
    let ent = Entities::new(mesh)?;
    let mut w = BufWriter::with_capacity(1 << 16, w);
    let v = match version {
        Version::V22 => "2.2",
        Version::V41 => "4.1",
    };
    writeln!(w, "$MeshFormat\n{v} 0 8\n$EndMeshFormat")?;
    if !mesh.markers.is_empty() {
        writeln!(w, "$PhysicalNames\n{}", mesh.markers.len())?;
        for m in &mesh.markers {
            writeln!(w, "{} {} \"{}\"", m.dim, m.tag, m.name)?;
        }
        writeln!(w, "$EndPhysicalNames")?;
    }
    match version {
        Version::V22 => write_v22(mesh, &ent, &mut w)?,
        Version::V41 => write_v41(mesh, &ent, &mut w)?,
    }
    for f in &mesh.point_fields {
        write_data(&mut w, "NodeData", f, mesh.points.len(), 0)?;
    }
    for f in &mesh.cell_fields {
        write_data(
            &mut w,
            "ElementData",
            f,
            mesh.cells.len(),
            mesh.boundary.len(),
        )?;
    }
    w.flush()
}

fn write_coords(w: &mut impl Write, p: DVec3) -> io::Result<()> {
    num(w, p.x)?;
    w.write_all(b" ")?;
    num(w, p.y)?;
    w.write_all(b" ")?;
    num(w, p.z)
}

fn write_nodes_list(w: &mut impl Write, nodes: &[u32]) -> io::Result<()> {
    for &n in nodes {
        write!(w, " {}", n as u64 + 1)?;
    }
    writeln!(w)
}

fn write_v22(mesh: &Mesh, ent: &Entities, w: &mut impl Write) -> io::Result<()> {
    writeln!(w, "$Nodes\n{}", mesh.points.len())?;
    for (i, &p) in mesh.points.iter().enumerate() {
        write!(w, "{} ", i + 1)?;
        write_coords(w, p)?;
        writeln!(w)?;
    }
    writeln!(w, "$EndNodes")?;
    let n = mesh.cells.len() + mesh.boundary.len();
    writeln!(w, "$Elements\n{n}")?;
    for (i, (kind, nodes, m)) in elements(mesh).enumerate() {
        let phys = if m == NO_MARKER {
            0
        } else {
            mesh.markers[m as usize].tag
        };
        let t = gmsh_type(kind).unwrap_or(0);
        write!(w, "{} {t} 2 {phys} {}", i + 1, ent.of(mesh, kind, m))?;
        write_nodes_list(w, nodes)?;
    }
    writeln!(w, "$EndElements")
}

fn write_v41(mesh: &Mesh, ent: &Entities, w: &mut impl Write) -> io::Result<()> {
    let nm = mesh.markers.len();
    let counts: Vec<usize> = ent.list.iter().map(Vec::len).collect();
    writeln!(
        w,
        "$Entities\n{} {} {} {}",
        counts[0], counts[1], counts[2], counts[3]
    )?;
    for (d, list) in ent.list.iter().enumerate() {
        for (k, &(slot, lo, hi)) in list.iter().enumerate() {
            write!(w, "{} ", k + 1)?;
            write_coords(w, lo)?;
            if d > 0 {
                w.write_all(b" ")?;
                write_coords(w, hi)?;
            }
            if slot < nm {
                write!(w, " 1 {}", mesh.markers[slot].tag)?;
            } else {
                write!(w, " 0")?;
            }
            writeln!(w, "{}", if d > 0 { " 0" } else { "" })?;
        }
    }
    writeln!(w, "$EndEntities")?;

    let np = mesh.points.len();
    writeln!(w, "$Nodes")?;
    if np == 0 {
        writeln!(w, "0 0 0 0")?;
    } else {
        let (d, t) = ent.nodes_on;
        writeln!(w, "1 {np} 1 {np}\n{d} {t} 0 {np}")?;
        for i in 1..=np {
            writeln!(w, "{i}")?;
        }
        for &p in &mesh.points {
            write_coords(w, p)?;
            writeln!(w)?;
        }
    }
    writeln!(w, "$EndNodes")?;

    // Blocks are maximal runs of consecutive elements on one entity with one type, so
    // that element order survives a round trip.
    let key = |(kind, _, m): (CellKind, &[u32], u32)| (kind, ent.of(mesh, kind, m));
    let mut runs: Vec<((CellKind, i32), usize)> = Vec::new();
    for e in elements(mesh) {
        let k = key(e);
        match runs.last_mut() {
            Some((last, n)) if *last == k => *n += 1,
            _ => runs.push((k, 1)),
        }
    }
    let n = mesh.cells.len() + mesh.boundary.len();
    writeln!(w, "$Elements")?;
    if n == 0 {
        writeln!(w, "0 0 0 0")?;
    } else {
        writeln!(w, "{} {n} 1 {n}", runs.len())?;
        let mut all = elements(mesh);
        let mut tag = 0usize;
        for &((kind, etag), count) in &runs {
            let t = gmsh_type(kind).unwrap_or(0);
            writeln!(w, "{} {etag} {t} {count}", kind.dim())?;
            for (_, nodes, _) in all.by_ref().take(count) {
                tag += 1;
                write!(w, "{tag}")?;
                write_nodes_list(w, nodes)?;
            }
        }
    }
    writeln!(w, "$EndElements")
}

/// `$NodeData`/`$ElementData` (same layout in 2.2 and 4.1): name, time 0, step 0, then `n`
/// entities with values and `blank` more with NaN. Element data covers the boundary
/// elements too (as NaN) because meshio maps values to elements by position.
fn write_data(
    w: &mut impl Write,
    section: &str,
    f: &Field,
    n: usize,
    blank: usize,
) -> io::Result<()> {
    let c = f.components;
    writeln!(
        w,
        "${section}\n1\n\"{}\"\n1\n0\n3\n0\n{c}\n{}",
        f.name,
        n + blank
    )?;
    for (i, vals) in f.data.chunks_exact(c).take(n).enumerate() {
        write!(w, "{}", i + 1)?;
        for &v in vals {
            w.write_all(b" ")?;
            num(w, v)?;
        }
        writeln!(w)?;
    }
    for i in n..n + blank {
        write!(w, "{}", i + 1)?;
        for _ in 0..c {
            w.write_all(b" NaN")?;
        }
        writeln!(w)?;
    }
    writeln!(w, "$End{section}")
}
