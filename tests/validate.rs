//! The invariant checker on meshes built here: structured grids and their splits, and
//! deliberately broken variants whose expected findings are derived by hand or by brute force.

mod common;

use std::collections::{BTreeMap, BTreeSet, HashMap};

use common::hex_grid::hex_nodes;
use glam::DVec3;
use overmend::mesh::validate::{validate, FindingKind, ValidationReport};
use overmend::mesh::{CellKind, Mesh, NO_MARKER};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use FindingKind::*;

// ---------------------------------------------------------------------------------------------
// Builders

fn pid(nx: usize, i: usize, j: usize) -> u32 {
    (j * (nx + 1) + i) as u32
}

fn grid_points(nx: usize, ny: usize, h: f64) -> Vec<DVec3> {
    let mut pts = Vec::new();
    for j in 0..=ny {
        for i in 0..=nx {
            pts.push(DVec3::new(i as f64 * h, j as f64 * h, 0.0));
        }
    }
    pts
}

/// Marks every cell edge lying on a side of the rectangle [0, w] × [0, hgt] with that
/// side's marker (bottom, right, top, left), oriented as its cell traverses it.
fn add_rect_boundary(m: &mut Mesh, w: f64, hgt: f64) {
    let sides = ["bottom", "right", "top", "left"];
    let ids: Vec<u32> = sides.iter().map(|s| m.marker_index(s, 1)).collect();
    let on = |p: DVec3, s: usize| match s {
        0 => p.y == 0.0,
        1 => p.x == w,
        2 => p.y == hgt,
        _ => p.x == 0.0,
    };
    let mut edges = Vec::new();
    for c in 0..m.cells.len() {
        let n = m.cells.nodes(c);
        for k in 0..n.len() {
            let (a, b) = (n[k], n[(k + 1) % n.len()]);
            for s in 0..4 {
                if on(m.points[a as usize], s) && on(m.points[b as usize], s) {
                    edges.push(([a, b], ids[s]));
                }
            }
        }
    }
    for (e, mk) in edges {
        m.push_boundary(CellKind::Line, &e, mk);
    }
}

fn quad_grid(nx: usize, ny: usize, h: f64) -> Mesh {
    let mut m = Mesh::new(2);
    m.points = grid_points(nx, ny, h);
    for j in 0..ny {
        for i in 0..nx {
            let q = [
                pid(nx, i, j),
                pid(nx, i + 1, j),
                pid(nx, i + 1, j + 1),
                pid(nx, i, j + 1),
            ];
            m.push_cell(CellKind::Quad, &q, NO_MARKER);
        }
    }
    add_rect_boundary(&mut m, nx as f64 * h, ny as f64 * h);
    m
}

/// Each quad split along a random diagonal.
fn tri_grid(nx: usize, ny: usize, h: f64, rng: &mut ChaCha8Rng) -> Mesh {
    let mut m = Mesh::new(2);
    m.points = grid_points(nx, ny, h);
    for j in 0..ny {
        for i in 0..nx {
            let (a, b, c, d) = (
                pid(nx, i, j),
                pid(nx, i + 1, j),
                pid(nx, i + 1, j + 1),
                pid(nx, i, j + 1),
            );
            if rng.gen_bool(0.5) {
                m.push_cell(CellKind::Triangle, &[a, b, c], NO_MARKER);
                m.push_cell(CellKind::Triangle, &[a, c, d], NO_MARKER);
            } else {
                m.push_cell(CellKind::Triangle, &[a, b, d], NO_MARKER);
                m.push_cell(CellKind::Triangle, &[b, c, d], NO_MARKER);
            }
        }
    }
    add_rect_boundary(&mut m, nx as f64 * h, ny as f64 * h);
    m
}

fn square(m: &mut Mesh, x0: f64, y0: f64) {
    let base = m.points.len() as u32;
    for (x, y) in [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)] {
        m.points.push(DVec3::new(x0 + x, y0 + y, 0.0));
    }
    m.push_cell(
        CellKind::Quad,
        &[base, base + 1, base + 2, base + 3],
        NO_MARKER,
    );
}

/// Drops points no cell uses, renumbering cells and boundary elements.
fn compact(m: &mut Mesh) {
    let mut used = vec![false; m.points.len()];
    for &v in m.cells.flat_nodes() {
        used[v as usize] = true;
    }
    let mut map = vec![u32::MAX; m.points.len()];
    let mut pts = Vec::new();
    for (i, p) in m.points.iter().enumerate() {
        if used[i] {
            map[i] = pts.len() as u32;
            pts.push(*p);
        }
    }
    m.points = pts;
    m.cells.remap_nodes(|v| map[v as usize]);
    m.boundary.remap_nodes(|v| map[v as usize]);
}

fn kinds(r: &ValidationReport) -> Vec<FindingKind> {
    r.findings.iter().map(|f| f.kind).collect()
}

fn flip(m: &mut Mesh, c: usize) {
    let kind = m.cells.kind(c);
    let mut nodes = m.cells.nodes(c).to_vec();
    match kind {
        CellKind::Tetra => nodes.swap(1, 2),
        CellKind::Hexahedron => nodes.rotate_left(4),
        CellKind::Prism => nodes.rotate_left(3),
        _ => nodes.reverse(),
    }
    set_cell(m, c, kind, &nodes);
}

/// Rebuilds the cell arrays with cell `c` replaced.
fn set_cell(m: &mut Mesh, c: usize, kind: CellKind, nodes: &[u32]) {
    let mut cells = overmend::mesh::Cells::new();
    for i in 0..m.cells.len() {
        if i == c {
            cells.push(kind, nodes);
        } else {
            cells.push(m.cells.kind(i), m.cells.nodes(i));
        }
    }
    m.cells = cells;
}

