//! 3D per-component geometry: boundary shells of hex and tet meshes, x/y/z ray piercing,
//! signed distance to closed triangle surfaces and its inside test, against analytic
//! volumes, distances and an independent winding-number oracle.

mod common;

use std::collections::BTreeMap;
use std::path::Path;

use common::hex_grid::hex_grid;
use glam::DVec3;
use overmend::auxgrid::octree::Octree;
use overmend::auxgrid::piercing3::{pierce3, pierce3_with_rays, Lattice3, Ray3};
use overmend::distance::signed3::{signed_distance_3d, signed_distance_on_octree, InsideTest};
use overmend::distance::Inside;
use overmend::kernels::Backend;
use overmend::mesh::shells::{shells, Shell};
use overmend::mesh::{CellKind, Mesh, NO_MARKER};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// An n³ grid of unit-spaced hexes scaled to [0, 1]³, keeping the cells `keep(i, j, k)`.
fn hex_box(n: usize, keep: impl Fn(usize, usize, usize) -> bool) -> Mesh {
    let point = |i: usize, j: usize, k: usize| DVec3::new(i as f64, j as f64, k as f64) / n as f64;
    hex_grid([n; 3], point, keep)
}

fn in_range(i: usize, lo: usize, hi: usize) -> bool {
    (lo..hi).contains(&i)
}

/// Exact signed distance to the box [lo, hi] (negative inside).
fn box_sdf(p: DVec3, lo: DVec3, hi: DVec3) -> f64 {
    let c = 0.5 * (lo + hi);
    let q = (p - c).abs() - 0.5 * (hi - lo);
    q.max(DVec3::ZERO).length() + q.max_element().min(0.0)
}

fn shell_points(s: &Shell) -> Vec<u32> {
    let mut v: Vec<u32> = s.triangles().into_iter().flatten().collect();
    v.sort_unstable();
    v.dedup();
    v
}

#[test]
fn hex_box_with_two_cube_holes_has_one_outer_shell_and_two_walls() {
    let n = 8;
    let hole_a = |i, j, k| in_range(i, 1, 3) && in_range(j, 1, 3) && in_range(k, 1, 3);
    let hole_b = |i, j, k| in_range(i, 4, 7) && in_range(j, 4, 7) && in_range(k, 4, 7);
    let mut m = hex_box(n, |i, j, k| !hole_a(i, j, k) && !hole_b(i, j, k));
    // Mark the far field and the faces of hole b only: hole a's faces stay unmarked.
    let far = m.marker_index("farfield", 2);
    let wall = m.marker_index("wall_b", 2);
    let all = shells(&m).unwrap();
    let mut bnd = Vec::new();
    for s in &all {
        let mk = if s.outer {
            Some(far)
        } else if (s.volume + 27.0 / 512.0).abs() < 1e-12 {
            Some(wall)
        } else {
            None
        };
        if let Some(mk) = mk {
            for i in 0..s.faces.len() {
                // Boundary elements in another rotation and direction: matched by vertex set.
                let mut f = s.face(i).to_vec();
                f.reverse();
                bnd.push((f, mk));
            }
        }
    }
    for (f, mk) in bnd {
        let kind = if f.len() == 4 {
            CellKind::Quad
        } else {
            CellKind::Triangle
        };
        m.push_boundary(kind, &f, mk);
    }
    let s = shells(&m).unwrap();
    assert_eq!(s.len(), 3);
    assert!(s[0].outer && !s[1].outer && !s[2].outer);
    // Walls by decreasing volume: b (3³ cells) then a (2³).
    let h3 = 1.0 / 512.0;
    assert!((s[0].volume - 1.0).abs() < 1e-12, "{}", s[0].volume);
    assert!((s[1].volume + 27.0 * h3).abs() < 1e-13, "{}", s[1].volume);
    assert!((s[2].volume + 8.0 * h3).abs() < 1e-13, "{}", s[2].volume);
    // The shells close the mesh: their volumes sum to the cells'.
    let sum: f64 = s.iter().map(|s| s.volume).sum();
    assert!((sum - m.total_measure()).abs() < 1e-12);
    assert_eq!(s[0].faces.len(), 6 * 64);
    assert_eq!(s[1].faces.len(), 6 * 9);
    assert_eq!(s[2].faces.len(), 6 * 4);
    assert!((s[0].area(&m.points) - 6.0).abs() < 1e-12);
    assert!((s[1].area(&m.points) - 6.0 * 9.0 / 64.0).abs() < 1e-12);
    assert_eq!(s[0].triangles().len(), 2 * 6 * 64);
    assert_eq!(s[0].triangle_faces().len(), 2 * 6 * 64);
    assert_eq!(s[0].median_edge_length(&m.points), 0.125);
    assert_eq!(s[0].marker_names(&m), vec!["farfield".to_string()]);
    assert_eq!(s[1].marker_names(&m), vec!["wall_b".to_string()]);
    assert!(s[2].marker_names(&m).is_empty());
    assert!(s[2].markers.iter().all(|&k| k == NO_MARKER));
    // Every face is a face of its cell, and the outer faces point away from the box centre.
    for (f, c) in s[0].faces.iter().zip(&s[0].cells) {
        let nodes = m.cells.nodes(*c as usize);
        assert!(f.iter().all(|v| nodes.contains(v)));
        let p = |k: usize| m.points[f[k] as usize];
        let nrm = (p(1) - p(0)).cross(p(2) - p(0));
        assert!(nrm.dot(p(0) - DVec3::splat(0.5)) > 0.0);
    }
    // Hole a's shell: exactly the points of the cube [1/8, 3/8]³ surface.
    for &p in &shell_points(&s[2]) {
        let x = m.points[p as usize];
        assert!(box_sdf(x, DVec3::splat(0.125), DVec3::splat(0.375)).abs() < 1e-15);
    }
}

