//! The `overmend` command line.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use clap::{Parser, Subcommand, ValueEnum};

use overmend::auxgrid::piercing::Spacing;
use overmend::error::exit_code;
use overmend::gapfill::ORIGIN_FILL;
use overmend::interface::Criterion;
use overmend::io::{self, Format};
use overmend::kernels::Backend;
use overmend::merge::{merge_many, write_debug_many, MergeOptions, MergeReport, StageTime};
use overmend::mesh::validate;
use overmend::{picture, quality, Error};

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
    /// Worker threads (default: all cores, or RAYON_NUM_THREADS). The output does not depend
    /// on it.
    #[arg(long, global = true, value_name = "N", value_parser = clap::value_parser!(u16).range(1..))]
    threads: Option<u16>,
    /// Refuse a merge whose memory, estimated up front from the components' boundaries, would
    /// exceed SIZE (e.g. 500M, 8G; K/M/G/T are powers of 1024), instead of being OOM-killed.
    #[arg(long, global = true, value_name = "SIZE", value_parser = overmend::resources::parse_size)]
    max_memory: Option<u64>,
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
    /// Merge overset meshes into a background mesh: one conformal mesh out.
    ///
    /// The thesis's 2D method: each component's walls are pierced by x/y-constant lines, an
    /// auxiliary quadtree is refined to that spacing and along the body's medial axis, and the
    /// signed wall distance (negative inside bodies) is computed at its nodes. The distances are
    /// transferred between the two quadtrees; the overset wins where the criterion says it is
    /// closer to its own walls (region D). Background cells with a vertex in D and overset cells
    /// with a vertex outside D are blanked, and the gap between the two is filled by a
    /// constrained Delaunay triangulation graded to the neighbouring cells. Walls and the far
    /// field keep their markers; a cell field `origin` says where each cell came from
    /// (0 background, k the k-th overset, -1 fill).
    ///
    /// Several oversets are merged incrementally in the order given, each into the result so
    /// far (which keeps the walls of every component merged before it); oversets may overlap
    /// one another as well as the background.
    ///
    /// Boundaries come from the meshes themselves: a component's outermost loop is its far
    /// field (background) or fringe (overset), inner loops are walls. Every overset must lie
    /// inside the background's far field.
    Merge {
        /// The background mesh (far field; may have walls, or be meshed across the bodies).
        background: PathBuf,
        /// The overset (near-body, patch) meshes laid over it, merged in this order.
        #[arg(required = true, num_args = 1..)]
        oversets: Vec<PathBuf>,
        /// The merged mesh (.msh, .vtk, .vtu, .su2); written only if the merge succeeds.
        #[arg(short, long)]
        output: PathBuf,
        /// Offset added to the distance difference: the overset wins where
        /// d_overset - d_background + OFFSET < 0. A positive offset shrinks the overset's
        /// region D and widens the gap on its side (thesis §2.1.3); negative enlarges it.
        #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
        offset: f64,
        /// A criterion expression of d_bg and d_ov instead of the distance difference: the
        /// overset wins where it is positive, e.g. '(d_bg - d_ov) - 2.5*d_bg*d_ov' (the
        /// thesis's NACA0012 case). Distances are signed: negative inside a body.
        #[arg(long, conflicts_with = "offset")]
        criterion: Option<String>,
        /// Margin kept between region D and the overset's outer boundary (fringe), in mesh
        /// units. Default: one median edge of the overset's outer boundary.
        #[arg(long)]
        fringe: Option<f64>,
        /// Wall piercing spacing in mesh units (default: each wall's median edge length).
        #[arg(long)]
        wall_spacing: Option<f64>,
        /// Medial-axis filter: a Voronoi edge refines the auxiliary grid when the angles between
        /// its Delaunay edge and the walls at both ends lie in [A·π, (1-A)·π].
        #[arg(long, default_value_t = 0.05)]
        alpha: f64,
        /// Skip the medial-axis refinement of the auxiliary grids.
        #[arg(long)]
        no_medial: bool,
        /// Target smallest angle of fill triangles, degrees.
        #[arg(long, default_value_t = 25.0)]
        min_angle: f64,
        /// Growth of fill triangle size with distance from the kept cells (0.3: 30 % of the
        /// distance is added to the neighbouring cell size).
        #[arg(long, default_value_t = 0.3)]
        grading: f64,
        /// Geometric kernels: cgal (CGAL triangulations and AABB trees) or native (spade and a
        /// Rust BVH; the whole 2D merge runs without C++).
        #[arg(long, value_enum, default_value_t = KernelChoice::default_choice())]
        kernel: KernelChoice,
        /// Write auxiliary quadtrees (distance, criterion), region D and the blanked inputs
        /// as .vtu files into this folder, for ParaView.
        #[arg(long)]
        debug_dir: Option<PathBuf>,
        /// Draw the merged mesh, and a zoom on the gap fill, into this PNG file.
        #[arg(long)]
        picture: Option<PathBuf>,
        /// Write the merge report as JSON: per component cells in, kept, blanked by region D
        /// and removed by the clean-up (by reason); per step the fill; the fill's angles; the
        /// area identity; time per stage.
        #[arg(long)]
        report: Option<PathBuf>,
        /// Do not print the summary on stderr.
        #[arg(short, long)]
        quiet: bool,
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

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum KernelChoice {
    Cgal,
    Native,
}

impl KernelChoice {
    fn default_choice() -> Self {
        match Backend::default_available() {
            Backend::Cgal => KernelChoice::Cgal,
            Backend::Native => KernelChoice::Native,
        }
    }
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
    // Packaging (scripts/deb-smoke.sh): man pages and completions from this very definition.
    // Not a clap subcommand, so it stays out of --help and the man page.
    let args: Vec<std::ffi::OsString> = std::env::args_os().collect();
    if args.len() == 3 && args[1] == "__assets" {
        return match write_assets(std::path::Path::new(&args[2])) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("overmend: error: {e}");
                ExitCode::from(exit_code::FAILED as u8)
            }
        };
    }
    let cli = Cli::parse();
    if let Err(e) = overmend::signals::install() {
        eprintln!("overmend: error: cannot install the signal handler: {e}");
        return ExitCode::from(exit_code::FAILED as u8);
    }
    if let Some(n) = cli.threads {
        if let Err(e) = rayon::ThreadPoolBuilder::new()
            .num_threads(n.into())
            .build_global()
        {
            eprintln!("overmend: error: cannot start {n} threads: {e}");
            return ExitCode::from(exit_code::FAILED as u8);
        }
    }
    match run(cli) {
        Ok(code) => ExitCode::from(code as u8),
        Err(e) => {
            eprintln!("overmend: error: {e}");
            ExitCode::from(e.exit_code() as u8)
        }
    }
}

