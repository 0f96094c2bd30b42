#![cfg(feature = "tetgen")]
//! The TetGen backend on real geometry: volumes and areas add up to the domain, orientation is
//! VTK's, markers and region attributes come back, and TetGen's failures are errors, not
//! crashes.

use std::collections::HashMap;

use glam::DVec3;
use overmend::error::{KernelError, TetGenFailure};
use overmend::kernels::tetgen::{self, TetGen};
use overmend::kernels::{Facet, Plc, PlcTetrahedralizer, RegionSeed, Tetrahedralization};
use overmend::mesh::tet_signed_volume;

fn quad(a: u32, b: u32, c: u32, d: u32, marker: i32) -> Facet {
    Facet {
        polygons: vec![vec![a, b, c, d]],
        holes: vec![],
        marker,
    }
}

/// Corner `k` of the box [lo, hi]: bit 0 picks x, bit 1 y, bit 2 z.
fn box_corners(lo: DVec3, hi: DVec3) -> Vec<DVec3> {
    (0..8)
        .map(|k| {
            DVec3::new(
                if k & 1 == 0 { lo.x } else { hi.x },
                if k & 2 == 0 { lo.y } else { hi.y },
                if k & 4 == 0 { lo.z } else { hi.z },
            )
        })
        .collect()
}

/// The six faces of a box whose corners start at `base`, markers `m0..m0+5` in the order
/// x-, x+, y-, y+, z-, z+.
fn box_facets(base: u32, m0: i32) -> Vec<Facet> {
    let c = |k: u32| base + k;
    vec![
        quad(c(0), c(2), c(6), c(4), m0),
        quad(c(1), c(3), c(7), c(5), m0 + 1),
        quad(c(0), c(1), c(5), c(4), m0 + 2),
        quad(c(2), c(3), c(7), c(6), m0 + 3),
        quad(c(0), c(1), c(3), c(2), m0 + 4),
        quad(c(4), c(5), c(7), c(6), m0 + 5),
    ]
}

fn unit_cube() -> Plc {
    Plc {
        points: box_corners(DVec3::ZERO, DVec3::ONE),
        facets: box_facets(0, 1),
        ..Plc::default()
    }
}

fn tet_volumes(t: &Tetrahedralization) -> Vec<f64> {
    t.tetrahedra
        .iter()
        .map(|&[a, b, c, d]| {
            let p = |i: u32| t.points[i as usize];
            tet_signed_volume(p(a), p(b), p(c), p(d))
        })
        .collect()
}

fn tri_normal(t: &Tetrahedralization, f: [u32; 3]) -> DVec3 {
    let p = |i: u32| t.points[i as usize];
    (p(f[1]) - p(f[0])).cross(p(f[2]) - p(f[0])) / 2.0
}

/// Area of the boundary triangles per marker.
fn area_by_marker(t: &Tetrahedralization) -> HashMap<i32, f64> {
    let mut areas = HashMap::new();
    for (f, m) in t.boundary_triangles.iter().zip(&t.boundary_markers) {
        *areas.entry(*m).or_insert(0.0) += tri_normal(t, *f).length();
    }
    areas
}

/// Divergence theorem over the outward boundary triangles: the volume they enclose.
fn enclosed_volume(t: &Tetrahedralization, skip_marker: Option<i32>) -> f64 {
    t.boundary_triangles
        .iter()
        .zip(&t.boundary_markers)
        .filter(|(_, m)| Some(**m) != skip_marker)
        .map(|(f, _)| {
            let p = |i: u32| t.points[i as usize];
            p(f[0]).dot(p(f[1]).cross(p(f[2]))) / 6.0
        })
        .sum()
}

