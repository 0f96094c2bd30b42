//! gmsh `.msh` reader and writer, on meshes made by gmsh 4.8.4 (tests/fixtures/gmsh/, see
//! regenerate.sh there) and on seeded random meshes.

mod common;

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use glam::DVec3;
use overmend::io::gmsh::{self, Version};
use overmend::mesh::NO_MARKER;
use overmend::{CellKind, Error, Field, Marker, Mesh};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/gmsh")
        .join(name)
}

fn read_fixture(name: &str) -> Mesh {
    gmsh::read(&fixture(name)).unwrap_or_else(|e| panic!("{name}: {e}"))
}

const HOLE: [&str; 4] = [
    "hole_v22.msh",
    "hole_v22_bin.msh",
    "hole_v41.msh",
    "hole_v41_bin.msh",
];
const BOX: [&str; 3] = ["box_v41.msh", "box_v41_bin.msh", "box_v22_bin.msh"];
const ALL: [&str; 11] = [
    "hole_v22.msh",
    "hole_v22_bin.msh",
    "hole_v41.msh",
    "hole_v41_bin.msh",
    "box_v41.msh",
    "box_v41_bin.msh",
    "box_v22_bin.msh",
    "groups_v22.msh",
    "groups_v41.msh",
    "plain_v22.msh",
    "plain_v41.msh",
];

/// Writes `bytes` to a fresh file named `name` and reads it back.
fn read_bytes(name: &str, bytes: &[u8]) -> (tempfile::TempDir, PathBuf, overmend::Result<Mesh>) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join(name);
    std::fs::write(&path, bytes).unwrap();
    let r = gmsh::read(&path);
    (dir, path, r)
}

fn round_trip(mesh: &Mesh, version: Version) -> Mesh {
    let mut out = Vec::new();
    gmsh::write(mesh, &mut out, version).unwrap();
    let (_dir, _path, r) = read_bytes("rt.msh", &out);
    r.unwrap_or_else(|e| panic!("reading back {version:?}: {e}"))
}

fn kind_counts(cells: &overmend::Cells) -> HashMap<CellKind, usize> {
    let mut c = HashMap::new();
    for &k in cells.kinds() {
        *c.entry(k).or_default() += 1;
    }
    c
}

fn marker_named(m: &Mesh, name: &str) -> u32 {
    m.markers
        .iter()
        .position(|mk| mk.name == name)
        .unwrap_or_else(|| panic!("no marker {name}")) as u32
}

/// Signed area enclosed by the boundary lines carrying `marker` (shoelace over the edges,
/// which gmsh orients along their curves).
fn loop_area(m: &Mesh, marker: u32) -> f64 {
    m.boundary
        .iter()
        .zip(&m.boundary_marker)
        .filter(|(_, &mk)| mk == marker)
        .map(|((_, n), _)| {
            let (a, b) = (m.points[n[0] as usize], m.points[n[1] as usize]);
            0.5 * (a.x * b.y - b.x * a.y)
        })
        .sum()
}

fn face_area(m: &Mesh, nodes: &[u32]) -> f64 {
    let p = |k: usize| m.points[nodes[k] as usize];
    let mut n = DVec3::ZERO;
    for k in 1..nodes.len() - 1 {
        n += (p(k) - p(0)).cross(p(k + 1) - p(0));
    }
    0.5 * n.length()
}

fn assert_points_close(a: &[DVec3], b: &[DVec3], what: &str) {
    assert_eq!(a.len(), b.len(), "{what}: point count");
    for (i, (p, q)) in a.iter().zip(b).enumerate() {
        let d = (*p - *q).abs().max_element();
        assert!(
            d <= 1e-15 * p.abs().max_element().max(1.0),
            "{what}: point {i}: {p} vs {q}"
        );
    }
}

/// Equal meshes, coordinates to a few ulps (gmsh's ASCII prints 16 digits, binary is exact).
fn assert_same_mesh(a: &Mesh, b: &Mesh, what: &str) {
    assert_eq!(a.dim, b.dim, "{what}: dim");
    assert_points_close(&a.points, &b.points, what);
    assert_eq!(a.cells, b.cells, "{what}: cells");
    assert_eq!(a.cell_marker, b.cell_marker, "{what}: cell markers");
    assert_eq!(a.boundary, b.boundary, "{what}: boundary");
    assert_eq!(
        a.boundary_marker, b.boundary_marker,
        "{what}: boundary markers"
    );
    assert_eq!(a.markers, b.markers, "{what}: markers");
}

/// Cells and boundary elements with their marker names, in a canonical order.
fn element_set(m: &Mesh) -> Vec<(usize, CellKind, Vec<u32>, Option<String>)> {
    let mut v: Vec<_> = m
        .cells
        .iter()
        .zip(&m.cell_marker)
        .map(|(c, &mk)| (0, c, mk))
        .chain(
            m.boundary
                .iter()
                .zip(&m.boundary_marker)
                .map(|(c, &mk)| (1, c, mk)),
        )
        .map(|(set, (k, n), mk)| (set, k, n.to_vec(), m.marker_name(mk).map(String::from)))
        .collect();
    v.sort();
    v
}

