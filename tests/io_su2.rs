//! SU2 reading and writing: gmsh-written fixtures, round trips, prism order, meshio
//! cross-check, malformed input with line numbers.

mod common;

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::{Path, PathBuf};
use std::process::Command;

use glam::DVec3;
use overmend::io::{read_mesh, su2, write_mesh};
use overmend::mesh::{polygon_signed_area, CellKind, Field, Marker, Mesh, NO_MARKER};
use overmend::Error;
use proptest::prelude::*;

fn fixture(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(rel)
}

fn marker(m: &Mesh, name: &str) -> u32 {
    m.markers
        .iter()
        .position(|k| k.name == name)
        .unwrap_or_else(|| panic!("no marker {name}: {:?}", m.markers)) as u32
}

fn members(m: &Mesh, idx: u32) -> Vec<usize> {
    (0..m.boundary.len())
        .filter(|&i| m.boundary_marker[i] == idx)
        .collect()
}

fn assert_all_positive(m: &Mesh) {
    for i in 0..m.cells.len() {
        assert!(
            m.cell_measure(i) > 0.0,
            "cell {i} ({:?}) inverted",
            m.cells.kind(i)
        );
    }
}

/// |area| of each closed loop of boundary lines, largest first.
fn loop_areas(m: &Mesh) -> Vec<f64> {
    let mut adj: HashMap<u32, Vec<u32>> = HashMap::new();
    for (_, n) in m.boundary.iter() {
        adj.entry(n[0]).or_default().push(n[1]);
        adj.entry(n[1]).or_default().push(n[0]);
    }
    assert!(adj.values().all(|v| v.len() == 2));
    let mut seen = BTreeSet::new();
    let mut out = Vec::new();
    for &s in adj.keys() {
        if !seen.insert(s) {
            continue;
        }
        let (mut prev, mut cur) = (s, adj[&s][0]);
        let mut poly = vec![m.points[s as usize].truncate()];
        while cur != s {
            seen.insert(cur);
            poly.push(m.points[cur as usize].truncate());
            let n = if adj[&cur][0] == prev {
                adj[&cur][1]
            } else {
                adj[&cur][0]
            };
            (prev, cur) = (cur, n);
        }
        out.push(polygon_signed_area(poly).abs());
    }
    out.sort_by(|a, b| b.partial_cmp(a).unwrap());
    out
}

