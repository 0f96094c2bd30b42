//! OpenFOAM `checkMesh` as an independent validity check of a 2D mesh.
//!
//! A 2D mesh is extruded to a one-cell slab ([`extrude_to_slab`]: triangle → prism, quad →
//! hexahedron, boundary line → side quad under the same marker, the two caps under
//! `frontAndBack`), written as gmsh 2.2, converted by `gmshToFoam -keepOrientation` (without
//! the flag it silently repairs inverted cells, which would hide exactly what we look for),
//! `frontAndBack` set to `empty`, and `checkMesh` run on the result ([`check_mesh`]).
//! `checkMesh` accepts disconnected pieces as long as each is valid, so [`FoamCheck::regions`]
//! must be looked at too.
//!
//! A 3D mesh goes straight through `gmshToFoam -keepOrientation` and `checkMesh`
//! ([`check_mesh_3d`]), in a temporary case folder.

use std::path::Path;
use std::process::Command;

use crate::error::{Error, Result};
use crate::io::foam::write::CASE_DICTS;
use crate::io::{read_mesh, write_mesh_as, Format};
use crate::mesh::Mesh;

pub use crate::mesh::slab::{extrude_to_slab, typical_thickness, FRONT_AND_BACK};

/// What `checkMesh` said about a slab.
#[derive(Debug, Clone, PartialEq)]
pub struct FoamCheck {
    /// `checkMesh` printed `Mesh OK.`.
    pub mesh_ok: bool,
    /// `Number of regions: N` (connected pieces of the mesh).
    pub regions: usize,
    /// Lines of the failed checks (`***...`), trimmed.
    pub failed_checks: Vec<String>,
    pub cells: usize,
    pub faces: usize,
    pub points: usize,
    /// `Mesh non-orthogonality Max: X average: Y` (degrees), when printed (not without
    /// interior faces).
    pub max_non_orthogonality: Option<f64>,
    pub average_non_orthogonality: Option<f64>,
    /// `Max skewness = X`, whether OK or flagged (`***Max skewness = X, N highly skew faces`).
    pub max_skewness: Option<f64>,
    /// `checkMesh`'s whole output.
    pub log: String,
}

impl FoamCheck {
    /// `Mesh OK` and one region: what a merged mesh must get.
    pub fn is_ok_single_region(&self) -> bool {
        self.mesh_ok && self.regions == 1 && self.failed_checks.is_empty()
    }
}

/// The Debian package's installation, used when the environment names none.
const DEFAULT_PROJECT_DIR: &str = "/usr/share/openfoam";

/// Extrudes `mesh2d` to a slab in the case directory `workdir` (created; an old
/// `constant/polyMesh` there is replaced) and runs OpenFOAM on it: `gmshToFoam
/// -keepOrientation`, `foamDictionary` to make `frontAndBack` `empty`, `checkMesh`.
///
/// Errors: [`Error::ToolUnavailable`] when OpenFOAM's programs are not installed (callers
/// may skip), [`Error::Unsupported`] when the mesh cannot be extruded or an OpenFOAM step
/// fails (the message holds the end of its output), [`Error::Io`] for the case files.
pub fn check_mesh(mesh2d: &Mesh, workdir: &Path) -> Result<FoamCheck> {
    let slab = extrude_to_slab(mesh2d, typical_thickness(mesh2d))?;
    prepare_case(workdir)?;
    let msh = workdir.join("slab.msh");
    write_mesh_as(&slab, &msh, Format::Gmsh22)?;

    run_foam(workdir, "gmshToFoam", &["-keepOrientation", "slab.msh"])?;
    let entry = format!("entry0/{FRONT_AND_BACK}/type");
    run_foam(
        workdir,
        "foamDictionary",
        &[
            "-entry",
            &entry,
            "-set",
            "empty",
            "constant/polyMesh/boundary",
        ],
    )?;
    run_check_mesh(workdir)
}

