//! The 2D merge end to end on real meshes (ISSUE 3's "must show"): background + one overset
//! from gmsh and OpenFOAM, each output checked by the invariant checker, the area identity
//! (globally and inside the overset's domain), one region, walls and far field complete and
//! nothing else on the boundary, and OpenFOAM's checkMesh on its one-cell slab.
#![cfg(feature = "cgal")]

mod common;
#[path = "common/merge_checks.rs"]
mod merge_checks;

use std::collections::BTreeSet;
use std::path::Path;
use std::process::Command;

use glam::DVec2;
use overmend::gapfill::{CellSource, ORIGIN_FILL};
use overmend::io::{read_mesh, write_mesh};
use overmend::merge::{merge_many, merge_two, MergeOptions, MergeReport};
use overmend::mesh::polysplit::split_polygons;
use overmend::mesh::{validate, CellKind, Mesh};

use common::{assert_valid, fixture};
use merge_checks::*;

/// Every output cell whose source is an input cell has that cell's exact coordinates (inputs
/// polygon-split as merge_pair does; the merge orients cells counter-clockwise, as the
/// inputs here already are).
fn check_sources(out: &Mesh, sources: &[CellSource], bg: &Mesh, ov: &Mesh, what: &str) {
    assert_eq!(
        sources.len(),
        out.cells.len(),
        "{what}: one source per cell"
    );
    let (bg, ov) = (split_polygons(bg).unwrap().0, split_polygons(ov).unwrap().0);
    for (i, s) in sources.iter().enumerate() {
        let (m, c) = match *s {
            CellSource::Background(c) => (&bg, c as usize),
            CellSource::Overset(c) => (&ov, c as usize),
            CellSource::Fill(_) => {
                assert_eq!(
                    out.cells.kind(i),
                    CellKind::Triangle,
                    "{what}: fill cell {i}"
                );
                continue;
            }
        };
        assert_eq!(
            cell_key(out, i),
            cell_key(m, c),
            "{what}: cell {i} vs {s:?}"
        );
    }
}

struct Case {
    name: &'static str,
    background: &'static str,
    overset: &'static str,
}

fn check_case(case: &Case) -> Mesh {
    let bg = read_mesh(&fixture(case.background)).unwrap();
    let ov = read_mesh(&fixture(case.overset)).unwrap();
    let (bg_outer, bg_walls) = loops(&bg);
    let (ov_outer, ov_walls) = loops(&ov);
    let merged = merge_two(
        bg.clone(),
        ov.clone(),
        ["background", "overset"],
        &MergeOptions::default(),
    )
    .unwrap_or_else(|e| panic!("{}: {e}", case.name));
    let out = merged.mesh();
    let what = case.name;

    assert_valid(out, what);
    let report = validate(out);
    assert_eq!(report.regions, 1, "{what}: regions");
    assert!(
        out.cells
            .kinds()
            .iter()
            .all(|k| matches!(k, CellKind::Triangle | CellKind::Quad)),
        "{what}: only triangles and quads"
    );

    // Area identity: the background domain minus every body.
    let bodies: f64 = bg_walls.iter().chain(&ov_walls).map(|w| area(w)).sum();
    let want = bg_outer.iter().map(|l| area(l)).sum::<f64>() - bodies;
    let got = out.total_measure();
    assert!(
        (got - want).abs() <= 5e-3 * want,
        "{what}: area {got} vs {want}"
    );

    // Inside the overset's own domain: its area minus the bodies in it.
    assert_eq!(ov_outer.len(), 1, "{what}: one fringe loop");
    let fringe = ccw(ov_outer[0].clone());
    assert!(
        is_convex(&fringe),
        "{what}: the test clips by a convex fringe"
    );
    let in_fringe = |p: &[DVec2]| area(&clip_convex(p, &fringe));
    let want_ov = area(&fringe)
        - ov_walls.iter().map(|w| in_fringe(w)).sum::<f64>()
        - bg_walls.iter().map(|w| in_fringe(w)).sum::<f64>();
    let got_ov: f64 = (0..out.cells.len())
        .map(|i| {
            let cell: Vec<DVec2> = out
                .cells
                .nodes(i)
                .iter()
                .map(|&n| out.points[n as usize].truncate())
                .collect();
            in_fringe(&cell)
        })
        .sum();
    assert!(
        (got_ov - want_ov).abs() <= 5e-3 * want_ov,
        "{what}: area inside the overset domain {got_ov} vs {want_ov}"
    );

    // The boundary is exactly the far field and every wall.
    let (out_outer, out_walls) = loops(out);
    let mut want_edges = edge_set(&bg_outer);
    want_edges.extend(edge_set(&bg_walls));
    want_edges.extend(edge_set(&ov_walls));
    let mut got_edges = edge_set(&out_outer);
    got_edges.extend(edge_set(&out_walls));
    assert_eq!(
        got_edges.len(),
        want_edges.len(),
        "{what}: boundary edge count"
    );
    assert!(got_edges == want_edges, "{what}: boundary edges differ");
    assert_eq!(out_walls.len(), bg_walls.len() + ov_walls.len(), "{what}");
    // Every boundary element is marked (markers carried from the inputs).
    assert_eq!(
        report.unmarked_boundary_facets, 0,
        "{what}: unmarked boundary edges"
    );

    check_sources(out, &merged.outcome.sources, &bg, &ov, what);
    // Cells keep their origin; fill cells exist.
    let origin = out.cell_field("origin").expect("origin field");
    let fill = origin.data.iter().filter(|&&o| o == ORIGIN_FILL).count();
    assert_eq!(fill, merged.outcome.fill.triangles, "{what}");
    assert!(fill > 0, "{what}: a gap was filled");

    check_mesh(out, what);
    out.clone()
}

