//! 3D rigid motions and prepare reuse (issue 10): a component is prepared once in its own
//! frame (shells, pierce points, octree, distances) and reused after a motion; every query
//! maps world points into its frame. Checked on the bundled sphere fixtures
//! (tests/fixtures/sphere/), every merged CLI output through `merge_and_check`:
//! (a) a motion gives the mesh a merge of the input moved beforehand gives (exactly for a
//!     translation; for a rotation up to the octree's own axes, see below);
//! (b) a second merge of a [`Session3`] after a move reuses every prepare and equals a fresh
//!     merge of the moved inputs;
//! (c) `--cache` across processes: hits, byte-identical outputs, 2D and 3D entries apart;
//! (d) bad motion input refused with a named error, a non-zero exit and no output.
#![cfg(all(feature = "cgal", feature = "tetgen"))]

mod common;

use std::path::{Path, PathBuf};
use std::time::Instant;

use glam::DVec3;
use overmend::component3::{transform_mesh3, Component3, Motion3, Rigid3};
use overmend::io::{read_mesh, write_mesh};
use overmend::kernels::Backend;
use overmend::merge::solid::{MergeReport3, MergedMany3, Session3};
use overmend::merge::MergeOptions;
use overmend::mesh::Mesh;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use common::solid_checks::{merge_and_check, merge_and_check_with, sphere};
use common::{assert_valid, fixture, run_overmend};

const OV: &str = "sphere_overset";
/// Keeps the fringe sphere (radius 1 about the origin) inside the box [-2, 2]³.
const SHIFT: [f64; 3] = [0.4, -0.3, 0.25];
const AXIS: [f64; 3] = [1.0, 1.0, 1.0];
const ANGLE: f64 = 30.0;

fn s(v: f64) -> String {
    v.to_string()
}

/// The rotation (default pivot) and translation used throughout.
fn motion() -> Motion3 {
    Motion3 {
        translate: SHIFT,
        axis: AXIS,
        angle_deg: ANGLE,
        pivot: None,
    }
}

fn motion_flags() -> Vec<String> {
    let mut v = vec!["--translate".to_string(), OV.into()];
    v.extend(SHIFT.map(s));
    v.extend(["--rotate".to_string(), OV.into()]);
    v.extend(AXIS.map(s));
    v.push(s(ANGLE));
    v
}

fn session(motion: Option<Motion3>) -> Session3 {
    let mut s = Session3::new(MergeOptions::default());
    s.add("box_tet", read_mesh(&sphere("box_tet.msh")).unwrap());
    let k = s.add(OV, read_mesh(&sphere("sphere_overset.msh")).unwrap());
    if let Some(m) = motion {
        s.set_motion(k, m);
    }
    s
}

/// The same mesh: cells (kinds and nodes) and fields exactly, points within `tol` (absolute,
/// the box is 4 wide), every cell's volume within `tol` relative.
fn assert_same_mesh(a: &Mesh, b: &Mesh, tol: f64, what: &str) {
    assert_eq!(a.cells.len(), b.cells.len(), "{what}: cell counts");
    assert_eq!(a.points.len(), b.points.len(), "{what}: point counts");
    assert_eq!(a.cells, b.cells, "{what}: cells");
    let dp = a
        .points
        .iter()
        .zip(&b.points)
        .map(|(p, q)| (*p - *q).abs().max_element())
        .fold(0.0, f64::max);
    assert!(dp <= tol, "{what}: points differ by {dp:e}");
    for i in 0..a.cells.len() {
        let (x, y) = (a.cell_measure(i), b.cell_measure(i));
        assert!(
            (x - y).abs() <= tol * x.abs(),
            "{what}: cell {i} volume {x} vs {y}"
        );
    }
    let (x, y) = (a.total_measure(), b.total_measure());
    assert!((x - y).abs() <= tol * x, "{what}: volume {x} vs {y}");
    assert_eq!(
        a.cell_field("origin").unwrap().data,
        b.cell_field("origin").unwrap().data,
        "{what}: origin"
    );
    assert_eq!(a.boundary, b.boundary, "{what}: boundary elements");
}

