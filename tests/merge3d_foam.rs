//! OpenFOAM polyMesh input: the v1912 overset tutorial `multiphase/overInterDyMFoam/
//! boatAndPropeller` meshed by its own commands (tests/fixtures/openfoam/boatAndPropeller/),
//! read straight from its four component polyMesh folders; the background's refineMesh
//! polyhedra are split by `mesh::polysplit3`.
#![cfg(all(feature = "cgal", feature = "tetgen"))]

mod common;

use std::path::PathBuf;
use std::process::Command;

use common::solid_checks::{fill_min_dihedral, merge_and_check, regions};
use common::{assert_conformal, assert_valid, fixture, have_meshio};
use overmend::io::foam::read_with_stats;
use overmend::io::read_mesh;
use overmend::mesh::Mesh;

fn component(name: &str) -> PathBuf {
    fixture(&format!("openfoam/boatAndPropeller/{name}"))
}

fn count(mesh: &Mesh, marker: &str) -> usize {
    let Some(k) = mesh.markers.iter().position(|m| m.name == marker) else {
        return 0;
    };
    mesh.boundary_marker
        .iter()
        .filter(|&&m| m as usize == k)
        .count()
}

#[test]
fn refine_mesh_polyhedra_split_conformally() {
    let (bg, stats) = read_with_stats(&component("background")).unwrap();
    // checkMesh (log in regenerate.sh's work folder) counts 25760 cells, 24848 hexahedra and
    // 912 polyhedra: the coarse cells beside the refined ones, with split faces.
    assert_eq!(stats.cells, 25760);
    assert_eq!(stats.polyhedra, 912);
    assert_eq!(
        bg.cells.len(),
        stats.cells - stats.polyhedra + stats.pieces,
        "pieces replace the polyhedra"
    );
    assert!(stats.pieces > 9 * stats.polyhedra, "{stats:?}");
    let split = bg.polyhedra_split.expect("the mesh says what was split");
    assert_eq!(
        (split.polyhedra, split.pieces, split.added_points),
        (stats.polyhedra, stats.pieces, stats.added_points)
    );
    eprintln!("background: {stats:?}");
    // The block [-0.5, 1] × [-0.5, 0.5] × [-0.7, 0.7]: volume 2.1, exactly filled.
    let v = bg.total_measure();
    assert!((v - 2.1).abs() < 1e-12, "volume {v}");
    assert_conformal(&bg, "background");
    assert_eq!(regions(&bg), 1);
    assert_eq!(count(&bg, "atmosphere"), 840);
    // The block's other five sides (y = -0.5, x = -0.5 and 1, z = ±0.7).
    let side_area: f64 = (0..bg.boundary.len())
        .filter(|&i| bg.marker_name(bg.boundary_marker[i]) == Some("defaultFaces"))
        .map(|i| {
            let n = bg.boundary.nodes(i);
            let p = |k: usize| bg.points[n[k] as usize];
            (1..n.len() - 1)
                .map(|k| 0.5 * (p(k) - p(0)).cross(p(k + 1) - p(0)).length())
                .sum::<f64>()
        })
        .sum();
    let expect = 1.5 * 1.4 + 2.0 * 1.4 + 2.0 * 1.5;
    assert!(
        (side_area - expect).abs() < 1e-12,
        "{side_area} vs {expect}"
    );
}

