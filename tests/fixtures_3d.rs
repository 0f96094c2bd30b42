//! The bundled 3D fixtures (tests/fixtures/sphere/, real gmsh and OpenFOAM meshes): read by
//! overmend's readers with the cell counts and marker names of their README, valid, every
//! cell passing the DLR-TAU sub-tetrahedron check, volumes equal to the volume enclosed by
//! their boundary faces and close to the analytic domain, and unchanged through every
//! writable format.

mod common;

use std::collections::{BTreeMap, HashMap};

use common::fixture;
use glam::DVec3;
use overmend::io::{read_mesh, write_mesh_as, Format};
use overmend::mesh::{validate, CellKind, Mesh, NO_MARKER};

/// A closed boundary surface of a fixture, by marker name(s): the analytic volume it
/// encloses, and the largest relative shortfall of the faceted volume (an inscribed
/// polyhedron of a sphere is smaller; a box is exact).
struct Shell {
    markers: &'static [&'static str],
    /// Centre and radius of a sphere, or `None` for the box [-2, 2]^3.
    sphere: Option<(DVec3, f64)>,
    max_shortfall: f64,
}

struct Fixture {
    file: &'static str,
    tetra: usize,
    prism: usize,
    hexahedron: usize,
    /// Boundary element count per marker name.
    boundary: &'static [(&'static str, usize)],
    /// Cell marker name of every cell, if the format carries one.
    cell_marker: Option<&'static str>,
    /// The outer shell first, then the walls.
    shells: &'static [Shell],
}

const BOX: Shell = Shell {
    markers: &["farfield", "xMin", "xMax", "yMin", "yMax", "zMin", "zMax"],
    sphere: None,
    max_shortfall: 1e-12,
};

const FIXTURES: &[Fixture] = &[
    Fixture {
        file: "sphere/sphere_overset.msh",
        tetra: 9878,
        prism: 10944,
        hexahedron: 0,
        boundary: &[("sphere", 1824), ("fringe", 844)],
        cell_marker: Some("fluid"),
        shells: &[
            Shell {
                markers: &["fringe"],
                sphere: Some((DVec3::ZERO, 1.0)),
                // 0.2 triangles on radius 1: sagitta ~ (0.2/sqrt 3)^2 / 2 ~ 0.0067 at most.
                max_shortfall: 0.02,
            },
            Shell {
                markers: &["sphere"],
                sphere: Some((DVec3::ZERO, 0.5)),
                max_shortfall: 0.01,
            },
        ],
    },
    Fixture {
        file: "sphere/sphere2_overset.msh",
        tetra: 7786,
        prism: 7656,
        hexahedron: 0,
        boundary: &[("sphere", 1276), ("fringe", 846)],
        cell_marker: Some("fluid"),
        shells: &[
            Shell {
                markers: &["fringe"],
                sphere: Some((DVec3::new(0.9, 0.0, 0.0), 0.65)),
                max_shortfall: 0.02,
            },
            Shell {
                markers: &["sphere"],
                sphere: Some((DVec3::new(0.9, 0.0, 0.0), 0.3)),
                max_shortfall: 0.01,
            },
        ],
    },
    Fixture {
        file: "sphere/box_tet.msh",
        tetra: 21792,
        prism: 0,
        hexahedron: 0,
        boundary: &[("farfield", 1456)],
        cell_marker: Some("fluid"),
        shells: &[BOX],
    },
    Fixture {
        file: "sphere/box_hex.msh",
        tetra: 0,
        prism: 0,
        hexahedron: 13824,
        boundary: &[
            ("xMin", 576),
            ("xMax", 576),
            ("yMin", 576),
            ("yMax", 576),
            ("zMin", 576),
            ("zMax", 576),
        ],
        cell_marker: Some("fluid"),
        shells: &[BOX],
    },
    Fixture {
        file: "sphere/box_hex.vtk",
        tetra: 0,
        prism: 0,
        hexahedron: 13824,
        boundary: &[
            ("xMin", 576),
            ("xMax", 576),
            ("yMin", 576),
            ("yMax", 576),
            ("zMin", 576),
            ("zMax", 576),
        ],
        cell_marker: None,
        shells: &[BOX],
    },
];

fn count(m: &Mesh, kind: CellKind) -> usize {
    m.cells.kinds().iter().filter(|&&k| k == kind).count()
}

fn boundary_counts(m: &Mesh) -> BTreeMap<String, usize> {
    let mut out = BTreeMap::new();
    for &k in &m.boundary_marker {
        let name = m.marker_name(k).unwrap_or("(none)").to_string();
        *out.entry(name).or_insert(0) += 1;
    }
    out
}

fn tet(a: DVec3, b: DVec3, c: DVec3, d: DVec3) -> f64 {
    (b - a).cross(c - a).dot(d - a) / 6.0
}

fn mean(pts: &[DVec3], nodes: impl IntoIterator<Item = u32>) -> DVec3 {
    let (mut s, mut n) = (DVec3::ZERO, 0.0);
    for v in nodes {
        s += pts[v as usize];
        n += 1.0;
    }
    s / n
}

