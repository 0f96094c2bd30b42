//! The stable-toolchain side of fuzzing (FUZZING.md): every crash the cargo-fuzz targets found
//! (inputs under tests/fixtures/fuzz/<what broke>/), counts claimed in headers far beyond the
//! file's size, and seeded mutations of real fixtures per reader — no panic, and every error
//! names the file.

mod common;

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;

use common::fixture;
use overmend::io::{read_mesh, read_mesh_bytes};
use overmend::kernels::Backend;
use overmend::merge::{merge_many, MergeOptions};
use overmend::mesh::{validate, Cells, Mesh};
use overmend::Error;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Reads `bytes` as `name`; panics (failing the test) unless it reads or fails with an error
/// that names the file. Returns the error text, if any.
fn read_names_file(bytes: &[u8], name: &str) -> Option<String> {
    let path = Path::new(name);
    let res = catch_unwind(AssertUnwindSafe(|| {
        let r = read_mesh_bytes(bytes, path);
        if let Ok(m) = &r {
            let _ = validate(m);
        }
        r
    }));
    match res {
        Err(_) => panic!("{name}: the reader panicked on {} bytes", bytes.len()),
        Ok(Ok(_)) => None,
        Ok(Err(e)) => {
            if let Error::Parse { file, .. } = &e {
                assert_eq!(file, path);
            }
            let text = e.to_string();
            assert!(text.contains(name), "error does not name the file: {text}");
            Some(text)
        }
    }
}

/// A parse error for a huge claimed count, naming file and (for text formats) line.
fn assert_refused_count(bytes: &[u8], name: &str, line: Option<usize>, needle: &str) {
    let path = Path::new(name);
    match read_mesh_bytes(bytes, path) {
        Err(Error::Parse { file, line: l, msg }) => {
            assert_eq!(file, path);
            assert_eq!(l, line, "{msg}");
            assert!(msg.contains(needle), "missing '{needle}' in: {msg}");
        }
        other => panic!("{name}: expected a parse error, got {other:?}"),
    }
}

const HUGE: &str = "999999999999";

// ------------------------------------------------------------ huge counts on tiny files

#[test]
fn gmsh22_ascii_huge_node_and_element_counts() {
    let head = "$MeshFormat\n2.2 0 8\n$EndMeshFormat\n";
    let nodes = format!("{head}$Nodes\n{HUGE}\n1 0 0 0\n$EndNodes\n");
    assert_refused_count(nodes.as_bytes(), "huge.msh", Some(5), "999999999999 nodes");
    let elems = format!(
        "{head}$Nodes\n3\n1 0 0 0\n2 1 0 0\n3 0 1 0\n$EndNodes\n$Elements\n{HUGE}\n\
         1 2 0 1 2 3\n$EndElements\n"
    );
    assert_refused_count(elems.as_bytes(), "huge.msh", Some(11), "elements");
}

#[test]
fn gmsh41_ascii_huge_node_and_element_counts() {
    let head = "$MeshFormat\n4.1 0 8\n$EndMeshFormat\n";
    let nodes = format!("{head}$Nodes\n1 {HUGE} 1 {HUGE}\n2 1 0 1\n1\n0 0 0\n$EndNodes\n");
    assert_refused_count(nodes.as_bytes(), "huge.msh", Some(5), "nodes");
    let block = format!("{head}$Nodes\n1 1 1 1\n2 1 0 {HUGE}\n1\n0 0 0\n$EndNodes\n");
    assert_refused_count(block.as_bytes(), "huge.msh", Some(6), "nodes");
    let elems = format!(
        "{head}$Nodes\n1 3 1 3\n2 1 0 3\n1\n2\n3\n0 0 0\n1 0 0\n0 1 0\n$EndNodes\n\
         $Elements\n1 {HUGE} 1 {HUGE}\n2 1 2 1\n1 1 2 3\n$EndElements\n"
    );
    assert_refused_count(elems.as_bytes(), "huge.msh", Some(15), "elements");
}

fn gmsh_bin_head(version: &str) -> Vec<u8> {
    let mut b = format!("$MeshFormat\n{version} 1 8\n").into_bytes();
    b.extend_from_slice(&1i32.to_le_bytes());
    b.extend_from_slice(b"\n$EndMeshFormat\n");
    b
}

