//! Shared walls in 2D through the CLI (issue 11, cases 1 and 2): a structured block over the
//! NACA0012 leading edge whose bottom side discretizes the near-body mesh's airfoil curve with
//! other points, and a fine patch on the 30P30N flap's upper surface next to its trailing edge
//! over the flap's coarse near-body mesh (tests/fixtures/shared_wall, gmsh transfinite
//! quads, regenerate.sh). Each output is checked
//! by the invariant checker, for one region, the area identity, a boundary that is exactly
//! the far field plus one closed wall curve, and OpenFOAM's checkMesh.
#![cfg(feature = "cgal")]

mod common;
#[path = "common/merge_checks.rs"]
mod merge_checks;

use std::collections::BTreeSet;

use glam::DVec2;
use overmend::io::read_mesh;
use overmend::mesh::{validate, Mesh};

use common::{assert_valid, fixture, run_overmend};
use merge_checks::*;

const BACKGROUND: &str = "naca0012/naca0012_nearbody.msh";
const BLOCK: &str = "shared_wall/naca0012_le_block.msh";

type Edge = [(u64, u64); 2];

fn edge_len(e: &Edge) -> f64 {
    let p = |k: (u64, u64)| DVec2::new(f64::from_bits(k.0), f64::from_bits(k.1));
    (p(e[0]) - p(e[1])).length()
}

fn total(edges: &BTreeSet<Edge>) -> f64 {
    edges.iter().map(edge_len).sum()
}

/// The boundary edges of `m` carrying the marker `name`, keyed by exact coordinates.
fn marked_edges(m: &Mesh, name: &str) -> BTreeSet<Edge> {
    let key = |i: u32| {
        let p = m.points[i as usize];
        (p.x.to_bits(), p.y.to_bits())
    };
    m.boundary
        .iter()
        .zip(&m.boundary_marker)
        .filter(|(_, &mk)| m.markers.get(mk as usize).is_some_and(|x| x.name == name))
        .map(|((_, n), _)| {
            let (a, b) = (key(n[0]), key(n[1]));
            if a < b {
                [a, b]
            } else {
                [b, a]
            }
        })
        .collect()
}

/// Runs the merge of the near-body mesh and the block; returns the output mesh and the
/// report.
fn merge(extra: &[&str], what: &str) -> (Mesh, serde_json::Value) {
    let inputs = [
        fixture(BACKGROUND).display().to_string(),
        fixture(BLOCK).display().to_string(),
    ];
    merge_args(&inputs, extra, what)
}

fn merge_args(inputs: &[String], extra: &[&str], what: &str) -> (Mesh, serde_json::Value) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out.msh");
    let rep = dir.path().join("report.json");
    let mut args: Vec<String> = vec!["merge".into()];
    args.extend(inputs.iter().cloned());
    args.extend([
        "-o".into(),
        out.display().to_string(),
        "--report".into(),
        rep.display().to_string(),
    ]);
    args.extend(extra.iter().map(|s| s.to_string()));
    let (code, _, stderr) = run_overmend(&args);
    assert_eq!(code, Some(0), "{what}: {stderr}");
    eprintln!("{what}:\n{stderr}");
    let mesh = read_mesh(&out).unwrap();
    let report = serde_json::from_str(&std::fs::read_to_string(&rep).unwrap()).unwrap();
    (mesh, report)
}

/// What every shared-wall output must satisfy: valid, one region, every boundary edge
/// marked, the far field exactly the background's, one closed wall curve, the area identity
/// and checkMesh. Returns the output's wall edges.
fn check_output(out: &Mesh, bg: &Mesh, what: &str) -> BTreeSet<Edge> {
    assert_valid(out, what);
    let r = validate(out);
    assert_eq!(r.regions, 1, "{what}: regions");
    assert_eq!(
        r.unmarked_boundary_facets, 0,
        "{what}: unmarked boundary edges"
    );
    let (outer, walls) = loops(out);
    let (bg_outer, bg_walls) = loops(bg);
    assert!(
        edge_set(&outer) == edge_set(&bg_outer),
        "{what}: the far field is the background's, nothing else"
    );
    assert_eq!(walls.len(), 1, "{what}: the wall is one closed curve");
    // The body is the same airfoil, discretized twice: the areas agree to the sagittas.
    let want = area(&bg_outer[0]) - area(&bg_walls[0]);
    let got = out.total_measure();
    assert!(
        (got - want).abs() <= 1e-4 * want,
        "{what}: area {got} vs {want} ({:.2e} relative)",
        (got - want) / want
    );
    check_mesh(out, what);
    edge_set(&walls)
}

