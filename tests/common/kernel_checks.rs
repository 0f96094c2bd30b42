// The kernel checks shared by tests/kernels_cgal.rs and tests/kernels_native.rs: the including
// file imports the backend under test as `K` (a unit struct implementing the kernel traits)
// and adds the checks that only concern that backend.

use std::collections::{HashMap, HashSet};
use std::f64::consts::PI;

use glam::{DVec2, DVec3};
use overmend::kernels::{
    Cdt2Input, Cdt2Output, Closest, ClosestPrimitiveBuilder, ConstrainedTriangulator2,
    CrossingPolicy, Delaunay2, Refinement, VoronoiEdge,
};
use overmend::KernelError;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

// ---------------------------------------------------------------------------------------------
// Geometry helpers

fn cross(a: DVec2, b: DVec2) -> f64 {
    a.x * b.y - a.y * b.x
}

fn tri_area(p: &[DVec2], t: [u32; 3]) -> f64 {
    let [a, b, c] = t.map(|i| p[i as usize]);
    0.5 * cross(b - a, c - a)
}

fn polygon_area(p: &[DVec2]) -> f64 {
    let n = p.len();
    (0..n).map(|i| cross(p[i], p[(i + 1) % n])).sum::<f64>() * 0.5
}

fn point_in_polygon(q: DVec2, poly: &[DVec2]) -> bool {
    let mut inside = false;
    let n = poly.len();
    for i in 0..n {
        let (a, b) = (poly[i], poly[(i + 1) % n]);
        if (a.y > q.y) != (b.y > q.y) && q.x < a.x + (q.y - a.y) / (b.y - a.y) * (b.x - a.x) {
            inside = !inside;
        }
    }
    inside
}

/// NACA 4-digit symmetric section, closed trailing edge (-0.1036 x^4 term), cosine spacing,
/// `n` panels per side; TE at (1, 0) once, counter-clockwise from the TE over the upper side.
fn naca00xx(thickness: f64, n: usize) -> Vec<DVec2> {
    let yt = |x: f64| {
        5.0 * thickness
            * (0.2969 * x.sqrt() - 0.1260 * x - 0.3516 * x * x + 0.2843 * x.powi(3)
                - 0.1036 * x.powi(4))
    };
    let xs: Vec<f64> = (0..=n)
        .map(|i| 0.5 * (1.0 - (PI * i as f64 / n as f64).cos()))
        .collect();
    let mut pts = vec![DVec2::new(1.0, 0.0)];
    pts.extend((1..n).rev().map(|i| DVec2::new(xs[i], yt(xs[i]))));
    pts.push(DVec2::ZERO);
    pts.extend((1..n).map(|i| DVec2::new(xs[i], -yt(xs[i]))));
    pts
}

fn circle(center: DVec2, r: f64, n: usize) -> Vec<DVec2> {
    (0..n)
        .map(|i| {
            let a = 2.0 * PI * i as f64 / n as f64;
            center + r * DVec2::new(a.cos(), a.sin())
        })
        .collect()
}

/// Appends `loop_` to `points` and its closing segments to `segments`.
fn add_loop(points: &mut Vec<DVec2>, segments: &mut Vec<[u32; 2]>, loop_: &[DVec2]) {
    let base = points.len() as u32;
    let n = loop_.len() as u32;
    points.extend_from_slice(loop_);
    segments.extend((0..n).map(|i| [base + i, base + (i + 1) % n]));
}

fn read_loop(name: &str) -> Vec<DVec2> {
    let path = format!(
        "{}/tests/fixtures/30p30n/{name}",
        env!("CARGO_MANIFEST_DIR")
    );
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    text.lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let v: Vec<f64> = l.split_whitespace().map(|t| t.parse().unwrap()).collect();
            assert_eq!(v.len(), 2, "{path}: {l}");
            DVec2::new(v[0], v[1])
        })
        .collect()
}

fn edge_key(a: u32, b: u32) -> (u32, u32) {
    (a.min(b), a.max(b))
}

/// How many triangles use each undirected edge.
fn edge_use(tris: &[[u32; 3]]) -> HashMap<(u32, u32), usize> {
    let mut m = HashMap::new();
    for t in tris {
        for k in 0..3 {
            *m.entry(edge_key(t[k], t[(k + 1) % 3])).or_insert(0) += 1;
        }
    }
    m
}

fn cdt(input: &Cdt2Input<'_>) -> Cdt2Output {
    K.triangulate(input).expect("triangulation succeeds")
}

fn input<'a>(points: &'a [DVec2], segments: &'a [[u32; 2]]) -> Cdt2Input<'a> {
    Cdt2Input {
        points,
        segments,
        crossing: CrossingPolicy::Reject,
        inside_only: true,
        refinement: None,
    }
}

