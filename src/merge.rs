//! The 2D merge, stage by stage (thesis §2.1): per component [`Component::prepare`]
//! (boundaries, piercing, auxiliary quadtree, medial refinement, wall distance), then between
//! the two the hole-cutting region D ([`hole_region`]), then blanking, clean-up and the gap
//! fill ([`merge_pair`]). [`merge_many`] merges N components incrementally: each overset into
//! the result so far, which becomes the next step's background.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

use crate::component::{Component, PrepareOptions};
use crate::gapfill::{merge_pair, CellSource, FillOptions, MergeOutcome, ORIGIN_FILL};
use crate::interface::{aux_debug_mesh, hole_region, region_mesh, CutOptions, HoleCut};
use crate::io::write_mesh;
use crate::kernels::Backend;
use crate::mesh::{CellKind, Field, Mesh};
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
    crate::mesh::validate::units::check_units(&background, names[0], &overset, names[1])?;
    let bg = Component::prepare(background, names[0], &opts.prepare, opts.backend)?;
    lap("prepare background");
    let ov = Component::prepare(overset, names[1], &opts.prepare, opts.backend)?;
    lap("prepare overset");
    // The hole cutting reports components that do not overlap and walls that cross.
    let cut = hole_region(&bg, &ov, &opts.cut)?;
    check_inside(&bg, &ov)?;
    lap("hole cutting");
    let outcome = merge_pair(&bg.mesh, &ov.mesh, &cut.region, &opts.fill, opts.backend)
        .map_err(|e| e.in_stage(names[1], "gap fill (constrained Delaunay)"))?;
    lap("blank and fill");
    Ok(Merged {
        background: bg,
        overset: ov,
        cut,
        outcome,
        times,
    })
}

/// An N-component merge: step k (0-based) merged component k + 1 into the result of the
/// steps before it (component 0, the background, for step 0).
#[derive(Debug, Clone)]
pub struct MergedMany {
    /// Component names, in merge order (0: the background).
    pub names: Vec<String>,
    /// One two-component merge per overset. The `origin` field of each step's mesh holds
    /// component indices into `names` (and [`ORIGIN_FILL`] for every fill cell so far).
    pub steps: Vec<Merged>,
    /// Per step: the `origin` of each cell of its (polygon-split) background, i.e. which
    /// component the background cells the step blanked or kept came from.
    pub background_origins: Vec<Vec<f64>>,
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
/// component a kept cell came from, or [`ORIGIN_FILL`] for cells of any step's gap fill.
pub fn merge_many(components: Vec<(String, Mesh)>, opts: &MergeOptions) -> Result<MergedMany> {
    if components.len() < 2 {
        return Err(crate::Error::BadOption(format!(
            "a merge needs a background and at least one overset ({} component(s) given)",
            components.len()
        )));
    }
    let names: Vec<String> = components.iter().map(|(n, _)| n.clone()).collect();
    let mut it = components.into_iter();
    let (_, mut current) = it.next().expect("checked above");
    let mut steps: Vec<Merged> = Vec::with_capacity(names.len() - 1);
    let mut background_origins = Vec::with_capacity(names.len() - 1);
    for (k, (name, overset)) in it.enumerate() {
        let so_far = names[..=k].join("+");
        // Step 0's background has no origin field yet: all its cells are component 0.
        if current.cell_field("origin").is_none() {
            current.cell_fields.push(Field {
                name: "origin".into(),
                components: 1,
                data: vec![0.0; current.cells.len()],
            });
        }
        let mut merged = merge_two(current, overset, [&so_far, &name], opts)?;
        background_origins.push(relabel_origin(&mut merged, (k + 1) as f64)?);
        current = merged.mesh().clone();
        steps.push(merged);
    }
    Ok(MergedMany {
        names,
        steps,
        background_origins,
    })
}

/// Rewrites the step's `origin` field from the cells' sources: a background cell keeps the
/// background's own origin (a component index or fill from an earlier step), an overset cell
/// gets `overset_index`. Returns the background's origins.
fn relabel_origin(merged: &mut Merged, overset_index: f64) -> Result<Vec<f64>> {
    let bg = &merged.background.mesh;
    // Sources index the polygon-split background; splitting copies cell fields.
    let split;
    let bg_split = if bg.cells.kinds().contains(&CellKind::Polygon) {
        split = crate::mesh::polysplit::split_polygons(bg)?.0;
        &split
    } else {
        bg
    };
    let prev = bg_split
        .cell_field("origin")
        .filter(|f| f.components == 1 && f.data.len() == bg_split.cells.len())
        .map(|f| f.data.clone())
        .unwrap_or_else(|| vec![0.0; bg_split.cells.len()]);
    let data: Vec<f64> = merged
        .outcome
        .sources
        .iter()
        .map(|s| match *s {
            CellSource::Background(i) => prev[i as usize],
            CellSource::Overset(_) => overset_index,
            CellSource::Fill(_) => ORIGIN_FILL,
        })
        .collect();
    let mesh = &mut merged.outcome.mesh;
    match mesh.cell_fields.iter_mut().find(|f| f.name == "origin") {
        Some(f) => f.data = data,
        None => mesh.cell_fields.push(Field {
            name: "origin".into(),
            components: 1,
            data,
        }),
    }
    Ok(prev)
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
/// and each input with a cell field `kept` (1 kept, 0 removed). Every file name starts with
/// `prefix` (e.g. `step1_`).
pub fn write_debug(dir: &Path, prefix: &str, merged: &Merged) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| crate::Error::io(dir, e))?;
    let file = |name: &str| dir.join(format!("{prefix}{name}"));
    let cut = &merged.cut;
    write_mesh(
        &aux_debug_mesh(&merged.background, Some(&cut.background)),
        &file("aux_background.vtu"),
    )?;
    write_mesh(
        &aux_debug_mesh(&merged.overset, Some(&cut.overset)),
        &file("aux_overset.vtu"),
    )?;
    write_mesh(&region_mesh(cut), &file("region_d.vtu"))?;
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
        write_mesh(&m, &file(name))?;
    }
    Ok(())
}