/// Every tetrahedron positive, every face shared by at most two tetrahedra, and the faces of
/// only one tetrahedron are exactly the boundary triangles outside `internal_marker`, oriented
/// outward from it.
fn check_conforming(t: &Tetrahedralization, internal_marker: Option<i32>) {
    assert!(!t.tetrahedra.is_empty());
    assert_eq!(t.boundary_triangles.len(), t.boundary_markers.len());
    for (i, v) in tet_volumes(t).iter().enumerate() {
        assert!(*v > 0.0, "tetrahedron {i} has volume {v}");
    }
    let mut faces: HashMap<[u32; 3], Vec<[u32; 3]>> = HashMap::new();
    for &[a, b, c, d] in &t.tetrahedra {
        for f in [[a, c, b], [a, b, d], [b, c, d], [a, d, c]] {
            let mut key = f;
            key.sort_unstable();
            faces.entry(key).or_default().push(f);
        }
    }
    let mut hull: HashMap<[u32; 3], [u32; 3]> = HashMap::new();
    for (key, fs) in &faces {
        assert!(
            fs.len() <= 2,
            "face {key:?} is shared by {} tetrahedra",
            fs.len()
        );
        if fs.len() == 1 {
            hull.insert(*key, fs[0]);
        }
    }
    let mut seen = 0;
    for (f, m) in t.boundary_triangles.iter().zip(&t.boundary_markers) {
        let mut key = *f;
        key.sort_unstable();
        if Some(*m) == internal_marker {
            assert_eq!(faces[&key].len(), 2, "internal facet triangle {f:?}");
            continue;
        }
        let outward = hull
            .get(&key)
            .unwrap_or_else(|| panic!("boundary triangle {f:?} is not on the hull"));
        assert!(same_cycle(*f, *outward), "{f:?} is not oriented outward");
        seen += 1;
    }
    assert_eq!(
        seen,
        hull.len(),
        "some hull faces are not boundary triangles"
    );
}

fn same_cycle(a: [u32; 3], b: [u32; 3]) -> bool {
    (0..3).any(|r| a == [b[r], b[(r + 1) % 3], b[(r + 2) % 3]])
}

fn assert_close(got: f64, want: f64, tol: f64, what: &str) {
    assert!(
        (got - want).abs() <= tol,
        "{what}: got {got}, want {want} (diff {:e})",
        got - want
    );
}

#[test]
fn failure_path_override_is_in_effect() {
    assert!(tetgen::failure_path_is_safe());
}

#[test]
fn unit_cube_volume_area_markers() {
    let plc = unit_cube();
    let t = TetGen.tetrahedralize(&plc, "").unwrap();
    assert_eq!(
        t.points, plc.points,
        "a plain PLC run adds no point to a cube"
    );
    check_conforming(&t, None);
    assert_close(tet_volumes(&t).iter().sum(), 1.0, 1e-12, "cube volume");
    assert!(t.attributes.is_empty());
    let areas = area_by_marker(&t);
    assert_eq!(areas.len(), 6);
    for m in 1..=6 {
        assert_close(areas[&m], 1.0, 1e-12, &format!("area of marker {m}"));
    }
    assert_close(enclosed_volume(&t, None), 1.0, 1e-12, "flux volume");
    // Each triangle carries the marker of the face it lies on: the face's outward normal.
    let normal_of = |m: i32| match m {
        1 => DVec3::NEG_X,
        2 => DVec3::X,
        3 => DVec3::NEG_Y,
        4 => DVec3::Y,
        5 => DVec3::NEG_Z,
        _ => DVec3::Z,
    };
    for (f, m) in t.boundary_triangles.iter().zip(&t.boundary_markers) {
        let n = tri_normal(&t, *f).normalize();
        assert!(
            n.dot(normal_of(*m)) > 1.0 - 1e-12,
            "{f:?} marker {m} normal {n}"
        );
    }
}

