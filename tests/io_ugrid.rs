//! AFLR3 `.ugrid` + `.mapbc` (issue 13): every variant overmend writes reads back exactly,
//! reads in meshio with the same cells, and goes through the CGNS project's own converters
//! (Debian `cgns-convert`): `aflr3_to_cgns` makes a file `cgnscheck` accepts, `cgns_to_vtk`
//! of it opens in meshio with the same cells, and `cgns_to_aflr3` of it reads back in
//! overmend with the same points, cells and boundary groups. The test mesh is a real merge
//! output (gmsh sphere with a prism layer over the blockMesh hexahedral box): tetrahedra,
//! pyramids, prisms and hexahedra, boundary triangles and quads in seven markers.
#![cfg(all(feature = "cgal", feature = "tetgen"))]

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use overmend::io::{read_mesh, write_mesh};
use overmend::mesh::{CellKind, Mesh};

const VARIANTS: [&str; 5] = ["", ".b8", ".lb8", ".b8l", ".lb8l"];

fn mixed(dir: &Path) -> (PathBuf, Mesh) {
    let out = dir.join("mixed.msh");
    let (code, _, err) = common::run_overmend([
        "merge",
        common::fixture("sphere/box_hex.msh").to_str().unwrap(),
        common::fixture("sphere/sphere_overset.msh")
            .to_str()
            .unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert_eq!(code, Some(0), "{err}");
    let m = read_mesh(&out).unwrap();
    common::assert_valid(&m, "merged sphere over box_hex");
    for k in [
        CellKind::Tetra,
        CellKind::Pyramid,
        CellKind::Prism,
        CellKind::Hexahedron,
    ] {
        assert!(m.cells.kinds().contains(&k), "the test mesh has {k:?}");
    }
    (out, m)
}

/// Cells as a sorted list of (kind, nodes): the same cells in any order, each with its own
/// node order (orientation included).
fn cell_set(m: &Mesh) -> Vec<(String, Vec<u32>)> {
    let mut v: Vec<(String, Vec<u32>)> = m
        .cells
        .iter()
        .map(|(k, n)| (k.name().to_string(), n.to_vec()))
        .collect();
    v.sort();
    v
}

/// Boundary faces with their marker names, sorted.
fn boundary_set(m: &Mesh) -> Vec<(Vec<u32>, String)> {
    let mut v: Vec<(Vec<u32>, String)> = m
        .boundary
        .iter()
        .zip(&m.boundary_marker)
        .map(|((_, n), &mk)| (n.to_vec(), m.marker_name(mk).unwrap_or("").to_string()))
        .collect();
    v.sort();
    v
}

#[test]
fn every_variant_round_trips_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let (_, m) = mixed(dir.path());
    for v in VARIANTS {
        let p = dir.path().join(format!("m{v}.ugrid"));
        write_mesh(&m, &p).unwrap();
        assert!(dir.path().join("m.mapbc").exists());
        let back = read_mesh(&p).unwrap();
        common::assert_valid(&back, &format!("m{v}.ugrid"));
        assert_eq!(back.points, m.points, "{v}: points bit for bit");
        assert_eq!(cell_set(&back), cell_set(&m), "{v}");
        assert_eq!(
            boundary_set(&back),
            boundary_set(&m),
            "{v}: faces and names"
        );
    }
    // 4-byte reals: the same cells, points to single precision.
    let p = dir.path().join("m.b4.ugrid");
    write_mesh(&m, &p).unwrap();
    let back = read_mesh(&p).unwrap();
    assert_eq!(cell_set(&back), cell_set(&m));
    let worst = back
        .points
        .iter()
        .zip(&m.points)
        .map(|(a, b)| (*a - *b).abs().max_element())
        .fold(0.0, f64::max);
    assert!(worst < 1e-6, "{worst}");
}

#[test]
fn meshio_reads_every_variant_with_the_same_cells() {
    if !common::have_meshio() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let (_, m) = mixed(dir.path());
    let count = |k: CellKind| m.cells.kinds().iter().filter(|&&x| x == k).count();
    let bcount = |k: CellKind| m.boundary.kinds().iter().filter(|&&x| x == k).count();
    for v in VARIANTS {
        let p = dir.path().join(format!("m{v}.ugrid"));
        write_mesh(&m, &p).unwrap();
        let s = common::meshio_summary(&p);
        assert_eq!(s.points, m.points.len(), "{v}");
        let want = [
            ("tetra", count(CellKind::Tetra)),
            ("pyramid", count(CellKind::Pyramid)),
            ("wedge", count(CellKind::Prism)),
            ("hexahedron", count(CellKind::Hexahedron)),
            ("triangle", bcount(CellKind::Triangle)),
            ("quad", bcount(CellKind::Quad)),
        ];
        for (k, n) in want {
            assert_eq!(s.counts.get(k).copied().unwrap_or(0), n, "{v}: {k}");
        }
    }
}

#[test]
fn cgns_tools_convert_overmend_ugrid_both_ways() {
    if !common::tools::have_cgns_tools() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (_, m) = mixed(d);
    // aflr3_to_cgns's flags per variant: big-endian C binary is its default.
    for (v, flags) in [(".b8", vec![]), (".lb8", vec!["-l"]), ("", vec!["-f"])] {
        let p = d.join(format!("m{v}.ugrid"));
        write_mesh(&m, &p).unwrap();
        let cgns = d.join(format!("m{}.cgns", v.replace('.', "_")));
        common::tools::run_tool(
            Command::new("aflr3_to_cgns")
                .args(&flags)
                .arg(&p)
                .arg(&cgns),
        );
        let check = common::tools::run_tool(Command::new("cgnscheck").arg(&cgns));
        assert!(!check.contains("ERROR"), "cgnscheck {v}: {check}");
        // Back to AFLR3 by the CGNS tool, read by overmend: the same mesh.
        let back = d.join(format!("back{}.b8.ugrid", v.replace('.', "_")));
        let back_map = d.join(format!("back{}.mapbc", v.replace('.', "_")));
        common::tools::run_tool(
            Command::new("cgns_to_aflr3")
                .arg(&cgns)
                .arg(&back)
                .arg(&back_map),
        );
        let b = read_mesh(&back).unwrap();
        common::assert_valid(&b, "cgns_to_aflr3 output");
        assert_eq!(b.points, m.points, "{v}");
        assert_eq!(cell_set(&b), cell_set(&m), "{v}");
        // The same faces in the same groups (the tool names them "Farfield N" and may start
        // a face at another vertex: faces are compared from their smallest vertex on, which
        // keeps their orientation).
        let rotated = |n: &[u32]| {
            let k = (0..n.len()).min_by_key(|&i| n[i]).unwrap();
            (0..n.len())
                .map(|i| n[(k + i) % n.len()])
                .collect::<Vec<u32>>()
        };
        let groups = |mesh: &Mesh| {
            let mut g: Vec<Vec<Vec<u32>>> = (0..mesh.markers.len())
                .map(|k| {
                    let mut f: Vec<Vec<u32>> = mesh
                        .boundary
                        .iter()
                        .zip(&mesh.boundary_marker)
                        .filter(|(_, &mk)| mk as usize == k)
                        .map(|((_, n), _)| rotated(n))
                        .collect();
                    f.sort();
                    f
                })
                .filter(|f| !f.is_empty())
                .collect();
            g.sort();
            g
        };
        assert_eq!(groups(&b), groups(&m), "{v}");
        // cgns_to_vtk of it (ASCII: meshio 5.3 does not read the tool's binary legacy VTK):
        // meshio sees the same cells.
        if common::have_meshio() {
            let out = d.join(format!("vtk{}", v.replace('.', "_")));
            std::fs::create_dir_all(&out).unwrap();
            common::tools::run_tool(Command::new("cgns_to_vtk").arg("-a").arg(&cgns).arg(&out));
            let s = common::meshio_summary(&out.join("Zone.vtk"));
            assert_eq!(s.points, m.points.len());
            let n: usize = ["tetra", "pyramid", "wedge", "hexahedron"]
                .iter()
                .map(|k| s.counts.get(*k).copied().unwrap_or(0))
                .sum();
            assert_eq!(n, m.cells.len(), "{v}: {:?}", s.counts);
            let pyramids = m.cells.kinds().iter().filter(|&&k| k == CellKind::Pyramid);
            assert_eq!(s.counts["pyramid"], pyramids.count());
        }
    }
}

#[test]
fn bad_ugrid_files_are_named_errors() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (_, m) = mixed(d);
    let p = d.join("m.b8.ugrid");
    write_mesh(&m, &p).unwrap();
    let bytes = std::fs::read(&p).unwrap();
    let err = |name: &str, b: &[u8]| {
        let q = d.join(name);
        std::fs::write(&q, b).unwrap();
        read_mesh(&q).unwrap_err().to_string()
    };
    // Truncated: the header's counts need more bytes than there are.
    let e = err("cut.b8.ugrid", &bytes[..bytes.len() - 100]);
    assert!(e.contains("cut.b8.ugrid") && e.contains("truncated"), "{e}");
    // The same bytes under a little-endian name: the counts make no sense.
    let e = err("swapped.lb8.ugrid", &bytes);
    assert!(e.contains("swapped.lb8.ugrid"), "{e}");
    // A node index past the end.
    let mut b = bytes.clone();
    let at = 28 + 24 * m.points.len();
    b[at..at + 4].copy_from_slice(&(m.points.len() as i32 + 5).to_be_bytes());
    let e = err("index.b8.ugrid", &b);
    assert!(e.contains("boundary triangle 1 has node"), "{e}");
    // ASCII: a bad token names its line.
    let text = "2 0 0 1 0 0 0\n0 0 0\n1 0 x\n";
    let e = err("bad.ugrid", text.as_bytes());
    assert!(e.contains("bad.ugrid:3") && e.contains("'x'"), "{e}");
    // Fortran unformatted is refused by name.
    let e = err("f.r8.ugrid", &bytes);
    assert!(e.contains("Fortran"), "{e}");
    // A .mapbc that does not say what it promises.
    std::fs::write(d.join("short.mapbc"), "3\n1 5000 a\n").unwrap();
    let e = err("short.b8.ugrid", &bytes);
    assert!(
        e.contains("short.mapbc") && e.contains("only 1 follow"),
        "{e}"
    );
    // A 2D mesh has no place in the format; nothing is written.
    let flat = read_mesh(&common::fixture("naca0012/naca0012_background.msh")).unwrap();
    let out = d.join("flat.ugrid");
    let e = write_mesh(&flat, &out).unwrap_err().to_string();
    assert!(e.contains("3D volume grids"), "{e}");
    assert!(!out.exists() && !d.join("flat.mapbc").exists());
    // Mutated files fail with an error or read; they never panic.
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    for _ in 0..300 {
        let mut b = bytes[..bytes.len().min(4000)].to_vec();
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        let i = (state as usize) % b.len();
        b[i] ^= (state >> 32) as u8 | 1;
        let _ = overmend::io::ugrid::read_bytes(&b, Path::new("z.b8.ugrid"), None);
    }
}
