//! Hostile geometry through the `overmend` binary, where the exit code matters: each case is a
//! real fixture (the tiny merge pair in tests/fixtures/fuzz/merge_base) altered in code, and
//! gets a named error (component, cell or point id, what is wrong) with the documented exit
//! code (README "Exit codes"), or a documented repair that is tested here (`convert --scale`).
//!
//! Covered elsewhere: an inverted cell in a merge (tests/merge.rs), walls of two components
//! crossing (tests/merge.rs), an overset sticking out of the far field (tests/merge.rs), a
//! flipped cell found by `check` (tests/cli.rs), every finding of `validate` on synthetic
//! meshes (tests/validate.rs), NaN coordinates in .su2 and .vtk files (tests/io_su2.rs,
//! tests/io_vtk.rs).

mod common;

use std::path::{Path, PathBuf};

use common::fixture;
use glam::DVec3;
use overmend::io::{read_mesh, write_mesh};
use overmend::mesh::{CellKind, Cells, Mesh};

const INVALID_MESH: i32 = 1;
const BAD_INPUT: i32 = 2;

fn base(which: &str) -> Mesh {
    read_mesh(&fixture(&format!("fuzz/merge_base/{which}.msh"))).unwrap()
}

/// Runs overmend; returns (exit code, stdout, stderr).
fn overmend(args: &[&std::ffi::OsStr]) -> (i32, String, String) {
    let (code, stdout, stderr) = common::run_overmend(args);
    (
        code.expect("overmend exits, it is not killed"),
        stdout,
        stderr,
    )
}

fn save(dir: &Path, name: &str, m: &Mesh) -> PathBuf {
    let p = dir.join(name);
    write_mesh(m, &p).unwrap();
    p
}

/// Merges `ov` into `bg` with the CLI: (exit code, stderr); checks that a failure leaves
/// nothing behind.
fn merge(bg: &Path, ov: &Path) -> (i32, String) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("merged.msh");
    let (code, _, stderr) = overmend(&[
        "merge".as_ref(),
        "--kernel".as_ref(),
        "native".as_ref(),
        bg.as_os_str(),
        ov.as_os_str(),
        "-o".as_ref(),
        out.as_os_str(),
    ]);
    if code != 0 {
        assert!(!out.exists(), "no output on failure");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }
    (code, stderr)
}

fn assert_has(text: &str, needles: &[&str]) {
    for n in needles {
        assert!(text.contains(n), "missing '{n}' in: {text}");
    }
}

/// A finding as `check --json` prints it: (kind, cells, points).
type Found = (String, Vec<usize>, Vec<usize>);

/// `overmend check --json`: (exit code, findings).
fn check(path: &Path) -> (i32, Vec<Found>) {
    let (code, stdout, _) = overmend(&["check".as_ref(), "--json".as_ref(), path.as_os_str()]);
    let doc: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let ids = |v: &serde_json::Value| -> Vec<usize> {
        v.as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_u64().unwrap() as usize)
            .collect()
    };
    let findings = doc["validation"]["findings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| {
            (
                f["kind"].as_str().unwrap().to_string(),
                ids(&f["cells"]),
                ids(&f["points"]),
            )
        })
        .collect();
    (code, findings)
}

/// An interior point of `m` (on no boundary element) and the cells around it.
fn interior_point(m: &Mesh) -> (usize, Vec<usize>) {
    let on_boundary: std::collections::HashSet<u32> =
        m.boundary.flat_nodes().iter().copied().collect();
    let p = (0..m.points.len() as u32)
        .find(|p| !on_boundary.contains(p))
        .unwrap() as usize;
    let cells = (0..m.cells.len())
        .filter(|&c| m.cells.nodes(c).contains(&(p as u32)))
        .collect();
    (p, cells)
}

