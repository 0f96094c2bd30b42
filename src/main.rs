//! The `overmend` command line.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::{Parser, Subcommand, ValueEnum};

use overmend::auxgrid::piercing::Spacing;
use overmend::error::exit_code;
use overmend::gapfill::ORIGIN_FILL;
use overmend::interface::Criterion;
use overmend::io::{self, Format};
use overmend::kernels::Backend;
use std::io::IsTerminal;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use overmend::case::Case;
use overmend::distance::feature::FeatureFile;
use overmend::distance::feature3::Feature3;
use overmend::merge::{write_debug_many, MergeOptions, MergeReport, Session, StageTime};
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

// Parsed once per run: the size of the merge variant does not matter.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Subcommand)]
enum Command {
    /// Check a mesh's validity and report its quality.
    ///
    /// Validity: cell vertex counts, orientation (positive area/volume), conformity (every
    /// interior edge/face shared by exactly two cells, oppositely oriented), hanging nodes,
    /// duplicate and unused points, boundary elements on the boundary, closed boundary loops;
    /// in 3D also no quad face against two triangles and DLR-TAU's sub-tetrahedron check.
    /// Quality: cells by type, area/volume, angles, aspect ratios, worst cells; in 3D also
    /// dihedral angles per cell type, OpenFOAM's non-orthogonality and skewness (as checkMesh
    /// computes them) and the volume identity (sum of cell volumes against the outer shell
    /// minus the bodies). Exits with 1 if the mesh is invalid.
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
    Merge(MergeArgs),
    /// Run every kernel built into this binary (CGAL, TetGen, native) on a small problem with
    /// a known answer: checks an installation (shared libraries, CPU) before a job depends on
    /// it. Exits with 3 if a kernel fails.
    Selftest,
    /// Convert a mesh between formats (by extension), keeping markers and fields.
    Convert {
        /// Input mesh.
        input: PathBuf,
        /// Output mesh; written to a temporary file and renamed, so it is never half-written.
        output: PathBuf,
        /// Output format when the extension is not enough (`msh22` writes gmsh 2.2).
        #[arg(long, value_enum)]
        format: Option<OutFormat>,
        /// Multiply every coordinate by this factor (e.g. 0.001 for a mesh written in
        /// millimetres that is merged with one in metres).
        #[arg(long, allow_hyphen_values = true)]
        scale: Option<f64>,
    },
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum KernelChoice {
    Cgal,
    Native,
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
        Command::Merge(mut args) => {
            args.max_memory = max_memory;
            merge(args)
        }
        Command::Selftest => {
            let checks = overmend::selftest::self_test();
            let mut failed = 0;
            for c in &checks {
                match &c.result {
                    Ok(what) => println!("ok      {:<8} {}: {what}", c.backend, c.kernel),
                    Err(e) => {
                        failed += 1;
                        println!("FAILED  {:<8} {}: {e}", c.backend, c.kernel);
                    }
                }
            }
            println!(
                "overmend {}: {} of {} kernel checks passed",
                env!("CARGO_PKG_VERSION"),
                checks.len() - failed,
                checks.len()
            );
            Ok(if failed == 0 { 0 } else { 3 })
        }
        Command::Convert {
            input,
            output,
            format,
            scale,
        } => {
            let mut m = io::read_mesh(&input)?;
            if let Some(f) = scale {
                if !(f.is_finite() && f > 0.0) {
                    return Err(Error::BadOption(format!(
                        "--scale {f}: the factor must be a positive number"
                    )));
                }
                m.points.iter_mut().for_each(|p| *p *= f);
            }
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

/// The options of `overmend merge`.
#[derive(Debug, clap::Args)]
struct MergeArgs {
    /// The background mesh (far field; may have walls, or be meshed across the bodies).
    /// Not with --case.
    #[arg(required_unless_present = "case")]
    background: Option<PathBuf>,
    /// The overset (near-body, patch) meshes laid over it, merged in this order.
    #[arg(num_args = 0..)]
    oversets: Vec<PathBuf>,
    /// A case file (TOML) naming the components (mesh, name, priority, criterion, offset,
    /// fringe, motion) and global options; flags given here override its global options.
    /// Merge order: ascending priority (stable); the lowest is the background.
    #[arg(long, conflicts_with = "background")]
    case: Option<PathBuf>,
    /// The merged mesh (.msh, .vtk, .vtu, .su2); written only if the merge succeeds.
    /// Required unless the case file gives `output`.
    #[arg(short, long)]
    output: Option<PathBuf>,
    /// Offset added to the distance difference: the overset wins where
    /// d_overset - d_background + OFFSET < 0. A positive offset shrinks the overset's
    /// region D and widens the gap on its side (thesis §2.1.3); negative enlarges it.
    /// Default 0.
    #[arg(long, allow_hyphen_values = true)]
    offset: Option<f64>,
    /// A criterion expression of d_bg and d_ov instead of the distance difference: the
    /// overset wins where it is positive, e.g. '(d_bg - d_ov) - 2.5*d_bg*d_ov' (the
    /// thesis's NACA0012 case). Distances are signed: negative inside a body.
    #[arg(long, conflicts_with = "offset")]
    criterion: Option<String>,
    /// Margin kept between region D and the overset's outer boundary (fringe), in mesh
    /// units. Default: one median edge of the overset's outer boundary.
    #[arg(long)]
    fringe: Option<f64>,
    /// Shared walls (a mesh lying on another's wall, e.g. a block over a leading edge): the
    /// largest distance between the two discretizations of one wall, in mesh units.
    /// Default: at each edge the larger of 2 % of the local wall edge length and twice the
    /// local sagitta (edge length × turning angle / 8), reported.
    #[arg(long)]
    wall_tolerance: Option<f64>,
    /// Priority of COMPONENT (name or 0-based index) on shared walls: where two components'
    /// walls are shared, the higher priority keeps its wall and the other's is degenerated.
    /// Default: the merge index (a later component wins). Repeatable.
    #[arg(long, num_args = 2, value_names = ["COMPONENT", "N"],
          allow_hyphen_values = true, action = clap::ArgAction::Append)]
    priority: Vec<String>,
    /// Wall piercing spacing in mesh units (default: each wall's median edge length).
    #[arg(long)]
    wall_spacing: Option<f64>,
    /// Medial-axis filter: a Voronoi edge refines the auxiliary grid when the angles between
    /// its Delaunay edge and the walls at both ends lie in [A·π, (1-A)·π]. Default 0.05.
    #[arg(long)]
    alpha: Option<f64>,
    /// Skip the medial-axis refinement of the auxiliary grids.
    #[arg(long)]
    no_medial: bool,
    /// Target smallest angle of fill triangles, degrees. Default 25.
    #[arg(long)]
    min_angle: Option<f64>,
    /// Growth of fill triangle size with distance from the kept cells (0.3: 30 % of the
    /// distance is added to the neighbouring cell size). Default 0.3.
    #[arg(long)]
    grading: Option<f64>,
    /// Geometric kernels: cgal (CGAL triangulations and AABB trees) or native (spade and a
    /// Rust BVH; the whole 2D merge runs without C++). Default: cgal when built in.
    #[arg(long, value_enum)]
    kernel: Option<KernelChoice>,
    /// Move a component rigidly before merging: rotate it by ANGLE degrees
    /// (counter-clockwise) about its pivot, then translate it by (DX, DY). COMPONENT is
    /// its name as in the report (the file stem, or the case file's name) or its 0-based
    /// index. Repeatable. The pivot defaults to the centroid of the component's bodies
    /// (of its domain if it has no walls); see --pivot. 2D meshes only (3D: --rotate,
    /// --translate, --pivot3).
    #[arg(long = "move", num_args = 4, value_names = ["COMPONENT", "DX", "DY", "ANGLE"],
          allow_hyphen_values = true, action = clap::ArgAction::Append)]
    moves: Vec<String>,
    /// The pivot of COMPONENT's rotation, in its own (mesh file) coordinates. Repeatable.
    /// 2D meshes only (in 3D: --pivot3).
    #[arg(long, num_args = 3, value_names = ["COMPONENT", "X", "Y"],
          allow_hyphen_values = true, action = clap::ArgAction::Append)]
    pivot: Vec<String>,
    /// 3D meshes: translate COMPONENT by (DX, DY, DZ), after its rotation (--rotate).
    /// COMPONENT is its name or 0-based index, as for --move. Repeatable. (2D: --move.)
    #[arg(long, num_args = 4, value_names = ["COMPONENT", "DX", "DY", "DZ"],
          allow_hyphen_values = true, action = clap::ArgAction::Append)]
    translate: Vec<String>,
    /// 3D meshes: rotate COMPONENT by ANGLE degrees about the axis of direction (AX, AY, AZ)
    /// through its pivot (right-handed: counter-clockwise seen from the axis's tip), before
    /// its translation (--translate). The pivot defaults to the volume centroid of the
    /// component's bodies (of its domain if it has no walls); see --pivot3. Repeatable.
    #[arg(long, num_args = 5, value_names = ["COMPONENT", "AX", "AY", "AZ", "ANGLE"],
          allow_hyphen_values = true, action = clap::ArgAction::Append)]
    rotate: Vec<String>,
    /// 3D meshes: the pivot of COMPONENT's rotation (--rotate), in its own (mesh file)
    /// coordinates. Repeatable. (2D: --pivot.)
    #[arg(long, num_args = 4, value_names = ["COMPONENT", "X", "Y", "Z"],
          allow_hyphen_values = true, action = clap::ArgAction::Append)]
    pivot3: Vec<String>,
    /// Keep each component's prepared work (pierce points, auxiliary quadtree or octree,
    /// wall distance; 2D and 3D entries apart) in this folder, keyed by a hash of its mesh content, the prepare options,
    /// the kernels and overmend's version; a later run with the same inputs (e.g. the next
    /// step of a moving-body loop, with another --move) skips the prepare. An unreadable or
    /// mismatching entry is recomputed and overwritten (the report says "stale").
    #[arg(long)]
    cache: Option<PathBuf>,
    /// Read each zone of a CGNS input as its own component (named after the zone), in file
    /// order, instead of all its zones as one mesh: a CGNS file holding the background and
    /// the near-body zones of an overset system is merged on its own.
    #[arg(long)]
    zones_as_components: bool,
    /// Write auxiliary quadtrees (distance, criterion), region D and the blanked inputs
    /// as .vtu files into this folder, for ParaView.
    #[arg(long)]
    debug_dir: Option<PathBuf>,
    /// Draw the merged mesh, and a zoom on the gap fill, into this PNG file. For 3D
    /// meshes: a planar slice (see --slice) with cells coloured by origin.
    #[arg(long)]
    picture: Option<PathBuf>,
    /// The slice plane of a 3D --picture: x=VALUE, y=VALUE or z=VALUE. Default: the plane
    /// z = const through the centre of the first overset's bodies (of its domain if it has
    /// no walls).
    #[arg(long, value_name = "AXIS=VALUE")]
    slice: Option<String>,
    /// Write the merge report as JSON: per component cells in, kept, blanked by region D
    /// and removed by the clean-up (by reason), how its prepare was obtained (reused or
    /// not) and its motion; per step the fill; the fill's angles; the area identity; time
    /// per stage and the time saved by reuse.
    #[arg(long)]
    report: Option<PathBuf>,
    /// Do not print the summary or progress bars on stderr.
    #[arg(short, long)]
    quiet: bool,
    /// Feature-driven patch (thesis §3.2): COMPONENT (file stem or 0-based index of a
    /// wall-less overset) takes its distance d_ov from the polylines in FILE (`x y` per
    /// line, `#` comments, a blank line between polylines; the component's own
    /// coordinates), e.g. a shock outline; use with
    /// --criterion '(d_bg - d_ov) - 2.5*d_bg*d_ov'. In 3D, `x y z` points: polylines in
    /// space (a wake or vortex core line). Repeatable.
    #[arg(long, num_args = 2, value_names = ["COMPONENT", "FILE"])]
    feature: Vec<String>,
    /// Grade the gap fill from one mesh's cell size to the other's across the gap
    /// (thesis fig. 3.6) instead of following the finer side.
    #[arg(long)]
    smooth_transition: bool,
    /// Copied from the global --max-memory.
    #[arg(skip)]
    max_memory: Option<u64>,
}