fn rel_eq(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * a.abs().max(b.abs())
}

/// Checks shared by every CDT result: CCW positive triangles, a conforming edge structure
/// (each edge used once or twice), and input points kept first and unchanged.
fn check_mesh(inp: &Cdt2Input<'_>, out: &Cdt2Output) -> HashMap<(u32, u32), usize> {
    assert_eq!(&out.points[..inp.points.len()], inp.points);
    for &t in &out.triangles {
        assert!(t.iter().all(|&i| (i as usize) < out.points.len()));
        assert!(tri_area(&out.points, t) > 0.0, "triangle {t:?} not CCW");
    }
    let uses = edge_use(&out.triangles);
    assert!(
        uses.values().all(|&u| u == 1 || u == 2),
        "non-manifold edge"
    );
    uses
}

fn total_area(out: &Cdt2Output) -> f64 {
    out.triangles
        .iter()
        .map(|&t| tri_area(&out.points, t))
        .sum()
}

// ---------------------------------------------------------------------------------------------
// Constrained Delaunay

#[test]
fn cdt_naca0012_in_circle_area_and_constraints() {
    let airfoil = naca00xx(0.12, 100);
    let far = circle(DVec2::new(0.5, 0.0), 10.0, 128);
    let (mut pts, mut segs) = (Vec::new(), Vec::new());
    add_loop(&mut pts, &mut segs, &far);
    add_loop(&mut pts, &mut segs, &airfoil);
    let inp = input(&pts, &segs);
    let out = cdt(&inp);
    let uses = check_mesh(&inp, &out);

    assert_eq!(
        out.points.len(),
        pts.len(),
        "no Steiner points without refinement"
    );
    let expected = polygon_area(&far) - polygon_area(&airfoil);
    assert!(polygon_area(&airfoil) > 0.08 && polygon_area(&airfoil) < 0.083);
    assert!(
        rel_eq(total_area(&out), expected, 1e-12),
        "{} vs {expected}",
        total_area(&out)
    );
    // Every constraint is an edge, and the boundary of the kept region is exactly them.
    let constraint_set: HashSet<_> = segs.iter().map(|s| edge_key(s[0], s[1])).collect();
    for s in &constraint_set {
        assert!(uses.contains_key(s), "constraint {s:?} missing");
    }
    let boundary: HashSet<_> = uses
        .iter()
        .filter(|(_, &u)| u == 1)
        .map(|(e, _)| *e)
        .collect();
    assert_eq!(boundary, constraint_set);
    // Euler for a disc with one hole: V - E + F = 0.
    let (v, e, f) = (
        pts.len() as i64,
        uses.len() as i64,
        out.triangles.len() as i64,
    );
    assert_eq!(v - e + f, 0);

    // Without inside_only the whole convex hull (the circle polygon) is covered.
    let all = cdt(&Cdt2Input {
        inside_only: false,
        ..inp
    });
    check_mesh(&inp, &all);
    assert!(rel_eq(total_area(&all), polygon_area(&far), 1e-12));
}

#[test]
fn cdt_30p30n_three_elements() {
    let elements = ["30p30n_slat.dat", "30p30n_main.dat", "30p30n_flap.dat"].map(read_loop);
    assert_eq!(elements.each_ref().map(|e| e.len()), [266, 254, 90]);
    let far = circle(DVec2::new(0.5, 0.0), 20.0, 256);
    let (mut pts, mut segs) = (Vec::new(), Vec::new());
    add_loop(&mut pts, &mut segs, &far);
    for e in &elements {
        add_loop(&mut pts, &mut segs, e);
    }
    let inp = input(&pts, &segs);
    let out = cdt(&inp);
    let uses = check_mesh(&inp, &out);
    let solid: f64 = elements.iter().map(|e| polygon_area(e).abs()).sum();
    let expected = polygon_area(&far) - solid;
    assert!(rel_eq(total_area(&out), expected, 1e-12));
    for s in &segs {
        assert_eq!(uses.get(&edge_key(s[0], s[1])), Some(&1), "wall edge {s:?}");
    }
    // No kept triangle inside an element.
    for &t in &out.triangles {
        let c = t.iter().map(|&i| out.points[i as usize]).sum::<DVec2>() / 3.0;
        assert!(elements.iter().all(|e| !point_in_polygon(c, e)));
    }
    let (v, e, f) = (
        pts.len() as i64,
        uses.len() as i64,
        out.triangles.len() as i64,
    );
    assert_eq!(v - e + f, 1 - 3, "disc with three holes");

    // Refined to 20°: the slat cusp and the flap cove are handled, the elements stay empty.
    let refined = cdt(&Cdt2Input {
        refinement: Some(Refinement {
            min_angle_deg: 20.0,
            max_edge: 2.0,
        }),
        ..inp
    });
    check_mesh(&inp, &refined);
    assert!(refined.points.len() > 2 * pts.len());
    assert!(rel_eq(total_area(&refined), expected, 1e-12));
    for &t in &refined.triangles {
        let p = t.map(|i| refined.points[i as usize]);
        let c = (p[0] + p[1] + p[2]) / 3.0;
        assert!(elements.iter().all(|e| !point_in_polygon(c, e)));
        assert!(min_angle_deg(p) >= 20.0 - 1e-6);
        assert!((0..3).all(|k| p[k].distance_squared(p[(k + 1) % 3]) <= 4.0));
    }
}

