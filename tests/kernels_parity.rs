//! The same inputs through the CGAL and the native backends: kernel by kernel on seeded random
//! data (closest distances and primitives, Delaunay and constrained Delaunay triangles of
//! points in general position, crossing reports, refinement bounds), and the whole 2D merge
//! of real cases (same kept cells, same fill area, both meshes valid).
#![cfg(feature = "cgal")]

mod common;

use std::collections::{BTreeMap, BTreeSet};
use std::f64::consts::PI;

use glam::{DVec2, DVec3};
use overmend::gapfill::ORIGIN_FILL;
use overmend::io::read_mesh;
use overmend::kernels::cgal::Cgal;
use overmend::kernels::native::Native;
use overmend::kernels::{
    Backend, Cdt2Input, Closest, ClosestPrimitiveBuilder, ClosestPrimitiveIndex,
    ConstrainedTriangulator2, CrossingPolicy, Delaunay2, Refinement, VoronoiEdge,
};
use overmend::merge::{merge_two, MergeOptions};
use overmend::mesh::Mesh;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use common::{assert_valid, fixture};

fn cross(a: DVec2, b: DVec2) -> f64 {
    a.x * b.y - a.y * b.x
}

/// Triangles as a set, each rotated to start at its smallest index (orientation kept).
fn canonical(tris: &[[u32; 3]]) -> BTreeSet<[u32; 3]> {
    tris.iter()
        .map(|t| {
            let k = (0..3).min_by_key(|&k| t[k]).unwrap();
            [t[k], t[(k + 1) % 3], t[(k + 2) % 3]]
        })
        .collect()
}

fn area(points: &[DVec2], tris: &[[u32; 3]]) -> f64 {
    tris.iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| points[i as usize]);
            0.5 * cross(b - a, c - a)
        })
        .sum()
}

fn random_points(rng: &mut ChaCha8Rng, n: usize) -> Vec<DVec2> {
    (0..n)
        .map(|_| DVec2::new(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0)))
        .collect()
}

#[test]
fn delaunay_of_points_in_general_position_is_the_same() {
    let mut rng = ChaCha8Rng::seed_from_u64(101);
    for n in [3, 10, 200, 3000] {
        let mut pts = random_points(&mut rng, n);
        pts.push(pts[n / 2]); // a duplicate maps to its first occurrence in both
        let (c, r) = (Cgal.delaunay(&pts).unwrap(), Native.delaunay(&pts).unwrap());
        assert_eq!(c.triangles.len(), r.triangles.len(), "n = {n}");
        // Random points are in general position: the Delaunay triangulation is unique.
        assert_eq!(canonical(&c.triangles), canonical(&r.triangles), "n = {n}");
        assert_eq!(c.vertex_of, r.vertex_of);
        let edges = |e: &[[u32; 2]]| e.iter().copied().collect::<BTreeSet<_>>();
        assert_eq!(edges(&c.edges), edges(&r.edges));
        // The same Voronoi edge per Delaunay edge (segment ends in either order).
        let dual: BTreeMap<[u32; 2], VoronoiEdge> = c
            .edges
            .iter()
            .copied()
            .zip(c.voronoi.iter().copied())
            .collect();
        let close = |p: DVec2, q: DVec2| p.distance(q) <= 1e-9 * (1.0 + p.length());
        for (e, v) in r.edges.iter().zip(&r.voronoi) {
            match (dual[e], *v) {
                (VoronoiEdge::Segment(p, q), VoronoiEdge::Segment(s, t)) => {
                    assert!((close(p, s) && close(q, t)) || (close(p, t) && close(q, s)));
                }
                (
                    VoronoiEdge::Ray { origin, direction },
                    VoronoiEdge::Ray {
                        origin: o,
                        direction: d,
                    },
                ) => {
                    assert!(close(origin, o));
                    assert!(direction.normalize().distance(d.normalize()) <= 1e-12);
                }
                (a, b) => panic!("edge {e:?}: {a:?} vs {b:?}"),
            }
        }
    }
}