#[test]
fn unit_cube_quality_and_volume_bound() {
    let plc = unit_cube();
    let t = TetGen.tetrahedralize(&plc, "pq1.4a0.01").unwrap();
    assert_eq!(
        t.points[..8],
        plc.points[..],
        "input points first, in order"
    );
    assert!(t.points.len() > 8, "refinement adds Steiner points");
    // A cube of volume 1 in tetrahedra of at most 0.01 needs at least 100 of them.
    assert!(
        t.tetrahedra.len() >= 100,
        "{} tetrahedra",
        t.tetrahedra.len()
    );
    check_conforming(&t, None);
    let vols = tet_volumes(&t);
    for v in &vols {
        assert!(*v <= 0.01 * (1.0 + 1e-9), "tetrahedron volume {v} > 0.01");
    }
    assert_close(vols.iter().sum(), 1.0, 1e-12, "cube volume");
    let areas = area_by_marker(&t);
    assert_close(areas.values().sum(), 6.0, 1e-12, "surface area");
    for m in 1..=6 {
        assert_close(areas[&m], 1.0, 1e-12, &format!("area of marker {m}"));
    }
    // Steiner points on the boundary stay on the cube's faces.
    for f in &t.boundary_triangles {
        for &v in f {
            let p = t.points[v as usize];
            assert!(p.min_element() >= 0.0 && p.max_element() <= 1.0);
            assert!(p.to_array().iter().any(|&c| c == 0.0 || c == 1.0), "{p}");
        }
    }
}

#[test]
fn cube_with_cubic_hole() {
    let mut plc = unit_cube();
    plc.points
        .extend(box_corners(DVec3::splat(0.25), DVec3::splat(0.75)));
    plc.facets.extend(box_facets(8, 11));
    plc.holes.push(DVec3::splat(0.5));
    let t = TetGen.tetrahedralize(&plc, "pq1.5").unwrap();
    check_conforming(&t, None);
    assert_close(tet_volumes(&t).iter().sum(), 1.0 - 0.125, 1e-12, "volume");
    // No tetrahedron inside the hole.
    for &[a, b, c, d] in &t.tetrahedra {
        let centre = (t.points[a as usize]
            + t.points[b as usize]
            + t.points[c as usize]
            + t.points[d as usize])
            / 4.0;
        assert!((centre - DVec3::splat(0.5)).abs().max_element() > 0.25);
    }
    let areas = area_by_marker(&t);
    for m in 1..=6 {
        assert_close(areas[&m], 1.0, 1e-12, &format!("outer marker {m}"));
    }
    for m in 11..=16 {
        assert_close(areas[&m], 0.25, 1e-12, &format!("hole marker {m}"));
    }
    assert_close(enclosed_volume(&t, None), 0.875, 1e-12, "flux volume");
}

/// [0,1]^3 split at x = 0.3 by an internal facet (marker 100); regions 1 (x < 0.3) and 2.
fn split_cube(region_volume: f64) -> Plc {
    let xs = [0.0, 0.3, 1.0];
    let mut points = vec![];
    // Index 4 * i + 2 * z + y for x = xs[i].
    for x in xs {
        for z in [0.0, 1.0] {
            for y in [0.0, 1.0] {
                points.push(DVec3::new(x, y, z));
            }
        }
    }
    let v = |i: u32, y: u32, z: u32| 4 * i + 2 * z + y;
    let mut facets = vec![
        quad(v(0, 0, 0), v(0, 1, 0), v(0, 1, 1), v(0, 0, 1), 1),
        quad(v(2, 0, 0), v(2, 1, 0), v(2, 1, 1), v(2, 0, 1), 2),
        quad(v(1, 0, 0), v(1, 1, 0), v(1, 1, 1), v(1, 0, 1), 100),
    ];
    for i in 0..2 {
        facets.push(quad(
            v(i, 0, 0),
            v(i + 1, 0, 0),
            v(i + 1, 0, 1),
            v(i, 0, 1),
            3,
        ));
        facets.push(quad(
            v(i, 1, 0),
            v(i + 1, 1, 0),
            v(i + 1, 1, 1),
            v(i, 1, 1),
            4,
        ));
        facets.push(quad(
            v(i, 0, 0),
            v(i + 1, 0, 0),
            v(i + 1, 1, 0),
            v(i, 1, 0),
            5,
        ));
        facets.push(quad(
            v(i, 0, 1),
            v(i + 1, 0, 1),
            v(i + 1, 1, 1),
            v(i, 1, 1),
            6,
        ));
    }
    Plc {
        points,
        facets,
        holes: vec![],
        regions: vec![
            RegionSeed {
                point: DVec3::new(0.1, 0.5, 0.5),
                attribute: 1.0,
                max_volume: 0.0,
            },
            RegionSeed {
                point: DVec3::new(0.6, 0.5, 0.5),
                attribute: 2.0,
                max_volume: region_volume,
            },
        ],
        point_sizes: vec![],
    }
}

