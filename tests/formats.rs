//! Every format we write is read back by us and by an independent reader (meshio), on real
//! gmsh and OpenFOAM meshes: counts, area and marker names must survive.

mod common;

use std::collections::BTreeSet;

use common::{assert_valid, fixture, have_meshio, meshio_summary, unsigned_area};
use overmend::io::{read_mesh, write_mesh, write_mesh_as, Format};
use overmend::mesh::{CellKind, Mesh};

const REAL_INPUTS: &[&str] = &[
    "naca0012/naca0012_nearbody.msh",
    "naca0012/naca0012_background.msh",
    "openfoam/cylinder/cylinder_nearbody.vtk",
];

fn marker_names(m: &Mesh) -> BTreeSet<(String, usize)> {
    m.markers.iter().map(|k| (k.name.clone(), k.dim)).collect()
}

fn boundary_names(m: &Mesh) -> BTreeSet<String> {
    m.boundary_marker
        .iter()
        .filter_map(|&k| m.marker_name(k).map(str::to_string))
        .collect()
}

fn count(m: &Mesh, kind: CellKind) -> usize {
    m.cells.kinds().iter().filter(|&&k| k == kind).count()
}

#[test]
fn every_format_round_trips_real_meshes() {
    let dir = tempfile::tempdir().unwrap();
    for rel in REAL_INPUTS {
        let input = read_mesh(&fixture(rel)).unwrap_or_else(|e| panic!("{rel}: {e}"));
        assert_eq!(input.dim, 2, "{rel}");
        assert!(input.cells.len() > 100, "{rel}: too few cells");
        let area = unsigned_area(&input);
        for (ext, format) in [
            ("msh", Format::Gmsh41),
            ("msh", Format::Gmsh22),
            ("vtk", Format::VtkLegacy),
            ("vtu", Format::Vtu),
            ("su2", Format::Su2),
        ] {
            // Polygons exist only in VTK; other formats refuse them with an error.
            let out = dir.path().join(format!("out_{format:?}.{ext}"));
            write_mesh_as(&input, &out, format).unwrap_or_else(|e| panic!("{rel} → {out:?}: {e}"));
            let back = read_mesh(&out).unwrap_or_else(|e| panic!("{rel} via {format:?}: {e}"));
            let what = format!("{rel} via {format:?}");
            assert_eq!(back.points.len(), input.points.len(), "{what}");
            assert_eq!(back.cells.len(), input.cells.len(), "{what}");
            assert_eq!(back.boundary.len(), input.boundary.len(), "{what}");
            for kind in [CellKind::Triangle, CellKind::Quad, CellKind::Polygon] {
                assert_eq!(count(&back, kind), count(&input, kind), "{what}: {kind:?}");
            }
            assert!(
                (unsigned_area(&back) - area).abs() <= 1e-12 * area,
                "{what}: area {} vs {area}",
                unsigned_area(&back)
            );
            assert_eq!(boundary_names(&back), boundary_names(&input), "{what}");
            if format != Format::Su2 {
                // SU2 has no cell markers; every other format keeps all of them. gmsh adds an
                // `unmarked` group for elements outside every physical group.
                let mut names = marker_names(&back);
                if matches!(format, Format::Gmsh41 | Format::Gmsh22) {
                    names.retain(|(n, _)| n != "unmarked");
                }
                assert_eq!(names, marker_names(&input), "{what}");
            }
            if have_meshio() {
                let s = meshio_summary(&out);
                assert_eq!(s.points, input.points.len(), "meshio on {what}");
                let n2d: usize = s
                    .counts
                    .iter()
                    .filter(|(k, _)| {
                        k.starts_with("triangle")
                            || k.starts_with("quad")
                            || k.starts_with("polygon")
                    })
                    .map(|(_, v)| v)
                    .sum();
                assert_eq!(
                    n2d,
                    input.cells.len(),
                    "meshio 2D cell count on {what}: {:?}",
                    s.counts
                );
                assert_eq!(
                    s.counts.get("line").copied().unwrap_or(0),
                    input.boundary.len(),
                    "meshio line count on {what}"
                );
                assert!(
                    (s.area - area).abs() <= 1e-9 * area,
                    "meshio area on {what}: {} vs {area}",
                    s.area
                );
            }
        }
    }
}

#[test]
fn real_fixtures_pass_the_invariant_checker_once_oriented() {
    for rel in REAL_INPUTS {
        let mut m = read_mesh(&fixture(rel)).unwrap();
        m.orient_2d_cells_ccw();
        assert_valid(&m, rel);
    }
}

#[test]
fn writing_into_a_missing_folder_fails_and_leaves_nothing() {
    let m = read_mesh(&fixture(REAL_INPUTS[0])).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let target = dir.path().join("no/such/dir/out.vtu");
    assert!(write_mesh(&m, &target).is_err());
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}