#[test]
fn a_leading_edge_block_sharing_the_airfoil_wall_wins_it_and_is_zipped_in() {
    check_winner(
        "leading-edge block wins",
        BACKGROUND,
        BLOCK,
        "naca0012_le_block",
        2e-4,
        // Measured 20.1 degrees (4.7 before the bare wall was split, 7.7 with the split
        // alone, 19.4 with the background giving way at four cells; the fill's repair
        // rounds alone now, no cell gives way).
        20.0,
    );
}

#[test]
fn a_fine_patch_on_the_30p30n_flap_trailing_edge_wins_the_wall_and_is_zipped_in() {
    check_winner(
        "flap trailing-edge patch wins",
        "30p30n/elements/30p30n_flap.msh",
        "shared_wall/flap_te_patch.msh",
        "flap_te_patch",
        2e-4,
        // Measured 20.3 degrees (0.4 before the bare wall was split, 3.6 after): the
        // background's boundary layer, trimmed to a thin stack of long cells, meets the fill
        // at a corner its long top edge kept the refinement's points from (their diametral
        // circles); the fill's repair rounds place points by the diametral lens and move
        // the Steiner points there (no cell gives way).
        20.0,
    );
}

/// The overset `block_file` (component `name`) lies on the wall of `background` and wins
/// it: the output's wall is the block's kept wall, the background's remaining wall and one
/// zipper chain per hem, as long as the background's wall within `length_bound` (relative);
/// the fill's smallest angle is at least `fill_bound` degrees.
fn check_winner(
    what: &str,
    background: &str,
    block_file: &str,
    name: &str,
    length_bound: f64,
    fill_bound: f64,
) {
    let bg = read_mesh(&fixture(background)).unwrap();
    let block = read_mesh(&fixture(block_file)).unwrap();
    let inputs = [
        fixture(background).display().to_string(),
        fixture(block_file).display().to_string(),
    ];
    let (out, report) = merge_args(&inputs, &[], what);
    let wall = check_output(&out, &bg, what);

    // The output wall: the block's wall edges it keeps, the background's remaining wall
    // edges, and a zipper chain at each hem; nothing else.
    let block_wall = marked_edges(&block, "wall");
    let bg_wall = edge_set(&loops(&bg).1);
    let pt = |k: &(u64, u64)| DVec2::new(f64::from_bits(k.0), f64::from_bits(k.1));
    let kept_block: BTreeSet<Edge> = wall.intersection(&block_wall).copied().collect();
    let kept_bg: BTreeSet<Edge> = wall.intersection(&bg_wall).copied().collect();
    // The rest: the zipper edges and the pieces of the background's bare wall beside them
    // that the hull split (a bare wall has no kept cell to stay conformal with); one chain
    // per hem, every new point on the background's wall within the tolerance.
    let zipper: Vec<Edge> = wall
        .iter()
        .filter(|e| !block_wall.contains(*e) && !bg_wall.contains(*e))
        .copied()
        .collect();
    assert_eq!(chains(&zipper), 2, "{what}: one chain per hem: {zipper:?}");
    let longest_bg = bg_wall.iter().map(edge_len).fold(0.0, f64::max);
    for z in &zipper {
        assert!(
            edge_len(z) <= longest_bg,
            "{what}: zipper edge {}",
            edge_len(z)
        );
    }
    let (lk, lb): (f64, f64) = (total(&kept_block), total(&kept_bg));
    let lz: f64 = zipper.iter().map(edge_len).sum();
    let w_out = total(&wall);
    assert!((w_out - (lk + lb + lz)).abs() <= 1e-12 * w_out);
    // The winner keeps its wall along nearly all of the shared part (it gives way only
    // within the fringe margin of its two ends).
    let shared = total(&block_wall);
    assert!(
        lk >= 0.9 * shared,
        "{what}: block wall kept {lk} of {shared}"
    );
    // Every background wall edge away from the block (both ends further than the longest
    // background wall edge from every block wall point) is kept: only the wall under the
    // block was degenerated.
    let block_pts: Vec<DVec2> = block_wall.iter().flatten().map(pt).collect();
    let away: Vec<&Edge> = bg_wall
        .iter()
        .filter(|e| {
            e.iter()
                .all(|k| block_pts.iter().all(|q| (*q - pt(k)).length() > longest_bg))
        })
        .collect();
    assert!(
        away.len() >= bg_wall.len() / 3,
        "{what}: {} edges away",
        away.len()
    );
    assert!(
        away.iter().all(|e| kept_bg.contains(*e)),
        "{what}: wall away from the block"
    );
    // Length: the output wall and the background's are two discretizations of one curve;
    // they differ by the chords' shortfall on the curve and the zipper, bounded by
    // `length_bound` of the perimeter (measured: see the eprintln).
    let p_bg = total(&bg_wall);
    eprintln!(
        "{what}: wall out {w_out:.6} = block {lk:.6} + background {lb:.6} + zipper {lz:.3e}; \
         background wall {p_bg:.6} ({:.2e} relative)",
        (w_out - p_bg) / p_bg
    );
    assert!(
        (w_out - p_bg).abs() <= length_bound * p_bg,
        "{what}: wall {w_out} vs {p_bg}"
    );

    let sw = &report["steps"][0]["shared_wall"];
    assert_eq!(sw["winner"], name, "{what}: {sw}");
    assert_eq!(sw["zipper_edges"], 2);
    let num = |k: &str| sw[k].as_f64().unwrap_or_else(|| panic!("{k} in {sw}"));
    assert!((num("kept_length") - lk).abs() <= 1e-9 * lk, "{what}: {sw}");
    assert!(num("zipper_length") <= lz + 1e-12, "{what}: {sw}");
    let inputs: BTreeSet<(u64, u64)> = bg_wall
        .iter()
        .chain(&block_wall)
        .flatten()
        .copied()
        .collect();
    let bg_segs: Vec<[DVec2; 2]> = bg_wall.iter().map(|e| [pt(&e[0]), pt(&e[1])]).collect();
    for k in zipper.iter().flatten().filter(|k| !inputs.contains(*k)) {
        let d = bg_segs
            .iter()
            .map(|s| segment_distance(pt(k), s[0], s[1]))
            .fold(f64::INFINITY, f64::min);
        assert!(
            d <= num("tolerance_max"),
            "{what}: split point {d} off the wall"
        );
    }
    assert!(
        (num("overset_length") - shared).abs() <= 1e-9 * shared,
        "{what}: the whole bottom side is found shared: {sw}"
    );
    assert!(num("background_length") > 0.95 * shared, "{what}: {sw}");
    assert!(num("max_distance") <= num("tolerance_max"), "{sw}");
    let angle = num("zipper_min_angle_deg");
    let fill_min = report["fill"]["min_angle_deg"].as_f64().unwrap();
    eprintln!("{what}: smallest zipper angle {angle:.1}°, smallest fill angle {fill_min:.1}°");
    assert!(angle >= 15.0, "{what}: zipper angle {angle}");
    assert!(fill_min >= fill_bound, "{what}: fill angle {fill_min}");
}

