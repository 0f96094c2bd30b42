//! The other real-generator cases of issue 10 through the command line: a finite NACA 0012
//! wing with revolved tips and a gmsh prism boundary layer over an OpenFOAM blockMesh
//! hexahedral box (tests/fixtures/wing/), and OpenFOAM v1912's overset tutorial
//! `multiphase/overInterDyMFoam/floatingBody` meshed by its own commands, its body mesh over
//! its background (tests/fixtures/openfoam/floatingBody/). Everything issue 10 asks of a
//! merged mesh is checked by `merge_and_check`; the tests here add what is particular to each
//! case (named boundaries carried over with their face counts, boundary layer kept).
#![cfg(all(feature = "cgal", feature = "tetgen"))]

mod common;

use std::collections::HashMap;
use std::path::Path;

use common::fixture;
use common::solid_checks::{fill_min_dihedral, merge_and_check};
use overmend::io::read_mesh;
use overmend::mesh::{CellKind, Mesh};

/// Boundary elements of the marker called `name`.
fn boundary_count(mesh: &Mesh, name: &str) -> usize {
    mesh.boundary_marker
        .iter()
        .filter(|&&m| mesh.marker_name(m) == Some(name))
        .count()
}

/// (kind, origin) of the cell behind each boundary element of marker `name`.
fn cells_on(mesh: &Mesh, name: &str) -> Vec<(CellKind, f64)> {
    let origin = &mesh.cell_field("origin").unwrap().data;
    let mut by_face: HashMap<Vec<u32>, usize> = HashMap::new();
    for i in 0..mesh.cells.len() {
        let (kind, nodes) = (mesh.cells.kind(i), mesh.cells.nodes(i));
        for f in kind.faces() {
            let mut key: Vec<u32> = f.iter().map(|&l| nodes[l]).collect();
            key.sort_unstable();
            by_face.insert(key, i);
        }
    }
    (0..mesh.boundary.len())
        .filter(|&b| mesh.marker_name(mesh.boundary_marker[b]) == Some(name))
        .map(|b| {
            let mut key = mesh.boundary.nodes(b).to_vec();
            key.sort_unstable();
            let c = *by_face
                .get(&key)
                .unwrap_or_else(|| panic!("{name} element {b} on no cell"));
            (mesh.cells.kind(c), origin[c])
        })
        .collect()
}

fn kind_count(mesh: &Mesh, kind: CellKind) -> usize {
    mesh.cells.kinds().iter().filter(|&&k| k == kind).count()
}

/// Every named boundary of `input` is in `out` with the same number of faces.
fn boundaries_carried(input: &Path, out: &Mesh, names: &[(&str, usize)], what: &str) {
    let m = read_mesh(input).unwrap();
    for &(name, n) in names {
        assert_eq!(boundary_count(&m, name), n, "{what}: input {name}");
        assert_eq!(boundary_count(out, name), n, "{what}: output {name}");
    }
}

#[test]
fn naca0012_wing_with_prism_layer_over_blockmesh_box() {
    let bg = fixture("wing/box_hex.msh");
    let ov = fixture("wing/wing_overset.msh");
    let what = "wing over blockMesh box";
    let (mesh, rep) = merge_and_check(&[bg.clone(), ov.clone()], what);
    // Fill slivers: 7.3° before the smoothing and the edge splits (12.6° after).
    let dih = fill_min_dihedral(&rep);
    assert!(dih >= 12.0, "{what}: fill slivers: min dihedral {dih:.2}°");
    boundaries_carried(
        &bg,
        &mesh,
        &[
            ("xMin", 770),
            ("xMax", 770),
            ("yMin", 980),
            ("yMax", 980),
            ("zMin", 616),
            ("zMax", 616),
        ],
        what,
    );
    boundaries_carried(&ov, &mesh, &[("wing", 2560)], what);
    // The fringe is gone: the overset's outer shell is inside the background.
    assert_eq!(boundary_count(&mesh, "fringe"), 0, "{what}");
    // The wing's whole prism layer (12800 prisms, the only prisms of either input) survives:
    // the fringe ellipsoid leaves D's boundary well clear of it.
    assert_eq!(kind_count(&mesh, CellKind::Prism), 12800, "{what}: prisms");
    let on_wall = cells_on(&mesh, "wing");
    assert!(
        on_wall.iter().all(|&c| c == (CellKind::Prism, 1.0)),
        "{what}: every wing face on a prism of the overset"
    );
    let origin = &mesh.cell_field("origin").unwrap().data;
    for k in [0.0, 1.0, -1.0] {
        assert!(origin.contains(&k), "{what}: cells of origin {k}");
    }
}

#[test]
fn openfoam_floating_body_tutorial_body_mesh_over_its_background() {
    let dir = "openfoam/floatingBody";
    let bg = fixture(&format!("{dir}/background.msh"));
    let ov = fixture(&format!("{dir}/floatingBody.msh"));
    let what = "OpenFOAM floatingBody";
    let (mesh, rep) = merge_and_check(&[bg.clone(), ov.clone()], what);
    // Fill slivers: 5.1° before the smoothing of Steiner points and apexes (15.0° after).
    let dih = fill_min_dihedral(&rep);
    assert!(dih >= 14.5, "{what}: fill slivers: min dihedral {dih:.2}°");
    boundaries_carried(
        &bg,
        &mesh,
        &[("stationaryWalls", 3472), ("atmosphere", 784)],
        what,
    );
    boundaries_carried(&ov, &mesh, &[("floatingObject", 544)], what);
    assert_eq!(
        boundary_count(&mesh, "sides"),
        0,
        "{what}: overset patch gone"
    );
    // Both inputs are all hexahedra: hexahedra of each origin, and the body's own hexahedra
    // still on every one of its wall faces.
    let on_wall = cells_on(&mesh, "floatingObject");
    assert!(
        on_wall.iter().all(|&c| c == (CellKind::Hexahedron, 1.0)),
        "{what}: every floatingObject face on a hexahedron of the body mesh"
    );
    let origin = &mesh.cell_field("origin").unwrap().data;
    let hex_from = |o: f64| {
        (0..mesh.cells.len())
            .filter(|&i| origin[i] == o && mesh.cells.kind(i) == CellKind::Hexahedron)
            .count()
    };
    assert!(
        hex_from(0.0) > 0 && hex_from(0.0) < 18816,
        "{what}: background hexahedra"
    );
    assert!(
        hex_from(1.0) >= 544 && hex_from(1.0) < 7968,
        "{what}: body hexahedra"
    );
    assert!(origin.contains(&-1.0), "{what}: fill");
}

