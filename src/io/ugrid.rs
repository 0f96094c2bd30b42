//! AFLR3 `.ugrid` volume grids with their `.mapbc` boundary map: the format of the AIAA
//! drag- and high-lift-prediction workshops' meshes (AFLR3, Pointwise, FUN3D, meshio and
//! CGNS's `aflr3_to_cgns` / `cgns_to_aflr3` read and write it).
//!
//! Layout (UG_IO's documentation): seven counts (nodes, boundary triangles, boundary quads,
//! tetrahedra, pyramids, prisms, hexahedra); the coordinates; the triangles, then the quads
//! (1-based); one surface ID per triangle, then per quad; then the tetrahedra, pyramids,
//! prisms and hexahedra. Optional trailing sections (volume IDs, boundary-layer data) are
//! ignored on read and not written. The variant is in the name: `NAME.ugrid` is ASCII,
//! `NAME.b8.ugrid` C binary big-endian with 8-byte reals and 4-byte integers, `.lb8` the
//! same little-endian, `.b8l` / `.lb8l` with 8-byte integers, `.b4` / `.lb4` with 4-byte
//! reals. Fortran-unformatted variants (`.r8`, `.lr8`, ...) are refused by name.
//!
//! Node order is VTK's except for the pyramid, whose apex is UGRID's third node and whose
//! base runs 1, 4, 5, 2 (as `aflr3_to_cgns` maps it to CGNS's `PYRA_5`).
//!
//! `NAME.mapbc` (beside `NAME[.variant].ugrid`): a count, then `ID BCTYPE NAME` per surface.
//! Read: the names become the boundary markers (`surface_ID` where a name or the file is
//! missing). Written: one ID per boundary marker, in marker order, with FUN3D's BC codes
//! guessed from the name (4000 viscous wall for a name with "wall", 6662 symmetry for
//! "sym", else 5000 far field): the codes are a hint for the solver's set-up, the names are
//! what overmend reads back.

use std::io::Write;
use std::path::{Path, PathBuf};

use glam::DVec3;

use crate::error::{Error, Result};
use crate::mesh::{CellKind, Marker, Mesh, NO_MARKER};

/// The byte layout of a `.ugrid` file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UgridKind {
    Ascii,
    /// C binary ("stream"): byte order, integer and real width.
    Binary {
        big_endian: bool,
        int8: bool,
        real8: bool,
    },
}

/// Largest count a header may give (beyond any mesh these machines hold: a guard against
/// garbage headers asking for huge allocations).
const MAX_COUNT: u64 = 1 << 33;

/// The layout a file name asks for: the suffix before `.ugrid`.
pub fn kind_of(path: &Path) -> Result<UgridKind> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    let stem = name.strip_suffix(".ugrid").unwrap_or(&name);
    let suffix = stem.rsplit_once('.').map_or("", |(_, s)| s);
    let bin = |big_endian, int8, real8| UgridKind::Binary {
        big_endian,
        int8,
        real8,
    };
    Ok(match suffix {
        "b8" => bin(true, false, true),
        "lb8" => bin(false, false, true),
        "b8l" => bin(true, true, true),
        "lb8l" => bin(false, true, true),
        "b4" => bin(true, false, false),
        "lb4" => bin(false, false, false),
        "r8" | "lr8" | "r4" | "lr4" | "r8l" | "lr8l" => {
            return Err(Error::Unsupported(format!(
                "{}: Fortran-unformatted UGRID (.{suffix}.ugrid) is not supported; use the C \
                 binary variant (.b8.ugrid or .lb8.ugrid) or ASCII (.ugrid)",
                path.display()
            )))
        }
        _ => UgridKind::Ascii,
    })
}

