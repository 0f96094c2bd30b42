//! A one-cell-thick polyMesh with `empty` patches (how OpenFOAM holds a 2D case) read as the
//! 2D mesh it stands for: each cell becomes its face on the front plane (the lower-z cap),
//! each side face of a non-empty patch the boundary line it stands on. Only slabs normal to
//! z are collapsed (overmend's 2D meshes lie in z = 0); any other mesh with `empty` patches
//! is read in 3D as before, its empty faces left unmarked.

use glam::DVec3;

use super::parse::Patch;
use crate::mesh::polysplit3::Faces;
use crate::mesh::{polygon_signed_area, CellKind, Mesh, NO_MARKER};

/// The 2D mesh of a slab, or `None` when the mesh is not one (not every cell has exactly two
/// empty faces, the empty faces are not normal to z, or a cell has no face on the front
/// plane).
pub(super) fn collapse(
    points: &[DVec3],
    faces: Faces<'_>,
    owner: &[usize],
    n_cells: usize,
    patches: &[Patch],
) -> Option<Mesh> {
    let empty: Vec<usize> = patches
        .iter()
        .filter(|p| p.kind == "empty")
        .flat_map(|p| p.start_face..p.start_face + p.n_faces)
        .collect();
    if n_cells == 0 || empty.len() != 2 * n_cells {
        return None;
    }
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    let mut extent = 0.0f64;
    for p in points {
        lo = lo.min(p.z);
        hi = hi.max(p.z);
        extent = extent.max(p.x.abs()).max(p.y.abs());
    }
    let tol = 1e-9 * (hi - lo).max(extent).max(f64::MIN_POSITIVE);
    // Every empty face lies on one of the two planes z = lo and z = hi.
    let on = |f: usize, z: f64| {
        faces
            .face(f)
            .iter()
            .all(|&v| (points[v as usize].z - z).abs() <= tol)
    };
    let mut front = vec![usize::MAX; n_cells];
    for &f in &empty {
        if on(f, lo) {
            let c = owner[f];
            if front[c] != usize::MAX {
                return None;
            }
            front[c] = f;
        } else if !on(f, hi) {
            return None;
        }
    }
    if front.contains(&usize::MAX) || hi - lo <= tol {
        return None;
    }
    // The front plane's points, in their polyMesh order.
    let mut new_id = vec![u32::MAX; points.len()];
    for &f in &front {
        for &v in faces.face(f) {
            new_id[v as usize] = 0;
        }
    }
    let mut mesh = Mesh::new(2);
    for (v, id) in new_id.iter_mut().enumerate() {
        if *id == 0 {
            *id = mesh.points.len() as u32;
            mesh.points.push(DVec3::new(points[v].x, points[v].y, 0.0));
        }
    }
    for &f in &front {
        let mut n: Vec<u32> = faces.face(f).iter().map(|&v| new_id[v as usize]).collect();
        // The front face points out of its cell (towards -z): counter-clockwise from -z.
        if polygon_signed_area(n.iter().map(|&v| mesh.points[v as usize].truncate())) < 0.0 {
            n.reverse();
        }
        let kind = match n.len() {
            3 => CellKind::Triangle,
            4 => CellKind::Quad,
            _ => CellKind::Polygon,
        };
        mesh.push_cell(kind, &n, NO_MARKER);
    }
    for p in patches
        .iter()
        .filter(|p| p.kind != "empty" && p.n_faces > 0)
    {
        let m = mesh.marker_index(&p.name, 1);
        for f in p.start_face..p.start_face + p.n_faces {
            let line: Vec<u32> = faces
                .face(f)
                .iter()
                .filter(|&&v| (points[v as usize].z - lo).abs() <= tol)
                .map(|&v| new_id[v as usize])
                .collect();
            if line.len() != 2 || line.contains(&u32::MAX) {
                return None;
            }
            mesh.push_boundary(CellKind::Line, &line, m);
        }
    }
    Some(mesh)
}
