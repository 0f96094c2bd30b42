//! The 3D merge driver (thesis §2.2): the 3D sibling of the 2D session. Each component is
//! prepared once ([`Component3::prepare`]); step k cuts component k against the union of
//! components 0..k-1 ([`hole_region3`]), blanks the result so far and component k
//! ([`blank3_with`]), and fills the gap between them ([`merge_pair3_with`]). The final mesh has the
//! cell field `origin` (0 background, k the k-th overset, [`ORIGIN_FILL`] for fill cells of
//! any step).

use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

pub use super::session3::Session3;
use super::{MergeOptions, PrepareInfo, Progress};
use crate::component3::{transform_mesh3, Component3, Motion3, Placed3, Rigid3};
use crate::gapfill::fill3::{
    assemble3, fill_gap3, refill_gap3, Fill3Options, Fill3Stats, GapFill3, Sliver3, SliverCause,
};
use crate::gapfill::{CellSource, ORIGIN_FILL};
use crate::holecut::blank3::{
    blank3_remove, blank3_remove_for, blank3_with, Cleanup3Options, CleanupMemo, Topo3,
};
use crate::holecut::{Blanked, Reason};
use crate::interface::cut3::{hole_region3_shared, HoleCut3};
use crate::interface::CutOptions;
use crate::io::write_mesh;
use crate::mesh::{CellKind, Field, Mesh};
use crate::sharedwall::space::{self, SharedCut3, SharedWall3, SharedWallReport3};
use crate::sharedwall::{Sides, Winner};
use crate::{Error, Result};

/// Options of the 3D merge that have no 2D counterpart.
#[derive(Debug, Clone, Default)]
pub struct VolumeOptions {
    pub cleanup: Cleanup3Options,
    pub fill: Fill3Options,
}

/// Wall-clock seconds of one stage.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct StageTime3 {
    pub stage: String,
    pub seconds: f64,
}

/// One 3D merge step.
#[derive(Debug, Clone)]
pub struct Step3 {
    /// Index of the overset merged in this step.
    pub overset: usize,
    /// The step's background mesh (the result so far) and its cells' `origin`.
    pub background: Mesh,
    pub background_origin: Vec<f64>,
    pub cut: HoleCut3,
    pub blanked: Blanked,
    pub fill: Fill3Stats,
    /// Fill cells still under the quality target, worst first ([`Fill3Options`]).
    pub slivers: Vec<Sliver3>,
    /// The step's shared wall, when the two share one.
    pub shared_wall: Option<SharedWallReport3>,
    /// Its pieces for the debug dump, as placed: the winner's kept shared faces, the loser's
    /// degenerated faces and the zipper triangles.
    pub shared_wall_faces: Vec<(&'static str, [glam::DVec3; 3])>,
    /// The mesh after this step.
    pub mesh: Mesh,
    pub sources: Vec<CellSource>,
}

/// An N-component 3D merge.
#[derive(Debug, Clone)]
pub struct MergedMany3 {
    pub names: Vec<String>,
    /// The prepared components, in their own frames (shared with the [`Session3`]).
    pub components: Vec<Arc<Component3>>,
    /// Per component: its motion, own frame → world.
    pub placements: Vec<Rigid3>,
    pub steps: Vec<Step3>,
    pub times: Vec<StageTime3>,
    /// Per component: how its prepared work was obtained (computed, kept, cache).
    pub prepare: Vec<PrepareInfo>,
    /// Per component: its motion, when it has one.
    pub motions: Vec<Option<MotionReport3>>,
}

/// The motion applied to a 3D component, resolved (the pivot filled in).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct MotionReport3 {
    pub translate: [f64; 3],
    /// The rotation axis as given (not normalised).
    pub axis: [f64; 3],
    pub angle_deg: f64,
    pub pivot: [f64; 3],
}

impl MergedMany3 {
    /// The final mesh.
    pub fn mesh(&self) -> &Mesh {
        &self
            .steps
            .last()
            .expect("a 3D merge has at least one step")
            .mesh
    }
}

/// One component of a 3D merge: its name, mesh and, optionally, its own hole-cutting
/// options for the step in which it is the overset (a case file's per-component criterion,
/// offset or fringe) and its rigid motion.
#[derive(Debug, Clone)]
pub struct Input3 {
    pub name: String,
    pub mesh: Mesh,
    pub cut: Option<CutOptions>,
    pub motion: Motion3,
}

/// Merges 3D `components` incrementally in the order given (the first is the background),
/// each placed by its motion, in a one-off [`Session3`]. `progress` hears of every stage as
/// it starts.
pub fn merge_many3(
    components: Vec<Input3>,
    opts: &MergeOptions,
    progress: Option<&mut dyn FnMut(Progress)>,
) -> Result<MergedMany3> {
    let mut session = Session3::new(opts.clone());
    for c in components {
        let k = session.add(c.name, c.mesh);
        session.set_motion(k, c.motion);
        if let Some(cut) = c.cut {
            session.set_cut_options(k, cut);
        }
    }
    session.merge(progress)
}

