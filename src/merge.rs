//! The 2D merge, stage by stage (thesis §2.1): per component [`Component::prepare`]
//! (boundaries, piercing, auxiliary quadtree, medial refinement, wall distance), then between
//! the two the hole-cutting region D ([`hole_region`]), then blanking, clean-up and the gap
//! fill ([`merge_pair`]).

use std::path::Path;
use std::time::Instant;

use crate::component::{Component, PrepareOptions};
use crate::gapfill::{merge_pair, FillOptions, MergeOutcome};
use crate::interface::{aux_debug_mesh, hole_region, region_mesh, CutOptions, HoleCut};
use crate::io::write_mesh;
use crate::kernels::Backend;
use crate::mesh::{Field, Mesh};
use crate::Result;

/// Every option of a two-component merge.
#[derive(Debug, Clone)]
pub struct MergeOptions {
    pub prepare: PrepareOptions,
    pub cut: CutOptions,
    pub fill: FillOptions,
    pub backend: Backend,
}

impl Default for MergeOptions {
    fn default() -> Self {
        MergeOptions {
            prepare: PrepareOptions::default(),
            cut: CutOptions::default(),
            fill: FillOptions::default(),
            backend: Backend::default_available(),
        }
    }
}

/// Wall-clock seconds of one stage.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct StageTime {
    pub stage: &'static str,
    pub seconds: f64,
}

/// A merged mesh with everything that led to it (for reports and the debug dump).
#[derive(Debug, Clone)]
pub struct Merged {
    pub background: Component,
    pub overset: Component,
    pub cut: HoleCut,
    pub outcome: MergeOutcome,
    pub times: Vec<StageTime>,
}

impl Merged {
    pub fn mesh(&self) -> &Mesh {
        &self.outcome.mesh
    }
}

/// Merges an overset mesh into a background mesh. `names` name the two components in errors.
pub fn merge_two(
    background: Mesh,
    overset: Mesh,
    names: [&str; 2],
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
    let bg = Component::prepare(background, names[0], &opts.prepare, opts.backend)?;
    lap("prepare background");
    let ov = Component::prepare(overset, names[1], &opts.prepare, opts.backend)?;
    lap("prepare overset");
    // The hole cutting reports components that do not overlap and walls that cross.
    let cut = hole_region(&bg, &ov, &opts.cut)?;
    check_inside(&bg, &ov)?;
    lap("hole cutting");
    let outcome = merge_pair(&bg.mesh, &ov.mesh, &cut.region, &opts.fill, opts.backend)?;
    lap("blank and fill");
    Ok(Merged {
        background: bg,
        overset: ov,
        cut,
        outcome,
        times,
    })
}

/// An overset whose outer boundary leaves the background's far field is refused: the merged
/// domain would be the union, which the gap fill does not build (its far field would be
/// part background, part overset fringe).
fn check_inside(bg: &Component, ov: &Component) -> Result<()> {
    let outside = ov
        .outer
        .iter()
        .flat_map(|l| l.points.iter().copied())
        .find(|&p| !bg.in_outer(p));
    match outside {
        Some(p) => Err(crate::Error::Components {
            first: bg.name.clone(),
            second: ov.name.clone(),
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

/// Writes what ParaView users want to look at into `dir` (created if missing): each
/// auxiliary quadtree with its distance and criterion fields, region D with the interface,
/// and each input with a cell field `kept` (1 kept, 0 removed).
pub fn write_debug(dir: &Path, merged: &Merged) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| crate::Error::io(dir, e))?;
    let cut = &merged.cut;
    write_mesh(
        &aux_debug_mesh(&merged.background, Some(&cut.background)),
        &dir.join("aux_background.vtu"),
    )?;
    write_mesh(
        &aux_debug_mesh(&merged.overset, Some(&cut.overset)),
        &dir.join("aux_overset.vtu"),
    )?;
    write_mesh(&region_mesh(cut), &dir.join("region_d.vtu"))?;
    let blanked = &merged.outcome.blanked;
    for (comp, keep, name) in [
        (
            &merged.background,
            &blanked.background.keep,
            "blanked_background.vtu",
        ),
        (
            &merged.overset,
            &blanked.overset.keep,
            "blanked_overset.vtu",
        ),
    ] {
        let mut m = crate::mesh::polysplit::split_polygons(&comp.mesh)?.0;
        m.cell_fields.push(Field {
            name: "kept".into(),
            components: 1,
            data: keep.iter().map(|&k| f64::from(u8::from(k))).collect(),
        });
        write_mesh(&m, &dir.join(name))?;
    }
    Ok(())
}
