//! The 2D merge, stage by stage (thesis §2.1): per component [`Component::prepare`]
//! (boundaries, piercing, auxiliary quadtree, medial refinement, wall distance), then between
//! the two the hole-cutting region D ([`crate::interface::hole_region_placed`]), then blanking, clean-up and the
//! gap fill ([`merge_pair`]). [`merge_many`] merges N components incrementally: each overset
//! into the result so far, which becomes the next step's background mesh.
//!
//! Each component is prepared exactly once, in its own frame: the background of step k is
//! the union of the prepared components 0..k (see [`crate::interface::hole_region_placed`]), never a re-prepared
//! merged mesh. A [`Session`] keeps the prepared components, so a caller can move one
//! ([`Session::set_motion`]) and merge again without redoing any prepare; with
//! [`Session::with_cache`] prepared work also survives across processes.
//!
//! Layout: this module is the driver ([`merge_two`], [`merge_many`] and one step,
//! `merge_step`); `step` blanks and fills one pair of meshes ([`merge_pair`]); `session` keeps
//! prepared components between merges ([`Session`]); `cache` keeps them across processes;
//! `report` builds the [`MergeReport`]; `debug` writes the ParaView dump ([`write_debug`]).
//! `solid` is the 3D merge (thesis §2.2): driver, report and debug dump of [`solid::merge_many3`];
//! `session3` keeps prepared 3D components between merges ([`solid::Session3`], moves
//! included) and `cache3` keeps them across processes (`.prep3` entries).

use std::sync::Arc;
use std::time::Instant;

use glam::DVec2;

use crate::component::{Component, Placed, PrepareOptions, Rigid};
use crate::gapfill::FillOptions;
use crate::interface::{hole_region_shared, CutOptions, HoleCut};
use crate::kernels::Backend;
use crate::mesh::Mesh;
use crate::sharedwall::plane::{SharedCut, SharedWall, Sides};
use crate::sharedwall::{SharedWallOptions, Winner};
use crate::{Error, Result};

mod cache;
mod cache3;
mod debug;
mod entries;
mod report;
mod session;
mod session3;
pub mod solid;
mod step;

pub use debug::{write_debug, write_debug_many};
pub use report::{
    AreaIdentity, ComponentReport, FillReport, MergeReport, MotionReport, PrepareInfo, StepReport,
};
pub use session::{Progress, Session};
pub use step::{merge_pair, merge_pair_shared, FillSliver, MergeOutcome, SliverCause};

/// Every option of a merge (the 3D merge takes `prepare.grid`, `cut`, `backend` and
/// `volume`).
#[derive(Debug, Clone)]
pub struct MergeOptions {
    pub prepare: PrepareOptions,
    pub cut: CutOptions,
    pub fill: FillOptions,
    /// Blanking clean-up and gap fill of 3D merges.
    pub volume: solid::VolumeOptions,
    pub backend: Backend,
    /// Feature-driven components (`--feature`, thesis §3.2), by component index: their
    /// distance is taken from the feature polylines (in the component's own coordinates, so
    /// a feature moves with its component), not from walls.
    pub features: crate::distance::feature::Features,
    /// Shared walls: tolerance and priorities (2D).
    pub shared: SharedWallOptions,
}

impl Default for MergeOptions {
    fn default() -> Self {
        MergeOptions {
            prepare: PrepareOptions::default(),
            cut: CutOptions::default(),
            fill: FillOptions::default(),
            volume: Default::default(),
            backend: Backend::default_available(),
            features: Default::default(),
            shared: Default::default(),
        }
    }
}

/// Wall-clock seconds of one stage.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct StageTime {
    pub stage: &'static str,
    pub seconds: f64,
}

/// One merge step with everything that led to it (for reports and the debug dump).
#[derive(Debug, Clone)]
pub struct Merged {
    /// The prepared components of the step (own frames): the background's parts (every
    /// component merged before), then the overset.
    pub components: Vec<Arc<Component>>,
    /// Their placements, in the same order.
    pub placements: Vec<Rigid>,
    /// The step's background mesh (the result so far; component 0 placed for step 1).
    pub background: Mesh,
    /// The overset mesh as placed (moved by its motion).
    pub overset: Mesh,
    pub cut: HoleCut,
    /// The options the step was cut with.
    pub cut_options: CutOptions,
    pub outcome: MergeOutcome,
    pub times: Vec<StageTime>,
}

impl Merged {
    pub fn mesh(&self) -> &Mesh {
        &self.outcome.mesh
    }

    /// The overset's prepared component.
    pub fn overset_component(&self) -> &Component {
        self.components.last().expect("a step has an overset")
    }
}