#[test]
fn duplicate_points_are_named_by_check_and_refused_by_merge() {
    let dir = tempfile::tempdir().unwrap();
    let mut ov = base("overset");
    // A second copy of an interior point, used by one of its cells: the mesh now has two
    // coincident points, and a crack along them.
    let (p, cells) = interior_point(&ov);
    let copy = ov.points.len() as u32;
    ov.points.push(ov.points[p]);
    let victim = cells[0];
    let mut new = Cells::new();
    for (i, (k, n)) in ov.cells.iter().enumerate() {
        let n: Vec<u32> = n
            .iter()
            .map(|&v| {
                if i == victim && v == p as u32 {
                    copy
                } else {
                    v
                }
            })
            .collect();
        new.push(k, &n);
    }
    ov.cells = new;
    let bad = save(dir.path(), "dup_points.msh", &ov);
    let (code, findings) = check(&bad);
    assert_eq!(code, INVALID_MESH);
    assert!(
        findings.iter().any(|(k, _, pts)| k == "DuplicatePoint"
            && pts.contains(&p)
            && pts.contains(&(copy as usize))),
        "{findings:?}"
    );
    let (code, stderr) = merge(&fixture("fuzz/merge_base/background.msh"), &bad);
    assert_eq!(code, BAD_INPUT, "{stderr}");
    assert_has(&stderr, &["component 'dup_points'", "not a valid mesh"]);
}

#[test]
fn zero_area_cell_is_named_by_check_and_refused_by_merge() {
    let dir = tempfile::tempdir().unwrap();
    let mut ov = base("overset");
    // Move the third vertex of a triangle onto the midpoint of its other two: zero area.
    let (p, cells) = interior_point(&ov);
    let c = cells[0];
    let n = ov.cells.nodes(c).to_vec();
    let others: Vec<usize> = n.iter().map(|&v| v as usize).filter(|&v| v != p).collect();
    ov.points[p] = (ov.points[others[0]] + ov.points[others[1]]) / 2.0;
    let bad = save(dir.path(), "flat_cell.msh", &ov);
    let (code, findings) = check(&bad);
    assert_eq!(code, INVALID_MESH);
    assert!(
        findings
            .iter()
            .any(|(k, cs, _)| k == "Degenerate" && cs == &vec![c]),
        "{findings:?}"
    );
    let (code, stderr) = merge(&fixture("fuzz/merge_base/background.msh"), &bad);
    assert_eq!(code, BAD_INPUT, "{stderr}");
    assert_has(&stderr, &["component 'flat_cell'"]);
}

#[test]
fn non_finite_coordinates_are_bad_input_naming_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    for (name, text) in [
        ("nan.msh", "nan"),
        ("inf.msh", "inf"),
        ("neginf.msh", "-inf"),
    ] {
        let path = dir.path().join(name);
        // gmsh 2.2 ASCII: line 6 is the first node.
        std::fs::write(
            &path,
            format!(
                "$MeshFormat\n2.2 0 8\n$EndMeshFormat\n$Nodes\n3\n1 {text} 0 0\n2 1 0 0\n\
                 3 0 1 0\n$EndNodes\n$Elements\n1\n1 2 0 1 2 3\n$EndElements\n"
            ),
        )
        .unwrap();
        let (code, _, stderr) = overmend(&["check".as_ref(), path.as_os_str()]);
        assert_eq!(code, BAD_INPUT, "{stderr}");
        assert_has(&stderr, &[&format!("{name}:6:"), "non-finite"]);
    }
    // In .vtu (no lines in binary data): the point is named.
    let m = base("overset");
    let ok = save(dir.path(), "ok.vtu", &m);
    let text = std::fs::read_to_string(&ok).unwrap();
    assert!(read_mesh(&ok).is_ok());
    let mut m2 = m.clone();
    m2.points[5] = DVec3::new(f64::NAN, 0.0, 0.0);
    // The writers refuse nothing here; the reader must.
    let bad = dir.path().join("nan.vtu");
    overmend::io::write_mesh_as(&m2, &bad, overmend::io::Format::Vtu).unwrap();
    assert_ne!(std::fs::read_to_string(&bad).unwrap(), text);
    let (code, _, stderr) = overmend(&["check".as_ref(), bad.as_os_str()]);
    assert_eq!(code, BAD_INPUT, "{stderr}");
    assert_has(&stderr, &["nan.vtu", "point 5", "non-finite"]);
}

