//! The `overmend` binary as a user runs it: exit codes, messages that name the file and line,
//! and no output left behind by a failed run.

mod common;

use std::path::Path;
use std::process::{Command, Output};

use common::fixture;
use overmend::io::{read_mesh, write_mesh};

fn overmend(args: &[&std::ffi::OsStr]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_overmend"))
        .args(args)
        .output()
        .expect("overmend runs")
}

fn run(args: &[&Path]) -> Output {
    let args: Vec<&std::ffi::OsStr> = args.iter().map(|p| p.as_os_str()).collect();
    overmend(&args)
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

#[test]
fn check_accepts_a_real_gmsh_mesh_and_classifies_its_loops() {
    let out = run(&[
        Path::new("check"),
        &fixture("naca0012/naca0012_nearbody.msh"),
    ]);
    let stdout = text(&out.stdout);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{stdout}\n{}",
        text(&out.stderr)
    );
    assert!(stdout.contains("valid: yes"), "{stdout}");
    assert!(stdout.contains("boundary loops: 2"), "{stdout}");
    assert_eq!(stdout.matches("outer boundary").count(), 1, "{stdout}");
    assert_eq!(stdout.matches("inner wall").count(), 1, "{stdout}");
    assert!(stdout.contains("markers wall"), "{stdout}");
    assert!(stdout.contains("markers overset"), "{stdout}");
}

#[test]
fn check_json_is_machine_readable() {
    let out = overmend(&[
        "check".as_ref(),
        fixture("naca0012/naca0012_background.msh").as_os_str(),
        "--json".as_ref(),
    ]);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("valid JSON");
    assert_eq!(v["valid"], serde_json::Value::Bool(true));
    assert_eq!(v["validation"]["regions"], 1);
}

#[test]
fn check_finds_a_flipped_cell_in_a_real_mesh_and_names_it() {
    let mut mesh = read_mesh(&fixture("naca0012/naca0012_nearbody.msh")).unwrap();
    let victim = 1234;
    let mut cells = overmend::mesh::Cells::new();
    for (i, (kind, nodes)) in mesh.cells.iter().enumerate() {
        let mut n = nodes.to_vec();
        if i == victim {
            n.reverse();
        }
        cells.push(kind, &n);
    }
    mesh.cells = cells;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("flipped.msh");
    write_mesh(&mesh, &path).unwrap();

    let out = run(&[Path::new("check"), &path]);
    let stdout = text(&out.stdout);
    assert_eq!(out.status.code(), Some(1), "{stdout}");
    assert!(stdout.contains("valid: NO"), "{stdout}");
    let inverted: Vec<&str> = stdout.lines().filter(|l| l.contains("Inverted")).collect();
    assert_eq!(inverted.len(), 1, "{stdout}");
    assert!(inverted[0].contains(&victim.to_string()), "{stdout}");

    let out = overmend(&["check".as_ref(), path.as_os_str(), "--json".as_ref()]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let findings = v["validation"]["findings"].as_array().unwrap();
    let inv: Vec<_> = findings
        .iter()
        .filter(|f| f["kind"] == "Inverted")
        .collect();
    assert_eq!(inv.len(), 1);
    assert_eq!(inv[0]["cells"], serde_json::json!([victim]));
}

#[test]
fn a_truncated_msh_gets_an_error_naming_file_and_line() {
    let src = std::fs::read_to_string(fixture("naca0012/naca0012_nearbody.msh")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("truncated.msh");
    // Cut in the middle of the $Elements section.
    let cut = src.find("$Elements").unwrap() + (src.len() - src.find("$Elements").unwrap()) / 2;
    std::fs::write(&path, &src[..cut]).unwrap();
    let out = run(&[Path::new("check"), &path]);
    let stderr = text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("truncated.msh:"), "{stderr}");
    let line: usize = stderr
        .split("truncated.msh:")
        .nth(1)
        .and_then(|s| s.split(':').next())
        .and_then(|s| s.trim().parse().ok())
        .unwrap_or_else(|| panic!("no line number in: {stderr}"));
    assert!(
        line > 1 && line <= src[..cut].lines().count() + 1,
        "{stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn garbage_and_unknown_formats_are_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    for (name, body) in [
        ("garbage.msh", &b"\x00\x01 not a mesh \xff\xfe"[..]),
        ("garbage.vtk", b"hello world\n"),
        ("garbage.su2", b"NDIME= two\n"),
        ("mesh.obj", b"v 0 0 0\n"),
    ] {
        let path = dir.path().join(name);
        std::fs::write(&path, body).unwrap();
        let out = run(&[Path::new("check"), &path]);
        let stderr = text(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{name}: {stderr}");
        assert!(stderr.contains(name), "{name}: {stderr}");
        assert!(!stderr.contains("panicked"), "{name}: {stderr}");
    }
    let out = run(&[Path::new("check"), Path::new("/no/such/file.msh")]);
    assert_eq!(out.status.code(), Some(2));
    assert!(text(&out.stderr).contains("/no/such/file.msh"));
}

#[test]
fn convert_keeps_markers_and_a_failed_convert_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let vtu = dir.path().join("nearbody.vtu");
    let out = run(&[
        Path::new("convert"),
        &fixture("naca0012/naca0012_nearbody.msh"),
        &vtu,
    ]);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let a = read_mesh(&fixture("naca0012/naca0012_nearbody.msh")).unwrap();
    let b = read_mesh(&vtu).unwrap();
    assert_eq!(a.cells.len(), b.cells.len());
    let names = |m: &overmend::Mesh| {
        let mut v: Vec<String> = m.markers.iter().map(|k| k.name.clone()).collect();
        v.sort();
        v
    };
    assert_eq!(names(&a), names(&b));

    // Polygon cells cannot be written to gmsh: the run fails and no file appears.
    let target = dir.path().join("aerofoil.msh");
    let out = run(&[
        Path::new("convert"),
        &fixture("openfoam/aeroFoil/aeroFoil_nearbody.vtk"),
        &target,
    ]);
    assert_ne!(out.status.code(), Some(0));
    assert!(!target.exists());
    let leftovers: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .filter(|n| n.to_string_lossy().contains("tmp"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

#[test]
fn selftest_runs_every_compiled_kernel_and_passes() {
    let o = overmend(&["selftest".as_ref()]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(0), "{out}");
    let lines: Vec<&str> = out.lines().filter(|l| l.starts_with("ok")).collect();
    // Three 2D kernels per backend, CGAL's 3D Delaunay, plus TetGen when it is compiled in.
    let backends = if cfg!(feature = "cgal") { 2 } else { 1 };
    let delaunay3 = usize::from(cfg!(feature = "cgal"));
    let tetgen = usize::from(cfg!(feature = "tetgen"));
    assert_eq!(lines.len(), 3 * backends + delaunay3 + tetgen, "{out}");
    assert!(!out.contains("FAILED"), "{out}");
    for l in &lines {
        assert!(
            l.contains("area 1")
                || l.contains("exact")
                || l.contains("4 triangles")
                || l.contains("volume 1"),
            "{l}"
        );
    }
}