/// Merges an overset mesh into a background mesh, both unmoved. `names` name the two
/// components in errors.
pub fn merge_two(
    background: Mesh,
    overset: Mesh,
    names: [&str; 2],
    opts: &MergeOptions,
) -> Result<Merged> {
    opts.features
        .check(&[names[0].to_string(), names[1].to_string()])?;
    let clock = Instant::now();
    let bg = Arc::new(Component::prepare(
        background,
        names[0],
        &opts.prepare,
        opts.backend,
    )?);
    let t_bg = clock.elapsed().as_secs_f64();
    let clock = Instant::now();
    let mut ov = Component::prepare(overset, names[1], &opts.prepare, opts.backend)?;
    if let Some(lines) = opts.features.get(1) {
        ov.use_feature_distance(lines, opts.backend)?;
    }
    let ov = Arc::new(ov);
    let t_ov = clock.elapsed().as_secs_f64();
    let mesh = bg.mesh.clone();
    let mut m = merge_step(
        vec![(bg, Rigid::IDENTITY), (ov, Rigid::IDENTITY)],
        mesh,
        true,
        &opts.cut,
        opts,
    )?;
    m.times.splice(
        0..0,
        [
            StageTime {
                stage: "prepare background",
                seconds: t_bg,
            },
            StageTime {
                stage: "prepare overset",
                seconds: t_ov,
            },
        ],
    );
    Ok(m)
}

/// One step: the last of `placed` merged into `background_mesh`, the union of the others.
/// `first`: the background is the first component's mesh as placed (step 1), whose
/// prepare's validation stands for it as the overset's does for the overset; a later
/// step's background (the previous step's output) is validated here.
fn merge_step(
    placed: Vec<(Arc<Component>, Rigid)>,
    background_mesh: Mesh,
    first: bool,
    cut_opts: &CutOptions,
    opts: &MergeOptions,
) -> Result<Merged> {
    let mut times = Vec::new();
    let mut clock = Instant::now();
    let mut lap = |stage: &'static str| {
        times.push(StageTime {
            stage,
            seconds: clock.elapsed().as_secs_f64(),
        });
        clock = Instant::now();
    };
    let views: Vec<Placed> = placed.iter().map(|(c, r)| Placed::new(c, *r)).collect();
    let (ov, parts) = views.split_last().expect("a step has two components");
    let overset = ov.mesh();
    crate::mesh::validate::units::check_units(
        &background_mesh,
        &parts_name(parts),
        &overset,
        ov.name(),
    )?;
    // Each mesh validated once, for the shared-wall search and the merge; a component's
    // mesh when it was prepared (a rigid motion changes no loop and no validity).
    let prepared = |c: &Component| crate::mesh::validate::ValidationReport {
        loops: c.validated_loops.clone(),
        ..Default::default()
    };
    let reports = [
        if first {
            prepared(parts[0].component)
        } else {
            // The previous step's output: its loops and structure (the geometric checks
            // hold by the assembly, and the final output is validated whole).
            crate::mesh::validate::boundary_loops_2d(&background_mesh)
        },
        prepared(ov.component),
    ];
    let shared = find_shared(&background_mesh, &reports, parts, ov, &overset, opts)?;
    lap("shared walls");
    // The hole cutting reports components that do not overlap and walls that cross.
    let lying = shared.as_ref().map_or_else(Vec::new, |s| {
        let (bp, op) = (background_mesh.points_2d(), overset.points_2d());
        let seg = |p: &[DVec2], e: &[u32; 2]| [p[e[0] as usize], p[e[1] as usize]];
        s.0.background_edges
            .iter()
            .map(|e| seg(&bp, e))
            .chain(s.0.overset_edges.iter().map(|e| seg(&op, e)))
            .collect()
    });
    let cut = hole_region_shared(
        parts,
        ov,
        cut_opts,
        shared.as_ref().and_then(|s| s.1.as_ref()),
        &lying,
    )?;
    check_inside(&parts[0], ov)?;
    lap("hole cutting");
    let outcome = step::merge_pair_validated(
        &background_mesh,
        &overset,
        reports,
        &cut.region,
        &opts.fill,
        opts.backend,
        shared.as_ref().map(|s| &s.0),
    )
    .map_err(|e| e.in_stage(ov.name(), "gap fill (constrained Delaunay)"))?;
    lap("blank and fill");
    let (components, placements) = placed.into_iter().unzip();
    Ok(Merged {
        components,
        placements,
        background: background_mesh,
        overset,
        cut,
        cut_options: cut_opts.clone(),
        outcome,
        times,
    })
}

