//! Reuse when a component moves (issue 4 item 4): every component is prepared once in its
//! own frame; a rigid motion is applied when the prepared work is used. The 30P30N slat
//! rotated about its trailing edge is re-merged from kept work (no prepare redone) and the
//! result is checked like every merge (validity, area identity globally and per domain,
//! walls, checkMesh) and against fresh merges; prepared work survives across processes in
//! the `--cache` folder.
#![cfg(feature = "cgal")]

mod common;
#[path = "common/merge_checks.rs"]
mod merge_checks;

use std::path::{Path, PathBuf};
use std::process::Command;

use glam::DVec2;
use overmend::component::{transform_mesh, Component, Motion, PrepareOptions, Rigid};
use overmend::io::read_mesh;
use overmend::kernels::Backend;
use overmend::merge::{MergeOptions, MergeReport, MergedMany, Session};
use overmend::mesh::Mesh;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use common::{assert_valid, fixture};
use merge_checks::{assert_boundary_layers_kept, check_merged};

const ELEMENTS: [&str; 4] = ["background", "main", "slat", "flap"];
const SLAT: usize = 2;
const ANGLE: f64 = 4.0;

fn path(e: &str) -> PathBuf {
    fixture(&format!("30p30n/elements/30p30n_{e}.msh"))
}

fn inputs() -> (Vec<String>, Vec<Mesh>) {
    let names = ELEMENTS.iter().map(|e| format!("30p30n_{e}")).collect();
    let meshes = ELEMENTS
        .iter()
        .map(|e| read_mesh(&path(e)).unwrap())
        .collect();
    (names, meshes)
}

fn session(names: &[String], meshes: &[Mesh]) -> Session {
    let mut s = Session::new(MergeOptions::default());
    for (n, m) in names.iter().zip(meshes) {
        s.add(n.clone(), m.clone());
    }
    s
}

/// The slat's trailing edge: its wall point furthest downstream (largest x), own frame.
fn trailing_edge(slat: &Component) -> DVec2 {
    assert_eq!(slat.walls.len(), 1);
    slat.walls[0]
        .points
        .iter()
        .copied()
        .max_by(|a, b| a.x.total_cmp(&b.x))
        .unwrap()
}

fn slat_motion(te: DVec2) -> Motion {
    Motion {
        dx: 0.0,
        dy: 0.0,
        angle_deg: ANGLE,
        pivot: Some(te.to_array()),
    }
}

/// Two merges are the same: same output mesh (points, cells, markers, fields exactly), the
/// same kept sets at every step, and the same areas to 1e-12.
fn assert_same(a: &MergedMany, b: &MergedMany, what: &str) {
    assert_eq!(a.steps.len(), b.steps.len());
    for (k, (sa, sb)) in a.steps.iter().zip(&b.steps).enumerate() {
        let (ba, bb) = (&sa.outcome.blanked, &sb.outcome.blanked);
        assert!(
            ba.background.keep == bb.background.keep && ba.overset.keep == bb.overset.keep,
            "{what}: step {}: kept sets differ",
            k + 1
        );
        let (x, y) = (sa.mesh().total_measure(), sb.mesh().total_measure());
        assert!((x - y).abs() <= 1e-12 * x, "{what}: step {}: area", k + 1);
    }
    assert_eq!(a.mesh().cells, b.mesh().cells, "{what}: cells");
    assert!(a.mesh() == b.mesh(), "{what}: meshes differ");
}