/// Quads of the output whose `origin` is `origin`, and the quads of that input fixture.
fn quads_kept(out: &Mesh, input: &str, origin: f64) -> (usize, usize) {
    let m = read_mesh(&fixture(input)).unwrap();
    let quads_in = m
        .cells
        .kinds()
        .iter()
        .filter(|&&k| k == CellKind::Quad)
        .count();
    let o = &out.cell_field("origin").unwrap().data;
    let kept = (0..out.cells.len())
        .filter(|&i| out.cells.kind(i) == CellKind::Quad && o[i] == origin)
        .count();
    (kept, quads_in)
}

#[test]
fn naca0012_near_body_over_gmsh_background_disc() {
    let out = check_case(&Case {
        name: "naca0012",
        background: "naca0012/naca0012_background.msh",
        overset: "naca0012/naca0012_nearbody.msh",
    });
    // The boundary layer survives: ≥ 90 % of the near-body's quads are kept.
    let (quads_kept, quads_in) = quads_kept(&out, "naca0012/naca0012_nearbody.msh", 1.0);
    assert!(
        quads_kept as f64 >= 0.9 * quads_in as f64,
        "boundary-layer quads kept: {quads_kept} of {quads_in}"
    );
}

#[test]
fn openfoam_cylinder_over_its_background() {
    check_case(&Case {
        name: "cylinder",
        background: "openfoam/cylinder/cylinder_background.vtk",
        overset: "openfoam/cylinder/cylinder_nearbody.vtk",
    });
}

#[test]
fn thirty_p30n_main_element_over_background_disc() {
    check_case(&Case {
        name: "30p30n main",
        background: "30p30n/elements/30p30n_background.msh",
        overset: "30p30n/elements/30p30n_main.msh",
    });
}

#[test]
fn openfoam_aerofoil_with_polygons_over_its_background() {
    check_case(&Case {
        name: "aeroFoil",
        background: "openfoam/aeroFoil/aeroFoil_background.vtk",
        overset: "openfoam/aeroFoil/aeroFoil_nearbody.vtk",
    });
}

// ------------------------------------------------------------------ N components

/// Merges `files` (background first) incrementally and checks the result: valid, one
/// region, the area identity globally and inside each overset's domain, the boundary exactly
/// the far field and every wall, each kept cell an exact copy of a cell of the component its
/// `origin` names, and OpenFOAM's checkMesh.
fn check_many(what: &str, files: &[&str]) -> ManyResult {
    check_many_opts(what, files, &MergeOptions::default())
}

/// [`check_many`] with given merge options.
fn check_many_opts(what: &str, files: &[&str], opts: &MergeOptions) -> ManyResult {
    let inputs: Vec<Mesh> = files
        .iter()
        .map(|f| read_mesh(&fixture(f)).unwrap())
        .collect();
    let comps: Vec<(String, Mesh)> = files
        .iter()
        .zip(&inputs)
        .map(|(f, m)| {
            (
                Path::new(f).file_stem().unwrap().to_string_lossy().into(),
                m.clone(),
            )
        })
        .collect();
    let merged = merge_many(comps, opts).unwrap_or_else(|e| panic!("{what}: {e}"));
    let names: Vec<String> = files
        .iter()
        .map(|f| Path::new(f).file_stem().unwrap().to_string_lossy().into())
        .collect();
    check_merged(what, &names, &inputs, merged)
}