/// Binary errors have no line; their message gives the byte offset instead.
fn assert_refused_binary(bytes: &[u8], needle: &str) {
    match read_mesh_bytes(bytes, Path::new("huge_bin.msh")) {
        Err(Error::Parse { file, line, msg }) => {
            assert_eq!(file, Path::new("huge_bin.msh"));
            assert!(
                line.is_some() || msg.contains("at byte"),
                "no position: {msg}"
            );
            assert!(msg.contains(needle), "missing '{needle}' in: {msg}");
        }
        other => panic!("expected a parse error, got {other:?}"),
    }
}

#[test]
fn gmsh22_binary_huge_node_count() {
    let mut b = gmsh_bin_head("2.2");
    b.extend_from_slice(format!("$Nodes\n{HUGE}\n").as_bytes());
    b.extend_from_slice(&1i32.to_le_bytes());
    b.extend_from_slice(&[0u8; 24]);
    b.extend_from_slice(b"\n$EndNodes\n");
    assert_refused_binary(&b, "999999999999 nodes");
}

#[test]
fn gmsh41_binary_huge_node_count() {
    let mut b = gmsh_bin_head("4.1");
    b.extend_from_slice(b"$Nodes\n");
    for v in [1u64, 999_999_999_999, 1, 999_999_999_999] {
        b.extend_from_slice(&v.to_le_bytes());
    }
    b.extend_from_slice(&[0u8; 40]);
    b.extend_from_slice(b"\n$EndNodes\n");
    assert_refused_binary(&b, "nodes");
}

#[test]
fn vtk_legacy_huge_point_and_cell_counts() {
    let head = "# vtk DataFile Version 4.2\nt\nASCII\nDATASET UNSTRUCTURED_GRID\n";
    let points = format!("{head}POINTS {HUGE} double\n0 0 0\n");
    // The error names the line where the claimed data should start.
    assert_refused_count(points.as_bytes(), "huge.vtk", Some(6), "2999999999997");
    let cells = format!("{head}POINTS 3 double\n0 0 0 1 0 0 0 1 0\nCELLS {HUGE} 4\n3 0 1 2\n");
    assert_refused_count(cells.as_bytes(), "huge.vtk", Some(7), "CELLS");
    let size = format!("{head}POINTS 3 double\n0 0 0 1 0 0 0 1 0\nCELLS 1 {HUGE}\n3 0 1 2\n");
    assert_refused_count(size.as_bytes(), "huge.vtk", Some(8), "999999999999");
    let mut bin = b"# vtk DataFile Version 4.2\nt\nBINARY\nDATASET UNSTRUCTURED_GRID\n".to_vec();
    bin.extend_from_slice(format!("POINTS {HUGE} double\n").as_bytes());
    bin.extend_from_slice(&[0u8; 24]);
    // Binary files give the byte offset instead of a line.
    assert_refused_count(
        &bin,
        "huge.vtk",
        None,
        "2999999999997 values claimed, but only 24 bytes remain in the file (at byte",
    );
}

#[test]
fn vtu_huge_point_and_cell_counts() {
    let doc = |np: &str, nc: &str| {
        format!(
            "<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\" version=\"1.0\">\n\
             <UnstructuredGrid>\n<Piece NumberOfPoints=\"{np}\" NumberOfCells=\"{nc}\">\n\
             <Points><DataArray type=\"Float64\" NumberOfComponents=\"3\" format=\"ascii\">\n\
             0 0 0 1 0 0 0 1 0\n</DataArray></Points>\n<Cells>\n\
             <DataArray type=\"Int64\" Name=\"connectivity\" format=\"ascii\">0 1 2</DataArray>\n\
             <DataArray type=\"Int64\" Name=\"offsets\" format=\"ascii\">3</DataArray>\n\
             <DataArray type=\"UInt8\" Name=\"types\" format=\"ascii\">5</DataArray>\n\
             </Cells>\n</Piece>\n</UnstructuredGrid>\n</VTKFile>\n"
        )
    };
    assert!(read_names_file(doc("3", "1").as_bytes(), "ok.vtu").is_none());
    // The counts are checked where the first array they size is decoded (no allocation
    // follows them before that): the error names that array's line.
    assert_refused_count(
        doc(HUGE, "1").as_bytes(),
        "huge.vtu",
        Some(5),
        "2999999999997",
    );
    assert_refused_count(
        doc("3", HUGE).as_bytes(),
        "huge.vtu",
        Some(10),
        "999999999999",
    );
}

