//! DLR-TAU's sub-tetrahedron check (Abbruzzese 2018, §2.2.1.3, figs. 2.33-2.34).
//!
//! TAU's pre-processor builds the dual mesh from a cell centre C (the mean of the cell's
//! vertices), the face centres F (the mean of each face's vertices) and the edge midpoints M.
//! For every face and every edge (a, b) of it, the sub-tetrahedra (C, F, a, M) and
//! (C, F, M, b), oriented as the cell, must have positive volume; one negative sub-tetrahedron
//! anywhere and TAU rejects the whole mesh. A positive total volume and positive corner
//! Jacobians are not enough: a pyramid whose base is warped (the thesis's boundary-layer
//! pyramids) or a thin prism on a curved wall whose curvature exceeds its height (fig. 2.34)
//! has C outside the pyramid over some face.
//!
//! Faces are taken from [`CellKind::faces`], outward for a positive cell, so (a, b, F) turns
//! counter-clockwise seen from outside and (C, a, M, F) ≡ (C, F, a, M) is positive when C is
//! on the inner side. The sub-tetrahedra of one cell sum to its volume with every face
//! triangulated through F. A tetrahedron is an affine image of the regular one, whose 24
//! sub-tetrahedra are equal, so its check is its volume's sign: taken as such (the most
//! common cell, and 24 determinants saved per cell).

use glam::DVec3;

use super::super::{tet_signed_volume, CellKind, Mesh};
use super::{cell_desc, Finding, FindingKind, MEASURE_RTOL};

/// The worst sub-tetrahedron of a cell.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TauSubTet {
    /// Its signed volume (length³).
    pub volume: f64,
    /// `volume` divided by the mean absolute volume of the cell's sub-tetrahedra: 1 when all
    /// are equal (a regular tetrahedron, a cube), ≤ 0 for a cell TAU rejects.
    pub relative: f64,
    /// Local index of the face (into [`CellKind::faces`]).
    pub face: usize,
    /// Local vertices (a, b) of the face edge it was built on.
    pub edge: (usize, usize),
    /// How many sub-tetrahedra the cell has (2 per face edge: 24 for a tetrahedron, 32 for
    /// a pyramid, 36 for a prism, 48 for a hexahedron).
    pub count: usize,
}

/// The smallest sub-tetrahedron of a solid cell, `None` for a kind without faces (2D kinds)
/// or a vertex count that does not fit the kind.
pub fn tau_worst_sub_tet(kind: CellKind, nodes: &[u32], points: &[DVec3]) -> Option<TauSubTet> {
    worst_sub_tet(kind, nodes, points, true)
}

/// [`tau_worst_sub_tet`]; `shortcut`: a tetrahedron by its volume alone (the tests compare
/// it with the full construction).
fn worst_sub_tet(
    kind: CellKind,
    nodes: &[u32],
    points: &[DVec3],
    shortcut: bool,
) -> Option<TauSubTet> {
    let faces = kind.faces();
    if faces.is_empty() || kind.vertex_count() != Some(nodes.len()) {
        return None;
    }
    let c = nodes.iter().map(|&n| points[n as usize]).sum::<DVec3>() / nodes.len() as f64;
    // Relative to C: the volumes are small differences of large coordinates otherwise.
    // Computed once per vertex (each is on three or four face edges); solid kinds have at
    // most 8.
    let mut rel = [DVec3::ZERO; 8];
    for (r, &n) in rel.iter_mut().zip(nodes) {
        *r = points[n as usize] - c;
    }
    let p = |k: usize| rel[k];
    if shortcut && kind == CellKind::Tetra {
        // An affine image of the regular tetrahedron, whose 24 sub-tetrahedra are equal: each
        // is 1/24 of the cell, so the check is the sign of the volume (reported on face 0).
        let v = tet_signed_volume(p(0), p(1), p(2), p(3)) / 24.0;
        return Some(TauSubTet {
            volume: v,
            relative: if v != 0.0 { v / v.abs() } else { 0.0 },
            face: 0,
            edge: (faces[0][0], faces[0][1]),
            count: 24,
        });
    }
    let mut worst = (f64::INFINITY, 0usize, (0usize, 0usize));
    let mut sum_abs = 0.0;
    let mut count = 0usize;
    for (fi, face) in faces.iter().enumerate() {
        let f = face.iter().map(|&k| p(k)).sum::<DVec3>() / face.len() as f64;
        for k in 0..face.len() {
            let (la, lb) = (face[k], face[(k + 1) % face.len()]);
            // (C, F, a, M) and (C, F, M, b) have the same volume, half of (C, F, a, b): the
            // determinant is linear in M = (a + b) / 2 and vanishes on a repeated vertex.
            let v = 0.5 * tet_signed_volume(DVec3::ZERO, f, p(la), p(lb));
            sum_abs += 2.0 * v.abs();
            count += 2;
            if v < worst.0 {
                worst = (v, fi, (la, lb));
            }
        }
    }
    let mean = sum_abs / count as f64;
    let relative = if mean > 0.0 { worst.0 / mean } else { 0.0 };
    Some(TauSubTet {
        volume: worst.0,
        relative,
        face: worst.1,
        edge: worst.2,
        count,
    })
}

