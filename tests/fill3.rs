//! The 3D gap fill: hull, pyramids on hull quads, TetGen fill, assembly (src/gapfill/fill3.rs).

#![cfg(feature = "tetgen")]

mod common;

use common::hex_grid::{hex_grid, hex_nodes};
use glam::{DMat3, DVec3};
use overmend::gapfill::fill3::{
    assemble3, fill_gap3, merge_pair3, refill_gap3, Fill3Options, Merged3,
};
use overmend::gapfill::{CellSource, ORIGIN_FILL};
use overmend::holecut::blank3::Topo3;
use overmend::kernels::tetgen::TetGen;
use overmend::kernels::{Backend, Facet, Plc, PlcTetrahedralizer};
use overmend::mesh::validate::tau::tau_min_volume;
use overmend::mesh::{validate, CellKind, Mesh, NO_MARKER};
use overmend::KernelError;

/// A structured hexahedral block of n³ cells on [lo, hi]³, every point mapped by `map`
/// (orientation-preserving), cells where `skip(centre before mapping)` left out. Boundary
/// quads: the block's sides get `outer`, the faces around skipped cells `inner`; cells carry
/// the 3D marker `volume` if given.
fn hex_block(
    n: usize,
    lo: f64,
    hi: f64,
    map: impl Fn(DVec3) -> DVec3,
    skip: impl Fn(DVec3) -> bool,
    outer: &str,
    inner: &str,
    volume: Option<&str>,
) -> Mesh {
    let h = (hi - lo) / n as f64;
    let centre = |i: usize, j: usize, k: usize| {
        DVec3::new(i as f64 + 0.5, j as f64 + 0.5, k as f64 + 0.5) * h + DVec3::splat(lo)
    };
    let present = |i: i64, j: i64, k: i64| -> Option<bool> {
        if i < 0 || j < 0 || k < 0 || i >= n as i64 || j >= n as i64 || k >= n as i64 {
            return None;
        }
        Some(!skip(centre(i as usize, j as usize, k as usize)))
    };
    let point = |i: usize, j: usize, k: usize| {
        map(DVec3::new(i as f64, j as f64, k as f64) * h + DVec3::splat(lo))
    };
    let kept = |i: usize, j: usize, k: usize| present(i as i64, j as i64, k as i64) == Some(true);
    let mut m = hex_grid([n; 3], point, kept);
    let outer_m = m.marker_index(outer, 2);
    let inner_m = m.marker_index(inner, 2);
    let vol_m = volume.map_or(NO_MARKER, |v| m.marker_index(v, 3));
    m.cell_marker.fill(vol_m);
    // The boundary quads of each kept hex, in the order of the hexes.
    let dirs = [
        (0, 0, -1),
        (0, 0, 1),
        (0, -1, 0),
        (1, 0, 0),
        (0, 1, 0),
        (-1, 0, 0),
    ];
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                if !kept(i, j, k) {
                    continue;
                }
                let v = hex_nodes(n, n, i, j, k);
                for (f, face) in CellKind::Hexahedron.faces().iter().enumerate() {
                    let d = dirs[f];
                    let nb = present(i as i64 + d.0, j as i64 + d.1, k as i64 + d.2);
                    let marker = match nb {
                        None => outer_m,
                        Some(false) => inner_m,
                        Some(true) => continue,
                    };
                    let q: Vec<u32> = face.iter().map(|&l| v[l]).collect();
                    m.push_boundary(CellKind::Quad, &q, marker);
                }
            }
        }
    }
    m
}

fn rotation() -> DMat3 {
    DMat3::from_axis_angle(DVec3::new(1.0, 2.0, 3.0).normalize(), 25f64.to_radians())
}

fn background() -> Mesh {
    hex_block(
        16,
        -1.0,
        1.0,
        |p| p,
        |_| false,
        "farfield",
        "bg_wall",
        Some("air"),
    )
}