/// Brute force: for each unordered facet (sorted vertex set), the cells using it and the
/// direction flag each traverses it with.
fn facet_users(m: &Mesh) -> BTreeMap<Vec<u32>, Vec<(usize, Vec<u32>)>> {
    let mut map: BTreeMap<Vec<u32>, Vec<(usize, Vec<u32>)>> = BTreeMap::new();
    for c in 0..m.cells.len() {
        let n = m.cells.nodes(c);
        let facets: Vec<Vec<u32>> = if m.dim == 2 {
            (0..n.len())
                .map(|k| vec![n[k], n[(k + 1) % n.len()]])
                .collect()
        } else {
            m.cells
                .kind(c)
                .faces()
                .iter()
                .map(|f| f.iter().map(|&l| n[l]).collect())
                .collect()
        };
        for f in facets {
            let mut k = f.clone();
            k.sort();
            map.entry(k).or_default().push((c, f));
        }
    }
    map
}

/// Cells sharing an interior facet with `c`.
fn neighbours(m: &Mesh, c: usize) -> Vec<usize> {
    let mut out: Vec<usize> = facet_users(m)
        .values()
        .filter(|u| u.len() == 2 && u.iter().any(|x| x.0 == c))
        .flat_map(|u| u.iter().map(|x| x.0))
        .filter(|&x| x != c)
        .collect();
    out.sort();
    out
}

/// Asserts that flipping cell `c` of the valid mesh `m` yields exactly: one Inverted naming
/// `c`, one OrientationMismatch per neighbour naming the pair, and (2D) OpenBoundary findings
/// only at vertices of `c`, present exactly when `c` has a boundary edge.
fn assert_flip_detected(m: &Mesh, c: usize) {
    let nbrs = neighbours(m, c);
    let users = facet_users(m);
    let has_boundary_facet = users.values().any(|u| u.len() == 1 && u[0].0 == c);
    let mut f = m.clone();
    flip(&mut f, c);
    let r = validate(&f);
    let inv: Vec<_> = r.of_kind(Inverted).collect();
    assert_eq!(inv.len(), 1, "{:#?}", r.findings);
    assert_eq!(inv[0].cells, vec![c]);
    let mut om: Vec<Vec<usize>> = r
        .of_kind(OrientationMismatch)
        .map(|x| x.cells.clone())
        .collect();
    om.sort();
    let mut expect: Vec<Vec<usize>> = nbrs
        .iter()
        .map(|&n| {
            let mut v = vec![c, n];
            v.sort();
            v
        })
        .collect();
    expect.sort();
    assert_eq!(om, expect);
    let verts: BTreeSet<usize> = m.cells.nodes(c).iter().map(|&v| v as usize).collect();
    let open: Vec<_> = r.of_kind(OpenBoundary).collect();
    if m.dim == 2 && has_boundary_facet {
        assert!(!open.is_empty());
    } else {
        assert!(open.is_empty(), "{open:#?}");
    }
    for o in &open {
        assert!(o.points.iter().all(|p| verts.contains(p)));
    }
    let others = r
        .findings
        .iter()
        .filter(|x| !matches!(x.kind, Inverted | OrientationMismatch | OpenBoundary))
        .count();
    assert_eq!(others, 0, "{:#?}", r.findings);
}

fn assert_close(a: f64, b: f64) {
    assert!((a - b).abs() <= 1e-9 * b.abs().max(1.0), "{a} vs {b}");
}

// ---------------------------------------------------------------------------------------------
// 2D: valid meshes

#[test]
fn quad_grid_is_valid() {
    let (nx, ny, h) = (7, 5, 0.5);
    let m = quad_grid(nx, ny, h);
    let r = validate(&m);
    assert!(r.is_valid(), "{:#?}", r.findings);
    assert_eq!(r.regions, 1);
    assert_close(m.total_measure(), 3.5 * 2.5);
    assert_eq!(r.loops.len(), 1);
    let l = &r.loops[0];
    assert!(l.outer);
    assert_close(l.signed_area, 3.5 * 2.5);
    assert_eq!(l.points.len(), 2 * (nx + ny));
    assert_eq!(l.points[0], 0);
    assert_eq!(l.markers, ["bottom", "right", "top", "left"]);
    assert_eq!(l.region, 0);
    assert_eq!(r.boundary_facets, 2 * (nx + ny));
    assert_eq!(r.unmarked_boundary_facets, 0);
    assert!(r.pinch_points.is_empty());
    // Brute force agrees that every edge has one or two cells, two exactly off the boundary.
    let users = facet_users(&m);
    assert_eq!(
        users.values().filter(|u| u.len() == 1).count(),
        r.boundary_facets
    );
    assert!(users.values().all(|u| u.len() <= 2));
}

#[test]
fn triangulated_grid_is_valid() {
    for seed in 0..4 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (nx, ny, h) = (9, 6, 0.25);
        let m = tri_grid(nx, ny, h, &mut rng);
        let r = validate(&m);
        assert!(r.is_valid(), "{:#?}", r.findings);
        assert_eq!(r.regions, 1);
        assert_close(m.total_measure(), 9.0 * 6.0 * h * h);
        assert_eq!(r.loops.len(), 1);
        assert!(r.loops[0].outer);
        assert_close(r.loops[0].signed_area, 9.0 * 6.0 * h * h);
        assert_eq!(r.boundary_facets, 2 * (nx + ny));
    }
}

#[test]
fn unmarked_boundary_edges_are_counted_not_reported() {
    let mut m = quad_grid(3, 3, 1.0);
    let keep = m.boundary.retain_indices(|i| i % 2 == 0);
    m.boundary_marker = keep.iter().map(|&i| m.boundary_marker[i]).collect();
    let r = validate(&m);
    assert!(r.is_valid());
    assert_eq!(r.boundary_facets, 12);
    assert_eq!(r.unmarked_boundary_facets, 6);
}