/// Runs `checkMesh` on a 3D mesh file (any format overmend reads) straight through
/// `gmshToFoam -keepOrientation`, in a temporary case folder removed afterwards.
///
/// The mesh is rewritten as gmsh 2.2 ASCII first: OpenFOAM v1912's `gmshToFoam` refuses
/// binary files ("Can only read ascii msh files"), and 2.2 is the version it has always
/// read (it also reads 4.1 ASCII; a VTK or SU2 file it cannot read at all). Without
/// `-keepOrientation` it would silently repair inverted cells. Boundary faces outside any
/// marker go to OpenFOAM's `defaultFaces` patch.
///
/// Errors: [`Error::ToolUnavailable`] without OpenFOAM, [`Error::Unsupported`] for a 2D
/// mesh or when an OpenFOAM step fails (with the end of its output), and the reader's and
/// writer's errors.
pub fn check_mesh_3d(msh: &Path) -> Result<FoamCheck> {
    let mesh = read_mesh(msh)?;
    if mesh.dim != 3 {
        return Err(Error::Unsupported(format!(
            "{} is a {}D mesh; check_mesh_3d runs checkMesh on 3D meshes (2D ones go through \
             check_mesh, extruded to a slab)",
            msh.display(),
            mesh.dim
        )));
    }
    let mut mesh = mesh;
    // gmshToFoam puts faces outside every physical surface into a last patch `defaultFaces`
    // and fails ("Default patch defaultFaces already has faces in it or is not last") when a
    // physical surface has that name, which meshes from OpenFOAM (blockMesh's default patch)
    // often do.
    for m in &mut mesh.markers {
        if m.name == "defaultFaces" {
            m.name = "defaultFaces_".into();
        }
    }
    let case = TempCase::new()?;
    prepare_case(&case.0)?;
    write_mesh_as(&mesh, &case.0.join("mesh.msh"), Format::Gmsh22)?;
    run_foam(&case.0, "gmshToFoam", &["-keepOrientation", "mesh.msh"])?;
    run_check_mesh(&case.0)
}

/// A case folder under the system's temporary directory, removed when dropped.
struct TempCase(std::path::PathBuf);

impl TempCase {
    fn new() -> Result<Self> {
        static NEXT: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
        let k = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let dir =
            std::env::temp_dir().join(format!("overmend-checkmesh-{}-{k}", std::process::id()));
        if dir.exists() {
            std::fs::remove_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
        }
        std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
        Ok(TempCase(dir))
    }
}

impl Drop for TempCase {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The `system/` dictionaries of a case in `workdir` (created); an old `constant/polyMesh`
/// there is removed.
fn prepare_case(workdir: &Path) -> Result<()> {
    let system = workdir.join("system");
    std::fs::create_dir_all(&system).map_err(|e| Error::io(&system, e))?;
    for (name, text) in CASE_DICTS {
        let p = system.join(name);
        std::fs::write(&p, text).map_err(|e| Error::io(&p, e))?;
    }
    let poly = workdir.join("constant/polyMesh");
    if poly.exists() {
        std::fs::remove_dir_all(&poly).map_err(|e| Error::io(&poly, e))?;
    }
    Ok(())
}

/// Runs `checkMesh` on an OpenFOAM case folder as it is (overmend's own polyMesh output,
/// say): no conversion on the way.
pub fn check_case(case: &Path) -> Result<FoamCheck> {
    run_check_mesh(case)
}

fn run_check_mesh(workdir: &Path) -> Result<FoamCheck> {
    let log = run_foam(workdir, "checkMesh", &[])?;
    parse_check_mesh(&log).ok_or_else(|| {
        Error::Unsupported(format!(
            "checkMesh in {} gave no verdict:\n{}",
            workdir.display(),
            tail(&log, 30)
        ))
    })
}

/// True when OpenFOAM's `checkMesh` can be started.
pub fn openfoam_available() -> bool {
    foam_command(Path::new("."), "checkMesh")
        .arg("-help")
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false)
}

fn foam_command(dir: &Path, tool: &str) -> Command {
    let mut cmd = Command::new(tool);
    cmd.current_dir(dir);
    let project = std::env::var_os("WM_PROJECT_DIR")
        .filter(|v| !v.is_empty())
        .unwrap_or_else(|| DEFAULT_PROJECT_DIR.into());
    if std::env::var_os("FOAM_ETC").is_none() {
        cmd.env("FOAM_ETC", Path::new(&project).join("etc"));
    }
    cmd.env("WM_PROJECT_DIR", project);
    cmd
}

/// Runs an OpenFOAM program in `dir`; returns stdout and stderr together.
fn run_foam(dir: &Path, tool: &str, args: &[&str]) -> Result<String> {
    let out = foam_command(dir, tool).args(args).output().map_err(|e| {
        if e.kind() == std::io::ErrorKind::NotFound {
            Error::ToolUnavailable {
                tool: format!("OpenFOAM ({tool})"),
                msg: "not on PATH; install the Debian package `openfoam`".into(),
            }
        } else {
            Error::io(dir.join(tool), e)
        }
    })?;
    let mut log = String::from_utf8_lossy(&out.stdout).into_owned();
    log.push_str(&String::from_utf8_lossy(&out.stderr));
    if !out.status.success() {
        return Err(Error::Unsupported(format!(
            "{tool} failed ({}) in {}:\n{}",
            out.status,
            dir.display(),
            tail(&log, 30)
        )));
    }
    Ok(log)
}

fn tail(log: &str, lines: usize) -> String {
    let all: Vec<&str> = log.lines().collect();
    all[all.len().saturating_sub(lines)..].join("\n")
}

