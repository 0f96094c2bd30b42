//! Fill quality on every bundled 2D case and on 30P30N meshes made with other gmsh settings
//! (issue 14): every fill triangle's smallest angle at least 20 degrees (the guaranteed
//! angle, 0.8 of the default `--min-angle` 25), the output valid, one region, with the area
//! identity; the clean-up gives way only with triangles that have no wall edge (never a
//! boundary-layer quad), and the report lists every fill triangle still under the guaranteed
//! angle with its cause. The distribution and the kept-cell fraction per component are
//! printed (`--nocapture`); `FILL_ANGLE_MEASURE=1` prints without asserting the bound,
//! `FILL_ANGLE_TARGET` sets `--min-angle`, `FILL_ANGLE_SCALES` the gmsh size factors,
//! `FILL_ANGLE_NATIVE=1` the native kernels.
#![cfg(feature = "cgal")]

mod common;

use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};

use glam::DVec2;

use overmend::case::Case;
use overmend::gapfill::ORIGIN_FILL;
use overmend::holecut::Reason;
use overmend::io::read_mesh;
use overmend::merge::{merge_many, MergeOptions, MergeReport, MergedMany};
use overmend::mesh::polysplit::{min_angle, split_polygons};
use overmend::mesh::{validate, CellKind, Mesh};

use common::{assert_valid, fixture};

/// The angle every fill triangle reaches (degrees).
const BOUND: f64 = 20.0;

/// Fill triangles' smallest angles, sorted.
fn fill_angles(out: &Mesh) -> Vec<f64> {
    let origin = &out.cell_field("origin").expect("origin").data;
    let mut a: Vec<f64> = (0..out.cells.len())
        .filter(|&i| origin[i] == ORIGIN_FILL && out.cells.kind(i) == CellKind::Triangle)
        .map(|i| {
            let p = out
                .cells
                .nodes(i)
                .iter()
                .map(|&n| out.points[n as usize].truncate());
            let p: Vec<_> = p.collect();
            min_angle(p[0], p[1], p[2]).to_degrees()
        })
        .collect();
    a.sort_by(f64::total_cmp);
    a
}

/// Prints the fill's angle distribution and each component's kept fraction; checks the
/// output, the give-way and the report's list of the triangles under the `guaranteed` angle;
/// asserts the smallest fill angle at least `bound`. Returns the report.
fn check(what: &str, m: &MergedMany, guaranteed: f64, bound: f64) -> MergeReport {
    let out = m.mesh();
    assert_valid(out, what);
    assert_eq!(validate(out).regions, 1, "{what}: regions");
    let r = MergeReport::new(m);
    assert!(
        r.area.relative_error.abs() <= 1e-4,
        "{what}: area identity {:?}",
        r.area
    );
    let a = fill_angles(out);
    let under = |x: f64| a.iter().filter(|&&v| v < x).count();
    eprintln!(
        "{what}: {} fill triangles, min {:.2}, median {:.2}, <20: {} ({:.2} %), <10: {}",
        a.len(),
        a[0],
        a[a.len() / 2],
        under(20.0),
        100.0 * under(20.0) as f64 / a.len() as f64,
        under(10.0)
    );
    for c in &r.components {
        eprintln!(
            "  {}: kept {} of {} ({:.4}), quads {} of {}, removed {:?}",
            c.name,
            c.kept,
            c.cells_in,
            c.kept as f64 / c.cells_in as f64,
            c.quads_kept,
            c.quads_in,
            c.removed
        );
    }
    for (st, s) in m.steps.iter().zip(&r.steps) {
        for u in &s.fill_under_target {
            eprintln!("  {} step: {u:?}", s.overset);
        }
        // Only triangles without a wall or far-field edge gave way.
        let b = &st.outcome.blanked;
        for (mesh, cut) in [(&st.background, &b.background), (&st.overset, &b.overset)] {
            let mesh = split_polygons(mesh).unwrap().0;
            let walls = boundary_edges(&mesh);
            for x in cut
                .removed
                .iter()
                .filter(|x| x.reason == Reason::FillQuality)
            {
                let n = mesh.cells.nodes(x.cell);
                assert_eq!(mesh.cells.kind(x.cell), CellKind::Triangle, "{what}");
                assert!(
                    (0..3).all(|k| !walls.contains(&key(n[k], n[(k + 1) % 3]))),
                    "{what}: cell {} on a wall gave way",
                    x.cell
                );
            }
        }
    }
    // Every fill triangle of the output under the guaranteed angle is listed by its step.
    let listed: Vec<[f64; 2]> = r
        .steps
        .iter()
        .flat_map(|s| s.fill_under_target.iter().map(|u| u.at))
        .collect();
    let origin = &out.cell_field("origin").unwrap().data;
    let target = guaranteed;
    for i in (0..out.cells.len()).filter(|&i| origin[i] == ORIGIN_FILL) {
        let p: Vec<DVec2> = out
            .cells
            .nodes(i)
            .iter()
            .map(|&n| out.points[n as usize].truncate())
            .collect();
        if min_angle(p[0], p[1], p[2]).to_degrees() < target {
            let c = (p[0] + p[1] + p[2]) / 3.0;
            assert!(
                listed
                    .iter()
                    .any(|l| DVec2::from(*l).distance(c) <= 1e-12 * (1.0 + c.length())),
                "{what}: fill triangle at {c} under {target} not listed"
            );
        }
    }
    if std::env::var_os("FILL_ANGLE_MEASURE").is_none() {
        assert!(a[0] >= bound, "{what}: smallest fill angle {:.2}", a[0]);
    }
    r
}