#[test]
fn slat_rotated_about_its_trailing_edge_is_re_merged_from_kept_work() {
    let (names, meshes) = inputs();
    let mut s = session(&names, &meshes);
    let first = s.merge().unwrap();
    assert!(first
        .prepare
        .iter()
        .all(|p| p.source == "prepared" && !p.reused));
    let te = trailing_edge(s.component(SLAT).unwrap());

    s.set_motion(SLAT, slat_motion(te));
    let moved = s.merge().unwrap();
    // Nothing was prepared again: every component's work was kept.
    for k in 0..ELEMENTS.len() {
        assert_eq!(s.prepare_count(k), 1, "{}: prepared once", names[k]);
        assert_eq!(moved.prepare[k].source, "kept");
        assert!(moved.prepare[k].reused);
        assert_eq!(moved.prepare[k].prepare_seconds, first.prepare[k].seconds);
    }
    let rep = MergeReport::new(&moved);
    assert_eq!(rep.reused, names);
    let saved: f64 = first.prepare.iter().map(|p| p.seconds).sum();
    assert!((rep.time_saved_seconds - saved).abs() <= 1e-12 * saved.max(1.0));
    let m = rep.components[SLAT]
        .motion
        .as_ref()
        .expect("the slat moved");
    assert_eq!((m.angle_deg, m.pivot), (ANGLE, te.to_array()));
    assert!(rep.components.iter().filter(|c| c.motion.is_some()).count() == 1);
    assert!(rep.summary().contains("4 reused"), "{}", rep.summary());

    // The moved slat really moved: its trailing edge stayed, its leading edge turned by 4°.
    let rigid = slat_motion(te).resolve(s.component(SLAT).unwrap()).unwrap();
    assert!((rigid.apply(te) - te).length() < 1e-15);
    let le = meshes[SLAT]
        .points
        .iter()
        .map(|p| p.truncate())
        .min_by(|a, b| a.x.total_cmp(&b.x))
        .unwrap();
    let turned = (le - te).angle_to(rigid.apply(le) - te).to_degrees();
    assert!((turned - ANGLE).abs() < 1e-9, "turned {turned}°");

    // The full check on the inputs as placed (the slat moved by overmend's own transform).
    let mut placed = meshes.clone();
    placed[SLAT] = transform_mesh(&meshes[SLAT], &rigid);
    assert_valid(&placed[SLAT], "moved slat");
    let fresh_moved_input = placed[SLAT].clone();
    let r = check_merged("30p30n, slat +4°", &names, &placed, moved);
    assert_boundary_layers_kept(&r, "30p30n, slat +4°", &[1, 2, 3]);
    let moved = r.merged;

    // A fresh session given the same motion before its first merge: the same result.
    let mut fresh = session(&names, &meshes);
    fresh.set_motion(SLAT, slat_motion(te));
    let f = fresh.merge().unwrap();
    assert!(f.prepare.iter().all(|p| p.source == "prepared"));
    assert_same(&moved, &f, "re-merge vs fresh merge with the motion");

    // Moving back re-merges to the unmoved result, again without a prepare.
    s.set_motion(SLAT, Motion::default());
    let back = s.merge().unwrap();
    assert!((0..4).all(|k| s.prepare_count(k) == 1));
    assert_same(&first, &back, "moved back");

    // A fresh merge of the slat mesh moved beforehand (prepared in the moved coordinates):
    // its auxiliary quadtree is axis-aligned in the world frame, not in the slat's, so
    // region D is sampled differently and cells near the interface may differ; the walls,
    // every boundary-layer quad and the area identity are the same, and the kept sets agree
    // on all but a thin band.
    let mut pre = placed.clone();
    pre[SLAT] = fresh_moved_input;
    let mut s2 = session(&names, &pre);
    let g = s2.merge().unwrap();
    let r2 = check_merged("30p30n, slat moved beforehand", &names, &pre, g);
    assert_boundary_layers_kept(&r2, "30p30n, slat moved beforehand", &[1, 2, 3]);
    let (a, b) = (
        moved.mesh().total_measure(),
        r2.merged.mesh().total_measure(),
    );
    assert!((a - b).abs() <= 1e-12 * a, "areas {a} vs {b}");
    let (ka, kb) = (
        &moved.steps[1].outcome.blanked,
        &r2.merged.steps[1].outcome.blanked,
    );
    let differ = ka
        .overset
        .keep
        .iter()
        .zip(&kb.overset.keep)
        .filter(|(x, y)| x != y)
        .count();
    let n = ka.overset.keep.len();
    assert!(
        differ * 50 <= n,
        "slat cells kept differently: {differ} of {n}"
    );
    assert_eq!(r.quads_kept, r2.quads_kept, "boundary-layer quads kept");
}