/// Like [`element_set`], with vertices given by their coordinates' bits.
type GeomElement = (usize, CellKind, Vec<[u64; 3]>, Option<String>);
fn geometric_set(m: &Mesh) -> Vec<GeomElement> {
    let mut v: Vec<_> = element_set(m)
        .into_iter()
        .map(|(set, k, n, mk)| {
            let xyz = n
                .iter()
                .map(|&i| m.points[i as usize].to_array().map(f64::to_bits))
                .collect();
            (set, k, xyz, mk)
        })
        .collect();
    v.sort();
    v
}

#[test]
fn hole_variants_read_to_the_same_mesh() {
    let meshes: Vec<Mesh> = HOLE.iter().map(|f| read_fixture(f)).collect();
    for (m, f) in meshes.iter().zip(HOLE).skip(1) {
        assert_same_mesh(&meshes[0], m, f);
    }
    let m = &meshes[0];
    assert!(m.check_consistency().is_ok());
    assert_eq!(m.dim, 2);
    assert!(m.points.iter().all(|p| p.z == 0.0));
    let kinds = kind_counts(&m.cells);
    assert!(kinds[&CellKind::Triangle] > 0 && kinds[&CellKind::Quad] > 0);
    assert_eq!(kinds.len(), 2);
    assert!(m.boundary.kinds().iter().all(|&k| k == CellKind::Line));
}

#[test]
fn hole_markers_and_area() {
    for f in HOLE {
        let m = read_fixture(f);
        let names: Vec<(&str, usize)> = m
            .markers
            .iter()
            .map(|mk| (mk.name.as_str(), mk.dim))
            .collect();
        assert_eq!(names, [("wall", 1), ("farfield", 1), ("fluid", 2)], "{f}");
        let (wall, far, fluid) = (
            marker_named(&m, "wall"),
            marker_named(&m, "farfield"),
            marker_named(&m, "fluid"),
        );
        assert!(m.cell_marker.iter().all(|&c| c == fluid), "{f}");
        assert!(
            m.boundary_marker.iter().all(|&b| b == wall || b == far),
            "{f}"
        );
        // Wall points are on the circle of radius 0.5 around (2, 2), farfield ones on the
        // square's sides.
        for ((_, n), &mk) in m.boundary.iter().zip(&m.boundary_marker) {
            for &i in n {
                let p = m.points[i as usize];
                if mk == wall {
                    assert!(
                        ((p.truncate() - glam::DVec2::splat(2.0)).length() - 0.5).abs() < 1e-12
                    );
                } else {
                    let side = [p.x, p.y, 4.0 - p.x, 4.0 - p.y];
                    assert!(side.iter().any(|s| s.abs() < 1e-12), "{f}: {p}");
                }
            }
        }
        // The cells tile the region between the two boundary polygons exactly.
        let expected = loop_area(&m, far).abs() - loop_area(&m, wall).abs();
        let measures: Vec<f64> = (0..m.cells.len()).map(|i| m.cell_measure(i)).collect();
        assert!(
            measures.iter().all(|&a| a > 0.0),
            "{f}: a cell is not counter-clockwise"
        );
        let total: f64 = measures.iter().sum();
        assert!(
            (total - expected).abs() < 1e-12 * expected,
            "{f}: {total} vs {expected}"
        );
        assert!(expected < 16.0 && expected > 16.0 - std::f64::consts::PI * 0.25);
        common::assert_conformal(&m, f);
    }
}

#[test]
fn box_reads_every_solid_kind_and_fills_the_box() {
    let first = read_fixture(BOX[0]);
    for f in BOX {
        let m = read_fixture(f);
        // gmsh's 2.2 binary writer groups elements by type, so compare element sets.
        assert!(
            element_set(&first) == element_set(&m),
            "{f}: elements differ"
        );
        assert_points_close(&m.points, &first.points, f);
        assert_eq!(m.markers, first.markers, "{f}");
        assert_eq!(m.dim, 3);
        let kinds = kind_counts(&m.cells);
        for k in [
            CellKind::Tetra,
            CellKind::Pyramid,
            CellKind::Prism,
            CellKind::Hexahedron,
        ] {
            assert!(
                kinds.get(&k).copied().unwrap_or(0) > 0,
                "{f}: no {}",
                k.name()
            );
        }
        // Positive volumes check gmsh's prism and pyramid node order against overmend's.
        for i in 0..m.cells.len() {
            assert!(
                m.cell_measure(i) > 0.0,
                "{f}: {} {i}",
                m.cells.kind(i).name()
            );
        }
        assert!(
            (m.total_measure() - 2.0).abs() < 1e-12,
            "{f}: volume {}",
            m.total_measure()
        );
        common::assert_conformal(&m, f);
        let solid = marker_named(&m, "solid");
        assert!(m.cell_marker.iter().all(|&c| c == solid));
        assert_eq!(m.markers[solid as usize].dim, 3);
        let mut area: HashMap<&str, f64> = HashMap::new();
        for ((_, n), &mk) in m.boundary.iter().zip(&m.boundary_marker) {
            let mk = &m.markers[mk as usize];
            assert_eq!(mk.dim, 2);
            *area.entry(mk.name.as_str()).or_default() += face_area(&m, n);
        }
        for (name, a) in [("inlet", 1.0), ("outlet", 1.0), ("walls", 8.0)] {
            assert!(
                (area[name] - a).abs() < 1e-12,
                "{f}: {name} area {}",
                area[name]
            );
        }
    }
}

