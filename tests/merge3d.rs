//! The 3D merge through the command line (issue 10), on meshes made by gmsh and OpenFOAM's
//! blockMesh (tests/fixtures/sphere/): conformity, the DLR-TAU sub-tetrahedron check (inside
//! `validate`), one region, volume identity, the boundary equal to the background's outer
//! shell plus every wall, OpenFOAM checkMesh through gmshToFoam, boundary layers kept, and
//! bad 3D input refused with a named error and no output.
#![cfg(all(feature = "cgal", feature = "tetgen"))]

mod common;

use std::path::{Path, PathBuf};

use common::solid_checks::{fill_min_dihedral, merge_and_check, sphere};
use common::{fixture, run_overmend};
use overmend::io::{read_mesh, write_mesh};
use overmend::mesh::Mesh;

/// The fill's smallest dihedral angle was 8.7° (sphere over the tet box), 6.0° (over the
/// hex box) and 5.4° (second sphere) before the smoothing of Steiner points and apexes and
/// the splitting of slivers' interior edges (12.2°, 12.4°, 12.4° after).
#[test]
fn sphere_with_prism_layer_over_tetrahedral_box() {
    let (_, rep) = merge_and_check(
        &[sphere("box_tet.msh"), sphere("sphere_overset.msh")],
        "sphere over tet box",
    );
    let dih = fill_min_dihedral(&rep);
    assert!(dih >= 12.0, "fill slivers: min dihedral {dih:.2}°");
}

#[test]
fn sphere_with_prism_layer_over_blockmesh_hexahedral_box() {
    let (_, rep) = merge_and_check(
        &[sphere("box_hex.vtk"), sphere("sphere_overset.msh")],
        "sphere over blockMesh box",
    );
    let dih = fill_min_dihedral(&rep);
    assert!(dih >= 12.0, "fill slivers: min dihedral {dih:.2}°");
}

#[test]
fn two_overlapping_near_body_meshes_over_one_background() {
    let (mesh, rep) = merge_and_check(
        &[
            sphere("box_tet.msh"),
            sphere("sphere_overset.msh"),
            sphere("sphere2_overset.msh"),
        ],
        "two spheres",
    );
    let dih = fill_min_dihedral(&rep);
    assert!(dih >= 12.0, "fill slivers: min dihedral {dih:.2}°");
    let origin = &mesh.cell_field("origin").unwrap().data;
    for k in [0.0, 1.0, 2.0, -1.0] {
        assert!(origin.contains(&k), "cells of origin {k}");
    }
}

/// Runs a merge expected to fail with exit code 2, and checks the message and that no
/// output was written.
fn refused(bg: &Path, ov: &Path, expect: &str) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("merged.msh");
    let (code, _, err) = run_overmend([
        "merge",
        bg.to_str().unwrap(),
        ov.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains(expect), "expected '{expect}' in: {err}");
    assert!(!out.exists(), "no output on failure");
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert!(left.is_empty(), "nothing left behind: {left:?}");
}

fn modified(src: &Path, dir: &Path, name: &str, f: impl FnOnce(&mut Mesh)) -> PathBuf {
    let mut m = read_mesh(src).unwrap();
    f(&mut m);
    let p = dir.join(name);
    write_mesh(&m, &p).unwrap();
    p
}

#[test]
fn bad_3d_inputs_are_refused_with_named_errors() {
    let dir = tempfile::tempdir().unwrap();
    let bg = sphere("box_tet.msh");
    let ov = sphere("sphere_overset.msh");
    // An inverted cell: two vertices of a tetrahedron swapped.
    let inv = modified(&ov, dir.path(), "inverted.msh", |m| {
        let i = m
            .cells
            .kinds()
            .iter()
            .position(|k| *k == overmend::mesh::CellKind::Tetra)
            .unwrap();
        let mut nodes = m.cells.nodes(i).to_vec();
        nodes.swap(0, 1);
        let mut cells = overmend::mesh::Cells::new();
        for j in 0..m.cells.len() {
            let n = if j == i { &nodes[..] } else { m.cells.nodes(j) };
            cells.push(m.cells.kind(j), n);
        }
        m.cells = cells;
    });
    refused(&bg, &inv, "inverted");
    // A non-manifold face: a cell listed twice shares its faces with three cells.
    let dup = modified(&ov, dir.path(), "duplicate.msh", |m| {
        let nodes = m.cells.nodes(0).to_vec();
        let kind = m.cells.kind(0);
        m.cells.push(kind, &nodes);
        m.cell_marker.push(m.cell_marker[0]);
    });
    refused(&bg, &dup, "shared by 3 cells");
    // An overset sticking out of the background's far field.
    let out = modified(&ov, dir.path(), "shifted.msh", |m| {
        m.points.iter_mut().for_each(|p| p.x += 1.5);
    });
    refused(&bg, &out, "sticks out");
    // Components that do not overlap at all.
    let far = modified(&ov, dir.path(), "far.msh", |m| {
        m.points.iter_mut().for_each(|p| p.x += 10.0);
    });
    refused(&bg, &far, "far");
    // Mixed dimensions.
    refused(
        &bg,
        &fixture("naca0012/naca0012_nearbody.msh"),
        "same dimension",
    );
}