/// The `.mapbc` file beside a `.ugrid` file: the name without `.ugrid` and the variant.
pub fn mapbc_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let lower = name.to_ascii_lowercase();
    let mut stem = &name[..lower.strip_suffix(".ugrid").map_or(name.len(), str::len)];
    for v in ["b8", "lb8", "b8l", "lb8l", "b4", "lb4"] {
        let dotted = format!(".{v}");
        if stem.to_ascii_lowercase().ends_with(&dotted) {
            stem = &stem[..stem.len() - dotted.len()];
            break;
        }
    }
    path.with_file_name(format!("{stem}.mapbc"))
}

/// Reads a `.ugrid` file and, when present, its `.mapbc`.
pub fn read(path: &Path) -> Result<Mesh> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let mp = mapbc_path(path);
    let mapbc = match std::fs::read(&mp) {
        Ok(b) => Some((mp, b)),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
        Err(e) => return Err(Error::io(mp, e)),
    };
    read_bytes(
        &bytes,
        path,
        mapbc.as_ref().map(|(p, b)| (p.as_path(), b.as_slice())),
    )
}

/// [`read`] on bytes already read; the paths only name the files in errors.
pub fn read_bytes(bytes: &[u8], path: &Path, mapbc: Option<(&Path, &[u8])>) -> Result<Mesh> {
    let names = match mapbc {
        Some((p, b)) => parse_mapbc(p, b)?,
        None => Vec::new(),
    };
    let kind = kind_of(path)?;
    let mut src: Box<dyn Source + '_> = match kind {
        UgridKind::Ascii => Box::new(Ascii {
            b: bytes,
            pos: 0,
            line: 1,
            path,
        }),
        UgridKind::Binary {
            big_endian,
            int8,
            real8,
        } => Box::new(Binary {
            b: bytes,
            pos: 0,
            path,
            big_endian,
            int8,
            real8,
        }),
    };
    let mut counts = [0u64; 7];
    const WHAT: [&str; 7] = [
        "nodes",
        "boundary triangles",
        "boundary quads",
        "tetrahedra",
        "pyramids",
        "prisms",
        "hexahedra",
    ];
    for (c, what) in counts.iter_mut().zip(WHAT) {
        let v = src.int(&|| format!("the number of {what}"))?;
        if !(0..=MAX_COUNT as i64).contains(&v) {
            return Err(src.err(format!("the header's number of {what} is {v}")));
        }
        *c = v as u64;
    }
    let [nn, ntri, nquad, ntet, npyr, npri, nhex] = counts.map(|c| c as usize);
    if nn == 0 {
        return Err(src.err("the header gives no nodes".into()));
    }
    if let Some(need) = src.bytes_needed(&counts) {
        if need > bytes.len() as u64 {
            return Err(Error::parse(
                path,
                None,
                format!(
                    "{} bytes, but the header's counts ({}) need {need}: the file is truncated \
                     or its variant is not the one its name gives",
                    bytes.len(),
                    counts.map(|c| c.to_string()).join(" ")
                ),
            ));
        }
    }
    let mut mesh = Mesh::new(3);
    mesh.points.reserve(nn);
    for i in 0..nn {
        let mut p = [0.0; 3];
        for x in &mut p {
            *x = src.real(&|| format!("a coordinate of node {}", i + 1))?;
        }
        mesh.points.push(DVec3::from_array(p));
    }
    let conn = |src: &mut Box<dyn Source + '_>, n: usize, k: usize, what: &str| {
        let mut v = Vec::with_capacity(n * k);
        for e in 0..n {
            for _ in 0..k {
                let x = src.int(&|| format!("a node of {what} {}", e + 1))?;
                if x < 1 || x as u64 > nn as u64 {
                    return Err(src.err(format!(
                        "{what} {} has node {x}, but nodes are numbered 1..{nn}",
                        e + 1
                    )));
                }
                v.push((x - 1) as u32);
            }
        }
        Ok(v)
    };
    let tris = conn(&mut src, ntri, 3, "boundary triangle")?;
    let quads = conn(&mut src, nquad, 4, "boundary quad")?;
    let mut ids = Vec::with_capacity(ntri + nquad);
    for f in 0..ntri + nquad {
        ids.push(src.int(&|| format!("the surface ID of boundary face {}", f + 1))?);
    }
    // Markers in the order of first appearance, named by the .mapbc.
    let mut marker_of: Vec<(i64, u32)> = Vec::new();
    let mut marker = |mesh: &mut Mesh, id: i64| -> u32 {
        if let Some(&(_, m)) = marker_of.iter().find(|(i, _)| *i == id) {
            return m;
        }
        let name = names
            .iter()
            .find(|(i, _)| *i == id)
            .map_or_else(|| format!("surface_{id}"), |(_, n)| n.clone());
        mesh.markers.push(Marker {
            name,
            tag: i32::try_from(id).unwrap_or(i32::MAX),
            dim: 2,
        });
        let m = (mesh.markers.len() - 1) as u32;
        marker_of.push((id, m));
        m
    };
    for (t, &id) in tris.chunks_exact(3).zip(&ids) {
        let m = marker(&mut mesh, id);
        mesh.push_boundary(CellKind::Triangle, t, m);
    }
    for (q, &id) in quads.chunks_exact(4).zip(&ids[ntri..]) {
        let m = marker(&mut mesh, id);
        mesh.push_boundary(CellKind::Quad, q, m);
    }
    for (n, k, kind, what) in [
        (ntet, 4, CellKind::Tetra, "tetrahedron"),
        (npyr, 5, CellKind::Pyramid, "pyramid"),
        (npri, 6, CellKind::Prism, "prism"),
        (nhex, 8, CellKind::Hexahedron, "hexahedron"),
    ] {
        let v = conn(&mut src, n, k, what)?;
        for c in v.chunks_exact(k) {
            if kind == CellKind::Pyramid {
                mesh.push_cell(kind, &[c[0], c[3], c[4], c[1], c[2]], NO_MARKER);
            } else {
                mesh.push_cell(kind, c, NO_MARKER);
            }
        }
    }
    if mesh.cells.is_empty() {
        return Err(Error::parse(
            path,
            None,
            "no volume element: overmend reads AFLR3 volume grids (a surface grid has no cells)",
        ));
    }
    Ok(mesh)
}

