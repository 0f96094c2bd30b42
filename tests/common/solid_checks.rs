//! Checks of 3D merge outputs shared by the 3D merge tests: everything issue 10 asks of a
//! merged mesh, run through the command line.
#![allow(dead_code)]

use std::path::PathBuf;

use overmend::io::read_mesh;
use overmend::mesh::shells::shells;
use overmend::mesh::Mesh;

use super::{assert_valid, fixture, run_overmend};

pub fn sphere(name: &str) -> PathBuf {
    fixture(&format!("sphere/{name}"))
}

/// Face-connected components of the cells.
pub fn regions(mesh: &Mesh) -> usize {
    let n = mesh.cells.len();
    let mut parent: Vec<usize> = (0..n).collect();
    fn find(p: &mut [usize], mut x: usize) -> usize {
        while p[x] != x {
            p[x] = p[p[x]];
            x = p[x];
        }
        x
    }
    let mut faces: Vec<(Vec<u32>, usize)> = Vec::new();
    for i in 0..n {
        let (kind, nodes) = (mesh.cells.kind(i), mesh.cells.nodes(i));
        for f in kind.faces() {
            let mut key: Vec<u32> = f.iter().map(|&l| nodes[l]).collect();
            key.sort_unstable();
            faces.push((key, i));
        }
    }
    faces.sort();
    for w in faces.windows(2) {
        if w[0].0 == w[1].0 {
            let (a, b) = (find(&mut parent, w[0].1), find(&mut parent, w[1].1));
            parent[a] = b;
        }
    }
    (0..n).filter(|&i| find(&mut parent, i) == i).count()
}

/// (outer shell area, wall areas sorted, enclosed volume) of a mesh.
pub fn boundary_of(mesh: &Mesh) -> (f64, Vec<f64>, f64) {
    let s = shells(mesh).expect("closed shells");
    let outer = s.iter().find(|s| s.outer).expect("an outer shell");
    let mut walls: Vec<f64> = s
        .iter()
        .filter(|s| !s.outer)
        .map(|s| s.area(&mesh.points))
        .collect();
    walls.sort_by(f64::total_cmp);
    let enclosed = s.iter().map(|s| s.volume).sum();
    (outer.area(&mesh.points), walls, enclosed)
}

pub fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(f64::MIN_POSITIVE)
}

/// Merges `inputs` through the CLI and checks everything issue 10 asks of the output.
/// Returns the merged mesh and the report.
pub fn merge_and_check(inputs: &[PathBuf], what: &str) -> (Mesh, serde_json::Value) {
    merge_and_check_with(inputs, &[], what)
}