#[test]
fn element_in_two_groups_takes_the_first() {
    for f in ["groups_v22.msh", "groups_v41.msh"] {
        let m = read_fixture(f);
        assert_eq!(
            m.markers,
            [
                Marker {
                    name: "bottom".into(),
                    tag: 1,
                    dim: 1
                },
                Marker {
                    name: "all".into(),
                    tag: 2,
                    dim: 1
                },
                Marker {
                    name: "physical_7".into(),
                    tag: 7,
                    dim: 2
                },
            ],
            "{f}"
        );
        // gmsh 2.2 repeats the bottom edge once per group; it must appear once.
        assert_eq!(m.boundary.len(), 4, "{f}");
        for ((_, n), &mk) in m.boundary.iter().zip(&m.boundary_marker) {
            let bottom = n.iter().all(|&i| m.points[i as usize].y == 0.0);
            let want = if bottom { "bottom" } else { "all" };
            assert_eq!(m.marker_name(mk), Some(want), "{f}");
        }
        assert!(m
            .cell_marker
            .iter()
            .all(|&c| m.marker_name(c) == Some("physical_7")));
        assert!((m.total_measure() - 1.0).abs() < 1e-14);
        common::assert_conformal(&m, f);
    }
}

#[test]
fn no_physical_groups_means_no_markers_and_points_dropped() {
    let a = read_fixture("plain_v22.msh");
    let b = read_fixture("plain_v41.msh");
    assert_same_mesh(&a, &b, "plain");
    for m in [a, b] {
        assert!(m.markers.is_empty());
        assert!(m
            .cell_marker
            .iter()
            .chain(&m.boundary_marker)
            .all(|&c| c == NO_MARKER));
        // gmsh saved point elements too; they are not boundary elements of a 2D mesh.
        assert!(m.boundary.kinds().iter().all(|&k| k == CellKind::Line));
        assert!((m.total_measure() - 1.0).abs() < 1e-14);
        common::assert_conformal(&m, "plain");
    }
}

#[test]
fn read_mesh_dispatches_msh_to_gmsh() {
    let m = overmend::io::read_mesh(&fixture("hole_v41_bin.msh")).unwrap();
    assert_same_mesh(&m, &read_fixture("hole_v41.msh"), "read_mesh");
}

fn with_fields(mut m: Mesh, seed: u64) -> Mesh {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let np = m.points.len();
    let nc = m.cells.len();
    m.point_fields.push(Field {
        name: "velocity".into(),
        components: 3,
        data: (0..3 * np).map(|_| rng.gen_range(-1e3..1e3)).collect(),
    });
    m.cell_fields.push(Field {
        name: "rank of cell".into(),
        components: 1,
        data: (0..nc).map(|_| rng.gen::<f64>() * 1e-200).collect(),
    });
    m
}

#[test]
fn round_trip_of_fixtures_is_exact() {
    for f in [
        "hole_v41.msh",
        "box_v41.msh",
        "groups_v22.msh",
        "plain_v41.msh",
    ] {
        let m = with_fields(read_fixture(f), 7);
        for v in [Version::V22, Version::V41] {
            let back = round_trip(&m, v);
            assert_eq!(back, m, "{f} through {v:?}");
        }
    }
}

/// A random mesh with interleaved kinds and markers; geometry is meaningless but every
/// index is valid, and coordinates span many magnitudes.
fn random_mesh(rng: &mut ChaCha8Rng, dim: usize) -> Mesh {
    let mut m = Mesh::new(dim);
    let np = rng.gen_range(8..60);
    for _ in 0..np {
        let mut c = [0.0; 3];
        for x in c.iter_mut().take(dim) {
            let mant: f64 = rng.gen_range(-1.0..1.0);
            *x = mant * 10f64.powi(rng.gen_range(-30..30));
        }
        m.points.push(DVec3::from_array(c));
    }
    let cell_kinds: &[CellKind] = if dim == 2 {
        &[CellKind::Triangle, CellKind::Quad]
    } else {
        &[
            CellKind::Tetra,
            CellKind::Pyramid,
            CellKind::Prism,
            CellKind::Hexahedron,
        ]
    };
    let bnd_kinds: &[CellKind] = if dim == 2 {
        &[CellKind::Line]
    } else {
        &[CellKind::Triangle, CellKind::Quad]
    };
    let nm = rng.gen_range(0..4);
    for k in 0..nm {
        let d = if rng.gen_bool(0.5) { dim } else { dim - 1 };
        m.markers.push(Marker {
            name: format!("group {k}"),
            tag: rng.gen_range(1..50) * 10 + k,
            dim: d,
        });
    }
    let pick = |rng: &mut ChaCha8Rng, m: &Mesh, d: usize| -> u32 {
        let ok: Vec<u32> = (0..m.markers.len() as u32)
            .filter(|&i| m.markers[i as usize].dim == d)
            .collect();
        if ok.is_empty() || rng.gen_bool(0.3) {
            NO_MARKER
        } else {
            ok[rng.gen_range(0..ok.len())]
        }
    };
    for _ in 0..rng.gen_range(0..40) {
        let k = cell_kinds[rng.gen_range(0..cell_kinds.len())];
        let nodes: Vec<u32> = (0..k.vertex_count().unwrap())
            .map(|_| rng.gen_range(0..np) as u32)
            .collect();
        let mk = pick(rng, &m, dim);
        m.push_cell(k, &nodes, mk);
    }
    for _ in 0..rng.gen_range(0..30) {
        let k = bnd_kinds[rng.gen_range(0..bnd_kinds.len())];
        let nodes: Vec<u32> = (0..k.vertex_count().unwrap())
            .map(|_| rng.gen_range(0..np) as u32)
            .collect();
        let mk = pick(rng, &m, dim - 1);
        m.push_boundary(k, &nodes, mk);
    }
    m
}