#[test]
fn reads_the_gmsh_cylinder() {
    let m = read_mesh(&fixture("su2/cylinder.su2")).unwrap();
    assert_eq!((m.dim, m.points.len()), (2, 801));
    let quads = m
        .cells
        .kinds()
        .iter()
        .filter(|&&k| k == CellKind::Quad)
        .count();
    assert_eq!((m.cells.len(), quads), (1298, 200));
    assert_all_positive(&m);
    let loops = loop_areas(&m);
    assert_eq!(loops.len(), 2);
    assert!((loops[0] - 28.0).abs() < 1e-12, "{}", loops[0]);
    assert!(
        loops[1] < std::f64::consts::PI * 0.25 && loops[1] > 0.99 * std::f64::consts::PI * 0.25
    );
    assert!((m.total_measure() - (loops[0] - loops[1])).abs() < 1e-11);
    type Check = (&'static str, usize, fn(DVec3) -> bool);
    let checks: [Check; 4] = [
        ("inlet", 12, |p| p.x == -2.0),
        ("outlet", 12, |p| p.x == 5.0),
        ("walls", 40, |p| p.y.abs() == 2.0),
        ("cylinder", 40, |p| (p.length() - 0.5).abs() < 1e-12),
    ];
    for (k, (name, n, on)) in checks.into_iter().enumerate() {
        let idx = marker(&m, name);
        assert_eq!(
            m.markers[idx as usize],
            Marker {
                name: name.into(),
                tag: k as i32 + 1,
                dim: 1
            }
        );
        let e = members(&m, idx);
        assert_eq!(e.len(), n, "{name}");
        assert!(
            e.iter().all(|&i| m
                .boundary
                .nodes(i)
                .iter()
                .all(|&v| on(m.points[v as usize]))),
            "{name}"
        );
    }
    assert!(m.cell_marker.iter().all(|&c| c == NO_MARKER));
}

#[test]
fn reads_gmsh_prisms_positive() {
    let m = read_mesh(&fixture("su2/prisms.su2")).unwrap();
    assert_eq!(m.dim, 3);
    let count = |k| m.cells.kinds().iter().filter(|&&x| x == k).count();
    assert_eq!(
        (count(CellKind::Prism), count(CellKind::Hexahedron)),
        (52, 18)
    );
    assert_all_positive(&m);
    assert!(
        (m.total_measure() - 2.0).abs() < 1e-12,
        "volume {}",
        m.total_measure()
    );
    for (name, n, z) in [
        ("bottom", 35, Some(0.0)),
        ("top", 35, Some(1.0)),
        ("sides", 36, None),
    ] {
        let e = members(&m, marker(&m, name));
        assert_eq!(e.len(), n, "{name}");
        if let Some(z) = z {
            assert!(e.iter().all(|&i| m
                .boundary
                .nodes(i)
                .iter()
                .all(|&v| m.points[v as usize].z == z)));
        }
    }
    // Each side face lies on one of the block's four side planes.
    for &i in &members(&m, marker(&m, "sides")) {
        let p: Vec<DVec3> = m
            .boundary
            .nodes(i)
            .iter()
            .map(|&v| m.points[v as usize])
            .collect();
        let on = |f: fn(DVec3) -> f64, c: f64| p.iter().all(|q| f(*q) == c);
        assert!(on(|q| q.x, 0.0) || on(|q| q.x, 2.0) || on(|q| q.y, 0.0) || on(|q| q.y, 1.0));
    }
}

/// One hexahedron, prism, pyramid and tetrahedron, all positive, every face a boundary
/// element (outward) marked per cell kind; plus what SU2 cannot hold.
fn mixed_3d() -> Mesh {
    let mut m = Mesh::new(3);
    let hex = [
        [0., 0., 0.],
        [1., 0., 0.],
        [1., 1., 0.],
        [0., 1., 0.],
        [0., 0., 1.],
        [1., 0., 1.],
        [1., 1., 1.],
        [0., 1., 1.],
    ];
    let prism = [
        [0., 0., 0.],
        [1., 0., 0.],
        [0., 1., 0.],
        [0.1, 0., 1.],
        [1.1, 0., 1.],
        [0.1, 1., 1.],
    ];
    let pyramid = [
        [0., 0., 0.],
        [1., 0., 0.],
        [1., 1., 0.],
        [0., 1., 0.],
        [0.5, 0.5, 1.],
    ];
    let tet = [[0., 0., 0.], [1., 0., 0.], [0., 1., 0.], [0., 0., 1.]];
    let solid = m.marker_index("solid", 3);
    for (j, (kind, pts)) in [
        (CellKind::Hexahedron, &hex[..]),
        (CellKind::Prism, &prism[..]),
        (CellKind::Pyramid, &pyramid[..]),
        (CellKind::Tetra, &tet[..]),
    ]
    .into_iter()
    .enumerate()
    {
        let base = m.points.len() as u32;
        m.points.extend(
            pts.iter()
                .map(|p| DVec3::new(p[0] + 2.0 * j as f64, p[1], p[2])),
        );
        let nodes: Vec<u32> = (0..pts.len() as u32).map(|k| base + k).collect();
        m.push_cell(kind, &nodes, solid);
        let wall = m.marker_index(&format!("{} wall", kind.name()), 2);
        for (f, face) in kind.faces().iter().enumerate() {
            let fnodes: Vec<u32> = face.iter().map(|&k| nodes[k]).collect();
            let fk = if face.len() == 3 {
                CellKind::Triangle
            } else {
                CellKind::Quad
            };
            m.push_boundary(fk, &fnodes, if j == 0 && f == 1 { NO_MARKER } else { wall });
        }
    }
    m.markers.push(Marker {
        name: "empty".into(),
        tag: 40,
        dim: 2,
    });
    m.cell_fields.push(Field {
        name: "p".into(),
        components: 1,
        data: vec![1.0; 4],
    });
    m
}

fn round_trip(m: &Mesh) -> (Mesh, String) {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("m.su2");
    write_mesh(m, &p).unwrap();
    (read_mesh(&p).unwrap(), std::fs::read_to_string(&p).unwrap())
}

#[test]
fn mixed_3d_round_trip_keeps_cells_and_boundary_names() {
    let m = mixed_3d();
    assert_all_positive(&m);
    let (back, text) = round_trip(&m);
    assert_eq!(back.points, m.points);
    assert!(back.cells == m.cells, "cells differ");
    assert_all_positive(&back);
    // SU2 groups boundary elements by marker: compare (nodes, marker name) as sets; the
    // unmarked face got the "unmarked" marker.
    let faces = |m: &Mesh, unmarked: &str| -> BTreeSet<(Vec<u32>, String)> {
        m.boundary
            .iter()
            .zip(&m.boundary_marker)
            .map(|((_, n), &k)| (n.to_vec(), m.marker_name(k).unwrap_or(unmarked).to_string()))
            .collect()
    };
    assert_eq!(faces(&back, "?"), faces(&m, "unmarked"));
    assert_eq!(back.boundary.len(), m.boundary.len());
    // Cell markers, fields and the empty marker are not representable in SU2.
    assert!(back.cell_marker.iter().all(|&c| c == NO_MARKER));
    assert!(back.cell_fields.is_empty());
    let names: Vec<&str> = back.markers.iter().map(|k| k.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "hexahedron wall",
            "prism wall",
            "pyramid wall",
            "tetra wall",
            "unmarked"
        ]
    );
    assert!(back
        .markers
        .iter()
        .enumerate()
        .all(|(i, k)| k.tag == i as i32 + 1 && k.dim == 2));

    // The file holds the prism in VTK order: (0,1,2) faces away from (3,4,5).
    let line = text.lines().find(|l| l.starts_with("13 ")).unwrap();
    let idx: Vec<usize> = line
        .split_whitespace()
        .skip(1)
        .take(6)
        .map(|t| t.parse().unwrap())
        .collect();
    let p = |k: usize| m.points[idx[k]];
    assert!(
        (p(1) - p(0)).cross(p(2) - p(0)).dot(p(3) - p(0)) < 0.0,
        "{line}"
    );
}