#[test]
fn non_manifold_edge_is_named_by_check_and_refused_by_merge() {
    let dir = tempfile::tempdir().unwrap();
    let mut ov = base("overset");
    // A third triangle on an interior edge (a, b), its apex a new point just off the edge.
    let (p, cells) = interior_point(&ov);
    let n = ov.cells.nodes(cells[0]).to_vec();
    let q = *n.iter().find(|&&v| v as usize != p).unwrap();
    let apex = ov.points.len() as u32;
    let mid = (ov.points[p] + ov.points[q as usize]) / 2.0;
    ov.points.push(mid + DVec3::new(0.01, 0.013, 0.0));
    let added = ov.cells.len();
    let tri = [p as u32, q, apex];
    let area =
        overmend::mesh::polygon_signed_area(tri.iter().map(|&v| ov.points[v as usize].truncate()));
    // Oriented like the other cells, so that the edge is the only thing wrong.
    let tri = if area > 0.0 { tri } else { [q, p as u32, apex] };
    ov.push_cell(CellKind::Triangle, &tri, ov.cell_marker[0]);
    let bad = save(dir.path(), "three_on_an_edge.msh", &ov);
    let (code, findings) = check(&bad);
    assert_eq!(code, INVALID_MESH);
    assert!(
        findings
            .iter()
            .any(|(k, cs, _)| k == "NonManifold" && cs.contains(&added) && cs.len() == 3),
        "{findings:?}"
    );
    let (code, stderr) = merge(&fixture("fuzz/merge_base/background.msh"), &bad);
    assert_eq!(code, BAD_INPUT, "{stderr}");
    assert_has(
        &stderr,
        &["component 'three_on_an_edge'", "not a valid mesh"],
    );
}

#[test]
fn self_intersecting_wall_is_refused_naming_the_component() {
    let dir = tempfile::tempdir().unwrap();
    let mut ov = base("overset");
    // Push one wall point (radius 0.3) across the cylinder to just outside the other side:
    // crosses itself (its two edges at the point cross the wall edges there).
    let wall = ov.markers.iter().position(|m| m.name == "wall").unwrap() as u32;
    let (bk, bn) = ov
        .boundary
        .iter()
        .zip(&ov.boundary_marker)
        .find(|(_, &m)| m == wall)
        .map(|((k, n), _)| (k, n.to_vec()))
        .unwrap();
    assert_eq!(bk, CellKind::Line);
    let v = bn[0] as usize;
    ov.points[v] = -ov.points[v] * 1.1;
    let bad = save(dir.path(), "crossed_wall.msh", &ov);
    let (code, findings) = check(&bad);
    assert_eq!(code, INVALID_MESH);
    assert!(
        findings
            .iter()
            .any(|(k, _, pts)| k == "CrossingBoundary" && pts.contains(&v)),
        "{findings:?}"
    );
    let (code, stderr) = merge(&fixture("fuzz/merge_base/background.msh"), &bad);
    assert_eq!(code, BAD_INPUT, "{stderr}");
    assert_has(&stderr, &["component 'crossed_wall'"]);
}

#[test]
fn components_that_do_not_overlap_are_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let mut ov = base("overset");
    ov.points.iter_mut().for_each(|p| p.x += 50.0);
    let far = save(dir.path(), "far_away.msh", &ov);
    let (code, stderr) = merge(&fixture("fuzz/merge_base/background.msh"), &far);
    assert_eq!(code, BAD_INPUT, "{stderr}");
    assert_has(&stderr, &["'background'", "'far_away'", "overlap"]);
}

fn scaled(m: &Mesh, f: f64) -> Mesh {
    let mut m = m.clone();
    m.points.iter_mut().for_each(|p| *p *= f);
    m
}

#[test]
fn an_overset_in_millimetres_is_named_and_convert_scale_repairs_it() {
    let dir = tempfile::tempdir().unwrap();
    let mm = save(dir.path(), "cyl_mm.msh", &scaled(&base("overset"), 1000.0));
    let (code, stderr) = merge(&fixture("fuzz/merge_base/background.msh"), &mm);
    assert_eq!(code, BAD_INPUT, "{stderr}");
    assert_has(
        &stderr,
        &[
            "'background'",
            "'cyl_mm'",
            "suspicious size mismatch",
            "--scale 0.001",
        ],
    );
    // The suggested repair.
    let fixed = dir.path().join("cyl_m.msh");
    let (code, _, stderr) = overmend(&[
        "convert".as_ref(),
        mm.as_os_str(),
        fixed.as_os_str(),
        "--scale".as_ref(),
        "0.001".as_ref(),
    ]);
    assert_eq!(code, 0, "{stderr}");
    let back = read_mesh(&fixed).unwrap();
    let orig = base("overset");
    assert_eq!(back.cells, orig.cells);
    let worst = back
        .points
        .iter()
        .zip(&orig.points)
        .map(|(a, b)| (*a - *b).length())
        .fold(0.0, f64::max);
    assert!(worst < 1e-12, "points off by {worst}");
    let (code, stderr) = merge(&fixture("fuzz/merge_base/background.msh"), &fixed);
    assert_eq!(code, 0, "{stderr}");
}