#[test]
fn cdt_of_points_in_general_position_is_the_same() {
    let mut rng = ChaCha8Rng::seed_from_u64(102);
    // A square with random interior points and a random non-crossing set of constraints: the
    // chords of a star polygon around the centre (they only meet at the centre point).
    let mut pts = vec![
        DVec2::new(-2.0, -2.0),
        DVec2::new(2.0, -2.0),
        DVec2::new(2.0, 2.0),
        DVec2::new(-2.0, 2.0),
        DVec2::new(0.013, -0.007),
    ];
    let mut segs: Vec<[u32; 2]> = (0..4).map(|k| [k, (k + 1) % 4]).collect();
    for k in 0..12 {
        let a = 2.0 * PI * (k as f64 + rng.gen_range(0.1..0.9)) / 12.0;
        pts.push(DVec2::new(a.cos(), a.sin()) * rng.gen_range(0.5..1.8));
        segs.push([4, pts.len() as u32 - 1]);
    }
    pts.extend(random_points(&mut rng, 1500));
    for inside_only in [false, true] {
        let inp = Cdt2Input {
            points: &pts,
            segments: &segs,
            crossing: CrossingPolicy::Reject,
            inside_only,
            refinement: None,
        };
        let (c, r) = (
            Cgal.triangulate(&inp).unwrap(),
            Native.triangulate(&inp).unwrap(),
        );
        assert_eq!(c.points, r.points);
        assert_eq!(c.triangles.len(), r.triangles.len());
        assert_eq!(canonical(&c.triangles), canonical(&r.triangles));
        assert!((area(&r.points, &r.triangles) - 16.0).abs() <= 1e-12 * 16.0);
    }
}

/// NACA 0012 in a circle, inside only, split crossings with a second loop, refined: the same
/// area and the same points on both, refinement bounds met by both.
#[test]
fn cdt_inside_only_area_split_and_refinement_agree() {
    let naca = |n: usize| {
        let yt = |x: f64| {
            0.6 * (0.2969 * x.sqrt() - 0.1260 * x - 0.3516 * x * x + 0.2843 * x.powi(3)
                - 0.1036 * x.powi(4))
        };
        let xs: Vec<f64> = (0..=n)
            .map(|i| 0.5 * (1.0 - (PI * i as f64 / n as f64).cos()))
            .collect();
        let mut p = vec![DVec2::new(1.0, 0.0)];
        p.extend((1..n).rev().map(|i| DVec2::new(xs[i], yt(xs[i]))));
        p.push(DVec2::ZERO);
        p.extend((1..n).map(|i| DVec2::new(xs[i], -yt(xs[i]))));
        p
    };
    let circle = |c: DVec2, r: f64, n: usize| -> Vec<DVec2> {
        (0..n)
            .map(|i| c + r * DVec2::from_angle(2.0 * PI * i as f64 / n as f64))
            .collect()
    };
    let (mut pts, mut segs) = (Vec::new(), Vec::new());
    for l in [circle(DVec2::new(0.5, 0.0), 4.0, 64), naca(60)] {
        let b = pts.len() as u32;
        let n = l.len() as u32;
        pts.extend(l);
        segs.extend((0..n).map(|i| [b + i, b + (i + 1) % n]));
    }
    let base = Cdt2Input {
        points: &pts,
        segments: &segs,
        crossing: CrossingPolicy::Reject,
        inside_only: true,
        refinement: None,
    };
    let (c, r) = (
        Cgal.triangulate(&base).unwrap(),
        Native.triangulate(&base).unwrap(),
    );
    let (domain, ar) = (area(&c.points, &c.triangles), area(&r.points, &r.triangles));
    assert!((domain - ar).abs() <= 1e-12 * domain, "{domain} vs {ar}");
    assert_eq!(c.triangles.len(), r.triangles.len());

    // A square overlapping the airfoil's leading edge, crossings split: the same Steiner
    // points (as a set) and the same area (odd nesting: the airfoil part of the square is in).
    let mut pts2 = pts.clone();
    let mut segs2 = segs.clone();
    let b = pts2.len() as u32;
    pts2.extend(
        [(-0.3, -0.3), (0.3, -0.3), (0.3, 0.3), (-0.3, 0.3)].map(|(x, y)| DVec2::new(x, y)),
    );
    segs2.extend((0..4).map(|k| [b + k, b + (k + 1) % 4]));
    let split = Cdt2Input {
        points: &pts2,
        segments: &segs2,
        crossing: CrossingPolicy::Split,
        ..base
    };
    let (c, r) = (
        Cgal.triangulate(&split).unwrap(),
        Native.triangulate(&split).unwrap(),
    );
    let key = |p: &DVec2| ((p.x * 1e9).round() as i64, (p.y * 1e9).round() as i64);
    let steiner = |o: &[DVec2]| o[pts2.len()..].iter().map(key).collect::<BTreeSet<_>>();
    assert_eq!(steiner(&c.points), steiner(&r.points));
    assert_eq!(
        c.points.len() - pts2.len(),
        2,
        "the square crosses the airfoil twice"
    );
    let (ac, ar) = (area(&c.points, &c.triangles), area(&r.points, &r.triangles));
    assert!((ac - ar).abs() <= 1e-12 * ac, "{ac} vs {ar}");
    let refused = Cdt2Input {
        crossing: CrossingPolicy::Reject,
        ..split
    };
    assert_eq!(
        Cgal.triangulate(&refused).unwrap_err(),
        Native.triangulate(&refused).unwrap_err()
    );

    let (min_angle, max_edge) = (25.0, 0.4);
    let refined = Cdt2Input {
        refinement: Some(Refinement {
            min_angle_deg: min_angle,
            max_edge,
        }),
        ..base
    };
    let mut counts = Vec::new();
    for out in [
        Cgal.triangulate(&refined).unwrap(),
        Native.triangulate(&refined).unwrap(),
    ] {
        let a = area(&out.points, &out.triangles);
        assert!((a - domain).abs() <= 1e-12 * domain, "{a} vs {domain}");
        for t in &out.triangles {
            let p = t.map(|i| out.points[i as usize]);
            for k in 0..3 {
                assert!(p[k].distance_squared(p[(k + 1) % 3]) <= max_edge * max_edge);
                let (u, v) = (p[(k + 1) % 3] - p[k], p[(k + 2) % 3] - p[k]);
                // The airfoil's trailing edge is a small input angle neither can improve.
                if p[k].distance(DVec2::new(1.0, 0.0)) > 0.05 {
                    assert!(u.angle_to(v).abs().to_degrees() >= min_angle - 1e-6);
                }
            }
        }
        counts.push(out.triangles.len());
    }
    eprintln!("refined triangles: cgal {} native {}", counts[0], counts[1]);
}