#[test]
fn thirty_p30n_four_components_main_slat_flap_over_background() {
    let r = check_many(
        "30p30n main+slat+flap",
        &[
            "30p30n/elements/30p30n_background.msh",
            "30p30n/elements/30p30n_main.msh",
            "30p30n/elements/30p30n_slat.msh",
            "30p30n/elements/30p30n_flap.msh",
        ],
    );
    assert_boundary_layers_kept(&r, "30p30n", &[1, 2, 3]);
}

#[test]
fn thirty_p30n_four_components_in_another_order() {
    // The order decides which step meets which earlier fill; both orders must work.
    let r = check_many(
        "30p30n main+flap+slat",
        &[
            "30p30n/elements/30p30n_background.msh",
            "30p30n/elements/30p30n_main.msh",
            "30p30n/elements/30p30n_flap.msh",
            "30p30n/elements/30p30n_slat.msh",
        ],
    );
    assert_boundary_layers_kept(&r, "30p30n (flap first)", &[1, 2, 3]);
}

#[test]
fn openfoam_two_simple_rotors_overlapping_each_other() {
    let r = check_many(
        "twoSimpleRotors",
        &[
            "openfoam/twoSimpleRotors/twoSimpleRotors_background.msh",
            "openfoam/twoSimpleRotors/twoSimpleRotors_rotor1.msh",
            "openfoam/twoSimpleRotors/twoSimpleRotors_rotor2.msh",
        ],
    );
    // Each rotor keeps its whole first cell ring around its blade hole, even rotor 1's
    // where rotor 2's domain overlaps it.
    for k in [1, 2] {
        assert!(r.wall_cells_in[k] > 0);
        assert_eq!(
            r.wall_cells_kept[k], r.wall_cells_in[k],
            "twoSimpleRotors: {}: cells on the hole wall kept",
            r.merged.names[k]
        );
    }
    assert_boundary_layers_kept(&r, "twoSimpleRotors", &[]);
}

#[test]
fn cli_merges_three_components_with_report_debug_dump_and_quiet() {
    let dir = tempfile::tempdir().unwrap();
    let files = [
        "openfoam/twoSimpleRotors/twoSimpleRotors_background.msh",
        "openfoam/twoSimpleRotors/twoSimpleRotors_rotor1.msh",
        "openfoam/twoSimpleRotors/twoSimpleRotors_rotor2.msh",
    ];
    let run = |extra: &[&str], out: &Path| {
        let o = Command::new(env!("CARGO_BIN_EXE_overmend"))
            .arg("merge")
            .args(files.iter().map(|f| fixture(f)))
            .arg("-o")
            .arg(out)
            .args(extra)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stderr).into_owned()
    };
    let out = dir.path().join("merged.vtu");
    let report = dir.path().join("report.json");
    let debug = dir.path().join("debug");
    let stderr = run(
        &[
            "--report",
            report.to_str().unwrap(),
            "--debug-dir",
            debug.to_str().unwrap(),
        ],
        &out,
    );
    let mesh = read_mesh(&out).unwrap();
    assert_valid(&mesh, "cli three components");
    let origin = &mesh.cell_field("origin").unwrap().data;
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    let comps = json["components"].as_array().unwrap();
    assert_eq!(comps.len(), 3);
    for (k, c) in comps.iter().enumerate() {
        let kept = origin.iter().filter(|&&o| o == k as f64).count();
        assert_eq!(c["kept"].as_u64().unwrap() as usize, kept, "{c}");
        assert!(stderr.contains(c["name"].as_str().unwrap()), "{stderr}");
    }
    assert_eq!(json["steps"].as_array().unwrap().len(), 2);
    let fill = origin.iter().filter(|&&o| o == ORIGIN_FILL).count();
    assert_eq!(json["fill"]["triangles"].as_u64().unwrap() as usize, fill);
    assert!(json["area"]["relative_error"].as_f64().unwrap().abs() < 5e-3);
    assert!(
        stderr.contains("area:") && stderr.contains("step 2:"),
        "{stderr}"
    );
    for step in ["step1_", "step2_"] {
        for f in [
            "aux_background",
            "aux_overset",
            "region_d",
            "blanked_background",
        ] {
            assert!(debug.join(format!("{step}{f}.vtu")).exists(), "{step}{f}");
        }
    }
    assert!(!debug.join("step3_region_d.vtu").exists());

    let quiet = run(&["--quiet"], &dir.path().join("quiet.msh"));
    assert!(quiet.is_empty(), "--quiet printed: {quiet}");
}

