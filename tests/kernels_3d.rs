//! The 3D Delaunay/Voronoi kernel (CGAL) and the 3D medial-surface targets built on it.
//! Everything but the native refusal needs the CGAL build.

use overmend::kernels::Backend;

#[test]
fn native_backend_refuses_delaunay3_naming_the_fix() {
    let Err(e) = Backend::Native.delaunay3() else {
        panic!("the native backend has no 3D Delaunay");
    };
    let msg = e.to_string();
    assert!(msg.contains("Delaunay"), "{msg}");
    assert!(msg.contains("native"), "{msg}");
    assert!(msg.contains("--kernel cgal"), "{msg}");
    assert!(msg.contains("--no-medial"), "{msg}");
}

#[cfg(feature = "cgal")]
mod cgal {
    use std::collections::{HashMap, HashSet};

    use glam::DVec3;
    use overmend::auxgrid::medial3::{medial_targets, MedialOptions3};
    use overmend::kernels::{Backend, Delaunay3, Delaunay3Output};
    use overmend::mesh::tet_signed_volume;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn kernel() -> Box<dyn Delaunay3> {
        Backend::Cgal.delaunay3().unwrap()
    }

    fn corners() -> Vec<DVec3> {
        (0..8)
            .map(|i| DVec3::new((i & 1) as f64, ((i >> 1) & 1) as f64, ((i >> 2) & 1) as f64))
            .collect()
    }