#[test]
fn round_trip_of_random_meshes_is_exact() {
    let mut rng = ChaCha8Rng::seed_from_u64(0x6d5f);
    for case in 0..60 {
        let dim = 2 + case % 2;
        let mut m = random_mesh(&mut rng, dim);
        if m.cells.is_empty() {
            // Without cells the file holds no element of dimension `dim`.
            continue;
        }
        m = with_fields(m, case as u64);
        for v in [Version::V22, Version::V41] {
            // Unmarked elements beside marked ones come back in an `unmarked` group.
            let expected = overmend::io::gmsh::with_unmarked_named(&m).into_owned();
            assert_eq!(round_trip(&m, v), expected, "case {case}, {v:?}");
        }
    }
}

#[test]
fn write_mesh_picks_gmsh_by_extension_and_writes_atomically() {
    let dir = tempfile::tempdir().unwrap();
    let m = read_fixture("box_v41_bin.msh");
    let path = dir.path().join("out.msh");
    overmend::io::write_mesh(&m, &path).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.starts_with("$MeshFormat\n4.1 0 8\n"));
    assert_eq!(overmend::io::read_mesh(&path).unwrap(), m);
    let p22 = dir.path().join("out22.msh");
    overmend::io::write_mesh_as(&m, &p22, overmend::io::Format::Gmsh22).unwrap();
    assert!(std::fs::read_to_string(&p22)
        .unwrap()
        .starts_with("$MeshFormat\n2.2 0 8\n"));
    assert_eq!(overmend::io::read_mesh(&p22).unwrap(), m);
    // Only the two results are left in the folder (no temporary files).
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 2);
}

#[test]
fn writer_refuses_what_gmsh_cannot_hold() {
    let base = read_fixture("groups_v41.msh");
    let fails = |m: &Mesh, what: &str| {
        for v in [Version::V22, Version::V41] {
            let e = gmsh::write(m, &mut Vec::new(), v).expect_err(what);
            assert_eq!(e.kind(), std::io::ErrorKind::InvalidInput, "{what}");
        }
    };
    let mut m = base.clone();
    m.push_cell(CellKind::Polygon, &[0, 1, 2, 3, 4], NO_MARKER);
    fails(&m, "polygon");
    let mut m = base.clone();
    m.markers[0].tag = 0;
    fails(&m, "tag 0");
    let mut m = base.clone();
    m.markers[1].tag = m.markers[0].tag;
    fails(&m, "duplicate tag");
    let mut m = base.clone();
    m.markers[2].dim = 1;
    fails(&m, "marker dimension differs from its cells'");
    let mut m = base.clone();
    m.markers[0].name = "say \"hi\"".into();
    fails(&m, "quote in name");
}

// ---------------------------------------------------------------- hand-made inputs

#[test]
fn sparse_node_tags_and_parametric_nodes() {
    // Tags out of order and far apart; the curve block is parametric (x y z u).
    let text = "$MeshFormat\n4.1 0 8\n$EndMeshFormat\n\
        $Nodes\n2 4 3 9000000000\n\
        2 1 0 3\n9000000000\n3\n77\n0 0 0\n1 0 0\n0 1 0\n\
        1 4 1 1\n500\n0.5 0.5 0 0.25\n\
        $EndNodes\n\
        $Elements\n2 2 1 2\n2 1 2 1\n1 77 9000000000 3\n1 4 1 1\n2 500 77\n$EndElements\n";
    let (_d, _p, r) = read_bytes("sparse.msh", text.as_bytes());
    let m = r.unwrap();
    assert_eq!(
        m.points,
        [
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(1.0, 0.0, 0.0),
            DVec3::new(0.0, 1.0, 0.0),
            DVec3::new(0.5, 0.5, 0.0)
        ]
    );
    assert_eq!(m.cells.nodes(0), [2, 0, 1]);
    assert_eq!(m.boundary.nodes(0), [3, 2]);
    assert_eq!(m.cell_marker, [NO_MARKER]);
}

