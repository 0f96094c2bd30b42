//! VTK XML polyhedron cells (type 42): two unit cubes sharing a pentagon (a hanging node on
//! their common edge), faces listed in random orientation, a point field, a cell field and a
//! boundary polygon on one pentagon; split on reading by `mesh::polysplit3`.

use std::path::Path;

use glam::DVec3;
use overmend::io::vtk::read_vtu_bytes;
use overmend::mesh::{validate, CellKind};
use rand::{Rng, SeedableRng};

fn points() -> Vec<DVec3> {
    let p = DVec3::new;
    vec![
        p(1., 0., 0.),
        p(1., 1., 0.),
        p(1., 0., 1.),
        p(1., 1., 1.),
        p(2., 0., 0.),
        p(2., 1., 0.),
        p(2., 0., 1.),
        p(2., 1., 1.),
        p(2., 0.5, 0.), // 8: hanging node on the edge 4-5
        p(3., 0., 0.),
        p(3., 1., 0.),
        p(3., 0., 1.),
        p(3., 1., 1.),
    ]
}

fn cells() -> Vec<Vec<Vec<i64>>> {
    vec![
        vec![
            vec![0, 1, 3, 2],
            vec![4, 8, 5, 7, 6],
            vec![0, 4, 6, 2],
            vec![1, 5, 7, 3],
            vec![0, 4, 8, 5, 1],
            vec![2, 6, 7, 3],
        ],
        vec![
            vec![4, 8, 5, 7, 6],
            vec![9, 10, 12, 11],
            vec![4, 9, 11, 6],
            vec![5, 10, 12, 7],
            vec![4, 9, 10, 5, 8],
            vec![6, 11, 12, 7],
        ],
    ]
}

fn vtu(cells: &[Vec<Vec<i64>>], fo_start: bool, boundary: &[i64]) -> String {
    let pts = points();
    let mut conn = Vec::new();
    let mut offs = Vec::new();
    let mut types = Vec::new();
    let mut faces = Vec::new();
    let mut fo = Vec::new();
    for c in cells {
        let mut vs: Vec<i64> = c.iter().flatten().copied().collect();
        vs.sort_unstable();
        vs.dedup();
        conn.extend(vs);
        offs.push(conn.len());
        types.push(42);
        let start = faces.len();
        faces.push(c.len() as i64);
        for l in c {
            faces.push(l.len() as i64);
            faces.extend(l);
        }
        fo.push(if fo_start { start } else { faces.len() } as i64);
    }
    conn.extend(boundary);
    offs.push(conn.len());
    types.push(7);
    fo.push(-1);
    let j = |v: &[i64]| {
        v.iter()
            .map(|x| x.to_string())
            .collect::<Vec<_>>()
            .join(" ")
    };
    let xyz: Vec<String> = pts
        .iter()
        .map(|p| format!("{} {} {}", p.x, p.y, p.z))
        .collect();
    let px: Vec<String> = pts.iter().map(|p| p.x.to_string()).collect();
    format!(
        r#"<?xml version="1.0"?>
<VTKFile type="UnstructuredGrid" version="1.0" byte_order="LittleEndian">
<UnstructuredGrid>
<FieldData><DataArray type="Int32" Name="bottom" NumberOfTuples="2" format="ascii">3 2</DataArray></FieldData>
<Piece NumberOfPoints="{np}" NumberOfCells="{nc}">
<Points><DataArray type="Float64" NumberOfComponents="3" format="ascii">{xyz}</DataArray></Points>
<Cells>
<DataArray type="Int64" Name="connectivity" format="ascii">{conn}</DataArray>
<DataArray type="Int64" Name="offsets" format="ascii">{offs}</DataArray>
<DataArray type="UInt8" Name="types" format="ascii">{types}</DataArray>
<DataArray type="Int64" Name="faces" format="ascii">{faces}</DataArray>
<DataArray type="Int64" Name="faceoffsets" format="ascii">{fo}</DataArray>
</Cells>
<PointData><DataArray type="Float64" Name="x" format="ascii">{px}</DataArray></PointData>
<CellData>
<DataArray type="Int32" Name="marker" format="ascii">0 0 3</DataArray>
<DataArray type="Float64" Name="id" format="ascii">7 8 9</DataArray>
</CellData>
</Piece>
</UnstructuredGrid>
</VTKFile>
"#,
        np = pts.len(),
        nc = cells.len() + 1,
        xyz = xyz.join(" "),
        conn = j(&conn),
        offs = j(&offs.iter().map(|&o| o as i64).collect::<Vec<_>>()),
        types = j(&types),
        faces = j(&faces),
        fo = j(&fo),
        px = px.join(" "),
    )
}