// ---------------------------------------------------------------------------------------------
// 2D: flipped cells

#[test]
fn flipped_interior_quad_is_inverted_with_four_mismatches() {
    let (nx, ny) = (5, 4);
    let m = quad_grid(nx, ny, 1.0);
    let c = 2 * nx + 2; // cell (2, 2)
    let mut f = m.clone();
    flip(&mut f, c);
    let r = validate(&f);
    assert_eq!(
        kinds(&r),
        [
            Inverted,
            OrientationMismatch,
            OrientationMismatch,
            OrientationMismatch,
            OrientationMismatch
        ]
    );
    assert_eq!(r.findings[0].cells, [c]);
    let mut pairs: Vec<Vec<usize>> = r.findings[1..].iter().map(|f| f.cells.clone()).collect();
    pairs.sort();
    let mut want = vec![
        vec![c - nx, c],
        vec![c - 1, c],
        vec![c, c + 1],
        vec![c, c + nx],
    ];
    want.sort();
    assert_eq!(pairs, want);
    // The interior flip leaves the outer boundary intact.
    assert_eq!(r.loops.len(), 1);
    assert_eq!(r.regions, 1);
}

#[test]
fn flipped_corner_quad_opens_the_boundary() {
    let (nx, ny) = (4, 3);
    let m = quad_grid(nx, ny, 1.0);
    let mut f = m.clone();
    flip(&mut f, 0);
    let r = validate(&f);
    assert_eq!(
        kinds(&r),
        [
            Inverted,
            OrientationMismatch,
            OrientationMismatch,
            OpenBoundary,
            OpenBoundary
        ]
    );
    assert_eq!(r.findings[0].cells, [0]);
    assert_eq!(r.findings[1].cells, [0, 1]);
    assert_eq!(r.findings[2].cells, [0, nx]);
    // Reversed edges 0→1 and 5→0: point 1 gets two outgoing, point 5 two incoming edges.
    assert_eq!(r.findings[3].points, [1]);
    assert_eq!(r.findings[4].points, [nx + 1]);
}

#[test]
fn flipped_triangles_are_found_everywhere() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let m = tri_grid(4, 3, 1.0, &mut rng);
    for c in 0..m.cells.len() {
        assert_flip_detected(&m, c);
    }
}

#[test]
fn twisted_and_degenerate_2d_cells() {
    let mut m = Mesh::new(2);
    m.points = vec![
        DVec3::new(0.0, 0.0, 0.0),
        DVec3::new(2.0, 0.0, 0.0),
        DVec3::new(0.0, 1.0, 0.0),
        DVec3::new(2.0, 1.5, 0.0),
        DVec3::new(4.0, 0.0, 0.0),
        DVec3::new(1.0, 0.3, 0.0),
    ];
    m.push_cell(CellKind::Quad, &[0, 1, 2, 3], NO_MARKER); // bow tie
    m.push_cell(CellKind::Triangle, &[0, 1, 4], NO_MARKER); // collinear
    m.push_cell(CellKind::Quad, &[0, 1, 3, 5], NO_MARKER); // arrowhead: concave but valid
    let r = validate(&m);
    let cell_findings: Vec<(FindingKind, Vec<usize>)> = r
        .findings
        .iter()
        .filter(|f| matches!(f.kind, Inverted | Degenerate))
        .map(|f| (f.kind, f.cells.clone()))
        .collect();
    assert_eq!(cell_findings, [(Inverted, vec![0]), (Degenerate, vec![1])]);
    assert!(r.findings[0].message.contains("twisted"));
}

// ---------------------------------------------------------------------------------------------
// 2D: conformity defects

#[test]
fn hanging_node_is_named() {
    let (nx, ny) = (4, 3);
    let mut m = quad_grid(nx, ny, 1.0);
    // Split the left edge of cell B = (2, 1) at P, on B's side only: B becomes three
    // triangles fanned from P, while A = (1, 1) keeps the whole edge.
    let b = nx + 2;
    let a = nx + 1;
    let (b0, b1, b2, b3) = (pid(nx, 2, 1), pid(nx, 3, 1), pid(nx, 3, 2), pid(nx, 2, 2));
    let p = m.points.len() as u32;
    m.points.push(DVec3::new(2.0, 1.5, 0.0));
    let keep = m.cells.retain_indices(|i| i != b);
    m.cell_marker = keep.iter().map(|_| NO_MARKER).collect();
    m.push_cell(CellKind::Triangle, &[b0, b1, p], NO_MARKER);
    m.push_cell(CellKind::Triangle, &[p, b1, b2], NO_MARKER);
    m.push_cell(CellKind::Triangle, &[p, b2, b3], NO_MARKER);
    assert_close(m.total_measure(), (nx * ny) as f64);
    let r = validate(&m);
    assert_eq!(kinds(&r), [HangingNode]);
    assert_eq!(r.findings[0].points, [p as usize]);
    assert_eq!(r.findings[0].cells, [a]);
    // The unshared edges bound a zero-area slit inside the outer loop.
    assert_eq!(r.loops.len(), 2);
    assert!(r.loops[0].outer && !r.loops[1].outer);
    assert_eq!(r.loops[1].points, [b0 as usize, b3 as usize, p as usize]);
    assert!(r.loops[1].signed_area.abs() < 1e-12);
    assert_eq!(r.regions, 1);
}