/// The smallest sub-tetrahedron volume of a solid cell relative to the mean absolute volume
/// of its sub-tetrahedra (see [`TauSubTet::relative`]): 1 for a regular tetrahedron or a cube,
/// ≤ 0 when DLR-TAU would reject the cell. NaN for a 2D kind or a wrong vertex count.
pub fn tau_min_volume(kind: CellKind, nodes: &[u32], points: &[DVec3]) -> f64 {
    tau_worst_sub_tet(kind, nodes, points).map_or(f64::NAN, |t| t.relative)
}

/// Absolute tolerance on a sub-tetrahedron of a cell: the one `validate` uses for the cell's
/// own volume (`MEASURE_RTOL`·L³, or the round-off of the coordinates, 64·ε·M·L²).
fn tolerance(nodes: &[u32], points: &[DVec3]) -> f64 {
    let mut lo = DVec3::splat(f64::INFINITY);
    let mut hi = DVec3::splat(f64::NEG_INFINITY);
    for &n in nodes {
        lo = lo.min(points[n as usize]);
        hi = hi.max(points[n as usize]);
    }
    let l = (hi - lo).length();
    let m = lo.abs().max(hi.abs()).max_element();
    (MEASURE_RTOL * l.powi(3)).max(64.0 * f64::EPSILON * m * l * l)
}

/// The TAU check of cell `i` of a 3D mesh: a `TauCheck` finding when a sub-tetrahedron is
/// negative or within the tolerance of zero.
pub(super) fn check(mesh: &Mesh, i: usize) -> Option<Finding> {
    let kind = mesh.cells.kind(i);
    let nodes = mesh.cells.nodes(i);
    let t = tau_worst_sub_tet(kind, nodes, &mesh.points)?;
    let tol = tolerance(nodes, &mesh.points);
    if t.volume > tol {
        return None;
    }
    let face = kind.faces()[t.face];
    let fverts: Vec<String> = face.iter().map(|&k| nodes[k].to_string()).collect();
    let (a, b) = (nodes[t.edge.0], nodes[t.edge.1]);
    Some(Finding::new(
        FindingKind::TauCheck,
        vec![i],
        face.iter().map(|&k| nodes[k] as usize).collect(),
        format!(
            "{} fails the DLR-TAU sub-tetrahedron check: the sub-tetrahedron on its centre, \
             the centre of face ({}) and edge ({a}, {b}) has volume {:.3e} ({:.3e} of the \
             mean of its {} sub-tetrahedra; tolerance {tol:.1e}): the cell centre is not \
             inside the pyramid over that face (a warped face, or a thin cell on a curved wall)",
            cell_desc(mesh, i),
            fverts.join(", "),
            t.volume,
            t.relative,
            t.count
        ),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// The tetrahedron shortcut agrees with the 24 sub-tetrahedra built one by one: the same
    /// volume to round-off and the same verdict, on seeded random tetrahedra of both
    /// orientations, flat ones and slivers, far from the origin too.
    #[test]
    fn tetrahedron_shortcut_equals_the_full_construction() {
        let mut rng = ChaCha8Rng::seed_from_u64(24);
        for i in 0..20_000 {
            let o = DVec3::splat([0.0, 1e3, -7e5][i % 3]);
            let mut p: Vec<DVec3> = (0..4)
                .map(|_| o + DVec3::new(rng.gen(), rng.gen(), rng.gen()))
                .collect();
            if i % 7 == 0 {
                // Nearly flat: the fourth point close to the plane of the others.
                let n = (p[1] - p[0]).cross(p[2] - p[0]).normalize();
                let off = n * n.dot(p[3] - p[0]) * (1.0 - 1e-9);
                p[3] -= off;
            }
            let nodes = [0u32, 1, 2, 3];
            let fast = worst_sub_tet(CellKind::Tetra, &nodes, &p, true).unwrap();
            let full = worst_sub_tet(CellKind::Tetra, &nodes, &p, false).unwrap();
            let scale = 1e-12 * (1.0 + o.abs().max_element()).powi(2);
            assert!(
                (fast.volume - full.volume).abs() <= scale,
                "{i}: {} vs {}",
                fast.volume,
                full.volume
            );
            if full.volume.abs() > scale {
                assert_eq!(
                    fast.volume > 0.0,
                    full.volume > 0.0,
                    "{i}: {fast:?} {full:?}"
                );
                // Round-off spreads the 24 one by one around their common value.
                let spread = scale / full.volume.abs();
                assert!(
                    (fast.relative - full.relative).abs() <= 1e-6 + 100.0 * spread,
                    "{i}: {fast:?} {full:?}"
                );
            }
            assert_eq!(fast.count, full.count);
        }
    }
}
