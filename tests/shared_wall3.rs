//! Shared walls in 3D through the CLI (issue 11, case 3): a structured hexahedral block
//! (gmsh transfinite + recombine, extruded) sitting on part of a cylinder's wall, over a
//! tetrahedral background of the cylinder in a box; both discretize the same cylinder
//! (radius 0.5) with other points (tests/fixtures/shared_wall, regenerate.sh). The block
//! wins the wall (merge order): the output is checked by the invariant checker (conformity,
//! the DLR-TAU sub-tetrahedron check), for one region, the volume identity, a boundary that
//! is exactly the background's far field plus one watertight wall made of the block's kept
//! wall, the background's remaining wall and the zipper, the wall-area and volume bounds, and
//! OpenFOAM's checkMesh; discretizations further apart than the tolerance are refused.
#![cfg(all(feature = "cgal", feature = "tetgen"))]

mod common;

use std::collections::{BTreeMap, BTreeSet};

use glam::DVec3;
use overmend::component3::{transform_mesh3, Rigid3};
use overmend::io::read_mesh;
use overmend::mesh::shells::shells;
use overmend::mesh::{validate, Mesh};

use common::solid_checks::{boundary_of, regions, rel};
use common::{assert_valid, fixture, run_overmend};

const BACKGROUND: &str = "shared_wall/cylinder_background.msh";
const BLOCK: &str = "shared_wall/cylinder_hex_block.msh";
/// The cylinder (case 3) and the sphere (case 4) both walls discretize.
const RADIUS: f64 = 0.5;

/// One case: the inputs, their markers, and the wall surface.
struct Case {
    what: &'static str,
    background: &'static str,
    block: &'static str,
    far_field: &'static str,
    bg_wall: &'static str,
    /// Distance of a point from the analytic wall's axis or centre.
    radius: fn(DVec3) -> f64,
    /// Largest fraction of its area an inscribed face with longest edge h falls short of
    /// the analytic surface by.
    area_fraction: fn(f64) -> f64,
    /// Floors of the zipper's smallest angle and the fill's smallest dihedral angle (degrees).
    zipper_floor: f64,
    fill_floor: f64,
    /// More `merge` flags (a motion of the block), the block's motion they give (to compare
    /// against the block as placed), and whether to run once before through a prepare cache
    /// and check the run reuses both prepares.
    flags: &'static [&'static str],
    moved: Option<Rigid3>,
    cached: bool,
}

/// A boundary face keyed by its vertices' exact coordinates (sorted).
type Key = Vec<[u64; 3]>;

/// Per boundary face of `m` carrying one of the markers `names`: its vertices.
fn marked_faces(m: &Mesh, names: &[&str]) -> BTreeMap<Key, Vec<DVec3>> {
    m.boundary
        .iter()
        .zip(&m.boundary_marker)
        .filter(|(_, &mk)| {
            m.markers
                .get(mk as usize)
                .is_some_and(|x| names.contains(&x.name.as_str()))
        })
        .map(|((_, n), _)| {
            let p: Vec<DVec3> = n.iter().map(|&i| m.points[i as usize]).collect();
            let mut k: Key = p.iter().map(|q| q.to_array().map(f64::to_bits)).collect();
            k.sort_unstable();
            (k, p)
        })
        .collect()
}

/// Area of a triangle or a quad (split on the 0–2 diagonal, as the merge splits them).
fn face_area(p: &[DVec3]) -> f64 {
    let tri = |a: DVec3, b: DVec3, c: DVec3| 0.5 * (b - a).cross(c - a).length();
    match p.len() {
        3 => tri(p[0], p[1], p[2]),
        _ => tri(p[0], p[1], p[2]) + tri(p[0], p[2], p[3]),
    }
}

fn area(faces: &BTreeMap<Key, Vec<DVec3>>) -> f64 {
    faces.values().map(|p| face_area(p)).sum()
}

fn longest_edge(faces: &BTreeMap<Key, Vec<DVec3>>) -> f64 {
    faces
        .values()
        .flat_map(|p| (0..p.len()).map(move |k| (p[(k + 1) % p.len()] - p[k]).length()))
        .fold(0.0, f64::max)
}

