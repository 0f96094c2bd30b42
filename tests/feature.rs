//! Feature files (thesis §3.2's shock outline) and the feature distance: parsing with errors
//! that name the file and line, the kernel distance against brute force, and the CLI.

mod common;

use std::path::Path;

use glam::DVec2;
use overmend::distance::feature::{
    brute_force_polyline_distance, parse_feature, polyline_distance, read_feature_file, Features,
};
use overmend::kernels::Backend;
use overmend::merge::find_component;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use common::fixture;

fn parse(text: &str) -> overmend::Result<Vec<Vec<DVec2>>> {
    parse_feature(Path::new("outline.txt"), text)
}

#[test]
fn polylines_comments_and_blank_lines() {
    let l = parse(
        "# header\n\n0 0\n1 0 # trailing comment\n# a comment inside does not split\n1 1\n\n\n\
         \t2.5e-1  -3\r\n0.5 0.5\n",
    )
    .unwrap();
    assert_eq!(
        l,
        vec![
            vec![DVec2::ZERO, DVec2::X, DVec2::ONE],
            vec![DVec2::new(0.25, -3.0), DVec2::splat(0.5)]
        ]
    );
    let shipped = read_feature_file(&fixture("shock/shock_outline.txt")).unwrap();
    assert_eq!(shipped.len(), 2);
    assert!(shipped.iter().all(|l| l.len() == 25));
}

/// The error message and that it names the file and the line.
fn err(text: &str, line: Option<usize>, needle: &str) {
    let e = parse(text).unwrap_err();
    match &e {
        overmend::Error::Parse { file, line: l, msg } => {
            assert_eq!(file, Path::new("outline.txt"));
            assert_eq!(*l, line, "{e}");
            assert!(msg.contains(needle), "'{needle}' not in: {e}");
        }
        other => panic!("not a parse error: {other}"),
    }
    let shown = e.to_string();
    assert!(shown.contains("outline.txt"), "{shown}");
    if let Some(l) = line {
        assert!(shown.contains(&l.to_string()), "{shown}");
    }
}

#[test]
fn bad_feature_files_are_refused_with_file_and_line() {
    err("0 0\n1 x\n", Some(2), "'x' is not a number");
    err("0 0\n1 2 3\n", Some(2), "found 3 field(s)");
    err("# c\n0\n", Some(2), "found 1 field(s)");
    err("0 0\nNaN 1\n", Some(2), "not finite");
    err("0 0\n1 inf\n", Some(2), "not finite");
    err(
        "0 0\n1 1\n\n# lonely\n5 5\n\n3 3\n4 4\n",
        Some(5),
        "one point",
    );
    err("0 0\n1 1\n\n7 7", Some(4), "one point");
    err("0 0\n0 0\n", Some(2), "repeats the previous point");
    err("", None, "no polyline");
    err("# only comments\n\n\n", None, "no polyline");
    // Bytes that are not UTF-8, and a missing file.
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("binary.txt");
    std::fs::write(&f, [0x30, 0x20, 0x30, 0x0a, 0xff, 0xfe]).unwrap();
    let e = read_feature_file(&f).unwrap_err().to_string();
    assert!(e.contains("binary.txt") && e.contains("UTF-8"), "{e}");
    let e = read_feature_file(&dir.path().join("missing.txt"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("missing.txt"), "{e}");
}

#[test]
fn component_names_and_indices() {
    let names: Vec<String> = ["bg", "patch", "7"].iter().map(|s| s.to_string()).collect();
    assert_eq!(find_component("patch", &names).unwrap(), 1);
    assert_eq!(find_component("1", &names).unwrap(), 1);
    // A name wins over an index.
    assert_eq!(find_component("7", &names).unwrap(), 2);
    let e = find_component("wing", &names).unwrap_err().to_string();
    assert!(
        e.contains("wing") && e.contains("'bg', 'patch', '7'"),
        "{e}"
    );
    assert!(find_component("3", &names).is_err());
    let mut f = Features::default();
    f.0.insert(1, vec![vec![DVec2::ZERO, DVec2::X]]);
    f.check(&names).unwrap();
    assert_eq!(f.for_step(0).get(1), f.get(1));
    assert!(f.for_step(1).is_empty());
    f.0.insert(0, vec![vec![DVec2::ZERO, DVec2::X]]);
    assert!(f
        .check(&names)
        .unwrap_err()
        .to_string()
        .contains("background"));
}

fn backends() -> Vec<Backend> {
    let mut b = vec![Backend::Native];
    if cfg!(feature = "cgal") {
        b.push(Backend::Cgal);
    }
    b
}

#[test]
fn feature_distance_matches_brute_force_on_seeded_data() {
    let mut rng = ChaCha8Rng::seed_from_u64(4242);
    for backend in backends() {
        for case in 0..4 {
            // Random open polylines (random walks) and query points around them.
            let lines: Vec<Vec<DVec2>> = (0..1 + case)
                .map(|_| {
                    let mut p = DVec2::new(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0));
                    (0..2 + rng.gen_range(0..30))
                        .map(|_| {
                            p += DVec2::new(rng.gen_range(-0.2..0.2), rng.gen_range(-0.2..0.2));
                            p
                        })
                        .collect()
                })
                .collect();
            let q: Vec<DVec2> = (0..5000)
                .map(|_| DVec2::new(rng.gen_range(-2.0..2.0), rng.gen_range(-2.0..2.0)))
                .collect();
            let cp = backend.closest_primitive().unwrap();
            let d = polyline_distance(&lines, &q, &*cp).unwrap();
            for (p, &got) in q.iter().zip(&d) {
                let want = brute_force_polyline_distance(&lines, *p);
                assert!(
                    (got - want).abs() <= 1e-12 * (1.0 + want),
                    "{backend:?} case {case}: {p}: {got} vs {want}"
                );
            }
        }
        let cp = backend.closest_primitive().unwrap();
        let none = polyline_distance(&[], &[DVec2::ZERO], &*cp).unwrap();
        assert_eq!(none, vec![f64::INFINITY]);
    }
}