// ------------------------------------------------------------------ bad input, via the CLI

fn merge_cli(bg: &Path, ov: &Path, out: &Path) -> (Option<i32>, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_overmend"))
        .arg("merge")
        .arg(bg)
        .arg(ov)
        .arg("-o")
        .arg(out)
        .output()
        .unwrap();
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

fn moved(mesh: &Mesh, d: DVec2) -> Mesh {
    let mut m = mesh.clone();
    for p in &mut m.points {
        p.x += d.x;
        p.y += d.y;
    }
    m
}

fn assert_refused(bg: &Path, ov: &Path, needles: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("merged.msh");
    let (code, stderr) = merge_cli(bg, ov, &out);
    assert!(code.is_some_and(|c| c != 0), "{stderr}");
    for n in needles {
        assert!(stderr.contains(n), "missing '{n}' in: {stderr}");
    }
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(!out.exists(), "no output on failure");
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        0,
        "no temp file left"
    );
}

#[test]
fn components_that_do_not_overlap_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let ov = read_mesh(&fixture("naca0012/naca0012_nearbody.msh")).unwrap();
    let far = dir.path().join("far_away.msh");
    write_mesh(&moved(&ov, DVec2::new(100.0, 0.0)), &far).unwrap();
    assert_refused(
        &fixture("naca0012/naca0012_background.msh"),
        &far,
        &["naca0012_background", "far_away", "overlap"],
    );
}

#[test]
fn a_wall_crossing_another_wall_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let ov = read_mesh(&fixture("naca0012/naca0012_nearbody.msh")).unwrap();
    let shifted = dir.path().join("shifted.msh");
    write_mesh(&moved(&ov, DVec2::new(0.3, 0.02)), &shifted).unwrap();
    assert_refused(
        &fixture("naca0012/naca0012_nearbody.msh"),
        &shifted,
        &["shifted", "wall"],
    );
}

#[test]
fn an_inverted_cell_is_refused_naming_component_and_cell() {
    let dir = tempfile::tempdir().unwrap();
    let mut ov = read_mesh(&fixture("naca0012/naca0012_nearbody.msh")).unwrap();
    let victim = 777;
    let mut cells = overmend::mesh::Cells::new();
    for (i, (k, n)) in ov.cells.iter().enumerate() {
        let mut n = n.to_vec();
        if i == victim {
            n.reverse();
        }
        cells.push(k, &n);
    }
    ov.cells = cells;
    let bad = dir.path().join("inverted.msh");
    write_mesh(&ov, &bad).unwrap();
    assert_refused(
        &fixture("naca0012/naca0012_background.msh"),
        &bad,
        &["inverted", &victim.to_string()],
    );
}

#[test]
fn an_overset_sticking_out_of_the_background_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let ov = read_mesh(&fixture("naca0012/naca0012_nearbody.msh")).unwrap();
    let edge = dir.path().join("at_the_edge.msh");
    // The background disc has radius 10 around the origin; the overset circle has radius 0.75.
    write_mesh(&moved(&ov, DVec2::new(9.6, 0.0)), &edge).unwrap();
    assert_refused(
        &fixture("naca0012/naca0012_background.msh"),
        &edge,
        &["at_the_edge", "sticks out"],
    );
}

#[test]
fn a_wall_less_refinement_patch_over_a_near_body_mesh() {
    // The patch has no walls: it wins inside its own domain minus the fringe, and the
    // background's boundary layer next to it is left alone.
    let out = check_case(&Case {
        name: "wake patch",
        background: "naca0012/naca0012_nearbody.msh",
        overset: "patch/wake_patch.msh",
    });
    let (quads_kept, quads_in) = quads_kept(&out, "naca0012/naca0012_nearbody.msh", 0.0);
    let origin = &out.cell_field("origin").unwrap().data;
    // The patch starts 0.02 chord behind the trailing edge, where the last boundary-layer
    // quads of the trailing-edge fan end: those few may give way, the rest stay.
    assert!(
        quads_kept as f64 >= 0.98 * quads_in as f64,
        "background boundary-layer quads kept: {quads_kept} of {quads_in}"
    );
    let patch_kept = origin.iter().filter(|&&o| o == 1.0).count();
    assert!(patch_kept > 600, "patch cells kept: {patch_kept} of 1280");
}

#[test]
fn a_merge_of_one_component_is_refused() {
    let bg = read_mesh(&fixture("naca0012/naca0012_background.msh")).unwrap();
    let e = merge_many(vec![("bg".into(), bg)], &MergeOptions::default()).unwrap_err();
    assert!(e.to_string().contains("at least one overset"), "{e}");
}

