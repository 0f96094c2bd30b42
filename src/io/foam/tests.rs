//! A hand-made polyMesh (hexahedron, prism, and two polyhedra sharing a pentagon with a
//! hanging node), written ASCII, binary and gzipped, read back and checked.

use std::io::Write;
use std::path::PathBuf;

use glam::DVec3;
use rand::{Rng, SeedableRng};

use super::*;
use crate::mesh::{validate, CellKind};

struct Raw {
    points: Vec<DVec3>,
    /// Faces, each outward from its owner.
    faces: Vec<Vec<u32>>,
    owner: Vec<usize>,
    neighbour: Vec<usize>,
    /// (name, type, start, count)
    patches: Vec<(String, String, usize, usize)>,
}

/// Cells as vertex loops in any orientation; faces oriented and numbered as OpenFOAM does
/// (internal faces first, owner the lower cell, normal out of the owner).
fn build(points: Vec<DVec3>, cells: &[Vec<Vec<u32>>], patch_of: &dyn Fn(&[u32]) -> &str) -> Raw {
    let centre = |c: &Vec<Vec<u32>>| {
        let mut vs: Vec<u32> = c.iter().flatten().copied().collect();
        vs.sort_unstable();
        vs.dedup();
        vs.iter().map(|&v| points[v as usize]).sum::<DVec3>() / vs.len() as f64
    };
    let mut map: std::collections::BTreeMap<Vec<u32>, Vec<(usize, Vec<u32>)>> = Default::default();
    for (ci, c) in cells.iter().enumerate() {
        let cc = centre(c);
        for f in c {
            let fc = f.iter().map(|&v| points[v as usize]).sum::<DVec3>() / f.len() as f64;
            let n: DVec3 = (0..f.len())
                .map(|k| points[f[k] as usize].cross(points[f[(k + 1) % f.len()] as usize]))
                .sum();
            let mut loop_ = f.clone();
            if n.dot(fc - cc) < 0.0 {
                loop_.reverse();
            }
            let mut key = f.clone();
            key.sort_unstable();
            map.entry(key).or_default().push((ci, loop_));
        }
    }
    let mut internal = Vec::new();
    let mut boundary: Vec<(String, Vec<u32>, usize)> = Vec::new();
    for (_, v) in map {
        match v.as_slice() {
            [(a, la), (b, _)] => internal.push(((*a).min(*b), (*a).max(*b), la.clone(), *a)),
            [(a, la)] => boundary.push((patch_of(la).to_string(), la.clone(), *a)),
            _ => panic!("face in 3 cells"),
        }
    }
    internal.sort_by_key(|x| (x.0, x.1));
    let mut faces = Vec::new();
    let (mut owner, mut neighbour) = (Vec::new(), Vec::new());
    for (o, n, l, first) in internal {
        // The loop is outward of `first`; make it outward of the owner.
        let mut l = l;
        if first != o {
            l.reverse();
        }
        faces.push(l);
        owner.push(o);
        neighbour.push(n);
    }
    let mut names: Vec<String> = boundary.iter().map(|b| b.0.clone()).collect();
    names.sort();
    names.dedup();
    let mut patches = Vec::new();
    for name in names {
        let start = faces.len();
        for (_, l, c) in boundary.iter().filter(|b| b.0 == name) {
            faces.push(l.clone());
            owner.push(*c);
        }
        let kind = if name == "sym" { "empty" } else { "wall" };
        patches.push((name, kind.to_string(), start, faces.len() - start));
    }
    Raw {
        points,
        faces,
        owner,
        neighbour,
        patches,
    }
}

