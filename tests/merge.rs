//! The 2D merge end to end on real meshes (ISSUE 3's "must show"): background + one overset
//! from gmsh and OpenFOAM, each output checked by the invariant checker, the area identity
//! (globally and inside the overset's domain), one region, walls and far field complete and
//! nothing else on the boundary, and OpenFOAM's checkMesh on its one-cell slab.
#![cfg(feature = "cgal")]

mod common;
#[path = "common/merge_checks.rs"]
mod merge_checks;

use std::path::Path;
use std::process::Command;

use glam::DVec2;
use overmend::gapfill::{CellSource, ORIGIN_FILL};
use overmend::io::{read_mesh, write_mesh};
use overmend::merge::{merge_many, merge_two, MergeOptions};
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
    let merged =
        merge_many(comps, &MergeOptions::default()).unwrap_or_else(|e| panic!("{what}: {e}"));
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