#[test]
fn moving_every_component_together_moves_the_merge() {
    // All components moved by one rigid motion: relative positions are unchanged, so the
    // merge is the unmoved one, moved (each query is mapped back into its own frame).
    let (names, meshes) = inputs();
    let (names, meshes) = (names[..3].to_vec(), meshes[..3].to_vec());
    let mut s = session(&names, &meshes);
    let still = s.merge().unwrap();
    let motion = Motion {
        dx: 0.25,
        dy: -0.125,
        angle_deg: 30.0,
        pivot: Some([0.1, 0.05]),
    };
    for k in 0..3 {
        s.set_motion(k, motion);
    }
    let moved = s.merge().unwrap();
    let rigid = motion.resolve(s.component(0).unwrap()).unwrap();
    for (k, (a, b)) in still.steps.iter().zip(&moved.steps).enumerate() {
        let (ba, bb) = (&a.outcome.blanked, &b.outcome.blanked);
        let diff = |x: &[bool], y: &[bool]| {
            assert_eq!(x.len(), y.len());
            x.iter().zip(y).filter(|(p, q)| p != q).count()
        };
        let db = diff(&ba.background.keep, &bb.background.keep);
        let dov = diff(&ba.overset.keep, &bb.overset.keep);
        eprintln!(
            "step {}: kept sets differ in {db} background, {dov} overset cells",
            k + 1
        );
        if k == 0 {
            // Step 1 sees only the inputs: identical up to rounding of the mapped queries.
            assert_eq!((db, dov), (0, 0), "step 1: kept sets differ");
        } else {
            // Later backgrounds hold earlier fill, whose Steiner points the CDT places in
            // world coordinates: the last bits differ, so allow a few cells.
            assert!(db * 200 <= ba.background.keep.len() && dov * 200 <= ba.overset.keep.len());
        }
        let (ra, rb) = (a.cut.region.area(), b.cut.region.area());
        assert!(
            (ra - rb).abs() <= 1e-9 * ra,
            "step {}: region D {ra} vs {rb}",
            k + 1
        );
    }
    let (out_a, out_b) = (still.mesh(), moved.mesh());
    assert_valid(out_b, "all moved");
    let kept_pts = out_a.points.len().min(out_b.points.len());
    // Kept cells are exact copies of moved input cells; their points match the unmoved ones
    // moved (the fill may place Steiner points differently at the last bit, so only count).
    let close = (0..kept_pts)
        .filter(|&i| {
            (rigid.apply(out_a.points[i].truncate()) - out_b.points[i].truncate()).length() < 1e-12
        })
        .count();
    assert!(
        close * 10 >= kept_pts * 9,
        "{close} of {kept_pts} points moved along"
    );
    let (x, y) = (out_a.total_measure(), out_b.total_measure());
    assert!((x - y).abs() <= 1e-12 * x);
}

#[test]
fn rigid_motion_round_trips_and_keeps_lengths() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    for _ in 0..200 {
        let angle = rng.gen_range(-180.0..180.0);
        let pivot = DVec2::new(rng.gen_range(-5.0..5.0), rng.gen_range(-5.0..5.0));
        let shift = DVec2::new(rng.gen_range(-5.0..5.0), rng.gen_range(-5.0..5.0));
        let r = Rigid::new(angle, pivot, shift);
        let p = DVec2::new(rng.gen_range(-5.0..5.0), rng.gen_range(-5.0..5.0));
        let q = DVec2::new(rng.gen_range(-5.0..5.0), rng.gen_range(-5.0..5.0));
        assert!((r.inverse_apply(r.apply(p)) - p).length() < 1e-13);
        assert!(((r.apply(p) - r.apply(q)).length() - (p - q).length()).abs() < 1e-13);
        // Counter-clockwise by `angle` degrees.
        let turned = (q - p).angle_to(r.apply(q) - r.apply(p)).to_degrees();
        assert!((turned - angle).abs() < 1e-9 || (turned - angle).abs() > 359.999);
        assert!((r.apply(pivot) - (pivot + shift)).length() < 1e-13);
    }
    // No rotation: exactly one addition.
    let t = Rigid::new(0.0, DVec2::new(3.0, 4.0), DVec2::new(0.1, 0.2));
    let p = DVec2::new(0.3, 0.7);
    assert_eq!(t.apply(p), p + DVec2::new(0.1, 0.2));
    assert!(Rigid::IDENTITY.is_identity() && !t.is_identity());
}

#[test]
fn default_pivot_is_the_centroid_of_the_body() {
    // The cylinder's wall is a circle: its centroid is the mean of its (evenly spaced) points.
    let mesh = read_mesh(&fixture("openfoam/cylinder/cylinder_nearbody.vtk")).unwrap();
    let c = Component::prepare(mesh, "cyl", &PrepareOptions::default(), Backend::Cgal).unwrap();
    let w = &c.walls[0].points;
    let mean = w.iter().copied().sum::<DVec2>() / w.len() as f64;
    let r = w.iter().map(|p| (*p - mean).length()).fold(0.0, f64::max);
    assert!(
        (c.default_pivot() - mean).length() < 1e-6 * r,
        "{:?} vs {mean:?}",
        c.default_pivot()
    );
    // A rotation with the default pivot keeps the body where it is.
    let m = Motion {
        angle_deg: 10.0,
        ..Motion::default()
    };
    let rigid = m.resolve(&c).unwrap();
    assert!((rigid.apply(c.default_pivot()) - c.default_pivot()).length() < 1e-15);
    // Non-finite numbers are refused.
    let bad = Motion {
        dx: f64::NAN,
        ..Motion::default()
    };
    assert!(bad.resolve(&c).unwrap_err().to_string().contains("finite"));
}