/// [`write_debug`] for every step of an N-component merge: `step1_*`, `step2_*`, ...
pub fn write_debug_many(dir: &Path, merged: &MergedMany) -> Result<()> {
    for (k, step) in merged.steps.iter().enumerate() {
        write_debug(dir, &format!("step{}_", k + 1), step)?;
    }
    Ok(())
}

// ------------------------------------------------------------------------------ the report

/// What happened to one component's cells over all steps (cells after polygon splitting).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ComponentReport {
    pub name: String,
    /// Cells of the component when it entered the merge.
    pub cells_in: usize,
    /// Cells in the final mesh.
    pub kept: usize,
    /// Cells removed by the region-D rule, over all steps.
    pub blanked: usize,
    /// Cells removed by the clean-up, by reason, over all steps.
    pub removed: BTreeMap<String, usize>,
    /// Quads in / kept (boundary layers).
    pub quads_in: usize,
    pub quads_kept: usize,
}

/// One step: an overset merged into the result so far.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct StepReport {
    pub background: String,
    pub overset: String,
    pub fill: crate::gapfill::FillStats,
    /// Fill cells of earlier steps removed by this one.
    pub earlier_fill_removed: usize,
    pub cleanup_passes: usize,
    pub times: Vec<StageTime>,
}

/// Angles of the fill triangles of the final mesh (each triangle's smallest angle).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct FillReport {
    pub triangles: usize,
    pub min_angle_deg: f64,
    pub median_min_angle_deg: f64,
}

/// Output area against the background's domain minus every body.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct AreaIdentity {
    pub output: f64,
    pub domain: f64,
    pub bodies: f64,
    /// (output − (domain − bodies)) / (domain − bodies).
    pub relative_error: f64,
}

/// The merge report (`--report`): per component, per step, fill, area identity, times.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct MergeReport {
    pub components: Vec<ComponentReport>,
    pub steps: Vec<StepReport>,
    pub fill: FillReport,
    pub area: AreaIdentity,
    pub cells: usize,
    pub points: usize,
    /// Stages outside the steps (reading, writing), filled in by the caller.
    pub io_times: Vec<StageTime>,
}