/// [`merge_and_check`] with more `merge` flags (e.g. motions: rigid, so the boundary and
/// volume identities against the unmoved inputs still hold).
pub fn merge_and_check_with(
    inputs: &[PathBuf],
    extra: &[&str],
    what: &str,
) -> (Mesh, serde_json::Value) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("merged.msh");
    let report = dir.path().join("report.json");
    let mut args: Vec<String> = vec!["merge".into()];
    args.extend(inputs.iter().map(|p| p.display().to_string()));
    args.extend([
        "-o".into(),
        out.display().to_string(),
        "--report".into(),
        report.display().to_string(),
        "--quiet".into(),
        "--picture".into(),
        dir.path().join("slice.png").display().to_string(),
        "--debug-dir".into(),
        dir.path().join("debug").display().to_string(),
    ]);
    args.extend(extra.iter().map(|s| s.to_string()));
    let (code, _, err) = run_overmend(&args);
    assert_eq!(code, Some(0), "{what}: {err}");
    // The slice picture decodes; the debug folder holds the octrees, D and the fill.
    let png = png::Decoder::new(std::fs::File::open(dir.path().join("slice.png")).unwrap());
    let info = png.read_info().unwrap().info().clone();
    assert!(info.width > 100 && info.height > 100);
    for f in [
        "step1_octree.vtu",
        "step1_fill.vtu",
        "step1_overset_blanked.vtu",
    ] {
        let d = read_mesh(&dir.path().join("debug").join(f)).unwrap();
        assert!(!d.cells.is_empty(), "{what}: debug {f}");
    }
    // D's surface is a surface in space, which overmend's mesh model does not hold: meshio
    // (what ParaView users would script) reads it.
    if super::have_meshio() {
        let d = super::meshio_summary(&dir.path().join("debug/step1_region_D.vtu"));
        assert!(
            d.counts.get("triangle").is_some_and(|&n| n > 100),
            "{what}: {d:?}"
        );
    }
    let mesh = read_mesh(&out).unwrap();
    let rep: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert_eq!(mesh.dim, 3);
    // Conformity, orientation, hanging nodes and faces, the TAU sub-tetrahedron check.
    assert_valid(&mesh, what);
    assert_eq!(regions(&mesh), 1, "{what}: one region");

    // The boundary is the background's outer shell plus every wall, exactly.
    let bg = read_mesh(&inputs[0]).unwrap();
    let (bg_outer, _, bg_enclosed) = boundary_of(&bg);
    let mut walls_in: Vec<f64> = Vec::new();
    let mut bodies = 0.0;
    for p in &inputs[1..] {
        let m = read_mesh(p).unwrap();
        for s in shells(&m).unwrap().iter().filter(|s| !s.outer) {
            bodies += s.volume;
            walls_in.push(s.area(&m.points));
        }
    }
    walls_in.sort_by(f64::total_cmp);
    let (outer, walls, enclosed) = boundary_of(&mesh);
    assert!(
        rel(outer, bg_outer) < 1e-12,
        "{what}: outer {outer} vs {bg_outer}"
    );
    assert_eq!(walls.len(), walls_in.len(), "{what}: walls");
    for (a, b) in walls.iter().zip(&walls_in) {
        assert!(rel(*a, *b) < 1e-12, "{what}: wall area {a} vs {b}");
    }
    // Volume identity: cells fill the outer shell minus the bodies.
    let expect = bg_enclosed + bodies;
    let total = mesh.total_measure();
    assert!(
        rel(total, expect) < 1e-9,
        "{what}: volume {total} vs {expect}"
    );
    assert!(
        rel(enclosed, expect) < 1e-9,
        "{what}: enclosed {enclosed} vs {expect}"
    );

    // Boundary layers survive, and the fill's quality is reported.
    for st in rep["steps"].as_array().unwrap() {
        let (kept, inside) = (
            st["boundary_layer_kept"].as_f64().unwrap(),
            st["boundary_layer_in_d"].as_f64().unwrap(),
        );
        // A wall-less patch (no wall cells) has no boundary layer; a near-body mesh must.
        let walls = st["wall_cells"].as_u64().unwrap();
        assert!(
            (inside > 0.0 || walls == 0) && kept >= 0.95 * inside,
            "{what}: BL {kept}/{inside} ({walls} wall cells)"
        );
        // Every cell on an overset's wall survives: the fill never replaces a wall's own
        // boundary layer in these cases.
        assert_eq!(
            st["wall_cells_kept"], st["wall_cells"],
            "{what}: wall cells kept"
        );
        assert_eq!(st["prisms_in_d"], st["prisms"], "{what}: every prism in D");
        let dih = st["fill"]["min_dihedral_deg"].as_f64().unwrap();
        let ratio = st["fill"]["max_volume_ratio"].as_f64().unwrap();
        assert!(dih > 0.0 && ratio >= 1.0, "{what}: fill {dih} {ratio}");
        // Concave pyramids are prevented (the clean-up removes the warped quad's cell, the
        // smoothing keeps apexes convex), not only reported.
        assert_eq!(
            st["fill"]["pyramids_concave"], 0,
            "{what}: concave pyramids"
        );
        assert_eq!(st["fill"]["pyramid_tau_failures"], 0, "{what}: pyramid TAU");
        // Every tetrahedron under the target is listed with its cause (up to the cap).
        let under = st["fill"]["slivers"].as_u64().unwrap() as usize;
        assert_eq!(
            st["slivers"].as_array().unwrap().len(),
            under.min(overmend::merge::solid::REPORTED_SLIVERS),
            "{what}: slivers listed"
        );
        eprintln!(
            "{what}: BL kept {kept}/{inside}, fill min dihedral {dih:.2}°, max ratio {ratio:.1}"
        );
    }
    // The origin field accounts for every cell.
    let origin = &mesh.cell_field("origin").expect("origin field").data;
    assert_eq!(origin.len(), mesh.cells.len());

    // OpenFOAM's checkMesh, straight through gmshToFoam.
    if overmend::foam::openfoam_available() {
        let fc = overmend::foam::check_mesh_3d(&out).unwrap_or_else(|e| panic!("{what}: {e}"));
        assert!(fc.is_ok_single_region(), "{what}: checkMesh: {fc:#?}");
    } else {
        assert!(
            std::env::var_os("CI").is_none(),
            "OpenFOAM is missing under CI"
        );
    }
    (mesh, rep)
}

/// The smallest dihedral angle of the fill over every step of a merge report.
pub fn fill_min_dihedral(rep: &serde_json::Value) -> f64 {
    rep["steps"]
        .as_array()
        .unwrap()
        .iter()
        .map(|st| st["fill"]["min_dihedral_deg"].as_f64().unwrap())
        .fold(180.0, f64::min)
}
