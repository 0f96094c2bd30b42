//! OpenFOAM polyMesh output: `CASE/constant/polyMesh/{points,faces,owner,neighbour,boundary}`
//! (ASCII), so `checkMesh -case CASE` and the solvers run on a merged mesh directly.
//!
//! - Faces: every cell face once; internal faces first in OpenFOAM's upper-triangular order
//!   (by owner, then neighbour; the owner is the lower cell index and the face points out of
//!   it), then the boundary faces patch by patch, each pointing out of the domain.
//! - Patches are the boundary markers, in marker order, named after them; a marker on a wall
//!   (a boundary loop or shell around a body: not the outer one) is typed `wall`, the others
//!   `patch`. Cell faces on the boundary without a marker go to `defaultFaces`.
//! - A 2D mesh is written as a one-cell slab ([`crate::mesh::slab`]) whose two caps form the
//!   `frontAndBack` patch of type `empty`, as OpenFOAM runs 2D cases.
//! - A `system/controlDict` (with empty `fvSchemes` and `fvSolution`) is written when the case
//!   has none, so `checkMesh` runs; an existing one is left alone. The five files are
//!   written all-or-nothing ([`crate::io::OutputBatch`]); zone files and gzipped copies of the
//!   five left from an older mesh in the folder are removed once the new files are in place.
//!   Cell fields (`origin`) are not written (they would be a `0/` field file).

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::geometry::FastMap;
use crate::mesh::slab::{extrude_to_slab, typical_thickness, FRONT_AND_BACK};
use crate::mesh::{Mesh, NO_MARKER};

/// The case folder and its `constant/polyMesh` for an output path: a path ending in
/// `constant/polyMesh` is the polyMesh folder itself, any other path is the case folder.
pub fn output_dirs(path: &Path) -> (PathBuf, PathBuf) {
    let is_pm = path.file_name().is_some_and(|n| n == "polyMesh")
        && path
            .parent()
            .and_then(Path::file_name)
            .is_some_and(|n| n == "constant");
    if is_pm {
        let case = path
            .parent()
            .and_then(Path::parent)
            .map_or_else(|| PathBuf::from("."), Path::to_path_buf);
        (case, path.to_path_buf())
    } else {
        (path.to_path_buf(), path.join("constant").join("polyMesh"))
    }
}

/// A cell face: the cell and the face's index in [`crate::mesh::CellKind::faces`] (so its
/// vertices run out of that cell).
type FaceRef = (u32, u8);

/// A patch: name, type, and its faces (each out of its only cell: out of the domain).
struct Patch {
    name: String,
    kind: &'static str,
    faces: Vec<FaceRef>,
}

/// A face's vertices, out of its cell.
fn nodes_of(m: &Mesh, (c, f): FaceRef) -> impl Iterator<Item = u32> + '_ {
    let (kind, nodes) = (m.cells.kind(c as usize), m.cells.nodes(c as usize));
    kind.faces()[f as usize].iter().map(move |&k| nodes[k])
}