fn min_angle_deg(p: &[DVec3]) -> f64 {
    (0..3)
        .map(|k| {
            let (a, b, c) = (p[k], p[(k + 1) % 3], p[(k + 2) % 3]);
            (b - a).angle_between(c - a).to_degrees()
        })
        .fold(180.0, f64::min)
}

fn merge(extra: &[&str], dir: &std::path::Path) -> (Option<i32>, String) {
    merge_files(BACKGROUND, BLOCK, extra, dir)
}

fn merge_files(
    background: &str,
    block: &str,
    extra: &[&str],
    dir: &std::path::Path,
) -> (Option<i32>, String) {
    let mut args: Vec<String> = vec![
        "merge".into(),
        fixture(background).display().to_string(),
        fixture(block).display().to_string(),
        "-o".into(),
        dir.join("out.msh").display().to_string(),
        "--report".into(),
        dir.join("report.json").display().to_string(),
    ];
    args.extend(extra.iter().map(|s| s.to_string()));
    let (code, _, err) = run_overmend(&args);
    (code, err)
}

#[test]
fn a_hexahedral_block_on_a_cylinder_wall_wins_it_and_is_zipped_in() {
    check(&Case {
        what: "block on the cylinder",
        background: BACKGROUND,
        block: BLOCK,
        far_field: "farfield",
        bg_wall: "cylinder",
        radius: |p| p.truncate().length(),
        // A chord of length h spans θ = 2 asin(h / 2R); a face on a cylinder falls short of
        // it by at most 1 − sin(θ/2)/(θ/2) ≤ θ²/24.
        area_fraction: |h| {
            let theta = 2.0 * (h / (2.0 * RADIUS)).asin();
            theta * theta / 24.0
        },
        // Measured 17.4 degrees (6.9 before background points next to the hem were
        // degenerated); the fill 12.5.
        zipper_floor: 15.0,
        fill_floor: 12.0,
        flags: &[],
        moved: None,
        cached: false,
    });
}

/// Case 4: a hexahedral cap on the sphere of the prism-layered near-body mesh (used as the
/// background: its outer sphere is the far field).
#[test]
fn a_hexahedral_cap_on_a_sphere_wins_its_wall_and_is_zipped_in() {
    check(&Case {
        what: "cap on the sphere",
        background: "sphere/sphere_overset.msh",
        block: "shared_wall/sphere_cap_block.msh",
        far_field: "fringe",
        bg_wall: "sphere",
        radius: |p| p.length(),
        // A flat triangle with edges a, b, c inscribed in a sphere of radius R is short of
        // its spherical triangle by (a² + b² + c²)/(24 R²) of its area to leading order:
        // at most h²/(8R²) with h its longest edge (twice that for the higher orders).
        area_fraction: |h| 2.0 * h * h / (8.0 * RADIUS * RADIUS),
        // Measured: zipper 17.1 degrees; the fill 6.5: the background's prism layer (first
        // cell 0.005 high under 0.07 wide faces) ends beside the strip, and the thin gap over
        // the strip's edge holds flat tetrahedra the smoothing does not lift.
        zipper_floor: 15.0,
        fill_floor: 6.0,
        flags: &[],
        moved: None,
        cached: false,
    });
}

/// The block rotated by 20° about the cylinder's axis (still on its wall, over other
/// background faces), its prepare read from the cache a first unmoved run wrote.
#[test]
fn the_block_rotated_along_the_cylinder_wall_reuses_its_prepare_and_is_zipped_in() {
    check(&Case {
        what: "block rotated on the cylinder",
        background: BACKGROUND,
        block: BLOCK,
        far_field: "farfield",
        bg_wall: "cylinder",
        radius: |p| p.truncate().length(),
        area_fraction: |h| {
            let theta = 2.0 * (h / (2.0 * RADIUS)).asin();
            theta * theta / 24.0
        },
        zipper_floor: 15.0,
        fill_floor: 12.0,
        flags: &[
            "--rotate",
            "cylinder_hex_block",
            "0",
            "0",
            "1",
            "20",
            "--pivot3",
            "cylinder_hex_block",
            "0",
            "0",
            "0",
        ],
        moved: Some(Rigid3::new(DVec3::Z, 20.0, DVec3::ZERO, DVec3::ZERO).unwrap()),
        cached: true,
    });
}