#[test]
fn session_finds_components_by_name_or_index() {
    let (names, meshes) = inputs();
    let s = session(&names, &meshes);
    assert_eq!(s.find("30p30n_slat").unwrap(), 2);
    assert_eq!(s.find("3").unwrap(), 3);
    let e = s.find("slat").unwrap_err().to_string();
    assert!(e.contains("'slat'") && e.contains("30p30n_main"), "{e}");
    assert!(s.find("4").is_err());
}

#[test]
fn prepared_work_is_kept_in_the_cache_folder_across_sessions() {
    let dir = tempfile::tempdir().unwrap();
    let (names, meshes) = inputs();
    let cached = |names: &[String], meshes: &[Mesh]| {
        let mut s = session(names, meshes).with_cache(dir.path());
        let m = s.merge().unwrap();
        (s, m)
    };
    let (s1, m1) = cached(&names, &meshes);
    assert!(m1
        .prepare
        .iter()
        .all(|p| p.cache == Some("miss") && !p.reused));
    let entries = || -> Vec<PathBuf> {
        let mut v: Vec<PathBuf> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        v.sort();
        v
    };
    assert_eq!(entries().len(), 4, "one entry per component");
    assert!((0..4).all(|k| s1.prepare_count(k) == 1));

    // A new session (as a new process would) reads every component back: no prepare.
    let (s2, m2) = cached(&names, &meshes);
    for k in 0..4 {
        assert_eq!(s2.prepare_count(k), 0);
        assert_eq!(m2.prepare[k].source, "cache");
        assert!(m2.prepare[k].reused);
    }
    assert_same(&m1, &m2, "from the cache");

    // A corrupt entry is recomputed silently, overwritten, and read back next time.
    let victim = entries()[1].clone();
    let bytes = std::fs::read(&victim).unwrap();
    std::fs::write(&victim, &bytes[..bytes.len() / 3]).unwrap();
    let (s3, m3) = cached(&names, &meshes);
    let stale: Vec<usize> = (0..4)
        .filter(|&k| m3.prepare[k].cache == Some("stale"))
        .collect();
    assert_eq!(stale.len(), 1, "{:?}", m3.prepare);
    assert_eq!(s3.prepare_count(stale[0]), 1);
    assert_same(&m1, &m3, "after a corrupt entry");
    assert_eq!(std::fs::read(&victim).unwrap().len(), bytes.len());
    let (_, m4) = cached(&names, &meshes);
    assert!(m4.prepare.iter().all(|p| p.cache == Some("hit")));

    // Other prepare options are another key: a miss, not a stale hit.
    let mut s5 = session(&names[..2], &meshes[..2]).with_cache(dir.path());
    s5.options_mut().prepare.grid.medial = false;
    let m5 = s5.merge().unwrap();
    assert!(m5.prepare.iter().all(|p| p.cache == Some("miss")));
}