fn segment_distance(p: DVec2, a: DVec2, b: DVec2) -> f64 {
    let e = b - a;
    let t = ((p - a).dot(e) / e.length_squared()).clamp(0.0, 1.0);
    (a + t * e - p).length()
}

/// Connected components of a set of edges.
fn chains(edges: &[Edge]) -> usize {
    let mut parent: std::collections::BTreeMap<(u64, u64), (u64, u64)> = Default::default();
    fn root(
        p: &mut std::collections::BTreeMap<(u64, u64), (u64, u64)>,
        k: (u64, u64),
    ) -> (u64, u64) {
        let mut r = k;
        while let Some(&q) = p.get(&r) {
            if q == r {
                break;
            }
            r = q;
        }
        r
    }
    for e in edges {
        for k in e {
            parent.entry(*k).or_insert(*k);
        }
        let (a, b) = (root(&mut parent, e[0]), root(&mut parent, e[1]));
        if a != b {
            parent.insert(a, b);
        }
    }
    let keys: Vec<(u64, u64)> = parent.keys().copied().collect();
    let roots: BTreeSet<(u64, u64)> = keys.into_iter().map(|k| root(&mut parent, k)).collect();
    roots.len()
}

#[test]
fn with_priority_to_the_near_body_mesh_its_wall_is_kept_whole() {
    let what = "near-body mesh wins";
    let bg = read_mesh(&fixture(BACKGROUND)).unwrap();
    let (out, report) = merge(&["--priority", "naca0012_nearbody", "5"], what);
    let wall = check_output(&out, &bg, what);
    assert!(
        wall == edge_set(&loops(&bg).1),
        "{what}: the near-body wall, whole"
    );
    let sw = &report["steps"][0]["shared_wall"];
    assert_eq!(sw["winner"], "naca0012_nearbody", "{what}: {sw}");
    assert_eq!(sw["background_priority"], 5);

    // The same from a case file (wall_priority, wall_tolerance).
    let case = fixture("shared_wall/case.toml").display().to_string();
    let (out, report) = merge_args(&["--case".into(), case], &[], "case file");
    let wall = check_output(&out, &bg, what);
    assert!(
        wall == edge_set(&loops(&bg).1),
        "case file: the near-body wall, whole"
    );
    let sw = &report["steps"][0]["shared_wall"];
    assert_eq!(sw["winner"], "naca0012_nearbody", "case file: {sw}");
    assert_eq!(sw["tolerance_given"], true, "case file: {sw}");
}