/// Writes `mesh` (2D or 3D) as an OpenFOAM case at `path` (see the module doc).
pub fn write_polymesh(mesh: &Mesh, path: &Path) -> Result<()> {
    mesh.check_consistency().map_err(Error::InvalidMesh)?;
    let walls = super::super::wall_markers(mesh)?;
    let slab;
    let (m, caps) = if mesh.dim == 2 {
        slab = extrude_to_slab(mesh, typical_thickness(mesh))?;
        let caps = slab
            .markers
            .iter()
            .position(|k| k.name == FRONT_AND_BACK)
            .map(|k| k as u32);
        (&slab, caps)
    } else {
        (mesh, None)
    };
    let (internal, patches) = faces_of(m, &walls, caps)?;
    let (case, pm) = output_dirs(path);
    std::fs::create_dir_all(&pm).map_err(|e| Error::io(&pm, e))?;
    let n_cells = m.cells.len();
    let n_faces = internal.len() + patches.iter().map(|p| p.faces.len()).sum::<usize>();
    let note = format!(
        "nPoints:{}  nCells:{n_cells}  nFaces:{n_faces}  nInternalFaces:{}",
        m.points.len(),
        internal.len()
    );
    let batch = super::super::OutputBatch::begin();
    super::super::atomic_write(&pm.join("points"), |w| {
        header(w, "vectorField", "points", None)?;
        writeln!(w, "{}\n(", m.points.len())?;
        for p in &m.points {
            writeln!(w, "({:?} {:?} {:?})", p.x, p.y, p.z)?;
        }
        writeln!(w, ")")
    })?;
    super::super::atomic_write(&pm.join("faces"), |w| {
        header(w, "faceList", "faces", None)?;
        writeln!(w, "{n_faces}\n(")?;
        let all = internal
            .iter()
            .map(|&(o, f, _)| (o, f))
            .chain(patches.iter().flat_map(|p| p.faces.iter().copied()));
        for f in all {
            let n = m.cells.kind(f.0 as usize).faces()[f.1 as usize].len();
            write!(w, "{n}(")?;
            for (k, v) in nodes_of(m, f).enumerate() {
                write!(w, "{}{v}", if k == 0 { "" } else { " " })?;
            }
            writeln!(w, ")")?;
        }
        writeln!(w, ")")
    })?;
    super::super::atomic_write(&pm.join("owner"), |w| {
        header(w, "labelList", "owner", Some(&note))?;
        writeln!(w, "{n_faces}\n(")?;
        for f in &internal {
            writeln!(w, "{}", f.0)?;
        }
        for p in &patches {
            for f in &p.faces {
                writeln!(w, "{}", f.0)?;
            }
        }
        writeln!(w, ")")
    })?;
    super::super::atomic_write(&pm.join("neighbour"), |w| {
        header(w, "labelList", "neighbour", Some(&note))?;
        writeln!(w, "{}\n(", internal.len())?;
        for f in &internal {
            writeln!(w, "{}", f.2)?;
        }
        writeln!(w, ")")
    })?;
    super::super::atomic_write(&pm.join("boundary"), |w| {
        header(w, "polyBoundaryMesh", "boundary", None)?;
        writeln!(w, "{}\n(", patches.len())?;
        let mut start = internal.len();
        for p in &patches {
            writeln!(
                w,
                "    {}\n    {{\n        type {};\n{}        nFaces {};\n        startFace {start};\n    }}",
                p.name,
                p.kind,
                match p.kind {
                    "wall" => "        inGroups 1(wall);\n",
                    "empty" => "        inGroups 1(empty);\n",
                    _ => "",
                },
                p.faces.len()
            )?;
            start += p.faces.len();
        }
        writeln!(w, ")")
    })?;
    let system = case.join("system");
    if !system.join("controlDict").exists() {
        std::fs::create_dir_all(&system).map_err(|e| Error::io(&system, e))?;
        for (name, text) in CASE_DICTS {
            let p = system.join(name);
            if !p.exists() {
                super::super::atomic_write(&p, |w| w.write_all(text.as_bytes()))?;
            }
        }
    }
    batch.commit()?;
    for stale in [
        "points.gz",
        "faces.gz",
        "owner.gz",
        "neighbour.gz",
        "boundary.gz",
        "cellZones",
        "faceZones",
        "pointZones",
        "cellZones.gz",
        "faceZones.gz",
        "pointZones.gz",
    ] {
        let p = pm.join(stale);
        if p.exists() {
            std::fs::remove_file(&p).map_err(|e| Error::io(&p, e))?;
        }
    }
    Ok(())
}

/// A face's sorted vertices, padded: its key for matching (faces here have at most four
/// vertices: polyhedra were split when read, 2D cells become prisms and hexahedra).
type Key = [u32; 4];

fn key(f: impl Iterator<Item = u32>) -> Key {
    let mut k = [u32::MAX; 4];
    let mut n = 0;
    for v in f {
        k[n] = v;
        n += 1;
    }
    k[..n].sort_unstable();
    k
}

/// Internal faces as (owner, its face, neighbour) in upper-triangular order.
type Internal = Vec<(u32, u8, u32)>;