#[test]
fn an_open_polyline_is_not_closed() {
    // A U shape: the point between its open ends is far from every segment.
    let u = vec![vec![
        DVec2::new(0.0, 1.0),
        DVec2::new(0.0, 0.0),
        DVec2::new(1.0, 0.0),
        DVec2::new(1.0, 1.0),
    ]];
    let cp = Backend::Native.closest_primitive().unwrap();
    let d = polyline_distance(&u, &[DVec2::new(0.5, 1.0)], &*cp).unwrap();
    assert!((d[0] - 0.5).abs() < 1e-15, "{d:?}");
}

fn merge_cli(args: &[&str]) -> (Option<i32>, String) {
    let (code, _, stderr) =
        common::run_overmend(std::iter::once("merge").chain(args.iter().copied()));
    (code, stderr)
}

#[test]
fn cli_refuses_bad_features_before_merging() {
    let dir = tempfile::tempdir().unwrap();
    let bg = fixture("shock/shock_background.msh");
    let patch = fixture("shock/shock_patch.msh");
    let outline = fixture("shock/shock_outline.txt");
    let bad = dir.path().join("bad_outline.txt");
    std::fs::write(&bad, "0.6 0.05\n0.6 oops\n").unwrap();
    let out = dir.path().join("out.msh");
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let cases: Vec<(Vec<String>, Vec<&str>)> = vec![
        (
            vec![
                s(&bg),
                s(&patch),
                "-o".into(),
                s(&out),
                "--feature".into(),
                "shock_patch".into(),
                s(&bad),
            ],
            vec!["bad_outline.txt:2", "oops"],
        ),
        (
            vec![
                s(&bg),
                s(&patch),
                "-o".into(),
                s(&out),
                "--feature".into(),
                "wing".into(),
                s(&outline),
            ],
            vec!["wing", "'shock_background', 'shock_patch'"],
        ),
        (
            vec![
                s(&bg),
                s(&patch),
                "-o".into(),
                s(&out),
                "--feature".into(),
                "0".into(),
                s(&outline),
            ],
            vec!["background"],
        ),
        (
            // A feature on a component with walls.
            vec![
                s(&patch),
                s(&bg),
                "-o".into(),
                s(&out),
                "--feature".into(),
                "1".into(),
                s(&outline),
            ],
            vec!["shock_background", "wall"],
        ),
    ];
    for (args, needles) in cases {
        let a: Vec<&str> = args.iter().map(String::as_str).collect();
        let (code, stderr) = merge_cli(&a);
        assert!(code.is_some_and(|c| c != 0), "{stderr}");
        assert!(!stderr.contains("panicked"), "{stderr}");
        for n in needles {
            assert!(stderr.contains(n), "'{n}' not in: {stderr}");
        }
        assert!(!out.exists());
    }
}