#[test]
fn polyhedra_split_with_fields_and_boundary() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(42);
    let mut first = None;
    for trial in 0..8 {
        let mut cs = cells();
        // Random orientation and rotation of every face loop, random face order.
        for c in &mut cs {
            for l in c.iter_mut() {
                if rng.gen_bool(0.5) {
                    l.reverse();
                }
                let k = rng.gen_range(0..l.len());
                l.rotate_left(k);
            }
            let k = rng.gen_range(0..c.len());
            c.rotate_left(k);
        }
        let text = vtu(&cs, trial % 2 == 1, &[4, 8, 5, 1, 0]);
        let m = read_vtu_bytes(text.as_bytes(), Path::new("poly.vtu")).unwrap();
        // Each cube: 4 quads → pyramids, 2 pentagons → 5 tetrahedra each.
        assert_eq!(m.cells.len(), 28);
        let pyr = m
            .cells
            .kinds()
            .iter()
            .filter(|&&k| k == CellKind::Pyramid)
            .count();
        assert_eq!(pyr, 8);
        for i in 0..m.cells.len() {
            assert!(m.cell_measure(i) > 0.0, "trial {trial}: piece {i}");
        }
        assert!((m.total_measure() - 2.0).abs() < 1e-14);
        // 2 cell centres + 3 pentagon centres; the point field x is linear, so the mean of
        // the vertices is the centre's own x.
        assert_eq!(m.points.len(), 13 + 5);
        let x = &m.point_field("x").unwrap().data;
        for (k, p) in m.points.iter().enumerate() {
            assert!((x[k] - p.x).abs() < 1e-13, "point {k}: {} vs {}", x[k], p.x);
        }
        // Cell field: 14 pieces of cell 7, then 14 of cell 8.
        let id = &m.cell_field("id").unwrap().data;
        assert_eq!(&id[..14], &[7.0; 14]);
        assert_eq!(&id[14..], &[8.0; 14]);
        // The boundary pentagon becomes the 5 triangles the pieces have on that face.
        assert_eq!(m.boundary.len(), 5);
        assert!(m.boundary.kinds().iter().all(|&k| k == CellKind::Triangle));
        assert_eq!(m.marker_name(m.boundary_marker[0]), Some("bottom"));
        let report = validate(&m);
        let bad: Vec<_> = report
            .findings
            .iter()
            .filter(|f| !f.message.contains("marker") && !f.message.contains("boundary"))
            .collect();
        assert!(bad.is_empty(), "{bad:#?}");
        // The same mesh whatever the loops' orientation, up to the pieces' node order.
        let vols: Vec<u64> = (0..m.cells.len())
            .map(|i| (m.cell_measure(i) * 1e12).round() as u64)
            .collect();
        match &first {
            None => first = Some(vols),
            Some(v) => {
                let (mut a, mut b) = (v.clone(), vols);
                a.sort_unstable();
                b.sort_unstable();
                assert_eq!(a, b);
            }
        }
    }
}

#[test]
fn bad_polyhedra_are_errors() {
    let base = vtu(&cells(), false, &[4, 8, 5, 1, 0]);
    let bad = [
        // A face stream cut short.
        (
            base.replacen(
                "<DataArray type=\"Int64\" Name=\"faces\" format=\"ascii\">6 4",
                "<DataArray type=\"Int64\" Name=\"faces\" format=\"ascii\">9 4",
                1,
            ),
            "polyhedron cell 0",
        ),
        // A point out of range.
        (base.replacen("4 9 11 6", "4 99 11 6", 1), "point 99"),
        // A face missing: the cell does not close.
        (base.replacen("4 4 9 11 6", "4 4 9 11 12", 1), "cell 1"),
    ];
    for (text, want) in bad {
        assert_ne!(text, base);
        let e = read_vtu_bytes(text.as_bytes(), Path::new("poly.vtu"))
            .unwrap_err()
            .to_string();
        assert!(e.contains(want), "{want}: {e}");
    }
}