/// The internal faces and the patches. Errors: a face in more than two cells.
fn faces_of(m: &Mesh, walls: &[bool], caps: Option<u32>) -> Result<(Internal, Vec<Patch>)> {
    // Every cell face: key → (the first cell and its face, the second cell).
    let total: usize = m.cells.kinds().iter().map(|k| k.faces().len()).sum();
    let mut seen: FastMap<Key, (FaceRef, u32)> = FastMap::default();
    seen.reserve(total / 2 + 16);
    for (c, (kind, nodes)) in m.cells.iter().enumerate() {
        for (fi, lf) in kind.faces().iter().enumerate() {
            let k = key(lf.iter().map(|&i| nodes[i]));
            match seen.entry(k) {
                std::collections::hash_map::Entry::Vacant(e) => {
                    e.insert(((c as u32, fi as u8), u32::MAX));
                }
                std::collections::hash_map::Entry::Occupied(mut e) => {
                    let v = e.get_mut();
                    if v.1 != u32::MAX {
                        let f: Vec<u32> = lf.iter().map(|&i| nodes[i]).collect();
                        return Err(Error::InvalidMesh(format!(
                            "face {f:?} belongs to more than two cells ({}, {}, {c}): an \
                             OpenFOAM face has one owner and one neighbour",
                            v.0 .0, v.1
                        )));
                    }
                    v.1 = c as u32;
                }
            }
        }
    }
    let mut internal: Internal = Vec::with_capacity(seen.len());
    let mut open: FastMap<Key, FaceRef> = FastMap::default();
    for (k, (first, other)) in seen {
        if other == u32::MAX {
            open.insert(k, first);
        } else {
            // The first cell met has the lower index, so it owns the face as it was met.
            internal.push((first.0, first.1, other));
        }
    }
    // (A pair of cells may share two faces in a degenerate mesh: the face breaks the tie.)
    internal.sort_unstable_by_key(|&(o, f, n)| (o, n, f));
    // Boundary elements claim their faces; the order of the patches is the markers'.
    let mut by_marker: Vec<Vec<FaceRef>> = vec![Vec::new(); m.markers.len()];
    for (e, (_, nodes)) in m.boundary.iter().enumerate() {
        let mk = m.boundary_marker[e];
        if mk == NO_MARKER {
            continue;
        }
        if let Some(f) = open.remove(&key(nodes.iter().copied())) {
            by_marker[mk as usize].push(f);
        }
    }
    let mut patches: Vec<Patch> = by_marker
        .into_iter()
        .enumerate()
        .filter(|(_, f)| !f.is_empty())
        .map(|(k, faces)| Patch {
            name: foam_word(&m.markers[k].name),
            kind: if caps == Some(k as u32) {
                "empty"
            } else if walls.get(k).copied().unwrap_or(false) {
                "wall"
            } else {
                "patch"
            },
            faces,
        })
        .collect();
    if !open.is_empty() {
        patches.push(Patch {
            name: "defaultFaces".into(),
            kind: "patch",
            faces: open.into_values().collect(),
        });
    }
    for p in &mut patches {
        p.faces.sort_unstable_by_key(|&f| key(nodes_of(m, f)));
    }
    Ok((internal, patches))
}

/// An OpenFOAM word: no whitespace, quotes, braces, parentheses or semicolons.
fn foam_word(name: &str) -> String {
    let w: String = name
        .chars()
        .map(|c| {
            if c.is_whitespace() || "\"'(){};/\\".contains(c) {
                '_'
            } else {
                c
            }
        })
        .collect();
    if w.is_empty() {
        "unnamed".into()
    } else {
        w
    }
}

fn header(w: &mut dyn Write, class: &str, object: &str, note: Option<&str>) -> std::io::Result<()> {
    writeln!(
        w,
        "FoamFile\n{{\n    version     2.0;\n    format      ascii;\n    class       {class};\n{}    location    \"constant/polyMesh\";\n    object      {object};\n}}\n// written by overmend {}\n",
        note.map(|n| format!("    note        \"{n}\";\n"))
            .unwrap_or_default(),
        env!("CARGO_PKG_VERSION")
    )
}

/// The `system/` files of a case that `checkMesh` runs on, by name.
pub(crate) const CASE_DICTS: [(&str, &str); 3] = [
    ("controlDict", CONTROL_DICT),
    ("fvSchemes", FV_SCHEMES),
    ("fvSolution", FV_SOLUTION),
];

/// The `system/` dictionaries that let `checkMesh` (which builds fvMesh geometry, reading
/// but not using the schemes) run on a case; shared with the checkMesh harness (crate::foam).
const CONTROL_DICT: &str = "FoamFile\n{\n    version 2.0;\n    format ascii;\n    class \
dictionary;\n    object controlDict;\n}\n// written by overmend so that checkMesh runs; set \
up the solver here\napplication simpleFoam;\nstartFrom startTime;\nstartTime 0;\nstopAt \
endTime;\nendTime 1;\ndeltaT 1;\nwriteControl timeStep;\nwriteInterval 1;\n";
const FV_SCHEMES: &str = "FoamFile\n{\n    version 2.0;\n    format ascii;\n    class \
dictionary;\n    object fvSchemes;\n}\nddtSchemes {}\ngradSchemes {}\ndivSchemes \
{}\nlaplacianSchemes {}\ninterpolationSchemes {}\nsnGradSchemes {}\n";
const FV_SOLUTION: &str = "FoamFile\n{\n    version 2.0;\n    format ascii;\n    class \
dictionary;\n    object fvSolution;\n}\n";