fn min_angle_deg(p: [DVec2; 3]) -> f64 {
    (0..3)
        .map(|k| {
            let (u, v) = (p[(k + 1) % 3] - p[k], p[(k + 2) % 3] - p[k]);
            u.angle_to(v).abs().to_degrees()
        })
        .fold(180.0, f64::min)
}

/// Two overlapping squares, the overset situation: A = [0,2]², B = [1,3]².
fn two_squares() -> (Vec<DVec2>, Vec<[u32; 2]>) {
    let sq = |o: f64| {
        [(0.0, 0.0), (2.0, 0.0), (2.0, 2.0), (0.0, 2.0)].map(|(x, y)| DVec2::new(x + o, y + o))
    };
    let (mut pts, mut segs) = (Vec::new(), Vec::new());
    add_loop(&mut pts, &mut segs, &sq(0.0));
    add_loop(&mut pts, &mut segs, &sq(1.0));
    (pts, segs)
}

#[test]
fn cdt_crossing_reject_names_the_pair() {
    let (pts, segs) = two_squares();
    // B's first edge (1,1)-(3,1) is the first to cross an earlier one: A's edge (2,0)-(2,2).
    assert_eq!(
        K.triangulate(&input(&pts, &segs)),
        Err(KernelError::CrossingConstraints { a: 1, b: 4 })
    );

    // T-junctions and collinear overlaps need no new point: accepted.
    let pts2 = [
        (0.0, 0.0),
        (2.0, 0.0),
        (1.0, 0.0),
        (1.0, 1.0),
        (0.5, 0.0),
        (3.0, 0.0),
    ]
    .map(|(x, y)| DVec2::new(x, y));
    let segs2 = [[0, 1], [2, 3], [4, 5]];
    let out = K
        .triangulate(&Cdt2Input {
            inside_only: false,
            ..input(&pts2, &segs2)
        })
        .unwrap();
    assert_eq!(out.points.len(), pts2.len());
}

#[test]
fn cdt_crossing_reject_matches_brute_force_on_random_segments() {
    // Integer coordinates below 2^12 keep every orientation test below exact in f64.
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let orient = |p: DVec2, q: DVec2, r: DVec2| cross(q - p, r - p);
    let on_segment =
        |p: DVec2, a: DVec2, b: DVec2| orient(a, b, p) == 0.0 && (p - a).dot(p - b) <= 0.0;
    let (mut with, mut without) = (0, 0);
    for trial in 0..30 {
        let n = 40;
        let reach = 4 + 6 * trial;
        let pts: Vec<DVec2> = (0..n)
            .flat_map(|_| {
                let a = DVec2::new(rng.gen_range(0..1024) as f64, rng.gen_range(0..1024) as f64);
                let d = DVec2::new(
                    rng.gen_range(-reach..=reach) as f64,
                    rng.gen_range(-reach..=reach) as f64,
                );
                [a, a + d]
            })
            .collect();
        let segs: Vec<[u32; 2]> = (0..n as u32).map(|k| [2 * k, 2 * k + 1]).collect();
        let seg = |k: usize| (pts[segs[k][0] as usize], pts[segs[k][1] as usize]);
        // Interiors cross at a single point that is not an input point (a crossing through an
        // input point needs no new vertex and is accepted).
        let crosses = |i: usize, j: usize| {
            let ((a, b), (c, d)) = (seg(i), seg(j));
            let (o1, o2, o3, o4) = (
                orient(a, b, c),
                orient(a, b, d),
                orient(c, d, a),
                orient(c, d, b),
            );
            o1 * o2 < 0.0
                && o3 * o4 < 0.0
                && !pts
                    .iter()
                    .any(|&p| on_segment(p, a, b) && on_segment(p, c, d))
        };
        // The first segment (in input order) that crosses an earlier one, and the earliest
        // segment it crosses.
        let expected = (0..n).find_map(|k| (0..k).find(|&j| crosses(j, k)).map(|j| (j, k)));
        let got = K.triangulate(&Cdt2Input {
            inside_only: false,
            ..input(&pts, &segs)
        });
        match expected {
            Some((a, b)) => {
                with += 1;
                assert_eq!(
                    got,
                    Err(KernelError::CrossingConstraints { a, b }),
                    "trial {trial}"
                );
            }
            None => {
                without += 1;
                assert!(got.is_ok(), "trial {trial}: {got:?}");
            }
        }
    }
    assert!(
        with >= 5 && without >= 5,
        "{with} trials with crossings, {without} without"
    );
}