/// A 2.2 binary file with the given endianness: a unit square as two triangles, each in
/// physical group 5, with unused node 9.
fn binary_v22(big: bool) -> Vec<u8> {
    let i = |v: i32| {
        if big {
            v.to_be_bytes()
        } else {
            v.to_le_bytes()
        }
    };
    let f = |v: f64| {
        if big {
            v.to_be_bytes()
        } else {
            v.to_le_bytes()
        }
    };
    let mut b = b"$MeshFormat\n2.2 1 8\n".to_vec();
    b.extend(i(1));
    b.extend(b"\n$EndMeshFormat\n$Nodes\n5\n");
    for (tag, x, y) in [
        (1, 0.0, 0.0),
        (2, 1.0, 0.0),
        (3, 1.0, 1.0),
        (4, 0.0, 1.0),
        (9, 0.5, 0.5),
    ] {
        b.extend(i(tag));
        for c in [x, y, 0.0] {
            b.extend(f(c));
        }
    }
    b.extend(b"\n$EndNodes\n$Elements\n2\n");
    for v in [2, 2, 2] {
        b.extend(i(v)); // type 2, 2 elements, 2 tags
    }
    for rec in [[1, 5, 1, 1, 2, 3], [2, 5, 1, 1, 3, 4]] {
        for v in rec {
            b.extend(i(v));
        }
    }
    b.extend(b"\n$EndElements\n");
    b
}

#[test]
fn binary_of_either_endianness() {
    let (_d1, _p1, le) = read_bytes("le.msh", &binary_v22(false));
    let (_d2, _p2, be) = read_bytes("be.msh", &binary_v22(true));
    let (le, be) = (le.unwrap(), be.unwrap());
    assert_eq!(le, be);
    assert_eq!(le.points.len(), 5);
    assert_eq!(le.cells.nodes(1), [0, 2, 3]);
    assert_eq!(
        le.markers,
        [Marker {
            name: "physical_5".into(),
            tag: 5,
            dim: 2
        }]
    );
    assert!((le.total_measure() - 1.0).abs() < 1e-15);
}

#[test]
fn unknown_sections_are_skipped() {
    let text = std::fs::read_to_string(fixture("hole_v41.msh")).unwrap();
    let extra = "$Comments\nnot $Nodes, and a line with $EndComment\n$EndComments\n\
                 $Periodic\n0\n$EndPeriodic\n";
    let changed = text
        .clone()
        .replacen("$Nodes\n", &format!("{extra}$Nodes\n"), 1)
        + "$NodeData\n1\n\"temperature\"\n1\n0.0\n3\n0\n1\n2\n1 10.5\n3 -2\n$EndNodeData\n";
    let (_d, _p, r) = read_bytes("extra.msh", changed.as_bytes());
    let m = r.unwrap();
    assert_same_mesh(&m, &read_fixture("hole_v41.msh"), "with extra sections");
    let t = m.point_field("temperature").unwrap();
    assert_eq!((t.data[0], t.data[2]), (10.5, -2.0));
    assert!(t.data[1].is_nan());
    // A data section may not claim an array far larger than the file.
    let huge = text + "$NodeData\n1\n\"t\"\n0\n3\n0\n1000\n0\n$EndNodeData\n";
    let (_, shown) = parse_error(huge.as_bytes());
    assert!(shown.contains("larger than the file"), "{shown}");
}

// ---------------------------------------------------------------- malformed inputs

/// Reads `bytes` and returns the parse error's line and its Display, checking that the
/// Display names the file.
fn parse_error(bytes: &[u8]) -> (Option<usize>, String) {
    let (_d, path, r) = read_bytes("bad input.msh", bytes);
    match r {
        Err(e @ Error::Parse { .. }) => {
            let Error::Parse { line, .. } = e else {
                unreachable!()
            };
            let shown = e.to_string();
            assert!(
                shown.starts_with(&path.display().to_string()),
                "error does not name the file: {shown}"
            );
            (line, shown)
        }
        Err(e) => panic!("not a parse error: {e}"),
        Ok(_) => panic!("malformed input was accepted"),
    }
}

fn lines_of(name: &str) -> Vec<String> {
    std::fs::read_to_string(fixture(name))
        .unwrap()
        .lines()
        .map(String::from)
        .collect()
}

fn join(lines: &[String]) -> Vec<u8> {
    let mut s = lines.join("\n");
    s.push('\n');
    s.into_bytes()
}

/// 0-based index of the first line equal to `what` at or after `from`.
fn find(lines: &[String], what: &str, from: usize) -> usize {
    from + lines[from..].iter().position(|l| l.trim() == what).unwrap()
}

fn expect(bytes: &[u8], line: Option<usize>, words: &[&str]) {
    let (l, shown) = parse_error(bytes);
    assert_eq!(l, line, "{shown}");
    for w in words {
        assert!(shown.contains(w), "'{shown}' lacks '{w}'");
    }
}