/// The DLR-TAU split of cell `i`: for its vertex mean C, each outward face with vertex mean F
/// and each face edge (a, b) with midpoint M, the tetrahedra (C, F, a, M) and (C, F, M, b).
/// Returns (volume = their sum, smallest of them). Interior faces are split the same way
/// from both sides, so the volumes of all cells add up exactly to the volume enclosed by the
/// boundary faces split around their own centres.
fn tau_split(m: &Mesh, i: usize) -> (f64, f64) {
    let nodes = m.cells.nodes(i);
    let p = |k: usize| m.points[nodes[k] as usize];
    let c = mean(&m.points, nodes.iter().copied());
    let (mut vol, mut min) = (0.0, f64::INFINITY);
    for face in m.cells.kind(i).faces() {
        let f = mean(&m.points, face.iter().map(|&k| nodes[k]));
        for e in 0..face.len() {
            let (a, b) = (p(face[e]), p(face[(e + 1) % face.len()]));
            let mid = 0.5 * (a + b);
            for t in [tet(c, f, a, mid), tet(c, f, mid, b)] {
                vol += t;
                min = min.min(t);
            }
        }
    }
    (vol, min)
}

fn sorted(v: &[u32]) -> Vec<u32> {
    let mut s = v.to_vec();
    s.sort_unstable();
    s
}

/// Signed volume enclosed by the boundary elements of each marker, every element turned to
/// face out of the domain (as the face of its cell: gmsh orients walls out of the body, not
/// out of the fluid) and split around its centre like [`tau_split`]. Panics on a boundary
/// element that is not a face of exactly one cell.
fn enclosed_by_marker(m: &Mesh) -> BTreeMap<String, f64> {
    let mut faces: HashMap<Vec<u32>, (Vec<u32>, u32)> = HashMap::new();
    for (kind, nodes) in m.cells.iter() {
        for face in kind.faces() {
            let f: Vec<u32> = face.iter().map(|&k| nodes[k]).collect();
            faces.entry(sorted(&f)).or_insert((f, 0)).1 += 1;
        }
    }
    let mut out = BTreeMap::new();
    for (j, (_, nodes)) in m.boundary.iter().enumerate() {
        let (f, uses) = faces
            .get(&sorted(nodes))
            .unwrap_or_else(|| panic!("boundary element {j} {nodes:?} is no cell face"));
        assert_eq!(
            *uses, 1,
            "boundary element {j} {nodes:?} is an interior face"
        );
        let c = mean(&m.points, f.iter().copied());
        let mut v = 0.0;
        for e in 0..f.len() {
            let (a, b) = (
                m.points[f[e] as usize],
                m.points[f[(e + 1) % f.len()] as usize],
            );
            v += c.dot(a.cross(b)) / 6.0;
        }
        let name = m.marker_name(m.boundary_marker[j]).unwrap_or("(none)");
        *out.entry(name.to_string()).or_insert(0.0) += v;
    }
    out
}

fn check_fixture(fx: &Fixture, m: &Mesh, what: &str) {
    assert_eq!(m.dim, 3, "{what}");
    assert_eq!(count(m, CellKind::Tetra), fx.tetra, "{what}: tetrahedra");
    assert_eq!(count(m, CellKind::Prism), fx.prism, "{what}: prisms");
    assert_eq!(
        count(m, CellKind::Hexahedron),
        fx.hexahedron,
        "{what}: hexahedra"
    );
    assert_eq!(count(m, CellKind::Pyramid), 0, "{what}: pyramids");
    assert_eq!(
        m.cells.len(),
        fx.tetra + fx.prism + fx.hexahedron,
        "{what}: cells"
    );
    let want: BTreeMap<String, usize> = fx
        .boundary
        .iter()
        .map(|&(n, c)| (n.to_string(), c))
        .collect();
    assert_eq!(
        boundary_counts(m),
        want,
        "{what}: boundary elements by marker"
    );
    if let Some(name) = fx.cell_marker {
        let bad = m
            .cell_marker
            .iter()
            .filter(|&&k| k == NO_MARKER || m.marker_name(k) != Some(name))
            .count();
        assert_eq!(bad, 0, "{what}: cells outside the marker {name}");
    }
}