#[test]
fn two_regions_attributes_and_volume_limit() {
    let plc = split_cube(0.005);
    // A bare `a` applies the region's limit; `A` is added by the backend.
    let t = TetGen.tetrahedralize(&plc, "pqa").unwrap();
    check_conforming(&t, Some(100));
    assert_eq!(t.attributes.len(), t.tetrahedra.len());
    let vols = tet_volumes(&t);
    let mut by_attr: HashMap<i64, f64> = HashMap::new();
    for (v, a) in vols.iter().zip(&t.attributes) {
        assert!(*a == 1.0 || *a == 2.0, "attribute {a}");
        *by_attr.entry(*a as i64).or_insert(0.0) += v;
        if *a == 2.0 {
            assert!(
                *v <= 0.005 * (1.0 + 1e-9),
                "region 2 tetrahedron of volume {v}"
            );
        }
    }
    assert_close(by_attr[&1], 0.3, 1e-12, "region 1 volume");
    assert_close(by_attr[&2], 0.7, 1e-12, "region 2 volume");
    // The limit applies to region 2 only: region 1 keeps larger tetrahedra.
    let largest_1 = vols
        .iter()
        .zip(&t.attributes)
        .filter(|(_, a)| **a == 1.0)
        .map(|(v, _)| *v)
        .fold(0.0, f64::max);
    assert!(
        largest_1 > 0.005,
        "largest region 1 tetrahedron {largest_1}"
    );

    // The internal facet is there, with its marker, oriented from region 1 into region 2.
    let areas = area_by_marker(&t);
    assert_close(areas[&100], 1.0, 1e-12, "internal facet area");
    assert_close(areas.values().sum(), 7.0, 1e-12, "all facet area");
    for (f, m) in t.boundary_triangles.iter().zip(&t.boundary_markers) {
        if *m == 100 {
            assert!(tri_normal(&t, *f).normalize().dot(DVec3::X) > 1.0 - 1e-12);
        }
    }
    assert_close(enclosed_volume(&t, Some(100)), 1.0, 1e-12, "flux volume");
}

#[test]
fn region_volume_without_bare_a_is_rejected() {
    let plc = split_cube(0.005);
    let err = TetGen.tetrahedralize(&plc, "pq").unwrap_err();
    assert!(
        matches!(&err, KernelError::InvalidInput(m) if m.contains("'a'")),
        "{err}"
    );
    // Without a limit the same PLC runs, with attributes.
    let t = TetGen.tetrahedralize(&split_cube(0.0), "pq").unwrap();
    assert_eq!(t.attributes.len(), t.tetrahedra.len());
}

/// Icosphere: an icosahedron with each triangle split `levels` times, projected to `radius`.
fn icosphere(levels: usize, radius: f64, centre: DVec3) -> (Vec<DVec3>, Vec<[u32; 3]>) {
    let g = (1.0 + 5f64.sqrt()) / 2.0;
    let mut pts: Vec<DVec3> = [
        (-1.0, g, 0.0),
        (1.0, g, 0.0),
        (-1.0, -g, 0.0),
        (1.0, -g, 0.0),
        (0.0, -1.0, g),
        (0.0, 1.0, g),
        (0.0, -1.0, -g),
        (0.0, 1.0, -g),
        (g, 0.0, -1.0),
        (g, 0.0, 1.0),
        (-g, 0.0, -1.0),
        (-g, 0.0, 1.0),
    ]
    .iter()
    .map(|&(x, y, z)| DVec3::new(x, y, z).normalize())
    .collect();
    let mut tris: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..levels {
        let mut mid: HashMap<(u32, u32), u32> = HashMap::new();
        let mut midpoint = |a: u32, b: u32, pts: &mut Vec<DVec3>| {
            *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                pts.push(((pts[a as usize] + pts[b as usize]) / 2.0).normalize());
                pts.len() as u32 - 1
            })
        };
        let mut next = Vec::with_capacity(4 * tris.len());
        for [a, b, c] in tris {
            let ab = midpoint(a, b, &mut pts);
            let bc = midpoint(b, c, &mut pts);
            let ca = midpoint(c, a, &mut pts);
            next.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        tris = next;
    }
    (pts.into_iter().map(|p| centre + radius * p).collect(), tris)
}

