//! A flow solver on a merged mesh (issue 12's smoke check; the validation itself is
//! `scripts/validate-solver.sh`): the NACA0012 fixtures merged by the `overmend` binary
//! straight to a polyMesh, 30 simpleFoam iterations with the harness's own case files
//! (Spalart-Allmaras, the airFoil2D tutorial's schemes and SIMPLE settings), and the run must
//! stay finite, its residuals must fall and the wing must lift.

mod common;

use std::path::Path;
use std::process::Command;

use common::fixture;

const ITERATIONS: usize = 30;

fn foam(tool: &str) -> Command {
    let mut cmd = Command::new(tool);
    let project = std::env::var("WM_PROJECT_DIR")
        .ok()
        .filter(|v| !v.is_empty())
        .unwrap_or("/usr/share/openfoam".into());
    if std::env::var_os("FOAM_ETC").is_none() {
        cmd.env("FOAM_ETC", format!("{project}/etc"));
    }
    cmd.env("WM_PROJECT_DIR", project);
    cmd
}

/// Fails with the program's stderr unless it exited with success.
fn assert_ran(out: &std::process::Output) {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn runs(cmd: &mut Command) -> bool {
    cmd.output().map(|o| o.status.success()).unwrap_or(false)
}

/// Initial residuals of `field`, one per iteration (its first solve in each).
fn residuals(log: &str, field: &str) -> Vec<f64> {
    let key = format!("Solving for {field}, Initial residual = ");
    let mut out = Vec::new();
    let mut seen_this_iteration = false;
    for line in log.lines() {
        if line.starts_with("Time = ") {
            seen_this_iteration = false;
        }
        if let Some(i) = line.find(&key) {
            if !seen_this_iteration {
                let rest = &line[i + key.len()..];
                let v = rest.split(',').next().unwrap().trim();
                out.push(v.parse().expect("residual is a number"));
                seen_this_iteration = true;
            }
        }
    }
    out
}

/// The last row's (Cd, Cl) of the forceCoeffs output.
fn last_coefficients(case: &Path) -> (f64, f64) {
    let path = case.join("postProcessing/forces/0/coefficient.dat");
    let text = std::fs::read_to_string(&path).expect("forceCoeffs wrote coefficient.dat");
    let head: Vec<&str> = text
        .lines()
        .find(|l| l.starts_with("# Time"))
        .expect("coefficient.dat has a header")[1..]
        .split_whitespace()
        .collect();
    let row: Vec<f64> = text
        .lines()
        .rfind(|l| !l.starts_with('#') && !l.trim().is_empty())
        .expect("coefficient.dat has rows")
        .split_whitespace()
        .map(|w| w.parse().expect("coefficient is a number"))
        .collect();
    let col = |name: &str| row[head.iter().position(|h| *h == name).unwrap()];
    (col("Cd"), col("Cl"))
}

#[test]
fn simplefoam_runs_on_the_merged_naca0012() {
    if !runs(foam("simpleFoam").arg("-help")) {
        eprintln!("skipping: simpleFoam (OpenFOAM) not found");
        return;
    }
    if !runs(Command::new("python3").arg("--version")) {
        eprintln!("skipping: python3 (writes the case files) not found");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let case = dir.path().join("case");
    let out = Command::new(env!("CARGO_BIN_EXE_overmend"))
        .arg("merge")
        .arg(fixture("naca0012/naca0012_background.msh"))
        .arg(fixture("naca0012/naca0012_nearbody.msh"))
        .arg("-o")
        .arg(format!("{}/", case.display()))
        .output()
        .unwrap();
    assert_ran(&out);
    let helper = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/validate_solver.py");
    let out = Command::new("python3")
        .arg(&helper)
        .arg("foamcase")
        .arg(&case)
        .arg(ITERATIONS.to_string())
        .arg("naca0012")
        .env_remove("SETTINGS")
        .output()
        .unwrap();
    assert_ran(&out);

    // FOAM_SIGFPE makes a floating-point exception fatal instead of a silent NaN.
    let out = foam("simpleFoam")
        .arg("-case")
        .arg(&case)
        .env("FOAM_SIGFPE", "true")
        .output()
        .unwrap();
    let log = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let tail: Vec<&str> = log.lines().rev().take(30).collect();
    assert!(out.status.success(), "simpleFoam failed:\n{tail:?}");
    assert!(
        !log.to_lowercase().contains("nan") && !log.contains("sigFpe"),
        "NaN or FPE in the log:\n{tail:?}"
    );
    assert_eq!(log.matches("\nTime = ").count(), ITERATIONS, "{tail:?}");

    // Residuals normalised by OpenFOAM start near 1 at the first iteration; the second one
    // is the first with a flow field to compare against.
    for field in ["p", "Ux", "Uy"] {
        let r = residuals(&log, field);
        assert_eq!(r.len(), ITERATIONS, "{field}");
        assert!(r.iter().all(|v| v.is_finite()), "{field}: {r:?}");
        let (second, last) = (r[1], r[ITERATIONS - 1]);
        assert!(
            last < 0.5 * second,
            "{field} residual did not fall: {second:e} at iteration 2, {last:e} at {ITERATIONS}"
        );
    }
    let (cd, cl) = last_coefficients(&case);
    // 8 degrees incidence: the wing lifts and has drag; 30 iterations are far from the
    // converged forces (CL about 0.80), so only the sign and the order are asserted.
    assert!(cl.is_finite() && (0.3..1.5).contains(&cl), "CL {cl}");
    assert!(cd.is_finite() && cd > 0.0 && cd < 0.5, "CD {cd}");
}

/// The 30P30N single-domain mesh of the validation (scripts/validate_30p30n.py, level 0):
/// one conformal mesh with every boundary edge marked, the components' boundary layers in
/// it cell for cell, the three walls exactly, and the area of the background disc minus
/// the three bodies.
#[test]
fn the_30p30n_single_domain_recipe_is_one_valid_mesh_with_the_components_layers() {
    use overmend::io::read_mesh;
    use overmend::mesh::CellKind;
    if !common::have_gmsh() || !runs(Command::new("python3").arg("--version")) {
        eprintln!("skipping: gmsh or python3 not found");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let helper = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/validate_solver.py");
    let out = Command::new("python3")
        .arg(&helper)
        .args(["geo", "30p30n", "0"])
        .arg(dir.path())
        // The single mesh is sized as the merged one: the recipe merges the components.
        .env("OVERMEND", env!("CARGO_BIN_EXE_overmend"))
        .output()
        .unwrap();
    assert_ran(&out);
    let single = read_mesh(&dir.path().join("single.msh")).unwrap();
    common::assert_conformal(&single, "30P30N single-domain mesh");
    let quads = |m: &overmend::mesh::Mesh| {
        (0..m.cells.len())
            .filter(|&i| m.cells.kind(i) == CellKind::Quad)
            .count()
    };
    let mut layer_quads = 0;
    let mut bodies = 0.0;
    for name in ["slat", "main", "flap"] {
        let c = read_mesh(&dir.path().join(format!("30p30n_{name}.msh"))).unwrap();
        layer_quads += quads(&c);
        let dat = fixture(&format!("30p30n/30p30n_{name}.dat"));
        let pts: Vec<(f64, f64)> = std::fs::read_to_string(dat)
            .unwrap()
            .lines()
            .filter(|l| !l.trim().is_empty())
            .map(|l| {
                let v: Vec<f64> = l.split_whitespace().map(|w| w.parse().unwrap()).collect();
                (v[0], v[1])
            })
            .collect();
        let n = pts.len();
        bodies += 0.5
            * (0..n)
                .map(|i| pts[i].0 * pts[(i + 1) % n].1 - pts[(i + 1) % n].0 * pts[i].1)
                .sum::<f64>()
                .abs();
    }
    assert_eq!(quads(&single), layer_quads, "the components' layer quads");
    let wall = single
        .markers
        .iter()
        .position(|m| m.name == "wall")
        .expect("a wall marker") as u32;
    let wall_edges = single
        .boundary_marker
        .iter()
        .filter(|&&m| m == wall)
        .count();
    assert_eq!(
        wall_edges,
        266 + 254 + 90,
        "every wall segment of the three .dat loops"
    );
    let areas: Vec<f64> = (0..single.cells.len())
        .map(|i| single.cell_measure(i))
        .collect();
    assert!(
        areas.iter().all(|&a| a > 0.0),
        "a cell of non-positive area"
    );
    let disc = read_mesh(&dir.path().join("30p30n_background.msh")).unwrap();
    let disc_area: f64 = (0..disc.cells.len()).map(|i| disc.cell_measure(i)).sum();
    let area: f64 = areas.iter().sum();
    assert!(
        ((area - (disc_area - bodies)) / area).abs() < 1e-9,
        "area {area} against the disc's {disc_area} minus the bodies' {bodies}"
    );
}