/// `(ID, name)` per line of a `.mapbc` file.
fn parse_mapbc(path: &Path, b: &[u8]) -> Result<Vec<(i64, String)>> {
    let text = std::str::from_utf8(b)
        .map_err(|e| Error::parse(path, None, format!("not UTF-8 text: {e}")))?;
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'));
    let Some((l0, first)) = lines.next() else {
        return Err(Error::parse(
            path,
            Some(1),
            "empty: expected the number of surfaces",
        ));
    };
    let n: usize = first
        .split_whitespace()
        .next()
        .and_then(|s| s.parse().ok())
        .ok_or_else(|| {
            Error::parse(
                path,
                Some(l0 + 1),
                format!("'{first}': expected the number of surfaces"),
            )
        })?;
    let mut out = Vec::with_capacity(n.min(1 << 16));
    for k in 0..n {
        let Some((i, l)) = lines.next() else {
            return Err(Error::parse(
                path,
                None,
                format!("the first line says {n} surfaces, but only {k} follow"),
            ));
        };
        let mut w = l.split_whitespace();
        let id = w.next().and_then(|s| s.parse::<i64>().ok());
        let bc = w.next().and_then(|s| s.parse::<i64>().ok());
        let (Some(id), Some(_)) = (id, bc) else {
            return Err(Error::parse(
                path,
                Some(i + 1),
                format!("'{l}': expected 'ID BCTYPE [NAME]'"),
            ));
        };
        let name: Vec<&str> = w.collect();
        out.push((
            id,
            if name.is_empty() {
                format!("surface_{id}")
            } else {
                name.join(" ")
            },
        ));
    }
    Ok(out)
}