/// Writes `mesh` moved by `rigid` (overmend's own transform) as `dir/name`.
fn moved_file(src: &Path, rigid: &Rigid3, dir: &Path, name: &str) -> PathBuf {
    let m = transform_mesh3(&read_mesh(src).unwrap(), rigid);
    let p = dir.join(name);
    write_mesh(&m, &p).unwrap();
    p
}

fn inputs() -> Vec<PathBuf> {
    vec![sphere("box_tet.msh"), sphere("sphere_overset.msh")]
}

fn flags(v: &[String]) -> Vec<&str> {
    v.iter().map(String::as_str).collect()
}

/// (a) A translation: the prepared octree of the translated mesh is the prepared one
/// translated (pierce lattice and octree are anchored at the shells' bounding boxes), so the
/// merge with `--translate` is the merge of the mesh translated beforehand.
#[test]
fn translated_overset_merges_like_the_overset_translated_beforehand() {
    let dir = tempfile::tempdir().unwrap();
    let pre = moved_file(
        &sphere("sphere_overset.msh"),
        &Rigid3::translation(DVec3::from_array(SHIFT)),
        dir.path(),
        "sphere_overset.msh",
    );
    let mut f = vec!["--translate".to_string(), OV.into()];
    f.extend(SHIFT.map(s));
    let (a, ra) = merge_and_check_with(&inputs(), &flags(&f), "sphere --translate");
    let (b, _) = merge_and_check(
        &[sphere("box_tet.msh"), pre],
        "sphere translated beforehand",
    );
    assert_same_mesh(&a, &b, 1e-12, "--translate vs translated beforehand");
    let m = &ra["components"][1]["motion"];
    assert_eq!(m["translate"], serde_json::json!(SHIFT));
    assert_eq!(m["angle_deg"], 0.0);
    assert!(
        ra["components"][0]["motion"].is_null(),
        "the box did not move"
    );
    eprintln!(
        "translate: {} cells, {} points, identical to the pre-translated merge",
        a.cells.len(),
        a.points.len()
    );
}

/// (a) A rotation and a translation. The moved overset's octree keeps its own axes while a
/// mesh rotated beforehand gets a new octree aligned with the world's, so D is sampled
/// differently near its boundary (the 2D slat test in tests/motion.rs shows cells that
/// differ there); for this sphere and motion no vertex is near enough for that to matter,
/// and the two merges give the same mesh. Also checked: the walls sit exactly where
/// overmend's transform puts them, and the report gives the resolved pivot.
#[test]
fn rotated_and_translated_overset_merges_like_the_overset_moved_beforehand() {
    let dir = tempfile::tempdir().unwrap();
    let ov_mesh = read_mesh(&sphere("sphere_overset.msh")).unwrap();
    let comp = Component3::prepare(
        ov_mesh.clone(),
        OV,
        &MergeOptions::default().prepare.grid,
        Backend::Cgal,
    )
    .unwrap();
    let rigid = motion().resolve(&comp).unwrap();
    let pre = moved_file(
        &sphere("sphere_overset.msh"),
        &rigid,
        dir.path(),
        "sphere_overset.msh",
    );
    let (a, ra) = merge_and_check_with(&inputs(), &flags(&motion_flags()), "sphere moved");
    let (b, rb) = merge_and_check(&[sphere("box_tet.msh"), pre], "sphere moved beforehand");
    // The report gives the motion with the resolved pivot (the body's centroid).
    let m = &ra["components"][1]["motion"];
    assert_eq!(m["angle_deg"], ANGLE);
    assert_eq!(m["axis"], serde_json::json!(AXIS));
    let pivot = comp.default_pivot();
    assert_eq!(m["pivot"], serde_json::json!(pivot.to_array()));
    assert!(pivot.length() < 1e-3, "sphere centroid {pivot}");
    // Every wall point of the overset, moved by overmend's transform, is an output point.
    let mut out: Vec<[u64; 3]> = a
        .points
        .iter()
        .map(|p| p.to_array().map(f64::to_bits))
        .collect();
    out.sort_unstable();
    for t in comp.wall_triangles() {
        for v in t {
            let p = rigid
                .apply(ov_mesh.points[v as usize])
                .to_array()
                .map(f64::to_bits);
            assert!(
                out.binary_search(&p).is_ok(),
                "moved wall point {v} missing"
            );
        }
    }
    let (x, y) = (a.total_measure(), b.total_measure());
    assert!((x - y).abs() <= 1e-12 * x, "volume {x} vs {y}");
    let step = |r: &serde_json::Value, key: &str| r["steps"][0][key].as_u64().unwrap();
    assert_eq!(
        step(&ra, "boundary_layer_kept"),
        step(&rb, "boundary_layer_kept")
    );
    // Here no mesh vertex lies close enough to D's boundary for the two samplings to
    // disagree: the meshes are the same.
    assert_same_mesh(&a, &b, 1e-12, "rotate+translate vs moved beforehand");
    eprintln!(
        "rotate+translate: {} cells, {} points, the same as the merge of the mesh moved \
         beforehand; overset kept {} vs {}",
        a.cells.len(),
        a.points.len(),
        step(&ra, "overset_kept"),
        step(&rb, "overset_kept")
    );
}

