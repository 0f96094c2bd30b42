//! The quality report against values known in closed form or recomputed by brute force.

mod common;

use common::hex_grid::hex_grid;
use glam::{DVec2, DVec3};
use overmend::mesh::{CellKind, Mesh, NO_MARKER};
use overmend::quality::{quality, WORST};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * b.abs().max(1.0)
}

fn pid(nx: usize, i: usize, j: usize) -> u32 {
    (j * (nx + 1) + i) as u32
}

/// nx × ny cells of hx × hy; quads, or each quad split along its (0, 2) diagonal.
fn grid(nx: usize, ny: usize, hx: f64, hy: f64, triangles: bool) -> Mesh {
    let mut m = Mesh::new(2);
    for j in 0..=ny {
        for i in 0..=nx {
            m.points.push(DVec3::new(i as f64 * hx, j as f64 * hy, 0.0));
        }
    }
    let fluid = m.marker_index("fluid", 2);
    let wall = m.marker_index("wall", 1);
    for j in 0..ny {
        for i in 0..nx {
            let q = [
                pid(nx, i, j),
                pid(nx, i + 1, j),
                pid(nx, i + 1, j + 1),
                pid(nx, i, j + 1),
            ];
            if triangles {
                m.push_cell(CellKind::Triangle, &[q[0], q[1], q[2]], fluid);
                m.push_cell(CellKind::Triangle, &[q[0], q[2], q[3]], fluid);
            } else {
                m.push_cell(CellKind::Quad, &q, fluid);
            }
        }
    }
    for i in 0..nx {
        m.push_boundary(CellKind::Line, &[pid(nx, i, 0), pid(nx, i + 1, 0)], wall);
    }
    m
}

#[test]
fn square_grid() {
    let m = grid(6, 4, 0.5, 0.5, false);
    let q = quality(&m);
    assert_eq!(
        (q.dim, q.points, q.cells, q.boundary_elements),
        (2, 35, 24, 6)
    );
    assert_eq!(q.cells_by_kind.len(), 1);
    assert_eq!(
        (q.cells_by_kind[0].kind, q.cells_by_kind[0].count),
        (CellKind::Quad, 24)
    );
    assert_eq!(q.measured_cells, 24);
    assert!(close(q.total_measure, 6.0));
    assert!(close(q.min_measure.unwrap().value, 0.25));
    assert!(close(q.max_measure.unwrap().value, 0.25));
    assert_eq!(q.angle_kind, "corner");
    assert!(close(q.min_angle.unwrap().value, 90.0));
    assert!(close(q.max_angle.unwrap().value, 90.0));
    let a = q.aspect_ratio.unwrap();
    assert!(close(a.min, 1.0) && close(a.max, 1.0) && close(a.mean, 1.0));
    let names: Vec<(&str, usize, usize)> = q
        .markers
        .iter()
        .map(|m| (m.name.as_str(), m.cells, m.boundary_elements))
        .collect();
    assert_eq!(names, [("fluid", 24, 0), ("wall", 0, 6)]);
    assert_eq!(q.worst.aspect_ratio.len(), WORST);
    // Ties go to the smallest cell ids.
    let ids: Vec<usize> = q.worst.min_angle.iter().map(|c| c.cell).collect();
    assert_eq!(ids, (0..WORST).collect::<Vec<_>>());
    let json = serde_json::to_string(&q).unwrap();
    assert!(json.contains("\"total_measure\":6.0"));
}

#[test]
fn rectangles_and_right_triangles() {
    let q = quality(&grid(3, 5, 2.0, 1.0, false));
    assert!(close(q.aspect_ratio.unwrap().max, 2.0));
    assert!(close(q.total_measure, 30.0));

    let q = quality(&grid(4, 4, 1.0, 1.0, true));
    assert_eq!(
        (q.cells_by_kind[0].kind, q.cells_by_kind[0].count),
        (CellKind::Triangle, 32)
    );
    assert!(close(q.min_angle.unwrap().value, 45.0));
    assert!(close(q.max_angle.unwrap().value, 90.0));
    assert!(close(q.aspect_ratio.unwrap().max, 2f64.sqrt()));
    assert!(close(q.min_measure.unwrap().value, 0.5));
    assert!(close(q.total_measure, 16.0));
}