/// Numbers from the file, ASCII or binary; errors say where.
trait Source {
    fn int(&mut self, what: &dyn Fn() -> String) -> Result<i64>;
    fn real(&mut self, what: &dyn Fn() -> String) -> Result<f64>;
    fn err(&self, msg: String) -> Error;
    /// Bytes the sections need (binary files: checked before any allocation).
    fn bytes_needed(&self, counts: &[u64; 7]) -> Option<u64>;
}

struct Ascii<'a> {
    b: &'a [u8],
    pos: usize,
    line: usize,
    path: &'a Path,
}

impl<'a> Ascii<'a> {
    fn token(&mut self, what: &dyn Fn() -> String) -> Result<&'a str> {
        let b: &'a [u8] = self.b;
        while self.pos < self.b.len() && self.b[self.pos].is_ascii_whitespace() {
            if self.b[self.pos] == b'\n' {
                self.line += 1;
            }
            self.pos += 1;
        }
        let start = self.pos;
        while self.pos < self.b.len() && !self.b[self.pos].is_ascii_whitespace() {
            self.pos += 1;
        }
        if start == self.pos {
            return Err(Error::parse(
                self.path,
                Some(self.line),
                format!("the file ends where {} was expected", what()),
            ));
        }
        std::str::from_utf8(&b[start..self.pos]).map_err(|_| {
            Error::parse(
                self.path,
                Some(self.line),
                format!("not text where {} was expected", what()),
            )
        })
    }
}

impl Source for Ascii<'_> {
    fn int(&mut self, what: &dyn Fn() -> String) -> Result<i64> {
        let t = self.token(what)?;
        t.parse().map_err(|_| {
            Error::parse(
                self.path,
                Some(self.line),
                format!("'{t}' is not an integer ({})", what()),
            )
        })
    }
    fn real(&mut self, what: &dyn Fn() -> String) -> Result<f64> {
        let t = self.token(what)?;
        // Fortran writers may use D exponents.
        let v = t
            .parse::<f64>()
            .or_else(|_| t.replace(['D', 'd'], "e").parse::<f64>());
        match v {
            Ok(x) if x.is_finite() => Ok(x),
            _ => Err(Error::parse(
                self.path,
                Some(self.line),
                format!("'{t}' is not a finite number ({})", what()),
            )),
        }
    }
    fn err(&self, msg: String) -> Error {
        Error::parse(self.path, Some(self.line), msg)
    }
    fn bytes_needed(&self, _: &[u64; 7]) -> Option<u64> {
        None
    }
}

struct Binary<'a> {
    b: &'a [u8],
    pos: usize,
    path: &'a Path,
    big_endian: bool,
    int8: bool,
    real8: bool,
}

impl Binary<'_> {
    fn take<const N: usize>(&mut self, what: &dyn Fn() -> String) -> Result<[u8; N]> {
        let Some(s) = self.b.get(self.pos..self.pos + N) else {
            return Err(self.err(format!("the file ends where {} was expected", what())));
        };
        self.pos += N;
        Ok(s.try_into().expect("N bytes"))
    }
}

impl Source for Binary<'_> {
    fn int(&mut self, what: &dyn Fn() -> String) -> Result<i64> {
        Ok(match (self.int8, self.big_endian) {
            (false, true) => i32::from_be_bytes(self.take(what)?) as i64,
            (false, false) => i32::from_le_bytes(self.take(what)?) as i64,
            (true, true) => i64::from_be_bytes(self.take(what)?),
            (true, false) => i64::from_le_bytes(self.take(what)?),
        })
    }
    fn real(&mut self, what: &dyn Fn() -> String) -> Result<f64> {
        let at = self.pos;
        let x = match (self.real8, self.big_endian) {
            (true, true) => f64::from_be_bytes(self.take(what)?),
            (true, false) => f64::from_le_bytes(self.take(what)?),
            (false, true) => f32::from_be_bytes(self.take(what)?) as f64,
            (false, false) => f32::from_le_bytes(self.take(what)?) as f64,
        };
        if !x.is_finite() {
            return Err(Error::parse(
                self.path,
                None,
                format!("byte {at}: {} is not finite ({x})", what()),
            ));
        }
        Ok(x)
    }
    fn err(&self, msg: String) -> Error {
        Error::parse(self.path, None, format!("byte {}: {msg}", self.pos))
    }
    fn bytes_needed(&self, c: &[u64; 7]) -> Option<u64> {
        let (i, r) = (
            if self.int8 { 8u64 } else { 4 },
            if self.real8 { 8u64 } else { 4 },
        );
        let ints =
            7 + 3 * c[1] + 4 * c[2] + c[1] + c[2] + 4 * c[3] + 5 * c[4] + 6 * c[5] + 8 * c[6];
        Some(ints * i + 3 * c[0] * r)
    }
}