#[test]
fn a_shared_wall_further_apart_than_the_tolerance_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out.msh");
    let (code, _, stderr) = run_overmend([
        "merge".as_ref(),
        fixture(BACKGROUND).as_os_str(),
        fixture(BLOCK).as_os_str(),
        "-o".as_ref(),
        out.as_os_str(),
        "--wall-tolerance".as_ref(),
        "5e-6".as_ref(),
    ]);
    assert_ne!(code, Some(0), "{stderr}");
    assert!(
        stderr.contains("shared wall too far apart") && stderr.contains("apart at ("),
        "{stderr}"
    );
    assert!(!out.exists(), "no output after a refusal");
}

#[test]
fn the_shared_wall_merge_is_byte_identical_for_one_and_two_threads_with_either_kernel() {
    let dir = tempfile::tempdir().unwrap();
    for kernel in ["cgal", "native"] {
        let runs: Vec<Vec<u8>> = [1, 2]
            .iter()
            .map(|&threads| {
                let out = dir.path().join(format!("{kernel}_{threads}.msh"));
                let o = std::process::Command::new(env!("CARGO_BIN_EXE_overmend"))
                    .env("RAYON_NUM_THREADS", threads.to_string())
                    .arg("merge")
                    .arg(fixture(BACKGROUND))
                    .arg(fixture(BLOCK))
                    .args(["--quiet", "--kernel", kernel, "-o"])
                    .arg(&out)
                    .output()
                    .unwrap();
                assert!(
                    o.status.success(),
                    "{kernel}: {}",
                    String::from_utf8_lossy(&o.stderr)
                );
                std::fs::read(&out).unwrap()
            })
            .collect();
        assert!(
            runs[0] == runs[1],
            "{kernel}: output differs between 1 and 2 threads"
        );
        // The native kernels (spade, own BVH) merge it too, into one wall curve.
        let m = read_mesh(&dir.path().join(format!("{kernel}_1.msh"))).unwrap();
        assert_eq!(loops(&m).1.len(), 1, "{kernel}: one wall curve");
    }
}

#[test]
fn a_second_mesh_of_the_same_airfoil_takes_the_whole_wall() {
    // Two meshes of one body: the finer near-body mesh's wall loop lies all round on the
    // first one's. Its walls "cross" the first one's between the discretizations; they are
    // not refused, since they lie on one another.
    let what = "the same airfoil meshed twice";
    let fine = "shared_wall/naca0012_nearbody_fine.msh";
    let bg = read_mesh(&fixture(BACKGROUND)).unwrap();
    let ov = read_mesh(&fixture(fine)).unwrap();
    let inputs = [
        fixture(BACKGROUND).display().to_string(),
        fixture(fine).display().to_string(),
    ];
    let (out, report) = merge_args(&inputs, &[], what);
    let wall = check_output(&out, &bg, what);
    assert!(
        wall == edge_set(&loops(&ov).1),
        "{what}: the finer wall, whole"
    );
    let sw = &report["steps"][0]["shared_wall"];
    assert_eq!(sw["winner"], "naca0012_nearbody_fine", "{what}: {sw}");
    assert_eq!(sw["zipper_edges"], 0, "{what}: no hem, no zipper: {sw}");
    let rel = report["area"]["relative_error"].as_f64().unwrap();
    assert!(rel.abs() <= 1e-4, "{what}: the body counted once: {rel}");

    // The background may not win a wall the overset's own wall lies on (yet): refused.
    let dir = tempfile::tempdir().unwrap();
    let o = dir.path().join("out.msh");
    let (code, _, stderr) = run_overmend([
        "merge".as_ref(),
        fixture(BACKGROUND).as_os_str(),
        fixture(fine).as_os_str(),
        "-o".as_ref(),
        o.as_os_str(),
        "--priority".as_ref(),
        "0".as_ref(),
        "3".as_ref(),
    ]);
    assert_ne!(code, Some(0), "{stderr}");
    assert!(
        stderr.contains("only the overset can win such a wall"),
        "{stderr}"
    );
    assert!(!o.exists());
}