#[test]
fn duplicate_points_unused_and_used() {
    let nx = 4;
    let m = quad_grid(nx, 4, 1.0);
    let p = pid(nx, 2, 2);
    let near = m.points[p as usize] + DVec3::new(1e-13, -1e-13, 0.0);

    let mut unused = m.clone();
    unused.points.push(near);
    let q = unused.points.len() - 1;
    let r = validate(&unused);
    assert_eq!(kinds(&r), [DuplicatePoint, UnusedPoint]);
    assert_eq!(r.findings[0].points, [p as usize, q]);
    assert_eq!(r.findings[1].points, [q]);

    // Cell (2, 2) takes the copy: the mesh is cut along the two edges at P.
    let mut used = unused.clone();
    let c = 2 * nx + 2;
    let nodes: Vec<u32> = used
        .cells
        .nodes(c)
        .iter()
        .map(|&v| if v == p { q as u32 } else { v })
        .collect();
    set_cell(&mut used, c, CellKind::Quad, &nodes);
    let r = validate(&used);
    assert_eq!(kinds(&r), [DuplicatePoint]);
    assert_eq!(r.findings[0].points, [p as usize, q]);
    assert_eq!(r.loops.len(), 2);
    assert!(r.loops[1].signed_area.abs() < 1e-12);
}

#[test]
fn edge_of_three_triangles_is_non_manifold() {
    let mut m = Mesh::new(2);
    m.points = vec![
        DVec3::new(0.0, 0.0, 0.0),
        DVec3::new(1.0, 0.0, 0.0),
        DVec3::new(0.5, 1.0, 0.0),
        DVec3::new(0.5, -1.0, 0.0),
        DVec3::new(0.5, 2.0, 0.0),
    ];
    m.push_cell(CellKind::Triangle, &[0, 1, 2], NO_MARKER);
    m.push_cell(CellKind::Triangle, &[1, 0, 3], NO_MARKER);
    m.push_cell(CellKind::Triangle, &[0, 1, 4], NO_MARKER);
    let r = validate(&m);
    assert_eq!(kinds(&r), [NonManifold, OpenBoundary, OpenBoundary]);
    assert_eq!(r.findings[0].cells, [0, 1, 2]);
    assert_eq!(r.findings[0].points, [0, 1]);
    assert_eq!(r.findings[1].points, [0]);
    assert_eq!(r.findings[2].points, [1]);
    assert_eq!(r.regions, 1);
}

/// Random triangles on a small lattice: the checker's NonManifold / OrientationMismatch
/// findings and region count agree with an O(n²) brute force.
#[test]
fn conformity_matches_brute_force_on_random_soup() {
    for seed in 0..20 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut m = Mesh::new(2);
        m.points = grid_points(3, 3, 1.0);
        let ncell = rng.gen_range(3..25);
        while m.cells.len() < ncell {
            let t: [u32; 3] = [
                rng.gen_range(0..16),
                rng.gen_range(0..16),
                rng.gen_range(0..16),
            ];
            if t[0] != t[1] && t[1] != t[2] && t[0] != t[2] {
                m.push_cell(CellKind::Triangle, &t, NO_MARKER);
            }
        }
        let r = validate(&m);
        let n = m.cells.len();
        let edges = |c: usize| {
            let t = m.cells.nodes(c);
            (0..3).map(move |k| (t[k], t[(k + 1) % 3]))
        };
        let mut non_manifold = BTreeSet::new();
        let mut mismatch = BTreeSet::new();
        let mut adj = vec![vec![]; n];
        for a in 0..n {
            for (u, v) in edges(a) {
                let key = (u.min(v), u.max(v));
                let users: Vec<(usize, bool)> = (0..n)
                    .flat_map(|b| edges(b).map(move |(x, y)| (b, x, y)))
                    .filter(|&(_, x, y)| (x.min(y), x.max(y)) == key)
                    .map(|(b, x, _)| (b, x == key.0))
                    .collect();
                let cells: Vec<usize> = users.iter().map(|x| x.0).collect();
                if users.len() >= 3 {
                    non_manifold.insert(cells.clone());
                } else if users.len() == 2 && users[0].1 == users[1].1 {
                    mismatch.insert(cells.clone());
                }
                for &b in &cells {
                    if b != a {
                        adj[a].push(b);
                    }
                }
            }
        }
        let mut seen = vec![false; n];
        let mut regions = 0;
        for s in 0..n {
            if !seen[s] {
                regions += 1;
                let mut stack = vec![s];
                seen[s] = true;
                while let Some(x) = stack.pop() {
                    for &y in &adj[x] {
                        if !seen[y] {
                            seen[y] = true;
                            stack.push(y);
                        }
                    }
                }
            }
        }
        let got_nm: BTreeSet<Vec<usize>> =
            r.of_kind(NonManifold).map(|f| f.cells.clone()).collect();
        let got_om: BTreeSet<Vec<usize>> = r
            .of_kind(OrientationMismatch)
            .map(|f| f.cells.clone())
            .collect();
        assert_eq!(got_nm, non_manifold, "seed {seed}");
        assert_eq!(got_om, mismatch, "seed {seed}");
        assert_eq!(r.regions, regions, "seed {seed}");
    }
}

// ---------------------------------------------------------------------------------------------
// 2D: loops and regions

#[test]
fn hole_gives_outer_and_inner_loop() {
    let n = 4;
    let mut m = quad_grid(n, n, 1.0);
    let hole = |c: usize| (1..3).contains(&(c % n)) && (1..3).contains(&(c / n));
    let keep = m.cells.retain_indices(|c| !hole(c));
    m.cell_marker = vec![NO_MARKER; keep.len()];
    let wall = m.marker_index("wall", 1);
    for c in 0..m.cells.len() {
        let nodes = m.cells.nodes(c).to_vec();
        for k in 0..4 {
            let (a, b) = (nodes[k], nodes[(k + 1) % 4]);
            let inner = |v: u32| {
                let p = m.points[v as usize];
                (1.0..=3.0).contains(&p.x) && (1.0..=3.0).contains(&p.y)
            };
            if inner(a) && inner(b) {
                m.push_boundary(CellKind::Line, &[a, b], wall);
            }
        }
    }
    let r = validate(&m);
    assert_eq!(kinds(&r), [UnusedPoint]);
    assert_eq!(r.findings[0].points, [pid(n, 2, 2) as usize]);
    compact(&mut m);
    let r = validate(&m);
    assert!(r.is_valid(), "{:#?}", r.findings);
    assert_close(m.total_measure(), 12.0);
    assert_eq!(r.regions, 1);
    assert_eq!(r.loops.len(), 2);
    assert!(r.loops[0].outer);
    assert_close(r.loops[0].signed_area, 16.0);
    assert_eq!(r.loops[0].markers, ["bottom", "right", "top", "left"]);
    assert!(!r.loops[1].outer);
    assert_close(r.loops[1].signed_area, -4.0);
    assert_eq!(r.loops[1].markers, ["wall"]);
    assert_eq!(r.loops[1].points.len(), 8);
    assert_eq!(r.unmarked_boundary_facets, 0);
}

