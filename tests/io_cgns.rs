//! CGNS through the CGNS library (issue 13), checked by the CGNS project's own tools
//! (Debian `cgns-convert`): every file overmend writes passes `cgnscheck`; `cgns_to_vtk` of
//! it opens in meshio with the same cells; `cgns_to_aflr3` of it, and `aflr3_to_cgns` of
//! overmend's `.ugrid`, read back with the same cells and boundary groups; structured
//! zones from `plot3d_to_cgns` read as hexahedra; ADF files (`hdf2adf`) read as HDF5 ones;
//! a 3D merge from CGNS inputs to a CGNS output; `--zones-as-components`.
#![cfg(all(feature = "cgal", feature = "tetgen", feature = "cgns"))]

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use overmend::io::{read_mesh, read_zones, write_mesh};
use overmend::mesh::{CellKind, Mesh};

fn merge(inputs: &[PathBuf], out: &Path, extra: &[&str]) -> Mesh {
    let mut args: Vec<String> = vec!["merge".into()];
    args.extend(inputs.iter().map(|p| p.display().to_string()));
    args.extend(["-o".into(), out.display().to_string(), "--quiet".into()]);
    args.extend(extra.iter().map(|s| s.to_string()));
    let (code, _, err) = common::run_overmend(&args);
    assert_eq!(code, Some(0), "{err}");
    let m = read_mesh(out).unwrap();
    common::assert_valid(&m, &out.display().to_string());
    m
}

fn sphere_over_hex(dir: &Path) -> Mesh {
    merge(
        &[
            common::fixture("sphere/box_hex.msh"),
            common::fixture("sphere/sphere_overset.msh"),
        ],
        &dir.join("mixed.msh"),
        &[],
    )
}

/// Cells as (kind, nodes) sorted; with their origin when the mesh has one.
fn cells(m: &Mesh) -> Vec<(String, Vec<u32>, i64)> {
    let origin = m.cell_field("origin");
    let mut v: Vec<(String, Vec<u32>, i64)> = m
        .cells
        .iter()
        .enumerate()
        .map(|(c, (k, n))| {
            let o = origin.map_or(-9, |f| f.data[c] as i64);
            (k.name().to_string(), n.to_vec(), o)
        })
        .collect();
    v.sort();
    v
}

/// Boundary faces from their smallest vertex on (orientation kept) per marker name.
fn faces(m: &Mesh) -> Vec<(String, Vec<u32>)> {
    let mut v: Vec<(String, Vec<u32>)> = m
        .boundary
        .iter()
        .zip(&m.boundary_marker)
        .map(|((_, n), &mk)| {
            let k = (0..n.len()).min_by_key(|&i| n[i]).unwrap();
            let r: Vec<u32> = (0..n.len()).map(|i| n[(k + i) % n.len()]).collect();
            (m.marker_name(mk).unwrap_or("").to_string(), r)
        })
        .collect();
    v.sort();
    v
}

/// `cgnscheck` finds no error (warnings about optional data-class nodes are allowed).
fn cgnscheck(p: &Path) {
    let text = common::tools::run_tool(Command::new("cgnscheck").arg(p));
    assert!(
        !text.to_ascii_lowercase().contains("error"),
        "cgnscheck {}: {text}",
        p.display()
    );
    assert!(text.contains("checking complete"), "{text}");
}