fn check(case: &Case) {
    let what = case.what;
    let dir = tempfile::tempdir().unwrap();
    let debug = dir.path().join("debug");
    let cache = dir.path().join("cache");
    let picture = dir.path().join("slice.png");
    let mut flags: Vec<&str> = vec![
        "--debug-dir",
        debug.to_str().unwrap(),
        "--picture",
        picture.to_str().unwrap(),
    ];
    flags.extend(case.flags);
    if case.cached {
        flags.extend(["--cache", cache.to_str().unwrap()]);
        let first = tempfile::tempdir().unwrap();
        let (code, err) = merge_files(
            case.background,
            case.block,
            &["--cache", cache.to_str().unwrap()],
            first.path(),
        );
        assert_eq!(code, Some(0), "{err}");
    }
    let (code, err) = merge_files(case.background, case.block, &flags, dir.path());
    assert_eq!(code, Some(0), "{err}");
    eprintln!("{err}");
    let out = read_mesh(&dir.path().join("out.msh")).unwrap();
    let rep: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("report.json")).unwrap())
            .unwrap();
    let bg = read_mesh(&fixture(case.background)).unwrap();
    let block = read_mesh(&fixture(case.block)).unwrap();
    let block = match &case.moved {
        Some(r) => transform_mesh3(&block, r),
        None => block,
    };
    if case.cached {
        for c in rep["components"].as_array().unwrap() {
            assert_eq!(c["prepare"]["cache"], "hit", "{what}: {c}");
        }
    }

    // Everything every 3D merge guarantees.
    assert_valid(&out, what);
    assert_eq!(regions(&out), 1, "{what}: one region");
    assert_eq!(
        validate(&out).unmarked_boundary_facets,
        0,
        "{what}: unmarked"
    );
    let (outer, walls, enclosed) = boundary_of(&out);
    let (bg_outer, bg_walls, bg_enclosed) = boundary_of(&bg);
    assert!(rel(outer, bg_outer) < 1e-12, "{what}: outer {outer}");
    let volume = out.total_measure();
    assert!(
        rel(volume, enclosed) < 1e-9,
        "{what}: volume {volume} vs {enclosed}"
    );

    // The boundary: the background's far field exactly, and one watertight wall (a closed
    // shell) made of the block's kept wall, the background's remaining wall and the zipper.
    assert_eq!(walls.len(), 1, "{what}: one wall shell: {walls:?}");
    let far = marked_faces(&out, &[case.far_field]);
    assert!(
        far.keys().eq(marked_faces(&bg, &[case.far_field]).keys()),
        "{what}: the far field is the background's"
    );
    let wall = marked_faces(&out, &[case.bg_wall, "wall"]);
    assert_eq!(
        far.len() + wall.len(),
        out.boundary.len(),
        "{what}: no boundary face but far field and wall"
    );
    let shell_faces: usize = shells(&out)
        .unwrap()
        .iter()
        .filter(|s| !s.outer)
        .map(|s| s.faces.len())
        .sum();
    assert_eq!(
        shell_faces,
        wall.len(),
        "{what}: the wall shell is the wall"
    );
    let bg_wall = marked_faces(&bg, &[case.bg_wall]);
    let block_wall = marked_faces(&block, &["wall"]);
    let kept: BTreeMap<Key, Vec<DVec3>> = wall
        .iter()
        .filter(|(k, _)| block_wall.contains_key(*k))
        .map(|(k, p)| (k.clone(), p.clone()))
        .collect();
    let remaining: BTreeMap<Key, Vec<DVec3>> = wall
        .iter()
        .filter(|(k, _)| bg_wall.contains_key(*k))
        .map(|(k, p)| (k.clone(), p.clone()))
        .collect();
    let zipper: BTreeMap<Key, Vec<DVec3>> = wall
        .iter()
        .filter(|(k, _)| !block_wall.contains_key(*k) && !bg_wall.contains_key(*k))
        .map(|(k, p)| (k.clone(), p.clone()))
        .collect();
    assert!(!kept.is_empty() && !zipper.is_empty(), "{what}: pieces");
    // Zipper triangles have no new point: every vertex is a wall vertex of one input, so on
    // the cylinder (to rounding) and conformal with both hems.
    let wall_points: BTreeSet<[u64; 3]> = bg_wall
        .keys()
        .chain(block_wall.keys())
        .flatten()
        .copied()
        .collect();
    for (k, p) in &zipper {
        assert_eq!(p.len(), 3, "{what}: zipper faces are triangles");
        assert!(
            k.iter().all(|v| wall_points.contains(v)),
            "{what}: zipper vertex"
        );
        for q in p {
            let r = (case.radius)(*q);
            assert!(
                (r - RADIUS).abs() < 1e-12,
                "{what}: zipper vertex off the wall {q}"
            );
        }
    }
    // And the zipper triangles lie on the wall within the tolerance (their centroids, the
    // furthest off an inscribed triangle's plane up to its edges' sagitta).
    let tol = rep["steps"][0]["shared_wall"]["tolerance_max"]
        .as_f64()
        .unwrap();
    for p in zipper.values() {
        let c = (p[0] + p[1] + p[2]) / 3.0;
        let off = (RADIUS - (case.radius)(c)).abs();
        assert!(
            off <= tol,
            "{what}: zipper triangle {off:.3e} off the wall at {c}"
        );
    }
    // Wall area: the output's wall is the three pieces, nothing else.
    let (a_kept, a_rem, a_zip, a_wall) =
        (area(&kept), area(&remaining), area(&zipper), area(&wall));
    assert!((a_wall - (a_kept + a_rem + a_zip)).abs() <= 1e-12 * a_wall);
    assert!(rel(a_wall, walls[0]) < 1e-12);
    // The report's pieces are these.
    let sw = &rep["steps"][0]["shared_wall"];
    let num = |k: &str| sw[k].as_f64().unwrap_or_else(|| panic!("{k}: {sw}"));
    let block_name = std::path::Path::new(case.block).file_stem().unwrap();
    assert_eq!(sw["winner"], block_name.to_str().unwrap());
    assert!(
        rel(num("kept_area"), a_kept) < 1e-9,
        "{what}: kept {a_kept} {sw}"
    );
    assert!(
        rel(num("zipper_area"), a_zip) < 1e-9,
        "{what}: zipper {a_zip} {sw}"
    );
    let a_bg = area(&bg_wall);
    let a_deg = a_bg - a_rem;
    assert!(
        rel(num("degenerated_area"), a_deg) < 1e-9,
        "{what}: degenerated {a_deg}"
    );
    assert_eq!(
        sw["zipper_triangles"].as_u64().unwrap() as usize,
        zipper.len()
    );
    assert!(num("max_distance") <= num("tolerance_max"));
    // Bound: the kept wall + zipper and the degenerated wall are two inscribed polyhedral
    // discretizations of the same piece of the analytic wall, each short of it by at most
    // `area_fraction` of its longest edge, so the wall areas agree to that on the
    // degenerated area.
    let h = longest_edge(&bg_wall).max(longest_edge(&zipper));
    let bound = a_deg * (case.area_fraction)(h);
    let diff = a_wall - bg_walls[0];
    assert!(
        diff.abs() <= bound,
        "{what}: wall {a_wall} vs background wall {} ({diff:.3e} > {bound:.3e})",
        bg_walls[0]
    );
    // Volume: the two discretizations of the degenerated piece lie within the tolerance.
    let dv = volume - bg_enclosed;
    let vbound = a_deg * num("tolerance_max");
    assert!(dv.abs() <= vbound, "{what}: volume {dv:.3e} > {vbound:.3e}");
    eprintln!(
        "{what}: wall {a_wall:.6} (kept {a_kept:.6} + remaining {a_rem:.6} + zipper \
         {a_zip:.6}), background wall {:.6}: {diff:.2e} (bound {bound:.2e}); volume {dv:.2e} \
         (bound {vbound:.2e})",
        bg_walls[0]
    );
    // The zipper's smallest angle, reported and measured.
    let zmin = zipper
        .values()
        .map(|p| min_angle_deg(p))
        .fold(90.0, f64::min);
    assert!(
        (zmin - num("zipper_min_angle_deg")).abs() < 1e-9,
        "{zmin} {sw}"
    );
    assert!(
        zmin >= case.zipper_floor,
        "{what}: zipper smallest angle {zmin}"
    );
    let dih = rep["steps"][0]["fill"]["min_dihedral_deg"]
        .as_f64()
        .unwrap();
    assert!(dih >= case.fill_floor, "{what}: fill {dih}");
    eprintln!("{what}: zipper smallest angle {zmin:.2}°, fill smallest dihedral {dih:.2}°");
    // The slice picture decodes; the debug dump holds the pieces.
    let png = png::Decoder::new(std::fs::File::open(&picture).unwrap());
    let info = png.read_info().unwrap().info().clone();
    assert!(info.width > 100 && info.height > 100);
    let dump = std::fs::metadata(debug.join("step1_shared_wall.vtu")).unwrap();
    assert!(dump.len() > 1000);

    if overmend::foam::openfoam_available() {
        let fc = overmend::foam::check_mesh_3d(&dir.path().join("out.msh"))
            .unwrap_or_else(|e| panic!("{what}: {e}"));
        assert!(fc.is_ok_single_region(), "{what}: checkMesh: {fc:#?}");
    } else {
        assert!(
            std::env::var_os("CI").is_none(),
            "OpenFOAM is missing under CI"
        );
    }
}