#[test]
fn two_dimensional_round_trip_is_exact() {
    // A 60 x 40 structured grid of quads and split triangles, with awkward coordinates.
    let (nx, ny) = (60u32, 40u32);
    let mut m = Mesh::new(2);
    for j in 0..=ny {
        for i in 0..=nx {
            m.points.push(DVec3::new(
                i as f64 / 3.0 + 1e-7 * j as f64,
                (j as f64).sqrt() * 1e5,
                0.0,
            ));
        }
    }
    let id = |i: u32, j: u32| j * (nx + 1) + i;
    for j in 0..ny {
        for i in 0..nx {
            let q = [id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1)];
            if (i + j) % 3 == 0 {
                m.push_cell(CellKind::Triangle, &[q[0], q[1], q[2]], NO_MARKER);
                m.push_cell(CellKind::Triangle, &[q[0], q[2], q[3]], NO_MARKER);
            } else {
                m.push_cell(CellKind::Quad, &q, NO_MARKER);
            }
        }
    }
    let south = m.marker_index("south side", 1);
    let north = m.marker_index("north", 1);
    for i in 0..nx {
        m.push_boundary(CellKind::Line, &[id(i, 0), id(i + 1, 0)], south);
    }
    for i in 0..nx {
        m.push_boundary(CellKind::Line, &[id(i + 1, ny), id(i, ny)], north);
    }
    assert_all_positive(&m);
    let (back, _) = round_trip(&m);
    assert!(back.points == m.points, "points changed");
    assert!(back == m, "meshes differ");
}