fn overset(body: bool) -> Mesh {
    let r = rotation();
    hex_block(
        18,
        -0.45,
        0.45,
        move |p| r * p,
        move |c| body && c.abs().max_element() < 0.15,
        "fringe",
        "body",
        None,
    )
}

fn keep_by(m: &Mesh, f: impl Fn(DVec3) -> bool) -> Vec<bool> {
    (0..m.cells.len())
        .map(|i| m.cells.nodes(i).iter().all(|&v| f(m.points[v as usize])))
        .collect()
}

fn face_area(m: &Mesh, i: usize) -> f64 {
    let n = m.boundary.nodes(i);
    let p = |k: usize| m.points[n[k] as usize];
    match n.len() {
        3 => 0.5 * (p(1) - p(0)).cross(p(2) - p(0)).length(),
        _ => 0.5 * (p(2) - p(0)).cross(p(3) - p(1)).length(),
    }
}

fn print_stats(name: &str, r: &Merged3) {
    let s = &r.stats;
    println!("{name}: {}", serde_json::to_string_pretty(s).unwrap());
    println!(
        "{name}: cells {} points {}; fill min dihedral {:.2}° max {:.2}°, max volume ratio {:.3} \
         (hull {:.3}, fill {:.3}); erected pyramids: {} ({} lowered, min height {:.3}), TAU \
         failures at requested height {}, as built {}, worst ratio {:.4}; thesis split: {} hexes, \
         {} pyramids, {} failing ({} on the hull), {} hexes failing, worst ratio {:.4}",
        r.mesh.cells.len(),
        r.mesh.points.len(),
        s.min_dihedral_deg,
        s.max_dihedral_deg,
        s.max_volume_ratio,
        s.max_volume_ratio_hull,
        s.max_volume_ratio_fill,
        s.pyramids,
        s.pyramids_lowered,
        s.min_pyramid_height,
        s.pyramid_tau_failures_requested,
        s.pyramid_tau_failures,
        s.pyramid_worst_tau_ratio,
        s.thesis_hexahedra,
        s.thesis_pyramids,
        s.thesis_pyramid_tau_failures,
        s.thesis_boundary_pyramid_tau_failures,
        s.thesis_hexahedra_failing,
        s.thesis_worst_tau_ratio,
    );
}