/// The steps of a 3D merge of prepared `components` placed by `rigids` (own frame → world):
/// step k cuts component k against components 0..k-1, blanks the result so far and the moved
/// component k, and fills the gap. `done` of `total` progress stages are behind.
#[allow(clippy::too_many_arguments)]
pub(super) fn merge_placed3(
    names: Vec<String>,
    components: Vec<Arc<Component3>>,
    rigids: Vec<Rigid3>,
    cuts: Vec<Option<CutOptions>>,
    opts: &MergeOptions,
    mut done: usize,
    total: usize,
    mut progress: Option<&mut dyn FnMut(Progress)>,
) -> Result<MergedMany3> {
    let (volume, backend) = (&opts.volume, opts.backend);
    let mut tell = |stage: &str| {
        if let Some(f) = progress.as_mut() {
            f(Progress { done, total, stage });
        }
        done += 1;
    };
    let mut times = Vec::new();
    let mut timed = |stage: String, t: Instant| {
        times.push(StageTime3 {
            stage,
            seconds: t.elapsed().as_secs_f64(),
        })
    };
    let placed: Vec<Placed3> = components
        .iter()
        .zip(&rigids)
        .map(|(c, r)| Placed3::new(c, *r))
        .collect();
    let mut result = placed[0].mesh();
    let mut origin = vec![0.0; result.cells.len()];
    let mut steps = Vec::with_capacity(placed.len() - 1);
    for k in 1..placed.len() {
        let ov = placed[k];
        let cut = cuts[k].as_ref().unwrap_or(&opts.cut);
        tell(&format!("step {k}: hole cutting"));
        let t = Instant::now();
        // The blanking and the fill see the overset's mesh where it is; D stays in the
        // overset's frame and is queried there.
        let ov_mesh = ov.mesh();
        let pair_err = |msg: String| Error::Components {
            first: parts_name(&names[..k]),
            second: names[k].clone(),
            msg: format!("blanking: {msg}"),
        };
        // One face topology per mesh for the shared walls, the blanking and the fill.
        // Side by side: each build has serial passes (the face sweep, the vertex stars).
        // The prepares' face matchings hold for the components' meshes wherever they are
        // placed; a later step's background is the merge so far.
        let bg_faces = if k == 1 {
            placed[0].component.face_matching()
        } else {
            None
        };
        let (tb, to) = rayon::join(
            || Topo3::with_faces(&result, bg_faces, true, "background"),
            || Topo3::with_faces(&ov_mesh, ov.component.face_matching(), false, "overset"),
        );
        let (mut tb, mut to) = (tb.map_err(pair_err)?, to.map_err(pair_err)?);
        let found = find_shared3(&tb, &to, &names, &origin, k, opts)?;
        // The background winning changes nothing upstream (as in 2D): the overset's shared
        // faces stay fringe, D keeps the fringe margin from them, its cells on the wall are
        // blanked and the background's wall is kept whole.
        let shared = found.clone().filter(|s| s.winner == Winner::Overset);
        let shared_cut = match &shared {
            Some(s) => {
                let world = if ov.rigid.is_identity() {
                    ov.component.tree.nodes().to_vec()
                } else {
                    ov.world_nodes()
                };
                let c = ov.component;
                Some(SharedCut3::new_on_octree(
                    s,
                    &tb,
                    &to,
                    &world,
                    &c.distance,
                    &c.outer_distance,
                    backend,
                )?)
            }
            None => None,
        };
        let hole = hole_region3_shared(&placed[..k], ov, cut, shared_cut.as_ref())?;
        timed(format!("step {k}: hole cutting"), t);
        tell(&format!("step {k}: blanking"));
        let t = Instant::now();
        let in_d = |p: glam::DVec3| hole.contains_world(p);
        if let Some(s) = &shared {
            to.share_walls(&s.overset_slots(), &[]);
            tb.share_walls(&[], &s.unprotect());
        }
        let (tb, to) = (tb, to);
        let (mut blanked, mut memo) =
            blank3_with(&tb, &to, &in_d, &volume.cleanup).map_err(pair_err)?;
        if let Some(s) = &shared {
            degenerate(&tb, &to, &mut blanked, &mut memo, s, volume, backend).map_err(pair_err)?;
        }
        timed(format!("step {k}: blanking"), t);
        if blanked.overset.kept() == 0 {
            return Err(Error::Components {
                first: parts_name(&names[..k]),
                second: names[k].clone(),
                msg: match &found {
                    Some(f) if f.winner == Winner::Background => format!(
                        "no overset cell lies inside the hole-cutting region D: '{}' won the \
                         shared wall, so the overset's cells on it and within the clean-up's \
                         gap of its wall cells went, which leaves none (give the overset the \
                         priority, or make it thicker than the background's wall cells)",
                        f.report.background
                    ),
                    _ => "no overset cell lies inside the hole-cutting region D".into(),
                },
            });
        }
        tell(&format!("step {k}: gap fill"));
        let t = Instant::now();
        let zip_of = |b: &Blanked| -> Result<Option<space::Zipper3>> {
            let Some(s) = &shared else { return Ok(None) };
            let z = space::zipper(&tb, &to, b, s, backend)?;
            if let Some(&c) = z.must_remove.first() {
                return Err(Error::Unsupported(format!(
                    "shared wall: background cell {c} still stands on the degenerated wall"
                )));
            }
            Ok(Some(z))
        };
        let fill = |b: &Blanked, prev: Option<&GapFill3>| {
            let z = zip_of(b)?;
            let (bk, ok, z) = (
                &b.background.keep,
                &b.overset.keep,
                z.as_ref().map(|z| &z.fill),
            );
            match prev {
                None => fill_gap3(&tb, bk, &to, ok, &volume.fill, backend, z),
                Some(p) => refill_gap3(p, &tb, bk, &to, ok, &volume.fill, backend, z),
            }
        };
        let mut gap =
            fill(&blanked, None).map_err(|e| e.in_stage(&names[k], "gap fill (TetGen)"))?;
        let gave = give_way_for_fill(&tb, &to, &mut blanked, memo, &mut gap, volume, &fill);
        gap.stats.removed_for_quality = gave.removed;
        gap.stats.fill_rounds = gave.rounds;
        gap.stats.local_refills = gave.local;
        gap.stats.local_refill_fallbacks = gave.fallbacks;
        let zipped = zip_of(&blanked)?;
        let merged = assemble3(
            &tb,
            &blanked.background.keep,
            &to,
            &blanked.overset.keep,
            gap,
            zipped.as_ref().map(|z| &z.fill),
        );
        timed(format!("step {k}: gap fill"), t);
        let (shared_wall, shared_wall_faces) = match (&shared, &found) {
            (None, Some(f)) => {
                let mut r = f.report.clone();
                r.kept_area = r.background_area;
                r.degenerated_area = r.overset_area;
                (Some(r), Vec::new())
            }
            (Some(s), _) => {
                let z = zipped.expect("a shared wall has a zipper");
                let mut r = s.report.clone();
                r.kept_area = z.kept_area;
                r.degenerated_area = z.degenerated_area;
                r.zipper_area = z.zipper_area;
                r.zipper_triangles = z.fill.zipper.len();
                r.zipper_min_angle_deg = z.zipper_min_angle_deg;
                r.zipper_seconds = z.seconds;
                let faces = z
                    .kept
                    .iter()
                    .map(|t| ("kept", *t))
                    .chain(z.degenerated.iter().map(|t| ("degenerated", *t)))
                    .chain(z.triangles.iter().map(|t| ("zipper", *t)))
                    .collect();
                (Some(r), faces)
            }
            (None, None) => (None, Vec::new()),
        };
        let new_origin: Vec<f64> = merged
            .sources
            .iter()
            .map(|s| match *s {
                CellSource::Background(i) => origin[i as usize],
                CellSource::Overset(_) => k as f64,
                CellSource::Fill(_) => ORIGIN_FILL,
            })
            .collect();
        let mut mesh = merged.mesh;
        set_origin(&mut mesh, &new_origin);
        steps.push(Step3 {
            overset: k,
            background: std::mem::replace(&mut result, mesh.clone()),
            background_origin: std::mem::replace(&mut origin, new_origin),
            cut: hole,
            blanked,
            fill: merged.stats,
            slivers: merged.slivers,
            shared_wall,
            shared_wall_faces,
            mesh,
            sources: merged.sources,
        });
    }
    let n = components.len();
    Ok(MergedMany3 {
        names,
        components,
        placements: rigids,
        steps,
        times,
        prepare: Vec::new(),
        motions: vec![None; n],
    })
}