#[test]
fn three_components_the_shared_wall_of_the_second_step_belongs_to_the_near_body_mesh() {
    // Far-field disc, then the near-body mesh, then the block on its wall: step 2's
    // background is the merge so far, and its wall is the near-body mesh's (by `origin`).
    let what = "disc + near-body + block";
    let disc = read_mesh(&fixture("naca0012/naca0012_background.msh")).unwrap();
    let body = read_mesh(&fixture(BACKGROUND)).unwrap();
    let inputs = [
        fixture("naca0012/naca0012_background.msh")
            .display()
            .to_string(),
        fixture(BACKGROUND).display().to_string(),
        fixture(BLOCK).display().to_string(),
    ];
    let (out, report) = merge_args(&inputs, &[], what);
    assert_valid(&out, what);
    let r = validate(&out);
    assert_eq!(r.regions, 1, "{what}: regions");
    assert_eq!(r.unmarked_boundary_facets, 0, "{what}");
    let (outer, walls) = loops(&out);
    assert!(
        edge_set(&outer) == edge_set(&loops(&disc).0),
        "{what}: far field"
    );
    assert_eq!(walls.len(), 1, "{what}: one wall curve");
    let want = area(&loops(&disc).0[0]) - area(&loops(&body).1[0]);
    let got = out.total_measure();
    assert!(
        (got - want).abs() <= 1e-4 * want,
        "{what}: area {got} vs {want}"
    );
    assert!(
        report["steps"][0].get("shared_wall").is_none(),
        "{what}: step 1"
    );
    let sw = &report["steps"][1]["shared_wall"];
    assert_eq!(sw["background"], "naca0012_nearbody", "{what}: {sw}");
    assert_eq!(sw["winner"], "naca0012_le_block", "{what}: {sw}");
    assert_eq!(sw["zipper_edges"], 2, "{what}: {sw}");
    check_mesh(&out, what);
}

#[test]
fn the_debug_dump_has_the_kept_degenerated_and_zipper_edges() {
    let dir = tempfile::tempdir().unwrap();
    let (out, debug) = (dir.path().join("out.msh"), dir.path().join("debug"));
    let (code, _, stderr) = run_overmend([
        "merge".as_ref(),
        fixture(BACKGROUND).as_os_str(),
        fixture(BLOCK).as_os_str(),
        "-o".as_ref(),
        out.as_os_str(),
        "--quiet".as_ref(),
        "--debug-dir".as_ref(),
        debug.as_os_str(),
    ]);
    assert_eq!(code, Some(0), "{stderr}");
    let text = std::fs::read_to_string(debug.join("step1_shared_wall.vtu")).unwrap();
    for name in ["\"kept\"", "\"degenerated\"", "\"zipper\""] {
        assert!(text.contains(name), "{name} in the dump");
    }
}