/// Checks every invariant the merged mesh must have; `walls` is the expected area of the
/// "body" boundary.
fn check_merged(r: &Merged3, bg_keep: &[bool], ov_keep: &[bool], volume: f64, walls: f64) {
    let m = &r.mesh;
    let report = validate(m);
    assert!(
        report.findings.is_empty(),
        "{} findings, first: {:?}",
        report.findings.len(),
        report.findings.iter().take(3).collect::<Vec<_>>()
    );
    assert_eq!(report.regions, 1);
    assert_eq!(report.unmarked_boundary_facets, 0);
    assert_eq!(report.boundary_facets, m.boundary.len());
    let total = m.total_measure();
    assert!(
        ((total - volume) / volume).abs() < 1e-9,
        "volume {total} against {volume}"
    );
    // The same volume from the boundary alone (divergence theorem, quads fanned from their
    // first vertex as the cells fan them): the boundary elements close the domain.
    let enclosed: f64 = (0..m.boundary.len())
        .map(|i| {
            let n = m.boundary.nodes(i);
            let p = |k: usize| m.points[n[k] as usize];
            (1..n.len() - 1)
                .map(|k| p(0).dot(p(k).cross(p(k + 1))) / 6.0)
                .sum::<f64>()
        })
        .sum();
    assert!(
        ((enclosed - total) / total).abs() < 1e-9,
        "volume {total}, enclosed by the boundary {enclosed}"
    );
    // Boundary: the box's sides (each face on one of them) and the walls, nothing else.
    let mut far = 0.0;
    let mut body = 0.0;
    for i in 0..m.boundary.len() {
        let a = face_area(m, i);
        match m.marker_name(m.boundary_marker[i]) {
            Some("farfield") => {
                let n = m.boundary.nodes(i);
                let on_side = (0..3).any(|ax| {
                    n.iter()
                        .all(|&v| (m.points[v as usize][ax].abs() - 1.0).abs() < 1e-12)
                });
                assert!(on_side, "far-field face {i} is not on a side of the box");
                far += a;
            }
            Some("body") => body += a,
            other => panic!("boundary face {i} has marker {other:?}"),
        }
    }
    assert!((far - 24.0).abs() < 1e-9, "far-field area {far}");
    assert!(
        (body - walls).abs() < 1e-9,
        "wall area {body} against {walls}"
    );
    // Every cell passes DLR-TAU's sub-tetrahedron check.
    let failing: Vec<usize> = (0..m.cells.len())
        .filter(|&i| tau_min_volume(m.cells.kind(i), m.cells.nodes(i), &m.points) <= 0.0)
        .collect();
    assert!(
        failing.is_empty(),
        "cells failing the TAU check: {failing:?}"
    );
    assert_eq!(r.stats.tau_failures, 0);
    // Origins and sources against the keep flags.
    let origin = &m.cell_field("origin").expect("origin field").data;
    let count = |o: f64| origin.iter().filter(|&&x| x == o).count();
    let kept = |k: &[bool]| k.iter().filter(|&&x| x).count();
    assert_eq!(count(0.0), kept(bg_keep));
    assert_eq!(count(1.0), kept(ov_keep));
    assert_eq!(count(ORIGIN_FILL), r.stats.pyramids + r.stats.tetrahedra);
    assert_eq!(count(ORIGIN_FILL) + count(0.0) + count(1.0), m.cells.len());
    let pyramids = m
        .cells
        .kinds()
        .iter()
        .filter(|&&k| k == CellKind::Pyramid)
        .count();
    assert_eq!(pyramids, r.stats.pyramids);
    assert_eq!(r.stats.pyramids, r.stats.hull_quads);
    for (i, s) in r.sources.iter().enumerate() {
        let fill = matches!(s, CellSource::Fill(_));
        assert_eq!(fill, origin[i] == ORIGIN_FILL, "cell {i}");
        if fill {
            assert_eq!(
                m.marker_name(m.cell_marker[i]),
                Some("air"),
                "fill cell {i}"
            );
        }
    }
    assert!(r.stats.tetrahedra > 0 && r.stats.min_dihedral_deg > 0.0);
    assert_eq!(r.stats.pyramids_concave, 0, "concave pyramids");
    // The slivers are counted and each listed (with the concave pyramids, none here).
    assert_eq!(r.slivers.len(), r.stats.slivers);
    assert!(r.stats.max_volume_ratio >= 1.0 && r.stats.max_volume_ratio.is_finite());
}

#[test]
fn sphere_shell_gap_between_two_blocky_hex_surfaces() {
    let bg = background();
    let ov = overset(false);
    let bk = keep_by(&bg, |p| p.length() > 0.62);
    let ok = keep_by(&ov, |p| p.length() < 0.4);
    let r = merge_pair3(&bg, &bk, &ov, &ok, &Fill3Options::default(), Backend::Cgal)
        .unwrap_or_else(|e| panic!("{e}"));
    print_stats("shell", &r);
    check_merged(&r, &bk, &ok, 8.0, 0.0);
    // Every hull face is a quad of a kept cell here: no wall or far field was removed.
    assert_eq!(r.stats.hull_boundary_faces, 0);
    assert_eq!(r.stats.hull_faces, r.stats.hull_quads);
}

