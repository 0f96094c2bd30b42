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
        // z-rays at spacing h through a plate of half-thickness t over [0, 1]².
        let (h, t) = (0.025, 0.05);
        let mut p = Vec::new();
        let mut n = Vec::new();
        for i in 0..40 {
            for j in 0..40 {
                let (x, y) = ((i as f64 + 0.5) * h, (j as f64 + 0.5) * h);
                p.push(DVec3::new(x, y, t));
                n.push(DVec3::Z);
                p.push(DVec3::new(x, y, -t));
                n.push(-DVec3::Z);
            }
        }
        let (lo, hi) = (DVec3::new(-0.5, -0.5, -0.5), DVec3::new(1.5, 1.5, 0.5));
        let out = targets(&p, &n, h, lo, hi);
        assert!(!out.is_empty());
        let worst = out.iter().map(|(q, _)| q.z.abs()).fold(0.0, f64::max);
        assert!(worst <= 0.1 * t, "a target is {worst} off the mid-plane");
        for (q, s) in &out {
            assert!(
                q.cmpge(lo).all() && q.cmple(hi).all(),
                "{q} outside the box"
            );
            assert!(*s >= h, "size {s} below h");
        }
        // The whole mid-plane under the plate is covered at size h (|p − a| ≈ t, and
        // 0.25·t < h): every point of it within h/2 of a target of size h.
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

    /// Pierce points of x/y/z-rays at spacing h through the cube [-1, 1]³.
    fn pierced_cube(h: f64) -> (Vec<DVec3>, Vec<DVec3>) {
        let (mut p, mut n) = (Vec::new(), Vec::new());
        let m = (2.0 / h).round() as usize;
        for axis in 0..3 {
            for i in 0..m {
                for j in 0..m {
                    let (u, v) = (-1.0 + (i as f64 + 0.5) * h, -1.0 + (j as f64 + 0.5) * h);
                    for w in [1.0, -1.0] {
                        let mut q = DVec3::ZERO;
                        let mut nn = DVec3::ZERO;
                        q[axis] = w;
                        q[(axis + 1) % 3] = u;
                        q[(axis + 2) % 3] = v;
                        nn[axis] = w;
                        p.push(q);
                        n.push(nn);
                    }
                }
            }
        }
        (p, n)
    }

    #[test]
    fn cube_targets_lie_on_its_diagonal_planes() {
        let h = 0.1;
        let (p, n) = pierced_cube(h);
        let out = targets(&p, &n, h, DVec3::splat(-2.0), DVec3::splat(2.0));
        assert!(out.len() > 100, "{}", out.len());
        let off = |q: DVec3| {
            let a = q.abs();
            (a.x - a.y)
                .abs()
                .min((a.y - a.z).abs())
                .min((a.x - a.z).abs())
        };
        let worst = out.iter().map(|(q, _)| off(*q)).fold(0.0, f64::max);
        assert!(
            worst <= 0.5 * h,
            "a target is {worst} off the diagonal planes"
        );
        // Inside and outside: the interior medial surface and the bisectors of the 12 edges.
        assert!(out.iter().any(|(q, _)| q.abs().max_element() < 0.9));
        assert!(out.iter().any(|(q, _)| q.abs().min_element() > 1.1));
    }

    #[test]
    fn medial_inputs_are_checked() {
        let (p, n) = pierced_cube(0.25);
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