#[test]
fn cgns_round_trips_with_markers_and_origin_and_passes_cgnscheck() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let m = sphere_over_hex(d);
    let p = d.join("m.cgns");
    write_mesh(&m, &p).unwrap();
    let back = read_mesh(&p).unwrap();
    common::assert_valid(&back, "m.cgns");
    assert_eq!(back.points, m.points, "points bit for bit");
    assert_eq!(cells(&back), cells(&m), "cells and their origin");
    assert_eq!(faces(&back), faces(&m), "boundary faces and names");
    // 2D: the NACA0012 merge.
    let m2 = merge(
        &[
            common::fixture("naca0012/naca0012_background.msh"),
            common::fixture("naca0012/naca0012_nearbody.msh"),
        ],
        &d.join("naca.msh"),
        &[],
    );
    let p2 = d.join("naca.cgns");
    write_mesh(&m2, &p2).unwrap();
    let back2 = read_mesh(&p2).unwrap();
    assert_eq!(back2.dim, 2);
    assert_eq!(back2.points, m2.points);
    assert_eq!(cells(&back2), cells(&m2));
    assert_eq!(faces(&back2), faces(&m2));
    if common::tools::have_cgns_tools() {
        cgnscheck(&p);
        cgnscheck(&p2);
        // ADF: the same file through the library's converter reads the same, and overmend
        // writes ADF for a `.adf.cgns` name.
        let adf = d.join("m_adf.cgns");
        common::tools::run_tool(Command::new("hdf2adf").arg(&p).arg(&adf));
        let a = read_mesh(&adf).unwrap();
        assert_eq!(cells(&a), cells(&m));
        assert_eq!(faces(&a), faces(&m));
        let ours = d.join("m.adf.cgns");
        write_mesh(&m, &ours).unwrap();
        cgnscheck(&ours);
        let head = std::fs::read(&ours).unwrap();
        assert!(!head.starts_with(b"\x89HDF"), "ADF, not HDF5");
        assert!(std::fs::read(&p).unwrap().starts_with(b"\x89HDF"));
        assert_eq!(cells(&read_mesh(&ours).unwrap()), cells(&m));
    }
}

#[test]
fn cgns_tools_read_what_overmend_writes_and_the_reverse() {
    if !common::tools::have_cgns_tools() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let m = sphere_over_hex(d);
    let p = d.join("m.cgns");
    write_mesh(&m, &p).unwrap();
    // cgns_to_vtk: meshio sees the same cells.
    if common::have_meshio() {
        let out = d.join("vtk");
        std::fs::create_dir_all(&out).unwrap();
        common::tools::run_tool(Command::new("cgns_to_vtk").arg("-a").arg(&p).arg(&out));
        let s = common::meshio_summary(&out.join("Zone.vtk"));
        assert_eq!(s.points, m.points.len());
        let count = |k: CellKind| m.cells.kinds().iter().filter(|&&x| x == k).count();
        for (name, k) in [
            ("tetra", CellKind::Tetra),
            ("pyramid", CellKind::Pyramid),
            ("wedge", CellKind::Prism),
            ("hexahedron", CellKind::Hexahedron),
        ] {
            assert_eq!(s.counts.get(name).copied().unwrap_or(0), count(k), "{name}");
        }
    }
    // cgns_to_aflr3 of overmend's CGNS: the same cells, faces in the same groups.
    let ug = d.join("t.b8.ugrid");
    common::tools::run_tool(
        Command::new("cgns_to_aflr3")
            .arg(&p)
            .arg(&ug)
            .arg(d.join("t.mapbc")),
    );
    let u = read_mesh(&ug).unwrap();
    common::assert_valid(&u, "cgns_to_aflr3 output");
    assert_eq!(u.points, m.points);
    let strip = |v: Vec<(String, Vec<u32>, i64)>| -> Vec<(String, Vec<u32>)> {
        v.into_iter().map(|(k, n, _)| (k, n)).collect()
    };
    assert_eq!(strip(cells(&u)), strip(cells(&m)));
    let groups = |mesh: &Mesh| {
        let mut by: std::collections::BTreeMap<String, Vec<Vec<u32>>> = Default::default();
        for (name, f) in faces(mesh) {
            by.entry(name).or_default().push(f);
        }
        let mut g: Vec<Vec<Vec<u32>>> = by.into_values().collect();
        g.sort();
        g
    };
    assert_eq!(groups(&u), groups(&m));
    // aflr3_to_cgns of overmend's .ugrid: overmend reads the tool's CGNS with the same cells.
    let ours = d.join("o.b8.ugrid");
    write_mesh(&m, &ours).unwrap();
    let theirs = d.join("theirs.cgns");
    common::tools::run_tool(Command::new("aflr3_to_cgns").arg(&ours).arg(&theirs));
    let t = read_mesh(&theirs).unwrap();
    assert_eq!(strip(cells(&t)), strip(cells(&m)));
    assert_eq!(groups(&t), groups(&m));
}