    /// The unit cube's corners, then `n` seeded random points strictly inside.
    fn cube_cloud(n: usize, seed: u64) -> Vec<DVec3> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut p = corners();
        p.extend((0..n).map(|_| {
            DVec3::new(
                rng.gen_range(0.01..0.99),
                rng.gen_range(0.01..0.99),
                rng.gen_range(0.01..0.99),
            )
        }));
        p
    }

    fn volume(p: &[DVec3], t: &[u32; 4]) -> f64 {
        let [a, b, c, d] = t.map(|i| p[i as usize]);
        tet_signed_volume(a, b, c, d)
    }

    /// Circumcentre by Cramer's rule, independent of the kernel's.
    fn circumcentre(p: &[DVec3], t: &[u32; 4]) -> DVec3 {
        let [a, b, c, d] = t.map(|i| p[i as usize]);
        let (b, c, d) = (b - a, c - a, d - a);
        let num = b.length_squared() * c.cross(d)
            + c.length_squared() * d.cross(b)
            + d.length_squared() * b.cross(c);
        a + num / (2.0 * b.dot(c.cross(d)))
    }

    fn tet_edges(t: &[u32; 4]) -> [[u32; 2]; 6] {
        let e = |i: usize, j: usize| [t[i].min(t[j]), t[i].max(t[j])];
        [e(0, 1), e(0, 2), e(0, 3), e(1, 2), e(1, 3), e(2, 3)]
    }

    fn check_voronoi(p: &[DVec3], out: &Delaunay3Output, tol: f64) {
        let mut cells_of_edge: HashMap<[u32; 2], usize> = HashMap::new();
        for t in &out.tetrahedra {
            for e in tet_edges(t) {
                *cells_of_edge.entry(e).or_default() += 1;
            }
        }
        let edges: HashSet<[u32; 2]> = out.edges.iter().copied().collect();
        assert_eq!(edges.len(), out.edges.len(), "edges are not unique");
        assert_eq!(
            edges,
            cells_of_edge.keys().copied().collect::<HashSet<_>>(),
            "the edges are not those of the cells"
        );
        assert_eq!(out.voronoi.len(), out.edges.len());
        for (e, f) in out.edges.iter().zip(&out.voronoi) {
            assert!(e[0] < e[1]);
            assert_eq!(f.polygon.len(), cells_of_edge[e], "edge {e:?}");
            assert_eq!(f.rays.is_none(), f.bounded, "edge {e:?}");
            let (a, b) = (p[e[0] as usize], p[e[1] as usize]);
            for v in &f.polygon {
                let (da, db) = ((*v - a).length(), (*v - b).length());
                assert!(
                    (da - db).abs() <= tol * da.max(1.0),
                    "edge {e:?}: Voronoi vertex {v} at {da} and {db}"
                );
            }
        }
    }

    #[test]
    fn random_points_tile_the_cube_with_empty_spheres() {
        let p = cube_cloud(192, 7);
        let out = kernel().delaunay3(&p).unwrap();
        assert!(out.tetrahedra.len() > p.len(), "{}", out.tetrahedra.len());
        let mut total = 0.0;
        for t in &out.tetrahedra {
            let v = volume(&p, t);
            assert!(v > 0.0, "tetrahedron {t:?} has volume {v}");
            total += v;
        }
        // The convex hull of the points is the cube.
        assert!((total - 1.0).abs() < 1e-12, "total volume {total}");
        // Empty sphere: no point strictly inside any cell's circumsphere.
        for t in &out.tetrahedra {
            let c = circumcentre(&p, t);
            let r2 = (p[t[0] as usize] - c).length_squared();
            for (i, q) in p.iter().enumerate() {
                let d2 = (*q - c).length_squared();
                assert!(
                    d2 >= r2 * (1.0 - 1e-9),
                    "point {i} is inside the circumsphere of {t:?}: {d2} < {r2}"
                );
            }
        }
        check_voronoi(&p, &out, 1e-9);
        // Hull edges are exactly the edges between two corners on a common face, and their
        // rays are that face's outward normal(s).
        for (e, f) in out.edges.iter().zip(&out.voronoi) {
            let (a, b) = (p[e[0] as usize], p[e[1] as usize]);
            let common: Vec<(usize, f64)> = if e[1] < 8 {
                (0..3)
                    .filter(|&k| a[k] == b[k])
                    .map(|k| (k, a[k]))
                    .collect()
            } else {
                Vec::new()
            };
            assert_eq!(f.bounded, common.is_empty(), "edge {e:?} from {a} to {b}");
            if let Some(rays) = f.rays {
                for r in rays {
                    let ok = common.iter().any(|&(k, x)| {
                        let mut n = DVec3::ZERO;
                        n[k] = if x == 0.0 { -1.0 } else { 1.0 };
                        (r - n).length() < 1e-12
                    });
                    assert!(ok, "edge {e:?}: ray {r} is no outward face normal");
                }
            }
        }
    }

    #[test]
    fn duplicates_are_merged_into_their_first_occurrence() {
        let mut p = cube_cloud(40, 3);
        let n = p.len();
        p.push(p[12]);
        p.push(p[3]);
        p.push(DVec3::new(-0.0, 0.0, 0.0)); // -0 equals the corner 0
        let out = kernel().delaunay3(&p).unwrap();
        assert_eq!(out.vertex_of.len(), p.len());
        assert_eq!(&out.vertex_of[n..], &[12, 3, 0]);
        for (i, &v) in out.vertex_of[..n].iter().enumerate() {
            assert_eq!(v as usize, i);
        }
        assert!(out.tetrahedra.iter().flatten().all(|&i| (i as usize) < n));
        let total: f64 = out.tetrahedra.iter().map(|t| volume(&p, t)).sum();
        assert!((total - 1.0).abs() < 1e-12, "{total}");
        let reference = kernel().delaunay3(&p[..n]).unwrap();
        assert_eq!(out.tetrahedra.len(), reference.tetrahedra.len());
    }

    #[test]
    fn non_finite_points_are_refused_with_their_index() {
        let mut p = cube_cloud(10, 1);
        p[7].y = f64::NAN;
        let e = kernel().delaunay3(&p).unwrap_err().to_string();
        assert!(e.contains("point 7"), "{e}");
        p[7].y = 0.5;
        p[13].z = f64::INFINITY;
        let e = kernel().delaunay3(&p).unwrap_err().to_string();
        assert!(e.contains("point 13"), "{e}");
    }

    #[test]
    fn coplanar_points_give_edges_but_no_cells() {
        let p: Vec<DVec3> = (0..20)
            .map(|i| DVec3::new((i % 5) as f64, (i / 5) as f64 * 0.7, 2.0))
            .collect();
        let out = kernel().delaunay3(&p).unwrap();
        assert!(out.tetrahedra.is_empty());
        assert!(!out.edges.is_empty());
        assert!(out.voronoi.iter().all(|f| f.polygon.is_empty()));
        assert!(kernel().delaunay3(&[]).unwrap().edges.is_empty());
    }

    /// A lattice nudged by 1e-12: thousands of cospherical quadruples and slivers, whose
    /// circumcentres in doubles alone would be far off or infinite.
    #[test]
    fn slivers_of_a_nearly_regular_lattice_have_exact_voronoi_vertices() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let mut p = Vec::new();
        for i in 0..6 {
            for j in 0..6 {
                for k in 0..6 {
                    let jitter = DVec3::new(
                        rng.gen_range(-1.0..1.0),
                        rng.gen_range(-1.0..1.0),
                        rng.gen_range(-1.0..1.0),
                    ) * 1e-12;
                    p.push(DVec3::new(i as f64, j as f64, k as f64) * 0.2 + jitter);
                }
            }
        }
        let out = kernel().delaunay3(&p).unwrap();
        let total: f64 = out.tetrahedra.iter().map(|t| volume(&p, t)).sum();
        assert!((total - 1.0).abs() < 1e-9, "{total}");
        assert!(out.tetrahedra.iter().all(|t| volume(&p, t) > 0.0));
        check_voronoi(&p, &out, 1e-9);
    }

    // ------------------------------------------------------------------------------------
    // Medial-surface targets

    fn targets(
        points: &[DVec3],
        normals: &[DVec3],
        h: f64,
        lo: DVec3,
        hi: DVec3,
    ) -> Vec<(DVec3, f64)> {
        let opts = MedialOptions3::default();
        medial_targets(points, normals, h, lo, hi, &opts, kernel().as_ref()).unwrap()
    }

    #[test]
    fn thin_plate_targets_lie_on_its_mid_plane() {
        // A closed plate [0, 1]² × [-t, t] pierced at spacing h (4 rows on its rim).
        let (h, t) = (0.025, 0.05);
        let (lo, hi) = (DVec3::new(0.0, 0.0, -t), DVec3::new(1.0, 1.0, t));
        let (p, n) = pierced_box(lo, hi, h, DVec3::new(0.003, 0.017, 0.011));
        let (blo, bhi) = (DVec3::splat(-0.5), DVec3::splat(1.5));
        let out = targets(&p, &n, h, blo, bhi);
        for (q, s) in &out {
            assert!(
                q.cmpge(blo).all() && q.cmple(bhi).all(),
                "{q} outside the box"
            );
            assert!(*s >= h, "size {s} below h");
        }
        // Away from the rim, on the mid-plane.
        let inner = |q: &DVec3| q.x.min(q.y).min(1.0 - q.x).min(1.0 - q.y) > 2.0 * t;
        let worst = out
            .iter()
            .filter(|(q, _)| inner(q))
            .map(|(q, _)| q.z.abs())
            .fold(0.0, f64::max);
        assert!(worst <= 0.1 * t, "a target is {worst} off the mid-plane");
        // Inside the plate, except a few where three faces meet at a corner (measured: 4 of
        // about 8400, at most 0.07 out).
        assert!(
            outside(&out, lo, hi, h) <= 8,
            "{}",
            outside(&out, lo, hi, h)
        );
        assert_eq!(outside(&out, lo, hi, 4.0 * h), 0);
        // The whole mid-plane is covered at size h (|p − a| ≈ t, and 0.25·t < h): every
        // probe of it within h/2 of a target of size h.
        let mut uncovered = 0;
        for i in 0..=20 {
            for j in 0..=20 {
                let q = DVec3::new(0.05 + 0.045 * i as f64, 0.05 + 0.045 * j as f64, 0.0);
                if !out
                    .iter()
                    .any(|(c, s)| *s == h && (*c - q).length() <= 0.5 * h + 1e-12)
                {
                    uncovered += 1;
                }
            }
        }
        assert_eq!(uncovered, 0, "of 441 probes of the mid-plane");
    }

    /// Pierce points of x/y/z-rays at spacing h through a sphere of radius r at the origin.
    fn pierced_sphere(r: f64, h: f64) -> (Vec<DVec3>, Vec<DVec3>) {
        let (mut p, mut n) = (Vec::new(), Vec::new());
        let m = (r / h).ceil() as i64 + 1;
        for axis in 0..3 {
            for i in -m..m {
                for j in -m..m {
                    let (u, v) = ((i as f64 + 0.5) * h, (j as f64 + 0.5) * h);
                    let w2 = r * r - u * u - v * v;
                    if w2 <= 0.0 {
                        continue;
                    }
                    for w in [w2.sqrt(), -w2.sqrt()] {
                        let q = match axis {
                            0 => DVec3::new(w, u, v),
                            1 => DVec3::new(u, w, v),
                            _ => DVec3::new(u, v, w),
                        };
                        p.push(q);
                        n.push(q / r);
                    }
                }
            }
        }
        (p, n)
    }

    #[test]
    fn sphere_targets_are_at_its_centre_only() {
        let (r, h) = (1.0, 0.1);
        let (p, n) = pierced_sphere(r, h);
        assert!(p.len() > 1500, "{}", p.len());
        let out = targets(&p, &n, h, DVec3::splat(-2.0), DVec3::splat(2.0));
        assert!(!out.is_empty());
        let worst = out.iter().map(|(q, _)| q.length()).fold(0.0, f64::max);
        assert!(worst <= 0.05 * r, "a target is {worst} from the centre");
        // Their size is a quarter of the distance to the wall.
        assert!(
            out.iter().all(|(_, s)| (*s - 0.25 * r).abs() < 0.02),
            "{out:?}"
        );
    }

    /// Regression: CGAL names a Delaunay edge by the incident cell with the smallest address,
    /// so the edges' order and each Voronoi ring's start and turn followed the heap layout;
    /// the medial targets of the bundled sphere, and with them its octree (13 070 or 13 077
    /// leaves), changed with the thread count. The same points now give the same output
    /// whatever was allocated before, edges sorted, rings in their canonical order.
    #[test]
    fn delaunay3_order_does_not_follow_the_heap_layout() {
        let (p, n) = pierced_sphere(1.0, 0.1);
        let first = kernel().delaunay3(&p).unwrap();
        let targets_first = targets(&p, &n, 0.1, DVec3::splat(-2.0), DVec3::splat(2.0));
        for k in 1..4 {
            // Other allocations in between move the triangulation's cells elsewhere.
            let junk: Vec<Vec<u8>> = (0..500 * k).map(|i| vec![1u8; 24 * i + 8]).collect();
            let again = kernel().delaunay3(&p).unwrap();
            let targets_again = targets(&p, &n, 0.1, DVec3::splat(-2.0), DVec3::splat(2.0));
            drop(junk);
            assert!(again == first, "run {k}: another Delaunay output");
            assert!(
                targets_again == targets_first,
                "run {k}: other medial targets"
            );
        }
        assert!(first.edges.windows(2).all(|w| w[0] < w[1]), "edges sorted");
        check_voronoi(&p, &first, 1e-9);
    }

    /// Pierce points and outward normals of the axis-aligned box [`lo`, `hi`] hit by x/y/z
    /// rays on the lines `origin + (i + ½)·h` (as the piercing does), in the other two axes.
    fn pierced_box(lo: DVec3, hi: DVec3, h: f64, origin: DVec3) -> (Vec<DVec3>, Vec<DVec3>) {
        let (mut p, mut n) = (Vec::new(), Vec::new());
        let lines = |k: usize| -> Vec<f64> {
            let i0 = ((lo[k] - origin[k]) / h).floor() as i64 - 1;
            let i1 = ((hi[k] - origin[k]) / h).ceil() as i64 + 1;
            (i0..=i1)
                .map(|i| origin[k] + (i as f64 + 0.5) * h)
                .filter(|&c| c > lo[k] && c < hi[k])
                .collect()
        };
        for axis in 0..3 {
            let (ku, kv) = ((axis + 1) % 3, (axis + 2) % 3);
            for &u in &lines(ku) {
                for &v in &lines(kv) {
                    for (w, s) in [(hi[axis], 1.0), (lo[axis], -1.0)] {
                        let (mut q, mut nn) = (DVec3::ZERO, DVec3::ZERO);
                        q[axis] = w;
                        q[ku] = u;
                        q[kv] = v;
                        nn[axis] = s;
                        p.push(q);
                        n.push(nn);
                    }
                }
            }
        }
        (p, n)
    }

    /// Targets farther than `d` outside the box [`lo`, `hi`].
    fn outside(out: &[(DVec3, f64)], lo: DVec3, hi: DVec3, d: f64) -> usize {
        out.iter()
            .filter(|(q, _)| (lo - *q).max(*q - hi).max_element() > d)
            .count()
    }

    #[test]
    fn cube_targets_lie_on_its_diagonal_planes_inside_it() {
        // Ray lines offset arbitrarily from the faces, so no two faces are sampled alike.
        let h = 0.1;
        let (lo, hi) = (DVec3::splat(-1.0), DVec3::ONE);
        let (p, n) = pierced_box(lo, hi, h, DVec3::new(0.03, 0.07, 0.01));
        let out = targets(&p, &n, h, DVec3::splat(-2.0), DVec3::splat(2.0));
        assert!(out.len() > 1000, "{}", out.len());
        let off = |q: DVec3| {
            let a = q.abs();
            (a.x - a.y)
                .abs()
                .min((a.y - a.z).abs())
                .min((a.x - a.z).abs())
        };
        // Measured: 0.026 (0.59 without the side clip, out along the edges' bisectors).
        let worst = out.iter().map(|(q, _)| off(*q)).fold(0.0, f64::max);
        assert!(
            worst <= 0.5 * h,
            "a target is {worst} off the diagonal planes"
        );
        // The medial surface of a convex body is inside it: nothing beyond the pierce
        // rows' offsets from the edges (measured: 0.055).
        assert_eq!(outside(&out, lo, hi, h), 0);
        // Spread over the whole interior surface, from the edges to the centre.
        assert!(out.iter().any(|(q, _)| q.length() < 0.3));
        assert!(out.iter().any(|(q, _)| q.abs().min_element() > 0.9));
    }

    #[test]
    fn without_the_side_clip_the_thesis_filter_keeps_convex_edge_bisectors() {
        let h = 0.1;
        let (p, n) = pierced_box(DVec3::splat(-1.0), DVec3::ONE, h, DVec3::ZERO);
        let opts = MedialOptions3 {
            side_clip: false,
            ..Default::default()
        };
        let box_ = (DVec3::splat(-2.0), DVec3::splat(2.0));
        let all = medial_targets(&p, &n, h, box_.0, box_.1, &opts, kernel().as_ref()).unwrap();
        let clipped = targets(&p, &n, h, box_.0, box_.1);
        // The thesis's filter alone keeps the bisectors out of the 12 edges, up to the box.
        let far = outside(&all, DVec3::splat(-1.0), DVec3::ONE, 0.9);
        assert!(far > 100, "{far}");
        assert_eq!(outside(&clipped, DVec3::splat(-1.0), DVec3::ONE, h), 0);
        assert!(clipped.len() < all.len());
    }

    #[test]
    fn gap_between_two_bodies_is_refined_on_its_mid_plane() {
        // Two blocks facing each other across the gap -g < x < g: the chords across it
        // leave into the fluid at both ends, and their facets sit on x = 0.
        let (h, g) = (0.05, 0.1);
        let (mut p, mut n) = pierced_box(
            DVec3::new(-1.0, -0.5, -0.5),
            DVec3::new(-g, 0.5, 0.5),
            h,
            DVec3::new(0.01, 0.02, 0.005),
        );
        let (p2, n2) = pierced_box(
            DVec3::new(g, -0.5, -0.5),
            DVec3::new(1.0, 0.5, 0.5),
            h,
            DVec3::new(0.01, 0.02, 0.005),
        );
        p.extend(p2);
        n.extend(n2);
        let out = targets(&p, &n, h, DVec3::splat(-1.5), DVec3::splat(1.5));
        let gap: Vec<_> = out
            .iter()
            .filter(|(q, _)| q.x.abs() < g && q.y.abs() < 0.4 && q.z.abs() < 0.4)
            .collect();
        assert!(gap.len() > 100, "{}", gap.len());
        let worst = gap.iter().map(|(q, _)| q.x.abs()).fold(0.0, f64::max);
        assert!(worst <= 1e-9, "a target in the gap is {worst} off x = 0");
        assert!(gap.iter().all(|(_, s)| *s == h));
    }

    #[test]
    fn medial_inputs_are_checked() {
        let (p, n) = pierced_box(DVec3::splat(-1.0), DVec3::ONE, 0.25, DVec3::ZERO);
        let k = kernel();
        let opts = MedialOptions3::default();
        let (lo, hi) = (DVec3::splat(-2.0), DVec3::splat(2.0));
        let e = medial_targets(&p, &n[1..], 0.25, lo, hi, &opts, k.as_ref()).unwrap_err();
        assert!(e.to_string().contains("normals"), "{e}");
        let mut bad = n.clone();
        bad[5] = DVec3::ZERO;
        let e = medial_targets(&p, &bad, 0.25, lo, hi, &opts, k.as_ref()).unwrap_err();
        assert!(e.to_string().contains("pierce point 5"), "{e}");
        let e = medial_targets(&p, &n, 0.0, lo, hi, &opts, k.as_ref()).unwrap_err();
        assert!(e.to_string().contains("h = 0"), "{e}");
        let tiny = MedialOptions3 {
            max_targets: 1,
            size_scale: 0.0,
            ..opts
        };
        let e = medial_targets(&p, &n, 0.05, lo, hi, &tiny, k.as_ref()).unwrap_err();
        assert!(e.to_string().contains("--no-medial"), "{e}");
    }
}