/// The step's shared wall (thesis §2.2.1), and the hole cutting's fields when the overset
/// wins it. The background's side is owned by the component its cells' `origin` names
/// (component 0 before any step wrote one).
#[allow(clippy::type_complexity)]
fn find_shared(
    background_mesh: &Mesh,
    reports: &[crate::mesh::validate::ValidationReport; 2],
    parts: &[Placed],
    ov: &Placed,
    overset: &Mesh,
    opts: &MergeOptions,
) -> Result<Option<(SharedWall, Option<SharedCut>)>> {
    let (bg_loops, ov_loops) = (&reports[0].loops, &reports[1].loops);
    let origin = background_mesh
        .cell_field("origin")
        .filter(|f| f.components == 1 && f.data.len() == background_mesh.cells.len());
    let owner = |cell: usize| -> (String, i64) {
        let k = origin
            .map(|f| f.data[cell])
            .filter(|&o| o >= 0.0 && (o as usize) < parts.len())
            .map_or(0, |o| o as usize);
        (parts[k].name().to_string(), opts.shared.priority_of(k))
    };
    let bg_name = parts_name(parts);
    let sides = Sides {
        background: &bg_name,
        overset: ov.name(),
        overset_priority: opts.shared.priority_of(parts.len()),
        owner: &owner,
    };
    let Some(shared) = crate::sharedwall::plane::find(
        background_mesh,
        bg_loops,
        overset,
        ov_loops,
        &opts.shared,
        &sides,
        opts.backend,
    )?
    else {
        return Ok(None);
    };
    let cut = if shared.winner == Winner::Overset {
        let c = ov.component;
        let world = ov.rigid.apply_all(c.grid.tree.nodes());
        Some(SharedCut::new(
            &shared,
            background_mesh,
            bg_loops,
            overset,
            ov_loops,
            &world,
            &c.distance,
            &c.outer_distance,
            opts.backend,
        )?)
    } else {
        None
    };
    Ok(Some((shared, cut)))
}

/// An N-component merge: step k (0-based) merged component k + 1 into the result of the
/// steps before it (component 0, the background, for step 0).
#[derive(Debug, Clone)]
pub struct MergedMany {
    /// Component names, in merge order (0: the background).
    pub names: Vec<String>,
    /// One merge step per overset. The `origin` field of each step's mesh holds component
    /// indices into `names` (and [`ORIGIN_FILL`](crate::gapfill::ORIGIN_FILL) for every fill
    /// cell so far).
    pub steps: Vec<Merged>,
    /// Per step: the `origin` of each cell of its (polygon-split) background, i.e. which
    /// component the background cells the step blanked or kept came from.
    pub background_origins: Vec<Vec<f64>>,
    /// Per component: how its prepared work was obtained.
    pub prepare: Vec<PrepareInfo>,
    /// Per component: its motion, when it has one.
    pub motions: Vec<Option<MotionReport>>,
    /// Leading steps taken from the session's last merge ([`Session::with_step_reuse`]).
    pub steps_reused: usize,
}

impl MergedMany {
    /// The final mesh.
    pub fn mesh(&self) -> &Mesh {
        self.steps
            .last()
            .expect("a multi-merge has at least one step")
            .mesh()
    }
}

/// Merges `components` incrementally in the order given: the first is the background, each
/// next one is an overset merged into the result so far (which has the walls of every
/// component merged before it). In the final mesh the cell field `origin` is the index of the
/// component a kept cell came from, or [`ORIGIN_FILL`](crate::gapfill::ORIGIN_FILL) for
/// cells of any step's gap fill. Each component is prepared once ([`Session`] with no
/// motions).
pub fn merge_many(components: Vec<(String, Mesh)>, opts: &MergeOptions) -> Result<MergedMany> {
    let mut session = Session::new(opts.clone());
    for (name, mesh) in components {
        session.add(name, mesh);
    }
    session.merge()
}

/// The name of a step's background: its components joined by `+`.
fn parts_name(parts: &[Placed]) -> String {
    parts.iter().map(|p| p.name()).collect::<Vec<_>>().join("+")
}

/// Resolves a component given on the command line (`--move`, `--feature` ...): its name, or
/// its 0-based index written as a number (a name wins).
pub fn find_component(name_or_index: &str, names: &[String]) -> Result<usize> {
    if let Some(k) = names.iter().position(|n| n == name_or_index) {
        return Ok(k);
    }
    match name_or_index.parse::<usize>() {
        Ok(k) if k < names.len() => Ok(k),
        _ => Err(Error::BadOption(format!(
            "no component '{name_or_index}' (the components are {}, or their index 0 to {})",
            names
                .iter()
                .map(|n| format!("'{n}'"))
                .collect::<Vec<_>>()
                .join(", "),
            names.len().saturating_sub(1)
        ))),
    }
}

/// An overset whose outer boundary leaves the background's far field is refused: the merged
/// domain would be the union, which the gap fill does not build (its far field would be
/// part background, part overset fringe).
fn check_inside(bg: &Placed, ov: &Placed) -> Result<()> {
    let outside = ov
        .outer_polylines()
        .into_iter()
        .flatten()
        .find(|&p| !bg.in_outer(p));
    match outside {
        Some(p) => Err(crate::Error::Components {
            first: bg.name().to_string(),
            second: ov.name().to_string(),
            msg: format!(
                "the overset sticks out of the background: its outer boundary leaves the \
                 background's far field at ({:.6}, {:.6}); enlarge the background or shrink \
                 the overset",
                p.x, p.y
            ),
        }),
        None => Ok(()),
    }
}