/// Volume enclosed by a closed triangulated surface (divergence theorem; sign by orientation).
fn surface_volume(pts: &[DVec3], tris: &[[u32; 3]]) -> f64 {
    tris.iter()
        .map(|&[a, b, c]| pts[a as usize].dot(pts[b as usize].cross(pts[c as usize])) / 6.0)
        .sum()
}

#[test]
fn icosphere_inside_box() {
    let centre = DVec3::new(0.1, -0.05, 0.02);
    let (sphere, tris) = icosphere(2, 0.5, centre);
    let body = surface_volume(&sphere, &tris).abs();
    // A refined icosphere is close to, and inside, the true ball.
    let ball = 4.0 / 3.0 * std::f64::consts::PI * 0.125;
    assert!(body < ball && body > 0.95 * ball, "icosphere volume {body}");

    let mut plc = Plc {
        points: box_corners(DVec3::splat(-1.0), DVec3::splat(1.0)),
        facets: box_facets(0, 1),
        holes: vec![centre],
        regions: vec![],
        point_sizes: vec![],
    };
    plc.points.extend(&sphere);
    plc.facets.extend(tris.iter().map(|t| Facet {
        polygons: vec![t.iter().map(|v| v + 8).collect()],
        holes: vec![],
        marker: 7,
    }));
    let t = TetGen.tetrahedralize(&plc, "pq1.6").unwrap();
    check_conforming(&t, None);
    let domain = 8.0 - body;
    assert_close(
        tet_volumes(&t).iter().sum(),
        domain,
        1e-11,
        "box minus body",
    );
    assert_close(enclosed_volume(&t, None), domain, 1e-11, "flux volume");
    let areas = area_by_marker(&t);
    let sphere_area: f64 = tris
        .iter()
        .map(|&[a, b, c]| {
            let p = |i: u32| sphere[i as usize];
            (p(b) - p(a)).cross(p(c) - p(a)).length() / 2.0
        })
        .sum();
    assert_close(areas[&7], sphere_area, 1e-11, "body surface area");
    // The body's triangles face into the body (outward from the fluid).
    for (f, m) in t.boundary_triangles.iter().zip(&t.boundary_markers) {
        if *m == 7 {
            let p = t.points[f[0] as usize];
            assert!(tri_normal(&t, *f).dot(p - centre) < 0.0);
        }
    }
}

/// NACA 0012 (closed trailing edge), `n` cosine-spaced stations per side, as a closed loop from
/// the trailing edge over the upper side to the leading edge and back.
fn naca0012(n: usize) -> Vec<(f64, f64)> {
    let half = |x: f64| {
        0.6 * (0.2969 * x.sqrt() - 0.1260 * x - 0.3516 * x * x + 0.2843 * x.powi(3)
            - 0.1036 * x.powi(4))
    };
    let x = |i: usize| (1.0 - (std::f64::consts::PI * i as f64 / n as f64).cos()) / 2.0;
    let mut loop_ = vec![];
    for i in (1..=n).rev() {
        loop_.push((x(i), half(x(i)).max(0.0)));
    }
    loop_.push((0.0, 0.0));
    for i in 1..n {
        loop_.push((x(i), -half(x(i))));
    }
    loop_
}