/// The step's shared wall (thesis §2.2.1), between the result so far (`tb`, its cells'
/// `origin` naming the component each came from) and overset `k` (`to`).
fn find_shared3(
    tb: &Topo3,
    to: &Topo3,
    names: &[String],
    origin: &[f64],
    k: usize,
    opts: &MergeOptions,
) -> Result<Option<SharedWall3>> {
    let owner = |cell: usize| -> (String, i64) {
        let c = origin
            .get(cell)
            .filter(|&&o| o >= 0.0 && (o as usize) < k)
            .map_or(0, |&o| o as usize);
        (names[c].clone(), opts.shared.priority_of(c))
    };
    let bg_name = parts_name(&names[..k]);
    let sides = Sides {
        background: &bg_name,
        overset: &names[k],
        overset_priority: opts.shared.priority_of(k),
        owner: &owner,
    };
    space::find(tb, to, &opts.shared, &sides, opts.backend)
}

/// Wall degeneration: the background cells standing on wall faces the zipper degenerates
/// (under the overset's kept shared wall) go, and so do the kept parts of boundary-layer
/// columns the blanking cut beside it ([`space::cut_layer_columns`]); the clean-up runs
/// again; a few rounds, as the clean-up may take overset cells and so change the kept wall.
fn degenerate(
    tb: &Topo3,
    to: &Topo3,
    blanked: &mut Blanked,
    memo: &mut CleanupMemo,
    shared: &SharedWall3,
    volume: &VolumeOptions,
    backend: crate::kernels::Backend,
) -> std::result::Result<(), String> {
    for _ in 0..4 {
        let z = space::zipper(tb, to, blanked, shared, backend).map_err(|e| e.to_string())?;
        let mut cells: Vec<(usize, u32)> = z.must_remove.iter().map(|&c| (0, c)).collect();
        cells.extend(
            space::cut_layer_columns(tb, blanked, shared)
                .into_iter()
                .map(|c| (0, c)),
        );
        if cells.is_empty() {
            return Ok(());
        }
        blank3_remove_for(
            tb,
            to,
            blanked,
            memo,
            &cells,
            &volume.cleanup,
            Reason::SharedWall,
        )?;
    }
    Ok(())
}