impl MergeReport {
    pub fn new(m: &MergedMany) -> MergeReport {
        let n = m.names.len();
        let out = m.mesh();
        let origin = out
            .cell_field("origin")
            .map(|f| f.data.clone())
            .unwrap_or_default();
        let mut comps: Vec<ComponentReport> = m
            .names
            .iter()
            .map(|name| ComponentReport {
                name: name.clone(),
                cells_in: 0,
                kept: 0,
                blanked: 0,
                removed: BTreeMap::new(),
                quads_in: 0,
                quads_kept: 0,
            })
            .collect();
        let slot =
            |o: f64| (o >= 0.0 && o.fract() == 0.0 && (o as usize) < n).then_some(o as usize);
        let mut steps = Vec::with_capacity(m.steps.len());
        for (s, step) in m.steps.iter().enumerate() {
            let b = &step.outcome.blanked;
            let prev = &m.background_origins[s];
            if s == 0 {
                comps[0].cells_in = b.background.cells_in;
                comps[0].quads_in = quads(&step.background.mesh);
            }
            comps[s + 1].cells_in = b.overset.cells_in;
            comps[s + 1].quads_in = quads(&step.overset.mesh);
            let mut earlier_fill_removed = 0;
            // Owner of each cell: a component, or None for a fill cell of an earlier step.
            let bg_owner: Vec<Option<usize>> = prev.iter().map(|&o| slot(o)).collect();
            let ov_owner = vec![Some(s + 1); b.overset.keep.len()];
            for (cut, owner) in [(&b.background, bg_owner), (&b.overset, ov_owner)] {
                let mut by_cleanup = vec![false; cut.keep.len()];
                for r in &cut.removed {
                    by_cleanup[r.cell] = true;
                    match owner[r.cell] {
                        Some(k) => {
                            *comps[k]
                                .removed
                                .entry(format!("{:?}", r.reason))
                                .or_default() += 1
                        }
                        None => earlier_fill_removed += 1,
                    }
                }
                for (i, &kept) in cut.keep.iter().enumerate() {
                    if !kept && !by_cleanup[i] {
                        match owner[i] {
                            Some(k) => comps[k].blanked += 1,
                            None => earlier_fill_removed += 1,
                        }
                    }
                }
            }
            steps.push(StepReport {
                background: m.names[..=s].join("+"),
                overset: m.names[s + 1].clone(),
                fill: step.outcome.fill,
                earlier_fill_removed,
                cleanup_passes: b.passes,
                times: step.times.clone(),
            });
        }
        let mut fill_angles = Vec::new();
        for (i, &o) in origin.iter().enumerate() {
            if let Some(k) = slot(o) {
                comps[k].kept += 1;
                if out.cells.kind(i) == CellKind::Quad {
                    comps[k].quads_kept += 1;
                }
            } else if o == ORIGIN_FILL && out.cells.kind(i) == CellKind::Triangle {
                let [a, b, c] =
                    [0, 1, 2].map(|j| out.points[out.cells.nodes(i)[j] as usize].truncate());
                fill_angles.push(crate::mesh::polysplit::min_angle(a, b, c).to_degrees());
            }
        }
        fill_angles.sort_by(f64::total_cmp);
        let loop_area = |l: &crate::component::BoundaryLoop| {
            crate::mesh::polygon_signed_area(l.points.iter().copied()).abs()
        };
        let first = &m.steps[0];
        let domain: f64 = first.background.outer.iter().map(loop_area).sum();
        let bodies: f64 = first.background.walls.iter().map(loop_area).sum::<f64>()
            + m.steps
                .iter()
                .flat_map(|s| s.overset.walls.iter())
                .map(loop_area)
                .sum::<f64>();
        let output = out.total_measure();
        let want = domain - bodies;
        MergeReport {
            components: comps,
            steps,
            fill: FillReport {
                triangles: fill_angles.len(),
                min_angle_deg: fill_angles.first().copied().unwrap_or(f64::NAN),
                median_min_angle_deg: fill_angles
                    .get(fill_angles.len() / 2)
                    .copied()
                    .unwrap_or(f64::NAN),
            },
            area: AreaIdentity {
                output,
                domain,
                bodies,
                relative_error: (output - want) / want,
            },
            cells: out.cells.len(),
            points: out.points.len(),
            io_times: Vec::new(),
        }
    }

    /// The human summary (several lines, no trailing newline).
    pub fn summary(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "components (cells in → kept; blanked by D; removed by clean-up):"
        );
        for c in &self.components {
            let removed: Vec<String> = c.removed.iter().map(|(r, k)| format!("{k} {r}")).collect();
            let _ = writeln!(
                s,
                "  {:<24} {:>7} → {:>7}; blanked {:>6}; removed {:>5}{}; quads kept {}/{}",
                c.name,
                c.cells_in,
                c.kept,
                c.blanked,
                c.removed.values().sum::<usize>(),
                if removed.is_empty() {
                    String::new()
                } else {
                    format!(" ({})", removed.join(", "))
                },
                c.quads_kept,
                c.quads_in
            );
        }
        for (k, st) in self.steps.iter().enumerate() {
            let t: Vec<String> = st
                .times
                .iter()
                .map(|t| format!("{} {:.2} s", t.stage, t.seconds))
                .collect();
            let _ = writeln!(
                s,
                "step {}: {} into {}: fill {} triangles (min angle {:.1}°), {} earlier fill \
                 cells removed; {}",
                k + 1,
                st.overset,
                st.background,
                st.fill.triangles,
                st.fill.min_angle_deg,
                st.earlier_fill_removed,
                t.join(", ")
            );
        }
        let _ = writeln!(
            s,
            "fill in the output: {} triangles, smallest angle min {:.1}°, median {:.1}°",
            self.fill.triangles, self.fill.min_angle_deg, self.fill.median_min_angle_deg
        );
        let _ = writeln!(
            s,
            "area: {:.9e} = domain {:.9e} − bodies {:.9e} ({:+.2e} relative)",
            self.area.output, self.area.domain, self.area.bodies, self.area.relative_error
        );
        let io: Vec<String> = self
            .io_times
            .iter()
            .map(|t| format!("{} {:.2} s", t.stage, t.seconds))
            .collect();
        let _ = write!(
            s,
            "output: {} cells, {} points{}",
            self.cells,
            self.points,
            if io.is_empty() {
                String::new()
            } else {
                format!("; {}", io.join(", "))
            }
        );
        s
    }
}

fn quads(m: &Mesh) -> usize {
    m.cells
        .kinds()
        .iter()
        .filter(|&&k| k == CellKind::Quad)
        .count()
}
