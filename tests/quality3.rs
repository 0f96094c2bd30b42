//! 3D checks against values known in closed form: DLR-TAU's sub-tetrahedron check, dihedral
//! angles, OpenFOAM's non-orthogonality (and, on a real gmsh mesh, checkMesh's own numbers),
//! regions and the volume identity.

mod common;

use common::fixture;
use glam::DVec3;
use overmend::foam::{check_mesh_3d, openfoam_available};
use overmend::io::read_mesh;
use overmend::mesh::validate::tau::{tau_min_volume, tau_worst_sub_tet};
use overmend::mesh::{validate, CellKind, FindingKind, Mesh, NO_MARKER};
use overmend::quality::{quality, SolidQuality};

fn solid(m: &Mesh) -> SolidQuality {
    quality(m).solid.expect("3D mesh has a solid report")
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * b.abs().max(1.0)
}

fn kinds(m: &Mesh) -> Vec<FindingKind> {
    validate(m).findings.iter().map(|f| f.kind).collect()
}

/// nx × ny × nz unit hexahedra, x shifted by `shear` × z.
fn hex_grid(nx: usize, ny: usize, nz: usize, shear: f64) -> Mesh {
    let point = |i: usize, j: usize, k: usize| {
        let z = k as f64;
        DVec3::new(i as f64 + shear * z, j as f64, z)
    };
    common::hex_grid::hex_grid([nx, ny, nz], point, |_, _, _| true)
}

fn regular_tet() -> Mesh {
    let mut m = Mesh::new(3);
    m.points = vec![
        DVec3::new(1.0, 1.0, 1.0),
        DVec3::new(1.0, -1.0, -1.0),
        DVec3::new(-1.0, 1.0, -1.0),
        DVec3::new(-1.0, -1.0, 1.0),
    ];
    m.push_cell(CellKind::Tetra, &[0, 1, 2, 3], NO_MARKER);
    if m.cell_measure(0) < 0.0 {
        m.cells = Default::default();
        m.cell_marker.clear();
        m.push_cell(CellKind::Tetra, &[0, 2, 1, 3], NO_MARKER);
    }
    m
}

// ---------------------------------------------------------------------------------------------
// DLR-TAU sub-tetrahedra

#[test]
fn tau_passes_a_cube_and_a_regular_tet_with_equal_sub_tets() {
    let cube = hex_grid(1, 1, 1, 0.0);
    let t = tau_worst_sub_tet(CellKind::Hexahedron, cube.cells.nodes(0), &cube.points).unwrap();
    assert_eq!(t.count, 48);
    // Unit cube: 48 equal sub-tetrahedra of 1/48.
    assert!(close(t.volume, 1.0 / 48.0, 1e-12), "{t:?}");
    assert!(close(t.relative, 1.0, 1e-12));
    assert!(validate(&cube).is_valid());

    let tet = regular_tet();
    let r = tau_min_volume(CellKind::Tetra, tet.cells.nodes(0), &tet.points);
    assert!(close(r, 1.0, 1e-12), "{r}");
    assert!(validate(&tet).is_valid());
    assert!(tau_min_volume(CellKind::Triangle, &[0, 1, 2], &tet.points).is_nan());
}

#[test]
fn twisted_and_flat_pyramids_fail_tau() {
    // One base corner lifted 0.2, above an apex only 0.05 high: the base folds over the
    // apex, and TAU's sub-tetrahedra turn negative with the corner Jacobians.
    let mut m = Mesh::new(3);
    m.points = vec![
        DVec3::new(0.0, 0.0, 0.0),
        DVec3::new(1.0, 0.0, 0.0),
        DVec3::new(1.0, 1.0, 0.2),
        DVec3::new(0.0, 1.0, 0.0),
        DVec3::new(0.5, 0.5, 0.05),
    ];
    m.push_cell(CellKind::Pyramid, &[0, 1, 2, 3, 4], NO_MARKER);
    let r = tau_min_volume(CellKind::Pyramid, m.cells.nodes(0), &m.points);
    assert!(r < 0.0, "{r}");
    // One finding per cell: the twist, not a second TAU finding for the same cell.
    assert_eq!(kinds(&m), [FindingKind::Inverted]);

    // Apex on the (planar) base: flat, TAU's sub-tetrahedra on the base are zero.
    m.points = vec![
        DVec3::new(0.0, 0.0, 0.0),
        DVec3::new(1.0, 0.0, 0.0),
        DVec3::new(1.0, 1.0, 0.0),
        DVec3::new(0.0, 1.0, 0.0),
        DVec3::new(0.5, 0.5, 0.0),
    ];
    let t = tau_worst_sub_tet(CellKind::Pyramid, m.cells.nodes(0), &m.points).unwrap();
    assert!(t.volume.abs() < 1e-15 && t.count == 32, "{t:?}");
    // (The apex on the base is also a hanging node there.)
    assert_eq!(
        kinds(&m),
        [FindingKind::Degenerate, FindingKind::HangingNode]
    );

    // A good pyramid: the base mean is its centre, every sub-tetrahedron positive.
    m.points[4].z = 0.5;
    assert!(tau_min_volume(CellKind::Pyramid, m.cells.nodes(0), &m.points) > 0.5);
    assert!(validate(&m).is_valid());
}

