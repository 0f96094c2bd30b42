//! OpenFOAM polyMesh output (issue 13): a merged mesh written as a case folder, on which
//! OpenFOAM's own `checkMesh` runs directly (no gmshToFoam), and which overmend reads back
//! with the same cells; a 2D mesh goes out as a one-cell slab with an `empty` frontAndBack
//! and comes back as the 2D mesh. Patches are named after the markers, walls typed `wall`.
#![cfg(all(feature = "cgal", feature = "tetgen"))]

mod common;

use std::path::Path;

use overmend::foam::openfoam_available;
use overmend::io::{read_mesh, write_mesh};
use overmend::mesh::Mesh;

fn merge(bg: &str, ov: &str, out: &Path) -> Mesh {
    let (code, _, err) = common::run_overmend([
        "merge",
        common::fixture(bg).to_str().unwrap(),
        common::fixture(ov).to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert_eq!(code, Some(0), "{err}");
    read_mesh(out).unwrap()
}

/// checkMesh on a case folder, straight.
fn check_case(case: &Path) -> overmend::foam::FoamCheck {
    overmend::foam::check_case(case).unwrap()
}

/// The `boundary` file's patches: (name, type, nFaces).
fn patches(case: &Path) -> Vec<(String, String, usize)> {
    let text = std::fs::read_to_string(case.join("constant/polyMesh/boundary")).unwrap();
    let body = &text[text.find("\n(").unwrap()..];
    let mut out = Vec::new();
    let mut lines = body.lines().map(str::trim).filter(|l| !l.is_empty());
    while let Some(l) = lines.next() {
        if l == "(" || l == ")" || l == "{" || l == "}" {
            continue;
        }
        let name = l.to_string();
        let (mut kind, mut n) = (String::new(), 0);
        for l in lines.by_ref() {
            if l == "}" {
                break;
            }
            if let Some(t) = l.strip_prefix("type ") {
                kind = t.trim_end_matches(';').to_string();
            }
            if let Some(t) = l.strip_prefix("nFaces ") {
                n = t.trim_end_matches(';').parse().unwrap();
            }
        }
        out.push((name, kind, n));
    }
    out
}

fn kinds(m: &Mesh) -> Vec<(String, usize)> {
    let mut c = std::collections::BTreeMap::new();
    for k in m.cells.kinds() {
        *c.entry(k.name().to_string()).or_insert(0) += 1;
    }
    c.into_iter().collect()
}

#[test]
fn a_3d_merge_written_as_a_case_passes_checkmesh_and_reads_back() {
    let dir = tempfile::tempdir().unwrap();
    let m = merge(
        "sphere/box_hex.msh",
        "sphere/sphere_overset.msh",
        &dir.path().join("m.msh"),
    );
    let case = dir.path().join("case");
    write_mesh(&m, Path::new(&format!("{}/", case.display()))).unwrap();
    let p = patches(&case);
    let names: Vec<&str> = p.iter().map(|x| x.0.as_str()).collect();
    assert_eq!(
        names,
        ["xMin", "xMax", "yMin", "yMax", "zMin", "zMax", "sphere"]
    );
    assert_eq!(p[6].1, "wall", "the sphere's wall is a wall");
    assert!(p[..6].iter().all(|x| x.1 == "patch"));
    let bsum: usize = p.iter().map(|x| x.2).sum();
    assert_eq!(
        bsum,
        m.boundary.len(),
        "every boundary element is one patch face"
    );
    // Read back: the same points, the same cells by kind, the same volume.
    let back = read_mesh(&case).unwrap();
    common::assert_valid(&back, "polyMesh read back");
    assert_eq!(back.points, m.points);
    assert_eq!(kinds(&back), kinds(&m));
    let rel = (back.total_measure() - m.total_measure()).abs() / m.total_measure();
    assert!(rel < 1e-12, "{rel}");
    if openfoam_available() {
        let c = check_case(&case);
        assert!(c.is_ok_single_region(), "{}", c.log);
        assert_eq!(c.cells, m.cells.len());
        assert_eq!(c.points, m.points.len());
    }
    // Written again into the same case: stale zone files go, a user's controlDict stays.
    let pm = case.join("constant/polyMesh");
    std::fs::write(pm.join("cellZones"), "stale").unwrap();
    std::fs::write(case.join("system/controlDict"), "user's own").unwrap();
    write_mesh(&m, &pm).unwrap();
    assert!(!pm.join("cellZones").exists());
    assert_eq!(
        std::fs::read_to_string(case.join("system/controlDict")).unwrap(),
        "user's own"
    );
}

#[test]
fn a_2d_merge_goes_out_as_a_slab_and_comes_back_2d() {
    let dir = tempfile::tempdir().unwrap();
    let m = merge(
        "naca0012/naca0012_background.msh",
        "naca0012/naca0012_nearbody.msh",
        &dir.path().join("m.msh"),
    );
    let case = dir.path().join("naca");
    write_mesh(&m, Path::new(&format!("{}/", case.display()))).unwrap();
    let p = patches(&case);
    let find = |n: &str| p.iter().find(|x| x.0 == n).unwrap().clone();
    assert_eq!(find("frontAndBack").1, "empty");
    assert_eq!(find("frontAndBack").2, 2 * m.cells.len());
    assert_eq!(find("wall").1, "wall");
    assert_eq!(find("farfield").1, "patch");
    let back = read_mesh(&case).unwrap();
    assert_eq!(back.dim, 2, "the slab reads back as the 2D mesh");
    common::assert_valid(&back, "slab read back");
    assert_eq!(back.points, m.points);
    assert_eq!(kinds(&back), kinds(&m));
    assert_eq!(back.boundary.len(), m.boundary.len());
    let rel = (back.total_measure() - m.total_measure()).abs() / m.total_measure();
    assert!(rel < 1e-12, "{rel}");
    if openfoam_available() {
        let c = check_case(&case);
        assert!(c.is_ok_single_region(), "{}", c.log);
        assert_eq!(c.cells, m.cells.len());
    }
}

#[test]
fn bad_polymesh_outputs_are_named_errors() {
    let dir = tempfile::tempdir().unwrap();
    // A folder that cannot be made (its parent is a file): a named I/O error, nothing left.
    let file = dir.path().join("file");
    std::fs::write(&file, "x").unwrap();
    let m = read_mesh(&common::fixture("sphere/box_tet.msh")).unwrap();
    let e = write_mesh(&m, &file.join("case/")).unwrap_err().to_string();
    assert!(e.contains("file/case"), "{e}");
    // Three cells on one face: not a mesh OpenFOAM can hold.
    let mut bad = Mesh::new(3);
    bad.points = vec![
        glam::DVec3::ZERO,
        glam::DVec3::X,
        glam::DVec3::Y,
        glam::DVec3::Z,
        -glam::DVec3::Z,
        glam::DVec3::new(0.2, 0.2, 1.0),
    ];
    let t = overmend::mesh::CellKind::Tetra;
    bad.push_cell(t, &[0, 1, 2, 3], overmend::mesh::NO_MARKER);
    bad.push_cell(t, &[0, 2, 1, 4], overmend::mesh::NO_MARKER);
    bad.push_cell(t, &[0, 1, 2, 5], overmend::mesh::NO_MARKER);
    let out = dir.path().join("three/");
    let e = write_mesh(&bad, &out).unwrap_err().to_string();
    assert!(e.contains("shared by 3 cells"), "{e}");
    assert!(!out.join("constant/polyMesh/faces").exists());
}

/// Patch names of a case's `boundary` file.
fn patch_names(case: &Path) -> Vec<String> {
    patches(case).into_iter().map(|p| p.0).collect()
}

/// The v1912 overset tutorials' components, merged straight from their polyMesh folders
/// into a polyMesh: the 2D `overSimpleFoam/aeroFoil` (one-cell slabs read as 2D) and the
/// 3D `overInterDyMFoam/boatAndPropeller` (refineMesh polyhedra split). checkMesh accepts
/// both with one region, patches named as in the inputs (the overset fringes gone).
#[test]
fn overset_tutorials_merge_from_polymesh_into_polymesh() {
    let dir = tempfile::tempdir().unwrap();
    let aero = |c: &str| common::fixture(&format!("openfoam/aeroFoil/{c}"));
    let boat = |c: &str| common::fixture(&format!("openfoam/boatAndPropeller/{c}"));
    // (case, inputs, patches the output must have, those of them that are walls)
    type Case<'a> = (&'a str, Vec<std::path::PathBuf>, Vec<&'a str>, Vec<&'a str>);
    let cases: [Case; 2] = [
        (
            "aeroFoil",
            vec![aero("background_overset"), aero("aeroFoil_overset")],
            vec!["topAndBottom", "inlet", "outlet", "walls", "frontAndBack"],
            vec!["walls"],
        ),
        (
            "boatAndPropeller",
            ["background", "hullBox", "propeller", "rudder"]
                .map(boat)
                .to_vec(),
            vec!["hullWall", "propellerWall", "rudderWall"],
            vec!["hullWall", "propellerWall", "rudderWall"],
        ),
    ];
    for (name, inputs, want, walls) in cases {
        let case = dir.path().join(name);
        let mut args: Vec<String> = vec!["merge".into()];
        args.extend(inputs.iter().map(|p| p.display().to_string()));
        args.extend([
            "-o".into(),
            format!("{}/", case.display()),
            "--quiet".into(),
        ]);
        let (code, _, err) = common::run_overmend(&args);
        assert_eq!(code, Some(0), "{name}: {err}");
        let back = read_mesh(&case).unwrap();
        common::assert_valid(&back, name);
        let names = patch_names(&case);
        for w in &want {
            assert!(names.iter().any(|n| n == w), "{name}: {w} in {names:?}");
        }
        assert!(
            !names.iter().any(|n| n.contains("overset")),
            "{name}: the fringe patches are gone: {names:?}"
        );
        for (n, kind, _) in patches(&case) {
            assert_eq!(
                kind == "wall",
                walls.contains(&n.as_str()),
                "{name}: {n} is {kind}"
            );
        }
        if openfoam_available() {
            let c = check_case(&case);
            assert!(c.is_ok_single_region(), "{name}: {}", c.log);
            assert_eq!(c.cells, back.cells.len(), "{name}");
        }
    }
}