#[test]
fn gmsh_tet_box_with_cube_hole_carries_its_physical_surfaces() {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/shells/box_cube_hole.msh");
    let m = overmend::io::read_mesh(&path).unwrap();
    assert_eq!(m.dim, 3);
    assert!(overmend::mesh::validate(&m).is_valid());
    let s = shells(&m).unwrap();
    assert_eq!(s.len(), 2);
    assert!(s[0].outer && !s[1].outer);
    assert!((s[0].volume - 8.0).abs() < 1e-12, "{}", s[0].volume);
    assert!((s[1].volume + 1.0).abs() < 1e-12, "{}", s[1].volume);
    assert!((m.total_measure() - 7.0).abs() < 1e-12);
    assert_eq!(s[0].marker_names(&m), vec!["farfield".to_string()]);
    assert_eq!(s[1].marker_names(&m), vec!["wall".to_string()]);
    for sh in &s {
        assert!(sh.markers.iter().all(|&k| k != NO_MARKER));
        assert!(
            sh.faces.iter().all(|f| f[3] == u32::MAX),
            "tets have triangle faces"
        );
    }
    assert!((s[0].area(&m.points) - 24.0).abs() < 1e-12);
    assert!((s[1].area(&m.points) - 6.0).abs() < 1e-12);
    let h = s[1].median_edge_length(&m.points);
    assert!(h > 0.05 && h <= 0.4 * 1.5, "{h}");
    // The wall's inside test is the hole cube, the outer's the box.
    let wall = InsideTest::new(&m.points, &s[1].triangles()).unwrap();
    let outer = InsideTest::new(&m.points, &s[0].triangles()).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for _ in 0..2000 {
        let p = DVec3::new(rng.gen(), rng.gen(), rng.gen()) * 2.4 - DVec3::splat(0.2);
        assert_eq!(
            wall.contains(p),
            box_sdf(p, DVec3::splat(0.5), DVec3::splat(1.5)) < 0.0,
            "{p}"
        );
        assert_eq!(
            outer.contains(p),
            box_sdf(p, DVec3::ZERO, DVec3::splat(2.0)) < 0.0,
            "{p}"
        );
    }
}

#[test]
fn shells_touching_along_an_edge_are_refused_naming_the_edge() {
    // Two hexes of a 2×2×1 grid on a diagonal: they share the edge x = y = 0.5.
    let m = hex_box(2, |i, j, k| k == 0 && i == j);
    let e = shells(&m).unwrap_err();
    assert!(e.contains("non-manifold boundary edge"), "{e}");
    assert!(e.contains("point 4 (0.5, 0.5, 0)"), "{e}");
    assert!(e.contains("point 13 (0.5, 0.5, 0.5)"), "{e}");
}

