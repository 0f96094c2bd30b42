//! VTK legacy / XML reading and writing: foreign fixtures (gmsh, meshio, VTK), round trips,
//! cross-checks with meshio (and VTK's Python readers when present), malformed input.

mod common;

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use glam::DVec3;
use overmend::io::{read_mesh, vtk, write_mesh, write_mesh_as, Format};
use overmend::mesh::{CellKind, Field, Marker, Mesh, NO_MARKER};
use overmend::Error;
use proptest::prelude::*;

fn fixture(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(rel)
}

// ---------------------------------------------------------------- helpers

/// Closed loops of the boundary lines of a 2D mesh, as |area| of each loop.
fn boundary_loop_areas(m: &Mesh) -> Vec<f64> {
    let mut next: HashMap<u32, Vec<u32>> = HashMap::new();
    for (k, n) in m.boundary.iter() {
        assert_eq!(k, CellKind::Line);
        next.entry(n[0]).or_default().push(n[1]);
        next.entry(n[1]).or_default().push(n[0]);
    }
    assert!(
        next.values().all(|v| v.len() == 2),
        "boundary nodes of degree != 2"
    );
    let mut seen = BTreeSet::new();
    let mut areas = Vec::new();
    for &start in next.keys() {
        if seen.contains(&start) {
            continue;
        }
        let (mut prev, mut cur) = (start, next[&start][0]);
        let mut poly = vec![m.points[start as usize].truncate()];
        seen.insert(start);
        while cur != start {
            seen.insert(cur);
            poly.push(m.points[cur as usize].truncate());
            let nb = &next[&cur];
            let n = if nb[0] == prev { nb[1] } else { nb[0] };
            (prev, cur) = (cur, n);
        }
        areas.push(overmend::mesh::polygon_signed_area(poly).abs());
    }
    areas.sort_by(|a, b| b.partial_cmp(a).unwrap());
    areas
}

fn marker_index(m: &Mesh, name: &str, dim: usize) -> u32 {
    m.markers
        .iter()
        .position(|k| k.name == name && k.dim == dim)
        .unwrap_or_else(|| panic!("no marker {name}/{dim} in {:?}", m.markers)) as u32
}

/// Boundary elements carrying a marker.
fn boundary_with(m: &Mesh, idx: u32) -> Vec<usize> {
    (0..m.boundary.len())
        .filter(|&i| m.boundary_marker[i] == idx)
        .collect()
}

/// An element as (kind, nodes, marker (name, dim)).
type Elem = (CellKind, Vec<u32>, Option<(String, usize)>);
/// A marker check: name, tag, element count, a predicate every marked node satisfies.
type MarkerCheck = (&'static str, i32, usize, fn(DVec3) -> bool);

/// A comparable form of a mesh: markers by (name, dim), fields with NaN-safe values.
#[derive(Debug, PartialEq)]
struct Canon {
    dim: usize,
    points: Vec<[u64; 3]>,
    cells: Vec<Elem>,
    boundary: Vec<Elem>,
    markers: BTreeSet<(String, usize)>,
    point_fields: Vec<(String, usize, Vec<u64>)>,
    cell_fields: Vec<(String, usize, Vec<u64>)>,
}

fn canon(m: &Mesh) -> Canon {
    let name = |i: u32| {
        (i != NO_MARKER).then(|| {
            let k = &m.markers[i as usize];
            (k.name.clone(), k.dim)
        })
    };
    let bits = |f: &Field| {
        (
            f.name.clone(),
            f.components,
            f.data.iter().map(|v| v.to_bits()).collect(),
        )
    };
    Canon {
        dim: m.dim,
        points: m
            .points
            .iter()
            .map(|p| [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()])
            .collect(),
        cells: m
            .cells
            .iter()
            .enumerate()
            .map(|(i, (k, n))| (k, n.to_vec(), name(m.cell_marker[i])))
            .collect(),
        boundary: m
            .boundary
            .iter()
            .enumerate()
            .map(|(i, (k, n))| (k, n.to_vec(), name(m.boundary_marker[i])))
            .collect(),
        markers: m.markers.iter().map(|k| (k.name.clone(), k.dim)).collect(),
        point_fields: m.point_fields.iter().map(bits).collect(),
        cell_fields: m.cell_fields.iter().map(bits).collect(),
    }
}

fn counts_by_kind(m: &Mesh) -> BTreeMap<&'static str, usize> {
    let mut c = BTreeMap::new();
    for k in m.cells.kinds().iter().chain(m.boundary.kinds()) {
        *c.entry(meshio_name(*k)).or_insert(0) += 1;
    }
    c
}

fn meshio_name(k: CellKind) -> &'static str {
    match k {
        CellKind::Line => "line",
        CellKind::Triangle => "triangle",
        CellKind::Quad => "quad",
        CellKind::Polygon => "polygon",
        CellKind::Tetra => "tetra",
        CellKind::Pyramid => "pyramid",
        CellKind::Prism => "wedge",
        CellKind::Hexahedron => "hexahedron",
    }
}