#[test]
fn written_su2_is_read_by_meshio_with_the_same_cells() {
    if !common::have_meshio() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    for (m, name) in [
        (mixed_3d(), "mixed.su2"),
        (read_mesh(&fixture("su2/cylinder.su2")).unwrap(), "cyl.su2"),
    ] {
        let p = dir.path().join(name);
        write_mesh(&m, &p).unwrap();
        let out = Command::new("python3")
            .args(["-W", "ignore", "-c", "import sys, meshio, json\nm = meshio.read(sys.argv[1])\nc = {}\nfor b in m.cells: c[b.type] = c.get(b.type, 0) + len(b.data)\nprint(json.dumps([len(m.points), c]))"])
            .arg(&p)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let mut ours = BTreeMap::new();
        for k in m.cells.kinds().iter().chain(m.boundary.kinds()) {
            let n = match k {
                CellKind::Prism => "wedge",
                k => k.name(),
            };
            *ours.entry(n.to_string()).or_insert(0u64) += 1;
        }
        let theirs: BTreeMap<String, u64> = v[1]
            .as_object()
            .unwrap()
            .iter()
            .map(|(k, n)| (k.clone(), n.as_u64().unwrap()))
            .collect();
        assert_eq!(theirs, ours, "{name}");
        assert_eq!(v[0].as_u64(), Some(m.points.len() as u64));
    }
}

#[test]
fn writer_rejects_polygons() {
    let mut m = Mesh::new(2);
    m.points = vec![
        DVec3::ZERO,
        DVec3::X,
        DVec3::new(1.0, 1.0, 0.0),
        DVec3::new(0.5, 1.5, 0.0),
        DVec3::Y,
    ];
    m.push_cell(CellKind::Polygon, &[0, 1, 2, 3, 4], NO_MARKER);
    let err = su2::write(&m, &mut Vec::new()).unwrap_err();
    assert!(err.to_string().contains("polygon"), "{err}");
}

fn parse_err(text: &str) -> (Option<usize>, String) {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("bad.su2");
    std::fs::write(&p, text).unwrap();
    match read_mesh(&p) {
        Err(Error::Parse { file, line, msg }) => {
            assert_eq!(file, p);
            (line, msg)
        }
        other => panic!("expected a parse error for {text:?}, got {other:?}"),
    }
}

const GOOD: &str =
    "NDIME= 2\nNELEM= 2\n5 0 1 2 0\n9 0 2 3 4 1\nNPOIN= 5\n0 0 0\n1 0 1\n1 1 2\n0 1 3\n-1 0.5 4\n\
                    NMARK= 1\nMARKER_TAG= wall\nMARKER_ELEMS= 2\n3 0 1\n3 1 2\n";

#[test]
fn good_small_file_and_its_variants() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("ok.su2");
    // Comments, blank lines, CRLF, spaces around '=', points without index, a partitioned
    // NPOIN, trailing FFD data after the last marker.
    let text = "% comment\r\n\r\nNDIME =2\r\nNELEM= 2\r\n5 0 1 2\r\n9 0 2 3 4\r\nNPOIN= 5 5\r\n0 0\r\n1 0\r\n1 1\r\n0 1\r\n-1 0.5\r\n\
                NMARK= 1\r\nMARKER_TAG=  far field \r\nMARKER_ELEMS= 1\r\n3 0 1\r\nFFD_NBOX= 1\r\nwhatever\r\n";
    std::fs::write(&p, text).unwrap();
    let m = read_mesh(&p).unwrap();
    assert_eq!((m.cells.len(), m.points.len(), m.boundary.len()), (2, 5, 1));
    assert_eq!(m.markers[0].name, "far field");
    assert_eq!((m.cell_measure(0), m.cell_measure(1)), (0.5, 1.0));
    std::fs::write(&p, GOOD).unwrap();
    assert_eq!(read_mesh(&p).unwrap().boundary.len(), 2);
}