fn tiny() -> Raw {
    let p = |x: f64, y: f64, z: f64| DVec3::new(x, y, z);
    let points = vec![
        p(0., 0., 0.),
        p(1., 0., 0.),
        p(1., 1., 0.),
        p(0., 1., 0.),
        p(0., 0., 1.),
        p(1., 0., 1.),
        p(1., 1., 1.),
        p(0., 1., 1.),
        p(2., 0., 0.),
        p(2., 1., 0.),
        p(2., 0., 1.),
        p(2., 1., 1.),
        p(2., 0.5, 0.), // hanging node on the edge 8-9 shared by C and D
        p(3., 0., 0.),
        p(3., 1., 0.),
        p(3., 0., 1.),
        p(3., 1., 1.),
        p(0.5, 0., 1.5),
        p(0.5, 1., 1.5),
    ];
    let cells = vec![
        // A: hexahedron
        vec![
            vec![0, 3, 7, 4],
            vec![1, 2, 6, 5],
            vec![0, 1, 5, 4],
            vec![3, 2, 6, 7],
            vec![0, 1, 2, 3],
            vec![4, 5, 6, 7],
        ],
        // B: prism on A
        vec![
            vec![4, 5, 6, 7],
            vec![4, 5, 17],
            vec![7, 6, 18],
            vec![4, 17, 18, 7],
            vec![5, 6, 18, 17],
        ],
        // C: cube with two pentagons
        vec![
            vec![1, 2, 6, 5],
            vec![8, 12, 9, 11, 10],
            vec![1, 8, 10, 5],
            vec![2, 9, 11, 6],
            vec![1, 8, 12, 9, 2],
            vec![5, 10, 11, 6],
        ],
        // D: the same beside C
        vec![
            vec![8, 12, 9, 11, 10],
            vec![13, 14, 16, 15],
            vec![8, 13, 15, 10],
            vec![9, 14, 16, 11],
            vec![8, 12, 9, 14, 13],
            vec![10, 15, 16, 11],
        ],
    ];
    let pts = points.clone();
    build(points, &cells, &move |l: &[u32]| {
        if l.iter().all(|&v| pts[v as usize].x == 3.0) {
            "outlet"
        } else if l.iter().all(|&v| pts[v as usize].x == 0.0) {
            "sym"
        } else {
            "walls"
        }
    })
}

const BANNER: &str = "/*--------------------------------*- C++ -*----------------------------------*\\\n  a banner comment\n\\*---------------------------------------------------------------------------*/\n";

thread_local! {
    /// (label, scalar) bytes of the binary files this test thread writes.
    static WIDTH: std::cell::Cell<(usize, usize)> = const { std::cell::Cell::new((4, 8)) };
}

fn header(binary: bool, class: &str, object: &str) -> String {
    let (lb, sb) = WIDTH.with(|w| w.get());
    format!(
        "{BANNER}FoamFile\n{{\n    version     2.0;\n    format      {};\n    class       {class};\n    arch        \"LSB;label={};scalar={}\";\n    location    \"constant/polyMesh\";\n    object      {object};\n}}\n// * * //\n\n",
        if binary { "binary" } else { "ascii" },
        8 * lb,
        8 * sb
    )
}

fn labels_bytes(binary: bool, v: &[usize]) -> Vec<u8> {
    let mut out = format!("{}\n(", v.len()).into_bytes();
    if binary {
        for &x in v {
            if WIDTH.with(|w| w.get()).0 == 8 {
                out.extend_from_slice(&(x as i64).to_le_bytes());
            } else {
                out.extend_from_slice(&(x as i32).to_le_bytes());
            }
        }
    } else {
        for &x in v {
            out.extend_from_slice(format!("\n{x}").as_bytes());
        }
        out.push(b'\n');
    }
    out.extend_from_slice(b")\n");
    out
}