#[test]
fn su2_huge_point_and_element_counts() {
    let elems = format!("NDIME= 2\nNELEM= {HUGE}\n5 0 1 2 0\n");
    assert_refused_count(elems.as_bytes(), "huge.su2", Some(2), "999999999999");
    let points = format!("NDIME= 2\nNELEM= 1\n5 0 1 2 0\nNPOIN= {HUGE}\n0 0 0\n");
    assert_refused_count(points.as_bytes(), "huge.su2", Some(4), "999999999999");
    let markers = format!(
        "NDIME= 2\nNELEM= 1\n5 0 1 2 0\nNPOIN= 3\n0 0 0\n1 0 1\n0 1 2\nNMARK= 1\n\
         MARKER_TAG= wall\nMARKER_ELEMS= {HUGE}\n3 0 1\n"
    );
    assert_refused_count(markers.as_bytes(), "huge.su2", Some(10), "999999999999");
}

// ------------------------------------------------------------ seeded mutations per reader

/// One random edit of `b`: byte flips, "interesting" bytes, deleted or repeated ranges, a
/// huge number spliced in, truncation.
fn mutate(rng: &mut ChaCha8Rng, b: &mut Vec<u8>) {
    const SPICE: &[u8] = b"0123456789-+.eE $\n\t\"<>=/\x00\xff";
    if b.is_empty() {
        b.push(SPICE[rng.gen_range(0..SPICE.len())]);
        return;
    }
    let at = rng.gen_range(0..b.len());
    match rng.gen_range(0..7) {
        0 => b[at] ^= 1 << rng.gen_range(0..8),
        1 => b[at] = SPICE[rng.gen_range(0..SPICE.len())],
        2 => {
            let end = (at + rng.gen_range(1..64)).min(b.len());
            b.drain(at..end);
        }
        3 => {
            let end = (at + rng.gen_range(1..64)).min(b.len());
            let piece: Vec<u8> = b[at..end].to_vec();
            let to = rng.gen_range(0..=b.len());
            b.splice(to..to, piece);
        }
        4 => {
            let n: &[u8] =
                [&b"4294967295"[..], b"-1", b"18446744073709551616", b"1e308"][rng.gen_range(0..4)];
            b.splice(at..at, n.iter().copied());
        }
        5 => b.truncate(at),
        _ => {
            // A digit run made longer: counts grow without the data to back them.
            if b[at].is_ascii_digit() {
                b.insert(at, b'9');
                b.insert(at, b'9');
            } else {
                b[at] = b'9';
            }
        }
    }
}

/// Reads `count` mutated copies of the fixture (1-4 edits each) as `name`.
fn mutation_run(fixture_rel: &str, name: &str, seed: u64, count: usize) {
    let original = std::fs::read(fixture(fixture_rel)).unwrap();
    assert!(
        read_names_file(&original, name).is_none(),
        "{fixture_rel} must read"
    );
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut errors = 0;
    for _ in 0..count {
        let mut b = original.clone();
        for _ in 0..rng.gen_range(1..=4) {
            mutate(&mut rng, &mut b);
        }
        errors += read_names_file(&b, name).is_some() as usize;
    }
    // Most edits must be caught: a reader that accepts garbage is not robust either.
    assert!(
        errors * 4 > count,
        "{fixture_rel}: only {errors} of {count} mutations were refused"
    );
}

#[test]
fn mutated_gmsh22_ascii() {
    mutation_run("gmsh/groups_v22.msh", "mutated.msh", 22, 400);
    mutation_run("gmsh/plain_v22.msh", "mutated.msh", 220, 300);
}

#[test]
fn mutated_gmsh41_ascii() {
    mutation_run("gmsh/groups_v41.msh", "mutated.msh", 41, 400);
    mutation_run("gmsh/plain_v41.msh", "mutated.msh", 410, 300);
}

#[test]
fn mutated_gmsh22_binary() {
    mutation_run("gmsh/hole_v22_bin.msh", "mutated.msh", 2201, 300);
}

#[test]
fn mutated_gmsh41_binary() {
    mutation_run("gmsh/hole_v41_bin.msh", "mutated.msh", 4101, 300);
}

#[test]
fn mutated_vtk_legacy() {
    mutation_run("vtk/prisms_gmsh.vtk", "mutated.vtk", 42, 300);
    mutation_run(
        "../../fuzz/seeds/vtk_legacy/groups_ascii51.vtk",
        "mutated.vtk",
        51,
        300,
    );
}

#[test]
fn mutated_vtu() {
    mutation_run("vtk/prisms_meshio.vtu", "mutated.vtu", 7, 300);
    mutation_run(
        "../../fuzz/seeds/vtk_xml/groups_zlib.vtu",
        "mutated.vtu",
        8,
        300,
    );
    mutation_run(
        "../../fuzz/seeds/vtk_xml/groups_raw.vtu",
        "mutated.vtu",
        9,
        300,
    );
}

