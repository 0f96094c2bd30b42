//! Structured blocks of hexahedra, the meshes most 3D tests start from.

use glam::DVec3;
use overmend::mesh::{CellKind, Mesh, NO_MARKER};

/// The vertex ids of hex (i, j, k) of a block of nx × ny × nz hexes (the library's rule).
pub fn hex_nodes(nx: usize, ny: usize, i: usize, j: usize, k: usize) -> [u32; 8] {
    overmend::mesh::structured_hex(nx, ny, i, j, k)
}

/// A block of `[nx, ny, nz]` hexahedra: the points `point(i, j, k)` (i fastest, then j, k),
/// the hexes (i, j, k) for which `keep(i, j, k)`, in the same order, without markers or
/// boundary elements.
pub fn hex_grid(
    [nx, ny, nz]: [usize; 3],
    point: impl Fn(usize, usize, usize) -> DVec3,
    keep: impl Fn(usize, usize, usize) -> bool,
) -> Mesh {
    let mut m = Mesh::new(3);
    for k in 0..=nz {
        for j in 0..=ny {
            for i in 0..=nx {
                m.points.push(point(i, j, k));
            }
        }
    }
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                if keep(i, j, k) {
                    let h = hex_nodes(nx, ny, i, j, k);
                    m.push_cell(CellKind::Hexahedron, &h, NO_MARKER);
                }
            }
        }
    }
    m
}