fn check_geometry(fx: &Fixture, m: &Mesh, what: &str) {
    // DLR-TAU sub-tetrahedron check and the cell volumes.
    let mut total = 0.0;
    let mut failed = Vec::new();
    for i in 0..m.cells.len() {
        let (v, min) = tau_split(m, i);
        if min <= 0.0 {
            failed.push(i);
        }
        total += v;
    }
    assert!(
        failed.is_empty(),
        "{what}: {} cells fail the sub-tetrahedron check, first {:?}",
        failed.len(),
        &failed[..failed.len().min(5)]
    );
    // overmend's own measure fans each quad from a corner, not its centre, so the two cells
    // of a warped quad (the prisms' side faces: the extrusion normals are averaged, not
    // radial) count a different volume for it; measured 3.9e-8 relative on sphere_overset.
    let own = m.total_measure();
    assert!(
        (own - total).abs() <= 1e-6 * total,
        "{what}: total_measure {own} vs sub-tetrahedra {total}"
    );

    let by_marker = enclosed_by_marker(m);
    let enclosed: f64 = by_marker.values().sum();
    assert!(
        (enclosed - total).abs() <= 1e-9 * total,
        "{what}: cells {total} vs enclosed by the boundary {enclosed} ({by_marker:?})"
    );
    // Each shell against its analytic volume; walls enclose the body, negatively.
    let mut analytic_domain = 0.0;
    for (k, shell) in fx.shells.iter().enumerate() {
        let v: f64 = shell.markers.iter().filter_map(|n| by_marker.get(*n)).sum();
        let (exact, sign) = match shell.sphere {
            Some((_, r)) => (4.0 / 3.0 * std::f64::consts::PI * r * r * r, 1.0),
            None => (64.0, 1.0),
        };
        let sign = if k == 0 { sign } else { -sign };
        analytic_domain += sign * exact;
        let shortfall = (exact - sign * v) / exact;
        assert!(
            (-1e-12..=shell.max_shortfall).contains(&shortfall),
            "{what}: shell {:?} encloses {} vs analytic {exact} (shortfall {shortfall})",
            shell.markers,
            sign * v
        );
        // An inscribed polyhedron: its vertices lie on the sphere.
        if let Some((centre, r)) = shell.sphere {
            for (j, (_, nodes)) in m.boundary.iter().enumerate() {
                let name = m.marker_name(m.boundary_marker[j]).unwrap_or("");
                if !shell.markers.contains(&name) {
                    continue;
                }
                for &n in nodes {
                    let d = (m.points[n as usize] - centre).length();
                    assert!(
                        (d - r).abs() <= 1e-9 * r,
                        "{what}: point {n} of {name} at distance {d} from the centre, not {r}"
                    );
                }
            }
        }
    }
    let rel = (analytic_domain - total) / analytic_domain;
    assert!(
        (-1e-12..=0.02).contains(&rel),
        "{what}: volume {total} vs analytic {analytic_domain}"
    );
}

#[test]
fn bundled_3d_fixtures_read_valid_with_their_counts_markers_and_volumes() {
    for fx in FIXTURES {
        let m = read_mesh(&fixture(fx.file)).unwrap_or_else(|e| panic!("{}: {e}", fx.file));
        check_fixture(fx, &m, fx.file);
        let report = validate(&m);
        assert!(
            report.is_valid(),
            "{}: {} findings, first {:?}",
            fx.file,
            report.findings.len(),
            report.findings.first()
        );
        assert_eq!(report.regions, 1, "{}: regions", fx.file);
        assert_eq!(
            report.unmarked_boundary_facets, 0,
            "{}: unmarked boundary faces",
            fx.file
        );
        check_geometry(fx, &m, fx.file);
    }
}

#[test]
fn bundled_3d_fixtures_survive_every_format() {
    let dir = tempfile::tempdir().expect("temporary folder");
    for fx in FIXTURES {
        let input = read_mesh(&fixture(fx.file)).unwrap_or_else(|e| panic!("{}: {e}", fx.file));
        for (ext, format) in [
            ("msh", Format::Gmsh41),
            ("msh", Format::Gmsh22),
            ("vtk", Format::VtkLegacy),
            ("vtu", Format::Vtu),
            ("su2", Format::Su2),
        ] {
            let what = format!("{} via {format:?}", fx.file);
            let out = dir.path().join(format!("out_{format:?}.{ext}"));
            write_mesh_as(&input, &out, format).unwrap_or_else(|e| panic!("{what}: {e}"));
            let back = read_mesh(&out).unwrap_or_else(|e| panic!("{what}: {e}"));
            let cell_marker = match format {
                // SU2 and VTK carry no names for volume cells here.
                Format::Su2 | Format::VtkLegacy | Format::Vtu => None,
                _ => fx.cell_marker,
            };
            check_fixture(&Fixture { cell_marker, ..*fx }, &back, &what);
            assert_eq!(back.points.len(), input.points.len(), "{what}: points");
            let moved = input
                .points
                .iter()
                .zip(&back.points)
                .map(|(a, b)| (*a - *b).abs().max_element())
                .fold(0.0, f64::max);
            assert!(moved <= 1e-12, "{what}: points moved by {moved}");
            for i in 0..input.cells.len() {
                assert_eq!(back.cells.kind(i), input.cells.kind(i), "{what}: cell {i}");
                assert_eq!(
                    back.cells.nodes(i),
                    input.cells.nodes(i),
                    "{what}: cell {i}"
                );
            }
            let (a, b) = (input.total_measure(), back.total_measure());
            assert!((a - b).abs() <= 1e-12 * a, "{what}: volume {a} -> {b}");
        }
    }
}