/// A small 3D mesh: one hexahedron, prism, pyramid and tetrahedron (all positive, placed side
/// by side), every face a boundary element marked by its cell's kind, a cell marker, and
/// point/cell fields. Names exercise spaces and XML/VTK special characters.
fn mixed_3d() -> Mesh {
    let mut m = Mesh::new(3);
    let shift = |pts: &[[f64; 3]], dx: f64| -> Vec<DVec3> {
        pts.iter()
            .map(|p| DVec3::new(p[0] + dx, p[1], p[2]))
            .collect()
    };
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
    // overmend/gmsh prism: (0,1,2) counter-clockwise seen from (3,4,5).
    let prism = [
        [0., 0., 0.],
        [1., 0., 0.],
        [0., 1., 0.],
        [0., 0., 1.5],
        [1., 0., 1.5],
        [0., 1., 1.5],
    ];
    let pyramid = [
        [0., 0., 0.],
        [1., 0., 0.],
        [1., 1., 0.],
        [0., 1., 0.],
        [0.4, 0.6, 0.8],
    ];
    let tet = [[0., 0., 0.], [1., 0., 0.], [0., 1., 0.], [0.2, 0.3, 0.9]];
    let solid = m.marker_index("solid block", 3);
    let names = ["hex wall", "prism <&> \"face\"", "pyramid%20", "tét"];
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
        m.points.extend(shift(pts, 2.0 * j as f64));
        let nodes: Vec<u32> = (0..pts.len() as u32).map(|k| base + k).collect();
        m.push_cell(kind, &nodes, if j == 1 { NO_MARKER } else { solid });
        let wall = m.marker_index(names[j], 2);
        for (f, face) in kind.faces().iter().enumerate() {
            let fnodes: Vec<u32> = face.iter().map(|&k| nodes[k]).collect();
            let fk = if face.len() == 3 {
                CellKind::Triangle
            } else {
                CellKind::Quad
            };
            // Leave one face of the tetrahedron unmarked.
            m.push_boundary(fk, &fnodes, if j == 3 && f == 0 { NO_MARKER } else { wall });
        }
    }
    // An unused marker must keep its name too.
    m.markers.push(Marker {
        name: "spare".into(),
        tag: 77,
        dim: 2,
    });
    let np = m.points.len();
    m.point_fields.push(Field {
        name: "velocity".into(),
        components: 3,
        data: (0..np * 3).map(|k| k as f64 * 0.1 - 1.0 / 3.0).collect(),
    });
    m.cell_fields.push(Field {
        name: "two comps".into(),
        components: 2,
        data: vec![
            1.5,
            -2.0,
            1e-300,
            3e300,
            f64::MIN_POSITIVE,
            7.0,
            -0.0,
            1.0 / 7.0,
        ],
    });
    m
}

fn assert_all_positive(m: &Mesh) {
    for i in 0..m.cells.len() {
        let v = m.cell_measure(i);
        assert!(v > 0.0, "cell {i} ({:?}) has measure {v}", m.cells.kind(i));
    }
}

/// Every boundary face of `mixed_3d` still points out of its own cell.
fn assert_faces_outward(m: &Mesh) {
    for (f, (_, face)) in m.boundary.iter().enumerate() {
        let cell = (0..m.cells.len())
            .find(|&c| face.iter().all(|v| m.cells.nodes(c).contains(v)))
            .expect("face without cell");
        let p = |k: u32| m.points[k as usize];
        let cc = m.cells.nodes(cell).iter().map(|&k| p(k)).sum::<DVec3>()
            / m.cells.nodes(cell).len() as f64;
        let fc = face.iter().map(|&k| p(k)).sum::<DVec3>() / face.len() as f64;
        let n = (p(face[1]) - p(face[0])).cross(p(face[2]) - p(face[0]));
        assert!(
            n.dot(fc - cc) > 0.0,
            "boundary face {f} points into cell {cell}"
        );
    }
}

fn tmp() -> tempfile::TempDir {
    tempfile::tempdir().unwrap()
}

fn round_trip(m: &Mesh, ext: &str) -> Mesh {
    let dir = tmp();
    let p = dir.path().join(format!("m.{ext}"));
    write_mesh(m, &p).unwrap();
    read_mesh(&p).unwrap()
}

// ------------------------------------------------------------- meshio / VTK

#[derive(Debug)]
struct Foreign {
    cells: BTreeMap<String, usize>,
    points: usize,
    field_data: BTreeMap<String, Vec<i64>>,
    /// Smallest gmsh-convention wedge volume meshio sees (None without wedges).
    wedge_min: Option<f64>,
    /// Cell count and field-data names from VTK's own reader, when `vtk` is importable.
    vtk: Option<(usize, Vec<String>)>,
}