/// The hexahedra-only hull box read by overmend and by the fixture converter
/// polymesh_to_msh.py (an independent reader): the same points and cells.
#[test]
fn hex_polymesh_matches_the_python_converter() {
    if !have_meshio() {
        assert!(
            std::env::var_os("CI").is_none(),
            "meshio is missing under CI"
        );
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let pm = dir.path().join("hullBox/constant/polyMesh");
    std::fs::create_dir_all(&pm).unwrap();
    let src = component("hullBox/constant/polyMesh");
    for f in ["points", "faces", "owner", "neighbour"] {
        let gz = std::fs::read(src.join(format!("{f}.gz"))).unwrap();
        let mut out = Vec::new();
        std::io::Read::read_to_end(&mut flate2::read::GzDecoder::new(gz.as_slice()), &mut out)
            .unwrap();
        std::fs::write(pm.join(f), out).unwrap();
    }
    std::fs::copy(src.join("boundary"), pm.join("boundary")).unwrap();
    let base = dir.path().join("hull");
    let st = Command::new("python3")
        .arg(fixture("sphere/box_hex/polymesh_to_msh.py"))
        .arg(dir.path().join("hullBox"))
        .arg(&base)
        .arg("--no-vtk")
        .status()
        .unwrap();
    assert!(st.success());
    let theirs = read_mesh(&base.with_extension("msh")).unwrap();
    let ours = read_mesh(&dir.path().join("hullBox")).unwrap();
    assert_eq!(
        ours,
        read_mesh(&component("hullBox")).unwrap(),
        "gz = plain"
    );
    assert_eq!(ours.points, theirs.points);
    assert_eq!(ours.cells.len(), theirs.cells.len());
    let vols = |m: &Mesh| {
        let mut v: Vec<(Vec<u32>, u64)> = (0..m.cells.len())
            .map(|i| {
                let mut k = m.cells.nodes(i).to_vec();
                k.sort_unstable();
                (k, (m.cell_measure(i) * 1e12).round() as u64)
            })
            .collect();
        v.sort();
        v
    };
    assert_eq!(vols(&ours), vols(&theirs));
    for w in ["hullWall", "overset1"] {
        assert_eq!(count(&ours, w), count(&theirs, w), "{w}");
        assert!(count(&ours, w) > 0);
    }
}

#[test]
fn boat_and_propeller_merges_from_polymesh_folders() {
    let names = ["background", "hullBox", "propeller", "rudder"];
    let inputs: Vec<PathBuf> = names.iter().map(|n| component(n)).collect();
    let clock = std::time::Instant::now();
    let (mesh, rep) = merge_and_check(&inputs, "OpenFOAM boatAndPropeller");
    // Fill slivers: 4.5° (propeller step) before the smoothing of Steiner points and apexes
    // and the edge splits (12.1° after; 12.4° since the rudder step refills locally).
    let dih = fill_min_dihedral(&rep);
    assert!(
        dih >= 12.0,
        "boatAndPropeller: fill slivers: min dihedral {dih:.2}°"
    );
    eprintln!(
        "boatAndPropeller: merged and checked in {:.1} s, {} cells",
        clock.elapsed().as_secs_f64(),
        mesh.cells.len()
    );
    // The rudder step's clean-up gives way once: its refill is local (only a cavity around
    // the cells that gave way meshed anew), and every refill is counted as local or not.
    let fill = |k: usize, key: &str| rep["steps"][k]["fill"][key].as_u64().unwrap();
    for k in 0..3 {
        assert_eq!(
            fill(k, "local_refills") + fill(k, "local_refill_fallbacks"),
            fill(k, "fill_rounds") - 1,
            "step {k}"
        );
    }
    assert!(
        fill(2, "local_refills") >= 1,
        "the rudder step refills locally"
    );
    assert!(fill(2, "refilled_tetrahedra") * 4 < fill(2, "tetrahedra"));
    let comps: Vec<&str> = rep["components"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["name"].as_str().unwrap())
        .collect();
    assert_eq!(comps, names, "components named after their case folders");
    // The report gives what reading split, as the reader counted it.
    for (k, n) in names.iter().enumerate() {
        let (_, stats) = read_with_stats(&component(n)).unwrap();
        let split = &rep["components"][k]["polyhedra_split"];
        if stats.polyhedra == 0 {
            assert!(split.is_null(), "{n}: {split}");
        } else {
            assert_eq!(split["polyhedra"], stats.polyhedra, "{n}");
            assert_eq!(split["pieces"], stats.pieces, "{n}");
            assert_eq!(split["added_points"], stats.added_points, "{n}");
        }
    }
    assert_eq!(rep["components"][0]["polyhedra_split"]["polyhedra"], 912);
    // Walls are carried over face for face; the overset patches disappear.
    for (c, wall) in [
        ("hullBox", "hullWall"),
        ("propeller", "propellerWall"),
        ("rudder", "rudderWall"),
    ] {
        let m = read_mesh(&component(c)).unwrap();
        assert!(count(&m, wall) > 0);
        assert_eq!(count(&mesh, wall), count(&m, wall), "{wall}");
    }
    let bg = read_mesh(&inputs[0]).unwrap();
    for p in ["atmosphere", "defaultFaces"] {
        assert_eq!(count(&mesh, p), count(&bg, p), "{p}");
    }
    for p in ["overset1", "overset2", "overset3"] {
        assert_eq!(count(&mesh, p), 0, "{p}");
    }
}

/// A case folder in `dir` holding a copy of a component's polyMesh and the system
/// dictionaries OpenFOAM's tools need (`writeFormat` as given).
fn foam_case(dir: &std::path::Path, name: &str, format: &str) -> PathBuf {
    let case = dir.join(name);
    let pm = case.join("constant/polyMesh");
    std::fs::create_dir_all(case.join("system")).unwrap();
    std::fs::create_dir_all(&pm).unwrap();
    for e in std::fs::read_dir(component(&format!("{name}/constant/polyMesh"))).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), pm.join(e.file_name())).unwrap();
    }
    let control = format!(
        "FoamFile {{ version 2.0; format ascii; class dictionary; object controlDict; }}\n\
         application none; startFrom startTime; startTime 0; stopAt endTime; endTime 1;\n\
         deltaT 1; writeControl timeStep; writeInterval 1; writeFormat {format};\n\
         writePrecision 17; writeCompression off;\n"
    );
    std::fs::write(case.join("system/controlDict"), control).unwrap();
    for f in ["fvSchemes", "fvSolution"] {
        let body = if f == "fvSchemes" {
            "ddtSchemes {} gradSchemes {} divSchemes {} laplacianSchemes {}\n\
             interpolationSchemes {} snGradSchemes {}"
        } else {
            ""
        };
        let text = format!(
            "FoamFile {{ version 2.0; format ascii; class dictionary; object {f}; }}\n{body}\n"
        );
        std::fs::write(case.join("system").join(f), text).unwrap();
    }
    case
}