/// Reads `checkMesh`'s verdict from its output; `None` when it has none (it stopped early).
pub fn parse_check_mesh(log: &str) -> Option<FoamCheck> {
    let mut mesh_ok = false;
    let mut verdict = false;
    let mut regions = None;
    let mut failed_checks = Vec::new();
    let (mut cells, mut faces, mut points) = (None, None, None);
    let number = |rest: &str| -> Option<usize> {
        rest.split_whitespace()
            .next()
            .and_then(|w| w.trim_end_matches(['.', ',']).parse().ok())
    };
    let mut in_stats = false;
    let (mut max_ortho, mut avg_ortho, mut max_skew) = (None, None, None);
    let real = |rest: &str| -> Option<f64> {
        rest.split_whitespace()
            .next()
            .and_then(|w| w.trim_end_matches(['.', ',']).parse().ok())
    };
    for line in log.lines() {
        let t = line.trim();
        if let Some(r) = t.strip_prefix("Mesh non-orthogonality Max:") {
            max_ortho = real(r);
            avg_ortho = r.split_once("average:").and_then(|(_, a)| real(a));
        }
        if let Some(i) = t.find("Max skewness =") {
            max_skew = real(&t[i + "Max skewness =".len()..]);
        }
        if t == "Mesh stats" {
            in_stats = true;
            continue;
        }
        if in_stats {
            if t.is_empty() {
                in_stats = false;
            } else if let Some(r) = t.strip_prefix("points:") {
                points = number(r);
            } else if let Some(r) = t.strip_prefix("faces:") {
                faces = number(r);
            } else if let Some(r) = t.strip_prefix("cells:") {
                cells = number(r);
            }
        }
        if let Some(i) = t.find("Number of regions:") {
            regions = number(&t[i + "Number of regions:".len()..]);
        }
        if t.starts_with("***") {
            failed_checks.push(t.to_string());
        }
        if t == "Mesh OK." {
            mesh_ok = true;
            verdict = true;
        } else if t.starts_with("Failed ") && t.contains("mesh check") {
            verdict = true;
        }
    }
    if !verdict {
        return None;
    }
    Some(FoamCheck {
        mesh_ok,
        regions: regions?,
        failed_checks,
        cells: cells?,
        faces: faces?,
        points: points?,
        max_non_orthogonality: max_ortho,
        average_non_orthogonality: avg_ortho,
        max_skewness: max_skew,
        log: log.to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::{CellKind, NO_MARKER};
    use glam::DVec3;

    #[test]
    fn parses_a_failed_check() {
        let log = "Mesh stats\n    points:           8\n    faces:            6\n    \
                   cells:            1\n\n   *Number of regions: 2\n \
                   ***Error in face pyramids: 6 faces are incorrectly oriented.\n\nFailed 1 \
                   mesh checks.\n\nEnd\n";
        let c = parse_check_mesh(log).unwrap();
        assert!(!c.mesh_ok);
        assert_eq!((c.regions, c.cells, c.faces, c.points), (2, 1, 6, 8));
        assert_eq!(c.failed_checks.len(), 1);
        assert!(c.failed_checks[0].contains("face pyramids"));
        assert!(parse_check_mesh("Create time\n--> FOAM FATAL ERROR\n").is_none());
        assert_eq!(c.max_non_orthogonality, None);
        let log3 = "Mesh stats\n    points:           1223\n    faces:            10505\n    \
                    cells:            4836\n\n    Number of regions: 1 (OK).\n    Mesh \
                    non-orthogonality Max: 60.9383 average: 21.8005\n ***Max skewness = \
                    4.5, 2 highly skew faces detected which may impair the quality of the \
                    results\n\nFailed 1 mesh checks.\n";
        let c = parse_check_mesh(log3).unwrap();
        assert_eq!((c.regions, c.cells), (1, 4836));
        assert_eq!(c.max_non_orthogonality, Some(60.9383));
        assert_eq!(c.average_non_orthogonality, Some(21.8005));
        assert_eq!(c.max_skewness, Some(4.5));
        assert_eq!(c.failed_checks.len(), 1);
    }

    #[test]
    fn no_marker_cells_stay_unmarked() {
        let mut m = Mesh::new(2);
        for p in [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0)] {
            m.points.push(DVec3::new(p.0, p.1, 0.0));
        }
        m.push_cell(CellKind::Triangle, &[0, 1, 2], NO_MARKER);
        let s = extrude_to_slab(&m, 0.5).unwrap();
        assert_eq!(s.cell_marker, vec![NO_MARKER]);
        assert!((s.cell_measure(0) - 0.25).abs() < 1e-15);
        assert_eq!(s.boundary.len(), 2);
    }
}