fn files(raw: &Raw, binary: bool) -> PolyMeshFiles {
    let dir = PathBuf::from("case/constant/polyMesh");
    let mut points = header(binary, "vectorField", "points").into_bytes();
    points.extend_from_slice(format!("{}\n(", raw.points.len()).as_bytes());
    for p in &raw.points {
        if binary {
            for c in p.to_array() {
                if WIDTH.with(|w| w.get()).1 == 4 {
                    points.extend_from_slice(&(c as f32).to_le_bytes());
                } else {
                    points.extend_from_slice(&c.to_le_bytes());
                }
            }
        } else {
            points.extend_from_slice(format!("\n({:?} {:?} {:?})", p.x, p.y, p.z).as_bytes());
        }
    }
    points.extend_from_slice(b"\n)\n// end\n");
    let mut faces;
    if binary {
        faces = header(true, "faceCompactList", "faces").into_bytes();
        let mut offs = vec![0];
        let mut flat = Vec::new();
        for f in &raw.faces {
            flat.extend(f.iter().map(|&v| v as usize));
            offs.push(flat.len());
        }
        faces.extend(labels_bytes(true, &offs));
        faces.extend(labels_bytes(true, &flat));
    } else {
        faces = header(false, "faceList", "faces").into_bytes();
        faces.extend_from_slice(format!("{}\n(\n", raw.faces.len()).as_bytes());
        for f in &raw.faces {
            let s: Vec<String> = f.iter().map(|v| v.to_string()).collect();
            faces.extend_from_slice(format!("{}({})\n", f.len(), s.join(" ")).as_bytes());
        }
        faces.extend_from_slice(b")\n");
    }
    let mut owner = header(binary, "labelList", "owner").into_bytes();
    owner.extend(labels_bytes(binary, &raw.owner));
    let mut neighbour = header(binary, "labelList", "neighbour").into_bytes();
    neighbour.extend(labels_bytes(binary, &raw.neighbour));
    let mut boundary = header(false, "polyBoundaryMesh", "boundary");
    boundary.push_str(&format!("{}\n(\n", raw.patches.len() + 1));
    for (name, kind, start, n) in &raw.patches {
        boundary.push_str(&format!(
            "    {name}\n    {{\n        type {kind};\n        inGroups 1({kind});\n        nFaces {n};\n        startFace {start};\n    }}\n"
        ));
    }
    boundary.push_str(&format!(
        "    unused {{ type patch; nFaces 0; startFace {}; }}\n)\n",
        raw.faces.len()
    ));
    PolyMeshFiles {
        points: (dir.join("points"), points),
        faces: (dir.join("faces"), faces),
        owner: (dir.join("owner"), owner),
        neighbour: (dir.join("neighbour"), neighbour),
        boundary: (dir.join("boundary"), boundary.into_bytes()),
    }
}

/// Every cell face (sorted vertex key) appears in one or two cells, and the ones in one cell
/// are exactly the boundary elements, plus the `empty` patch's faces when `skipped` > 0.
pub(crate) fn check_conformal(mesh: &Mesh, skipped: usize) {
    let mut count: std::collections::HashMap<Vec<u32>, usize> = Default::default();
    for (kind, nodes) in mesh.cells.iter() {
        for f in kind.faces() {
            let mut k: Vec<u32> = f.iter().map(|&l| nodes[l]).collect();
            k.sort_unstable();
            *count.entry(k).or_default() += 1;
        }
    }
    assert!(count.values().all(|&c| c <= 2), "a face in three cells");
    let mut once: Vec<Vec<u32>> = count
        .into_iter()
        .filter(|&(_, c)| c == 1)
        .map(|(k, _)| k)
        .collect();
    let mut bnd: Vec<Vec<u32>> = mesh
        .boundary
        .iter()
        .map(|(_, n)| {
            let mut k = n.to_vec();
            k.sort_unstable();
            k
        })
        .collect();
    once.sort();
    bnd.sort();
    assert_eq!(once.len(), bnd.len() + skipped, "open faces vs boundary");
    let covered = bnd.iter().filter(|b| once.binary_search(b).is_ok()).count();
    assert_eq!(covered, bnd.len(), "every boundary element is a cell face");
}