const PY: &str = r#"
import sys, json
import numpy as np
import meshio
path = sys.argv[1]
m = meshio.read(path)
cells = {}
wmin = None
for b in m.cells:
    cells[b.type] = cells.get(b.type, 0) + len(b.data)
    if b.type == "wedge":
        p = m.points[b.data]
        v = np.einsum("ij,ij->i", np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), p[:, 3] - p[:, 0])
        wmin = float(v.min()) if wmin is None else min(wmin, float(v.min()))
out = {"cells": cells, "points": len(m.points), "wedge_min": wmin,
       "field_data": {k: [int(x) for x in np.ravel(v)] for k, v in m.field_data.items()}}
try:
    import vtk
    if path.endswith(".vtu"):
        r = vtk.vtkXMLUnstructuredGridReader()
    else:
        r = vtk.vtkUnstructuredGridReader()
    r.SetFileName(path)
    r.Update()
    g = r.GetOutput()
    fd = g.GetFieldData()
    out["vtk"] = [g.GetNumberOfCells(), [fd.GetArrayName(i) for i in range(fd.GetNumberOfArrays())]]
except ImportError:
    out["vtk"] = None
print(json.dumps(out))
"#;

fn meshio_available() -> bool {
    static OK: OnceLock<bool> = OnceLock::new();
    *OK.get_or_init(common::have_meshio)
}