// ------------------------------------------------------------------ wall-less components
// (issue 4 item 2, helper `shock`)

#[test]
fn openfoam_two_simple_rotors_wall_less_three_overlapping_rectangles() {
    // The tutorial's own three blocks without the blade cut: no component has a wall, and the
    // two rotor boxes overlap each other as well as the background.
    let files = [
        "openfoam/twoSimpleRotors/twoSimpleRotors_background.msh",
        "openfoam/twoSimpleRotors/twoSimpleRotors_rotor1_nowalls.msh",
        "openfoam/twoSimpleRotors/twoSimpleRotors_rotor2_nowalls.msh",
    ];
    for f in &files {
        let (_, walls) = loops(&read_mesh(&fixture(f)).unwrap());
        assert!(walls.is_empty(), "{f} has no wall loop");
    }
    let r = check_many("twoSimpleRotors without walls", &files);
    // A wall-less overset wins its whole domain minus the fringe: rotor 2, merged last, keeps
    // nearly all its cells; rotor 1 gives up the part rotor 2 covers.
    let rotor = |k: usize| {
        let m = read_mesh(&fixture(files[k])).unwrap();
        let (outer, _) = loops(&m);
        (m.cells.len(), outer[0].clone())
    };
    let (n2, _) = rotor(2);
    let (n1, fringe1) = rotor(1);
    let (_, fringe2) = rotor(2);
    assert!(
        r.kept[2] as f64 >= 0.85 * n2 as f64,
        "rotor 2 kept {} of {n2}",
        r.kept[2]
    );
    let overlap = intersection_area(&fringe1, &fringe2) / area(&fringe1);
    assert!(overlap > 0.05, "the rotor boxes overlap ({overlap})");
    assert!(
        (r.kept[1] as f64) < (1.0 - overlap) * n1 as f64,
        "rotor 1 kept {} of {n1}, overlap fraction {overlap}",
        r.kept[1]
    );
    assert!(
        r.kept[1] as f64 > 0.5 * (1.0 - overlap) * n1 as f64,
        "rotor 1 kept {} of {n1}",
        r.kept[1]
    );
    // No cell of the final mesh inside rotor 2's box came from rotor 1 beyond one fringe
    // ring of rotor 2's boundary: rotor 2, merged last, wins there.
    let out = r.merged.mesh();
    let origin = &out.cell_field("origin").unwrap().data;
    let (lo, hi) = bbox(&fringe2);
    let h2 = (hi.x - lo.x) / 24.0;
    let inner = |p: DVec2| {
        p.x > lo.x + 3.0 * h2
            && p.x < hi.x - 3.0 * h2
            && p.y > lo.y + 3.0 * h2
            && p.y < hi.y - 3.0 * h2
    };
    for i in 0..out.cells.len() {
        if origin[i] == 1.0 || origin[i] == 0.0 {
            let c = cell_polygon(out, i);
            assert!(
                !c.iter().any(|&p| inner(p)),
                "cell {i} (origin {}) lies inside rotor 2's box",
                origin[i]
            );
        }
    }
    assert_boundary_layers_kept(&r, "twoSimpleRotors without walls", &[]);
}

// ------------------------------------------------------------------ feature-driven patch
// (issue 4 item 3, thesis §3.2, helper `shock`)

const SHOCK_FILES: [&str; 2] = ["shock/shock_background.msh", "shock/shock_patch.msh"];
const SHOCK_CRITERION: &str = "(d_bg - d_ov) - 2.5*d_bg*d_ov";

fn shock_outline() -> Vec<Vec<DVec2>> {
    overmend::distance::feature::read_feature_file(&fixture("shock/shock_outline.txt")).unwrap()
}

fn shock_opts(criterion: Option<&str>, blend: bool) -> MergeOptions {
    let mut opts = MergeOptions::default();
    if let Some(c) = criterion {
        opts.cut.criterion = overmend::interface::Criterion::expression(c).unwrap();
    }
    opts.features.0.insert(1, shock_outline());
    opts.fill.blend = blend;
    opts
}

/// Distance from `p` to the closed polygons `walls` (brute force, unsigned).
fn wall_distance(walls: &[Vec<DVec2>], p: DVec2) -> f64 {
    overmend::distance::brute_force_distance(walls, p)
}

/// Size of a cell as the edge of the square (quad) or equilateral triangle of its area.
fn cell_size(m: &Mesh, i: usize) -> f64 {
    let a = m.cell_measure(i).abs();
    match m.cells.kind(i) {
        CellKind::Triangle => (4.0 * a / 3f64.sqrt()).sqrt(),
        _ => a.sqrt(),
    }
}