#[test]
fn disjoint_squares_are_two_regions() {
    let mut m = Mesh::new(2);
    square(&mut m, 0.0, 0.0);
    square(&mut m, 3.0, 0.5);
    let r = validate(&m);
    assert!(r.is_valid(), "{:#?}", r.findings);
    assert_eq!(r.regions, 2);
    assert_eq!(r.loops.len(), 2);
    for (k, l) in r.loops.iter().enumerate() {
        assert!(l.outer);
        assert_eq!(l.region, k);
        assert_close(l.signed_area, 1.0);
    }
}

#[test]
fn squares_touching_at_a_corner_pinch() {
    let mut m = Mesh::new(2);
    m.points = vec![
        DVec3::new(0.0, 0.0, 0.0),
        DVec3::new(1.0, 0.0, 0.0),
        DVec3::new(1.0, 1.0, 0.0),
        DVec3::new(0.0, 1.0, 0.0),
        DVec3::new(2.0, 1.0, 0.0),
        DVec3::new(2.0, 2.0, 0.0),
        DVec3::new(1.0, 2.0, 0.0),
    ];
    m.push_cell(CellKind::Quad, &[0, 1, 2, 3], NO_MARKER);
    m.push_cell(CellKind::Quad, &[2, 4, 5, 6], NO_MARKER);
    let r = validate(&m);
    assert!(r.is_valid(), "{:#?}", r.findings);
    assert_eq!(r.regions, 2);
    assert_eq!(r.pinch_points, [2]);
    assert_eq!(r.loops.len(), 2);
    assert_eq!(r.loops[0].points, [0, 1, 2, 3]);
    assert_eq!(r.loops[1].points, [2, 4, 5, 6]);
    assert!(r
        .loops
        .iter()
        .all(|l| l.outer && (l.signed_area - 1.0).abs() < 1e-12));
}

#[test]
fn hole_touching_the_outer_boundary_merges_into_it() {
    // 3×3 grid without the corner cell (0, 0) and the centre cell (1, 1): they touch at
    // point (1, 1), a pinch; the boundary is one loop.
    let n = 3;
    let mut m = quad_grid(n, n, 1.0);
    m.boundary = Default::default();
    m.boundary_marker.clear();
    let keep = m.cells.retain_indices(|c| c != 0 && c != 4);
    m.cell_marker = vec![NO_MARKER; keep.len()];
    compact(&mut m); // drops point (0, 0): ids shift down by one
    let r = validate(&m);
    assert!(r.is_valid(), "{:#?}", r.findings);
    assert_eq!(r.pinch_points, [pid(n, 1, 1) as usize - 1]);
    assert_eq!(r.loops.len(), 1);
    assert!(r.loops[0].outer);
    assert_close(r.loops[0].signed_area, 7.0);
    assert_eq!(r.loops[0].points.len(), 16);
    assert_eq!(r.regions, 1);
}

#[test]
fn boundary_elements_off_the_boundary_mismatch() {
    let nx = 3;
    let mut m = quad_grid(nx, 3, 1.0);
    let w = m.marker_index("wall", 1);
    let nb = m.boundary.len();
    // Interior edge between cells 4 and 5, and a diagonal no cell has.
    m.push_boundary(CellKind::Line, &[pid(nx, 2, 1), pid(nx, 2, 2)], w);
    m.push_boundary(CellKind::Line, &[pid(nx, 0, 0), pid(nx, 1, 1)], w);
    let r = validate(&m);
    assert_eq!(kinds(&r), [BoundaryMismatch, BoundaryMismatch]);
    assert_eq!(r.findings[0].boundary, [nb]);
    assert_eq!(r.findings[0].cells, [4, 5]);
    assert!(r.findings[0].message.contains("inside the domain"));
    assert_eq!(r.findings[1].boundary, [nb + 1]);
    assert!(r.findings[1].cells.is_empty());
    assert!(r.findings[1].message.contains("'wall'"));
}

#[test]
fn bad_cells_and_points_are_reported_and_excluded() {
    let mut m = quad_grid(2, 1, 1.0);
    let p = m.points.len() as u32;
    m.points.push(DVec3::new(f64::NAN, 0.0, 0.0));
    m.points.push(DVec3::new(5.0, 5.0, 0.5));
    m.push_cell(CellKind::Triangle, &[0, 1, 2, 3], NO_MARKER); // 4 vertices
    m.push_cell(CellKind::Quad, &[0, 1, 1, 3], NO_MARKER); // repeated
    m.push_cell(CellKind::Polygon, &[0, 1], NO_MARKER); // 2 vertices
    m.push_cell(CellKind::Tetra, &[0, 1, 2, 3], NO_MARKER); // 3D in 2D
    m.push_cell(CellKind::Triangle, &[0, 1, p], NO_MARKER); // NaN point: no geometry
    m.push_cell(CellKind::Triangle, &[0, 1, p + 1], NO_MARKER); // off-plane point
    let r = validate(&m);
    let bad: Vec<Vec<usize>> = r.of_kind(BadCell).map(|f| f.cells.clone()).collect();
    assert_eq!(bad, [vec![2], vec![3], vec![4], vec![5]]);
    let bp: Vec<Vec<usize>> = r.of_kind(BadPoint).map(|f| f.points.clone()).collect();
    assert_eq!(bp, [vec![p as usize], vec![p as usize + 1]]);
    assert_eq!(
        r.of_kind(Inverted).count() + r.of_kind(Degenerate).count(),
        0
    );
}

