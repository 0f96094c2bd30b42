//! OpenFOAM `constant/polyMesh` reading: `points`, `faces`, `owner`, `neighbour` and
//! `boundary`, ASCII or binary (`format binary;`, label and scalar sizes from `arch`), each
//! plain or gzip-compressed (`faces.gz`). A path may name the case folder or its
//! `constant/polyMesh`.
//!
//! Cells that are tetrahedra, pyramids, prisms or hexahedra by their faces keep their kind
//! ([`cells::match_shape`]); every other cell (the hanging-node cells of refineMesh and
//! snappyHexMesh) is split by [`crate::mesh::polysplit3`] into tetrahedra and pyramids, and
//! boundary faces with more than four vertices into the matching triangles. Each non-empty
//! patch that is not of type `empty` becomes a boundary marker of its name (the mesh model
//! has no place for the patch type). Cells carry no marker.

use std::io::Read;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::mesh::polysplit3::{split_polyhedra, Faces, Polyhedron};
use crate::mesh::{Mesh, NO_MARKER};

pub mod cells;
pub mod parse;
mod slab2d;
#[cfg(test)]
mod tests;
pub mod write;

use parse::Lexer;

/// The five files of a polyMesh, as bytes (already decompressed), and the paths that name
/// them in errors.
#[derive(Debug, Clone, Default)]
pub struct PolyMeshFiles {
    pub points: (PathBuf, Vec<u8>),
    pub faces: (PathBuf, Vec<u8>),
    pub owner: (PathBuf, Vec<u8>),
    pub neighbour: (PathBuf, Vec<u8>),
    pub boundary: (PathBuf, Vec<u8>),
}

/// What reading did to the cells.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FoamStats {
    /// OpenFOAM cells read.
    pub cells: usize,
    /// Of these, polyhedra split into pieces.
    pub polyhedra: usize,
    /// Tetrahedra and pyramids the polyhedra became.
    pub pieces: usize,
    /// Points added by the split (cell centres and centres of faces with > 4 vertices).
    pub added_points: usize,
    /// Boundary faces with > 4 vertices split into triangles.
    pub split_boundary_faces: usize,
}

/// The `constant/polyMesh` folder a path means: itself when it holds `points` (or
/// `points.gz`), else `path/constant/polyMesh`.
pub fn polymesh_dir(path: &Path) -> PathBuf {
    if find_file(path, "points").is_some() {
        path.to_path_buf()
    } else {
        path.join("constant").join("polyMesh")
    }
}

/// A component name for a polyMesh path: the case folder's name (not `polyMesh`).
pub fn case_name(path: &Path) -> Option<String> {
    let dir = polymesh_dir(path);
    let is_pm = dir.file_name().is_some_and(|n| n == "polyMesh");
    let case = if is_pm {
        dir.parent()
            .filter(|c| c.file_name().is_some_and(|n| n == "constant"))
            .and_then(Path::parent)
            .unwrap_or(&dir)
    } else {
        &dir
    };
    let case = if case.as_os_str().is_empty() {
        Path::new(".")
    } else {
        case
    };
    let case = std::fs::canonicalize(case).unwrap_or_else(|_| case.to_path_buf());
    case.file_name().map(|n| n.to_string_lossy().into_owned())
}

fn find_file(dir: &Path, name: &str) -> Option<PathBuf> {
    let plain = dir.join(name);
    if plain.is_file() {
        return Some(plain);
    }
    let gz = dir.join(format!("{name}.gz"));
    gz.is_file().then_some(gz)
}

fn load(dir: &Path, name: &str) -> Result<(PathBuf, Vec<u8>)> {
    let Some(path) = find_file(dir, name) else {
        return Err(Error::parse(
            dir.join(name),
            None,
            format!("polyMesh file '{name}' (or '{name}.gz') is missing"),
        ));
    };
    let raw = std::fs::read(&path).map_err(|e| Error::io(&path, e))?;
    let bytes = if path.extension().is_some_and(|e| e == "gz") {
        let mut out = Vec::new();
        flate2::read::MultiGzDecoder::new(raw.as_slice())
            .read_to_end(&mut out)
            .map_err(|e| Error::parse(&path, None, format!("gzip data: {e}")))?;
        out
    } else {
        raw
    };
    Ok((path, bytes))
}