/// Over every edge shared by two cells of which at least one is a fill triangle: the size
/// ratio of the two cells (≥ 1). Returns (max, 95th percentile, median).
fn size_jumps(m: &Mesh) -> (f64, f64, f64) {
    let origin = &m.cell_field("origin").unwrap().data;
    let mut by_edge: std::collections::HashMap<(u32, u32), Vec<usize>> = Default::default();
    for i in 0..m.cells.len() {
        let n = m.cells.nodes(i);
        for k in 0..n.len() {
            let (a, b) = (n[k], n[(k + 1) % n.len()]);
            by_edge.entry((a.min(b), a.max(b))).or_default().push(i);
        }
    }
    let mut r: Vec<f64> = by_edge
        .values()
        .filter(|c| c.len() == 2 && c.iter().any(|&i| origin[i] == ORIGIN_FILL))
        .map(|c| {
            let (a, b) = (cell_size(m, c[0]), cell_size(m, c[1]));
            a.max(b) / a.min(b)
        })
        .collect();
    r.sort_by(f64::total_cmp);
    let q = |f: f64| r[((r.len() - 1) as f64 * f) as usize];
    (*r.last().unwrap(), q(0.95), q(0.5))
}

#[test]
fn naca0012_shock_patch_kept_where_the_criterion_says() {
    let what = "NACA0012 shock patch";
    let r = check_many_opts(
        what,
        &SHOCK_FILES,
        &shock_opts(Some(SHOCK_CRITERION), false),
    );
    let step = &r.merged.steps[0];
    let patch = split_polygons(&step.overset).unwrap().0;
    let keep = &step.outcome.blanked.overset.keep;
    let removed: BTreeSet<usize> = step
        .outcome
        .blanked
        .overset
        .removed
        .iter()
        .map(|x| x.cell)
        .collect();
    let d = &step.cut.region;
    let wing = step.components[0].wall_polylines();
    let outline = shock_outline();
    let claim = |p: DVec2| {
        let (db, ds) = (
            wall_distance(&wing, p),
            overmend::distance::feature::brute_force_polyline_distance(&outline, p),
        );
        (db - ds) - 2.5 * db * ds
    };
    // Aux-grid size: the claim is interpolated bilinearly on it, so D follows the exact
    // claim to within about that.
    let h = step.overset_component().grid.outer_spacing;
    let (mut kept, mut blanked) = (0, 0);
    for i in 0..patch.cells.len() {
        let v = cell_polygon(&patch, i);
        if keep[i] {
            kept += 1;
            for &p in &v {
                assert!(
                    d.contains(p),
                    "{what}: kept patch cell {i} has {p} outside D"
                );
                assert!(
                    claim(p) > -h,
                    "{what}: kept patch cell {i}: exact claim {} at {p}",
                    claim(p)
                );
            }
        } else if !removed.contains(&i) {
            blanked += 1;
            assert!(
                v.iter().any(|&p| !d.contains(p)),
                "{what}: blanked patch cell {i} has every vertex in D"
            );
        }
    }
    assert_eq!(kept, r.kept[1], "{what}");
    assert_eq!(kept + blanked + removed.len(), patch.cells.len());
    // Cells along the shock line (midway between the outline's two sides) are kept, away
    // from the patch's edges and the wall.
    let fringe = &step.cut.fringe;
    let patch_outer = step.overset_component().outer_polylines();
    let mut on_shock = 0;
    for k in 0..outline[0].len() {
        let p = 0.5 * (outline[0][k] + outline[1][k]);
        let Some(i) = (0..patch.cells.len()).find(|&i| {
            let v = cell_polygon(&patch, i);
            (0..v.len()).all(|j| (v[(j + 1) % v.len()] - v[j]).perp_dot(p - v[j]) >= 0.0)
        }) else {
            continue; // above the patch
        };
        let v = cell_polygon(&patch, i);
        let far_from_edges = v
            .iter()
            .all(|&q| overmend::distance::brute_force_distance(&patch_outer, q) > fringe + h);
        if far_from_edges && wall_distance(&wing, p) > 0.1 {
            on_shock += 1;
            assert!(
                keep[i],
                "{what}: patch cell {i} on the shock line at {p} is not kept"
            );
        }
    }
    assert!(
        on_shock >= 10,
        "{what}: {on_shock} shock-line cells checked"
    );
    // Near the wall and off the shock the wing wins: no patch cell there is kept.
    let mut near_wall = 0;
    for i in 0..patch.cells.len() {
        let v = cell_polygon(&patch, i);
        let c = v.iter().copied().sum::<DVec2>() / v.len() as f64;
        let ds = overmend::distance::feature::brute_force_polyline_distance(&outline, c);
        if wall_distance(&wing, c) < 0.08 && ds > 0.08 {
            near_wall += 1;
            assert!(
                !keep[i],
                "{what}: patch cell {i} near the wall at {c} is kept"
            );
        }
    }
    assert!(
        near_wall >= 50,
        "{what}: {near_wall} near-wall cells checked"
    );
    // The background's boundary layer is untouched.
    assert_eq!(r.quads_kept[0], r.quads_in[0], "{what}: background quads");
    let (jmax, j95, jmed) = size_jumps(r.merged.mesh());
    let f = &MergeReport::new(&r.merged).fill;
    eprintln!(
        "{what}: patch kept {kept}, blanked {blanked}, removed {}; on-shock cells {on_shock}, \
         near-wall cells {near_wall}; size jump across the fill max {jmax:.2} p95 {j95:.2} \
         median {jmed:.2}; fill {} triangles, min angle {:.1}, median {:.1}",
        removed.len(),
        f.triangles,
        f.min_angle_deg,
        f.median_min_angle_deg
    );
}

