//! The `overmend` command line.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand, ValueEnum};

use overmend::error::exit_code;
use overmend::io::{self, Format};
use overmend::mesh::validate;
use overmend::{quality, Error};

#[derive(Debug, Parser)]
#[command(
    name = "overmend",
    version,
    about = "Mends overlapping (overset/Chimera) CFD meshes into one conformal unstructured mesh",
    long_about = "Mends overlapping (overset/Chimera) CFD meshes into one conformal unstructured \
mesh for vertex-centred finite-volume solvers (DLR-TAU, SU2), after G. Abbruzzese's thesis \
(UPM, 2018).\n\nMesh formats are chosen by file extension: .msh (gmsh 2.2 or 4.1, ASCII or \
binary on reading; 4.1 ASCII on writing), .vtk (VTK legacy), .vtu (VTK XML), .su2 (SU2).\n\n\
Exit codes: 0 success, 1 invalid mesh, 2 bad input file or arguments, 3 a kernel or stage failed."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Check a mesh's validity and report its quality.
    ///
    /// Validity: cell vertex counts, orientation (positive area/volume), conformity (every
    /// interior edge/face shared by exactly two cells, oppositely oriented), hanging nodes,
    /// duplicate and unused points, boundary elements on the boundary, closed boundary loops.
    /// Quality: cells by type, area/volume, angles, aspect ratios, worst cells. Exits with 1 if
    /// the mesh is invalid.
    Check {
        /// The mesh file (.msh, .vtk, .vtu, .su2).
        mesh: PathBuf,
        /// Print the report as JSON on stdout instead of text.
        #[arg(long)]
        json: bool,
        /// How many findings to list in text output (all are counted; JSON lists all).
        #[arg(long, default_value_t = 20)]
        max_findings: usize,
    },
    /// Convert a mesh between formats (by extension), keeping markers and fields.
    Convert {
        /// Input mesh.
        input: PathBuf,
        /// Output mesh; written to a temporary file and renamed, so it is never half-written.
        output: PathBuf,
        /// Output format when the extension is not enough (`msh22` writes gmsh 2.2).
        #[arg(long, value_enum)]
        format: Option<OutFormat>,
    },
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum OutFormat {
    Msh22,
    Msh41,
    Vtk,
    Vtu,
    Su2,
}

impl From<OutFormat> for Format {
    fn from(f: OutFormat) -> Self {
        match f {
            OutFormat::Msh22 => Format::Gmsh22,
            OutFormat::Msh41 => Format::Gmsh41,
            OutFormat::Vtk => Format::VtkLegacy,
            OutFormat::Vtu => Format::Vtu,
            OutFormat::Su2 => Format::Su2,
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(code) => ExitCode::from(code as u8),
        Err(e) => {
            eprintln!("overmend: error: {e}");
            ExitCode::from(e.exit_code() as u8)
        }
    }
}

fn run(cli: Cli) -> Result<i32, Error> {
    match cli.command {
        Command::Check {
            mesh,
            json,
            max_findings,
        } => check(&mesh, json, max_findings),
        Command::Convert {
            input,
            output,
            format,
        } => {
            let m = io::read_mesh(&input)?;
            let format = match format {
                Some(f) => f.into(),
                None => Format::from_path(&output)?,
            };
            io::write_mesh_as(&m, &output, format)?;
            eprintln!(
                "overmend: wrote {} ({} points, {} cells, {} boundary elements)",
                output.display(),
                m.points.len(),
                m.cells.len(),
                m.boundary.len()
            );
            Ok(0)
        }
    }
}

fn check(path: &std::path::Path, json: bool, max_findings: usize) -> Result<i32, Error> {
    let mesh = io::read_mesh(path)?;
    let report = validate(&mesh);
    let q = quality::quality(&mesh);
    let code = if report.is_valid() {
        0
    } else {
        exit_code::INVALID_MESH
    };
    if json {
        let doc = serde_json::json!({
            "file": path.display().to_string(),
            "valid": report.is_valid(),
            "validation": report,
            "quality": q,
        });
        println!(
            "{}",
            serde_json::to_string_pretty(&doc).expect("report serialises")
        );
        return Ok(code);
    }
    println!("{}", path.display());
    print!("{q}");
    println!("connected regions: {}", report.regions);
    if mesh.dim == 2 {
        println!("boundary loops: {}", report.loops.len());
        for (k, l) in report.loops.iter().enumerate() {
            println!(
                "  loop {k}: {} ({} edges, signed area {:.6e}{})",
                if l.outer {
                    "outer boundary"
                } else {
                    "inner wall"
                },
                l.points.len(),
                l.signed_area,
                if l.markers.is_empty() {
                    String::new()
                } else {
                    format!(", markers {}", l.markers.join(", "))
                }
            );
        }
    }
    if report.is_valid() {
        println!("valid: yes");
    } else {
        println!("valid: NO ({} findings)", report.findings.len());
        for f in report.findings.iter().take(max_findings) {
            println!("  {:?}: {}", f.kind, f.message);
        }
        if report.findings.len() > max_findings {
            println!(
                "  ... {} more (use --json for all)",
                report.findings.len() - max_findings
            );
        }
    }
    Ok(code)
}
