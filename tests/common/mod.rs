//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

use overmend::mesh::{validate, Mesh, ValidationReport};

pub mod hex_grid;
pub mod solid_checks;
pub mod tools;

/// Runs the `overmend` binary with `args`: (exit code, None if killed by a signal; stdout;
/// stderr). A panic message on stderr fails the test: bad input must get an error, not a panic.
pub fn run_overmend<S: AsRef<std::ffi::OsStr>>(
    args: impl IntoIterator<Item = S>,
) -> (Option<i32>, String, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_overmend"))
        .args(args)
        .output()
        .expect("overmend runs");
    let stderr = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(!stderr.contains("panicked"), "{stderr}");
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        stderr,
    )
}

pub fn fixture(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(rel)
}

/// Asserts the invariant checker finds nothing, printing its findings otherwise; returns its
/// report.
pub fn assert_valid(mesh: &Mesh, what: &str) -> ValidationReport {
    let report = validate(mesh);
    assert!(
        report.is_valid(),
        "{what}: {} findings, first: {:#?}",
        report.findings.len(),
        &report.findings[..report.findings.len().min(5)]
    );
    report
}

/// [`assert_valid`] (no face in three cells, every boundary element a face of one cell
/// only), and every face of one cell only has exactly one boundary element: the mesh is
/// conformal and its boundary fully marked.
pub fn assert_conformal(mesh: &Mesh, what: &str) {
    let report = assert_valid(mesh, what);
    assert_eq!(
        report.unmarked_boundary_facets, 0,
        "{what}: open cell faces without a boundary element"
    );
    assert_eq!(
        mesh.boundary.len(),
        report.boundary_facets,
        "{what}: boundary elements against the open cell faces"
    );
}

/// True when python3 with meshio is available; prints why not otherwise. CI installs it
/// (scripts/setup.sh), so there the meshio checks always run: a missing tool fails under CI.
pub fn have_meshio() -> bool {
    have_tool(
        "python3 with meshio",
        "python3",
        &["-c", "import meshio, numpy"],
    )
}

/// True when gmsh runs (same rules as [`have_meshio`]).
pub fn have_gmsh() -> bool {
    have_tool("gmsh", "gmsh", &["--version"])
}

fn have_tool(what: &str, program: &str, args: &[&str]) -> bool {
    let ok = Command::new(program)
        .args(args)
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if !ok {
        if std::env::var_os("CI").is_some() {
            panic!("CI must have {what} (scripts/setup.sh installs it)");
        }
        eprintln!("skipping a cross-check: {what} not found");
    }
    ok
}

/// What meshio sees in a file: cell counts by meshio type name and the total unsigned area
/// of its 2D cells (shoelace per cell).
#[derive(Debug)]
pub struct MeshioSummary {
    pub counts: std::collections::BTreeMap<String, usize>,
    pub area: f64,
    pub points: usize,
}

pub fn meshio_summary(path: &Path) -> MeshioSummary {
    let script = r#"
import sys, meshio, numpy as np
m = meshio.read(sys.argv[1])
area = 0.0
counts = {}
for b in m.cells:
    counts[b.type] = counts.get(b.type, 0) + len(b.data)
    if b.type in ("triangle", "quad", "polygon") or b.type.startswith("polygon"):
        p = m.points[b.data][:, :, :2]
        x, y = p[..., 0], p[..., 1]
        a = 0.5 * (x * np.roll(y, -1, axis=1) - np.roll(x, -1, axis=1) * y).sum(axis=1)
        area += float(np.abs(a).sum())
# meshio may print warnings on stdout: the summary is the last line.
print("SUMMARY", len(m.points), repr(area), " ".join(f"{k}={v}" for k, v in sorted(counts.items())))
"#;
    let out = Command::new("python3")
        .arg("-c")
        .arg(script)
        .arg(path)
        .output()
        .expect("python3 runs");
    assert!(
        out.status.success(),
        "meshio could not read {}: {}",
        path.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    let last = text
        .lines()
        .rfind(|l| l.starts_with("SUMMARY "))
        .unwrap_or_else(|| panic!("no summary from meshio: {text}"));
    let mut words = last.split_whitespace().skip(1);
    let points = words.next().unwrap().parse().unwrap();
    let area = words.next().unwrap().parse().unwrap();
    let counts = words
        .map(|w| {
            let (k, v) = w.split_once('=').unwrap();
            (k.to_string(), v.parse().unwrap())
        })
        .collect();
    MeshioSummary {
        counts,
        area,
        points,
    }
}

/// Sum of |signed area| over the cells: the covered area whatever the orientation.
pub fn unsigned_area(mesh: &Mesh) -> f64 {
    (0..mesh.cells.len())
        .map(|i| mesh.cell_measure(i).abs())
        .sum()
}