/// After kept cells gave way (twice, as the clean-up does between fills), the refill keeps the
/// previous fill away from them and meshes only a cavity around the change; the result is as
/// valid as a full fill (conformal, TAU, volume identity), as good, and the same on one
/// thread; with no change there is no cavity and the refill falls back to the full fill.
#[test]
fn refill_after_cells_give_way_is_local_and_conformal() {
    let bg = background();
    let ov = overset(false);
    let mut bk = keep_by(&bg, |p| p.length() > 0.62);
    let ok = keep_by(&ov, |p| p.length() < 0.4);
    let tb = Topo3::new(&bg, true, "background").unwrap();
    let to = Topo3::new(&ov, false, "overset").unwrap();
    let opts = Fill3Options::default();
    let mut gap = fill_gap3(&tb, &bk, &to, &ok, &opts, Backend::Cgal, None).unwrap();
    let first_tets = gap.stats.tetrahedra;
    // Kept background cells next to the gap give way, in two corners one after the other.
    for corner in [DVec3::new(1.0, 0.3, 0.2), DVec3::new(-0.2, -1.0, 0.6)] {
        let dir = corner.normalize();
        let near = keep_by(&bg, |p| (p - 0.7 * dir).length() < 0.3);
        let mut gave = 0;
        for (k, n) in bk.iter_mut().zip(&near) {
            if *k && *n {
                *k = false;
                gave += 1;
            }
        }
        assert!(gave > 0 && gave < 40, "{gave} cells give way");
        let full = fill_gap3(&tb, &bk, &to, &ok, &opts, Backend::Cgal, None).unwrap();
        let refill = || refill_gap3(&gap, &tb, &bk, &to, &ok, &opts, Backend::Cgal, None).unwrap();
        // The same refill on one thread.
        let single = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap()
            .install(refill);
        gap = refill();
        let (s, f) = (&gap.stats, &full.stats);
        println!(
            "{gave} cells gave way: local refill {} of {} tetrahedra meshed anew, min dihedral \
             {:.2}° ({} slivers); full refill {} tetrahedra, {:.2}° ({} slivers)",
            s.refilled_tetrahedra,
            s.tetrahedra,
            s.min_dihedral_deg,
            s.slivers,
            f.tetrahedra,
            f.min_dihedral_deg,
            f.slivers
        );
        assert_eq!((s.local_refills, s.local_refill_fallbacks), (1, 0));
        assert!(
            s.refilled_tetrahedra > 0 && 3 * s.refilled_tetrahedra < first_tets,
            "the cavity is local: {} of {first_tets}",
            s.refilled_tetrahedra
        );
        assert_eq!(s.pyramids, f.pyramids);
        assert!(s.min_dihedral_deg >= f.min_dihedral_deg.min(opts.sliver_target_deg) - 1e-9);
        assert!(s.slivers <= f.slivers.max(1));
        let r = assemble3(&tb, &bk, &to, &ok, gap.clone(), None);
        check_merged(&r, &bk, &ok, 8.0, 0.0);
        let one = assemble3(&tb, &bk, &to, &ok, single, None);
        assert!(
            one.mesh == r.mesh,
            "1 thread and the pool refill differently"
        );
    }
    // Nothing gave way: no cavity, so the refill falls back to the full fill.
    let again = refill_gap3(&gap, &tb, &bk, &to, &ok, &opts, Backend::Cgal, None).unwrap();
    let full = fill_gap3(&tb, &bk, &to, &ok, &opts, Backend::Cgal, None).unwrap();
    assert_eq!(
        (
            again.stats.local_refills,
            again.stats.local_refill_fallbacks
        ),
        (0, 1)
    );
    assert_eq!(again.stats.tetrahedra, full.stats.tetrahedra);
    assert_eq!(again.stats.min_dihedral_deg, full.stats.min_dihedral_deg);
}

#[test]
fn overset_with_a_cube_body_whose_wall_cells_are_kept() {
    let bg = background();
    let ov = overset(true);
    let bk = keep_by(&bg, |p| p.length() > 0.62);
    let ok = keep_by(&ov, |p| p.length() < 0.4);
    let r = merge_pair3(&bg, &bk, &ov, &ok, &Fill3Options::default(), Backend::Cgal)
        .unwrap_or_else(|e| panic!("{e}"));
    print_stats("body", &r);
    let side = 0.3f64;
    check_merged(&r, &bk, &ok, 8.0 - side.powi(3), 6.0 * side * side);
}