/// Brute-force angles from the law of cosines on perturbed triangles.
#[test]
fn perturbed_triangles_match_brute_force() {
    for seed in 0..5 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (nx, ny) = (7, 6);
        let mut m = grid(nx, ny, 1.0, 1.0, true);
        for j in 1..ny {
            for i in 1..nx {
                let v = pid(nx, i, j) as usize;
                m.points[v] += DVec3::new(rng.gen_range(-0.2..0.2), rng.gen_range(-0.2..0.2), 0.0);
            }
        }
        let q = quality(&m);
        let (mut amin, mut amax, mut rmax) = (f64::INFINITY, 0.0f64, 0.0f64);
        let (mut cmin, mut cmax, mut crat) = (0, 0, 0);
        let mut ratios = Vec::new();
        for c in 0..m.cells.len() {
            let t: Vec<DVec2> = m
                .cells
                .nodes(c)
                .iter()
                .map(|&v| m.points[v as usize].truncate())
                .collect();
            let e = [
                (t[1] - t[2]).length(),
                (t[2] - t[0]).length(),
                (t[0] - t[1]).length(),
            ];
            for k in 0..3 {
                let (a, b, c2) = (e[k], e[(k + 1) % 3], e[(k + 2) % 3]);
                let ang = ((b * b + c2 * c2 - a * a) / (2.0 * b * c2))
                    .acos()
                    .to_degrees();
                if ang < amin {
                    (amin, cmin) = (ang, c);
                }
                if ang > amax {
                    (amax, cmax) = (ang, c);
                }
            }
            let r = e.iter().cloned().fold(0.0, f64::max)
                / e.iter().cloned().fold(f64::INFINITY, f64::min);
            ratios.push(r);
            if r > rmax {
                (rmax, crat) = (r, c);
            }
        }
        let tol = 1e-7;
        assert!((q.min_angle.unwrap().value - amin).abs() < tol);
        assert_eq!(q.min_angle.unwrap().cell, cmin);
        assert!((q.max_angle.unwrap().value - amax).abs() < tol);
        assert_eq!(q.max_angle.unwrap().cell, cmax);
        assert!((q.max_aspect_ratio.unwrap().value - rmax).abs() < 1e-9);
        assert_eq!(q.max_aspect_ratio.unwrap().cell, crat);
        let mean = ratios.iter().sum::<f64>() / ratios.len() as f64;
        assert!((q.aspect_ratio.unwrap().mean - mean).abs() < 1e-9);
        assert!(close(q.total_measure, 42.0));
        // Worst lists are sorted and start at the extremes.
        assert_eq!(q.worst.min_angle[0].cell, cmin);
        assert!(q
            .worst
            .min_angle
            .windows(2)
            .all(|w| w[0].value <= w[1].value));
        assert!(q
            .worst
            .aspect_ratio
            .windows(2)
            .all(|w| w[0].value >= w[1].value));
        let mut sorted = ratios.clone();
        sorted.sort_by(|a, b| b.total_cmp(a));
        let got: Vec<f64> = q.worst.aspect_ratio.iter().map(|c| c.value).collect();
        assert_eq!(got, sorted[..WORST].to_vec());
    }
}

#[test]
fn reflex_corner_and_inverted_cell() {
    let mut m = Mesh::new(2);
    m.points = vec![
        DVec3::new(0.0, 0.0, 0.0),
        DVec3::new(1.0, 0.5, 0.0),
        DVec3::new(2.0, 0.0, 0.0),
        DVec3::new(1.0, 2.0, 0.0),
        DVec3::new(5.0, 0.0, 0.0),
        DVec3::new(6.0, 0.0, 0.0),
        DVec3::new(5.0, 1.0, 0.0),
    ];
    m.push_cell(CellKind::Quad, &[0, 1, 2, 3], NO_MARKER); // dart, reflex at point 1
    m.push_cell(CellKind::Triangle, &[4, 6, 5], NO_MARKER); // clockwise
    let q = quality(&m);
    let u = m.points[0] - m.points[1];
    let v = m.points[2] - m.points[1];
    let reflex = 360.0 - (u.dot(v) / (u.length() * v.length())).acos().to_degrees();
    let mx = q.max_angle.unwrap();
    assert_eq!(mx.cell, 1); // the inverted triangle's "inside" angles are 360° − θ
    assert!(close(mx.value, 360.0 - 45.0));
    assert!(close(q.worst.max_angle[1].value, reflex));
    assert_eq!(q.worst.max_angle[1].cell, 0);
    assert_eq!(q.min_measure.unwrap().cell, 1);
    assert!(close(q.min_measure.unwrap().value, -0.5));
    assert!(close(q.worst.measure[0].value, -0.5));
}