/// A fringe surface closer to the wall than twice D's fringe margin (the wing's fringe
/// ellipsoid shrunk to semi-axes 1.1 / 0.6 / 1.5, tests/fixtures/wing/README.md: ~0.2 from the
/// tips' leading edges against a margin of 0.227). The plain margin d_outer − fringe put D's
/// boundary inside the prism layer there and the fill replaced 220 prisms; the level
/// function's midway term keeps every point nearer the wall than the fringe in D, so the
/// whole layer is kept and no warning is due.
/// The wing's near-body mesh with its fringe ellipsoid's semi-axes set (`ae`, `be`, `ce` of
/// wing_overset.geo), merged over the bundled box with `--report`: (stderr, report, output).
fn merge_wing_with_fringe(
    dir: &std::path::Path,
    axes: [&str; 3],
) -> (String, serde_json::Value, Mesh) {
    let tight = dir.join("tight.msh");
    let st = std::process::Command::new("gmsh")
        .args(["-3", "-format", "msh22"])
        .args(["-setnumber", "ae", axes[0], "-setnumber", "be", axes[1]])
        .args(["-setnumber", "ce", axes[2]])
        .arg(common::fixture("wing/wing_overset.geo"))
        .arg("-o")
        .arg(&tight)
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let out = dir.join("m.msh");
    let report = dir.join("r.json");
    let (code, _, err) = common::run_overmend([
        "merge",
        common::fixture("wing/box_hex.msh").to_str().unwrap(),
        tight.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--report",
        report.to_str().unwrap(),
    ]);
    assert_eq!(code, Some(0), "{err}");
    let merged = overmend::io::read_mesh(&out).unwrap();
    common::assert_valid(&merged, "tight wing");
    let rep = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    (err, rep, merged)
}

#[test]
fn fringe_closer_than_the_margin_keeps_the_prism_layer() {
    if !common::have_gmsh() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let (err, rep, merged) = merge_wing_with_fringe(dir.path(), ["1.1", "0.6", "1.5"]);
    let st = &rep["steps"][0];
    let (prisms, in_d) = (
        st["prisms"].as_u64().unwrap(),
        st["prisms_in_d"].as_u64().unwrap(),
    );
    assert_eq!(prisms, 12800);
    assert_eq!(in_d, prisms, "every prism in D");
    assert_eq!(st["boundary_layer_kept"], st["boundary_layer_in_d"]);
    assert!(!err.contains("were blanked"), "{err}");
    assert_eq!(st["fill"]["pyramids_concave"], 0);
    let prisms_out = merged
        .cells
        .iter()
        .filter(|(k, _)| *k == overmend::mesh::CellKind::Prism)
        .count();
    assert_eq!(prisms_out, 12800, "tight wing: every prism in the output");
}

/// D's band thinner than one overset tetrahedron (fringe semi-axis 0.55 in y,
/// tests/fixtures/wing/README.md): the overset's hull comes down onto thin triangles at the
/// trailing edge (faces of gmsh's flat tetrahedra on the layer's top, aspect ~15), which
/// TetGen must keep, so the fill had a 0.87° sliver there. The smoothing and edge splits
/// lift it to 4.2°; what is left the clean-up cannot remove without laying bare more of the
/// prism layer, so it is named after its cause, with its location, and the layer stays whole.
#[test]
fn thin_band_of_d_names_its_slivers_after_the_thin_hull_triangles() {
    if !common::have_gmsh() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let (err, rep, merged) = merge_wing_with_fringe(dir.path(), ["1.3", "0.55", "1.8"]);
    let st = &rep["steps"][0];
    assert_eq!(st["boundary_layer_kept"], 12800);
    let prisms_out = merged
        .cells
        .iter()
        .filter(|(k, _)| *k == CellKind::Prism)
        .count();
    assert_eq!(prisms_out, 12800, "every prism in the output");
    assert_eq!(st["fill"]["pyramids_concave"], 0);
    let dih = st["fill"]["min_dihedral_deg"].as_f64().unwrap();
    assert!(dih >= 4.0, "min dihedral {dih:.2}°");
    let slivers = st["slivers"].as_array().unwrap();
    assert!(!slivers.is_empty());
    assert_eq!(
        slivers[0]["cause"], "ThinHullTriangle",
        "worst: {}",
        slivers[0]
    );
    let thin = st["fill"]["slivers_thin_hull_triangle"].as_u64().unwrap();
    assert!(
        2 * thin > st["fill"]["slivers"].as_u64().unwrap(),
        "mostly thin triangles"
    );
    for s in slivers {
        // At the trailing edge, where gmsh's tetrahedra on the layer are flattest.
        let x = s["location"][0].as_f64().unwrap();
        assert!(x > 0.9, "{s}");
    }
    assert!(err.contains("on a thin hull triangle"), "{err}");
}