fn key(a: u32, b: u32) -> (u32, u32) {
    (a.min(b), a.max(b))
}

/// Edges used by one cell of `m`.
fn boundary_edges(m: &Mesh) -> HashSet<(u32, u32)> {
    let mut uses: HashMap<(u32, u32), usize> = HashMap::new();
    for (_, n) in m.cells.iter() {
        for k in 0..n.len() {
            *uses.entry(key(n[k], n[(k + 1) % n.len()])).or_default() += 1;
        }
    }
    uses.into_iter()
        .filter(|&(_, u)| u == 1)
        .map(|(e, _)| e)
        .collect()
}

fn merge_files(files: &[PathBuf], opts: &MergeOptions) -> MergedMany {
    let comps = files
        .iter()
        .map(|f| {
            let name = f.file_stem().unwrap().to_string_lossy().into_owned();
            (name, read_mesh(f).unwrap())
        })
        .collect();
    let mut opts = opts.clone();
    if std::env::var_os("FILL_ANGLE_NATIVE").is_some() {
        opts.backend = overmend::kernels::Backend::Native;
    }
    if let Ok(t) = std::env::var("FILL_ANGLE_TARGET") {
        opts.fill.min_angle_deg = t.parse().unwrap();
    }
    merge_many(comps, &opts).unwrap()
}

fn fixtures(rel: &[&str]) -> Vec<PathBuf> {
    rel.iter().map(|f| fixture(f)).collect()
}

fn merge_case(rel: &str) -> MergedMany {
    let case = Case::load(&fixture(rel)).unwrap();
    let mut opts = MergeOptions::default();
    case.apply_options(&mut opts).unwrap();
    case.session(opts).unwrap().merge().unwrap()
}

#[test]
fn naca0012_and_its_patches() {
    let d = MergeOptions::default();
    let m = merge_files(
        &fixtures(&[
            "naca0012/naca0012_background.msh",
            "naca0012/naca0012_nearbody.msh",
        ]),
        &d,
    );
    check("naca0012", &m, BOUND, BOUND);
    let m = merge_files(
        &fixtures(&["naca0012/naca0012_nearbody.msh", "patch/wake_patch.msh"]),
        &d,
    );
    check("wake patch", &m, BOUND, BOUND);
    let mut opts = MergeOptions::default();
    opts.cut.criterion =
        overmend::interface::Criterion::expression("(d_bg - d_ov) - 2.5*d_bg*d_ov").unwrap();
    let outline =
        overmend::distance::feature::read_feature_file(&fixture("shock/shock_outline.txt"))
            .unwrap();
    opts.features.0.insert(1, outline);
    let m = merge_files(
        &fixtures(&["shock/shock_background.msh", "shock/shock_patch.msh"]),
        &opts,
    );
    check("shock patch", &m, BOUND, BOUND);
}

