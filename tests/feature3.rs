//! A feature-driven 3D patch (issue 10's `--feature` in 3D, thesis §3.2): a wall-less gmsh
//! box in the sphere's wake (tests/fixtures/sphere/wake/, x from 0.6 to 1.4, half inside the
//! sphere mesh's fringe sphere) takes its distance d_ov from a feature polyline, the wake's
//! centreline, with the thesis's shock criterion. D then follows the line: the patch wins
//! near it and gives way to the sphere's mesh away from it, where without the feature it
//! would win everywhere inside its fringe margin. Every merged output passes the checks of
//! `merge_and_check` (conformity, TAU, one region, volume identity, checkMesh).
#![cfg(all(feature = "cgal", feature = "tetgen"))]

mod common;

use std::path::PathBuf;

use common::solid_checks::{merge_and_check_with, sphere};
use glam::DVec3;
use overmend::mesh::Mesh;

const CRITERION: &str = "(d_bg - d_ov) - 2.5*d_bg*d_ov";

fn inputs() -> Vec<PathBuf> {
    vec![
        sphere("box_tet.msh"),
        sphere("sphere_overset.msh"),
        sphere("wake/wake_patch.msh"),
    ]
}

/// The `origin` of the output cells whose centroids are the three nearest to `p`.
fn origins_near(m: &Mesh, p: DVec3) -> Vec<f64> {
    let origin = &m.cell_field("origin").unwrap().data;
    let mut d: Vec<(f64, usize)> = (0..m.cells.len())
        .map(|i| {
            let nodes = m.cells.nodes(i);
            let c = nodes.iter().map(|&v| m.points[v as usize]).sum::<DVec3>() / nodes.len() as f64;
            ((c - p).length(), i)
        })
        .collect();
    d.sort_by(|a, b| a.0.total_cmp(&b.0));
    d[..3].iter().map(|&(_, i)| origin[i]).collect()
}

#[test]
fn a_feature_line_shapes_the_wake_patch_region() {
    let line = sphere("wake/wake_line.txt");
    let line = line.to_str().unwrap();
    let (with, rep) = merge_and_check_with(
        &inputs(),
        &["--criterion", CRITERION, "--feature", "wake_patch", line],
        "wake patch with feature",
    );
    let (without, rep0) = merge_and_check_with(
        &inputs(),
        &["--criterion", CRITERION],
        "wake patch, no feature",
    );
    let d = |r: &serde_json::Value| r["steps"][1]["region_volume"].as_f64().unwrap();
    // Without a feature a wall-less patch claims its whole inside (0.8 x 0.7 x 0.7 minus the
    // fringe margin of one cell, 0.08: about 0.64 x 0.54 x 0.54 = 0.187).
    assert!((d(&rep0) - 0.187).abs() < 0.02, "{}", d(&rep0));
    assert!(d(&rep) < 0.8 * d(&rep0), "{} vs {}", d(&rep), d(&rep0));
    // On the line the patch wins either way.
    for x in [0.8, 0.9] {
        let p = DVec3::new(x, 0.0, 0.0);
        assert!(
            origins_near(&with, p).iter().all(|&o| o == 2.0),
            "{p}: {:?}",
            origins_near(&with, p)
        );
        assert!(
            origins_near(&without, p).iter().all(|&o| o == 2.0),
            "{p}: {:?}",
            origins_near(&without, p)
        );
    }
    // Away from the line, inside the sphere mesh's fringe sphere, the criterion gives the
    // patch's ground back to the sphere's mesh: fewer patch cells are kept.
    let kept = |r: &serde_json::Value| r["steps"][1]["overset_kept"].as_u64().unwrap();
    assert!(
        kept(&rep) < kept(&rep0),
        "{} vs {}",
        kept(&rep),
        kept(&rep0)
    );
    let patch = |m: &Mesh| {
        m.cell_field("origin")
            .unwrap()
            .data
            .iter()
            .filter(|&&o| o == 2.0)
            .count()
    };
    assert!(patch(&with) < patch(&without));
}

/// The wake sheet (`wake/wake_sheet.stl`, an ASCII STL from gmsh: a plane sheet through the
/// wake, z = 0.04 (x - 0.65), x 0.65..1.35, |y| <= 0.3) as a feature surface: the patch
/// wins on the sheet and gives way above and below it, so D is a slab around the sheet,
/// smaller than without a feature and wider across y than the centreline's tube.
#[test]
fn a_feature_surface_shapes_the_wake_patch_region() {
    let sheet = sphere("wake/wake_sheet.stl");
    let line = sphere("wake/wake_line.txt");
    let (with, rep) = merge_and_check_with(
        &inputs(),
        &[
            "--criterion",
            CRITERION,
            "--feature",
            "wake_patch",
            sheet.to_str().unwrap(),
        ],
        "wake patch with feature sheet",
    );
    let (_, rep_line) = merge_and_check_with(
        &inputs(),
        &[
            "--criterion",
            CRITERION,
            "--feature",
            "wake_patch",
            line.to_str().unwrap(),
        ],
        "wake patch with feature line",
    );
    let (_, rep0) = merge_and_check_with(
        &inputs(),
        &["--criterion", CRITERION],
        "wake patch, no feature",
    );
    let d = |r: &serde_json::Value| r["steps"][1]["region_volume"].as_f64().unwrap();
    eprintln!(
        "D: sheet {}, line {}, none {}",
        d(&rep),
        d(&rep_line),
        d(&rep0)
    );
    assert!(d(&rep) < d(&rep0), "{} vs {}", d(&rep), d(&rep0));
    assert!(d(&rep) > d(&rep_line), "{} vs {}", d(&rep), d(&rep_line));
    let z = |x: f64| 0.04 * (x - 0.65);
    // On the sheet, off the centreline too, the patch wins.
    for p in [
        DVec3::new(0.8, 0.0, z(0.8)),
        DVec3::new(0.9, 0.2, z(0.9)),
        DVec3::new(0.9, -0.2, z(0.9)),
    ] {
        let o = origins_near(&with, p);
        assert!(o.iter().all(|&o| o == 2.0), "{p}: {o:?}");
    }
    // Above and below the sheet, inside the sphere mesh's fringe sphere, the patch has
    // given way (to the sphere's mesh or the fill between the two).
    for p in [DVec3::new(0.7, 0.0, 0.3), DVec3::new(0.7, 0.0, -0.3)] {
        let o = origins_near(&with, p);
        assert!(o.iter().all(|&o| o != 2.0), "{p}: {o:?}");
    }
}