fn check_tiny(mesh: &Mesh, stats: FoamStats) {
    assert_eq!(stats.cells, 4);
    assert_eq!(stats.polyhedra, 2);
    // Each polyhedron: 4 quads → pyramids, 2 pentagons → 5 tetrahedra each.
    assert_eq!(stats.pieces, 28);
    // 2 cell centres + 3 pentagon centres (the shared one once).
    assert_eq!(stats.added_points, 5);
    assert_eq!(mesh.points.len(), 19 + 5);
    assert_eq!(mesh.cells.len(), 30);
    assert_eq!(mesh.cells.kind(0), CellKind::Hexahedron);
    assert_eq!(mesh.cells.kind(1), CellKind::Prism);
    assert!((2..30).all(|i| matches!(mesh.cells.kind(i), CellKind::Tetra | CellKind::Pyramid)));
    for i in 0..mesh.cells.len() {
        assert!(mesh.cell_measure(i) > 0.0, "cell {i} not positive");
    }
    assert!((mesh.total_measure() - 3.25).abs() < 1e-14);
    // Markers: walls and outlet; `sym` is empty-typed, `unused` has no faces.
    let names: Vec<&str> = mesh.markers.iter().map(|m| m.name.as_str()).collect();
    assert_eq!(names, ["outlet", "walls"]);
    let outlet = mesh.boundary_marker.iter().filter(|&&m| m == 0).count();
    assert_eq!(outlet, 1);
    // Boundary pentagons (C's and D's z = 0 faces) → 5 triangles each.
    assert_eq!(stats.split_boundary_faces, 2);
    let tris = mesh
        .boundary
        .kinds()
        .iter()
        .filter(|&&k| k == CellKind::Triangle)
        .count();
    assert_eq!(tris, 2 + 10, "prism ends + split pentagons");
    check_conformal(mesh, 1);
    let report = validate(mesh);
    let bad: Vec<_> = report
        .findings
        .iter()
        .filter(|f| !f.message.contains("marker"))
        .collect();
    assert!(bad.is_empty(), "{bad:#?}");
    assert_eq!(report.regions, 1);
}

#[test]
fn ascii_and_binary_read_the_same_mesh() {
    let raw = tiny();
    let (a, sa) = read_files(&files(&raw, false)).unwrap();
    check_tiny(&a, sa);
    let (b, sb) = read_files(&files(&raw, true)).unwrap();
    check_tiny(&b, sb);
    assert_eq!(a, b);
    // 64-bit labels and 32-bit scalars (`arch "LSB;label=64;scalar=32"`); the points are
    // exact in float32.
    WIDTH.with(|w| w.set((8, 4)));
    let f = files(&raw, true);
    WIDTH.with(|w| w.set((4, 8)));
    assert!(String::from_utf8_lossy(&f.owner.1).contains("label=64;scalar=32"));
    let (c, sc) = read_files(&f).unwrap();
    check_tiny(&c, sc);
    assert_eq!(a, c);
}

#[test]
fn reads_a_folder_plain_and_gzipped() {
    let raw = tiny();
    let f = files(&raw, true);
    let dir = tempfile::tempdir().unwrap();
    let pm = dir.path().join("myCase/constant/polyMesh");
    std::fs::create_dir_all(&pm).unwrap();
    for (i, (path, bytes)) in [&f.points, &f.faces, &f.owner, &f.neighbour, &f.boundary]
        .into_iter()
        .enumerate()
    {
        let name = path.file_name().unwrap().to_str().unwrap();
        if i % 2 == 0 {
            let mut e = flate2::write::GzEncoder::new(
                std::fs::File::create(pm.join(format!("{name}.gz"))).unwrap(),
                flate2::Compression::default(),
            );
            e.write_all(bytes).unwrap();
            e.finish().unwrap();
        } else {
            std::fs::write(pm.join(name), bytes).unwrap();
        }
    }
    let case = dir.path().join("myCase");
    let from_case = crate::io::read_mesh(&case).unwrap();
    let from_pm = crate::io::read_mesh(&pm).unwrap();
    assert_eq!(from_case, from_pm);
    assert_eq!(from_case, read_files(&f).unwrap().0);
    assert_eq!(case_name(&pm).as_deref(), Some("myCase"));
    assert_eq!(case_name(&case).as_deref(), Some("myCase"));
    assert_eq!(
        crate::io::Format::from_path(&pm).unwrap(),
        crate::io::Format::FoamPolyMesh
    );
    let err = crate::io::read_mesh(dir.path()).unwrap_err().to_string();
    assert!(err.contains("points"), "{err}");
}