#[test]
fn naca0012_wing_spanning_a_box() {
    let section = naca0012(24);
    let m = section.len() as u32;
    // Shoelace area and perimeter of the section.
    let mut area = 0.0;
    let mut perimeter = 0.0;
    for i in 0..section.len() {
        let (x0, y0) = section[i];
        let (x1, y1) = section[(i + 1) % section.len()];
        area += (x0 * y1 - x1 * y0) / 2.0;
        perimeter += ((x1 - x0).powi(2) + (y1 - y0).powi(2)).sqrt();
    }
    let area = area.abs();
    assert!((area - 0.0821).abs() < 0.002, "NACA 0012 area {area}");

    let mut points = box_corners(DVec3::new(-1.0, -1.0, 0.0), DVec3::new(2.0, 1.0, 1.0));
    for z in [0.0, 1.0] {
        points.extend(section.iter().map(|&(x, y)| DVec3::new(x, y, z)));
    }
    let lo = |i: u32| 8 + i % m;
    let hi = |i: u32| 8 + m + i % m;
    let mut facets = box_facets(0, 1);
    // The z faces of the box have the section cut out: a second polygon and a hole point.
    for (k, level) in [(4usize, 0u32), (5, 1)] {
        let section_loop: Vec<u32> = (0..m).map(|i| 8 + level * m + i).collect();
        facets[k].polygons.push(section_loop);
        facets[k].holes.push(DVec3::new(0.5, 0.0, level as f64));
    }
    for i in 0..m {
        facets.push(quad(lo(i), lo(i + 1), hi(i + 1), hi(i), 7));
    }
    let plc = Plc {
        points,
        facets,
        holes: vec![DVec3::new(0.5, 0.0, 0.5)],
        regions: vec![],
        point_sizes: vec![],
    };
    // `M`: without it TetGen merges neighbouring wing facets that are coplanar within 0.1°
    // (same marker) and the merged facet no longer follows the input (volume off by 1e-7).
    let t = TetGen.tetrahedralize(&plc, "pq1.6M").unwrap();
    check_conforming(&t, None);
    let domain = 3.0 * 2.0 * 1.0 - area;
    assert_close(
        tet_volumes(&t).iter().sum(),
        domain,
        1e-11,
        "box minus wing",
    );
    assert_close(enclosed_volume(&t, None), domain, 1e-11, "flux volume");
    let areas = area_by_marker(&t);
    assert_close(areas[&7], perimeter, 1e-11, "wing surface area");
    assert_close(areas[&5], 6.0 - area, 1e-11, "bottom face minus section");
    assert_close(areas[&6], 6.0 - area, 1e-11, "top face minus section");
}

/// Two triangles inside the unit cube that cross: two edges of the upright one (in x = 0.5)
/// pierce the flat one (in z = 0.5) at (0.5, 0.4, 0.5) and (0.5, 0.6, 0.5).
///
/// (A vertex lying exactly inside another facet instead trips a live assert() in TetGen
/// 1.5.0's fillregion() and aborts the process; that is for the child-process issue.)
fn crossing_facets() -> Plc {
    let mut plc = unit_cube();
    plc.points.extend([
        DVec3::new(0.2, 0.2, 0.5),
        DVec3::new(0.8, 0.2, 0.5),
        DVec3::new(0.45, 0.8, 0.5),
        DVec3::new(0.5, 0.3, 0.2),
        DVec3::new(0.5, 0.7, 0.2),
        DVec3::new(0.5, 0.5, 0.8),
    ]);
    for tri in [[8, 9, 10], [11, 12, 13]] {
        plc.facets.push(Facet {
            polygons: vec![tri.to_vec()],
            holes: vec![],
            marker: 50,
        });
    }
    plc
}