/// Discretizations 2.7e-3 apart (the background's chords under the block's points) with a
/// tolerance of 2e-3: refused, naming the distance and where, with no output.
#[test]
fn a_shared_wall_further_apart_than_the_tolerance_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let (code, err) = merge(&["--wall-tolerance", "0.002"], dir.path());
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("shared wall too far apart"), "{err}");
    assert!(err.contains("apart at ("), "{err}");
    assert!(
        err.contains("more than the wall tolerance 2.000e-3"),
        "{err}"
    );
    assert!(!dir.path().join("out.msh").exists());
}

/// The background given the wall (`--priority`): nothing changes upstream, the block's cells
/// on the wall are blanked and the background keeps its whole wall; a block thicker than the
/// background's wall cells (the fixture's block, 0.2 thick over 0.12 wall cells, keeps no
/// cell then, which is refused by name) keeps the rest of its cells.
#[test]
fn a_background_given_the_priority_keeps_its_whole_wall() {
    let dir = tempfile::tempdir().unwrap();
    let (code, err) = merge(&["--priority", "cylinder_background", "5"], dir.path());
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("no overset cell lies inside the hole-cutting region D")
            && err.contains("'cylinder_background' won the shared wall"),
        "{err}"
    );
    assert!(!dir.path().join("out.msh").exists());

    let thick = "shared_wall/cylinder_hex_block_thick.msh";
    let (code, err) = merge_files(
        BACKGROUND,
        thick,
        &["--priority", "cylinder_background", "5"],
        dir.path(),
    );
    assert_eq!(code, Some(0), "{err}");
    let out = read_mesh(&dir.path().join("out.msh")).unwrap();
    let bg = read_mesh(&fixture(BACKGROUND)).unwrap();
    let rep: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("report.json")).unwrap())
            .unwrap();
    let what = "background wins";
    assert_valid(&out, what);
    assert_eq!(regions(&out), 1);
    assert_eq!(validate(&out).unmarked_boundary_facets, 0);
    // The output's wall is the background's, face for face; the block's wall is gone.
    let wall = marked_faces(&out, &["cylinder", "wall"]);
    assert!(
        wall.keys().eq(marked_faces(&bg, &["cylinder"]).keys()),
        "{what}: the background's whole wall"
    );
    assert!(marked_faces(&out, &["wall"]).is_empty());
    let (outer, walls, enclosed) = boundary_of(&out);
    let (bg_outer, bg_walls, bg_enclosed) = boundary_of(&bg);
    assert!(rel(outer, bg_outer) < 1e-12 && rel(walls[0], bg_walls[0]) < 1e-12);
    assert_eq!(walls.len(), 1);
    // The domain is the background's exactly.
    assert!(rel(out.total_measure(), bg_enclosed) < 1e-9);
    assert!(rel(enclosed, bg_enclosed) < 1e-9);
    let sw = &rep["steps"][0]["shared_wall"];
    assert_eq!(sw["winner"], "cylinder_background", "{sw}");
    assert_eq!(sw["zipper_triangles"], 0, "{sw}");
    assert_eq!(sw["kept_area"], sw["background_area"], "{sw}");
    let origin = &out.cell_field("origin").unwrap().data;
    assert!(origin.contains(&1.0), "{what}: the block keeps cells");
    if overmend::foam::openfoam_available() {
        let fc = overmend::foam::check_mesh_3d(&dir.path().join("out.msh")).unwrap();
        assert!(fc.is_ok_single_region(), "{what}: checkMesh: {fc:#?}");
    }
}

