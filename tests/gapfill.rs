//! Blanking, clean-up, gap fill and assembly on real fixtures with an explicit region D.
#![cfg(feature = "cgal")]

mod common;

use std::collections::{HashMap, HashSet};

use glam::DVec2;
use overmend::gapfill::{FillOptions, ORIGIN_FILL};
use overmend::holecut::blank;
use overmend::interface::HoleRegion;
use overmend::io::read_mesh;
use overmend::kernels::Backend;
use overmend::merge::{merge_pair, MergeOutcome};
use overmend::mesh::polysplit::split_polygons_with_stats;
use overmend::mesh::{validate, CellKind, Mesh};

use common::fixture;

fn load(rel: &str) -> Mesh {
    read_mesh(&fixture(rel)).unwrap_or_else(|e| panic!("{rel}: {e}"))
}

/// An ellipse polygon of `n` sides, fan-triangulated from its centre.
fn ellipse(c: DVec2, rx: f64, ry: f64, n: usize) -> HoleRegion {
    let p = |k: usize| {
        let a = std::f64::consts::TAU * k as f64 / n as f64;
        c + DVec2::new(rx * a.cos(), ry * a.sin())
    };
    HoleRegion::from_triangles((0..n).map(|k| [c, p(k), p(k + 1)]).collect())
}

/// Point in D by brute force over its triangles (independent of the bucket index).
fn in_d(d: &HoleRegion, p: DVec2) -> bool {
    d.triangles().iter().any(|&[a, b, c]| {
        (b - a).perp_dot(p - a) >= 0.0
            && (c - b).perp_dot(p - b) >= 0.0
            && (a - c).perp_dot(p - c) >= 0.0
    })
}

type EdgeXY = [(u64, u64); 2];

fn edge_xy(m: &Mesh, a: usize, b: usize) -> EdgeXY {
    let k = |i: usize| (m.points[i].x.to_bits(), m.points[i].y.to_bits());
    let (p, q) = (k(a), k(b));
    if p < q {
        [p, q]
    } else {
        [q, p]
    }
}

/// Boundary-loop edges of a mesh by coordinates: (outer loops, inner loops).
fn loop_edges(m: &Mesh) -> (HashSet<EdgeXY>, HashSet<EdgeXY>) {
    let r = validate(m);
    let (mut outer, mut inner) = (HashSet::new(), HashSet::new());
    for l in &r.loops {
        let n = l.points.len();
        for k in 0..n {
            let e = edge_xy(m, l.points[k], l.points[(k + 1) % n]);
            if l.outer {
                outer.insert(e);
            } else {
                inner.insert(e);
            }
        }
    }
    (outer, inner)
}

struct Measured {
    min_fill_angle: f64,
    max_grading: f64,
    fill_triangles: usize,
}