#[test]
fn truncated_ascii_files() {
    for f in ["hole_v22.msh", "hole_v41.msh", "box_v41.msh"] {
        let lines = lines_of(f);
        let n = lines.len();
        for cut in [1, 3, n / 4, n / 2, 3 * n / 4, n - 1] {
            let (line, shown) = parse_error(&join(&lines[..cut]));
            assert!(shown.contains("truncated"), "{f} cut at {cut}: {shown}");
            // A cut between sections leaves no line to blame.
            let between = shown.contains("no $Nodes") || shown.contains("no $Elements");
            assert_eq!(line.is_some(), !between, "{shown}");
        }
    }
}

#[test]
fn corrupt_number_names_its_line() {
    let mut l = lines_of("hole_v22.msh");
    let k = find(&l, "$Nodes", 0) + 5;
    l[k] = format!("{} 0.5.3 0 0", l[k].split(' ').next().unwrap());
    expect(
        &join(&l),
        Some(k + 1),
        &["garbage", "x coordinate", "'0.5.3'"],
    );

    let mut l = lines_of("hole_v41.msh");
    let k = find(&l, "$Elements", 0) + 5;
    l[k] = l[k].replacen(' ', " 1e3 ", 1);
    expect(&join(&l), Some(k + 1), &["garbage", "node tag", "'1e3'"]);
}

#[test]
fn wrong_counts() {
    // 2.2: one node more than listed.
    let mut l = lines_of("hole_v22.msh");
    let k = find(&l, "$Nodes", 0) + 1;
    let n: usize = l[k].parse().unwrap();
    l[k] = (n + 1).to_string();
    let end = find(&l, "$EndNodes", 0);
    expect(&join(&l), Some(end + 1), &["wrong count", "$EndNodes"]);
    // 2.2: one node fewer.
    l[k] = (n - 1).to_string();
    expect(&join(&l), Some(end), &["expected $EndNodes"]);
    // 2.2: an element line with an extra node.
    let mut l = lines_of("hole_v22.msh");
    let k = find(&l, "$Elements", 0) + 3;
    l[k].push_str(" 1");
    expect(&join(&l), Some(k + 1), &["too many entries"]);
    // 4.1: a block claims more elements than the header.
    let mut l = lines_of("hole_v41.msh");
    let k = find(&l, "$Elements", 0) + 1;
    let mut h: Vec<usize> = l[k].split(' ').map(|t| t.parse().unwrap()).collect();
    h[1] -= 1;
    l[k] = h
        .iter()
        .map(|v| v.to_string())
        .collect::<Vec<_>>()
        .join(" ");
    let (_, shown) = parse_error(&join(&l));
    assert!(shown.contains("wrong count"), "{shown}");
    // 4.1: the $Nodes header claims far more nodes than the file can hold; no allocation.
    let mut l = lines_of("hole_v41.msh");
    let k = find(&l, "$Nodes", 0) + 1;
    l[k] = "17 99999999999999 1 99999999999999".into();
    expect(&join(&l), Some(k + 1), &["99999999999999 nodes claimed"]);
}

#[test]
fn bad_node_references_and_tags() {
    let mut l = lines_of("hole_v41.msh");
    let k = find(&l, "$Elements", 0) + 3;
    let mut t: Vec<&str> = l[k].split_whitespace().collect();
    t[1] = "9999";
    l[k] = t.join(" ");
    expect(
        &join(&l),
        Some(k + 1),
        &["node tag 9999", "does not define"],
    );

    let mut l = lines_of("hole_v22.msh");
    let k = find(&l, "$Nodes", 0) + 3;
    l[k] = format!("1{}", &l[k][1..]); // node 2 becomes a second node 1
    let (_, shown) = parse_error(&join(&l));
    assert!(shown.contains("node tag 1 is defined twice"), "{shown}");
}

#[test]
fn unknown_and_higher_order_types() {
    let base = lines_of("hole_v41.msh");
    // Walk the 4.1 element blocks to the first triangle block header.
    let mut k = find(&base, "$Elements", 0) + 2;
    loop {
        let h: Vec<usize> = base[k].split(' ').map(|t| t.parse().unwrap()).collect();
        if h[2] == 2 {
            break;
        }
        k += 1 + h[3];
    }
    for (t, words) in [
        ("999", vec!["unknown element type 999"]),
        (
            "9",
            vec!["element type 9", "6-node second-order triangle", "linear"],
        ),
        ("37", vec!["element type 37", "not supported"]),
    ] {
        let mut l = base.clone();
        let mut h: Vec<&str> = l[k].split(' ').collect();
        h[2] = t;
        l[k] = h.join(" ");
        expect(&join(&l), Some(k + 1), &words);
    }
    let mut l = lines_of("hole_v22.msh");
    let k = find(&l, "$Elements", 0) + 2;
    let mut t: Vec<&str> = l[k].split(' ').collect();
    t[1] = "8";
    l[k] = t.join(" ");
    expect(
        &join(&l),
        Some(k + 1),
        &["element type 8 (3-node second-order line)"],
    );
}