#[test]
fn inconsistent_mesh_stops_early() {
    let mut m = quad_grid(2, 2, 1.0);
    m.push_cell(CellKind::Triangle, &[0, 1, 99], NO_MARKER);
    let r = validate(&m);
    assert_eq!(kinds(&r), [Inconsistent]);
    assert!(r.findings[0].message.contains("99"));
    assert_eq!(r.regions, 0);
}

// ---------------------------------------------------------------------------------------------
// 3D

fn hex_grid_points(nx: usize, ny: usize, nz: usize) -> Vec<DVec3> {
    let mut pts = Vec::new();
    for k in 0..=nz {
        for j in 0..=ny {
            for i in 0..=nx {
                pts.push(DVec3::new(i as f64, j as f64, k as f64));
            }
        }
    }
    pts
}

/// Every cell face lying on a side of the box [0, size] gets that side's marker.
fn add_box_boundary(m: &mut Mesh, size: DVec3) {
    let names = ["xmin", "xmax", "ymin", "ymax", "zmin", "zmax"];
    let ids: Vec<u32> = names.iter().map(|s| m.marker_index(s, 2)).collect();
    let mut faces = Vec::new();
    for c in 0..m.cells.len() {
        let n = m.cells.nodes(c);
        for f in m.cells.kind(c).faces() {
            let vs: Vec<u32> = f.iter().map(|&l| n[l]).collect();
            for s in 0..6 {
                let (axis, val) = (s / 2, if s % 2 == 0 { 0.0 } else { size[s / 2] });
                if vs.iter().all(|&v| m.points[v as usize][axis] == val) {
                    let kind = if vs.len() == 3 {
                        CellKind::Triangle
                    } else {
                        CellKind::Quad
                    };
                    faces.push((kind, vs.clone(), ids[s]));
                }
            }
        }
    }
    for (k, vs, id) in faces {
        m.push_boundary(k, &vs, id);
    }
}

const TETS6: [[usize; 4]; 6] = [
    [0, 1, 2, 6],
    [0, 2, 3, 6],
    [0, 3, 7, 6],
    [0, 7, 4, 6],
    [0, 4, 5, 6],
    [0, 5, 1, 6],
];

#[derive(Clone, Copy)]
enum Split {
    Hex,
    Tets,
    Prisms,
    PyramidsAndTets,
}

fn box_mesh(nx: usize, ny: usize, nz: usize, split: Split) -> Mesh {
    let mut m = Mesh::new(3);
    m.points = hex_grid_points(nx, ny, nz);
    let size = DVec3::new(nx as f64, ny as f64, nz as f64);
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                let h = hex_nodes(nx, ny, i, j, k);
                match split {
                    Split::Hex => m.push_cell(CellKind::Hexahedron, &h, NO_MARKER),
                    Split::Tets => {
                        for t in TETS6 {
                            m.push_cell(CellKind::Tetra, &t.map(|l| h[l]), NO_MARKER);
                        }
                    }
                    Split::Prisms => {
                        for p in [[0, 1, 2, 4, 5, 6], [0, 2, 3, 4, 6, 7]] {
                            m.push_cell(CellKind::Prism, &p.map(|l| h[l]), NO_MARKER);
                        }
                    }
                    Split::PyramidsAndTets => {
                        let c = m.points.len() as u32;
                        m.points
                            .push(DVec3::new(i as f64 + 0.5, j as f64 + 0.5, k as f64 + 0.5));
                        for f in CellKind::Hexahedron.faces() {
                            // Outward face reversed: the base turns counter-clockwise seen
                            // from the apex.
                            let b = [h[f[0]], h[f[3]], h[f[2]], h[f[1]]];
                            let on_box = (0..3).any(|a| {
                                let v = m.points[b[0] as usize][a];
                                (v == 0.0 || v == size[a])
                                    && b.iter().all(|&x| m.points[x as usize][a] == v)
                            });
                            if on_box {
                                m.push_cell(CellKind::Tetra, &[b[0], b[1], b[2], c], NO_MARKER);
                                m.push_cell(CellKind::Tetra, &[b[0], b[2], b[3], c], NO_MARKER);
                            } else {
                                m.push_cell(
                                    CellKind::Pyramid,
                                    &[b[0], b[1], b[2], b[3], c],
                                    NO_MARKER,
                                );
                            }
                        }
                    }
                }
            }
        }
    }
    add_box_boundary(&mut m, size);
    m
}

#[test]
fn box_meshes_are_valid() {
    let (nx, ny, nz) = (4, 3, 2);
    for split in [
        Split::Hex,
        Split::Tets,
        Split::Prisms,
        Split::PyramidsAndTets,
    ] {
        let m = box_mesh(nx, ny, nz, split);
        let r = validate(&m);
        assert!(r.is_valid(), "{:#?}", r.findings);
        assert_eq!(r.regions, 1);
        assert!(r.loops.is_empty());
        assert_close(m.total_measure(), (nx * ny * nz) as f64);
        assert_eq!(r.unmarked_boundary_facets, 0);
        assert_eq!(r.boundary_facets, m.boundary.len());
        let per_square = match split {
            Split::Hex | Split::Prisms => 1,
            _ => 2,
        };
        // Prisms keep quads on the sides but split the top and bottom.
        let expect = if let Split::Prisms = split {
            2 * (nx * nz + ny * nz) + 2 * 2 * nx * ny
        } else {
            per_square * 2 * (nx * ny + ny * nz + nx * nz)
        };
        assert_eq!(r.boundary_facets, expect);
    }
    let kinds: BTreeSet<CellKind> = box_mesh(2, 2, 2, Split::PyramidsAndTets)
        .cells
        .kinds()
        .iter()
        .copied()
        .collect();
    assert_eq!(kinds, BTreeSet::from([CellKind::Tetra, CellKind::Pyramid]));
}