#[test]
fn cdt_crossing_split_inserts_the_intersections() {
    let (pts, segs) = two_squares();
    let inp = Cdt2Input {
        crossing: CrossingPolicy::Split,
        ..input(&pts, &segs)
    };
    let out = cdt(&inp);
    check_mesh(&inp, &out);
    // Odd nesting: A xor B (the overlap has level 2).
    assert!(rel_eq(total_area(&out), 4.0 + 4.0 - 2.0, 1e-12));
    let mut steiner: Vec<DVec2> = out.points[pts.len()..].to_vec();
    steiner.sort_by(|p, q| p.x.total_cmp(&q.x));
    assert_eq!(steiner.len(), 2);
    assert!(steiner[0].distance(DVec2::new(1.0, 2.0)) < 1e-15);
    assert!(steiner[1].distance(DVec2::new(2.0, 1.0)) < 1e-15);
    for &t in &out.triangles {
        let c = t.iter().map(|&i| out.points[i as usize]).sum::<DVec2>() / 3.0;
        let in_a = c.cmpgt(DVec2::ZERO).all() && c.cmplt(DVec2::splat(2.0)).all();
        let in_b = c.cmpgt(DVec2::ONE).all() && c.cmplt(DVec2::splat(3.0)).all();
        assert!(in_a != in_b, "triangle centroid {c} not in A xor B");
    }

    let hull = cdt(&Cdt2Input {
        inside_only: false,
        ..inp
    });
    check_mesh(&inp, &hull);
    assert!(rel_eq(total_area(&hull), 9.0 - 1.0, 1e-12));
}

#[test]
fn cdt_refinement_naca0012_angle_size_and_holes() {
    let airfoil = naca00xx(0.12, 40);
    let far = circle(DVec2::new(0.5, 0.0), 4.0, 48);
    let (mut pts, mut segs) = (Vec::new(), Vec::new());
    add_loop(&mut pts, &mut segs, &far);
    add_loop(&mut pts, &mut segs, &airfoil);
    let (min_angle, max_edge) = (20.0_f64, 0.5);
    let inp = Cdt2Input {
        refinement: Some(Refinement {
            min_angle_deg: min_angle,
            max_edge,
        }),
        ..input(&pts, &segs)
    };
    let out = cdt(&inp);
    let uses = check_mesh(&inp, &out);
    assert!(
        out.points.len() > pts.len() + 100,
        "refinement added points"
    );

    // The bounds as both backends evaluate them: squared edge <= max_edge², and the smallest
    // sin² >= B, so the angle is >= the bound up to rounding.
    let mut worst = 180.0_f64;
    for &t in &out.triangles {
        let p = t.map(|i| out.points[i as usize]);
        for k in 0..3 {
            let d = p[(k + 1) % 3] - p[k];
            assert!(
                d.x * d.x + d.y * d.y <= max_edge * max_edge,
                "edge too long in {t:?}"
            );
        }
        worst = worst.min(min_angle_deg(p));
    }
    assert!(worst >= min_angle - 1e-6, "smallest angle {worst}°");

    // The region is unchanged: same area, boundary edges all on the constraints with the
    // same total length, nothing inside the airfoil or outside the circle.
    let expected = polygon_area(&far) - polygon_area(&airfoil);
    assert!(rel_eq(total_area(&out), expected, 1e-12));
    let on_segment = |q: DVec2| {
        segs.iter().any(|s| {
            let (a, b) = (pts[s[0] as usize], pts[s[1] as usize]);
            let t = (q - a).dot(b - a) / (b - a).length_squared();
            (-1e-12..=1.0 + 1e-12).contains(&t) && (a + t * (b - a)).distance(q) < 1e-12
        })
    };
    let mut boundary_length = 0.0;
    for (&(a, b), &u) in &uses {
        if u == 1 {
            let (p, q) = (out.points[a as usize], out.points[b as usize]);
            assert!(on_segment(p) && on_segment(q) && on_segment(0.5 * (p + q)));
            boundary_length += p.distance(q);
        }
    }
    let perimeter: f64 = segs
        .iter()
        .map(|s| pts[s[0] as usize].distance(pts[s[1] as usize]))
        .sum();
    assert!(rel_eq(boundary_length, perimeter, 1e-12));
    for q in &out.points[pts.len()..] {
        assert!(
            !point_in_polygon(*q, &airfoil) || on_segment(*q),
            "Steiner point in hole"
        );
        assert!(
            point_in_polygon(*q, &far) || on_segment(*q),
            "Steiner point outside"
        );
    }
    for &t in &out.triangles {
        let c = t.iter().map(|&i| out.points[i as usize]).sum::<DVec2>() / 3.0;
        assert!(!point_in_polygon(c, &airfoil) && point_in_polygon(c, &far));
    }
}