#[test]
fn thirty_p30n_fixtures() {
    let files = [
        "30p30n/elements/30p30n_background.msh",
        "30p30n/elements/30p30n_main.msh",
        "30p30n/elements/30p30n_slat.msh",
        "30p30n/elements/30p30n_flap.msh",
    ];
    let m = merge_files(&fixtures(&files[..2]), &MergeOptions::default());
    check("30p30n main", &m, BOUND, BOUND);
    let m = merge_files(&fixtures(&files), &MergeOptions::default());
    check("30p30n four", &m, BOUND, BOUND);
    let m = merge_case("30p30n/case.toml");
    check("30p30n case (slat +4 deg)", &m, BOUND, BOUND);
}

#[test]
fn shared_walls() {
    let d = MergeOptions::default();
    let m = merge_files(
        &fixtures(&[
            "naca0012/naca0012_nearbody.msh",
            "shared_wall/naca0012_le_block.msh",
        ]),
        &d,
    );
    check("shared wall 1 (le block)", &m, BOUND, BOUND);
    let m = merge_files(
        &fixtures(&[
            "30p30n/elements/30p30n_flap.msh",
            "shared_wall/flap_te_patch.msh",
        ]),
        &d,
    );
    check("shared wall 2 (flap te patch)", &m, BOUND, BOUND);
    let m = merge_files(
        &fixtures(&[
            "naca0012/naca0012_nearbody.msh",
            "shared_wall/naca0012_nearbody_fine.msh",
        ]),
        &d,
    );
    check("shared wall, the airfoil meshed twice", &m, BOUND, BOUND);
    let m = merge_files(
        &fixtures(&[
            "naca0012/naca0012_background.msh",
            "naca0012/naca0012_nearbody.msh",
            "shared_wall/naca0012_le_block.msh",
        ]),
        &d,
    );
    check("shared wall, disc + near-body + block", &m, BOUND, BOUND);
}

#[test]
fn openfoam_cases() {
    let d = MergeOptions::default();
    for (what, files) in [
        (
            "cylinder",
            [
                "openfoam/cylinder/cylinder_background.vtk",
                "openfoam/cylinder/cylinder_nearbody.vtk",
            ],
        ),
        (
            "aeroFoil",
            [
                "openfoam/aeroFoil/aeroFoil_background.vtk",
                "openfoam/aeroFoil/aeroFoil_nearbody.vtk",
            ],
        ),
    ] {
        let m = merge_files(&fixtures(&files), &d);
        check(what, &m, BOUND, BOUND);
    }
    let rotors = "openfoam/twoSimpleRotors/twoSimpleRotors";
    for (what, suffix) in [
        ("twoSimpleRotors", ""),
        ("twoSimpleRotors without walls", "_nowalls"),
    ] {
        let files = [
            format!("{rotors}_background.msh"),
            format!("{rotors}_rotor1{suffix}.msh"),
            format!("{rotors}_rotor2{suffix}.msh"),
        ];
        let files: Vec<&str> = files.iter().map(|f| f.as_str()).collect();
        let m = merge_files(&fixtures(&files), &d);
        check(what, &m, BOUND, BOUND);
    }
}

/// The 30P30N components meshed by gmsh from the fixtures' .geo files at size factor
/// `scale` (scripts/bench_geo.py writes them), into the test's target directory (reused).
fn other_settings(scale: &str) -> Option<Vec<PathBuf>> {
    if !common::have_gmsh() {
        return None;
    }
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("fill-angle-30p30n");
    let geo = dir.join("geo");
    let st = std::process::Command::new("python3")
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/bench_geo.py"))
        .arg(&geo)
        .status()
        .unwrap();
    assert!(st.success());
    let out = dir.join(format!("s{scale}"));
    std::fs::create_dir_all(&out).unwrap();
    let mut files = Vec::new();
    for m in ["background", "main", "slat", "flap"] {
        let msh = out.join(format!("30p30n_{m}.msh"));
        if !msh.exists() {
            let tmp = out.join(format!("30p30n_{m}.tmp.msh"));
            let st = std::process::Command::new("gmsh")
                .args(["-2", "-clscale", scale, "-format", "msh22", "-v", "1"])
                .arg(geo.join(format!("30p30n_{m}.geo")))
                .arg("-o")
                .arg(&tmp)
                .output()
                .unwrap();
            assert!(
                st.status.success(),
                "{}",
                String::from_utf8_lossy(&st.stderr)
            );
            std::fs::rename(&tmp, &msh).unwrap();
        }
        files.push(msh);
    }
    Some(files)
}