/// The body's wall cells are removed: its wall faces bound the gap (reversed hull faces
/// carrying pyramids), the body's inside is enclosed by the hull with no kept cell in it.
#[test]
fn overset_body_wall_inside_the_gap() {
    let bg = background();
    let ov = overset(true);
    let rt = rotation().transpose();
    let bk = keep_by(&bg, |p| p.length() > 0.8);
    // In the overset's own frame: a cube shell from 0.25 to 0.4, two cells off the body.
    let ok = keep_by(&ov, |p| {
        let q = (rt * p).abs().max_element();
        q > 0.25 - 1e-9 && q < 0.4 + 1e-9
    });
    let r = merge_pair3(&bg, &bk, &ov, &ok, &Fill3Options::default(), Backend::Cgal)
        .unwrap_or_else(|e| panic!("{e}"));
    print_stats("wall in gap", &r);
    let side = 0.3f64;
    assert_eq!(r.stats.hull_boundary_faces, 6 * 36);
    check_merged(&r, &bk, &ok, 8.0 - side.powi(3), 6.0 * side * side);
}

/// A hexahedral boundary layer around a sphere (radius 0.3): a cubed sphere of n × n cells per
/// cube face, one layer per thickness in `layers` (radial extrusion: the sphere-parallel faces
/// are warped, the radial ones planar). Each point above the wall is moved radially by up to
/// `jitter` × the thickness of the layer below it (a fixed pseudo-random pattern), as a
/// real extrusion over a faceted wall leaves its layers uneven. Wall "body", outer shell
/// "fringe".
fn cubed_sphere_layers(n: i64, r0: f64, layers: &[f64], jitter: f64) -> Mesh {
    let mut radii = vec![r0];
    for t in layers {
        radii.push(radii.last().unwrap() + t);
    }
    let mut m = Mesh::new(3);
    let body = m.marker_index("body", 2);
    let fringe = m.marker_index("fringe", 2);
    let mut ids: std::collections::HashMap<(i64, i64, i64, usize), u32> = Default::default();
    let mut id = |c: [i64; 3], l: usize, m: &mut Mesh| -> u32 {
        *ids.entry((c[0], c[1], c[2], l)).or_insert_with(|| {
            let d = DVec3::new(c[0] as f64, c[1] as f64, c[2] as f64) / n as f64 * 2.0 - DVec3::ONE;
            let r = if l == 0 {
                radii[0]
            } else {
                let h = ((c[0] * 73_856_093)
                    ^ (c[1] * 19_349_663)
                    ^ (c[2] * 83_492_791)
                    ^ (l as i64 * 7))
                    .rem_euclid(1_000_003) as f64
                    / 1_000_003.0;
                radii[l] + jitter * (2.0 * h - 1.0) * (radii[l] - radii[l - 1])
            };
            m.points.push(d.normalize() * r);
            (m.points.len() - 1) as u32
        })
    };
    for ax in 0..3 {
        for side in [0, n] {
            let (u, v) = ((ax + 1) % 3, (ax + 2) % 3);
            for a in 0..n {
                for b in 0..n {
                    let corner = |da: i64, db: i64| {
                        let mut c = [0i64; 3];
                        c[ax] = side;
                        c[u] = a + da;
                        c[v] = b + db;
                        c
                    };
                    let cs = [corner(0, 0), corner(1, 0), corner(1, 1), corner(0, 1)];
                    for l in 0..layers.len() {
                        let mut hex: Vec<u32> = cs.iter().map(|&c| id(c, l, &mut m)).collect();
                        hex.extend(cs.iter().map(|&c| id(c, l + 1, &mut m)));
                        if overmend::mesh::solid_signed_volume(
                            CellKind::Hexahedron,
                            &hex,
                            &m.points,
                        ) < 0.0
                        {
                            hex.swap(1, 3);
                            hex.swap(5, 7);
                        }
                        m.push_cell(CellKind::Hexahedron, &hex, NO_MARKER);
                        let faces = CellKind::Hexahedron.faces();
                        let f = |k: usize| faces[k].iter().map(|&i| hex[i]).collect::<Vec<_>>();
                        if l == 0 {
                            m.push_boundary(CellKind::Quad, &f(0), body);
                        }
                        if l + 1 == layers.len() {
                            m.push_boundary(CellKind::Quad, &f(1), fringe);
                        }
                    }
                }
            }
        }
    }
    m
}