/// Two structured blocks of a quarter annulus (r 1..2, z 0..1) in Plot3D, converted by the
/// CGNS project's plot3d_to_cgns; the second block's ijk is left-handed, so its cells must
/// come out re-oriented, and the blocks share their interface points.
#[test]
fn structured_zones_read_as_hexahedra() {
    if !common::tools::have_cgns_tools() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let block = |t0: f64, t1: f64, ni: usize, nj: usize, swap: bool| {
        let nk = 3;
        let mut xyz = vec![Vec::new(), Vec::new(), Vec::new()];
        for k in 0..nk {
            for j in 0..nj {
                for i in 0..ni {
                    let (a, b, na, nb) = if swap { (j, i, nj, ni) } else { (i, j, ni, nj) };
                    let r = 1.0 + a as f64 / (na - 1) as f64;
                    let t = t0 + (t1 - t0) * b as f64 / (nb - 1) as f64;
                    xyz[0].push(r * t.cos());
                    xyz[1].push(r * t.sin());
                    xyz[2].push(k as f64 / (nk - 1) as f64);
                }
            }
        }
        ((ni, nj, nk), xyz)
    };
    let q = std::f64::consts::FRAC_PI_4;
    let blocks = [block(0.0, q, 5, 7, false), block(q, 2.0 * q, 7, 5, true)];
    let mut text = format!("{}\n", blocks.len());
    for ((ni, nj, nk), _) in &blocks {
        text += &format!("{ni} {nj} {nk}\n");
    }
    for (_, xyz) in &blocks {
        for c in xyz {
            let line: Vec<String> = c.iter().map(|x| format!("{x:?}")).collect();
            text += &line.join(" ");
            text += "\n";
        }
    }
    let xyz = d.join("two.xyz");
    std::fs::write(&xyz, text).unwrap();
    let cg = d.join("two.cgns");
    common::tools::run_tool(Command::new("plot3d_to_cgns").arg("-f").arg(&xyz).arg(&cg));
    let m = read_mesh(&cg).unwrap();
    common::assert_valid(&m, "two structured zones");
    assert_eq!(m.cells.len(), 4 * 6 * 2 * 2);
    assert!(m.cells.kinds().iter().all(|&k| k == CellKind::Hexahedron));
    // Welded: 2 × 5·7·3 points less the 5·3 on the interface.
    assert_eq!(m.points.len(), 2 * 105 - 15);
    let report = overmend::mesh::validate(&m);
    assert_eq!(report.regions, 1);
    // The boundary: each block's six sides (4·6·2 cells: 2·12 + 2·8 + 2·24 = 88 faces) but
    // the interface (8 faces each), which welding made interior.
    assert_eq!(m.boundary.len(), 2 * (88 - 8));
    let zones = read_zones(&cg).unwrap();
    assert_eq!(zones.len(), 2);
    assert_eq!(zones[0].1.cells.len(), 48);
    for (name, z) in &zones {
        common::assert_valid(z, name);
    }
}

