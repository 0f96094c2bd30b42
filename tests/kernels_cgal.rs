//! The CGAL kernels on real geometry (NACA 0012, 30P30N) and seeded random data, checked
//! against exact quantities (areas, edge sets, Euler's formula) and brute force.
#![cfg(feature = "cgal")]

use overmend::kernels::cgal::Cgal;
use overmend::kernels::cgal::Cgal as K;

include!("common/kernel_checks.rs");

#[test]
fn empty_aabb_tree_query_is_a_cgal_error_not_an_abort() {
    let pts = [DVec3::ZERO, DVec3::X, DVec3::Y];
    let mut out = [Closest {
        point: DVec3::ZERO,
        primitive: 0,
        distance: 0.0,
    }];
    // Querying an empty tree violates CGAL's precondition `!empty()`: the shim's exception
    // comes back as an error instead of aborting the process.
    let empty = Cgal.triangles_3d(&pts, &[]).unwrap();
    assert_eq!(empty.primitive_count(), 0);
    assert!(empty.closest(&[], &mut []).is_ok());
    match empty.closest(&[DVec3::ONE], &mut out) {
        Err(KernelError::Cgal { op, msg }) => {
            assert_eq!(op, "closest");
            assert!(
                msg.contains("precondition") && msg.contains("empty"),
                "{msg}"
            );
        }
        other => panic!("expected a CGAL error, got {other:?}"),
    }
}

/// A latitude–longitude sphere (fans at the poles: thin triangles there), radius `r` about
/// `c`, and beside it a flat grid of squares split in two (many exact ties).
fn sphere_and_grid(c: DVec3, r: f64) -> (Vec<DVec3>, Vec<[u32; 3]>) {
    let (nlat, nlon) = (24, 48);
    let mut p = vec![c + DVec3::Z * r, c - DVec3::Z * r];
    for i in 1..nlat {
        let th = PI * i as f64 / nlat as f64;
        for j in 0..nlon {
            let ph = 2.0 * PI * j as f64 / nlon as f64;
            p.push(c + r * DVec3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos()));
        }
    }
    let at = |i: usize, j: usize| (2 + (i - 1) * nlon + j % nlon) as u32;
    let mut t = Vec::new();
    for j in 0..nlon {
        t.push([0, at(1, j), at(1, j + 1)]);
        t.push([1, at(nlat - 1, j + 1), at(nlat - 1, j)]);
        for i in 1..nlat - 1 {
            t.push([at(i, j), at(i + 1, j), at(i + 1, j + 1)]);
            t.push([at(i, j), at(i + 1, j + 1), at(i, j + 1)]);
        }
    }
    let base = p.len() as u32;
    let n = 12;
    for i in 0..=n {
        for j in 0..=n {
            p.push(c + DVec3::new(2.0 * r + i as f64 * 0.25 * r, j as f64 * 0.25 * r, 0.0));
        }
    }
    let g = |i: u32, j: u32| base + i * (n + 1) + j;
    for i in 0..n {
        for j in 0..n {
            t.push([g(i, j), g(i + 1, j), g(i + 1, j + 1)]);
            t.push([g(i, j), g(i + 1, j + 1), g(i, j + 1)]);
        }
    }
    (p, t)
}

#[test]
fn pruned_closest_triangle_is_cgals_traversal_bit_for_bit() {
    // The triangle trees skip triangles that cannot be closer before CGAL projects onto
    // them; every answer (point, triangle, distance) must be the plain traversal's, whatever
    // the query: deep inside the sphere (every triangle nearly as close: the case the skip
    // is for), outside, on vertices and edges, over the grid's ties.
    let c = DVec3::new(3.0, -2.0, 1.5);
    let (p, t) = sphere_and_grid(c, 0.7);
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut q: Vec<DVec3> = vec![c, c + DVec3::splat(1e-9)];
    for _ in 0..2500 {
        let u = DVec3::new(rng.gen(), rng.gen(), rng.gen()) * 2.0 - 1.0;
        q.push(c + u * [0.1, 0.7, 2.5][rng.gen_range(0..3)]);
    }
    q.extend(p.iter().step_by(7).copied());
    q.extend(
        t.iter()
            .step_by(5)
            .map(|t| (p[t[0] as usize] + p[t[1] as usize]) / 2.0),
    );
    for k in 0..13 {
        q.push(c + DVec3::new(2.0 * 0.7 + k as f64 * 0.25 * 0.7, 0.3, 0.2));
    }
    let tree = Cgal.triangles_3d(&p, &t).unwrap();
    // The tree answers chains of 1024 queries: the plain traversal is given the same ones.
    for chunk in q.chunks(1024) {
        let plain =
            overmend::kernels::cgal::unchecked::closest_triangles_plain(&p, &t, chunk).unwrap();
        let mut got = vec![
            Closest {
                point: DVec3::ZERO,
                primitive: 0,
                distance: 0.0,
            };
            chunk.len()
        ];
        tree.closest(chunk, &mut got).unwrap();
        for (k, (a, b)) in got.iter().zip(&plain).enumerate() {
            assert_eq!(a.primitive, b.primitive, "query {}", chunk[k]);
            assert_eq!(
                a.distance.to_bits(),
                b.distance.to_bits(),
                "query {}",
                chunk[k]
            );
            assert_eq!(
                a.point.to_array().map(f64::to_bits),
                b.point.to_array().map(f64::to_bits)
            );
            // And a true closest distance (brute force, to round-off).
            let brute = t
                .iter()
                .map(|t| {
                    let [a, b, c] = t.map(|v| p[v as usize]);
                    (overmend::geometry::space::closest_on_triangle(chunk[k], a, b, c) - chunk[k])
                        .length()
                })
                .fold(f64::INFINITY, f64::min);
            assert!(
                (a.distance - brute).abs() < 1e-12,
                "{} vs {brute}",
                a.distance
            );
        }
    }
}