/// n³ cells of 1 × 1 × 2: hexahedra (`split` 0), each split into six tetrahedra around its
/// 0–6 diagonal (1) or into two prisms (2).
fn box_mesh(n: usize, split: u8) -> Mesh {
    let point = |i: usize, j: usize, k: usize| DVec3::new(i as f64, j as f64, k as f64 * 2.0);
    let hexes = hex_grid([n; 3], point, |_, _, _| true);
    if split == 0 {
        return hexes;
    }
    let mut m = Mesh::new(3);
    m.points = hexes.points.clone();
    for c in 0..hexes.cells.len() {
        let h = hexes.cells.nodes(c);
        if split == 1 {
            for t in [
                [0, 1, 2, 6],
                [0, 2, 3, 6],
                [0, 3, 7, 6],
                [0, 7, 4, 6],
                [0, 4, 5, 6],
                [0, 5, 1, 6],
            ] {
                m.push_cell(CellKind::Tetra, &t.map(|l| h[l]), NO_MARKER);
            }
        } else {
            for p in [[0, 1, 2, 4, 5, 6], [0, 2, 3, 4, 6, 7]] {
                m.push_cell(CellKind::Prism, &p.map(|l| h[l]), NO_MARKER);
            }
        }
    }
    m
}

#[test]
fn solids_dihedral_angles_and_volumes() {
    // Cells of 1 × 1 × 2.
    let q = quality(&box_mesh(3, 0));
    assert_eq!(q.angle_kind, "dihedral");
    assert!(close(q.total_measure, 54.0));
    assert!(close(q.min_measure.unwrap().value, 2.0));
    assert!(close(q.min_angle.unwrap().value, 90.0));
    assert!(close(q.max_angle.unwrap().value, 90.0));
    assert!(close(q.aspect_ratio.unwrap().max, 2.0));

    // Prisms: right angles and the diagonal face's acute angle atan(1) = 45°.
    let q = quality(&box_mesh(2, 2));
    assert!(close(q.total_measure, 16.0));
    assert!(close(q.min_angle.unwrap().value, 45.0));
    assert!(close(q.max_angle.unwrap().value, 90.0));
    assert!(close(q.aspect_ratio.unwrap().max, 2.0));

    // Kuhn tetrahedra of a 1 × 1 × 2 box, angles from the face normals by brute force.
    let m = box_mesh(2, 1);
    let q = quality(&m);
    assert!(close(q.total_measure, 16.0));
    assert!(close(q.min_measure.unwrap().value, 2.0 / 6.0));
    let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
    for c in 0..m.cells.len() {
        let p: Vec<DVec3> = m
            .cells
            .nodes(c)
            .iter()
            .map(|&v| m.points[v as usize])
            .collect();
        for a in 0..4 {
            for b in a + 1..4 {
                // The two faces through edge ab, from the other two vertices.
                let o: Vec<usize> = (0..4).filter(|&x| x != a && x != b).collect();
                let e = (p[b] - p[a]).normalize();
                let perp = |x: DVec3| {
                    let d = x - p[a];
                    (d - e * d.dot(e)).normalize()
                };
                let ang = perp(p[o[0]]).dot(perp(p[o[1]])).acos().to_degrees();
                lo = lo.min(ang);
                hi = hi.max(ang);
            }
        }
    }
    assert!(
        (q.min_angle.unwrap().value - lo).abs() < 1e-9,
        "{} {lo}",
        q.min_angle.unwrap().value
    );
    assert!((q.max_angle.unwrap().value - hi).abs() < 1e-9);
}

#[test]
fn broken_cells_are_skipped_not_fatal() {
    let mut m = grid(2, 2, 1.0, 1.0, false);
    m.push_cell(CellKind::Hexahedron, &[0, 1, 2], NO_MARKER);
    m.push_cell(CellKind::Triangle, &[0, 1, 999], NO_MARKER);
    m.push_cell(CellKind::Polygon, &[0, 1], NO_MARKER);
    m.cell_marker.push(77); // out of range: ignored
    let q = quality(&m);
    assert_eq!(q.cells, 7);
    assert_eq!(q.measured_cells, 4);
    assert!(close(q.total_measure, 4.0));
    assert_eq!(q.cells_by_kind.iter().map(|k| k.count).sum::<usize>(), 7);
    let text = q.to_string();
    assert!(text.contains("7 cells"));

    let empty = quality(&Mesh::new(3));
    assert_eq!(empty.measured_cells, 0);
    assert!(empty.min_angle.is_none() && empty.aspect_ratio.is_none());
}