#[test]
fn an_open_shell_is_refused_naming_the_edge() {
    // Hex B's face against hex A lists A's four points in another cyclic order: the two
    // faces cancel as a pair, their edges do not, and the boundary is open.
    let mut m = hex_box(1, |_, _, _| true);
    for p in [[2., 0., 0.], [2., 1., 0.], [2., 0., 1.], [2., 1., 1.]] {
        m.points.push(DVec3::from(p));
    }
    m.push_cell(CellKind::Hexahedron, &[1, 8, 9, 3, 7, 10, 11, 5], NO_MARKER);
    let e = shells(&m).unwrap_err();
    assert!(e.contains("open") && e.contains("shell"), "{e}");
    assert!(
        e.contains("point 1 (1, 0, 0)") && e.contains("point 5 (1, 0, 1)"),
        "{e}"
    );
}

#[test]
fn a_face_of_three_cells_and_a_folded_pair_are_refused() {
    let mut m = hex_box(1, |_, _, _| true);
    let n: Vec<u32> = m.cells.nodes(0).to_vec();
    m.push_cell(CellKind::Hexahedron, &n, NO_MARKER);
    let e = shells(&m).unwrap_err();
    assert!(e.contains("same direction"), "{e}");
    m.push_cell(CellKind::Hexahedron, &n, NO_MARKER);
    let e = shells(&m).unwrap_err();
    assert!(e.contains("shared by 3 cells"), "{e}");
}

/// The surface of [0, 1]³ from an n³ hex grid: quads split into triangles.
fn cube_surface(n: usize) -> (Vec<DVec3>, Vec<[u32; 3]>) {
    let m = hex_box(n, |_, _, _| true);
    let s = shells(&m).unwrap();
    (m.points, s[0].triangles())
}

#[test]
fn pierce3_hits_a_cube_exactly_twice_per_ray_through_edges_and_corners() {
    // h = 1/8 on a 4×4 grid of split quads per face: rays run through vertices, along
    // edges, diagonals and the cube's own edges and faces.
    let (p, t) = cube_surface(4);
    let lat = Lattice3 {
        origin: DVec3::ZERO,
        h: 0.125,
    };
    let hits = pierce3_with_rays(&p, &t, &lat).unwrap();
    let mut per_ray: BTreeMap<Ray3, Vec<_>> = BTreeMap::new();
    for (r, x) in &hits {
        per_ray.entry(*r).or_default().push(*x);
    }
    // The tie rule (q + (ε, ε²)) puts rays on the faces u = 0 / v = 0 inside, u = 1 / v = 1
    // outside: exactly the rays with 0 ≤ j, k < 8 have hits, two each.
    for axis in 0..3u8 {
        for j in 0..=8 {
            for k in 0..=8 {
                let r = Ray3 { axis, j, k };
                let got = per_ray.get(&r).map_or(0, |v| v.len());
                let want = if j < 8 && k < 8 { 2 } else { 0 };
                assert_eq!(got, want, "{r:?}");
                if want == 2 {
                    let v = &per_ray[&r];
                    let a = axis as usize;
                    assert_eq!((v[0].point[a], v[1].point[a]), (0.0, 1.0));
                    assert_eq!(v[0].normal[a], -1.0);
                    assert_eq!(v[1].normal[a], 1.0);
                }
            }
        }
    }
    assert_eq!(hits.len(), 3 * 64 * 2);
    assert_eq!(per_ray.len(), 3 * 64);
    // pierce3 anchors the lattice at the box minimum: the same hits.
    let plain = pierce3(&p, &t, 0.125).unwrap();
    assert_eq!(plain, hits.iter().map(|(_, x)| *x).collect::<Vec<_>>());
}

/// A UV sphere of radius 1: `nlat` bands, `nlon` sectors, outward triangles.
fn sphere(nlat: usize, nlon: usize) -> (Vec<DVec3>, Vec<[u32; 3]>) {
    use std::f64::consts::PI;
    let mut p = vec![DVec3::Z];
    for i in 1..nlat {
        let th = PI * i as f64 / nlat as f64;
        for j in 0..nlon {
            let ph = 2.0 * PI * j as f64 / nlon as f64;
            p.push(DVec3::new(
                th.sin() * ph.cos(),
                th.sin() * ph.sin(),
                th.cos(),
            ));
        }
    }
    p.push(-DVec3::Z);
    let s = (p.len() - 1) as u32;
    let v = |i: usize, j: usize| (1 + (i - 1) * nlon + j % nlon) as u32;
    let mut t = Vec::new();
    for j in 0..nlon {
        t.push([0, v(1, j), v(1, j + 1)]);
        t.push([s, v(nlat - 1, j + 1), v(nlat - 1, j)]);
    }
    for i in 1..nlat - 1 {
        for j in 0..nlon {
            t.push([v(i, j), v(i + 1, j), v(i + 1, j + 1)]);
            t.push([v(i, j), v(i + 1, j + 1), v(i, j + 1)]);
        }
    }
    (p, t)
}