/// The keep flags of the blanking before the clean-up gave way for the fill's quality
/// (removals are recorded in order, the give-way's from its first `FillQuality` one): that
/// feedback follows TetGen's Steiner points, which TetGen places in world coordinates, so
/// only the blanking before it is motion-invariant.
fn before_fill_quality(cut: &overmend::holecut::ComponentCut) -> Vec<bool> {
    let mut keep = cut.keep.clone();
    if let Some(first) = cut
        .removed
        .iter()
        .position(|r| r.reason == overmend::holecut::Reason::FillQuality)
    {
        for r in &cut.removed[first..] {
            keep[r.cell] = true;
        }
    }
    keep
}

/// (a) Every component moved by one rigid motion (common pivot): relative positions are
/// unchanged, so the blanking (before the fill-quality give-way) is the unmoved one exactly
/// (background queries mapped into
/// the moved box's frame as well), and the merge is the unmoved merge, moved.
#[test]
fn moving_every_component_together_moves_the_merge() {
    let common = Motion3 {
        pivot: Some([0.1, 0.2, -0.1]),
        ..motion()
    };
    let mut s = session(None);
    let still = s.merge(None).unwrap();
    s.set_motion(0, common);
    s.set_motion(1, common);
    let moved = s.merge(None).unwrap();
    assert!((0..2).all(|k| s.prepare_count(k) == 1));
    let (a, b) = (&still.steps[0], &moved.steps[0]);
    assert!(
        before_fill_quality(&a.blanked.background) == before_fill_quality(&b.blanked.background),
        "background kept"
    );
    assert!(
        before_fill_quality(&a.blanked.overset) == before_fill_quality(&b.blanked.overset),
        "overset kept"
    );
    let (ra, rb) = (a.cut.region.volume(), b.cut.region.volume());
    assert!((ra - rb).abs() <= 1e-12 * ra, "D {ra} vs {rb}");
    assert_valid(moved.mesh(), "all moved");
    let (x, y) = (still.mesh().total_measure(), moved.mesh().total_measure());
    assert!((x - y).abs() <= 1e-12 * x, "volume {x} vs {y}");
    // Kept cells are the moved input cells: the moved mesh's points hold the unmoved
    // points, moved (to 1e-9; a point on a rounding boundary of that grid may miss).
    let rigid = common.resolve(s.component(0).unwrap()).unwrap();
    let mut pts: Vec<[i64; 3]> = moved
        .mesh()
        .points
        .iter()
        .map(|p| (*p * 1e9).round().to_array().map(|v| v as i64))
        .collect();
    pts.sort_unstable();
    // TetGen places its own (Steiner) points in world coordinates, so the fill may differ
    // by a few points; every other point is found.
    let all = still.mesh().points.len();
    let steiner = still.steps[0].fill.steiner_points;
    let found = still
        .mesh()
        .points
        .iter()
        .filter(|&&p| {
            let q = (rigid.apply(p) * 1e9).round().to_array().map(|v| v as i64);
            pts.binary_search(&q).is_ok()
        })
        .count();
    assert!(
        found + steiner >= all,
        "{found} of {all} points ({steiner} Steiner) moved along"
    );
    let (na, nb) = (still.mesh().cells.len(), moved.mesh().cells.len());
    assert!(na.abs_diff(nb) * 200 <= na, "cells {na} vs {nb}");
    eprintln!(
        "all moved: {found} of {all} points moved along ({steiner} Steiner), cells {na} vs {nb}"
    );
}