/// Most fills of one step: the first and the refills after the clean-up gave way.
const MAX_FILL_ROUNDS: usize = 6;

/// Refills in a row that do not beat the best fill end the search (each costs a TetGen run).
const MAX_STALE_FILLS: usize = 3;

/// Cells the clean-up may remove for the fill's quality: not on a wall, and not a
/// boundary-layer cell (a prism anywhere, a hexahedron of the overset), so the coarser side
/// and the isotropic cells give way and prism and hexahedral layers survive.
fn may_give_way(t: &Topo3, side: usize, c: u32) -> bool {
    let kind = t.mesh().cells.kind(c as usize);
    !t.is_wall_cell(c as usize)
        && kind != CellKind::Prism
        && !(side == 1 && kind == CellKind::Hexahedron)
}

/// Per sliver (and concave pyramid) of the fill, the kept cells that give way: the side is
/// the background when a removable background cell has a hull face at one of the sliver's
/// vertices, else the overset; on that side, the removable cells whose hull faces shape the
/// sliver, or if none, those at its vertices ([`Sliver3`]). None when every such cell is
/// protected ([`may_give_way`]). Sorted, without repeats.
fn quality_removals(tb: &Topo3, to: &Topo3, slivers: &[Sliver3]) -> Vec<(usize, u32)> {
    let topo = [tb, to];
    let ok = |side: usize| move |&(k, c): &(usize, u32)| k == side && may_give_way(topo[k], k, c);
    let mut out = Vec::new();
    for s in slivers {
        if s.cause == SliverCause::ThinHullTriangle {
            // Only the thin triangle's own cell can help: other cells giving way around a
            // protected layer's thin top lay more of it bare.
            out.extend(
                s.cells
                    .iter()
                    .copied()
                    .filter(|&(k, c)| may_give_way(topo[k], k, c)),
            );
            continue;
        }
        let Some(side) = (0..2).find(|&side| s.around.iter().any(ok(side))) else {
            continue;
        };
        let shaping: Vec<(usize, u32)> = s.cells.iter().copied().filter(ok(side)).collect();
        if shaping.is_empty() {
            out.extend(s.around.iter().copied().filter(ok(side)));
        } else {
            out.extend(shaping);
        }
    }
    out.sort_unstable();
    out.dedup();
    out
}

/// Kept boundary-layer cells (prisms and hexahedra) of the overset.
fn overset_layer_kept(to: &Topo3, b: &Blanked) -> usize {
    let m = to.mesh();
    (0..m.cells.len())
        .filter(|&i| {
            b.overset.keep[i] && matches!(m.cells.kind(i), CellKind::Prism | CellKind::Hexahedron)
        })
        .count()
}

/// What [`give_way_for_fill`] did.
struct GaveWay {
    /// Cells removed for fill quality in the kept blanking (notches included).
    removed: usize,
    /// Fills made, and of the refills those made locally and those that fell back to a
    /// full fill ([`refill_gap3`]).
    rounds: usize,
    local: usize,
    fallbacks: usize,
}

/// The clean-up gives way where the hull forces fill slivers or concave pyramids (as in 2D,
/// the coarser side steps back until the gap can be filled well): the cells
/// [`quality_removals`] picks are removed, the clean-up is swept again and the gap refilled
/// (locally around what changed since the last fill, [`refill_gap3`]), at most
/// [`MAX_FILL_ROUNDS`] fills. The best fill (fewest concave pyramids, then the largest
/// smallest dihedral angle) is kept, with its blanking; a clean-up that fails or would cost a
/// boundary-layer cell of the overset (the sweeps remove cells around those that gave way),
/// or a refill that fails, ends the search.
fn give_way_for_fill(
    tb: &Topo3,
    to: &Topo3,
    blanked: &mut Blanked,
    mut memo: CleanupMemo,
    merged: &mut GapFill3,
    volume: &VolumeOptions,
    fill: &dyn Fn(&Blanked, Option<&GapFill3>) -> Result<GapFill3>,
) -> GaveWay {
    let score = |m: &GapFill3| (m.stats.pyramids_concave, -m.stats.min_dihedral_deg);
    let layer = overset_layer_kept(to, blanked);
    let mut trial = blanked.clone();
    // The last fill, made on `trial` before its latest removals: what a refill starts from.
    let mut last = merged.clone();
    let (mut rounds, mut local, mut fallbacks) = (1, 0, 0);
    let mut stale = 0;
    while rounds < MAX_FILL_ROUNDS {
        let pick = quality_removals(tb, to, &last.slivers);
        if pick.is_empty() {
            break;
        }
        let r = blank3_remove(tb, to, &mut trial, &mut memo, &pick, &volume.cleanup);
        match r {
            Ok(n) if n > 0 && overset_layer_kept(to, &trial) == layer => {}
            _ => break,
        }
        rounds += 1;
        let Ok(m) = fill(&trial, Some(&last)) else {
            break;
        };
        local += m.stats.local_refills;
        fallbacks += m.stats.local_refill_fallbacks;
        if score(&m) < score(merged) {
            *merged = m.clone();
            *blanked = trial.clone();
            stale = 0;
        } else {
            stale += 1;
        }
        last = m;
        if stale >= MAX_STALE_FILLS {
            break;
        }
    }
    let removed = [Reason::FillQuality, Reason::Notch]
        .iter()
        .map(|&r| blanked.background.removed_by(r) + blanked.overset.removed_by(r))
        .sum();
    GaveWay {
        removed,
        rounds,
        local,
        fallbacks,
    }
}