/// Smallest distance from the origin to a triangle's plane: the polyhedron (convex) holds
/// the ball of this radius and lies in the unit ball.
fn inradius(p: &[DVec3], t: &[[u32; 3]]) -> f64 {
    t.iter()
        .map(|t| {
            let (a, b, c) = (p[t[0] as usize], p[t[1] as usize], p[t[2] as usize]);
            (b - a).cross(c - a).normalize().dot(a).abs()
        })
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn pierce3_on_a_sphere_enters_and_leaves_once_per_crossing_ray() {
    let (p, t) = sphere(24, 48);
    let r_in = inradius(&p, &t);
    let lat = Lattice3 {
        origin: DVec3::splat(-1.0),
        h: 1.0 / 16.0,
    };
    let hits = pierce3_with_rays(&p, &t, &lat).unwrap();
    let mut per_ray: BTreeMap<Ray3, Vec<_>> = BTreeMap::new();
    for (r, x) in &hits {
        per_ray.entry(*r).or_default().push(*x);
    }
    let mut crossing = 0;
    for axis in 0..3u8 {
        let (u, v) = ((axis as usize + 1) % 3, (axis as usize + 2) % 3);
        for j in 0..=32i64 {
            for k in 0..=32i64 {
                let r = Ray3 { axis, j, k };
                let (qu, qv) = (-1.0 + j as f64 / 16.0, -1.0 + k as f64 / 16.0);
                let rho = (qu * qu + qv * qv).sqrt();
                let got = per_ray.get(&r).map_or(&[][..], |v| &v[..]);
                if rho < r_in - 1e-12 {
                    assert_eq!(got.len(), 2, "{r:?}");
                } else if rho > 1.0 {
                    assert!(got.is_empty(), "{r:?}");
                } else {
                    assert!(got.len() == 2 || got.is_empty(), "{r:?}");
                }
                if got.len() == 2 {
                    crossing += 1;
                    let a = axis as usize;
                    assert!(got[0].point[a] <= got[1].point[a]);
                    assert!(got[0].normal[a] < 0.0 && got[1].normal[a] > 0.0, "{r:?}");
                    for x in got {
                        assert_eq!((x.point[u], x.point[v]), (qu, qv));
                        let n = x.point.length();
                        assert!(n >= r_in - 1e-12 && n <= 1.0 + 1e-12, "{n}");
                        assert!(x.normal.dot(x.point) > 0.0);
                        assert!((x.normal.length() - 1.0).abs() < 1e-12);
                    }
                }
            }
        }
    }
    // About π/h² rays per direction cross the unit disc.
    let expect = 3.0 * std::f64::consts::PI * 256.0;
    assert!(
        (crossing as f64 - expect).abs() < 0.05 * expect,
        "{crossing} vs {expect}"
    );
    assert_eq!(hits.len(), 2 * crossing);
}

/// Winding number by brute force over every triangle (solid angles, l'Huilier's theorem
/// on the spherical triangle): the oracle, independent of the ray casts.
fn winding(p: &[DVec3], t: &[[u32; 3]], q: DVec3) -> f64 {
    let mut w = 0.0;
    for t in t {
        let (a, b, c) = (
            (p[t[0] as usize] - q).normalize(),
            (p[t[1] as usize] - q).normalize(),
            (p[t[2] as usize] - q).normalize(),
        );
        let (ta, tb, tc) = (
            b.dot(c).clamp(-1.0, 1.0).acos(),
            c.dot(a).clamp(-1.0, 1.0).acos(),
            a.dot(b).clamp(-1.0, 1.0).acos(),
        );
        let s = 0.5 * (ta + tb + tc);
        let x = (0.5 * s).tan()
            * (0.5 * (s - ta)).tan()
            * (0.5 * (s - tb)).tan()
            * (0.5 * (s - tc)).tan();
        let e = 4.0 * x.max(0.0).sqrt().atan();
        w += e * a.dot(b.cross(c)).signum();
    }
    w / (4.0 * std::f64::consts::PI)
}

#[test]
fn inside_test_matches_the_analytic_cube_and_a_winding_oracle_on_a_sphere() {
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let (p, t) = cube_surface(3);
    let cube = InsideTest::new(&p, &t).unwrap();
    let inside_cube = |q: DVec3| q.min_element() > 0.0 && q.max_element() < 1.0;
    let mut qs = Vec::new();
    for _ in 0..6000 {
        qs.push(DVec3::new(rng.gen(), rng.gen(), rng.gen()) * 1.4 - DVec3::splat(0.2));
    }
    // Near faces, edges and corners, on both sides, and on the grid's own planes.
    for _ in 0..4000 {
        let mut q = DVec3::new(rng.gen(), rng.gen(), rng.gen());
        let snapped = rng.gen_range(1..=3);
        for a in 0..snapped {
            let d = [1e-12, 1e-9, 1e-6][rng.gen_range(0..3)];
            let side = if rng.gen() { d } else { -d };
            q[a] = if rng.gen() { side } else { 1.0 + side };
        }
        if rng.gen_bool(0.2) {
            q[2] = 1.0 / 3.0;
        }
        qs.push(q);
    }
    let got = cube.contains_many(&qs);
    for (q, g) in qs.iter().zip(&got) {
        assert_eq!(*g, inside_cube(*q), "{q}");
    }

    let (p, t) = sphere(16, 32);
    let ball = InsideTest::new(&p, &t).unwrap();
    let mut qs = Vec::new();
    for _ in 0..7000 {
        qs.push(DVec3::new(rng.gen(), rng.gen(), rng.gen()) * 2.4 - DVec3::splat(1.2));
    }
    // Near the polyhedron's faces, edges and vertices: a surface point (a vertex, an edge
    // midpoint or a face's centroid) pushed in or out by a small relative amount.
    for _ in 0..3000 {
        let tri = t[rng.gen_range(0..t.len())];
        let v = tri.map(|i| p[i as usize]);
        let s = match rng.gen_range(0..3) {
            0 => v[0],
            1 => 0.5 * (v[0] + v[1]),
            _ => (v[0] + v[1] + v[2]) / 3.0,
        };
        let f = 1.0 + [1e-7, -1e-7, 1e-5, -1e-5][rng.gen_range(0..4)];
        qs.push(s * f);
    }
    let got = ball.contains_many(&qs);
    let mut inside = 0;
    for (q, g) in qs.iter().zip(&got) {
        let w = winding(&p, &t, *q);
        assert!((w - w.round()).abs() < 1e-3, "oracle unsure at {q}: {w}");
        assert_eq!(*g, w.round() != 0.0, "{q}: winding {w}");
        inside += *g as usize;
    }
    assert!(inside > 2000 && inside < 8000, "{inside}");
}

fn backends() -> Vec<Backend> {
    let mut b = vec![Backend::Native];
    if cfg!(feature = "cgal") {
        b.push(Backend::Cgal);
    }
    b
}

#[test]
fn signed_distance_to_a_cube_hole_and_its_box_is_exact_at_faces_edges_and_corners() {
    let n = 4;
    let hole = |i, j, k| in_range(i, 1, 3) && in_range(j, 1, 3) && in_range(k, 1, 3);
    let m = hex_box(n, |i, j, k| !hole(i, j, k));
    let s = shells(&m).unwrap();
    let (hlo, hhi) = (DVec3::splat(0.25), DVec3::splat(0.75));
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut qs: Vec<DVec3> = (0..3000)
        .map(|_| DVec3::new(rng.gen(), rng.gen(), rng.gen()) * 1.6 - DVec3::splat(0.3))
        .collect();
    // Points near the hole's corners and edges, inside and outside.
    for _ in 0..2000 {
        let mut q = hlo + (hhi - hlo) * DVec3::new(rng.gen(), rng.gen(), rng.gen());
        for a in 0..rng.gen_range(1..=3) {
            let d = [1e-10, 1e-7, 1e-3][rng.gen_range(0..3)];
            let base = if rng.gen() { hlo[a] } else { hhi[a] };
            q[a] = base + if rng.gen() { d } else { -d };
        }
        qs.push(q);
    }
    let mut answers = Vec::new();
    for b in backends() {
        let cp = b.closest_primitive().unwrap();
        let wall =
            signed_distance_3d(&m.points, &s[1].triangles(), &qs, Inside::Negative, &*cp).unwrap();
        let outer =
            signed_distance_3d(&m.points, &s[0].triangles(), &qs, Inside::Positive, &*cp).unwrap();
        for (i, q) in qs.iter().enumerate() {
            let dw = box_sdf(*q, hlo, hhi);
            assert!(
                (wall[i] - dw).abs() < 1e-12,
                "{b:?} {q}: {} vs {dw}",
                wall[i]
            );
            assert_eq!(wall[i] < 0.0, dw < 0.0, "{b:?} {q}");
            let dout = -box_sdf(*q, DVec3::ZERO, DVec3::ONE);
            assert!(
                (outer[i] - dout).abs() < 1e-12,
                "{b:?} {q}: {} vs {dout}",
                outer[i]
            );
        }
        answers.push((wall, outer));
    }
    for w in answers.windows(2) {
        for (a, b) in w[0].0.iter().zip(&w[1].0).chain(w[0].1.iter().zip(&w[1].1)) {
            assert!(
                (a - b).abs() < 1e-14 && a.signum() == b.signum(),
                "{a} vs {b}"
            );
        }
    }
    // No walls: +∞ everywhere.
    let cp = Backend::Native.closest_primitive().unwrap();
    let none = signed_distance_3d(&m.points, &[], &qs[..3], Inside::Negative, &*cp).unwrap();
    assert!(none.iter().all(|d| *d == f64::INFINITY));
}

/// The octree version spreads signs from nodes far from the surface instead of casting a
/// ray at every node: bit for bit the per-point result, on a graded octree around a sphere
/// (refined on the surface, coarse far away and in the middle) and a cube with a cube hole
/// (flat faces, edges and corners through leaf corners).
#[test]
fn octree_signed_distance_equals_the_per_point_one() {
    let (p, t) = sphere(24, 48);
    let targets: Vec<(DVec3, f64)> = p.iter().map(|&q| (q, 0.05)).collect();
    let sphere_tree =
        Octree::build(DVec3::splat(-1.6), DVec3::splat(1.6), &targets, 1 << 20).unwrap();
    let hole = |i, j, k| in_range(i, 1, 3) && in_range(j, 1, 3) && in_range(k, 1, 3);
    let m = hex_box(4, |i, j, k| !hole(i, j, k));
    let s = shells(&m).unwrap();
    let box_targets: Vec<(DVec3, f64)> = m.points.iter().map(|&q| (q, 0.03)).collect();
    let box_tree = Octree::build(DVec3::ZERO, DVec3::ONE, &box_targets, 1 << 20).unwrap();
    let cases = [
        (&p, t.clone(), &sphere_tree, Inside::Negative),
        (&m.points, s[1].triangles(), &box_tree, Inside::Negative),
        (&m.points, s[0].triangles(), &box_tree, Inside::Positive),
    ];
    for b in backends() {
        let cp = b.closest_primitive().unwrap();
        for (pts, tris, tree, inside) in &cases {
            let want = signed_distance_3d(pts, tris, tree.nodes(), *inside, &*cp).unwrap();
            let got = signed_distance_on_octree(pts, tris, tree, *inside, &*cp).unwrap();
            assert!(tree.node_count() > 1000 && want.iter().any(|&d| d < 0.0));
            for (n, (a, w)) in got.iter().zip(&want).enumerate() {
                assert_eq!(a.to_bits(), w.to_bits(), "{b:?} node {n}: {a} vs {w}");
            }
        }
    }
}

#[test]
fn signed_distance_to_a_sphere_mesh_is_within_the_chord_error() {
    let (p, t) = sphere(24, 48);
    let err = 1.0 - inradius(&p, &t);
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let qs: Vec<DVec3> = (0..4000)
        .map(|_| DVec3::new(rng.gen(), rng.gen(), rng.gen()) * 3.0 - DVec3::splat(1.5))
        .collect();
    let mut answers = Vec::new();
    for b in backends() {
        let cp = b.closest_primitive().unwrap();
        let d = signed_distance_3d(&p, &t, &qs, Inside::Negative, &*cp).unwrap();
        for (q, d) in qs.iter().zip(&d) {
            let exact = q.length() - 1.0;
            assert!(
                (d - exact).abs() <= err + 1e-12,
                "{b:?} {q}: {d} vs {exact}"
            );
            if exact.abs() > err {
                assert_eq!(*d < 0.0, exact < 0.0, "{b:?} {q}");
            }
        }
        answers.push(d);
    }
    for w in answers.windows(2) {
        for (a, b) in w[0].iter().zip(&w[1]) {
            assert!(
                (a - b).abs() < 1e-14 && a.signum() == b.signum(),
                "{a} vs {b}"
            );
        }
    }
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let run = || {
        let hole = |i, j, k| in_range(i, 2, 5) && in_range(j, 1, 6) && in_range(k, 3, 4);
        let m = hex_box(12, |i, j, k| !hole(i, j, k));
        let s = shells(&m).unwrap();
        let hits = pierce3(&m.points, &s[1].triangles(), 1.0 / 24.0).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let qs: Vec<DVec3> = (0..10_000)
            .map(|_| DVec3::new(rng.gen(), rng.gen(), rng.gen()))
            .collect();
        let cp = Backend::Native.closest_primitive().unwrap();
        let d =
            signed_distance_3d(&m.points, &s[1].triangles(), &qs, Inside::Negative, &*cp).unwrap();
        (s, hits, d)
    };
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(run);
    let four = rayon::ThreadPoolBuilder::new()
        .num_threads(4)
        .build()
        .unwrap()
        .install(run);
    assert_eq!(one.0, four.0);
    assert_eq!(one.1, four.1);
    assert_eq!(
        one.2.iter().map(|d| d.to_bits()).collect::<Vec<_>>(),
        four.2.iter().map(|d| d.to_bits()).collect::<Vec<_>>()
    );
    assert!(!one.1.is_empty() && one.2.iter().any(|d| *d < 0.0));
}

/// CPU seconds of the whole process (the machine may be shared: wall time says little).
fn cpu_seconds() -> f64 {
    let mut t = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec through a valid pointer.
    unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut t) };
    t.tv_sec as f64 + 1e-9 * t.tv_nsec as f64
}