fn foreign_read(path: &Path) -> Option<Foreign> {
    if !meshio_available() {
        return None;
    }
    let out = Command::new("python3")
        .args(["-c", PY])
        .arg(path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "meshio failed on {}: {}",
        path.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let cells = v["cells"]
        .as_object()
        .unwrap()
        .iter()
        .map(|(k, n)| (k.clone(), n.as_u64().unwrap() as usize))
        .collect();
    let field_data = v["field_data"]
        .as_object()
        .unwrap()
        .iter()
        .map(|(k, a)| {
            (
                k.clone(),
                a.as_array()
                    .unwrap()
                    .iter()
                    .map(|x| x.as_i64().unwrap())
                    .collect(),
            )
        })
        .collect();
    let vtk = v["vtk"].as_array().map(|a| {
        (
            a[0].as_u64().unwrap() as usize,
            a[1].as_array()
                .unwrap()
                .iter()
                .map(|s| s.as_str().unwrap_or("").to_string())
                .collect(),
        )
    });
    Some(Foreign {
        cells,
        points: v["points"].as_u64().unwrap() as usize,
        field_data,
        wedge_min: v["wedge_min"].as_f64(),
        vtk,
    })
}

/// VTK's legacy name escaping, which meshio does not undo.
fn legacy_escaped(name: &str) -> String {
    name.bytes()
        .map(|c| {
            if (0x21..=0x7e).contains(&c) && c != b'%' && c != b'"' {
                (c as char).to_string()
            } else {
                format!("%{c:02X}")
            }
        })
        .collect()
}

/// meshio (and VTK, if present) read `path` with our counts, and see the marker names as
/// `field_data[name] == [tag, dim]`.
fn check_foreign(m: &Mesh, path: &Path) {
    let Some(f) = foreign_read(path) else { return };
    let ours: BTreeMap<String, usize> = counts_by_kind(m)
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect();
    assert_eq!(f.cells, ours, "{}", path.display());
    assert_eq!(f.points, m.points.len());
    let legacy = path.extension().is_some_and(|e| e == "vtk");
    let as_meshio = |n: &str| {
        if legacy {
            legacy_escaped(n)
        } else {
            n.to_string()
        }
    };
    let names: BTreeSet<String> = m.markers.iter().map(|k| as_meshio(&k.name)).collect();
    for k in &m.markers {
        let v = &f.field_data[&as_meshio(&k.name)];
        assert_eq!(v.len(), 2, "{}: {v:?}", k.name);
        assert_eq!(v[1], k.dim as i64, "{}", k.name);
    }
    assert_eq!(f.field_data.keys().cloned().collect::<BTreeSet<_>>(), names);
    if m.cells.kinds().contains(&CellKind::Prism) {
        assert!(
            f.wedge_min.unwrap() > 0.0,
            "meshio sees an inverted wedge in {}",
            path.display()
        );
    }
    if let Some((n, fd)) = f.vtk {
        // VTK itself decodes the legacy escapes.
        assert_eq!(n, m.cells.len() + m.boundary.len());
        let plain: BTreeSet<&str> = m.markers.iter().map(|k| k.name.as_str()).collect();
        assert_eq!(
            fd.iter().map(String::as_str).collect::<BTreeSet<_>>(),
            plain,
            "{}",
            path.display()
        );
    }
}

// ----------------------------------------------------------------- fixtures

/// The cylinder channel as read from any format: area, orientation, element counts.
fn check_cylinder(m: &Mesh, what: &str) {
    assert_eq!(m.dim, 2, "{what}");
    assert!(m.points.iter().all(|p| p.z == 0.0));
    let mut kinds = BTreeMap::new();
    for k in m.cells.kinds() {
        *kinds.entry(*k).or_insert(0) += 1;
    }
    assert_eq!(kinds[&CellKind::Quad], 200, "{what}: boundary-layer quads");
    assert_eq!(kinds[&CellKind::Triangle], 1098, "{what}");
    assert_eq!(m.boundary.len(), 104, "{what}");
    assert_all_positive(m);
    let loops = boundary_loop_areas(m);
    assert_eq!(loops.len(), 2, "{what}: outer loop and cylinder");
    assert!(
        (loops[0] - 28.0).abs() < 1e-12,
        "{what}: outer loop area {}",
        loops[0]
    );
    let circle = std::f64::consts::PI * 0.25;
    assert!(
        loops[1] < circle && loops[1] > 0.99 * circle,
        "{what}: hole {}",
        loops[1]
    );
    let area = m.total_measure();
    assert!(
        (area - (loops[0] - loops[1])).abs() < 1e-11,
        "{what}: area {area}"
    );
}

/// Tags from cylinder.geo with the geometric test each marked node must pass.
fn cylinder_marker_checks() -> Vec<MarkerCheck> {
    vec![
        ("inlet", 1, 12, |p| p.x == -2.0),
        ("outlet", 2, 12, |p| p.x == 5.0),
        ("walls", 3, 40, |p| p.y.abs() == 2.0),
        // VTK's legacy ASCII writer keeps 11 digits.
        ("cylinder", 4, 40, |p| (p.length() - 0.5).abs() < 1e-9),
    ]
}

fn check_cylinder_markers(m: &Mesh, named: bool, what: &str) {
    for (name, tag, count, on) in cylinder_marker_checks() {
        let name = if named {
            name.to_string()
        } else {
            format!("marker_{tag}")
        };
        let idx = marker_index(m, &name, 1);
        assert_eq!(m.markers[idx as usize].tag, tag, "{what}");
        let elems = boundary_with(m, idx);
        assert_eq!(elems.len(), count, "{what}: {name}");
        for e in elems {
            for &n in m.boundary.nodes(e) {
                assert!(
                    on(m.points[n as usize]),
                    "{what}: {name} node {n} misplaced"
                );
            }
        }
    }
    let fluid = if named { "fluid" } else { "marker_10" };
    if named {
        // Names come from our own field data (or gmsh via SU2, which has no cell markers).
        if let Some(i) = m.markers.iter().position(|k| k.name == fluid) {
            assert!(m.cell_marker.iter().all(|&c| c == i as u32));
        }
    } else {
        let i = marker_index(m, fluid, 2);
        assert!(
            m.cell_marker.iter().all(|&c| c == i),
            "{what}: every cell is fluid"
        );
    }
}

#[test]
fn reads_meshio_written_cylinder_in_every_variant() {
    for f in [
        "vtk/cylinder_meshio.vtu",
        "vtk/cylinder_meshio_raw.vtu",
        "vtk/cylinder_meshio_ascii.vtu",
        "vtk/cylinder_meshio.vtk",
        "vtk/cylinder_meshio42.vtk",
        "vtk/cylinder_vtk.vtu",
        "vtk/cylinder_vtk_base64.vtu",
        "vtk/cylinder_vtk.vtk",
    ] {
        let m = read_mesh(&fixture(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
        check_cylinder(&m, f);
        check_cylinder_markers(&m, false, f);
        // gmsh:physical became the markers; gmsh:geometrical stays a cell field.
        let geo = m
            .cell_field("gmsh:geometrical")
            .unwrap_or_else(|| panic!("{f}"));
        assert_eq!(geo.data.len(), m.cells.len());
        assert!(
            geo.data.iter().all(|&v| v == 1.0),
            "{f}: all cells on surface 1"
        );
        assert!(m.cell_field("gmsh:physical").is_none());
    }
}

#[test]
fn reads_gmsh_legacy_cylinder() {
    let m = read_mesh(&fixture("vtk/cylinder_gmsh.vtk")).unwrap();
    check_cylinder(&m, "gmsh vtk");
    // gmsh puts the physical tags in CellEntityIds.
    check_cylinder_markers(&m, false, "gmsh vtk");
    assert!(m.cell_fields.is_empty());
}

#[test]
fn all_cylinder_fixtures_describe_the_same_mesh() {
    let su2 = read_mesh(&fixture("su2/cylinder.su2")).unwrap();
    let coords = |m: &Mesh| {
        let mut v: Vec<[u64; 2]> = m
            .points
            .iter()
            .map(|p| [p.x.to_bits(), p.y.to_bits()])
            .collect();
        v.sort_unstable();
        v
    };
    let reference = coords(&su2);
    for f in [
        "vtk/cylinder_gmsh.vtk",
        "vtk/cylinder_meshio.vtu",
        "vtk/cylinder_vtk.vtu",
    ] {
        let m = read_mesh(&fixture(f)).unwrap();
        assert_eq!(coords(&m), reference, "{f}");
        assert!(
            (m.total_measure() - su2.total_measure()).abs() < 1e-12,
            "{f}"
        );
    }
}

#[test]
fn prisms_from_gmsh_and_meshio_are_positive() {
    for f in ["vtk/prisms_gmsh.vtk", "vtk/prisms_meshio.vtu"] {
        let m = read_mesh(&fixture(f)).unwrap();
        assert_eq!(m.dim, 3);
        let prisms = m
            .cells
            .kinds()
            .iter()
            .filter(|&&k| k == CellKind::Prism)
            .count();
        let hexes = m
            .cells
            .kinds()
            .iter()
            .filter(|&&k| k == CellKind::Hexahedron)
            .count();
        assert_eq!((prisms, hexes), (52, 18), "{f}");
        assert_all_positive(&m);
        assert!(
            (m.total_measure() - 2.0).abs() < 1e-12,
            "{f}: volume {}",
            m.total_measure()
        );
        if f.ends_with(".vtu") {
            for (name, tag, n, z) in [
                ("bottom", 1, 35, Some(0.0)),
                ("top", 2, 35, Some(1.0)),
                ("sides", 3, 36, None),
            ] {
                let idx = marker_index(&m, &format!("marker_{tag}"), 2);
                let e = boundary_with(&m, idx);
                assert_eq!(e.len(), n, "{name}");
                if let Some(z) = z {
                    assert!(e.iter().all(|&i| m
                        .boundary
                        .nodes(i)
                        .iter()
                        .all(|&k| m.points[k as usize].z == z)));
                }
            }
        }
    }
}

// --------------------------------------------------------------- round trips

#[test]
fn mixed_3d_mesh_round_trips_exactly_through_vtk_and_vtu() {
    let m = mixed_3d();
    assert_all_positive(&m);
    assert_faces_outward(&m);
    for ext in ["vtk", "vtu"] {
        let back = round_trip(&m, ext);
        assert_eq!(canon(&back), canon(&m), "{ext}");
        // The marker tags are the original ones (non-zero and distinct).
        for k in &m.markers {
            assert!(back.markers.iter().any(|b| b == k), "{ext}: {k:?}");
        }
        assert_all_positive(&back);
        assert_faces_outward(&back);
    }
}

#[test]
fn written_files_are_read_by_meshio_with_the_same_cells() {
    let dir = tmp();
    let cyl = read_mesh(&fixture("su2/cylinder.su2")).unwrap();
    for (m, stem) in [(mixed_3d(), "mixed"), (cyl, "cylinder")] {
        for ext in ["vtk", "vtu"] {
            let p = dir.path().join(format!("{stem}.{ext}"));
            write_mesh(&m, &p).unwrap();
            check_foreign(&m, &p);
        }
    }
}

#[test]
fn wedges_are_written_in_vtk_order() {
    // meshio converts VTK wedges to gmsh order; a positive prism must stay positive there,
    // which fails if the file held overmend's order unchanged.
    let mut m = Mesh::new(3);
    m.points = [
        [0., 0., 0.],
        [1., 0., 0.],
        [0., 1., 0.],
        [0., 0., 1.],
        [1., 0., 1.],
        [0., 1., 1.],
    ]
    .iter()
    .map(|p| DVec3::from_array(*p))
    .collect();
    m.push_cell(CellKind::Prism, &[0, 1, 2, 3, 4, 5], NO_MARKER);
    assert!(m.cell_measure(0) > 0.0);
    let dir = tmp();
    for ext in ["vtk", "vtu"] {
        let p = dir.path().join(format!("w.{ext}"));
        write_mesh(&m, &p).unwrap();
        if let Some(f) = foreign_read(&p) {
            assert!(f.wedge_min.unwrap() > 0.0, "{ext}");
        }
        assert!(read_mesh(&p).unwrap().cell_measure(0) > 0.0);
    }
}

#[test]
fn cylinder_round_trips_through_every_format() {
    let m = read_mesh(&fixture("su2/cylinder.su2")).unwrap();
    check_cylinder_markers(&m, true, "su2");
    for ext in ["vtk", "vtu", "su2"] {
        let back = round_trip(&m, ext);
        assert_eq!(canon(&back), canon(&m), "{ext}");
        check_cylinder(&back, ext);
        check_cylinder_markers(&back, true, ext);
    }
}

#[test]
fn clashing_tags_are_renumbered_but_names_survive() {
    let mut m = read_mesh(&fixture("su2/cylinder.su2")).unwrap();
    for k in &mut m.markers {
        k.tag = 5; // every marker the same tag
    }
    m.markers.push(Marker {
        name: "zero".into(),
        tag: 0,
        dim: 1,
    });
    for ext in ["vtk", "vtu"] {
        let back = round_trip(&m, ext);
        assert_eq!(canon(&back), canon(&m), "{ext}");
        let tags: BTreeSet<i32> = back.markers.iter().map(|k| k.tag).collect();
        assert_eq!(tags.len(), back.markers.len());
        assert!(!tags.contains(&0));
    }
}

#[test]
fn a_cell_field_named_marker_does_not_clobber_the_markers() {
    let mut m = mixed_3d();
    m.cell_fields[0].name = "marker".into();
    let back = round_trip(&m, "vtu");
    assert_eq!(back.cell_fields[0].name, "marker_field");
    assert_eq!(
        back.cell_fields[0].data,
        m.cell_fields[0]
            .data
            .iter()
            .map(|v| v.to_bits())
            .map(f64::from_bits)
            .collect::<Vec<_>>()
    );
    assert_eq!(canon(&back).cells, canon(&m).cells);
}

#[test]
fn boundary_rows_of_cell_fields_are_written_as_nan() {
    let m = mixed_3d();
    let dir = tmp();
    let p = dir.path().join("m.vtu");
    write_mesh(&m, &p).unwrap();
    if !meshio_available() {
        return;
    }
    let script = "import sys, meshio, numpy as np\nm = meshio.read(sys.argv[1])\n\
                  d = np.concatenate([np.asarray(x).reshape(len(x), -1) for x in m.cell_data['two comps']])\n\
                  print(int(np.isnan(d).all(axis=1).sum()), int(np.isnan(d).any(axis=1).sum()), len(d))";
    let out = Command::new("python3")
        .args(["-c", script])
        .arg(&p)
        .output()
        .unwrap();
    let s = String::from_utf8_lossy(&out.stdout);
    let v: Vec<usize> = s
        .split_whitespace()
        .filter_map(|t| t.parse().ok())
        .collect();
    let nb = m.boundary.len();
    assert_eq!(
        v,
        vec![nb, nb, nb + m.cells.len()],
        "{s} {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

// ------------------------------------------------------------ small inputs

fn read_str(ext: &str, text: &str) -> overmend::Result<Mesh> {
    let dir = tmp();
    let p = dir.path().join(format!("t.{ext}"));
    std::fs::write(&p, text).unwrap();
    read_mesh(&p)
}

fn parse_err(ext: &str, text: &str) -> (Option<usize>, String) {
    match read_str(ext, text) {
        Err(Error::Parse { line, msg, file }) => {
            assert!(file.ends_with(format!("t.{ext}")));
            (line, msg)
        }
        other => panic!("expected a parse error, got {other:?}"),
    }
}

const TRI_HEAD: &str = "# vtk DataFile Version 3.0\nt\nASCII\nDATASET UNSTRUCTURED_GRID\n";

#[test]
fn legacy_ascii_markers_without_names_and_vertex_cells() {
    let text = format!(
        "{TRI_HEAD}POINTS 4 float\n0 0 0 1 0 0 1 1 0 0 1 0\n\
         CELLS 5 16\n3 0 1 2\n3 0 2 3\n2 0 1\n1 3\n2 1 2\nCELL_TYPES 5\n5 5 3 1 3\n\
         CELL_DATA 5\nSCALARS marker int 1\nLOOKUP_TABLE default\n7 0 7 9 3\n\
         POINT_DATA 4\nVECTORS v double\n0 0 1 0 0 2 0 0 3 0 0 4\n"
    );
    let m = read_str("vtk", &text).unwrap();
    assert_eq!((m.dim, m.cells.len(), m.boundary.len()), (2, 2, 2));
    let names: Vec<(&str, i32, usize)> = m
        .markers
        .iter()
        .map(|k| (k.name.as_str(), k.tag, k.dim))
        .collect();
    assert_eq!(
        names,
        vec![("marker_7", 7, 2), ("marker_7", 7, 1), ("marker_3", 3, 1)]
    );
    assert_eq!(m.cell_marker, vec![0, NO_MARKER]);
    assert_eq!(m.boundary_marker, vec![1, 2]);
    assert_eq!(m.point_field("v").unwrap().data[2], 1.0);
    assert!((m.total_measure() - 1.0).abs() < 1e-15);
}

#[test]
fn two_dimensional_grid_off_the_plane_is_rejected() {
    let text = format!(
        "{TRI_HEAD}POINTS 3 double\n0 0 0 1 0 0.5 0 1 0\nCELLS 1 4\n3 0 1 2\nCELL_TYPES 1\n5\n"
    );
    let (_, msg) = parse_err("vtk", &text);
    assert!(msg.contains("point 1") && msg.contains("z = 0.5"), "{msg}");
}

#[test]
fn unsupported_cells_are_named() {
    let text = format!(
        "{TRI_HEAD}POINTS 6 double\n0 0 0 1 0 0 0 1 0 .5 0 0 .5 .5 0 0 .5 0\n\
         CELLS 2 11\n3 0 1 2\n6 0 1 2 3 4 5\nCELL_TYPES 2\n5\n22\n"
    );
    let (_, msg) = parse_err("vtk", &text);
    assert!(
        msg.contains("cell 1") && msg.contains("22") && msg.contains("quadratic triangle"),
        "{msg}"
    );
}

#[test]
fn malformed_legacy_files_give_clear_errors() {
    let cases: Vec<(String, Option<usize>, &str)> = vec![
        ("hello\n".into(), Some(1), "not a legacy VTK file"),
        (format!("{TRI_HEAD}POINTS 3 double\n0 0 0 1 0 0\n"), Some(6), "9 values claimed, but only 12 bytes remain"),
        (format!("{TRI_HEAD}POINTS 3 double\n0 0 0 1 0 0 0 1 0\nCELLS 1 4\n3 0 1\n"), None, "unexpected end of file, expected CELLS"),
        (format!("{TRI_HEAD}POINTS 99999999999999 double\n0 0 0\n"), Some(6), "claimed"),
        (format!("{TRI_HEAD}POINTS 3 double\n0 0 0 1 0 0 0 x 0\n"), Some(6), "'x' is not a number"),
        (format!("{TRI_HEAD}POINTS 3 double\n0 0 0 1 0 0 0 1 0\nCELLS 1 4\n3 0 1 7\nCELL_TYPES 1\n5\n"), None, "references point 7"),
        (format!("{TRI_HEAD}POINTS 3 double\n0 0 0 1 0 0 0 1 0\nCELLS 1 5\n3 0 1 2\nCELL_TYPES 1\n5\n"), Some(9), "CELLS: 'CELL_TYPES' is not an integer"),
        (format!("{TRI_HEAD}POINTS 3 double\n0 0 0 1 0 0 0 1 0\nCELLS 2 8\n3 0 1 2\n3 0 1 2\nCELL_TYPES 1\n5\n"), None, "CELLS lists 2 cells but CELL_TYPES 1"),
        (format!("{TRI_HEAD}POINTS 3 double\n0 0 0 1 nan 0 0 1 0\nCELLS 1 4\n3 0 1 2\nCELL_TYPES 1\n5\n"), None, "non-finite"),
        (format!("{TRI_HEAD}POINTS 3 double\n0 0 0 1 0 0 0 1 0\nCELLS 1 4\n3 0 1 2\nCELL_TYPES 1\n5\nCELL_DATA 1\nSCALARS a float\n1 2\n"), Some(13), "unexpected keyword '2'"),
        (format!("{TRI_HEAD}POINTS 3 double\n0 0 0 1 0 0 0 1 0\nCELLS 1 3\n2 0 1\nCELL_TYPES 1\n3\n"), None, "no 2D or 3D cells"),
        ("# vtk DataFile Version 3.0\nt\nASCII\nDATASET POLYDATA\n".into(), Some(4), "POLYDATA is not supported"),
        (format!("{TRI_HEAD}POINTS 3 double\n0 0 0 1 0 0 0 1 0\nCELLS 1 4\n4 0 1 2\nCELL_TYPES 1\n5\n"), Some(7), "does not fit"),
    ];
    for (text, line, needle) in cases {
        let (l, msg) = parse_err("vtk", &text);
        assert!(msg.contains(needle), "{needle:?} not in {msg:?}");
        if line.is_some() {
            assert_eq!(l, line, "{msg}");
        }
    }
}

#[test]
fn malformed_vtu_files_give_clear_errors() {
    let ok = std::fs::read_to_string(fixture("vtk/cylinder_meshio_ascii.vtu")).unwrap();
    let cases: Vec<(String, &str)> = vec![
        (
            "<VTKFile type=\"PolyData\"><PolyData/></VTKFile>".into(),
            "'PolyData' is not supported",
        ),
        (
            "<VTKFile type=\"UnstructuredGrid\"><UnstructuredGrid><Piece".into(),
            "unterminated",
        ),
        (
            "<VTKFile type=\"UnstructuredGrid\"><UnstructuredGrid></Piece></VTKFile>".into(),
            "does not close",
        ),
        (
            "<VTKFile type=\"UnstructuredGrid\"><UnstructuredGrid>".into(),
            "unexpected end of file inside <UnstructuredGrid>",
        ),
        (
            ok.replacen("NumberOfPoints=\"801\"", "NumberOfPoints=\"802\"", 1),
            "expected 2406",
        ),
        (
            ok.replacen("NumberOfCells=\"1402\"", "NumberOfCells=\"99999999999\"", 1),
            "expected 99999999999",
        ),
        (
            ok.replacen("format=\"ascii\"", "format=\"binary\"", 1),
            "invalid base64",
        ),
        (
            ok.replacen("type=\"Float64\"", "type=\"Float128\"", 1),
            "unsupported data type 'Float128'",
        ),
        (
            "<VTKFile type=\"UnstructuredGrid\" compressor=\"vtkLZ4DataCompressor\"/>".into(),
            "only vtkZLibDataCompressor",
        ),
        ("x".repeat(10), "text outside the root element"),
        ("<a>".repeat(100), "nested too deeply"),
    ];
    for (text, needle) in cases {
        let (_, msg) = parse_err("vtu", &text);
        assert!(msg.contains(needle), "{needle:?} not in {msg:?}");
    }
    // A zlib header claiming a huge block must fail without inflating it.
    let z = std::fs::read_to_string(fixture("vtk/cylinder_meshio.vtu")).unwrap();
    let start = z.find("format=\"binary\">").unwrap() + "format=\"binary\">".len();
    // Header: 1 block, 2^31 bytes uncompressed, last block 2^31, 16 bytes compressed.
    let hdr = [1u32, 1 << 31, 1 << 31, 16];
    let bytes: Vec<u8> = hdr.iter().flat_map(|v| v.to_le_bytes()).collect();
    let b64 = b64(&bytes);
    let bad = format!("{}{}{}", &z[..start], b64, &z[start..]);
    let (_, msg) = parse_err("vtu", &bad);
    assert!(msg.contains("Points"), "{msg}");
}

fn b64(bytes: &[u8]) -> String {
    const C: &[u8] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::new();
    for ch in bytes.chunks(3) {
        let v = (ch[0] as u32) << 16
            | (*ch.get(1).unwrap_or(&0) as u32) << 8
            | *ch.get(2).unwrap_or(&0) as u32;
        for i in 0..4 {
            if i <= ch.len() {
                s.push(C[(v >> (18 - 6 * i) & 63) as usize] as char);
            } else {
                s.push('=');
            }
        }
    }
    s
}

#[test]
fn writers_refuse_inconsistent_meshes() {
    let mut m = mixed_3d();
    m.cells.push(CellKind::Tetra, &[0, 1, 2, 999]);
    m.cell_marker.push(NO_MARKER);
    for f in m.cell_fields.iter_mut() {
        f.data.extend([0.0, 0.0]);
    }
    let mut out = Vec::new();
    assert!(vtk::write_vtu(&m, &mut out).is_err());
    assert!(vtk::write_legacy(&m, &mut out).is_err());
    let dir = tmp();
    assert!(matches!(
        write_mesh_as(&m, &dir.path().join("x.vtu"), Format::Vtu),
        Err(Error::InvalidMesh(_))
    ));
    assert!(
        std::fs::read_dir(dir.path()).unwrap().next().is_none(),
        "no file left behind"
    );
}

// ------------------------------------------------------------------ fuzzing

fn fuzz_sources() -> &'static Vec<(&'static str, Vec<u8>)> {
    static S: OnceLock<Vec<(&'static str, Vec<u8>)>> = OnceLock::new();
    S.get_or_init(|| {
        let m = read_mesh(&fixture("vtk/prisms_meshio.vtu")).unwrap();
        let (mut legacy, mut xml) = (Vec::new(), Vec::new());
        vtk::write_legacy(&m, &mut legacy).unwrap();
        vtk::write_vtu(&m, &mut xml).unwrap();
        vec![
            (
                "vtk",
                std::fs::read(fixture("vtk/prisms_gmsh.vtk")).unwrap(),
            ),
            ("vtk", legacy),
            (
                "vtu",
                std::fs::read(fixture("vtk/prisms_meshio.vtu")).unwrap(),
            ),
            ("vtu", xml),
        ]
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, failure_persistence: None, ..ProptestConfig::default() })]

    /// Truncated or byte-flipped files are read or rejected, never panic.
    #[test]
    fn mutated_files_never_panic(
        which in 0usize..4,
        cut in 0.0f64..1.0,
        truncate in any::<bool>(),
        flips in proptest::collection::vec((0.0f64..1.0, any::<u8>()), 1..6),
    ) {
        let (ext, src) = &fuzz_sources()[which];
        let mut b = src.clone();
        if truncate {
            b.truncate((cut * b.len() as f64) as usize);
        } else {
            for (at, v) in flips {
                let i = ((at * b.len() as f64) as usize).min(b.len() - 1);
                b[i] = v;
            }
        }
        let dir = tmp();
        let p = dir.path().join(format!("f.{ext}"));
        std::fs::write(&p, &b).unwrap();
        if let Ok(m) = read_mesh(&p) {
            prop_assert!(m.check_consistency().is_ok());
        }
    }
}