#[test]
fn naca0012_shock_patch_the_product_term_shrinks_the_patch_far_from_the_wing() {
    // Expression = difference − 2.5·d_wing·d_shock ≤ difference: the expression's kept patch
    // cells are a subset of the plain difference's, and the cells only the difference keeps
    // lie where the product term flips the sign, away from the wing.
    let run = |c: Option<&str>| {
        let comps: Vec<(String, Mesh)> = SHOCK_FILES
            .iter()
            .map(|f| (f.to_string(), read_mesh(&fixture(f)).unwrap()))
            .collect();
        merge_many(comps, &shock_opts(c, false)).unwrap()
    };
    let (expr, diff) = (run(Some(SHOCK_CRITERION)), run(None));
    let ke = &expr.steps[0].outcome.blanked.overset.keep;
    let kd = &diff.steps[0].outcome.blanked.overset.keep;
    let patch = split_polygons(&expr.steps[0].overset).unwrap().0;
    let wing = expr.steps[0].components[0].wall_polylines();
    let outline = shock_outline();
    let mut only_diff = 0;
    let mut only_diff_dw = Vec::new();
    for i in 0..ke.len() {
        assert!(
            !ke[i] || kd[i],
            "cell {i} kept by the expression, not the difference"
        );
        if kd[i] && !ke[i] {
            only_diff += 1;
            let v = cell_polygon(&patch, i);
            // Some vertex is where the product term makes the claim negative.
            let flipped = v.iter().any(|&p| {
                let db = wall_distance(&wing, p);
                let ds = overmend::distance::feature::brute_force_polyline_distance(&outline, p);
                (db - ds) - 2.5 * db * ds < 0.02 && db - ds > -0.02
            });
            assert!(
                flipped,
                "cell {i}: only the difference keeps it, but not by the term"
            );
            let c = v.iter().copied().sum::<DVec2>() / v.len() as f64;
            only_diff_dw.push(wall_distance(&wing, c));
        }
    }
    let n = |k: &[bool]| k.iter().filter(|&&b| b).count();
    only_diff_dw.sort_by(f64::total_cmp);
    eprintln!(
        "kept patch cells: expression {}, difference {}, only the difference {only_diff}; \
         their wing distance min {:.3} median {:.3}",
        n(ke),
        n(kd),
        only_diff_dw[0],
        only_diff_dw[only_diff_dw.len() / 2]
    );
    assert!(
        only_diff >= 50,
        "the product term removes {only_diff} cells"
    );
    // The term 2.5·d_wing·d_shock vanishes at the wing and grows away from it.
    assert!(only_diff_dw[0] > 0.05, "{only_diff_dw:?}");
    assert!(
        only_diff_dw[only_diff_dw.len() / 2] > 0.2,
        "{only_diff_dw:?}"
    );
    assert_valid(diff.mesh(), "shock patch, difference criterion");
}