/// Volume enclosed by the boundary faces with this marker (outward from the domain, so a
/// body's wall gives minus the body's volume), quads fanned from their first vertex.
fn enclosed_by(m: &Mesh, marker: &str) -> (f64, f64) {
    let mut vol = 0.0;
    let mut area = 0.0;
    for i in 0..m.boundary.len() {
        if m.marker_name(m.boundary_marker[i]) != Some(marker) {
            continue;
        }
        let n = m.boundary.nodes(i);
        let p = |k: usize| m.points[n[k] as usize];
        for k in 1..n.len() - 1 {
            vol += p(0).dot(p(k).cross(p(k + 1))) / 6.0;
        }
        area += face_area(m, i);
    }
    (vol, area)
}

/// Thin, curved hexahedral boundary-layer cells on the hull: where the thesis's split of
/// hexahedra into pyramids is known to fail the TAU check (figs. 2.33-2.34).
#[test]
fn curved_hex_boundary_layer_on_the_hull() {
    const JITTER: f64 = 0.3;
    let bg = background();
    let layers: Vec<f64> = (0..8).map(|k| 1e-5 * 1.25f64.powi(k)).collect();
    let ov = cubed_sphere_layers(12, 0.3, &layers, JITTER);
    assert!(
        validate(&ov).findings.is_empty(),
        "{:?}",
        validate(&ov).findings.first()
    );
    let bk = keep_by(&bg, |p| p.length() > 0.62);
    let ok = vec![true; ov.cells.len()];
    let r = merge_pair3(&bg, &bk, &ov, &ok, &Fill3Options::default(), Backend::Cgal)
        .unwrap_or_else(|e| panic!("{e}"));
    print_stats("boundary layer", &r);
    let (body_vol, body_area) = enclosed_by(&ov, "body");
    assert!(body_vol < 0.0);
    // The layer's outer hexahedra and the background's around the cavity.
    assert!(r.stats.thesis_hexahedra > 6 * 12 * 12);
    check_merged(&r, &bk, &ok, 8.0 + body_vol, body_area);
}

#[test]
fn overlapping_kept_sets_are_an_error_not_an_abort() {
    let bg = background();
    let ov = overset(false);
    // The background keeps cells down to radius 0.3, inside the overset's kept ball.
    let bk = keep_by(&bg, |p| p.length() > 0.3);
    let ok = keep_by(&ov, |p| p.length() < 0.4);
    let err = merge_pair3(&bg, &bk, &ov, &ok, &Fill3Options::default(), Backend::Cgal)
        .expect_err("overlapping kept sets must fail");
    println!("overlap: {err}");
    let msg = err.to_string();
    assert!(
        msg.contains("TetGen") || msg.contains("pyramid") || msg.contains("3D fill"),
        "{msg}"
    );
}