#[test]
fn thirty_p30n_other_gmsh_settings() {
    let scales: Vec<String> = std::env::var("FILL_ANGLE_SCALES")
        .map(|s| s.split(',').map(String::from).collect())
        .unwrap_or_else(|_| vec!["0.7".into(), "1.5".into()]);
    for s in &scales {
        let Some(files) = other_settings(s) else {
            return;
        };
        let m = merge_files(&files, &MergeOptions::default());
        check(&format!("30p30n four, gmsh -clscale {s}"), &m, BOUND, BOUND);
    }
}

/// With a higher target (`--min-angle 30`, 24 degrees guaranteed) the repair alone does not
/// reach it behind the wake patch: the clean-up gives way there (two triangles of the
/// near-body mesh, no quad) and the refill reaches it. Beside the flap's shared wall it
/// cannot (the winner's cells and the loser's cut boundary layer stay): what is left is
/// listed with its cause and place, in the report and its summary.
#[test]
fn a_higher_target_makes_the_clean_up_give_way_and_lists_what_is_left() {
    let mut opts = MergeOptions::default();
    opts.fill.min_angle_deg = 30.0;
    let files = fixtures(&["naca0012/naca0012_nearbody.msh", "patch/wake_patch.msh"]);
    let r = check(
        "wake patch, --min-angle 30",
        &merge_files(&files, &opts),
        24.0,
        24.0,
    );
    let near = &r.components[0];
    assert!(
        near.removed.get("FillQuality").is_some_and(|&n| n > 0),
        "{near:?}"
    );
    let at_default = MergeReport::new(&merge_files(&files, &MergeOptions::default()));
    assert_eq!(near.quads_kept, at_default.components[0].quads_kept);
    assert!(r.steps[0].fill_under_target.is_empty());

    let files = fixtures(&[
        "30p30n/elements/30p30n_flap.msh",
        "shared_wall/flap_te_patch.msh",
    ]);
    let r = check(
        "flap te patch, --min-angle 30",
        &merge_files(&files, &opts),
        24.0,
        15.0,
    );
    let left = &r.steps[0].fill_under_target;
    assert!(!left.is_empty());
    for u in left {
        assert!(u.angle_deg < 24.0);
        // At the flap's trailing edge, where the patch's hem meets the cut boundary layer.
        assert!(
            DVec2::from(u.at).distance(DVec2::new(0.475, -0.023)) < 0.01,
            "{u:?}"
        );
    }
    let summary = r.summary();
    assert!(
        summary.contains("fill triangle under the guaranteed angle"),
        "{summary}"
    );
}

/// Polygon area and area centroid of cell `i`.
fn area_centroid(m: &Mesh, i: usize) -> (f64, DVec2) {
    let p: Vec<DVec2> = m
        .cells
        .nodes(i)
        .iter()
        .map(|&n| m.points[n as usize].truncate())
        .collect();
    let (mut a, mut c) = (0.0, DVec2::ZERO);
    for k in 0..p.len() {
        let (u, v) = (p[k], p[(k + 1) % p.len()]);
        let cr = u.perp_dot(v);
        a += cr;
        c += (u + v) * cr;
    }
    (a.abs() / 2.0, c / (3.0 * a))
}

/// Distance from `x` to the segment `a`-`b`.
fn segment_distance(x: DVec2, a: DVec2, b: DVec2) -> f64 {
    let e = b - a;
    let t = ((x - a).dot(e) / e.length_squared()).clamp(0.0, 1.0);
    (a + e * t).distance(x)
}

