//! 3D conformity on small hand-made meshes: every interior face in exactly two cells, seen in
//! opposite orientations, and no quad face matched by two triangles.

use glam::DVec3;
use overmend::mesh::validate::{validate, FindingKind};
use overmend::mesh::{CellKind, Mesh, NO_MARKER};

use FindingKind::*;

fn kinds(m: &Mesh) -> Vec<FindingKind> {
    validate(m).findings.iter().map(|f| f.kind).collect()
}

/// Points of the unit cube's corners in hex order, shifted by `o`.
fn cube_points(o: DVec3) -> Vec<DVec3> {
    [
        (0., 0., 0.),
        (1., 0., 0.),
        (1., 1., 0.),
        (0., 1., 0.),
        (0., 0., 1.),
        (1., 0., 1.),
        (1., 1., 1.),
        (0., 1., 1.),
    ]
    .iter()
    .map(|&(x, y, z)| o + DVec3::new(x, y, z))
    .collect()
}

/// Two unit hexes stacked in z, sharing the face z = 1 (points 4..8).
fn two_hexes() -> Mesh {
    let mut m = Mesh::new(3);
    m.points = cube_points(DVec3::ZERO);
    m.points.extend(cube_points(DVec3::Z).into_iter().skip(4));
    m.push_cell(CellKind::Hexahedron, &[0, 1, 2, 3, 4, 5, 6, 7], NO_MARKER);
    m.push_cell(CellKind::Hexahedron, &[4, 5, 6, 7, 8, 9, 10, 11], NO_MARKER);
    m
}

#[test]
fn two_hexes_are_conformal() {
    let m = two_hexes();
    let r = validate(&m);
    assert!(r.is_valid(), "{:#?}", r.findings);
    assert_eq!((r.regions, r.boundary_facets), (1, 10));
}

#[test]
fn hex_folded_onto_its_neighbour_is_an_orientation_mismatch() {
    // The upper hex is put back below the shared face (a half-height copy inside the lower
    // one): both cells are positive, but both see face (4, 5, 6, 7) as their top, outward up.
    let mut m = two_hexes();
    for p in &mut m.points[8..] {
        p.z = 0.5;
    }
    m.cells = Default::default();
    m.cell_marker.clear();
    m.push_cell(CellKind::Hexahedron, &[0, 1, 2, 3, 4, 5, 6, 7], NO_MARKER);
    m.push_cell(CellKind::Hexahedron, &[8, 9, 10, 11, 4, 5, 6, 7], NO_MARKER);
    assert!(m.cell_measure(0) > 0.0 && m.cell_measure(1) > 0.0);
    let r = validate(&m);
    let mism: Vec<_> = r.of_kind(OrientationMismatch).collect();
    assert_eq!(mism.len(), 1, "{:#?}", r.findings);
    assert_eq!(mism[0].cells, [0, 1]);
    let mut pts = mism[0].points.clone();
    pts.sort();
    assert_eq!(pts, [4, 5, 6, 7]);
    assert!(r.of_kind(Inverted).next().is_none());
}

#[test]
fn triangle_in_three_tets_is_non_manifold() {
    let mut m = Mesh::new(3);
    m.points = vec![
        DVec3::new(0.0, 0.0, 0.0),
        DVec3::new(1.0, 0.0, 0.0),
        DVec3::new(0.0, 1.0, 0.0),
        DVec3::new(0.2, 0.2, 1.0),
        DVec3::new(0.2, 0.2, -1.0),
        DVec3::new(0.3, 0.3, 2.0),
    ];
    m.push_cell(CellKind::Tetra, &[0, 1, 2, 3], NO_MARKER);
    m.push_cell(CellKind::Tetra, &[0, 2, 1, 4], NO_MARKER);
    m.push_cell(CellKind::Tetra, &[0, 1, 2, 5], NO_MARKER);
    assert!((0..3).all(|c| m.cell_measure(c) > 0.0));
    let r = validate(&m);
    let nm: Vec<_> = r.of_kind(NonManifold).collect();
    assert_eq!(nm.len(), 1, "{:#?}", r.findings);
    assert_eq!(nm[0].cells, [0, 1, 2]);
    assert!(nm[0].message.contains("shared by 3 cells"));
    // Two cells only: conformal.
    m.cells.retain_indices(|c| c < 2);
    m.cell_marker.truncate(2);
    m.points.truncate(5);
    assert!(validate(&m).is_valid());
}

#[test]
fn hex_against_two_tets_is_a_hanging_face() {
    // Two tetrahedra on the hex's top quad (split along 4-6) with their apex above it.
    let mut m = Mesh::new(3);
    m.points = cube_points(DVec3::ZERO);
    m.points.push(DVec3::new(0.5, 0.5, 1.5));
    m.push_cell(CellKind::Hexahedron, &[0, 1, 2, 3, 4, 5, 6, 7], NO_MARKER);
    m.push_cell(CellKind::Tetra, &[4, 5, 6, 8], NO_MARKER);
    m.push_cell(CellKind::Tetra, &[4, 6, 7, 8], NO_MARKER);
    assert!((0..3).all(|c| m.cell_measure(c) > 0.0));
    let r = validate(&m);
    assert_eq!(kinds(&m), [NonConformal], "{:#?}", r.findings);
    assert_eq!(r.findings[0].cells, [0, 1, 2]);
    assert_eq!(r.findings[0].points, [4, 5, 6, 7]);
    assert!(r.findings[0]
        .message
        .contains("a quad face against two triangles"));
    // The hex and the tets touch only through unshared faces: two regions.
    assert_eq!(r.regions, 2);

    // A pyramid between them (base on the hex's top, apex up) is the conformal fix.
    let mut p = Mesh::new(3);
    p.points = m.points.clone();
    p.push_cell(CellKind::Hexahedron, &[0, 1, 2, 3, 4, 5, 6, 7], NO_MARKER);
    p.push_cell(CellKind::Pyramid, &[4, 5, 6, 7, 8], NO_MARKER);
    let r = validate(&p);
    assert!(r.is_valid(), "{:#?}", r.findings);
    assert_eq!(r.regions, 1);
}
