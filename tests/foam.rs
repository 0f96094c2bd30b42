//! The OpenFOAM checkMesh harness: slab extrusion checked by overmend's own validator, and
//! checkMesh run on real fixtures (it must pass) and on broken meshes (it must not).

mod common;

use common::{assert_valid, fixture};
use glam::DVec3;
use overmend::foam::{check_mesh, extrude_to_slab, openfoam_available, FRONT_AND_BACK};
use overmend::io::read_mesh;
use overmend::mesh::{validate, CellKind, Mesh, NO_MARKER};
use overmend::Error;

/// OpenFOAM present? Under CI (which installs it) a missing OpenFOAM is a failure.
fn have_openfoam() -> bool {
    let ok = openfoam_available();
    if !ok {
        if std::env::var_os("CI").is_some() {
            panic!("CI must have OpenFOAM (scripts/setup.sh installs the `openfoam` package)");
        }
        eprintln!("skipping: OpenFOAM (checkMesh) not found");
    }
    ok
}

fn load(rel: &str) -> Mesh {
    let m = read_mesh(&fixture(rel)).unwrap();
    assert_valid(&m, rel);
    m
}

#[test]
fn slab_of_a_real_mesh_is_valid_and_has_area_times_thickness() {
    let m = load("naca0012/naca0012_nearbody.msh");
    let t = 0.05;
    let s = extrude_to_slab(&m, t).unwrap();
    assert_eq!(s.dim, 3);
    assert_eq!(s.points.len(), 2 * m.points.len());
    assert_eq!(s.cells.len(), m.cells.len());
    // Side quads for every boundary line, two caps per cell.
    assert_eq!(s.boundary.len(), m.boundary.len() + 2 * m.cells.len());
    let tris = m.cells.kinds().iter().filter(|&&k| k == CellKind::Triangle);
    let prisms = s.cells.kinds().iter().filter(|&&k| k == CellKind::Prism);
    assert_eq!(tris.count(), prisms.count());
    for i in 0..m.cells.len() {
        let v = s.cell_measure(i);
        let want = m.cell_measure(i) * t;
        assert!(
            v > 0.0 && (v - want).abs() <= 1e-9 * want,
            "cell {i}: {v} vs {want}"
        );
    }
    // The validator sees a closed, conformal, one-region solid whose boundary elements are all
    // faces of it.
    let report = validate(&s);
    assert!(
        report.is_valid(),
        "{:#?}",
        &report.findings[..report.findings.len().min(3)]
    );
    assert_eq!(report.regions, 1);
    // Markers moved up a dimension, names kept; caps under frontAndBack.
    let wall = s.markers.iter().position(|k| k.name == "wall").unwrap() as u32;
    assert_eq!(s.markers[wall as usize].dim, 2);
    let n_wall_2d = m
        .boundary_marker
        .iter()
        .filter(|&&k| m.marker_name(k) == Some("wall"))
        .count();
    assert_eq!(
        s.boundary_marker.iter().filter(|&&k| k == wall).count(),
        n_wall_2d
    );
    let fb = s
        .markers
        .iter()
        .position(|k| k.name == FRONT_AND_BACK)
        .unwrap() as u32;
    assert_eq!(
        s.boundary_marker.iter().filter(|&&k| k == fb).count(),
        2 * m.cells.len()
    );
    let fluid = s.markers.iter().position(|k| k.name == "fluid").unwrap();
    assert_eq!(s.markers[fluid].dim, 3);
}

#[test]
fn slab_refuses_polygons_3d_and_bad_thickness() {
    let poly = load("openfoam/aeroFoil/aeroFoil_background.vtk");
    let e = extrude_to_slab(&poly, 1.0).unwrap_err();
    assert!(e.to_string().contains("polygon"), "{e}");
    let m = load("openfoam/cylinder/cylinder_nearbody.vtk");
    let s = extrude_to_slab(&m, 1.0).unwrap();
    assert!(extrude_to_slab(&s, 1.0)
        .unwrap_err()
        .to_string()
        .contains("3D"));
    for t in [0.0, -1.0, f64::NAN] {
        assert!(extrude_to_slab(&m, t).is_err(), "thickness {t}");
    }
}

#[test]
fn missing_openfoam_is_a_tool_unavailable_error() {
    // A PATH without OpenFOAM must give the skippable error, not a failure.
    let dir = tempfile::tempdir().unwrap();
    let out = std::process::Command::new(std::env::current_exe().unwrap())
        .args(["--exact", "child_check_mesh_without_path", "--nocapture"])
        .env("PATH", dir.path())
        .env("OVERMEND_FOAM_CHILD", dir.path())
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("CHILD-OK"), "{text}");
}