#[test]
fn cdt_refinement_of_the_convex_hull() {
    // Without inside_only the whole hull is refined, including the part outside the loops.
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut pts: Vec<DVec2> = [(0.0, 0.0), (3.0, 0.0), (3.0, 2.0), (0.0, 2.0)]
        .map(|(x, y)| DVec2::new(x, y))
        .to_vec();
    pts.extend((0..30).map(|_| DVec2::new(rng.gen_range(0.1..2.9), rng.gen_range(0.1..1.9))));
    let segs = [[4, 5], [6, 7]];
    let inp = Cdt2Input {
        inside_only: false,
        crossing: CrossingPolicy::Split,
        refinement: Some(Refinement {
            min_angle_deg: 15.0,
            max_edge: 0.3,
        }),
        ..input(&pts, &segs)
    };
    let out = cdt(&inp);
    check_mesh(&inp, &out);
    assert!(rel_eq(total_area(&out), 6.0, 1e-12));
    for &t in &out.triangles {
        let p = t.map(|i| out.points[i as usize]);
        for k in 0..3 {
            assert!(p[k].distance_squared(p[(k + 1) % 3]) <= 0.3 * 0.3);
        }
    }
}

#[test]
fn cdt_duplicate_points_share_a_vertex() {
    let airfoil = naca00xx(0.12, 30);
    let far = circle(DVec2::new(0.5, 0.0), 3.0, 32);
    let (mut pts, mut segs) = (Vec::new(), Vec::new());
    add_loop(&mut pts, &mut segs, &far);
    add_loop(&mut pts, &mut segs, &airfoil);
    // Duplicate every airfoil point and let the segments of the lower side use the copies.
    let n = pts.len() as u32;
    let base = far.len() as u32;
    pts.extend_from_slice(&airfoil);
    for s in segs.iter_mut().skip(far.len() + airfoil.len() / 2) {
        *s = s.map(|i| i - base + n);
    }
    // A zero-length constraint between a point and its copy is harmless.
    segs.push([base, n]);
    let inp = input(&pts, &segs);
    let out = cdt(&inp);
    check_mesh(&inp, &out);
    assert_eq!(out.points.len(), pts.len());
    assert!(
        out.triangles.iter().flatten().all(|&i| i < n),
        "copies never used"
    );
    let expected = polygon_area(&far) - polygon_area(&airfoil);
    assert!(rel_eq(total_area(&out), expected, 1e-12));
}

#[test]
fn cdt_invalid_input_is_rejected() {
    let pts = [DVec2::ZERO, DVec2::X, DVec2::Y];
    let segs = [[0, 1], [1, 2], [2, 0]];
    let bad = |inp: Cdt2Input<'_>| match K.triangulate(&inp) {
        Err(KernelError::InvalidInput(msg)) => msg,
        other => panic!("expected InvalidInput, got {other:?}"),
    };
    let nan = [DVec2::ZERO, DVec2::new(f64::NAN, 0.0), DVec2::Y];
    assert!(bad(input(&nan, &segs)).contains("point 1"));
    let huge = [DVec2::ZERO, DVec2::X, DVec2::new(0.0, -1e200)];
    assert!(bad(input(&huge, &segs)).contains("point 2"));
    assert!(bad(input(&pts, &[[0, 3]])).contains("segment 0"));
    let refine = |min_angle_deg, max_edge| Cdt2Input {
        refinement: Some(Refinement {
            min_angle_deg,
            max_edge,
        }),
        ..input(&pts, &segs)
    };
    assert!(bad(refine(45.0, 1.0)).contains("min_angle_deg"));
    assert!(bad(refine(20.0, 0.0)).contains("max_edge"));
    assert!(bad(refine(20.0, f64::NAN)).contains("max_edge"));
    assert!(bad(refine(20.0, 1e-6)).contains("triangles"));
    // Degenerate but valid: fewer than three points, all collinear.
    let line = [DVec2::ZERO, DVec2::X, DVec2::new(2.0, 0.0)];
    let out = K.triangulate(&input(&line, &[[0, 2]])).unwrap();
    assert!(out.triangles.is_empty());
    assert!(K
        .triangulate(&input(&[], &[]))
        .unwrap()
        .triangles
        .is_empty());
}

// ---------------------------------------------------------------------------------------------
// Delaunay and Voronoi