#[test]
fn a_block_moved_along_the_wall_is_merged_again_reusing_the_prepared_work() {
    // A moving-body loop's second step: the block slides 2e-5 along the leading edge (the
    // wall runs along y there), the prepared work of both components comes from the cache,
    // and the shared wall is found again within the tolerance.
    let what = "block moved along the wall";
    let bg = read_mesh(&fixture(BACKGROUND)).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let cache = dir.path().join("cache").display().to_string();
    let (_, first) = merge(&["--cache", &cache], "first run");
    let (out, report) = merge(
        &[
            "--cache",
            &cache,
            "--move",
            "naca0012_le_block",
            "0",
            "2e-5",
            "0",
        ],
        what,
    );
    check_output(&out, &bg, what);
    for k in 0..2 {
        assert_eq!(first["components"][k]["prepare"]["source"], "prepared");
        let p = &report["components"][k]["prepare"];
        assert_eq!(p["source"], "cache", "{what}: {p}");
        assert_eq!(p["reused"], true, "{what}: {p}");
    }
    assert_eq!(report["reused"].as_array().unwrap().len(), 2);
    assert_eq!(report["components"][1]["motion"]["dy"], 2e-5);
    let sw = &report["steps"][0]["shared_wall"];
    assert_eq!(sw["winner"], "naca0012_le_block", "{what}: {sw}");
    assert_eq!(sw["zipper_edges"], 2, "{what}: {sw}");
    let num = |k: &str| sw[k].as_f64().unwrap();
    assert!(num("max_distance") <= num("tolerance_max"), "{what}: {sw}");
    // Moved off the wall's other discretization: the largest distance grew.
    let d0 = first["steps"][0]["shared_wall"]["max_distance"]
        .as_f64()
        .unwrap();
    assert!(
        num("max_distance") > d0,
        "{what}: {} vs {d0}",
        num("max_distance")
    );
    assert_eq!(loops(&out).1.len(), 1, "{what}: one wall curve");
}

#[test]
fn a_picture_of_the_shared_wall_merge_leaves_the_merge_unchanged() {
    let dir = tempfile::tempdir().unwrap();
    let run = |picture: bool| {
        let out = dir.path().join(format!("out_{picture}.msh"));
        let png = dir.path().join("merge.png");
        let mut args = vec![
            "merge".into(),
            fixture(BACKGROUND).into_os_string(),
            fixture(BLOCK).into_os_string(),
            "--quiet".into(),
            "-o".into(),
            out.clone().into_os_string(),
        ];
        if picture {
            args.extend(["--picture".into(), png.clone().into_os_string()]);
        }
        let (code, _, stderr) = run_overmend(&args);
        assert_eq!(code, Some(0), "{stderr}");
        std::fs::read(&out).unwrap()
    };
    assert!(run(true) == run(false), "the picture changes nothing");
    let png = dir.path().join("merge.png");
    let decoder = png::Decoder::new(std::fs::File::open(&png).unwrap());
    let reader = decoder.read_info().unwrap();
    let info = reader.info();
    assert!(
        info.width >= 400 && info.height >= 200,
        "{}x{}",
        info.width,
        info.height
    );
}

#[test]
fn a_flap_wall_touching_the_background_flap_wall_at_its_trailing_edge_is_refused_clearly() {
    // The 30P30N flap's near-body mesh a second time, turned about its trailing-edge point:
    // by 120 degrees the two flap walls meet at that point only (the merged domain would
    // pinch there), by 60 degrees the bodies overlap near the trailing edge.
    let dir = tempfile::tempdir().unwrap();
    let copy = dir.path().join("flap_deflected.msh");
    std::fs::copy(fixture("30p30n/elements/30p30n_flap.msh"), &copy).unwrap();
    let out = dir.path().join("out.msh");
    let run = |angle: &str| {
        let (code, _, stderr) = run_overmend([
            "merge".as_ref(),
            fixture("30p30n/elements/30p30n_background.msh").as_os_str(),
            fixture("30p30n/elements/30p30n_flap.msh").as_os_str(),
            copy.as_os_str(),
            "--move".as_ref(),
            "flap_deflected".as_ref(),
            "0".as_ref(),
            "0".as_ref(),
            angle.as_ref(),
            "--pivot".as_ref(),
            "flap_deflected".as_ref(),
            // The trailing-edge point of 30p30n_flap.dat.
            "0.5169720073".as_ref(),
            "-0.0644374055".as_ref(),
            "-o".as_ref(),
            out.as_os_str(),
        ]);
        assert_ne!(code, Some(0), "{angle}: {stderr}");
        assert!(!out.exists(), "{angle}: no output after a refusal");
        stderr
    };
    let touch = run("-120");
    assert!(
        touch.contains(
            "touches a wall of 'flap_deflected' at the single point (0.516972, -0.064437)"
        ) && !touch.contains("crosses"),
        "{touch}"
    );
    let cross = run("-60");
    assert!(
        cross.contains("crosses a wall of 'flap_deflected'"),
        "{cross}"
    );
}