/// Issue 12: simpleFoam with the airFoil2D tutorial's SIMPLE blew up (floating-point
/// exception at iteration 28) on this merge, in the components' own wall-resolved
/// boundary-layer cells (the main element's cove, the flap's pressure side, the slat cove's
/// triangles), 21 to 64 mm from the nearest fill triangle; a single-domain NACA0012 mesh
/// without any merge diverges the same way once its first layer is as thin (3e-5 chord), and
/// the merged mesh's worst faces are the main element's (checkMesh: 76.4° non-orthogonality,
/// volume ratio 0.0076 in its cove corners). This keeps the merge out of it: no fill triangle
/// inside a boundary layer or against a quad, and the fill's faces far better than the
/// components' worst. Face measures as checkMesh's: the angle between the centre-to-centre
/// line and the face normal, the smaller over the larger cell area.
#[test]
fn thirty_p30n_tutorial_simple_blowup_cells_are_the_components() {
    let m = merge_case("30p30n/case.toml");
    let out = m.mesh();
    let origin = &out.cell_field("origin").expect("origin").data;
    let pts = out.points_2d();
    let mut edge_cells: HashMap<(u32, u32), Vec<usize>> = HashMap::new();
    for (i, (_, n)) in out.cells.iter().enumerate() {
        for k in 0..n.len() {
            edge_cells
                .entry(key(n[k], n[(k + 1) % n.len()]))
                .or_default()
                .push(i);
        }
    }
    // Each element's boundary-layer thickness (make_geo.py: first height, ratio 1.2,
    // layers), by the origin of the cell on the wall: 1 main, 2 slat, 3 flap.
    let layer = |h1: f64, n: i32| h1 * (1.2f64.powi(n) - 1.0) / 0.2;
    let thickness = [0.0, layer(5e-5, 12), layer(2e-5, 10), layer(3e-5, 12)];
    let walls: Vec<(DVec2, DVec2, f64)> = out
        .boundary
        .iter()
        .enumerate()
        .filter(|&(i, _)| out.marker_name(out.boundary_marker[i]) == Some("wall"))
        .map(|(_, (_, n))| {
            let c = edge_cells[&key(n[0], n[1])][0];
            let t = thickness[origin[c] as usize];
            (pts[n[0] as usize], pts[n[1] as usize], t)
        })
        .collect();
    assert!(walls.len() > 500, "wall edges {}", walls.len());
    // The smallest distance from `x` to a wall less that wall's boundary-layer thickness.
    let clearance = |x: DVec2| {
        walls
            .iter()
            .map(|&(a, b, t)| segment_distance(x, a, b) - t)
            .fold(f64::INFINITY, f64::min)
    };
    let fill: Vec<usize> = (0..out.cells.len())
        .filter(|&i| origin[i] == ORIGIN_FILL)
        .collect();
    let nearest = fill
        .iter()
        .flat_map(|&i| out.cells.nodes(i).iter().map(|&n| pts[n as usize]))
        .map(clearance)
        .fold(f64::INFINITY, f64::min);
    let geo: Vec<(f64, DVec2)> = (0..out.cells.len())
        .map(|i| area_centroid(out, i))
        .collect();
    // (largest non-orthogonality in degrees, smallest area ratio) over the faces of fill
    // cells and over the faces between component cells.
    let (mut on_fill, mut kept) = ((0.0f64, 1.0f64), (0.0f64, 1.0f64));
    for (&(a, b), cells) in &edge_cells {
        let &[c, d] = cells.as_slice() else { continue };
        if origin[c] == ORIGIN_FILL || origin[d] == ORIGIN_FILL {
            for &e in [c, d].iter().filter(|&&e| origin[e] != ORIGIN_FILL) {
                assert_ne!(
                    out.cells.kind(e),
                    CellKind::Quad,
                    "a fill triangle against quad {e} (origin {})",
                    origin[e]
                );
            }
        }
        let normal = (pts[b as usize] - pts[a as usize]).perp().normalize();
        let link = (geo[d].1 - geo[c].1).normalize();
        let angle = normal.dot(link).abs().min(1.0).acos().to_degrees();
        let ratio = geo[c].0.min(geo[d].0) / geo[c].0.max(geo[d].0);
        let w = if origin[c] == ORIGIN_FILL || origin[d] == ORIGIN_FILL {
            &mut on_fill
        } else {
            &mut kept
        };
        *w = (w.0.max(angle), w.1.min(ratio));
    }
    eprintln!(
        "30p30n case: {} fill triangles, the nearest fill vertex {nearest:.3e} outside a \
         boundary layer; faces of fill cells: non-orthogonality max {:.1}°, area ratio min \
         {:.3}; faces between component cells: {:.1}°, {:.4}",
        fill.len(),
        on_fill.0,
        on_fill.1,
        kept.0,
        kept.1
    );
    assert!(
        nearest > 0.0,
        "a fill vertex {nearest} inside a boundary layer"
    );
    assert!(on_fill.0 < 50.0 && on_fill.1 > 0.1, "{on_fill:?}");
    assert!(
        on_fill.0 < kept.0 && on_fill.1 > kept.1,
        "{on_fill:?} {kept:?}"
    );
}