fn incircle(a: DVec2, b: DVec2, c: DVec2, d: DVec2) -> f64 {
    let (a, b, c) = (a - d, b - d, c - d);
    a.length_squared() * cross(b, c)
        + b.length_squared() * cross(c, a)
        + c.length_squared() * cross(a, b)
}

fn equidistant(p: DVec2, a: DVec2, b: DVec2) -> bool {
    rel_eq(p.distance(a), p.distance(b), 1e-9)
}

#[test]
fn delaunay_random_points_brute_force() {
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let mut pts: Vec<DVec2> = (0..400)
        .map(|_| DVec2::new(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0)))
        .collect();
    // Duplicates of earlier points, including of a duplicate.
    for k in 0..20 {
        pts.push(pts[7 * k]);
    }
    pts.push(pts[0]);
    let out = K.delaunay(&pts).unwrap();

    assert_eq!(out.vertex_of.len(), pts.len());
    for (i, &v) in out.vertex_of.iter().enumerate() {
        let first = pts.iter().position(|p| *p == pts[i]).unwrap();
        assert_eq!(v as usize, first);
    }
    let unique: Vec<u32> = (0..pts.len() as u32)
        .filter(|&i| out.vertex_of[i as usize] == i)
        .collect();
    assert_eq!(unique.len(), 400);

    for &t in &out.triangles {
        assert!(t.iter().all(|&i| out.vertex_of[i as usize] == i));
        assert!(tri_area(&pts, t) > 0.0);
        let [a, b, c] = t.map(|i| pts[i as usize]);
        let scale = (b - a).length_squared() * (c - a).length_squared();
        for &j in &unique {
            if !t.contains(&j) {
                assert!(
                    incircle(a, b, c, pts[j as usize]) <= 1e-12 * scale,
                    "not Delaunay"
                );
            }
        }
    }

    // Edges: unique, a < b, exactly the triangles' edges; Euler and the hull relation.
    let uses = edge_use(&out.triangles);
    let edges: HashSet<_> = out.edges.iter().map(|e| (e[0], e[1])).collect();
    assert_eq!(edges.len(), out.edges.len());
    assert!(out.edges.iter().all(|e| e[0] < e[1]));
    assert_eq!(edges, uses.keys().copied().collect::<HashSet<_>>());
    let (v, e, f) = (
        unique.len() as i64,
        out.edges.len() as i64,
        out.triangles.len() as i64,
    );
    assert_eq!(v - e + f, 1);
    let hull = uses.values().filter(|&&u| u == 1).count() as i64;
    assert_eq!(3 * f, 2 * e - hull);

    // Voronoi: every point of a dual edge is equidistant to the edge's sites.
    let mut third: HashMap<(u32, u32), Vec<u32>> = HashMap::new();
    for t in &out.triangles {
        for k in 0..3 {
            let key = edge_key(t[k], t[(k + 1) % 3]);
            third.entry(key).or_default().push(t[(k + 2) % 3]);
        }
    }
    assert_eq!(out.voronoi.len(), out.edges.len());
    let (mut segments, mut rays) = (0, 0);
    for (e, vor) in out.edges.iter().zip(&out.voronoi) {
        let (a, b) = (pts[e[0] as usize], pts[e[1] as usize]);
        let opposite = &third[&(e[0], e[1])];
        match *vor {
            VoronoiEdge::Segment(p, q) => {
                segments += 1;
                assert_eq!(opposite.len(), 2);
                assert!(equidistant(p, a, b) && equidistant(q, a, b));
                // The endpoints are the two circumcentres.
                let c: Vec<DVec2> = opposite.iter().map(|&i| pts[i as usize]).collect();
                assert!(
                    (equidistant(p, a, c[0]) && equidistant(q, a, c[1]))
                        || (equidistant(p, a, c[1]) && equidistant(q, a, c[0]))
                );
            }
            VoronoiEdge::Ray { origin, direction } => {
                rays += 1;
                assert_eq!(opposite.len(), 1);
                let c = pts[opposite[0] as usize];
                assert!(equidistant(origin, a, b) && equidistant(origin, a, c));
                assert!(
                    direction.dot(b - a).abs() <= 1e-12 * direction.length() * (b - a).length()
                );
                assert!(direction.dot(0.5 * (a + b) - c) > 0.0, "ray points inward");
            }
            VoronoiEdge::Line { .. } => panic!("no Voronoi line in dimension 2"),
        }
    }
    assert_eq!(rays as i64, hull);
    assert_eq!(segments as i64, e - hull);
}