/// Reads a polyMesh from a case folder or its `constant/polyMesh` folder.
pub fn read(path: &Path) -> Result<Mesh> {
    read_with_stats(path).map(|(m, _)| m)
}

/// [`read`], with what the polyhedron split did.
pub fn read_with_stats(path: &Path) -> Result<(Mesh, FoamStats)> {
    let dir = polymesh_dir(path);
    if !dir.is_dir() {
        return Err(Error::parse(
            path,
            None,
            "not an OpenFOAM case: neither it nor its constant/polyMesh holds a points file",
        ));
    }
    let files = PolyMeshFiles {
        points: load(&dir, "points")?,
        faces: load(&dir, "faces")?,
        owner: load(&dir, "owner")?,
        neighbour: load(&dir, "neighbour")?,
        boundary: load(&dir, "boundary")?,
    };
    read_files(&files)
}

/// Builds the mesh from the five files' bytes (see the module doc).
pub fn read_files(files: &PolyMeshFiles) -> Result<(Mesh, FoamStats)> {
    let (pp, pb) = (&files.points.0, &files.points.1);
    let mut lex = Lexer::new(pb, pp);
    let h = lex.header()?;
    let points = lex.vector_list(&h)?;
    lex.end()?;

    let (fp, fb) = (&files.faces.0, &files.faces.1);
    let mut lex = Lexer::new(fb, fp);
    let h = lex.header()?;
    let (offsets, nodes) = if h.class.contains("Compact") {
        lex.face_compact_list(&h)?
    } else {
        lex.face_list()?
    };
    lex.end()?;
    let n_faces = offsets.len() - 1;
    for f in 0..n_faces {
        let face = &nodes[offsets[f]..offsets[f + 1]];
        if face.len() < 3 {
            return Err(Error::parse(
                fp,
                None,
                format!("face {f} has {} vertices", face.len()),
            ));
        }
        if let Some(&v) = face.iter().find(|&&v| v as usize >= points.len()) {
            return Err(Error::parse(
                fp,
                None,
                format!(
                    "face {f} uses point {v}, but there are {} points",
                    points.len()
                ),
            ));
        }
    }

    let labels = |file: &(PathBuf, Vec<u8>), what: &str| -> Result<Vec<usize>> {
        let mut lex = Lexer::new(&file.1, &file.0);
        let h = lex.header()?;
        let l = lex.label_list(&h, what)?;
        lex.end()?;
        Ok(l)
    };
    let owner = labels(&files.owner, "owner")?;
    let neighbour = labels(&files.neighbour, "neighbour")?;
    let (op, np) = (&files.owner.0, &files.neighbour.0);
    if owner.len() != n_faces {
        return Err(Error::parse(
            op,
            None,
            format!(
                "{} owners for {n_faces} faces (file {})",
                owner.len(),
                fp.display()
            ),
        ));
    }
    if neighbour.len() > n_faces {
        return Err(Error::parse(
            np,
            None,
            format!("{} neighbours for only {n_faces} faces", neighbour.len()),
        ));
    }
    let n_internal = neighbour.len();
    let n_cells = owner.iter().chain(&neighbour).max().map_or(0, |&m| m + 1);
    if n_cells > n_faces {
        return Err(Error::parse(
            op,
            None,
            format!(
                "cell {} named, but there are only {n_faces} faces",
                n_cells - 1
            ),
        ));
    }
    let mut polys: Vec<Polyhedron> = (0..n_cells)
        .map(|id| Polyhedron {
            id,
            faces: Vec::new(),
        })
        .collect();
    for (f, &o) in owner.iter().enumerate() {
        polys[o].faces.push((f as u32, true));
    }
    for (f, &n) in neighbour.iter().enumerate() {
        if n == owner[f] {
            return Err(Error::parse(
                np,
                None,
                format!("face {f} has cell {n} as both owner and neighbour"),
            ));
        }
        polys[n].faces.push((f as u32, false));
    }
    if let Some(c) = polys.iter().find(|c| c.faces.len() < 4) {
        return Err(Error::parse(
            op,
            None,
            format!(
                "cell {} has {} faces (owner and neighbour)",
                c.id,
                c.faces.len()
            ),
        ));
    }

    let (bp, bb) = (&files.boundary.0, &files.boundary.1);
    let mut lex = Lexer::new(bb, bp);
    lex.header()?;
    let patches = parse::patches(&mut lex)?;
    lex.end()?;
    for p in &patches {
        let end = p.start_face.checked_add(p.n_faces);
        if p.n_faces > 0 && (p.start_face < n_internal || end.map_or(true, |e| e > n_faces)) {
            return Err(Error::parse(
                bp,
                None,
                format!(
                    "patch {}: faces {}..{} are not boundary faces ({n_internal}..{n_faces})",
                    p.name,
                    p.start_face,
                    p.start_face.saturating_add(p.n_faces)
                ),
            ));
        }
    }

    // The patches tile the boundary faces: every face after the internal ones in one patch.
    let mut ranges: Vec<(usize, usize, &str)> = patches
        .iter()
        .filter(|p| p.n_faces > 0)
        .map(|p| (p.start_face, p.start_face + p.n_faces, p.name.as_str()))
        .collect();
    ranges.sort_unstable();
    let mut at = n_internal;
    for &(start, end, name) in &ranges {
        if start != at {
            return Err(Error::parse(
                bp,
                None,
                if start < at {
                    format!("patch {name} overlaps the patch before it at face {start}")
                } else {
                    format!("boundary faces {at}..{start} are in no patch")
                },
            ));
        }
        at = end;
    }
    if at != n_faces {
        return Err(Error::parse(
            bp,
            None,
            format!("boundary faces {at}..{n_faces} are in no patch"),
        ));
    }

    let faces = Faces {
        offsets: &offsets,
        nodes: &nodes,
    };
    if let Some(mesh) = slab2d::collapse(&points, faces, &owner, n_cells, &patches) {
        let stats = FoamStats {
            cells: n_cells,
            ..FoamStats::default()
        };
        return Ok((mesh, stats));
    }
    let mut shapes = Vec::with_capacity(n_cells);
    let mut to_split = Vec::new();
    for c in &polys {
        match cells::match_shape(faces, c) {
            Some(s) => shapes.push(Some(s)),
            None => {
                shapes.push(None);
                to_split.push(c.clone());
            }
        }
    }
    drop(polys);
    let split = split_polyhedra(&points, faces, &to_split)
        .map_err(|msg| Error::parse(op.parent().unwrap_or(op), None, format!("polyMesh {msg}")))?;

    let mut mesh = Mesh::new(3);
    mesh.points = points;
    mesh.points.extend_from_slice(&split.new_points);
    let mut k = 0usize;
    for (c, s) in shapes.iter().enumerate() {
        match s {
            Some((kind, n)) => mesh.push_cell(*kind, n, NO_MARKER),
            None => {
                while k < split.piece_cell.len() && split.piece_cell[k] == c {
                    mesh.push_cell(split.pieces.kind(k), split.pieces.nodes(k), NO_MARKER);
                    k += 1;
                }
            }
        }
    }
    let mut split_boundary_faces = 0;
    for p in &patches {
        if p.n_faces == 0 || p.kind == "empty" {
            continue;
        }
        let m = mesh.marker_index(&p.name, 2);
        for f in p.start_face..p.start_face + p.n_faces {
            let face = faces.face(f);
            let pieces = split.face_pieces(f as u32, face);
            if pieces.len() > 1 {
                split_boundary_faces += 1;
            }
            for (kind, n) in pieces {
                if kind == crate::mesh::CellKind::Polygon {
                    // Only a face of a matched shape can reach here, and those have ≤ 4.
                    return Err(Error::parse(bp, None, format!("face {f} is not split")));
                }
                mesh.push_boundary(kind, &n, m);
            }
        }
    }
    if !to_split.is_empty() {
        mesh.polyhedra_split = Some(split.stats());
    }
    let stats = FoamStats {
        cells: n_cells,
        polyhedra: to_split.len(),
        pieces: split.pieces.len(),
        added_points: split.new_points.len(),
        split_boundary_faces,
    };
    Ok((mesh, stats))
}