fn run_foam(case: &std::path::Path, tool: &str, args: &[&str]) {
    let project = std::env::var("WM_PROJECT_DIR").unwrap_or("/usr/share/openfoam".into());
    let etc = std::env::var("FOAM_ETC").unwrap_or(format!("{project}/etc"));
    let out = Command::new(tool)
        .args(args)
        .current_dir(case)
        .env("WM_PROJECT_DIR", &project)
        .env("FOAM_ETC", &etc)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{tool}: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// OpenFOAM's own binary output (`foamFormatConvert`, `writeFormat binary`: faces as a
/// `faceCompactList`), plain and gzipped (v1912 writes binary files uncompressed whatever
/// `writeCompression` says, so the test gzips them), reads as the same mesh as the ASCII
/// fixture.
#[test]
fn openfoam_binary_polymesh_reads_as_ascii() {
    if !overmend::foam::openfoam_available() {
        assert!(
            std::env::var_os("CI").is_none(),
            "OpenFOAM is missing under CI"
        );
        return;
    }
    let ascii = read_mesh(&component("background")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let case = foam_case(dir.path(), "background", "binary");
    let pm = case.join("constant/polyMesh");
    run_foam(&case, "foamFormatConvert", &["-constant"]);
    let faces = std::fs::read(pm.join("faces")).unwrap();
    let head = String::from_utf8_lossy(&faces[..1000.min(faces.len())]).into_owned();
    assert!(
        head.contains("format      binary;") && head.contains("faceCompactList"),
        "{head}"
    );
    assert_eq!(read_mesh(&case).unwrap(), ascii, "binary");
    for f in ["points", "faces", "owner", "neighbour"] {
        let bytes = std::fs::read(pm.join(f)).unwrap();
        let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
        std::io::Write::write_all(&mut e, &bytes).unwrap();
        std::fs::write(pm.join(format!("{f}.gz")), e.finish().unwrap()).unwrap();
        std::fs::remove_file(pm.join(f)).unwrap();
    }
    assert_eq!(read_mesh(&pm).unwrap(), ascii, "binary, gzipped");
}

/// foamToVTK writes the refineMesh polyhedra as VTK_POLYHEDRON cells (`faces`,
/// `faceoffsets`), ASCII and binary: the .vtu reads as the same mesh as the polyMesh (the
/// same split; points in float32).
#[test]
fn foam_to_vtk_polyhedra_read_like_the_polymesh() {
    if !overmend::foam::openfoam_available() {
        assert!(
            std::env::var_os("CI").is_none(),
            "OpenFOAM is missing under CI"
        );
        return;
    }
    let (pm, stats) = read_with_stats(&component("background")).unwrap();
    let kinds = |m: &Mesh| {
        let mut k: Vec<_> = m.cells.kinds().to_vec();
        k.sort();
        k
    };
    let dir = tempfile::tempdir().unwrap();
    let case = foam_case(dir.path(), "background", "ascii");
    for ascii in [true, false] {
        let mut args = vec!["-constant", "-noFaceZones"];
        if ascii {
            args.push("-ascii");
        }
        run_foam(&case, "foamToVTK", &args);
        let vtu = case.join("VTK/background_0/internal.vtu");
        let text = std::fs::read(&vtu).unwrap();
        assert!(text.windows(17).any(|w| w == b"Name='faceoffsets"));
        let m = read_mesh(&vtu).unwrap();
        assert_eq!(m.cells.len(), pm.cells.len());
        assert_eq!(kinds(&m), kinds(&pm));
        assert_eq!(m.points.len(), pm.points.len());
        assert_eq!(m.points.len(), 29027 + stats.added_points);
        let v = m.total_measure();
        assert!((v - 2.1).abs() < 1e-6, "{v}");
        assert_valid(&m, "foamToVTK background");
        std::fs::remove_dir_all(case.join("VTK")).unwrap();
    }
}