fn timed_merge(s: &mut Session3) -> (MergedMany3, f64) {
    let t = Instant::now();
    let m = s.merge(None).unwrap();
    (m, t.elapsed().as_secs_f64())
}

/// (b) A merge after a move reuses every prepare and equals a fresh merge of the moved
/// inputs; moving back gives the unmoved merge again.
#[test]
fn a_merge_after_a_move_reuses_the_prepare_and_equals_a_fresh_merge() {
    let mut s = session(None);
    let (first, t_first) = timed_merge(&mut s);
    assert!(first
        .prepare
        .iter()
        .all(|p| p.source == "prepared" && !p.reused));
    s.set_motion(1, motion());
    let (moved, t_moved) = timed_merge(&mut s);
    for k in 0..2 {
        assert_eq!(s.prepare_count(k), 1, "component {k} prepared once");
        assert_eq!(moved.prepare[k].source, "kept");
        assert!(moved.prepare[k].reused);
        assert_eq!(moved.prepare[k].prepare_seconds, first.prepare[k].seconds);
    }
    let rep = MergeReport3::new(&moved);
    assert_eq!(rep.components[1].prepare.as_ref().unwrap().source, "kept");
    assert_eq!(rep.components[1].motion.unwrap().angle_deg, ANGLE);
    assert!(
        rep.summary().contains("kept from the previous merge"),
        "{}",
        rep.summary()
    );
    assert_eq!(rep.reused, ["box_tet", OV]);
    let saved: f64 = first.prepare.iter().map(|p| p.seconds).sum();
    assert!((rep.time_saved_seconds - saved).abs() <= 1e-12 * saved.max(1.0));

    let mut fresh = session(Some(motion()));
    let (f, t_fresh) = timed_merge(&mut fresh);
    assert!(f.prepare.iter().all(|p| p.source == "prepared"));
    assert!(
        moved.mesh() == f.mesh(),
        "re-merge vs fresh merge of the moved inputs"
    );
    assert!(moved.steps[0].blanked.overset.keep == f.steps[0].blanked.overset.keep);
    // The same motion through the command line, with every check of a 3D merge.
    let (cli, _) = merge_and_check_with(&inputs(), &flags(&motion_flags()), "moved (CLI)");
    assert_same_mesh(&cli, moved.mesh(), 0.0, "CLI vs session");

    s.set_motion(1, Motion3::default());
    let back = s.merge(None).unwrap();
    assert!((0..2).all(|k| s.prepare_count(k) == 1));
    assert!(back.mesh() == first.mesh(), "moved back");
    let prep: f64 = first.prepare.iter().map(|p| p.seconds).sum();
    eprintln!(
        "merge: first {t_first:.3} s (prepare {prep:.3} s), after the move {t_moved:.3} s \
         (no prepare), fresh with the motion {t_fresh:.3} s"
    );
}

/// A refused motion (the overset moved out of the background, a zero axis) leaves the
/// session as it was: the next merge, with a good motion, still reuses every prepare.
#[test]
fn a_refused_motion_leaves_the_session_ready_for_the_next_one() {
    let mut s = session(None);
    let first = s.merge(None).unwrap();
    s.set_motion(
        1,
        Motion3 {
            translate: [1.5, 0.0, 0.0],
            ..Motion3::default()
        },
    );
    let e = s.merge(None).unwrap_err().to_string();
    assert!(
        e.contains("sticks out of the far field of 'box_tet'"),
        "{e}"
    );
    s.set_motion(
        1,
        Motion3 {
            axis: [0.0; 3],
            angle_deg: 5.0,
            ..Motion3::default()
        },
    );
    let e = s.merge(None).unwrap_err().to_string();
    assert!(
        e.contains("motion of 'sphere_overset'") && e.contains("zero length"),
        "{e}"
    );
    s.set_motion(1, Motion3::default());
    let again = s.merge(None).unwrap();
    assert!((0..2).all(|k| s.prepare_count(k) == 1));
    assert!(again.mesh() == first.mesh());
}