#[test]
fn mutated_su2() {
    mutation_run("su2/prisms.su2", "mutated.su2", 2, 400);
}

// ------------------------------------------------------------ the merge on mutated meshes

fn merge_base() -> [Mesh; 2] {
    [
        read_mesh(&fixture("fuzz/merge_base/background.msh")).unwrap(),
        read_mesh(&fixture("fuzz/merge_base/overset.msh")).unwrap(),
    ]
}

/// The tiny pair merges cleanly: the mutations below start from a working case.
#[test]
fn merge_base_pair_merges() {
    let [bg, ov] = merge_base();
    let opts = MergeOptions {
        backend: Backend::Native,
        ..MergeOptions::default()
    };
    let m = merge_many(vec![("bg".into(), bg), ("ov".into(), ov)], &opts).unwrap();
    common::assert_valid(m.mesh(), "merged tiny pair");
}

#[test]
fn merge_of_mutated_meshes_never_panics() {
    let base = merge_base();
    let h = [0.5, 0.15];
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let mut failures = 0;
    for round in 0..40 {
        let mut meshes = base.clone();
        for _ in 0..rng.gen_range(1..=3) {
            let w = rng.gen_range(0..2);
            let m = &mut meshes[w];
            match rng.gen_range(0..3) {
                0 => {
                    let i = rng.gen_range(0..m.points.len());
                    m.points[i].x += rng.gen_range(-2.0..2.0) * h[w];
                    m.points[i].y += rng.gen_range(-2.0..2.0) * h[w];
                }
                1 => {
                    let victim = rng.gen_range(0..m.cells.len());
                    let mut cells = Cells::new();
                    let mut marker = Vec::new();
                    for (i, (k, n)) in m.cells.iter().enumerate() {
                        if i != victim {
                            cells.push(k, n);
                            marker.push(m.cell_marker[i]);
                        }
                    }
                    m.cells = cells;
                    m.cell_marker = marker;
                }
                _ => {
                    let d = rng.gen_range(-3.0..3.0);
                    m.points.iter_mut().for_each(|p| p.x += d);
                }
            }
        }
        let [bg, ov] = meshes;
        let opts = MergeOptions {
            backend: Backend::Native,
            ..MergeOptions::default()
        };
        let r = catch_unwind(AssertUnwindSafe(|| {
            merge_many(vec![("bg".into(), bg), ("ov".into(), ov)], &opts)
        }));
        match r {
            Err(_) => panic!("round {round}: the merge panicked"),
            Ok(Ok(m)) => m.mesh().check_consistency().unwrap(),
            Ok(Err(e)) => {
                failures += 1;
                let t = e.to_string();
                assert!(
                    t.contains("bg") || t.contains("ov"),
                    "names no component: {t}"
                );
            }
        }
    }
    assert!(failures > 0, "some mutations must be refused");
}

// ------------------------------------------------------------ crashes the fuzz targets found

/// gmsh_v22_bin, gmsh_v41_bin (timeouts) and vtk_legacy (out of memory): mutated 3D meshes
/// with a few points near 1e300. The checker's spatial grid (Grid::from_boxes) multiplied the
/// cell counts of a box's three axes in u128 without saturating; the product overflowed
/// (a panic in debug builds, which these tests are), wrapped in release, and the grid then
/// bucketed one box into billions of cells. Fixed by saturating arithmetic.
#[test]
fn validate_grid_count_overflow() {
    for name in ["gmsh22_bin.msh", "gmsh41_bin.msh", "legacy.vtk"] {
        let path = fixture(&format!("fuzz/validate_grid_count_overflow/{name}"));
        let mesh = read_mesh(&path).unwrap();
        let far = mesh
            .points
            .iter()
            .map(|p| p.abs().max_element())
            .fold(0.0, f64::max);
        assert!(
            far > 1e100,
            "{name}: the input keeps its far-away point ({far})"
        );
        let report = catch_unwind(AssertUnwindSafe(|| validate(&mesh)))
            .unwrap_or_else(|_| panic!("{name}: validate panicked"));
        // The mutations folded cells over: the checker must say so, not merely survive.
        assert!(
            report
                .findings
                .iter()
                .any(|f| f.kind == overmend::mesh::FindingKind::Inverted),
            "{name}: {:?}",
            report.findings.iter().map(|f| f.kind).collect::<Vec<_>>()
        );
    }
}