#[test]
fn an_overset_1000_times_smaller_is_named_with_the_fix() {
    let dir = tempfile::tempdir().unwrap();
    // The background in millimetres, the overset in metres: the overset is a speck inside
    // one background cell.
    let bg = save(
        dir.path(),
        "farfield_mm.msh",
        &scaled(&base("background"), 1000.0),
    );
    let (code, stderr) = merge(&bg, &fixture("fuzz/merge_base/overset.msh"));
    assert_eq!(code, BAD_INPUT, "{stderr}");
    assert_has(
        &stderr,
        &[
            "'farfield_mm'",
            "'overset'",
            "suspicious size mismatch",
            "--scale 1000",
        ],
    );
}

#[test]
fn convert_scale_must_be_positive() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o.msh");
    for f in ["0", "-2", "nan"] {
        let (code, _, stderr) = overmend(&[
            "convert".as_ref(),
            fixture("fuzz/merge_base/overset.msh").as_os_str(),
            out.as_os_str(),
            "--scale".as_ref(),
            f.as_ref(),
        ]);
        assert_eq!(code, BAD_INPUT, "{f}: {stderr}");
        assert_has(&stderr, &["--scale"]);
        assert!(!out.exists());
    }
}

/// The sweep that finds crossing boundary edges against a brute-force check of every pair,
/// on seeded random pushes of wall points of the real overset.
#[test]
fn crossing_boundary_matches_brute_force() {
    use rand::{Rng, SeedableRng};
    let base = base("overset");
    let wall = base.markers.iter().position(|m| m.name == "wall").unwrap() as u32;
    let wall_pts: Vec<usize> = base
        .boundary
        .iter()
        .zip(&base.boundary_marker)
        .filter(|(_, &m)| m == wall)
        .map(|((_, n), _)| n[0] as usize)
        .collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let mut crossed = 0;
    for _ in 0..30 {
        let mut m = base.clone();
        for _ in 0..rng.gen_range(1..=3) {
            let v = wall_pts[rng.gen_range(0..wall_pts.len())];
            m.points[v] *= -rng.gen_range(0.2..1.3);
        }
        let r = overmend::mesh::validate(&m);
        let p = |i: usize| m.points[i].truncate();
        let edges: Vec<(usize, usize)> = r
            .loops
            .iter()
            .flat_map(|l| {
                let n = l.points.len();
                (0..n).map(move |k| (l.points[k], l.points[(k + 1) % n]))
            })
            .collect();
        let key = |a: usize, b: usize, c: usize, d: usize| {
            let (e, f) = ((a.min(b), a.max(b)), (c.min(d), c.max(d)));
            (e.min(f), e.max(f))
        };
        let mut brute = std::collections::BTreeSet::new();
        for i in 0..edges.len() {
            for j in i + 1..edges.len() {
                let ((a, b), (c, d)) = (edges[i], edges[j]);
                if a == c || a == d || b == c || b == d {
                    continue;
                }
                let o = |x: glam::DVec2, y: glam::DVec2, z: glam::DVec2| (y - x).perp_dot(z - x);
                let (pa, pb, pc, pd) = (p(a), p(b), p(c), p(d));
                if o(pa, pb, pc) * o(pa, pb, pd) < 0.0 && o(pc, pd, pa) * o(pc, pd, pb) < 0.0 {
                    brute.insert(key(a, b, c, d));
                }
            }
        }
        let found: std::collections::BTreeSet<_> = r
            .findings
            .iter()
            .filter(|f| f.kind == overmend::mesh::FindingKind::CrossingBoundary)
            .map(|f| key(f.points[0], f.points[1], f.points[2], f.points[3]))
            .collect();
        assert!(brute.len() <= 20, "more than the listed maximum");
        assert_eq!(found, brute);
        crossed += !brute.is_empty() as usize;
    }
    assert!(crossed >= 5, "only {crossed} of 30 cases crossed");
}