#[test]
fn thin_warped_boundary_layer_prism_fails_tau_only() {
    // A boundary-layer prism 0.02 thick whose side quads are warped by more than that
    // (vertices up to ±0.05 off the layer): every corner Jacobian and the volume are
    // positive, so only TAU's sub-tetrahedra see that the cell centre falls outside the
    // pyramids over its warped faces (thesis fig. 2.34: curvature larger than height).
    let mut m = Mesh::new(3);
    m.points = [
        [0.217, 0.141, 0.025],
        [1.18, 0.004, -0.045],
        [0.838, 0.676, -0.011],
        [0.234, 0.026, 0.023],
        [1.182, -0.286, 0.036],
        [0.245, 0.815, 0.049],
    ]
    .iter()
    .map(|p| DVec3::from_array(*p))
    .collect();
    m.push_cell(CellKind::Prism, &[0, 1, 2, 3, 4, 5], NO_MARKER);
    assert!(m.cell_measure(0) > 0.0);
    let t = tau_worst_sub_tet(CellKind::Prism, m.cells.nodes(0), &m.points).unwrap();
    assert!(t.volume < 0.0 && t.count == 36, "{t:?}");
    // The failing sub-tetrahedron is on a quad face (local faces 2..5 are the sides).
    assert!(t.face >= 2, "{t:?}");
    let r = validate(&m);
    assert_eq!(
        r.findings.iter().map(|f| f.kind).collect::<Vec<_>>(),
        [FindingKind::TauCheck],
        "{:#?}",
        r.findings
    );
    assert_eq!(r.findings[0].cells, [0]);
    assert!(r.findings[0].message.contains("prism"));

    // The same prism, flattened onto a layer of its own height, passes.
    for (k, p) in m.points.iter_mut().enumerate() {
        p.z = if k < 3 { 0.0 } else { 0.02 };
    }
    assert!(validate(&m).is_valid(), "{:#?}", validate(&m).findings);
}

// ---------------------------------------------------------------------------------------------
// Dihedral angles

#[test]
fn dihedral_angles_of_regular_tet_and_cube() {
    let s = solid(&regular_tet());
    assert_eq!(s.dihedral_by_kind.len(), 1);
    let d = &s.dihedral_by_kind[0];
    let want = (1.0f64 / 3.0).acos().to_degrees(); // 70.5288°
    assert!((want - 70.528779).abs() < 1e-5);
    assert_eq!((d.kind, d.cells), (CellKind::Tetra, 1));
    assert!(close(d.min.value, want, 1e-12) && close(d.max.value, want, 1e-12));

    let s = solid(&hex_grid(2, 2, 2, 0.0));
    let d = &s.dihedral_by_kind[0];
    assert_eq!((d.kind, d.cells), (CellKind::Hexahedron, 8));
    assert!(close(d.min.value, 90.0, 1e-12) && close(d.max.value, 90.0, 1e-12));
    // Sheared by 1/2 in x over z: the parallelepiped's angles are 90° ± atan(1/2).
    let s = solid(&hex_grid(1, 1, 1, 0.5));
    let d = &s.dihedral_by_kind[0];
    let a = 0.5f64.atan().to_degrees();
    assert!(close(d.min.value, 90.0 - a, 1e-12), "{d:?}");
    assert!(close(d.max.value, 90.0 + a, 1e-12), "{d:?}");
}

// ---------------------------------------------------------------------------------------------
// Non-orthogonality, regions, volume identity

#[test]
fn non_orthogonality_of_uniform_and_sheared_grids() {
    let s = solid(&hex_grid(3, 3, 3, 0.0));
    let o = s.non_orthogonality.unwrap();
    assert_eq!(o.faces, 54);
    assert!(o.max.abs() < 1e-6 && o.average.abs() < 1e-6, "{o:?}");
    assert!(s.skewness.unwrap().max < 1e-12);

    // x += z/2: faces normal to x and z lean by atan(1/2) against the centre-to-centre
    // vectors, faces normal to y not at all; the average is acos of the mean cosine.
    let s = solid(&hex_grid(3, 3, 3, 0.5));
    let o = s.non_orthogonality.unwrap();
    let c = 1.0 / 1.25f64.sqrt();
    let (nx, ny, nz) = (18.0, 18.0, 18.0);
    let avg = ((nx * c + ny + nz * c) / (nx + ny + nz))
        .acos()
        .to_degrees();
    assert!(close(o.max, 0.5f64.atan().to_degrees(), 1e-9), "{o:?}");
    assert!(close(o.average, avg, 1e-9), "{o:?} vs {avg}");
    assert!((o.average - 21.624634).abs() < 1e-5);
    assert_eq!(o.severe, 0);
}