fn number(what: &str, s: &str) -> Result<f64, Error> {
    s.parse::<f64>()
        .ok()
        .filter(|v| v.is_finite())
        .ok_or_else(|| Error::BadOption(format!("{what}: '{s}' is not a finite number")))
}

fn merge(a: MergeArgs) -> Result<i32, Error> {
    let case = a.case.as_deref().map(Case::load).transpose()?;
    let copt = case.as_ref().map(|c| c.options.clone()).unwrap_or_default();
    let output = a.output.clone().or(copt.output.clone()).ok_or_else(|| {
        Error::BadOption("no output: give -o OUT (or `output` in the case file)".into())
    })?;
    // Defaults, then the case file's global keys, then the flags given here.
    let mut opts = MergeOptions::default();
    if let Some(c) = &case {
        c.apply_options(&mut opts)?;
    }
    if let Some(k) = a.kernel {
        opts.backend = match k {
            KernelChoice::Cgal => Backend::Cgal,
            KernelChoice::Native => Backend::Native,
        };
    }
    if let Some(text) = &a.criterion {
        opts.cut.criterion = Criterion::expression(text)?;
    } else if let Some(offset) = a.offset {
        opts.cut.criterion = Criterion::Difference { offset };
    }
    if a.fringe.is_some() {
        opts.cut.fringe = a.fringe;
    }
    if let Some(t) = a.wall_tolerance {
        if !(t.is_finite() && t > 0.0) {
            return Err(Error::BadOption(format!(
                "--wall-tolerance {t} must be a positive length"
            )));
        }
        opts.shared.tolerance = Some(t);
    }
    if let Some(h) = a.wall_spacing {
        opts.prepare.grid.wall_spacing = Spacing::Fixed(h);
    }
    if let Some(v) = a.alpha {
        opts.prepare.grid.alpha_threshold = v;
    }
    if a.no_medial {
        opts.prepare.grid.medial = false;
    }
    if let Some(v) = a.min_angle {
        opts.fill.min_angle_deg = v;
    }
    if let Some(v) = a.grading {
        opts.fill.grading = v;
    }
    if a.smooth_transition {
        opts.fill.blend = true;
    }
    // Feature files before the meshes: a bad file costs nothing.
    // `x y` files are 2D polylines, `x y z` files and `.stl` surfaces 3D features (checked
    // against the meshes below).
    let mut features = Vec::with_capacity(a.feature.len() / 2);
    let mut features3 = Vec::new();
    for pair in a.feature.chunks(2) {
        let path: &std::path::Path = pair[1].as_ref();
        match overmend::distance::feature::read_feature_any(path)? {
            FeatureFile::Plane(l) => features.push((pair[0].clone(), l, path.to_path_buf())),
            FeatureFile::Space(f) => features3.push((pair[0].clone(), f, path.to_path_buf())),
        }
    }
    let report = a.report.clone().or(copt.report.clone());
    let cache = a.cache.clone().or(copt.cache.clone());
    let cache3 = cache.clone();
    // Check the output's format before the work, so a typo costs nothing.
    let format = Format::from_path(&output)?;

    let clock = Instant::now();
    let mut session = match &case {
        Some(c) => c.session(opts)?,
        None => {
            let mut inputs: Vec<(String, io::Mesh)> = Vec::new();
            for p in a.background.iter().chain(&a.oversets) {
                if a.zones_as_components && Format::from_path(p)? == Format::Cgns {
                    inputs.extend(io::read_zones(p)?);
                } else {
                    inputs.push((stem(p), io::read_mesh(p)?));
                }
            }
            if inputs.len() < 2 {
                return Err(Error::BadOption(
                    "merge needs a background and at least one overset mesh (a CGNS file \
                     with several zones counts as several with --zones-as-components)"
                        .into(),
                ));
            }
            let mut s = Session::new(opts);
            for (name, mesh) in inputs {
                s.add(name, mesh);
            }
            s
        }
    };
    if let Some(dir) = cache {
        session = session.with_cache(dir);
    }
    let cache = cache3;
    // Repeats for one component add polylines; a flag adds to the case file's feature.
    let three_d = session.inputs().iter().any(|(_, m)| m.dim == 3);
    // Every feature file with whether it is 3D: the command line's, then the case file's.
    let case_features = case.iter().flat_map(|c| &c.components).filter_map(|c| {
        c.feature.as_ref().map(|(p, f)| {
            let space = matches!(f, FeatureFile::Space(_));
            (p, space)
        })
    });
    let misfit = features
        .iter()
        .map(|f| (&f.2, false))
        .chain(features3.iter().map(|f| (&f.2, true)))
        .chain(case_features)
        .find(|&(_, space)| space != three_d);
    if let Some((path, _)) = misfit {
        let (has, want) = if three_d {
            ("2D points 'x y'", "'x y z' points or an .stl surface")
        } else {
            ("a 3D feature", "'x y' points")
        };
        return Err(Error::BadOption(format!(
            "feature file {}: {has}, but the meshes are {}: a feature there needs {want}",
            path.display(),
            if three_d { "3D" } else { "2D" }
        )));
    }
    for (spec, lines, _) in features {
        let k = session.find(&spec)?;
        let f = &mut session.options_mut().features;
        f.0.entry(k).or_default().extend(lines);
    }
    let read_time = clock.elapsed().as_secs_f64();
    let inputs = session.inputs();
    if inputs.iter().any(|(_, m)| m.dim == 3) {
        if let Some((name, m)) = inputs.iter().find(|(_, m)| m.dim != 3) {
            return Err(Error::Component {
                component: name.to_string(),
                msg: format!(
                    "is a {}D mesh, but the other components are 3D: all components of a \
                     merge have the same dimension",
                    m.dim
                ),
            });
        }
        let mut components: Vec<overmend::merge::solid::Input3> = inputs
            .iter()
            .enumerate()
            .map(|(k, (n, m))| overmend::merge::solid::Input3 {
                name: n.to_string(),
                mesh: (*m).clone(),
                cut: session.cut_options(k).cloned(),
                motion: case
                    .as_ref()
                    .and_then(|c| c.components[k].motion3)
                    .unwrap_or_default(),
            })
            .collect();
        // The case file's 3D features first; a flag adds to them.
        let features3: Vec<(String, Feature3)> = case
            .iter()
            .flat_map(|c| &c.components)
            .filter_map(|rc| match &rc.feature {
                Some((_, FeatureFile::Space(f))) => Some((rc.name.clone(), f.clone())),
                _ => None,
            })
            .chain(features3.into_iter().map(|(c, f, _)| (c, f)))
            .collect();
        motions3(&a, &session, &mut components)?;
        priorities(&a, &mut session)?;
        let opts = session.options().clone();
        return merge3d(
            &a, &opts, components, features3, &output, format, report, read_time, cache,
        );
    }
    let only3 = [
        (
            !a.translate.is_empty(),
            "--translate",
            "--move COMPONENT DX DY ANGLE",
        ),
        (
            !a.rotate.is_empty(),
            "--rotate",
            "--move COMPONENT DX DY ANGLE",
        ),
        (!a.pivot3.is_empty(), "--pivot3", "--pivot COMPONENT X Y"),
    ];
    if let Some((_, flag, two)) = only3.iter().find(|(on, _, _)| *on) {
        return Err(Error::BadOption(format!(
            "{flag} moves a 3D mesh; these meshes are 2D: use {two}"
        )));
    }
    for m in a.moves.chunks(4) {
        let k = session.find(&m[0])?;
        let what = format!("--move {}", m[0]);
        let mut motion = session.motion(k);
        motion.dx = number(&what, &m[1])?;
        motion.dy = number(&what, &m[2])?;
        motion.angle_deg = number(&what, &m[3])?;
        session.set_motion(k, motion);
    }
    priorities(&a, &mut session)?;
    for p in a.pivot.chunks(3) {
        let k = session.find(&p[0])?;
        let what = format!("--pivot {}", p[0]);
        let mut motion = session.motion(k);
        motion.pivot = Some([number(&what, &p[1])?, number(&what, &p[2])?]);
        session.set_motion(k, motion);
    }
    if let Some(limit) = a.max_memory {
        overmend::resources::check_memory(&session.inputs(), session.options(), limit)?;
    }
    let bar = (!a.quiet && std::io::stderr().is_terminal()).then(progress_bar);
    // The bar shows up only once the merge has run for a second.
    let (done_tx, done_rx) = std::sync::mpsc::channel::<()>();
    let shower = bar.clone().map(|bar| {
        std::thread::spawn(move || {
            if done_rx.recv_timeout(Duration::from_secs(1)).is_err() {
                bar.set_draw_target(ProgressDrawTarget::stderr());
            }
        })
    });
    if let Some(bar) = &bar {
        let bar = bar.clone();
        session.set_progress(move |p| {
            bar.set_length(p.total as u64);
            bar.set_position(p.done as u64);
            bar.set_message(p.stage.to_string());
        });
    }
    let merged = session.merge();
    drop(done_tx);
    if let Some(t) = shower {
        let _ = t.join();
    }
    if let Some(bar) = &bar {
        bar.finish_and_clear();
    }
    let merged = merged?;
    let clock = Instant::now();
    if let Some(dir) = &a.debug_dir {
        write_debug_many(dir, &merged)?;
    }
    let mesh = merged.mesh();
    io::write_mesh_as(mesh, &output, format)?;
    if let Some(png) = &a.picture {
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
    if !a.quiet {
        eprintln!("{}", summary.summary());
        eprintln!("overmend: wrote {}", output.display());
    }
    Ok(0)
}

/// `--priority COMPONENT N` (shared walls), after the case file's `wall_priority`.
fn priorities(a: &MergeArgs, session: &mut Session) -> Result<(), Error> {
    for p in a.priority.chunks(2) {
        let k = session.find(&p[0])?;
        let n = p[1].parse::<i64>().map_err(|_| {
            Error::BadOption(format!("--priority {}: '{}' is not an integer", p[0], p[1]))
        })?;
        session.options_mut().shared.priority.push((k, n));
    }
    Ok(())
}

/// The 3D merge (thesis §2.2) of `components`, all 3D, in merge order, each placed by its
/// motion; prepared work through the `cache` folder when given.
#[allow(clippy::too_many_arguments)]
fn merge3d(
    a: &MergeArgs,
    opts: &MergeOptions,
    components: Vec<overmend::merge::solid::Input3>,
    features: Vec<(String, Feature3)>,
    output: &std::path::Path,
    format: Format,
    report: Option<PathBuf>,
    read_time: f64,
    cache: Option<PathBuf>,
) -> Result<i32, Error> {
    use overmend::merge::solid::{write_debug3, MergeReport3, Session3, StageTime3};
    // What the 3D merge does not do yet is refused, not silently ignored.
    let unsupported = [
        (a.smooth_transition, "--smooth-transition"),
        (a.min_angle.is_some(), "--min-angle (a 2D fill option)"),
    ];
    if let Some((_, flag)) = unsupported.iter().find(|(on, _)| *on) {
        return Err(Error::BadOption(format!(
            "{flag} is not supported for 3D meshes yet"
        )));
    }
    if let Some(limit) = a.max_memory {
        let inputs: Vec<(&str, &overmend::mesh::Mesh)> = components
            .iter()
            .map(|c| (c.name.as_str(), &c.mesh))
            .collect();
        overmend::resources::check_memory3(&inputs, limit)?;
    }
    let mut opts = opts.clone();
    if let Some(g) = a.grading {
        opts.volume.fill.grading = g;
    }
    // The bar shows up only once the merge has run for a second, as in 2D.
    let bar = (!a.quiet && std::io::stderr().is_terminal()).then(progress_bar);
    let started = Instant::now();
    let mut tell = |p: overmend::merge::Progress| {
        if let Some(bar) = &bar {
            if started.elapsed() > Duration::from_secs(1) {
                bar.set_draw_target(ProgressDrawTarget::stderr());
            }
            bar.set_length(p.total as u64);
            bar.set_position(p.done as u64);
            bar.set_message(p.stage.to_string());
        }
    };
    let mut session = Session3::new(opts);
    if let Some(dir) = cache {
        session = session.with_cache(dir);
    }
    for c in components {
        let k = session.add(c.name, c.mesh);
        session.set_motion(k, c.motion);
        if let Some(cut) = c.cut {
            session.set_cut_options(k, cut);
        }
    }
    for (spec, feature) in features {
        let k = session.find(&spec)?;
        session.add_feature(k, feature);
    }
    let merged = session.merge(Some(&mut tell));
    if let Some(bar) = &bar {
        bar.finish_and_clear();
    }
    let merged = merged?;
    // Stage times after the merge, each apart, so that "write" is the output mesh alone
    // (the I/O floor the benchmarks compare against).
    let mut after: Vec<StageTime3> = Vec::new();
    let mut clock = Instant::now();
    let mut lap = |stage: &str, clock: &mut Instant| {
        after.push(StageTime3 {
            stage: stage.into(),
            seconds: clock.elapsed().as_secs_f64(),
        });
        *clock = Instant::now();
    };
    io::write_mesh_as(merged.mesh(), output, format)?;
    lap("write", &mut clock);
    if let Some(dir) = &a.debug_dir {
        write_debug3(dir, &merged)?;
        lap("debug dump", &mut clock);
    }
    if let Some(png) = &a.picture {
        use overmend::mesh::slice::{slice, Plane};
        let plane = match &a.slice {
            Some(t) => Plane::parse(t).map_err(Error::BadOption)?,
            None => Plane {
                axis: 2,
                value: merged.placements[1]
                    .apply(merged.components[1].body_centre())
                    .z,
            },
        };
        let cut = slice(merged.mesh(), plane);
        if cut.cells.is_empty() {
            return Err(Error::BadOption(format!(
                "the slice {}={} misses the mesh: give --slice through it",
                ["x", "y", "z"][plane.axis],
                plane.value
            )));
        }
        let popts = picture::PictureOptions {
            categories: picture::origin_categories(&merged.names),
            ..Default::default()
        };
        match picture::cells_window(&cut, "origin", ORIGIN_FILL, 0.25) {
            Some(w) => picture::render_overview_and_zoom_png(&cut, png, w, &popts)?,
            None => picture::render_png(&cut, png, &popts)?,
        }
        lap("picture", &mut clock);
    } else if a.slice.is_some() {
        return Err(Error::BadOption("--slice needs --picture".into()));
    }
    let mut summary = MergeReport3::new(&merged);
    lap("report (output validated)", &mut clock);
    summary.times.insert(
        0,
        StageTime3 {
            stage: "read".into(),
            seconds: read_time,
        },
    );
    summary.times.extend(after);
    if let Some(path) = &report {
        io::atomic_write(path, |w| {
            serde_json::to_writer_pretty(&mut *w, &summary)?;
            writeln!(w)
        })?;
    }
    if !a.quiet {
        eprintln!("{}", summary.summary());
        eprintln!("overmend: wrote {}", output.display());
    }
    Ok(0)
}

/// The 3D motion flags (--translate, --rotate, --pivot3) over the case file's motions; the
/// 2D ones (--move, --pivot) are refused with the 3D option to use.
fn motions3(
    a: &MergeArgs,
    session: &Session,
    components: &mut [overmend::merge::solid::Input3],
) -> Result<(), Error> {
    if !a.moves.is_empty() {
        return Err(Error::BadOption(
            "--move COMPONENT DX DY ANGLE is the 2D motion; these meshes are 3D: use \
             --translate COMPONENT DX DY DZ and --rotate COMPONENT AX AY AZ ANGLE"
                .into(),
        ));
    }
    if !a.pivot.is_empty() {
        return Err(Error::BadOption(
            "--pivot COMPONENT X Y is the 2D pivot; these meshes are 3D: use --pivot3 \
             COMPONENT X Y Z"
                .into(),
        ));
    }
    for t in a.translate.chunks(4) {
        let k = session.find(&t[0])?;
        let what = format!("--translate {}", t[0]);
        components[k].motion.translate = [
            number(&what, &t[1])?,
            number(&what, &t[2])?,
            number(&what, &t[3])?,
        ];
    }
    for r in a.rotate.chunks(5) {
        let k = session.find(&r[0])?;
        let what = format!("--rotate {}", r[0]);
        let axis = [
            number(&what, &r[1])?,
            number(&what, &r[2])?,
            number(&what, &r[3])?,
        ];
        if axis == [0.0; 3] {
            return Err(Error::BadOption(format!(
                "{what}: the rotation axis (0, 0, 0) has zero length: give a direction"
            )));
        }
        let m = &mut components[k].motion;
        m.axis = axis;
        m.angle_deg = number(&what, &r[4])?;
    }
    for p in a.pivot3.chunks(4) {
        let k = session.find(&p[0])?;
        let what = format!("--pivot3 {}", p[0]);
        components[k].motion.pivot = Some([
            number(&what, &p[1])?,
            number(&what, &p[2])?,
            number(&what, &p[3])?,
        ]);
    }
    Ok(())
}

/// A bar drawn nowhere until `merge` gives it stderr.
fn progress_bar() -> ProgressBar {
    let bar = ProgressBar::with_draw_target(Some(0), ProgressDrawTarget::hidden());
    if let Ok(style) = ProgressStyle::with_template("{elapsed:>4} [{bar:30}] {pos}/{len} {msg}") {
        bar.set_style(style.progress_chars("=> "));
    }
    bar.enable_steady_tick(Duration::from_millis(200));
    bar
}

/// A component's name in messages: its file name without extension (a polyMesh folder: its
/// case folder's name).
fn stem(path: &std::path::Path) -> String {
    if path.is_dir() {
        if let Some(name) = io::foam::case_name(path) {
            return name;
        }
    }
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
    if mesh.dim == 3 {
        let tau = report
            .of_kind(overmend::mesh::FindingKind::TauCheck)
            .count();
        if tau == 0 {
            println!("DLR-TAU sub-tetrahedron check: every cell passes");
        } else {
            println!("DLR-TAU sub-tetrahedron check: {tau} cell(s) fail");
        }
    }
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