#[test]
fn naca0012_shock_patch_smooth_transition_grades_the_fill() {
    let what = "NACA0012 shock patch, smooth transition";
    let plain = check_many_opts(
        "NACA0012 shock patch (no blend)",
        &SHOCK_FILES,
        &shock_opts(Some(SHOCK_CRITERION), false),
    );
    let smooth = check_many_opts(what, &SHOCK_FILES, &shock_opts(Some(SHOCK_CRITERION), true));
    // Same cut, only the fill differs.
    assert_eq!(
        plain.merged.steps[0].outcome.blanked,
        smooth.merged.steps[0].outcome.blanked
    );
    let (j0, j1) = (
        size_jumps(plain.merged.mesh()),
        size_jumps(smooth.merged.mesh()),
    );
    let (f0, f1) = (
        MergeReport::new(&plain.merged).fill,
        MergeReport::new(&smooth.merged).fill,
    );
    eprintln!(
        "size jump (max, p95, median) without {j0:.2?} with {j1:.2?}; fill triangles {} → {}, \
         min angle {:.1} → {:.1}, median {:.1} → {:.1}",
        f0.triangles,
        f1.triangles,
        f0.min_angle_deg,
        f1.min_angle_deg,
        f0.median_min_angle_deg,
        f1.median_min_angle_deg
    );
    assert!(j1.1 < j0.1, "p95 size jump {} vs {}", j1.1, j0.1);
    assert!(f1.triangles < f0.triangles);
    // Both reach the guaranteed angle (0.8 of --min-angle 25; measured 20.1 and 20.0).
    assert!(f0.min_angle_deg >= 20.0 && f1.min_angle_deg >= 20.0);
}

#[test]
fn cli_example_shock_patch_with_feature_and_smooth_transition() {
    // The documented command (README, "Feature-driven patch").
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("shock_merged.vtu");
    let report = dir.path().join("report.json");
    let o = Command::new(env!("CARGO_BIN_EXE_overmend"))
        .arg("merge")
        .arg(fixture("shock/shock_background.msh"))
        .arg(fixture("shock/shock_patch.msh"))
        .args(["--criterion", SHOCK_CRITERION, "--feature", "shock_patch"])
        .arg(fixture("shock/shock_outline.txt"))
        .args(["--smooth-transition", "-o"])
        .arg(&out)
        .arg("--report")
        .arg(&report)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    let mesh = read_mesh(&out).unwrap();
    assert_valid(&mesh, "cli shock patch");
    assert_eq!(validate(&mesh).regions, 1);
    // The CLI merge is the library's with the same options.
    let comps: Vec<(String, Mesh)> = SHOCK_FILES
        .iter()
        .map(|f| {
            let stem = Path::new(f).file_stem().unwrap().to_string_lossy().into();
            (stem, read_mesh(&fixture(f)).unwrap())
        })
        .collect();
    let lib = merge_many(comps, &shock_opts(Some(SHOCK_CRITERION), true)).unwrap();
    assert_eq!(mesh.cells.len(), lib.mesh().cells.len());
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert_eq!(
        json["components"][1]["kept"].as_u64().unwrap() as usize,
        lib.steps[0].outcome.blanked.overset.kept()
    );
}

#[test]
fn smooth_transition_on_the_30p30n_four_components() {
    let files = [
        "30p30n/elements/30p30n_background.msh",
        "30p30n/elements/30p30n_main.msh",
        "30p30n/elements/30p30n_slat.msh",
        "30p30n/elements/30p30n_flap.msh",
    ];
    let opts = MergeOptions {
        fill: overmend::gapfill::FillOptions {
            blend: true,
            ..Default::default()
        },
        ..Default::default()
    };
    let smooth = check_many_opts("30p30n, smooth transition", &files, &opts);
    assert_boundary_layers_kept(&smooth, "30p30n, smooth transition", &[1, 2, 3]);
    let plain = merge_many(
        files
            .iter()
            .map(|f| (f.to_string(), read_mesh(&fixture(f)).unwrap()))
            .collect(),
        &MergeOptions::default(),
    )
    .unwrap();
    let (j0, j1) = (size_jumps(plain.mesh()), size_jumps(smooth.merged.mesh()));
    let (f0, f1) = (
        MergeReport::new(&plain).fill,
        MergeReport::new(&smooth.merged).fill,
    );
    eprintln!(
        "30p30n size jump (max, p95, median) without {j0:.2?} with {j1:.2?}; fill triangles \
         {} → {}, min angle {:.1} → {:.1}, median {:.1} → {:.1}",
        f0.triangles,
        f1.triangles,
        f0.min_angle_deg,
        f1.min_angle_deg,
        f0.median_min_angle_deg,
        f1.median_min_angle_deg
    );
    assert!(f1.triangles < f0.triangles);
    assert!(j1.1 < j0.1, "p95 size jump {} vs {}", j1.1, j0.1);
}