#[test]
fn tau_check_accepts_convex_cells_and_refuses_a_flattened_pyramid() {
    let hex: Vec<DVec3> = (0..8)
        .map(|k| {
            let b = [(0, 0), (1, 0), (1, 1), (0, 1)][k % 4];
            DVec3::new(b.0 as f64, b.1 as f64, (k / 4) as f64)
        })
        .collect();
    let nodes: Vec<u32> = (0..8).collect();
    let t = tau_min_volume(CellKind::Hexahedron, &nodes, &hex);
    // 48 congruent sub-tetrahedra of the unit cube: each is the mean one.
    assert!((t - 1.0).abs() < 1e-12, "{t}");
    // A flat pyramid on a warped base (thesis fig. 2.34): its apex lies below the base's
    // centre, so sub-tetrahedra on the base go negative. (Its volume with the base fanned
    // from a corner is positive, 0.0117; fanned from the base centre, the split cell volumes
    // use so they add up, it is negative too.)
    let pyr = vec![
        DVec3::new(0.0, 0.0, 0.0),
        DVec3::new(1.0, 0.0, 0.06),
        DVec3::new(1.0, 1.0, -0.06),
        DVec3::new(0.0, 1.0, 0.06),
        DVec3::new(0.5, 0.5, 0.005),
    ];
    let pn: Vec<u32> = (0..5).collect();
    assert!(overmend::mesh::solid_signed_volume(CellKind::Pyramid, &pn, &pyr) < 0.0);
    assert!(tau_min_volume(CellKind::Pyramid, &pn, &pyr) < 0.0);
    let ok = vec![pyr[0], pyr[1], pyr[2], pyr[3], DVec3::new(0.5, 0.5, 0.5)];
    assert!(tau_min_volume(CellKind::Pyramid, &pn, &ok) > 0.0);
}

fn cube_plc(size: f64) -> Plc {
    let points: Vec<DVec3> = (0..8)
        .map(|k| DVec3::new((k & 1) as f64, ((k >> 1) & 1) as f64, (k >> 2) as f64))
        .collect();
    let quads = [
        [0, 2, 6, 4],
        [1, 3, 7, 5],
        [0, 1, 5, 4],
        [2, 3, 7, 6],
        [0, 1, 3, 2],
        [4, 5, 7, 6],
    ];
    Plc {
        point_sizes: if size > 0.0 { vec![size; 8] } else { vec![] },
        points,
        facets: quads
            .iter()
            .enumerate()
            .map(|(m, q)| Facet {
                polygons: vec![q.to_vec()],
                holes: vec![],
                marker: m as i32 + 1,
            })
            .collect(),
        ..Plc::default()
    }
}

#[test]
fn point_sizes_grade_tetgen_and_need_switch_m() {
    let coarse = TetGen.tetrahedralize(&cube_plc(0.5), "pq1.4m").unwrap();
    let fine = TetGen.tetrahedralize(&cube_plc(0.1), "pq1.4m").unwrap();
    let longest = |t: &overmend::kernels::Tetrahedralization| {
        t.tetrahedra
            .iter()
            .flat_map(|tet| {
                let p = |i: usize| t.points[tet[i] as usize];
                [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)]
                    .map(|(a, b)| (p(a) - p(b)).length())
            })
            .fold(0.0, f64::max)
    };
    println!(
        "cube with point sizes 0.5: {} tets, longest edge {:.3}; 0.1: {} tets, longest edge {:.3}",
        coarse.tetrahedra.len(),
        longest(&coarse),
        fine.tetrahedra.len(),
        longest(&fine)
    );
    assert!(fine.tetrahedra.len() > 20 * coarse.tetrahedra.len().max(1));
    // Circumradius ≤ size keeps every edge below twice the size (cube edges excepted: they
    // are split too, there is no Y).
    assert!(longest(&fine) < 0.2 + 1e-9, "{}", longest(&fine));
    for (plc, sw) in [(cube_plc(0.1), "pq1.4"), (cube_plc(0.0), "pq1.4m")] {
        match TetGen.tetrahedralize(&plc, sw) {
            Err(KernelError::InvalidInput(msg)) => assert!(msg.contains("'m'"), "{msg}"),
            other => panic!("expected InvalidInput, got {other:?}"),
        }
    }
    let mut bad = cube_plc(0.1);
    bad.point_sizes[3] = -1.0;
    match TetGen.tetrahedralize(&bad, "pm") {
        Err(KernelError::InvalidInput(msg)) => assert!(msg.contains("point 3"), "{msg}"),
        other => panic!("expected InvalidInput, got {other:?}"),
    }
}