#[test]
fn unsupported_3d_options_are_refused_not_ignored() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("m.msh");
    let (code, _, err) = run_overmend([
        "merge",
        sphere("box_tet.msh").to_str().unwrap(),
        sphere("sphere_overset.msh").to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--move",
        "sphere_overset",
        "0.1",
        "0",
        "0",
    ]);
    // The 2D motion form on a 3D case names the 3D options (tests/motion3.rs has the rest).
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("--move COMPONENT DX DY ANGLE is the 2D motion")
            && err.contains("--translate COMPONENT DX DY DZ"),
        "{err}"
    );
    assert!(!out.exists());
}

#[test]
fn case_file_in_3d_orders_components_and_applies_their_own_fringe() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("m.msh");
    let report = dir.path().join("r.json");
    let case = sphere("case.toml");
    let (code, _, err) = run_overmend([
        "merge",
        "--case",
        case.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--report",
        report.to_str().unwrap(),
        "--quiet",
    ]);
    assert_eq!(code, Some(0), "{err}");
    common::assert_valid(&read_mesh(&out).unwrap(), "3D case file");
    let rep: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let names: Vec<&str> = rep["components"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["box", "sphere", "sphere2"], "priority order");
    let steps = rep["steps"].as_array().unwrap();
    assert_eq!(steps[1]["overset"], "sphere2");
    assert_eq!(steps[1]["fringe"].as_f64(), Some(0.1));
    // The default fringe (one median edge of the outer shell) for the other.
    assert!(steps[0]["fringe"].as_f64().unwrap() > 0.1);

    // A 2D motion (an angle without an axis) in a 3D case file is refused, not ignored.
    let moved = dir.path().join("moved.toml");
    let text = std::fs::read_to_string(&case)
        .unwrap()
        .replace("fringe = 0.1", "motion = { angle = 4.0 }")
        .replace("mesh = \"", &format!("mesh = \"{}/", sphere("").display()));
    std::fs::write(&moved, text).unwrap();
    let out2 = dir.path().join("m2.msh");
    let (code, _, err) = run_overmend([
        "merge",
        "--case",
        moved.to_str().unwrap(),
        "-o",
        out2.to_str().unwrap(),
    ]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("is a 3D mesh, but its `motion` uses the 2D keys") && err.contains("axis"),
        "{err}"
    );
    assert!(!out2.exists());
}

/// The native kernels have no 3D Delaunay: the medial-surface refinement says so and names
/// the fix; without it the native closest-point kernel runs the 3D merge (TetGen fills).
#[test]
fn native_kernels_in_3d_need_no_medial_and_then_merge() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("m.msh");
    let base = [
        "merge".to_string(),
        sphere("box_tet.msh").display().to_string(),
        sphere("sphere_overset.msh").display().to_string(),
        "-o".into(),
        out.display().to_string(),
        "--kernel".into(),
        "native".into(),
        "--quiet".into(),
    ];
    let (code, _, err) = run_overmend(&base);
    assert_eq!(code, Some(3), "{err}");
    assert!(
        err.contains("--no-medial") && err.contains("Delaunay"),
        "{err}"
    );
    assert!(!out.exists());
    let mut args = base.to_vec();
    args.push("--no-medial".into());
    let (code, _, err) = run_overmend(&args);
    assert_eq!(code, Some(0), "{err}");
    common::assert_valid(&read_mesh(&out).unwrap(), "native 3D merge");
}

/// The same inputs give the same bytes whatever the thread count (the two-sphere case).
#[test]
fn output_does_not_depend_on_the_thread_count() {
    let dir = tempfile::tempdir().unwrap();
    let mut outs = Vec::new();
    for threads in ["1", "2"] {
        let out = dir.path().join(format!("m{threads}.msh"));
        let (code, _, err) = run_overmend([
            "--threads",
            threads,
            "merge",
            sphere("box_tet.msh").to_str().unwrap(),
            sphere("sphere_overset.msh").to_str().unwrap(),
            sphere("sphere2_overset.msh").to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--quiet",
        ]);
        assert_eq!(code, Some(0), "{err}");
        outs.push(std::fs::read(&out).unwrap());
    }
    assert!(outs[0] == outs[1], "1 and 2 threads give different meshes");
}