fn parts_name(names: &[String]) -> String {
    names.join("+")
}

fn set_origin(mesh: &mut Mesh, origin: &[f64]) {
    mesh.cell_fields.retain(|f| f.name != "origin");
    mesh.cell_fields.push(Field {
        name: "origin".into(),
        components: 1,
        data: origin.to_vec(),
    });
}

/// What a 3D merge did, for `--report` and the summary on stderr.
#[derive(Debug, Clone, serde::Serialize)]
pub struct MergeReport3 {
    pub dimension: usize,
    pub components: Vec<ComponentReport3>,
    pub steps: Vec<StepReport3>,
    pub output: OutputReport3,
    /// Wall-clock seconds per stage, in order; the stages add up to the run. The
    /// components prepared in this merge share one stage (`prepare a + b`: they run side
    /// by side); each one's own seconds are its `prepare.seconds`.
    pub times: Vec<StageTime3>,
    /// Names of the components whose prepared work was reused (kept or from the cache).
    pub reused: Vec<String>,
    /// Prepare time saved by the reuse: the reused components' prepare times (as measured
    /// when they were prepared) less what reusing them cost now (reading a cache entry).
    pub time_saved_seconds: f64,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct ComponentReport3 {
    pub name: String,
    pub cells: usize,
    pub walls: usize,
    pub wall_area: f64,
    pub spacing: f64,
    pub pierce_points: usize,
    pub octree_leaves: usize,
    pub octree_nodes: usize,
    pub medial_targets: usize,
    /// The polyhedra its file had and what they were split into when read (OpenFOAM
    /// polyMesh, VTU polyhedron cells); `None` without polyhedra.
    pub polyhedra_split: Option<crate::mesh::polysplit3::SplitStats>,
    /// How its prepared work was obtained: computed, kept from an earlier merge of the
    /// session, or read from the cache.
    pub prepare: Option<PrepareInfo>,
    /// Its motion, when it has one.
    pub motion: Option<MotionReport3>,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct StepReport3 {
    pub overset: String,
    pub fringe: f64,
    /// Volume of region D.
    pub region_volume: f64,
    pub interface_triangles: usize,
    pub background_kept: usize,
    pub background_cells: usize,
    pub overset_kept: usize,
    pub overset_cells: usize,
    /// Clean-up removals by reason, background then overset.
    pub background_removed: Vec<(Reason, usize)>,
    pub overset_removed: Vec<(Reason, usize)>,
    /// Boundary-layer cells (prisms and hexahedra) of the overset with every vertex in D,
    /// and how many of them the clean-up kept.
    pub boundary_layer_in_d: usize,
    pub boundary_layer_kept: usize,
    /// Overset cells with a vertex on one of its walls, and how many were kept. A wall cell
    /// blanked (by D, whose fringe margin may reach into the prism layer where the fringe
    /// surface comes close to the wall, or by the clean-up) is replaced by fill cells standing
    /// on the wall: the boundary-layer count above does not show it, this does.
    pub wall_cells: usize,
    pub wall_cells_kept: usize,
    /// Prisms of the overset (its extruded boundary layer) and how many lie wholly in D. A
    /// prism with a vertex outside D is blanked by the D rule itself, typically where the
    /// fringe surface comes closer to the wall than the fringe margin, so that the margin
    /// reaches into the layer: the fill then replaces part of the boundary layer.
    pub prisms: usize,
    pub prisms_in_d: usize,
    pub fill: Fill3Stats,
    /// The worst fill cells still under the quality target (at most
    /// [`REPORTED_SLIVERS`]), each with its cause, location and the kept cells forcing it.
    pub slivers: Vec<Sliver3>,
    /// The shared wall of the step, when the overset lies on the background's wall.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shared_wall: Option<SharedWallReport3>,
}

/// Slivers named per step in the summary on stderr.
const SUMMARY_SLIVERS: usize = 3;

/// Slivers listed per step in the report (all are counted in [`Fill3Stats::slivers`]).
pub const REPORTED_SLIVERS: usize = 20;

#[derive(Debug, Clone, serde::Serialize)]
pub struct OutputReport3 {
    pub cells: usize,
    pub points: usize,
    pub cells_by_kind: Vec<(String, usize)>,
    /// Cells per origin: background, each overset, fill.
    pub cells_by_origin: Vec<(String, usize)>,
    pub validate_findings: usize,
    pub volume: f64,
    /// Volume enclosed by the output's outer shell minus its bodies.
    pub enclosed_volume: f64,
    pub volume_relative_error: f64,
}

impl MergeReport3 {
    pub fn new(m: &MergedMany3) -> MergeReport3 {
        let components = m
            .components
            .iter()
            .enumerate()
            .map(|(k, c)| ComponentReport3 {
                name: c.name.clone(),
                cells: c.mesh.cells.len(),
                walls: c.walls.len(),
                wall_area: c.walls.iter().map(|w| w.area).sum(),
                spacing: c.spacing,
                pierce_points: c.pierce.len(),
                octree_leaves: c.tree.leaf_count(),
                octree_nodes: c.tree.node_count(),
                medial_targets: c.medial_targets,
                polyhedra_split: c.mesh.polyhedra_split,
                prepare: m.prepare.get(k).cloned(),
                motion: m.motions.get(k).copied().flatten(),
            })
            .collect();
        let steps = m
            .steps
            .iter()
            .map(|s| {
                let ov = &m.components[s.overset];
                let reasons = |cut: &crate::holecut::ComponentCut| {
                    let mut v: Vec<(Reason, usize)> = Vec::new();
                    for r in &cut.removed {
                        match v.iter_mut().find(|(x, _)| *x == r.reason) {
                            Some(e) => e.1 += 1,
                            None => v.push((r.reason, 1)),
                        }
                    }
                    v.sort();
                    v
                };
                let (mut bl_in, mut bl_kept, mut prisms, mut prisms_in) = (0, 0, 0, 0);
                for i in 0..ov.mesh.cells.len() {
                    let kind = ov.mesh.cells.kind(i);
                    if !matches!(kind, CellKind::Prism | CellKind::Hexahedron) {
                        continue;
                    }
                    let prism = kind == CellKind::Prism;
                    prisms += usize::from(prism);
                    let all_in = ov
                        .mesh
                        .cells
                        .nodes(i)
                        .iter()
                        .all(|&v| s.cut.region.contains(ov.mesh.points[v as usize]));
                    if all_in {
                        prisms_in += usize::from(prism);
                        bl_in += 1;
                        bl_kept += usize::from(s.blanked.overset.keep[i]);
                    }
                }
                let mut on_wall = vec![false; ov.mesh.points.len()];
                for t in ov.wall_triangles() {
                    for v in t {
                        on_wall[v as usize] = true;
                    }
                }
                let (mut wall, mut wall_kept) = (0, 0);
                for i in 0..ov.mesh.cells.len() {
                    if ov.mesh.cells.nodes(i).iter().any(|&v| on_wall[v as usize]) {
                        wall += 1;
                        wall_kept += usize::from(s.blanked.overset.keep[i]);
                    }
                }
                StepReport3 {
                    overset: m.names[s.overset].clone(),
                    fringe: s.cut.fringe,
                    region_volume: s.cut.region.volume(),
                    interface_triangles: s.cut.surface.triangles.len(),
                    background_kept: s.blanked.background.kept(),
                    background_cells: s.blanked.background.cells_in,
                    overset_kept: s.blanked.overset.kept(),
                    overset_cells: s.blanked.overset.cells_in,
                    background_removed: reasons(&s.blanked.background),
                    overset_removed: reasons(&s.blanked.overset),
                    boundary_layer_in_d: bl_in,
                    boundary_layer_kept: bl_kept,
                    wall_cells: wall,
                    wall_cells_kept: wall_kept,
                    prisms,
                    prisms_in_d: prisms_in,
                    fill: s.fill,
                    slivers: s.slivers.iter().take(REPORTED_SLIVERS).cloned().collect(),
                    shared_wall: s.shared_wall.clone(),
                }
            })
            .collect();
        MergeReport3 {
            dimension: 3,
            components,
            steps,
            output: output_report(m),
            times: m.times.clone(),
            reused: super::report::reused_names(&m.names, &m.prepare),
            time_saved_seconds: super::report::time_saved(&m.prepare),
        }
    }

    /// The human summary printed on stderr.
    pub fn summary(&self) -> String {
        use std::fmt::Write as _;
        let mut s = String::new();
        let _ = writeln!(
            s,
            "overmend: 3D merge of {} components",
            self.components.len()
        );
        for c in &self.components {
            let _ = writeln!(
                s,
                "  {}: {} cells, {} wall(s), spacing {:.3e}, octree {} leaves, {} pierce \
                 points, {} medial targets",
                c.name,
                c.cells,
                c.walls,
                c.spacing,
                c.octree_leaves,
                c.pierce_points,
                c.medial_targets
            );
            if let Some(p) = &c.polyhedra_split {
                let _ = writeln!(
                    s,
                    "    read: {} polyhedra split into {} tetrahedra and pyramids ({} points \
                     added)",
                    p.polyhedra, p.pieces, p.added_points
                );
            }
            if let Some(p) = &c.prepare {
                let how = match (p.source, p.cache) {
                    ("kept", _) => "kept from the previous merge".to_string(),
                    ("cache", _) => "read from the cache (hit)".to_string(),
                    (_, Some(c)) => format!("computed (cache {c})"),
                    _ => "computed".to_string(),
                };
                let _ = writeln!(
                    s,
                    "    prepare: {how}, {:.3} s (first prepare {:.3} s)",
                    p.seconds, p.prepare_seconds
                );
            }
            if let Some(mo) = &c.motion {
                let _ = writeln!(
                    s,
                    "    motion: rotated {}° about axis ({}, {}, {}) through ({:.6}, {:.6}, \
                     {:.6}), then translated by ({}, {}, {})",
                    mo.angle_deg,
                    mo.axis[0],
                    mo.axis[1],
                    mo.axis[2],
                    mo.pivot[0],
                    mo.pivot[1],
                    mo.pivot[2],
                    mo.translate[0],
                    mo.translate[1],
                    mo.translate[2]
                );
            }
        }
        for st in &self.steps {
            let _ = writeln!(
                s,
                "  step {}: D volume {:.4e}; background kept {}/{}, overset kept {}/{} \
                 (boundary-layer cells in D kept {}/{}); fill {} tets + {} pyramids, min \
                 dihedral {:.1}°, max neighbour volume ratio {:.1}",
                st.overset,
                st.region_volume,
                st.background_kept,
                st.background_cells,
                st.overset_kept,
                st.overset_cells,
                st.boundary_layer_kept,
                st.boundary_layer_in_d,
                st.fill.tetrahedra,
                st.fill.pyramids,
                st.fill.min_dihedral_deg,
                st.fill.max_volume_ratio
            );
            if st.prisms_in_d < st.prisms {
                let _ = writeln!(
                    s,
                    "  warning: step {}: {} of the {} prisms of '{}' have a vertex outside D \
                     and were blanked, so the fill replaces part of its boundary layer (is its \
                     fringe surface closer to the wall than the fringe margin {:.3e}? a \
                     smaller --fringe or a larger fringe surface keeps them)",
                    st.overset,
                    st.prisms - st.prisms_in_d,
                    st.prisms,
                    st.overset,
                    st.fringe
                );
            }
            let f = &st.fill;
            let _ = writeln!(
                s,
                "  step {}: fill quality: {} cells removed by the clean-up for it (notches and \
                 slivers), {} fill(s) ({} refilled locally), {} points smoothed; {} tetrahedra \
                 under {:.0}°",
                st.overset,
                f.removed_for_quality,
                f.fill_rounds,
                f.local_refills,
                f.smoothed_points,
                f.slivers,
                f.sliver_target_deg
            );
            if let Some(w) = &st.shared_wall {
                let _ = writeln!(
                    s,
                    "  step {}: shared wall with '{}' ({:.4e} of its wall, {:.4e} of the \
                     overset's), won by '{}'; tolerance {:.2e}..{:.2e}{}, largest distance \
                     {:.2e} at ({:.4}, {:.4}, {:.4}); kept {:.4e}, degenerated {:.4e}, zipper \
                     {:.4e} ({} triangles, smallest angle {:.1}°)",
                    st.overset,
                    w.background,
                    w.background_area,
                    w.overset_area,
                    w.winner,
                    w.tolerance_min,
                    w.tolerance_max,
                    if w.tolerance_given { " (given)" } else { "" },
                    w.max_distance,
                    w.max_distance_at[0],
                    w.max_distance_at[1],
                    w.max_distance_at[2],
                    w.kept_area,
                    w.degenerated_area,
                    w.zipper_area,
                    w.zipper_triangles,
                    w.zipper_min_angle_deg
                );
            }
            for sl in st.slivers.iter().take(SUMMARY_SLIVERS) {
                let _ = writeln!(
                    s,
                    "    {:.2}° at ({:.4}, {:.4}, {:.4}): {}",
                    sl.dihedral_deg,
                    sl.location[0],
                    sl.location[1],
                    sl.location[2],
                    sl.cause.describe()
                );
            }
            if st.fill.pyramids_concave > 0 {
                let _ = writeln!(
                    s,
                    "  warning: step {}: {} of the {} pyramids on hull quads are concave \
                     (largest dihedral angle {:.1}°): their quads are warped more than a \
                     pyramid can absorb, and the cells owning them may not give way (wall \
                     cells or boundary layer)",
                    st.overset,
                    st.fill.pyramids_concave,
                    st.fill.pyramids,
                    st.fill.max_pyramid_dihedral_deg
                );
            }
            if st.wall_cells_kept < st.wall_cells {
                let _ = writeln!(
                    s,
                    "  warning: step {}: {} of the {} cells on the walls of '{}' were blanked, \
                     so fill cells stand on its wall there",
                    st.overset,
                    st.wall_cells - st.wall_cells_kept,
                    st.wall_cells,
                    st.overset
                );
            }
        }
        if !self.reused.is_empty() {
            let _ = writeln!(
                s,
                "  prepare reused for {} ({}), {:.3} s saved",
                self.reused.len(),
                self.reused.join(", "),
                self.time_saved_seconds
            );
        }
        let o = &self.output;
        let _ = writeln!(
            s,
            "  output: {} cells, {} points, {} validate finding(s), volume {:.9e} (enclosed \
             {:.9e}, relative difference {:.1e})",
            o.cells,
            o.points,
            o.validate_findings,
            o.volume,
            o.enclosed_volume,
            o.volume_relative_error
        );
        s
    }
}

fn output_report(m: &MergedMany3) -> OutputReport3 {
    let mesh = m.mesh();
    let mut by_kind: Vec<(String, usize)> = Vec::new();
    for &k in mesh.cells.kinds() {
        match by_kind.iter_mut().find(|(n, _)| n == k.name()) {
            Some(e) => e.1 += 1,
            None => by_kind.push((k.name().to_string(), 1)),
        }
    }
    let mut by_origin: Vec<(String, usize)> = m.names.iter().map(|n| (n.clone(), 0)).collect();
    by_origin.push(("fill".into(), 0));
    if let Some(f) = mesh.cell_field("origin") {
        for &o in &f.data {
            let slot = if o < 0.0 {
                m.names.len()
            } else {
                (o as usize).min(m.names.len())
            };
            by_origin[slot].1 += 1;
        }
    }
    let (report, faces) = crate::mesh::validate::validate_with_faces(mesh, false);
    let volume = mesh.total_measure();
    // A clean report comes with the boundary faces: no second face matching.
    let enclosed = match &faces {
        Some(f) => crate::mesh::shells::shells_of_faces(mesh, &f.boundary),
        None => crate::mesh::shells::shells(mesh),
    }
    .map(|s| s.iter().map(|s| s.volume).sum::<f64>())
    .unwrap_or(f64::NAN);
    OutputReport3 {
        cells: mesh.cells.len(),
        points: mesh.points.len(),
        cells_by_kind: by_kind,
        cells_by_origin: by_origin,
        validate_findings: report.findings.len(),
        volume,
        enclosed_volume: enclosed,
        volume_relative_error: ((volume - enclosed) / enclosed).abs(),
    }
}

/// The auxiliary octrees (with distances), D's surface, the blanked inputs and each step's
/// result as `.vtu` for ParaView.
pub fn write_debug3(dir: &Path, m: &MergedMany3) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::Io {
        file: dir.to_path_buf(),
        source: e,
    })?;
    let field = |name: &str, data: Vec<f64>| Field {
        name: name.into(),
        components: 1,
        data,
    };
    let finite = |v: &[f64]| -> Vec<f64> {
        v.iter()
            .map(|&x| if x.is_finite() { x } else { f64::MAX.sqrt() })
            .collect()
    };
    // Everything in world coordinates: a moved component's octree is moved with it.
    for (c, rigid) in m.components.iter().zip(&m.placements) {
        let mut aux = transform_mesh3(&c.tree.to_mesh(), rigid);
        aux.point_fields
            .push(field("distance", finite(&c.distance)));
        aux.point_fields
            .push(field("outer_distance", finite(&c.outer_distance)));
        write_mesh(&aux, &dir.join(format!("{}_octree.vtu", c.name)))?;
    }
    for (k, s) in m.steps.iter().enumerate() {
        let step = k + 1;
        let ov = &m.components[s.overset];
        let rigid = &m.placements[s.overset];
        let mut aux = transform_mesh3(&ov.tree.to_mesh(), rigid);
        aux.point_fields
            .push(field("criterion", finite(&s.cut.criterion)));
        aux.point_fields.push(field("phi", finite(&s.cut.phi)));
        let other: Vec<f64> = s
            .cut
            .distance_other
            .iter()
            .map(|t| match *t {
                crate::distance::Transferred::Value(d) if d.is_finite() => d,
                _ => f64::MAX.sqrt(),
            })
            .collect();
        aux.point_fields.push(field("distance_background", other));
        write_mesh(&aux, &dir.join(format!("step{step}_octree.vtu")))?;
        let mut d = Mesh::new(2);
        d.points = s.cut.world_surface().points;
        for t in &s.cut.surface.triangles {
            d.push_cell(CellKind::Triangle, t, crate::mesh::NO_MARKER);
        }
        write_mesh(&d, &dir.join(format!("step{step}_region_D.vtu")))?;
        let ov_mesh = transform_mesh3(&ov.mesh, rigid);
        for (mesh, cut, name) in [
            (&s.background, &s.blanked.background, "background"),
            (&ov_mesh, &s.blanked.overset, "overset"),
        ] {
            let mut b = mesh.clone();
            b.cell_fields.push(field(
                "kept",
                cut.keep.iter().map(|&k| f64::from(u8::from(k))).collect(),
            ));
            write_mesh(&b, &dir.join(format!("step{step}_{name}_blanked.vtu")))?;
        }
        let mut fill = s.mesh.clone();
        let keep: Vec<bool> = s
            .sources
            .iter()
            .map(|c| matches!(c, CellSource::Fill(_)))
            .collect();
        fill.cells.retain_indices(|i| keep[i]);
        fill.cell_marker = s
            .mesh
            .cell_marker
            .iter()
            .zip(&keep)
            .filter(|(_, &k)| k)
            .map(|(&m, _)| m)
            .collect();
        fill.cell_fields.clear();
        fill.boundary = crate::mesh::Cells::new();
        fill.boundary_marker.clear();
        write_mesh(&fill, &dir.join(format!("step{step}_fill.vtu")))?;
        if !s.shared_wall_faces.is_empty() {
            // A surface in space, as D's: field `piece` 0 kept (winner), 1 degenerated
            // (loser), 2 zipper.
            let mut w = Mesh::new(2);
            let mut piece = Vec::new();
            for (what, t) in &s.shared_wall_faces {
                let base = w.points.len() as u32;
                w.points.extend_from_slice(t);
                w.push_cell(
                    CellKind::Triangle,
                    &[base, base + 1, base + 2],
                    crate::mesh::NO_MARKER,
                );
                piece.push(match *what {
                    "kept" => 0.0,
                    "degenerated" => 1.0,
                    _ => 2.0,
                });
            }
            w.cell_fields.push(field("piece", piece));
            write_mesh(&w, &dir.join(format!("step{step}_shared_wall.vtu")))?;
        }
    }
    Ok(())
}