/// The checks every merge must pass; returns the measured fill quality.
fn check_merge(bg: &Mesh, ov: &Mesh, d: &HoleRegion, out: &MergeOutcome, what: &str) -> Measured {
    let m = &out.mesh;
    common::assert_valid(m, what);
    let report = validate(m);
    assert_eq!(report.regions, 1, "{what}: regions");
    assert!(
        m.cells
            .kinds()
            .iter()
            .all(|k| matches!(k, CellKind::Triangle | CellKind::Quad)),
        "{what}: only triangles and quads"
    );

    // Area: background domain minus the overset's bodies (all inside the background here).
    let (bg_outer, bg_inner) = loop_edges(bg);
    let (_, ov_walls) = loop_edges(ov);
    let ov_report = validate(ov);
    let bodies: f64 = ov_report
        .loops
        .iter()
        .filter(|l| !l.outer)
        .map(|l| l.signed_area.abs())
        .sum();
    assert!(bodies > 0.0, "{what}: the overset has a wall");
    let reference = bg.total_measure() - bodies;
    let area = m.total_measure();
    let rel = (area - reference).abs() / reference;
    eprintln!("{what}: area {area} reference {reference} rel {rel:.2e}");
    assert!(rel < 1e-9, "{what}: area {area} vs {reference}");

    // Boundary: every output boundary edge is an input wall or far-field edge, and every
    // input wall and far-field edge is in the output boundary.
    let (out_outer, out_inner) = loop_edges(m);
    let out_all: HashSet<EdgeXY> = out_outer.union(&out_inner).copied().collect();
    let allowed: HashSet<EdgeXY> = bg_outer
        .iter()
        .chain(&bg_inner)
        .chain(&ov_walls)
        .copied()
        .collect();
    assert!(
        out_all.is_subset(&allowed),
        "{what}: a boundary edge is neither wall nor far field"
    );
    assert!(
        allowed.is_subset(&out_all),
        "{what}: a wall or far-field edge is missing"
    );
    assert_eq!(out_outer, bg_outer, "{what}: far field");
    // Boundary elements (markers) cover exactly what the inputs' elements covered there.
    assert_eq!(
        report.unmarked_boundary_facets, 0,
        "{what}: unmarked boundary edges"
    );

    // Kept cells = the D rule minus the recorded clean-up removals, for both components.
    let b = &out.blanked;
    for (mesh, cut, is_ov) in [(bg, &b.background, false), (ov, &b.overset, true)] {
        let removed: HashSet<usize> = cut.removed.iter().map(|r| r.cell).collect();
        assert_eq!(
            removed.len(),
            cut.removed.len(),
            "{what}: a cell removed twice"
        );
        let mut by_rule = 0;
        for i in 0..mesh.cells.len() {
            let inside = mesh
                .cells
                .nodes(i)
                .iter()
                .map(|&n| in_d(d, mesh.points[n as usize].truncate()));
            let rule = if is_ov {
                inside.clone().all(|x| x)
            } else {
                !inside.clone().any(|x| x)
            };
            by_rule += rule as usize;
            assert_eq!(
                cut.keep[i],
                rule && !removed.contains(&i),
                "{what}: cell {i}"
            );
            if removed.contains(&i) {
                assert!(
                    rule,
                    "{what}: cell {i} removed by the clean-up was already blanked"
                );
            }
        }
        assert_eq!(cut.cells_in - cut.blanked, by_rule);
        assert_eq!(cut.kept(), by_rule - cut.removed.len());
    }

    // The output holds the kept cells with their origin.
    let origin = &m.cell_field("origin").expect("origin field").data;
    let count = |o: f64| origin.iter().filter(|&&x| x == o).count();
    assert_eq!(count(0.0), b.background.kept(), "{what}: background cells");
    assert_eq!(count(1.0), b.overset.kept(), "{what}: overset cells");
    assert_eq!(count(ORIGIN_FILL), out.fill.triangles);
    assert_eq!(origin.len(), m.cells.len());

    // Fill quality: smallest angle, and the grading along the hull: for every edge between a
    // fill triangle and a kept cell, the ratio of their longest edges.
    let p = |i: u32| m.points[i as usize].truncate();
    let longest = |c: usize| {
        let nodes = m.cells.nodes(c);
        let n = nodes.len();
        (0..n)
            .map(|k| (p(nodes[k]) - p(nodes[(k + 1) % n])).length())
            .fold(0.0, f64::max)
    };
    let mut min_angle = 180.0f64;
    let mut edges: HashMap<(u32, u32), Vec<usize>> = HashMap::new();
    for (c, (_, nodes)) in m.cells.iter().enumerate() {
        let n = nodes.len();
        for k in 0..n {
            let (a, b) = (nodes[k], nodes[(k + 1) % n]);
            edges.entry((a.min(b), a.max(b))).or_default().push(c);
        }
        if origin[c] == ORIGIN_FILL {
            for k in 0..3 {
                let (a, b, cc) = (p(nodes[k]), p(nodes[(k + 1) % 3]), p(nodes[(k + 2) % 3]));
                let (u, v) = (a - b, cc - b);
                min_angle = min_angle.min(u.perp_dot(v).abs().atan2(u.dot(v)).to_degrees());
            }
        }
    }
    let mut max_grading = 1.0f64;
    for cells in edges.values() {
        if let [x, y] = cells[..] {
            let (f, k) = if origin[x] == ORIGIN_FILL {
                (x, y)
            } else {
                (y, x)
            };
            if origin[f] == ORIGIN_FILL && origin[k] != ORIGIN_FILL {
                let r = longest(f) / longest(k);
                max_grading = max_grading.max(r.max(1.0 / r));
            }
        }
    }
    eprintln!(
        "{what}: bg {} in, {} blanked, {} cleaned, {} kept; ov {} in, {} blanked, {} cleaned, \
         {} kept; fill {:?}; min angle {min_angle:.2}°, max grading {max_grading:.2}",
        b.background.cells_in,
        b.background.blanked,
        b.background.removed.len(),
        b.background.kept(),
        b.overset.cells_in,
        b.overset.blanked,
        b.overset.removed.len(),
        b.overset.kept(),
        out.fill
    );
    Measured {
        min_fill_angle: min_angle,
        max_grading,
        fill_triangles: count(ORIGIN_FILL),
    }
}

/// Measured bounds (see the module doc of `overmend::gapfill`: not a guarantee next to the
/// hull): smallest fill angle ≥ 15° (measured 19.9° NACA0012, 21.1° cylinder, 15.5° aeroFoil)
/// and longest-edge ratio across the hull ≤ 2 (measured 1.60, 1.67, 1.44).
fn assert_fill_quality(q: &Measured, what: &str) {
    assert!(q.fill_triangles > 0, "{what}: no fill");
    assert!(
        q.min_fill_angle >= 15.0,
        "{what}: min angle {}",
        q.min_fill_angle
    );
    assert!(q.max_grading <= 2.0, "{what}: grading {}", q.max_grading);
}

#[test]
fn components_that_do_not_overlap_are_refused() {
    let bg = load("naca0012/naca0012_background.msh");
    let ov = load("naca0012/naca0012_nearbody.msh");
    // D far from the overset mesh: no overset cell is in it.
    let d = ellipse(DVec2::new(5.0, 5.0), 0.5, 0.5, 32);
    let err = merge_pair(&bg, &ov, &d, &FillOptions::default(), Backend::Cgal).unwrap_err();
    assert!(err.to_string().contains("overset"), "{err}");
}