#[test]
fn malformed_files_give_line_numbers() {
    let cases: Vec<(String, usize, &str)> = vec![
        ("NDIME= 4\n".into(), 1, "only 2 and 3"),
        ("NELEM= 1\n".into(), 1, "before NDIME"),
        (
            GOOD.replace("NELEM= 2", "NELEM= 3"),
            5,
            "expected 3 elements, found 2 before 'NPOIN= 5'",
        ),
        (
            GOOD.replace("9 0 2 3 4 1", "9 0 2 3 44 1"),
            4,
            "node index 44 is out of range",
        ),
        (
            GOOD.replace("3 1 2\n", "3 1 9\n"),
            15,
            "node index 9 is out of range",
        ),
        (
            GOOD.replace("5 0 1 2 0", "7 0 1 2 0"),
            3,
            "unknown element type '7'",
        ),
        (
            GOOD.replace("5 0 1 2 0", "5 0 1 2 0 9"),
            3,
            "needs 3 node indices",
        ),
        (
            GOOD.replace("5 0 1 2 0", "5 0 1"),
            3,
            "needs 3 node indices",
        ),
        (
            GOOD.replace("5 0 1 2 0", "10 0 1 2 3"),
            3,
            "cannot be a cell of a 2D mesh",
        ),
        (
            GOOD.replace("3 0 1\n", "5 0 1 2\n"),
            14,
            "cannot be a marker element",
        ),
        (
            GOOD.replace("1 1 2\n", "1 nan 2\n"),
            8,
            "'nan' is not a finite coordinate",
        ),
        (
            GOOD.replace("1 1 2\n", "1\n"),
            8,
            "point 2 has 1 coordinates",
        ),
        (
            GOOD.replace("NMARK= 1", "NMARK= 2"),
            15,
            "NMARK= 2 but the file has 1 markers",
        ),
        (
            GOOD.replace("MARKER_TAG= wall\n", ""),
            12,
            "MARKER_ELEMS without MARKER_TAG",
        ),
        (
            GOOD.replace("NELEM= 2", "NELEM= 99999999999999"),
            2,
            "claims more lines",
        ),
        (
            GOOD.replace("NPOIN= 5", "NPOIN= x"),
            5,
            "NPOIN= needs a count",
        ),
        (
            GOOD[..GOOD.find("0 1 3").unwrap()].to_string(),
            8,
            "file ends after 3 of 5 points",
        ),
        (GOOD.replace("NMARK= 1", "NZONE= 2"), 11, "multi-zone"),
        (
            GOOD.replace("NMARK= 1", "HELLO= 1"),
            11,
            "unknown keyword 'HELLO'",
        ),
        (
            GOOD.replace("NMARK= 1", "just words"),
            11,
            "unexpected line",
        ),
        ("NDIME= 2\n".into(), 1, "no NELEM"),
    ];
    for (text, line, needle) in cases {
        let (l, msg) = parse_err(&text);
        assert!(msg.contains(needle), "{needle:?} not in {msg:?}");
        assert_eq!(l, Some(line), "{msg}");
    }
    let (_, msg) = parse_err("\u{0}\u{1}\u{ff}binary=junk\n");
    assert!(msg.contains("before NDIME"), "{msg}");
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 128, failure_persistence: None, ..ProptestConfig::default() })]

    /// Truncated or byte-flipped files are read or rejected, never panic.
    #[test]
    fn mutated_files_never_panic(
        cut in 0.0f64..1.0,
        truncate in any::<bool>(),
        flips in proptest::collection::vec((0.0f64..1.0, any::<u8>()), 1..6),
    ) {
        let mut b = std::fs::read(fixture("su2/prisms.su2")).unwrap();
        if truncate {
            b.truncate((cut * b.len() as f64) as usize);
        } else {
            for (at, v) in flips {
                let i = ((at * b.len() as f64) as usize).min(b.len() - 1);
                b[i] = v;
            }
        }
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("f.su2");
        std::fs::write(&p, &b).unwrap();
        if let Ok(m) = read_mesh(&p) {
            prop_assert!(m.check_consistency().is_ok());
        }
    }
}