/// Timing of shells on 10⁶ hexes, pierce3 and the inside test (run with `--ignored
/// --nocapture`, in release for the figures that matter). Prints wall and CPU time.
#[test]
#[ignore]
fn shells_of_a_million_hexes_timing() {
    let n = 100;
    let hole = |i, j, k| in_range(i, 40, 60) && in_range(j, 40, 60) && in_range(k, 40, 60);
    let m = hex_box(n, |i, j, k| !hole(i, j, k));
    let (t0, c0) = (std::time::Instant::now(), cpu_seconds());
    let s = shells(&m).unwrap();
    println!(
        "shells of {} hexes: {:?} wall, {:.3} s CPU",
        m.cells.len(),
        t0.elapsed(),
        cpu_seconds() - c0
    );
    assert_eq!(s.len(), 2);
    assert!((s[0].volume - 1.0).abs() < 1e-10);
    assert!((s[1].volume + 0.008).abs() < 1e-12);
    let (p, t) = (m.points.clone(), s[0].triangles());
    let (t0, c0) = (std::time::Instant::now(), cpu_seconds());
    let hits = pierce3(&p, &t, 0.005).unwrap();
    println!(
        "pierce3 of {} triangles, h = 0.005: {} hits in {:?} wall, {:.3} s CPU",
        t.len(),
        hits.len(),
        t0.elapsed(),
        cpu_seconds() - c0
    );
    assert_eq!(hits.len(), 3 * 2 * 200 * 200);
    let (t0, c0) = (std::time::Instant::now(), cpu_seconds());
    let test = InsideTest::new(&p, &t).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let qs: Vec<DVec3> = (0..1_000_000)
        .map(|_| DVec3::new(rng.gen(), rng.gen(), rng.gen()))
        .collect();
    let inside = test.contains_many(&qs);
    println!(
        "inside test of 1e6 points ({} triangles): {:?} wall, {:.3} s CPU",
        t.len(),
        t0.elapsed(),
        cpu_seconds() - c0
    );
    assert!(inside.iter().all(|&x| x));
}