/// Runs `overmend merge` on the sphere inputs with `extra` flags; returns the output's bytes
/// and the report.
fn cli(dir: &Path, tag: &str, extra: &[String]) -> (Vec<u8>, serde_json::Value) {
    let out = dir.join(format!("{tag}.msh"));
    let rep = dir.join(format!("{tag}.json"));
    let mut args: Vec<String> = vec!["merge".into()];
    args.extend(inputs().iter().map(|p| p.display().to_string()));
    args.extend([
        "-o".into(),
        out.display().to_string(),
        "--report".into(),
        rep.display().to_string(),
        "--quiet".into(),
    ]);
    args.extend(extra.iter().cloned());
    let (code, _, err) = run_overmend(&args);
    assert_eq!(code, Some(0), "{tag}: {err}");
    let j = serde_json::from_str(&std::fs::read_to_string(&rep).unwrap()).unwrap();
    (std::fs::read(&out).unwrap(), j)
}

fn cache_outcomes(r: &serde_json::Value) -> Vec<String> {
    r["components"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["prepare"]["cache"].as_str().unwrap_or("none").to_string())
        .collect()
}

fn files_with(dir: &Path, ext: &str) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == ext))
        .collect();
    v.sort();
    v
}

/// (c) `--cache`: the second run reads both prepared components back and writes the same
/// bytes; another motion hits too and equals an uncached run; 2D and 3D entries live apart
/// and one is never read as the other.
#[test]
fn cache_hits_on_the_second_run_and_gives_the_same_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let cache = dir.path().join("cache");
    let with_cache = |m: Vec<String>| {
        let mut v = m;
        v.extend(["--cache".to_string(), cache.display().to_string()]);
        v
    };
    let (b1, r1) = cli(dir.path(), "run1", &with_cache(motion_flags()));
    assert_eq!(cache_outcomes(&r1), ["miss", "miss"]);
    let entries = files_with(&cache, "prep3");
    assert_eq!(entries.len(), 2, "one .prep3 entry per component");
    let (b2, r2) = cli(dir.path(), "run2", &with_cache(motion_flags()));
    assert_eq!(cache_outcomes(&r2), ["hit", "hit"]);
    assert!(r2["components"]
        .as_array()
        .unwrap()
        .iter()
        .all(|c| c["prepare"]["source"] == "cache" && c["prepare"]["reused"] == true));
    assert!(b1 == b2, "cached run writes other bytes");
    assert_eq!(r2["reused"], serde_json::json!(["box_tet", OV]));
    // Another motion, from the cache, against an uncached merge with it.
    let other = vec![
        "--rotate".to_string(),
        OV.into(),
        "0".into(),
        "1".into(),
        "0".into(),
        "-20".into(),
        "--pivot3".into(),
        OV.into(),
        "0.2".into(),
        "0".into(),
        "0".into(),
    ];
    let (b3, r3) = cli(dir.path(), "run3", &with_cache(other.clone()));
    assert_eq!(cache_outcomes(&r3), ["hit", "hit"]);
    assert_eq!(
        r3["components"][1]["motion"]["pivot"],
        serde_json::json!([0.2, 0.0, 0.0])
    );
    let (b4, r4) = cli(dir.path(), "run4", &other);
    assert_eq!(cache_outcomes(&r4), ["none", "none"]);
    assert!(b3 == b4, "cached and uncached merges of one motion differ");

    // A 2D merge in the same folder adds its own entries and reads none of the 3D ones.
    let naca = [
        fixture("naca0012/naca0012_background.msh"),
        fixture("naca0012/naca0012_nearbody.msh"),
    ];
    let run2d = |tag: &str| {
        let out = dir.path().join(format!("{tag}.msh"));
        let rep = dir.path().join(format!("{tag}.json"));
        let (code, _, err) = run_overmend([
            "merge",
            naca[0].to_str().unwrap(),
            naca[1].to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--report",
            rep.to_str().unwrap(),
            "--cache",
            cache.to_str().unwrap(),
            "--quiet",
        ]);
        assert_eq!(code, Some(0), "{tag}: {err}");
        let j: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&rep).unwrap()).unwrap();
        let c: Vec<String> = j["components"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| c["prepare"]["cache"].as_str().unwrap().to_string())
            .collect();
        (std::fs::read(&out).unwrap(), c)
    };
    let (n1, c1) = run2d("naca1");
    assert_eq!(c1, ["miss", "miss"]);
    let entries2d = files_with(&cache, "prep");
    assert_eq!(entries2d.len(), 2);
    assert_eq!(files_with(&cache, "prep3"), entries, "3D entries untouched");
    // A 2D entry's bytes where a 3D entry is expected: not read as 3D ("stale"), recomputed,
    // the output unchanged; and the other way round.
    let bytes3 = std::fs::read(&entries[0]).unwrap();
    let bytes2 = std::fs::read(&entries2d[0]).unwrap();
    for e in &entries {
        std::fs::write(e, &bytes2).unwrap();
    }
    let (b5, r5) = cli(dir.path(), "run5", &with_cache(motion_flags()));
    assert_eq!(cache_outcomes(&r5), ["stale", "stale"]);
    assert!(b5 == b1, "a recomputed entry changes the output");
    for e in &entries2d {
        std::fs::write(e, &bytes3).unwrap();
    }
    let (n2, c2) = run2d("naca2");
    assert_eq!(c2, ["stale", "stale"]);
    assert!(n1 == n2);
    // The 3D entries were rewritten by run5 and hit again.
    let (b6, r6) = cli(dir.path(), "run6", &with_cache(motion_flags()));
    assert_eq!(cache_outcomes(&r6), ["hit", "hit"]);
    assert!(b6 == b1);
}