#[test]
fn a_3d_merge_from_cgns_to_cgns_and_zones_as_components() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (bg, ov) = (d.join("box_tet.cgns"), d.join("sphere_overset.cgns"));
    write_mesh(
        &read_mesh(&common::fixture("sphere/box_tet.msh")).unwrap(),
        &bg,
    )
    .unwrap();
    write_mesh(
        &read_mesh(&common::fixture("sphere/sphere_overset.msh")).unwrap(),
        &ov,
    )
    .unwrap();
    let from_msh = merge(
        &[
            common::fixture("sphere/box_tet.msh"),
            common::fixture("sphere/sphere_overset.msh"),
        ],
        &d.join("ref.msh"),
        &[],
    );
    let out = d.join("merged.cgns");
    let m = merge(&[bg.clone(), ov.clone()], &out, &[]);
    assert_eq!(
        m.cells.len(),
        from_msh.cells.len(),
        "the same merge as from .msh"
    );
    assert_eq!(m.points.len(), from_msh.points.len());
    let rel = (m.total_measure() - from_msh.total_measure()).abs() / m.total_measure();
    assert!(rel < 1e-12, "{rel}");
    assert!(
        m.cell_field("origin").is_some(),
        "origin read back from FlowSolution"
    );
    if common::tools::have_cgns_tools() {
        cgnscheck(&out);
    }
    // The two components as two zones of one file (written by the CGNS library from
    // overmend's own meshes), merged with --zones-as-components.
    let two = d.join("two_zones.cgns");
    write_two_zones(&bg, &ov, &two);
    let z = merge(
        std::slice::from_ref(&two),
        &d.join("z.msh"),
        &["--zones-as-components"],
    );
    assert_eq!(z.cells.len(), from_msh.cells.len());
    // Without the flag the file is one mesh: two overlapping zones, not a merge.
    let (code, _, err) = common::run_overmend([
        "merge",
        two.to_str().unwrap(),
        "-o",
        d.join("x.msh").to_str().unwrap(),
    ]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("--zones-as-components"), "{err}");
}

/// One file with the meshes of `a` and `b` as two zones (named after the files).
fn write_two_zones(a: &Path, b: &Path, out: &Path) {
    let (ma, mb) = (read_mesh(a).unwrap(), read_mesh(b).unwrap());
    overmend::io::cgns::write_zones(&[("box_tet", &ma), ("sphere_overset", &mb)], out).unwrap();
    if common::tools::have_cgns_tools() {
        cgnscheck(out);
    }
    let zones = read_zones(out).unwrap();
    let names: Vec<&str> = zones.iter().map(|z| z.0.as_str()).collect();
    assert_eq!(names, ["box_tet", "sphere_overset"]);
}

#[test]
fn bad_cgns_files_are_named_errors() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let junk = d.join("junk.cgns");
    std::fs::write(&junk, b"not a CGNS file at all").unwrap();
    let e = read_mesh(&junk).unwrap_err().to_string();
    assert!(e.contains("junk.cgns") && e.contains("CGNS"), "{e}");
    // A real file cut short.
    let m = read_mesh(&common::fixture("sphere/box_tet.msh")).unwrap();
    let good = d.join("good.cgns");
    write_mesh(&m, &good).unwrap();
    let bytes = std::fs::read(&good).unwrap();
    let cut = d.join("cut.cgns");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let e = read_mesh(&cut).unwrap_err().to_string();
    assert!(e.contains("cut.cgns"), "{e}");
    // A polygon mesh cannot be written; nothing is left behind.
    let poly = read_mesh(&common::fixture("vtk/polygons_meshio.vtu"))
        .or_else(|_| read_mesh(&common::fixture("openfoam/aeroFoil/aeroFoil_overset")))
        .unwrap();
    assert!(poly.cells.kinds().contains(&CellKind::Polygon));
    let out = d.join("poly.cgns");
    let e = write_mesh(&poly, &out).unwrap_err().to_string();
    assert!(e.contains("polygon"), "{e}");
    assert!(!out.exists());
    // Mutated files, read by the CLI in a child process each: an error or a mesh, never a
    // crash of the C library (exit codes 0, 1 or 2 only).
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let target = d.join("mutated.cgns");
    for _ in 0..40 {
        let mut b = bytes.clone();
        for _ in 0..8 {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let i = (state as usize) % b.len();
            b[i] = (state >> 24) as u8;
        }
        std::fs::write(&target, &b).unwrap();
        let (code, _, err) = common::run_overmend(["check", target.to_str().unwrap()]);
        assert!(matches!(code, Some(0..=2)), "{code:?}: {err}");
    }
    std::fs::remove_file(&target).unwrap();
    let leftovers: Vec<_> = std::fs::read_dir(d)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