#[test]
fn missing_end_markers_and_versions() {
    let mut l = lines_of("hole_v41.msh");
    let k = find(&l, "$EndNodes", 0);
    l[k] = "$EndNodez".into();
    expect(&join(&l), Some(k + 1), &["expected $EndNodes", "$EndNodez"]);

    let l = lines_of("hole_v41.msh");
    let mut with_open = l.clone();
    with_open.insert(3, "$Periodic".into());
    with_open.insert(4, "1".into());
    expect(&join(&with_open), Some(4), &["missing $EndPeriodic"]);

    for (v, words) in [
        ("4.0 0 8", vec!["MSH 4.0 is not supported"]),
        ("3.0 0 8", vec!["unsupported MSH version '3.0'"]),
        ("4.1 2 8", vec!["file type 2"]),
    ] {
        let mut l = l.clone();
        l[1] = v.into();
        expect(&join(&l), Some(2), &words);
    }
    expect(b"$NOD\n1\n1 0 0 0\n$ENDNOD\n", Some(1), &["MSH version 1"]);
    expect(b"hello\n", Some(1), &["not a gmsh file"]);
    expect(b"", Some(1), &["empty file"]);
}

#[test]
fn non_planar_surface_mesh() {
    let mut l = lines_of("hole_v22.msh");
    let k = find(&l, "$Nodes", 0) + 7;
    let t: Vec<String> = l[k].split(' ').map(String::from).collect();
    l[k] = format!("{} {} {} 0.25", t[0], t[1], t[2]);
    expect(
        &join(&l),
        None,
        &["not planar in z = 0", &format!("node {}", t[0])],
    );
}

#[test]
fn only_lines_is_not_a_mesh() {
    let text = "$MeshFormat\n2.2 0 8\n$EndMeshFormat\n$Nodes\n2\n1 0 0 0\n2 1 0 0\n$EndNodes\n\
                $Elements\n1\n1 1 2 0 1 1 2\n$EndElements\n";
    expect(text.as_bytes(), None, &["no 2D or 3D elements"]);
}

#[test]
fn malformed_binary_files_give_byte_offsets() {
    let bytes = std::fs::read(fixture("hole_v41_bin.msh")).unwrap();
    for frac in [0.2, 0.5, 0.9] {
        let cut = (bytes.len() as f64 * frac) as usize;
        let (line, shown) = parse_error(&bytes[..cut]);
        assert_eq!(line, None, "{shown}");
        assert!(
            shown.contains("at byte") && shown.contains("truncated"),
            "{shown}"
        );
    }
    // The endianness check integer (just after "4.1 1 8\n").
    let at = bytes.windows(8).position(|w| w == b"4.1 1 8\n").unwrap() + 8;
    let mut b = bytes.clone();
    b[at..at + 4].copy_from_slice(&[7, 0, 0, 0]);
    let (_, shown) = parse_error(&b);
    assert!(
        shown.contains(&format!("at byte {at}")) && shown.contains("endianness"),
        "{shown}"
    );
    // The size_t node count in the $Nodes header, made huge.
    let at = bytes.windows(7).position(|w| w == b"$Nodes\n").unwrap() + 7 + 8;
    let mut b = bytes.clone();
    b[at..at + 8].copy_from_slice(&(1u64 << 60).to_le_bytes());
    let (_, shown) = parse_error(&b);
    assert!(shown.contains("nodes claimed"), "{shown}");
    // A 2.2 binary element referring to an undefined node.
    let mut b = binary_v22(false);
    let n = b.len();
    b[n - 22..n - 18].copy_from_slice(&77i32.to_le_bytes());
    let (_, shown) = parse_error(&b);
    assert!(
        shown.contains("at byte") && shown.contains("node tag 77"),
        "{shown}"
    );
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, failure_persistence: None, ..ProptestConfig::default() })]

    /// Cutting a fixture anywhere fails cleanly, unless only trailing blanks are cut.
    #[test]
    fn truncation_never_panics(which in 0..ALL.len(), frac in 0.0..1.0f64) {
        let bytes = std::fs::read(fixture(ALL[which])).unwrap();
        let cut = (bytes.len() as f64 * frac) as usize;
        let (_d, path, r) = read_bytes("cut.msh", &bytes[..cut]);
        let complete = bytes[..cut].ends_with(b"$EndElements");
        match r {
            Ok(_) => prop_assert!(complete, "accepted a file cut at {cut}"),
            Err(e @ Error::Parse { .. }) => {
                prop_assert!(e.to_string().starts_with(&path.display().to_string()));
            }
            Err(e) => prop_assert!(false, "not a parse error: {e}"),
        }
    }

    /// Overwriting bytes anywhere never panics; a failure is a parse error naming the file.
    #[test]
    fn mutation_never_panics(
        which in 0..ALL.len(),
        edits in proptest::collection::vec((0.0..1.0f64, any::<u8>()), 1..4),
    ) {
        let mut bytes = std::fs::read(fixture(ALL[which])).unwrap();
        for (frac, b) in edits {
            let at = ((bytes.len() as f64 * frac) as usize).min(bytes.len() - 1);
            bytes[at] = b;
        }
        let (_d, path, r) = read_bytes("mutated.msh", &bytes);
        match r {
            Ok(m) => prop_assert!(m.check_consistency().is_ok()),
            Err(e @ Error::Parse { .. }) => {
                prop_assert!(e.to_string().starts_with(&path.display().to_string()));
            }
            Err(e) => prop_assert!(false, "not a parse error: {e}"),
        }
    }
}