/// A case file's 3D feature (an `.stl` sheet) gives the same merge as the flag.
#[test]
fn a_case_file_feature_in_3d_equals_the_flag() {
    let dir = tempfile::tempdir().unwrap();
    let fx = |f: &str| sphere(f).display().to_string();
    let case = dir.path().join("wake.toml");
    std::fs::write(
        &case,
        format!(
            "criterion = \"{CRITERION}\"\n\n\
             [[component]]\nmesh = \"{}\"\n\n\
             [[component]]\nmesh = \"{}\"\npriority = 1\n\n\
             [[component]]\nmesh = \"{}\"\npriority = 2\nfeature = \"{}\"\n",
            fx("box_tet.msh"),
            fx("sphere_overset.msh"),
            fx("wake/wake_patch.msh"),
            fx("wake/wake_sheet.stl"),
        ),
    )
    .unwrap();
    let by_case = dir.path().join("case.msh");
    let by_flag = dir.path().join("flag.msh");
    let (code, _, err) = common::run_overmend(&[
        "merge".into(),
        "--case".into(),
        case.display().to_string(),
        "-o".into(),
        by_case.display().to_string(),
        "--quiet".into(),
    ]);
    assert_eq!(code, Some(0), "{err}");
    let mut args: Vec<String> = vec!["merge".into()];
    args.extend(inputs().iter().map(|p| p.display().to_string()));
    args.extend(
        [
            "--criterion",
            CRITERION,
            "--feature",
            "wake_patch",
            &fx("wake/wake_sheet.stl"),
            "-o",
            by_flag.to_str().unwrap(),
            "--quiet",
        ]
        .map(String::from),
    );
    let (code, _, err) = common::run_overmend(&args);
    assert_eq!(code, Some(0), "{err}");
    assert_eq!(
        std::fs::read(&by_case).unwrap(),
        std::fs::read(&by_flag).unwrap()
    );
}

#[test]
fn bad_3d_features_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let flat = dir.path().join("flat.txt");
    std::fs::write(&flat, "0.6 0\n1.9 0\n").unwrap();
    let outside = dir.path().join("outside.txt");
    std::fs::write(&outside, "5 5 5\n6 6 6\n").unwrap();
    let outside_sheet = dir.path().join("outside.stl");
    std::fs::write(
        &outside_sheet,
        "solid s\nfacet normal 0 0 1\nouter loop\nvertex 5 5 5\nvertex 6 5 5\nvertex 5 6 5\n\
         endloop\nendfacet\nendsolid s\n",
    )
    .unwrap();
    let broken_sheet = dir.path().join("broken.stl");
    std::fs::write(
        &broken_sheet,
        "solid s\nfacet normal 0 0 1\nouter loop\nvertex 5 5\n",
    )
    .unwrap();
    let out = dir.path().join("m.msh");
    let run = |extra: &[&str]| {
        let mut args: Vec<String> = vec!["merge".into()];
        args.extend(inputs().iter().map(|p| p.display().to_string()));
        args.extend(["-o".into(), out.display().to_string()]);
        args.extend(extra.iter().map(|s| s.to_string()));
        common::run_overmend(&args)
    };
    let line = sphere("wake/wake_line.txt");
    for (extra, needle) in [
        (
            vec!["--feature", "wake_patch", flat.to_str().unwrap()],
            "needs 'x y z' points",
        ),
        (
            vec!["--feature", "wake_patch", outside.to_str().unwrap()],
            "no point of the feature",
        ),
        (
            vec!["--feature", "wake_patch", outside_sheet.to_str().unwrap()],
            "no point of the feature",
        ),
        (
            vec!["--feature", "wake_patch", broken_sheet.to_str().unwrap()],
            "broken.stl:4: a vertex needs three coordinates",
        ),
        (
            vec!["--feature", "sphere_overset", line.to_str().unwrap()],
            "wall-less patches only",
        ),
        (
            vec!["--feature", "box_tet", line.to_str().unwrap()],
            "a feature on the background",
        ),
    ] {
        let (code, _, err) = run(&extra);
        assert_eq!(code, Some(2), "{extra:?}: {err}");
        assert!(err.contains(needle), "{extra:?}: {err}");
        assert!(!out.exists());
    }
}