#[test]
fn flipped_solids_are_found() {
    for split in [
        Split::Hex,
        Split::Tets,
        Split::Prisms,
        Split::PyramidsAndTets,
    ] {
        let m = box_mesh(3, 3, 3, split);
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for _ in 0..6 {
            let c = rng.gen_range(0..m.cells.len());
            if m.cells.kind(c) == CellKind::Pyramid {
                // A pyramid has no simple mirror of its node list; move its apex through
                // the base instead.
                let mut f = m.clone();
                let n = f.cells.nodes(c).to_vec();
                let base: DVec3 = n[..4].iter().map(|&v| f.points[v as usize]).sum::<DVec3>() / 4.0;
                let apex = f.points[n[4] as usize];
                let q = f.points.len() as u32;
                f.points.push(base * 2.0 - apex);
                set_cell(&mut f, c, CellKind::Pyramid, &[n[0], n[1], n[2], n[3], q]);
                let r = validate(&f);
                let inv: Vec<_> = r.of_kind(Inverted).map(|x| x.cells.clone()).collect();
                assert_eq!(inv, [vec![c]]);
            } else {
                assert_flip_detected(&m, c);
            }
        }
    }
}

#[test]
fn twisted_hex_is_inverted_and_flat_prism_degenerate() {
    let mut m = box_mesh(1, 1, 1, Split::Hex);
    m.boundary = Default::default();
    m.boundary_marker.clear();
    // Pull corner 6 back past the centre: the corner at 6 turns inside out while the total
    // volume stays positive.
    m.points[6] = DVec3::new(0.3, 0.3, 0.3);
    assert!(m.total_measure() > 0.0);
    let r = validate(&m);
    assert_eq!(kinds(&r), [Inverted]);
    assert!(r.findings[0].message.contains("twisted"));
    assert!(r.findings[0].points.contains(&6));

    let mut p = Mesh::new(3);
    p.points = vec![
        DVec3::new(0.0, 0.0, 0.0),
        DVec3::new(1.0, 0.0, 0.0),
        DVec3::new(0.0, 1.0, 0.0),
        DVec3::new(0.0, 0.0, 0.0),
        DVec3::new(1.0, 0.0, 0.0),
        DVec3::new(0.0, 1.0, 0.0),
    ];
    p.push_cell(CellKind::Prism, &[0, 1, 2, 3, 4, 5], NO_MARKER);
    let r = validate(&p);
    assert_eq!(
        kinds(&r),
        [Degenerate, DuplicatePoint, DuplicatePoint, DuplicatePoint]
    );
}

#[test]
fn quad_face_against_two_triangles_is_non_conformal() {
    // Two stacked hexes; the lower one is cut into two prisms, so its top face is two
    // triangles under the upper hex's single quad.
    let mut m = Mesh::new(3);
    m.points = hex_grid_points(1, 1, 2);
    let lo = hex_nodes(1, 1, 0, 0, 0);
    let hi = hex_nodes(1, 1, 0, 0, 1);
    for p in [[0, 1, 2, 4, 5, 6], [0, 2, 3, 4, 6, 7]] {
        m.push_cell(CellKind::Prism, &p.map(|l| lo[l]), NO_MARKER);
    }
    m.push_cell(CellKind::Hexahedron, &hi, NO_MARKER);
    let r = validate(&m);
    assert_eq!(kinds(&r), [NonConformal]);
    assert_eq!(r.findings[0].cells, [0, 1, 2]);
    let mut pts = hi[..4].iter().map(|&v| v as usize).collect::<Vec<_>>();
    pts.sort();
    assert_eq!(r.findings[0].points, pts);
    assert_eq!(r.regions, 2);
    assert_close(m.total_measure(), 2.0);
}

#[test]
fn mismatched_diagonals_are_non_conformal() {
    let mut m = Mesh::new(3);
    m.points = hex_grid_points(1, 1, 2);
    let lo = hex_nodes(1, 1, 0, 0, 0);
    let hi = hex_nodes(1, 1, 0, 0, 1);
    // The upper hex numbered a quarter turn round z: its split uses the other diagonals.
    let hi_rot = [hi[1], hi[2], hi[3], hi[0], hi[5], hi[6], hi[7], hi[4]];
    for t in TETS6 {
        m.push_cell(CellKind::Tetra, &t.map(|l| lo[l]), NO_MARKER);
    }
    for t in TETS6 {
        m.push_cell(CellKind::Tetra, &t.map(|l| hi_rot[l]), NO_MARKER);
    }
    let r = validate(&m);
    assert_eq!(kinds(&r), [NonConformal]);
    assert_eq!(r.findings[0].cells.len(), 4);
    assert!(r.findings[0].cells[..2].iter().all(|&c| c < 6));
    assert!(r.findings[0].cells[2..].iter().all(|&c| c >= 6));
    assert_close(m.total_measure(), 2.0);
    // The consistent split is conformal.
    let ok = box_mesh(1, 1, 2, Split::Tets);
    assert!(validate(&ok).is_valid());
}