// ---------------------------------------------------------------- meshio

/// meshio reads what we write (CI installs it; skipped with a message where it is missing).
#[test]
fn meshio_reads_our_files() {
    if !common::have_meshio() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    for f in ["hole_v41.msh", "box_v41.msh"] {
        let m = with_fields(read_fixture(f), 3);
        let mut want: HashMap<String, usize> = HashMap::new();
        for &k in m.cells.kinds().iter().chain(m.boundary.kinds()) {
            let name = match k {
                CellKind::Prism => "wedge",
                k => k.name(),
            };
            *want.entry(name.to_string()).or_default() += 1;
        }
        for v in [Version::V22, Version::V41] {
            let path = dir.path().join(format!("{v:?}_{f}"));
            let mut out = Vec::new();
            let mut m = m.clone();
            if v == Version::V22 {
                // meshio 5.3.5's 2.2 reader cannot split any $ElementData (it takes the
                // length of (type, data) pairs, 2, for block sizes).
                m.cell_fields.clear();
            }
            gmsh::write(&m, &mut out, v).unwrap();
            std::fs::write(&path, out).unwrap();
            let script = "import sys, collections, meshio\n\
                m = meshio.read(sys.argv[1])\n\
                c = collections.Counter()\n\
                for b in m.cells: c[b.type] += len(b.data)\n\
                print('OM', len(m.points))\n\
                print('OM', ' '.join(f'{k}={v}' for k, v in sorted(c.items())))\n\
                print('OM', ' '.join(sorted(m.point_data)))\n\
                print('OM', ' '.join(f'{k}={sum(len(d) for d in v)}' for k, v in m.cell_data.items() if not k.startswith('gmsh:')))\n";
            let o = std::process::Command::new("python3")
                .args(["-c", script, path.to_str().unwrap()])
                .output()
                .unwrap();
            assert!(
                o.status.success(),
                "meshio failed on {v:?} {f}: {}",
                String::from_utf8_lossy(&o.stderr)
            );
            let out = String::from_utf8(o.stdout).unwrap();
            // meshio may print blank lines or warnings of its own.
            let lines: Vec<&str> = out.lines().filter_map(|l| l.strip_prefix("OM ")).collect();
            assert_eq!(lines.len(), 4, "{out}");
            assert_eq!(
                lines[0].parse::<usize>().unwrap(),
                m.points.len(),
                "{v:?} {f}"
            );
            let got: HashMap<String, usize> = lines[1]
                .split(' ')
                .map(|kv| {
                    let (k, v) = kv.split_once('=').unwrap();
                    (k.to_string(), v.parse().unwrap())
                })
                .collect();
            assert_eq!(got, want, "{v:?} {f}");
            assert!(
                lines[2].split(' ').any(|n| n == "velocity"),
                "{v:?} {f}: {}",
                lines[2]
            );
            // Cell data covers every element, boundary ones included (NaN there).
            let n_all = m.cells.len() + m.boundary.len();
            let cell_data = if v == Version::V41 {
                format!("rank of cell={n_all}")
            } else {
                String::new()
            };
            assert_eq!(lines[3], cell_data, "{v:?} {f}");
        }
    }
}

/// gmsh itself reads what we write: re-saved by gmsh, the file reads back to the same
/// elements and groups (skipped with a message where gmsh is missing).
#[test]
fn gmsh_reads_our_files() {
    if !common::have_gmsh() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    for f in ["hole_v41.msh", "box_v41.msh"] {
        let m = read_fixture(f);
        for v in [Version::V22, Version::V41] {
            let ours = dir.path().join(format!("ours_{v:?}_{f}"));
            let again = dir.path().join(format!("gmsh_{v:?}_{f}"));
            let mut out = Vec::new();
            gmsh::write(&m, &mut out, v).unwrap();
            std::fs::write(&ours, out).unwrap();
            let o = std::process::Command::new("gmsh")
                .arg(&ours)
                .args(["-0", "-format", "msh41", "-bin", "-o"])
                .arg(&again)
                .output()
                .unwrap();
            let log = String::from_utf8_lossy(&o.stdout);
            assert!(
                o.status.success() && !log.contains("Error"),
                "gmsh on {v:?} {f}: {log}"
            );
            // gmsh renumbers the nodes: compare elements by their (exact, binary) coordinates.
            let back = gmsh::read(&again).unwrap();
            assert!(
                geometric_set(&back) == geometric_set(&m),
                "{v:?} {f}: elements differ"
            );
            assert_eq!(back.markers, m.markers, "{v:?} {f}");
            assert_eq!(back.points.len(), m.points.len(), "{v:?} {f}");
        }
    }
}