/// Answers of one index for `queries`.
fn answers(index: &dyn ClosestPrimitiveIndex, queries: &[DVec3]) -> Vec<Closest> {
    let mut out = vec![
        Closest {
            point: DVec3::NAN,
            primitive: u32::MAX,
            distance: f64::NAN,
        };
        queries.len()
    ];
    index.closest(queries, &mut out).unwrap();
    out
}

/// Same distances (1e-12) and points; the same primitive unless both are exactly as close
/// (a tie: CGAL keeps the first it meets, native the lowest index). Returns the tie count.
fn compare(
    queries: &[DVec3],
    c: &[Closest],
    r: &[Closest],
    dist_to: impl Fn(usize, DVec3) -> f64,
) -> usize {
    let mut ties = 0;
    for ((q, c), r) in queries.iter().zip(c).zip(r) {
        assert!((c.distance - r.distance).abs() <= 1e-12, "{c:?} vs {r:?}");
        if c.primitive != r.primitive {
            ties += 1;
            assert!((dist_to(c.primitive as usize, *q) - r.distance).abs() <= 1e-12);
            assert!(r.primitive < c.primitive, "native keeps the lowest index");
        } else {
            assert!(c.point.distance(r.point) <= 1e-9);
        }
    }
    ties
}

#[test]
fn closest_segments_agree_including_ties_at_shared_ends() {
    let mut rng = ChaCha8Rng::seed_from_u64(103);
    // Random segments, then a closed polyline whose vertices are shared by two segments each
    // (queries in a vertex's region are exact ties).
    let mut pts = random_points(&mut rng, 400);
    let mut segs: Vec<[u32; 2]> = (0..200).map(|k| [2 * k, 2 * k + 1]).collect();
    let b = pts.len() as u32;
    pts.extend((0..50).map(|i| 3.0 * DVec2::from_angle(2.0 * PI * i as f64 / 50.0)));
    segs.extend((0..50).map(|i| [b + i, b + (i + 1) % 50]));
    let queries: Vec<DVec3> = (0..6000)
        .map(|_| DVec3::new(rng.gen_range(-4.0..4.0), rng.gen_range(-4.0..4.0), 0.0))
        .collect();
    let (c, r) = (
        Cgal.segments_2d(&pts, &segs).unwrap(),
        Native.segments_2d(&pts, &segs).unwrap(),
    );
    let (ac, ar) = (answers(c.as_ref(), &queries), answers(r.as_ref(), &queries));
    let seg_dist = |k: usize, q: DVec3| {
        let (a, b) = (pts[segs[k][0] as usize], pts[segs[k][1] as usize]);
        let t = ((q.truncate() - a).dot(b - a) / (b - a).length_squared()).clamp(0.0, 1.0);
        q.truncate().distance(a + t * (b - a))
    };
    let ties = compare(&queries, &ac, &ar, seg_dist);
    eprintln!(
        "segments: {} queries, {ties} ties resolved differently",
        queries.len()
    );
}