/// The FUN3D boundary-condition code written for a marker name (a hint; see the module doc).
fn bc_code(name: &str) -> u32 {
    let n = name.to_ascii_lowercase();
    if n.contains("wall") {
        4000
    } else if n.contains("sym") {
        6662
    } else {
        5000
    }
}

/// Writes `mesh` (3D) as `path` in the variant its name gives, and the `.mapbc` beside it,
/// both atomically and together (an [`super::OutputBatch`]). Boundary faces without a
/// marker get the surface "unnamed". Cell fields (`origin`) have no place in the format and
/// are not written.
pub fn write(mesh: &Mesh, path: &Path) -> Result<()> {
    if mesh.dim != 3 {
        return Err(Error::Unsupported(format!(
            "{}: AFLR3 .ugrid holds 3D volume grids; this mesh is {}D",
            path.display(),
            mesh.dim
        )));
    }
    let kind = kind_of(path)?;
    // Surface IDs: one per boundary marker used, in marker order, then "unnamed".
    let mut id_of = vec![0u32; mesh.markers.len() + 1];
    let mut surfaces: Vec<(u32, String)> = Vec::new();
    let mut used: Vec<u32> = mesh.boundary_marker.clone();
    used.sort_unstable();
    used.dedup();
    for m in used {
        let (slot, name) = if m == NO_MARKER {
            (mesh.markers.len(), "unnamed".to_string())
        } else {
            (m as usize, mesh.markers[m as usize].name.clone())
        };
        surfaces.push((surfaces.len() as u32 + 1, name));
        id_of[slot] = surfaces.len() as u32;
    }
    let id = |m: u32| {
        if m == NO_MARKER {
            id_of[mesh.markers.len()]
        } else {
            id_of[m as usize]
        }
    };
    let mut by_kind: [Vec<usize>; 4] = Default::default();
    for (i, k) in mesh.cells.kinds().iter().enumerate() {
        let slot = match k {
            CellKind::Tetra => 0,
            CellKind::Pyramid => 1,
            CellKind::Prism => 2,
            CellKind::Hexahedron => 3,
            other => {
                return Err(Error::Unsupported(format!(
                    "{}: cell {i} is a {}, which AFLR3 .ugrid cannot hold",
                    path.display(),
                    other.name()
                )))
            }
        };
        by_kind[slot].push(i);
    }
    let (mut tris, mut quads) = (Vec::new(), Vec::new());
    for (f, k) in mesh.boundary.kinds().iter().enumerate() {
        match k {
            CellKind::Triangle => tris.push(f),
            CellKind::Quad => quads.push(f),
            other => {
                return Err(Error::Unsupported(format!(
                    "{}: boundary element {f} is a {}, which AFLR3 .ugrid cannot hold",
                    path.display(),
                    other.name()
                )))
            }
        }
    }
    let counts = [
        mesh.points.len(),
        tris.len(),
        quads.len(),
        by_kind[0].len(),
        by_kind[1].len(),
        by_kind[2].len(),
        by_kind[3].len(),
    ];
    let batch = super::OutputBatch::begin();
    super::atomic_write(path, |w| {
        let mut out = Out::new(w, kind);
        for c in counts {
            out.int(c as i64)?;
        }
        out.end_line()?;
        for p in &mesh.points {
            out.real(p.x)?;
            out.real(p.y)?;
            out.real(p.z)?;
            out.end_line()?;
        }
        for &f in tris.iter().chain(&quads) {
            for &v in mesh.boundary.nodes(f) {
                out.int(v as i64 + 1)?;
            }
            out.end_line()?;
        }
        for &f in tris.iter().chain(&quads) {
            out.int(id(mesh.boundary_marker[f]) as i64)?;
            out.end_line()?;
        }
        for cells in &by_kind {
            for &c in cells {
                let n = mesh.cells.nodes(c);
                if n.len() == 5 {
                    // VTK (base 0 1 2 3, apex 4) to UGRID (base 1 4 5 2, apex 3).
                    for v in [n[0], n[3], n[4], n[1], n[2]] {
                        out.int(v as i64 + 1)?;
                    }
                } else {
                    for &v in n {
                        out.int(v as i64 + 1)?;
                    }
                }
                out.end_line()?;
            }
        }
        out.flush()
    })?;
    super::atomic_write(&mapbc_path(path), |w| {
        writeln!(w, "{}", surfaces.len())?;
        for (id, name) in &surfaces {
            // A name is one word in .mapbc files.
            let word: String = name
                .chars()
                .map(|c| if c.is_whitespace() { '_' } else { c })
                .collect();
            writeln!(w, "{id} {} {word}", bc_code(name))?;
        }
        Ok(())
    })?;
    batch.commit()
}