/// A MIXED section (cells and boundary faces of several kinds in one section) and a BC over an
/// element range, written by the CGNS library itself driven from Python (ctypes on Debian's
/// libcgns.so): a unit hexahedron with a pyramid on its top face.
#[test]
fn mixed_sections_written_by_the_library_read() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("mixed.cgns");
    let script = r#"
import ctypes as C, sys
lib = C.CDLL("libcgns.so")
fn, B, Z, X, S, BC = (C.c_int() for _ in range(6))
ok = lambda r: r == 0 or sys.exit("cgns call failed: %s" % lib.cg_get_error())
lib.cg_get_error.restype = C.c_char_p
ok(lib.cg_open(sys.argv[1].encode(), 1, C.byref(fn)))
ok(lib.cg_base_write(fn, b"Base", 3, 3, C.byref(B)))
ok(lib.cg_zone_write(fn, B, b"Block", (C.c_int * 3)(9, 2, 0), 3, C.byref(Z)))
pts = [(0,0,0),(1,0,0),(1,1,0),(0,1,0),(0,0,1),(1,0,1),(1,1,1),(0,1,1),(0.5,0.5,1.5)]
for k, name in enumerate([b"CoordinateX", b"CoordinateY", b"CoordinateZ"]):
    ok(lib.cg_coord_write(fn, B, Z, 4, name, (C.c_double * 9)(*[q[k] for q in pts]), C.byref(X)))
HEX, PYRA, QUAD, TRI, MIXED = 17, 12, 7, 5, 20
cells = [HEX, 1,2,3,4,5,6,7,8, PYRA, 5,6,7,8,9]
# CGNS 3.4 writes MIXED sections with their start offsets.
npe = {HEX: 8, PYRA: 5, QUAD: 4, TRI: 3}
def offsets(types):
    o = [0]
    for t in types:
        o.append(o[-1] + 1 + npe[t])
    return (C.c_int * len(o))(*o)
ok(lib.cg_poly_section_write(fn, B, Z, b"Cells", MIXED, 1, 2, 0, (C.c_int * len(cells))(*cells), offsets([HEX, PYRA]), C.byref(S)))
faces = [QUAD, 1,4,3,2, QUAD, 1,2,6,5, QUAD, 2,3,7,6, QUAD, 3,4,8,7, QUAD, 4,1,5,8,
         TRI, 5,6,9, TRI, 6,7,9, TRI, 7,8,9, TRI, 8,5,9]
ok(lib.cg_poly_section_write(fn, B, Z, b"Skin", MIXED, 3, 11, 0, (C.c_int * len(faces))(*faces), offsets([QUAD] * 5 + [TRI] * 4), C.byref(S)))
ok(lib.cg_boco_write(fn, B, Z, b"walls", 20, 6, 2, (C.c_int * 2)(3, 11), C.byref(BC)))
ok(lib.cg_close(fn))
"#;
    let out = Command::new("python3")
        .arg("-c")
        .arg(script)
        .arg(&p)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let m = read_mesh(&p).unwrap();
    common::assert_valid(&m, "MIXED sections");
    assert_eq!(m.cells.kinds(), [CellKind::Hexahedron, CellKind::Pyramid]);
    assert_eq!(m.boundary.len(), 9);
    assert!(m
        .boundary_marker
        .iter()
        .all(|&k| m.marker_name(k) == Some("walls")));
    let v = m.total_measure();
    assert!((v - (1.0 + 0.5 / 3.0)).abs() < 1e-12, "{v}");
    if common::tools::have_cgns_tools() {
        cgnscheck(&p);
    }
}
