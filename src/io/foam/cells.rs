//! From OpenFOAM's face-based cells to overmend's node-ordered ones: a cell whose faces form a
//! tetrahedron (4 triangles), pyramid (1 quad + 4 triangles), prism (2 triangles + 3 quads)
//! or hexahedron (6 quads) becomes that kind in gmsh node order, oriented by the faces
//! (OpenFOAM's faces point out of their owner, so a valid mesh gives positive cells);
//! anything else is a polyhedron for [`crate::mesh::polysplit3`].

use crate::mesh::polysplit3::{Faces, Polyhedron};
use crate::mesh::CellKind;

/// Matches a cell to a standard kind; `None` means polyhedron.
pub fn match_shape(faces: Faces, cell: &Polyhedron) -> Option<(CellKind, Vec<u32>)> {
    let nf = cell.faces.len();
    let mut tris = Vec::new();
    let mut quads = Vec::new();
    for &(f, out) in &cell.faces {
        let mut v = faces.face(f as usize).to_vec();
        if !out {
            v.reverse();
        }
        match v.len() {
            3 => tris.push(v),
            4 => quads.push(v),
            _ => return None,
        }
    }
    let (kind, nodes) = match (nf, tris.len(), quads.len()) {
        (4, 4, 0) => {
            let t = &tris[0];
            let apex = other_vertex(&tris[1..], t)?;
            (CellKind::Tetra, vec![t[0], t[2], t[1], apex])
        }
        (5, 4, 1) => {
            let q = &quads[0];
            let apex = other_vertex(&tris, q)?;
            (CellKind::Pyramid, vec![q[0], q[3], q[2], q[1], apex])
        }
        (5, 2, 3) => {
            let t = &tris[0];
            let bottom = [t[0], t[2], t[1]];
            let top = partners(&quads, &bottom)?;
            let mut n = bottom.to_vec();
            n.extend(top);
            (CellKind::Prism, n)
        }
        (6, 0, 6) => {
            let q = &quads[0];
            let bottom = [q[0], q[3], q[2], q[1]];
            let top = partners(&quads[1..], &bottom)?;
            let mut n = bottom.to_vec();
            n.extend(top);
            (CellKind::Hexahedron, n)
        }
        _ => return None,
    };
    // The kind's faces, outward, must be the cell's faces as cyclic loops: anything else (a
    // twisted or non-manifold arrangement) is left to the polyhedron split, which checks it.
    let mut given: Vec<Vec<u32>> = tris.into_iter().chain(quads).map(canonical).collect();
    let mut built: Vec<Vec<u32>> = kind
        .faces()
        .iter()
        .map(|f| canonical(f.iter().map(|&l| nodes[l]).collect()))
        .collect();
    given.sort();
    built.sort();
    let mut distinct = nodes.clone();
    distinct.sort_unstable();
    distinct.dedup();
    (given == built && distinct.len() == nodes.len()).then_some((kind, nodes))
}

/// The one vertex of `faces` not in `base`.
fn other_vertex(faces: &[Vec<u32>], base: &[u32]) -> Option<u32> {
    faces.iter().flatten().copied().find(|v| !base.contains(v))
}

/// For each bottom vertex, the vertex joined to it by a side-face edge that is not a bottom
/// edge: the top vertex above it.
fn partners(sides: &[Vec<u32>], bottom: &[u32]) -> Option<Vec<u32>> {
    bottom
        .iter()
        .map(|&b| {
            sides.iter().find_map(|q| {
                let n = q.len();
                let k = q.iter().position(|&v| v == b)?;
                [q[(k + 1) % n], q[(k + n - 1) % n]]
                    .into_iter()
                    .find(|v| !bottom.contains(v))
            })
        })
        .collect()
}

/// A loop rotated to start at its smallest vertex (orientation kept).
fn canonical(mut v: Vec<u32>) -> Vec<u32> {
    if let Some(k) = v
        .iter()
        .enumerate()
        .min_by_key(|&(_, x)| *x)
        .map(|(k, _)| k)
    {
        v.rotate_left(k);
    }
    v
}