/// The case file's keys reach the 3D merge: its wall tolerance (given, so one value) and its
/// wall priorities (the block's 7 over the background's 3).
#[test]
fn a_case_file_gives_the_3d_shared_wall_its_tolerance_and_priorities() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out.msh");
    let rep = dir.path().join("report.json");
    let case = fixture("shared_wall/case3.toml");
    let (code, _, err) = run_overmend([
        "merge".as_ref(),
        "--case".as_ref(),
        case.as_os_str(),
        "-o".as_ref(),
        out.as_os_str(),
        "--report".as_ref(),
        rep.as_os_str(),
        "--quiet".as_ref(),
    ]);
    assert_eq!(code, Some(0), "{err}");
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&rep).unwrap()).unwrap();
    let sw = &r["steps"][0]["shared_wall"];
    assert_eq!(sw["tolerance_given"], true, "{sw}");
    assert_eq!(sw["tolerance_min"], 0.02, "{sw}");
    assert_eq!(sw["tolerance_max"], 0.02, "{sw}");
    assert_eq!(sw["background_priority"], 3, "{sw}");
    assert_eq!(sw["overset_priority"], 7, "{sw}");
    assert_eq!(sw["winner"], "cylinder_hex_block", "{sw}");
    let m = read_mesh(&out).unwrap();
    assert_valid(&m, "case file");
    assert_eq!(boundary_of(&m).1.len(), 1, "case file: one wall");
}