/// A merge expected to fail: exit code 2, `expect` in the message, no output written.
fn refused(inputs: &[PathBuf], extra: &[&str], expect: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("merged.msh");
    let mut args: Vec<String> = vec!["merge".into()];
    args.extend(inputs.iter().map(|p| p.display().to_string()));
    args.extend(["-o".into(), out.display().to_string()]);
    args.extend(extra.iter().map(|s| s.to_string()));
    let (code, _, err) = run_overmend(&args);
    assert_eq!(code, Some(2), "{extra:?}: {err}");
    for e in expect {
        assert!(err.contains(e), "{extra:?}: expected '{e}' in: {err}");
    }
    assert!(!out.exists(), "{extra:?}: no output on failure");
}

/// (d) Bad motion input: named errors, exit code 2, no output.
#[test]
fn bad_motions_are_refused_with_named_errors() {
    let sph = inputs();
    refused(
        &sph,
        &["--translate", OV, "nan", "0", "0"],
        &["--translate sphere_overset", "'nan' is not a finite number"],
    );
    refused(
        &sph,
        &["--rotate", OV, "1", "inf", "0", "10"],
        &["--rotate sphere_overset", "'inf' is not a finite number"],
    );
    refused(
        &sph,
        &["--rotate", OV, "0", "0", "0", "30"],
        &["--rotate sphere_overset", "axis (0, 0, 0) has zero length"],
    );
    refused(&sph, &["--translate", "nosuch", "0", "0", "0"], &["nosuch"]);
    // The 2D forms on a 3D case name the 3D options, and the other way round.
    refused(
        &sph,
        &["--move", OV, "0.1", "0", "5"],
        &[
            "is the 2D motion",
            "--translate COMPONENT DX DY DZ",
            "--rotate",
        ],
    );
    refused(
        &sph,
        &["--pivot", OV, "0", "0"],
        &["is the 2D pivot", "--pivot3 COMPONENT X Y Z"],
    );
    let naca = [
        fixture("naca0012/naca0012_background.msh"),
        fixture("naca0012/naca0012_nearbody.msh"),
    ];
    refused(
        &naca,
        &["--translate", "naca0012_nearbody", "0", "0", "0"],
        &[
            "--translate moves a 3D mesh",
            "--move COMPONENT DX DY ANGLE",
        ],
    );
    refused(
        &naca,
        &["--pivot3", "naca0012_nearbody", "0", "0", "0"],
        &["--pivot3", "--pivot COMPONENT X Y"],
    );
    // The background moved away, so the overset sticks out of it (background queries are
    // mapped into the moved background's frame).
    refused(
        &sph,
        &["--translate", "box_tet", "1.5", "0", "0"],
        &[
            "sticks out of the far field of 'box_tet'",
            "after the components' motions",
        ],
    );
    // A rotation about a far pivot swings the overset out.
    refused(
        &sph,
        &[
            "--rotate", OV, "0", "0", "1", "90", "--pivot3", OV, "1.5", "0", "0",
        ],
        &["'sphere_overset' sticks out"],
    );
}