fn err_of(f: &PolyMeshFiles) -> String {
    read_files(f).unwrap_err().to_string()
}

fn replace(bytes: &[u8], from: &str, to: &str) -> Vec<u8> {
    let s = String::from_utf8(bytes.to_vec()).unwrap();
    assert!(s.contains(from), "{from}");
    s.replacen(from, to, 1).into_bytes()
}

#[test]
fn bad_input_is_named() {
    let raw = tiny();
    let good = files(&raw, false);
    // List shorter than its size.
    let mut f = good.clone();
    f.points.1 = replace(&f.points.1, "19\n(", "20\n(");
    let e = err_of(&f);
    assert!(e.contains("points") && e.contains("expected '('"), "{e}");
    // Face index out of range.
    let mut f = good.clone();
    f.faces.1 = replace(&f.faces.1, "(1 2 6 5)", "(1 2 6 99)");
    let e = err_of(&f);
    assert!(e.contains("faces") && e.contains("point 99"), "{e}");
    // Owner list length.
    let mut f = good.clone();
    let mut o = raw.owner.clone();
    o.pop();
    f.owner.1 = header(false, "labelList", "owner").into_bytes();
    f.owner.1.extend(labels_bytes(false, &o));
    let e = err_of(&f);
    assert!(e.contains("owner") && e.contains("owners for"), "{e}");
    // Neighbour longer than the faces.
    let mut f = good.clone();
    f.neighbour.1 = header(false, "labelList", "neighbour").into_bytes();
    f.neighbour
        .1
        .extend(labels_bytes(false, &vec![1; raw.faces.len() + 1]));
    let e = err_of(&f);
    assert!(e.contains("neighbour"), "{e}");
    // A token that is not a number, with its line.
    let mut f = good.clone();
    f.points.1 = replace(&f.points.1, "(2.0 0.5 0.0)", "(2.0 0.5 zero)");
    let e = err_of(&f);
    let line = String::from_utf8(f.points.1.clone())
        .unwrap()
        .lines()
        .position(|l| l.contains("zero"))
        .unwrap()
        + 1;
    assert!(
        e.contains(&format!("points:{line}:")) && e.contains("'zero'"),
        "{e}"
    );
    // A polyhedron whose faces do not close: C's pentagon loses its hanging node.
    let mut broken = tiny();
    for face in &mut broken.faces {
        if face.contains(&1) && face.contains(&12) {
            face.retain(|&v| v != 12);
        }
    }
    let e = err_of(&files(&broken, false));
    assert!(e.contains("do not close") && e.contains("cell 2"), "{e}");
    // A boundary face in no patch.
    let mut f = good.clone();
    let (_, _, start, n) = &raw.patches[0];
    f.boundary.1 = replace(
        &f.boundary.1,
        &format!("nFaces {n};"),
        &format!("nFaces {};", n - 1),
    );
    let e = err_of(&f);
    assert!(
        e.contains(&format!("faces {}..", start + n - 1)) && e.contains("no patch"),
        "{e}"
    );
    // A uniform list (OpenFOAM's `N{v}`) of a size no mesh has.
    let mut f = good.clone();
    f.owner.1 = header(false, "labelList", "owner").into_bytes();
    f.owner.1.extend_from_slice(b"99999999999999{0}\n");
    let e = err_of(&f);
    assert!(e.contains("owner") && e.contains("uniform"), "{e}");
    // Binary data cut short.
    let mut f = files(&raw, true);
    let n = f.points.1.len();
    f.points.1.truncate(n - 40);
    let e = err_of(&f);
    assert!(e.contains("points") && e.contains("bytes"), "{e}");
    // A patch over internal faces.
    let mut f = good.clone();
    let start = raw.patches[0].2;
    f.boundary.1 = replace(
        &f.boundary.1,
        &format!("startFace {start};"),
        "startFace 0;",
    );
    let e = err_of(&f);
    assert!(
        e.contains("boundary") && e.contains("not boundary faces"),
        "{e}"
    );
}