/// Regression test: libtet 1.5.0's terminatetetgen() freed the mesh before throwing and
/// ~tetgenmesh() freed it again, killing the process with SIGSEGV on any TetGen error.
#[test]
fn failure_path_does_not_double_free() {
    for _ in 0..3 {
        let err = TetGen.tetrahedralize(&crossing_facets(), "p").unwrap_err();
        assert_eq!(err, KernelError::TetGen(TetGenFailure::SelfIntersection));
    }
    // The process and TetGen are fine afterwards.
    let t = TetGen.tetrahedralize(&unit_cube(), "pq1.4a0.05").unwrap();
    assert_close(
        tet_volumes(&t).iter().sum(),
        1.0,
        1e-12,
        "cube volume after failure",
    );
}

#[test]
fn concurrent_calls_agree() {
    let plc = unit_cube();
    let want = TetGen.tetrahedralize(&plc, "pq1.4a0.02").unwrap();
    std::thread::scope(|s| {
        let runs: Vec<_> = (0..2)
            .map(|_| s.spawn(|| TetGen.tetrahedralize(&plc, "pq1.4a0.02").unwrap()))
            .collect();
        for r in runs {
            assert_eq!(r.join().unwrap(), want);
        }
    });
}

#[test]
fn bad_input_is_invalid_input() {
    let invalid = |plc: &Plc, what: &str| match TetGen.tetrahedralize(plc, "p") {
        Err(KernelError::InvalidInput(msg)) => {
            assert!(
                msg.contains(what),
                "message {msg:?} should mention {what:?}"
            )
        }
        other => panic!("expected InvalidInput for {what}, got {other:?}"),
    };
    let mut plc = unit_cube();
    plc.facets[2].polygons[0][1] = 8;
    invalid(&plc, "refers to point 8");

    let mut plc = unit_cube();
    plc.points[3].y = f64::NAN;
    invalid(&plc, "point 3");

    let mut plc = unit_cube();
    plc.holes.push(DVec3::new(0.5, f64::INFINITY, 0.5));
    invalid(&plc, "hole 0");

    let mut plc = unit_cube();
    plc.facets[0].polygons.push(vec![]);
    invalid(&plc, "polygon 1 of facet 0 is empty");

    let mut plc = unit_cube();
    plc.facets.clear();
    invalid(&plc, "no facets");

    let mut plc = split_cube(0.0);
    plc.regions[1].attribute = f64::NAN;
    invalid(&plc, "region seed 1");
}

#[test]
fn bad_switches_are_rejected_clearly() {
    let plc = unit_cube();
    for (switches, what) in [
        ("pk", "'k' writes files"),
        ("pg", "'g' writes files"),
        ("-pq", "leading '-'"),
        ("ph", "prints help"),
        ("pV", "prints to the terminal"),
        ("pr", "needs input"),
        ("pR", "may remove points"),
        ("pb", "point sorting"),
        ("pf", "changes TetGen's output"),
        ("po2", "changes TetGen's output"),
        // TetGen reads no exponent after q: the 'e' is its edge-output switch.
        ("pq1.4e", "'e' changes TetGen's output"),
        ("pa1e", "is not a positive number"),
        ("pa0", "is not a positive number"),
        ("pa-1", "belongs to no switch"),
        ("pS1.5", "is not a count"),
        ("p q", "unknown switch ' '"),
        ("pé", "unknown switch"),
    ] {
        match TetGen.tetrahedralize(&plc, switches) {
            Err(KernelError::InvalidInput(msg)) => assert!(
                msg.contains(what) && msg.contains(switches),
                "{switches:?}: message {msg:?} should mention {what:?}"
            ),
            other => panic!("{switches:?}: expected InvalidInput, got {other:?}"),
        }
    }
    // The accepted grammar, parameters included, reaches TetGen intact.
    for ok in [
        "", "p", "pq", "pq1.2/18", "pa1e-2", "pYq1.4", "pT1e-9q", "pMO2/7", "pY/1S100",
    ] {
        let t = TetGen
            .tetrahedralize(&plc, ok)
            .unwrap_or_else(|e| panic!("{ok:?}: {e}"));
        assert_close(tet_volumes(&t).iter().sum(), 1.0, 1e-12, ok);
    }
}