#[test]
fn closest_triangles_agree() {
    let mut rng = ChaCha8Rng::seed_from_u64(104);
    let pts: Vec<DVec3> = (0..1500)
        .map(|_| DVec3::new(rng.gen(), rng.gen(), rng.gen()))
        .collect();
    let tris: Vec<[u32; 3]> = (0..500).map(|k| [3 * k, 3 * k + 1, 3 * k + 2]).collect();
    let queries: Vec<DVec3> = (0..5000)
        .map(|_| DVec3::new(rng.gen(), rng.gen(), rng.gen()) * 1.4 - 0.2)
        .collect();
    let (c, r) = (
        Cgal.triangles_3d(&pts, &tris).unwrap(),
        Native.triangles_3d(&pts, &tris).unwrap(),
    );
    let (ac, ar) = (answers(c.as_ref(), &queries), answers(r.as_ref(), &queries));
    // Random triangles share no points: no ties.
    let ties = compare(&queries, &ac, &ar, |_, _| f64::NAN);
    assert_eq!(ties, 0);
}

fn fill_area(mesh: &Mesh) -> f64 {
    let origin = &mesh.cell_field("origin").expect("origin field").data;
    (0..mesh.cells.len())
        .filter(|&i| origin[i] == ORIGIN_FILL)
        .map(|i| mesh.cell_measure(i))
        .sum()
}

/// The whole merge with either backend: valid meshes, the same blanking (keep flags), the same
/// fill area.
fn merge_parity(background: &str, overset: &str) {
    let bg = read_mesh(&fixture(background)).unwrap();
    let ov = read_mesh(&fixture(overset)).unwrap();
    let run = |backend| {
        merge_two(
            bg.clone(),
            ov.clone(),
            ["background", "overset"],
            &MergeOptions {
                backend,
                ..MergeOptions::default()
            },
        )
        .unwrap_or_else(|e| panic!("{background} with {backend:?}: {e}"))
    };
    let (c, r) = (run(Backend::Cgal), run(Backend::Native));
    assert_valid(c.mesh(), "cgal");
    assert_valid(r.mesh(), "native");
    let (bc, br) = (&c.outcome.blanked, &r.outcome.blanked);
    assert_eq!(bc.background.keep, br.background.keep, "{background}");
    assert_eq!(bc.overset.keep, br.overset.keep, "{overset}");
    let (fc, fr) = (fill_area(c.mesh()), fill_area(r.mesh()));
    assert!(fc > 0.0);
    assert!((fc - fr).abs() <= 1e-9 * fc, "fill area {fc} vs {fr}");
    let (tc, tr) = (c.mesh().total_measure(), r.mesh().total_measure());
    assert!((tc - tr).abs() <= 1e-9 * tc, "total area {tc} vs {tr}");
    eprintln!(
        "{background}: fill cgal {} triangles, native {}; fill area {fc} vs {fr}",
        c.outcome.fill.triangles, r.outcome.fill.triangles
    );
}

#[test]
fn merge_naca0012_same_blanking_and_fill_area() {
    merge_parity(
        "naca0012/naca0012_background.msh",
        "naca0012/naca0012_nearbody.msh",
    );
}

#[test]
fn merge_cylinder_same_blanking_and_fill_area() {
    merge_parity(
        "openfoam/cylinder/cylinder_background.vtk",
        "openfoam/cylinder/cylinder_nearbody.vtk",
    );
}