/// Several components: a second copy of the block, turned half round the cylinder, merged
/// after the first; each step finds its own shared wall with the background's cylinder and
/// wins it, and the output keeps one watertight wall.
#[test]
fn two_blocks_on_the_cylinder_each_win_their_part_of_the_wall() {
    let dir = tempfile::tempdir().unwrap();
    let second = dir.path().join("block_b.msh");
    std::fs::copy(fixture(BLOCK), &second).unwrap();
    let second = second.display().to_string();
    let (code, err) = merge(
        &[
            &second, "--rotate", "block_b", "0", "0", "1", "180", "--pivot3", "block_b", "0", "0",
            "0",
        ],
        dir.path(),
    );
    assert_eq!(code, Some(0), "{err}");
    let out = read_mesh(&dir.path().join("out.msh")).unwrap();
    let rep: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("report.json")).unwrap())
            .unwrap();
    assert_valid(&out, "two blocks");
    assert_eq!(regions(&out), 1);
    let (_, walls, enclosed) = boundary_of(&out);
    assert_eq!(walls.len(), 1, "two blocks: one wall shell");
    assert!(rel(out.total_measure(), enclosed) < 1e-9);
    let winners: Vec<&str> = rep["steps"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["shared_wall"]["winner"].as_str().unwrap())
        .collect();
    assert_eq!(winners, ["cylinder_hex_block", "block_b"]);
    // Each block keeps its wall: the output's wall has both blocks' kept faces.
    let block_faces = marked_faces(&out, &["wall"]).len();
    let kept: f64 = rep["steps"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["shared_wall"]["kept_area"].as_f64().unwrap())
        .sum();
    let a_block = area(&marked_faces(&out, &["wall"]));
    assert!(
        rel(a_block, kept) < 1e-9,
        "{a_block} vs {kept} ({block_faces} faces)"
    );
    if overmend::foam::openfoam_available() {
        let fc = overmend::foam::check_mesh_3d(&dir.path().join("out.msh")).unwrap();
        assert!(fc.is_ok_single_region(), "two blocks: checkMesh: {fc:#?}");
    }
}