/// Writes `man/overmend*.1` and `completions/{overmend.bash,_overmend,overmend.fish}` into
/// `dir`.
fn write_assets(dir: &std::path::Path) -> std::io::Result<()> {
    use clap::CommandFactory;
    use clap_complete::Shell;
    let man = dir.join("man");
    let comp = dir.join("completions");
    std::fs::create_dir_all(&man)?;
    std::fs::create_dir_all(&comp)?;
    clap_mangen::generate_to(Cli::command(), &man)?;
    for shell in [Shell::Bash, Shell::Zsh, Shell::Fish] {
        clap_complete::generate_to(shell, &mut Cli::command(), "overmend", &comp)?;
    }
    Ok(())
}

fn run(cli: Cli) -> Result<i32, Error> {
    // All outputs of a command appear together or not at all (io::OutputBatch).
    let batch = io::OutputBatch::begin();
    let code = run_command(cli)?;
    batch.commit()?;
    Ok(code)
}

fn run_command(cli: Cli) -> Result<i32, Error> {
    let max_memory = cli.max_memory;
    match cli.command {
        Command::Check {
            mesh,
            json,
            max_findings,
        } => check(&mesh, json, max_findings),
        Command::Merge {
            background,
            oversets,
            output,
            offset,
            criterion,
            fringe,
            wall_spacing,
            alpha,
            no_medial,
            min_angle,
            grading,
            kernel,
            debug_dir,
            picture,
            report,
            quiet,
        } => {
            let mut opts = MergeOptions {
                backend: match kernel {
                    KernelChoice::Cgal => Backend::Cgal,
                    KernelChoice::Native => Backend::Native,
                },
                ..MergeOptions::default()
            };
            opts.cut.criterion = match criterion {
                Some(text) => Criterion::expression(&text)?,
                None => Criterion::Difference { offset },
            };
            opts.cut.fringe = fringe;
            if let Some(h) = wall_spacing {
                opts.prepare.grid.wall_spacing = Spacing::Fixed(h);
            }
            opts.prepare.grid.alpha_threshold = alpha;
            opts.prepare.grid.medial = !no_medial;
            opts.fill.min_angle_deg = min_angle;
            opts.fill.grading = grading;
            // Check the output's format before the work, so a typo costs nothing.
            let format = Format::from_path(&output)?;
            let paths: Vec<PathBuf> = std::iter::once(background).chain(oversets).collect();
            let clock = Instant::now();
            let mut components = Vec::with_capacity(paths.len());
            for p in &paths {
                components.push((stem(p), io::read_mesh(p)?));
            }
            let read_time = clock.elapsed().as_secs_f64();
            if let Some(limit) = max_memory {
                overmend::resources::check_memory(&components, &opts, limit)?;
            }
            let merged = merge_many(components, &opts)?;
            let clock = Instant::now();
            if let Some(dir) = &debug_dir {
                write_debug_many(dir, &merged)?;
            }
            let mesh = merged.mesh();
            io::write_mesh_as(mesh, &output, format)?;
            if let Some(png) = &picture {
                let zoom = picture::cells_window(mesh, "origin", ORIGIN_FILL, 0.25);
                let popts = picture::PictureOptions {
                    categories: picture::origin_categories(&merged.names),
                    ..Default::default()
                };
                match zoom {
                    Some(w) => picture::render_overview_and_zoom_png(mesh, png, w, &popts)?,
                    None => picture::render_png(mesh, png, &popts)?,
                }
            }
            let mut summary = MergeReport::new(&merged);
            summary.io_times = vec![
                StageTime {
                    stage: "read",
                    seconds: read_time,
                },
                StageTime {
                    stage: "write",
                    seconds: clock.elapsed().as_secs_f64(),
                },
            ];
            if let Some(path) = &report {
                io::atomic_write(path, |w| {
                    serde_json::to_writer_pretty(&mut *w, &summary)?;
                    writeln!(w)
                })?;
            }
            if !quiet {
                eprintln!("{}", summary.summary());
                eprintln!("overmend: wrote {}", output.display());
            }
            Ok(0)
        }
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

/// A component's name in messages: its file name without extension.
fn stem(path: &std::path::Path) -> String {
    path.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| path.display().to_string())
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