/// Numbers to the file in its variant.
struct Out<'a> {
    w: &'a mut dyn Write,
    kind: UgridKind,
    /// ASCII: whether the line has a number yet.
    started: bool,
}

impl<'a> Out<'a> {
    fn new(w: &'a mut dyn Write, kind: UgridKind) -> Self {
        Out {
            w,
            kind,
            started: false,
        }
    }
    fn sep(&mut self) -> std::io::Result<()> {
        if self.started {
            self.w.write_all(b" ")?;
        }
        self.started = true;
        Ok(())
    }
    fn int(&mut self, v: i64) -> std::io::Result<()> {
        match self.kind {
            UgridKind::Ascii => {
                self.sep()?;
                write!(self.w, "{v}")
            }
            UgridKind::Binary {
                big_endian, int8, ..
            } => {
                if !int8 && i32::try_from(v).is_err() {
                    return Err(std::io::Error::new(
                        std::io::ErrorKind::InvalidInput,
                        format!("{v} does not fit a 4-byte integer: write the .b8l.ugrid variant"),
                    ));
                }
                match (int8, big_endian) {
                    (false, true) => self.w.write_all(&(v as i32).to_be_bytes()),
                    (false, false) => self.w.write_all(&(v as i32).to_le_bytes()),
                    (true, true) => self.w.write_all(&v.to_be_bytes()),
                    (true, false) => self.w.write_all(&v.to_le_bytes()),
                }
            }
        }
    }
    fn real(&mut self, x: f64) -> std::io::Result<()> {
        match self.kind {
            UgridKind::Ascii => {
                self.sep()?;
                // Shortest round-trip form: the file reads back bit for bit.
                write!(self.w, "{x:?}")
            }
            UgridKind::Binary {
                big_endian, real8, ..
            } => match (real8, big_endian) {
                (true, true) => self.w.write_all(&x.to_be_bytes()),
                (true, false) => self.w.write_all(&x.to_le_bytes()),
                (false, true) => self.w.write_all(&(x as f32).to_be_bytes()),
                (false, false) => self.w.write_all(&(x as f32).to_le_bytes()),
            },
        }
    }
    fn end_line(&mut self) -> std::io::Result<()> {
        if self.kind == UgridKind::Ascii {
            self.w.write_all(b"\n")?;
            self.started = false;
        }
        Ok(())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.w.flush()
    }
}