#[test]
fn delaunay_collinear_points_give_voronoi_lines() {
    let pts: Vec<DVec2> = [3.0, 0.0, 1.0, 2.0, 1.0, 4.0]
        .map(|t| DVec2::new(1.0 + t, 2.0 - 0.5 * t))
        .to_vec();
    let out = K.delaunay(&pts).unwrap();
    assert!(out.triangles.is_empty());
    assert_eq!(out.vertex_of, vec![0, 1, 2, 3, 2, 5]);
    let mut edges = out.edges.clone();
    edges.sort();
    assert_eq!(edges, vec![[0, 3], [0, 5], [1, 2], [2, 3]]);
    for (e, vor) in out.edges.iter().zip(&out.voronoi) {
        let (a, b) = (pts[e[0] as usize], pts[e[1] as usize]);
        match *vor {
            VoronoiEdge::Line { point, direction } => {
                assert!(equidistant(point, a, b));
                assert!(direction.dot(b - a).abs() <= 1e-12 * direction.length());
                assert!(direction.length() > 0.0);
            }
            other => panic!("expected a line, got {other:?}"),
        }
    }
    // A single point (twice) and no points.
    let one = K.delaunay(&[DVec2::ONE, DVec2::ONE]).unwrap();
    assert!(one.edges.is_empty() && one.triangles.is_empty());
    assert_eq!(one.vertex_of, vec![0, 0]);
    assert_eq!(K.delaunay(&[]).unwrap().vertex_of, Vec::<u32>::new());
    assert!(matches!(
        K.delaunay(&[DVec2::new(0.0, f64::INFINITY)]),
        Err(KernelError::InvalidInput(_))
    ));
}

// ---------------------------------------------------------------------------------------------
// Closest primitive

fn closest_on_segment(p: DVec3, a: DVec3, b: DVec3) -> DVec3 {
    let ab = b - a;
    let l2 = ab.length_squared();
    if l2 == 0.0 {
        return a;
    }
    a + ((p - a).dot(ab) / l2).clamp(0.0, 1.0) * ab
}

/// Ericson, Real-Time Collision Detection, 5.1.5.
fn closest_on_triangle(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> DVec3 {
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return a + d1 / (d1 - d3) * ab;
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return a + d2 / (d2 - d6) * ac;
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && d4 - d3 >= 0.0 && d5 - d6 >= 0.0 {
        return b + (d4 - d3) / ((d4 - d3) + (d5 - d6)) * (c - b);
    }
    let denom = 1.0 / (va + vb + vc);
    a + ab * (vb * denom) + ac * (vc * denom)
}

/// Compares every answer with brute force: the distance is the minimum over all primitives,
/// and the reported point is on the reported primitive at that distance.
fn check_against_brute_force(
    queries: &[DVec3],
    answers: &[Closest],
    count: usize,
    closest_on: impl Fn(usize, DVec3) -> DVec3,
) {
    for (q, ans) in queries.iter().zip(answers) {
        let best = (0..count)
            .map(|k| q.distance(closest_on(k, *q)))
            .fold(f64::INFINITY, f64::min);
        assert!(
            (ans.distance - best).abs() <= 1e-12,
            "{} vs {best}",
            ans.distance
        );
        assert!((q.distance(ans.point) - ans.distance).abs() <= 1e-12);
        let own = closest_on(ans.primitive as usize, *q);
        assert!(own.distance(ans.point) <= 1e-9, "point not on primitive");
    }
}

/// Answers with a local pool of `threads` threads.
fn closest_with(
    index: &dyn overmend::kernels::ClosestPrimitiveIndex,
    queries: &[DVec3],
    threads: usize,
) -> Vec<Closest> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    let mut out = vec![
        Closest {
            point: DVec3::NAN,
            primitive: u32::MAX,
            distance: f64::NAN,
        };
        queries.len()
    ];
    pool.install(|| index.closest(queries, &mut out)).unwrap();
    out
}

/// A random walk: spatially coherent queries, as the pipeline makes them.
fn walk(rng: &mut ChaCha8Rng, n: usize, dim3: bool) -> Vec<DVec3> {
    let mut p = DVec3::new(0.5, 0.5, if dim3 { 0.5 } else { 0.0 });
    (0..n)
        .map(|_| {
            let step = DVec3::new(
                rng.gen_range(-0.03..0.03),
                rng.gen_range(-0.03..0.03),
                if dim3 {
                    rng.gen_range(-0.03..0.03)
                } else {
                    0.0
                },
            );
            p = (p + step).clamp(DVec3::splat(-0.2), DVec3::splat(1.2));
            p
        })
        .collect()
}