fn overmend(args: &[&str], extra: &[&Path]) -> (bool, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_overmend"))
        .arg("merge")
        .args(ELEMENTS.iter().map(|e| path(e)))
        .args(args)
        .args(extra)
        .output()
        .unwrap();
    (
        o.status.success(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

#[test]
fn cli_moves_a_component_and_reuses_the_cache_between_runs() {
    let dir = tempfile::tempdir().unwrap();
    let cache = dir.path().join("cache");
    let d = |n: &str| dir.path().join(n);
    let c = cache.to_str().unwrap();
    let run = |angle: &str, out: &str, report: &str| {
        let (ok, err) = overmend(
            &[
                "--cache",
                c,
                "--move",
                "30p30n_slat",
                "0",
                "0",
                angle,
                "--pivot",
                "2",
                "0.0086127498",
                "0.0023239582",
                "-o",
                d(out).to_str().unwrap(),
                "--report",
                d(report).to_str().unwrap(),
            ],
            &[],
        );
        assert!(ok, "{err}");
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(d(report)).unwrap()).unwrap();
        (json, err)
    };
    let (j1, _) = run("3", "a.msh", "a.json");
    let (j2, err2) = run("-3", "b.msh", "b.json");
    for k in 0..4 {
        assert_eq!(j1["components"][k]["prepare"]["source"], "prepared");
        assert_eq!(j2["components"][k]["prepare"]["source"], "cache");
        assert_eq!(j2["components"][k]["prepare"]["reused"], true);
    }
    assert_eq!(j2["reused"].as_array().unwrap().len(), 4);
    assert_eq!(j2["components"][2]["motion"]["angle_deg"], -3.0);
    assert!(j2["components"][1]["motion"].is_null());
    assert!(
        err2.contains("from the cache") && err2.contains("moved: 30p30n_slat"),
        "{err2}"
    );
    for f in ["a.msh", "b.msh"] {
        assert_valid(&read_mesh(&d(f)).unwrap(), f);
    }
    // Bad motions name the problem.
    let out = d("c.msh");
    let (ok, err) = overmend(&["--move", "slat", "0", "0", "3", "-o"], &[&out]);
    assert!(!ok && err.contains("no component 'slat'"), "{err}");
    let (ok, err) = overmend(&["--move", "2", "0", "x", "3", "-o"], &[&out]);
    assert!(!ok && err.contains("'x' is not a finite number"), "{err}");
    // A slat moved into the main element is refused (walls cross), naming both.
    let (ok, err) = overmend(&["--move", "30p30n_slat", "0.05", "0", "0", "-o"], &[&out]);
    assert!(
        !ok && err.contains("30p30n_slat") && err.contains("cross"),
        "{err}"
    );
}

#[test]
fn a_refused_move_leaves_the_session_ready_for_the_next_one() {
    let (names, meshes) = inputs();
    let mut s = session(&names[..3], &meshes[..3]);
    // The slat pushed into the main element: its wall crosses the main's.
    s.set_motion(
        SLAT,
        Motion {
            dx: 0.05,
            ..Motion::default()
        },
    );
    let e = s.merge().unwrap_err().to_string();
    assert!(e.contains("30p30n_slat") && e.contains("cross"), "{e}");
    // Back in place: merges, from the work prepared by the refused merge.
    s.set_motion(SLAT, Motion::default());
    let m = s.merge().unwrap();
    assert!(m.prepare.iter().all(|p| p.source == "kept"));
    assert!((0..3).all(|k| s.prepare_count(k) == 1));
    assert_valid(m.mesh(), "after a refused move");
}

/// Step reuse (issue 14): with `with_step_reuse`, moving the slat (step 2 of 3) re-merges
/// from step 2 on and takes step 1 as it was; the result is the fresh merge's exactly.
/// Moving the flap (the last step) keeps steps 1 and 2; moving the background, changing
/// an option or a step's hole-cutting options keeps none; a second merge with nothing
/// changed keeps all.
#[test]
fn step_reuse_redoes_only_the_steps_a_move_touches() {
    let (names, meshes) = inputs();
    let mut s = session(&names, &meshes).with_step_reuse();
    let first = s.merge().unwrap();
    assert_eq!(first.steps_reused, 0);
    assert_eq!(s.merge().unwrap().steps_reused, 3, "nothing changed");
    let te = trailing_edge(s.component(SLAT).unwrap());
    s.set_motion(SLAT, slat_motion(te));
    let moved = s.merge().unwrap();
    assert_eq!(moved.steps_reused, 1, "the slat is step 2");
    let mut fresh = session(&names, &meshes);
    fresh.set_motion(SLAT, slat_motion(te));
    let fresh = fresh.merge().unwrap();
    assert_eq!(fresh.steps_reused, 0);
    assert_same(&moved, &fresh, "step reuse vs fresh");
    assert_valid(moved.mesh(), "step reuse");
    let report = MergeReport::new(&moved);
    assert_eq!(report.steps_reused, 1);
    assert!(report.summary().contains("steps: 1 of 3 reused"));

    let flap = Motion {
        dx: 0.001,
        dy: 0.0,
        angle_deg: 0.0,
        pivot: None,
    };
    s.set_motion(3, flap);
    assert_eq!(
        s.merge().unwrap().steps_reused,
        2,
        "the flap is the last step"
    );
    s.set_motion(0, flap);
    assert_eq!(s.merge().unwrap().steps_reused, 0, "the background moved");
    s.set_motion(0, Motion::default());
    assert_eq!(
        s.merge().unwrap().steps_reused,
        0,
        "back: step 1 changed again"
    );
    assert_eq!(s.merge().unwrap().steps_reused, 3);
    s.options_mut().fill.min_angle_deg += 0.0;
    assert_eq!(s.merge().unwrap().steps_reused, 0, "options touched");
    s.set_cut_options(3, MergeOptions::default().cut);
    assert_eq!(
        s.merge().unwrap().steps_reused,
        0,
        "a step's cut options set"
    );
}