#[test]
fn an_inverted_cell_is_refused_naming_the_component() {
    let bg = load("openfoam/cylinder/cylinder_background.msh");
    let mut ov = load("openfoam/cylinder/cylinder_nearbody.msh");
    let mut cells = overmend::mesh::Cells::new();
    for (i, (k, n)) in ov.cells.iter().enumerate() {
        let mut n = n.to_vec();
        if i == 7 {
            n.reverse();
        }
        cells.push(k, &n);
    }
    ov.cells = cells;
    let d = ellipse(DVec2::ZERO, 1.0, 1.0, 96);
    let err = merge_pair(&bg, &ov, &d, &FillOptions::default(), Backend::Cgal).unwrap_err();
    let msg = err.to_string();
    assert!(msg.contains("overset") && msg.contains("Inverted"), "{msg}");
}

#[test]
fn naca0012_over_background_disc() {
    let bg = load("naca0012/naca0012_background.msh");
    let ov = load("naca0012/naca0012_nearbody.msh");
    let d = ellipse(DVec2::new(0.5, 0.0), 0.6, 0.6, 96);
    let out = merge_pair(&bg, &ov, &d, &FillOptions::default(), Backend::Cgal).unwrap();
    let q = check_merge(&bg, &ov, &d, &out, "naca0012");
    assert!(q.fill_triangles > 0);
    // Background cells over the body were blanked: none of the kept ones meets the airfoil.
    // Near-wall boundary-layer quads: those with a vertex on the wall.
    let (_, walls) = loop_edges(&ov);
    let wall_pts: HashSet<(u64, u64)> = walls.iter().flatten().copied().collect();
    let xy = |i: u32| {
        (
            ov.points[i as usize].x.to_bits(),
            ov.points[i as usize].y.to_bits(),
        )
    };
    let (mut bl, mut bl_kept, mut quads, mut quads_kept) = (0, 0, 0, 0);
    for (i, (kind, nodes)) in ov.cells.iter().enumerate() {
        if kind != CellKind::Quad {
            continue;
        }
        quads += 1;
        quads_kept += out.blanked.overset.keep[i] as usize;
        if nodes.iter().any(|&n| wall_pts.contains(&xy(n))) {
            bl += 1;
            bl_kept += out.blanked.overset.keep[i] as usize;
        }
    }
    eprintln!("naca0012: near-wall quads {bl_kept}/{bl}, all quads {quads_kept}/{quads}");
    assert!(bl > 100);
    assert!(bl_kept as f64 >= 0.9 * bl as f64);
    assert!(quads_kept as f64 >= 0.9 * quads as f64);
    assert_fill_quality(&q, "naca0012");
    // `blank` alone decides as the merge did (no polygons here, so the cells are the same).
    assert_eq!(blank(&bg, &ov, &d), out.blanked);
}

#[test]
fn cylinder_overset_over_cartesian_background() {
    let bg = load("openfoam/cylinder/cylinder_background.msh");
    let ov = load("openfoam/cylinder/cylinder_nearbody.msh");
    let d = ellipse(DVec2::ZERO, 1.0, 1.0, 96);
    let out = merge_pair(&bg, &ov, &d, &FillOptions::default(), Backend::Cgal).unwrap();
    let q = check_merge(&bg, &ov, &d, &out, "cylinder");
    assert_fill_quality(&q, "cylinder");
}

#[test]
fn aerofoil_polygons_split_then_merged() {
    let bg = load("openfoam/aeroFoil/aeroFoil_background.vtk");
    let ov = load("openfoam/aeroFoil/aeroFoil_nearbody.vtk");
    let (bgs, nb) = split_polygons_with_stats(&bg).unwrap();
    let (ovs, no) = split_polygons_with_stats(&ov).unwrap();
    assert_eq!((nb.polygons, no.polygons), (72, 346));
    for (orig, s, n, what) in [(&bg, &bgs, nb, "background"), (&ov, &ovs, no, "near-body")] {
        common::assert_valid(s, what);
        assert!((s.total_measure() - orig.total_measure()).abs() < 1e-12 * orig.total_measure());
        // Interior points of fanned polygons are appended; the originals stay put.
        assert_eq!(s.points.len(), orig.points.len() + n.steiner_points);
        assert_eq!(s.points[..orig.points.len()], orig.points[..]);
    }
    let d = ellipse(DVec2::new(0.75, 0.0), 1.15, 0.42, 128);
    let out = merge_pair(&bg, &ov, &d, &FillOptions::default(), Backend::Cgal).unwrap();
    assert_eq!(out.polygons_split, [72, 346]);
    assert_eq!(
        out.polygon_points_added,
        [nb.steiner_points, no.steiner_points]
    );
    let q = check_merge(&bgs, &ovs, &d, &out, "aeroFoil");
    assert_fill_quality(&q, "aeroFoil");
}