#[test]
fn refined_hex_has_hanging_nodes_on_its_faces() {
    let n = 3;
    let mut m = Mesh::new(3);
    m.points = hex_grid_points(n, n, n);
    let centre = 1 + n * (1 + n);
    let mut coarse_id = HashMap::new();
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let c = i + n * (j + n * k);
                if c != centre {
                    coarse_id.insert((i, j, k), m.cells.len());
                    m.push_cell(CellKind::Hexahedron, &hex_nodes(n, n, i, j, k), NO_MARKER);
                }
            }
        }
    }
    // 3×3×3 lattice on [1, 2]³ at half steps, reusing the 8 corners.
    let mut lattice = [[[0u32; 3]; 3]; 3];
    let mut new_pts = Vec::new();
    for (c, plane) in lattice.iter_mut().enumerate() {
        for (b, row) in plane.iter_mut().enumerate() {
            for (a, id) in row.iter_mut().enumerate() {
                let p = DVec3::new(
                    1.0 + 0.5 * a as f64,
                    1.0 + 0.5 * b as f64,
                    1.0 + 0.5 * c as f64,
                );
                *id = if a % 2 == 0 && b % 2 == 0 && c % 2 == 0 {
                    (1 + a / 2 + (n + 1) * (1 + b / 2 + (n + 1) * (1 + c / 2))) as u32
                } else {
                    m.points.push(p);
                    new_pts.push((m.points.len() - 1, p));
                    (m.points.len() - 1) as u32
                };
            }
        }
    }
    for c in 0..2 {
        for b in 0..2 {
            for a in 0..2 {
                let l = |da: usize, db: usize, dc: usize| lattice[c + dc][b + db][a + da];
                m.push_cell(
                    CellKind::Hexahedron,
                    &[
                        l(0, 0, 0),
                        l(1, 0, 0),
                        l(1, 1, 0),
                        l(0, 1, 0),
                        l(0, 0, 1),
                        l(1, 0, 1),
                        l(1, 1, 1),
                        l(0, 1, 1),
                    ],
                    NO_MARKER,
                );
            }
        }
    }
    assert_close(m.total_measure(), 27.0);
    let r = validate(&m);
    assert!(
        r.findings.iter().all(|f| f.kind == HangingNode),
        "{:#?}",
        r.findings
    );
    // Every new point but the centre hangs, on the faces of the coarse neighbours across
    // the refined cube's sides it lies on.
    let mut expect: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
    for &(id, p) in &new_pts {
        let mut cells = Vec::new();
        for a in 0..3 {
            let mut ijk = [1usize; 3];
            if p[a] == 1.0 {
                ijk[a] = 0;
            } else if p[a] == 2.0 {
                ijk[a] = 2;
            } else {
                continue;
            }
            cells.push(coarse_id[&(ijk[0], ijk[1], ijk[2])]);
        }
        if !cells.is_empty() {
            cells.sort();
            expect.insert(id, cells);
        }
    }
    assert_eq!(expect.len(), 18);
    let got: BTreeMap<usize, Vec<usize>> = r
        .findings
        .iter()
        .map(|f| (f.points[0], f.cells.clone()))
        .collect();
    assert_eq!(got, expect);
    assert_eq!(r.regions, 2);
}

#[test]
fn boundary_faces_must_be_cell_faces() {
    let mut m = box_mesh(2, 2, 2, Split::Hex);
    let w = m.marker_index("inner", 2);
    let nb = m.boundary.len();
    let h = hex_nodes(2, 2, 0, 0, 0);
    m.push_boundary(CellKind::Quad, &[h[1], h[2], h[6], h[5]], w); // between cells 0 and 1
    m.push_boundary(CellKind::Triangle, &[h[0], h[1], h[2]], w); // no cell has it
    m.push_boundary(CellKind::Line, &[h[0], h[1]], w); // wrong dimension
    let r = validate(&m);
    assert_eq!(kinds(&r), [BadCell, BoundaryMismatch, BoundaryMismatch]);
    assert_eq!(r.findings[0].boundary, [nb + 2]);
    assert_eq!(r.findings[1].boundary, [nb]);
    assert_eq!(r.findings[1].cells, [0, 1]);
    assert_eq!(r.findings[2].boundary, [nb + 1]);
}

// ---------------------------------------------------------------------------------------------
// Properties

fn perturbed_grid(seed: u64, amp: f64) -> Mesh {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (nx, ny) = (8, 7);
    let mut m = tri_grid(nx, ny, 1.0, &mut rng);
    let mut incident: Vec<Vec<usize>> = vec![vec![]; m.points.len()];
    for c in 0..m.cells.len() {
        for &v in m.cells.nodes(c) {
            incident[v as usize].push(c);
        }
    }
    for j in 1..ny {
        for i in 1..nx {
            let v = pid(nx, i, j) as usize;
            let old = m.points[v];
            let d = DVec3::new(rng.gen_range(-amp..amp), rng.gen_range(-amp..amp), 0.0);
            m.points[v] = old + d;
            if incident[v].iter().any(|&c| m.cell_measure(c) <= 1e-3) {
                m.points[v] = old;
            }
        }
    }
    m
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    #[test]
    fn perturbed_grid_stays_valid(seed in any::<u64>(), amp in 0.0f64..0.7) {
        let m = perturbed_grid(seed, amp);
        prop_assert!((0..m.cells.len()).all(|c| m.cell_measure(c) > 0.0));
        let r = validate(&m);
        prop_assert!(r.is_valid(), "{:#?}", r.findings);
        prop_assert!((m.total_measure() - 56.0).abs() < 1e-9);
        prop_assert_eq!(r.loops.len(), 1);
        prop_assert!((r.loops[0].signed_area - 56.0).abs() < 1e-9);
    }

    #[test]
    fn random_flip_is_detected(seed in any::<u64>(), pick in any::<usize>()) {
        let m = perturbed_grid(seed, 0.4);
        assert_flip_detected(&m, pick % m.cells.len());
    }
}