#[test]
fn truncated_and_garbled_files_never_panic() {
    let raw = tiny();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(13);
    for binary in [false, true] {
        let good = files(&raw, binary);
        for which in 0..5 {
            let len = field(&mut good.clone(), which).len();
            let mut failed = 0;
            let cuts: Vec<usize> = (0..len).step_by(7).collect();
            for &cut in &cuts {
                let mut f = good.clone();
                field(&mut f, which).truncate(cut);
                match read_files(&f) {
                    Err(_) => failed += 1,
                    Ok((m, _)) => m.check_consistency().unwrap(),
                }
            }
            // Only a cut in a trailing comment or newline can leave a whole mesh.
            assert!(
                failed + 2 >= cuts.len(),
                "file {which}: {failed}/{}",
                cuts.len()
            );
            for _ in 0..150 {
                let mut f = good.clone();
                let b = field(&mut f, which);
                for _ in 0..rng.gen_range(1..4) {
                    let k = rng.gen_range(0..b.len());
                    b[k] = b"0123456789()-.;{} \nx\xff"[rng.gen_range(0..21)];
                }
                // Ok or a named error, never a panic; an Ok mesh must be consistent.
                if let Ok((m, _)) = read_files(&f) {
                    m.check_consistency().unwrap();
                }
            }
        }
    }
}

fn field(f: &mut PolyMeshFiles, which: usize) -> &mut Vec<u8> {
    match which {
        0 => &mut f.points.1,
        1 => &mut f.faces.1,
        2 => &mut f.owner.1,
        3 => &mut f.neighbour.1,
        _ => &mut f.boundary.1,
    }
}

/// A one-cell mesh as OpenFOAM writes it: owners as the uniform list `6{0}`, no neighbours.
#[test]
fn one_cell_with_uniform_owner() {
    let p = DVec3::new;
    let points = vec![
        p(0., 0., 0.),
        p(2., 0., 0.),
        p(2., 1., 0.),
        p(0., 1., 0.),
        p(0., 0., 3.),
        p(2., 0., 3.),
        p(2., 1., 3.),
        p(0., 1., 3.),
    ];
    let cube = vec![
        vec![0, 3, 7, 4],
        vec![1, 2, 6, 5],
        vec![0, 1, 5, 4],
        vec![3, 2, 6, 7],
        vec![0, 1, 2, 3],
        vec![4, 5, 6, 7],
    ];
    let raw = build(points, &[cube], &|_: &[u32]| "walls");
    let mut f = files(&raw, false);
    f.owner.1 = header(false, "labelList", "owner").into_bytes();
    f.owner.1.extend_from_slice(b"6{0}\n");
    f.neighbour.1 = header(false, "labelList", "neighbour").into_bytes();
    f.neighbour.1.extend_from_slice(b"0()\n");
    let (m, stats) = read_files(&f).unwrap();
    assert_eq!((stats.cells, stats.polyhedra), (1, 0));
    assert_eq!(m.cells.kind(0), CellKind::Hexahedron);
    assert!((m.total_measure() - 6.0).abs() < 1e-15);
    assert_eq!(m.boundary.len(), 6);
    check_conformal(&m, 0);
}