#[test]
fn closest_segments_2d_brute_force_and_thread_independence() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut pts: Vec<DVec2> = (0..300).map(|_| DVec2::new(rng.gen(), rng.gen())).collect();
    pts.push(pts[0]);
    let mut segs: Vec<[u32; 2]> = (0..150).map(|k| [2 * k, 2 * k + 1]).collect();
    segs.push([300, 0]); // zero length (a copy of point 0)
    segs.push([5, 5]);
    let index = K.segments_2d(&pts, &segs).unwrap();
    assert_eq!(index.primitive_count(), segs.len());

    let mut queries = walk(&mut rng, 2500, false);
    queries.extend((0..500).map(|_| DVec3::new(rng.gen(), rng.gen(), 0.0)));
    let one = closest_with(index.as_ref(), &queries, 1);
    let lift = |p: DVec2| p.extend(0.0);
    check_against_brute_force(&queries, &one, segs.len(), |k, q| {
        let s = segs[k];
        closest_on_segment(q, lift(pts[s[0] as usize]), lift(pts[s[1] as usize]))
    });
    assert!(one.iter().all(|c| c.point.z == 0.0));
    assert_eq!(closest_with(index.as_ref(), &queries, 3), one);
    assert_eq!(closest_with(index.as_ref(), &queries, 2), one);
}

#[test]
fn closest_triangles_3d_brute_force_and_thread_independence() {
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let mut pts: Vec<DVec3> = (0..600)
        .map(|_| DVec3::new(rng.gen(), rng.gen(), rng.gen()))
        .collect();
    let mut tris: Vec<[u32; 3]> = (0..200).map(|k| [3 * k, 3 * k + 1, 3 * k + 2]).collect();
    // Degenerate triangles: collinear and a single point.
    pts.push(0.5 * (pts[0] + pts[1]));
    tris.push([0, 1, 600]);
    tris.push([7, 7, 7]);
    let index = K.triangles_3d(&pts, &tris).unwrap();
    assert_eq!(index.primitive_count(), tris.len());

    let mut queries = walk(&mut rng, 2500, true);
    queries.extend((0..500).map(|_| DVec3::new(rng.gen(), rng.gen(), rng.gen())));
    let one = closest_with(index.as_ref(), &queries, 1);
    check_against_brute_force(&queries, &one, tris.len(), |k, q| {
        let [a, b, c] = tris[k].map(|i| pts[i as usize]);
        closest_on_triangle(q, a, b, c)
    });
    assert_eq!(closest_with(index.as_ref(), &queries, 3), one);
}

#[test]
fn closest_invalid_input_is_rejected() {
    let pts = [DVec3::ZERO, DVec3::X, DVec3::Y];
    assert!(matches!(
        K.triangles_3d(&pts, &[[0, 1, 3]]),
        Err(KernelError::InvalidInput(m)) if m.contains("triangle 0")
    ));
    assert!(matches!(
        K.segments_2d(&[DVec2::NAN], &[]),
        Err(KernelError::InvalidInput(_))
    ));
    let index = K.triangles_3d(&pts, &[[0, 1, 2]]).unwrap();
    let mut out = [Closest {
        point: DVec3::ZERO,
        primitive: 0,
        distance: 0.0,
    }];
    assert!(matches!(
        index.closest(&[DVec3::ZERO, DVec3::ONE], &mut out),
        Err(KernelError::InvalidInput(_))
    ));
    assert!(matches!(
        index.closest(&[DVec3::new(f64::NAN, 0.0, 0.0)], &mut out),
        Err(KernelError::InvalidInput(_))
    ));
}

/// Regression: pierce points along the 30P30N slat's straight wall edges are collinear up to
/// round-off; Epick's circumcentre asserted (`! CGAL_NTS is_zero(den)`) on the slivers they
/// form. Every Voronoi segment must now come back, its ends equidistant from both sites.
#[test]
fn delaunay_of_raw_slat_pierce_points_has_finite_circumcentres() {
    use overmend::component::{Component, PrepareOptions};
    use overmend::kernels::Backend;
    let mesh = overmend::io::read_mesh(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/fixtures/30p30n/elements/30p30n_slat.msh"),
    )
    .unwrap();
    let comp = Component::prepare(mesh, "slat", &PrepareOptions::default(), Backend::default_available()).unwrap();
    let pts: Vec<DVec2> = comp.pierce.iter().map(|p| p.point).collect();
    assert!(pts.len() > 500, "{} pierce points", pts.len());
    let dt = K.delaunay(&pts).expect("finite circumcentres");
    for (e, v) in dt.edges.iter().zip(&dt.voronoi) {
        let (a, b) = (pts[e[0] as usize], pts[e[1] as usize]);
        let ends: Vec<DVec2> = match *v {
            VoronoiEdge::Segment(p, q) => vec![p, q],
            VoronoiEdge::Ray { origin, .. } => vec![origin],
            VoronoiEdge::Line { point, .. } => vec![point],
        };
        for p in ends {
            assert!(p.is_finite(), "edge {e:?}: {v:?}");
            let (da, db) = (p.distance(a), p.distance(b));
            assert!(
                (da - db).abs() <= 1e-6 * da.max(db).max(1e-3),
                "edge {e:?}: {da} vs {db}"
            );
        }
    }
}