/// Runs only as the child of the test above (with an empty PATH).
#[test]
fn child_check_mesh_without_path() {
    let Some(dir) = std::env::var_os("OVERMEND_FOAM_CHILD") else {
        return;
    };
    let m = load("openfoam/cylinder/cylinder_nearbody.vtk");
    match check_mesh(&m, std::path::Path::new(&dir)) {
        Err(Error::ToolUnavailable { tool, .. }) => {
            assert!(tool.contains("gmshToFoam"), "{tool}");
            println!("CHILD-OK");
        }
        other => panic!("expected ToolUnavailable, got {other:?}"),
    }
}

fn check_fixture(rel: &str) {
    if !have_openfoam() {
        return;
    }
    let m = load(rel);
    let dir = tempfile::tempdir().unwrap();
    let c = check_mesh(&m, dir.path()).unwrap();
    assert!(
        c.mesh_ok,
        "{rel}: checkMesh failed: {:?}\n{}",
        c.failed_checks, c.log
    );
    assert!(c.failed_checks.is_empty(), "{rel}: {:?}", c.failed_checks);
    assert_eq!(c.regions, 1, "{rel}");
    assert_eq!(c.cells, m.cells.len(), "{rel}");
    assert_eq!(c.points, 2 * m.points.len(), "{rel}");
    // Faces: each 2D edge becomes one quad face, each cell two caps.
    let edges: usize = {
        let mut e: Vec<(u32, u32)> = m
            .cells
            .iter()
            .flat_map(|(_, n)| {
                (0..n.len()).map(move |k| {
                    let (a, b) = (n[k], n[(k + 1) % n.len()]);
                    (a.min(b), a.max(b))
                })
            })
            .collect();
        e.sort_unstable();
        e.dedup();
        e.len()
    };
    assert_eq!(c.faces, edges + 2 * m.cells.len(), "{rel}");
}

#[test]
fn checkmesh_passes_naca0012_nearbody() {
    check_fixture("naca0012/naca0012_nearbody.msh");
}

#[test]
fn checkmesh_passes_naca0012_background() {
    check_fixture("naca0012/naca0012_background.msh");
}

#[test]
fn checkmesh_passes_cylinder_nearbody_vtk() {
    check_fixture("openfoam/cylinder/cylinder_nearbody.vtk");
}

#[test]
fn checkmesh_rejects_a_flipped_cell() {
    if !have_openfoam() {
        return;
    }
    let mut m = load("openfoam/cylinder/cylinder_nearbody.vtk");
    // Reverse one quad: it now turns clockwise, its hexahedron is inside out.
    let flip = 100;
    let mut cells = overmend::Cells::new();
    for (i, (k, n)) in m.cells.iter().enumerate() {
        let mut n = n.to_vec();
        if i == flip {
            n.reverse();
        }
        cells.push(k, &n);
    }
    m.cells = cells;
    assert!(!validate(&m).is_valid(), "the broken input is broken");
    let dir = tempfile::tempdir().unwrap();
    let c = check_mesh(&m, dir.path()).unwrap();
    assert!(
        !c.mesh_ok,
        "checkMesh accepted an inverted cell:\n{}",
        c.log
    );
    assert!(
        c.failed_checks
            .iter()
            .any(|l| l.contains("negative cell volume") && l.contains("cells: 1")),
        "{:?}",
        c.failed_checks
    );
}

#[test]
fn checkmesh_counts_two_disjoint_squares_as_two_regions() {
    if !have_openfoam() {
        return;
    }
    let mut m = Mesh::new(2);
    let wall = m.marker_index("wall", 1);
    for x0 in [0.0, 2.0] {
        let b = m.points.len() as u32;
        for (x, y) in [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)] {
            m.points.push(DVec3::new(x0 + x, y, 0.0));
        }
        m.push_cell(CellKind::Quad, &[b, b + 1, b + 2, b + 3], NO_MARKER);
        for k in 0..4 {
            m.push_boundary(CellKind::Line, &[b + k, b + (k + 1) % 4], wall);
        }
    }
    let report = validate(&m);
    assert!(report.is_valid());
    assert_eq!(report.regions, 2);
    let dir = tempfile::tempdir().unwrap();
    let c = check_mesh(&m, dir.path()).unwrap();
    assert_eq!(c.regions, 2, "{}", c.log);
    assert!(!c.is_ok_single_region());
    assert_eq!(c.cells, 2);
}