#[test]
fn volume_identity_and_regions_of_a_box_with_a_hole() {
    // 4×4×4 unit cubes without the central 2×2×2: one outer shell of 64, one body of 8.
    let mut m = hex_grid(4, 4, 4, 0.0);
    let inner = |i: usize| {
        let (x, y, z) = (i % 4, (i / 4) % 4, i / 16);
        (1..3).contains(&x) && (1..3).contains(&y) && (1..3).contains(&z)
    };
    m.cells.retain_indices(|i| !inner(i));
    m.cell_marker.truncate(m.cells.len());
    assert_eq!(m.cells.len(), 56);
    // The centre point belonged to the removed cells only.
    assert_eq!(kinds(&m), [FindingKind::UnusedPoint]);
    let s = solid(&m);
    let v = &s.volume;
    assert_eq!((v.outer_shells, v.body_shells), (1, 1));
    assert!(
        close(v.cells, 56.0, 1e-13) && close(v.outer, 64.0, 1e-13),
        "{v:?}"
    );
    assert!(close(v.bodies, 8.0, 1e-13), "{v:?}");
    assert!(v.relative_difference < 1e-14, "{v:?}");
    assert_eq!(s.regions, 1);

    // Warped quads (random interior points moved): the identity holds to round-off,
    // because both sides triangulate each face through its vertex mean.
    let mut w = hex_grid(3, 3, 3, 0.0);
    let mut seed = 7u64;
    for p in w.points.iter_mut() {
        let on_box = [p.x, p.y, p.z].iter().any(|&c| c == 0.0 || c == 3.0);
        if !on_box {
            for c in [&mut p.x, &mut p.y, &mut p.z] {
                seed = seed
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                *c += 0.2 * ((seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5);
            }
        }
    }
    let v = solid(&w).volume;
    assert!(
        close(v.cells, 27.0, 1e-12) && close(v.outer, 27.0, 1e-12),
        "{v:?}"
    );
    assert!(v.relative_difference < 1e-13, "{v:?}");

    // A cube removed from the middle of an edge of cells splits nothing; two cubes apart
    // are two regions with two outer shells.
    let mut two = hex_grid(3, 1, 1, 0.0);
    two.cells.retain_indices(|i| i != 1);
    two.cell_marker.truncate(2);
    let s = solid(&two);
    assert_eq!(s.regions, 2);
    assert_eq!((s.volume.outer_shells, s.volume.body_shells), (2, 0));
    assert!(close(s.volume.outer, 2.0, 1e-13));
    assert!(s.non_orthogonality.is_none());
}

// ---------------------------------------------------------------------------------------------
// A real gmsh mesh, and OpenFOAM's checkMesh on it

const BALL: &str = "gmsh/sphere_hole_v22.msh";

#[test]
fn gmsh_box_with_sphere_hole() {
    let m = read_mesh(&fixture(BALL)).unwrap();
    let r = validate(&m);
    assert!(
        r.is_valid(),
        "{:#?}",
        &r.findings[..r.findings.len().min(3)]
    );
    assert_eq!(r.regions, 1);
    assert_eq!(m.cells.len(), 2632);
    let s = solid(&m);
    let v = &s.volume;
    // The box's faces are exact: the outer shell holds 8; the body is the sphere's
    // inscribed polyhedron (under 4/3 π 0.5³ = 0.5236; 0.4873 with 158 triangles).
    assert_eq!((v.outer_shells, v.body_shells), (1, 1));
    assert!(close(v.outer, 8.0, 1e-13), "{v:?}");
    assert!(
        v.bodies > 0.45 && v.bodies < std::f64::consts::FRAC_PI_6,
        "{v:?}"
    );
    assert!(v.relative_difference < 1e-13, "{v:?}");
    assert!(close(v.cells, m.total_measure(), 1e-12));
    assert_eq!(s.regions, 1);
    let d = &s.dihedral_by_kind[0];
    assert_eq!((d.kind, d.cells), (CellKind::Tetra, 2632));
    assert!(d.min.value > 5.0 && d.max.value < 175.0, "{d:?}");
}

#[test]
fn checkmesh_agrees_on_a_gmsh_3d_mesh() {
    if !openfoam_available() {
        if std::env::var_os("CI").is_some() {
            panic!("CI must have OpenFOAM (scripts/setup.sh installs the `openfoam` package)");
        }
        eprintln!("skipping: OpenFOAM (checkMesh) not found");
        return;
    }
    let path = fixture(BALL);
    let m = read_mesh(&path).unwrap();
    let s = solid(&m);
    let c = check_mesh_3d(&path).unwrap();
    assert!(c.is_ok_single_region(), "{}", c.log);
    assert_eq!(c.cells, m.cells.len());
    let ours = s.non_orthogonality.unwrap();
    let theirs = c.max_non_orthogonality.unwrap();
    eprintln!(
        "non-orthogonality: ours max {:.4} avg {:.4}, checkMesh max {theirs} avg {:?}; \
         skewness ours {:.6}, checkMesh {:?}",
        ours.max,
        ours.average,
        c.average_non_orthogonality,
        s.skewness.as_ref().unwrap().max,
        c.max_skewness
    );
    assert!((ours.max - theirs).abs() < 0.1, "{} vs {theirs}", ours.max);
    assert!((ours.average - c.average_non_orthogonality.unwrap()).abs() < 0.1);
    let skew = s.skewness.unwrap().max;
    assert!((skew - c.max_skewness.unwrap()).abs() < 1e-4 * skew.max(1.0));

    // Mixed hexahedra, prisms, pyramids and tetrahedra, from a binary gmsh 4.1 file (which
    // gmshToFoam cannot read: the harness rewrites it as 2.2 ASCII).
    let mixed = fixture("gmsh/box_v41_bin.msh");
    let mm = read_mesh(&mixed).unwrap();
    let ms = solid(&mm);
    let mc = check_mesh_3d(&mixed).unwrap();
    assert!(mc.is_ok_single_region(), "{}", mc.log);
    assert_eq!(mc.cells, mm.cells.len());
    let (o, t) = (
        ms.non_orthogonality.unwrap().max,
        mc.max_non_orthogonality.unwrap(),
    );
    eprintln!("mixed box: non-orthogonality ours {o:.4}, checkMesh {t}");
    assert!((o - t).abs() < 0.1, "{o} vs {t}");
    let (o, t) = (ms.skewness.unwrap().max, mc.max_skewness.unwrap());
    assert!((o - t).abs() < 1e-4 * o.max(1.0), "{o} vs {t}");

    // An inverted cell: checkMesh must not say OK (the harness keeps the orientation).
    let mut bad = m.clone();
    let n = bad.cells.nodes(0).to_vec();
    let mut cells = overmend::mesh::Cells::new();
    for (i, (k, nodes)) in m.cells.iter().enumerate() {
        if i == 0 {
            cells.push(k, &[n[0], n[2], n[1], n[3]]);
        } else {
            cells.push(k, nodes);
        }
    }
    bad.cells = cells;
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("bad.msh");
    overmend::io::write_mesh(&bad, &p).unwrap();
    let c = check_mesh_3d(&p).unwrap();
    assert!(!c.mesh_ok && !c.failed_checks.is_empty(), "{}", c.log);
}

/// A pyramid on a square base whose corner 2 is lifted by `lift` (a warped hull quad), apex at
/// height `h` over the centre: low apexes on a strongly warped base make it concave at a base
/// edge (a dihedral angle above 180°), as the 3D fill's report counts (`pyramids_concave`).
#[test]
fn warped_pyramid_dihedral_range_matches_the_quality_report() {
    use overmend::quality::solid_dihedral_range;
    for (lift, h, concave) in [(0.0, 0.5, false), (0.3, 0.5, false), (1.0, 0.05, true)] {
        let mut m = Mesh::new(3);
        m.points = vec![
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(1.0, 0.0, 0.0),
            DVec3::new(1.0, 1.0, lift),
            DVec3::new(0.0, 1.0, 0.0),
            DVec3::new(0.5, 0.5, lift / 4.0 + h),
        ];
        // Base (0,1,2,3) counter-clockwise seen from the apex side (gmsh order).
        m.push_cell(CellKind::Pyramid, &[0, 1, 2, 3, 4], NO_MARKER);
        let (lo, hi) = solid_dihedral_range(CellKind::Pyramid, &[0, 1, 2, 3, 4], &m.points);
        let q = quality(&m);
        let (qlo, qhi) = (q.min_angle.unwrap().value, q.max_angle.unwrap().value);
        assert!(close(lo, qlo, 1e-12) && close(hi, qhi, 1e-12), "{lift} {h}");
        assert_eq!(
            hi > 180.0,
            concave,
            "lift {lift}, height {h}: dihedral {lo}..{hi}"
        );
        if lift == 0.0 {
            // Square pyramid of height 1/2: base edges at 45°, lateral edges at 120°.
            assert!(close(lo, 45.0, 1e-9) && close(hi, 120.0, 1e-9), "{lo} {hi}");
        }
    }
}