/// Writes a two-component case (box and sphere) whose sphere has `motion`.
fn case_with(dir: &Path, motion: &str, bg: &str, ov: &str) -> PathBuf {
    let p = dir.join("case.toml");
    std::fs::write(
        &p,
        format!(
            "[[component]]\nmesh = \"{bg}\"\n\n[[component]]\nmesh = \"{ov}\"\npriority = \
             1\nmotion = {motion}\n"
        ),
    )
    .unwrap();
    p
}

fn run_case(case: &Path, out: &Path) -> (Option<i32>, String) {
    let (code, _, err) = run_overmend([
        "merge",
        "--case",
        case.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    (code, err)
}

/// Case files: the 3D motion keys give the CLI flags' merge; wrong dimensions, lengths and
/// mixtures name the key; a zero axis or a non-finite number is refused.
#[test]
fn case_file_motions_in_3d() {
    let dir = tempfile::tempdir().unwrap();
    let (bg, ov) = (
        sphere("box_tet.msh").display().to_string(),
        sphere("sphere_overset.msh").display().to_string(),
    );
    let out = dir.path().join("case.msh");
    let case = case_with(
        dir.path(),
        &format!("{{ translate = {SHIFT:?}, axis = {AXIS:?}, angle = {ANGLE:?} }}"),
        &bg,
        &ov,
    );
    let (code, err) = run_case(&case, &out);
    assert_eq!(code, Some(0), "{err}");
    let (flags_out, _) = cli(dir.path(), "flags", &motion_flags());
    assert!(std::fs::read(&out).unwrap() == flags_out, "case vs flags");

    let bad = |motion: &str, bg: &str, ov: &str, expect: &[&str]| {
        let out = dir.path().join("bad.msh");
        let case = case_with(dir.path(), motion, bg, ov);
        let (code, err) = run_case(&case, &out);
        assert_eq!(code, Some(2), "{motion}: {err}");
        for e in expect {
            assert!(err.contains(e), "{motion}: expected '{e}' in: {err}");
        }
        assert!(!out.exists());
    };
    bad(
        "{ dx = 0.1 }",
        &bg,
        &ov,
        &["is a 3D mesh", "2D keys", "translate = [dx, dy, dz]"],
    );
    bad(
        "{ angle = 5.0, pivot = [0.0, 0.0] }",
        &bg,
        &ov,
        &["is a 3D mesh", "axis = [ax, ay, az]"],
    );
    bad(
        "{ translate = [0.1, 0.2] }",
        &bg,
        &ov,
        &["motion key `translate` has 2 value(s); it takes 3"],
    );
    bad(
        "{ translate = [0.1, 0.0, 0.0], dx = 0.1 }",
        &bg,
        &ov,
        &["mixes 2D keys (dx)", "3D keys (translate)"],
    );
    bad(
        "{ pivot = [0.0, 0.0, 0.0, 1.0] }",
        &bg,
        &ov,
        &["motion key `pivot` has 4 value(s)"],
    );
    bad(
        "{ axis = [0.0, 0.0, 0.0], angle = 10.0 }",
        &bg,
        &ov,
        &["motion of 'sphere_overset'", "has zero length"],
    );
    bad(
        "{ translate = [nan, 0.0, 0.0] }",
        &bg,
        &ov,
        &["motion of 'sphere_overset'", "must be finite"],
    );
    bad(
        "{ translate = [0.0, 0.0, 0.0], angle = 3.0 }",
        &bg,
        &ov,
        &["`angle` of a 3D motion needs `axis"],
    );
    let (nbg, nov) = (
        fixture("naca0012/naca0012_background.msh")
            .display()
            .to_string(),
        fixture("naca0012/naca0012_nearbody.msh")
            .display()
            .to_string(),
    );
    bad(
        "{ translate = [0.1, 0.0, 0.0] }",
        &nbg,
        &nov,
        &["is a 2D mesh", "3D keys", "dx = .., dy = .."],
    );
}

/// The transform: round trips, keeps lengths, turns right-handed about the axis, exact for
/// no rotation; the default pivot is the bodies' volume centroid.
#[test]
fn rigid3_round_trips_keeps_lengths_and_turns_right_handed() {
    let mut rng = ChaCha8Rng::seed_from_u64(10);
    let mut v = || {
        DVec3::new(
            rng.gen_range(-2.0..2.0),
            rng.gen_range(-2.0..2.0),
            rng.gen_range(-2.0..2.0),
        )
    };
    for _ in 0..200 {
        let (axis, pivot, shift, p, q) = (v(), v(), v(), v(), v());
        let angle = 90.0 * p.x;
        let r = Rigid3::new(axis, angle, pivot, shift).unwrap();
        assert!((r.inverse_apply(r.apply(p)) - p).length() < 1e-14);
        assert!((r.apply(r.inverse_apply(p)) - p).length() < 1e-14);
        let (d0, d1) = ((q - p).length(), (r.apply(q) - r.apply(p)).length());
        assert!((d0 - d1).abs() < 1e-14);
        // Points on the axis through the pivot only translate.
        let on = pivot + axis * q.x;
        assert!((r.apply(on) - (on + shift)).length() < 1e-13);
        // Right-handed: (axis, u, R u - u) has the sign of the angle for u ⟂ axis.
        let u = axis.any_orthonormal_vector();
        let turned = r.apply(pivot + u) - shift - pivot;
        assert!(axis.dot(u.cross(turned)) * angle >= 0.0);
        // A reflection-free rotation: determinant +1.
        assert!((r.rotation().determinant() - 1.0).abs() < 1e-14);
    }
    let z90 = Rigid3::new(DVec3::Z * 3.0, 90.0, DVec3::ZERO, DVec3::ZERO).unwrap();
    assert!((z90.apply(DVec3::X) - DVec3::Y).length() < 1e-15);
    let t = Rigid3::new(DVec3::ZERO, 0.0, DVec3::ONE, DVec3::new(0.1, 0.2, 0.3)).unwrap();
    let p = DVec3::new(0.7, -0.3, 1.1);
    assert_eq!(t.apply(p), p + DVec3::new(0.1, 0.2, 0.3), "one addition");
    assert!(Rigid3::new(DVec3::ZERO, 10.0, DVec3::ZERO, DVec3::ZERO).is_err());
    assert!(Rigid3::new(DVec3::X, f64::NAN, DVec3::ZERO, DVec3::ZERO).is_err());

    // Default pivots: the second sphere's body is centred at (0.9, 0, 0); a background
    // without walls turns about its domain's centroid (the box's centre).
    let opts = MergeOptions::default().prepare.grid;
    let s2 = Component3::prepare(
        read_mesh(&sphere("sphere2_overset.msh")).unwrap(),
        "s2",
        &opts,
        Backend::Cgal,
    )
    .unwrap();
    let c = s2.default_pivot();
    assert!((c - DVec3::new(0.9, 0.0, 0.0)).length() < 1e-3, "{c}");
    let bx = Component3::prepare(
        read_mesh(&sphere("box_tet.msh")).unwrap(),
        "box",
        &opts,
        Backend::Cgal,
    )
    .unwrap();
    assert!(
        bx.default_pivot().length() < 1e-12,
        "{}",
        bx.default_pivot()
    );
    // A rotation about the default pivot keeps the body's centroid in place.
    let m = Motion3 {
        axis: [0.0, 1.0, 0.0],
        angle_deg: 40.0,
        ..Motion3::default()
    };
    let r = m.resolve(&s2).unwrap();
    assert!((r.apply(c) - c).length() < 1e-14);
    let bad = Motion3 {
        translate: [f64::INFINITY, 0.0, 0.0],
        ..Motion3::default()
    };
    let e = bad.resolve(&s2).unwrap_err().to_string();
    assert!(e.contains("motion of 's2'") && e.contains("finite"), "{e}");
}
